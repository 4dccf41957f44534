"""The closed loop in the twin: ``planner.loop.Loop`` over a ``HerdingCell``.

Builds the episode's cell, MPC refiner, strategy and task planner, perceives each image (or
the true state with ``ground_truth``), runs the one loop (observe -> perceive -> decide ->
plan stroke -> execute -> record; ``planner.loop``) with the twin as its executor
(``twin.executor.TwinExecutor``, kinematic or arms) and computes the report row. It ends when
the task planner is done (a check found the table empty and the tool is back) or a budget
(actions, sim time) is spent.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planner.camera_scene import perceive, perceive_image
from planner.errors import InvalidInput
from planner.loop import Loop, LoopObservation, LoopSettings, Perceived
from planner.loop.arm_options import ArmOptions, arm_usage
from planner.loop.loop import MAX_REFUSALS
from planner.loop.records import ActionRecord, ObservationRecord
from planner.loop.setup import (
    MPC_DEADLINE_S,
    TREE_THRESHOLD,
    WALL_CLEARANCE_M,
    make_planning,
    with_rule_params,
)
from planner.stroke.value import StrokeSettings
from planner.table_tracker import TableTracker
from planner.tasks.factory import make_task_session
from planner.tasks.options import split_task_options, task_settings_from
from planner.tasks.session import TaskSession
from twin.cell import CellConfig, CellFrame, HerdingCell
from twin.episode import EpisodeConfig, report_row
from twin.executor import TwinExecutor
from twin.physics import PhysicsSettings
from twin.scenarios import LAYOUTS

PHYSICS_PARAM_PREFIX = "physics."
"""Episode params named ``physics.<field>`` set that field of the twin's ``PhysicsSettings``
(e.g. ``sheepdog eval --param physics.dormancy=false``, the settings before dormancy)."""

STROKE_PARAM_PREFIX = "stroke."
"""Episode params named ``stroke.<field>`` set that field of the loop's ``StrokeSettings``
(e.g. ``sheepdog eval --param stroke.run_on_m=0,0.03``)."""

__all__ = [
    "MAX_REFUSALS",
    "MPC_DEADLINE_S",
    "TREE_THRESHOLD",
    "WALL_CLEARANCE_M",
    "EpisodeResult",
    "EpisodeRunner",
    "choose_layout",
    "run_episode",
    "with_rule_params",
]


@dataclass(frozen=True)
class EpisodeResult:
    """Everything one episode produced: the report row and the records behind it."""

    row: dict[str, Any]
    observations: tuple[ObservationRecord, ...]
    actions: tuple[ActionRecord, ...]
    gate: np.ndarray
    H_table_pixel: np.ndarray
    motion_frames: tuple[CellFrame, ...] = ()
    """Frames (half-size images) recorded while actions ran (``record_frames``)."""


MOTION_FRAME_S = 1.5
"""Physics time between motion frames of the video (a few per stroke)."""


def _half(frame: CellFrame) -> CellFrame:
    import cv2

    h, w = frame.image.shape[:2]
    small = cv2.resize(frame.image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    return replace(frame, image=small)


def choose_layout(seed: int, layout: str | None) -> str:
    """The scenario layout: the given one, else one drawn from the seed."""
    if layout is not None:
        return layout
    return LAYOUTS[int(np.random.default_rng([seed, 7]).integers(len(LAYOUTS)))]


class EpisodeRunner:
    """Runs one episode; owns the twin, the refiner and the strategy for its duration."""

    def __init__(
        self,
        config: EpisodeConfig,
        cell_config: CellConfig | None = None,
        stroke_settings: StrokeSettings | None = None,
    ) -> None:
        self.config = config
        self.layout = choose_layout(config.seed, config.layout)
        base = cell_config or CellConfig()
        physics = {
            k[len(PHYSICS_PARAM_PREFIX) :]: v
            for k, v in config.params.items()
            if k.startswith(PHYSICS_PARAM_PREFIX)
        }
        unknown = sorted(set(physics) - set(PhysicsSettings.__dataclass_fields__))
        if unknown:
            raise InvalidInput(f"unknown physics settings {unknown}")
        self.cell_config = replace(
            base,
            mode=config.mode,
            camera_preset=config.camera,
            particle_kind=config.particle_kind,
            physics=base.physics.with_changes(**physics) if physics else base.physics,
        )
        self.stroke_settings = stroke_settings
        ws = self.cell_config.workspace
        planning = make_planning(
            ws,
            seed=config.seed,
            strategy=config.strategy,
            planner=config.planner,
            farthest_points=config.farthest_points,
            params=config.params,
            task_settings=config.task_settings,
        )
        self.planning = planning
        self.tree, self.refiner, self.strategy = planning.tree, planning.refiner, planning.strategy
        self.task_settings, self.task_planner = planning.task_settings, planning.task_planner
        self.table = TableTracker()  # the table's colour model, kept from frame to frame

    def stroke_settings_for(self) -> StrokeSettings:
        """The stroke settings the loop plans with: the given ones, else the cell's motion
        settings at its physics tool and lowering speeds (the same for every executor)."""
        if self.stroke_settings is not None:
            return self.stroke_settings
        c = self.cell_config
        base = replace(
            c.motion,
            tool_speed_mps=c.physics.tool_speed_mps,
            lower_speed_mps=c.physics.lower_speed_mps,
        )
        changes = {
            k[len(STROKE_PARAM_PREFIX) :]: v
            for k, v in self.config.params.items()
            if k.startswith(STROKE_PARAM_PREFIX)
        }
        unknown = sorted(set(changes) - set(StrokeSettings.__dataclass_fields__))
        if unknown:
            raise InvalidInput(f"unknown stroke settings {unknown}")
        return replace(base, **changes)

    def see(self, obs: LoopObservation) -> Perceived:
        """Perceive one observation: the image, or the true centres with ``ground_truth``."""
        ws = self.cell_config.workspace
        if self.config.ground_truth or obs.image is None or obs.H_table_pixel is None:
            centres = np.zeros((0, 2)) if obs.true_centres is None else obs.true_centres
            return perceive(centres, ws, self.config.harmonics)
        calibration = obs.H_table_pixel if obs.calibration is None else obs.calibration
        return perceive_image(obs.image, calibration, ws, self.config.harmonics, tracker=self.table)

    def session(self, H_table_pixel: np.ndarray | None) -> TaskSession:
        """The episode's task session: the planner (rules or LLM), the vision check (image
        processing, plus the VLM when configured) and the recorder of every exchange."""
        return make_task_session(
            self.config.planner,
            self.task_settings,
            H_table_pixel=H_table_pixel,
            workspace=self.cell_config.workspace,
        )

    def loop(self, executor: Any, session: TaskSession) -> Loop:
        """The one loop over ``executor`` with this episode's planner, strategy and budget."""
        cfg = self.config

        def count(obs: LoopObservation, seen: Perceived) -> int:
            """``check()``: particles left on the table, by the vision check on the image (its
            sensitive pass and optional VLM), or the true count with ``ground_truth``."""
            if cfg.ground_truth or obs.image is None:
                return int(seen.centres.shape[0])
            return int(session.check(obs.image, obs.H_table_pixel, obs.calibration).on_table)

        settings = LoopSettings(
            max_actions=cfg.max_actions,
            max_time_s=cfg.max_sim_time_s,
            clearance_m=WALL_CLEARANCE_M,
            record_frames=cfg.record_frames,
            arm_options=ArmOptions.from_params(cfg.params),
        )
        return Loop(
            executor,
            self.cell_config.workspace,
            session,
            self.strategy,
            self.see,
            count,
            settings,
        )

    def run(self, progress: Callable[[int, int], None] | None = None) -> EpisodeResult:
        """Run the episode to the end and return its result.

        Args:
            progress: called with (particles in box, particles total) after each action.
        """
        cfg = self.config
        t0 = time.perf_counter()
        with HerdingCell(self.cell_config) as cell:
            obs, _ = cell.reset(
                seed=cfg.seed, options={"particles": cfg.particles, "layout": self.layout}
            )
            total = int(obs.particles.shape[0])
            session = self.session(cell.camera.H_table_pixel)
            # frames are rendered only when something reads them: perception and the vision
            # check (not with ground_truth), or the recorded video
            needs_image = not cfg.ground_truth or cfg.record_frames
            executor = TwinExecutor(cell, total, self.stroke_settings_for(), render=needs_image)
            motion: list[CellFrame] = []
            if cfg.record_frames:
                cell.record_frames(MOTION_FRAME_S)

            def report(o: LoopObservation) -> None:
                motion.extend(_half(f) for f in cell.take_frames())
                if progress is not None:
                    progress(int(o.in_box or 0), total)

            result = self.loop(executor, session).run(report)
            gate, H = cell.workspace.gate, np.asarray(cell.camera.H_table_pixel)
            effects = cell.effects.to_dict()
            link_touches = cell.link_touches
        row = report_row(
            cfg,
            result.observations,
            result.actions,
            particles_total=total,
            particles_in_box=int(result.last.in_box or 0),
            sim_time_s=float(result.last.time_s),
            wall_time_s=time.perf_counter() - t0,
            layout=self.layout,
            stop_reason=result.stop_reason,
        )
        row["camera_effects"] = effects
        row["link_touches"] = link_touches  # candies an arm's link (not a tool) touched
        # the truth at the end: candies still on the table (a `done` with any is a missed
        # check) and candies neither there nor in the box (lost off the table)
        on_table = int(result.observations[-1].on_table) if result.observations else 0
        row["particles_on_table"] = on_table
        row["particles_lost"] = total - int(result.last.in_box or 0) - on_table
        row.update(arm_usage(ArmOptions.from_params(cfg.params), result.actions))  # additive
        row.update(session.report())
        return EpisodeResult(row, result.observations, result.actions, gate, H, tuple(motion))


def run_episode(
    seed: int,
    strategy: str = "herd",
    particles: int = 140,
    params: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """One episode's report row (the batch engine's task function).

    ``params`` may hold the ``EpisodeConfig`` fields (``layout``, ``mode``, ``harmonics``,
    ``farthest_points``, ``max_actions``, ``max_sim_time_s``, ``ground_truth``, ``planner``),
    the task-planner options (``planner.tasks.options.TASK_OPTIONS``: ``llm_url``,
    ``vlm_url``, ``record``, ``replay``, ...; keys from this process's environment) and
    strategy parameters.
    """
    task, params = split_task_options(dict(params or {}))
    fields = set(EpisodeConfig.__dataclass_fields__) - {"seed", "strategy", "particles", "params"}
    fields.discard("task_settings")
    known: dict[str, Any] = {k: params.pop(k) for k in list(params) if k in fields}
    if task:
        planner = str(known.get("planner", "rules"))
        known["task_settings"] = task_settings_from(planner, task, os.environ)
    config = EpisodeConfig(seed=seed, strategy=strategy, particles=particles, params=params,
                           **known)  # fmt: skip
    return EpisodeRunner(config).run().row
