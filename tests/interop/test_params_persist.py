"""Params set over MAVLink persist per instance across a restart of the vehicle process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml
from pymavlink import mavutil

from support.processes import free_udp_port

CLI = [sys.executable, "-m", "ftcstack.apps.cli"]


def _launch(tmp_path: Path, port: int, params: Path) -> subprocess.Popen:
    cmd = CLI + ["launch", "--airframe", "quad_x4", "--speedup", "2", "--params", str(params),
                 "--log", str(tmp_path / "v.npz"), "--mavlink", f"udpout:127.0.0.1:{port}"]
    return subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            stdin=subprocess.DEVNULL, env=dict(os.environ, PYTHONUNBUFFERED="1"))


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()
    return proc.returncode


def _read(conn, name: str, timeout_s: float = 10.0) -> float | None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.param_request_read_send(1, 1, name.encode(), -1)
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is not None and msg.param_id == name:
            return msg.param_value
    return None


def test_param_set_survives_a_restart(tmp_path: Path) -> None:
    params = tmp_path / "params_i0.yaml"          # fresh: does not exist yet
    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190)
    proc = _launch(tmp_path, port, params)
    try:
        assert conn.wait_heartbeat(timeout=30) is not None
        assert _read(conn, "MPC_XY_CRUISE") == 5.0
        conn.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 3.25, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        echo = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        assert echo is not None and abs(echo.param_value - 3.25) < 1e-6
    finally:
        assert _stop(proc) == 0
    assert yaml.safe_load(params.read_text())["MPC_XY_CRUISE"] == 3.25   # written atomically
    assert not params.with_suffix(".yaml.tmp").exists()
    proc = _launch(tmp_path, port, params)
    try:
        assert conn.wait_heartbeat(timeout=30) is not None
        assert abs(_read(conn, "MPC_XY_CRUISE") - 3.25) < 1e-6
    finally:
        assert _stop(proc) == 0
        conn.close()
