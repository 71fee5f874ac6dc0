"""Stack benchmarks: per-stage time per tick and lockstep speed of the demo flight, the FDD
stage in fault flights, the battery monitor, the flocking law."""

from __future__ import annotations

import time

import numpy as np

from ftcstack.config import AirframeConfig, load_airframe


def stats_us(samples_ns: list[int]) -> tuple[float, float]:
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
        med, p99 = stats_us(task.samples_ns)
        stages[task.name] = {"rate_hz": task.rate_hz, "median_us": med, "p99_us": p99,
                             "per_tick_us": med / task.divider, "overruns": task.overruns,
                             "runs": task.runs}
    plant_med, plant_p99 = stats_us(sim.plant_ns)
    ap_med, ap_p99 = stats_us(sim.autopilot_ns)
    tick = np.asarray(sim.plant_ns[: len(sim.autopilot_ns)]) + np.asarray(sim.autopilot_ns)
    tick_med, tick_p99 = stats_us(list(tick))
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
            med, p99 = stats_us([r[key] for r in sel])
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
    med, p99 = stats_us(samples)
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
