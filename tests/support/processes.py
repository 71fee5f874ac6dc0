"""Real ``ftcstack launch`` vehicle processes for the interop tests: free UDP ports, a fresh
params file, a launched vehicle (stopped by pid with SIGTERM), and polling with a timeout.

Each test picks its own free ports (never PX4's 14540/14550), so the interop tests can run in
parallel (``pytest -n 2``).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import yaml

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "ftcstack.apps.cli"]
RESERVED_PORTS = {14540, 14541, 14550, 50051}
_handed_out: set[int] = set()


def free_udp_port() -> int:
    """A UDP port that is free on 0.0.0.0 now (the kernel's pick), never PX4's defaults and
    never one this process has handed out before."""
    for _ in range(100):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("0.0.0.0", 0))
            port = s.getsockname()[1]
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as t:   # gRPC needs TCP free too
            try:
                t.bind(("127.0.0.1", port))
            except OSError:
                continue
        if port not in RESERVED_PORTS and port not in _handed_out:
            _handed_out.add(port)
            return port
    raise RuntimeError("no free UDP port found")


@dataclass
class Vehicle:
    """One ``ftcstack launch`` process."""

    proc: subprocess.Popen
    instance: int
    links: list[str]
    speedup: float | None
    params_path: Path
    out_path: Path
    log_path: Path
    returncode: int | None = None
    started_wall: float = field(default_factory=time.monotonic)

    @property
    def sysid(self) -> int:
        return 1 + self.instance

    @property
    def pid(self) -> int:
        return self.proc.pid

    def output(self) -> str:
        return self.out_path.read_text(errors="replace") if self.out_path.exists() else ""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 30.0) -> int:
        """SIGTERM by pid, wait for the clean exit (log saved), SIGKILL only as a last resort."""
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)
        self.returncode = self.proc.returncode
        return self.returncode


def write_params(path: Path, values: dict[str, float] | None) -> Path:
    """A fresh params file (``name: value`` YAML, the format ``ftcstack launch --params`` reads)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(dict(values or {}), sort_keys=True))
    return path


def launch_vehicle(tmp_path: Path, *, instance: int = 0, links: list[str],
                   speedup: float | None = 1.0, params: dict[str, float] | None = None,
                   airframe: str = "quad_x4", seed: int = 0,
                   startup_timeout_s: float = 30.0) -> Vehicle:
    """Start ``ftcstack launch`` and wait for its 'running' line. ``speedup`` None = lockstep."""
    tag = f"i{instance}"
    params_path = write_params(tmp_path / f"params_{tag}.yaml", params)
    out_path = tmp_path / f"vehicle_{tag}.out"
    log_path = tmp_path / f"vehicle_{tag}.npz"
    cmd = CLI + ["launch", "--airframe", airframe, "--instance", str(instance), "--seed", str(seed),
                 "--params", str(params_path), "--log", str(log_path)]
    for addr in links:
        cmd += ["--mavlink", addr]
    cmd += ["--lockstep"] if speedup is None else ["--speedup", f"{speedup:g}"]
    out = open(out_path, "w")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            cwd=tmp_path, env=env)
    out.close()
    vehicle = Vehicle(proc, instance, links, speedup, params_path, out_path, log_path)
    deadline = time.monotonic() + startup_timeout_s
    while time.monotonic() < deadline:
        if "running" in vehicle.output():
            return vehicle
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    vehicle.stop()
    raise RuntimeError(f"vehicle did not start (rc {proc.returncode}):\n{vehicle.output()}")


def wait_for(predicate: Callable[[], object], timeout_s: float, what: str,
             period_s: float = 0.05) -> object:
    """Poll ``predicate`` until it returns a truthy value (returned); fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    last_err: Exception | None = None
    while time.monotonic() < deadline:
        try:
            value = predicate()
            if value:
                return value
        except Exception as err:  # noqa: BLE001 - a getter may raise until data arrives
            last_err = err
        time.sleep(period_s)
    raise AssertionError(f"timed out after {timeout_s:.1f} s waiting for {what}"
                         + (f" (last error: {last_err})" if last_err else ""))
