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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Mapping, Sequence

import numpy as np
from scipy.special import chdtri, erfc

from ftcstack.estimation.geo import LocalFrame
from ftcstack.frames import isa_altitude_m, isa_height_per_pa
from ftcstack.params import ParamStage
from ftcstack.topics import EstimatorRequest, GpsSample, ImuSample, SensorFrame, StateEstimate

if TYPE_CHECKING:
    from ftcstack.config import AirframeConfig

# error-state indices
_TH, _V, _P, _BG, _BA = 0, 3, 6, 9, 12
_N = 15


def _wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _gate_threshold(sigma: float, dof: int) -> float:
    """Chi-square quantile with the tail probability of a ``sigma``-sigma two-sided scalar gate
    (PX4's ``EKF2_*_GATE`` in sigma), for ``dof`` degrees of freedom."""
    return float(chdtri(dof, erfc(sigma / math.sqrt(2.0))))


def _exp_coeffs(a2: float) -> tuple[float, float]:
    """Quaternion exponential of a rotation vector r with |r|^2 = a2: Exp(r) = [c, s r],
    c = cos(|r|/2), s = sin(|r|/2)/|r| (Taylor series below 1e-6 rad)."""
    if a2 > 1e-12:
        a = math.sqrt(a2)
        return math.cos(0.5 * a), math.sin(0.5 * a) / a
    return 1.0 - a2 / 8.0, 0.5 - a2 / 48.0


@dataclass(frozen=True, slots=True)
class EkfHealth:
    """Innovation health of the last update of each sensor (for FDD and telemetry).

    ``*_test_ratio`` = d^2 / gate threshold (Mahalanobis distance squared of the innovation over
    its chi-square gate; > 1 = rejected; NaN = no update yet). Counters count since reset.
    """

    timestamp_us: int
    aligned: bool
    origin_set: bool
    gps_hpos_test_ratio: float
    gps_vpos_test_ratio: float
    gps_vel_test_ratio: float
    baro_test_ratio: float
    mag_test_ratio: float
    gps_hpos_rejected: int
    gps_vpos_rejected: int
    gps_vel_rejected: int
    gps_quality_rejected: int
    baro_rejected: int
    mag_rejected: int
    gps_fused: int
    baro_fused: int
    mag_fused: int
    gps_resets: int
    imu_rejected: int
    time_since_gps_fusion_s: float   # inf = never


@dataclass(frozen=True, slots=True)
class EkfSettings:
    """What :meth:`AttitudePositionEkf.configure` derives from the parameters."""

    mag_declination_rad: float       # EKF2_MAG_DECL in rad


