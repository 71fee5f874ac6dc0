"""Sensor FDD (ftcstack/fdd/sensors.py): detect, isolate, exclude or compensate sensor faults.

Unit level on made-up SensorFrames (white noise at the data-sheet figures), then closed-loop
lockstep flights with faults injected on the world side (``SitlVehicle.inject``). Acceptance:
a 0.05 rad/s gyro bias step (one axis and all axes) in hover is isolated to "gyro"
and nothing else, the EKF's bias re-converges and the vehicle keeps flying; GPS loss is isolated
within ~1 s of the last fix, the commander warns, holds altitude and heading, lands on timeout,
and resumes position control when GPS returns first; baro stuck and mag off are isolated and
excluded from fusion; no false isolation in a turbulent flight. Truth is read only here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftcstack.config import load_airframe
from ftcstack.estimation import AttitudePositionEkf
from ftcstack.fdd.sensors import ImuStepMonitor, SensorFdd
from ftcstack.params import ParamStore
from ftcstack.harness.sitl import ScriptedPilot, SitlVehicle, square_mission
from ftcstack.topics import (BaroSample, GpsSample, ImuSample, LandedState, MagSample, NavState,
                             SensorFrame, StateEstimate)
from vehicles.base import WindConfig, WorldConfig
from vehicles.faults import FaultSpec

AIRFRAME = load_airframe("octo_x8_coax")
IMU = AIRFRAME.sensors.imu
TICK_US = int(round(1e6 / IMU.rate_hz))
SIG_G = IMU.gyro_noise_rad_s_sqrt_hz * math.sqrt(IMU.rate_hz)
SIG_A = IMU.accel_noise_m_s2_sqrt_hz * math.sqrt(IMU.rate_hz)


# ----------------------------------------------------------------------------- unit level
def _hover_estimate(t_us: int) -> StateEstimate:
    z3 = np.zeros(3)
    return StateEstimate(t_us, np.array([1.0, 0, 0, 0]), z3, np.array([0.0, 0.0, -10.0]), z3, z3,
                         z3, z3, z3, z3, z3, z3, True)


def _frames(seconds: float, seed: int = 0, gyro_step=None, t_step_s: float = 1e9,
            gps_until_s: float = 1e9, baro_stuck_from_s: float = 1e9, mag_until_s: float = 1e9,
            noise_x_from_s: float = 1e9, noise_x: float = 1.0):
    """Hover-like frames: a slow 0.3 Hz rate oscillation (a moving vehicle, not a constant)
    plus white noise; optional gyro bias step, GPS loss, stuck baro, mag off, gyro noise burst."""
    rng = np.random.default_rng(seed)
    step = np.zeros(3) if gyro_step is None else np.asarray(gyro_step, float)
    n = int(seconds * 1e6 / TICK_US)
    for k in range(1, n + 1):
        t_us = k * TICK_US
        t = t_us * 1e-6
        motion = 0.05 * np.sin(2 * math.pi * 0.3 * t + np.array([0.0, 1.0, 2.0]))
        sg = SIG_G * (noise_x if t >= noise_x_from_s else 1.0)
        gyro = motion + sg * rng.standard_normal(3) + (step if t >= t_step_s else 0.0)
        accel = np.array([0.0, 0.0, -9.80665]) + SIG_A * rng.standard_normal(3)
        imu = ImuSample(t_us, TICK_US * 1e-6, gyro, accel)
        baro = mag = gps = None
        if k % 5 == 0:
            p = 101325.0 - 120.0 if t >= baro_stuck_from_s else 101325.0 - 120.0 + rng.normal(0, 1.2)
            baro = BaroSample(t_us, p, 15.0)
            if t < mag_until_s:
                mag = MagSample(t_us, np.array([0.21, 0.01, 0.43]) + 0.003 * rng.standard_normal(3))
        if k % 25 == 0 and t < gps_until_s:
            gps = GpsSample(t_us, 47.4, 8.5, 500.0, np.zeros(3), 1.3, 2.0, 0.05, 3, 16, 0.1)
        yield t_us, SensorFrame(t_us, imu, baro, gps, mag)


def _run_unit(frames, fdd: SensorFdd | None = None):
    fdd = fdd or SensorFdd.from_airframe(AIRFRAME, ParamStore())
    first: dict[str, float] = {}
    for t_us, frame in frames:
        diag = fdd.step(t_us, frame, _hover_estimate(t_us), None, True)
        for s in diag.isolated:
            first.setdefault(s, t_us * 1e-6)
    return fdd, first


def test_unit_gyro_step_found_within_window_and_sized() -> None:
    fdd, first = _run_unit(_frames(6.0, gyro_step=(0.05, 0.0, -0.04), t_step_s=4.0))
    delay_s = first["gyro"] - 4.0
    n = fdd.imu.n
    assert 0.0 < delay_s <= (n + 2) * TICK_US * 1e-6, delay_s            # 68 ms at 250 Hz
    assert set(first) == {"gyro"}, first
    d = fdd.last_step["gyro"]
    sigma_d = SIG_G * float(np.linalg.norm(fdd.imu.basis[:, 0]))      # std of one jump estimate
    assert np.allclose(d, [0.05, 0.0, -0.04], atol=3.0 * sigma_d), (d, sigma_d)
    assert any(e.startswith("gyro: bias step 0.0") for e in fdd.events), fdd.events  # no EKF here


def test_unit_no_false_alarm_on_noise_and_motion() -> None:
    fdd, first = _run_unit(_frames(40.0, seed=3))
    assert first == {}, first
    assert fdd.events == []


def test_unit_gps_loss_baro_stuck_mag_off_noise_burst() -> None:
    fdd, first = _run_unit(_frames(8.0, gps_until_s=2.0, baro_stuck_from_s=3.0, mag_until_s=4.0,
                                   noise_x_from_s=5.0, noise_x=10.0))
    # GPS at 10 Hz: last fix at 1.9 s, FD_GPS_TOUT 0.5 s
    assert 1.9 + 0.5 <= first["gps"] <= 1.9 + 0.6, first
    # FD_STUCK_N = 5 identical 50 Hz samples (4 repeats after the first stuck one) + set time
    assert 3.0 < first["baro"] <= 3.0 + 5 * 0.02 + 0.05 + 0.01, first
    assert 3.98 + 0.3 <= first["mag"] <= 3.98 + 0.31, first          # last mag sample 3.98 s
    assert 5.0 < first["gyro"] <= 5.6, first                              # noise x10
    assert "accel" not in first
    assert fdd.last.isolated == ("gyro", "gps", "baro", "mag"), fdd.last
    assert fdd.last.gps_lost


def test_unit_bad_construction_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="half-window"):
        ImuStepMonitor(2, np.full(6, 0.01), 0.004)
    ekf = AttitudePositionEkf.from_config(AIRFRAME)
    with pytest.raises(ValueError, match="unknown sensor"):
        ekf.exclude("lidar")
    with pytest.raises(ValueError, match="std"):
        ekf.reset_bias("gyro", None, 0.0)
    with pytest.raises(ValueError, match="3 finite"):
        ekf.reset_bias("accel", np.array([np.nan, 0.0, 0.0]), 0.01)


def test_ekf_reset_bias_reopens_covariance() -> None:
    ekf = AttitudePositionEkf.from_config(AIRFRAME)
    before = ekf.covariance
    ekf.reset_bias("gyro", np.array([0.01, -0.02, 0.03]), 0.02, att_std_rad=0.05)
    p = ekf.covariance
    assert np.allclose(np.diag(p)[9:12], 0.02 ** 2)
    assert np.all(p[9:12, :9] == 0.0) and np.all(p[9:12, 12:] == 0.0)
    assert np.all(np.diag(p)[0:3] >= 0.05 ** 2 - 1e-12) and not np.allclose(p, before)
    est = ekf.step(TICK_US, next(_frames(0.01))[1])
    assert est is not None and ekf.bias_resets == 1


# ----------------------------------------------------------------------------- closed loop
def _hover(seed: int, faults: list[FaultSpec], seconds: float, params: ParamStore | None = None,
           airframe: str = "octo_x8_coax", on_tick=None):
    """Takeoff to 10 m at ~2 s and hold; faults injected on the world side; per-tick records."""
    sim = SitlVehicle(load_airframe(airframe), WorldConfig(seed=seed), params=params)
    for f in faults:
        sim.inject(f)
    cmd = sim.autopilot.commander
    rec: list[tuple] = []
    state = {"armed": False}

    def tick(s: SitlVehicle) -> None:
        ap = s.autopilot
        if not state["armed"] and ap.status.prearm_ok and s.t_s > 1.0:
            assert cmd.arm()[0] and cmd.takeoff(10.0)[0]
            state["armed"] = True
        tr = s.plant.truth()
        est = ap.estimate
        rec.append((s.t_s, ap.fault_report.isolated_sensors, tr.pos_ned_m.copy(),
                    tr.q_frd_to_ned.copy(), est.q_frd_to_ned.copy(), est.gyro_bias_rad_s.copy()))
        if on_tick is not None:
            on_tick(s)

    sim.run(lambda s: False, seconds, on_tick=tick)
    return sim, rec


def _angle_deg(qa: np.ndarray, qb: np.ndarray) -> float:
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(np.dot(qa, qb))))))


def _tilt_deg(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


@pytest.mark.parametrize("bias", [(0.05, 0.0, 0.0), (0.05, 0.05, 0.05)], ids=["x", "xyz"])
def test_gyro_bias_step_in_hover_isolated_and_compensated(bias) -> None:
    t_f = 15.0
    sim, rec = _hover(4, [FaultSpec("gyro", "bias_step", vector=bias, start_s=t_f)], 27.0)
    first = next(r[0] for r in rec if "gyro" in r[1])
    delay_s = first - t_f
    print(f"gyro bias step {bias}: isolated after {delay_s * 1e3:.0f} ms")
    assert 0.0 < delay_s < 0.1, delay_s
    assert {s for r in rec for s in r[1]} == {"gyro"}                 # never accel, mag, ...
    # the estimator compensates: its bias re-converges to the true one (truth: imu bias + step)
    true_bias = np.asarray(sim.plant.imu.gyro_bias_rad_s) + np.asarray(bias)
    bias_err = np.abs(rec[-1][5] - true_bias)
    assert np.all(bias_err < 0.003), bias_err
    after = [r for r in rec if r[0] > t_f]
    att_err = max(_angle_deg(r[3], r[4]) for r in after)
    tilt = max(_tilt_deg(r[3]) for r in after)
    p0 = next(r[2] for r in rec if r[0] >= t_f)
    drift = max(float(np.linalg.norm(r[2][:2] - p0[:2])) for r in after)
    alt_dev = max(abs(float(r[2][2] + 10.0)) for r in after)
    print(f"  max attitude error {att_err:.2f} deg, tilt {tilt:.2f} deg, drift {drift:.2f} m, "
          f"alt {alt_dev:.2f} m")
    assert att_err < 3.5 and tilt < 4.0 and drift < 1.0 and alt_dev < 0.3
    assert any("gyro: fault detected" in e for _, e in sim.log.events)


def test_gps_loss_holds_altitude_warns_lands_and_resumes_if_back() -> None:
    params = ParamStore()
    params.set("COM_POS_LOSS_T", 12.0)
    faults = [FaultSpec("gps", "loss", start_s=14.0, duration_s=5.0),   # back before timeout
              FaultSpec("gps", "loss", start_s=26.0)]                   # for good: land
    modes: list[tuple[float, NavState, bool]] = []
    sim, rec = _hover(5, faults, 60.0, params=params,
                      on_tick=lambda s: modes.append((s.t_s, s.autopilot.commander.nav_state,
                                                      s.autopilot.commander.position_lost)))
    events = [(t, e) for t, e in sim.log.events]
    lost = [t for t, e in events if e.startswith("GPS lost: holding altitude, landing in 12 s")]
    assert len(lost) == 2, events
    # isolated within ~1 s of the last fix (fixes stop at the injection time)
    t_iso = [next(r[0] for r in rec if r[0] > t0 and "gps" in r[1]) for t0 in (14.0, 26.0)]
    assert all(0.0 < t - t0 <= 1.0 for t, t0 in zip(t_iso, (14.0, 26.0))), t_iso
    assert {s for r in rec for s in r[1]} == {"gps"}
    # first loss: position control resumes after GPS is back, no landing
    assert any(e == "GPS regained: position control resumed" and 19.0 < t < 24.0 for t, e in events)
    assert not any(e == "Landing" and t < 26.0 for t, e in events)
    assert any(m == NavState.AUTO_LOITER and not lost_ for t, m, lost_ in modes if 23.0 < t < 26.0)
    # without GPS: altitude held (baro) and little drift while holding
    hold = [r for r in rec if 26.5 < r[0] < 26.0 + 12.0]
    alt_dev = max(abs(float(r[2][2] + 10.0)) for r in hold)
    drift = float(np.linalg.norm(hold[-1][2][:2] - hold[0][2][:2]))
    tilt = max(_tilt_deg(r[3]) for r in hold)
    print(f"GPS loss: isolated {[round(t - t0, 2) for t, t0 in zip(t_iso, (14.0, 26.0))]} s after "
          f"the last fix; alt dev {alt_dev:.2f} m, drift {drift:.2f} m in 11.5 s, tilt {tilt:.1f} deg")
    assert alt_dev < 0.3 and drift < 3.0 and tilt < 5.0
    # lands on the timeout and disarms
    t_land = next(t for t, e in events if e == "GPS lost: landing")
    assert abs(t_land - (t_iso[1] + 12.0)) < 0.1, (t_land, t_iso)
    assert not sim.autopilot.commander.armed
    assert sim.autopilot.commander.landed_state == LandedState.ON_GROUND


def test_baro_stuck_and_mag_off_isolated_and_excluded() -> None:
    faults = [FaultSpec("baro", "stuck", start_s=14.0), FaultSpec("mag", "off", start_s=18.0)]
    sim, rec = _hover(6, faults, 28.0)
    ekf = sim.autopilot.estimator
    t_baro = next(r[0] for r in rec if "baro" in r[1])
    t_mag = next(r[0] for r in rec if "mag" in r[1])
    print(f"baro stuck isolated after {t_baro - 14.0:.3f} s, mag off after {t_mag - 18.0:.3f} s")
    assert 0.0 < t_baro - 14.0 < 0.25 and 0.0 < t_mag - 18.0 < 0.5
    assert {s for r in rec for s in r[1]} == {"baro", "mag"}
    assert ekf.excluded == {"baro", "mag"}
    fused = ekf.baro_fused
    sim.run(lambda s: False, 1.0)
    assert ekf.baro_fused == fused                                   # no longer fused
    # height now from GPS: the vehicle still holds 10 m (truth)
    alt_dev = max(abs(float(r[2][2] + 10.0)) for r in rec if r[0] > 14.0)
    assert alt_dev < 0.6, alt_dev
    assert any(e == "baro: excluded from fusion" for _, e in sim.log.events)


def test_no_false_isolation_in_turbulent_square() -> None:
    wind = WindConfig(steady_ned_m_s=(3.0, 1.0, 0.0), gust_start_s=30.0, gust_duration_s=3.0,
                      gust_peak_ned_m_s=(4.0, -3.0, 1.0), turbulence_std_m_s=1.5)
    sim = SitlVehicle(load_airframe("quad_x4"), WorldConfig(seed=3, wind=wind))
    pilot = ScriptedPilot(10.0, square_mission(10.0, 10.0, 2.0))
    flagged: list[tuple[float, tuple[str, ...]]] = []

    def tick(s: SitlVehicle) -> None:
        pilot(s)
        r = s.autopilot.fault_report
        if r is not None and (r.isolated_sensors or r.sensor_group_fault):
            flagged.append((s.t_s, r.isolated_sensors))

    sim.run(pilot.done, 150.0, on_tick=tick)
    assert pilot.phase == "done", pilot.failure
    assert flagged == [], flagged[:5]
