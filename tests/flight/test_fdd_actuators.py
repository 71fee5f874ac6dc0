"""Actuator FDD (ftcstack.fdd.actuators) in closed-loop lockstep flights on perturbed plants.

The stack never sees the plant: faults are injected with ``plant.set_actuator_fault`` and found
from the IMU, the estimate, the stack's own commands and (when fitted) ESC telemetry. Timing is
on the simulated clock. Tuned on X8 motors 1 and 3 (OFF); the prop-damage case uses motor 7.
Runtime (2 cores, idle machine, rough): ~3 min for the fast tests, the no-fault turbulence test
(5 seeds x 120 s = 10 min of flight) ~5 min more.
"""

from __future__ import annotations

import copy
import dataclasses
import time

import numpy as np
import pytest

from ftcstack.config import load_airframe
from ftcstack.fdd.actuators import ActuatorFdd
from ftcstack.harness.sitl import ScriptedPilot, SitlVehicle, square_mission
from vehicles.base import ActuatorFault, ActuatorFaultKind, WindConfig, WorldConfig

FAULT_T_S = 12.0     # after takeoff (complete at ~9.5 s) and the FDD's lift-off blanking


def _airframe(name: str, esc: bool):
    af = load_airframe(name)
    if not esc:
        af = dataclasses.replace(af, sensors=dataclasses.replace(af.sensors, esc_telemetry=False))
    return af


def _fly(name: str, seed: int, esc: bool, faults=(), t_end: float = FAULT_T_S + 2.0,
         wind: WindConfig | None = None, mission=None, hold_s: float = 1e9):
    """Take off to 10 m and hover (or fly ``mission``); inject ``faults`` = [(t, index, kind,
    value)]; record the FaultReport per tick. Returns (sim, reports [(t, report)])."""
    sim = SitlVehicle(_airframe(name, esc), WorldConfig(seed=seed, wind=wind or WindConfig()),
                      log_rate_hz=5.0)
    pilot = ScriptedPilot(10.0, mission or square_mission(10.0, 10.0, 2.0), hold_s=hold_s)
    pending = list(faults)
    reports = []

    def on_tick(s: SitlVehicle) -> None:
        pilot(s)
        for f in list(pending):
            if s.t_s >= f[0] - 1e-9:
                s.plant.set_actuator_fault(ActuatorFault(f[1], f[2], f[3]))
                pending.remove(f)
        rep = s.autopilot.fault_report
        if rep is not None:
            reports.append((s.t_s, rep))

    sim.run(lambda s: s.t_s >= t_end or pilot.done(s), t_end, on_tick=on_tick)
    assert not pilot.failure, pilot.failure
    return sim, reports


def _first(reports, cond) -> float:
    return next((t for t, r in reports if cond(r)), float("nan"))


@pytest.mark.parametrize("esc", [True, False], ids=["esc", "no_esc"])
@pytest.mark.parametrize("seed", [1, 4])      # seeds 1-5 +- ESC: the scenario campaign (tests/test_scenarios.py)
def test_x8_motor1_off_isolated_within_half_a_second(seed: int, esc: bool) -> None:
    sim, reports = _fly("octo_x8_coax", seed, esc, [(FAULT_T_S, 0, ActuatorFaultKind.OFF, 0.0)])
    assert abs(sim.plant.true_params.mass_kg / sim.airframe.mass_kg - 1.0) > 1e-4  # perturbed
    before = [r for t, r in reports if t < FAULT_T_S]
    assert not any(r.detected for r in before)
    t_det = _first(reports, lambda r: r.detected)
    t_iso = _first(reports, lambda r: r.isolated_actuators)
    iso = next(r.isolated_actuators for t, r in reports if r.isolated_actuators)
    print(f"seed {seed} esc {esc}: detected +{t_det - FAULT_T_S:.3f} s, isolated "
          f"+{t_iso - FAULT_T_S:.3f} s -> {iso}")
    assert iso == (0,)
    assert t_iso - FAULT_T_S <= 0.5
    final = reports[-1][1]
    assert final.isolated_actuators == (0,)
    assert final.effectiveness[0] < 0.5 or final.effectiveness_accepted[0] == 0.0
    assert np.all(final.effectiveness_accepted[1:] == 1.0)  # nobody else blamed
    if esc:
        assert final.esc_fault[0] and not final.esc_fault[1:].any()
    else:
        assert not final.esc_fault.any()


