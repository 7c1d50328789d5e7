"""The wheel a user installs: built from this tree, it holds every package and data file under ``qbot_lab/``, and a
non-editable install of it imports every sub-package and runs the command line. (CI installs editable, which
would hide a package the build leaves out.)"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

import qbot_lab

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = Path(qbot_lab.__file__).resolve().parent


def _package_files() -> set[str]:
    """Every file under ``qbot_lab/`` (through its links to assets, presets, training), as wheel paths."""
    found = set()
    for folder, dirs, files in os.walk(PACKAGE, followlinks=True):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for name in files:
            if not name.endswith((".pyc", ".pyo")):
                found.add("qbot_lab/" + (Path(folder) / name).relative_to(PACKAGE).as_posix())
    return found


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # a copy of the source tree, links kept, so no build/ or egg-info of an earlier build can fill in what is missing
    source = tmp_path_factory.mktemp("source") / "qbot_lab"
    shutil.copytree(ROOT, source, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", ".pytest_cache", "out", "reproduction"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(out),
                    str(source)], check=True, cwd=out)
    (found,) = out.glob("qbot_lab-*.whl")
    return found


def test_the_wheel_holds_every_package_and_data_file(wheel):
    with zipfile.ZipFile(wheel) as archive:
        inside = {name for name in archive.namelist() if name.startswith("qbot_lab/")}
    missing = sorted(_package_files() - inside)
    assert not missing, f"left out of the wheel: {missing}"
    assert "qbot_lab/loop/__init__.py" in inside and "qbot_lab/assets/mjcf/qbot2e/qbot2e.xml" in inside


def test_a_non_editable_install_imports_and_runs(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
                   check=True, cwd=tmp_path)
    # -S: no site hooks, so the editable install of this checkout cannot answer; the dependencies come from
    # this interpreter's site-packages, the package from the installed wheel alone
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), sysconfig.get_paths()["purelib"]])}
    python = [sys.executable, "-S"]
    subs = sorted(".".join(p.relative_to(PACKAGE).parts[:-1]) for p in PACKAGE.rglob("__init__.py")
                  if p.parent != PACKAGE)
    code = ("import importlib, qbot_lab, qbot_lab.paths as p\n"
            f"for name in {subs!r}: importlib.import_module('qbot_lab.' + name)\n"
            "assert p.asset_path(p.ROBOT_XML).is_file() and p.training_preset('quick').is_file()\n"
            "print(qbot_lab.__file__)")
    done = subprocess.run(python + ["-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert Path(done.stdout.strip()).is_relative_to(target), done.stdout
    script = target / "bin" / "qbot-lab"
    for args in ([], ["closed-loop"]):
        done = subprocess.run(python + [str(script), *args, "--help"], env=env, cwd=tmp_path, capture_output=True,
                              text=True)
        assert done.returncode == 0, done.stderr
        assert "usage: qbot-lab" in done.stdout
