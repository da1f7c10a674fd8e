"""timings.json: cells' seconds from papermill's metadata, training jobs, merging across runs."""
import json

from esd_lib.core.timings import (
    TIMINGS,
    TRAINING_JOBS,
    cell_timings,
    record_training_jobs,
    slowest_cells,
    write_timings,
)


def executed_notebook(path, durations):
    """A minimal executed notebook: a markdown cell, then one code cell per duration (None: not reached)."""
    cells = [{"cell_type": "markdown", "metadata": {}, "source": "# title"}]
    for i, d in enumerate(durations):
        meta = {} if d is None else {"papermill": {"duration": d}}
        cells.append({"cell_type": "code", "metadata": meta, "source": f"# why\nx{i} = {i}\n", "outputs": []})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"cells": cells, "metadata": {}, "nbformat": 4, "nbformat_minor": 5}))


def test_cell_timings_count_code_cells_and_skip_unreached_ones(tmp_path):
    executed_notebook(tmp_path / "a.ipynb", [1.5, None, 0.25])
    assert cell_timings(tmp_path / "a.ipynb") == [{"cell": 1, "seconds": 1.5, "source": "x0 = 0"},
                                                 {"cell": 3, "seconds": 0.25, "source": "x2 = 2"}]


def test_write_timings_merges_notebooks_and_jobs_and_ranks_the_slowest(tmp_path):
    executed_notebook(tmp_path / "notebooks" / "00_a.ipynb", [3.0, 1.0])
    executed_notebook(tmp_path / "notebooks" / "04_b.ipynb", [0.5, 9.0, 2.0])
    record_training_jobs(tmp_path, [{"method": "IL (RGB)", "seed": 0, "seconds": 27.25}], "kernel")
    record_training_jobs(tmp_path, [{"method": "IL (RGB)", "seed": 0, "seconds": 0.5, "reused": True}], "worker")
    first = write_timings(tmp_path, {"00_a": 4.5}, "quick")
    assert list(first["notebooks"]) == ["00_a"] and first["series_seconds"] == 4.5
    second = write_timings(tmp_path, {"04_b": 12.0}, "quick")  # an --only run keeps the others' entries
    assert list(second["notebooks"]) == ["00_a", "04_b"] and second["series_seconds"] == 16.5
    assert second["training_jobs"]["IL (RGB) / seed 0"]["seconds"] == 27.25
    assert second["training_jobs"]["IL (RGB) / seed 0"]["where"] == "kernel"
    assert json.loads((tmp_path / TIMINGS).read_text()) == second
    assert [(c["notebook"], c["cell"], c["seconds"]) for c in slowest_cells(second, 3)] == [
        ("04_b", 2, 9.0), ("00_a", 1, 3.0), ("04_b", 3, 2.0)]
    other = write_timings(tmp_path, {"04_b": 1.0}, "paper")  # another preset's folder starts afresh
    assert list(other["notebooks"]) == ["04_b"]


def test_a_damaged_record_is_replaced_not_fatal(tmp_path):
    (tmp_path / TRAINING_JOBS).write_text("{not json")
    (tmp_path / TIMINGS).write_text("[1, 2")
    record_training_jobs(tmp_path, [{"method": "RL (RGB+Segm.)", "seed": 1, "seconds": 3}], "worker")
    timings = write_timings(tmp_path, {"05_c": 2.0}, "quick")
    assert list(timings["training_jobs"]) == ["RL (RGB+Segm.) / seed 1"] and timings["notebooks"]["05_c"]["cells"] == []
