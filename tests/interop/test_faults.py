"""Fault injection, world side: what each fault does to the rotors and the
sensors (and that it does nothing else), the one hook ``SitlVehicle.inject`` and its schedule on
the simulated clock, MAV_CMD_INJECT_FAILURE (gating, every unit, bad params), the ``--fault``
text form, ``gcs_tools.inject`` against a launched vehicle, and the fault columns of the log.

Everything is lockstep and seeded; faulty and healthy plants with the same seed and the same
commands are compared sample by sample."""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as C

from ftcstack.config import load_airframe
from ftcstack.apps.cli import _stop_vehicle
from ftcstack.harness.flightlog import read_log
from ftcstack.mavlink.links import MemoryLink
from ftcstack.harness.sitl import SitlVehicle, log_columns
from ftcstack.topics import ActuatorCommand
from vehicles.base import ActuatorFault, ActuatorFaultKind, WorldConfig
from ftcstack.harness.failure_injection import spec_from_mavlink
from vehicles.faults import FaultKind, FaultSpec, FaultTarget, parse_fault
from vehicles.multirotor import MultirotorPlant

ROOT = Path(__file__).resolve().parents[2]
TICK_US = 2500


def _plant(name: str = "quad_x4", seed: int = 4, exact: bool = False) -> MultirotorPlant:
    return MultirotorPlant(load_airframe(name), WorldConfig(seed=seed, exact_plant=exact))


def _run(plant: MultirotorPlant, duty, ticks: int, start: int = 0, on_tick=None) -> list:
    """Step ``ticks`` ticks at constant ``duty`` (scalar or per rotor); the frames."""
    n = plant.n_rotors
    d = np.broadcast_to(np.asarray(duty, dtype=float), (n,)).copy()
    frames = []
    for k in range(start + 1, start + ticks + 1):
        if on_tick is not None:
            on_tick(k, plant)
        frames.append(plant.step(ActuatorCommand(k * TICK_US, d), k * TICK_US))
    return frames


# ============================================================================ actuators
@pytest.mark.parametrize("e", [0.8, 0.5, 0.25])
def test_effectiveness_scales_the_steady_thrust_by_e(e: float) -> None:
    """B_f = B diag(e): at a fixed duty, the rotor's steady thrust is e times its healthy twin's
    (exact plant: all rotors alike, the same bus voltage), it turns at sqrt(e) of the speed,
    and the ESC telemetry shows the lower speed and current."""
    plant = _plant("octo_x8_coax", exact=True)
    plant.apply_fault(FaultSpec("motor", "effectiveness", instance=3, value=e))
    frames = _run(plant, 0.4, 1200)                      # 3 s, on the ground (below hover)
    tr = plant.truth()
    thrust, w = tr.actuator_thrust_n, tr.actuator_output
    assert tr.on_ground
    assert thrust[2] / thrust[0] == pytest.approx(e, rel=0.01)
    assert w[2] / w[0] == pytest.approx(math.sqrt(e), rel=0.01)
    eta = plant.true_params.thrust_efficiency
    assert eta[2] == eta[0]                            # its twins: the same rotor, the same bus
    np.testing.assert_allclose(thrust[eta == eta[0]][[0, 1, 3]], thrust[0], rtol=1e-9)
    esc = np.mean([f.esc.rotor_speed_rad_s for f in frames[-100:]], axis=0)
    assert esc[2] / esc[0] == pytest.approx(math.sqrt(e), rel=0.01)
    assert frames[-1].esc.current_a[2] < 0.9 * frames[-1].esc.current_a[0]
    assert tr.thrust_effectiveness[2] == e and np.all(tr.thrust_effectiveness[[0, 1, 3]] == 1.0)


def test_stuck_with_nan_holds_the_duty_at_injection() -> None:
    plant = _plant()
    _run(plant, 0.3, 400)
    plant.apply_fault(FaultSpec("motor", "stuck", instance=2))        # value NaN
    assert plant.faults[1].value == pytest.approx(0.3)
    _run(plant, 0.55, 800, start=400)
    tr, p = plant.truth(), plant.true_params
    v = tr.battery_voltage_v
    assert tr.actuator_output[1] == pytest.approx(p.steady_speed(1, 0.3, v), rel=0.01)
    assert tr.actuator_output[0] == pytest.approx(p.steady_speed(0, 0.55, v), rel=0.01)
    assert math.isnan(tr.thrust_effectiveness[1]) and tr.thrust_effectiveness[0] == 1.0


