"""Multirotor plant: rigid body, motors, battery coupling, ground, wind, faults, airframes."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from ftcstack.config import DragConfig, load_airframe
from ftcstack.topics import ActuatorCommand
from vehicles.base import ActuatorFault, ActuatorFaultKind, WindConfig, WorldConfig
from vehicles.multirotor import (MultirotorPlant, max_thrust_to_weight, nominal_hover_duty,
                                 quat_to_euler)
from vehicles.wind import WindField

AIRFRAMES = ("quad_x4", "hexa_x6", "octo_x8_coax")
TICK_US = 4000
G = 9.80665


def no_drag(af):
    return dataclasses.replace(af, drag=DragConfig(linear_n_s_m=(0.0, 0.0, 0.0),
                                                   quadratic_n_s2_m2=(0.0, 0.0, 0.0),
                                                   rotational_nm_s_rad=(0.0, 0.0, 0.0)))


def run(plant, duty, seconds, t_us=None):
    """Step ``plant`` holding ``duty`` for ``seconds``; returns (last frame, end time)."""
    t = plant.time_us if t_us is None else t_us
    cmd = ActuatorCommand(0, np.asarray(duty, dtype=float) * np.ones(plant.n_rotors))
    frame = None
    for _ in range(int(round(seconds * 1e6 / TICK_US))):
        t += TICK_US
        frame = plant.step(cmd, t)
    return frame, t


def hover_solution(plant, torque_nm=(0.0, 0.0, 0.0)):
    """Duties that hold the plant still: rotor efforts u = B^+ [0, 0, 0, m g] (torque-free;
    or with the given body torque),
    speeds w = sqrt(u / k_T), V d_i = K_E w + R (k_Q w^2 + D_f w) / K_E, and the battery
    voltage from V = V0 - R0 (sum(i_i V d_i) / V + I_av) (a quadratic in V)."""
    p = plant.true_params
    B = plant.nominal_effectiveness()
    v = np.array([*torque_nm, p.mass_kg * p.gravity_m_s2])
    u = np.linalg.lstsq(B, v, rcond=None)[0]
    w = np.sqrt(u / p.kt_n_s2_rad2)
    ke, res, df = p.ke_v_s_rad, p.resistance_ohm, p.friction_nm_s_rad
    vd = ke * w + res * (p.kq_nm_s2_rad2 * w * w + df * w) / ke
    i_motor = (p.kq_nm_s2_rad2 * w * w + df * w) / ke
    power = float(np.sum(i_motor * vd))
    v0 = plant.battery.terminal_voltage(0.0)
    r0 = v0 - plant.battery.terminal_voltage(1.0)
    a = v0 - r0 * plant.airframe.battery.avionics_current_a
    volts = 0.5 * (a + math.sqrt(a * a - 4.0 * r0 * power))
    return vd / volts, w, volts


# --------------------------------------------------------------------------- free fall, hover


def test_free_fall_without_drag_matches_g_t2_over_2():
    af = no_drag(load_airframe("quad_x4"))
    plant = MultirotorPlant(af, WorldConfig(seed=1), initial_pos_ned_m=(3.0, -2.0, -100.0))
    frame, t = run(plant, np.nan, 2.0)
    tr = plant.truth()
    t_s = t * 1e-6
    drop = tr.pos_ned_m[2] - (-100.0)
    assert abs(drop - 0.5 * G * t_s ** 2) / (0.5 * G * t_s ** 2) < 1e-6
    assert abs(tr.vel_ned_m_s[2] - G * t_s) / (G * t_s) < 1e-6
    assert tr.pos_ned_m[0] == pytest.approx(3.0, abs=1e-9)
    assert tr.pos_ned_m[1] == pytest.approx(-2.0, abs=1e-9)
    assert not tr.on_ground
    # an accelerometer in free fall measures no specific force (only its bias and noise)
    assert np.linalg.norm(frame.imu.accel_frd_m_s2) < 0.4


@pytest.mark.parametrize("name", AIRFRAMES)
def test_hover_duty_holds_the_vehicle_and_thrust_equals_weight(name):
    af = load_airframe(name)
    world = WorldConfig(seed=7)
    probe = MultirotorPlant(af, world, initial_pos_ned_m=(0, 0, -20), initial_soc=0.5)
    duty, w, _ = hover_solution(probe)
    plant = MultirotorPlant(af, world, initial_pos_ned_m=(0, 0, -20), initial_soc=0.5,
                            initial_rotor_speed_rad_s=w)
    p = plant.true_params
    run(plant, duty, TICK_US * 1e-6)
    tr = plant.truth()
    weight = p.mass_kg * p.gravity_m_s2
    assert abs(tr.actuator_thrust_n.sum() - weight) / weight < 1e-6
    assert np.max(np.abs(tr.actuator_output - w) / w) < 1e-6
    run(plant, duty, 1.0)
    tr = plant.truth()
    assert abs(tr.accel_ned_m_s2[2]) < 0.02          # only the battery's slow discharge moves it
    assert abs(tr.vel_ned_m_s[2]) < 0.02
    assert np.linalg.norm(tr.vel_ned_m_s[:2]) < 1e-3
    assert np.max(np.abs(tr.rate_frd_rad_s)) < 1e-3
    assert np.max(np.abs(tr.euler_rad[:2])) < 1e-3
    assert 0.45 < duty.mean() < 0.75


@pytest.mark.parametrize("name", AIRFRAMES)
def test_airframe_thrust_to_weight_and_hover_duty(name):
    af = load_airframe(name)
    tw = max_thrust_to_weight(af, 3.7)
    dh = nominal_hover_duty(af, 3.7)
    print(f"{name}: T/W {tw:.2f} at 3.7 V/cell, hover duty {dh:.3f}")
    assert 2.0 <= tw <= 2.5
    assert 0.45 <= dh <= 0.7


def test_attitude_torque_signs_follow_frd_conventions():
    """Duties for +Mx, +My, +Mz demands (from nominal_effectiveness) give +p, +q, +r: left
    rotors up rolls right, front rotors up pitches up, CCW rotors (seen from above) faster
    yaws clockwise seen from above."""
    af = load_airframe("quad_x4")
    world = WorldConfig(seed=2)
    probe = MultirotorPlant(af, world, initial_pos_ned_m=(0, 0, -20))
    _, w, _ = hover_solution(probe)
    p = probe.true_params
    for axis, torque in ((0, 0.05), (1, 0.05), (2, 0.02)):
        demand = [0.0, 0.0, 0.0]
        demand[axis] = torque
        duty, _, _ = hover_solution(probe, demand)
        plant = MultirotorPlant(af, world, initial_pos_ned_m=(0, 0, -20), initial_rotor_speed_rad_s=w)
        run(plant, duty, 0.3)
        rate = plant.truth().rate_frd_rad_s
        assert rate[axis] > 0.05
        assert np.all(np.abs(np.delete(rate, axis)) < 0.25 * rate[axis])   # motor transients
    B = probe.nominal_effectiveness()
    y, x = p.rotor_pos_frd_m[:, 1], p.rotor_pos_frd_m[:, 0]
    assert B.shape == (4, 4)
    np.testing.assert_allclose(B[0], -y * p.thrust_efficiency)
    np.testing.assert_allclose(B[1], x * p.thrust_efficiency)
    np.testing.assert_allclose(B[2], p.spin * p.kq_nm_s2_rad2 / p.kt_n_s2_rad2)
    # PX4 quad-X: motor 1 front-right CCW (roll left, pitch up, +yaw), 3 front-left CW
    assert B[0, 0] < 0 and B[1, 0] > 0 and B[2, 0] > 0
    assert B[0, 2] > 0 and B[1, 2] > 0 and B[2, 2] < 0


def test_motor_time_constant_at_hover_matches_perturbed_value():
    af = load_airframe("octo_x8_coax")
    probe = MultirotorPlant(af, WorldConfig(seed=4), initial_pos_ned_m=(0, 0, -50))
    duty, w, _ = hover_solution(probe)
    plant = MultirotorPlant(af, WorldConfig(seed=4), initial_pos_ned_m=(0, 0, -50),
                            initial_rotor_speed_rad_s=w)
    p = plant.true_params
    step = duty.copy()
    step[0] += 0.01                   # a small step on motor 1 only
    speeds = []
    t = 0
    cmd = ActuatorCommand(0, step)
    for _ in range(150):              # 0.6 s
        t += TICK_US
        plant.step(cmd, t)
        speeds.append(plant.truth().actuator_output[0])
    speeds = np.array(speeds)
    final = speeds[-1] + (speeds[-1] - speeds[-2]) * 0.0
    frac = (speeds - w[0]) / (final - w[0])
    t63 = (np.argmax(frac >= 1.0 - math.exp(-1.0)) + 1) * TICK_US * 1e-6
    assert t63 == pytest.approx(p.time_constant_s[0], rel=0.12)
    # the inertia formula: tau = J / (K_E^2 / R + 2 k_Q w_hover + D_f)
    den = p.ke_v_s_rad ** 2 / p.resistance_ohm + 2 * p.kq_nm_s2_rad2 * p.hover_speed_rad_s + p.friction_nm_s_rad
    np.testing.assert_allclose(p.rotor_inertia_kg_m2 / den, p.time_constant_s, rtol=1e-12)


def test_sagging_battery_gives_less_thrust_at_the_same_duty():
    af = load_airframe("hexa_x6")
    full = MultirotorPlant(af, WorldConfig(seed=5), initial_soc=1.0)
    low = MultirotorPlant(af, WorldConfig(seed=5), initial_soc=0.1)
    run(full, 0.5, 1.0)
    run(low, 0.5, 1.0)
    tf, tl = full.truth(), low.truth()
    assert tl.battery_voltage_v < tf.battery_voltage_v - 1.0
    assert tl.actuator_thrust_n.sum() < 0.9 * tf.actuator_thrust_n.sum()
    # battery current = sum of ESC input currents + avionics
    assert tf.battery_current_a == pytest.approx(sum(full.motor_currents_a()) + af.battery.avionics_current_a,
                                                 rel=1e-3)
    assert tf.battery_soc < 1.0


# --------------------------------------------------------------------------- ground


def test_rests_on_the_ground_without_sinking():
    af = load_airframe("octo_x8_coax")
    plant = MultirotorPlant(af, WorldConfig(seed=3), initial_yaw_rad=0.7)
    for duty in (np.nan, af.motor.duty_idle, 0.45):     # below hover thrust: stays down
        run(plant, duty, 1.0)
        tr = plant.truth()
        assert tr.on_ground
        assert tr.pos_ned_m[2] == 0.0 and tr.vel_ned_m_s[2] == 0.0
        assert np.all(tr.pos_ned_m[:2] == 0.0)
        assert tr.euler_rad[2] == pytest.approx(0.7, abs=1e-12)
    assert math.isnan(plant.truth().touchdown_speed_m_s)
    run(plant, 0.9, 1.0)                                  # full-ish thrust: it lifts off
    tr = plant.truth()
    assert not tr.on_ground and tr.pos_ned_m[2] < -0.5


def test_drop_from_one_metre_stops_at_ground_and_records_touchdown_speed():
    af = no_drag(load_airframe("quad_x4"))
    plant = MultirotorPlant(af, WorldConfig(seed=1), initial_pos_ned_m=(0, 0, -1.0))
    for _ in range(3):
        run(plant, np.nan, 0.5)
        tr = plant.truth()
    assert tr.on_ground
    assert tr.pos_ned_m[2] == 0.0 and np.all(tr.vel_ned_m_s == 0.0)
    assert tr.touchdown_speed_m_s == pytest.approx(math.sqrt(2.0 * G * 1.0), rel=2e-3)


def test_ground_friction_stops_a_sliding_vehicle():
    af = no_drag(load_airframe("quad_x4"))
    plant = MultirotorPlant(af, WorldConfig(seed=1), initial_vel_ned_m_s=(2.0, 0.0, 0.0))
    run(plant, np.nan, 1.0)
    tr = plant.truth()
    assert tr.on_ground and tr.vel_ned_m_s[0] == 0.0
    mu = 0.6
    assert tr.pos_ned_m[0] == pytest.approx(2.0 ** 2 / (2.0 * mu * G), rel=0.03)


# --------------------------------------------------------------------------- perturbation


def test_perturbed_parameters_differ_by_seed_within_bounds_and_exact_plant_is_nominal():
    af = load_airframe("hexa_x6")
    b = af.perturbation
    params = [MultirotorPlant(af, WorldConfig(seed=s)).true_params for s in range(6)]
    masses = [p.mass_kg for p in params]
    assert len(set(masses)) == 6
    for p in params:
        assert abs(p.mass_kg / af.mass_kg - 1.0) <= b.mass
        assert np.all(np.abs(p.inertia_kg_m2 / np.array(af.inertia_kg_m2) - 1.0) <= b.inertia)
        assert np.all(np.abs(p.kt_n_s2_rad2 / af.motor.kt_n_s2_rad2 - 1.0) <= b.kt)
        assert np.all(np.abs(p.time_constant_s / af.motor.time_constant_s - 1.0) <= b.motor_time_constant)
        assert len(set(p.kt_n_s2_rad2.tolist())) == len(af.rotors)       # per motor
        assert p.inertia_kg_m2[2] <= p.inertia_kg_m2[0] + p.inertia_kg_m2[1]
    assert not np.allclose(params[0].kt_n_s2_rad2, params[1].kt_n_s2_rad2)
    exact = MultirotorPlant(af, WorldConfig(seed=3, exact_plant=True)).true_params
    assert exact.mass_kg == af.mass_kg
    np.testing.assert_array_equal(exact.inertia_kg_m2, af.inertia_kg_m2)
    np.testing.assert_array_equal(exact.kt_n_s2_rad2, af.motor.kt_n_s2_rad2)
    np.testing.assert_array_equal(exact.time_constant_s, af.motor.time_constant_s)


def test_same_seed_same_flight_different_seed_differs():
    af = load_airframe("quad_x4")
    world = WorldConfig(seed=11, wind=WindConfig(turbulence_std_m_s=1.0))
    a = MultirotorPlant(af, world)
    b = MultirotorPlant(af, world)
    c = MultirotorPlant(af, dataclasses.replace(world, seed=12))
    fa, _ = run(a, 0.75, 1.5)
    fb, _ = run(b, 0.75, 1.5)
    fc, _ = run(c, 0.75, 1.5)
    np.testing.assert_array_equal(a.truth().pos_ned_m, b.truth().pos_ned_m)
    np.testing.assert_array_equal(fa.imu.accel_frd_m_s2, fb.imu.accel_frd_m_s2)
    assert not np.array_equal(a.truth().pos_ned_m, c.truth().pos_ned_m)


# --------------------------------------------------------------------------- faults


def _spun_up(name="quad_x4", duty=0.5, seed=6):
    plant = MultirotorPlant(load_airframe(name), WorldConfig(seed=seed))
    run(plant, duty, 1.5)                    # on the ground (duty below hover), rotors at speed
    return plant


def test_off_rotor_spins_down():
    plant = _spun_up()
    w0 = plant.truth().actuator_output.copy()
    plant.set_actuator_fault(ActuatorFault(0, ActuatorFaultKind.OFF))
    speeds = []
    for _ in range(10):
        run(plant, 0.5, 0.1)
        speeds.append(plant.truth().actuator_output.copy())
    speeds = np.array(speeds)
    assert np.all(np.diff(speeds[:, 0]) < 0.0)
    assert speeds[-1, 0] < 0.35 * w0[0]
    np.testing.assert_allclose(speeds[-1, 1:], w0[1:], rtol=0.01)
    assert plant.motor_currents_a()[0] == 0.0
    plant.set_actuator_fault(None, 0)
    run(plant, 0.5, 1.5)
    assert plant.truth().actuator_output[0] == pytest.approx(w0[0], rel=0.01)


def test_prop_damage_keeps_speed_but_loses_thrust():
    plant = _spun_up()
    before = plant.truth()
    plant.set_actuator_fault(ActuatorFault(1, ActuatorFaultKind.PROP_DAMAGE, 0.5))
    run(plant, 0.5, 1.0)
    after = plant.truth()
    p = plant.true_params
    assert after.actuator_output[1] == pytest.approx(before.actuator_output[1], rel=1e-3)
    assert plant.motor_currents_a()[1] == pytest.approx(plant.motor_currents_a()[0], rel=0.05)
    k = p.kt_n_s2_rad2[1] * p.thrust_efficiency[1]
    assert after.actuator_thrust_n[1] / (k * after.actuator_output[1] ** 2) == pytest.approx(0.5, rel=1e-12)
    assert after.actuator_thrust_n[1] < 0.53 * before.actuator_thrust_n[1]


def test_stuck_motor_holds_its_duty():
    plant = _spun_up(duty=0.3)
    plant.set_actuator_fault(ActuatorFault(2, ActuatorFaultKind.STUCK, 0.3))
    run(plant, 0.55, 2.0)
    tr = plant.truth()
    p = plant.true_params
    v = tr.battery_voltage_v
    assert tr.actuator_output[2] == pytest.approx(p.steady_speed(2, 0.3, v), rel=0.01)
    assert tr.actuator_output[0] == pytest.approx(p.steady_speed(0, 0.55, v), rel=0.01)
    plant.set_actuator_fault(None, 2)
    run(plant, 0.55, 1.5)
    assert plant.truth().actuator_output[2] == pytest.approx(p.steady_speed(2, 0.55, plant.truth().battery_voltage_v), rel=0.01)


def test_effectiveness_loss_slows_the_rotor_and_validates_values():
    plant = _spun_up()
    w0 = plant.truth().actuator_output.copy()
    plant.set_actuator_fault(ActuatorFault(3, ActuatorFaultKind.EFFECTIVENESS, 0.5))
    run(plant, 0.5, 1.5)
    w1 = plant.truth().actuator_output
    assert w1[3] < 0.95 * w0[3]
    assert w1[0] == pytest.approx(w0[0], rel=0.01)
    with pytest.raises(ValueError):
        plant.set_actuator_fault(ActuatorFault(0, ActuatorFaultKind.EFFECTIVENESS, 1.5))
    with pytest.raises(ValueError):
        plant.set_actuator_fault(ActuatorFault(9, ActuatorFaultKind.OFF))


# --------------------------------------------------------------------------- wind


def test_wind_gust_shape_and_pure_function_of_time():
    cfg = WindConfig(steady_ned_m_s=(2.0, 0.0, 0.0), gust_start_s=1.0, gust_duration_s=2.0,
                     gust_peak_ned_m_s=(0.0, 4.0, -1.0), turbulence_std_m_s=0.5,
                     turbulence_length_m=10.0)
    a = WindField(cfg, 5)
    b = WindField(cfg, 5)
    times = np.linspace(0.0, 30.0, 301)
    va = [a.velocity_ned(t) for t in times]
    vb = [b.velocity_ned(t) for t in times[::-1]][::-1]          # queried in reverse order
    np.testing.assert_array_equal(va, vb)
    calm = WindField(dataclasses.replace(cfg, turbulence_std_m_s=0.0), 5)
    assert calm.velocity_ned(2.0) == pytest.approx((2.0, 4.0, -1.0))
    assert calm.velocity_ned(1.0) == pytest.approx((2.0, 0.0, 0.0))
    assert calm.velocity_ned(1.5) == pytest.approx((2.0, 2.0, -0.5))
    assert calm.velocity_ned(3.5) == pytest.approx((2.0, 0.0, 0.0))


def test_turbulence_std_and_correlation():
    cfg = WindConfig(steady_ned_m_s=(5.0, 0.0, 0.0), turbulence_std_m_s=1.5, turbulence_length_m=2.5)
    wf = WindField(cfg, 9)                       # tau = L / V = 0.5 s
    t = np.arange(0.0, 600.0, 0.05)
    v = np.array([wf.velocity_ned(x) for x in t]) - np.array(cfg.steady_ned_m_s)
    assert np.std(v, axis=0) == pytest.approx([1.5, 1.5, 1.5], rel=0.1)
    lag = 10                                     # 0.5 s
    r = np.mean([np.corrcoef(v[:-lag, k], v[lag:, k])[0, 1] for k in range(3)])
    assert r == pytest.approx(math.exp(-1.0), abs=0.06)


def test_steady_wind_pushes_a_hovering_vehicle_downwind():
    af = load_airframe("quad_x4")
    world = WorldConfig(seed=8, wind=WindConfig(steady_ned_m_s=(0.0, 6.0, 0.0)))
    probe = MultirotorPlant(af, world, initial_pos_ned_m=(0, 0, -20))
    duty, w, _ = hover_solution(probe)
    plant = MultirotorPlant(af, world, initial_pos_ned_m=(0, 0, -20), initial_rotor_speed_rad_s=w)
    run(plant, duty, 0.5)
    tr = plant.truth()
    assert tr.vel_ned_m_s[1] > 0.3
    np.testing.assert_allclose(tr.wind_ned_m_s, (0.0, 6.0, 0.0))


# --------------------------------------------------------------------------- benchmark


@pytest.mark.benchmark
def test_benchmark_octo_plant_step_time():
    """Prints the plant step time per 4 ms tick (2 RK4 substeps + all sensors); not an assert."""
    af = load_airframe("octo_x8_coax")
    probe = MultirotorPlant(af, WorldConfig(seed=1), initial_pos_ned_m=(0, 0, -30))
    duty, w, _ = hover_solution(probe)
    plant = MultirotorPlant(af, WorldConfig(seed=1), initial_pos_ned_m=(0, 0, -30),
                            initial_rotor_speed_rad_s=w)
    cmd = ActuatorCommand(0, duty)
    t = 0
    times = []
    for _ in range(2500):
        t += TICK_US
        t0 = time.perf_counter_ns()
        plant.step(cmd, t)
        times.append(time.perf_counter_ns() - t0)
    times = np.array(times[100:]) / 1e3
    print(f"\noctocopter plant.step per 4 ms tick: median {np.median(times):.1f} us, "
          f"p90 {np.percentile(times, 90):.1f} us, p99 {np.percentile(times, 99):.1f} us")
    assert plant.truth().pos_ned_m[2] < -25.0
    roll, pitch, yaw = quat_to_euler(*plant.truth().q_frd_to_ned)
    # open loop at a fixed duty: the pack's RC branch sags the bus ~0.1 V over the 10 s, and
    # the perturbed rotors' thrusts drift apart a little (0.021 rad; 0.0075 with R_d = 0)
    assert abs(roll) < 0.03 and abs(pitch) < 0.03


@pytest.mark.parametrize("limit_a", [10.0, 20.0])
def test_esc_current_limit_bounds_the_spin_up_current(limit_a):
    """A full-duty step from rest: each ESC keeps its phase current below its limit (the
    battery-side current d * i <= i_max), where an unlimited drive would draw far more."""
    base = load_airframe("octo_x8_coax")
    world = WorldConfig(seed=5)

    def peak_phase_current(limit):
        af = dataclasses.replace(base, motor=dataclasses.replace(base.motor, esc_current_limit_a=limit))
        plant = MultirotorPlant(af, world)
        t_us, peak = 0, 0.0
        for _ in range(100):
            t_us += 4000
            plant.step(ActuatorCommand(t_us, np.full(8, 1.0)), t_us)
            for d, i_batt in zip(plant._duty, plant.motor_currents_a()):
                if d > 0:
                    peak = max(peak, i_batt / d)
        return peak

    limited = peak_phase_current(limit_a)
    unlimited = peak_phase_current(500.0)
    assert limited <= limit_a * 1.05, limited
    assert unlimited > 2 * limit_a, unlimited


# ---------------------------------------------------------------- one plant interface, five plants
PAPER_PLANTS = {"uuv_npsteering": "vehicles.uuv:UUVSteeringPlant",
                "rlv_attitude": "vehicles.rlv:RLVAttitudePlant",
                "trms": "vehicles.trms:TrmsPlant",
                "transport_longitudinal": "vehicles.longitudinal:LongitudinalPlant"}


def _paper_plant(name: str):  # noqa: ANN202
    import importlib

    from ftcstack.config import load_plant_table
    mod, cls = PAPER_PLANTS[name].split(":")
    return getattr(importlib.import_module(mod), cls)(load_plant_table(name), seed=0)


@pytest.mark.parametrize("name", sorted(PAPER_PLANTS))
def test_the_papers_plants_implement_the_plant_interface(name: str) -> None:
    """step(PlantCommand) -> PlantSample, truth() a dict, actuators declared, an ActuatorFault
    and a FaultSpec on target 'actuator' land in the plant's own fault model and clear again."""
    from ftcstack.topics import PlantCommand, PlantSample
    from vehicles.base import Plant
    from vehicles.faults import FaultKind, FaultSpec, FaultTarget
    plant = _paper_plant(name)
    assert isinstance(plant, Plant) and FaultTarget.ACTUATOR in plant.fault_targets
    n = len(plant.actuators)
    assert n == plant.n_u and all(a.command_min < a.command_max for a in plant.actuators)
    tick_us = 10_000
    obs = plant.step(PlantCommand(0, np.zeros(n)), tick_us)
    assert isinstance(obs, PlantSample) and isinstance(plant.truth(), dict)
    healthy = dict(plant.truth())
    plant.inject_actuator_fault(ActuatorFault(0, ActuatorFaultKind.EFFECTIVENESS, 0.4))
    plant.apply_fault(FaultSpec(FaultTarget.ACTUATOR, FaultKind.OFF, instance=n))
    with pytest.raises(ValueError):
        plant.inject_actuator_fault(ActuatorFault(0, ActuatorFaultKind.PROP_DAMAGE, 0.5))
    with pytest.raises(ValueError):
        plant.apply_fault(FaultSpec(FaultTarget.MOTOR, FaultKind.OFF, instance=1))
    with pytest.raises(ValueError):
        plant.apply_fault(FaultSpec(FaultTarget.ACTUATOR, FaultKind.OFF, instance=n + 1))
    faulty = _fault_state(plant)
    plant.clear_fault(FaultTarget.ACTUATOR, n)
    plant.clear_actuator_fault(0)
    assert _fault_state(plant) != faulty
    plant.apply_fault(FaultSpec(FaultTarget.ACTUATOR, FaultKind.STUCK))      # at its position
    plant.clear_fault(FaultTarget.ACTUATOR, 0)
    assert healthy.keys() == plant.truth().keys()


