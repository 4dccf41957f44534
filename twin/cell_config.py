"""The values of one cell: its configuration (``CellConfig``), an observation and a
recorded frame (moved from ``twin.cell``, which re-exports them)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.cell_layout import CellLayout, default_layout
from planner.workspace import PARTICLE_RANGE, Workspace, default_workspace
from twin import world
from twin.camera import RENDERERS, CameraSpec
from twin.camera_effects import CAMERA_PRESETS
from twin.errors import InvalidConfig
from twin.kinds import particle_kind
from twin.motion import MotionSettings
from twin.physics import PhysicsSettings
from twin.scenarios import LAYOUTS

MODES = ("kinematic", "arms")


@dataclass(frozen=True)
class CellConfig:
    """Everything that defines one cell.

    Attributes:
        workspace: geometry (must be the geometry ``urdf/`` models).
        mode: ``"kinematic"`` or ``"arms"``.
        physics: solver and material settings.
        camera: the top-down camera's intrinsics and mounting.
        motion: heights and clearances of a stroke.
        render_observations: put an RGB image in every ``Observation``.
        renderer: ``"raster"`` (``twin.raster``, fast) or ``"tiny"`` (PyBullet's
            TinyRenderer, the reference).
        particles: default particle count for ``reset``.
        layout: default layout for ``reset``.
        reset_settle_s: physics time the particles settle for in ``reset``.
        camera_preset: ``"ideal"`` or ``"realistic"`` (``twin.camera_effects``); a realistic
            camera is drawn per ``reset`` from the seed, noise per frame.
        particle_kind: ``"candy"``, ``"pale"`` or ``"dark"`` (``twin.kinds``).
        cell_layout: arm mounts, racks and park points (``planner.cell_layout``).
    """

    workspace: Workspace = field(default_factory=default_workspace)
    mode: str = "kinematic"
    physics: PhysicsSettings = field(default_factory=PhysicsSettings)
    camera: CameraSpec = field(default_factory=CameraSpec)
    motion: MotionSettings = field(default_factory=MotionSettings)
    render_observations: bool = False
    renderer: str = "raster"
    particles: int = 140
    layout: str = "blob"
    reset_settle_s: float = 0.25
    camera_preset: str = "ideal"
    particle_kind: str = "candy"
    cell_layout: CellLayout = field(default_factory=default_layout)

    def __post_init__(self) -> None:
        if self.camera_preset not in CAMERA_PRESETS:
            raise InvalidConfig(
                f"camera_preset must be one of {CAMERA_PRESETS}, got {self.camera_preset!r}"
            )
        particle_kind(self.particle_kind)
        if self.mode not in MODES:
            raise InvalidConfig(f"mode must be one of {MODES}, got {self.mode!r}")
        world.check_geometry(self.workspace)
        if self.renderer not in RENDERERS:
            raise InvalidConfig(f"renderer must be one of {RENDERERS}, got {self.renderer!r}")
        _check_count(self.particles, InvalidConfig)
        if self.layout not in LAYOUTS:
            raise InvalidConfig(f"layout must be one of {LAYOUTS}, got {self.layout!r}")
        if not 0 <= self.reset_settle_s <= 5:
            raise InvalidConfig(f"reset_settle_s must be in [0, 5] s, got {self.reset_settle_s}")


def _check_count(n: object, exc: type[Exception]) -> None:
    lo, hi = PARTICLE_RANGE
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not lo <= n <= hi:
        raise exc(f"particle count must be an int in {lo}..{hi}, got {n!r}")


@dataclass(frozen=True)
class Observation:
    """True state (and optionally the camera image) after ``reset`` or ``step``.

    Attributes:
        particles: (n, 3) particle centres, table frame, metres.
        in_box: (n,) delivered: inside the box footprint and below the table top.
        on_table: (n,) resting over the table top (neither delivered nor fallen off).
        sim_time_s: physics time since ``reset``.
        holding: {arm: whether it holds its tool}.
        tool_poses: {arm: (4,) tooltip ``(x, y, z, yaw)``, table frame}.
        image: (480, 640, 3) uint8 RGB top-down image, or None.
    """

    particles: np.ndarray
    in_box: np.ndarray
    on_table: np.ndarray
    sim_time_s: float
    holding: dict[str, bool]
    tool_poses: dict[str, np.ndarray]
    image: np.ndarray | None = None


@dataclass(frozen=True)
class CellFrame:
    """One frame recorded while an action ran (:meth:`HerdingCell.record_frames`).

    Attributes:
        sim_time_s: physics time since ``reset``.
        image: (h, w, 3) uint8 RGB top-down camera image.
        tool_poses: {arm: (4,) tooltip ``(x, y, z, yaw)``, table frame}.
        joints: {arm: (6,) UR3 joint angles, rad} in ``arms`` mode, else empty.
    """

    sim_time_s: float
    image: np.ndarray
    tool_poses: dict[str, np.ndarray]
    joints: dict[str, np.ndarray]