class AttitudePositionEkf(ParamStage):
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
        self._align_n = 0
        self._align_acc = [0.0, 0.0, 0.0]
        self._align_gyr = [0.0, 0.0, 0.0]
        self._align_mag = [0.0, 0.0, 0.0]
        self._align_mag_n = 0
        self._baro_sum = 0.0
        self._baro_n = 0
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

    # ------------------------------------------------------------------ FDD hooks
    #: sensors :meth:`exclude` accepts
    EXCLUDABLE = frozenset({"gps", "baro", "mag"})

    def exclude(self, sensor: str, excluded: bool = True) -> None:
        """Stop (or resume) fusing ``sensor`` ("gps", "baro", "mag"). An excluded sensor's
        innovation and test ratio are still computed (so FDD can see it recover); it is
        neither fused nor used for the persistent-rejection resets."""
        if sensor not in self.EXCLUDABLE:
            raise ValueError(f"exclude: unknown sensor {sensor!r} (one of {sorted(self.EXCLUDABLE)})")
        if excluded:
            self.excluded.add(sensor)
        else:
            self.excluded.discard(sensor)

    def reset_bias(self, sensor: str, bias_frd: np.ndarray | None, std: float,
                   att_std_rad: float = 0.0) -> None:
        """Re-estimate an IMU bias after FDD found it changed (``sensor`` "gyro": b_g in rad/s,
        "accel": b_a in m/s^2): set it (None keeps it), decorrelate it from the other states
        and give it the 1-sigma ``std`` (clipped to the covariance bounds), so that the filter
        re-converges in seconds instead of at the bias random walk's pace. ``att_std_rad`` > 0
        also raises the attitude std to at least that (the error accumulated meanwhile)."""
        if sensor not in ("gyro", "accel"):
            raise ValueError(f"reset_bias: sensor must be 'gyro' or 'accel', got {sensor!r}")
        if not (math.isfinite(std) and std > 0.0):
            raise ValueError(f"reset_bias: std must be > 0, got {std}")
        i0, x0 = (_BG, 10) if sensor == "gyro" else (_BA, 13)
        if bias_frd is not None:
            b = np.asarray(bias_frd, dtype=float).reshape(-1)
            if b.shape != (3,) or not np.all(np.isfinite(b)):
                raise ValueError(f"reset_bias: bias must be 3 finite numbers, got {b}")
            self._x[x0:x0 + 3] = b.tolist()
        P = self._P
        for i in range(i0, i0 + 3):
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = std * std
        if att_std_rad > 0.0:
            for i in range(_TH, _TH + 3):
                if P[i, i] < att_std_rad * att_std_rad:
                    k = att_std_rad / math.sqrt(max(P[i, i], 1e-20))
                    P[i, :] *= k
                    P[:, i] *= k
        self._condition()
        self.bias_resets += 1

    def apply_requests(self, requests: Sequence[EstimatorRequest]) -> None:
        """Apply the FDD's requests in order: ``exclude`` / ``include`` a sensor
        (:meth:`exclude`), ``reset_bias`` of the gyro or accel (:meth:`reset_bias`)."""
        for r in requests:
            if r.kind == "exclude":
                self.exclude(r.sensor, True)
            elif r.kind == "include":
                self.exclude(r.sensor, False)
            elif r.kind == "reset_bias":
                if r.att_std_rad is None:
                    self.reset_bias(r.sensor, r.bias_frd, r.std)
                else:
                    self.reset_bias(r.sensor, r.bias_frd, r.std, att_std_rad=r.att_std_rad)
            else:
                raise ValueError(f"apply_requests: unknown request {r.kind!r} ({r.sensor})")

    def health(self) -> EkfHealth:
        """Snapshot of the innovation test ratios and counters."""
        since = (math.inf if self._last_gps_fuse_us is None
                 else (self._now_us - self._last_gps_fuse_us) * 1e-6)
        return EkfHealth(
            timestamp_us=self._now_us, aligned=self.aligned, origin_set=self.origin_set,
            gps_hpos_test_ratio=self.gps_hpos_test_ratio,
            gps_vpos_test_ratio=self.gps_vpos_test_ratio,
            gps_vel_test_ratio=self.gps_vel_test_ratio, baro_test_ratio=self.baro_test_ratio,
            mag_test_ratio=self.mag_test_ratio, gps_hpos_rejected=self.gps_hpos_rejected,
            gps_vpos_rejected=self.gps_vpos_rejected, gps_vel_rejected=self.gps_vel_rejected,
            gps_quality_rejected=self.gps_quality_rejected, baro_rejected=self.baro_rejected,
            mag_rejected=self.mag_rejected, gps_fused=self.gps_fused, baro_fused=self.baro_fused,
            mag_fused=self.mag_fused, gps_resets=self.gps_resets, imu_rejected=self.imu_rejected,
            time_since_gps_fusion_s=since)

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

    # ------------------------------------------------------------------ predict
    def _set_q(self, dt: float) -> None:
        """Q = diag(sg^2 dt I, sa^2 dt I, 0, sbg^2 dt I, sba^2 dt I) (isotropic in NED)."""
        k = self.imu_noise_inflation ** 2 * dt
        kb = self.bias_rw_inflation ** 2 * dt
        qd = self._q_diag
        qd[_TH:_TH + 3] = self.gyro_noise_rad_s_sqrt_hz ** 2 * k
        qd[_V:_V + 3] = self.accel_noise_m_s2_sqrt_hz ** 2 * k
        qd[_P:_P + 3] = 0.0
        qd[_BG:_BG + 3] = self.gyro_bias_rw_rad_s2_sqrt_hz ** 2 * kb
        qd[_BA:_BA + 3] = self.accel_bias_rw_m_s3_sqrt_hz ** 2 * kb
        self._q_dt = dt

    def _predict(self, imu: ImuSample) -> bool:
        """Strapdown: q <- q * Exp(w dt); v <- v + (R (f + dtheta x f / 2) + g) dt;
        p <- p + (v + v') dt / 2; then P <- Phi P Phi^T + Q. False (nothing done) for a
        non-finite sample or a dt outside (0, max_imu_dt_s]."""
        dt = imu.dt_s
        gx, gy, gz = imu.gyro_frd_rad_s.tolist()
        ax, ay, az = imu.accel_frd_m_s2.tolist()
        chk = gx + gy + gz + ax + ay + az
        if chk - chk != 0.0 or not 0.0 < dt <= self.max_imu_dt_s:
            return False
        self._last_gyro = (gx, gy, gz)
        self._last_accel = (ax, ay, az)
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz = self._x
        wx = (gx - bgx) * dt
        wy = (gy - bgy) * dt
        wz = (gz - bgz) * dt
        fx = ax - bax
        fy = ay - bay
        fz = az - baz
        # mean body specific force over the interval (rotation correction)
        mx = fx + 0.5 * (wy * fz - wz * fy)
        my = fy + 0.5 * (wz * fx - wx * fz)
        mz = fz + 0.5 * (wx * fy - wy * fx)
        # R(q) at the start of the interval
        xx = qx * qx; yy = qy * qy; zz = qz * qz
        xy = qx * qy; xz = qx * qz; yz = qy * qz
        wxq = qw * qx; wyq = qw * qy; wzq = qw * qz
        r00 = 1.0 - 2.0 * (yy + zz); r01 = 2.0 * (xy - wzq); r02 = 2.0 * (xz + wyq)
        r10 = 2.0 * (xy + wzq); r11 = 1.0 - 2.0 * (xx + zz); r12 = 2.0 * (yz - wxq)
        r20 = 2.0 * (xz - wyq); r21 = 2.0 * (yz + wxq); r22 = 1.0 - 2.0 * (xx + yy)
        fn = r00 * mx + r01 * my + r02 * mz
        fe = r10 * mx + r11 * my + r12 * mz
        fd = r20 * mx + r21 * my + r22 * mz
        self._f_ned = (fn, fe, fd)
        vn1 = vn + fn * dt
        ve1 = ve + fe * dt
        vd1 = vd + (fd + self.gravity_m_s2) * dt
        pn += 0.5 * (vn + vn1) * dt
        pe += 0.5 * (ve + ve1) * dt
        pd += 0.5 * (vd + vd1) * dt
        # q <- q * Exp(w dt)
        a2 = wx * wx + wy * wy + wz * wz
        c, s = _exp_coeffs(a2)
        dx = wx * s; dy = wy * s; dz = wz * s
        nw = qw * c - qx * dx - qy * dy - qz * dz
        nx = qw * dx + qx * c + qy * dz - qz * dy
        ny = qw * dy - qx * dz + qy * c + qz * dx
        nz = qw * dz + qx * dy - qy * dx + qz * c
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self._x = [nw * inv, nx * inv, ny * inv, nz * inv, vn1, ve1, vd1, pn, pe, pd,
                   bgx, bgy, bgz, bax, bay, baz]
        # covariance
        if dt != self._q_dt:
            self._set_q(dt)
        rn00 = -r00 * dt; rn01 = -r01 * dt; rn02 = -r02 * dt
        rn10 = -r10 * dt; rn11 = -r11 * dt; rn12 = -r12 * dt
        rn20 = -r20 * dt; rn21 = -r21 * dt; rn22 = -r22 * dt
        fnd = fn * dt; fed = fe * dt; fdd = fd * dt
        self._phi_flat.put(self._phi_idx, (
            rn00, rn01, rn02, rn10, rn11, rn12, rn20, rn21, rn22,
            rn00, rn01, rn02, rn10, rn11, rn12, rn20, rn21, rn22,
            fdd, -fed, -fdd, fnd, fed, -fnd,       # -[f]x dt
            dt, dt, dt))
        np.matmul(self._phi, self._P, out=self._tmp)
        np.matmul(self._tmp, self._phi_t, out=self._P)
        self._p_diag += self._q_diag
        return True

    # ------------------------------------------------------------------ delayed states
    def _record(self, t_us: int) -> None:
        """Store (p, v) minus the cumulative correction at time ``t_us``."""
        x = self._x
        c = self._corr
        h = self._buf_head + 1
        if h == len(self._buf_t):
            h = 0
        self._buf_head = h
        self._buf_t[h] = t_us
        self._buf_x[h] = (x[7] - c[0], x[8] - c[1], x[9] - c[2],
                          x[4] - c[3], x[5] - c[4], x[6] - c[5])

    def _delayed(self, t_us: int) -> list[float]:
        """(p, v) at ``t_us`` (linear interpolation in the buffer, corrections applied); the
        oldest stored state if ``t_us`` is older than the buffer, the newest if in the future."""
        bt = self._buf_t
        bx = self._buf_x
        n = len(bt)
        h = self._buf_head
        i = h
        newer = -1
        for _ in range(n):
            if bt[i] <= t_us:
                break
            newer = i
            i = i - 1 if i > 0 else n - 1
        else:
            i = newer  # everything is newer: use the oldest
            newer = -1
        if bt[i] < -(1 << 61):  # reached unfilled slots: use the oldest filled one
            i, newer = (newer if newer >= 0 else h), -1
        a = bx[i]
        if newer >= 0 and bt[newer] > bt[i]:
            b = bx[newer]
            w = (t_us - bt[i]) / (bt[newer] - bt[i])
            s = [a[k] + w * (b[k] - a[k]) for k in range(6)]
        else:
            s = list(a)
        c = self._corr
        return [s[k] + c[k] for k in range(6)]

    # ------------------------------------------------------------------ alignment
    def _align(self, imu: ImuSample, frame: SensorFrame) -> None:
        """Average accel, gyro, mag (and baro) at rest; finish after ``align_time_s``."""
        gx, gy, gz = imu.gyro_frd_rad_s.tolist()
        ax, ay, az = imu.accel_frd_m_s2.tolist()
        chk = gx + gy + gz + ax + ay + az
        if chk - chk != 0.0 or not 0.0 < imu.dt_s <= self.max_imu_dt_s:
            self.imu_rejected += 1
            return
        self._last_gyro = (gx, gy, gz)
        self._last_accel = (ax, ay, az)
        g = self.gravity_m_s2
        at_rest = (gx * gx + gy * gy + gz * gz <= self.align_max_rate_rad_s ** 2
                   and abs(math.sqrt(ax * ax + ay * ay + az * az) - g)
                   <= self.align_max_accel_dev_m_s2)
        if not at_rest or self._align_start_us is None:
            self._align_start_us = imu.timestamp_us
            self._align_n = 0
            self._align_acc = [0.0, 0.0, 0.0]
            self._align_gyr = [0.0, 0.0, 0.0]
            self._align_mag = [0.0, 0.0, 0.0]
            self._align_mag_n = 0
            self._baro_sum = 0.0
            self._baro_n = 0
            if not at_rest:
                return
        acc = self._align_acc
        gyr = self._align_gyr
        acc[0] += ax; acc[1] += ay; acc[2] += az
        gyr[0] += gx; gyr[1] += gy; gyr[2] += gz
        self._align_n += 1
        if frame.mag is not None:
            mx, my, mz = frame.mag.field_frd_gauss.tolist()
            m = self._align_mag
            m[0] += mx; m[1] += my; m[2] += mz
            self._align_mag_n += 1
        if frame.baro is not None:
            self._baro_sum += isa_altitude_m(frame.baro.pressure_pa)
            self._baro_n += 1
        span_s = self._align_n * imu.dt_s
        if span_s + 1e-9 >= self.align_time_s and self._align_mag_n > 0:
            self._finish_alignment(imu.dt_s)

    def _finish_alignment(self, dt: float) -> None:
        n = self._align_n
        ax, ay, az = (v / n for v in self._align_acc)
        mx, my, mz = (v / self._align_mag_n for v in self._align_mag)
        roll = math.atan2(-ay, -az)
        pitch = math.atan2(ax, math.sqrt(ay * ay + az * az))
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        # field de-rotated by pitch and roll (yaw-zero level frame)
        hx = cp * mx + sp * (sr * my + cr * mz)
        hy = cr * my - sr * mz
        yaw = _wrap_pi(self.mag_declination_rad - math.atan2(hy, hx))
        cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        cr2, sr2 = math.cos(0.5 * roll), math.sin(0.5 * roll)
        cp2, sp2 = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
        qw = cr2 * cp2 * cy + sr2 * sp2 * sy
        qx = sr2 * cp2 * cy - cr2 * sp2 * sy
        qy = cr2 * sp2 * cy + sr2 * cp2 * sy
        qz = cr2 * cp2 * sy - sr2 * sp2 * cy
        if self.align_gyro_bias_at_rest:
            bg = [v / n for v in self._align_gyr]
            # std of the mean of n samples of white noise (rate noise = density * sqrt(rate))
            sg = self.gyro_noise_rad_s_sqrt_hz * math.sqrt(1.0 / dt) / math.sqrt(n)
            bg_std = max(3.0 * sg, 0.05 * self.gyro_bias_init_rad_s, 1e-5)
        else:
            bg = [0.0, 0.0, 0.0]
            bg_std = max(self.gyro_bias_init_rad_s, 1e-5)
        self._x = [qw, qx, qy, qz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] + bg + [0.0, 0.0, 0.0]
        P = self._P
        P[:] = 0.0
        d = self._p_diag
        d[_TH:_TH + 2] = self.init_tilt_std_rad ** 2
        d[_TH + 2] = self.init_yaw_std_rad ** 2
        d[_V:_V + 3] = self.init_vel_std_m_s ** 2
        d[_P:_P + 3] = self.init_pos_std_m ** 2
        d[_BG:_BG + 3] = bg_std ** 2
        d[_BA:_BA + 3] = max(self.accel_bias_init_m_s2, 1e-4) ** 2
        self._baro_ref_m = self._baro_sum / self._baro_n if self._baro_n else math.nan
        self._corr = [0.0] * 6
        self.aligned = True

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

    # GPS --------------------------------------------------------------
    def _gps_ok(self, g: GpsSample) -> bool:
        """PX4-like quality checks: 3D fix, satellites, accuracies, finite values."""
        vs = sum(g.vel_ned_m_s.tolist())
        return (vs - vs == 0.0 and g.fix_type >= 3 and g.satellites_used >= self.gps_min_sats
                and math.isfinite(g.lat_deg) and math.isfinite(g.lon_deg)
                and math.isfinite(g.alt_amsl_m) and g.eph_m <= self.gps_max_eph_m
                and g.epv_m <= self.gps_max_epv_m
                and g.speed_accuracy_m_s <= self.gps_max_sacc_m_s)

    def _gps_quality(self, g: GpsSample) -> bool:
        """Track how long the GPS has passed its checks; True if this sample passes."""
        if self._gps_ok(g):
            if self._gps_good_since_us is None:
                self._gps_good_since_us = g.timestamp_us
            return True
        self._gps_good_since_us = None
        return False

    def _handle_gps(self, g: GpsSample) -> bool:
        ok = self._gps_quality(g)
        if not ok:
            if self.origin_set:
                self.gps_quality_rejected += 1
            return False
        if not self.origin_set:
            if g.timestamp_us - self._gps_good_since_us >= self.gps_good_time_s * 1e6:
                self._set_origin(g)
            return False
        return self._fuse_gps(g)

    def _gps_r(self, g: GpsSample) -> tuple[float, float, float]:
        """Measurement variances (horizontal pos, vertical pos, velocity) from the receiver's
        accuracy figures, floored; NaN/0 accuracies fall back to the data-sheet figures."""
        eph = g.eph_m if g.eph_m > 0.0 else self.gps_horizontal_std_m
        epv = g.epv_m if g.epv_m > 0.0 else self.gps_vertical_std_m
        sacc = g.speed_accuracy_m_s if g.speed_accuracy_m_s > 0.0 else self.gps_velocity_std_m_s
        rh = max(eph, self.gps_pos_noise_floor_m) ** 2
        rv = max(epv, self.gps_pos_noise_floor_m) ** 2
        rs = max(sacc, self.gps_vel_noise_floor_m_s) ** 2
        return rh, rv, rs

    def _set_origin(self, g: GpsSample) -> None:
        """Origin = this fix (lat/lon) at the current down position; reset p_h and v to GPS."""
        t_fix = g.timestamp_us - int(round(g.delay_s * 1e6))
        past = self._delayed(t_fix)
        self._frame = LocalFrame(g.lat_deg, g.lon_deg, g.alt_amsl_m + past[2])
        self.origin_set = True
        vn, ve, vd = g.vel_ned_m_s.tolist()
        self._reset_to_gps(past, (0.0, 0.0), (vn, ve, vd), g, reset_vel=True)
        self._last_gps_fuse_us = self._now_us
        self._hpos_fail_since_us = None
        self._vel_fail_since_us = None

    def _reset_to_gps(self, past: list[float], z_h: tuple[float, float],
                      z_v: tuple[float, float, float], g: GpsSample, reset_vel: bool) -> None:
        """Reset the horizontal position (and velocity) so the delayed state matches GPS."""
        x = self._x
        c = self._corr
        rh, _, rs = self._gps_r(g)
        P = self._P
        for k in range(2):
            delta = z_h[k] - past[k]
            x[7 + k] += delta
            c[k] += delta
            i = _P + k
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = rh
        if reset_vel:
            for k in range(3):
                delta = z_v[k] - past[3 + k]
                x[4 + k] += delta
                c[3 + k] += delta
                i = _V + k
                P[i, :] = 0.0
                P[:, i] = 0.0
                P[i, i] = rs
        self.gps_resets += 1

    def _fuse_gps(self, g: GpsSample) -> bool:
        """Gate horizontal position (2 dof), vertical position (1), velocity (3); fuse the
        groups that pass in one block update."""
        frame = self._frame
        zn, ze, zd = frame.to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m)
        zvn, zve, zvd = g.vel_ned_m_s.tolist()
        past = self._delayed(g.timestamp_us - int(round(g.delay_s * 1e6)))
        yn, ye, yd = zn - past[0], ze - past[1], zd - past[2]
        yvn, yve, yvd = zvn - past[3], zve - past[4], zvd - past[5]
        rh, rv, rs = self._gps_r(g)
        P = self._P
        now = self._now_us
        # horizontal position: d^2 = y^T S^-1 y, S 2x2
        (s00, s01), (s10, s11) = P[_P:_P + 2, _P:_P + 2].tolist()
        s00 += rh
        s11 += rh
        s01 = 0.5 * (s01 + s10)
        det = s00 * s11 - s01 * s01
        d2 = (yn * yn * s11 - 2.0 * yn * ye * s01 + ye * ye * s00) / det
        self.gps_hpos_test_ratio = hr = d2 / self._gate_2
        # vertical
        sv = float(P[_P + 2, _P + 2]) + rv
        self.gps_vpos_test_ratio = vr = yd * yd / sv / self._gate_1
        # velocity: S 3x3, d^2 by the explicit inverse (cofactors)
        (a, b, c), (_, e, f), (_, _, i) = P[_V:_V + 3, _V:_V + 3].tolist()
        a += rs; e += rs; i += rs
        c00 = e * i - f * f; c01 = c * f - b * i; c02 = b * f - c * e
        c11 = a * i - c * c; c12 = b * c - a * f; c22 = a * e - b * b
        det3 = a * c00 + b * c01 + c * c02
        d2v = (yvn * (c00 * yvn + c01 * yve + c02 * yvd) + yve * (c01 * yvn + c11 * yve + c12 * yvd)
               + yvd * (c02 * yvn + c12 * yve + c22 * yvd)) / det3
        self.gps_vel_test_ratio = sr = d2v / self._gate_3
        if "gps" in self.excluded:
            return False
        if self._last_gps_fuse_us is not None \
                and now - self._last_gps_fuse_us > self.no_aid_timeout_s * 1e6:
            # GPS back after dead reckoning: reset position and velocity to it (PX4 does the
            # same when aiding resumes), instead of waiting for the rejection timeout
            self._reset_to_gps(past, (zn, ze), (zvn, zve, zvd), g, reset_vel=True)
            self._hpos_fail_since_us = None
            self._vel_fail_since_us = None
            self._last_gps_fuse_us = now
            return True

        idx: list[int] = []
        y: list[float] = []
        r: list[float] = []
        if sr <= 1.0:
            idx += [_V, _V + 1, _V + 2]; y += [yvn, yve, yvd]; r += [rs, rs, rs]
            self._vel_fail_since_us = None
        else:
            self.gps_vel_rejected += 1
            if self._vel_fail_since_us is None:
                self._vel_fail_since_us = now
        if hr <= 1.0:
            idx += [_P, _P + 1]; y += [yn, ye]; r += [rh, rh]
            self._hpos_fail_since_us = None
        else:
            self.gps_hpos_rejected += 1
            if self._hpos_fail_since_us is None:
                self._hpos_fail_since_us = now
        if vr <= 1.0:
            idx.append(_P + 2); y.append(yd); r.append(rv)
        else:
            self.gps_vpos_rejected += 1
        if idx:
            self._fuse_block(idx, y, r)
            self.gps_fused += 1
            self._last_gps_fuse_us = now
        # persistent rejection: the filter has lost GPS, reset to it (PX4 does the same)
        timeout = self.gps_reset_timeout_s * 1e6
        if self._hpos_fail_since_us is not None and now - self._hpos_fail_since_us > timeout:
            reset_vel = (self._vel_fail_since_us is not None
                         and now - self._vel_fail_since_us > timeout)
            self._reset_to_gps(self._delayed(g.timestamp_us - int(round(g.delay_s * 1e6))),
                               (zn, ze), (zvn, zve, zvd), g, reset_vel)
            self._hpos_fail_since_us = None
            if reset_vel:
                self._vel_fail_since_us = None
            self._last_gps_fuse_us = now
            return True
        return bool(idx)

    # baro -------------------------------------------------------------
    def _fuse_baro(self, pressure_pa: float) -> bool:
        """z = h_isa(p) - h_ref = -p_d + noise; H = -1 at p_d."""
        if not math.isfinite(pressure_pa) or pressure_pa <= 0.0:
            return False
        h = isa_altitude_m(pressure_pa)
        pd = self._x[9]
        if self._baro_ref_m != self._baro_ref_m:  # NaN: no baro during alignment
            self._baro_ref_m = h + pd
            return False
        y = (h - self._baro_ref_m) + pd
        sigma = max(self.baro_noise_pa * isa_height_per_pa(pressure_pa), self.baro_noise_floor_m)
        P = self._P
        s = float(P[_P + 2, _P + 2]) + sigma * sigma
        self.baro_test_ratio = y * y / s / self._gate_baro
        if "baro" in self.excluded:
            return False
        if not self.baro_test_ratio <= 1.0:       # NaN is rejected too
            self.baro_rejected += 1
            now = self._now_us
            if self._baro_fail_since_us is None:
                self._baro_fail_since_us = now
            elif now - self._baro_fail_since_us > self.baro_reset_timeout_s * 1e6:
                # persistent rejection: the height has diverged; reset it to the baro (PX4's
                # height reset), decorrelating it from the other states
                self._x[9] = -(h - self._baro_ref_m)
                P[_P + 2, :] = 0.0
                P[:, _P + 2] = 0.0
                P[_P + 2, _P + 2] = sigma * sigma
                self.baro_resets += 1
                self._baro_fail_since_us = None
                return True
            return False
        self._baro_fail_since_us = None
        self._fuse_scalar(-P[:, _P + 2], s, y)
        self.baro_fused += 1
        return True

    # mag --------------------------------------------------------------
    def _fuse_mag(self, field_frd: np.ndarray) -> bool:
        """Heading: m' = R m_b; y = decl - atan2(m'_e, m'_n); fused as a pure yaw observation,
        H_theta = [0, 0, 1] (rotation about NED down), as PX4 ekf2 fuses mag heading, so that
        magnetic errors cannot tilt the attitude. (The full Jacobian couples the tilt through
        the inclination, -m'_d m'_n / m_h^2 ~ 2 at Zurich; in closed-loop flights it let the
        heading updates drag pitch by ~1.2 deg into a false accel bias: measured, seed 0.)"""
        bx, by, bz = field_frd.tolist()
        qw, qx, qy, qz = self._x[0], self._x[1], self._x[2], self._x[3]
        xx = qx * qx; yy = qy * qy; zz = qz * qz
        xy = qx * qy; xz = qx * qz; yz = qy * qz
        wxq = qw * qx; wyq = qw * qy; wzq = qw * qz
        mn = (1.0 - 2.0 * (yy + zz)) * bx + 2.0 * (xy - wzq) * by + 2.0 * (xz + wyq) * bz
        me = 2.0 * (xy + wzq) * bx + (1.0 - 2.0 * (xx + zz)) * by + 2.0 * (yz - wxq) * bz
        md = 2.0 * (xz - wyq) * bx + 2.0 * (yz + wxq) * by + (1.0 - 2.0 * (xx + yy)) * bz
        mh2 = mn * mn + me * me
        if not (mh2 > 0.01 * (mh2 + md * md)):   # horizontal field < 10 % of the total
            return False
        y = _wrap_pi(self.mag_declination_rad - math.atan2(me, mn))
        h0 = 0.0
        h1 = 0.0
        P = self._P
        pht = P[:, 0] * h0 + P[:, 1] * h1 + P[:, 2]
        sigma = max(self.mag_noise_gauss / math.sqrt(mh2), self.mag_heading_noise_floor_rad)
        s = float(h0 * pht[0] + h1 * pht[1] + pht[2]) + sigma * sigma
        self.mag_test_ratio = y * y / s / self._gate_mag
        if "mag" in self.excluded:
            return False
        if not self.mag_test_ratio <= 1.0:
            self.mag_rejected += 1
            return False
        self._fuse_scalar(pht, s, y)
        self.mag_fused += 1
        return True

    # no aiding --------------------------------------------------------
    def _fuse_fake_pos(self, now_us: int) -> bool:
        """Without GPS: fuse the held horizontal position (bounds P, keeps the tilt honest)."""
        if now_us - self._last_fake_us < self.fake_pos_interval_s * 1e6:
            return False
        self._last_fake_us = now_us
        x = self._x
        if self._fake_pos is None:
            self._fake_pos = (x[7], x[8])
        sig = self.fake_pos_noise_m if not self.origin_set else self.fake_pos_noise_inflight_m
        r = sig * sig
        self._fuse_block([_P, _P + 1], [self._fake_pos[0] - x[7], self._fake_pos[1] - x[8]], [r, r])
        return True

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


__all__ = ["AttitudePositionEkf", "EkfHealth"]
