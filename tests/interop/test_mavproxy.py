"""MAVProxy (pip ``mavproxy``), scripted through its stdin, against a real ``ftcstack launch``
vehicle in real time (--speedup 1).

MAVProxy has no "wait for the vehicle" command and ``--cmd`` runs before the first HEARTBEAT,
so the test starts it with PYTHONUNBUFFERED=1, reads its output in a thread and writes each
command once the output it depends on has been printed. Closing stdin (EOF) makes it exit.

MAVProxy 1.8.75's own ``mode NAME`` (and bare ``NAME``) command cannot switch a PX4 vehicle:
its mode module passes pymavlink's ``px4_map`` tuple to ``set_mode``, which packs it into
COMMAND_LONG.param1 and fails with "required argument is not a float" before anything is sent.
Mode changes are therefore sent with MAVProxy's ``long DO_SET_MODE <base> <main> <sub>``, the
same COMMAND_LONG a fixed MAVProxy (and QGC, MAVSDK) sends; ``mode`` without an argument lists
the PX4 modes.
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time

import pytest
import yaml

from ftcstack.params import PARAMS

import MAVProxy  # noqa: E402,F401  (installed by the test extra: a missing client fails, never skips)

pytestmark = pytest.mark.interop


class MavProxy:
    """A MAVProxy process driven through stdin; every output line kept with its wall time."""

    def __init__(self, master: str, cwd) -> None:  # noqa: ANN001
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master={master}", "--no-state"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=env, cwd=cwd)
        self.lines: list[tuple[float, str]] = []
        self._q: queue.Queue[tuple[float, str]] = queue.Queue()
        self._pos = 0
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._q.put((time.monotonic(), line.rstrip("\n")))

    def _pump(self) -> None:
        while True:
            try:
                self.lines.append(self._q.get_nowait())
            except queue.Empty:
                return

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 10.0) -> tuple[float, re.Match]:
        """Wait for an output line (after the last one matched) that matches ``pattern``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while True:
            self._pump()
            while self._pos < len(self.lines):
                t, line = self.lines[self._pos]
                self._pos += 1
                m = rx.search(line)
                if m:
                    return t, m
            if time.monotonic() > deadline:
                raise AssertionError(f"MAVProxy did not print /{pattern}/ in {timeout_s} s; "
                                     f"output:\n{self.text()}")
            time.sleep(0.02)

    def poll(self, command: str, pattern: str, timeout_s: float = 10.0) -> tuple[float, re.Match]:
        """Send ``command`` every second until its output matches ``pattern`` (a ``param set``
        goes out from MAVProxy's queue, so a read sent right after it may overtake it)."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.send(command)
            try:
                return self.expect(pattern, 1.0)
            except AssertionError:
                if time.monotonic() > deadline:
                    raise

    def text(self) -> str:
        self._pump()
        return "\n".join(line for _, line in self.lines)

    def close(self) -> int:
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.close()                     # EOF: MAVProxy exits
                self.proc.wait(timeout=10)
            except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
        return self.proc.returncode


def test_mavproxy_detect_params_arm_mode_disarm(vehicles, free_port, tmp_path) -> None:
    port = free_port()
    v = vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=1.0)
    mp = MavProxy(f"udpin:127.0.0.1:{port}", tmp_path)
    try:
        # detection and the decoded PX4 mode (Hold = AUTO/LOITER, shown as LOITER)
        t_detect, m = mp.expect(r"Detected vehicle (\d+):(\d+) on link", 20)
        assert (int(m.group(1)), int(m.group(2))) == (v.sysid, 1)
        mp.expect(r"Mode LOITER", 5)

        # full parameter list: FTP is NAKed at once, PARAM_REQUEST_LIST fallback
        t_params, m = mp.expect(r"Received (\d+) parameters", 10)
        assert int(m.group(1)) == len(PARAMS)
        download_s = t_params - t_detect
        print(f"\nMAVProxy: {len(PARAMS)} parameters {download_s:.2f} s after detection "
              f"(real time, so vehicle clock = wall clock)")
        assert download_s < 5.0

        # param show / set / read back from the vehicle: float and (PX4 bytewise) int
        mp.send("param show MPC_XY_CRUISE")
        mp.expect(r"MPC_XY_CRUISE\s+5(\.0+)?\b")
        mp.send("param set MPC_XY_CRUISE 7.5")
        mp.poll("param fetch MPC_XY_CRUISE", r"MPC_XY_CRUISE = 7\.50*\b")
        mp.send("param show GF_ACTION")
        mp.expect(r"GF_ACTION\s+1\b")
        mp.send("param set GF_ACTION 2")
        mp.poll("param fetch GF_ACTION", r"GF_ACTION = 2\b")
        # out of range: refused with a STATUSTEXT, the old value echoed (MAVProxy gives up)
        mp.send("param set MPC_XY_CRUISE 50")
        mp.expect(r"Param set refused: MPC_XY_CRUISE")
        mp.expect(r"Failed to set MPC_XY_CRUISE to 50.*7\.5", 15)
        mp.poll("param fetch MPC_XY_CRUISE", r"MPC_XY_CRUISE = 7\.50*\b")
        saved = yaml.safe_load(v.params_path.read_text())
        assert saved["MPC_XY_CRUISE"] == pytest.approx(7.5) and saved["GF_ACTION"] == 2

        # mode list (PX4 modes from pymavlink's px4_map)
        mp.send("mode")
        _, m = mp.expect(r"Available modes:\s+(.*)")
        assert {"POSCTL", "LOITER", "MISSION", "RTL", "LAND", "OFFBOARD"} <= \
            {s.strip() for s in m.group(1).split(",")}

        # arm throttle: ACK and the HEARTBEAT armed bit
        mp.send("arm throttle")
        mp.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"^ARMED$|\bARMED\b")

        # mode changes (DO_SET_MODE, PX4 main/sub), decoded back from the HEARTBEAT
        mp.send("long DO_SET_MODE 1 3 0")                  # POSCTL
        mp.expect(r"COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode POSCTL")
        mp.send("long DO_SET_MODE 1 4 3")                  # AUTO.LOITER (Hold)
        mp.expect(r"COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode LOITER")
        mp.send("long DO_SET_MODE 1 9 0")                  # no such PX4 main mode
        mp.expect(r"COMMAND_ACK: DO_SET_MODE: (DENIED|UNSUPPORTED)")

        # disarm (MAVProxy sends it to component 0)
        mp.send("disarm")
        mp.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"DISARMED")
        text = mp.text()
        assert "fence breach" not in text.lower()
        assert "Traceback" not in text
    finally:
        rc = mp.close()
    assert rc is not None
