"""Looking at a run: legible summary panels, motion in the video, the optional Rerun log."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("pybullet")

from planner.tasks.actions import Grasp, Herd  # noqa: E402
from twin.cell import CellConfig, HerdingCell  # noqa: E402
from twin.episode import EpisodeConfig  # noqa: E402
from twin.errors import InvalidOption  # noqa: E402
from twin.report import FRAME_FPS, MOTION_FRAME_MS, summary_plot, video_frames, write_report  # noqa: E402
from twin.rollout import EpisodeResult, EpisodeRunner  # noqa: E402

pytestmark = pytest.mark.timeout(300)
STROKE = np.array([[-0.30, 0.05], [-0.10, 0.05]])


@pytest.fixture(scope="module")
def episode() -> EpisodeResult:
    """Four actions of seed 0 with frames recorded (a grasp and herd strokes)."""
    cfg = EpisodeConfig(seed=0, particles=74, max_actions=4, record_frames=True,
                        mode="kinematic")  # fmt: skip
    return EpisodeRunner(cfg).run()


def _stroke(every_s):
    with HerdingCell(CellConfig(particles=74)) as cell:
        cell.reset(seed=5)
        if every_s is not None:
            cell.record_frames(every_s)
        cell.step(Grasp("left"))
        _, _, _, _, info = cell.step(Herd("left", STROKE))
        return cell.take_frames(), cell.observe().particles, info["sim_time_s"]


def test_record_frames_is_off_by_default_and_leaves_the_physics_alone():
    frames, plain, _ = _stroke(None)
    assert frames == []
    frames, recorded, stroke_s = _stroke(0.5)
    assert np.array_equal(plain, recorded)  # rendering does not touch the simulation
    times = np.array([f.sim_time_s for f in frames])
    # one frame at the first physics step, then one every 0.5 s of the stroke
    assert len(frames) == pytest.approx(stroke_s / 0.5, abs=1.5)
    assert np.all(np.diff(times) >= 0.5 - 1e-9) and times[-1] <= stroke_s + 1e-9
    for f in frames:
        assert f.image.shape == (480, 640, 3) and f.image.dtype == np.uint8
        assert set(f.tool_poses) == {"left", "right"} and f.joints == {}
    # the tool moves along the stroke: its x follows the path, and the pictures change
    xs = [f.tool_poses["left"][0] for f in frames if f.tool_poses["left"][2] < 0.01]
    assert xs and np.all(np.diff(xs) > 0) and xs[0] < -0.2 < -0.15 < xs[-1]
    changed = [
        not np.array_equal(a.image, b.image) for a, b in zip(frames, frames[1:], strict=False)
    ]
    assert all(changed)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "1", True])
def test_record_frames_refuses_a_bad_interval(bad):
    with HerdingCell(CellConfig(particles=74)) as cell, pytest.raises(InvalidOption):
        cell.record_frames(bad)


def test_summary_is_a_grid_of_legible_panels(episode, tmp_path):
    fig = summary_plot(episode)
    w, h = fig.get_size_inches() * fig.dpi
    assert w >= 1600 and 0.45 <= h / w <= 0.75  # not a strip
    main = [ax for ax in fig.axes if ax.get_title()]
    assert len(main) == 6
    slots = sorted(ax.get_subplotspec().get_geometry() for ax in main)
    assert slots == [(2, 3, k, k) for k in range(6)]  # 2 rows x 3 columns, one panel each
    for ax in main:
        box = ax.get_subplotspec().get_position(fig)
        assert box.width * w >= 400 and box.height * h >= 380  # each slot >= 400x380 px
        assert ax.title.get_fontsize() >= 14
        assert all(t.get_fontsize() >= 11 for t in ax.get_xticklabels())
        assert ax.lines or ax.collections or ax.patches  # every panel shows data
    paths = write_report(episode, tmp_path)
    import imageio.v3 as iio

    assert iio.imread(paths["summary"]).shape[:2] == (1080, 1800)


def test_the_video_shows_the_motion_between_observations(episode):
    motion = episode.motion_frames
    assert len(motion) >= 3  # a few frames per stroke
    strokes = [a for a in episode.actions if a.action in ("herd", "push")]
    assert strokes and len(motion) >= len(strokes)
    frames, durations = video_frames(episode)
    observed = [o for o in episode.observations if o.image is not None]
    assert len(frames) == len(observed) + len(motion)
    assert {f.shape for f in frames} == {observed[0].image.shape}
    assert durations.count(MOTION_FRAME_MS) == len(motion)
    assert durations.count(1000 / FRAME_FPS) == len(observed)
    # each motion frame falls inside an action: after the observation it followed
    obs_t = [o.sim_time_s for o in episode.observations]
    for f in motion:
        assert obs_t[0] <= f.sim_time_s <= obs_t[-1]


def test_rerun_log_holds_frames_particles_paths_and_tool_poses(episode, tmp_path):
    pytest.importorskip("rerun", reason="rerun-sdk is an optional extra: 'sheepdog[rerun]'")
    chunk = pytest.importorskip("rerun.chunk", reason="reading .rrd needs rerun-sdk >= 0.46")
    from twin.rerun_log import write_rrd

    path = write_rrd(episode, tmp_path / "sub" / "episode.rrd")
    assert path.stat().st_size > 10_000
    summary = chunk.RrdReader(path).stream().collect().summary()
    rows: dict[str, int] = {}
    for entity, n in re.findall(r"^(/\S+) rows=(\d+)", summary, flags=re.M):
        rows[entity] = rows.get(entity, 0) + int(n)
    observed = [o for o in episode.observations if o.image is not None]
    assert rows["/camera/image"] == len(observed) + len(episode.motion_frames)
    assert rows["/table/particles"] == sum(o.particles is not None for o in episode.observations)
    assert rows["/table/executed"] == sum(a.path is not None for a in episode.actions)
    assert rows["/table/candidates"] == sum(bool(a.candidates) for a in episode.actions)
    for arm in ("left", "right"):
        assert rows[f"/table/tools/{arm}/tip"] == len(episode.motion_frames)
    assert rows["/metrics/cohesiveness"] == sum(
        np.isfinite(o.cohesiveness) for o in episode.observations
    )
    assert "/table/gate" in rows


def test_demo_rerun_without_rerun_sdk_is_a_clear_usage_error(monkeypatch, capsys, tmp_path):
    import importlib.util

    from sheepdog.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "rerun" else real(name, *a)
    )
    assert main(["demo", "--rerun", "--particles", "74", "--out", str(tmp_path)]) == 2
    assert "sheepdog[rerun]" in capsys.readouterr().err
    assert not (tmp_path / "report.json").exists()
