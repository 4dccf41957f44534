"""Batched scenes equal the single-scene path, scene by scene (planner.batch)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.batch as batch_mod
from planner.batch import InvalidScene, link_pairs_batch, scenes_from_particles
from planner.batch.layout import validate_batch
from planner.errors import InvalidInput, NoParticlesFound
from planner.outline import link_pairs
from planner.scene import Scene, scene_from_particles
from planner.synthetic import hex_pile as synthetic_hex_pile

R = 0.0065  # particle radius, metres


def assert_same_scene(got: Scene, want: Scene, rel: float = 1e-9) -> None:
    """Same groups in the same order; arrays and numbers equal within ``rel`` of the scale."""
    assert got.frame == want.frame
    assert got.particle_radius == want.particle_radius
    assert len(got.groups) == len(want.groups)
    for g, w in zip(got.groups, want.groups, strict=True):
        scale = float(np.max(np.abs(w.contour))) + w.particle_radius
        np.testing.assert_array_equal(g.particles, w.particles)
        assert g.particle_radius == w.particle_radius
        assert g.samples == w.samples
        np.testing.assert_allclose(g.contour, w.contour, rtol=0, atol=rel * scale)
        assert g.fourier.harmonics == w.fourier.harmonics
        np.testing.assert_allclose(
            g.fourier.coefficients, w.fourier.coefficients, rtol=0, atol=rel * scale
        )
        assert g.area == pytest.approx(w.area, rel=rel, abs=rel * scale * scale)
        assert g.occupied_area == pytest.approx(w.occupied_area, rel=1e-12)
        np.testing.assert_allclose(g.centroid, w.centroid, rtol=0, atol=rel * scale)
        for field in ("density", "regularity", "cohesiveness"):
            assert getattr(g.cohesion, field) == pytest.approx(
                getattr(w.cohesion, field), rel=rel, abs=rel
            )


def assert_batch_matches(states, radii, harmonics=5, samples=64, min_particles=3) -> None:
    got = scenes_from_particles(states, radii, harmonics, samples, min_particles)
    count = len(states)
    per = lambda v: v if isinstance(v, list) else [v] * count  # noqa: E731
    for k, (state, r, h, n) in enumerate(
        zip(states, per(radii), per(harmonics), per(samples), strict=True)
    ):
        want = scene_from_particles(state, r, h, n, min_particles)
        try:
            assert_same_scene(got[k], want)
        except AssertionError as exc:
            raise AssertionError(f"scene {k} differs: {exc!r}") from exc


def random_scene(rng: np.random.Generator, n: int, radius: float, spread: float) -> np.ndarray:
    """n centres scattered over a square of half-side ``spread`` times the pile's size."""
    half = spread * radius * math.sqrt(n) * 1.5
    return rng.uniform(-half, half, (n, 2)) + rng.uniform(-1.0, 1.0, 2)


@settings(max_examples=40)
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(1, 6),
    harmonics=st.integers(1, 12),
    samples=st.integers(8, 160),
)
def test_batch_equals_single_scenes(seed, count, harmonics, samples):
    rng = np.random.default_rng(seed)
    states, radii = [], []
    for _ in range(count):
        radius = float(rng.uniform(0.002, 0.02))
        states.append(random_scene(rng, int(rng.integers(3, 90)), radius, rng.uniform(0.3, 3.0)))
        radii.append(radius)
    assert_batch_matches(states, radii, harmonics, samples)


@settings(max_examples=15)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(1, 4))
def test_batch_equals_single_scenes_per_scene_options(seed, count):
    rng = np.random.default_rng(seed)
    states = [random_scene(rng, int(rng.integers(3, 60)), R, 1.0) for _ in range(count)]
    harmonics = [int(h) for h in rng.integers(1, 40, count)]  # 32+ resamples at 512 points
    samples = [int(n) for n in rng.integers(3, 300, count)]
    assert_batch_matches(states, R, harmonics, samples)


def hex_pile(n: int, radius: float, jitter: float = 0.0, seed: int = 0) -> np.ndarray:
    return synthetic_hex_pile(n, radius) + np.random.default_rng(seed).normal(
        scale=jitter, size=(n, 2)
    )


def test_one_group_per_scene_batch_of_piles():
    states = [hex_pile(140, R, 0.002, seed=s) + [0.01 * s, 0.0] for s in range(16)]
    got = scenes_from_particles(states, R)
    assert [len(s.groups) >= 1 for s in got] == [True] * 16
    assert_batch_matches(states, R)
    compact = [hex_pile(140, R, 1e-5, seed=s) for s in range(3)]
    assert all(len(s.groups) == 1 for s in scenes_from_particles(compact, R))
    assert_batch_matches(compact, R)


