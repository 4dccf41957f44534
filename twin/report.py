"""Episode reports: ``report.json``, the paper's Fig. 5 panels as ``summary.png``, and a video.

Panels of ``summary.png`` (after the paper's Fig. 5/6): (a) the first scene with the expanded
contour (blue), the Fourier contour, the candidate trajectories with their waypoints and the
gate; (b) the evolution of the Fourier contour; (c) centroid-to-gate distance and main-group
size; (d) particles remaining on the table and each push's efficiency; (e) density,
regularity and cohesiveness over the episode.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from planner.calibration import table_to_pixels
from twin.rollout import EpisodeResult

FRAME_FPS = 2


def write_report(result: EpisodeResult, out_dir: Path) -> dict[str, Path]:
    """Write report.json, summary.png and episode.gif into ``out_dir``; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "report": out_dir / "report.json",
        "summary": out_dir / "summary.png",
        "video": out_dir / "episode.gif",
    }
    paths["report"].write_text(json.dumps(result.row, indent=2, allow_nan=False))
    summary_figure(result, paths["summary"])
    if not write_video(result, paths["video"]):
        del paths["video"]
    return paths


def _first_plan(result: EpisodeResult) -> tuple[int, tuple[np.ndarray, ...]]:
    for i, a in enumerate(result.actions):
        if a.candidates:
            return i, a.candidates
    return -1, ()


def summary_figure(result: EpisodeResult, path: Path) -> None:
    """The five panels of the paper's Fig. 5 for one episode, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = result.observations
    t = np.array([o.sim_time_s for o in obs])
    fig, axes = plt.subplots(1, 5, figsize=(25, 4.8))
    ax = axes[0]
    first = next((o for o in obs if o.contour is not None and o.fourier is not None), None)
    if first is not None and first.contour is not None and first.fourier is not None:
        if first.particles is not None:
            ax.plot(*first.particles.T, ".", color="orange", ms=4, label="particles")
        ax.plot(*_closed(first.contour).T, "b-", lw=1.5, label="expanded contour")
        ax.plot(*_closed(first.fourier).T, "g--", lw=1.2, label="Fourier contour")
    _, candidates = _first_plan(result)
    for c in candidates:
        ax.plot(*c.T, "-", color="gold", lw=1)
        ax.plot(*c.T, "k.", ms=5)
    ax.plot(*result.gate, "o", color="saddlebrown", ms=10, label="gate")
    ax.set_aspect("equal")
    ax.set_title("(a) scene, contours, candidate trajectories")
    ax.legend(fontsize=7, loc="lower left")
    ax = axes[1]
    shapes = [o.fourier for o in obs if o.fourier is not None]
    cmap = plt.get_cmap("viridis")
    for i, shape in enumerate(shapes):
        ax.plot(*_closed(shape).T, color=cmap(i / max(1, len(shapes) - 1)), lw=1)
    ax.plot(*result.gate, "o", color="saddlebrown", ms=10)
    ax.set_aspect("equal")
    ax.set_title("(b) shape evolution (Fourier contour)")
    ax = axes[2]
    ax.plot(t, [o.centroid_gate_m for o in obs], "b-", label="centroid to gate (m)")
    ax.set_xlabel("sim time (s)")
    ax2 = ax.twinx()
    ax2.plot(t, [o.main_count for o in obs], "r-", label="main group size")
    ax.set_title("(c) distance to gate and group size")
    ax.legend(loc="upper right", fontsize=7)
    ax2.legend(loc="center right", fontsize=7)
    ax = axes[3]
    ax.plot(t, [o.on_table for o in obs], "k-", label="particles on table")
    ax.set_xlabel("sim time (s)")
    ax2 = ax.twinx()
    pushes = [
        (obs[i + 1].sim_time_s, a.push_efficiency)
        for i, a in enumerate(result.actions)
        if a.action in ("herd", "push") and i + 1 < len(obs)
    ]
    if pushes:
        ax2.bar(*zip(*pushes, strict=True), width=max(1.0, float(t[-1]) / 80), color="c",
                alpha=0.6, label="push efficiency")  # fmt: skip
    ax.set_title("(d) particles remaining, push efficiency")
    ax.legend(loc="upper right", fontsize=7)
    ax = axes[4]
    for name, style in (("density", "b-"), ("regularity", "g-"), ("cohesiveness", "r-")):
        ax.plot(t, [getattr(o, name) for o in obs], style, label=name)
    ax.axhline(0.685, color="gray", ls=":", lw=1, label="paper: 0.685")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("sim time (s)")
    ax.set_title("(e) cohesion")
    ax.legend(fontsize=7, loc="lower right")
    row = result.row
    fig.suptitle(
        f"seed {row['seed']} · {row['strategy']} · {row['particles_in_box']}/"
        f"{row['particles_total']} in the box · {row['actions']} actions · "
        f"mean cohesiveness {row['cohesion']['mean'] or float('nan'):.3f}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _closed(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def overlay(
    image: np.ndarray, H_table_pixel: np.ndarray, result: EpisodeResult, i: int
) -> np.ndarray:
    """The camera image of observation ``i`` with contours, the next path and the gate drawn."""
    import cv2

    img = np.ascontiguousarray(image[..., :3]).copy()
    H_pixel_table = np.linalg.inv(H_table_pixel)
    o = result.observations[i]

    def draw(points: np.ndarray, color: tuple[int, int, int], closed: bool, width: int) -> None:
        px = np.round(table_to_pixels(H_table_pixel, points)).astype(np.int32)
        cv2.polylines(img, [px.reshape(-1, 1, 2)], closed, color, width, cv2.LINE_AA)

    del H_pixel_table
    if o.contour is not None:
        draw(o.contour, (0, 0, 255), True, 2)
    if o.fourier is not None:
        draw(o.fourier, (0, 200, 0), True, 1)
    path = result.actions[i].path if i < len(result.actions) else None
    if path is not None:
        draw(path, (255, 200, 0), False, 2)
    g = np.round(table_to_pixels(H_table_pixel, result.gate[None])).astype(int)[0]
    cv2.circle(img, (int(g[0]), int(g[1])), 6, (140, 70, 20), -1)
    return img


def write_video(result: EpisodeResult, path: Path) -> bool:
    """An animated GIF of the recorded frames with overlays; False when none were recorded."""
    frames = [
        overlay(o.image, result.H_table_pixel, result, i)
        for i, o in enumerate(result.observations)
        if o.image is not None
    ]
    if not frames:
        return False
    import imageio.v3 as iio

    iio.imwrite(path, np.stack(frames), duration=1000 / FRAME_FPS, loop=0)
    return True
