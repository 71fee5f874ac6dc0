"""MAVProxy (pip ``mavproxy``) as a scripted ground station: a process driven through its stdin,
every output line kept with its wall time (tests/interop/test_mavproxy.py explains why the
commands wait for the output they depend on)."""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time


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
