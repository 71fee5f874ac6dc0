"""Actuator FDD of a multirotor: virtual-input residual, Kalman-filter bank, effectiveness, ESC.

1. **Residual** (per tick, FRD body axes, v = [Mx, My, Mz, T]). Measured from the sensors with
   the *nominal* airframe (the plant's mass, inertia and motors differ from it)::

       M_meas = J_nom alpha + omega x J_nom omega + c_rot omega     alpha = d(gyro)/dt
       T_meas = -m_nom (f_z - b_acc,z) + F_drag,z(R^T v_est)        f = specific force (IMU)

   predicted from the stack's own last command: rotor thrust u_cmd = thrust_at_duty(duty, V)
   (the nominal BLDC model at the measured voltage) through the nominal first-order motor lag,
   ``v_pred = B_nom u_lag``. Both pass the same first-order low-pass (FD_LPF_HZ);
   ``r = v_meas - v_pred``. Its noise R (diagonal) = sensor noise through the filter + an
   unmodelled floor (FD_R_TRQ, FD_R_THR) + the airframe's declared relative model error
   (perturbation bounds: inertia + k_T on torques, mass + k_T on thrust, times FD_R_REL) on the
   part of v_pred that departs from its slow average, + the motor-lag error on dv_pred/dt.

2. **Bank** (REFERENCE §004 structure, :mod:`ftcstack.fdd.kf_bank`). The no-fault filter
   estimates a slowly adapting disturbance d (random walk, time constant FD_D_TAU: steady
   model errors, e.g. the mass error x the hover thrust, are absorbed; a step is not) from
   ``r = d + sum_{isolated i} h_i theta_i + v``, ``h_j = -B_j u_j`` (so "actuator j lost a
   fraction theta_j of its thrust"). While its NIS is over the threshold d is frozen. On its
   innovation nu_0 run: one scalar filter per actuator (theta_j in [0, 1]; hypothesis "actuator
   j"), the actuator-group filter (all theta at once, run while a fault is pending), and two
   sensor hypotheses: "gyro" (an additive fault on the three torque channels, which come from
   the differentiated gyro) and "accel" (an additive fault on the thrust channel, from the
   accelerometer z). Detection: the no-fault NIS / dof, averaged (FD_NIS_TAU), over the
   chi-square quantile at FD_PFA (dof = 4 x the independent samples in the average), debounced
   (FD_SET_T / FD_CLR_T). Isolation: the actuator hypothesis with the lowest averaged NIS whose
   theta is significant (> FD_TH_MIN and > 3 sigma) and consistent (NIS under the threshold),
   better than both sensor hypotheses, best for FD_ISO_T; or the actuator ESC telemetry flags.

3. **Effectiveness** e_j = 1 - theta_j with sigma_j; ``effectiveness_accepted`` = the estimate
   once it has settled (max - min over FD_SETTLE_T < FD_SETTLE_TOL, §004 reconfiguration
   condition), 0 below FD_DEAD_E, 1 for actuators not isolated. A *worsening* fault (a dead
   rotor free-wheels down over ~1-2 s, so its estimate falls and never settles meanwhile) is
   accepted at the upper bound that every estimate of the last FD_SETTLE_T/6 supports, once that
   bound is 2 FD_SETTLE_TOL below the value in use (the mixer never assumes more thrust than the
   recent evidence allows); at isolation the isolating filter's estimate plus one sigma is
   accepted this way at once. With ESC telemetry, a motor that draws no current while commanded
   above idle and turning slower than commanded for FD_ESC_DEAD_T is dead (0) at once. A
   parameter whose actuator is
   commanded (almost) nothing is unobservable and is held (a dead motor stays latched); an
   isolated actuator whose theta falls back under FD_TH_MIN / 2 for FD_CLR_T (observable only;
   a dropped motor commanded to idle cannot be tested: it stays latched) has recovered.

4. **ESC evidence** (when ``frame.esc`` is present): the measured rotor speed against the
   nominal motor's steady speed at the commanded duty and measured voltage, through the motor
   lag; off by more than FD_ESC_TOL for FD_ESC_T = ``esc_fault``. Catches off, stuck and motor
   effectiveness faults directly; a damaged propeller (thrust lost at the same speed) only the
   bank sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftcstack.allocation.effectiveness import multirotor_effectiveness
from ftcstack.allocation.motor_output import MultirotorMotorOutput
from ftcstack.config import AirframeConfig
from ftcstack.fdd.kf_bank import KalmanFilterBank, ScalarParameterBank, chi2_quantile

G0 = 9.80665


@dataclass(frozen=True, slots=True)
class ActuatorDiagnosis:
    detected: bool
    group_fault: bool
    isolated: tuple[int, ...]
    residual_stat: float
    actuator_stats: np.ndarray
    effectiveness: np.ndarray
    effectiveness_std: np.ndarray
    effectiveness_accepted: np.ndarray
    esc_fault: np.ndarray


def _param(params, name: str, default: float) -> float:  # noqa: ANN001
    if params is not None and name in params:
        return float(params[name])
    return default


#: an ESC current below this fraction of the median ESC current counts as "no current"
FD_ESC_DEAD_FRAC = 0.05


class ActuatorFdd:
    """The actuator FDD of one multirotor (see module doc). ``events`` collects STATUSTEXTs."""

    def __init__(self, airframe: AirframeConfig, params=None) -> None:  # noqa: ANN001
        self.airframe = airframe
        self.params = params
        self.n = n = len(airframe.rotors)
        self.events: list[str] = []
        p = lambda name, d: _param(params, name, d)  # noqa: E731
        self.enabled = bool(p("FD_ACT_EN", 1))
        self.b = multirotor_effectiveness(airframe)                      # (4, n)
        self.j_kg_m2 = np.asarray(airframe.inertia_kg_m2, dtype=float)
        self.mass_kg = airframe.mass_kg
        d = airframe.drag
        self.c_rot = [float(v) for v in d.rotational_nm_s_rad]
        self.c_lin_z = float(d.linear_n_s_m[2])
        self.c_quad_z = float(d.quadratic_n_s2_m2[2])
        self.motor = MultirotorMotorOutput.from_airframe(airframe)
        mc = airframe.motor
        self.tau_m_s = mc.time_constant_s
        ke = 60.0 / (2.0 * math.pi * mc.kv_rpm_per_v)
        self._wa = mc.resistance_ohm * mc.kq_nm_s2_rad2 / ke
        self._wb = ke + mc.resistance_ohm * mc.friction_nm_s_rad / ke
        self.hover_u_n = airframe.mass_kg * G0 / float(np.sum(self.b[3]))
        self.dt_s = 1.0 / airframe.sensors.imu.rate_hz
        self.has_esc = bool(airframe.sensors.esc_telemetry)
        self.duty_idle = float(airframe.motor.duty_idle)

        # tuning (parameters)
        self.pfa = p("FD_PFA", 1e-6)
        self.set_t = p("FD_SET_T", 0.06)
        self.clr_t = p("FD_CLR_T", 1.0)
        self.iso_t = p("FD_ISO_T", 0.04)
        self.nis_tau = p("FD_NIS_TAU", 0.05)
        self.lpf_hz = p("FD_LPF_HZ", 20.0)
        self.d_tau = p("FD_D_TAU", 3.0)
        self.th_rw = p("FD_TH_RW", 3.0)
        self.th_min = p("FD_TH_MIN", 0.15)
        self.settle_t = p("FD_SETTLE_T", 0.3)
        self.settle_tol = p("FD_SETTLE_TOL", 0.03)
        self.dead_e = p("FD_DEAD_E", 0.2)
        self.arm_t = p("FD_ARM_T", 2.0)
        self.min_alt = p("FD_MIN_ALT", 1.0)
        self.iso_tout = p("FD_ISO_TOUT", 1.5)
        self.esc_tol = p("FD_ESC_TOL", 0.2)
        self.esc_t = p("FD_ESC_T", 0.06)
        self.esc_dead_t = p("FD_ESC_DEAD_T", 0.2)
        pert = airframe.perturbation
        rel = p("FD_R_REL", 1.0)
        self.rho = np.array([pert.inertia + pert.kt] * 3 + [pert.mass + pert.kt]) * rel
        self.lag_err_s = pert.motor_time_constant * self.tau_m_s * rel
        self._r_trq = p("FD_R_TRQ", 0.02)
        self._r_thr = p("FD_R_THR", 0.6)
        self._configure(self.dt_s)
        self.reset()

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params) -> "ActuatorFdd":  # noqa: ANN001
        return cls(airframe, params)

    # ------------------------------------------------------------------ setup
    def _configure(self, dt: float) -> None:
        """Coefficients that depend on the tick."""
        self.dt_s = dt
        self.a_m = 1.0 - math.exp(-dt / self.tau_m_s)
        self.a_f = 1.0 - math.exp(-dt * 2.0 * math.pi * self.lpf_hz)
        self.a_nis = 1.0 - math.exp(-dt / self.nis_tau)
        self.a_slow = 1.0 - math.exp(-dt / self.d_tau)
        imu = self.airframe.sensors.imu
        var_f = self.a_f / (2.0 - self.a_f)                 # variance ratio of the EMA
        rate = 1.0 / dt
        sg = imu.gyro_noise_rad_s_sqrt_hz * math.sqrt(rate) * math.sqrt(2.0) * rate   # alpha
        sa = imu.accel_noise_m_s2_sqrt_hz * math.sqrt(rate)
        self.r0 = np.array([(self.j_kg_m2[i] * sg) ** 2 * var_f + self._r_trq ** 2 for i in range(3)]
                           + [(self.mass_kg * sa) ** 2 * var_f + self._r_thr ** 2])
        self.q_d = self.r0 * (dt / self.d_tau) ** 2
        tau_corr = 1.0 / (2.0 * math.pi * self.lpf_hz)
        n_eff = max(1.0, 2.0 * self.nis_tau / (2.0 * tau_corr + dt))
        dof = 4.0 * n_eff
        self.threshold = chi2_quantile(1.0 - self.pfa, dof) / dof
        self.q_theta = self.th_rw ** 2 * dt
        self.settle_n = max(2, int(round(self.settle_t / dt)))
        self.bound_n = max(1, self.settle_n // 6)
        self.a_settle = 1.0 - math.exp(-dt * 6.0 / max(self.settle_t, dt))

    def reset(self) -> None:
        """Forget everything (boot); isolated actuators are cleared too."""
        n = self.n
        self.u_lag = np.zeros(n)
        self._zeros = np.zeros(n)
        self.u_f = np.zeros(n)
        self.meas_f = np.zeros(4)
        self.pred_f = np.zeros(4)
        self.pred_prev = np.zeros(4)
        self.pred_slow = np.zeros(4)
        self.gyro_prev: list[float] | None = None
        self.d = np.zeros(4)
        self.p_d = self.r0 * 100.0
        self.bank = ScalarParameterBank(n, p0=1.0, lower=0.0, upper=1.0)
        self.group = KalmanFilterBank(np.zeros((1, n)), np.eye(n)[None] * 1.0,
                                      np.zeros((1, n)), np.ones((1, n)))
        self.group_active = False
        self.nis0_axes = np.zeros(4)
        self.f_s = np.zeros(4)
        self.p_s = np.full(4, 1e3)
        self.stat0 = 0.0
        self.stats = np.zeros(n)
        self.stat_gyro = self.stat_accel = self.stat_group = 0.0
        self.isolated = np.zeros(n, dtype=bool)
        self.accepted = np.ones(n)
        self.e_hist = np.ones((self.settle_n, n))
        self.e_smooth = np.ones(n)
        self.e_hist_i = 0
        self.e_hist_fill = np.zeros(n, dtype=int)
        self.recover_s = np.zeros(n)
        self.announced = np.ones(n)
        self.tracking = np.zeros(n, dtype=bool)
        self.detected = False
        self.group_fault = False
        self.t_over = 0.0
        self.t_under = 0.0
        self.t_pending = 0.0
        self.cand = -1
        self.t_cand = 0.0
        self.airborne_s = 0.0
        self.fast_adapt_s = 0.0
        self.w_lag = np.zeros(n)
        self.esc_over = np.zeros(n)
        self.esc_dead_s = np.zeros(n)
        self.esc_dead = np.zeros(n, dtype=bool)
        self.esc_under = np.zeros(n)
        self.esc_fault = np.zeros(n, dtype=bool)
        self.esc_seen = np.zeros(n, dtype=bool)
        self.volts = self.motor.voltage_v
        self.last = ActuatorDiagnosis(False, False, (), 0.0, np.zeros(n), np.ones(n),
                                      np.zeros(n), np.ones(n), np.zeros(n, dtype=bool))

    # ------------------------------------------------------------------ the tick
    def step(self, now_us, frame, est, actuator_sp, command, in_air) -> ActuatorDiagnosis:  # noqa: ANN001
        """One tick (see module doc). Inputs: this frame, the estimate, last tick's command."""
        if not self.enabled:
            return self.last
        imu = frame.imu
        dt = imu.dt_s
        gyro = imu.gyro_frd_rad_s.tolist()
        acc_z = float(imu.accel_frd_m_s2[2])
        if not (dt > 0.0 and math.isfinite(acc_z) and all(math.isfinite(g) for g in gyro)):
            return self.last                     # a bad IMU sample: hold (the sensor FDD flags it)
        if abs(dt - self.dt_s) > 1e-3 * self.dt_s:
            self._configure(dt)
        if frame.battery is not None and math.isfinite(frame.battery.voltage_v) and frame.battery.voltage_v > 1.0:
            self.volts = float(frame.battery.voltage_v)
        duty = command.command
        armed = bool(np.all(np.isfinite(duty)))
        u_cmd = self.motor.thrust_at_duty(duty, self.volts) if armed else self._zeros
        self.u_lag += self.a_m * (u_cmd - self.u_lag)

        # ---- measured virtual input (nominal airframe), Python floats for the 3-vectors
        gp = self.gyro_prev if self.gyro_prev is not None else gyro
        self.gyro_prev = gyro
        inv_dt = 1.0 / dt
        jx, jy, jz = self.j_kg_m2.tolist()
        if est is not None:
            wx, wy, wz = est.rate_frd_rad_s.tolist()
            b_az = float(est.accel_bias_m_s2[2])
            qw, qx, qy, qz = est.q_frd_to_ned.tolist()
            vn, ve, vd = est.vel_ned_m_s.tolist()
            u_bz = 2.0 * (qx * qz + qw * qy) * vn + 2.0 * (qy * qz - qw * qx) * ve \
                + (1.0 - 2.0 * (qx * qx + qy * qy)) * vd
            height = -float(est.pos_ned_m[2])
        else:
            wx, wy, wz = gyro
            b_az = 0.0
            u_bz = 0.0
            height = 0.0
        cr = self.c_rot
        mx = jx * (gyro[0] - gp[0]) * inv_dt + (jz - jy) * wy * wz + cr[0] * wx
        my = jy * (gyro[1] - gp[1]) * inv_dt + (jx - jz) * wz * wx + cr[1] * wy
        mz = jz * (gyro[2] - gp[2]) * inv_dt + (jy - jx) * wx * wy + cr[2] * wz
        t_meas = -self.mass_kg * (acc_z - b_az) - (self.c_lin_z * u_bz + self.c_quad_z * abs(u_bz) * u_bz)
        meas = np.array((mx, my, mz, t_meas))
        pred = self.b @ self.u_lag
        af = self.a_f
        self.meas_f += af * (meas - self.meas_f)
        self.pred_f += af * (pred - self.pred_f)
        self.u_f += af * (self.u_lag - self.u_f)
        r = self.meas_f - self.pred_f
        dpred = (self.pred_f - self.pred_prev) * inv_dt
        self.pred_prev[:] = self.pred_f
        self.pred_slow += self.a_slow * (self.pred_f - self.pred_slow)
        dev = self.rho * (self.pred_f - self.pred_slow)
        lag = self.lag_err_s * dpred
        r_var = self.r0 + dev * dev + lag * lag

        # ---- ESC evidence (direct)
        if frame.esc is not None and armed:
            self._esc_step(frame.esc.rotor_speed_rad_s, duty, dt,
                           in_air and self.airborne_s >= self.arm_t, frame.esc.current_a)
        elif frame.esc is None and self.esc_fault.any():
            self.esc_fault[:] = False

        # ---- gating: detection only when airborne for FD_ARM_T and above FD_MIN_ALT
        airborne = in_air and armed and float(pred[3]) > 0.5 * self.mass_kg * G0
        self.airborne_s = self.airborne_s + dt if airborne else 0.0
        armed_ok = airborne and self.airborne_s >= self.arm_t and height >= self.min_alt
        if not airborne or self.airborne_s < self.arm_t:
            # settle: d follows the residual quickly, hypotheses restart
            self.d += 0.05 * (r - self.d) if airborne else (r - self.d)
            self.p_d = self.r0.copy()
            self.bank.reset(~self.isolated)
            self.stat0 *= (1.0 - self.a_nis)
            return self._publish()
        return self._bank_step(r, r_var, dt, armed_ok)

    def _bank_step(self, r: np.ndarray, r_var: np.ndarray, dt: float, armed_ok: bool) -> ActuatorDiagnosis:
        iso = self.isolated
        h = self.b * (-self.u_f)                                 # (4, n): r = h_j theta_j
        theta = self.bank.theta
        iso_term = h @ np.where(iso, theta, 0.0)
        self.p_d += self.q_d * (30.0 if self.fast_adapt_s > 0.0 else 1.0) ** 2
        s0 = self.p_d + r_var
        w = 1.0 / s0
        nu0 = r - self.d - iso_term
        self.nis0_axes = w * nu0 * nu0                           # per axis, for logs/tuning
        nis0 = float(self.nis0_axes.sum())
        a = self.a_nis
        self.stat0 += a * (0.25 * nis0 - self.stat0)
        over = armed_ok and self.stat0 > self.threshold
        if self.fast_adapt_s > 0.0:
            self.fast_adapt_s -= dt
            over = False
        # the no-fault filter: adapt d unless the residual is out of bounds (a fault pending)
        if not over:
            k = self.p_d * w
            self.d += k * nu0
            self.p_d *= (1.0 - k)
        # the single-actuator and sensor hypotheses, on nu_0 (an isolated actuator's own term
        # added back). While all is quiet they would be restarted every tick: skip them.
        quiet = not over and not self.detected
        if quiet and not iso.any():
            self.bank.reset()
            self.stats.fill(self.stat0)
            self.stat_gyro = self.stat_accel = self.stat0
            self.f_s[:] = 0.0
            self.p_s[:] = 1e3 * self.r0
        else:
            if quiet:
                self.bank.reset(~iso)
            self.bank.predict(self.q_theta)
            active = (self.u_f > 0.3 * self.hover_u_n) & (self.accepted > 0.0)
            nu = nu0[:, None] + h * np.where(iso, theta, 0.0)
            nis = self.bank.update(nu, h, w, active)
            self.stats += a * (0.25 * nis - self.stats)
            # sensor hypotheses: additive faults on the gyro (torque) / accel (thrust) channels
            if quiet:
                self.f_s[:] = 0.0
                self.p_s[:] = 1e3 * self.r0
            self.p_s += self.r0 * (dt * 50.0)
            e = nu0 - self.f_s
            s = s0 + self.p_s
            ch = e * e / s
            self.f_s += self.p_s / s * e
            self.p_s *= s0 / s
            wn = w * nu0 * nu0
            self.stat_gyro += a * (0.25 * (ch[0] + ch[1] + ch[2] + wn[3]) - self.stat_gyro)
            self.stat_accel += a * (0.25 * (wn[0] + wn[1] + wn[2] + ch[3]) - self.stat_accel)
            if quiet:
                self.stat_gyro = self.stat_accel = self.stat0
        # the actuator-group filter (all theta together), while a fault is pending
        if over or (self.detected and not iso.any()):
            if not self.group_active:
                self.group = KalmanFilterBank(np.zeros((1, self.n)), np.eye(self.n)[None],
                                              np.zeros((1, self.n)), np.ones((1, self.n)))
                self.group_active = True
            self.group.predict(None, np.eye(self.n)[None] * self.q_theta)
            gnis = self.group.update(r - self.d, h[None], np.diag(s0)[None])
            self.stat_group += a * (0.25 * float(gnis[0]) - self.stat_group)
            g = self.group.states[0]
            self.group_fault = bool(g.max() > self.th_min and self.stat_group < self.threshold)
        else:
            self.group_active = False
            self.stat_group = self.stat0
            self.group_fault = bool(iso.any())
        self._decide(over, dt)
        self._effectiveness(dt)
        return self._publish()

    # ------------------------------------------------------------------ decisions
    def _decide(self, over: bool, dt: float) -> None:
        if over:
            self.t_over += dt
            self.t_under = 0.0
        else:
            self.t_under += dt
            self.t_over = 0.0
        if not self.detected and self.t_over >= self.set_t:
            self.detected = True
            self.t_pending = 0.0
            self.events.append(f"actuator fault detected (residual {self.stat0:.1f} > {self.threshold:.1f})")
        elif self.detected and self.t_under >= self.clr_t:
            self.detected = False
        if not self.detected or not over:
            self.cand, self.t_cand = -1, 0.0
            return
        self.t_pending += dt
        theta, sig = self.bank.theta, np.sqrt(self.bank.p)
        ok = (~self.isolated) & (theta > self.th_min) & (theta > 3.0 * sig) \
            & (self.stats < self.threshold)
        best = -1
        esc = self.esc_fault & ~self.isolated
        if esc.any():
            best = int(np.argmax(np.where(esc, theta, -1.0)))
        elif ok.any():
            j = int(np.argmin(np.where(ok, self.stats, np.inf)))
            if self.stats[j] < min(self.stat_gyro, self.stat_accel):
                best = j
        if best >= 0 and best == self.cand:
            self.t_cand += dt
        else:
            self.cand, self.t_cand = best, 0.0
        if best >= 0 and self.t_cand >= self.iso_t:
            self._isolate(best)
        elif self.t_pending >= self.iso_tout:
            self.events.append("actuator FDD: residual not explained by an actuator, re-adapting")
            self.fast_adapt_s = 1.0
            self.detected = False
            self.t_pending = 0.0

    def _isolate(self, j: int) -> None:
        self.isolated[j] = True
        # the isolating filter's estimate, one sigma on the healthy side, seeds the history: the
        # worsening-fault rule in _effectiveness accepts it at once (the isolation debounce is
        # the evidence), and the settle rule refines it
        e_up = min(1.0, 1.0 - float(self.bank.theta[j]) + math.sqrt(float(self.bank.p[j])))
        if e_up < self.e_smooth[j]:
            self.e_smooth[j] = e_up
            self.e_hist[:, j] = e_up
        self.e_hist_fill[j] = self.bound_n
        self.recover_s[j] = 0.0
        self.cand, self.t_cand = -1, 0.0
        why = " (ESC telemetry)" if self.esc_fault[j] else ""
        self.events.append(f"motor {j + 1}: fault detected")
        self.events.append(f"motor {j + 1}: isolated{why}, thrust loss {self.bank.theta[j]:.2f}")

    def _effectiveness(self, dt: float) -> None:
        if not self.isolated.any() and not self.detected and self.t_over == 0.0:
            return
        # settle test on the estimate smoothed over a third of the window (the raw per-tick
        # estimate carries the random-walk noise that lets it follow a step)
        self.e_smooth += self.a_settle * ((1.0 - self.bank.theta) - self.e_smooth)
        e = self.e_smooth
        i = self.e_hist_i
        self.e_hist[i] = e
        self.e_hist_i = (i + 1) % self.settle_n
        self.e_hist_fill = np.minimum(self.e_hist_fill + 1, self.settle_n)
        if not self.isolated.any():
            return
        spread = self.e_hist.max(axis=0) - self.e_hist.min(axis=0)
        observable = self.u_f > 0.3 * self.hover_u_n
        m = self.bound_n
        recent = np.roll(self.e_hist, -self.e_hist_i, axis=0)[-m:]    # the last m estimates
        upper = recent.max(axis=0)
        for j in np.flatnonzero(self.isolated).tolist():
            latched = self.accepted[j] == 0.0          # dead and dropped: no longer observable
            if latched:
                pass
            elif self.esc_dead[j]:
                # direct evidence: the ESC reports no current into a motor commanded to turn
                self.accepted[j] = 0.0
                self.announced[j] = 0.0
                self.events.append(f"motor {j + 1}: ESC reports no current, dead: "
                                   "effectiveness 0.00, re-allocated")
            elif not observable[j]:
                pass
            elif self.e_hist_fill[j] >= self.settle_n and spread[j] < self.settle_tol:
                # settled (REFERENCE §004 reconfiguration condition): accept the estimate
                val = float(self.e_smooth[j])
                val = 0.0 if val < self.dead_e else min(1.0, val)
                self.accepted[j] = val
                self.tracking[j] = False
                if abs(val - self.announced[j]) > 0.05:
                    self.announced[j] = val
                    self.events.append(f"motor {j + 1}: effectiveness {val:.2f}, re-allocated")
            elif self.e_hist_fill[j] >= m and upper[j] < self.accepted[j] - 2.0 * self.settle_tol:
                # a worsening fault (e.g. a dead rotor spinning down) never settles while it
                # worsens: accept the upper bound that every estimate of the last FD_SETTLE_T/3
                # supports (the mixer never assumes more than the recent evidence allows)
                val = float(upper[j])
                val = 0.0 if val < self.dead_e else min(1.0, val)
                self.accepted[j] = val
                if not self.tracking[j]:
                    self.tracking[j] = True
                    self.events.append(f"motor {j + 1}: effectiveness falling, re-allocating "
                                       f"at {val:.2f} until it settles")
                if val == 0.0 and self.announced[j] != 0.0:
                    self.announced[j] = 0.0
                    self.events.append(f"motor {j + 1}: effectiveness 0.00, re-allocated")
            # recovery: observable and the loss gone, or latched dead and the ESC agrees again
            back = observable[j] and self.bank.theta[j] < 0.5 * self.th_min
            self.recover_s[j] = self.recover_s[j] + dt if back else 0.0
            if self.recover_s[j] >= self.clr_t:
                self.isolated[j] = False
                self.accepted[j] = 1.0
                self.announced[j] = 1.0
                self.bank.reset(np.arange(self.n) == j)
                self.esc_seen[j] = False
                self.events.append(f"motor {j + 1}: recovered, effectiveness 1.00")

    def _esc_step(self, speed: np.ndarray, duty: np.ndarray, dt: float, in_air: bool,
                  current_a: np.ndarray | None = None) -> None:
        """Measured rotor speed against the nominal motor's at the commanded duty (lagged);
        a motor that draws no current while commanded above idle and turning slower than
        commanded is disconnected (dead: ``esc_dead``)."""
        dv = np.clip(duty, 0.0, 1.0) * self.volts
        w_exp = 2.0 * dv / (self._wb + np.sqrt(self._wb * self._wb + 4.0 * self._wa * dv))
        self.w_lag += self.a_m * (w_exp - self.w_lag)
        if not in_air:
            self.esc_over[:] = 0.0
            self.esc_dead_s[:] = 0.0
            return
        if current_a is not None:
            cur = np.asarray(current_a, dtype=float)
            typical = float(np.nanmedian(cur)) if np.isfinite(cur).any() else 0.0
            slow = speed < (1.0 - self.esc_tol) * self.w_lag
            no_current = np.isfinite(cur) & (cur < max(0.05, FD_ESC_DEAD_FRAC * typical))
            dead = slow & no_current & (duty > self.duty_idle + 0.05)
            self.esc_dead_s = np.where(dead, self.esc_dead_s + dt, 0.0)
            self.esc_dead = self.esc_dead_s >= self.esc_dead_t
        floor = 0.3 * float(np.max(self.w_lag)) + 1.0
        err = np.abs(speed - self.w_lag) / np.maximum(self.w_lag, floor)
        bad = np.isfinite(err) & (err > self.esc_tol)
        self.esc_over = np.where(bad, self.esc_over + dt, 0.0)
        self.esc_under = np.where(bad, 0.0, self.esc_under + dt)
        newly = (self.esc_over >= self.esc_t) & ~self.esc_fault
        cleared = (self.esc_under >= self.clr_t) & self.esc_fault
        for j in np.flatnonzero(newly).tolist():
            self.events.append(f"motor {j + 1}: ESC reports {float(speed[j]):.0f} rad/s, "
                               f"expected {float(self.w_lag[j]):.0f}")
        self.esc_fault = (self.esc_fault | newly) & ~cleared
        self.esc_seen |= newly

    def _publish(self) -> ActuatorDiagnosis:
        running = self.isolated | (self.detected or self.t_over > 0.0)
        theta = np.where(running, self.bank.theta, 0.0)     # idle hypotheses report healthy
        self.last = ActuatorDiagnosis(
            detected=bool(self.detected or self.isolated.any()),
            group_fault=bool(self.group_fault),
            isolated=tuple(int(j) for j in np.flatnonzero(self.isolated)),
            residual_stat=float(self.stat0),
            actuator_stats=self.stats.copy(),
            effectiveness=1.0 - theta,
            effectiveness_std=np.where(running, np.sqrt(self.bank.p), 0.0),
            effectiveness_accepted=self.accepted.copy(),
            esc_fault=self.esc_fault.copy(),
        )
        return self.last


__all__ = ["ActuatorDiagnosis", "ActuatorFdd"]
