"""Actuator FDD of a multirotor: virtual-input residual, Kalman-filter bank, effectiveness, ESC.

1. **Residual** (:mod:`ftcstack.fdd.actuator_residual`; per tick, FRD body axes,
   v = [Mx, My, Mz, T]). Measured from the sensors with
   the *nominal* airframe (the plant's mass, inertia and motors differ from it)::

       M_meas = J_nom alpha + omega x J_nom omega + c_rot omega     alpha = d(gyro)/dt
       T_meas = -m_nom (f_z - b_acc,z) + F_drag,z(R^T v_est)        f = specific force (IMU)

   predicted from the stack's own last command: rotor thrust u_cmd = thrust_at_duty(duty, V)
   (the nominal BLDC model at the measured voltage) through the nominal first-order motor lag,
   ``v_pred = B_nom u_lag``; a spin-up the ESC phase-current limit slows (``motor.
   esc_current_limit_a``: (d V - K_E w) / R > i_max) rises at the nominal rotor's limited rate
   J w' = K_E i_max - k_Q w^2 - D_f w instead (speed and thrust lag alike; the survivors of two
   dead X8 motors hit it). Both pass the same first-order low-pass (FD_LPF_HZ);
   ``r = v_meas - v_pred``. Its noise R (diagonal) = sensor noise through the filter + an
   unmodelled floor (FD_R_TRQ, FD_R_THR) + the airframe's declared relative model error
   (perturbation bounds: inertia + k_T on torques, mass + k_T on thrust, times FD_R_REL) on the
   part of v_pred that departs from its slow average, + the motor-lag error on dv_pred/dt.

2. **Bank** (:mod:`ftcstack.fdd.actuator_bank`; the structure of Nabil, Sobaih & Abou Zalam,
   "Active Fault Tolerant Control of Unmanned Underwater Vehicles", Int. J. Automation and Power
   Engineering 2(3), 2013; the filters :mod:`ftcstack.fdd.kf_bank`). The no-fault filter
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

3. **Effectiveness** (:mod:`ftcstack.fdd.actuator_effectiveness`) e_j = 1 - theta_j with sigma_j; ``effectiveness_accepted`` = the estimate
   once it has settled (max - min over FD_SETTLE_T < FD_SETTLE_TOL, the reconfiguration
   condition of Nabil et al.), 0 below FD_DEAD_E, 1 for actuators not isolated. A *worsening* fault (a dead
   rotor free-wheels down over ~1-2 s, so its estimate falls and never settles meanwhile) is
   accepted at the upper bound that every estimate of the last FD_SETTLE_T/6 supports, once that
   bound is 2 FD_SETTLE_TOL below the value in use (the mixer never assumes more thrust than the
   recent evidence allows); at isolation the isolating filter's estimate plus one sigma is
   accepted this way at once. The published estimate is the smoothed one the settle test uses
   (0 for a motor latched dead). With ESC telemetry, a motor that draws no current (|I| small:
   a connected rotor braked to a lower speed draws a regenerative one) while commanded
   above idle and turning slower than commanded for FD_ESC_DEAD_T is dead (0) at once. A
   parameter whose actuator is
   commanded (almost) nothing is unobservable and is held (a dead motor stays latched); an
   isolated actuator whose theta falls back under FD_TH_MIN / 2 for FD_CLR_T (observable only;
   a dropped motor commanded to idle cannot be tested: it stays latched) has recovered.

4. **ESC evidence** (:mod:`ftcstack.fdd.esc_evidence`, when ``frame.esc`` is present): the measured rotor speed against the
   nominal motor's steady speed at the commanded duty and measured voltage, through the motor
   lag; off by more than FD_ESC_TOL for FD_ESC_T = ``esc_fault``. Catches off, stuck and motor
   effectiveness faults directly; a damaged propeller (thrust lost at the same speed) only the
   bank sees.

**Cost** (wall time per tick, X8 with 8 hypothesis filters, ESC on, the 2-core dev box;
``ftcstack bench`` prints it in flight, ``tests/flight/test_fdd_actuators.py::test_bank_step_time``
replayed): hover ~29 us replayed / ~30-38 us in flight; an actuator isolated ~39 us replayed /
~48-57 us in flight (was ~70 / ~80); the few ticks while a fault is pending (every hypothesis,
the group filter) ~100-120 us. How: the 4-channel residual chain on Python floats; the rotor
vectors on preallocated buffers (the motor and speed lags one call on a 2n-vector, the three
low-passes one call on an (8 + n)-vector); work whose outcome is known skipped: the idle
hypotheses rest (restarted once, not every tick) while the residual is quiet, also with an
actuator isolated, when only that actuator's own filter runs (on floats, ``_track_isolated``)
and its settle windows are O(1) monotonic deques; the group filter only while a fault is
pending; the ESC dead-motor and debounce logic per rotor only on ticks where a rotor is off.

**Parameters**: :mod:`ftcstack.fdd.actuator_settings` (:meth:`ActuatorFdd.configure` derives
the settings; a PARAM_SET takes effect at the next tick, the filter state is kept).

**Dead rotor.** A motor latched dead (accepted 0: ESC no-current, or the estimate under
FD_DEAD_E) is predicted as a free-wheeling rotor (nominal drag, from its measured or estimated
speed) instead of its idle command: the spin-down's thrust (~1.5 s at hover speed) is no
unexplained residual (it kept the no-fault statistic over the threshold for 1.4 s after every
motor-off and ended in the FD_ISO_TOUT re-adaptation). While an isolated actuator's estimate
settles (at most FD_ISO_TOUT) the disturbance d is frozen, so it cannot absorb the part of the
fault the estimate has not reached yet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np

from ftcstack.config import AirframeConfig
from ftcstack.fdd.actuator_bank import HypothesisBank
from ftcstack.fdd.actuator_effectiveness import EffectivenessTracker
from ftcstack.fdd.actuator_residual import G0, ResidualGenerator
from ftcstack.fdd.actuator_settings import (ACTUATOR_FDD_PARAMS, ActuatorFddSettings,
                                            TickCoefficients, actuator_settings,
                                            tick_coefficients)
from ftcstack.fdd.esc_evidence import FD_ESC_DEAD_FRAC, EscEvidence
from ftcstack.fdd.kf_bank import KalmanFilterBank, ScalarParameterBank
from ftcstack.params import ParamStage
from ftcstack.topics import ActuatorCommand, ActuatorSetpoint, SensorFrame, StateEstimate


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


class ActuatorFdd(ResidualGenerator, HypothesisBank, EffectivenessTracker, EscEvidence,
                  ParamStage):
    """The actuator FDD of one multirotor (see module doc). ``events`` collects STATUSTEXTs.

    Cost (see "Cost" in the module doc): the 4-channel residual chain runs on Python floats,
    the rotor vectors on preallocated numpy buffers (the motor lag and ESC speed lag as one
    2n-vector, the three low-passes as one (8 + n)-vector), the hypothesis bank as one batched
    :class:`ScalarParameterBank`; work whose outcome is known is skipped (the idle bank is
    restarted once, not every tick; the ESC dead-motor test only runs for a rotor turning
    slower than commanded; the group filter only while a fault is pending)."""

    PARAMS: ClassVar[tuple[str, ...]] = ACTUATOR_FDD_PARAMS
    settings: ActuatorFddSettings
    #: the coefficients in use: ``settings.tick``, or those of the tick the IMU delivers
    coef: TickCoefficients

    def __init__(self, airframe: AirframeConfig, params: Mapping[str, float]) -> None:
        self.airframe = airframe
        self.n = len(airframe.rotors)
        self.events: list[str] = []
        self._init_model(airframe)
        self.configure(params)
        self.reset()

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params: Mapping[str, float]) -> "ActuatorFdd":
        return cls(airframe, params)

    # ------------------------------------------------------------------ setup
    def configure(self, params: Mapping[str, float]) -> None:
        """Settings from the FD_* parameters and the airframe. The filter state is kept, except
        that switching FD_ACT_EN restarts it (off reports healthy; on starts from boot)."""
        old = self.settings
        self.settings = actuator_settings(params, self.airframe)
        self._use_tick(self.settings.tick)
        if old is not None and old.enabled != self.settings.enabled:
            self.reset()

    def _use_tick(self, coef: TickCoefficients) -> None:
        self.coef = coef
        self._q_group = np.eye(self.n)[None] * coef.q_theta

    @property
    def threshold(self) -> float:
        """The detection threshold on the averaged no-fault NIS / dof."""
        return self.coef.threshold

    def reset(self) -> None:
        """Forget everything (boot); isolated actuators are cleared too."""
        n = self.n
        self._reset_buffers()
        # the 4-channel residual chain (Python floats)
        self.pred_prev = [0.0] * 4
        self.pred_slow = [0.0] * 4
        self.gyro_prev: list[float] | None = None
        self.d = [0.0] * 4
        self.p_d = [v * 100.0 for v in self.coef.r0]
        self.bank = ScalarParameterBank(n, p0=1.0, lower=0.0, upper=1.0)
        self._bank_idle = True                         # theta = 0, p = p0 (restarted)
        self.group = KalmanFilterBank(np.zeros((1, n)), np.eye(n)[None] * 1.0,
                                      np.zeros((1, n)), np.ones((1, n)))
        self._s_group = np.zeros((1, 4, 4))
        self.group_active = False
        self.nis0_axes = [0.0] * 4
        self.f_s = [0.0] * 4
        self.p_s = [1e3] * 4
        self.stat0 = 0.0
        self.stats = np.zeros(n)
        self.stat_gyro = self.stat_accel = self.stat_group = 0.0
        self.isolated = np.zeros(n, dtype=bool)
        self._iso_changed()
        self._reset_effectiveness()
        self._full_tick = False                        # the whole bank ran this tick
        self._esc_w = None
        self.detected = False
        self.group_fault = False
        self.t_over = 0.0
        self.t_under = 0.0
        self.t_pending = 0.0
        self.cand = -1
        self.t_cand = 0.0
        self.airborne_s = 0.0
        self.fast_adapt_s = 0.0
        self._observable = np.zeros(n, dtype=bool)
        self._reset_esc()
        self.volts = self.motor.voltage_v
        self.last = ActuatorDiagnosis(False, False, (), 0.0, np.zeros(n), np.ones(n),
                                      np.zeros(n), np.ones(n), np.zeros(n, dtype=bool))

    def _reset_buffers(self) -> None:
        """Rotor-vector state in one set of buffers (one numpy call updates several filters):
        _z = [meas (4), pred (4), u_lag (n), w_lag (n)], _zf = low-passed [meas, pred, u_lag]."""
        n = self.n
        self._z = np.zeros(8 + 2 * n)
        self._zf = np.zeros(8 + n)
        self._lag_in = np.zeros(2 * n)                 # [u_cmd, w_exp]
        self._tmp = np.zeros(8 + 2 * n)
        self._dv = np.zeros(n)
        self._sq = np.zeros(n)
        self._bind_views()
        self._zeros = np.zeros(n)
        self._zeros2 = np.zeros(2 * n)
        self._lim = np.zeros(n)
        self._ones = np.ones(n)

    #: attributes that are views into the buffers above (rebound after a copy or unpickling)
    _VIEWS = ("u_lag", "w_lag", "u_f", "_v_lag2", "_v_zin", "_v_pred", "_v_u_cmd", "_v_w_exp",
              "_v_tmp2", "_v_tmp1", "_v_tmpf")

    def _bind_views(self) -> None:
        n = self.n
        self.u_lag = self._z[8:8 + n]
        self.w_lag = self._z[8 + n:]
        self.u_f = self._zf[8:]
        # views made once (a slice costs as much as a small ufunc call)
        self._v_lag2 = self._z[8:]                     # [u_lag, w_lag]
        self._v_zin = self._z[:8 + n]                  # [meas, pred, u_lag]
        self._v_pred = self._z[4:8]
        self._v_u_cmd = self._lag_in[:n]
        self._v_w_exp = self._lag_in[n:]
        self._v_tmp2 = self._tmp[8:]
        self._v_tmp1 = self._tmp[8:8 + n]
        self._v_tmpf = self._tmp[:8 + n]

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def _iso_changed(self) -> None:
        self._iso_any = bool(self.isolated.any())
        self._iso_tuple = tuple(int(j) for j in np.flatnonzero(self.isolated))

    # ------------------------------------------------------------------ the tick
    def step(self, now_us: int, frame: SensorFrame, est: StateEstimate | None,
             actuator_sp: ActuatorSetpoint | None, command: ActuatorCommand,
             in_air: bool) -> ActuatorDiagnosis:
        """One tick (see module doc). Inputs: this frame, the estimate, last tick's command."""
        if not self.settings.enabled:
            return self.last
        imu = frame.imu
        dt = imu.dt_s
        gyro = imu.gyro_frd_rad_s.tolist()
        acc_z = float(imu.accel_frd_m_s2[2])
        s = gyro[0] + gyro[1] + gyro[2] + acc_z          # finite sum <=> all finite (or overflow)
        if not (dt > 0.0 and (s - s == 0.0 or (math.isfinite(acc_z)
                                               and all(math.isfinite(g) for g in gyro)))):
            return self.last                     # a bad IMU sample: hold (the sensor FDD flags it)
        if abs(dt - self.coef.dt_s) > 1e-3 * self.coef.dt_s:
            self._use_tick(tick_coefficients(self.settings, self.airframe, dt))
        bat = frame.battery
        if bat is not None:
            v = bat.voltage_v
            if math.isfinite(v) and v > 1.0:
                self.volts = float(v)
        duty = command.command
        sd = sum(duty.tolist())
        armed = sd - sd == 0.0 or bool(np.all(np.isfinite(duty)))     # finite sum: all finite
        esc = frame.esc if armed else None
        self._esc_w = esc.rotor_speed_rad_s if esc is not None else None
        self._rotor_lag(duty, armed, dt)
        u_bz, height = self._measure(gyro, acc_z, est, dt)
        r, r_var, pred_t = self._residual(dt, u_bz)
        st = self.settings
        # ---- ESC evidence (direct)
        if esc is not None:
            self._esc_step(esc.rotor_speed_rad_s, duty, dt,
                           in_air and self.airborne_s >= st.arm_t, esc.current_a)
        elif frame.esc is None and self._esc_fault_any:
            self.esc_fault[:] = False
            self._esc_fault_any = False
        # ---- gating: detection only when airborne for FD_ARM_T and above FD_MIN_ALT
        airborne = in_air and armed and pred_t > self._t_air
        self.airborne_s = self.airborne_s + dt if airborne else 0.0
        armed_ok = airborne and self.airborne_s >= st.arm_t and height >= st.min_alt
        if not airborne or self.airborne_s < st.arm_t:
            self._settle(r, airborne)
        else:
            self._bank_step(r, r_var, dt, armed_ok)
        return self._publish()

    def _settle(self, r: list[float], airborne: bool) -> None:
        """Not (long enough) airborne: d follows the residual quickly, hypotheses restart."""
        dd = self.d
        for i in range(4):
            dd[i] += 0.05 * (r[i] - dd[i]) if airborne else (r[i] - dd[i])
        self.p_d = list(self.coef.r0)
        if self._iso_any:
            self.bank.reset(~self.isolated)
            self._bank_idle = False
        elif not self._bank_idle:
            self.bank.reset()
            self._bank_idle = True
        self.stat0 *= (1.0 - self.coef.a_nis)
        self._full_tick = False

    def _publish(self) -> ActuatorDiagnosis:
        bank = self.bank
        # the estimate published is the smoothed one the settle test uses (the raw per-tick
        # theta carries the random walk that lets it follow a step); a latched dead motor is 0
        if self._full_tick:                                  # every hypothesis running
            eff = np.where(self._accept_ok, self.e_smooth, 0.0)
            std = np.sqrt(bank.p)
        elif self._iso_any:                                  # idle hypotheses report healthy
            eff = self._ones.copy()
            std = self._zeros.copy()
            es, ok, p = self.e_smooth, self._accept_ok, bank.p
            for j in self._iso_tuple:
                eff[j] = es[j] if ok[j] else 0.0
                std[j] = math.sqrt(p[j])
        else:
            eff = self._ones.copy()
            std = self._zeros.copy()
        # (positional: detected, group_fault, isolated, residual_stat, actuator_stats,
        # effectiveness, effectiveness_std, effectiveness_accepted, esc_fault)
        self.last = ActuatorDiagnosis(
            bool(self.detected or self._iso_any), bool(self.group_fault), self._iso_tuple,
            float(self.stat0), self.stats.copy(), eff, std, self.accepted.copy(),
            self.esc_fault.copy())
        return self.last


__all__ = ["ActuatorDiagnosis", "ActuatorFdd", "FD_ESC_DEAD_FRAC", "G0"]
