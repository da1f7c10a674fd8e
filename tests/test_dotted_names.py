"""Every dotted ``esd_lib.…`` name written in the code, notebooks and docs names something that exists."""
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted([*ROOT.glob("esd_lib/**/*.py"), *ROOT.glob("tests/**/*.py"), *ROOT.glob("notebooks/*.py"),
                *ROOT.glob("benchmarks/*.py"), *ROOT.glob("tools/*.py"), *ROOT.glob("*.md"), *ROOT.glob("docs/**/*.md"),
                *ROOT.glob("data/**/*.md"), *ROOT.glob("benchmarks/*.md")])
NAME = re.compile(r"\besd_lib(?:\.[A-Za-z_][A-Za-z0-9_]*)+")


def resolves(dotted: str) -> bool:
    """Whether ``dotted`` is a module of the kit or an attribute reached from one."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def names():
    for path in FILES:
        if path == Path(__file__).resolve():
            continue  # its own examples of stale names
        for match in NAME.finditer(path.read_text(errors="replace")):
            yield path.relative_to(ROOT), match.group(0).rstrip(".")


def test_dotted_names_resolve():
    broken = sorted({f"{p}: {n}" for p, n in names() if not resolves(n)})
    assert not broken, "names of things that do not exist:\n" + "\n".join(broken)


def test_the_check_catches_a_stale_name():
    assert resolves("esd_lib.agent.yardsticks.look_around") and not resolves("esd_lib.splits")
    assert not resolves("esd_lib.agent.world.no_such_function")


@pytest.mark.parametrize("dotted", ["esd_lib.evaluation.table.compare", "esd_lib.core.mapped"])
def test_new_names_resolve(dotted):
    assert resolves(dotted)