def test_intermittent_is_off_for_the_duty_cycle_of_each_period() -> None:
    plant = _plant()
    _run(plant, 0.4, 400)                                                # t = 1 s
    plant.apply_fault(FaultSpec("motor", "intermittent", instance=4, period_s=0.5, duty_cycle=0.3))
    eff, frames = [], []
    for k in range(401, 1201):
        frames.append(plant.step(ActuatorCommand(k * TICK_US, np.full(4, 0.4)), k * TICK_US))
        eff.append(plant.truth().thrust_effectiveness[3])       # over the tick just integrated
    eff = np.array(eff)
    # phase from the injection at t = 1.0 s: off for ticks starting in [1.0, 1.15), on in
    # [1.15, 1.5), ... (60 ticks off, 140 on)
    t = (400 + np.arange(800)) * TICK_US * 1e-6
    expected_off = np.round((t - 1.0) / TICK_US * 1e6).astype(int) % 200 < 60
    assert np.array_equal(eff == 0.0, expected_off)
    assert np.mean(eff == 0.0) == pytest.approx(0.3, abs=0.01)
    speeds = np.array([f.esc.rotor_speed_rad_s[3] for f in frames])
    others = np.array([f.esc.rotor_speed_rad_s[0] for f in frames])
    assert speeds.min() < 0.8 * others.min()                  # it sags in the off phases
    assert np.ptp(speeds[-200:]) > 10 * np.ptp(others[-200:]) / 2


def test_prop_damage_and_off_truth_and_motor_zero_means_all() -> None:
    plant = _plant()
    plant.apply_fault(FaultSpec("motor", "prop_damage", instance=1, value=0.6))
    assert plant.truth().thrust_effectiveness.tolist() == [0.6, 1.0, 1.0, 1.0]
    plant.apply_fault(FaultSpec("motor", "off", instance=0))
    assert plant.truth().thrust_effectiveness.tolist() == [0.0] * 4
    plant.clear_fault("motor", 3)
    assert plant.truth().thrust_effectiveness.tolist() == [0.0, 0.0, 1.0, 0.0]
    plant.clear_fault("motor", 0)
    assert plant.faults == {}
    with pytest.raises(ValueError, match="no motor 5"):
        plant.apply_fault(FaultSpec("motor", "off", instance=5))
    with pytest.raises(ValueError):
        plant.set_actuator_fault(ActuatorFault(0, ActuatorFaultKind.INTERMITTENT, 0.0, 1.0, 1.5))


# ============================================================================ sensors
_IMU_AXES = {"gyro": "gyro_frd_rad_s", "accel": "accel_frd_m_s2"}
K0, K1, KEND = 400, 1200, 1600          # fault at tick K0 .. K1 (cleared), run to KEND


def _paired(spec: FaultSpec, name: str = "quad_x4"):
    """A healthy and a faulty plant (same seed, same commands); the fault is applied at tick K0
    and cleared at K1. Returns (healthy frames, faulty frames, healthy, faulty plant)."""
    a, b = _plant(name), _plant(name)
    fa = _run(a, 0.35, KEND)

    def sched(k, pl):
        if k == K0:
            pl.apply_fault(spec)
        elif k == K1:
            pl.clear_fault(spec.target, spec.instance)
    fb = _run(b, 0.35, KEND, on_tick=sched)
    return fa, fb, a, b


def _same(x, y) -> bool:
    if x is None or y is None:
        return x is None and y is None
    return all(np.array_equal(np.asarray(getattr(x, f.name)), np.asarray(getattr(y, f.name)),
                              equal_nan=True)
               for f in dataclasses.fields(x))


def _check_others_unchanged(fa, fb, a, b, target: str) -> None:
    """Every sensor but ``target`` bit-identical, at every tick; the truth identical; and after
    the clear the target bit-identical too (the noise streams never depend on faults)."""
    fields = {"gyro": "imu", "accel": "imu", "gps": "gps", "baro": "baro", "mag": "mag",
              "esc_telemetry": "esc"}
    for k, (x, y) in enumerate(zip(fa, fb)):
        for fld in ("imu", "gps", "baro", "mag", "esc", "battery"):
            if fld == fields[target] and K0 <= k + 1 < K1:
                continue
            if fld == "imu" and target in _IMU_AXES and K0 <= k + 1 < K1:
                other = _IMU_AXES["accel" if target == "gyro" else "gyro"]
                assert np.array_equal(getattr(x.imu, other), getattr(y.imu, other)), k
                continue
            assert _same(getattr(x, fld), getattr(y, fld)), (target, fld, k)
    ta, tb = a.truth(), b.truth()
    assert np.array_equal(ta.pos_ned_m, tb.pos_ned_m) and np.array_equal(ta.actuator_output, tb.actuator_output)


