"""Config validation: the example loads; each bad key fails naming it (exit 2 on the CLI)."""

from __future__ import annotations

import copy
import tomllib

import cv2
import numpy as np
import pytest

from clients.config import MODEL_RATE_HZ, load_config, parse_config
from clients.errors import ConfigError
from sheepdog.cli import main


def test_example_config_is_complete(example_dict):
    from planner.cell_layout import default_layout

    cfg = parse_config(example_dict)
    assert set(cfg.arms) == {"left", "right"}
    assert cfg.arms["left"].rate_hz == 125.0  # CB-series UR3
    assert MODEL_RATE_HZ["UR3e"] == 500.0
    assert cfg.camera.source == "twin" and cfg.planning.timeout_s == 20.0
    for arm in ("left", "right"):  # the mounts and racks are the layout's (the twin's)
        mount = default_layout().mount(arm)
        assert "T_base_table" not in example_dict["arms"][arm]
        T = cfg.arms[arm].T_base_table
        np.testing.assert_allclose(T[:3, :3] @ mount.base_xyz + T[:3, 3], 0, atol=1e-12)
        # the rack pose: TCP tool.height_m above the rack point, tool z straight down
        T_tb = np.linalg.inv(T)
        rack = np.array(cfg.arms[arm].rack_pose)
        np.testing.assert_allclose(
            T_tb[:3, :3] @ rack[:3] + T_tb[:3, 3], [*mount.rack_xy, cfg.tool.height_m], atol=1e-12
        )
        tool_z = T_tb[:3, :3] @ cv2.Rodrigues(rack[3:])[0][:, 2]
        np.testing.assert_allclose(tool_z, [0, 0, -1], atol=1e-9)


def test_the_documented_custom_mount_is_the_tests_custom_mount(example_path):
    """The custom mount the example documents in a comment parses as given (and is the one
    ``conftest.CUSTOM_MOUNTS`` tests run on)."""
    from tests.clients.conftest import CUSTOM_MOUNTS

    text = example_path.read_text()
    block = text[text.index("#   custom_mount") : text.index("[arms.right]")]
    snippet = "\n".join(line.removeprefix("#   ") for line in block.splitlines() if line.strip())
    left = tomllib.loads(snippet)
    assert left == CUSTOM_MOUNTS["left"]


def _set(d, dotted, value):
    *path, last = dotted.split(".")
    for k in path:
        d = d.setdefault(k, {})
    if value is _DELETE:
        del d[last]
    else:
        d[last] = value


_DELETE = object()

BAD = [
    ("arms.left.model", "UR5"),
    ("arms.left.model", _DELETE),
    ("arms.right.host", ""),
    ("arms.right.host", 12),
    ("arms.left.T_base_table", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]),
    ("arms.left.T_base_table", [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
    ("arms.left.T_base_table", [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
    ("arms.left.rack_pose", [0.1, 0.2, 0.3]),
    ("arms.left.rack_pose", [0.1, 0.2, 0.3, 0, 0, float("nan")]),
    ("arms.left.reach_min_m", 0.8),  # above reach_max_m
    ("arms.left.colour", "red"),
    ("tool.height_m", -0.01),
    ("tool.height_m", "low"),
    ("tool.tcp", _DELETE),
    ("motion.mode", "teleport"),
    ("motion.speed_mps", 0.5),  # above safety.max_speed_mps
    ("motion.accel_mps2", True),
    ("safety.max_speed_mps", float("inf")),
    ("safety.connect_timeout_s", 0),
    ("envelope.z", [0.1, 0.0]),
    ("envelope.x", [0.0]),
    ("planning.timeout_s", 0),
    ("planning.url", "http://127.0.0.1:8000"),  # the robot plans in-process
    ("camera.source", "webcam"),
    ("camera.H_table_pixel", [[1, 0], [0, 1]]),
    ("twin.particles", 5),
    ("twin.layout", "scattered"),
    ("twin.mode", "real"),
    ("workspace.bogus", 1),
    ("workspace.tool_length_m", "long"),
    ("workspace.table_x", [0.2, -0.3]),
    ("workspace.extra_walls", [1, 2]),
]


def test_the_old_http_planning_section_is_refused_with_the_way_out(example_dict):
    """``[service]`` used to send each step to the HTTP service; nothing reads it now, so a
    config that still has it must fail naming it, not plan in-process without a word."""
    d = copy.deepcopy(example_dict)
    d["service"] = {"url": "http://127.0.0.1:8000", "timeout_s": 20.0}
    with pytest.raises(ConfigError) as exc:
        parse_config(d)
    assert exc.value.key == "service"
    assert "in-process" in str(exc.value) and "[planning] timeout_s" in str(exc.value)


@pytest.mark.parametrize("key,value", BAD, ids=[f"{k}={v!r}"[:40] for k, v in BAD])
def test_bad_key_is_named(example_dict, key, value):
    d = copy.deepcopy(example_dict)
    _set(d, key, value)
    with pytest.raises(ConfigError) as exc:
        parse_config(d)
    assert exc.value.key == key
    assert key in str(exc.value)


def test_envelope_must_hold_the_tool_height(example_dict):
    d = copy.deepcopy(example_dict)
    d["envelope"]["z"] = [0.02, 0.1]
    with pytest.raises(ConfigError, match="tool.height_m"):
        parse_config(d)


def test_real_camera_needs_a_homography(example_dict):
    d = copy.deepcopy(example_dict)
    d["camera"]["source"] = "opencv"
    with pytest.raises(ConfigError, match="camera.H_table_pixel"):
        parse_config(d)


def test_unknown_table_and_arm_names(example_dict):
    d = copy.deepcopy(example_dict)
    d["arms"]["middle"] = d["arms"]["left"]
    with pytest.raises(ConfigError, match="arms.middle"):
        parse_config(d)
    d = copy.deepcopy(example_dict)
    d["gripper"] = {}
    with pytest.raises(ConfigError, match="gripper"):
        parse_config(d)
    d = copy.deepcopy(example_dict)
    d["workspace"] = {"table_x": [-0.3, 0.25], "extra_walls": [[[0, 0], [0.1, 0]]]}
    ws = parse_config(d).workspace
    assert ws.table_x == (-0.3, 0.25) and ws.walls.shape == (3, 2, 2)


def test_files_that_are_not_configs(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[arms\nleft = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError):
        load_config(binary)


def _dump(d: dict) -> str:
    """A tiny TOML writer for the test's own mutated configs (tables of scalars/lists)."""

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, float) and v != v:
            return "nan"
        return repr(v)

    out = []

    def table(prefix, t):
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict)}
        if prefix:
            out.append(f"[{prefix}]")
        out.extend(f"{k} = {val(v)}" for k, v in scalars.items())
        for k, v in t.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}" if prefix else k, v)

    table("", d)
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("key,value", BAD[:12:3], ids=[k for k, _ in BAD[:12:3]])
def test_cli_exits_2_naming_the_key(example_dict, tmp_path, capsys, key, value):
    d = copy.deepcopy(example_dict)
    _set(d, key, value)
    path = tmp_path / "cell.toml"
    path.write_text(_dump(d))
    tomllib.loads(path.read_text())  # the test writer produced valid TOML
    assert main(["robot", "--config", str(path), "--check"]) == 2
    err = capsys.readouterr().err
    assert key in err


