"""The zenoh fleet link : encoding, state exchange, liveliness, drops, status.

Hermetic: every session is on 127.0.0.1 with a free TCP port picked here and multicast
scouting off; every session and subprocess started here is closed here. Time limits are wall
guards only (the measured delays are printed)."""

from __future__ import annotations

import math
import os
import signal
import socket
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from ftcstack.fleet import encoding  # noqa: E402
from ftcstack.fleet.encoding import decode, encode  # noqa: E402
from ftcstack.fleet.link import FleetLink, query_status, zenoh_config  # noqa: E402
from ftcstack.topics import FleetMemberState  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _state(sysid: int, seq: int, t_us: int | None = None, **kw) -> FleetMemberState:
    base = dict(sysid=sysid, seq=seq, timestamp_us=1000 * seq if t_us is None else t_us,
                pos_ned_m=np.array([1.0 * sysid, -2.5, -10.0 + 1e-9]),
                vel_ned_m_s=np.array([0.1, 0.2 * sysid, -0.3]), heading_rad=0.7,
                weight=1.0, r_g=0.999, rmt_s=float("nan"), flags=0b0011)
    base.update(kw)
    return FleetMemberState(**base)


def _wait(pred, timeout_s: float = 3.0) -> float:
    """Poll ``pred`` until true; returns the wall time it took (fails past the guard)."""
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.002)
    return time.monotonic() - t0


@pytest.fixture
def endpoint():
    return f"tcp/127.0.0.1:{_free_port()}"


@pytest.fixture
def links(endpoint):
    made: list[FleetLink] = []

    def make(sysid: int, fleet: str = "t", listen: bool = False, **kw) -> FleetLink:
        if listen:
            link = FleetLink(fleet, sysid, listen=[endpoint], **kw)
        else:
            link = FleetLink(fleet, sysid, connect=[endpoint], **kw)
        made.append(link)
        return link

    yield make
    for link in made:
        link.close()


# -- encoding ---------------------------------------------------------------------------------
def test_encoding_round_trip_is_bit_exact() -> None:
    st = _state(7, 2**40 + 3, t_us=2**63 + 11, heading_rad=-math.pi, weight=0.35,
                r_g=float("nan"), rmt_s=123.456789, flags=0b1010)
    data = encode(st)
    assert len(data) == encoding.SIZE == 102
    back = decode(data, received_us=42)
    assert back.sysid == 7 and back.seq == st.seq and back.timestamp_us == st.timestamp_us
    assert back.pos_ned_m.tobytes() == st.pos_ned_m.tobytes()
    assert back.vel_ned_m_s.tobytes() == st.vel_ned_m_s.tobytes()
    assert (back.heading_rad, back.weight, back.rmt_s, back.flags) == (-math.pi, 0.35,
                                                                        123.456789, 0b1010)
    assert math.isnan(back.r_g) and back.received_us == 42


def test_decode_rejects_bad_magic_version_length_and_values() -> None:
    good = encode(_state(3, 1))
    decode(good)
    bad = [b"", b"F", b"XX" + good[2:], good[:2] + bytes([2]) + good[3:], good[:-1],
           good + b"\0", good[:3] + b"\0" + good[4:]]           # sysid 0
    for field, value in (("weight", 1.5), ("weight", float("nan")), ("r_g", -0.1),
                         ("rmt_s", -1.0), ("heading_rad", float("inf"))):
        bad.append(encode(_state(3, 1, **{field: value})))
    bad.append(encode(_state(3, 1, pos_ned_m=np.array([0.0, float("nan"), 0.0]))))
    for data in bad:
        with pytest.raises(ValueError):
            decode(data)
    with pytest.raises(ValueError, match="unknown version"):
        decode(good[:2] + bytes([9]) + good[3:])
    with pytest.raises(ValueError):
        encode(_state(256, 1))
    # the header layout is as documented: magic, version, sysid, flags at fixed offsets
    magic, ver, sysid, flags = struct.unpack_from("<2sBBH", good)
    assert (magic, ver, sysid, flags) == (b"FS", 1, 3, 0b0011)


# -- exchange ---------------------------------------------------------------------------------
def test_three_links_exchange_states_and_ignore_their_own(links) -> None:
    seen: list[tuple[int, int]] = []

    def hook(st: FleetMemberState) -> None:
        seen.append((st.sysid, st.seq))
        raise RuntimeError("a broken hook must not break the link")

    a, b, c = links(1, listen=True), links(2, on_state=hook), links(3)
    _wait(lambda: all(x.alive() == {1, 2, 3} for x in (a, b, c)))
    for seq in range(1, 4):
        for link in (a, b, c):
            link.publish(_state(link.sysid, seq))
        time.sleep(0.01)
    _wait(lambda: all(set(x.members()) == {1, 2, 3} - {x.sysid}
                      and all(s.seq == 3 for s in x.members().values()) for x in (a, b, c)))
    got = b.members()[3]
    ref = _state(3, 3)
    assert np.array_equal(got.pos_ned_m, ref.pos_ned_m) and got.flags == ref.flags
    assert got.received_us > 0 and got.timestamp_us == 3000
    for x in (a, b, c):
        cnt = x.counters
        assert cnt["received"] == 6 and cnt["joined"] == 2, cnt      # own 3 samples not counted
        assert cnt["dropped_malformed"] == cnt["dropped_out_of_order"] == 0
    assert sorted(seen) == [(1, 1), (1, 2), (1, 3), (3, 1), (3, 2), (3, 3)]
    with pytest.raises(ValueError):
        a.publish(_state(2, 9))                                       # not this link's sysid


