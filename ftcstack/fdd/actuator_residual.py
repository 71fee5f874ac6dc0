"""Residual generation of the actuator FDD: the virtual input measured from the sensors against
the one predicted from the stack's own last command, both with the *nominal* airframe.

::

    M_meas = J_nom alpha + omega x J_nom omega + c_rot omega     alpha = d(gyro)/dt
    T_meas = -m_nom (f_z - b_acc,z) + F_drag,z(R^T v_est)        f = specific force (IMU)
    v_pred = B_nom u_lag,   u_lag = first-order motor lag of u_cmd = thrust_at_duty(duty, V)
    r = LPF(v_meas) - LPF(v_pred)

with the ESC phase-current limit on a spin-up (J w' = K_E i_max - k_Q w^2 - D_f w) and a
latched-dead rotor predicted free-wheeling (J w' = -k_Q w^2 - D_f w). The residual's variance
per channel: R0 (sensor noise through the low-pass + the unmodelled floor) + the relative model
error on the part of v_pred that departs from its slow average + the motor-lag error on
dv_pred/dt + on the thrust channel the drag of an unknown vertical-wind change.

:class:`ResidualGenerator` is a mixin of :class:`ftcstack.fdd.actuators.ActuatorFdd` (it works
on the FDD's rotor-vector buffers, see ``ActuatorFdd.reset``).
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.allocation.effectiveness import multirotor_effectiveness
from ftcstack.allocation.motor_output import MultirotorMotorOutput
from ftcstack.config import AirframeConfig
from ftcstack.topics import StateEstimate

G0 = 9.80665


class ResidualGenerator:
    """The nominal model and the per-tick residual (see the module doc)."""

    def _init_model(self, airframe: AirframeConfig) -> None:
        """The nominal airframe's constants the residual uses (airframe only, no parameter)."""
        n = self.n
        self.b = multirotor_effectiveness(airframe)                      # (4, n)
        self._neg_b = -self.b                                            # h = -B u_f
        self._nb_cols = [self._neg_b[:, j].tolist() for j in range(n)]    # its columns, floats
        self.j_kg_m2 = np.asarray(airframe.inertia_kg_m2, dtype=float)
        self._j = tuple(self.j_kg_m2.tolist())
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
        # steady rotor speed at duty d: w = 2 d V / (b + sqrt(b^2 + 4 a d V)) (the motor
        # output's model, MultirotorMotorOutput.thrust_at_duty: T = k_T w^2)
        self._w4a = 4.0 * self._wa
        self._wbb = self._wb * self._wb
        self._kt = float(self.motor.kt)
        # ESC phase-current limit (the plant's ESC: d <= (i_max R + K_E w) / V): a spin-up
        # whose phase current (d V - K_E w) / R would exceed i_max is slowed to the nominal
        # rotor's J w' = K_E i_max - k_Q w^2 - D_f w, J from the time constant at hover as the
        # plant derives it: tau = J / (K_E^2 / R + 2 k_Q w_hover + D_f)
        self._ke = ke
        self._i_lim_r = mc.esc_current_limit_a * mc.resistance_ohm
        eta_kt = sum(r.thrust_efficiency for r in airframe.rotors) * mc.kt_n_s2_rad2
        w_hover = math.sqrt(airframe.mass_kg * G0 / eta_kt)
        j_rotor = mc.time_constant_s * (ke * ke / mc.resistance_ohm
                                        + 2.0 * mc.kq_nm_s2_rad2 * w_hover + mc.friction_nm_s_rad)
        self._acc_i = ke * mc.esc_current_limit_a / j_rotor   # rad/s^2 at the current limit
        self._acc_q = mc.kq_nm_s2_rad2 / j_rotor
        self._acc_f = mc.friction_nm_s_rad / j_rotor
        self.hover_u_n = airframe.mass_kg * G0 / float(np.sum(self.b[3]))
        self._u_obs = 0.3 * self.hover_u_n          # a rotor below this thrust is unobservable
        self._t_air = 0.5 * self.mass_kg * G0       # predicted thrust above this = airborne
        self.has_esc = bool(airframe.sensors.esc_telemetry)
        self.duty_idle = float(airframe.motor.duty_idle)

    # ------------------------------------------------------------------ rotor lag
    def _rotor_lag(self, duty: np.ndarray, armed: bool, dt: float) -> None:
        """One step of the motor lag of the thrust and of the speed (the ESC check, the current
        limit), one call on both: to the nominal motor's thrust and speed at the commanded duty
        and measured voltage when armed, to 0 when not."""
        a_m = self.coef.a_m
        tmp = self._v_tmp2
        lag = self._v_lag2
        if armed:
            dv, sq = self._dv, self._sq
            w_exp = self._v_w_exp
            u_cmd = self._v_u_cmd
            np.maximum(duty, 0.0, out=dv)
            np.minimum(dv, 1.0, out=dv)
            dv *= self.volts
            np.multiply(dv, self._w4a, out=sq)
            sq += self._wbb
            np.sqrt(sq, out=sq)
            sq += self._wb
            np.multiply(dv, 2.0, out=w_exp)
            w_exp /= sq
            np.multiply(w_exp, self._kt, out=u_cmd)
            u_cmd *= w_exp
            np.subtract(self._lag_in, lag, out=tmp)
            # phase current at the commanded duty and the lagged speed over the ESC limit?
            lim = self._lim
            np.multiply(self.w_lag, self._ke, out=lim)
            np.subtract(dv, lim, out=lim)
            if lim.max() > self._i_lim_r:
                self._current_limited(lim > self._i_lim_r, tmp, dt_lag=dt)
                return
        else:
            np.subtract(self._zeros2, lag, out=tmp)
        tmp *= a_m
        lag += tmp

    def _current_limited(self, limited: np.ndarray, dz: np.ndarray, dt_lag: float) -> None:
        """The lag step of a tick where the ESC current limit binds on some rotor (``limited``):
        the first-order step ``a_m dz`` (dz = [u_cmd - u_lag, w_exp - w_lag]), except that a
        limited rotor's speed rises at most at the nominal rotor's current-limited rate
        w' = (K_E i_max - k_Q w^2 - D_f w) / J (one Euler step) and its thrust is at most
        k_T w^2 of that speed."""
        n = self.n
        dz *= self.coef.a_m
        self._v_lag2 += dz
        u_lag, w_lag = self.u_lag, self.w_lag
        kt = self._kt
        for j in np.flatnonzero(limited).tolist():
            w0 = float(w_lag[j] - dz[n + j])
            w_max = w0 + dt_lag * (self._acc_i - (self._acc_q * w0 + self._acc_f) * w0)
            if w_lag[j] > w_max:
                w_lag[j] = w_max
            u_max = kt * w_lag[j] * w_lag[j]
            if u_lag[j] > u_max:
                u_lag[j] = u_max

    def _freewheel(self, dt: float) -> None:
        """A latched-dead rotor free-wheels down on the nominal rotor's drag, J w' = -k_Q w^2 -
        D_f w (one Euler step), thrust k_T w^2: the lag state of that rotor, in place of the
        first-order lag to its (idle) command (a disconnected rotor at hover speed takes ~1-2 s
        to stop; the command-driven prediction left that thrust as an unexplained residual).
        The speed lag ``w_lag`` keeps following the command: the ESC check compares with it."""
        u_lag, fw = self.u_lag, self._fw_w
        kt, aq, af = self._kt, self._acc_q, self._acc_f
        for j in self._dead:
            w = fw[j]
            w -= dt * (aq * w + af) * w
            if w < 0.0:
                w = 0.0
            fw[j] = w
            u_lag[j] = kt * w * w          # (w_lag stays the commanded speed: the ESC check)

    # ------------------------------------------------------------------ the residual
    def _measure(self, gyro: list[float], acc_z: float, est: StateEstimate | None,
                 dt: float) -> tuple[float, float]:
        """The measured virtual input (nominal airframe) into ``_z[0:4]`` (Python floats for
        the 3-vectors); returns the body-z ground velocity and the height above home."""
        z = self._z
        gp = self.gyro_prev if self.gyro_prev is not None else gyro
        self.gyro_prev = gyro
        inv_dt = 1.0 / dt
        jx, jy, jz = self._j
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
        z[0] = jx * (gyro[0] - gp[0]) * inv_dt + (jz - jy) * wy * wz + cr[0] * wx
        z[1] = jy * (gyro[1] - gp[1]) * inv_dt + (jx - jz) * wz * wx + cr[1] * wy
        z[2] = jz * (gyro[2] - gp[2]) * inv_dt + (jy - jx) * wx * wy + cr[2] * wz
        z[3] = -self.mass_kg * (acc_z - b_az) - (self.c_lin_z * u_bz + self.c_quad_z * abs(u_bz) * u_bz)
        return u_bz, height

    def _residual(self, dt: float, u_bz: float) -> tuple[list[float], list[float], float]:
        """The predicted virtual input, the low-passes and ``r = meas_f - pred_f`` with its
        variance per channel; returns (r, r_var, predicted collective thrust)."""
        z = self._z
        if self._dead:
            self._freewheel(dt)
        np.matmul(self.b, self.u_lag, out=self._v_pred)
        pred_t = float(z[7])
        c = self.coef
        # the three low-passes (meas, pred, u_lag) in one call
        zf = self._zf
        tmp = self._v_tmpf
        np.subtract(self._v_zin, zf, out=tmp)
        tmp *= c.a_f
        zf += tmp
        f = zf[:8].tolist()
        inv_dt = 1.0 / dt
        # r = meas_f - pred_f and its variance, per channel (Python floats)
        s = self.settings
        pp, ps, rho, r0 = self.pred_prev, self.pred_slow, s.rho, c.r0
        a_slow, lag_err = c.a_slow, s.lag_err_s
        r = [0.0] * 4
        r_var = [0.0] * 4
        for i in range(4):
            pf = f[4 + i]
            r[i] = f[i] - pf
            lg = lag_err * ((pf - pp[i]) * inv_dt)
            pp[i] = pf
            ps[i] += a_slow * (pf - ps[i])
            dev = rho[i] * (pf - ps[i])
            r_var[i] = r0[i] + dev * dev + lg * lg
        # the thrust channel's drag uses the ground velocity: an unknown change of the vertical
        # wind (a gust faster than the disturbance state adapts) adds d(drag)/du * sigma_w
        kw = (self.c_lin_z + 2.0 * self.c_quad_z * abs(u_bz)) * s.wind_sd
        r_var[3] += kw * kw
        return r, r_var, pred_t


__all__ = ["G0", "ResidualGenerator"]
