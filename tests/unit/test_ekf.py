"""Tests of the estimator (ftcstack.estimation) against an independent kinematic truth.

The truth generator below is self-contained (the stack never imports vehicles/): a smooth
takeoff / 10 m square / landing trajectory with a multirotor's attitude (body z along the
specific force), from which IMU (250 Hz), GPS (10 Hz, 0.1 s delay, Gauss-Markov error), baro
(50 Hz, ISA) and magnetometer (50 Hz, Zurich field) samples are made with the noise figures of
configs/vehicles/octo_x8_coax.yaml. Lat/lon come from an exact WGS-84 conversion (not the
estimator's spherical projection), so the estimator's geodesy is tested too.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ftcstack.config import load_airframe
from ftcstack.estimation import AttitudePositionEkf, LocalFrame, MapProjection
from ftcstack.estimation.geo import EARTH_RADIUS_M
from ftcstack.frames import isa_altitude_m, isa_pressure_pa
from ftcstack.topics import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame

AIRFRAME = load_airframe("octo_x8_coax")
SENS = AIRFRAME.sensors
G = 9.80665
HOME = (47.397742, 8.545594, 488.0)          # PX4 SITL home, Zurich
DECL_DEG, INCL_DEG, FIELD_GAUSS = 3.0, 63.5, 0.48
IMU_HZ = SENS.imu.rate_hz
DT = 1.0 / IMU_HZ
DT_US = int(round(DT * 1e6))
T_END = 60.0

# --------------------------------------------------------------------------- truth


def _min_jerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic rest-to-rest profile and its first two derivatives in s."""
    s = np.clip(s, 0.0, 1.0)
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4,
            60 * s - 180 * s**2 + 120 * s**3)


def _segments() -> list[tuple[float, float, tuple[float, float, float], float]]:
    """(start s, duration s, displacement NED m, yaw change rad): ground 3 s, takeoff to 10 m,
    a 10 m square (peak 2 m/s, turning 90 deg per leg), land, ground."""
    leg = 1.875 * 10.0 / 2.0            # min-jerk peak speed = 1.875 * mean speed
    segs = [(3.0, 7.0, (0.0, 0.0, -10.0), 0.0)]
    t = 11.0
    for d in ((10.0, 0, 0), (0, 10.0, 0), (-10.0, 0, 0), (0, -10.0, 0)):
        segs.append((t, leg, d, math.pi / 2))
        t += leg
    segs.append((t + 1.0, 7.0, (0.0, 0.0, 10.0), 0.0))
    assert t + 8.0 < T_END
    return segs


@dataclass(frozen=True)
class Truth:
    t: np.ndarray          # (N,) s
    pos: np.ndarray        # (N, 3) NED m, origin = start point
    vel: np.ndarray        # (N, 3)
    rot: Rotation          # (N,) FRD -> NED
    gyro: np.ndarray       # (N, 3) mean body rate over (t[k-1], t[k]], row 0 unused
    accel: np.ndarray      # (N, 3) mean specific force FRD over the same interval


@functools.lru_cache(maxsize=2)
def truth(yaw0_deg: float = 30.0) -> Truth:
    n = int(round(T_END * IMU_HZ)) + 1
    t = np.arange(n) * DT
    pos = np.zeros((n, 3))
    vel = np.zeros((n, 3))
    acc = np.zeros((n, 3))
    yaw = np.full(n, math.radians(yaw0_deg))
    for t0, dur, d, dyaw in _segments():
        s0, s1, s2 = _min_jerk((t - t0) / dur)
        inside = (t > t0) & (t < t0 + dur)
        s1 = s1 * inside
        s2 = s2 * inside
        d = np.asarray(d)
        pos += s0[:, None] * d
        vel += (s1 / dur)[:, None] * d
        acc += (s2 / dur**2)[:, None] * d
        yaw += s0 * dyaw
    f_ned = acc - np.array([0.0, 0.0, G])
    zb = -f_ned / np.linalg.norm(f_ned, axis=1)[:, None]
    xc = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(n)], axis=1)
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb, axis=1)[:, None]
    xb = np.cross(yb, zb)
    rot = Rotation.from_matrix(np.stack([xb, yb, zb], axis=2))
    gyro = np.zeros((n, 3))
    accel = np.zeros((n, 3))
    rv = (rot[:-1].inv() * rot[1:]).as_rotvec()              # body increments
    gyro[1:] = rv / DT
    mid = rot[:-1] * Rotation.from_rotvec(0.5 * rv)
    accel[1:] = mid.inv().apply(np.diff(vel, axis=0) / DT - np.array([0.0, 0.0, G]))
    accel[0] = rot[0].inv().apply(-np.array([0.0, 0.0, G]))
    return Truth(t=t, pos=pos, vel=vel, rot=rot, gyro=gyro, accel=accel)


