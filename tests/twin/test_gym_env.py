"""``Sheepdog/Herding-v0``: Gymnasium's own checker, a random-policy rollout, the action map."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("pybullet")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from planner.workspace import default_workspace  # noqa: E402
from twin.errors import InvalidConfig, NotReset  # noqa: E402
from twin.gym_env import ENV_ID, HerdingEnv, InvalidEnvAction  # noqa: E402

pytestmark = pytest.mark.timeout(300)


@pytest.fixture
def env():
    e = HerdingEnv(particles=74, max_actions=3, render_mode="rgb_array")
    yield e
    e.close()


def test_registered_env_passes_gymnasiums_checker():
    made = gymnasium.make(ENV_ID, particles=74, render_mode="rgb_array")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(made.unwrapped)
        gym_warnings = [str(w.message) for w in caught if "gymnasium" in w.filename]
        # the only note: the unwrapped env has no spec, so alternative render modes are not
        # tried (there is one render mode)
        assert all("alternative render modes" in m for m in gym_warnings), gym_warnings
    finally:
        made.close()


def test_a_random_policy_rollout_runs_with_rewards_from_the_delivered_counts(env):
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    n = info["particles"]
    assert int((obs["status"] > 0).sum()) == n == 74
    env.action_space.seed(11)
    in_box, steps, truncated, terminated = 0, 0, False, False
    while not (truncated or terminated):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        assert env.observation_space.contains(obs)
        # reward: the newly delivered count (from the observed status) minus the action cost
        delivered = int((obs["status"] == 2).sum())
        assert reward == pytest.approx(delivered - in_box - 0.05)
        assert delivered == info["in_box"]
        assert terminated == (int((obs["status"] == 1).sum()) == 0)
        in_box = delivered
    assert steps == 3 and truncated  # max_actions=3, and 3 random strokes do not clear 74
    assert env.render().shape == (480, 640, 3)


def test_waypoints_map_linearly_onto_the_tool_rectangle(env):
    ws = default_workspace()
    entry = env.cell.config.motion.gate_entry_m
    corners = np.array([[-1, -1], [1, 1], [0, 0], [-1, 1]], np.float32)
    kind, arm, path = env.decode({"kind": 1, "arm": 0, "waypoints": corners})
    assert (kind, arm) == ("push", "left")
    x0, x1 = ws.table_x[0], ws.gate_x + entry
    want = [[x0, ws.table_y[0]], [x1, ws.table_y[1]], [(x0 + x1) / 2, 0.0], [x0, ws.table_y[1]]]
    assert path == pytest.approx(np.array(want))


def test_a_refused_stroke_moves_nothing_and_costs_the_action(env):
    env.reset(seed=0)
    before = env.cell.observe().particles.copy()
    # x beyond the gate, y near the table edge: outside the gate opening, so refused
    wp = np.array([[1, 1], [1, 0.9], [1, 0.8], [1, 0.7]], np.float32)
    obs, reward, terminated, truncated, info = env.step({"kind": 0, "arm": 1, "waypoints": wp})
    assert info["refused"] and "leaves the table" in info["refused"]
    assert reward == pytest.approx(-0.05) and not terminated and not truncated
    assert np.array_equal(env.cell.observe().particles, before)
    assert obs["holding"].tolist() == [0, 0]  # no tool was taken for a refused stroke


def test_bad_actions_and_settings_are_refused_clearly(env):
    with pytest.raises(NotReset):
        env.step(env.action_space.sample())
    env.reset(seed=0)
    for bad in (
        {"kind": 2, "arm": 0, "waypoints": np.zeros((4, 2), np.float32)},
        {"kind": 0, "arm": 0, "waypoints": np.full((4, 2), 2.0, np.float32)},
        {"kind": 0, "arm": 0, "waypoints": np.zeros((3, 2), np.float32)},
        {"kind": 0, "waypoints": np.zeros((4, 2), np.float32)},
        "herd",
    ):
        with pytest.raises(InvalidEnvAction):
            env.step(bad)
    bad_settings: list[dict[str, Any]] = [
        {"particles": 10},
        {"waypoints": 1},
        {"max_actions": 0},
        {"action_cost": -1},
    ]
    for kwargs in bad_settings:
        with pytest.raises(InvalidConfig):
            HerdingEnv(**kwargs)
