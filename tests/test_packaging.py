"""Packaging: the license metadata setuptools wants, and the lock ``make install`` uses."""

from __future__ import annotations

import importlib.metadata
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
LOCK = ROOT / "constraints.txt"


def _pins() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in LOCK.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)", line)
        assert m, f"constraints.txt: not a name==version pin: {line!r}"
        pins[canonicalize_name(m[1])] = m[2]
    return pins


def _requirements() -> list[Requirement]:
    """The core dependencies and those of every extra in ``all`` (not the project itself)."""
    project = PYPROJECT["project"]
    extras = project["optional-dependencies"]
    (everything,) = [Requirement(r) for r in extras["all"]]
    reqs = [Requirement(r) for r in project["dependencies"]]
    for extra in sorted(everything.extras):
        reqs += [Requirement(r) for r in extras[extra]]
    return reqs


def test_license_is_an_spdx_expression_with_its_file():
    project = PYPROJECT["project"]
    assert project["license"] == "MIT"  # a string, not the deprecated {text = ...} table
    for pattern in project["license-files"]:
        assert list(ROOT.glob(pattern)), pattern
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    (setuptools,) = [
        Requirement(r) for r in PYPROJECT["build-system"]["requires"] if r.startswith("setuptools")
    ]
    # SPDX strings and license-files arrived in setuptools 77.0.0
    assert not setuptools.specifier.contains("76.1.0")
    assert setuptools.specifier.contains("77.0.0")


@pytest.mark.slow
def test_building_the_wheel_warns_nothing_about_the_license(tmp_path):
    """What a user's ``pip install`` prints: build the wheel with pip's isolated backend."""
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    log = out.stdout + out.stderr
    assert "project.license" not in log and "deprecated" not in log.lower(), log[-3000:]
    (wheel,) = tmp_path.glob("sheepdog-*.whl")
    import zipfile

    with zipfile.ZipFile(wheel) as z:
        meta = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA")))
    assert b"License-Expression: MIT" in meta


def test_the_lock_pins_every_dependency_within_pyproject_ranges():
    pins = _pins()
    assert "sheepdog" not in pins  # the project itself is installed from the tree
    for req in _requirements():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is not in constraints.txt: run `make lock`"
        assert req.specifier.contains(Version(pins[name]), prereleases=True), (req, pins[name])


def test_make_install_installs_with_the_lock():
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    out = subprocess.run(
        ["make", "-n", "-B", "-C", str(ROOT), ".venv/.installed"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    installs = [line for line in out.stdout.splitlines() if " install " in line and "-e" in line]
    assert installs == [".venv/bin/python -m pip install --quiet -c constraints.txt -e '.[all]'"], (
        out.stdout
    )


def test_installed_versions_are_the_locked_ones():
    """The environment running the tests was installed by ``make install`` from the lock."""
    mismatched = {}
    for name, pinned in _pins().items():
        try:
            have = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
        if Version(have) != Version(pinned):
            mismatched[name] = (have, pinned)
    assert not mismatched, f"installed vs locked: {mismatched}; run `make install`"
