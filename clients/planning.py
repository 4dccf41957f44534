"""The planning client: ``POST /v1/plan`` over HTTP (httpx, with timeouts) and plan checks.

The same client serves the in-process option: pass an ``httpx.Client`` bound to the service
app (``sheepdog robot`` does this for ``service.url = "in-process"``), so a dry run exercises
the real HTTP contract without a server. Every failure becomes a ServiceFault (unreachable,
timed out, 4xx/5xx problem, malformed answer, or a plan that fails validation), except the
service's "no particles" answer, which is NothingToPlan.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from typing import Any

import cv2
import httpx
import numpy as np

from clients.config import ServiceConfig
from clients.errors import NothingToPlan, ServiceFault
from planner.workspace import Workspace

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanResult:
    """A validated ``/v1/plan`` answer (table frame, metres, radians).

    Attributes:
        action: ``"herd"`` or ``"push"``.
        cohesiveness: the main group's cohesiveness in [0, 1].
        states: (H+1, 3) refined tool states ``[x, y, theta]``; theta = direction of travel.
        status: the refiner's status (``optimal`` / ``timeout`` ...).
        min_clearance_m: smallest tool-wall clearance along the path, or None.
        candidates: the candidate trajectories, each (m, 2).
    """

    action: str
    cohesiveness: float
    states: np.ndarray
    status: str
    min_clearance_m: float | None
    candidates: tuple[np.ndarray, ...]


def parse_plan(body: Any, accept_status: tuple[str, ...]) -> PlanResult:
    """Validate a decoded ``/v1/plan`` body into a PlanResult.

    Raises:
        ServiceFault: missing fields, non-finite numbers, an unknown action, a refined path
            with fewer than 2 states, a status not in ``accept_status``, negative clearance.
    """
    try:
        action = body["action"]
        refined = body["refined"]
        states = np.array(refined["states"], dtype=float)
        status = str(refined["status"])
        clearance = refined.get("min_clearance")
        coh = float(body["cohesion"]["cohesiveness"])
        cands = tuple(np.array(c, dtype=float).reshape(-1, 2) for c in body.get("candidates", []))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ServiceFault(f"plan answer is malformed: {type(exc).__name__}: {exc}") from None
    if action not in ("herd", "push"):
        raise ServiceFault(f"plan action must be 'herd' or 'push', got {action!r}")
    if states.ndim != 2 or states.shape[1] != 3 or states.shape[0] < 2:
        raise ServiceFault(f"refined states must be (n >= 2, 3), got shape {states.shape}")
    if not np.all(np.isfinite(states)):
        raise ServiceFault("refined states hold NaN or inf")
    if status not in accept_status:
        raise ServiceFault(f"refined path status {status!r} is not accepted {list(accept_status)}")
    if clearance is not None:
        clearance = float(clearance)
        if not np.isfinite(clearance) or clearance < 0:
            raise ServiceFault(f"refined path collides with a wall (min_clearance {clearance})")
    return PlanResult(str(action), coh, states, status, clearance, cands)


class PlanningClient:
    """Client of the planning service.

    Args:
        config: the ``[service]`` table.
        workspace: gate, walls and tool length sent with every request.
        api_key: bearer token ('' for none).
        http: an ``httpx.Client`` to use (e.g. bound to the in-process app); default: a new
            client for ``config.url`` with ``config.timeout_s`` on connect/read/write/pool.
        tool_length_m: the real tool's crossbar length (default: the workspace's).
    """

    def __init__(
        self,
        config: ServiceConfig,
        workspace: Workspace,
        api_key: str = "",
        http: httpx.Client | None = None,
        tool_length_m: float | None = None,
    ) -> None:
        self._cfg = config
        self._ws = workspace
        self._tool_length_m = tool_length_m or workspace.tool_length_m
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        if http is None:
            http = httpx.Client(base_url=config.url, timeout=httpx.Timeout(config.timeout_s))
        http.headers.update(headers)
        self._http = http

    def close(self) -> None:
        self._http.close()

    def _geometry(self, start: np.ndarray | None) -> dict[str, Any]:
        g: dict[str, Any] = {
            "gate": self._ws.gate.tolist(),
            "walls": self._ws.walls.tolist(),
            "tool_length": self._tool_length_m,
            "farthest_points": self._cfg.farthest_points,
            "horizon": self._cfg.horizon,
        }
        if start is not None:
            g["start"] = [float(v) for v in start]
        return g

    def plan_image(
        self, image_rgb: np.ndarray, H_table_pixel: np.ndarray, start: np.ndarray | None = None
    ) -> PlanResult:
        """Plan from a camera image (RGB uint8) and its pixel-to-table homography."""
        ok, png = cv2.imencode(".png", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise ServiceFault("could not encode the camera image as PNG")
        fields = {k: json.dumps(v) for k, v in self._geometry(start).items()}
        fields["H_table_pixel"] = json.dumps(np.asarray(H_table_pixel, dtype=float).tolist())
        files = {"image": ("frame.png", png.tobytes(), "image/png")}
        return self._post(data=fields, files=files)

    def plan_particles(
        self, centres: np.ndarray, radius_m: float, start: np.ndarray | None = None
    ) -> PlanResult:
        """Plan from particle centres (n, 2), table frame, metres."""
        body = self._geometry(start)
        body["particles"] = np.asarray(centres, dtype=float)[:, :2].tolist()
        body["particle_radius"] = float(radius_m)
        return self._post(json=body)

    def _post(self, **kwargs: Any) -> PlanResult:
        try:
            resp = self._http.post("/v1/plan", **kwargs)
        except httpx.TimeoutException as exc:
            raise ServiceFault(f"planning service timed out after {self._cfg.timeout_s} s") from exc
        except httpx.HTTPError as exc:
            raise ServiceFault(f"planning service unreachable: {exc}") from exc
        if resp.status_code != 200:
            detail, ptype = _problem(resp)
            if resp.status_code == 422 and ptype.endswith("no-particles-found"):
                raise NothingToPlan(detail)
            raise ServiceFault(f"planning service answered {resp.status_code}: {detail}")
        try:
            body = resp.json()
        except ValueError:
            raise ServiceFault("planning service answered 200 with a non-JSON body") from None
        return parse_plan(body, self._cfg.accept_status)


def _problem(resp: httpx.Response) -> tuple[str, str]:
    try:
        doc = resp.json()
        return str(doc.get("detail", resp.text[:200])), str(doc.get("type", ""))
    except (ValueError, AttributeError):
        return resp.text[:200], ""
