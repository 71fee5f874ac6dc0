"""Two Linux network namespaces joined by a veth pair, for fleet tests across "machines".

Needs root (``ip netns`` / ``ip link``). Names and addresses come from this process's pid and a
per-process counter, so parallel runs never share a namespace or an interface name; each pair's
/30 is in 198.18.0.0/15 (RFC 2544 benchmarking, not routed on real networks), also derived from
the pid, so parallel runs use different subnets (they could not clash anyway: a namespace only
sees its own interfaces). :meth:`NetnsPair.close` stops every process started through the pair
(by pid: SIGTERM, then SIGKILL), kills any process still inside the namespaces (only ours can
be there) and deletes the veth pair and both namespaces; it never raises.
"""

from __future__ import annotations

import ipaddress
import itertools
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

ROOT = Path(__file__).resolve().parents[2]
_counter = itertools.count()
_NET = ipaddress.ip_network("198.18.0.0/15")


def netns_supported() -> str | None:
    """None if namespaces can be made here, else why not (a skip reason)."""
    if sys.platform != "linux":
        return "network namespaces are Linux only"
    if os.geteuid() != 0:
        return "ip netns needs root"
    if shutil.which("ip") is None:
        return "iproute2 (ip) not installed"
    return None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=10)


def child_env() -> dict[str, str]:
    """Environment of a child Python: the repo on PYTHONPATH, unbuffered output."""
    return dict(os.environ, PYTHONUNBUFFERED="1",
                PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


@dataclass
class NetnsPair:
    """Namespaces ``ns_a`` / ``ns_b``; interfaces ``veth_a`` (in a, ``addr_a``) and ``veth_b``
    (in b, ``addr_b``) of one /30. Loopback is up in both; the veth pair is down until
    :meth:`up`."""

    ns_a: str
    ns_b: str
    veth_a: str
    veth_b: str
    addr_a: str
    addr_b: str
    procs: list[subprocess.Popen] = field(default_factory=list)

    @classmethod
    def create(cls) -> "NetnsPair":
        pid, n = os.getpid(), next(_counter)
        block = (pid * 4 + n) % (_NET.num_addresses // 4)
        base = int(_NET.network_address) + 4 * block
        a, b = str(ipaddress.ip_address(base + 1)), str(ipaddress.ip_address(base + 2))
        pair = cls(f"ftcA{pid}_{n}", f"ftcB{pid}_{n}", f"fva{pid}{n}"[:15], f"fvb{pid}{n}"[:15],
                   a, b)
        made: list[str] = []
        try:
            for ns in (pair.ns_a, pair.ns_b):
                _ip("netns", "add", ns)
                made.append(ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            _ip("link", "add", pair.veth_a, "netns", pair.ns_a, "type", "veth",
                "peer", "name", pair.veth_b, "netns", pair.ns_b)
            _ip("-n", pair.ns_a, "addr", "add", f"{a}/30", "dev", pair.veth_a)
            _ip("-n", pair.ns_b, "addr", "add", f"{b}/30", "dev", pair.veth_b)
        except BaseException:
            for ns in made:
                _ip("netns", "del", ns, check=False)
            raise
        return pair

    def up(self) -> None:
        """Bring both ends of the veth pair up."""
        _ip("-n", self.ns_a, "link", "set", self.veth_a, "up")
        _ip("-n", self.ns_b, "link", "set", self.veth_b, "up")

    def links(self, ns: str) -> list[str]:
        """Interface names in namespace ``ns``."""
        out = _ip("-n", ns, "-o", "link", "show").stdout
        return [line.split(":")[1].strip().split("@")[0] for line in out.splitlines() if line]

    def argv(self, ns: str, cmd: Sequence[str]) -> list[str]:
        """``cmd`` run inside namespace ``ns`` (``ip netns exec`` execs it: same pid)."""
        return ["ip", "netns", "exec", ns, *cmd]

    def run(self, ns: str, cmd: Sequence[str], timeout_s: float = 30.0) -> subprocess.CompletedProcess:
        """Run ``cmd`` in ``ns`` to completion (killed by pid at the timeout)."""
        proc = self.popen(ns, cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            out, err = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            stop_process(proc)
            out, err = proc.communicate()
            raise AssertionError(f"{cmd} in {ns} did not finish in {timeout_s} s:\n{err}")
        return subprocess.CompletedProcess(cmd, proc.returncode, out, err)

    def popen(self, ns: str, cmd: Sequence[str], **kw) -> subprocess.Popen:
        """Start ``cmd`` in ``ns`` (text mode, repo on PYTHONPATH); stopped by :meth:`close`."""
        kw.setdefault("env", child_env())
        kw.setdefault("stdin", subprocess.DEVNULL)
        proc = subprocess.Popen(self.argv(ns, cmd), text=True, **kw)
        self.procs.append(proc)
        return proc

    def close(self) -> None:
        """Stop our processes (by pid), then delete the veth pair and both namespaces."""
        for proc in self.procs:
            stop_process(proc)
        for ns in (self.ns_a, self.ns_b):
            res = _ip("netns", "pids", ns, check=False)
            for tok in res.stdout.split():             # only processes we started can be there
                try:
                    os.kill(int(tok), signal.SIGKILL)
                except (ValueError, ProcessLookupError):
                    pass
        _ip("-n", self.ns_a, "link", "del", self.veth_a, check=False)
        for ns in (self.ns_a, self.ns_b):
            _ip("netns", "del", ns, check=False)

    def exists(self) -> bool:
        """True while either namespace exists."""
        names = {line.split()[0] for line in _ip("netns", "list").stdout.splitlines() if line}
        return bool(names & {self.ns_a, self.ns_b})


def stop_process(proc: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGTERM by pid, SIGKILL after ``timeout_s``; returns the exit code."""
    if proc.poll() is None:
        try:
            os.kill(proc.pid, signal.SIGTERM)
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        except ProcessLookupError:
            pass
    proc.wait(timeout=10)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None and not stream.closed:
            try:
                stream.close()
            except OSError:
                pass
    return proc.returncode


def wait_line(proc: subprocess.Popen, text: str, timeout_s: float) -> str:
    """Read ``proc``'s stdout until a line containing ``text`` (fails at exit or timeout)."""
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            if not sel.select(timeout=max(0.0, min(0.2, deadline - time.monotonic()))):
                continue
            line = proc.stdout.readline()
            if not line:
                break
            if text in line:
                return line
    finally:
        sel.close()
    raise AssertionError(f"no {text!r} line from pid {proc.pid} (rc {proc.poll()})")
