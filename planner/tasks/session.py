"""One episode's task planning as the loop uses it: decide, check, choose the start.

A :class:`TaskSession` bundles the task planner (rules or LLM), the vision check (image
processing, plus the VLM when configured), one recorder for every model exchange and one
per-step deadline they share. The loop, per step:

1. builds the knowledge graph with the candidates (:func:`planner.tasks.candidates.candidate_set`)
   and calls :meth:`TaskSession.decide` (which starts the step's deadline);
2. for a herd/push, :meth:`TaskSession.choose_start`: with a VLM and few particles left, the
   VLM's start choice among the candidates (the paper's vision-based planner), else the
   decision's own index (the rules' or the LLM's); the result names the candidate to run;
3. for a check, :meth:`TaskSession.check` on the camera image (VLM straggler check when few
   remain, image processing as the fallback);
4. at the end, :meth:`TaskSession.report` for the episode report.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import numpy as np

from planner.calibration import CameraCalibration
from planner.tasks.base import Decision, TaskPlanner
from planner.tasks.candidates import CandidateSet
from planner.tasks.deadline import StepDeadline
from planner.tasks.knowledge_graph import SceneGraph
from planner.tasks.prompt import PROMPT_VERSION
from planner.tasks.recorder import Recorder
from planner.tasks.vision import CheckResult, VisionCheck
from planner.tasks.vlm import VLM_PROMPT_VERSION

log = logging.getLogger(__name__)


class TaskSession:
    """The task planner, vision check, recorder and step deadline of one episode.

    Args:
        kind: ``"rules"`` or ``"llm"`` (for the report).
        planner: the task planner.
        vision: the vision check (its ``vlm`` shares ``recorder`` and ``deadline``).
        recorder: every model exchange of the episode.
        deadline: the per-step deadline of the model calls.
        model: the LLM's model name, or None for the rules.
        vlm_model: the VLM's model name, or None without a VLM.
    """

    def __init__(
        self,
        kind: str,
        planner: TaskPlanner,
        vision: VisionCheck,
        recorder: Recorder,
        deadline: StepDeadline,
        *,
        model: str | None = None,
        vlm_model: str | None = None,
    ) -> None:
        self.kind = kind
        self.planner = planner
        self.vision = vision
        self.recorder = recorder
        self.deadline = deadline
        self.model = model
        self.vlm_model = vlm_model

    def set_homography(self, H_table_pixel: np.ndarray | None) -> None:
        """Use the camera's homography (pixels -> table) from now on (e.g. once the robot's
        camera reported it): the check counts only the table, the VLM gets pixel starts.

        Raises:
            InvalidInput: not a finite invertible 3x3, or no workspace.
        """
        v = self.vision
        self.vision = VisionCheck(
            v.settings, vlm=v.vlm, H_table_pixel=H_table_pixel, workspace=v.workspace
        )

    def set_calibration(self, calibration: CameraCalibration) -> None:
        """Use the camera's calibration (homography and lens distortion) from now on: the
        check's table region and positions are then perception's (undistorted).

        Raises:
            InvalidInput: not a calibration with a finite invertible homography, or no
                workspace.
        """
        v = self.vision
        self.vision = VisionCheck(
            v.settings, vlm=v.vlm, workspace=v.workspace, calibration=calibration
        )

    def decide(self, graph: SceneGraph) -> Decision:
        """Start the step's deadline and ask the planner for the next decision."""
        self.deadline.start()
        return self.planner.decide(graph)

    def check(
        self,
        image_rgb: np.ndarray,
        H_table_pixel: np.ndarray | None = None,
        calibration: CameraCalibration | None = None,
    ) -> CheckResult:
        """``check()`` on the camera image (within what is left of the step's deadline);
        ``H_table_pixel``, when given, is the homography of that image, and ``calibration``
        its full calibration (with the lens's distortion; it takes precedence), each adopted
        when it differs from the one the check uses."""
        if calibration is not None:
            held = self.vision.calibration
            if held is None or not (
                np.array_equal(held.H_table_pixel, calibration.H_table_pixel)
                and np.array_equal(held.K, calibration.K)
                and held.distortion == calibration.distortion
            ):
                self.set_calibration(calibration)
        elif H_table_pixel is not None:
            H = np.asarray(H_table_pixel, dtype=float)
            if self.vision.H is None or not np.array_equal(self.vision.H, H):
                self.set_homography(H)
        return self.vision.check(image_rgb)

    def choose_start(
        self,
        decision: Decision,
        candidates: CandidateSet | None,
        image_rgb: np.ndarray | None,
        particles_seen: int,
    ) -> Decision:
        """The decision with the trajectory index to execute.

        For a herd/push of the candidates' group: the decision's index, else the rule's
        choice; with a VLM, an image and at most ``vision.settings.vlm_pick_below``
        particles seen, the VLM's start choice replaces it (``trajectory_source="vlm"``;
        a failed or invalid VLM answer keeps the index, counted as a fallback). Any other
        decision is returned unchanged.
        """
        if decision.action not in ("herd", "push") or candidates is None:
            return decision
        if (decision.group_index or 0) != candidates.group_index:
            return decision
        default = decision.trajectory_index
        if default is None or default >= len(candidates):
            default = candidates.rule_choice
            decision = replace(decision, trajectory_index=default, trajectory_source="rules")
        vision = self.vision
        if (
            vision.vlm is None
            or image_rgb is None
            or particles_seen > vision.settings.vlm_pick_below
        ):
            return decision
        pick = vision.vlm.pick_start(
            image_rgb,
            candidates.trajectories,
            vision.workspace.gate if vision.workspace is not None else np.zeros(2),
            H_table_pixel=vision.H,
        )
        if pick is None:
            return decision
        log.info("VLM start choice: trajectory %d (was %d)", pick, default)
        reason = f"{decision.reason} [VLM start: trajectory {pick}]"
        return replace(decision, trajectory_index=pick, trajectory_source="vlm", reason=reason)

    def report(self) -> dict[str, Any]:
        """The report row's planner fields: planner, models, prompt versions, recorder mode,
        step deadline, model requests and failures, fallbacks (total and by kind) and the
        episode's model latency p50/p95 (seconds, None without a model request)."""
        s = self.recorder.summary()
        return {
            "planner": self.kind,
            "model": self.model,
            "prompt_version": PROMPT_VERSION if self.kind == "llm" else None,
            "vlm_model": self.vlm_model,
            "vlm_prompt_version": VLM_PROMPT_VERSION if self.vlm_model else None,
            "recorder": self.recorder.mode,
            "step_deadline_s": self.deadline.budget_s,
            "model_requests": s["requests"],
            "model_failures": s["failures"],
            "fallbacks": s["fallbacks"],
            "fallbacks_by_kind": s["fallbacks_by_kind"],
            "model_latency_p50_s": s["latency_p50_s"],
            "model_latency_p95_s": s["latency_p95_s"],
        }
