"""A non-editable install flies from any folder: the airframes, scenarios, plant tables and the
MAVLink dialect are package data (``ftcstack/configs``, ``ftcstack/mavlink/dialect``).

The editable install from a fresh clone (README Quick start) is
``tests/interop/test_cli.py::test_quick_start_demo_from_a_fresh_clone``; this one builds a
wheel of the checkout into a fresh venv and runs the installed ``ftcstack`` from an empty
folder, with no PYTHONPATH, so nothing can come from the repository.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _can_build_without_isolation() -> bool:
    """The system site has what ``[build-system] requires`` (setuptools with bdist_wheel)."""
    if importlib.util.find_spec("wheel") is not None:
        return True
    try:
        from setuptools.command import bdist_wheel  # noqa: F401 - setuptools >= 70.1
    except ImportError:
        return False
    return True


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], Path]:
    """(venv, environment with its bin first and no PYTHONPATH, an empty working folder)."""
    tmp = tmp_path_factory.mktemp("pkg")
    venv = tmp / "venv"
    # no pip of its own: the system's pip (and setuptools) install into the venv
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
                   check=True, timeout=300)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env['PATH']}"
    # the system site has the run-time dependencies; without setuptools' bdist_wheel there, the
    # build requirements come from the configured package index (an isolated build)
    isolation = ["--no-build-isolation"] if _can_build_without_isolation() else []
    proc = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps",
                           *isolation, str(ROOT)], env=env, cwd=tmp, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    work = tmp / "empty"
    work.mkdir()
    return venv, env, work


def _run(installed: tuple[Path, dict[str, str], Path], *argv: str, timeout: float = 120.0
         ) -> subprocess.CompletedProcess:
    _, env, work = installed
    return subprocess.run(list(argv), cwd=work, env=env, capture_output=True, text=True, timeout=timeout)


def test_the_installed_copy_is_imported(installed: tuple[Path, dict[str, str], Path]) -> None:
    venv = installed[0]
    proc = _run(installed, str(venv / "bin" / "python"), "-c",
                "import ftcstack, vehicles, gcs_tools; from importlib.resources import files; "
                "print(ftcstack.__file__); print(vehicles.__file__); print(gcs_tools.__file__); "
                "print(sorted(p.name for p in files('ftcstack.mavlink.dialect').iterdir() "
                "if p.name.endswith('.xml')))")
    assert proc.returncode == 0, proc.stderr
    paths = proc.stdout.splitlines()
    for p in paths[:3]:
        assert Path(p).resolve().is_relative_to(venv.resolve()), paths
        assert not Path(p).resolve().is_relative_to(ROOT), paths
    assert paths[3] != "[]", "the MAVLink dialect XML is not installed"


def test_installed_ftcstack_lists_airframes_and_scenarios(installed: tuple[Path, dict[str, str], Path]) -> None:
    venv = installed[0]
    exe = str(venv / "bin" / "ftcstack")
    proc = _run(installed, exe, "airframes")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert {line.split()[0] for line in proc.stdout.splitlines()} >= {"quad_x4", "hexa_x6", "octo_x8_coax"}
    proc = _run(installed, exe, "scenario", "--list")
    assert proc.returncode == 0, proc.stderr
    assert "x8_motor1_off_hover_square" in proc.stdout.split()
    plants = _run(installed, str(venv / "bin" / "python"), "-c",
                  "from ftcstack.harness.plant_sitl import plant_vehicle_names; print(plant_vehicle_names())")
    assert plants.returncode == 0 and plants.stdout.strip() not in ("", "[]", "()"), plants.stderr


@pytest.mark.slow
def test_installed_ftcstack_demo_flies_from_an_empty_folder(installed: tuple[Path, dict[str, str], Path]) -> None:
    """The main job from the installed copy, in an empty folder: ``ftcstack demo`` launches a
    vehicle, flies it over MAVLink with motor 1 failing mid-flight, reports, and writes its log
    and plot into the working folder."""
    venv, _, work = installed
    proc = _run(installed, str(venv / "bin" / "ftcstack"), "demo", "--seed", "4", timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "flight completed" in proc.stdout and "fault isolated correctly: True" in proc.stdout
    reports = sorted(work.rglob("demo_octo_x8_coax_s4.json"))
    assert reports, sorted(str(p.relative_to(work)) for p in work.rglob("*"))[:40]
    report = json.loads(reports[0].read_text())
    assert report["completed"] and report["landed_and_disarmed"]
    for key in ("log", "plot"):
        path = work / report[key]          # relative paths are relative to the working folder
        assert path.exists() and work.resolve() in path.resolve().parents, (key, path)
