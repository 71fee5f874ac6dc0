"""The fleet acceptance, flown by real processes: ``ftcstack fleet`` starts five X8 vehicle
processes (zenoh over loopback TCP, free ports, 12 m spawn grid), the test flies them over
MAVLink as a ground station would (pymavlink: arm, takeoff, a DO_REPOSITION each outward at its
own speed of 2-4 m/s for 5 s, so they start spread out (D_max > 2R) with different
velocities, then the fleet goal MAV_CMD_USER_1 with the engage flag to member 1 only), and
judges the flight on the vehicles' logs (truth in the fleet frame beside what each member
published, docs/FLEET.md "Fleet log"):

* converged (every pairwise speed difference < 0.2 m/s, held 3 s) within 30 s of FLEET, by
  the vehicle clock; D_min(truth) > r0 from takeoff to the end; after convergence every member
  within R(5, r0) of the healthy centroid and D_max < 2R;
* malformed payloads put on the fleet key space by the test are counted by every member;
* member 5 SIGKILLed: the others see its token vanish, drop to 4 members and R(4, r0) within
  2 s of their own clocks, stay in FLEET and re-converge;
* member 2 has a momentary motor fault from its fleet scenario (motor 3 at 50 % for 6 s): it
  publishes w*, the others widen to R(4) + R_s while it lasts and come back to R(4) after.
"""

from __future__ import annotations

import math
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs_tools import fleet_analysis as fa
from ftcstack.fleet.flocking import FlockingParams, formation_radius
from ftcstack.params import PARAM_BY_NAME
from gcs_tools import fly
from gcs_tools.common import Vehicle, local_offset, offset_latlon

ROOT = Path(__file__).resolve().parents[2]
N = 5
#: real time x1: five vehicle processes take ~1 core in flight (measured ~20 % of a core each at
#: x1), which leaves CI's other xdist worker its core; at x2 the vehicles starved each other at
#: load > 10 and convergence slowed (stale samples)
SPEEDUP = 1.0
FAULT_AT_S, FAULT_FOR_S = 70.0, 5.0        # member 2's clock (fleet scenario)
KILLED = 5
GOAL_VEL = (1.0, 0.5, 0.0)


def _port_block(n: int) -> int:
    """A base port with base..base+n-1 free for both TCP and UDP on loopback now."""
    rng = random.Random(os.getpid() ^ time.time_ns())
    for _ in range(200):
        base = rng.randrange(20000, 60000 - n)
        socks = []
        try:
            for p in range(base, base + n):
                for kind in (socket.SOCK_STREAM, socket.SOCK_DGRAM):
                    s = socket.socket(socket.AF_INET, kind)
                    socks.append(s)
                    s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port block")


def _until(cond, timeout_s: float, vehicles: list[Vehicle], what: str) -> None:  # noqa: ANN001
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        for v in vehicles:
            v.drain(0.02)
        if cond():
            return
    from gcs_tools.common import mode_name
    state = "; ".join(f"sysid {v.sysid} {mode_name(v.heartbeat.custom_mode) if v.heartbeat else '?'}"
                      f" alt {_alt(v):.1f} texts {[t for _, _, t in v.statustexts[-4:]]}"
                      for v in vehicles)
    raise AssertionError(f"timed out waiting for {what}: {state}")


def _fleet_mode(v: Vehicle) -> bool:
    hb = v.heartbeat
    return hb is not None and (hb.custom_mode >> 16) & 0xFF == 6 and (hb.custom_mode >> 24) & 0xFF == 1


def _alt(v: Vehicle) -> float:
    g = v.last.get("GLOBAL_POSITION_INT")
    return g.relative_alt * 1e-3 if g is not None else float("nan")


