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
from typing import Any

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


SUMMARY_SIZE_IN = (18.0, 10.8)
SUMMARY_DPI = 100
"""``summary.png`` is 1800 x 1080 px: six panels in a 2 x 3 grid, each about 560 x 430 px."""
SUMMARY_FONTS = {
    "font.size": 13,
    "axes.titlesize": 15,
    "axes.labelsize": 13,
    "xtick.labelsize": 12,
    "ytick.labelsize": 12,
    "legend.fontsize": 11,
    "figure.titlesize": 17,
}


def summary_figure(result: EpisodeResult, path: Path) -> None:
    """The paper's Fig. 5 panels for one episode, plus its executed paths, as a PNG."""
    fig = summary_plot(result)
    fig.savefig(path, dpi=SUMMARY_DPI)


def summary_plot(result: EpisodeResult) -> Any:
    """The summary as a matplotlib ``Figure`` (Agg canvas) of six legible panels: (a) first
    scene, contours and candidate trajectories; (b) shape evolution; (c) distance to the gate
    and group size; (d) particles remaining and push efficiency; (e) cohesion; (f) the
    executed tool paths over the last scene."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with matplotlib.rc_context(SUMMARY_FONTS):  # type: ignore[arg-type]
        fig = Figure(figsize=SUMMARY_SIZE_IN, dpi=SUMMARY_DPI)
        FigureCanvasAgg(fig)
        axes = fig.subplots(2, 3).ravel()
        _panel_scene(axes[0], result)
        _panel_shapes(axes[1], result, matplotlib.colormaps["viridis"])
        _panel_gate(axes[2], result)
        _panel_remaining(axes[3], result)
        _panel_cohesion(axes[4], result)
        _panel_paths(axes[5], result, matplotlib.colormaps["plasma"])
        row = result.row
        fig.suptitle(
            f"seed {row['seed']} · {row['strategy']} · {row['particles_in_box']}/"
            f"{row['particles_total']} in the box · {row['actions']} actions · "
            f"mean cohesiveness {row['cohesion']['mean'] or float('nan'):.3f}"
        )
        fig.tight_layout()
    return fig


def _times(result: EpisodeResult) -> np.ndarray:
    return np.array([o.sim_time_s for o in result.observations])


def _panel_scene(ax: Any, result: EpisodeResult) -> None:
    obs = result.observations
    first = next((o for o in obs if o.contour is not None and o.fourier is not None), None)
    if first is not None and first.contour is not None and first.fourier is not None:
        if first.particles is not None:
            ax.plot(*first.particles.T, ".", color="orange", ms=6, label="particles")
        ax.plot(*_closed(first.contour).T, "b-", lw=1.8, label="expanded contour")
        ax.plot(*_closed(first.fourier).T, "g--", lw=1.5, label="Fourier contour")
    _, candidates = _first_plan(result)
    for i, c in enumerate(candidates):
        ax.plot(*c.T, "-", color="gold", lw=1.5, label="candidates" if i == 0 else None)
        ax.plot(*c.T, "k.", ms=6)
    ax.plot(*result.gate, "o", color="saddlebrown", ms=12, label="gate")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("(a) scene, contours, candidate trajectories")
    ax.legend(loc="lower left")


def _panel_shapes(ax: Any, result: EpisodeResult, cmap: Any) -> None:
    shapes = [o.fourier for o in result.observations if o.fourier is not None]
    for i, shape in enumerate(shapes):
        ax.plot(*_closed(shape).T, color=cmap(i / max(1, len(shapes) - 1)), lw=1.3)
    ax.plot(*result.gate, "o", color="saddlebrown", ms=12)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_title("(b) shape evolution (dark: first)")


def _panel_gate(ax: Any, result: EpisodeResult) -> None:
    obs, t = result.observations, _times(result)
    ax.plot(t, [o.centroid_gate_m for o in obs], "b-", lw=2, label="centroid to gate")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("distance (m)")
    ax2 = ax.twinx()
    ax2.plot(t, [o.main_count for o in obs], "r-", lw=2, label="main group size")
    ax2.set_ylabel("particles")
    ax.set_title("(c) distance to gate, group size")
    ax.legend(loc="upper right")
    ax2.legend(loc="center right")


def _panel_remaining(ax: Any, result: EpisodeResult) -> None:
    obs, t = result.observations, _times(result)
    ax.plot(t, [o.on_table for o in obs], "k-", lw=2, label="on the table")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("particles")
    ax2 = ax.twinx()
    pushes = [
        (obs[i + 1].sim_time_s, a.push_efficiency)
        for i, a in enumerate(result.actions)
        if a.action in ("herd", "push") and i + 1 < len(obs)
    ]
    if pushes:
        width = max(1.0, float(t[-1]) / 60) if len(t) else 1.0
        ax2.bar(*zip(*pushes, strict=True), width=width, color="c", alpha=0.6,
                label="push efficiency")  # fmt: skip
        ax2.set_ylabel("push efficiency")
        ax2.legend(loc="center right")
    ax.set_title("(d) particles remaining, push efficiency")
    ax.legend(loc="upper right")


def _panel_cohesion(ax: Any, result: EpisodeResult) -> None:
    obs, t = result.observations, _times(result)
    for name, style in (("density", "b-"), ("regularity", "g-"), ("cohesiveness", "r-")):
        ax.plot(t, [getattr(o, name) for o in obs], style, lw=2, label=name)
    ax.axhline(0.685, color="gray", ls=":", lw=1.5, label="paper: 0.685")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("sim time (s)")
    ax.set_title("(e) cohesion")
    ax.legend(loc="lower right")


def _panel_paths(ax: Any, result: EpisodeResult, cmap: Any) -> None:
    last = next((o for o in reversed(result.observations) if o.particles is not None), None)
    if last is not None and last.particles is not None and len(last.particles):
        ax.plot(*last.particles.T, ".", color="orange", ms=6, label="last scene")
    paths = [a.path for a in result.actions if a.path is not None]
    for i, p in enumerate(paths):
        ax.plot(*np.asarray(p).T, "-", color=cmap(i / max(1, len(paths) - 1)), lw=1.5)
        ax.plot(*np.asarray(p)[-1], ">", color=cmap(i / max(1, len(paths) - 1)), ms=7)
    ax.plot(*result.gate, "o", color="saddlebrown", ms=12, label="gate")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_title(f"(f) executed tool paths ({len(paths)}, dark: first)")
    ax.legend(loc="lower left")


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


MOTION_FRAME_MS = 120
"""How long each motion frame shows in the GIF (observations show ``1000 / FRAME_FPS``)."""


def video_frames(result: EpisodeResult) -> tuple[list[np.ndarray], list[float]]:
    """The GIF's frames and durations (ms) in time order: each observation with its overlays
    (contours, the next path, the gate), then the motion frames recorded while the action
    ran (the tool and arms moving), at the observation frames' size."""
    import cv2

    timed: list[tuple[float, int, np.ndarray, float]] = []
    size: tuple[int, int] | None = None
    for i, o in enumerate(result.observations):
        if o.image is not None:
            img = overlay(o.image, result.H_table_pixel, result, i)
            size = size or (img.shape[1], img.shape[0])
            timed.append((o.sim_time_s, 0, img, 1000 / FRAME_FPS))
    for f in result.motion_frames:
        timed.append((f.sim_time_s, 1, f.image, MOTION_FRAME_MS))
    if size is None and timed:
        size = (timed[0][2].shape[1], timed[0][2].shape[0])
    timed.sort(key=lambda x: (x[0], x[1]))
    frames = [
        f
        if (f.shape[1], f.shape[0]) == size
        else cv2.resize(f, size, interpolation=cv2.INTER_LINEAR)
        for _, _, f, _ in timed
    ]
    return frames, [d for *_, d in timed]


def write_video(result: EpisodeResult, path: Path) -> bool:
    """An animated GIF of :func:`video_frames`; False when no frames were recorded."""
    frames, durations = video_frames(result)
    if not frames:
        return False
    import imageio.v3 as iio

    iio.imwrite(path, np.stack(frames), duration=durations, loop=0)
    return True
