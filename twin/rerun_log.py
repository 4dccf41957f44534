"""An episode as a Rerun recording (``.rrd``), for robotics users' viewer (``rerun FILE``).

Optional: needs ``pip install 'sheepdog[rerun]'`` (rerun-sdk); :func:`write_rrd` raises
:class:`RerunUnavailable` without it. Everything is on the ``sim_time`` timeline (physics
seconds since ``reset``); positions are in the table frame, metres (z up, the table top at
z = 0). Entities:

- ``camera/image``: the observation images and the motion frames (JPEG-compressed);
- ``table/particles`` (Points3D at the particle-centre height), ``table/contour`` and
  ``table/fourier`` (LineStrips3D) per observation;
- ``table/candidates`` and ``table/executed``: the candidate tool paths and the executed one
  of each herd/push, logged when the action starts;
- ``table/tools/{arm}``: tooltip position (Points3D) and heading (Arrows3D) at every motion
  frame and observation; ``joints/{arm}/q{i}``: UR3 joint angles (rad) in ``arms`` mode;
- ``metrics/{density,regularity,cohesiveness,on_table,in_box}``: Scalars per observation;
- ``table/gate`` (static).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import TwinError
from twin.rollout import EpisodeResult

APP_ID = "sheepdog"
TIMELINE = "sim_time"
JPEG_QUALITY = 80


class RerunUnavailable(TwinError):  # noqa: N818
    """rerun-sdk is not installed."""


def _import_rerun() -> Any:
    try:
        import rerun
    except ImportError as exc:
        raise RerunUnavailable(
            "the Rerun episode log needs rerun-sdk: pip install 'sheepdog[rerun]'"
        ) from exc
    return rerun


def _xyz(points: np.ndarray, z: float) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    return np.column_stack([pts[:, :2], np.full(len(pts), z)])


def write_rrd(result: EpisodeResult, path: str | Path, particle_z_m: float = 0.0065) -> Path:
    """Write ``result`` as a Rerun recording at ``path`` (parents created); returns it.

    Args:
        result: a finished episode (``EpisodeConfig.record_frames`` for images and motion).
        path: the ``.rrd`` file.
        particle_z_m: height at which particles, contours and paths are drawn (m).
    """
    rr = _import_rerun()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APP_ID, recording_id=f"seed-{result.row.get('seed')}")
    rec.save(path)
    gate = np.asarray(result.gate, dtype=float)
    rec.log("table/gate", rr.Points3D([[gate[0], gate[1], 0.0]], radii=0.008), static=True)
    events: list[tuple[float, int, Any]] = []
    for o in result.observations:
        events.append((o.sim_time_s, 0, o))
    for f in result.motion_frames:
        events.append((f.sim_time_s, 1, f))
    start = 0.0  # physics time passes only in actions, so each starts where the last ended
    for a in result.actions:
        events.append((start, 2, a))
        start += float(a.sim_time_s)
    events.sort(key=lambda e: (e[0], e[1]))
    for t, kind, item in events:
        rec.set_time(TIMELINE, duration=float(t))
        if kind == 0:
            _log_observation(rr, rec, item, particle_z_m)
        elif kind == 1:
            _log_motion(rr, rec, item)
        else:
            _log_action(rr, rec, item, particle_z_m)
    rec.flush()
    rec.disconnect()
    return path


def _log_observation(rr: Any, rec: Any, o: Any, z: float) -> None:
    if o.image is not None:
        rec.log("camera/image", rr.Image(o.image).compress(jpeg_quality=JPEG_QUALITY))
    if o.particles is not None:
        rec.log("table/particles", rr.Points3D(_xyz(o.particles, z), radii=z))
    for name, shape in (("contour", o.contour), ("fourier", o.fourier)):
        if shape is not None:
            closed = np.vstack([shape, shape[:1]])
            rec.log(f"table/{name}", rr.LineStrips3D([_xyz(closed, z)], radii=0.001))
    for name in ("density", "regularity", "cohesiveness", "on_table", "in_box"):
        v = float(getattr(o, name))
        if np.isfinite(v):
            rec.log(f"metrics/{name}", rr.Scalars(v))


def _log_motion(rr: Any, rec: Any, f: Any) -> None:
    rec.log("camera/image", rr.Image(f.image).compress(jpeg_quality=JPEG_QUALITY))
    for arm, pose in f.tool_poses.items():
        x, y, zz, yaw = (float(v) for v in pose)
        rec.log(f"table/tools/{arm}/tip", rr.Points3D([[x, y, zz]], radii=0.006))
        heading = [0.05 * np.cos(yaw), 0.05 * np.sin(yaw), 0.0]
        rec.log(f"table/tools/{arm}/heading", rr.Arrows3D(origins=[[x, y, zz]], vectors=[heading]))
    for arm, q in f.joints.items():
        for j, angle in enumerate(np.asarray(q, dtype=float)):
            rec.log(f"joints/{arm}/q{j}", rr.Scalars(float(angle)))


def _log_action(rr: Any, rec: Any, a: Any, z: float) -> None:
    if a.candidates:
        rec.log(
            "table/candidates",
            rr.LineStrips3D([_xyz(c, z) for c in a.candidates], radii=0.0015),
        )
    if a.path is not None:
        rec.log(
            "table/executed",
            rr.LineStrips3D([_xyz(a.path, z)], radii=0.003, labels=[f"{a.action} ({a.arm})"]),
        )
