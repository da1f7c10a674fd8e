"""The committed quick table (data/results/quick-captioner/) is what the current code makes.

CI runs `make reproduce` (runs/quick) before the tests, so a change that moves a number of the
quick table fails here until the committed table is regenerated (data/results/README.md says how).
Outside CI, without a run of the quick preset's own settings, the test is skipped and says why.
"""
import json

import pytest

from esd_lib.config import load_config
from esd_lib.core.cache import REPO

COMMITTED = REPO / "data" / "results" / "quick-captioner"
RUN = REPO / "runs" / "quick"


def _run_of_the_quick_preset() -> str | None:
    """Why runs/quick cannot be compared (None when it can)."""
    config = RUN / "config.json"
    if not (RUN / "results.json").is_file() or not config.is_file():
        return f"no quick run in {RUN}: `make reproduce` makes it"
    record = json.loads(config.read_text())
    if record.get("config") != json.loads(json.dumps(load_config("quick").to_dict())):
        return f"{RUN} was made with other settings than the quick preset's ({record.get('overrides')})"
    return None


def _numbers(d, prefix=""):
    """{dotted key: number} of a nested JSON object."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_numbers(v, f"{prefix}{k}."))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[prefix + k] = v
    return out


@pytest.mark.parametrize("name", ["results.json", "results_extra.json"])
def test_the_committed_quick_table_is_what_this_code_makes(name):
    why = _run_of_the_quick_preset()
    if why:
        pytest.skip(why)
    committed, made = (_numbers(json.loads((f / name).read_text())) for f in (COMMITTED, RUN))
    assert set(committed) == set(made), f"rows or columns differ: {sorted(set(committed) ^ set(made))[:8]}"
    differing = [k for k in made if made[k] != pytest.approx(committed[k], rel=1e-9, abs=1e-12, nan_ok=True)]
    assert not differing, (f"{len(differing)} of {len(made)} numbers of {COMMITTED / name} differ from {RUN / name}, "
                           f"e.g. {differing[:4]}: copy the run's tables into {COMMITTED} (data/results/README.md)")
