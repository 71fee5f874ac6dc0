"""Two fleet members on two "machines": Linux network namespaces joined by a veth pair.

Each test makes its own pair of namespaces (names, veth names and /30 from the pid, see
tests/support/netns.py) and deletes it at teardown, after stopping every process it started
there (by pid), also on failure. Zenoh runs on explicit endpoints only (no multicast scouting):
member A listens on tcp/<A's veth address>:7447, B connects to it. Needs root (skipped
otherwise)."""

from __future__ import annotations

import errno
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

pytest.importorskip("zenoh")

from support.netns import NetnsPair, netns_supported, stop_process, wait_line  # noqa: E402

_WHY_NOT = netns_supported()
pytestmark = pytest.mark.skipif(_WHY_NOT is not None, reason=_WHY_NOT or "")

PORT = 7447          # the same port in both namespaces: each has its own port space


@pytest.fixture
def netns_down() -> Iterator[NetnsPair]:
    """Two fresh namespaces with the veth pair configured but down; deleted at teardown."""
    pair = NetnsPair.create()
    try:
        yield pair
    finally:
        pair.close()
        assert not pair.exists(), f"namespaces {pair.ns_a} / {pair.ns_b} left behind"


@pytest.fixture
def netns(netns_down: NetnsPair) -> NetnsPair:
    """Two namespaces joined by a veth pair that is up."""
    netns_down.up()
    return netns_down


# -- isolation --------------------------------------------------------------------------------
_PROBE = textwrap.dedent("""
    import json, socket, sys
    out = {}
    for name, host, port in json.loads(sys.argv[1]):
        s = socket.socket()
        s.settimeout(2.0)
        try:
            s.connect((host, port))
            out[name] = "ok"
        except OSError as err:
            out[name] = type(err).__name__ + ":" + str(err.errno)
        finally:
            s.close()
    print(json.dumps(out))
""")

_SERVER = textwrap.dedent("""
    import socket
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(("0.0.0.0", int(__import__("sys").argv[1])))
    s.listen(16)
    print("up", flush=True)
    while True:
        c, _ = s.accept()
        c.close()
""")


