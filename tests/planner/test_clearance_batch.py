"""``planner.feasibility.clearance_many`` measures every box at once: the same bits as one
box at a time (``_box_distance``'s operations), and a slab's distance in closed form."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cell_layout import default_layout
from planner.feasibility import SAMPLE_M, Box, cell_boxes, clearance_many
from planner.reach import ArmModel
from planner.workspace import default_workspace

LAYOUT = default_layout()
MODEL = ArmModel(LAYOUT.mount("left"), LAYOUT)
OTHER = ArmModel(LAYOUT.mount("right"), LAYOUT)
BOXES = cell_boxes(default_workspace(), LAYOUT)


def _points(model: ArmModel, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The capsules' sample points (k, p, 3) and radii (p,), as ``clearance_many`` samples."""
    f = model.frames_many(qs)
    a, b = f[:, :-1], f[:, 1:]
    lengths = np.linalg.norm(b[0] - a[0], axis=1)
    pts, rad = [], []
    for j, r in enumerate(np.asarray(model.capsules(qs[0])[1])):
        n = max(2, int(np.ceil(lengths[j] / SAMPLE_M)) + 1)
        t = np.linspace(0, 1, n)[None, :, None]
        pts.append(a[:, j, None] + t * (b[:, j] - a[:, j])[:, None])
        rad.append(np.full(n, r))
    return np.concatenate(pts, axis=1), np.concatenate(rad)


def _one_box_at_a_time(model, qs, boxes, other):
    """The reference: each box's signed distance by itself, then the other arm's segments."""
    P, R = _points(model, qs)
    cols, names = [], []
    for box in boxes:
        lo, hi = np.asarray(box.lo), np.asarray(box.hi)
        d = np.maximum(np.maximum(lo - P, 0), np.maximum(P - hi, 0))
        outside = np.linalg.norm(d, axis=2)
        inside = np.min(np.minimum(P - lo, hi - P), axis=2)
        dist = np.where(np.all((lo <= P) & (hi >= P), axis=2), -inside, outside)
        cols.append(np.min(dist - R, axis=1))
        names.append(box.name)
    if other is not None:
        for (a, b), r in zip(*other, strict=True):
            ab = b - a
            t = np.clip(((P - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
            dist = np.linalg.norm(P - (a + t[..., None] * ab), axis=2)
            cols.append(np.min(dist - R - r, axis=1))
            names.append("the other arm")
    if not cols:
        return np.full(len(qs), np.inf), [""] * len(qs)
    M = np.column_stack(cols)
    j = np.argmin(M, axis=1)
    return M[np.arange(len(qs)), j], [names[i] for i in j]


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(1, 40),
    n_boxes=st.integers(0, len(BOXES)),
    with_other=st.booleans(),
)
def test_all_boxes_at_once_give_the_bits_of_one_box_at_a_time(seed, k, n_boxes, with_other):
    """Random joints (many links inside the table or a wall), any number of the cell's
    boxes, with and without the other arm: the same distances, bit for bit, and names."""
    rng = np.random.default_rng(seed)
    qs = rng.uniform(-np.pi, np.pi, (k, 6))
    other = OTHER.capsules(rng.uniform(-np.pi, np.pi, 6)) if with_other else None
    boxes = BOXES[:n_boxes]
    dists, names = clearance_many(MODEL, qs, boxes, other)
    ref_d, ref_names = _one_box_at_a_time(MODEL, qs, boxes, other)
    np.testing.assert_array_equal(dists, ref_d)
    assert names == ref_names


def test_a_wide_slab_is_as_far_as_the_lowest_capsule_surface():
    """A slab under everything (top at z = -1 m, 100 m wide): each solution's clearance is
    the lowest sample point's height above the slab less its capsule's radius; inside a
    slab from 5 m down to 10 m up (the links are within a metre of z = 0), minus the depth
    to its nearer face, the bottom."""
    rng = np.random.default_rng(5)
    qs = rng.uniform(-np.pi, np.pi, (12, 6))
    P, R = _points(MODEL, qs)
    below = Box("slab", (-50.0, -50.0, -5.0), (50.0, 50.0, -1.0))
    d, names = clearance_many(MODEL, qs, (below,))
    np.testing.assert_allclose(d, np.min(P[..., 2] + 1.0 - R, axis=1), atol=1e-12)
    assert set(names) == {"slab"}
    around = Box("slab", (-50.0, -50.0, -5.0), (50.0, 50.0, 10.0))
    d, _ = clearance_many(MODEL, qs, (around,))
    np.testing.assert_allclose(d, np.min(-(P[..., 2] + 5.0) - R, axis=1), atol=1e-12)