def test_out_of_order_and_stale_samples_are_dropped(links) -> None:
    clock = {"now": 10_000_000}
    rx = links(1, listen=True, stale_s=0.5, clock_us=lambda: clock["now"])
    tx = links(2)
    _wait(lambda: rx.alive() == {1, 2})
    tx.publish(_state(2, 5, t_us=1_000_000))
    _wait(lambda: 2 in rx.members())
    tx.publish(_state(2, 4, t_us=1_100_000))                          # seq went back
    tx.publish(_state(2, 5, t_us=1_200_000))                          # repeated seq
    _wait(lambda: rx.counters["dropped_out_of_order"] == 2)
    # 0.8 s of sender time later it arrives 2 s later by the receiver: 1.2 s late in transit
    clock["now"] += 2_000_000
    tx.publish(_state(2, 6, t_us=1_800_000))
    _wait(lambda: rx.counters["dropped_stale"] == 1)
    assert rx.members(clock["now"]) == {}                             # seq 5 is 2 s old: stale
    assert rx.counters["dropped_stale"] == 2                          # counted once ...
    rx.members(clock["now"])
    assert rx.counters["dropped_stale"] == 2                          # ... not on every call
    tx.publish(_state(2, 7, t_us=3_800_000))                          # on time again
    _wait(lambda: rx.members(clock["now"]).get(2) is not None)
    assert rx.members(clock["now"])[2].seq == 7
    assert rx.members(clock["now"] + 600_000) == {}
    # the sender's clock steps back 2 s for good (it fell behind real time): a few samples are
    # dropped as late, then its samples are accepted again
    before = rx.counters["dropped_stale"]
    received0 = rx.counters["received"]
    for k in range(20):
        clock["now"] += 50_000
        tx.publish(_state(2, 8 + k, t_us=3_800_000 + 50_000 * (k + 1) - 2_000_000))
        # each sample is received before the receiver's clock moves on (a loaded machine's
        # late callback would otherwise see it later than the step it was sent in)
        _wait(lambda: rx.counters["received"] == received0 + k + 1)
    assert rx.counters["received"] == 25
    dropped = rx.counters["dropped_stale"] - before
    assert 1 <= dropped <= 12, dropped
    assert rx.members(clock["now"])[2].seq == 27


def test_malformed_payloads_are_counted_and_never_raise(links, endpoint) -> None:
    rx = links(1, listen=True)
    tx = links(2)
    _wait(lambda: rx.alive() == {1, 2})
    raw = zenoh.open(zenoh_config(connect=[endpoint]))
    try:
        good = encode(_state(2, 1))
        raw.put("ftcstack/t/2/state", good)          # a valid one first: the route is up
        _wait(lambda: 2 in rx.members())
        junk = [b"", b"\xff" * 7, b"not a state", good[:50], good + b"x",
                good[:2] + bytes([7]) + good[3:],                     # unknown version
                encode(_state(3, 1))]                                 # sysid 3 on key 2
        for data in junk:
            raw.put("ftcstack/t/2/state", data)
        for key in ("ftcstack/t/0/state", "ftcstack/t/abc/state", "ftcstack/t/300/state",
                    "ftcstack/t/02/state", "ftcstack/t/²/state"):
            raw.put(key, good)
        raw.delete("ftcstack/t/2/state")
        _wait(lambda: rx.counters["dropped_malformed"] == len(junk) + 6)
        tx.publish(_state(2, 2))                                      # the link still works
        _wait(lambda: rx.members()[2].seq == 2)
        assert rx.counters["dropped_malformed"] == len(junk) + 6
        assert rx.members()[2].seq == 2
    finally:
        raw.close()


