"""Shared fixtures of the twin tests: small, seeded cells that are always closed."""

from __future__ import annotations

import numpy as np
import pytest

from twin.cell import CellConfig, HerdingCell


@pytest.fixture
def make_cell():
    """Factory ``make_cell(**config_fields) -> HerdingCell``; every cell is closed after."""
    cells: list[HerdingCell] = []

    def factory(**fields) -> HerdingCell:
        fields.setdefault("particles", 74)
        cell = HerdingCell(CellConfig(**fields))
        cells.append(cell)
        return cell

    yield factory
    for cell in cells:
        cell.close()


@pytest.fixture
def state_of():
    """``state_of(cell)``: every particle's and tool's pose as one flat array."""
    return _state_of


@pytest.fixture
def push_through_gate():
    """``push_through_gate(obs)``: a push path through the particles to the gate."""
    return _push_through_gate


def _state_of(cell: HerdingCell) -> np.ndarray:
    """Every particle's and tool's base position and orientation, one flat array."""
    c = cell.client
    bodies = list(cell._world.particles) + list(cell._world.tools.values())
    out = []
    for body in bodies:
        pos, quat = c.getBasePositionAndOrientation(int(body))
        out.extend(pos)
        out.extend(quat)
    return np.array(out)


def _push_through_gate(obs) -> np.ndarray:
    """A push path from behind the particles' centroid to just past the gate (table frame)."""
    c = obs.particles[:, :2].mean(axis=0)
    start = np.array([max(c[0] - 0.10, -0.35), c[1]])
    return np.array([start, c, [0.21, 0.0]])
