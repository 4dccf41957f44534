"""The cell config: a TOML file read with ``tomllib`` into frozen, validated dataclasses.

Every value is checked once here; an error names the dotted key (``arms.left.model``) and
says what was received and what is valid. Unknown keys are errors too, so typos surface.
Frames: ``T_base_table`` takes table-frame points (spec) into an arm's base frame (derived
from ``planner.cell_layout.default_layout()`` when omitted, the mounts the twin builds, and
checked against it when given, unless ``custom_mount = true``); rack poses
are UR pose vectors ``[x, y, z, rx, ry, rz]`` in that arm's base frame (as taught on the
pendant; derived from the layout's rack point when omitted with the layout's mount); the
envelope is in the table frame.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from clients.config_reader import (
    Reader,
    band,
    homography_matrix,
    rigid_matrix,
    solver_statuses,
    workspace_table,
)
from clients.errors import ConfigError
from clients.poses import tool_path_to_tcp_poses
from planner.cell_layout import ArmMount, CellLayout, default_layout
from planner.workspace import PARTICLE_RANGE, Workspace

#: RTDE rate of each supported model: CB-series 125 Hz, e-Series 500 Hz.
MODEL_RATE_HZ = {"UR3": 125.0, "UR3e": 500.0}
ARM_NAMES = ("left", "right")
TWIN_LAYOUTS = ("blob", "string", "subgroups", "near_wall", "random")


@dataclass(frozen=True)
class ArmConfig:
    """One arm. ``T_base_table`` (4, 4) maps table-frame points into this arm's base frame."""

    name: str
    host: str
    model: str
    T_base_table: np.ndarray
    rack_pose: tuple[float, ...]  # () until parse_config derives it from the layout
    rack_approach_m: float
    reach_min_m: float
    reach_max_m: float

    @property
    def rate_hz(self) -> float:
        """RTDE control rate of the controller, Hz."""
        return MODEL_RATE_HZ[self.model]


@dataclass(frozen=True)
class ToolConfig:
    """T-tool geometry. ``tcp`` is the flange-to-TCP pose sent with ``setTcp``."""

    tcp: tuple[float, ...]
    crossbar_length_m: float
    height_m: float
    lift_m: float
    yaw_offset_rad: float


@dataclass(frozen=True)
class MotionConfig:
    """How paths are executed and how fast (TCP speed m/s, acceleration m/s^2)."""

    mode: str  # "movel_path" | "servol"
    speed_mps: float
    accel_mps2: float
    blend_m: float
    servo_lookahead_s: float
    servo_gain: float
    min_step_m: float


@dataclass(frozen=True)
class SafetyConfig:
    """Hard limits and our own deadlines (seconds)."""

    max_speed_mps: float
    max_accel_mps2: float
    connect_timeout_s: float
    motion_timeout_min_s: float
    motion_timeout_factor: float
    call_timeout_s: float
    watchdog_timeout_s: float
    rtde_watchdog_hz: float
    poll_period_s: float
    latch_file: str
    ik_check: bool


