"""The raster renderer against PyBullet's TinyRenderer on the same scenes.

TinyRenderer is the independent reference: the same bodies, camera K and pose drawn by
Bullet's own rasteriser. The raster frame must put every particle where TinyRenderer (and the
pinhole projection) does, cover the same particle pixels, give perception the same count,
and draw what occludes particles (tools, arms) over them.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planner.perception import detect_particles
from planner.scene import scene_from_image
from planner.tasks.actions import Grasp
from twin.camera import TopDownCamera
from twin.errors import InvalidConfig, InvalidOption, UnsupportedShape


def _particle_mask(img: np.ndarray) -> np.ndarray:
    """Saturated pixels: the candies (the cell's table, walls, tools and arms are grey)."""
    return cv2.cvtColor(img, cv2.COLOR_RGB2HSV)[:, :, 1] > 255 / 3


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def _both(cell) -> tuple[np.ndarray, np.ndarray]:
    return cell.camera.render(cell.client, "tiny"), cell.camera.render(cell.client, "raster")


@pytest.mark.parametrize(("layout", "n", "seed"), [("random", 140, 2), ("blob", 140, 3)])
def test_raster_matches_tinyrenderer(make_cell, layout, n, seed):
    cell = make_cell(particles=n, layout=layout)
    obs, _ = cell.reset(seed=seed)
    tiny, raster = _both(cell)
    assert raster.shape == tiny.shape == (480, 640, 3) and raster.dtype == np.uint8
    assert _iou(_particle_mask(tiny), _particle_mask(raster)) >= 0.9
    # per-particle centres: each detection near a projected true centre, in both frames
    truth = cell.camera.project(obs.particles)
    found = []
    for img in (tiny, raster):
        det = detect_particles(img).centres_px
        d = np.linalg.norm(truth[:, None, :] - det[None], axis=-1)
        assert len(det) == n and len(set(d.argmin(axis=1).tolist())) == n
        assert np.all(d.min(axis=1) < 0.6)
        found.append(det[d.argmin(axis=1)])
    assert np.all(np.linalg.norm(found[0] - found[1], axis=1) < 0.75)  # measured <= 0.57
    H = cell.camera.H_table_pixel
    counts = [scene_from_image(img, H_table_pixel=H).particle_count for img in (tiny, raster)]
    assert counts[0] == counts[1] == n


def test_tool_over_particles_hides_them_in_both(make_cell):
    cell = make_cell(particles=140, layout="blob")
    obs, _ = cell.reset(seed=1)
    cell.step(Grasp("left"))
    c, tool = cell.client, cell._world.tools["left"]
    centre = obs.particles[:, :2].mean(axis=0)
    c.resetBasePositionAndOrientation(tool, [centre[0], centre[1], 0.09], [0, 0, 0, 1])
    tiny, raster = _both(cell)
    mt, mr = _particle_mask(tiny), _particle_mask(raster)
    assert _iou(mt, mr) >= 0.9
    # the grip plate (r = 2 cm, top at 0.185 m + tooltip z) covers the pile's centre
    u, v = np.round(cell.camera.project(np.array([[*centre, 0.0065]]))[0]).astype(int)
    assert not mr[v - 3 : v + 4, u - 3 : u + 4].any()
    assert not mt[v - 3 : v + 4, u - 3 : u + 4].any()
    grey = np.abs(tiny.astype(int) - raster).max(axis=2) <= 12
    assert grey.mean() >= 0.97


def test_arms_drawn_like_tinyrenderer(make_cell):
    cell = make_cell(particles=140, layout="blob", mode="arms")
    cell.reset(seed=1)
    cell.step(Grasp("left"))
    tiny, raster = _both(cell)
    assert _iou(_particle_mask(tiny), _particle_mask(raster)) >= 0.9
    close = np.abs(tiny.astype(int) - raster).max(axis=2) <= 12
    assert close.mean() >= 0.95
    # the arms cover the image's top and bottom edges in both (the table would be ~156)
    for img in (tiny, raster):
        assert np.abs(img[0:5, 120:200].astype(int) - 156).mean() > 20


def test_static_layer_follows_moved_and_rebuilt_scenes(make_cell):
    cell = make_cell(particles=74, layout="random")
    cell.reset(seed=0)
    first = cell.render()
    cell.reset(seed=5)  # same static cell, other particles
    tiny, raster = _both(cell)
    assert not np.array_equal(first, raster)
    assert _iou(_particle_mask(tiny), _particle_mask(raster)) >= 0.9
    gate = cell._world.gate
    cell.client.resetBasePositionAndOrientation(gate, [-0.25, 0.0, 0.0], [0, 0, 0, 1])
    tiny, raster = _both(cell)
    close = np.abs(tiny.astype(int) - raster).max(axis=2) <= 12
    assert close.mean() >= 0.97
    assert not np.array_equal(raster, first)


def test_raster_is_deterministic_and_the_default(make_cell):
    cell = make_cell(particles=74)
    cell.reset(seed=4)
    a = cell.render()
    np.testing.assert_array_equal(a, cell.camera.render(cell.client, "raster"))
    np.testing.assert_array_equal(a, cell.render())


def test_unsupported_shapes_and_bad_names_are_rejected(make_cell):
    with pytest.raises(InvalidConfig, match="renderer"):
        TopDownCamera(renderer="egl")
    with pytest.raises(InvalidConfig, match="renderer"):
        make_cell(renderer="opengl")
    cell = make_cell(particles=74)
    cell.reset(seed=0)
    with pytest.raises(InvalidOption, match="renderer"):
        cell.camera.render(cell.client, "gl")
    c = cell.client
    c.createMultiBody(0, -1, c.createVisualShape(c.GEOM_PLANE, planeNormal=[0, 0, 1]))
    with pytest.raises(UnsupportedShape, match="type"):
        cell.render()
    assert cell.camera.render(c, "tiny").shape == (480, 640, 3)


def test_general_shapes_and_frames_match_tinyrenderer(make_cell):
    # bodies off the candies' fast path: a sphere off its base frame with an offset centre of
    # mass, a capsule and a tilted box, each in its own saturated colour
    cell = make_cell(particles=74, layout="random")
    cell.reset(seed=0)
    c = cell.client
    for body in cell._world.particles:  # only the cell and the three shapes below
        c.removeBody(int(body))
    colours = {"sphere": [0, 1, 1, 1], "capsule": [1, 0, 1, 1], "box": [1, 1, 0, 1]}
    sphere = c.createVisualShape(
        c.GEOM_SPHERE, radius=0.03, rgbaColor=colours["sphere"], visualFramePosition=[0.04, 0, 0]
    )
    c.createMultiBody(
        0.1,
        -1,
        sphere,
        [-0.2, 0.15, 0.1],
        c.getQuaternionFromEuler([0, 0, 0.8]),
        baseInertialFramePosition=[0.01, 0.02, 0],
    )
    capsule = c.createVisualShape(
        c.GEOM_CAPSULE, radius=0.015, length=0.12, rgbaColor=colours["capsule"]
    )
    c.createMultiBody(0.1, -1, capsule, [0.0, -0.15, 0.12], c.getQuaternionFromEuler([1.2, 0, 0.4]))
    box = c.createVisualShape(c.GEOM_BOX, halfExtents=[0.05, 0.02, 0.01], rgbaColor=colours["box"])
    c.createMultiBody(0.1, -1, box, [0.05, 0.1, 0.15], c.getQuaternionFromEuler([0.5, 0.3, 1.0]))
    tiny, raster = _both(cell)
    for name, rgba in colours.items():
        want = np.array(rgba[:3]) * 255
        masks = []
        for img in (tiny, raster):
            # the shape's hue at any brightness: both other channels near 0 where want is 0
            off = want == 0
            masks.append((img[:, :, off].max(axis=2) < 40) & (img[:, :, ~off].min(axis=2) > 60))
        assert masks[0].sum() > 300, name
        assert _iou(*masks) >= 0.85, name