def test_x8_two_motors_off_5s_apart_both_isolated() -> None:
    t2 = FAULT_T_S + 5.0
    sim, reports = _fly("octo_x8_coax", 2, False, [(FAULT_T_S, 0, ActuatorFaultKind.OFF, 0.0),
                                                   (t2, 6, ActuatorFaultKind.OFF, 0.0)],
                        t_end=t2 + 2.5)
    first = _first(reports, lambda r: r.isolated_actuators)
    assert next(r.isolated_actuators for t, r in reports if t >= first) == (0,)
    assert first - FAULT_T_S <= 0.5
    assert all(r.isolated_actuators == (0,) for t, r in reports if first <= t < t2)
    second = _first(reports, lambda r: len(r.isolated_actuators) == 2)
    print(f"motor 1: +{first - FAULT_T_S:.3f} s, motor 7: +{second - t2:.3f} s")
    assert second - t2 <= 0.5
    assert reports[-1][1].isolated_actuators == (0, 6)


def test_x8_prop_damage_50_on_motor7_found_by_the_bank_not_the_esc() -> None:
    sim, reports = _fly("octo_x8_coax", 3, True,
                        [(FAULT_T_S, 6, ActuatorFaultKind.PROP_DAMAGE, 0.5)], t_end=FAULT_T_S + 3.0)
    t_iso = _first(reports, lambda r: r.isolated_actuators)
    assert next(r.isolated_actuators for t, r in reports if r.isolated_actuators) == (6,)
    assert t_iso - FAULT_T_S <= 0.5, t_iso - FAULT_T_S
    assert not any(r.esc_fault.any() for _, r in reports)   # the speed is unchanged
    final = reports[-1][1]
    print("prop damage: isolated", t_iso - FAULT_T_S, "e", final.effectiveness[6],
          "accepted", final.effectiveness_accepted[6])
    assert abs(final.effectiveness[6] - 0.5) < 0.1


@pytest.mark.parametrize("esc", [True, False], ids=["esc", "no_esc"])
def test_x8_motor5_at_half_effectiveness_estimated(esc: bool) -> None:
    sim, reports = _fly("octo_x8_coax", 4, esc,
                        [(FAULT_T_S, 4, ActuatorFaultKind.EFFECTIVENESS, 0.5)], t_end=FAULT_T_S + 2.5)
    t_ok = _first(reports, lambda r: abs(r.effectiveness_accepted[4] - 0.5) < 0.05)
    print(f"esc {esc}: accepted within 0.05 of 0.5 at +{t_ok - FAULT_T_S:.3f} s")
    assert t_ok - FAULT_T_S <= 2.0
    late = [r for t, r in reports if t >= t_ok]
    assert all(abs(r.effectiveness_accepted[4] - 0.5) < 0.05 for r in late)
    assert abs(np.mean([r.effectiveness[4] for r in late]) - 0.5) < 0.05
    assert all(r.isolated_actuators == (4,) for r in late)
    assert all(np.all(r.effectiveness_accepted[np.arange(8) != 4] == 1.0) for _, r in reports)


@pytest.mark.parametrize("name,motor", [("quad_x4", 2), ("hexa_x6", 3)])
def test_quad_and_hexa_motor_off_isolated(name: str, motor: int) -> None:
    sim, reports = _fly(name, 1, False, [(FAULT_T_S, motor, ActuatorFaultKind.OFF, 0.0)],
                        t_end=FAULT_T_S + 1.0)
    t_iso = _first(reports, lambda r: r.isolated_actuators)
    assert next(r.isolated_actuators for t, r in reports if r.isolated_actuators) == (motor,)
    assert t_iso - FAULT_T_S <= 0.5


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12])   # ESC off, on; the 5 x 10 min acceptance: no_fault_turbulence_10min
def test_no_faults_in_turbulence_no_false_detection(seed: int) -> None:
    """120 s per seed, ESC on and off: squares at 4 m/s in steady wind +
    turbulence 1.5 m/s + a 1-cos gust (4, -3, 1) m/s over 3 s; not one detection."""
    wind = WindConfig(steady_ned_m_s=(2.0, 1.0, 0.0), turbulence_std_m_s=1.5,
                      gust_start_s=30.0 + seed, gust_duration_s=3.0,
                      gust_peak_ned_m_s=(4.0, -3.0, 1.0))
    sim, reports = _fly("octo_x8_coax", seed, seed % 2 == 0, wind=wind,
                        mission=square_mission(15.0, 10.0, 4.0) * 4, hold_s=4.0, t_end=120.0)
    stats = np.array([r.residual_stat for t, r in reports if t > 12.0])
    fdd = sim.autopilot.fdd.actuators
    print(f"seed {seed}: max stat {stats.max():.2f} (threshold {fdd.threshold:.2f}), "
          f"p99 {np.percentile(stats, 99):.2f}")
    assert sim.t_s > 100.0
    # actuator part only (FaultReport.detected also ORs the sensor FDD, another module); every
    # actuator detection emits an "actuator fault detected" event
    assert not any(r.actuator_group_fault or r.isolated_actuators or r.esc_fault.any()
                   for _, r in reports)
    assert not any("actuator" in e or "motor" in e for _, e in sim.log.events), sim.log.events