@dataclass(frozen=True)
class EnvelopeConfig:
    """The box every commanded TCP position must lie in (table frame, metres)."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]
    max_tilt_rad: float


@dataclass(frozen=True)
class ServiceConfig:
    """Planning service: ``url`` ``"in-process"`` runs the service inside the executor."""

    url: str
    api_key: str
    api_key_env: str
    timeout_s: float
    scene: str  # "image" | "particles"
    horizon: int
    farthest_points: int
    accept_status: tuple[str, ...]
    retries: int

    def resolved_api_key(self, environ: dict[str, str]) -> str:
        """The key itself, or the value of the ``api_key_env`` variable when that is set."""
        if self.api_key_env:
            return environ.get(self.api_key_env, "")
        return self.api_key


@dataclass(frozen=True)
class CameraConfig:
    """Camera source and its pixel-to-table homography (None: the source supplies it).

    ``background`` is an optional image file of the empty table (same size as the frames):
    perception then takes the table's colour from it instead of estimating it per frame.
    """

    source: str  # "twin" | "directory" | "opencv" | "realsense"
    path: str
    device: int
    width: int
    height: int
    H_table_pixel: np.ndarray | None
    timeout_s: float
    background: str = ""


@dataclass(frozen=True)
class TwinConfig:
    """The dry-run twin."""

    mode: str  # "kinematic" | "arms"
    particles: int
    seed: int
    layout: str


@dataclass(frozen=True)
class TaskPlannerConfig:
    """The ``[task_planner]`` table: which task planner and which models (no API keys here:
    they come from ``SHEEPDOG_LLM_API_KEY`` / ``SHEEPDOG_VLM_API_KEY`` / ``OPENAI_API_KEY``).

    Attributes:
        planner: ``"rules"`` or ``"llm"``.
        llm_url, llm_model: the LLM's OpenAI-compatible base URL and model ("" = from the
            environment, ``SHEEPDOG_LLM_URL`` / ``SHEEPDOG_LLM_MODEL``).
        vlm_url, vlm_model: the VLM's (straggler check and start choice); "" = from the
            environment, or no VLM.
        step_deadline_s: budget of all model calls of one step, seconds.
        record: JSONL file of every model exchange ("" = none).
    """

    planner: str = "rules"
    llm_url: str = ""
    llm_model: str = ""
    vlm_url: str = ""
    vlm_model: str = ""
    step_deadline_s: float = 12.0
    record: str = ""

    def options(self) -> dict[str, Any]:
        """The options of ``planner.tasks.options.task_settings_from`` (empty ones dropped)."""
        pairs = (
            ("llm_url", self.llm_url),
            ("llm_model", self.llm_model),
            ("vlm_url", self.vlm_url),
            ("vlm_model", self.vlm_model),
            ("record", self.record),
        )
        return {k: v for k, v in pairs if v} | {"step_deadline_s": self.step_deadline_s}


def _task_planner(r: Reader) -> TaskPlannerConfig:
    for secret in ("api_key", "llm_api_key", "vlm_api_key"):
        if secret in r.keys():  # noqa: SIM118 (Reader is not a dict)
            raise ConfigError(
                r.key(secret), "API keys come from the environment only (SHEEPDOG_LLM_API_KEY)"
            )
    urls = {}
    for name in ("llm_url", "vlm_url"):
        url = r.string(name, default="")
        if url and not url.startswith(("http://", "https://")):
            raise ConfigError(r.key(name), f"must be an http(s):// URL, got {url!r}")
        urls[name] = url
    cfg = TaskPlannerConfig(
        planner=r.choice("planner", ("rules", "llm"), default="rules"),
        llm_model=r.string("llm_model", default=""),
        vlm_model=r.string("vlm_model", default=""),
        step_deadline_s=r.number("step_deadline_s", 0.1, 600.0, default=12.0),
        record=r.string("record", default=""),
        **urls,
    )
    r.done()
    return cfg


@dataclass(frozen=True)
class CellConfig:
    """The whole robot cell (see ``clients/cell.example.toml``)."""

    arms: dict[str, ArmConfig]
    tool: ToolConfig
    motion: MotionConfig
    safety: SafetyConfig
    envelope: EnvelopeConfig
    service: ServiceConfig
    camera: CameraConfig
    twin: TwinConfig
    workspace: Workspace
    task_planner: TaskPlannerConfig = TaskPlannerConfig()


MOUNT_TOLERANCE_M = 0.05
MOUNT_TOLERANCE_RAD = 0.10
"""How far a calibrated ``T_base_table`` may lie from the layout's mount (calibration corrects
millimetres and a few degrees, not a different cell)."""


def mount_deviation(T_base_table: np.ndarray, mount: ArmMount) -> tuple[float, float]:
    """(base position offset in metres, rotation angle in radians) between a
    ``T_base_table`` and the layout's ``mount``."""
    D = np.asarray(T_base_table, dtype=float) @ mount.T_table_base  # identity when equal
    angle = math.acos(max(-1.0, min(1.0, (float(np.trace(D[:3, :3])) - 1) / 2)))
    return float(np.linalg.norm(D[:3, 3])), angle


def _base_transform(r: Reader, name: str, layout: CellLayout) -> np.ndarray:
    """``T_base_table``: derived from ``layout``'s mount when absent; when given, checked
    against it unless ``custom_mount = true`` (a cell built differently)."""
    mount = layout.mount(name)
    raw = r.raw("T_base_table", default=None)
    custom = r.boolean("custom_mount", default=False)
    if raw is None:
        if custom:
            raise ConfigError(r.key("T_base_table"), "is required with custom_mount = true")
        return mount.T_base_table
    T = rigid_matrix(raw, r.key("T_base_table"))
    if not custom:
        dist, angle = mount_deviation(T, mount)
        if dist > MOUNT_TOLERANCE_M or angle > MOUNT_TOLERANCE_RAD:
            raise ConfigError(
                r.key("T_base_table"),
                f"lies {dist:.3f} m / {angle:.3f} rad from planner.cell_layout's {name} mount "
                f"(base at {mount.base_xyz}); omit it to use the layout, fix the calibration, "
                "or set custom_mount = true for a cell built differently",
            )
    return T


