"""The cell config's values: frozen dataclasses, one per TOML table, validated by
``clients.config.parse_config`` (see ``clients/cell.example.toml``; units: metres, radians,
seconds; frames as in ``clients.config``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.workspace import Workspace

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
    """How the arms move: rack and park moves as a blended ``moveL`` path at ``speed_mps`` /
    ``accel_mps2`` (TCP m/s, m/s^2; blend radius ``blend_m``, m); planned strokes streamed with
    ``servoL`` at their own times (``servo_lookahead_s`` s, ``servo_gain``); ``accel_mps2``
    also bounds a stroke's checked acceleration."""

    speed_mps: float
    accel_mps2: float
    blend_m: float
    servo_lookahead_s: float
    servo_gain: float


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
class PlanningConfig:
    """The in-process planning step: ``timeout_s`` is how long one step's planning (after
    its observation, on top of the task planner's own deadline) may take before the
    watchdog stops the arms."""

    timeout_s: float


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


@dataclass(frozen=True)
class CellConfig:
    """The whole robot cell (see ``clients/cell.example.toml``)."""

    arms: dict[str, ArmConfig]
    tool: ToolConfig
    motion: MotionConfig
    safety: SafetyConfig
    envelope: EnvelopeConfig
    planning: PlanningConfig
    camera: CameraConfig
    twin: TwinConfig
    workspace: Workspace
    task_planner: TaskPlannerConfig = TaskPlannerConfig()
