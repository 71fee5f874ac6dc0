"""Sensor FDD: detect, isolate and exclude or compensate sensor faults.

Adapted from Nabil, Sobaih & Abou Zalam, "Active Fault Tolerant Control of Unmanned Underwater
Vehicles", Int. J. Automation and Power Engineering 2(3), 2013, which isolates faults with a
bank of filters whose structured residuals each see some faults and not others: a group filter says "something in the sensor group", per-unit filters say which.
A multirotor has one instance of each sensor, so the bank here is built from the redundancy the
stack really has, one residual family per sensor plus the EKF as the group filter:

======================  ==========================================  =================  ========
residual                what it is                                  sensitive to       set time
======================  ==========================================  =================  ========
``*_dropout``           non-finite IMU sample / no baro, mag sample  that sensor        SET / -
                        for FD_SNS_TOUT
``gps_lost``            no usable fix (3D, finite) for FD_GPS_TOUT  gps                0
``*_stuck``             FD_STUCK_N identical consecutive samples of  that sensor        SET
                        a noisy sensor (noise makes equality ~0 prob.)
``gyro/accel_noise``    third difference / its white-noise std,     that IMU sensor    SET
                        RMS over 0.5 s, > FD_NOISE_K
``gyro/accel_step``     jump between two local quadratic fits       that IMU sensor    event
``gps/baro/mag_innov``  EKF innovation test ratio > 1 while the     that aiding sensor INNOV
                        other aiding sensors agree
``inertial``            two or more aiding innovations fail at once  the IMU (group,   INNOV
                                                                    not isolated)
======================  ==========================================  =================  ========

The step residual (a bias step in a gyro or accelerometer axis). A physical body rate or
specific force is continuous (inertia, motor lag), a bias step is a jump. Over a window of 2N
samples, a quadratic is fitted to each half; the jump ``d`` is the difference of the two fits
extrapolated to the middle (a fixed linear combination ``d = w . y``). Its t statistic is
``z = d / (sigma ||w|| max(q, 1))`` with ``sigma`` the data-sheet noise per sample
(density * sqrt(rate)) and ``q`` the residual std of the two fits over ``sigma``: a manoeuvre the
quadratics cannot follow raises ``q`` and so cannot pass for a step (measured on the square
flight: max z 5.5; a 0.05 rad/s gyro step gives z ~ 13 at N = 16). A step is declared at the
peak of z above FD_STEP_K, i.e. N + 1 ticks after it happened (68 ms at 250 Hz), and its size
``d`` is the bias-change estimate: the FDD requests the EKF's bias re-estimate (set to b + d,
its covariance re-opened: an ``EstimatorRequest("reset_bias", ...)`` the loop applies with
``AttitudePositionEkf.apply_requests``) and the filter refines it. The noise-level (burst) residual is the third difference of each axis (blind to any quadratic
over 4 samples, std sqrt(20) sigma for white noise), mean square over 0.5 s against the data
sheet's. Both only in the air and above 1 m (touchdown and ground contact make jumps); the
innovation residuals too (on the ground the EKF dead-reckons against the contact forces: its
velocity drifted ~0.6 m/s^2 after touchdown until the GPS gate failed, a false GPS fault).

Innovation residuals come from the EKF's gates (``*_test_ratio`` = d^2 / gate, the
:class:`EkfHealth` topic). A single
aiding sensor's fault moves its own innovation only; an inertial error moves several at once
(the IMU predicts all of them): isolation by that signature. Baro and mag faults found on their
own data (dropout, stuck, innovation) exclude the sensor from fusion (an ``"exclude"`` request;
``"include"`` when the fault clears); GPS needs no exclusion (no data when lost; the EKF's gate rejects bad fixes).

Debounce per residual: raw > threshold for the set time sets it, quiet for FD_SNS_CLR_T clears
it. A sensor is isolated while any of its residuals is set; ``group_fault`` = any residual set.
No truth, no clock reads: the frame, the estimate and the EKF's health only. Without an
estimator (``ekf_health`` None) nothing is requested: a bias step is only reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np

from ftcstack.config import AirframeConfig
from ftcstack.estimation.ekf import EkfHealth
from ftcstack.params import ParamStage
from ftcstack.topics import EstimatorRequest, SensorFrame, StateEstimate

#: sensor names, in report order
SENSORS: tuple[str, ...] = ("gyro", "accel", "gps", "baro", "mag")

#: residual channels: (name, sensor or "" for the unisolated group residual, set-time class)
CHANNELS: tuple[tuple[str, str, str], ...] = (
    ("gyro_dropout", "gyro", "raw"), ("gyro_stuck", "gyro", "raw"),
    ("gyro_noise", "gyro", "raw"), ("gyro_step", "gyro", "event"),
    ("accel_dropout", "accel", "raw"), ("accel_stuck", "accel", "raw"),
    ("accel_noise", "accel", "raw"), ("accel_step", "accel", "event"),
    ("gps_lost", "gps", "event"), ("gps_innov", "gps", "innov"),
    ("baro_dropout", "baro", "event"), ("baro_stuck", "baro", "raw"),
    ("baro_innov", "baro", "innov"),
    ("mag_dropout", "mag", "event"), ("mag_stuck", "mag", "raw"), ("mag_innov", "mag", "innov"),
    ("inertial", "", "innov"),
)
_IDX = {name: i for i, (name, _, _) in enumerate(CHANNELS)}
#: channels whose fault excludes the sensor from fusion
_EXCLUDING = {"baro": ("baro_dropout", "baro_stuck", "baro_innov"),
              "mag": ("mag_dropout", "mag_stuck", "mag_innov")}


@dataclass(frozen=True, slots=True)
class SensorDiagnosis:
    """One tick of sensor FDD. ``isolated``: sensor names (see :data:`SENSORS`) with a fault
    set; ``channels``: the residuals set; ``excluded``: sensors the EKF does not fuse now;
    ``gps_lost``: no usable GPS (lost or isolated), the commander's position-loss input."""

    detected: bool
    group_fault: bool
    isolated: tuple[str, ...]
    channels: tuple[str, ...] = ()
    excluded: tuple[str, ...] = ()
    gps_lost: bool = False


