"""Tests of the notebooks' tables (esd_lib.app.tables)."""
from __future__ import annotations

import pytest

from esd_lib.app.tables import Table


def test_markdown_has_one_row_per_row_and_escapes_pipes():
    table = Table(["room", "score", "nouns"], [["FloorPlan401", 0.93456, ["toilet", "sink"]], ["a|b", 1.0, []]])
    lines = table._repr_markdown_().splitlines()
    assert lines == ["| room | score | nouns |", "| --- | ---: | --- |",
                     "| FloorPlan401 | 0.935 | toilet, sink |", "| a\\|b | 1.000 |  |"]


def test_text_form_is_aligned():
    table = Table(["view", "n"], [["FloorPlan1/3", 12], ["F/4", 7]])
    assert repr(table).splitlines() == ["view           n", "------------  --", "FloorPlan1/3  12", "F/4            7"]


def test_a_row_of_the_wrong_length_is_refused():
    with pytest.raises(ValueError, match="rows \\[1\\]"):
        Table(["a", "b"], [[1, 2], [3]])
