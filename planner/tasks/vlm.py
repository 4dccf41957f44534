"""The optional VLM backend of the vision check (the paper's vision-based task planner).

Same OpenAI-compatible API as the LLM planner, with the camera image attached as a base64
PNG data URL. Two questions: how many particles remain on the table (to confirm stragglers
the image processing may miss), and which candidate trajectory starts best. Every answer
is validated (counts in range; an index in range, or a start point within a tolerance of a
candidate's start); a failed exchange returns None so the caller falls back.
"""

from __future__ import annotations

import base64
import json
import logging
import time
from collections.abc import Callable, Sequence
from typing import Any

import cv2
import numpy as np

from planner.errors import InvalidInput
from planner.geometry import as_points
from planner.tasks.chat import LLMSettings
from planner.tasks.deadline import StepDeadline
from planner.tasks.errors import InvalidReplyError
from planner.tasks.exchange import ask_validated
from planner.tasks.recorder import Recorder
from planner.tasks.validation import extract_json_object

log = logging.getLogger(__name__)

VLM_PROMPT_VERSION = "sheepdog-vlm/1"
MAX_COUNT = 10000

_COUNT_PROMPT = (
    "The image is a top-down view of a work table with small coloured particles (candies). "
    "Image processing counted {count} particles on the table. Count the particles that are "
    "still on the table (not in the box beyond the gate), including small or partly hidden "
    'ones. Answer with one JSON object only: {{"remaining": integer, "reason": "short text"}}.'
)
_PICK_PROMPT = (
    "The image is a top-down view of a work table with a few coloured particles left and a "
    "gate at {gate}. A T-shaped tool will push them toward the gate along one of these "
    "candidate trajectories (table frame, metres; x toward the gate, y to the left{px}):\n"
    "{lines}\nChoose the best starting point so that one push moves the remaining particles "
    'through the gate. Answer with one JSON object only: {{"trajectory_index": integer, '
    '"start": [x, y], "reason": "short text"}}.'
)


def image_data_url(image_rgb: np.ndarray, max_side_px: int = 1024) -> str:
    """PNG data URL of an RGB uint8 image, downscaled so its longer side is <= max_side_px.

    Raises:
        InvalidInput: not an (H, W, 3) uint8 array.
    """
    img = np.asarray(image_rgb)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or min(img.shape[:2]) < 1:
        raise InvalidInput(f"image must be (H, W, 3) uint8 RGB, got {img.dtype} {img.shape}")
    scale = max_side_px / max(img.shape[:2])
    if scale < 1:
        size = (max(1, round(img.shape[1] * scale)), max(1, round(img.shape[0] * scale)))
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    ok, png = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:
        raise InvalidInput("could not encode the image as PNG")
    return "data:image/png;base64," + base64.b64encode(png.tobytes()).decode("ascii")


def _user(text: str, url: str) -> list[dict[str, Any]]:
    return [
        {
            "role": "user",
            "content": [
                {"type": "text", "text": text},
                {"type": "image_url", "image_url": {"url": url}},
            ],
        }
    ]


def _int_field(data: dict[str, Any], name: str, upper: int) -> int:
    v = data.get(name)
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < upper:
        raise InvalidReplyError(f"{name} must be an integer in 0..{upper - 1}, got {v!r}")
    return v


def _to_table(H_table_pixel: np.ndarray, uv: np.ndarray) -> np.ndarray:
    p = H_table_pixel @ np.array([uv[0], uv[1], 1.0])
    if abs(p[2]) < 1e-12:
        raise InvalidReplyError("start_px maps to infinity under the homography")
    return p[:2] / p[2]