def _window(frames, attr: str):
    return [(k + 1, getattr(f, attr)) for k, f in enumerate(frames) if K0 <= k + 1 < K1]


@pytest.mark.parametrize("which", ["gyro", "accel"])
def test_imu_faults(which: str) -> None:
    axis = _IMU_AXES[which]
    vec = np.array((0.01, -0.02, 0.05))
    # bias step: + vector exactly
    fa, fb, a, b = _paired(FaultSpec(which, "bias_step", vector=tuple(vec)))
    for (k, x), (_, y) in zip(_window(fa, "imu"), _window(fb, "imu")):
        np.testing.assert_allclose(getattr(y, axis) - getattr(x, axis), vec, atol=1e-12)
    _check_others_unchanged(fa, fb, a, b, which)
    # bias drift: + vector * (t - t0), t0 = the plant time at injection (end of tick K0 - 1)
    fa, fb, a, b = _paired(FaultSpec(which, "bias_drift", vector=tuple(vec)))
    for (k, x), (_, y) in zip(_window(fa, "imu"), _window(fb, "imu")):
        dt = (k - (K0 - 1)) * TICK_US * 1e-6
        np.testing.assert_allclose(getattr(y, axis) - getattr(x, axis), vec * dt, atol=1e-12)
    _check_others_unchanged(fa, fb, a, b, which)
    # stuck: the last sample before the fault, repeated (with fresh timestamps)
    fa, fb, a, b = _paired(FaultSpec(which, "stuck"))
    held = getattr(fb[K0 - 2].imu, axis)
    win = _window(fb, "imu")
    assert all(np.array_equal(getattr(y, axis), held) for _, y in win)
    assert len({y.timestamp_us for _, y in win}) == len(win)
    _check_others_unchanged(fa, fb, a, b, which)
    # dropout: NaN samples, one per tick (the IMU clocks the loop)
    fa, fb, a, b = _paired(FaultSpec(which, "dropout"))
    assert all(np.all(np.isnan(getattr(y, axis))) for _, y in _window(fb, "imu"))
    _check_others_unchanged(fa, fb, a, b, which)
    # noise burst x 8: the extra noise has 7 x the sensor's white-noise std
    fa, fb, a, b = _paired(FaultSpec(which, "noise_burst", value=8.0))
    diff = np.array([getattr(y, axis) - getattr(x, axis)
                     for (_, x), (_, y) in zip(_window(fa, "imu"), _window(fb, "imu"))])
    cfg = a.airframe.sensors.imu
    dens = cfg.gyro_noise_rad_s_sqrt_hz if which == "gyro" else cfg.accel_noise_m_s2_sqrt_hz
    sigma = dens / math.sqrt(TICK_US * 1e-6)
    assert np.std(diff, axis=0) == pytest.approx(np.full(3, 7.0 * sigma), rel=0.1)
    _check_others_unchanged(fa, fb, a, b, which)


def test_gps_faults() -> None:
    fa, fb, a, b = _paired(FaultSpec("gps", "loss"))
    healthy = [y for _, y in _window(fa, "gps") if y is not None]
    assert len(healthy) >= 5 and all(y is None for _, y in _window(fb, "gps"))
    _check_others_unchanged(fa, fb, a, b, "gps")
    fa, fb, a, b = _paired(FaultSpec("gps", "noise_burst", value=6.0))
    pairs = [(x, y) for (_, x), (_, y) in zip(_window(fa, "gps"), _window(fb, "gps")) if x is not None]
    assert all(y is not None for _, y in pairs)
    dv = np.array([y.vel_ned_m_s - x.vel_ned_m_s for x, y in pairs])
    vs = a.airframe.sensors.gps.velocity_std_m_s
    assert np.all(np.abs(dv) > 0) and np.std(dv) == pytest.approx(5.0 * vs, rel=0.35)
    assert all(y.eph_m == x.eph_m and y.speed_accuracy_m_s == x.speed_accuracy_m_s for x, y in pairs)
    _check_others_unchanged(fa, fb, a, b, "gps")


