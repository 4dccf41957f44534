"""Shared fixtures: scene stand-ins (the fake chat server ``fake_chat`` is in tests/conftest.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from planner.tasks.knowledge_graph import observe
from planner.tasks.state import TaskState
from planner.workspace import default_workspace


def stand_in_group(count, centroid, cohesiveness, density=0.6, area=0.01):
    """A group with the attributes the knowledge graph reads (values chosen by the test)."""
    return SimpleNamespace(
        particle_count=count,
        centroid=np.array(centroid, dtype=float),
        cohesion=SimpleNamespace(
            density=density,
            regularity=cohesiveness / density,
            cohesiveness=cohesiveness,
        ),
        area=area,
        occupied_area=area * density,
    )


def stand_in_scene(*groups):
    return SimpleNamespace(groups=tuple(groups), frame="table")


def graph_of(groups=(), state=None, **kwargs):
    """Knowledge graph of stand-in groups in the default cell."""
    return observe(stand_in_scene(*groups), default_workspace(), state or TaskState(), **kwargs)


@pytest.fixture
def workspace():
    return default_workspace()


@pytest.fixture(scope="session")
def cell():
    """Helpers: ``cell.group(count, centroid, cohesiveness)``, ``cell.graph(groups, state)``."""
    return SimpleNamespace(group=stand_in_group, scene=stand_in_scene, graph=graph_of)
