"""``Sheepdog/Herding-v0``: the twin as a ``gymnasium.Env`` for learning baselines.

A thin wrapper over :class:`twin.cell.HerdingCell` and its ``step(Herd | Push | ...)`` API.
``import twin.gym_env`` registers the id; ``gymnasium.make("twin.gym_env:Sheepdog/Herding-v0")``
imports and makes it in one call. Needs ``pip install 'sheepdog[twin]'`` (gymnasium).

Action (``Dict``): ``kind`` 0 herd / 1 push, ``arm`` 0 left / 1 right, ``waypoints`` a
``(K, 2)`` Box in [-1, 1] mapped linearly to the tool's working rectangle in the table frame:
x from the table's back edge to ``gate_entry_m`` beyond the gate, y across the table. The
arm takes its tool first (and the other arm puts its own back) when it does not hold it. A
stroke the cell refuses (outside the table, unreachable) moves nothing and only costs
``action_cost``; ``info["refused"]`` says why.

Observation (``Dict``): ``image`` the top-down camera image downscaled to ``image_shape``
(uint8 RGB); ``particles`` (500, 2) float32 particle centres (x, y) in the table frame,
metres, padded with zeros; ``status`` (500,) per slot 0 padding, 1 on the table, 2 in the
box, 3 fallen elsewhere; ``tools`` (2, 4) float32 tooltip ``(x, y, z, yaw)`` of left, right
(metres, radians in [-pi, pi)); ``holding`` (2,) 0/1 per arm.

Reward: particles newly delivered into the box by the action, minus ``action_cost``.
Terminated: no particle is left on the table. Truncated: ``max_actions`` strokes were taken.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import cv2
import gymnasium
import numpy as np
from gymnasium import spaces

from planner.errors import PlannerError
from planner.tasks.actions import ARMS, Grasp, Herd, Push, Release
from planner.workspace import PARTICLE_RANGE
from twin.cell import CellConfig, HerdingCell, Observation
from twin.errors import InvalidConfig, NotReset, TwinError

ENV_ID = "Sheepdog/Herding-v0"
MAX_PARTICLES = PARTICLE_RANGE[1]
KINDS = ("herd", "push")
POSITION_BOUND_M = 1.0
"""Half-width of the ``particles`` and ``tools`` position boxes (the table is 0.56 m wide)."""


class InvalidEnvAction(TwinError, gymnasium.error.InvalidAction):  # noqa: N818
    """An action outside the environment's action space."""


