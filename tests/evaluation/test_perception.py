"""Choosing a score reading from its band figures (on train rooms)."""
from esd_lib.config import ScoreConfig
from esd_lib.evaluation.perception import candidate_readings, choose_reading


def _fig(grounded, rooms, band=50.0):
    return {"band_grounded_fraction": grounded, "rooms_with_band_above_median": rooms, "band_size": band}


def test_the_default_stands_unless_it_grounds_one_more_band_view_per_room():
    figures = {"default": _fig(0.97, 8), "lam=2": _fig(0.985, 8), "lam=0": _fig(1.0, 6)}
    assert choose_reading(figures) == "default"  # lam=2 gains less than 1/50; lam=0 is not rich
    figures["lam=3"] = _fig(0.995, 8)
    assert choose_reading(figures) == "lam=3"
    small_band = {"default": _fig(0.958, 8, band=3.6), "structural=openings": _fig(0.971, 8, band=4.4)}
    assert choose_reading(small_band) == "default"  # 0.013 is a tenth of a view per room here


def test_a_default_that_is_not_rich_is_replaced_by_the_simplest_rich_reading():
    readings = candidate_readings(ScoreConfig())
    figures = {n: _fig(1.0, 0, band=5.0) for n in readings}
    figures["lam=5"] = _fig(0.958, 8, band=3.6)
    figures["max(n, m), words, lam=5"] = _fig(0.958, 8, band=3.9)  # as grounded, three settings changed
    assert choose_reading(figures, readings) == "lam=5"
