"""The actuator FDD's settings: every FD_* parameter it reads and what follows from them.

:class:`ActuatorFddSettings` is what :meth:`ftcstack.fdd.actuators.ActuatorFdd.configure`
derives from the parameters and the airframe (nothing from the flight);
:class:`TickCoefficients` the per-tick filter coefficients at a tick dt (the nominal one, the
IMU rate, in the settings; the FDD derives them again if the IMU delivers another dt)::

    a_m = 1 - exp(-dt / tau_m)            motor lag            a_f = 1 - exp(-2 pi f_lpf dt)
    a_nis = 1 - exp(-dt / FD_NIS_TAU)     NIS average          a_slow = 1 - exp(-dt / FD_D_TAU)
    R0_i = (J_i sigma_alpha)^2 var_f + FD_R_TRQ^2,  R0_T = (m sigma_a)^2 var_f + FD_R_THR^2
    threshold = chi2_quantile(1 - FD_PFA, dof) / dof,  dof = 4 n_eff,
    n_eff = max(1, 2 FD_NIS_TAU / (2 tau_corr + dt)),  tau_corr = 1 / (2 pi FD_LPF_HZ)

with var_f = a_f / (2 - a_f) the variance ratio of the low-pass and sigma_alpha the gyro noise
differentiated (sigma_g sqrt(2) / dt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ftcstack.config import AirframeConfig
from ftcstack.fdd.kf_bank import chi2_quantile

#: every parameter the actuator FDD reads
ACTUATOR_FDD_PARAMS: tuple[str, ...] = (
    "FD_ACT_EN", "FD_PFA", "FD_SET_T", "FD_CLR_T", "FD_ISO_T", "FD_NIS_TAU", "FD_LPF_HZ",
    "FD_D_TAU", "FD_TH_RW", "FD_TH_MIN", "FD_SETTLE_T", "FD_SETTLE_TOL", "FD_DEAD_E",
    "FD_ARM_T", "FD_MIN_ALT", "FD_ISO_TOUT", "FD_ESC_TOL", "FD_ESC_T", "FD_ESC_DEAD_T",
    "FD_R_REL", "FD_R_TRQ", "FD_R_THR", "FD_WIND_SD")


@dataclass(frozen=True, slots=True)
class TickCoefficients:
    """Filter coefficients at one tick ``dt_s`` (see the module doc)."""

    dt_s: float
    a_m: float                      #: motor lag step
    a_f: float                      #: residual low-pass step
    a_nis: float                    #: NIS average step
    a_slow: float                   #: slow average of the prediction (model-error term)
    r0: tuple[float, ...]           #: residual noise floor per channel [Mx, My, Mz, T]
    q_d: tuple[float, ...]          #: random walk of the disturbance state d
    p_s0: tuple[float, ...]         #: the sensor hypotheses' restart covariance
    threshold: float                #: detection threshold on the averaged NIS / dof
    q_theta: float                  #: random walk of a thrust-loss estimate per tick
    settle_n: int                   #: ticks of the settle window (FD_SETTLE_T)
    bound_n: int                    #: ticks of the worsening-fault window (FD_SETTLE_T / 6)
    a_settle: float                 #: smoothing of the estimate the settle test uses


@dataclass(frozen=True, slots=True)
class ActuatorFddSettings:
    """What the actuator FDD uses of the FD_* parameters (see the parameter table)."""

    enabled: bool                   #: FD_ACT_EN
    pfa: float                      #: FD_PFA
    set_t: float                    #: FD_SET_T
    clr_t: float                    #: FD_CLR_T
    iso_t: float                    #: FD_ISO_T
    nis_tau: float                  #: FD_NIS_TAU
    lpf_hz: float                   #: FD_LPF_HZ
    d_tau: float                    #: FD_D_TAU
    th_rw: float                    #: FD_TH_RW
    th_min: float                   #: FD_TH_MIN
    settle_t: float                 #: FD_SETTLE_T
    settle_tol: float               #: FD_SETTLE_TOL
    dead_e: float                   #: FD_DEAD_E
    arm_t: float                    #: FD_ARM_T
    min_alt: float                  #: FD_MIN_ALT
    iso_tout: float                 #: FD_ISO_TOUT
    esc_tol: float                  #: FD_ESC_TOL
    esc_slow: float                 #: 1 - FD_ESC_TOL: a rotor slower than this x expected
    esc_t: float                    #: FD_ESC_T
    esc_dead_t: float               #: FD_ESC_DEAD_T
    r_rel: float                    #: FD_R_REL
    rho: tuple[float, ...]          #: relative model error per channel (perturbation x FD_R_REL)
    lag_err_s: float                #: motor time-constant error (perturbation x tau x FD_R_REL)
    r_trq: float                    #: FD_R_TRQ
    r_thr: float                    #: FD_R_THR
    wind_sd: float                  #: FD_WIND_SD
    tick: TickCoefficients          #: the coefficients at the nominal tick (IMU rate)


def actuator_settings(params: Mapping[str, float], airframe: AirframeConfig) -> ActuatorFddSettings:
    """The settings from the parameters and the airframe (its perturbation bounds, motor lag,
    inertia, mass, IMU noise and rate)."""
    def p(name: str) -> float:
        return float(params[name])

    pert = airframe.perturbation
    rel = p("FD_R_REL")
    rho = np.array([pert.inertia + pert.kt] * 3 + [pert.mass + pert.kt]) * rel
    tau_m_s = airframe.motor.time_constant_s
    esc_tol = p("FD_ESC_TOL")
    base = dict(
        enabled=bool(p("FD_ACT_EN")), pfa=p("FD_PFA"), set_t=p("FD_SET_T"), clr_t=p("FD_CLR_T"),
        iso_t=p("FD_ISO_T"), nis_tau=p("FD_NIS_TAU"), lpf_hz=p("FD_LPF_HZ"), d_tau=p("FD_D_TAU"),
        th_rw=p("FD_TH_RW"), th_min=p("FD_TH_MIN"), settle_t=p("FD_SETTLE_T"),
        settle_tol=p("FD_SETTLE_TOL"), dead_e=p("FD_DEAD_E"), arm_t=p("FD_ARM_T"),
        min_alt=p("FD_MIN_ALT"), iso_tout=p("FD_ISO_TOUT"), esc_tol=esc_tol,
        esc_slow=1.0 - esc_tol, esc_t=p("FD_ESC_T"), esc_dead_t=p("FD_ESC_DEAD_T"), r_rel=rel,
        rho=tuple(rho.tolist()), lag_err_s=pert.motor_time_constant * tau_m_s * rel,
        r_trq=p("FD_R_TRQ"), r_thr=p("FD_R_THR"), wind_sd=p("FD_WIND_SD"))
    dt = 1.0 / airframe.sensors.imu.rate_hz
    tick = _coefficients(airframe, dt, **{k: base[k] for k in _TICK_INPUTS})
    return ActuatorFddSettings(**base, tick=tick)


def tick_coefficients(s: ActuatorFddSettings, airframe: AirframeConfig,
                      dt: float) -> TickCoefficients:
    """The coefficients of the settings ``s`` at the tick ``dt`` (see the module doc)."""
    return _coefficients(airframe, dt, **{k: getattr(s, k) for k in _TICK_INPUTS})


#: the settings the tick coefficients depend on
_TICK_INPUTS = ("lpf_hz", "nis_tau", "d_tau", "r_trq", "r_thr", "pfa", "th_rw", "settle_t")


def _coefficients(airframe: AirframeConfig, dt: float, *, lpf_hz: float, nis_tau: float,
                  d_tau: float, r_trq: float, r_thr: float, pfa: float, th_rw: float,
                  settle_t: float) -> TickCoefficients:
    tau_m_s = airframe.motor.time_constant_s
    j_kg_m2 = np.asarray(airframe.inertia_kg_m2, dtype=float)
    mass_kg = airframe.mass_kg
    a_f = 1.0 - math.exp(-dt * 2.0 * math.pi * lpf_hz)
    imu = airframe.sensors.imu
    var_f = a_f / (2.0 - a_f)                 # variance ratio of the EMA
    rate = 1.0 / dt
    sg = imu.gyro_noise_rad_s_sqrt_hz * math.sqrt(rate) * math.sqrt(2.0) * rate   # alpha
    sa = imu.accel_noise_m_s2_sqrt_hz * math.sqrt(rate)
    r0 = np.array([(j_kg_m2[i] * sg) ** 2 * var_f + r_trq ** 2 for i in range(3)]
                  + [(mass_kg * sa) ** 2 * var_f + r_thr ** 2])
    q_d = r0 * (dt / d_tau) ** 2
    tau_corr = 1.0 / (2.0 * math.pi * lpf_hz)
    n_eff = max(1.0, 2.0 * nis_tau / (2.0 * tau_corr + dt))
    dof = 4.0 * n_eff
    settle_n = max(2, int(round(settle_t / dt)))
    return TickCoefficients(
        dt_s=dt, a_m=1.0 - math.exp(-dt / tau_m_s), a_f=a_f, a_nis=1.0 - math.exp(-dt / nis_tau),
        a_slow=1.0 - math.exp(-dt / d_tau), r0=tuple(r0.tolist()), q_d=tuple(q_d.tolist()),
        p_s0=tuple((1e3 * r0).tolist()), threshold=chi2_quantile(1.0 - pfa, dof) / dof,
        q_theta=th_rw ** 2 * dt, settle_n=settle_n, bound_n=max(1, settle_n // 6),
        a_settle=1.0 - math.exp(-dt * 6.0 / max(settle_t, dt)))


__all__ = ["ACTUATOR_FDD_PARAMS", "ActuatorFddSettings", "TickCoefficients", "actuator_settings",
           "tick_coefficients"]
