"""RoomWorld: a world judged by other scores of its viewpoints."""
import numpy as np
import pytest

from esd_lib.agent.world import with_scores
from esd_lib.config import RenderSpec
from esd_lib.renders.views import views_file
from esd_lib.scoring.scored_views import reference_scores


def test_with_scores_replaces_the_score_and_what_follows_from_it(small_worlds):
    world = small_worlds[0]
    before = world.score.copy()
    refs = reference_scores(views_file(world.room_id, RenderSpec(size=16), world.cache_dir).load(), world.scores)
    judged = with_scores(world, refs)
    np.testing.assert_array_equal(judged.score, refs.score)
    assert judged.scores is refs and judged.s_max == pytest.approx(refs.score.max()) and judged.best == refs.best
    np.testing.assert_array_equal(judged.targets(), refs.targets())
    assert judged.bow.shape == world.bow.shape and (judged.bow != world.bow).any()  # the references' words
    assert judged.transitions is world.transitions and judged.room is world.room
    np.testing.assert_array_equal(world.score, before)  # the original world is unchanged
    with pytest.raises(ValueError, match="scores for the"):
        with_scores(world, small_worlds[1].scores)
