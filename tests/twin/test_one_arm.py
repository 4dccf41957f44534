"""A one-arm run (arms.only) in the twin's arms mode never uses the other arm, and a bad
arms.* param stops the episode before it starts with a clear error."""

from __future__ import annotations

import pytest

from planner.errors import InvalidInput
from twin.episode import EpisodeConfig
from twin.rollout import EpisodeRunner, run_episode


def test_a_right_arm_run_never_moves_the_left_arm():
    row = run_episode(4, "herd", 74, {"mode": "arms", "max_actions": 4, "arms.only": "right"})
    arms = {a["arm"] for a in row["action_trace"]}
    assert row["action_trace"] and arms <= {"right", None} and "right" in arms
    assert all(not a.get("fence") for a in row["action_trace"])


@pytest.mark.parametrize("bad", [{"arms.only": "up"}, {"arms.fence": "sometimes"}])
def test_bad_arm_params_are_refused_before_the_episode(bad):
    with pytest.raises(InvalidInput, match="arms"):
        EpisodeRunner(EpisodeConfig(seed=0, particles=74, params=bad))