REACH_MAX_M = 0.70
"""Default outer radius of an arm's reach annulus: the TCP's distance from joint 1's axis
(a UR3's 0.50 m flange reach plus the 0.15 m tool, rounded up). With the layout's bases turned
sideways 0.55 m above the table, table points at TCP heights 0.008-0.12 m lie 0.43-0.64 m from
that axis; the IK check (``safety.ik_check``) is the exact test."""


def _rack_pose(r: Reader) -> tuple[float, ...]:
    """The taught rack pose, or ``()`` when omitted: derived from the layout (needs the mount's
    rack point, so ``custom_mount = true`` requires it)."""
    if r.raw("rack_pose", default=None) is None:
        if r.boolean("custom_mount", default=False):
            raise ConfigError(r.key("rack_pose"), "is required with custom_mount = true")
        return ()
    return r.vector("rack_pose", 6)


def layout_rack_pose(
    T_base_table: np.ndarray, mount: ArmMount, tool: ToolConfig
) -> tuple[float, ...]:
    """The rack pose (UR pose vector, base frame) of a layout mount: the TCP ``tool.height_m``
    above the centre of the rack's top face (``mount.rack_xy``), pointing down, crossbar at
    heading 0 (as the twin stands the tool in its rack)."""
    x, y = mount.rack_xy
    pose = tool_path_to_tcp_poses(
        np.array([[x, y, 0.0]]), T_base_table, tool.height_m, tool.yaw_offset_rad
    )[0]
    return tuple(float(v) for v in pose)


def _arm(r: Reader, name: str, layout: CellLayout) -> ArmConfig:
    model = r.choice("model", tuple(MODEL_RATE_HZ))
    arm = ArmConfig(
        name=name,
        host=r.string("host"),
        model=model,
        T_base_table=_base_transform(r, name, layout),
        rack_pose=_rack_pose(r),
        rack_approach_m=r.number("rack_approach_m", 0.0, 0.3, default=0.05),
        reach_min_m=r.number("reach_min_m", 0.0, 1.0, default=0.12),
        reach_max_m=r.number("reach_max_m", 0.05, 1.5, default=REACH_MAX_M),
    )
    if arm.reach_min_m >= arm.reach_max_m:
        raise ConfigError(r.key("reach_min_m"), "must be less than reach_max_m")
    if not arm.host:
        raise ConfigError(r.key("host"), "must be a host name or IP address, got ''")
    r.done()
    return arm


