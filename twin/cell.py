"""``HerdingCell``: the Gymnasium-style digital twin of the dual-UR3 herding cell.

One instance owns one headless PyBullet client (``p.DIRECT``) and one
``numpy.random.Generator``; nothing is global. ``reset`` rebuilds the world from ``urdf/``
with a seeded layout, ``step`` executes one of the planner's action values
(``planner.tasks.actions``): ``Grasp``, ``Herd``, ``Push``, ``Check``, ``Release``. Every
action is validated completely before anything moves, so bad input raises a
``twin.errors.TwinError`` and leaves the world unchanged.

Modes: ``"kinematic"`` drives each tool body directly (a force-limited constraint, for batch
runs); ``"arms"`` moves the tool held by a UR3 through analytic IK (``twin.arms``). Both use the
same strokes (``twin.motion.stroke``).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from planner.calibration import CameraCalibration
from planner.stroke.value import Stroke
from planner.tasks.actions import ARMS, Check, Grasp, Herd, Push, Release
from planner.workspace import Workspace
from twin import world
from twin.arms import ArmRig, arm_pixels_over_work_area
from twin.camera import TopDownCamera
from twin.camera_effects import CameraEffects, apply_effects, draw_effects
from twin.cell_config import MODES, CellConfig, CellFrame, Observation, _check_count
from twin.cell_strokes import CellStrokes
from twin.dormancy import Dormancy
from twin.errors import (
    InvalidConfig,
    InvalidOption,
    NotReset,
    UnknownAction,
    UnknownArm,
)
from twin.kinds import particle_kind
from twin.scenarios import LAYOUTS, make_layout
from twin.tools import KinematicRig

log = logging.getLogger(__name__)

__all__ = ["MODES", "CellConfig", "CellFrame", "HerdingCell", "Observation"]


class HerdingCell(CellStrokes):
    """The twin. Use as a context manager or call ``close()``.

    Args:
        config: the cell's configuration.
    """

    def __init__(self, config: CellConfig | None = None):
        self.config = config if config is not None else CellConfig()
        if not isinstance(self.config, CellConfig):
            raise InvalidConfig(f"config must be a CellConfig, got {type(config).__name__}")
        self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._rng = np.random.default_rng()
        self.camera = TopDownCamera(
            self.config.camera, self.config.workspace.particle_radius_m, self.config.renderer
        )
        self._world: world.World | None = None
        self._rig: Any = None
        self._dormancy: Dormancy | None = None
        self._steps = 0
        self._closed = False
        self._frame_every_s: float | None = None  # record_frames: off by default
        self._frames: list[CellFrame] = []
        self._next_frame_s = 0.0
        self.effects = CameraEffects()
        self._camera_seed: list[int] = [0]
        self._frame_count = 0
        self._fences: set[str] = set()

    # -- properties -----------------------------------------------------------------------
    @property
    def workspace(self) -> Workspace:
        """The cell geometry (table frame, metres)."""
        return self.config.workspace

    @property
    def client_id(self) -> int:
        """This cell's PyBullet physics client id."""
        return self._client._client

    @property
    def client(self) -> bullet_client.BulletClient:
        """This cell's PyBullet client (for tests and tools; do not share between cells)."""
        return self._client

    @property
    def link_touches(self) -> int:
        """Distinct particles an arm's link (not a tool) has touched since ``reset`` (always 0
        in ``kinematic`` mode, which has no arms)."""
        self._check_ready()
        assert self._rig is not None
        return len(set().union(*self._rig.link_touches.values()))

    @property
    def sim_time_s(self) -> float:
        """Physics time since the last ``reset``, seconds."""
        return self._steps * self.config.physics.time_step_s

    # -- Gymnasium API --------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Rebuild the world with a new layout.

        Args:
            seed: seeds this cell's generator (None keeps the current stream).
            options: ``{"particles": n in planner.workspace.PARTICLE_RANGE (74..1000),
                "layout": one of twin.scenarios.LAYOUTS}``.

        Returns:
            (observation, info) with info ``{"particles", "layout", "seed"}``.
        """
        self._check_open()
        opts = dict(options or {})
        unknown = set(opts) - {"particles", "layout"}
        if unknown:
            raise InvalidOption(
                f"unknown reset options {sorted(unknown)}; valid: particles, layout"
            )
        n = opts.get("particles", self.config.particles)
        _check_count(n, InvalidOption)
        layout = opts.get("layout", self.config.layout)
        if layout not in LAYOUTS:
            raise InvalidOption(f"layout must be one of {LAYOUTS}, got {layout!r}")
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
                raise InvalidOption(f"seed must be a non-negative int or None, got {seed!r}")
            self._rng = np.random.default_rng(int(seed))
        cfg, c = self.config, self._client
        centres = make_layout(self._rng, int(n), layout, cfg.workspace)
        c.resetSimulation()
        world.configure(c, cfg.physics)
        kind = particle_kind(cfg.particle_kind)
        table, gate, box, racks = world.build_static(
            c, cfg.workspace, cfg.physics, kind, cfg.cell_layout
        )
        tools, com = world.load_tools(c, cfg.physics, table, racks, cfg.cell_layout)
        particles = world.load_particles(c, self._rng, centres, cfg.workspace, cfg.physics, kind)
        if seed is not None:  # the camera's own stream: the physics' draws stay as they were
            self._camera_seed = [int(seed), 17]
            self.effects = draw_effects(cfg.camera_preset, np.random.default_rng(self._camera_seed))
            self._frame_count = 0
        self._world = world.World(table, gate, box, racks, tools, particles, com)
        if cfg.mode == "kinematic":
            self._rig = KinematicRig(c, self._world, cfg, self._step_physics)
        else:
            self._rig = ArmRig(
                c,
                self._world,
                cfg,
                self._step_physics,
                idle=self._advance_clock,
                recording=lambda: self._frame_every_s is not None,
            )
        for _ in range(int(round(cfg.reset_settle_s / cfg.physics.time_step_s))):
            c.stepSimulation()
        self._dormancy = None
        if cfg.physics.dormancy:
            movers: list[tuple[int, tuple[int, ...]]] = [(t, (-1,)) for t in tools.values()]
            for rid in getattr(self._rig, "robots", {}).values():
                movers.append((rid, tuple(range(-1, c.getNumJoints(rid)))))
            self._dormancy = Dormancy(c, particles, movers, cfg.workspace, cfg.physics)
            self._dormancy.update()
            if isinstance(self._rig, ArmRig):
                self._rig.frozen = self._dormancy.frozen
        self._steps = 0
        self._delivered = 0
        self._fences = set()  # arms whose tool stands as a fence (planner.fence)
        self._frames, self._next_frame_s = [], 0.0
        info = {"particles": int(n), "layout": layout, "seed": seed}
        return self._observe(), info

    def step(self, action: object) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """Execute one action; returns (obs, reward, terminated, truncated, info).

        reward: particles newly delivered into the box by this action. terminated: no
        particle is left on the table. info: ``sim_time_s`` (physics time this action took),
        ``action``, ``in_box`` (count), ``tool_lag_m`` (largest tooltip tracking error).
        """
        self._check_ready()
        rig = self._rig
        assert rig is not None  # _check_ready
        t0 = self._steps
        lag = 0.0
        if isinstance(action, Grasp | Release | Check):
            self._fences.clear()
            self._lift_all()
        if isinstance(action, Grasp | Release):
            arm = self._arm(action.arm)
            rig.grasp(arm) if isinstance(action, Grasp) else rig.release(arm)
        elif isinstance(action, Herd | Push | Stroke):
            lag = self._stroke(action)
        elif isinstance(action, Check):
            pass
        else:
            raise UnknownAction(
                "action must be Grasp, Herd, Push, Check, Release or a planner Stroke, got "
                f"{type(action).__name__}"
            )
        obs = self._observe()
        delivered = int(obs.in_box.sum())
        reward = float(delivered - self._delivered)
        self._delivered = delivered
        terminated = not bool(obs.on_table.any())
        info = {
            "sim_time_s": (self._steps - t0) * self.config.physics.time_step_s,
            "action": getattr(action, "name", type(action).__name__),
            "in_box": delivered,
            "tool_lag_m": lag,
        }
        return obs, reward, terminated, False, info

    def record_frames(self, every_s: float | None) -> None:
        """Record a camera frame every ``every_s`` of physics time while actions run (the
        motion of the tool and arms, for videos); None turns it off (the default). Frames
        wait in the cell until :meth:`take_frames`; ``reset`` drops them.

        Raises:
            InvalidOption: ``every_s`` is not a positive finite number or None.
        """
        if every_s is not None and not (
            isinstance(every_s, int | float)
            and not isinstance(every_s, bool)
            and np.isfinite(every_s)
            and every_s > 0
        ):
            raise InvalidOption(
                f"every_s must be a positive number of seconds or None, got {every_s!r}"
            )
        self._frame_every_s = None if every_s is None else float(every_s)
        self._next_frame_s = self.sim_time_s

    def take_frames(self) -> list[CellFrame]:
        """The frames recorded since the last call, oldest first."""
        frames, self._frames = self._frames, []
        return frames

    @property
    def calibration(self) -> CameraCalibration:
        """What a calibrated camera tells the loop: homography, intrinsics, distortion."""
        return CameraCalibration(
            self.camera.H_table_pixel, self.camera.spec.K, self.effects.distortion
        )

    def _frame(self) -> np.ndarray:
        """The rendered frame through this episode's camera effects (noise per frame)."""
        image = self.camera.render(self._client)
        if self.effects.is_ideal:
            return image
        self._frame_count += 1
        rng = np.random.default_rng([*self._camera_seed, self._frame_count])
        return apply_effects(image, self.effects, self.camera.spec.K, rng)

    def arm_pixels_in_view(self) -> int:
        """Pixels of the camera image in which an arm's link hides the table or the box now
        (0 in ``kinematic`` mode). ``arms`` mode moves the arms out of the view after every
        motion (beside the table or over the racks), and an observation with an image first
        moves any arm that may still hide something (``ArmRig.clear_view``), so no image the
        loop perceives or checks hides a candy."""
        self._check_ready()
        if self.config.mode != "arms":
            return 0
        return arm_pixels_over_work_area(
            self._client, self.camera, self._rig.robots, self.config.workspace
        )

    def render(self) -> np.ndarray:
        """The top-down camera image (height, width, 3) uint8 RGB."""
        self._check_ready()
        return self._frame()

    def observe(self, render: bool | None = None) -> Observation:
        """The current observation without acting (image if ``render`` or the config says)."""
        self._check_ready()
        return self._observe(render)

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if not self._closed:
            self._closed = True
            self._client.disconnect()

    def __enter__(self) -> HerdingCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise NotReset("the cell is closed")

    def _check_ready(self) -> None:
        self._check_open()
        if self._world is None:
            raise NotReset("call reset() before step()/render()/observe()")

    @staticmethod
    def _arm(arm: object) -> str:
        if arm not in ARMS:
            raise UnknownArm(f"arm must be one of {ARMS}, got {arm!r}")
        return str(arm)

    def _step_physics(self, n: int = 1) -> None:
        dormancy = self._dormancy
        step = self._client.stepSimulation
        for _ in range(n):
            step()
            if dormancy is not None:
                dormancy.tick()
        self._advance_clock(n)

    def _advance_clock(self, n: int = 1) -> None:
        """Count ``n`` physics steps of time (stepped, or skipped by the arms while nothing
        on the table can move: ``ArmRig._play``) and record a due motion frame."""
        self._steps += n
        if self._frame_every_s is not None and self.sim_time_s >= self._next_frame_s:
            self._next_frame_s = self.sim_time_s + self._frame_every_s
            rig = self._rig
            self._frames.append(
                CellFrame(
                    self.sim_time_s,
                    self.camera.render(self._client),
                    {arm: np.array(rig.pose(arm)) for arm in ARMS},
                    {arm: np.array(q) for arm, q in getattr(rig, "q", {}).items()},
                )
            )

    def _settle(self) -> None:
        """Step until the particles are at rest (or ``settle_max_s``): every check, the
        fastest particle is slower than ``settle_speed_mps``; with
        ``settle_on_displacement`` its speed is its displacement since the last check over
        the time between (solver jitter of candies pressed by a lowered tool does not count),
        else its velocity. Frozen (dormant) particles are at rest and not read."""
        ph = self.config.physics
        assert self._world is not None
        every = max(1, int(round(ph.settle_check_s / ph.time_step_s)))
        limit = int(round(ph.settle_max_s / ph.time_step_s))
        done = 0
        all_ids = self._world.particles
        before = world.particle_positions(self._client, all_ids)
        while done < limit:
            self._step_physics(every)
            done += every
            awake = slice(None) if self._dormancy is None else self._dormancy.awake
            ids = all_ids[awake]
            if ph.settle_on_displacement:
                now = world.particle_positions(self._client, ids)
                moved = np.linalg.norm(now - before[awake], axis=1)
                before[awake] = now
                speed = float(moved.max(initial=0.0)) / (every * ph.time_step_s)
            else:
                speed = world.particle_max_speed(self._client, ids)
            if speed < ph.settle_speed_mps:
                break

    def _observe(self, render: bool | None = None) -> Observation:
        assert self._world is not None and self._rig is not None
        ws = self.config.workspace
        want = self.config.render_observations if render is None else render
        if want and isinstance(self._rig, ArmRig):
            self._rig.clear_view()  # no image with an arm over the table (issue 16)
        pos = world.particle_positions(self._client, self._world.particles)
        in_box = ws.in_box(pos[:, :2]) & (pos[:, 2] < 0.0)
        on_table = ws.on_table(pos[:, :2]) & (pos[:, 2] > 0.0) & ~in_box
        return Observation(
            particles=pos,
            in_box=in_box,
            on_table=on_table,
            sim_time_s=self.sim_time_s,
            holding={arm: self._rig.holding[arm] for arm in ARMS},
            tool_poses={arm: self._rig.pose(arm) for arm in ARMS},
            image=self._frame() if want else None,
        )
