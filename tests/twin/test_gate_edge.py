"""A straggler on the gate's edge, next to the candies already delivered, in the twin's frames.

Test seed 1008 (``string`` layout) once ended ``done`` with a candy on the table: balanced on
the gate's edge, it touched the delivered candies in the image, its blob's peak was pulled
past the gate and the vision check (and the loop's perception) took it for a delivered one.
Here the twin renders that situation by hand: one candy on the edge, two rows of delivered
candies in the box behind it (their heights chosen so they show right at the table's edge),
and the truth is the twin's own count of candies on the table.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.tasks.vision import VisionCheck
from twin.cell import CellConfig, HerdingCell
from twin.perceive import centres_from_image
from twin.physics import PhysicsSettings

STILL = PhysicsSettings(dormancy=False)  # candies placed by hand (frozen ones ignore it)

# (how far inside the edge, y, height of the first delivered row, gap behind the gate), metres;
# the old code missed the straggler in each (ideal camera)
CASES = [
    (0.0005, -0.06, -0.0275, 0.0003),
    (0.0014, 0.0, -0.015, 0.002),
    (0.003, 0.03, -0.0275, 0.002),
]


def frame_with_straggler(preset, inside, y, z, gap, straggler=True, last=False):
    """The cell's observation, calibration, workspace and the straggler's (x, y); without
    ``straggler`` that candy joins the delivered ones; with ``last`` every other candy is
    delivered too (the rest deep in the box, apart), so the straggler is the only one on
    the table."""
    physics = STILL if last else PhysicsSettings()
    with HerdingCell(CellConfig(particles=74, camera_preset=preset, physics=physics)) as cell:
        cell.reset(seed=1002)
        ws, r = cell.workspace, cell.workspace.particle_radius_m
        bodies = [int(b) for b in cell._world.particles]  # noqa: SLF001 - place them by hand
        spot = (ws.gate_x - inside, y, r) if straggler else (ws.gate_x + 0.1, y, -0.05)
        cell.client.resetBasePositionAndOrientation(bodies[0], spot, (0, 0, 0, 1))
        k = 1
        for row in range(2):
            for yy in np.arange(-0.07, 0.0701, 2 * r):
                p = (ws.gate_x + r + gap + 2 * r * row, float(yy) + r * row, z - 2 * r * row)
                cell.client.resetBasePositionAndOrientation(bodies[k], p, (0, 0, 0, 1))
                k += 1
        for i, b in enumerate(bodies[k:] if last else ()):
            p = (ws.gate_x + 0.06 + 0.015 * (i % 6), -0.06 + 0.015 * (i // 6), -0.05)
            cell.client.resetBasePositionAndOrientation(b, p, (0, 0, 0, 1))
        obs = cell.observe(render=True)
        return obs, cell.calibration, ws, np.array(spot[:2])


def near_gate(xy, ws):
    r = ws.particle_radius_m
    return (xy[:, 0] > ws.gate_x - 3 * r) & (np.abs(xy[:, 1]) < ws.gate_opening_m / 2)


@pytest.mark.parametrize("preset", ["ideal", "realistic"])
@pytest.mark.parametrize("case", CASES)
def test_a_straggler_touching_delivered_candies_is_seen(preset, case):
    obs, calibration, ws, spot = frame_with_straggler(preset, *case)
    truth = int(np.sum(obs.on_table))
    assert truth == 74 - 22  # the straggler and the pile; 22 delivered
    found = centres_from_image(obs.image, calibration, ws)
    assert np.min(np.linalg.norm(found - spot, axis=1)) < ws.particle_radius_m
    assert int(np.sum(near_gate(found, ws))) == 1  # no delivered candy taken for one
    assert abs(found.shape[0] - truth) <= 0.02 * truth
    # the vision check sees what perception sees, through the same calibration
    check = VisionCheck(workspace=ws, calibration=calibration).check(obs.image)
    assert abs(check.on_table - truth) <= 0.02 * truth
    seen = calibration.to_table(check.centres_px)
    assert np.min(np.linalg.norm(seen - spot, axis=1)) < 2 * ws.particle_radius_m


@pytest.mark.parametrize("preset", ["ideal", "realistic"])
def test_delivered_candies_alone_are_not_on_the_table(preset):
    obs, calibration, ws, _ = frame_with_straggler(preset, *CASES[0], straggler=False)
    truth = int(np.sum(obs.on_table))
    assert truth == 74 - 23
    found = centres_from_image(obs.image, calibration, ws)
    assert not np.any(near_gate(found, ws))
    check = VisionCheck(workspace=ws, calibration=calibration).check(obs.image)
    assert not np.any(near_gate(calibration.to_table(check.centres_px), ws))


@pytest.mark.parametrize("preset", ["ideal", "realistic"])
def test_few_candies_left_beside_a_full_gate_are_all_seen(preset):
    """Test seed 1008 (kinematic, ``string``): 13 candies left, the delivered ones seen all
    along the gate's opening; their ridge in the strip beyond the table's edge outnumbered the
    13 candies' peaks, set the radius, and the 13 were dropped as too thick (walls): the
    check saw none and the episode ended ``done`` with 11 on the table."""
    with HerdingCell(CellConfig(particles=74, camera_preset=preset)) as cell:
        obs, _ = cell.reset(seed=1002)
        ws, r = cell.workspace, cell.workspace.particle_radius_m
        bodies = [int(b) for b in cell._world.particles]  # noqa: SLF001 - place them by hand
        on_table = obs.particles[:, :2]
        keep = np.argsort(on_table[:, 0])[:10]  # ten stay where they are
        spots = [(ws.gate_x - 0.001, 0.066, r), (ws.gate_x - 0.001, -0.066, r)]  # at the ends
        k = 0
        for i, body in enumerate(bodies):
            if i in keep:
                continue
            if k < len(spots):
                p = spots[k]
            elif k < len(spots) + 3 * 18:  # three rows heaped up along the opening
                row, col = divmod(k - len(spots), 18)
                p = (ws.gate_x + r + 0.0005 + 1.6 * r * row, -0.072 + 0.144 * col / 17,
                     -0.005 - 1.2 * r * row)  # fmt: skip
            else:  # deeper in the box, out of sight
                p = (ws.gate_x + 0.08, -0.1 + 0.004 * (k % 50), -0.05)
            cell.client.resetBasePositionAndOrientation(body, p, (0, 0, 0, 1))
            k += 1
        obs = cell.observe(render=True)
        calibration = cell.calibration
    truth = int(np.sum(obs.on_table))
    assert truth == 12
    found = centres_from_image(obs.image, calibration, ws)
    assert found.shape[0] == truth
    check = VisionCheck(workspace=ws, calibration=calibration).check(obs.image)
    assert check.on_table == truth


@pytest.mark.parametrize("preset", ["ideal", "realistic"])
def test_the_last_candy_on_the_gate_edge_beside_a_heaped_box_is_seen(preset):
    """Test seed 1002 (arms) ended ``done`` with its last candy on the gate's edge by a
    wall's end (0.1966, -0.0565): with no other candy on the table the typical blob peak
    came from delivered candies cut by the table's edge (3.0 px, against 5 for a whole
    disc), so the straggler's whole disc was dropped as "too thick" (a wall). The typical
    peak is taken on the table, not on the gate's strip beyond its edge."""
    obs, calibration, ws, spot = frame_with_straggler(
        preset, 0.0034, -0.0565, -0.0275, 0.0003, last=True
    )
    assert int(np.sum(obs.on_table)) == 1
    found = centres_from_image(obs.image, calibration, ws)
    assert found.shape[0] == 1 and np.linalg.norm(found[0] - spot) < ws.particle_radius_m
    check = VisionCheck(workspace=ws, calibration=calibration).check(obs.image)
    assert check.on_table == 1
