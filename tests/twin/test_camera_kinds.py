"""The twin's camera presets and particle kinds: what the cell renders and loads."""

from __future__ import annotations

import numpy as np
import pytest

from planner.calibration import undistort_pixels
from twin.cell import CellConfig, HerdingCell
from twin.errors import InvalidConfig
from twin.kinds import KINDS, particle_kind
from twin.perceive import centres_from_image


def test_bad_preset_and_kind_are_refused():
    with pytest.raises(InvalidConfig, match="camera_preset"):
        CellConfig(camera_preset="fisheye")
    with pytest.raises(InvalidConfig, match="particle kind"):
        CellConfig(particle_kind="gravel")
    with pytest.raises(InvalidConfig):
        particle_kind(None)


def test_ideal_frames_unchanged_and_realistic_frames_degraded():
    with HerdingCell(CellConfig(particles=74)) as cell:
        cell.reset(seed=1000)
        ideal = cell.render()
        assert cell.effects.is_ideal
        assert np.array_equal(ideal, cell.camera.render(cell.client))  # no effect applied
    with HerdingCell(CellConfig(particles=74, camera_preset="realistic")) as cell:
        cell.reset(seed=1000)
        first, second = cell.render(), cell.render()
        effects = cell.effects
        calibration = cell.calibration
    assert not effects.is_ideal and calibration.distortion == effects.distortion
    assert not np.array_equal(first, ideal)
    assert not np.array_equal(first, second)  # new sensor noise in every frame
    # the lens moves an off-centre point as its model says (independent: undistort back)
    seen = calibration.to_image(np.array([[0.15, 0.2]]))
    ideal_px = undistort_pixels(calibration.K, calibration.distortion, seen)
    from planner.calibration import table_to_pixels

    np.testing.assert_allclose(
        ideal_px, table_to_pixels(calibration.H_table_pixel, [[0.15, 0.2]]), atol=1e-6
    )


@pytest.mark.parametrize("kind", ["pale", "dark"])
def test_kinds_load_their_colours_and_sizes_and_are_seen(kind):
    spec = KINDS[kind]
    with HerdingCell(
        CellConfig(particles=80, particle_kind=kind, camera_preset="realistic")
    ) as cell:
        obs, _ = cell.reset(seed=1001)
        c = cell.client
        ids = [int(b) for b in cell._world.particles]  # noqa: SLF001 - inspect the bodies
        colours = {tuple(round(x, 2) for x in c.getVisualShapeData(b)[0][7][:3]) for b in ids}
        frame, calibration, ws = cell.render(), cell.calibration, cell.workspace
    nominal = ws.particle_radius_m
    # a sphere resting on the table has its centre one radius up: the heights are the radii
    heights = np.sort(obs.particles[obs.on_table, 2])[: int(0.8 * np.sum(obs.on_table))]
    assert heights.min() >= 0.9 * nominal - 2e-4
    assert np.percentile(heights, 75) - np.percentile(heights, 25) > 0.05 * nominal
    assert colours <= {tuple(round(x, 2) for x in rgb) for rgb in spec.colours}
    truth = obs.particles[obs.on_table, :2]
    found = centres_from_image(frame, calibration, ws)
    assert abs(len(found) - len(truth)) <= 0.02 * len(truth)


def test_table1_reports_the_held_out_seeds_by_default():
    import argparse

    from sheepdog.commands import table1 as command
    from twin.table1 import DEVELOPMENT_SEEDS, TEST_SEEDS

    parser = argparse.ArgumentParser()
    command.register(parser.add_subparsers())
    args = parser.parse_args(["table1"])
    assert args.seeds == TEST_SEEDS == command.TEST_SEEDS
    assert set(range(*TEST_SEEDS)).isdisjoint(range(*DEVELOPMENT_SEEDS))
    assert parser.parse_args(["table1", "--camera", "realistic"]).camera == "realistic"


@pytest.mark.parametrize("preset", ["ideal", "realistic"])
@pytest.mark.parametrize("seed", [1000, 1002, 1004])
def test_a_straggler_on_the_gate_edge_is_seen(preset, seed):
    """A lone candy balanced on the gate's edge (its centre 0.5-2 mm inside, anywhere along
    the opening) is seen on the table by perception and by the vision check, through each
    seed's own realistic camera (once 2 of 5 test-seed episodes ended with it left)."""
    from planner.tasks.vision import VisionCheck
    from twin.perceive import centres_from_image

    with HerdingCell(CellConfig(particles=74, camera_preset=preset)) as cell:
        for inside, y in [(0.0005, 0.01), (0.002, -0.068), (0.0005, 0.05), (0.002, -0.03)]:
            cell.reset(seed=seed)
            ws = cell.workspace
            body = int(cell._world.particles[0])  # noqa: SLF001 - place one particle by hand
            spot = (ws.gate_x - inside, y, ws.particle_radius_m)
            cell.client.resetBasePositionAndOrientation(body, spot, (0, 0, 0, 1))
            frame, calibration = cell.render(), cell.calibration
            found = centres_from_image(frame, calibration, ws)
            assert np.min(np.linalg.norm(found - np.array(spot[:2]), axis=1)) < 0.003
            check = VisionCheck(workspace=ws, calibration=calibration).check(frame)
            seen = calibration.to_table(check.centres_px)
            assert np.min(np.linalg.norm(seen - np.array(spot[:2]), axis=1)) < 0.003