def _side_weights(n: int, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For a window of 2n samples: jump weights w (d = w . y, right fit minus left fit at the
    middle) and orthonormal bases of the order-``order`` polynomials on each half."""
    tl = np.arange(-n, 0, dtype=float) + 0.5
    tr = np.arange(0, n, dtype=float) + 0.5
    vl = np.vander(tl, order + 1)
    vr = np.vander(tr, order + 1)
    w = np.concatenate([-np.linalg.pinv(vl)[-1], np.linalg.pinv(vr)[-1]])
    ql = np.zeros((2 * n, order + 1))
    qr = np.zeros((2 * n, order + 1))
    ql[:n] = np.linalg.qr(vl)[0]
    qr[n:] = np.linalg.qr(vr)[0]
    return w, ql, qr


class ImuStepMonitor:
    """Jump (bias step) and noise-level residuals of the 6 IMU axes [gyro xyz, accel xyz]
    from two local quadratic fits over a sliding window of 2N samples (see module doc).

    Per tick one (6, 2N) x (2N, 7) product on a doubled ring buffer (no copies) gives the jumps
    ``d``; the fit residual ratio ``q`` is refreshed every ``Q_EVERY`` ticks, and at once
    whenever a jump is large enough to be tested; the noise level every 2nd tick.
    """

    ORDER = 2
    NOISE_TAU_S = 0.5
    Q_EVERY = 8

    def __init__(self, half_window: int, sigma: np.ndarray, dt_s: float,
                 tested: tuple[bool, ...] = (True,) * 6) -> None:
        n = int(half_window)
        if n < self.ORDER + 2:
            raise ValueError(f"step detector half-window must be >= {self.ORDER + 2}, got {n}")
        self.n = n
        self.length = 2 * n
        w, ql, qr = _side_weights(n, self.ORDER)
        self.basis = np.column_stack([w, ql, qr])               # (2N, 7)
        self.sigma = np.asarray(sigma, dtype=float)            # (6,) per-sample noise std
        self.w_norm = float(np.linalg.norm(w))
        #: 1 / (sigma ||w||) per axis; 0 for an axis not tested for steps
        self.z_scale = [1.0 / (s * self.w_norm) if t else 0.0
                        for s, t in zip(self.sigma.tolist(), tested)]
        self._sigma_l = self.sigma.tolist()
        self.resid_dof = 2.0 * (n - self.ORDER - 1)
        self.alpha = min(1.0, 2.0 * dt_s / self.NOISE_TAU_S)   # noise updated every 2nd tick
        sg, sa = float(self.sigma[0]), float(self.sigma[3])
        self._noise_scale2 = (1.0 / (60.0 * sg * sg), 1.0 / (60.0 * sa * sa))  # 3 axes x 20 s^2
        self.buf = np.zeros((6, 2 * self.length))
        self.head = -1
        self.filled = 0
        self._since_q = 0
        self.noise_ratio2 = [1.0, 1.0]                         # low-passed q^2, gyro / accel
        self.m = np.zeros((6, 7))
        self.d = [0.0] * 6
        self.q = [1.0] * 6

    def reset(self) -> None:
        """Forget the window (after a gap: the signal may have moved meanwhile)."""
        self.filled = 0

    def push(self, y6: tuple[float, ...]) -> bool:
        """Add one sample; True when the window is full and ``d`` is fresh."""
        L = self.length
        h = self.head + 1
        if h == L:
            h = 0
        self.head = h
        buf = self.buf
        col = buf[:, h]
        col[:] = y6
        buf[:, h + L] = col
        if self.filled < L:
            self.filled += 1
            if self.filled < L:
                return False
        self._win = buf[:, h + 1:h + 1 + L]
        self.m = m = self._win @ self.basis                    # (6, 7)
        self.d = m[:, 0].tolist()
        self._since_q += 1
        if self._since_q >= self.Q_EVERY:
            self.update_q()
        if self._since_q & 1:
            self._update_noise(buf[:, h + L - 3:h + L + 1])
        return True

    #: third difference y_k - 3 y_k-1 + 3 y_k-2 - y_k-3: blind to any quadratic over 4 samples,
    #: white noise of std sigma gives std sqrt(20) sigma
    _D3 = np.array([-1.0, 3.0, -3.0, 1.0])

    def _update_noise(self, last4: np.ndarray) -> None:
        """Noise-level residual: low-passed (third difference / (sqrt(20) sigma))^2 per sensor."""
        e = (last4 @ self._D3).tolist()
        s2 = self._noise_scale2
        nr = self.noise_ratio2
        a = self.alpha
        nr[0] += a * ((e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) * s2[0] - nr[0])
        nr[1] += a * ((e[3] * e[3] + e[4] * e[4] + e[5] * e[5]) * s2[1] - nr[1])

    def update_q(self) -> None:
        """Residual std of the two fits over the data-sheet noise, per axis."""
        self._since_q = 0
        energy = np.einsum("ij,ij->i", self._win, self._win).tolist()
        inv_dof = 1.0 / self.resid_dof
        q = []
        for e, row, s in zip(energy, self.m.tolist(), self._sigma_l):
            r = e - (row[1] * row[1] + row[2] * row[2] + row[3] * row[3] + row[4] * row[4]
                     + row[5] * row[5] + row[6] * row[6])
            q.append(math.sqrt(r * inv_dof) / s if r > 0.0 else 0.0)
        self.q = q

    def z(self, k: int) -> list[float]:
        """t statistics of the jumps of sensor ``k`` (0 gyro, 1 accel), q floored at 1."""
        d, q, s = self.d, self.q, self.z_scale
        return [d[i] * s[i] / (q[i] if q[i] > 1.0 else 1.0) for i in range(3 * k, 3 * k + 3)]

    def z_bound(self, k: int) -> float:
        """max |z| over sensor ``k``'s axes with q = 1 (an upper bound of the t statistic)."""
        d, s = self.d, self.z_scale
        i = 3 * k                                   # unrolled: this runs twice a tick
        return max(abs(d[i] * s[i]), abs(d[i + 1] * s[i + 1]), abs(d[i + 2] * s[i + 2]))


class _StepEvent:
    """Peak picking of one sensor's step statistic: armed above the threshold, committed the
    tick the peak has passed, then locked out for one window length."""

    __slots__ = ("best_z", "best_d", "lockout")

    def __init__(self) -> None:
        self.best_z = 0.0
        self.best_d: np.ndarray | None = None
        self.lockout = 0


@dataclass(frozen=True, slots=True)
class SensorFddSettings:
    """What :meth:`SensorFdd.configure` derives from the FD_SNS_* / FD_* sensor parameters and
    the airframe's IMU figures (per-sample noise std = density x sqrt(rate))."""

    dt_s: float
    gyro_sigma_rad_s: float
    accel_sigma_m_s2: float
    gyro_bias_init_rad_s: float
    accel_bias_init_m_s2: float
    step_k: float                    #: FD_STEP_K
    step_half_window: int            #: FD_STEP_WIN
    noise_k2: float                  #: FD_NOISE_K^2
    stuck_n: int                     #: FD_STUCK_N
    gps_timeout_us: int              #: FD_GPS_TOUT
    sensor_timeout_us: int           #: FD_SNS_TOUT
    act: bool                        #: FD_SNS_ACT
    set_us: tuple[int, ...]          #: per channel: FD_SNS_SET_T, 0 or FD_INNOV_SET_T
    clr_us: int                      #: FD_SNS_CLR_T


class SensorFdd(ParamStage):
    """Sensor residuals, debounce, isolation, exclusion/compensation (see module doc)."""

    PARAMS: ClassVar[tuple[str, ...]] = (
        "FD_SNS_SET_T", "FD_SNS_CLR_T", "FD_INNOV_SET_T", "FD_STEP_K", "FD_STEP_WIN",
        "FD_NOISE_K", "FD_STUCK_N", "FD_GPS_TOUT", "FD_SNS_TOUT", "FD_SNS_ACT")

    #: IMU step and noise tests only above this estimated height over the origin (the takeoff
    #: point; no distance sensor): touchdown and ground contact make real jumps
    GROUND_M = 1.0

    def __init__(self, airframe: AirframeConfig, params: Mapping[str, float]) -> None:
        imu = airframe.sensors.imu
        if not (imu.rate_hz > 0 and imu.gyro_noise_rad_s_sqrt_hz > 0
                and imu.accel_noise_m_s2_sqrt_hz > 0):
            raise ValueError("SensorFdd: imu rate and IMU noise figures must be > 0")
        self.airframe = airframe
        self.events: list[str] = []
        #: requests to the estimator made this tick (bias resets, exclusions), in order
        self.requests: list[EstimatorRequest] = []
        self.imu: ImuStepMonitor | None = None
        n_ch = len(CHANNELS)
        self._prev_raw: set[int] = set()
        self._rise_us = [0] * n_ch
        self._fall_us = [0] * n_ch
        self._active: set[int] = set()
        self._steps = (_StepEvent(), _StepEvent())
        self._prev_imu: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self._stuck = {"gyro": 0, "accel": 0, "baro": 0, "mag": 0}
        self._prev_baro = math.nan
        self._prev_mag: tuple[float, ...] | None = None
        self._last_gps_us: int | None = None
        self._last_baro_us: int | None = None
        self._last_mag_us: int | None = None
        self._excluded: set[str] = set()
        self.last = SensorDiagnosis(False, False, ())
        #: the latest bias step estimates (FRD), for logs and tests
        self.last_step: dict[str, np.ndarray] = {}
        self.configure(params)

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params: Mapping[str, float]) -> "SensorFdd":
        """Noise figures from the airframe's ``sensors`` block, thresholds from the FD_ params."""
        return cls(airframe, params)

    def configure(self, params: Mapping[str, float]) -> None:
        """Settings from the parameters; a new FD_STEP_WIN rebuilds the step detector (its
        window restarts)."""
        imu = self.airframe.sensors.imu
        root_rate = math.sqrt(imu.rate_hz)
        p = params
        cls_set = {"raw": p["FD_SNS_SET_T"], "event": 0.0, "innov": p["FD_INNOV_SET_T"]}
        self.settings = s = SensorFddSettings(
            dt_s=1.0 / imu.rate_hz,
            gyro_sigma_rad_s=imu.gyro_noise_rad_s_sqrt_hz * root_rate,
            accel_sigma_m_s2=imu.accel_noise_m_s2_sqrt_hz * root_rate,
            gyro_bias_init_rad_s=float(imu.gyro_bias_init_rad_s),
            accel_bias_init_m_s2=float(imu.accel_bias_init_m_s2),
            step_k=float(p["FD_STEP_K"]), step_half_window=int(p["FD_STEP_WIN"]),
            noise_k2=float(p["FD_NOISE_K"]) ** 2, stuck_n=int(p["FD_STUCK_N"]),
            gps_timeout_us=int(p["FD_GPS_TOUT"] * 1e6),
            sensor_timeout_us=int(p["FD_SNS_TOUT"] * 1e6), act=bool(p["FD_SNS_ACT"]),
            set_us=tuple(int(cls_set[c] * 1e6) for _, _, c in CHANNELS),
            clr_us=int(p["FD_SNS_CLR_T"] * 1e6))
        if self.imu is None or self.imu.n != s.step_half_window:
            # the body-z specific force is the collective thrust: it changes as fast as the
            # motors (a thrust step through the motor lag is not smooth enough over a few ticks
            # to be told from a bias step), so the accelerometer's z axis is not step-tested (an
            # accel z bias shows in the baro and GPS height innovations together: 'inertial')
            self.imu = ImuStepMonitor(s.step_half_window,
                                      np.array([s.gyro_sigma_rad_s] * 3 + [s.accel_sigma_m_s2] * 3),
                                      s.dt_s, tested=(True, True, True, True, True, False))

    # ------------------------------------------------------------------ the stage
    def step(self, now_us: int, frame: SensorFrame, est: StateEstimate | None,
             ekf_health: EkfHealth | None, in_air: bool) -> SensorDiagnosis:
        """One tick: residuals from ``frame`` and the EKF's health (None = no estimator: nothing
        is requested of it), debounce, act (``requests``), report."""
        self.requests.clear()
        raw: set[int] = set()
        self._imu_residuals(now_us, frame, est, ekf_health, in_air, raw)
        # innovations only in the air above GROUND_M: on the ground the contact forces hold the
        # vehicle while the EKF still dead-reckons (measured: its velocity drifts ~0.6 m/s^2
        # after touchdown until the GPS gate fails, a false "gps inconsistent")
        airborne = in_air and est is not None and -float(est.pos_ned_m[2]) > self.GROUND_M
        self._aiding_residuals(now_us, frame, ekf_health, raw, airborne)
        changed = self._debounce(now_us, raw)
        return self._diagnose(now_us, ekf_health, changed)

    # ------------------------------------------------------------------ IMU
    def _imu_residuals(self, now_us: int, frame: SensorFrame, est: StateEstimate | None,
                       ekf_health: EkfHealth | None, in_air: bool, raw: set[int]) -> None:
        g = frame.imu.gyro_frd_rad_s
        a = frame.imu.accel_frd_m_s2
        gt = tuple(g.tolist())
        at = tuple(a.tolist())
        sg, sa = sum(gt), sum(at)
        g_ok, a_ok = sg - sg == 0.0, sa - sa == 0.0           # all finite
        if not g_ok:
            raw.add(_IDX["gyro_dropout"])
        if not a_ok:
            raw.add(_IDX["accel_dropout"])
        prev = self._prev_imu
        st = self._stuck
        st["gyro"] = st["gyro"] + 1 if (g_ok and prev is not None and gt == prev[0]) else 0
        st["accel"] = st["accel"] + 1 if (a_ok and prev is not None and at == prev[1]) else 0
        self._prev_imu = (gt, at)
        n_stuck = self.settings.stuck_n - 1                             # n identical = n - 1 repeats
        if st["gyro"] >= n_stuck:
            raw.add(_IDX["gyro_stuck"])
        if st["accel"] >= n_stuck:
            raw.add(_IDX["accel_stuck"])
        if not (g_ok and a_ok):
            self.imu.reset()
            return
        mon = self.imu
        if not mon.push(gt + at):
            return
        # ground contact and touchdown make real jumps: test only in the air, above GROUND_M
        in_air = in_air and est is not None and -float(est.pos_ned_m[2]) > self.GROUND_M
        nr = mon.noise_ratio2
        noisy = (in_air and nr[0] > self.settings.noise_k2, in_air and nr[1] > self.settings.noise_k2)
        if noisy[0]:
            raw.add(_IDX["gyro_noise"])
        if noisy[1]:
            raw.add(_IDX["accel_noise"])
        k_thr = self.settings.step_k
        for k, name in ((0, "gyro"), (1, "accel")):
            ev = self._steps[k]
            if ev.lockout > 0:
                ev.lockout -= 1
                continue
            if not in_air or noisy[k] or st[name] or est is None:
                ev.best_d = None
                continue
            if mon.z_bound(k) <= k_thr and ev.best_d is None:
                continue                                       # fast path: nothing to test
            if mon._since_q:
                mon.update_q()
            z = mon.z(k)
            zmax = max(abs(v) for v in z)
            if zmax > k_thr and (ev.best_d is None or zmax > ev.best_z):
                ev.best_z = zmax
                d = mon.d[3 * k:3 * k + 3]
                ev.best_d = np.array([di if abs(zi) > 0.5 * k_thr else 0.0
                                      for di, zi in zip(d, z)])
            elif ev.best_d is not None:                        # peak passed: commit
                raw.add(_IDX[f"{name}_step"])
                self._on_step(name, ev.best_d, ev.best_z, est, ekf_health is not None)
                ev.best_d = None
                ev.lockout = mon.length

    def _on_step(self, name: str, d: np.ndarray, z: float, est: StateEstimate,
                 has_estimator: bool) -> None:
        """A bias step of ``d`` committed: with FD_SNS_ACT, request the estimator's bias
        re-estimate at b + d (1-sigma 0.3 |d|, not below the data sheet's initial bias)."""
        self.last_step[name] = d.copy()
        size = float(np.linalg.norm(d))
        unit = "rad/s" if name == "gyro" else "m/s^2"
        axes = "".join(ax for ax, v in zip("xyz", d) if v != 0.0)
        s = self.settings
        if not (s.act and has_estimator):
            self.events.append(f"{name}: bias step {size:.3f} {unit} ({axes}) detected")
            return
        if name == "gyro":
            bias = est.gyro_bias_rad_s + d
            std = max(0.3 * size, s.gyro_bias_init_rad_s)
            delay_s = (self.imu.n + 1) * s.dt_s
            self.requests.append(EstimatorRequest("reset_bias", "gyro", bias, std,
                                                  att_std_rad=2.0 * size * delay_s))
        else:
            bias = est.accel_bias_m_s2 + d
            self.requests.append(EstimatorRequest("reset_bias", "accel", bias,
                                                  max(0.3 * size, s.accel_bias_init_m_s2)))
        self.events.append(f"{name}: fault detected, bias step {size:.3f} {unit} ({axes}), "
                           f"bias re-estimated")

    # ------------------------------------------------------------------ GPS, baro, mag
    def _aiding_residuals(self, now_us: int, frame: SensorFrame, ekf: EkfHealth | None,
                          raw: set[int], airborne: bool = True) -> None:
        gps = frame.gps
        if gps is not None and gps.fix_type >= 3 and math.isfinite(gps.lat_deg) \
                and math.isfinite(gps.lon_deg) and math.isfinite(gps.alt_amsl_m):
            self._last_gps_us = now_us
        gps_fresh = self._last_gps_us is not None and now_us - self._last_gps_us <= self.settings.gps_timeout_us
        if self._last_gps_us is not None and not gps_fresh:
            raw.add(_IDX["gps_lost"])

        tout = self.settings.sensor_timeout_us
        st = self._stuck
        if frame.baro is not None and math.isfinite(frame.baro.pressure_pa):
            p = frame.baro.pressure_pa
            st["baro"] = st["baro"] + 1 if p == self._prev_baro else 0
            self._prev_baro = p
            self._last_baro_us = now_us
        baro_fresh = self._last_baro_us is not None and now_us - self._last_baro_us <= tout
        if self._last_baro_us is not None and not baro_fresh:
            raw.add(_IDX["baro_dropout"])
        if st["baro"] >= self.settings.stuck_n - 1:
            raw.add(_IDX["baro_stuck"])
        if frame.mag is not None:
            m = tuple(frame.mag.field_frd_gauss.tolist())
            sm = sum(m)
            if sm - sm == 0.0:
                st["mag"] = st["mag"] + 1 if m == self._prev_mag else 0
                self._prev_mag = m
                self._last_mag_us = now_us
        mag_fresh = self._last_mag_us is not None and now_us - self._last_mag_us <= tout
        if self._last_mag_us is not None and not mag_fresh:
            raw.add(_IDX["mag_dropout"])
        if st["mag"] >= self.settings.stuck_n - 1:
            raw.add(_IDX["mag_stuck"])

        # innovation signatures (EKF gates): one aiding sensor alone = that sensor; several =
        # the common element, the inertial prediction (not isolated)
        if not airborne or ekf is None or not (ekf.aligned and ekf.origin_set):
            return
        gps_bad = gps_fresh and (ekf.gps_hpos_test_ratio > 1.0 or ekf.gps_vel_test_ratio > 1.0)
        baro_bad = baro_fresh and _IDX["baro_stuck"] not in raw and ekf.baro_test_ratio > 1.0
        mag_bad = mag_fresh and _IDX["mag_stuck"] not in raw and ekf.mag_test_ratio > 1.0
        n_bad = int(gps_bad) + int(baro_bad) + int(mag_bad)
        if n_bad >= 2:
            raw.add(_IDX["inertial"])
        if gps_bad and n_bad == 1:
            raw.add(_IDX["gps_innov"])
        if baro_bad and n_bad == 1:
            raw.add(_IDX["baro_innov"])
        if mag_bad and n_bad == 1:
            raw.add(_IDX["mag_innov"])

    # ------------------------------------------------------------------ debounce and report
    def _debounce(self, now_us: int, raw: set[int]) -> bool:
        """Set after raw holds for the channel's set time; clear after quiet for the clear
        time. Only channels raw now, raw last tick or set are visited. True if any changed."""
        changed = False
        rise, fall, act = self._rise_us, self._fall_us, self._active
        set_us, clr_us = self.settings.set_us, self.settings.clr_us
        prev = self._prev_raw
        for i in raw | prev | act:
            r = i in raw
            if r and i not in prev:
                rise[i] = now_us
            elif not r and i in prev:
                fall[i] = now_us
            if r and i not in act and now_us - rise[i] >= set_us[i]:
                act.add(i)
                changed = True
            elif not r and i in act and now_us - fall[i] >= clr_us:
                act.discard(i)
                changed = True
        self._prev_raw = raw
        return changed

    def _diagnose(self, now_us: int, ekf: EkfHealth | None, changed: bool) -> SensorDiagnosis:
        if not changed:
            return self.last
        channels = tuple(CHANNELS[i][0] for i in sorted(self._active))
        isolated = tuple(s for s in SENSORS if any(CHANNELS[_IDX[c]][1] == s for c in channels))
        prev = self.last
        for c in channels:
            if c not in prev.channels:
                self._announce(c, True)
        for c in prev.channels:
            if c not in channels:
                self._announce(c, False)
        excluded: set[str] = set()
        if self.settings.act:
            for sensor, chans in _EXCLUDING.items():
                if any(c in channels for c in chans):
                    excluded.add(sensor)
            if ekf is not None and excluded != self._excluded:
                for s in sorted(excluded - self._excluded):
                    self.requests.append(EstimatorRequest("exclude", s))
                    self.events.append(f"{s}: excluded from fusion")
                for s in sorted(self._excluded - excluded):
                    self.requests.append(EstimatorRequest("include", s))
                    self.events.append(f"{s}: fusion resumed")
            self._excluded = excluded
        group = bool(channels)
        diag = SensorDiagnosis(detected=group, group_fault=group, isolated=isolated,
                               channels=channels, excluded=tuple(sorted(excluded)),
                               gps_lost="gps" in isolated)
        self.last = diag
        return diag

    _TEXT = {"dropout": "no data", "stuck": "stuck", "noise": "noise burst",
             "lost": "lost (no fix)", "innov": "inconsistent with the estimate"}

    def _announce(self, channel: str, on: bool) -> None:
        if channel.endswith("_step"):
            return                                            # _on_step says it
        if channel == "inertial":
            self.events.append("sensors: GPS/baro/mag innovations fail together (IMU suspected)"
                               if on else "sensors: innovations consistent again")
            return
        sensor, kind = channel.split("_", 1)
        if on:
            self.events.append(f"{sensor}: fault detected, {self._TEXT.get(kind, kind)}")
        else:
            self.events.append(f"{sensor}: {self._TEXT.get(kind, kind)} cleared")

    @property
    def gps_lost(self) -> bool:
        """No usable GPS now (lost or isolated as faulty): position control is not possible."""
        return self.last.gps_lost


__all__ = ["CHANNELS", "SENSORS", "ImuStepMonitor", "SensorDiagnosis", "SensorFdd"]