def test_baro_faults() -> None:
    fa, fb, a, b = _paired(FaultSpec("baro", "bias_step", value=150.0))
    pairs = [(x, y) for (_, x), (_, y) in zip(_window(fa, "baro"), _window(fb, "baro")) if x is not None]
    assert len(pairs) > 20
    assert all(y.pressure_pa - x.pressure_pa == pytest.approx(150.0, abs=1e-9) for x, y in pairs)
    _check_others_unchanged(fa, fb, a, b, "baro")
    fa, fb, a, b = _paired(FaultSpec("baro", "stuck"))
    before = [f.baro for f in fb[:K0 - 1] if f.baro is not None][-1]
    got = [y for _, y in _window(fb, "baro") if y is not None]
    assert len(got) > 20 and all(y.pressure_pa == before.pressure_pa for y in got)
    _check_others_unchanged(fa, fb, a, b, "baro")
    fa, fb, a, b = _paired(FaultSpec("baro", "dropout"))
    assert all(y is None for _, y in _window(fb, "baro"))
    _check_others_unchanged(fa, fb, a, b, "baro")


def test_mag_and_esc_telemetry_faults() -> None:
    for kind in ("off", "dropout"):
        fa, fb, a, b = _paired(FaultSpec("mag", kind))
        assert any(x is not None for _, x in _window(fa, "mag"))
        assert all(y is None for _, y in _window(fb, "mag"))
        _check_others_unchanged(fa, fb, a, b, "mag")
    fa, fb, a, b = _paired(FaultSpec("mag", "stuck"))
    before = [f.mag for f in fb[:K0 - 1] if f.mag is not None][-1]
    got = [y for _, y in _window(fb, "mag") if y is not None]
    assert len(got) > 10 and all(np.array_equal(y.field_frd_gauss, before.field_frd_gauss) for y in got)
    _check_others_unchanged(fa, fb, a, b, "mag")
    fa, fb, a, b = _paired(FaultSpec("esc_telemetry", "off"))
    assert all(y is None for _, y in _window(fb, "esc")) and fa[K0].esc is not None
    _check_others_unchanged(fa, fb, a, b, "esc_telemetry")
    assert b.truth().sensor_faults == ()


# ============================================================================ the hook
def test_inject_schedules_on_the_sim_clock_and_logs_events() -> None:
    sim = SitlVehicle(load_airframe("quad_x4"), WorldConfig(seed=2))
    sim.inject(FaultSpec("motor", "off", instance=2, start_s=0.5, duration_s=0.2))
    sim.inject(FaultSpec("gyro", "bias_step", vector=(0, 0, 0.05), start_s=0.3))
    sim.inject(FaultSpec("esc_telemetry", "off", start_s=0.0, duration_s=0.1))     # now
    assert [s.target for s in sim.active_faults()] == [FaultTarget.ESC_TELEMETRY]
    assert [s.start_s for s in sim.pending_faults()] == [0.3, 0.5]
    seen: dict[str, float] = {}
    motor_on: list[tuple[float, bool]] = []

    def watch(s: SitlVehicle) -> None:
        motor_on.append((s.t_s, 1 in s.plant.faults))
        for name in ("gyro", "esc_telemetry"):
            if name in s.plant.truth().sensor_faults and name not in seen:
                seen[name] = s.t_s
    sim.run(lambda s: False, 1.0, on_tick=watch)
    # a fault at start_s acts on the ticks integrating (start_s, ...]: set at the tick start
    on = [t for t, f in motor_on if f]
    tick = sim.tick_us * 1e-6
    assert on[0] == pytest.approx(0.5 + tick) and on[-1] == pytest.approx(0.7)
    assert seen["gyro"] == pytest.approx(0.3 + tick)
    events = [e for e in sim.log.events if e[1].startswith("fault")]
    assert events == [(0.0, "fault injected: esc_telemetry off"),
                      (0.1, "fault cleared: esc_telemetry off"),
                      (0.3, "fault injected: gyro bias_step (0, 0, 0.05)"),
                      (0.5, "fault injected: motor 2 off"),
                      (0.7, "fault cleared: motor 2 off")]
    assert [s.target for s in sim.active_faults()] == [FaultTarget.GYRO]
    # a spec in the past acts at once; motor 0 = all; clear_faults by target / instance
    sim.inject(FaultSpec("motor", "effectiveness", instance=0, value=0.7, start_s=0.2))
    assert sorted(sim.plant.faults) == [0, 1, 2, 3]
    sim.clear_faults("motor", 3)
    assert sorted(sim.plant.faults) == [0, 1, 3]
    assert sim.log.events[-1][1] == "fault cleared: motor 3 effectiveness 0.7"
    sim.inject(FaultSpec("baro", "dropout", start_s=5.0))
    sim.clear_faults()
    assert sim.active_faults() == [] and sim.pending_faults() == [] and sim.plant.faults == {}
    assert sim.plant.truth().sensor_faults == ()
    with pytest.raises(ValueError, match="no such motor"):
        sim.inject(FaultSpec("motor", "off", instance=5))
    with pytest.raises(TypeError):
        sim.inject("motor:1:off")  # type: ignore[arg-type]