def _to_pixels(H_table_pixel: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.linalg.solve(H_table_pixel, np.array([xy[0], xy[1], 1.0]))
    return p[:2] / p[2]


class VLMBackend:
    """Asks a vision-language model about the camera image.

    Args:
        settings: endpoint settings (the model must accept ``image_url`` content parts).
        recorder: record/replay of responses (and the count of fallbacks).
        sleep: pause function for the retry backoff.
        deadline: the per-step deadline shared with the task planner (None: per-request
            timeouts only).
    """

    def __init__(
        self,
        settings: LLMSettings,
        recorder: Recorder | None = None,
        sleep: Callable[[float], None] = time.sleep,
        deadline: StepDeadline | None = None,
    ) -> None:
        self.settings = settings
        self.recorder = recorder or Recorder()
        self._sleep = sleep
        self.deadline = deadline

    def _ask(
        self, text: str, image_rgb: np.ndarray, parse: Callable[[str], int], kind: str
    ) -> int | None:
        url = image_data_url(image_rgb)
        log.info("%s prompt %s (+ %d-byte image): %s", kind, VLM_PROMPT_VERSION, len(url), text)
        value, failure = ask_validated(
            self.settings,
            self.recorder,
            _user(text, url),
            parse,
            kind=kind,
            prompt_version=VLM_PROMPT_VERSION,
            sleep=self._sleep,
            deadline=self.deadline,
        )
        if value is None:
            self.recorder.note_fallback(kind, str(failure))
            log.warning("%s failed, falling back: %s", kind, failure)
        else:
            log.info("%s answer: %s", kind, value)
        return value

    def count_remaining(self, image_rgb: np.ndarray, image_count: int) -> int | None:
        """The VLM's count of particles left on the table, or None when it fails."""
        text = _COUNT_PROMPT.format(count=int(image_count))

        def parse(content: str) -> int:
            return _int_field(extract_json_object(content), "remaining", MAX_COUNT)

        return self._ask(text, image_rgb, parse, "vlm-count")

    def pick_start(
        self,
        image_rgb: np.ndarray,
        candidates: Sequence[object],
        gate: np.ndarray,
        *,
        H_table_pixel: np.ndarray | None = None,
        tolerance_m: float = 0.03,
    ) -> int | None:
        """Index of the candidate trajectory the VLM picks, or None when it fails.

        The reply may name ``trajectory_index``, a table-frame ``start`` [x, y] (metres) or,
        with a homography, a pixel ``start_px`` [u, v]; a start point is matched to the
        nearest candidate start and accepted within ``tolerance_m``. When both are given they
        must agree.

        Raises:
            InvalidInput: no candidates, malformed candidates, homography or tolerance.
        """
        if not candidates:
            raise InvalidInput("pick_start needs at least one candidate trajectory")
        if not (np.isfinite(tolerance_m) and tolerance_m > 0):
            raise InvalidInput(f"tolerance_m must be a positive distance, got {tolerance_m}")
        starts = np.array(
            [as_points(c, f"candidate {j}", min_points=2)[0] for j, c in enumerate(candidates)]
        )
        H = None
        if H_table_pixel is not None:
            H = np.asarray(H_table_pixel, dtype=float)
            if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-15:
                raise InvalidInput(f"H_table_pixel must be an invertible 3x3, got {H.shape}")
        lines = []
        for j, s in enumerate(starts):
            px = ""
            if H is not None:
                u, v = _to_pixels(H, s)
                px = f", pixel ({u:.0f}, {v:.0f})"
            lines.append(f"- trajectory {j}: starts at ({s[0]:+.3f}, {s[1]:+.3f}){px}")
        text = _PICK_PROMPT.format(
            gate=f"({float(gate[0]):+.3f}, {float(gate[1]):+.3f})",
            px="; pixel u right, v down" if H is not None else "",
            lines="\n".join(lines),
        )

        def parse(content: str) -> int:
            data = extract_json_object(content)
            index = None
            if data.get("trajectory_index") is not None:
                index = _int_field(data, "trajectory_index", len(starts))
            point = None
            if data.get("start") is not None:
                point = _point(data["start"], "start")
            elif data.get("start_px") is not None:
                if H is None:
                    raise InvalidReplyError("start_px given but no homography is configured")
                point = _to_table(H, _point(data["start_px"], "start_px"))
            if point is not None:
                d = np.linalg.norm(starts - point, axis=1)
                nearest = int(np.argmin(d))
                if d[nearest] > tolerance_m:
                    raise InvalidReplyError(
                        f"start {point.round(3).tolist()} is {d[nearest]:.3f} m from the "
                        f"nearest candidate start (tolerance {tolerance_m} m)"
                    )
                if index is not None and index != nearest:
                    raise InvalidReplyError(
                        f"trajectory_index {index} disagrees with the start point "
                        f"(nearest candidate {nearest})"
                    )
                index = nearest
            if index is None:
                raise InvalidReplyError("reply names neither trajectory_index nor a start point")
            return index

        return self._ask(text, image_rgb, parse, "vlm-pick")


def _point(value: object, name: str) -> np.ndarray:
    try:
        p = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidReplyError(
            f"{name} must be [x, y] numbers, got {json.dumps(value)[:60]}"
        ) from None
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InvalidReplyError(f"{name} must be two finite numbers, got {json.dumps(value)[:60]}")
    return p