def test_many_groups_and_mixed_sizes_and_radii():
    rng = np.random.default_rng(7)
    states = [
        random_scene(rng, 400, 0.004, 4.0),  # hundreds of small groups, many of equal size
        hex_pile(3, 0.05),  # three big touching discs
        random_scene(rng, 12, 0.001, 1.0),
        hex_pile(60, 0.01, 0.003, seed=2),
    ]
    radii = [0.004, 0.05, 0.001, 0.01]
    got = scenes_from_particles(states, radii)
    assert len(got[0].groups) > 50
    assert_batch_matches(states, radii)


def test_bridged_pairs_and_a_group_inside_a_ring():
    d = 2 * R
    pair = np.array([[0.0, 0.0], [d + 0.85 * d, 0.0], [0.0, d], [d + 0.85 * d, d]])  # bridges
    ring_r = 8 * R
    angles = np.linspace(0, 2 * math.pi, 26, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles)]) * ring_r
    inside = np.array([[0.0, 0.0], [d, 0.0], [0.5 * d, 0.8 * d]])
    states = [pair, np.vstack([ring, inside]), np.vstack([inside, ring])]
    got = scenes_from_particles(states, R, min_particles=1)
    assert len(got[0].groups) == 1
    assert [g.particle_count for g in got[1].groups] == [26, 3]
    assert_batch_matches(states, R, min_particles=1)


def test_scenes_on_several_canvases(monkeypatch):
    rng = np.random.default_rng(3)
    wide = np.vstack([hex_pile(20, R), hex_pile(20, R) + [5.0, 0.0]])  # 5 m wide: a coarser raster
    states = [hex_pile(50, R, 0.002), wide, random_scene(rng, 30, R, 1.5)]
    assert_batch_matches(states, R)
    monkeypatch.setattr(batch_mod, "CANVAS_PIXELS", 1000)  # one tile per canvas
    assert_batch_matches(states, R)


def test_link_pairs_batch_matches_link_pairs():
    rng = np.random.default_rng(5)
    scenes = [rng.uniform(0, 20, (int(n), 2)) for n in (3, 40, 700, 1)]
    radii = np.array([1.0, 1.5, 0.7, 1.0])
    bounds = np.concatenate([[0], np.cumsum([s.shape[0] for s in scenes])])
    got = link_pairs_batch(np.concatenate(scenes), bounds, radii)
    want = np.vstack([link_pairs(s, r) + b for s, r, b in zip(scenes, radii, bounds, strict=False)])
    np.testing.assert_array_equal(got, want)


def test_invalid_scene_is_named_by_index():
    good = hex_pile(10, R)
    cases = [
        ([good, [[0.0, 0.0], [1.0, math.nan], [2.0, 0.0]]], R, InvalidInput),
        ([good, good, [[0.0, 0.0]]], R, NoParticlesFound),
        ([good, good[:, :1]], R, InvalidInput),
        ([good, good], [R, -1.0], InvalidInput),
        # valid alone for pydantic, but 1e6 m apart the raster is coarser than the radius
        ([good, [[0.0, 0.0], [1e5, 0.0], [0.0, 1e5]]], [R, 1e-5], InvalidInput),
    ]
    for states, radii, kind in cases:
        with pytest.raises(InvalidScene) as info:
            scenes_from_particles(states, radii)
        assert info.value.index == len(states) - 1
        assert isinstance(info.value.error, kind)
        assert str(info.value).startswith(f"scene {len(states) - 1}: ")
        with pytest.raises(kind):  # the single-scene path refuses it too
            radius = radii if isinstance(radii, float) else radii[-1]
            scene_from_particles(states[-1], radius)
    with pytest.raises(InvalidScene, match="scene 1: harmonics"):
        scenes_from_particles([good, good], R, harmonics=[5, 0])


def test_batch_level_errors():
    with pytest.raises(InvalidInput, match="at least one scene"):
        scenes_from_particles([], R)
    with pytest.raises(InvalidInput, match="2 values"):
        scenes_from_particles([hex_pile(5, R)] * 2, [R, R, R])
    with pytest.raises(InvalidInput, match="min_particles"):
        scenes_from_particles([hex_pile(5, R)], R, min_particles=0)


def test_inputs_are_not_modified():
    states = [hex_pile(30, R, 0.001, seed=1)]
    before = states[0].copy()
    scenes_from_particles(states, R)
    np.testing.assert_array_equal(states[0], before)


def test_wide_scene_has_its_own_pixel_radius():
    wide = np.vstack([hex_pile(20, R), hex_pile(20, R) + [5.0, 0.0]])
    geometry = validate_batch([hex_pile(20, R), wide], R, 5, 64, 3, 8.0)
    assert geometry.radius_px[0] == 8.0
    assert 1.0 < geometry.radius_px[1] < 8.0
    assert len(batch_mod._canvases(geometry)) == 2