def test_cli_check_accepts_the_example(capsys, example_path):
    assert main(["robot", "--config", str(example_path), "--check"]) == 0
    assert "ok" in capsys.readouterr().out


def test_cli_bad_arguments_exit_2(tmp_path, example_path):
    assert main(["robot"]) == 2
    assert main(["robot", "--config", str(example_path), "--cycles", "0"]) == 2
    assert main(["robot", "--config", str(tmp_path / "none.toml")]) == 2
    # the twin's camera cannot drive real arms
    assert main(["robot", "--config", str(example_path), "--live", "--check"]) == 2


def test_camera_background_must_be_an_image_file(example_dict, tmp_path):
    d = copy.deepcopy(example_dict)
    d["camera"]["background"] = str(tmp_path / "missing.png")
    with pytest.raises(ConfigError, match="camera.background"):
        parse_config(d)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"\x89PNG")  # existence is checked here, decoding when first used
    d["camera"]["background"] = str(empty)
    assert parse_config(d).camera.background == str(empty)


def test_omitted_base_transform_comes_from_the_cell_layout(example_dict):
    """One source: without T_base_table an arm's base frame is the twin's mount, and a
    table point at the mount's origin maps to the base-frame origin."""
    from planner.cell_layout import default_layout

    d = copy.deepcopy(example_dict)
    assert "T_base_table" not in d["arms"]["left"]  # the example itself
    cfg = parse_config(d)
    for arm in ("left", "right"):
        mount = default_layout().mount(arm)
        T = cfg.arms[arm].T_base_table
        np.testing.assert_allclose(T[:3, :3] @ mount.base_xyz + T[:3, 3], 0, atol=1e-12)
        # the base z axis (joint 1) is horizontal, pointing at the table's centre line
        z_table = T[:3, :3].T @ [0, 0, 1]
        np.testing.assert_allclose(z_table, [0, -np.sign(mount.base_xyz[1]), 0], atol=1e-12)


def _shifted_mount(dx: float, yaw: float) -> list[list[float]]:
    from planner.cell_layout import default_layout

    T_tb = default_layout().mount("left").T_table_base.copy()
    c, s = np.cos(yaw), np.sin(yaw)
    T_tb[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ T_tb[:3, :3]
    T_tb[0, 3] += dx
    return np.linalg.inv(T_tb).tolist()


@pytest.mark.parametrize(
    ("dx", "yaw", "ok"), [(0.01, 0.02, True), (0.08, 0.0, False), (0.0, 0.2, False)]
)
def test_calibrated_base_transform_is_checked_against_the_layout(example_dict, dx, yaw, ok):
    d = copy.deepcopy(example_dict)
    d["arms"]["left"]["T_base_table"] = _shifted_mount(dx, yaw)
    if ok:
        T = parse_config(d).arms["left"].T_base_table
        np.testing.assert_allclose(T, np.array(_shifted_mount(dx, yaw)), atol=1e-12)
    else:
        with pytest.raises(ConfigError, match=r"arms\.left\.T_base_table.*cell_layout"):
            parse_config(d)
    d["arms"]["left"]["custom_mount"] = True  # a cell built differently: taken as given
    with pytest.raises(ConfigError, match=r"arms\.left\.rack_pose.*required with custom_mount"):
        parse_config(d)  # its rack is taught, not the layout's
    d["arms"]["left"]["rack_pose"] = [0.1, -0.25, 0.05, 3.1416, 0.0, 0.0]
    np.testing.assert_allclose(parse_config(d).arms["left"].T_base_table, _shifted_mount(dx, yaw))
    del d["arms"]["left"]["T_base_table"]
    with pytest.raises(ConfigError, match="required with custom_mount"):
        parse_config(d)