def _probe(pair: NetnsPair, ns: str, targets: list[tuple[str, str, int]]) -> dict[str, str]:
    res = pair.run(ns, [sys.executable, "-c", _PROBE, json.dumps(targets)], timeout_s=20.0)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_namespaces_are_isolated_until_the_veth_is_up(netns_down: NetnsPair) -> None:
    """B reaches A only over the veth, once it is up; each has its own loopback."""
    pair = netns_down
    assert set(pair.links(pair.ns_a)) == {"lo", pair.veth_a}
    assert set(pair.links(pair.ns_b)) == {"lo", pair.veth_b}
    server = pair.popen(pair.ns_a, [sys.executable, "-c", _SERVER, str(PORT)],
                        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    wait_line(server, "up", timeout_s=15.0)
    targets = [("a_addr", pair.addr_a, PORT), ("loopback", "127.0.0.1", PORT)]
    before = _probe(pair, pair.ns_b, targets)
    # no route to A while the link is down; B's loopback is its own (nothing listens there)
    assert before == {"a_addr": f"OSError:{errno.ENETUNREACH}",
                      "loopback": f"ConnectionRefusedError:{errno.ECONNREFUSED}"}, before
    assert _probe(pair, pair.ns_a, targets[1:]) == {"loopback": "ok"}      # A's own loopback
    pair.up()
    after = _probe(pair, pair.ns_b, targets)
    assert after["a_addr"] == "ok", after                                   # over the veth
    assert after["loopback"].startswith("ConnectionRefusedError"), after    # still not A's
    # the veth ends live in the namespaces only, not on the host
    host = subprocess.run(["ip", "-o", "link", "show"], capture_output=True, text=True,
                          check=True).stdout
    assert pair.veth_a not in host and pair.veth_b not in host


# -- phase 1: two FleetLink scripts --------------------------------------------------------------
_MEMBER = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from ftcstack.fleet.link import FleetLink
    from ftcstack.topics import FleetMemberState
    sysid, role, endpoint, duration_s, out_path = (int(sys.argv[1]), sys.argv[2], sys.argv[3],
                                                   float(sys.argv[4]), sys.argv[5])
    got = {}

    def on_state(st):
        got.setdefault(st.sysid, []).append([st.seq] + [float(v) for v in st.pos_ned_m])

    kw = {"listen": [endpoint]} if role == "listen" else {"connect": [endpoint]}
    link = FleetLink("netns", sysid, on_state=on_state, **kw)
    print("up", flush=True)
    t0 = time.monotonic()
    while len(link.alive()) < 2 and time.monotonic() - t0 < 20.0:
        time.sleep(0.01)
    alive_before = sorted(link.alive())
    n_send = int(round(duration_s * 20))
    t_next = time.monotonic()
    for seq in range(1, n_send + 1):
        pos = np.array([10.0 * sysid, 0.5 * seq, -5.0 - sysid])
        link.publish(FleetMemberState(sysid, seq, time.monotonic_ns() // 1000, pos,
                                      np.array([0.0, 10.0, 0.0]), 0.1 * sysid, 1.0,
                                      float("nan"), float("nan"), 3))
        t_next += 0.05
        time.sleep(max(0.0, t_next - time.monotonic()))
    # both send n_send samples: wait for the other's last one, then look (the other lingers)
    t0 = time.monotonic()
    while not any(r[0] == n_send for v in list(got.values()) for r in v[-1:]):
        if time.monotonic() - t0 > 10.0:
            break
        time.sleep(0.01)
    out = {"sysid": sysid, "sent": n_send, "alive_before": alive_before,
           "alive_after": sorted(link.alive()), "counters": link.counters,
           "members": sorted(link.members()), "got": {str(k): v for k, v in got.items()}}
    time.sleep(1.0)                       # stay up while the other one looks
    link.close()
    with open(out_path, "w") as f:
        json.dump(out, f)
""")


def test_two_fleet_links_across_namespaces(netns: NetnsPair, tmp_path: Path) -> None:
    """Two FleetLink scripts (A listens, B connects) swap 20 Hz states: all arrive, as sent."""
    pair = netns
    duration_s = 2.0
    out = {1: tmp_path / "a.json", 2: tmp_path / "b.json"}
    err = {k: open(tmp_path / f"{k}.err", "w") for k in (1, 2)}
    try:
        a = pair.popen(pair.ns_a, [sys.executable, "-c", _MEMBER, "1", "listen",
                                   f"tcp/{pair.addr_a}:{PORT}", str(duration_s), str(out[1])],
                       stdout=subprocess.PIPE, stderr=err[1])
        wait_line(a, "up", timeout_s=20.0)                 # A listens before B connects
        b = pair.popen(pair.ns_b, [sys.executable, "-c", _MEMBER, "2", "connect",
                                   f"tcp/{pair.addr_a}:{PORT}", str(duration_s), str(out[2])],
                       stdout=subprocess.PIPE, stderr=err[2])
        for proc in (a, b):
            proc.wait(timeout=40.0)
        for k, proc in ((1, a), (2, b)):
            assert proc.returncode == 0, (tmp_path / f"{k}.err").read_text()
    finally:
        for f in err.values():
            f.close()
        for proc in pair.procs:
            stop_process(proc)
    res = {k: json.loads(p.read_text()) for k, p in out.items()}
    for me, other in ((1, 2), (2, 1)):
        r = res[me]
        print(f"\nmember {me} in {pair.ns_a if me == 1 else pair.ns_b}: sent {r['sent']}, got "
              f"{len(r['got'].get(str(other), []))} of {res[other]['sent']} from {other}; "
              f"counters {r['counters']}")
        assert r["alive_before"] == [1, 2] and r["alive_after"] == [1, 2], r
        assert r["counters"]["joined"] == 1 and r["counters"]["left"] == 0, r["counters"]
        assert r["members"] == [other]
        assert set(r["got"]) == {str(other)}                      # own samples are not delivered
        rows = r["got"][str(other)]
        sent = res[other]["sent"]
        assert sent >= 0.8 * duration_s * 20
        # positions arrive as sent (bit-exact: f64 on the wire), in order, none lost
        assert [row[0] for row in rows] == list(range(1, sent + 1)), [row[0] for row in rows]
        for seq, n, e, d in rows:
            assert (n, e, d) == (10.0 * other, 0.5 * seq, -5.0 - other)
        c = r["counters"]
        assert c["dropped_malformed"] == c["dropped_out_of_order"] == c["dropped_stale"] == 0, c


# -- phase 2: two vehicles with the fleet on -----------------------------------------------------
def test_two_vehicles_fly_a_fleet_across_namespaces(netns: NetnsPair, tmp_path: Path) -> None:
    """Two ``ftcstack launch --fleet`` vehicles (x2, 20 s) see each other in their fleet logs."""
    from ftcstack.harness.bench import fleet_vehicle_cmd, read_fleet_csv

    pair = netns
    duration_s, speedup = 20.0, 2.0
    endpoint = f"tcp/{pair.addr_a}:{PORT}"
    procs = {}
    outs = {k: open(tmp_path / f"i{k}.out", "w") for k in (0, 1)}
    try:
        for k, ns in ((0, pair.ns_a), (1, pair.ns_b)):
            cmd = fleet_vehicle_cmd(
                k, tmp_path, fleet="netns", speedup=speedup, duration_s=duration_s,
                listen=[endpoint] if k == 0 else [], connect=[endpoint] if k == 1 else [],
                mavlink=[f"udpout:127.0.0.1:{14600 + k}"],       # each namespace's own loopback
                spawn=(0.0, 5.0 * k))
            procs[k] = pair.popen(ns, cmd, stdout=outs[k], stderr=subprocess.STDOUT,
                                  cwd=tmp_path)
        for k, proc in procs.items():
            try:
                proc.wait(timeout=duration_s / speedup + 60.0)
            except subprocess.TimeoutExpired:
                pass
    finally:
        for proc in procs.values():
            stop_process(proc, timeout_s=20.0)
        for f in outs.values():
            f.close()
    text = {k: (tmp_path / f"i{k}.out").read_text(errors="replace") for k in (0, 1)}
    for k, proc in procs.items():
        assert proc.returncode == 0, text[k]
        assert "Traceback" not in text[k], text[k]
        assert (tmp_path / f"i{k}.npz").exists(), text[k]          # a clean stop wrote the log
    logs = {k: read_fleet_csv(tmp_path / f"i{k}.fleet.csv") for k in (0, 1)}
    for k, log in logs.items():
        alive = log["fleet.n_alive"][np.isfinite(log["fleet.n_alive"])]
        rx = log["fleet.rx"][np.isfinite(log["fleet.rx"])]
        t = log["t_s"]
        print(f"\nvehicle {k}: {len(t)} rows to t={t[-1]:.1f} s, n_alive max "
              f"{alive.max() if alive.size else math.nan:.0f}, rx {rx.max() if rx.size else 0:.0f}")
        assert len(t) >= 0.5 * duration_s * 10 and t[-1] >= 0.8 * duration_s
        assert np.all(log["sysid"] == k + 1)
        assert alive.size and alive.max() == 2, alive
        assert rx.size and rx.max() >= 20, rx       # at least a second's worth of states
        assert np.nanmax(log["fleet.n_members"]) == 2     # the other's states were fresh
        for c in ("fleet.dropped_malformed", "fleet.dropped_out_of_order"):
            assert np.nanmax(log[c]) == 0, c
        assert log["fleet.joined"][-1] == 1
        # both log in the shared fleet frame: vehicle 1 sits 5 m east of the origin
        assert abs(np.nanmedian(log["truth.pos_e_m"]) - 5.0 * k) < 0.5
        assert abs(np.nanmedian(log["truth.pos_n_m"])) < 0.5
