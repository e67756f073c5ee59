"""The shipped definitions work from a non-editable install (a built wheel)."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    wheels = tmp_path_factory.mktemp("wheel")
    target = tmp_path_factory.mktemp("site")
    # Build from the files git tracks (a fresh clone), not from the working tree: its
    # egg-info and build/ leftovers would hide a module missing from pyproject's packages.
    source = tmp_path_factory.mktemp("source")
    listing = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=False)
    tracked = listing.stdout.decode().split("\0") if listing.returncode == 0 else []
    if not tracked:  # not a git checkout (e.g. an unpacked sdist): build the tree as it is
        source = ROOT
    for name in filter(None, tracked):
        if (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(source)],
        capture_output=True,
        text=True,
        check=False,
    )
    if build.returncode != 0:
        pytest.fail(f"wheel build failed: {build.stderr[-2000:]}")
    wheel = next(wheels.glob("raven_wbc-*.whl"))
    install = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(target),
            str(wheel),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert install.returncode == 0, install.stderr
    return wheel, target


def test_wheel_ships_urdf_controllers_and_scenarios(installed):
    wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for kind, ext in (
        ("urdf", ".urdf"),
        ("controllers", ".toml"),
        ("sim", ".toml"),
        ("sweeps", ".toml"),
    ):
        shipped = {p.name for p in (ROOT / kind).glob(f"*{ext}")}
        packaged = {Path(n).name for n in names if n.startswith(f"raven_wbc/data/{kind}/")}
        assert shipped and shipped <= packaged, (kind, shipped - packaged)


def test_installed_package_finds_its_files_outside_the_checkout(installed, tmp_path):
    _, target = installed
    code = (
        "import raven_wbc, raven_wbc.resources as r; "
        f"assert raven_wbc.__file__.startswith({str(target)!r}), raven_wbc.__file__; "
        "from raven_wbc.experiments.scenario import Scenario; "
        "from raven_wbc.controllers.definition import ControllerDefinition; "
        "print(Scenario.load('jumping_takeoff').name, ControllerDefinition.load('hqp').name, "
        "r.shipped_file('urdf', 'raven').name)"
    )
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    run = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["jumping_takeoff", "hqp", "raven.urdf"]


def test_every_module_of_the_source_tree_is_in_the_wheel(installed):
    """A subpackage missing from pyproject's package list works in the editable checkout and
    is absent from the wheel (seen: raven_wbc.controllers.hqp)."""
    wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    source = {
        str(p.relative_to(ROOT))
        for p in (ROOT / "raven_wbc").rglob("*.py")
        if "data" not in p.parts
    }
    assert source and source <= names, sorted(source - names)
