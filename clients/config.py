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
from dataclasses import replace
from pathlib import Path
from typing import Any

from clients.config_arms import (
    MOUNT_TOLERANCE_M,
    MOUNT_TOLERANCE_RAD,
    REACH_MAX_M,
    arm_config,
    layout_rack_pose,
    mount_deviation,
)
from clients.config_reader import (
    Reader,
    band,
    homography_matrix,
    workspace_table,
)
from clients.config_values import (
    ARM_NAMES,
    MODEL_RATE_HZ,
    TWIN_LAYOUTS,
    ArmConfig,
    CameraConfig,
    CellConfig,
    EnvelopeConfig,
    MotionConfig,
    PlanningConfig,
    SafetyConfig,
    TaskPlannerConfig,
    ToolConfig,
    TwinConfig,
)
from clients.errors import ConfigError
from planner.cell_layout import default_layout
from planner.workspace import PARTICLE_RANGE

__all__ = [
    "ARM_NAMES",
    "MODEL_RATE_HZ",
    "MOUNT_TOLERANCE_M",
    "MOUNT_TOLERANCE_RAD",
    "REACH_MAX_M",
    "TWIN_LAYOUTS",
    "ArmConfig",
    "CameraConfig",
    "CellConfig",
    "EnvelopeConfig",
    "MotionConfig",
    "SafetyConfig",
    "PlanningConfig",
    "TaskPlannerConfig",
    "ToolConfig",
    "TwinConfig",
    "layout_rack_pose",
    "load_config",
    "mount_deviation",
    "parse_config",
]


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
        arms[name] = arm_config(arms_r.table(name), name, default_layout())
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
        speed_mps=m.number("speed_mps", 0.001, safety.max_speed_mps, hint="[safety] max_speed_mps"),
        accel_mps2=m.number(
            "accel_mps2", 0.01, safety.max_accel_mps2, hint="[safety] max_accel_mps2"
        ),
        blend_m=m.number("blend_m", 0.0, 0.05, default=0.005),
        servo_lookahead_s=m.number("servo_lookahead_s", 0.03, 0.2, default=0.1),
        servo_gain=m.number("servo_gain", 100.0, 2000.0, default=300.0),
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

    if "service" in set(root.keys()):  # the old HTTP-planning section
        raise ConfigError(
            "service",
            "is no longer read: `sheepdog robot` plans in-process, in the same loop as the "
            "twin (docs/loop.md); remove [service] and set the step's time budget in "
            "[planning] timeout_s",
        )
    v = root.table("planning", optional=True)
    planning = PlanningConfig(timeout_s=v.number("timeout_s", 0.1, 120.0, default=10.0))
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
        mode=w.choice("mode", ("kinematic", "arms"), default="arms"),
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
        arms, tool, motion, safety, envelope, planning, camera, twin, workspace, task_planner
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
