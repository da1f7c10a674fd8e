"""Room-clustered standard errors and paired intervals."""
import numpy as np
import pytest

from esd_lib.evaluation.statistics import clustered_se, paired_difference, verdict


def test_singleton_clusters_give_the_usual_standard_error():
    x = np.random.default_rng(0).normal(size=50)
    assert clustered_se(x, np.arange(50)) == pytest.approx(x.std(ddof=1) / np.sqrt(50))


def test_clustered_se_matches_the_cr1_formula_and_exceeds_the_naive_one_when_rooms_differ():
    rng = np.random.default_rng(1)
    rooms = np.repeat(np.arange(5), 40)
    x = rng.normal(size=5)[rooms] + 0.1 * rng.normal(size=200)  # a strong room effect
    sums = np.array([(x[rooms == g] - x.mean()).sum() for g in range(5)])
    assert clustered_se(x, rooms) == pytest.approx(np.sqrt(5 / 4 * (sums ** 2).sum()) / 200)
    assert clustered_se(x, rooms) > 3 * x.std(ddof=1) / np.sqrt(200)
    assert np.isnan(clustered_se(x, np.zeros(200)))
    with pytest.raises(ValueError, match="one length"):
        clustered_se(x, rooms[:10])


def test_paired_verdicts():
    rng = np.random.default_rng(2)
    rooms = np.repeat(np.arange(8), 30)
    b = rng.uniform(size=240)
    clearly = paired_difference(b + 0.1 + 0.01 * rng.normal(size=240), b, rooms, "A", "B")
    assert clearly.verdict == "holds" and clearly.low > 0 and clearly.diff == pytest.approx(0.1, abs=0.01)
    noise = paired_difference(b + 0.05 * rng.normal(size=240), b, rooms)
    assert noise.verdict == "tie" and noise.low < 0 < noise.high
    assert paired_difference(b - 0.1, b, rooms).verdict == "broken"
    assert "A over B" in str(clearly) and clearly.rooms == 8 and clearly.starts == 240
    assert verdict(0.01, 0.02) == "holds" and verdict(-0.01, 0.02) == "tie" and verdict(-0.02, -0.01) == "broken"
    with pytest.raises(ValueError, match="same starts"):
        paired_difference(b, b[:10], rooms)