@pytest.fixture
def fleet_run(tmp_path: Path):
    """Start the fleet, yield the context, stop the launcher by pid (it stops its vehicles)."""
    zport, mport, gport = _port_block(N), _port_block(N), _port_block(1)
    fleet = f"t{os.getpid()}"
    scen = tmp_path / "fleet.yaml"
    scen.write_text(f"members:\n  2: {{faults: [\"motor:3:effectiveness=0.5@{FAULT_AT_S:g}"
                    f"+{FAULT_FOR_S:g}\"]}}\n")
    out = tmp_path / "fleet"
    vehicles = [Vehicle(f"udpin:127.0.0.1:{mport + k}", echo_statustext=False) for k in range(N)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "ftcstack.apps.cli", "fleet", "--airframe", "octo_x8_coax",
         "--count", str(N), "--spacing", "12", "--speedup", f"{SPEEDUP:g}", "--fleet", fleet,
         "--zenoh-port", str(zport), "--mavlink-port", str(mport), "--gcs-port", str(gport),
         "--scenario", str(scen), "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    lines: list[str] = []
    try:
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if sum("(pid " in ln for ln in lines) == N:
                break
        pids = {int(ln.split("sysid ")[1].split()[0]): int(ln.split("(pid ")[1].split(")")[0])
                for ln in lines if "(pid " in ln}
        assert len(pids) == N, "".join(lines)
        yield {"proc": proc, "vehicles": vehicles, "pids": pids, "out": out, "fleet": fleet,
               "zport": zport, "lines": lines}
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
        for v in vehicles:
            v.close()


def _put_garbage(zport: int, fleet: str) -> int:
    """Malformed payloads on the fleet key space from a zenoh session of the test's."""
    import zenoh

    from ftcstack.fleet.link import zenoh_config
    junk = [b"", b"\x00", b"FS", b"FS\x02" + bytes(99), b"FS\x01" + bytes(50), os.urandom(102),
            os.urandom(7)]
    keys = [f"ftcstack/{fleet}/3/state", f"ftcstack/{fleet}/abc/state",
            f"ftcstack/{fleet}/0/state", f"ftcstack/{fleet}/goal"]
    session = zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{zport}"]))
    n = 0
    try:
        time.sleep(1.0)
        for key in keys:
            for data in junk:
                session.put(key, data)
                n += 1
        time.sleep(0.5)
    finally:
        session.close()
    return n


@pytest.mark.interop
def test_five_processes_flock_survive_a_kill_and_support_a_faulty_member(fleet_run) -> None:
    vs: list[Vehicle] = fleet_run["vehicles"]
    for k, v in enumerate(vs):
        v.sysid = k + 1
        assert v.wait_heartbeat(30.0) is not None, f"no HEARTBEAT from sysid {k + 1}"
    for v in vs:
        fly.arm(v, ready_timeout=60.0)
        fly.takeoff(v, 10.0, wait=False)
    _until(lambda: all(_alt(v) > 9.0 for v in vs), 90.0, vs, "all at 10 m")
    # spread out with different velocities: a goto each, own direction and speed, for ~3 s
    rng = np.random.default_rng(3)
    fixes = [v.last["GLOBAL_POSITION_INT"] for v in vs]
    lat0, lon0 = fixes[0].lat * 1e-7, fixes[0].lon * 1e-7
    ne = np.array([local_offset(lat0, lon0, g.lat * 1e-7, g.lon * 1e-7) for g in fixes])
    for k, v in enumerate(vs):            # away from the group's centre: no paths cross
        g = fixes[k]
        out = ne[k] - ne.mean(axis=0)
        ang = math.atan2(out[1], out[0]) + rng.uniform(-0.3, 0.3)
        lat, lon = offset_latlon(g.lat * 1e-7, g.lon * 1e-7, 40 * math.cos(ang), 40 * math.sin(ang))
        fly.reposition(v, lat, lon, 10.0, speed_m_s=float(rng.uniform(2.0, 4.0)))
    t_go = vs[0].vehicle_time_s
    _until(lambda: vs[0].vehicle_time_s > t_go + 5.0, 30.0, vs, "5 s of spreading out")
    # the fleet goal to member 1 only: migration velocity + engage; every member enters FLEET
    r = vs[0].command(31010, [1 | 8, *GOAL_VEL, math.nan, math.nan, math.nan])
    assert r.accepted, r.texts
    _until(lambda: all(_fleet_mode(v) for v in vs), 20.0, vs, "FLEET mode on every member")
    t0 = vs[0].vehicle_time_s
    # 30 s of vehicle time to converge (judged on the logs), garbage on the key space meanwhile
    n_junk = _put_garbage(fleet_run["zport"], fleet_run["fleet"])
    # kill once the fleet is seen converged on the ground station (GLOBAL_POSITION_INT
    # velocities, estimates) for 3 s of vehicle time, at the latest 32 s after FLEET
    seen = {"since": None}

    def converged_or_late() -> bool:
        now = vs[0].vehicle_time_s
        g = [v.last.get("GLOBAL_POSITION_INT") for v in vs]
        if all(x is not None for x in g):
            vel = np.array([[x.vx, x.vy] for x in g]) * 0.01
            spread = max(np.linalg.norm(a - b) for a in vel for b in vel)
            if spread < 0.15:
                seen["since"] = now if seen["since"] is None else seen["since"]
            else:
                seen["since"] = None
        return now > t0 + 32.0 or (seen["since"] is not None and now - seen["since"] > 3.0)

    _until(converged_or_late, 90.0, vs, "convergence (or 32 s of flocking)")
    assert all(_fleet_mode(v) for v in vs), "a member left FLEET mode before the kill"
    assert vs[1].vehicle_time_s < FAULT_AT_S - 8.0, "timeline overran: kill too late"
    os.kill(fleet_run["pids"][KILLED], signal.SIGKILL)
    kill_wall = time.time()
    survivors = [v for v in vs if v.sysid != KILLED]
    t_fault_end = FAULT_AT_S + FAULT_FOR_S + 4.0
    _until(lambda: vs[1].vehicle_time_s > t_fault_end, 120.0, survivors,
           "member 2's fault window to pass")
    assert all(_fleet_mode(v) for v in survivors), "a survivor left FLEET mode"
    # stop the fleet (SIGTERM to the launcher: it stops the vehicles, they write their logs)
    proc = fleet_run["proc"]
    os.kill(proc.pid, signal.SIGTERM)
    proc.wait(timeout=60)
    out: Path = fleet_run["out"]
    paths = [out / f"i{k}.fleet.csv" for k in range(N)]
    trace = fa.load_fleet(paths)
    _judge(trace, kill_wall, n_junk)
    from gcs_tools.fleet_plot import plot_fleet        # the ground view's plot of the run
    png = plot_fleet(paths, out / "fleet.png")
    assert png.stat().st_size > 20_000


def _judge(trace: fa.FleetTrace, kill_wall: float, n_junk: int) -> None:
    p = FlockingParams.from_store(type("S", (), {"get": staticmethod(
        lambda n: float(PARAM_BY_NAME[n].default))})())
    r0 = float(np.nanmax(trace.r0))                 # the safety distance, judged on truth
    assert r0 >= 2.0 * 1.0                          # at least two X8 spans (span ~1.02 m)
    # the law's pole: r0 + the navigation margin (FLK_NSIG sqrt(2) eph), the radius from it
    r0_law = float(np.nanmax(np.concatenate([r["fleet.r0_law_m"] for r in trace.raw])))
    assert r0_law > r0
    r5, r4 = formation_radius(5, r0_law, p), formation_radius(4, r0_law, p)
    t = trace.t_wall
    k_kill = int(np.searchsorted(t, kill_wall - trace.wall0))
    active_all = np.all(trace.active | ~trace.present, axis=1) & np.any(trace.present, axis=1)
    k_eng = int(np.flatnonzero(active_all & (np.arange(len(t)) < k_kill))[0])
    t_conv = fa.convergence_time(trace, t[k_eng], 0.2, hold_s=3.0)
    assert math.isfinite(t_conv), "never converged"
    conv_s = float(fa.vehicle_time_at(trace, 0, t_conv) - fa.vehicle_time_at(trace, 0, t[k_eng]))
    dmin = fa.d_min(trace)
    k_conv = int(np.searchsorted(t, t_conv))
    cd = fa.centroid_distance(trace)
    before_kill = slice(k_conv, k_kill - 2)
    print(f"FLEET at t_wall {t[k_eng]:.1f} s; converged {conv_s:.1f} s (vehicle clock) later; "
          f"D_min {np.nanmin(dmin):.2f} m (r0 {r0:.2f}); D_max after convergence "
          f"{np.nanmax(fa.d_max(trace)[before_kill]):.2f} m (2R {2 * r5:.2f}, law r0 {r0_law:.2f}); "
          f"max d to centroid "
          f"{np.nanmax(cd[before_kill]):.2f} m (R {r5:.2f})")
    assert conv_s < 30.0
    assert np.nanmin(dmin) > r0
    assert np.nanmax(cd[before_kill]) <= r5
    assert np.nanmax(fa.d_max(trace)[before_kill]) < 2 * r5
    # malformed payloads counted by every member
    print(f"malformed: {n_junk} put by the test; counted by the members: "
          f"{[int(np.nanmax(trace.raw[k]['fleet.dropped_malformed'])) for k in range(N)]}")
    for k in range(N):
        drops = trace.raw[k]["fleet.dropped_malformed"]
        assert np.nanmax(drops) >= n_junk - 7, (k, np.nanmax(drops), n_junk)  # '/abc/' and
        # '/0/' keys are matched by '*' and counted too; the goal key's 7 by the goal subscriber
    # the kill: the survivors see it within 2 s of their own clocks, shrink to R(4), fly on
    killed = KILLED - 1
    for k in range(N):
        if k == killed:
            assert not trace.present[-1, k]
            continue
        raw = trace.raw[k]
        t_kill_v = float(np.interp(kill_wall, raw["wall_s"], raw["t_s"]))
        after = raw["t_s"] > t_kill_v - 0.5
        seen = np.flatnonzero(after & (raw["fleet.n_alive"] <= N - 1))
        assert seen.size, f"member {k + 1} never saw the kill"
        delay = raw["t_s"][seen[0]] - t_kill_v
        shrink = np.flatnonzero(after & (np.abs(raw["fleet.r_eff_m"] - r4) < 1e-6))
        print(f"member {k + 1}: token gone {delay:.2f} s after the kill, R_eff "
              f"{raw['fleet.r_eff_m'][seen[0]]:.2f} m")
        assert delay < 2.0
        assert shrink.size and raw["t_s"][shrink[0]] - t_kill_v < 2.0
        flying = raw["t_s"] > t_kill_v
        assert np.all(raw["fleet.active"][flying] == 1), f"member {k + 1} left FLEET"
    # member 2's momentary fault: w* while it lasts, the others widen and come back
    raw2 = trace.raw[1]
    in_fault = (raw2["t_s"] > FAULT_AT_S + 0.5) & (raw2["t_s"] < FAULT_AT_S + FAULT_FOR_S)
    assert np.all(raw2["fleet.weight"][in_fault] == pytest.approx(p.w_star))
    assert raw2["fleet.weight"][-1] == 1.0
    for k in (0, 2, 3):
        raw = trace.raw[k]
        walls = raw2["wall_s"][in_fault]
        r_during = np.interp(walls, raw["wall_s"], raw["fleet.r_eff_m"])
        frac = np.mean(np.abs(r_during - (r4 + p.r_s_m)) < 1e-6)
        print(f"member {k + 1}: R_eff {r4 + p.r_s_m:.2f} m during member 2's fault on "
              f"{100 * frac:.0f} % of it, {raw['fleet.r_eff_m'][-1]:.2f} m at the end")
        assert frac > 0.9
        assert raw["fleet.r_eff_m"][-1] == pytest.approx(r4)
    assert np.nanmin(dmin[k_kill:]) > r0