class HerdingEnv(gymnasium.Env):
    """The herding cell as a Gymnasium environment.

    Args:
        mode: the cell's mode, ``"kinematic"`` (fast) or ``"arms"``.
        particles: particle count, or ``(min, max)`` drawn per episode (within 74..500).
        layout: initial layout (``twin.scenarios.LAYOUTS``).
        waypoints: K, the waypoints of a stroke action (>= 2).
        image_shape: ``(height, width)`` of the observed image, pixels.
        max_actions: strokes per episode before truncation.
        action_cost: reward subtracted per action.
        render_mode: ``"rgb_array"`` (full-size camera image) or None.
        config: a base :class:`CellConfig` (``mode`` and ``layout`` override its fields).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        mode: str = "kinematic",
        particles: int | tuple[int, int] = (74, 140),
        layout: str = "blob",
        waypoints: int = 4,
        image_shape: tuple[int, int] = (72, 96),
        max_actions: int = 40,
        action_cost: float = 0.05,
        render_mode: str | None = None,
        config: CellConfig | None = None,
    ) -> None:
        lo, hi = (particles, particles) if isinstance(particles, int) else particles
        if not PARTICLE_RANGE[0] <= lo <= hi <= PARTICLE_RANGE[1]:
            raise InvalidConfig(f"particles must lie in {PARTICLE_RANGE}, got {particles!r}")
        if not (isinstance(waypoints, int) and waypoints >= 2):
            raise InvalidConfig(f"waypoints must be an int >= 2, got {waypoints!r}")
        if not (isinstance(max_actions, int) and max_actions >= 1):
            raise InvalidConfig(f"max_actions must be an int >= 1, got {max_actions!r}")
        if not (math.isfinite(action_cost) and action_cost >= 0):
            raise InvalidConfig(f"action_cost must be finite and >= 0, got {action_cost!r}")
        if len(image_shape) != 2 or min(image_shape) < 8:
            raise InvalidConfig(f"image_shape must be (height, width) >= 8, got {image_shape!r}")
        if render_mode not in (None, "rgb_array"):
            raise InvalidConfig(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        base = config if config is not None else CellConfig()
        self.cell = HerdingCell(replace(base, mode=mode, layout=layout))
        self.render_mode = render_mode
        self._particles = (lo, hi)
        self._image_shape = (int(image_shape[0]), int(image_shape[1]))
        self._max_actions, self._cost = max_actions, float(action_cost)
        ws, motion = self.cell.workspace, self.cell.config.motion
        self._x = (ws.table_x[0], ws.gate_x + motion.gate_entry_m)
        self._y = ws.table_y
        h, w = self._image_shape
        b = POSITION_BOUND_M
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "particles": spaces.Box(-b, b, (MAX_PARTICLES, 2), np.float32),
                "status": spaces.MultiDiscrete(np.full(MAX_PARTICLES, 4)),
                "tools": spaces.Box(
                    np.tile(np.array([-b, -b, -b, -math.pi], np.float32), (2, 1)),
                    np.tile(np.array([b, b, b, math.pi], np.float32), (2, 1)),
                    dtype=np.float32,
                ),
                "holding": spaces.MultiBinary(2),
            }
        )
        self.action_space = spaces.Dict(
            {
                "kind": spaces.Discrete(len(KINDS)),
                "arm": spaces.Discrete(len(ARMS)),
                "waypoints": spaces.Box(-1.0, 1.0, (waypoints, 2), np.float32),
            }
        )
        self._actions = 0
        self._last: Observation | None = None

    # -- Gymnasium API --------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """New episode; ``options`` as :meth:`HerdingCell.reset` (``particles``, ``layout``)."""
        super().reset(seed=seed)
        opts = dict(options or {})
        lo, hi = self._particles
        opts.setdefault("particles", int(self.np_random.integers(lo, hi + 1)))
        cell_seed = int(self.np_random.integers(0, 2**31 - 1))
        obs, info = self.cell.reset(seed=cell_seed, options=opts)
        self._actions = 0
        self._last = obs
        return self._encode(obs), {**info, "cell_seed": cell_seed}

    def step(
        self, action: dict[str, Any]
    ) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """One herd/push stroke (after taking the arm's tool if needed)."""
        if self._last is None:
            raise NotReset("call reset() before step()")
        kind, arm, path = self.decode(action)
        reward, refused, sim_s = 0.0, None, 0.0
        stroke = (Herd if kind == "herd" else Push)(arm, path)
        try:
            refused = self.cell.stroke_refusal(stroke)
        except (TwinError, PlannerError) as exc:
            refused = str(exc)
        obs = self._last
        if refused is None:
            for act in (*self._tool_changes(arm), stroke):
                obs, r, _, _, info = self.cell.step(act)
                reward += r
                sim_s += info["sim_time_s"]
        self._actions += 1
        self._last = obs
        terminated = not bool(obs.on_table.any())
        truncated = self._actions >= self._max_actions and not terminated
        info = {
            "refused": refused,
            "in_box": int(obs.in_box.sum()),
            "on_table": int(obs.on_table.sum()),
            "sim_time_s": sim_s,
            "kind": kind,
            "arm": arm,
        }
        return self._encode(obs), reward - self._cost, terminated, truncated, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The full-size top-down camera image (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        return self.cell.render()

    def close(self) -> None:
        """Close the cell's PyBullet client."""
        self.cell.close()

    # -- helpers --------------------------------------------------------------------------
    def decode(self, action: dict[str, Any]) -> tuple[str, str, np.ndarray]:
        """``(kind, arm, path)`` of an action; ``path`` (K, 2) in the table frame, metres."""
        if not self.action_space.contains(_as_action(action)):
            raise InvalidEnvAction(f"action is not in the action space: {action!r}")
        wp = np.asarray(action["waypoints"], dtype=float)
        x = self._x[0] + (wp[:, 0] + 1.0) / 2.0 * (self._x[1] - self._x[0])
        y = self._y[0] + (wp[:, 1] + 1.0) / 2.0 * (self._y[1] - self._y[0])
        return KINDS[int(action["kind"])], ARMS[int(action["arm"])], np.column_stack([x, y])

    def _tool_changes(self, arm: str) -> list[Grasp | Release]:
        assert self._last is not None
        holding = self._last.holding
        if holding[arm]:
            return []
        others = [Release(a) for a in ARMS if a != arm and holding[a]]
        return [*others, Grasp(arm)]

    def _encode(self, obs: Observation) -> dict[str, Any]:
        n = len(obs.particles)
        xy = np.zeros((MAX_PARTICLES, 2), np.float32)
        xy[:n] = np.clip(obs.particles[:, :2], -POSITION_BOUND_M, POSITION_BOUND_M)
        status = np.zeros(MAX_PARTICLES, np.int64)
        status[:n] = np.where(obs.on_table, 1, np.where(obs.in_box, 2, 3))
        tools = np.array([obs.tool_poses[a] for a in ARMS], dtype=float)
        tools[:, :3] = np.clip(tools[:, :3], -POSITION_BOUND_M, POSITION_BOUND_M)
        tools[:, 3] = (tools[:, 3] + math.pi) % (2 * math.pi) - math.pi
        image = self.cell.render()
        h, w = self._image_shape
        small = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        return {
            "image": np.ascontiguousarray(small, dtype=np.uint8),
            "particles": xy,
            "status": status,
            "tools": tools.astype(np.float32),
            "holding": np.array([obs.holding[a] for a in ARMS], dtype=np.int8),
        }


def _as_action(action: dict[str, Any]) -> dict[str, Any]:
    """The action with numpy types the space's ``contains`` accepts (ints, float32 array)."""
    try:
        return {
            "kind": np.int64(action["kind"]),
            "arm": np.int64(action["arm"]),
            "waypoints": np.asarray(action["waypoints"], dtype=np.float32),
        }
    except (KeyError, TypeError, ValueError):
        raise InvalidEnvAction(
            f"action must be a dict of kind, arm, waypoints: {action!r}"
        ) from None


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (idempotent; done on import)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="twin.gym_env:HerdingEnv")


register()