# ============================================================================ MAVLink
class _Gcs:
    """A minimal in-process ground station (MemoryLink, lockstep)."""

    def __init__(self) -> None:
        self.sim = SitlVehicle(load_airframe("quad_x4"))
        self.link = MemoryLink()
        self.sim.attach_mavlink([self.link], sysid=1)
        self.mav = C.MAVLink(None, srcSystem=245, srcComponent=190)
        self.parser = C.MAVLink(None)
        self.parser.robust_parsing = True

    def cmd(self, *p: float) -> tuple[int, list[str]]:
        q = list(p) + [0.0] * (7 - len(p))
        self.link.inject(self.mav.command_long_encode(1, 1, C.MAV_CMD_INJECT_FAILURE, 0, *q).pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sim.tick()
        msgs = []
        for b in self.link.take():
            msgs += self.parser.parse_buffer(b) or []
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1
        return acks[0].result, [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def test_inject_failure_gating_units_and_bad_params() -> None:
    g = _Gcs()
    plant = g.sim.plant
    res, texts = g.cmd(C.FAILURE_UNIT_SYSTEM_MOTOR, C.FAILURE_TYPE_OFF, 1)
    assert res == C.MAV_RESULT_DENIED and any("SYS_FAILURE_EN" in t for t in texts)
    assert plant.faults == {}
    assert g.sim.params.set("SYS_FAILURE_EN", 1) is None
    A, D, U = C.MAV_RESULT_ACCEPTED, C.MAV_RESULT_DENIED, C.MAV_RESULT_UNSUPPORTED
    # motors (instance = motor number, 0 = all)
    assert g.cmd(101, C.FAILURE_TYPE_OFF, 1)[0] == A and plant.faults[0].kind == ActuatorFaultKind.OFF
    res, texts = g.cmd(101, C.FAILURE_TYPE_WRONG, 2, 0.5)
    assert res == A and (plant.faults[1].kind, plant.faults[1].value) == (ActuatorFaultKind.EFFECTIVENESS, 0.5)
    assert any("motor 2 effectiveness 0.5" in t for t in texts)
    assert g.cmd(101, C.FAILURE_TYPE_WRONG, 3, 0.4, 1)[0] == A
    assert plant.faults[2].kind == ActuatorFaultKind.PROP_DAMAGE
    assert plant.faults[2].value == pytest.approx(0.4)                 # param4 is a float32
    assert g.cmd(101, C.FAILURE_TYPE_STUCK, 4, 0.35)[0] == A
    assert plant.faults[3].value == pytest.approx(0.35)
    assert g.cmd(101, C.FAILURE_TYPE_INTERMITTENT, 4, 2.0, 0.25)[0] == A
    f = plant.faults[3]
    assert (f.kind, f.period_s, f.duty_cycle) == (ActuatorFaultKind.INTERMITTENT, 2.0, 0.25)
    assert g.cmd(101, C.FAILURE_TYPE_OK, 0)[0] == A and plant.faults == {}
    # sensors (instance 0 or 1)
    imu = plant.imu
    assert g.cmd(C.FAILURE_UNIT_SENSOR_GYRO, C.FAILURE_TYPE_OFF, 0)[0] == A
    assert imu.gyro_fault.kind == FaultKind.DROPOUT
    assert g.cmd(C.FAILURE_UNIT_SENSOR_GYRO, C.FAILURE_TYPE_WRONG, 1, 0.05)[0] == A
    assert imu.gyro_fault.kind == FaultKind.BIAS_STEP
    assert imu.gyro_fault.vector == pytest.approx((0.0, 0.0, 0.05))
    assert g.cmd(C.FAILURE_UNIT_SENSOR_ACCEL, C.FAILURE_TYPE_WRONG, 1, 0, 0.3, 0, -0.2)[0] == A
    assert imu.accel_fault.vector == pytest.approx((0.3, 0.0, -0.2))
    assert g.cmd(C.FAILURE_UNIT_SENSOR_ACCEL, C.FAILURE_TYPE_GARBAGE, 1, 20)[0] == A
    assert imu.accel_fault.kind == FaultKind.NOISE_BURST and imu.accel_fault.value == 20.0
    assert g.cmd(C.FAILURE_UNIT_SENSOR_ACCEL, C.FAILURE_TYPE_STUCK, 1)[0] == A
    assert g.cmd(C.FAILURE_UNIT_SENSOR_MAG, C.FAILURE_TYPE_OFF, 0)[0] == A and plant.mag.fault.kind == FaultKind.OFF
    assert g.cmd(C.FAILURE_UNIT_SENSOR_MAG, C.FAILURE_TYPE_STUCK, 0)[0] == A and plant.mag.fault.kind == FaultKind.STUCK
    assert g.cmd(C.FAILURE_UNIT_SENSOR_BARO, C.FAILURE_TYPE_WRONG, 0, 200)[0] == A
    assert (plant.baro.fault.kind, plant.baro.fault.value) == (FaultKind.BIAS_STEP, 200.0)
    assert g.cmd(C.FAILURE_UNIT_SENSOR_BARO, C.FAILURE_TYPE_STUCK, 0)[0] == A
    assert g.cmd(C.FAILURE_UNIT_SENSOR_GPS, C.FAILURE_TYPE_OFF, 0)[0] == A and plant.gps.fault.kind == FaultKind.LOSS
    assert set(plant.truth().sensor_faults) == {"gyro", "accel", "mag", "baro", "gps"}
    for unit in (0, 1, 2, 3, 4):
        assert g.cmd(unit, C.FAILURE_TYPE_OK, 0)[0] == A
    assert plant.truth().sensor_faults == ()
    # refused: with a reason, nothing injected
    for params, want, why in [
            ((101, C.FAILURE_TYPE_OFF, 9), D, "no motor 9"),
            ((101, C.FAILURE_TYPE_WRONG, 1, 1.5), D, "param4"),
            ((101, C.FAILURE_TYPE_WRONG, 1, math.nan), D, "param4"),
            ((101, C.FAILURE_TYPE_INTERMITTENT, 1, 1.0, 1.5), D, "duty cycle"),
            ((C.FAILURE_UNIT_SENSOR_GYRO, C.FAILURE_TYPE_OFF, 2), D, "instance 2"),
            ((C.FAILURE_UNIT_SENSOR_GYRO, C.FAILURE_TYPE_WRONG, 1), D, "bias"),
            ((C.FAILURE_UNIT_SENSOR_GYRO, C.FAILURE_TYPE_GARBAGE, 1, 0.5), D, "multiplier"),
            ((C.FAILURE_UNIT_SENSOR_GPS, C.FAILURE_TYPE_GARBAGE, 0), U, "not supported"),
            ((C.FAILURE_UNIT_SENSOR_GPS, C.FAILURE_TYPE_STUCK, 0), U, "not supported"),
            ((C.FAILURE_UNIT_SENSOR_OPTICAL_FLOW, C.FAILURE_TYPE_OFF, 0), U, "unit"),
            ((101, C.FAILURE_TYPE_SLOW, 1), U, "not supported"),
            ((101, 42, 1), D, "unknown")]:
        res, texts = g.cmd(*params)
        assert res == want and any(why in t for t in texts), (params, res, texts)
    assert plant.faults == {} and plant.truth().sensor_faults == ()
    events = [e[1] for e in g.sim.log.events if e[1].startswith("fault")]
    assert "fault injected: motor 1 off" in events and "fault cleared: gps loss" in events


def test_spec_from_mavlink_maps_like_px4() -> None:
    assert spec_from_mavlink(101, 7, 2, n_motors=4).period_s == 1.0        # defaults
    assert math.isnan(spec_from_mavlink(101, 2, 1, n_motors=4).value)     # stuck: present duty
    assert spec_from_mavlink(4, 0, 1, n_motors=4) is None
    assert spec_from_mavlink(0, 3, 1, n_motors=4).value == 10.0
    assert spec_from_mavlink(101, 1, 0, n_motors=8, start_s=3.0).start_s == 3.0


def test_each_vehicle_kind_has_its_own_failure_table() -> None:
    """The multirotor table and the papers' plants' (unit 101 = an actuator): the same command
    becomes a motor spec on one and an actuator spec on the other; what a table lacks is
    UNSUPPORTED, a parameter out of range DENIED."""
    from ftcstack.harness.failure_injection import (ACTUATOR_FAILURES, MULTIROTOR_FAILURES,
                                                    FailureRefused, failure_spec)
    m = failure_spec(MULTIROTOR_FAILURES, 101, 4, 2, 0.5, n_actuators=4)
    a = failure_spec(ACTUATOR_FAILURES, 101, 4, 2, 0.5, n_actuators=2)
    assert (m.target, m.kind, m.instance) == (FaultTarget.MOTOR, FaultKind.EFFECTIVENESS, 2)
    assert (a.target, a.kind, a.instance, a.value) == (FaultTarget.ACTUATOR, FaultKind.EFFECTIVENESS, 2, 0.5)
    assert math.isnan(failure_spec(ACTUATOR_FAILURES, 101, 2, 0, n_actuators=2).value)
    assert failure_spec(ACTUATOR_FAILURES, 101, 0, 1, n_actuators=2) is None
    for args, unsupported in (((0, 1, 1), True), ((101, 7, 1), True), ((101, 4, 3, 0.5), False),
                              ((101, 4, 1, 1.0), False)):
        with pytest.raises(FailureRefused) as e:
            failure_spec(ACTUATOR_FAILURES, *args, n_actuators=2, where=" on trms")
        assert e.value.unsupported == unsupported, args
    assert set(MULTIROTOR_FAILURES.units.values()) >= {FaultTarget.MOTOR, FaultTarget.BATTERY}


# ============================================================================ text form
@pytest.mark.parametrize("text, want", [
    ("motor:1:off@10", dict(target=FaultTarget.MOTOR, kind=FaultKind.OFF, instance=1, start_s=10.0)),
    ("motor:5:effectiveness=0.5@12", dict(kind=FaultKind.EFFECTIVENESS, instance=5, value=0.5)),
    ("gyro:bias_step=0,0,0.05@20+5", dict(vector=(0.0, 0.0, 0.05), start_s=20.0, duration_s=5.0)),
    ("motor:2:intermittent=1.5,0.2@3", dict(period_s=1.5, duty_cycle=0.2)),
    ("motor:0:stuck@8", dict(instance=0, start_s=8.0)),
    ("baro:bias_step=-120", dict(value=-120.0, start_s=0.0, duration_s=math.inf)),
    ("gps:noise_burst=5@1+2", dict(value=5.0, duration_s=2.0)),
])
def test_parse_fault(text: str, want: dict) -> None:
    spec = parse_fault(text)
    for k, v in want.items():
        assert getattr(spec, k) == v, (k, getattr(spec, k), v)


@pytest.mark.parametrize("text, part", [
    ("motr:1:off", "'motr'"), ("motor:x:off", "'x'"), ("motor:off", "needs an instance"),
    ("motor:1:melt", "'melt'"), ("gps:stuck", "'stuck'"), ("motor:1:effectiveness=1.5", "1.5"),
    ("motor:1:effectiveness", "needs a value"), ("gyro:bias_step=1,2", "'1,2'"),
    ("motor:1:off@soon", "'soon'"), ("motor:1:off@1+0", "duration_s"), ("motor:1:off@", "empty"),
    ("gyro:noise_burst=0.5", "noise multiplier"), ("motor:1:stuck=2", "stuck"),
    ("motor:1:intermittent=1,1.2", "duty_cycle"), ("gyro:2:dropout", "instance must be 1"),
])
def test_parse_fault_names_the_bad_part(text: str, part: str) -> None:
    with pytest.raises(ValueError) as err:
        parse_fault(text)
    msg = str(err.value)
    assert "\n" not in msg and part in msg and msg.startswith(f"bad fault '{text}'"), msg


def test_launch_with_a_bad_fault_exits_2_with_one_line(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", "quad_x4",
                        "--lockstep", "--duration", "0.1", "--mavlink", f"udpout:127.0.0.1:{_free_port()}",
                        "--params", str(tmp_path / "p.yaml"), "--log", str(tmp_path / "l.npz"),
                        "--fault", "motor:1:off@3", "--fault", "motor:7:off@3"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0, r.stderr
    assert "motor:7:off@3" in r.stderr and "no such motor" in r.stderr and "Traceback" not in r.stderr


# ============================================================================ log columns
def test_log_has_the_fault_columns_and_they_follow_the_truth() -> None:
    names = [c[0] for c in log_columns(4)]
    for want in ["truth.rotor4_eff", "truth.fault_gyro", "truth.fault_esc_telemetry", "fdd.detected",
                 "fdd.residual_stat", "fdd.eff4", "fdd.eff4_std", "fdd.eff4_accepted",
                 "fdd.motor4_isolated", "fdd.gps_isolated", "fdd.sat_depth", "fdd.sat_depth_eff",
                 "fdd.cutback_gain", "fdd.min_time_s", "rel.motor4_R", "rel.R_g", "rel.motor4_weight"]:
        assert want in names, want
    assert len(names) == len(set(names))
    sim = SitlVehicle(load_airframe("quad_x4"), WorldConfig(seed=1), log_rate_hz=100.0)
    sim.inject(FaultSpec("motor", "effectiveness", instance=3, value=0.4, start_s=0.2))
    sim.inject(FaultSpec("mag", "off", start_s=0.1, duration_s=0.2))
    sim.run(lambda s: False, 0.5)
    t = sim.log.column("t_s")
    eff3, mag = sim.log.column("truth.rotor3_eff"), sim.log.column("truth.fault_mag")
    assert np.all(eff3[t < 0.2] == 1.0) and np.all(eff3[t > 0.2 + 0.003] == 0.4)
    assert np.all(sim.log.column("truth.rotor1_eff") == 1.0)
    assert np.all(mag[(t > 0.1 + 0.003) & (t < 0.3)] == 1.0) and mag[0] == 0.0 and mag[-1] == 0.0
    fr = sim.autopilot.fault_report
    det = sim.log.column("fdd.detected")
    assert (np.all(np.isfinite(det)) if fr is not None else np.all(np.isnan(det)))
    rel = sim.log.column("rel.R_g")
    rr = getattr(sim.autopilot, "reliability_report", None)
    assert (np.all(np.isfinite(rel[-5:])) if rr is not None else np.all(np.isnan(rel)))


# ============================================================================ gcs_tools.inject
def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tool(argv: list[str]) -> subprocess.CompletedProcess:
    import contextlib
    import io

    from gcs_tools import common, inject
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = common.run(inject.main, argv, prog="gcs_tools.inject")
        except SystemExit as exc:
            code = int(exc.code or 0)
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())


def test_gcs_inject_full_form_on_a_launched_vehicle(tmp_path: Path) -> None:
    """One launched quad (real time x4, with a --fault from the command line); gcs_tools.inject
    sends each unit/type; the vehicle's log has one event per start/clear."""
    port = _free_port()
    log = tmp_path / "v.npz"
    (tmp_path / "p.yaml").write_text("SYS_FAILURE_EN: 1\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", "quad_x4", "--speedup", "4",
         "--mavlink", f"udpout:127.0.0.1:{port}", "--params", str(tmp_path / "p.yaml"),
         "--log", str(log), "--fault", "esc_telemetry:off@0.5+0.5"],
        stdout=subprocess.DEVNULL, stderr=open(tmp_path / "stderr.txt", "w"), cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1",
             "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))})
    url = ["--connect", f"udpin:127.0.0.1:{port}", "--sysid", "1"]
    try:
        for args, want in [
                (["--unit", "gyro", "--type", "wrong", "--vector", "0,0,0.05"], "gyro bias_step (0, 0, 0.05)"),
                (["--unit", "accel", "--type", "garbage", "--value", "20"], "accel noise_burst 20"),
                (["--unit", "baro", "--type", "wrong", "--value", "200"], "baro bias_step 200"),
                (["--unit", "gps", "--type", "off"], "gps loss"),
                (["--unit", "mag", "--type", "stuck"], "mag stuck"),
                (["--type", "wrong", "--instance", "2", "--value", "0.5", "--prop"], "motor 2 prop_damage 0.5"),
                (["--type", "intermittent", "--instance", "3", "--value", "2", "--duty-cycle", "0.25"],
                 "motor 3 intermittent (off 0.25 of every 2 s)"),
                (["--type", "stuck", "--instance", "4"], "motor 4 stuck at the present duty"),
                (["--clear"], "cleared: motor all"),
                (["--clear", "--unit", "gyro"], "cleared: gyro")]:
            r = _tool(url + args)
            assert r.returncode == 0 and want in r.stdout, (args, r.stdout, r.stderr)
        r = _tool(url + ["--unit", "gps", "--type", "stuck"])
        assert r.returncode == 1 and "UNSUPPORTED" in r.stderr, r.stderr
        r = _tool(url + ["--unit", "gyro", "--type", "off", "--instance", "3"])
        assert r.returncode == 1 and "instance 3" in r.stderr, r.stderr
        r = _tool(url + ["--unit", "gyro", "--type", "off", "--prop"])
        assert r.returncode == 2 and "--prop" in r.stderr
    finally:
        _stop_vehicle(proc)                 # SIGTERM by pid, wait for the log, kill after 60 s
    _, meta = read_log(log)
    events = [e[1] for e in meta["events"] if e[1].startswith("fault")]
    for want in ["fault injected: esc_telemetry off", "fault cleared: esc_telemetry off",
                 "fault injected: gyro bias_step (0, 0, 0.05)", "fault injected: motor 2 prop_damage 0.5",
                 "fault cleared: motor 4 stuck at the present duty", "fault cleared: gyro bias_step (0, 0, 0.05)"]:
        assert want in events, (want, events)
    assert sum(e.startswith("fault injected") for e in events) == 9