def test_status_queryable_answers(links, endpoint) -> None:
    a, b = links(1, listen=True), links(2)
    _wait(lambda: a.alive() == {1, 2} and b.alive() == {1, 2})
    a.publish(_state(1, 1, weight=0.4, flags=0b0111))
    b.publish(_state(2, 1, rmt_s=300.0))
    _wait(lambda: 2 in a.members() and 1 in b.members())
    ground = zenoh.open(zenoh_config(connect=[endpoint]))
    try:
        replies: list[dict] = []
        t0 = time.monotonic()
        while len(replies) < 2 and time.monotonic() - t0 < 5.0:   # until its routes are up
            replies = query_status(ground, "t", timeout_s=1.0)
    finally:
        ground.close()
    assert sorted(r["responder"] for r in replies) == [1, 2]
    view = {r["responder"]: {m["sysid"]: m for m in r["members"]} for r in replies}
    assert view[2][1]["weight"] == 0.4 and view[2][1]["flags"] == 0b0111
    assert 0.0 <= view[2][1]["age_s"] < 2.0 and view[2][1]["alive"]
    assert view[1][2]["rmt_s"] == 300.0 and view[1][2]["r_g"] == 0.999
    assert view[1][1]["self"] and view[1][1]["rmt_s"] is None          # NaN -> null
    assert {r["responder"] for r in a.query_status(timeout_s=2.0)} == {1, 2}


# -- liveliness -------------------------------------------------------------------------------
def test_closed_link_leaves_within_2_s(links) -> None:
    a, b = links(1, listen=True), links(2)
    _wait(lambda: a.alive() == {1, 2})
    b.publish(_state(2, 1))
    _wait(lambda: 2 in a.members())
    t0 = time.monotonic()
    b.close()
    dt = _wait(lambda: a.alive() == {1} and a.members() == {}, timeout_s=2.0)
    print(f"\nclosed link: token gone after {dt * 1e3:.1f} ms (since close: "
          f"{(time.monotonic() - t0) * 1e3:.1f} ms)")
    assert a.counters["left"] == 1


_CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from ftcstack.fleet.link import FleetLink
    from ftcstack.topics import FleetMemberState
    link = FleetLink("t", 5, connect=[sys.argv[1]])
    seq = 0
    while True:
        seq += 1
        link.publish(FleetMemberState(5, seq, time.monotonic_ns() // 1000, np.zeros(3),
                                      np.zeros(3), 0.0, 1.0, float("nan"), float("nan"), 3))
        print("up", flush=True) if seq == 1 else None
        time.sleep(0.05)
""")


def test_killed_process_token_vanishes_within_2_s(links, endpoint) -> None:
    a = links(1, listen=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, endpoint], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait(lambda: 5 in a.members() or proc.poll() is not None, timeout_s=15.0)
        assert proc.poll() is None, proc.stderr.read()
        assert a.alive() == {1, 5} and a.counters["joined"] == 1
        os.kill(proc.pid, signal.SIGKILL)
        dt = _wait(lambda: 5 not in a.alive() and 5 not in a.members(), timeout_s=2.0)
        print(f"\nSIGKILLed member: token gone after {dt * 1e3:.1f} ms")
        assert a.counters["left"] == 1
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=5)
        proc.stdout.close()
        proc.stderr.close()


def test_rejoined_member_is_accepted_from_seq_zero(links) -> None:
    a, b = links(1, listen=True), links(2)
    b.publish(_state(2, 50))
    _wait(lambda: 2 in a.members())
    b.close()
    _wait(lambda: 2 not in a.alive())
    b2 = links(2)
    _wait(lambda: 2 in a.alive())
    b2.publish(_state(2, 1))
    _wait(lambda: 2 in a.members())
    assert a.members()[2].seq == 1 and a.counters["dropped_out_of_order"] == 0
    assert a.counters["joined"] == 2 and a.counters["left"] == 1


def test_bad_constructor_arguments_are_rejected() -> None:
    for kwargs in ({"fleet": "a/b", "sysid": 1}, {"fleet": "a*", "sysid": 1},
                   {"fleet": "ok", "sysid": 0}, {"fleet": "ok", "sysid": 256},
                   {"fleet": "ok", "sysid": 1, "stale_s": 0.0}):
        with pytest.raises(ValueError):
            FleetLink(**kwargs)


def test_config_file_and_explicit_endpoints(tmp_path: Path, endpoint) -> None:
    conf = tmp_path / "zenoh.json5"
    conf.write_text('{ mode: "peer", listen: { endpoints: ["%s"] },\n'
                    '  scouting: { multicast: { enabled: false } } }\n' % endpoint)
    a = FleetLink("cfg", 1, config_file=str(conf), lease_s=2.0)
    b = FleetLink("cfg", 2, connect=[endpoint])
    try:
        fc = zenoh_config(config_file=str(conf), lease_s=2.0)
        assert fc.get_json("transport/link/tx/lease") == "2000"
        assert fc.get_json("listen/endpoints") == '["%s"]' % endpoint
        assert zenoh_config(connect=[endpoint]).get_json("scouting/multicast/enabled") == "false"
        assert zenoh_config().get_json("mode") == '"peer"'
        _wait(lambda: a.alive() == {1, 2} == b.alive())
        b.publish(_state(2, 1))
        _wait(lambda: 2 in a.members())
    finally:
        b.close()
        a.close()
