"""The wheel carries the rig: ``models/`` and ``diagrams/`` and every sub-package.

The bug this catches: a wheel without the rig. ``models/`` and ``diagrams/``
sit at the top of the repository, outside the package, so a plain setuptools
build leaves them out; the package then imports in a source checkout (where
:func:`drake_flexloop.resources.data_dir` falls back to the top-level folders)
but ``pip install .`` gives a ``drake-flexloop`` that cannot find
``testbed.yaml`` or any shipped scenario. ``pyproject.toml`` maps them into the
wheel as ``drake_flexloop/data/models`` and ``drake_flexloop/data/diagrams``;
this test builds the wheel from this checkout and reads its file list. It also
catches a sub-package left out of the hand-written ``packages`` list, and a
wheel carrying modules that are no longer in the source.

It runs ``pip wheel . --no-deps --no-build-isolation --no-index`` (no network;
setuptools comes with the ``test`` extra) with setuptools' build and egg-info
folders moved into ``tmp_path`` through ``DIST_EXTRA_CONFIG``, so the build
writes nothing into the repository and a stale ``build/lib`` cannot leak old
modules into the wheel. ``make install-check`` goes further: it installs the
wheel in a fresh venv and runs the command line from outside the repository.
"""

import os
import posixpath
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

REPO_ROOT = Path(__file__).resolve().parents[2]
PACKAGE = REPO_ROOT / "drake_flexloop"
#: The sub-packages of the restructured package; each must be in the wheel.
SUBPACKAGES = ("model", "control", "systems", "experiments", "analysis", "plots")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    """The wheel built from this checkout, opened."""
    try:
        import setuptools  # noqa: F401  (the build backend, imported by pip in this venv)
    except ImportError:
        pytest.fail("setuptools is not installed in this venv; `make setup` installs it with the test extra")
    tmp = tmp_path_factory.mktemp("wheel")
    config = tmp / "build.cfg"
    config.write_text(f"[build]\nbuild_base = {tmp / 'build'}\n[egg_info]\negg_base = {tmp}\n")
    env = dict(os.environ, DIST_EXTRA_CONFIG=str(config), PIP_DISABLE_PIP_VERSION_CHECK="1")
    cmd = [sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "--no-index",
           "-q", "-w", str(tmp / "dist")]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"`{' '.join(cmd)}` failed:\n{proc.stdout}\n{proc.stderr}"
    wheels = sorted((tmp / "dist").glob("drake_flexloop-*.whl"))
    assert len(wheels) == 1, wheels
    with zipfile.ZipFile(wheels[0]) as zf:
        yield zf


@pytest.fixture(scope="module")
def names(wheel) -> set[str]:
    return set(wheel.namelist())


def test_wheel_carries_the_rig_file(names):
    assert "drake_flexloop/data/models/testbed.yaml" in names, (
        "the wheel has no rig: models/testbed.yaml is not at drake_flexloop/data/models/ "
        "(see [tool.setuptools.package-dir] in pyproject.toml)")


def test_wheel_carries_every_model_and_scenario(names):
    for kind in ("models", "diagrams"):
        shipped = sorted(f.name for f in (REPO_ROOT / kind).glob("*.yaml"))
        assert shipped, f"no {kind}/*.yaml in the repository"
        missing = [n for n in shipped if f"drake_flexloop/data/{kind}/{n}" not in names]
        assert not missing, f"{kind}/ files missing from the wheel's drake_flexloop/data/{kind}/: {missing}"


def test_scenarios_find_their_model_inside_the_wheel(wheel, names):
    """Each shipped scenario's ``model:`` (relative to the scenario file) names a file of the wheel."""
    scenarios = sorted(n for n in names if n.startswith("drake_flexloop/data/diagrams/") and n.endswith(".yaml"))
    assert scenarios, "the wheel has no scenario at drake_flexloop/data/diagrams/"
    for name in scenarios:
        model = yaml.safe_load(wheel.read(name)).get("model")
        if model is None:
            continue  # the scenario uses the default rig, data/models/testbed.yaml (checked above)
        target = posixpath.normpath(posixpath.join(posixpath.dirname(name), model))
        assert target in names, f"{name}: model: {model} points to {target}, which is not in the wheel"
        base = yaml.safe_load(wheel.read(target)).get("extends")
        if base is not None:  # a rig file amending another (models/rig.yaml extends testbed.yaml)
            base_target = posixpath.normpath(posixpath.join(posixpath.dirname(target), base))
            assert base_target in names, f"{target}: extends: {base} points to {base_target}, which is not in the wheel"


def test_wheel_carries_every_subpackage(names):
    on_disk = sorted(p.parent.relative_to(REPO_ROOT).as_posix()
                     for p in PACKAGE.rglob("__init__.py") if "__pycache__" not in p.parts)
    for sub in SUBPACKAGES:
        assert f"drake_flexloop/{sub}" in on_disk, f"drake_flexloop/{sub}/__init__.py is missing from the source"
    missing = [d for d in on_disk if f"{d}/__init__.py" not in names]
    assert not missing, (f"sub-packages missing from the wheel: {missing} "
                         "(add them to [tool.setuptools] packages in pyproject.toml)")


def test_wheel_modules_are_the_source_modules(names):
    """Every module of the source is in the wheel, and the wheel has no module the source lacks."""
    source = {p.relative_to(REPO_ROOT).as_posix() for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts}
    in_wheel = {n for n in names if n.startswith("drake_flexloop/") and n.endswith(".py")}
    assert sorted(source - in_wheel) == [], "modules of the source missing from the wheel"
    assert sorted(in_wheel - source) == [], "modules in the wheel that the source does not have (a stale build?)"


def test_wheel_installs_the_command(wheel):
    entry_points = next(n for n in wheel.namelist() if n.endswith(".dist-info/entry_points.txt"))
    assert "drake-flexloop = drake_flexloop.cli:main" in wheel.read(entry_points).decode()
