"""``ftcstack bench``: per-stage time per tick and lockstep speed, for each airframe, then the
MAVLink endpoint.

Wall-clock figures on a shared machine are noisy: medians and p99 over thousands of ticks are
printed, never asserted. The flight benchmarked is the demo's (takeoff, square, land), so every
stage does its real work (the estimator fuses GPS/baro/mag, the mixer solves QPs in flight).

FDD (:func:`bench_fdd`): the fault detection stage and its parts (actuator bank, sensor FDD,
saturation monitor) per tick inside lockstep flights, binned by the FaultReport into hover,
fault pending and fault isolated, for a few fault cases (:data:`FDD_CASES`).

Battery (:func:`bench_battery`): the battery health monitor's cost per tick over a 20 min
synthetic flight (EKF on each 100 Hz reading, prediction at 1 Hz).

MAVLink (:func:`bench_mavlink`): the endpoint's own cost per tick (``MavlinkEndpoint.step``:
reading, handling, streaming) at the default stream rates with two in-memory links, hovering;
and the COMMAND_ACK latency in real time: wall time from ``sendto`` of a COMMAND_LONG to the
receipt of its ACK, against a launched ``ftcstack launch`` process over UDP on localhost (on the
vehicle's clock the ACK is in the same tick as the command; the wall latency is the wait for the
next tick to start plus that tick's plant, stack and endpoint time).

Fleet link (:func:`bench_fleet_link`): zenoh state exchange latency between vehicle processes on
loopback at 20 Hz x 10 vehicles (median, p99). Flocking (:func:`bench_flocking`): one member's
law per call with 10 members, and the point-mass fleet simulator's speed. Fleet capacity
(:func:`bench_fleet_capacity`): how many ``ftcstack launch --fleet`` vehicles keep real time x1
on this machine (2..12 vehicles, each one's real-time factor from its fleet CSV).
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ftcstack.config import AirframeConfig, list_airframes, load_airframe


def _stats_us(samples_ns: list[int]) -> tuple[float, float]:
    if not samples_ns:
        return float("nan"), float("nan")
    a = np.asarray(samples_ns, dtype=float) / 1000.0
    return float(np.median(a)), float(np.percentile(a, 99))


def bench_airframe(airframe: AirframeConfig, seed: int = 0) -> dict:
    """Fly the demo square twice: once with per-stage timing, once plain for lockstep speed."""
    from ftcstack.harness.sitl import fly_square, SitlVehicle, ScriptedPilot, square_mission

    sim = SitlVehicle(airframe, log_rate_hz=50.0, keep_samples=True)
    pilot = ScriptedPilot(10.0, square_mission(10.0, 10.0, 2.0))
    sim.run(pilot.done, 150.0, on_tick=pilot)
    stages = {}
    for task in sim.autopilot.tasks:
        med, p99 = _stats_us(task.samples_ns)
        stages[task.name] = {"rate_hz": task.rate_hz, "median_us": med, "p99_us": p99,
                             "per_tick_us": med / task.divider, "overruns": task.overruns,
                             "runs": task.runs}
    plant_med, plant_p99 = _stats_us(sim.plant_ns)
    ap_med, ap_p99 = _stats_us(sim.autopilot_ns)
    tick = np.asarray(sim.plant_ns[: len(sim.autopilot_ns)]) + np.asarray(sim.autopilot_ns)
    tick_med, tick_p99 = _stats_us(list(tick))
    # plain run: lockstep speed including logging, as `ftcstack demo --lockstep` runs
    wall0 = time.perf_counter()
    _, _, result = fly_square(airframe, seed=seed)
    wall = time.perf_counter() - wall0
    return {
        "airframe": airframe.name, "tick_hz": sim.autopilot.tick_hz, "stages": stages,
        "plant": {"median_us": plant_med, "p99_us": plant_p99},
        "autopilot_tick": {"median_us": ap_med, "p99_us": ap_p99},
        "whole_tick": {"median_us": tick_med, "p99_us": tick_p99},
        "sim_s": result.sim_time_s, "wall_s": wall, "lockstep_speedup": result.sim_time_s / wall,
    }


#: FDD benchmark cases: (label, airframe, ESC telemetry, fault kind, motor, value)
FDD_CASES: tuple[tuple[str, str, bool, str, int, float], ...] = (
    ("X8 motor 1 off, ESC on", "octo_x8_coax", True, "off", 1, float("nan")),
    ("X8 motor 1 off, ESC off", "octo_x8_coax", False, "off", 1, float("nan")),
    ("X8 motor 7 prop 50 %", "octo_x8_coax", True, "prop_damage", 7, 0.5),
)


def bench_fdd_case(airframe: str = "octo_x8_coax", esc: bool = True, kind: str = "off",
                   motor: int = 1, value: float = float("nan"), fault_s: float = 15.0,
                   end_s: float = 19.0, seed: int = 1) -> dict:
    """Wall time of the FDD stage and of each part, per tick, inside a lockstep flight: take
    off to 10 m, hover, ``kind`` on ``motor`` at ``fault_s``. Ticks are binned by the
    FaultReport: ``hover`` (from 12 s to the fault), ``pending`` (detected, none isolated),
    ``isolated`` (an actuator isolated). Medians / p99 in us (``perf_counter_ns`` around each
    call; the same calls the autopilot's ``fdd`` task makes)."""
    import dataclasses

    from ftcstack.harness.sitl import ScriptedPilot, SitlVehicle, square_mission
    from vehicles.base import WorldConfig
    from vehicles.faults import FaultSpec

    af = load_airframe(airframe)
    if not esc:
        af = dataclasses.replace(af, sensors=dataclasses.replace(af.sensors, esc_telemetry=False))
    sim = SitlVehicle(af, WorldConfig(seed=seed), log_rate_hz=5.0)
    pilot = ScriptedPilot(10.0, square_mission(10.0, 10.0, 2.0), hold_s=1e9)
    sim.inject(FaultSpec("motor", kind, motor, value=value, start_s=fault_s))
    fdd = sim.autopilot.fdd
    perf = time.perf_counter_ns
    last = {"actuators": 0, "sensors": 0, "saturation": 0, "stage": 0}

    def timed(obj, key):  # noqa: ANN001, ANN202
        inner = obj.step

        def step(*args):  # noqa: ANN002, ANN202
            t0 = perf()
            out = inner(*args)
            last[key] = perf() - t0
            return out
        obj.step = step

    for part in ("actuators", "sensors", "saturation"):
        timed(getattr(fdd, part), part)
    timed(fdd, "stage")
    # the ESC evidence inside the actuator FDD (direct evidence, not the bank), timed apart
    esc_inner = fdd.actuators._esc_step

    def esc_step(*args):  # noqa: ANN002, ANN202
        t0 = perf()
        out = esc_inner(*args)
        last["esc"] += perf() - t0
        return out
    fdd.actuators._esc_step = esc_step
    last["esc"] = 0
    rows: list[tuple[float, str, dict]] = []

    def on_tick(s: SitlVehicle) -> None:
        pilot(s)
        rep = s.autopilot.fault_report
        if rep is None or s.t_s < 12.0:
            return
        state = "isolated" if rep.isolated_actuators else \
            "pending" if (rep.detected and s.t_s >= fault_s) else "hover" if s.t_s < fault_s else ""
        if state:
            row = dict(last)
            row["bank"] = row["actuators"] - row["esc"]
            rows.append((s.t_s, state, row))
        last["esc"] = 0

    sim.run(lambda s: s.t_s >= end_s, end_s, on_tick=on_tick)
    out: dict = {"airframe": airframe, "esc": esc, "fault": f"motor {motor} {kind}"}
    for state in ("hover", "pending", "isolated"):
        sel = [r[2] for r in rows if r[1] == state]
        out[state] = {"ticks": len(sel)}
        for key in list(last) + ["bank"]:
            med, p99 = _stats_us([r[key] for r in sel])
            out[state][key] = {"median_us": med, "p99_us": p99}
    return out


def bench_fdd() -> dict:
    """The FDD stage per tick (hover, fault pending, fault isolated) for :data:`FDD_CASES`;
    printed by ``ftcstack bench``."""
    results = []
    print("\n== FDD stage (wall-clock per tick, median / p99 us; lockstep flights, fault at 15 s)")
    print("  (actuators = the actuator FDD: bank = residual + KF bank + effectiveness, esc = its "
          "ESC-telemetry evidence)")
    print(f"  {'case':<26}{'state':<10}{'ticks':>6}{'actuators':>14}{'bank':>14}{'esc':>14}"
          f"{'sensors':>14}{'saturation':>14}{'whole stage':>14}")
    for label, airframe, esc, kind, motor, value in FDD_CASES:
        r = bench_fdd_case(airframe, esc, kind, motor, value)
        r["case"] = label
        results.append(r)
        for state in ("hover", "pending", "isolated"):
            s = r[state]
            cells = "".join(f"{s[k]['median_us']:>7.1f} /{s[k]['p99_us']:>5.0f}"
                            for k in ("actuators", "bank", "esc", "sensors", "saturation", "stage"))
            print(f"  {label if state == 'hover' else '':<26}{state:<10}{s['ticks']:>6}{cells}")
    return {"section": "fdd", "cases": results}


def bench_battery(airframe: str = "hexa_x6", minutes: float = 20.0, tick_hz: float = 250.0,
                  reading_hz: float = 100.0) -> dict:
    """The battery health monitor's cost per autopilot tick (``BatteryMonitor.step`` is called
    every tick; a power-module reading arrives at ``reading_hz``): a synthetic constant-power
    flight on the airframe's nominal pack (the contract's equivalent circuit, inline), 2 %
    load noise, 0.02 V / 0.05 A sensor noise. Wall-clock, printed, never asserted."""
    import math

    from ftcstack.health.battery import BatteryMonitor
    from ftcstack.params import ParamStore
    from ftcstack.topics import BatteryReading

    af = load_airframe(airframe)
    mon = BatteryMonitor.from_airframe(af, ParamStore())
    m = mon.model
    rng = np.random.default_rng(0)
    n_ticks = int(minutes * 60.0 * tick_hz)
    tick_us = int(round(1e6 / tick_hz))
    p_w = m.capacity_ah * m.cells * 3.7 * 3600.0 / (minutes * 60.0) * 0.8
    soc, vd, dt = 0.95, 0.0, 1.0 / reading_hz
    a = math.exp(-dt / (m.rc_resistance_ohm * m.rc_capacitance_f))
    nan_cells = np.full(m.cells, np.nan)
    noise = rng.standard_normal((int(minutes * 60.0 * reading_hz) + 2, 3))
    times = np.empty(n_ticks)
    has_reading = np.zeros(n_ticks, dtype=bool)
    n_read = 0
    for k in range(n_ticks):
        now = k * tick_us
        reading = None
        if now >= n_read * dt * 1e6:                 # the power module's own schedule
            z = noise[n_read]
            n_read += 1
            has_reading[k] = True
            e = m.cells * m.ocv_cell(soc) - vd
            p = p_w * (1.0 + 0.02 * z[2]) if now > 5_000_000 else 0.5 * e
            i = (e - math.sqrt(max(e * e - 4.0 * m.r_int_ohm * p, 0.0))) / (2.0 * m.r_int_ohm)
            reading = BatteryReading(now, e - m.r_int_ohm * i + 0.02 * z[0], i + 0.05 * z[1],
                                     nan_cells, math.nan)
            soc = max(soc - i * dt / (3600.0 * m.capacity_ah), 0.0)
            vd = a * vd + m.rc_resistance_ohm * (1.0 - a) * i
        t0 = time.perf_counter_ns()
        mon.step(now, reading, True, now > 5_000_000)
        times[k] = time.perf_counter_ns() - t0
    us = times / 1000.0
    with_reading = us[has_reading]
    out = {"section": "battery", "airframe": airframe, "ticks": n_ticks, "tick_hz": tick_hz,
           "reading_hz": reading_hz, "median_us": float(np.median(us)),
           "mean_us": float(us.mean()), "p99_us": float(np.percentile(us, 99)),
           "reading_median_us": float(np.median(with_reading)),
           "soc_end": float(mon.last.soc), "rejected": mon.rejected}
    print(f"\n== Battery monitor ({airframe}, {minutes:.0f} min synthetic flight, {tick_hz:.0f} Hz ticks, "
          f"{out['reading_hz']:.0f} Hz readings; wall-clock)")
    print(f"  per tick: median {out['median_us']:.2f} us, mean {out['mean_us']:.2f} us, p99 "
          f"{out['p99_us']:.1f} us (target: mean <= 10 us); a tick with a reading (EKF): median "
          f"{out['reading_median_us']:.1f} us")
    return out


def bench_endpoint_tick(airframe: str = "quad_x4", hover_s: float = 20.0) -> dict:
    """The endpoint's wall time per tick (median, p99) at the default stream rates with two
    MemoryLinks, hovering at 5 m (armed and taken off through MAVLink commands)."""
    from pymavlink.dialects.v20 import common as C

    from ftcstack.mavlink.links import MemoryLink
    from ftcstack.harness.sitl import SitlVehicle
    from ftcstack.topics import LandedState, NavState

    sim = SitlVehicle(load_airframe(airframe), keep_samples=True)
    links = [MemoryLink(), MemoryLink()]
    ep = sim.attach_mavlink(links, sysid=1)
    gcs = C.MAVLink(None, srcSystem=245, srcComponent=190)
    out_bytes = 0

    def tick() -> None:
        nonlocal out_bytes
        sim.tick()
        for ln in links:
            out_bytes += sum(len(b) for b in ln.take())

    def command(cmd: int, *p: float) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        links[0].inject(gcs.command_long_encode(1, 1, cmd, 0, *p).pack(gcs))
        gcs.seq = (gcs.seq + 1) % 256
        tick()

    while not sim.autopilot.status.prearm_ok and sim.t_s < 10.0:
        tick()
    command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(C.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 6, ep.home_alt_amsl() + 5.0)
    c = sim.autopilot.commander
    while not (c.landed_state == LandedState.IN_AIR and c.nav_state == NavState.AUTO_LOITER) \
            and sim.t_s < 30.0:
        tick()
    sim.endpoint_ns.clear()
    out_bytes = 0
    n = int(hover_s * 1e6 / sim.tick_us)
    for _ in range(n):
        tick()
    med, p99 = _stats_us(sim.endpoint_ns)
    return {"airframe": airframe, "links": len(links), "ticks": n, "median_us": med, "p99_us": p99,
            "mean_us": float(np.mean(sim.endpoint_ns)) / 1000.0,
            "bytes_per_s_per_link": out_bytes / hover_s / len(links)}


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_ack_latency(n: int = 300, airframe: str = "quad_x4", speedup: float = 1.0,
                      timeout_s: float = 60.0) -> dict:
    """COMMAND_ACK latency in real time against a launched vehicle over UDP (median, p99, max
    in ms of wall time). The command is DO_CHANGE_SPEED with speed -1 (no change: harmless and
    idempotent); commands are sent at random phases of the 4 ms tick."""
    from pymavlink.dialects.v20 import common as C

    port = _free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    gcs = C.MAVLink(None, srcSystem=245, srcComponent=190)
    parser = C.MAVLink(None)
    parser.robust_parsing = True
    rng = np.random.default_rng(1)
    with tempfile.TemporaryDirectory(prefix="ftcstack_bench_") as tmp:
        cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", airframe,
               "--instance", "0", "--mavlink", f"udpout:127.0.0.1:{port}",
               "--params", str(Path(tmp) / "params.yaml"), "--log", str(Path(tmp) / "log.npz"),
               "--speedup", str(speedup)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
        lat_ms: list[float] = []
        lost = 0
        try:
            addr = None
            deadline = time.monotonic() + timeout_s
            sock.settimeout(0.5)
            while addr is None:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("the launched vehicle never sent a HEARTBEAT")
                try:
                    data, a = sock.recvfrom(65535)
                except socket.timeout:
                    continue
                if any(m.get_type() == "HEARTBEAT" for m in parser.parse_buffer(data) or []):
                    addr = a
            time.sleep(0.5)
            for _ in range(n):
                time.sleep(float(rng.uniform(0.002, 0.012)))
                sock.setblocking(False)              # drain telemetry queued meanwhile
                try:
                    while True:
                        sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    pass
                frame = gcs.command_long_encode(1, 1, C.MAV_CMD_DO_CHANGE_SPEED, 0, 1, -1, -1,
                                                0, 0, 0, 0).pack(gcs)
                gcs.seq = (gcs.seq + 1) % 256
                t0 = time.perf_counter()
                sock.sendto(frame, addr)
                sock.settimeout(1.0)
                got = False
                while not got:
                    try:
                        data, _ = sock.recvfrom(65535)
                    except socket.timeout:
                        break
                    for m in parser.parse_buffer(data) or []:
                        if m.get_type() == "COMMAND_ACK" and m.command == C.MAV_CMD_DO_CHANGE_SPEED:
                            lat_ms.append((time.perf_counter() - t0) * 1e3)
                            got = True
                lost += not got
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            sock.close()
    a = np.asarray(lat_ms) if lat_ms else np.array([np.nan])
    return {"airframe": airframe, "speedup": speedup, "samples": len(lat_ms), "lost": lost,
            "median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(np.max(a)), "tick_ms": 1e3 / load_airframe(airframe).sensors.imu.rate_hz}


def bench_mavlink() -> dict:
    """Both MAVLink figures; printed by ``ftcstack bench``."""
    ep = bench_endpoint_tick()
    ack = bench_ack_latency()
    print(f"\n== MAVLink endpoint ({ep['airframe']}, wall-clock)")
    print(f"  endpoint per tick, default streams, {ep['links']} links, hovering: median "
          f"{ep['median_us']:.1f} us, p99 {ep['p99_us']:.1f} us, mean {ep['mean_us']:.1f} us "
          f"({ep['ticks']} ticks; {ep['bytes_per_s_per_link'] / 1000:.1f} kB/s per link)")
    print(f"  COMMAND_ACK latency, real time, UDP to a launched vehicle: median "
          f"{ack['median_ms']:.2f} ms, p99 {ack['p99_ms']:.2f} ms, max {ack['max_ms']:.2f} ms "
          f"({ack['samples']} commands, {ack['lost']} unanswered; on the vehicle clock the ACK "
          f"is in the command's tick)")
    return {"section": "mavlink", "endpoint_tick": ep, "command_ack": ack}


_FLEET_SENDER = """
import sys, time
import numpy as np
from ftcstack.fleet.link import FleetLink
from ftcstack.topics import FleetMemberState
sysid, endpoint, rate_hz, duration_s = int(sys.argv[1]), sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
link = FleetLink("bench", sysid, connect=[endpoint])
print("up", flush=True)
sys.stdin.readline()
period, seq, t_next = 1.0 / rate_hz, 0, time.monotonic()
t_end = t_next + duration_s
while t_next < t_end:
    seq += 1
    link.publish(FleetMemberState(sysid, seq, time.monotonic_ns() // 1000, np.zeros(3), np.zeros(3),
                                  0.0, 1.0, float("nan"), float("nan"), 3))
    t_next += period
    time.sleep(max(0.0, t_next - time.monotonic()))
link.close()
"""


def bench_fleet_link(n_vehicles: int = 10, rate_hz: float = 20.0, duration_s: float = 10.0) -> dict:
    """Fleet state exchange latency between processes on loopback (ftcstack.fleet.link): one
    receiving link here (listening on a free TCP port, multicast off) and ``n_vehicles - 1``
    sender processes at ``rate_hz``; latency = receipt minus send time, both CLOCK_MONOTONIC
    (one clock on one machine), from ``publish`` to the receiver's accepted-sample hook."""
    from ftcstack.fleet.link import FleetLink

    with socket.socket() as s_:
        s_.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s_.getsockname()[1]}"
    lat_ns: list[int] = []
    rx = FleetLink("bench", 1, listen=[endpoint],
                   on_state=lambda st: lat_ns.append((time.monotonic_ns() // 1000 - st.timestamp_us) * 1000))
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2])
               + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [subprocess.Popen([sys.executable, "-c", _FLEET_SENDER, str(i), endpoint, str(rate_hz),
                               str(duration_s)], env=env, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for i in range(2, n_vehicles + 1)]
    try:
        for p in procs:
            p.stdout.readline()
        t0 = time.monotonic()
        while len(rx.alive()) < n_vehicles and time.monotonic() - t0 < 30.0:
            time.sleep(0.01)
        for p in procs:
            p.stdin.write("go\n")
            p.stdin.flush()
        for p in procs:
            p.wait(timeout=duration_s + 30.0)
        counters = rx.counters
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        rx.close()
    med, p99 = _stats_us(lat_ns)
    sent = int(round(rate_hz * duration_s)) * (n_vehicles - 1)
    out = {"section": "fleet_link", "vehicles": n_vehicles, "rate_hz": rate_hz, "samples": len(lat_ns),
           "expected": sent, "median_ms": med / 1000.0, "p99_ms": p99 / 1000.0,
           "max_ms": max(lat_ns, default=0) / 1e6, "counters": counters}
    print(f"\n== fleet link (zenoh, loopback TCP, {n_vehicles} vehicles as processes at {rate_hz:.0f} Hz)")
    print(f"  state latency publish -> receiver: median {out['median_ms']:.3f} ms, p99 "
          f"{out['p99_ms']:.3f} ms, max {out['max_ms']:.3f} ms ({len(lat_ns)} of ~{sent} samples; "
          f"dropped: {counters['dropped_malformed']} malformed, {counters['dropped_stale']} stale, "
          f"{counters['dropped_out_of_order']} out of order)")
    return out


def fleet_cli_available() -> bool:
    """True if ``ftcstack launch`` has the fleet flags (``--fleet``, ``--zenoh-listen``)."""
    res = subprocess.run([sys.executable, "-m", "ftcstack.apps.cli", "launch", "--help"],
                         capture_output=True, text=True, timeout=60, env=_child_env())
    return "--fleet" in res.stdout and "--zenoh-listen" in res.stdout


def _child_env() -> dict[str, str]:
    root = str(Path(__file__).resolve().parents[2])
    return dict(os.environ, PYTHONUNBUFFERED="1",
                PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))


def fleet_vehicle_cmd(instance: int, out_dir: str | Path, *, fleet: str | None = "bench",
                      airframe: str = "quad_x4", speedup: float = 1.0,
                      duration_s: float | None = None, listen: list[str] | tuple = (),
                      connect: list[str] | tuple = (), mavlink: list[str] | tuple = (),
                      spawn: tuple[float, float] | None = None) -> list[str]:
    """The ``ftcstack launch`` command line of fleet member ``instance`` (sysid instance + 1):
    params ``<out_dir>/p<k>.yaml``, log ``<out_dir>/i<k>.npz`` (fleet log
    ``<out_dir>/i<k>.fleet.csv``); ``spawn``: (N, E) m from the fleet origin; ``fleet`` None:
    no fleet flags at all."""
    out = Path(out_dir)
    cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", airframe,
           "--instance", str(instance), "--params", str(out / f"p{instance}.yaml"),
           "--log", str(out / f"i{instance}.npz"), "--speedup", f"{speedup:g}"]
    if duration_s is not None:
        cmd += ["--duration", f"{duration_s:g}"]
    for addr in mavlink:
        cmd += ["--mavlink", addr]
    if fleet is not None:
        cmd += ["--fleet", fleet]
        for ep in listen:
            cmd += ["--zenoh-listen", ep]
        for ep in connect:
            cmd += ["--zenoh-connect", ep]
        if spawn is not None:
            cmd += ["--spawn", f"{spawn[0]:g},{spawn[1]:g}"]
    return cmd


def read_fleet_csv(path: str | Path) -> dict[str, np.ndarray]:
    """One vehicle's FLEET LOG CSV by column (:func:`gcs_tools.fleet_analysis.read_fleet_log`)."""
    from gcs_tools.fleet_analysis import read_fleet_log
    return read_fleet_log(path)


def realtime_factor(t_s: np.ndarray, wall_s: np.ndarray, skip: float = 0.25,
                    late_s: float = 0.02) -> tuple[float, float]:
    """Real-time factor and late-row share of a vehicle over the last ``1 - skip`` of its rows'
    wall span: the factor is the least-squares slope of vehicle time against wall time
    (1.0 = real time x1); a row is late when its wall-time gap to the row before exceeds their
    vehicle-time gap by more than ``late_s``. NaN, NaN with fewer than 10 rows."""
    t, w = np.asarray(t_s, float), np.asarray(wall_s, float)
    ok = np.isfinite(t) & np.isfinite(w)
    t, w = t[ok], w[ok]
    if t.size < 10:
        return float("nan"), float("nan")
    keep = w >= w[0] + skip * (w[-1] - w[0])
    t, w = t[keep], w[keep]
    if t.size < 10:
        return float("nan"), float("nan")
    slope = float(np.polyfit(w - w[0], t - t[0], 1)[0])
    late = np.diff(w) - np.diff(t) > late_s
    return slope, float(np.mean(late))


def _free_tcp_ports(n: int) -> int:
    """A base port P with P..P+n-1 all free for TCP on 127.0.0.1 now."""
    for _ in range(200):
        with socket.socket() as s_:
            s_.bind(("127.0.0.1", 0))
            base = s_.getsockname()[1]
        if base + n > 65535:
            continue
        socks = []
        try:
            for k in range(n):
                s_ = socket.socket()
                socks.append(s_)
                s_.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s_ in socks:
                s_.close()
    raise RuntimeError(f"no {n} consecutive free TCP ports")


def _proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process so far (Linux /proc; NaN elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def _stop_pids(procs: list[subprocess.Popen], timeout_s: float = 30.0) -> None:
    """SIGTERM every process by pid, then wait (SIGKILL after ``timeout_s``)."""
    import signal

    for p in procs:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait()


class _AttitudeClock:
    """A UDP sink for the vehicles' MAVLink (udpout to :attr:`port`) that keeps, per sysid, the
    ``time_boot_ms`` of each ATTITUDE (20 Hz) and the wall time (``time.time()``) it arrived:
    every vehicle's clock against the wall without a fleet log. The frames are read on a thread
    and parsed by their MAVLink 2 header only (no pymavlink: cheap next to the vehicles)."""

    def __init__(self) -> None:
        import threading

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.rows: dict[int, list[tuple[float, float]]] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(65535)
            except socket.timeout:
                continue
            except OSError:
                return
            wall = time.time()
            i = 0
            while i + 12 <= len(data) and data[i] == 0xFD:
                n, incompat = data[i + 1], data[i + 2]
                msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
                if msgid == 30 and n >= 4:            # ATTITUDE: time_boot_ms first
                    ms = int.from_bytes(data[i + 10:i + 14], "little")
                    self.rows.setdefault(data[i + 5], []).append((ms / 1000.0, wall))
                i += 12 + n + (13 if incompat & 1 else 0)

    def series(self, sysid: int) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle time s, wall time s) of the ATTITUDE messages received from ``sysid``."""
        rows = np.asarray(self.rows.get(sysid, []), float).reshape(-1, 2)
        return rows[:, 0], rows[:, 1]

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self.sock.close()


def bench_fleet_count(count: int, duration_s: float = 20.0, airframe: str = "quad_x4",
                      fleet: bool = True, startup_timeout_s: float = 120.0,
                      out_dir: str | Path | None = None) -> dict:
    """Run ``count`` vehicle processes in real time x1 for ``duration_s`` of wall time (after
    the last one is up) and measure each one's real-time factor. ``fleet``: with the fleet on
    (member i zenoh-listens on tcp/127.0.0.1:P+i and connects to the lower ones); factor and
    late-row share from its fleet CSV over the last 3/4 of the run (:func:`realtime_factor`).
    Without the fleet (a baseline): the same figures from its MAVLink ATTITUDE stream's
    ``time_boot_ms`` against arrival time (:class:`_AttitudeClock`; every vehicle sends its
    MAVLink there in both cases). ``out_dir``: keep the logs there (default: a temporary
    folder, deleted)."""
    import contextlib
    import resource

    if fleet:
        from gcs_tools.fleet_analysis import read_fleet_log  # noqa: F401 - fail before starting
    sink = _AttitudeClock()
    sink_port = sink.port
    base = _free_tcp_ports(count) if fleet else 0
    name = f"cap{os.getpid()}n{count}"
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    procs: list[subprocess.Popen] = []
    t_spawn = time.time()
    with (tempfile.TemporaryDirectory(prefix="ftcstack_cap_") if out_dir is None
          else contextlib.nullcontext(str(out_dir))) as tmp:
        Path(tmp).mkdir(parents=True, exist_ok=True)
        outs = [Path(tmp) / f"i{k}.out" for k in range(count)]
        running_at: dict[int, float] = {}
        try:
            for k in range(count):
                cmd = fleet_vehicle_cmd(
                    k, tmp, fleet=name if fleet else None, airframe=airframe, speedup=1.0,
                    listen=[f"tcp/127.0.0.1:{base + k}"],
                    connect=[f"tcp/127.0.0.1:{base + j}" for j in range(k)],
                    mavlink=[f"udpout:127.0.0.1:{sink_port}"])
                with open(outs[k], "w") as f:
                    procs.append(subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT,
                                                  stdin=subprocess.DEVNULL, cwd=tmp,
                                                  env=_child_env()))
            deadline = time.monotonic() + startup_timeout_s
            while len(running_at) < count:
                for k in range(count):
                    if k not in running_at and "running" in outs[k].read_text(errors="replace"):
                        running_at[k] = time.time()
                    if procs[k].poll() is not None and k not in running_at:
                        raise RuntimeError(f"vehicle {k} exited: {outs[k].read_text()[-2000:]}")
                if time.monotonic() > deadline:
                    raise RuntimeError(f"only {len(running_at)} of {count} vehicles started")
                time.sleep(0.02)
            t_up = time.time()
            cpu0 = [_proc_cpu_s(p.pid) for p in procs]
            time.sleep(duration_s)
            t_stop = time.time()
            cpu1 = [_proc_cpu_s(p.pid) for p in procs]
            load = os.getloadavg()
        finally:
            _stop_pids(procs)
            sink.close()
        t_end = time.time()
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu_s = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        factors, late, alive, rx, mav = [], [], [], [], []
        for k in range(count):
            t_v, w = sink.series(k + 1)
            sel = (w >= t_up) & (w <= t_stop)
            f_mav, l_mav = realtime_factor(t_v[sel], w[sel])
            mav.append(f_mav)
            if fleet:
                log = read_fleet_csv(Path(tmp) / f"i{k}.fleet.csv")
                w = log["wall_s"]
                sel = (w >= t_up) & (w <= t_stop)
                f_, l_ = realtime_factor(log["t_s"][sel], w[sel])
                na = log["fleet.n_alive"][sel]
                alive.append(float(np.nanmax(na)) if np.isfinite(na).any() else float("nan"))
                r = log["fleet.rx"][sel]
                r = r[np.isfinite(r)]
                rx.append(float((r[-1] - r[0]) / (t_stop - t_up)) if r.size > 1 else float("nan"))
            else:
                f_, l_ = f_mav, l_mav
            factors.append(f_)
            late.append(l_)
    def worst(x: list[float], how=np.min) -> float:  # noqa: ANN001 - NaN propagates (missing)
        return float(how(np.asarray(x, float))) if x else float("nan")

    return {"count": count, "fleet": fleet, "airframe": airframe, "duration_s": duration_s,
            "factors": factors, "mavlink_factors": mav, "median_factor": worst(factors, np.median),
            "min_factor": worst(factors), "mavlink_min_factor": worst(mav),
            "late_share_max": worst(late, np.max), "n_alive_min": worst(alive),
            "rx_per_s_median": worst(rx, np.median),
            "cpu_per_vehicle": cpu_s / count / max(1e-9, t_end - t_spawn),
            "cpu_in_run": float(np.median(np.subtract(cpu1, cpu0))) / (t_stop - t_up),
            "load1": load[0],
            "startup_s": t_up - t_spawn}


def bench_fleet_capacity(counts: tuple[int, ...] = (2, 4, 6, 8, 10, 12), duration_s: float = 20.0,
                         airframe: str = "quad_x4", threshold: float = 0.98,
                         fleet: bool | None = None) -> dict:
    """How many fleet vehicles one machine runs in real time: for each count, ``count``
    ``ftcstack launch --fleet`` processes at x1 (250 Hz tick) on loopback zenoh for
    ``duration_s`` (:func:`bench_fleet_count`); a count keeps real time if every vehicle's
    factor is >= ``threshold``. ``fleet`` None: with the fleet if the CLI has it."""
    if fleet is None:
        fleet = fleet_cli_available()
    rows = []
    for k in counts:
        try:
            rows.append(bench_fleet_count(k, duration_s, airframe, fleet))
        except (RuntimeError, OSError, ValueError) as err:   # a count that did not start
            print(f"  {k} vehicles: {err}")
            rows.append(dict.fromkeys(
                ("median_factor", "min_factor", "mavlink_min_factor", "late_share_max",
                 "cpu_per_vehicle", "cpu_in_run", "n_alive_min", "rx_per_s_median", "startup_s"),
                float("nan")) | {"count": k, "fleet": fleet, "error": str(err),
                                 "load1": os.getloadavg()[0]})
    keeps = [r["count"] for r in rows if np.isfinite(r["min_factor"]) and r["min_factor"] >= threshold]
    best = 0
    for r in rows:                        # the largest count up to which every count keeps up
        if r["count"] in keeps:
            best = r["count"]
        else:
            break
    mode = "fleet on, zenoh loopback" if fleet else "no fleet: baseline"
    print(f"\n== fleet capacity ({airframe}, real time x1, {mode}, {duration_s:.0f} s per count, "
          f"{os.cpu_count()} CPUs)")
    print(f"  {'count':>5}{'median':>9}{'min':>8}{'min MAV':>9}{'late rows':>11}{'CPU run':>9}"
          f"{'CPU life':>9}{'n_alive':>9}{'rx/s':>7}{'start s':>9}{'load1':>7}")
    for r in rows:
        print(f"  {r['count']:>5}{r['median_factor']:>9.3f}{r['min_factor']:>8.3f}"
              f"{r['mavlink_min_factor']:>9.3f}"
              f"{100 * r['late_share_max']:>10.1f}%{100 * r['cpu_in_run']:>8.0f}%"
              f"{100 * r['cpu_per_vehicle']:>8.0f}%"
              f"{r['n_alive_min']:>9.0f}{r['rx_per_s_median']:>7.0f}{r['startup_s']:>9.1f}"
              f"{r['load1']:>7.2f}")
    source = "the fleet CSVs" if fleet else "MAVLink ATTITUDE time_boot_ms"
    print(f"  factor = d t_s / d wall_s over the last 3/4 of the run, from {source} (min MAV: the "
          f"worst vehicle's from its ATTITUDE stream)\n  late rows: share of 0.1 s rows > 20 ms "
          f"late on the row before (worst vehicle); CPU run / life: one core's share a vehicle used "
          f"during the run (median) / over its whole life\n  (start, run, stop; mean); start s: "
          f"until the last vehicle runs; load1: at the end of the run\n"
          f"  keeps real time: every vehicle >= {threshold}; largest count that keeps up: {best}")
    return {"section": "fleet_capacity", "airframe": airframe, "fleet": fleet, "threshold": threshold,
            "rows": rows, "largest_realtime_count": best}


def bench_flocking(n_members: int = 10, calls: int = 2000) -> dict:
    """Cost of one member's flocking law (``flocking_accel``, n_members - 1 others) per call,
    and the point-mass simulator's speed (5 agents, 10 ms steps)."""
    from ftcstack.fleet.flocking import FlockingParams, PointMassFleet, flocking_accel
    from ftcstack.topics import FleetMemberState

    rng = np.random.default_rng(0)
    members = [FleetMemberState(k + 1, 0, 0, rng.uniform(-20, 20, 3), rng.uniform(-2, 2, 3), 0.0,
                                1.0, float("nan"), float("nan"), 3) for k in range(n_members)]
    params = FlockingParams()
    samples = []
    for _ in range(calls):
        t0 = time.perf_counter_ns()
        flocking_accel(members[0], members[1:], params)
        samples.append(time.perf_counter_ns() - t0)
    med, p99 = _stats_us(samples)
    fleet = PointMassFleet(5, params, seed=0, spacing_m=10.0, speed_m_s=3.0)
    t0 = time.perf_counter()
    fleet.run(60.0)
    sim_wall = time.perf_counter() - t0
    out = {"section": "flocking", "members": n_members, "median_us": med, "p99_us": p99,
           "pointmass_60s_wall_s": sim_wall}
    print(f"\n== flocking law (fleet/flocking.py, {n_members} members)")
    print(f"  flocking_accel per call: median {med:.1f} us, p99 {p99:.1f} us; point-mass 5 agents "
          f"60 s at 10 ms: {sim_wall:.2f} s wall ({60.0 / sim_wall:.0f}x real time)")
    return out


def run_bench(airframes: list[str] | None = None) -> list[dict]:
    names = airframes or list_airframes()
    results = []
    for name in names:
        r = bench_airframe(load_airframe(name))
        results.append(r)
        print(f"\n== {r['airframe']}  (tick {r['tick_hz']:.0f} Hz; wall-clock, median / p99 us)")
        print(f"  {'stage':<12}{'rate Hz':>9}{'median':>9}{'p99':>9}{'per tick':>10}{'overruns':>10}")
        for name_, s in r["stages"].items():
            print(f"  {name_:<12}{s['rate_hz']:>9.0f}{s['median_us']:>9.1f}{s['p99_us']:>9.1f}"
                  f"{s['per_tick_us']:>10.1f}{s['overruns']:>10d}")
        print(f"  {'plant':<12}{r['tick_hz']:>9.0f}{r['plant']['median_us']:>9.1f}{r['plant']['p99_us']:>9.1f}")
        print(f"  {'autopilot':<12}{r['tick_hz']:>9.0f}{r['autopilot_tick']['median_us']:>9.1f}"
              f"{r['autopilot_tick']['p99_us']:>9.1f}   (everything but the plant)")
        print(f"  {'whole tick':<12}{r['tick_hz']:>9.0f}{r['whole_tick']['median_us']:>9.1f}"
              f"{r['whole_tick']['p99_us']:>9.1f}")
        print(f"  lockstep: {r['sim_s']:.1f} s simulated in {r['wall_s']:.2f} s wall = "
              f"{r['lockstep_speedup']:.1f}x real time (with logging)")
    results.append(bench_fdd())
    results.append(bench_battery())
    results.append(bench_mavlink())
    results.append(bench_fleet_link())
    results.append(bench_fleet_capacity())
    results.append(bench_flocking())
    return results