# WGS-84 (exact, independent of the estimator's spherical projection)
_A, _E2 = 6378137.0, 6.69437999014e-3


def _geodetic_to_ecef(lat: float, lon: float, h: float) -> np.ndarray:
    la, lo = math.radians(lat), math.radians(lon)
    nn = _A / math.sqrt(1 - _E2 * math.sin(la) ** 2)
    return np.array([(nn + h) * math.cos(la) * math.cos(lo), (nn + h) * math.cos(la) * math.sin(lo),
                     (nn * (1 - _E2) + h) * math.sin(la)])


def _ned_to_geodetic(ned: np.ndarray) -> np.ndarray:
    """(M, 3) NED about HOME -> (M, 3) lat, lon, alt (WGS-84 ellipsoid height as AMSL)."""
    la, lo = math.radians(HOME[0]), math.radians(HOME[1])
    r = np.array([[-math.sin(la) * math.cos(lo), -math.sin(lo), -math.cos(la) * math.cos(lo)],
                  [-math.sin(la) * math.sin(lo), math.cos(lo), -math.cos(la) * math.sin(lo)],
                  [math.cos(la), 0.0, -math.sin(la)]])
    ecef = _geodetic_to_ecef(*HOME) + ned @ r.T
    x, y, z = ecef.T
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1 - _E2))
    for _ in range(6):
        nn = _A / np.sqrt(1 - _E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - nn
        lat = np.arctan2(z, p * (1 - _E2 * nn / (nn + h)))
    return np.stack([np.degrees(lat), np.degrees(np.arctan2(y, x)), h], axis=1)


def _isa_pressure(h: np.ndarray) -> np.ndarray:
    return 101325.0 * (1.0 - 2.25577e-5 * h) ** 5.25588


@dataclass(frozen=True)
class Flight:
    truth: Truth
    frames: list[SensorFrame]
    gyro_bias: np.ndarray      # (N, 3) true gyro bias
    accel_bias: np.ndarray


def make_flight(seed: int, gyro_bias0: tuple[float, float, float] | None = None,
                gps_outlier_at_s: float | None = None, gps_jump_from_s: float | None = None,
                declared_gps_delay_s: float | None = None,
                gps_off_from_s: float | None = None) -> Flight:
    """Sensor frames from the truth with the airframe's data-sheet noise (seeded)."""
    tr = truth()
    rng = np.random.default_rng(seed)
    n = len(tr.t)
    imu, baro, gps, mag = SENS.imu, SENS.baro, SENS.gps, SENS.mag
    # IMU: turn-on bias + random walk + white noise (density / sqrt(dt))
    bg0 = (np.asarray(gyro_bias0) if gyro_bias0 is not None
           else rng.normal(0, imu.gyro_bias_init_rad_s, 3))
    ba0 = rng.normal(0, imu.accel_bias_init_m_s2, 3)
    bg = bg0 + np.cumsum(rng.normal(0, imu.gyro_bias_rw_rad_s2_sqrt_hz * math.sqrt(DT), (n, 3)), 0)
    ba = ba0 + np.cumsum(rng.normal(0, imu.accel_bias_rw_m_s3_sqrt_hz * math.sqrt(DT), (n, 3)), 0)
    gyro = tr.gyro + bg + rng.normal(0, imu.gyro_noise_rad_s_sqrt_hz / math.sqrt(DT), (n, 3))
    accel = tr.accel + ba + rng.normal(0, imu.accel_noise_m_s2_sqrt_hz / math.sqrt(DT), (n, 3))
    # GPS: 10 Hz, the fix describes the vehicle delay_s earlier; first-order Gauss-Markov error
    g_every = int(round(IMU_HZ / gps.rate_hz))
    g_lag = int(round(gps.delay_s * IMU_HZ))
    g_idx = np.arange(g_every, n, g_every)
    src = np.maximum(g_idx - g_lag, 0)
    phi = math.exp(-(g_every * DT) / gps.correlation_time_s)
    sig = np.array([gps.horizontal_std_m, gps.horizontal_std_m, gps.vertical_std_m])
    gm = np.zeros((len(g_idx), 3))
    gm[0] = rng.normal(0, sig)
    for i in range(1, len(g_idx)):
        gm[i] = phi * gm[i - 1] + sig * math.sqrt(1 - phi * phi) * rng.normal(size=3)
    g_ned = tr.pos[src] + gm + rng.normal(0, gps.white_noise_m, (len(g_idx), 3))
    if gps_outlier_at_s is not None:
        g_ned[np.argmin(np.abs(tr.t[g_idx] - gps_outlier_at_s)), 0] += 50.0
    if gps_jump_from_s is not None:
        g_ned[tr.t[g_idx] >= gps_jump_from_s, 0] += 50.0
    g_lla = _ned_to_geodetic(g_ned)
    g_vel = tr.vel[src] + rng.normal(0, gps.velocity_std_m_s, (len(g_idx), 3))
    delay = gps.delay_s if declared_gps_delay_s is None else declared_gps_delay_s
    # baro: ISA pressure + constant bias + white noise, 50 Hz
    b_every = int(round(IMU_HZ / baro.rate_hz))
    b_bias = rng.normal(0, baro.bias_pa)
    alt = HOME[2] - tr.pos[:, 2]
    pres = _isa_pressure(alt) + b_bias + rng.normal(0, baro.noise_pa, n)
    # mag: Earth field at Zurich in body axes + noise, 50 Hz
    m_every = int(round(IMU_HZ / mag.rate_hz))
    dec, inc = math.radians(DECL_DEG), math.radians(INCL_DEG)
    m_ned = FIELD_GAUSS * np.array([math.cos(inc) * math.cos(dec), math.cos(inc) * math.sin(dec),
                                    math.sin(inc)])
    m_body = tr.rot.inv().apply(m_ned) + rng.normal(0, mag.noise_gauss, (n, 3))

    gps_at = {int(k): i for i, k in enumerate(g_idx)}
    frames = []
    for k in range(1, n):
        t_us = k * DT_US
        i_s = ImuSample(t_us, DT, gyro[k].copy(), accel[k].copy())
        b_s = (BaroSample(t_us, float(pres[k]), 15.0 - 0.0065 * float(alt[k]))
               if k % b_every == 0 else None)
        m_s = MagSample(t_us, m_body[k].copy()) if k % m_every == 2 else None
        g_s = None
        if k in gps_at and (gps_off_from_s is None or tr.t[k] < gps_off_from_s):
            i = gps_at[k]
            g_s = GpsSample(t_us, float(g_lla[i, 0]), float(g_lla[i, 1]), float(g_lla[i, 2]),
                            g_vel[i].copy(), gps.horizontal_std_m, gps.vertical_std_m,
                            gps.velocity_std_m_s, 3, 14, delay)
        frames.append(SensorFrame(t_us, i_s, baro=b_s, gps=g_s, mag=m_s))
    return Flight(truth=tr, frames=frames, gyro_bias=bg, accel_bias=ba)


@functools.lru_cache(maxsize=4)
def flight(seed: int) -> Flight:
    return make_flight(seed)


# --------------------------------------------------------------------------- running the EKF


@dataclass(frozen=True)
class Run:
    q: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    gyro_bias: np.ndarray
    valid: np.ndarray
    hpos_ratio: np.ndarray
    all_out: np.ndarray       # every numeric output field, for the determinism check
    ekf: AttitudePositionEkf


def new_ekf(**attrs) -> AttitudePositionEkf:
    ekf = AttitudePositionEkf.from_config(AIRFRAME, G, mag_declination_deg=DECL_DEG)
    for k, v in attrs.items():
        setattr(ekf, k, v)
    ekf.reset()
    return ekf


def run(fl: Flight, ekf: AttitudePositionEkf | None = None) -> Run:
    ekf = ekf or new_ekf()
    m = len(fl.frames)
    q = np.empty((m, 4)); pos = np.empty((m, 3)); vel = np.empty((m, 3)); bg = np.empty((m, 3))
    valid = np.empty(m, bool); hr = np.full(m, np.nan)
    rows = []
    for k, fr in enumerate(fl.frames):
        est = ekf.step(fr.timestamp_us, fr)
        q[k] = est.q_frd_to_ned; pos[k] = est.pos_ned_m; vel[k] = est.vel_ned_m_s
        bg[k] = est.gyro_bias_rad_s; valid[k] = est.valid
        if fr.gps is not None:
            hr[k] = ekf.gps_hpos_test_ratio
        rows.append(np.concatenate([est.q_frd_to_ned, est.rate_frd_rad_s, est.pos_ned_m,
                                    est.vel_ned_m_s, est.accel_ned_m_s2, est.gyro_bias_rad_s,
                                    est.accel_bias_m_s2, est.pos_std_m, est.vel_std_m_s,
                                    est.att_std_rad, est.euler_rad]))
    return Run(q, pos, vel, bg, valid, hr, np.array(rows), ekf)


def errors(fl: Flight, r: Run) -> dict[str, float]:
    """RMS errors over the samples where the estimate is valid (truth index = frame index + 1)."""
    tr = fl.truth
    ok = r.valid
    q_true = tr.rot[1:][ok]
    q_est = Rotation.from_quat(r.q[ok][:, [1, 2, 3, 0]])
    att = np.degrees((q_true.inv() * q_est).magnitude())
    dp = r.pos[ok] - tr.pos[1:][ok]
    return {
        "att_rms_deg": float(np.sqrt(np.mean(att**2))),
        "h_rms_m": float(np.sqrt(np.mean(dp[:, 0] ** 2 + dp[:, 1] ** 2))),
        "v_rms_m": float(np.sqrt(np.mean(dp[:, 2] ** 2))),
        "vel_rms_m_s": float(np.sqrt(np.mean(np.sum((r.vel[ok] - tr.vel[1:][ok]) ** 2, 1)))),
        "valid_from_s": float(tr.t[1:][ok][0]),
    }


# --------------------------------------------------------------------------- geodesy


def test_projection_round_trip_and_scale() -> None:
    proj = MapProjection(*HOME[:2])
    for n, e in ((0.0, 0.0), (10.0, -3.0), (-1234.5, 987.6), (35000.0, 42000.0)):
        lat, lon = proj.reproject(n, e)
        n2, e2 = proj.project(lat, lon)
        assert abs(n2 - n) < 1e-6 and abs(e2 - e) < 1e-6
    # one arc-minute of latitude is R * pi / 10800 on PX4's sphere
    n, e = proj.project(HOME[0] + 1.0 / 60.0, HOME[1])
    assert n == pytest.approx(EARTH_RADIUS_M * math.pi / 10800.0, rel=1e-9) and abs(e) < 1e-6
    # against exact WGS-84 the sphere is off by < 0.5 % at metre range (documented)
    lla = _ned_to_geodetic(np.array([[7.0, -4.0, -2.5]]))[0]
    fr = LocalFrame(*HOME)
    ned = np.array(fr.to_ned(*lla))
    assert np.all(np.abs(ned - [7.0, -4.0, -2.5]) <= 0.005 * 8.0 + 1e-6)
    assert np.allclose(fr.to_geodetic(*fr.to_ned(*lla)), lla, atol=1e-9)


def test_isa() -> None:
    assert isa_pressure_pa(0.0) == pytest.approx(101325.0)
    assert isa_pressure_pa(11000.0) == pytest.approx(22632.0, rel=2e-4)   # ISA table
    for h in (-300.0, 0.0, 488.0, 4000.0):
        assert isa_altitude_m(isa_pressure_pa(h)) == pytest.approx(h, abs=1e-6)


# --------------------------------------------------------------------------- alignment


def test_alignment_and_origin() -> None:
    fl = flight(0)
    ekf = new_ekf()
    est = None
    for fr in fl.frames[: int(2.5 * IMU_HZ)]:      # on the ground
        est = ekf.step(fr.timestamp_us, fr)
        if ekf.aligned and not ekf.origin_set:
            assert not est.valid
    assert ekf.aligned and ekf.origin_set and est.valid
    # roll/pitch from the accelerometer (error ~ accel bias / g), yaw from the mag
    rp_err = np.degrees(est.euler_rad[:2])
    yaw_err = math.degrees((est.euler_rad[2] - math.radians(30.0) + math.pi) % (2 * math.pi)
                           - math.pi)
    assert np.all(np.abs(rp_err) < 0.6), rp_err
    assert abs(yaw_err) < 1.0, yaw_err
    # the origin is the first good fix: within the GPS error of home, altitude too
    fr_home = LocalFrame(*HOME)
    off = np.array(fr_home.to_ned(ekf.origin_lat_deg, ekf.origin_lon_deg, ekf.origin_alt_amsl_m))
    assert np.hypot(off[0], off[1]) < 5 * 1.27 and abs(off[2]) < 5 * 2.0
    assert np.allclose(est.pos_ned_m, 0.0, atol=0.3)
    p = np.array([3.0, -2.0, -5.0])
    assert np.allclose(ekf.geodetic_to_ned(*ekf.ned_to_geodetic(p)), p, atol=1e-6)
    # the gyro bias was calibrated at rest
    assert np.all(np.abs(est.gyro_bias_rad_s - fl.gyro_bias[len(fl.frames[: int(2.5 * IMU_HZ)])])
                  < 1e-3)


# --------------------------------------------------------------------------- acceptance


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_flight_accuracy(seed: int) -> None:
    fl = flight(seed)
    r = run(fl)
    e = errors(fl, r)
    print(seed, e)
    assert e["valid_from_s"] < 2.0
    assert r.valid[int(2.0 * IMU_HZ):].all()
    assert e["att_rms_deg"] < 1.0, e
    assert e["h_rms_m"] < 0.5, e
    assert e["v_rms_m"] < 0.3, e
    # a consistent filter on clean data rejects no GPS fix
    h = r.ekf.health()
    assert h.gps_hpos_rejected == 0 and h.gps_vel_rejected == 0 and h.gps_vpos_rejected == 0, h
    assert h.baro_rejected == 0 and h.mag_rejected == 0, h
    assert h.gps_fused > 500 and h.baro_fused > 2500 and h.mag_fused > 2500


def test_gyro_bias_converges_without_rest_calibration() -> None:
    b0 = (0.005, -0.005, 0.005)
    fl = make_flight(11, gyro_bias0=b0)
    ekf = new_ekf(align_gyro_bias_at_rest=False)
    r = run(fl, ekf)
    k0 = int(0.6 * IMU_HZ)                     # just after alignment: far from the truth
    assert np.all(np.abs(r.gyro_bias[k0] - fl.gyro_bias[k0 + 1]) > 0.7 * 0.005), r.gyro_bias[k0]
    err = np.abs(r.gyro_bias[-1] - fl.gyro_bias[-1])
    assert np.all(err < 0.3 * 0.005), err
    assert errors(fl, r)["att_rms_deg"] < 1.0


def test_gps_outlier_rejected() -> None:
    clean = run(flight(0))
    fl = make_flight(0, gps_outlier_at_s=30.0)
    r = run(fl)
    h = r.ekf.health()
    assert h.gps_hpos_rejected == 1 and h.gps_vel_rejected == 0, h
    k = int(np.nanargmax(r.hpos_ratio))
    assert abs(fl.frames[k].timestamp_us * 1e-6 - 30.0) < 0.06 and r.hpos_ratio[k] > 10.0
    assert np.max(np.abs(r.pos - clean.pos)) < 0.05
    # without the gate the same fix drags the estimate: the test above can fail
    r_open = run(fl, new_ekf(gps_gate_sigma=1e6))
    assert np.max(np.abs(r_open.pos - clean.pos)) > 0.2


def test_persistent_gps_jump_resets_position() -> None:
    fl = make_flight(1, gps_jump_from_s=30.0)
    r = run(fl)
    h = r.ekf.health()
    assert h.gps_resets == 2, h               # origin + one reset after the timeout
    k_reset = int((30.0 + r.ekf.gps_reset_timeout_s + 0.5) * IMU_HZ)
    k_jump = int(29.9 * IMU_HZ)
    assert np.all(np.abs(r.pos[:k_jump, 0] - fl.truth.pos[1:k_jump + 1, 0]) < 1.5)
    assert np.all(np.abs(r.pos[k_reset:, 0] - 50.0 - fl.truth.pos[k_reset + 1:, 0]) < 1.5)


def test_gps_delay_is_compensated() -> None:
    """The same fixes declared with no delay (the filter trusts them as current) track worse."""
    fl = flight(2)
    e_ok = errors(fl, run(fl))
    fl_bad = make_flight(2, declared_gps_delay_s=0.0)
    e_bad = errors(fl_bad, run(fl_bad))
    assert e_bad["h_rms_m"] > 1.15 * e_ok["h_rms_m"], (e_ok, e_bad)
    assert e_bad["vel_rms_m_s"] > 1.5 * e_ok["vel_rms_m_s"], (e_ok, e_bad)


def test_gps_loss_invalidates_position_and_keeps_attitude() -> None:
    fl = make_flight(2, gps_off_from_s=30.0)
    ekf = new_ekf()
    r = run(fl, ekf)
    t = fl.truth.t[1:]
    timeout = ekf.no_aid_timeout_s
    assert r.valid[(t > 2.0) & (t < 30.0 + timeout - 0.2)].all()
    assert not r.valid[t > 30.0 + timeout + 0.2].any()
    # attitude stays good on the IMU, mag and the fake position; position std is bounded
    q_est = Rotation.from_quat(r.q[t > 30.0][:, [1, 2, 3, 0]])
    att = np.degrees((fl.truth.rot[1:][t > 30.0].inv() * q_est).magnitude())
    assert np.sqrt(np.mean(att**2)) < 2.0
    std_h = r.all_out[:, 22:24]                       # pos_std_m north, east
    before = std_h[(t > 25.0) & (t < 30.0)].max()
    assert np.all(std_h[t > 45.0] > 5.0 * before) and np.all(std_h[t > 2.0] < 50.0), before


def test_deterministic_and_reset() -> None:
    fl = flight(0)
    a = run(fl)
    b = run(fl)
    assert np.array_equal(a.all_out, b.all_out)
    b.ekf.reset()
    assert not b.ekf.aligned and not b.ekf.origin_set and math.isnan(b.ekf.origin_lat_deg)
    c = run(fl, b.ekf)
    assert np.array_equal(a.all_out, c.all_out)
    assert not np.array_equal(a.all_out, run(flight(1)).all_out)


def test_output_fields() -> None:
    fl = flight(0)
    ekf = new_ekf()
    for fr in fl.frames[: int(20.0 * IMU_HZ)]:
        est = ekf.step(fr.timestamp_us, fr)
    tr = fl.truth
    k = int(20.0 * IMU_HZ)
    # rate = gyro - bias, accel_ned = R (a - b_a) + g: compare with truth at 20 s
    assert np.allclose(est.rate_frd_rad_s, tr.gyro[k], atol=0.02)
    acc_true = (tr.vel[k + 1] - tr.vel[k - 1]) / (2 * DT)
    assert np.allclose(est.accel_ned_m_s2, acc_true, atol=0.15)
    assert abs(np.linalg.norm(est.q_frd_to_ned) - 1.0) < 1e-12
    r_est = Rotation.from_quat(est.q_frd_to_ned[[1, 2, 3, 0]])
    assert np.allclose(r_est.as_euler("ZYX")[::-1], est.euler_rad, atol=1e-9)
    for std in (est.pos_std_m, est.vel_std_m_s, est.att_std_rad):
        assert std.shape == (3,) and np.all(std > 0) and np.all(np.isfinite(std))
    assert np.all(est.pos_std_m < 1.5) and np.all(est.att_std_rad < math.radians(2.0))
    assert 0.0 <= ekf.gps_hpos_test_ratio < 1.0 and 0.0 <= ekf.mag_test_ratio < 1.0
    assert 0.0 <= ekf.baro_test_ratio < 1.0
    # a published topic does not change when the filter goes on
    snap = est.pos_ned_m.copy()
    for fr in fl.frames[k: k + 50]:
        ekf.step(fr.timestamp_us, fr)
    assert np.array_equal(snap, est.pos_ned_m)


def test_non_finite_samples_are_skipped() -> None:
    fl = flight(1)
    ekf = new_ekf()
    k_bad = int(15.0 * IMU_HZ)
    nan3 = np.full(3, np.nan)
    for k, fr in enumerate(fl.frames[: int(20.0 * IMU_HZ)]):
        if k == k_bad:
            bad_imu = ImuSample(fr.timestamp_us, DT, nan3, fr.imu.accel_frd_m_s2)
            fr = SensorFrame(fr.timestamp_us, bad_imu, mag=MagSample(fr.timestamp_us, nan3),
                             baro=BaroSample(fr.timestamp_us, math.nan, 15.0))
        est = ekf.step(fr.timestamp_us, fr)
    assert ekf.health().imu_rejected == 1
    assert est.valid and all(np.all(np.isfinite(a)) for a in (est.q_frd_to_ned, est.pos_ned_m,
                                                            est.vel_ned_m_s, est.pos_std_m))
    assert np.linalg.norm(est.pos_ned_m - fl.truth.pos[int(20.0 * IMU_HZ)]) < 0.5