def parse_config(data: dict[str, Any]) -> CellConfig:
    """Validate a parsed TOML document into a :class:`CellConfig`.

    Raises:
        ConfigError: naming the first bad key.
    """
    root = Reader(data, "")
    arms_r = root.table("arms")
    arms = {}
    for name in arms_r.keys():  # noqa: SIM118 (Reader is not a dict)
        if name not in ARM_NAMES:
            raise ConfigError(arms_r.key(name), f"arm names are {ARM_NAMES}, got {name!r}")
        arms[name] = _arm(arms_r.table(name), name, default_layout())
    if not arms:
        raise ConfigError("arms", f"needs at least one of {ARM_NAMES}")
    arms_r.done()

    t = root.table("tool")
    tool = ToolConfig(
        tcp=t.vector("tcp", 6),
        crossbar_length_m=t.number("crossbar_length_m", 0.01, 0.5),
        height_m=t.number("height_m", 0.0, 0.1),
        lift_m=t.number("lift_m", 0.005, 0.3, default=0.05),
        yaw_offset_rad=t.number("yaw_offset_rad", -math.pi, math.pi, default=0.0),
    )
    t.done()
    layout = default_layout()
    arms = {
        name: arm
        if arm.rack_pose
        else replace(arm, rack_pose=layout_rack_pose(arm.T_base_table, layout.mount(name), tool))
        for name, arm in arms.items()
    }

    s = root.table("safety")
    safety = SafetyConfig(
        max_speed_mps=s.number("max_speed_mps", 0.001, 1.0),
        max_accel_mps2=s.number("max_accel_mps2", 0.01, 5.0),
        connect_timeout_s=s.number("connect_timeout_s", 0.1, 120.0, default=10.0),
        motion_timeout_min_s=s.number("motion_timeout_min_s", 0.1, 600.0, default=5.0),
        motion_timeout_factor=s.number("motion_timeout_factor", 1.0, 20.0, default=2.0),
        call_timeout_s=s.number("call_timeout_s", 0.01, 30.0, default=1.0),
        watchdog_timeout_s=s.number("watchdog_timeout_s", 0.05, 60.0, default=2.0),
        rtde_watchdog_hz=s.number("rtde_watchdog_hz", 0.0, 100.0, default=5.0),
        poll_period_s=s.number("poll_period_s", 0.001, 1.0, default=0.01),
        latch_file=s.string("latch_file", default=""),
        ik_check=s.boolean("ik_check", default=True),
    )
    s.done()

    m = root.table("motion")
    motion = MotionConfig(
        mode=m.choice("mode", ("movel_path", "servol"), default="movel_path"),
        speed_mps=m.number("speed_mps", 0.001, safety.max_speed_mps, hint="[safety] max_speed_mps"),
        accel_mps2=m.number(
            "accel_mps2", 0.01, safety.max_accel_mps2, hint="[safety] max_accel_mps2"
        ),
        blend_m=m.number("blend_m", 0.0, 0.05, default=0.005),
        servo_lookahead_s=m.number("servo_lookahead_s", 0.03, 0.2, default=0.1),
        servo_gain=m.number("servo_gain", 100.0, 2000.0, default=300.0),
        min_step_m=m.number("min_step_m", 0.0, 0.05, default=0.001),
    )
    m.done()

    e = root.table("envelope")
    envelope = EnvelopeConfig(
        x=band(e, "x"),
        y=band(e, "y"),
        z=band(e, "z"),
        max_tilt_rad=e.number("max_tilt_rad", 0.0, 0.5, default=0.02),
    )
    e.done()
    for name in ("height_m",):
        z = getattr(tool, name)
        if not envelope.z[0] <= z <= envelope.z[1]:
            raise ConfigError(f"tool.{name}", f"{z} lies outside envelope.z {envelope.z}")

    v = root.table("service")
    service = ServiceConfig(
        url=v.string("url"),
        api_key=v.string("api_key", default=""),
        api_key_env=v.string("api_key_env", default=""),
        timeout_s=v.number("timeout_s", 0.1, 120.0, default=10.0),
        scene=v.choice("scene", ("image", "particles"), default="image"),
        horizon=int(v.number("horizon", 5, 200, default=50)),
        farthest_points=int(v.number("farthest_points", 1, 20, default=5)),
        accept_status=solver_statuses(v),
        retries=int(v.number("retries", 0, 5, default=1)),
    )
    if service.url != "in-process" and not service.url.startswith(("http://", "https://")):
        raise ConfigError(
            "service.url", f"must be http(s)://... or 'in-process', got {service.url!r}"
        )
    v.done()

    c = root.table("camera")
    H = c.raw("H_table_pixel", default=None)
    camera = CameraConfig(
        source=c.choice("source", ("twin", "directory", "opencv", "realsense")),
        path=c.string("path", default=""),
        device=int(c.number("device", 0, 64, default=0)),
        width=int(c.number("width", 16, 8192, default=640)),
        height=int(c.number("height", 16, 8192, default=480)),
        H_table_pixel=None if H is None else homography_matrix(H, "camera.H_table_pixel"),
        timeout_s=c.number("timeout_s", 0.05, 60.0, default=2.0),
        background=c.string("background", default=""),
    )
    if camera.background and not Path(camera.background).is_file():
        raise ConfigError("camera.background", f"no such image file: {camera.background!r}")
    if camera.source == "directory" and not camera.path:
        raise ConfigError("camera.path", "is required when camera.source = 'directory'")
    if camera.source != "twin" and camera.H_table_pixel is None:
        raise ConfigError("camera.H_table_pixel", f"is required for source {camera.source!r}")
    c.done()

    w = root.table("twin", optional=True)
    twin = TwinConfig(
        mode=w.choice("mode", ("kinematic", "arms"), default="kinematic"),
        # the twin's particle range and layouts (planner.workspace.PARTICLE_RANGE, twin.scenarios)
        particles=int(w.number("particles", *PARTICLE_RANGE, default=74)),
        seed=int(w.number("seed", 0, 2**31 - 1, default=0)),
        layout=w.choice("layout", TWIN_LAYOUTS, default="blob"),
    )
    w.done()

    workspace = workspace_table(root.table("workspace", optional=True))
    task_planner = _task_planner(root.table("task_planner", optional=True))
    root.done()
    return CellConfig(
        arms, tool, motion, safety, envelope, service, camera, twin, workspace, task_planner
    )


def load_config(path: str | Path) -> CellConfig:
    """Read and validate a cell config file.

    Raises:
        ConfigError: the file is missing, not TOML, or holds a bad key (named in the message).
    """
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ConfigError("<file>", f"cannot read {p}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError("<file>", f"{p} is not valid TOML: {exc}") from None
    return parse_config(data)