@pytest.fixture(scope="module")
def _recorded_x8_motor1_off():
    """ActuatorFdd.step inputs and outputs of an X8 flight (ESC on): hover, motor 1 off at
    FAULT_T_S, on to FAULT_T_S + 1.5 s (isolated, re-allocated). Inputs deep-copied per tick."""
    af = load_airframe("octo_x8_coax")
    sim = SitlVehicle(af, WorldConfig(seed=1), log_rate_hz=5.0)
    pilot = ScriptedPilot(10.0, square_mission(10.0, 10.0, 2.0), hold_s=1e9)
    args, outs = [], []
    fdd = sim.autopilot.fdd.actuators
    inner = fdd.step

    def spy(*a):  # noqa: ANN002, ANN202
        args.append(copy.deepcopy(a))
        out = inner(*a)
        outs.append(out)
        return out

    fdd.step = spy

    injected = []

    def on_tick(s: SitlVehicle) -> None:
        pilot(s)
        if s.t_s >= FAULT_T_S - 1e-9 and not injected:
            s.plant.set_actuator_fault(ActuatorFault(0, ActuatorFaultKind.OFF, 0.0))
            injected.append(s.t_s)

    sim.run(lambda s: s.t_s >= FAULT_T_S + 1.5, FAULT_T_S + 1.5, on_tick=on_tick)
    return af, sim.autopilot.params, args, outs


def _clone(f: ActuatorFdd) -> ActuatorFdd:
    """A copy of the FDD's state (sharing the airframe)."""
    return copy.deepcopy(f, {id(f.airframe): f.airframe})


def _same_diagnosis(a, b) -> bool:  # noqa: ANN001
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name))
               for f in dataclasses.fields(a))


@pytest.mark.benchmark
@pytest.mark.parametrize("state", ["hover", "isolated"])
def test_bank_step_time(benchmark, state: str, _recorded_x8_motor1_off) -> None:  # noqa: ANN001
    """Wall time per tick of ActuatorFdd.step (X8, 8 hypothesis filters, ESC on) replayed on a
    recorded flight's inputs: the last 250 hover ticks before the fault, or the ticks from
    0.3 s after motor 1's isolation on (the bank, the sensor hypotheses, the ESC evidence and
    the effectiveness tracking all running). Prints the median (a figure, not asserted: the
    machine is shared); asserts that the replay reproduces the flight's diagnosis exactly,
    tick for tick (the FDD is a deterministic function of its inputs)."""
    af, params, args, outs = _recorded_x8_motor1_off
    t = np.array([a[0] for a in args]) * 1e-6
    t_iso = next(tt for tt, o in zip(t, outs) if o.isolated)
    assert t_iso - FAULT_T_S <= 0.5 and outs[-1].isolated == (0,)
    if state == "hover":
        k0, k1 = int(np.searchsorted(t, FAULT_T_S - 1e-9)) - 250, int(np.searchsorted(t, FAULT_T_S - 1e-9))
    else:
        k0, k1 = int(np.searchsorted(t, t_iso + 0.3)), len(args)
    fdd = ActuatorFdd.from_airframe(af, params)
    for k in range(k0):
        assert _same_diagnosis(fdd.step(*args[k]), outs[k]), f"replay differs at t = {t[k]:.3f} s"
    snapshot = _clone(fdd)
    tail = args[k0:k1]

    def run(f: ActuatorFdd) -> list:
        return [f.step(*a) for a in tail]

    replayed = run(_clone(snapshot))
    assert all(_same_diagnosis(d, o) for d, o in zip(replayed, outs[k0:k1]))
    if state == "isolated":
        assert all(d.isolated == (0,) for d in replayed)
        assert replayed[-1].effectiveness_accepted[0] == 0.0          # dead and dropped
    else:
        assert not any(d.detected for d in replayed)
    per_tick_us = []
    for _ in range(15):
        f = _clone(snapshot)
        t0 = time.perf_counter_ns()
        run(f)
        per_tick_us.append((time.perf_counter_ns() - t0) / 1e3 / len(tail))
    print(f"\nActuatorFdd.step, X8, ESC on, {state}: median {np.median(per_tick_us):.1f} us per tick "
          f"({len(tail)} ticks x 15 runs, replayed; min {min(per_tick_us):.1f} us)")
    benchmark.pedantic(run, setup=lambda: ((_clone(snapshot),), {}), rounds=10,
                       iterations=1)
