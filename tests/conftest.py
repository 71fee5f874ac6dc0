"""Shared fixtures and hooks of the test suite: free UDP ports, real ``ftcstack launch`` vehicle
processes (stopped by pid with SIGTERM at teardown), the order of the longest tests, and the
wall times of the interop tests in the terminal summary.

The helpers themselves live in the ``support`` package (tests/support/, importable from every
test module: this folder is on sys.path); they are re-exported here for the modules that still
import them from conftest.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable, Iterator

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from support.processes import (CLI, RESERVED_PORTS, ROOT, Vehicle, free_udp_port,  # noqa: E402,F401
                               launch_vehicle, wait_for, write_params)


#: the longest tests (node id fragments, longest first; lockstep flights of 5-25 simulated
#: minutes): collected first so the xdist workers finish together instead of one worker
#: flying a 25 min mission alone at the end
LONG_FIRST = (
    "test_fleet_flight.py::",
    "test_battery_scenarios.py::test_a_",
    "test_battery_scenarios.py::test_b_",
    "test_acceptance_scenario[no_fault_turbulence_10min",
    "test_fdd_actuators.py::test_no_faults_in_turbulence",
    "test_reliability.py::test_closed_loop",
    "test_battery_scenarios.py::test_c_",
    "test_cli.py::test_quick_start_demo_from_a_fresh_clone",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list) -> None:
    """Order the collected tests: :data:`LONG_FIRST` first (a stable sort: the rest keep
    their order)."""
    def rank(item) -> int:  # noqa: ANN001
        for k, key in enumerate(LONG_FIRST):
            if key in item.nodeid:
                return k
        return len(LONG_FIRST)
    items.sort(key=rank)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "interop: drives real ftcstack vehicle processes with "
                                       "real ground tools (MAVSDK, mavsdk_grpc, MAVProxy)")


@pytest.fixture
def free_port() -> Callable[[], int]:
    return free_udp_port


# ---------------------------------------------------------------------------- vehicles
@pytest.fixture
def vehicles(tmp_path: Path) -> Iterator[Callable[..., Vehicle]]:
    """Factory ``vehicles(links=[...], instance=0, speedup=1.0, params={...})``; every vehicle
    started is stopped by pid (SIGTERM) at teardown, must exit 0 and must not have printed a
    traceback or a failed MAVLink handler."""
    started: list[Vehicle] = []

    def start(**kwargs) -> Vehicle:
        v = launch_vehicle(tmp_path, **kwargs)
        started.append(v)
        return v

    yield start
    problems = []
    for v in started:
        rc = v.stop()
        text = v.output()
        if rc != 0:
            problems.append(f"vehicle {v.instance} exited {rc}")
        if "Traceback" in text or "handler" in text and "failed" in text:
            problems.append(f"vehicle {v.instance} reported errors")
        if problems:
            print(f"--- vehicle {v.instance} output ---\n{text}")
    assert not problems, problems


# ---------------------------------------------------------------------------- wall times
_WALL: dict[str, float] = {}


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.when == "call" and "interop" in report.keywords:
        _WALL[report.nodeid] = _WALL.get(report.nodeid, 0.0) + report.duration
    elif report.when in ("setup", "teardown") and "interop" in report.keywords:
        _WALL[report.nodeid] = _WALL.get(report.nodeid, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:  # noqa: ANN001
    if not _WALL:
        return
    terminalreporter.write_sep("-", "interop wall times (setup + call + teardown)")
    for nodeid, t in sorted(_WALL.items()):
        terminalreporter.write_line(f"{t:7.1f} s  {nodeid}")
