"""Sensor models, geodesy and the first battery model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ftcstack.config import load_airframe
from ftcstack.topics import ActuatorCommand
from vehicles.base import WorldConfig
from vehicles.geodesy import (WGS84_A_M, WGS84_B_M, LocalFrame, ecef_to_geodetic,
                              geodetic_to_ecef, meridian_radius_m, prime_vertical_radius_m)
from vehicles.multirotor import MultirotorPlant
from vehicles.sensors import (EARTH_FIELD_NED_GAUSS, MAG_DECLINATION_DEG, MAG_INCLINATION_DEG,
                              GaussMarkov3, ImuSensor, isa_altitude_m, isa_pressure_pa,
                              isa_temperature_degc)

TICK_US = 4000
G = 9.80665


def with_sensors(af, **changes):
    """Airframe copy with sensor sub-configs replaced: with_sensors(af, gps={...}, baro={...})."""
    s = af.sensors
    kw = {k: dataclasses.replace(getattr(s, k), **v) if isinstance(v, dict) else v
          for k, v in changes.items()}
    return dataclasses.replace(af, sensors=dataclasses.replace(s, **kw))


def collect(plant, duty, seconds):
    cmd = ActuatorCommand(0, np.full(plant.n_rotors, duty, dtype=float))
    t = plant.time_us
    frames, truths = [], []
    for _ in range(int(round(seconds * 1e6 / TICK_US))):
        t += TICK_US
        frames.append(plant.step(cmd, t))
        truths.append(plant.truth())
    return frames, truths


# --------------------------------------------------------------------------- IMU


def test_imu_at_rest_reads_minus_g_and_noise_matches_density():
    af = load_airframe("quad_x4")
    cfg = af.sensors.imu
    plant = MultirotorPlant(af, WorldConfig(seed=21))
    frames, _ = collect(plant, np.nan, 10.0)
    acc = np.array([f.imu.accel_frd_m_s2 for f in frames])
    gyr = np.array([f.imu.gyro_frd_rad_s for f in frames])
    n = len(frames)
    assert n == 2500 and all(f.imu.dt_s == pytest.approx(0.004) for f in frames)
    sa = cfg.accel_noise_m_s2_sqrt_hz * math.sqrt(cfg.rate_hz)
    sg = cfg.gyro_noise_rad_s_sqrt_hz * math.sqrt(cfg.rate_hz)
    # mean = truth + turn-on bias (the random walk is negligible over 10 s)
    np.testing.assert_array_less(np.abs(acc.mean(axis=0) - [0.0, 0.0, -G]),
                                 4.0 * cfg.accel_bias_init_m_s2 + 5.0 * sa / math.sqrt(n))
    np.testing.assert_array_less(np.abs(gyr.mean(axis=0)), 4.0 * cfg.gyro_bias_init_rad_s + 5.0 * sg / math.sqrt(n))
    np.testing.assert_allclose(acc.mean(axis=0) - [0.0, 0.0, -G], plant.imu.accel_bias_m_s2, atol=5 * sa / math.sqrt(n) + 1e-3)
    np.testing.assert_allclose(acc.std(axis=0), sa, rtol=0.10)
    np.testing.assert_allclose(gyr.std(axis=0), sg, rtol=0.10)


def test_imu_noise_scales_with_rate_and_bias_random_walk_grows_with_time():
    cfg = load_airframe("octo_x8_coax").sensors.imu
    imu = ImuSensor(cfg, np.random.default_rng(1))
    dt = 0.001
    s = np.array([imu.sample(k, dt, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)).gyro_frd_rad_s for k in range(4000)])
    assert s.std(axis=0) == pytest.approx(np.full(3, cfg.gyro_noise_rad_s_sqrt_hz / math.sqrt(dt)), rel=0.1)
    # bias random walk: var(b(T) - b(0)) = rw^2 T; turn-on bias std = bias_init
    quiet = dataclasses.replace(cfg, gyro_noise_rad_s_sqrt_hz=0.0, gyro_bias_rw_rad_s2_sqrt_hz=0.01)
    drifts, init = [], []
    for seed in range(300):
        sensor = ImuSensor(quiet, np.random.default_rng(seed))
        b0 = list(sensor.gyro_bias_rad_s)
        init.extend(b0)
        for k in range(100):
            sensor.sample(k, 0.01, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        drifts.extend(np.array(sensor.gyro_bias_rad_s) - b0)
    assert np.std(drifts) == pytest.approx(0.01 * math.sqrt(1.0), rel=0.1)
    assert np.std(init) == pytest.approx(cfg.gyro_bias_init_rad_s, rel=0.1)


# --------------------------------------------------------------------------- GNSS


def test_gps_rate_delay_and_position_of_the_delayed_epoch():
    af = with_sensors(load_airframe("quad_x4"),
                      gps={"horizontal_std_m": 0.0, "vertical_std_m": 0.0, "white_noise_m": 0.0,
                           "velocity_std_m_s": 0.0})
    cfg = af.sensors.gps
    plant = MultirotorPlant(af, WorldConfig(seed=3), initial_pos_ned_m=(0.0, 0.0, -200.0),
                            initial_vel_ned_m_s=(4.0, -3.0, 0.0))
    frames, truths = collect(plant, np.nan, 3.0)           # falling and drifting: truth moves
    t_truth = np.array([tr.time_s for tr in truths])
    pos = np.array([tr.pos_ned_m for tr in truths])
    vel = np.array([tr.vel_ned_m_s for tr in truths])
    fixes = [f.gps for f in frames if f.gps is not None]
    expected = math.floor((3.0 - cfg.delay_s) * cfg.rate_hz + 1e-9) + 1
    assert len(fixes) == expected
    stamps = np.array([g.timestamp_us for g in fixes]) * 1e-6
    np.testing.assert_allclose(np.diff(stamps), 1.0 / cfg.rate_hz, atol=1e-9)
    for g in fixes[2:]:
        assert cfg.delay_s - 1e-9 <= g.delay_s < cfg.delay_s + TICK_US * 1e-6
        epoch = g.timestamp_us * 1e-6 - g.delay_s
        n, e, d = plant.frame.geodetic_to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m)
        want = [np.interp(epoch, t_truth, pos[:, k]) for k in range(3)]
        np.testing.assert_allclose((n, e, d), want, atol=2e-3)       # fall is curved: interp
        now = pos[np.searchsorted(t_truth, g.timestamp_us * 1e-6)]
        assert np.linalg.norm(np.array((n, e, d)) - now) > 0.3       # it is not the present
        np.testing.assert_allclose(g.vel_ned_m_s, [np.interp(epoch, t_truth, vel[:, k]) for k in range(3)],
                                   atol=1e-9)
        assert g.fix_type == 3 and g.satellites_used >= 10
        assert g.eph_m == 0.0 and g.epv_m == 0.0


def test_gps_with_a_period_that_is_not_a_multiple_of_the_tick():
    af = with_sensors(load_airframe("octo_x8_coax"), gps={"rate_hz": 7.0, "delay_s": 0.05})
    plant = MultirotorPlant(af, WorldConfig(seed=3))
    frames, _ = collect(plant, np.nan, 10.0)
    fixes = [f.gps for f in frames if f.gps is not None]
    assert len(fixes) == math.floor((10.0 - 0.05) * 7.0) + 1
    delays = np.array([g.delay_s for g in fixes])
    assert np.all(delays >= 0.05 - 1e-9) and np.all(delays < 0.05 + TICK_US * 1e-6)
    epochs = np.array([g.timestamp_us * 1e-6 - g.delay_s for g in fixes])
    np.testing.assert_allclose(np.diff(epochs), 1.0 / 7.0, atol=1e-9)
    # other sensors emit when due at their rates
    assert sum(f.baro is not None for f in frames) == pytest.approx(10.0 * af.sensors.baro.rate_hz, abs=1)
    assert sum(f.mag is not None for f in frames) == pytest.approx(10.0 * af.sensors.mag.rate_hz, abs=1)
    assert all(f.esc is not None for f in frames)


def test_gauss_markov_error_is_stationary_and_correlated_like_exp():
    sigma, tau, dt = 1.3, 2.0, 0.1
    gm = GaussMarkov3((sigma, sigma, 2 * sigma), tau, np.random.default_rng(42))
    x = np.array([list(gm.advance(dt)) for _ in range(30000)])
    np.testing.assert_allclose(x.std(axis=0), (sigma, sigma, 2 * sigma), rtol=0.12)
    for lag_s in (0.5, 1.0, 2.0):
        lag = int(round(lag_s / dt))
        r = np.mean([np.corrcoef(x[:-lag, k], x[lag:, k])[0, 1] for k in range(3)])
        assert r == pytest.approx(math.exp(-lag_s / tau), abs=0.06)
    # initial error drawn from the stationary distribution
    x0 = np.array([GaussMarkov3((sigma, sigma, sigma), tau, np.random.default_rng(s)).state
                   for s in range(600)])
    assert x0.std() == pytest.approx(sigma, rel=0.08)


def test_gps_error_of_the_plant_has_the_configured_size():
    af = with_sensors(load_airframe("quad_x4"), gps={"correlation_time_s": 0.1, "rate_hz": 10.0})
    cfg = af.sensors.gps
    errs = []
    for seed in range(3):
        plant = MultirotorPlant(af, WorldConfig(seed=seed))
        frames, _ = collect(plant, np.nan, 20.0)
        for f in frames:
            if f.gps is not None:
                errs.append(plant.frame.geodetic_to_ned(f.gps.lat_deg, f.gps.lon_deg, f.gps.alt_amsl_m))
    errs = np.array(errs)                                   # truth is the origin (at rest)
    h = math.hypot(cfg.horizontal_std_m, cfg.white_noise_m)
    v = math.hypot(cfg.vertical_std_m, cfg.white_noise_m)
    np.testing.assert_allclose(errs.std(axis=0), (h, h, v), rtol=0.2)


# --------------------------------------------------------------------------- barometer, mag


def test_isa_reference_values():
    assert isa_pressure_pa(0.0) == pytest.approx(101325.0)
    assert isa_pressure_pa(1000.0) == pytest.approx(89874.6, abs=1.0)     # ISA table
    assert isa_pressure_pa(5000.0) == pytest.approx(54019.9, abs=2.0)
    assert isa_temperature_degc(1000.0) == pytest.approx(8.5)
    for h in (-100.0, 488.0, 3000.0):
        assert isa_altitude_m(isa_pressure_pa(h)) == pytest.approx(h, abs=1e-6)


def test_baro_altitude_consistent_with_truth():
    exact = with_sensors(load_airframe("hexa_x6"), baro={"noise_pa": 0.0, "bias_pa": 0.0})
    world = WorldConfig(seed=4)
    plant = MultirotorPlant(exact, world, initial_pos_ned_m=(0, 0, -150.0))
    frames, truths = collect(plant, np.nan, 2.0)
    n = 0
    for f, tr in zip(frames, truths):
        if f.baro is not None:
            n += 1
            assert isa_altitude_m(f.baro.pressure_pa) == pytest.approx(
                world.home_alt_amsl_m - tr.pos_ned_m[2], abs=1e-3)
    assert n == pytest.approx(2.0 * exact.sensors.baro.rate_hz, abs=1)
    # the real sensor: constant bias + white noise of the configured size
    af = load_airframe("hexa_x6")
    plant = MultirotorPlant(af, world)
    frames, _ = collect(plant, np.nan, 10.0)
    p = np.array([f.baro.pressure_pa for f in frames if f.baro is not None])
    p_true = isa_pressure_pa(world.home_alt_amsl_m)
    assert p.std() == pytest.approx(af.sensors.baro.noise_pa, rel=0.2)
    assert p.mean() - p_true == pytest.approx(plant.baro.bias_pa, abs=0.5)
    assert abs(plant.baro.bias_pa) < 4.0 * af.sensors.baro.bias_pa
    assert abs(isa_altitude_m(p.mean()) - world.home_alt_amsl_m) < 4.0 * af.sensors.baro.bias_pa / (1.15 * G)


def test_magnetometer_reads_the_rotated_earth_field():
    af = with_sensors(load_airframe("quad_x4"), mag={"noise_gauss": 0.0})
    b = np.array(EARTH_FIELD_NED_GAUSS)
    decl = math.degrees(math.atan2(b[1], b[0]))
    incl = math.degrees(math.atan2(b[2], math.hypot(b[0], b[1])))
    assert decl == pytest.approx(MAG_DECLINATION_DEG, abs=0.01)
    assert incl == pytest.approx(MAG_INCLINATION_DEG, abs=0.01)
    assert 2.5 < decl < 4.5 and 62.5 < incl < 64.5 and 0.47 < np.linalg.norm(b) < 0.49
    for yaw in (0.0, math.pi / 2, -2.0):
        plant = MultirotorPlant(af, WorldConfig(seed=1), initial_yaw_rad=yaw)
        frames, _ = collect(plant, np.nan, 0.1)
        m = next(f.mag for f in frames if f.mag is not None).field_frd_gauss
        c, s = math.cos(yaw), math.sin(yaw)
        expect = (c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2])    # R_z(yaw)^T b
        np.testing.assert_allclose(m, expect, atol=1e-12)
        # compass heading: atan2(-m_y, m_x) = yaw - declination (magnetic vs true north)
        hdg = yaw - math.radians(decl)
        assert math.atan2(-m[1], m[0]) == pytest.approx(math.atan2(math.sin(hdg), math.cos(hdg)), abs=1e-9)


# --------------------------------------------------------------------------- ESC, power module


def test_esc_telemetry_and_power_module():
    af = load_airframe("octo_x8_coax")
    plant = MultirotorPlant(af, WorldConfig(seed=2))
    frames, truths = collect(plant, 0.4, 2.0)
    esc = np.array([f.esc.rotor_speed_rad_s for f in frames[-100:]])
    true_w = np.array([tr.actuator_output for tr in truths[-100:]])
    rel = esc / true_w - 1.0
    assert rel.std() == pytest.approx(0.01, rel=0.2)
    cur = np.array([f.esc.current_a for f in frames[-100:]]).mean(axis=0)
    np.testing.assert_allclose(cur, plant.motor_currents_a(), rtol=0.02)
    batt = [f.battery for f in frames if f.battery is not None]
    assert len(batt) == pytest.approx(2.0 * 100.0, abs=1)
    v = np.array([r.voltage_v for r in batt[-50:]])
    i = np.array([r.current_a for r in batt[-50:]])
    assert v.mean() == pytest.approx(truths[-1].battery_voltage_v, rel=0.02)
    assert i.mean() == pytest.approx(truths[-1].battery_current_a, rel=0.04, abs=0.2)
    assert batt[-1].cell_voltages_v.shape == (af.battery.cells,)
    assert np.all(np.isnan(batt[-1].cell_voltages_v)) and math.isnan(batt[-1].temperature_degc)
    off = dataclasses.replace(af, sensors=dataclasses.replace(af.sensors, esc_telemetry=False))
    frames, _ = collect(MultirotorPlant(off, WorldConfig(seed=2)), 0.4, 0.1)
    assert all(f.esc is None for f in frames)


# --------------------------------------------------------------------------- battery


# (the pack model itself: tests/test_battery_model.py)


# --------------------------------------------------------------------------- geodesy


def test_geodesy_round_trip_and_local_scale():
    lat0, lon0, alt0 = 47.397742, 8.545594, 488.0
    frame = LocalFrame(lat0, lon0, alt0)
    for n, e, d in ((1000.0, 0.0, 0.0), (0.0, 1000.0, -50.0), (-707.1, 707.1, -120.0),
                    (2500.0, -3000.0, 10.0), (0.0, 0.0, 0.0)):
        lat, lon, alt = frame.ned_to_geodetic(n, e, d)
        assert alt == pytest.approx(alt0 - d, abs=1e-9)
        back = frame.geodetic_to_ned(lat, lon, alt)
        assert np.linalg.norm(np.subtract(back, (n, e, d))) < 1e-3
    # scale against the radii of curvature of WGS-84 (cm-level over 1 km)
    phi = math.radians(lat0)
    lat, lon, _ = frame.ned_to_geodetic(1000.0, 0.0, 0.0)
    assert math.radians(lat - lat0) * (meridian_radius_m(phi) + alt0) == pytest.approx(1000.0, abs=0.01)
    lat, lon, _ = frame.ned_to_geodetic(0.0, 1000.0, 0.0)
    assert math.radians(lon - lon0) * (prime_vertical_radius_m(phi) + alt0) * math.cos(phi) == pytest.approx(1000.0, abs=0.01)
    # ECEF reference points
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0, 0.0), (WGS84_A_M, 0.0, 0.0), atol=1e-6)
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0, 0.0), (0.0, 0.0, WGS84_B_M), atol=1e-6)
    for lla in ((lat0, lon0, alt0), (-33.9, 151.2, 10.0), (78.2, -15.6, 2000.0)):
        back = ecef_to_geodetic(*geodetic_to_ecef(*lla))
        assert back[0] == pytest.approx(lla[0], abs=1e-10)
        assert back[1] == pytest.approx(lla[1], abs=1e-10)
        assert back[2] == pytest.approx(lla[2], abs=1e-6)