def _fault_state(plant) -> str:  # noqa: ANN001
    """A plant's fault model as text (each plant keeps its own fields)."""
    fields = ("_faults", "eff", "off", "locked", "eff_a", "lock_rad")
    return repr([getattr(plant, f, None) for f in fields])


def test_the_multirotor_takes_the_generic_actuator_fault_calls() -> None:
    plant = MultirotorPlant(load_airframe("quad_x4"), WorldConfig(seed=0, exact_plant=True))
    plant.inject_actuator_fault(ActuatorFault(1, ActuatorFaultKind.OFF))
    plant.inject_actuator_fault(ActuatorFault(2, ActuatorFaultKind.EFFECTIVENESS, 0.5))
    assert plant.truth().thrust_effectiveness.tolist() == [1.0, 0.0, 0.5, 1.0]
    plant.clear_actuator_fault(1)
    assert plant.truth().thrust_effectiveness.tolist() == [1.0, 1.0, 0.5, 1.0]
    plant.clear_actuator_fault()
    assert plant.faults == {}


def test_a_papers_plant_takes_the_fault_schedule_of_the_sitl_vehicle() -> None:
    """The same schedule as the multirotor: --fault text on target actuator, start and clear
    as log events, refused targets and instances."""
    from ftcstack.harness.plant_sitl import PLANT_VEHICLES, PlantSitlVehicle
    from vehicles.faults import parse_fault
    v = PlantSitlVehicle(PLANT_VEHICLES["uuv_npsteering"])
    v.inject(parse_fault("actuator:2:effectiveness=0.25@0.5+1"))
    while v.t_s < 0.8:
        v.tick()
    assert v.plant.eff_a.tolist() == [1.0, 0.25] and len(v.active_faults()) == 1
    while v.t_s < 2.0:
        v.tick()
    assert v.plant.eff_a.tolist() == [1.0, 1.0] and not v.active_faults()
    texts = [t for _, t in v.log.events]
    assert texts == ["fault injected: actuator 2 effectiveness 0.25",
                     "fault cleared: actuator 2 effectiveness 0.25"]
    for bad in ("motor:1:off", "gyro:stuck", "actuator:3:off"):
        with pytest.raises(ValueError):
            v.inject(parse_fault(bad))
