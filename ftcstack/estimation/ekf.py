"""Attitude / velocity / position EKF: a 15-state error-state (multiplicative) Kalman filter.

Nominal state (plain floats): attitude quaternion ``q`` (FRD -> NED, Hamilton [w, x, y, z]),
velocity ``v`` and position ``p`` in the local NED frame, gyro bias ``b_g`` and accel bias
``b_a`` (FRD). Error state (15): ``dtheta`` (attitude error as a rotation vector in NED, the
true attitude is ``q = Exp(dtheta) * q_hat``, as in PX4 ekf2 since v1.14), ``dv``, ``dp``,
``db_g``, ``db_a``.

Why an error-state filter and not a 16-state one with the quaternion in the covariance: the
attitude error has 3 degrees of freedom, so a 4x4 quaternion block is rank deficient and needs
a norm constraint; the rotation-vector error has none, its covariance is the attitude std
itself (``att_std_rad``), the gyro and accel noise covariances become isotropic in NED (Q is
diagonal) and P is 15x15 instead of 16x16 (Sola, "Quaternion kinematics for the error-state
Kalman filter", 2017, sections 5-7; the global-error form is his section 7).

Continuous error dynamics (with ``f_ned = R (a_m - b_a)`` the specific force in NED)::

    dtheta' = -R db_g              - R n_g
    dv'     = -[f_ned]x dtheta - R db_a - R n_a
    dp'     = dv
    db_g'   = n_bg,   db_a' = n_ba

discretised to first order, ``Phi = I + F dt``; ``P <- Phi P Phi^T + Q`` with Q diagonal. Dense
15x15 products are used: in numpy they measure 2.1 us against 3.8 us for the block-sparse form
(call overhead dominates at this size). Only the 27 non-constant entries of Phi are rewritten
per tick (one ``ndarray.put``), all arrays are preallocated.

Measurements (sequential per sensor, each gated on its innovation's Mahalanobis distance d^2
against a chi-square quantile; ``*_test_ratio = d^2 / threshold``, > 1 = rejected):

* GPS position (horizontal 2 dof, vertical 1 dof) and velocity (3 dof), formed against the
  state ``delay_s`` in the past (ring buffer of predicted p, v; corrections made since are added
  to the stored states), applied to the current state (the "delayed-state" approximation of
  ArduPilot's EKF1; with a 0.1 s delay its error is below the noise).
* Barometric height: ISA altitude of the pressure minus the reference taken at alignment, so the
  height of the local origin is 0.
* Magnetometer heading: the measured field rotated to NED with the estimated attitude must point
  at the declination; the Jacobian includes the tilt coupling of the vertical field
  (``H = [-m_d m_n, -m_d m_e, m_h^2] / m_h^2``). Heading fusion, not 3D field fusion, so a field
  disturbance (motor currents) cannot tilt the attitude through the large vertical component.

Alignment: at rest, the first ``align_time_s`` of samples are averaged: roll/pitch from the
accelerometer, yaw from the tilt-compensated magnetometer plus the declination, gyro bias from
the gyro mean (``align_gyro_bias_at_rest``). The local NED origin is set at the first GPS fix
that has passed the quality checks for ``gps_good_time_s`` (like PX4's EKF origin): its lat/lon,
and its altitude plus the current (baro) down position, so the origin altitude is local height 0.

Frame caveat (documented for anyone comparing with truth): the origin is the GPS fix, so the
receiver's slowly varying error at that instant (Gauss-Markov, ~1-2 m) is a common-mode offset
between this frame and the true start point; no autopilot can observe it. Against truth in the
start-point frame only the change of that error since the origin time (metres over an hour,
centimetres over a minute) shows up. Earth rotation and Coriolis terms are neglected (flat,
non-rotating Earth), as in PX4 ekf2.

No I/O and no clock reads: ``step(now_us, frame)`` does arithmetic on preallocated arrays.

Modules: this one (the filter: state, construction, the per-tick step, the Kalman update and
the published estimate), :mod:`.ekf_predict` (strapdown, covariance, delayed states),
:mod:`.ekf_alignment`, :mod:`.ekf_gps`, :mod:`.ekf_aiding` (baro, mag, fake position),
:mod:`.ekf_hooks` (the FDD's requests, EkfHealth), :mod:`.ekf_state` (the error-state layout).
The estimator is a ParamStage: ``configure`` reads EKF2_MAG_DECL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Mapping

import numpy as np

from ftcstack.estimation.ekf_aiding import AidingFusionMixin
from ftcstack.estimation.ekf_alignment import AlignmentMixin
from ftcstack.estimation.ekf_gps import GpsFusionMixin
from ftcstack.estimation.ekf_hooks import EkfHealth, FddHooksMixin
from ftcstack.estimation.ekf_predict import PredictionMixin
from ftcstack.estimation.ekf_state import BA as _BA, BG as _BG, N as _N, P as _P, TH as _TH, V as _V
from ftcstack.estimation.ekf_state import exp_coeffs as _exp_coeffs
from ftcstack.estimation.ekf_state import gate_threshold as _gate_threshold
from ftcstack.estimation.geo import LocalFrame
from ftcstack.params import ParamStage
from ftcstack.topics import SensorFrame, StateEstimate

if TYPE_CHECKING:
    from ftcstack.config import AirframeConfig


@dataclass(frozen=True, slots=True)
class EkfSettings:
    """What :meth:`AttitudePositionEkf.configure` derives from the parameters."""

    mag_declination_rad: float       # EKF2_MAG_DECL in rad


class AttitudePositionEkf(PredictionMixin, AlignmentMixin, GpsFusionMixin, AidingFusionMixin,
                          FddHooksMixin, ParamStage):
    """15-state error-state EKF: attitude, velocity NED, position NED, gyro and accel biases.

    Build with :meth:`from_config`; call :meth:`step` once per IMU sample. See the module
    docstring for the equations. Position is in the local frame whose origin is the first good
    GPS fix: the GNSS error present at that instant is a common-mode offset no autopilot can
    observe (compare with truth in the start-point frame only the error's change since then).
    Noise figures come from the airframe's ``sensors`` section;
    the tuning constants below are class attributes (override per instance before the first
    ``step`` or call :meth:`reset` after changing them).
    """

    # ------------------------------------------------------------------ tuning constants
    imu_noise_inflation: float = 1.5
    """Factor on the data-sheet IMU noise densities in Q (covers discretisation and unmodelled
    vibration; 1.0 = trust the data sheet)."""
    bias_rw_inflation: float = 2.0
    """Factor on the data-sheet bias random walks in Q (keeps the bias states adaptive)."""
    align_time_s: float = 0.5
    """Length of the at-rest averaging window for alignment."""
    align_max_rate_rad_s: float = 0.2
    """A gyro sample above this norm during alignment restarts the window (vehicle not at rest)."""
    align_max_accel_dev_m_s2: float = 1.0
    """| |a| - g | above this during alignment restarts the window."""
    align_gyro_bias_at_rest: bool = True
    """Initialise the gyro bias from the gyro mean at rest (ArduPilot's boot gyro calibration)."""
    init_tilt_std_rad: float = 0.02
    """Initial roll/pitch std after alignment (accel bias / g plus margin)."""
    init_yaw_std_rad: float = 0.1
    """Initial yaw std after alignment (mag heading error)."""
    init_vel_std_m_s: float = 0.5
    """Initial velocity std (before the GPS origin)."""
    init_pos_std_m: float = 0.5
    """Initial position std (before the GPS origin)."""
    gps_min_sats: int = 6
    """GPS quality check: minimum satellites (PX4 EKF2_REQ_NSATS)."""
    gps_max_eph_m: float = 3.0
    """GPS quality check: maximum horizontal accuracy (PX4 EKF2_REQ_EPH)."""
    gps_max_epv_m: float = 5.0
    """GPS quality check: maximum vertical accuracy (PX4 EKF2_REQ_EPV)."""
    gps_max_sacc_m_s: float = 0.5
    """GPS quality check: maximum speed accuracy (PX4 EKF2_REQ_SACC)."""
    gps_good_time_s: float = 1.0
    """GPS checks must pass this long before the origin is set (PX4 EKF2_REQ_GPS_H is 10 s)."""
    gps_pos_noise_floor_m: float = 0.3
    """Lower bound of the GPS position std used in R (eph/epv below it are not believed)."""
    gps_vel_noise_floor_m_s: float = 0.1
    """Lower bound of the GPS velocity std used in R."""
    gps_gate_sigma: float = 5.0
    """GPS innovation gate, sigma (PX4 EKF2_GPS_P_GATE / EKF2_GPS_V_GATE)."""
    gps_reset_timeout_s: float = 5.0
    """Position (velocity) is reset to GPS after this long of continuous gate rejections."""
    baro_noise_floor_m: float = 0.15
    baro_reset_timeout_s: float = 5.0
    """Height is reset to the baro after this long of continuous baro gate rejections."""
    """Lower bound of the baro height std used in R."""
    baro_gate_sigma: float = 5.0
    """Baro innovation gate, sigma (PX4 EKF2_BARO_GATE)."""
    mag_heading_noise_floor_rad: float = 0.02
    """Lower bound of the mag heading std used in R."""
    mag_gate_sigma: float = 5.0
    """Mag heading innovation gate, sigma."""
    no_aid_timeout_s: float = 5.0
    """Without GPS fusion for this long, position is no longer valid and a fake position is
    fused to bound the covariance (PX4 EKF2_NOAID_TOUT)."""
    fake_pos_noise_m: float = 0.5
    """Fake-position std before the first GPS origin (vehicle at rest on the ground)."""
    fake_pos_noise_inflight_m: float = 10.0
    """Fake-position std after GPS loss (PX4 EKF2_NOAID_NOISE)."""
    fake_pos_interval_s: float = 0.2
    """Fake-position fusion interval."""
    max_imu_dt_s: float = 0.05
    """IMU samples with a larger (or non-positive) dt are not integrated (counted as rejected)."""
    buffer_horizon_s: float = 0.5
    """Length of the delayed-state ring buffer (largest GPS delay handled)."""
    mag_declination_rad: float = 0.0
    """Magnetic declination of the flying site (true minus magnetic north, + east; PX4
    EKF2_MAG_DECL). Set from a chart or the WMM for the site (configure: EKF2_MAG_DECL)."""

    PARAMS: ClassVar[tuple[str, ...]] = ("EKF2_MAG_DECL",)

    def __init__(
        self,
        *,
        imu_rate_hz: float,
        gyro_noise_rad_s_sqrt_hz: float,
        gyro_bias_rw_rad_s2_sqrt_hz: float,
        gyro_bias_init_rad_s: float,
        accel_noise_m_s2_sqrt_hz: float,
        accel_bias_rw_m_s3_sqrt_hz: float,
        accel_bias_init_m_s2: float,
        baro_noise_pa: float,
        gps_horizontal_std_m: float,
        gps_vertical_std_m: float,
        gps_velocity_std_m_s: float,
        mag_noise_gauss: float,
        gravity_m_s2: float = 9.80665,
        mag_declination_rad: float | None = None,
        params: Mapping[str, float] | None = None,
    ) -> None:
        """Noise figures are data-sheet values (see :meth:`from_config`); ``params`` (the
        parameter store) configures the declination (:meth:`configure`)."""
        if not (imu_rate_hz > 0.0 and gravity_m_s2 > 0.0):
            raise ValueError("imu_rate_hz and gravity_m_s2 must be > 0")
        self.imu_rate_hz = float(imu_rate_hz)
        self.gyro_noise_rad_s_sqrt_hz = float(gyro_noise_rad_s_sqrt_hz)
        self.gyro_bias_rw_rad_s2_sqrt_hz = float(gyro_bias_rw_rad_s2_sqrt_hz)
        self.gyro_bias_init_rad_s = float(gyro_bias_init_rad_s)
        self.accel_noise_m_s2_sqrt_hz = float(accel_noise_m_s2_sqrt_hz)
        self.accel_bias_rw_m_s3_sqrt_hz = float(accel_bias_rw_m_s3_sqrt_hz)
        self.accel_bias_init_m_s2 = float(accel_bias_init_m_s2)
        self.baro_noise_pa = float(baro_noise_pa)
        self.gps_horizontal_std_m = float(gps_horizontal_std_m)
        self.gps_vertical_std_m = float(gps_vertical_std_m)
        self.gps_velocity_std_m_s = float(gps_velocity_std_m_s)
        self.mag_noise_gauss = float(mag_noise_gauss)
        self.gravity_m_s2 = float(gravity_m_s2)
        if mag_declination_rad is not None:
            self.mag_declination_rad = float(mag_declination_rad)

        # preallocated matrices
        self._P = np.zeros((_N, _N))
        self._tmp = np.empty((_N, _N))
        self._phi = np.eye(_N)
        self._phi_flat = self._phi.reshape(-1)
        self._phi_t = self._phi.T
        self._p_diag = self._P.reshape(-1)[:: _N + 1]      # writable view of diag(P)
        self._q_diag = np.zeros(_N)
        self._q_dt = -1.0
        # flat indices of Phi's changing entries: -R dt (dtheta/db_g), -R dt (dv/db_a),
        # -[f_ned]x dt (dv/dtheta), I dt (dp/dv)
        idx: list[int] = []
        for r0, c0 in ((_TH, _BG), (_V, _BA)):
            idx += [(r0 + i) * _N + c0 + j for i in range(3) for j in range(3)]
        idx += [(_V + 0) * _N + _TH + 1, (_V + 0) * _N + _TH + 2, (_V + 1) * _N + _TH + 0,
                (_V + 1) * _N + _TH + 2, (_V + 2) * _N + _TH + 0, (_V + 2) * _N + _TH + 1]
        idx += [(_P + i) * _N + _V + i for i in range(3)]
        self._phi_idx = np.array(idx, dtype=np.intp)
        self._var_min = np.array([1e-10] * 3 + [1e-8] * 3 + [1e-8] * 3 + [1e-14] * 3 + [1e-12] * 3)
        self._var_max = np.array([1.0] * 3 + [1e4] * 3 + [1e8] * 3
                                 + [max(1e-2, 100 * self.gyro_bias_init_rad_s ** 2)] * 3
                                 + [max(1.0, 100 * self.accel_bias_init_m_s2 ** 2)] * 3)
        if params is not None:
            self.configure(params)
        self.reset()

    def configure(self, params: Mapping[str, float]) -> None:
        """EKF2_MAG_DECL (deg) -> the declination used by the alignment and the heading
        fusion (takes effect at the next mag update)."""
        self.settings = EkfSettings(math.radians(params["EKF2_MAG_DECL"]))
        self.mag_declination_rad = self.settings.mag_declination_rad

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, airframe: "AirframeConfig", gravity_m_s2: float = 9.80665,
                    mag_declination_deg: float | None = None,
                    params: Mapping[str, float] | None = None) -> "AttitudePositionEkf":
        """Noise figures from ``airframe.sensors`` (data-sheet values, never tuned per test).

        ``mag_declination_deg``: the site's declination (None keeps the class default, 0);
        ``params``: configure from the parameter store instead (EKF2_MAG_DECL)."""
        s = airframe.sensors
        return cls(
            imu_rate_hz=s.imu.rate_hz,
            gyro_noise_rad_s_sqrt_hz=s.imu.gyro_noise_rad_s_sqrt_hz,
            gyro_bias_rw_rad_s2_sqrt_hz=s.imu.gyro_bias_rw_rad_s2_sqrt_hz,
            gyro_bias_init_rad_s=s.imu.gyro_bias_init_rad_s,
            accel_noise_m_s2_sqrt_hz=s.imu.accel_noise_m_s2_sqrt_hz,
            accel_bias_rw_m_s3_sqrt_hz=s.imu.accel_bias_rw_m_s3_sqrt_hz,
            accel_bias_init_m_s2=s.imu.accel_bias_init_m_s2,
            baro_noise_pa=s.baro.noise_pa,
            gps_horizontal_std_m=s.gps.horizontal_std_m,
            gps_vertical_std_m=s.gps.vertical_std_m,
            gps_velocity_std_m_s=s.gps.velocity_std_m_s,
            mag_noise_gauss=s.mag.noise_gauss,
            gravity_m_s2=gravity_m_s2,
            mag_declination_rad=None if mag_declination_deg is None
            else math.radians(mag_declination_deg),
            params=params,
        )

    @classmethod
    def from_airframe(cls, airframe: "AirframeConfig",
                      params: Mapping[str, float]) -> "AttitudePositionEkf":
        """The stage interface: noise figures of ``airframe``, configured from ``params``."""
        return cls.from_config(airframe, params=params)

    def reset(self) -> None:
        """Back to the power-on state: not aligned, no origin, counters cleared."""
        # nominal state: q(4) v(3) p(3) bg(3) ba(3)
        self._x = [1.0, 0.0, 0.0, 0.0] + [0.0] * 12
        self._P[:] = 0.0
        # before alignment: published std says "unknown" (tilt 1 rad, yaw pi, 10 m/s, 100 m)
        self._p_diag[:] = [1.0, 1.0, math.pi ** 2] + [100.0] * 3 + [1e4] * 3 \
            + [self.gyro_bias_init_rad_s ** 2] * 3 + [self.accel_bias_init_m_s2 ** 2] * 3
        self._f_ned = (0.0, 0.0, -self.gravity_m_s2)
        self._last_gyro = (0.0, 0.0, 0.0)
        self._last_accel = (0.0, 0.0, -self.gravity_m_s2)
        self._q_dt = -1.0
        # alignment accumulators
        self.aligned = False
        self._align_start_us: int | None = None
        self._clear_alignment_sums()
        self._baro_ref_m = math.nan
        self._baro_fail_since_us: int | None = None
        self.baro_resets = 0
        # origin
        self.origin_set = False
        self._frame: LocalFrame | None = None
        self._gps_good_since_us: int | None = None
        self._last_gps_fuse_us: int | None = None
        self._hpos_fail_since_us: int | None = None
        self._vel_fail_since_us: int | None = None
        self._fake_pos: tuple[float, float] | None = None
        self._last_fake_us = -(1 << 62)
        # delayed-state ring buffer: times and (p, v) minus the cumulative correction
        gaps = int(math.ceil(self.buffer_horizon_s * self.imu_rate_hz)) + 4
        self._buf_t = [-(1 << 62)] * gaps
        self._buf_x = [(0.0,) * 6] * gaps
        self._buf_head = -1
        self._corr = [0.0] * 6           # cumulative corrections to p (0:3) and v (3:6)
        # gates
        self._gate_1 = _gate_threshold(self.gps_gate_sigma, 1)
        self._gate_2 = _gate_threshold(self.gps_gate_sigma, 2)
        self._gate_3 = _gate_threshold(self.gps_gate_sigma, 3)
        self._gate_baro = _gate_threshold(self.baro_gate_sigma, 1)
        self._gate_mag = _gate_threshold(self.mag_gate_sigma, 1)
        # health
        nan = math.nan
        self.gps_hpos_test_ratio = nan
        self.gps_vpos_test_ratio = nan
        self.gps_vel_test_ratio = nan
        self.baro_test_ratio = nan
        self.mag_test_ratio = nan
        self.gps_hpos_rejected = 0
        self.gps_vpos_rejected = 0
        self.gps_vel_rejected = 0
        self.gps_quality_rejected = 0
        self.baro_rejected = 0
        self.mag_rejected = 0
        self.gps_fused = 0
        self.baro_fused = 0
        self.mag_fused = 0
        self.gps_resets = 0
        self.imu_rejected = 0
        self._now_us = 0
        # FDD hooks: cumulative attitude correction (NED rotation vector, sum of the dtheta
        # injected by the updates) and the sensors excluded from fusion
        self.att_correction_ned_rad = [0.0, 0.0, 0.0]
        self.excluded: set[str] = set()
        self.bias_resets = 0

    # ------------------------------------------------------------------ public helpers
    @property
    def origin_lat_deg(self) -> float:
        """Latitude of the local NED origin (NaN until set)."""
        return self._frame.lat0_deg if self._frame is not None else math.nan

    @property
    def origin_lon_deg(self) -> float:
        """Longitude of the local NED origin (NaN until set)."""
        return self._frame.lon0_deg if self._frame is not None else math.nan

    @property
    def origin_alt_amsl_m(self) -> float:
        """Altitude AMSL of the local origin, m (local down 0); NaN until set."""
        return self._frame.alt0_amsl_m if self._frame is not None else math.nan

    @property
    def local_frame(self) -> LocalFrame | None:
        """The local NED frame (None until the origin is set)."""
        return self._frame

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        """WGS-84 lat/lon/alt -> local NED position (m). Raises if the origin is not set."""
        if self._frame is None:
            raise RuntimeError("EKF origin not set yet")
        return np.array(self._frame.to_ned(lat_deg, lon_deg, alt_amsl_m))

    def ned_to_geodetic(self, pos_ned_m: np.ndarray) -> tuple[float, float, float]:
        """Local NED position (m) -> (lat_deg, lon_deg, alt_amsl_m). Raises if no origin."""
        if self._frame is None:
            raise RuntimeError("EKF origin not set yet")
        n, e, d = (float(v) for v in pos_ned_m)
        return self._frame.to_geodetic(n, e, d)

    @property
    def covariance(self) -> np.ndarray:
        """A copy of the 15x15 error-state covariance (order: dtheta, v, p, b_g, b_a)."""
        return self._P.copy()

    @property
    def valid(self) -> bool:
        """Aligned, origin set, and GPS fused within ``no_aid_timeout_s``."""
        return (self.aligned and self.origin_set and self._last_gps_fuse_us is not None
                and self._now_us - self._last_gps_fuse_us <= self.no_aid_timeout_s * 1e6)

    # ------------------------------------------------------------------ the stage
    def step(self, now_us: int, frame: SensorFrame) -> StateEstimate:
        """Predict with ``frame.imu``; fuse the GPS, baro and mag samples present in ``frame``."""
        self._now_us = now_us
        imu = frame.imu
        if not self.aligned:
            self._align(imu, frame)
            if frame.gps is not None:
                self._gps_quality(frame.gps)
            return self._publish(now_us)
        if not self._predict(imu):
            self.imu_rejected += 1
            return self._publish(now_us)
        self._record(imu.timestamp_us)
        updated = False
        if frame.gps is not None:
            updated |= self._handle_gps(frame.gps)
        if frame.baro is not None:
            updated |= self._fuse_baro(frame.baro.pressure_pa)
        if frame.mag is not None:
            updated |= self._fuse_mag(frame.mag.field_frd_gauss)
        if (self._last_gps_fuse_us is None
                or now_us - self._last_gps_fuse_us > self.no_aid_timeout_s * 1e6):
            updated |= self._fuse_fake_pos(now_us)
        else:
            self._fake_pos = None
        if updated:
            self._condition()
        return self._publish(now_us)

    # ------------------------------------------------------------------ updates
    def _fuse_block(self, idx: list[int], y: list[float], r: list[float]) -> None:
        """Kalman update of direct state observations z_i = x_idx[i]: S = P_II + R,
        K = P_:I S^-1, dx = K y, P <- P - K P_I:."""
        P = self._P
        m = len(idx)
        i0 = idx[0]
        if idx[-1] - i0 == m - 1:                     # contiguous: slices are cheaper
            pht = P[:, i0:i0 + m].copy()              # (15, m)
            s = pht[i0:i0 + m, :].copy()
        else:
            pht = P[:, idx]
            s = pht[idx, :]
        s.reshape(-1)[:: m + 1] += r
        k = pht @ np.linalg.inv(s)                    # (15, m)
        dx = np.dot(k, y)
        np.matmul(k, pht.T, out=self._tmp)
        P -= self._tmp
        self._inject(dx.tolist())

    def _fuse_scalar(self, pht: np.ndarray, s: float, innov: float) -> None:
        """Scalar update with PH^T (15,), innovation variance s: dx = K y, P <- P - K (PH^T)^T."""
        k = pht / s
        np.multiply(k[:, None], pht[None, :], out=self._tmp)
        self._P -= self._tmp
        self._inject((k * innov).tolist())

    def _inject(self, dx: list[float]) -> None:
        """x <- x (+) dx: q <- Exp(dtheta) * q, the rest additive; record the p/v correction."""
        x = self._x
        tx, ty, tz = dx[0], dx[1], dx[2]
        ac = self.att_correction_ned_rad
        ac[0] += tx; ac[1] += ty; ac[2] += tz
        a2 = tx * tx + ty * ty + tz * tz
        c, s = _exp_coeffs(a2)
        dw, ddx, ddy, ddz = c, tx * s, ty * s, tz * s
        qw, qx, qy, qz = x[0], x[1], x[2], x[3]
        nw = dw * qw - ddx * qx - ddy * qy - ddz * qz
        nx = dw * qx + ddx * qw + ddy * qz - ddz * qy
        ny = dw * qy - ddx * qz + ddy * qw + ddz * qx
        nz = dw * qz + ddx * qy - ddy * qx + ddz * qw
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        x[0] = nw * inv; x[1] = nx * inv; x[2] = ny * inv; x[3] = nz * inv
        for i in range(3, 15):
            x[i + 1] += dx[i]
        c6 = self._corr
        c6[0] += dx[6]; c6[1] += dx[7]; c6[2] += dx[8]
        c6[3] += dx[3]; c6[4] += dx[4]; c6[5] += dx[5]

    def _condition(self) -> None:
        """Symmetrise P and keep its diagonal within [var_min, var_max]."""
        P = self._P
        np.add(P, P.T, out=self._tmp)
        np.multiply(self._tmp, 0.5, out=P)
        d = self._p_diag
        np.maximum(d, self._var_min, out=d)
        np.minimum(d, self._var_max, out=d)

    # ------------------------------------------------------------------ output
    def _publish(self, now_us: int) -> StateEstimate:
        """StateEstimate: rate = gyro - b_g, accel_ned = R (a - b_a) + g, std = sqrt(diag P)."""
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz = self._x
        gx, gy, gz = self._last_gyro
        ax, ay, az = self._last_accel
        fx = ax - bax; fy = ay - bay; fz = az - baz
        xx = qx * qx; yy = qy * qy; zz = qz * qz
        xy = qx * qy; xz = qx * qz; yz = qy * qz
        wxq = qw * qx; wyq = qw * qy; wzq = qw * qz
        an = (1.0 - 2.0 * (yy + zz)) * fx + 2.0 * (xy - wzq) * fy + 2.0 * (xz + wyq) * fz
        ae = 2.0 * (xy + wzq) * fx + (1.0 - 2.0 * (xx + zz)) * fy + 2.0 * (yz - wxq) * fz
        ad = (2.0 * (xz - wyq) * fx + 2.0 * (yz + wxq) * fy + (1.0 - 2.0 * (xx + yy)) * fz
              + self.gravity_m_s2)
        roll = math.atan2(2.0 * (wxq + yz), 1.0 - 2.0 * (xx + yy))
        sp = 2.0 * (wyq - xz)
        pitch = math.asin(1.0 if sp > 1.0 else (-1.0 if sp < -1.0 else sp))
        yaw = math.atan2(2.0 * (wzq + xy), 1.0 - 2.0 * (yy + zz))
        o = np.array((qw, qx, qy, qz, gx - bgx, gy - bgy, gz - bgz, pn, pe, pd, vn, ve, vd,
                      an, ae, ad, bgx, bgy, bgz, bax, bay, baz, roll, pitch, yaw))
        std = np.sqrt(self._p_diag)
        return StateEstimate(
            timestamp_us=now_us,
            q_frd_to_ned=o[0:4],
            rate_frd_rad_s=o[4:7],
            pos_ned_m=o[7:10],
            vel_ned_m_s=o[10:13],
            accel_ned_m_s2=o[13:16],
            gyro_bias_rad_s=o[16:19],
            accel_bias_m_s2=o[19:22],
            pos_std_m=std[_P:_P + 3],
            vel_std_m_s=std[_V:_V + 3],
            att_std_rad=std[_TH:_TH + 3],
            euler_rad=o[22:25],
            valid=self.valid,
        )


__all__ = ["AttitudePositionEkf", "EkfHealth", "EkfSettings"]
