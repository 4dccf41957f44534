"""Every model in urdf/ loads by its package-relative path and steps."""

from __future__ import annotations

import pybullet
import pytest
from pybullet_utils import bullet_client

from twin.assets import MODELS, urdf_path, urdf_root
from twin.errors import InvalidConfig


@pytest.mark.parametrize("model", MODELS)
def test_every_model_loads_and_steps(model, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # paths must not depend on the working directory
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        fixed = model not in ("particle", "t_tool")
        body = c.loadURDF(str(urdf_path(model)), [0, 0, 0.2], useFixedBase=fixed)
        for _ in range(10):
            c.stepSimulation()
        pos, _ = c.getBasePositionAndOrientation(body)
        assert all(abs(v) < 10 for v in pos)
    finally:
        c.disconnect()


def test_one_folder_per_model():
    folders = sorted(p.name for p in urdf_root().iterdir() if p.is_dir())
    assert folders == sorted(MODELS)


def test_disc_variant_exists():
    assert urdf_path("particle", "disc").is_file()


def test_unknown_model_is_rejected():
    with pytest.raises(InvalidConfig, match="unknown model"):
        urdf_path("robot_dog")
    with pytest.raises(InvalidConfig, match="does not exist"):
        urdf_path("particle", "cube")
