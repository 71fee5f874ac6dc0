"""NDI + UDE flight-path-angle control with primary/secondary allocation (Dhadekar &
Talole, "Robust Fault Tolerant Longitudinal Aircraft Control", IFAC-PapersOnLine 51-1, 2018) for the longitudinal transport aircraft (vehicles/longitudinal.py
documents y = [gamma, theta, q] rad, rad, rad/s and u = u_measured = [de, ds] rad).

Per tick (``tick_hz``), from the measured sample only:

1. Reference model (paper Assumption 4.4): gamma_d enters through (1 + ref_tau s)^-3, giving
   yd, yd', yd'', yd'''.
2. Output derivatives (Assumption 4.3, "calculated analytically") from the nominal model with
   the air-relative angle-of-attack offset alpha_w_hat (gust) estimated by a second-order
   observer on the gamma residual (our addition, part of the disturbance estimation):
   alpha = theta - gamma_hat + alpha_w_hat (gamma_hat: the observer's filtered gamma, which
   halves the sensor noise in y''), y' = f1, y'' = a0 f1 + (-a0 + a1 sin theta) q.
3. NDI (eq. 8-12): y''' = Lf3h + Lg u0 + d1, Lf3h = a0 y'' + a1 cos(theta) q^2
   + (-a0 + a1 sin theta) f2, Lg = (-a0 + a1 sin theta) be;
   u0 = (-Lf3h - d1_hat + nu) / Lg, nu = yd''' - k1 e - k2 e' - k3 e'' (e = y - yd), gains from
   (s^2 + 2 zeta wn s + wn^2)(s + p), p = third_pole_ratio zeta wn, scaled so that the 2 %
   settling time of the error dynamics is settling_s.
4. UDE (eq. 14-19): d1_hat = G_f(s) d1, G_f = (2 tau s + 1)/(tau^2 s^2 + 2 tau s + 1),
   d1 = y''' - (Lf3h + Lg u_meas), u_meas = (be de_meas + bs ds_meas) / be the elevator
   equivalent of the MEASURED surface positions (so the actuator lag, the saturation and the
   fault are not lumped in: the UDE neither fights the 50 ms lag nor winds up on the limits);
   realised without y''' as d1_hat = C xi + (2/tau) y'', xi' = A xi + A B y'' - B (Lf3h +
   Lg u_meas) (G_f in controllable form, ZOH-discretised, inputs averaged over the tick).
5. FDD (paper: "comparing the actuator output which is measurable with the command"): the
   expected surface position m = lag(sat(command)) (nominal actuator lag); over a window,
   w1_ls = sum(y m) / sum(m^2) of the measured elevator y; it is accepted (settled) only if the
   window has excitation (RMS m >= fdd_min_rms) and the fit explains it (residual RMS <=
   4 sigma_surface + fdd_settle_resid RMS m), else the last settled value is held; |w1 - 1| <
   fdd_unity_band counts as healthy.
6. Allocation (eq. 20-21): [de, ds] = N u0, N = [1, (1 - w1) be / (w2 bs)] (w2 = 1).

``ude=False`` is NDI alone (d1_hat = 0, alpha_w_hat = 0): the paper's comparison. ``ftc=False``
keeps w1 = 1 (no FDD-driven reallocation).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.linalg import expm
from scipy.signal import cont2discrete

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.topics import PlantCommand, PlantSample


def model_coefficients(p: PlantTable | dict) -> dict[str, float]:
    """a0..a4, be, bs (Dhadekar & Talole 2018) of the nominal model, from the plant table (the same
    formulas as vehicles/longitudinal.py, which the stack may not import)."""
    g = (lambda k: float(p[k]))
    V = g("mach") * g("sound_speed_mps")
    m = g("weight_N") / g("g_mps2")
    qbar = 0.5 * g("rho_kgpm3") * V * V
    S, c, Iy = g("S_m2"), g("cbar_m"), g("Iy_kgm2")
    z_alpha = -(g("CL_alpha") + g("CD")) * qbar * S / (m * V)
    z_de = -g("CL_delta_e") * qbar * S / (m * V)
    k_m = qbar * S * c / Iy
    m_alphadot = g("Cm_alphadot") * c / (2.0 * V) * k_m
    be = g("Cm_delta_e") * k_m + m_alphadot * z_de
    return {"V": V, "a0": z_alpha, "a1": g("g_mps2") / V,
            "a2": g("Cm_alpha") * k_m + m_alphadot * z_alpha,
            "a3": g("Cm_q") * c / (2.0 * V) * k_m + m_alphadot, "a4": m_alphadot,
            "be": be, "bs": g("stab_to_elev_effectiveness") * be,
            "alpha0": math.radians(g("alpha0_deg")), "theta0": math.radians(g("theta0_deg"))}


def settling_time_s(k1: float, k2: float, k3: float, band: float = 0.02, t_max_s: float = 20.0) -> float:
    """2 % settling time of e''' + k3 e'' + k2 e' + k1 e = 0 from e = 1 (= that of the step
    response of the reference-to-output loop), on a 1 ms grid."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-k1, -k2, -k3]])
    phi = expm(A * 1e-3)
    x = np.array([1.0, 0.0, 0.0])
    last = 0.0
    for i in range(1, int(t_max_s * 1000) + 1):
        x = phi @ x
        if abs(x[0]) > band:
            last = i * 1e-3
    return last


def ndi_gains(settling_s: float, zeta: float, third_pole_ratio: float) -> tuple[float, float, float]:
    """k1, k2, k3 of e''' + k3 e'' + k2 e' + k1 e = 0 with poles (s^2 + 2 zeta wn s + wn^2)(s + p),
    p = third_pole_ratio zeta wn, zeta wn chosen so that the 2 % settling time is settling_s
    (the pattern's settling time scales as 1 / (zeta wn))."""
    def gains(sigma: float) -> tuple[float, float, float]:
        wn, p = sigma / zeta, third_pole_ratio * sigma
        return wn * wn * p, wn * wn + 2.0 * sigma * p, 2.0 * sigma + p
    sigma = settling_time_s(*gains(1.0)) / settling_s
    return gains(sigma)


class EffectivenessLS:
    """Windowed least squares of the measured surface position y against the expected one m
    (nominal lag of the saturated command): w = sum(y m) / sum(m^2), with the settle condition
    of the module docstring. O(1) per sample (running sums over a deque)."""

    def __init__(self, n: int, tau_s: float, dt_s: float, sigma_rad: float, min_rms_rad: float,
                 settle_resid: float, unity_band: float) -> None:
        self.n, self.a = n, math.exp(-dt_s / tau_s)
        self.sigma, self.min_rms, self.settle, self.band = sigma_rad, min_rms_rad, settle_resid, unity_band
        self.m = 0.0
        self.buf: deque[tuple[float, float]] = deque()
        self.s_mm = self.s_ym = self.s_yy = 0.0
        self.w = 1.0
        self.w_ls = 1.0
        self.settled = True

    def update(self, y: float, cmd_prev: float) -> float:
        """One sample: y measured now, cmd_prev the (saturated) command applied since the last."""
        self.m = self.a * self.m + (1.0 - self.a) * cmd_prev
        m = self.m
        self.buf.append((y, m))
        self.s_mm += m * m
        self.s_ym += y * m
        self.s_yy += y * y
        if len(self.buf) > self.n:
            yo, mo = self.buf.popleft()
            self.s_mm -= mo * mo
            self.s_ym -= yo * mo
            self.s_yy -= yo * yo
        k = len(self.buf)
        if k < self.n or self.s_mm <= k * self.min_rms ** 2:
            self.settled = False
            return self.w
        w = self.s_ym / self.s_mm
        resid = max(0.0, self.s_yy - 2.0 * w * self.s_ym + w * w * self.s_mm) / k
        rms_m = math.sqrt(self.s_mm / k)
        self.w_ls = w
        self.settled = math.sqrt(resid) <= 4.0 * self.sigma + self.settle * rms_m
        if self.settled:
            w = min(1.0, max(0.0, w))
            self.w = 1.0 if abs(w - 1.0) < self.band else w
        return self.w


class NdiUdeController:
    """The §001 stack: ``step(now_us, sample) -> PlantCommand`` at ``tick_hz``."""

    def __init__(self, table: PlantTable, *, ftc: bool = True, ude: bool = True,
                 tick_hz: float | None = None, tau_ude_s: float | None = None,
                 filtered_gamma: bool = True) -> None:
        self.table = table
        self.filtered_gamma = filtered_gamma
        self.ftc, self.ude = ftc, ude
        self.c = model_coefficients(table)
        self.tick_hz = float(tick_hz or table["tick_hz"])
        self.dt_s = 1.0 / self.tick_hz
        self.tau_s = float(tau_ude_s or table["tau_ude_s"])
        self.k1, self.k2, self.k3 = ndi_gains(float(table["settling_s"]), float(table["zeta"]),
                                              float(table["third_pole_ratio"]))
        self.delta_max_rad = math.radians(float(table["delta_max_deg"]))
        # UDE filter G_f in controllable canonical form, inputs [y'', Lf3h + Lg u_meas]
        tau = self.tau_s
        A = np.array([[0.0, 1.0], [-1.0 / tau ** 2, -2.0 / tau]])
        B = np.array([[0.0], [1.0]])
        Bin = np.hstack([A @ B, -B])
        ad, bd, _, _, _ = cont2discrete((A, Bin, np.eye(2), np.zeros((2, 2))), self.dt_s, "zoh")
        self._ad, self._bd = ad, bd
        self._cu = (1.0 / tau ** 2, 2.0 / tau)
        # alpha-offset observer: s^2 + l1 s - a0 l2 = s^2 + 2 z w s + w^2
        wo, zo = float(table["alpha_obs_wn_radps"]), float(table["alpha_obs_zeta"])
        self.l1, self.l2 = 2.0 * zo * wo, wo * wo / (-self.c["a0"])
        self.fdd = EffectivenessLS(
            n=max(2, int(round(float(table["fdd_window_s"]) * self.tick_hz))),
            tau_s=float(table["actuator_tau_s"]), dt_s=self.dt_s,
            sigma_rad=math.radians(float(table["surface_noise_deg"])),
            min_rms_rad=math.radians(float(table["fdd_min_rms_deg"])),
            settle_resid=float(table["fdd_settle_resid"]),
            unity_band=float(table["fdd_unity_band"]))
        self.ref_tau_s = float(table["ref_tau_s"])
        self.gamma_cmd_rad = math.radians(float(table["gamma0_deg"]))
        self._ref: list[float] | None = None       # yd, yd', yd''
        self._xi = np.zeros(2)
        self._gamma_hat = 0.0
        self._alpha_w_hat = 0.0
        self._prev: tuple[float, float] | None = None     # (y'', Lf3h + Lg u_meas) of last tick
        self._cmd = (0.0, 0.0)
        self._last_us: int | None = None
        self._st: dict[str, float] = {}

    @classmethod
    def from_table(cls, table: PlantTable | str = "transport_longitudinal", ftc: bool = True,
                   **opts) -> "NdiUdeController":
        """Build from the plant table (name or PlantTable); opts: ude, tick_hz, tau_ude_s,
        filtered_gamma."""
        tab = load_plant_table(table) if isinstance(table, str) else table
        return cls(tab, ftc=ftc, **opts)

    def set_reference(self, gamma_rad: float) -> None:
        """Flight-path-angle setpoint gamma_d (rad); shaped by the third-order reference model."""
        self.gamma_cmd_rad = float(gamma_rad)

    # --- one tick ---------------------------------------------------------------------------------
    def _reference(self, gamma_meas: float) -> tuple[float, float, float, float]:
        if self._ref is None:
            self._ref = [gamma_meas, 0.0, 0.0]
        w = 1.0 / self.ref_tau_s
        r0, r1, r2 = self._ref
        r3 = w ** 3 * (self.gamma_cmd_rad - r0) - 3.0 * w * w * r1 - 3.0 * w * r2
        out = (r0, r1, r2, r3)
        # semi-implicit Euler on the chain (stable for dt w << 1)
        r2 += self.dt_s * r3
        r1 += self.dt_s * r2
        r0 += self.dt_s * r1
        self._ref = [r0, r1, r2]
        return out

    def step(self, now_us: int, sample: PlantSample) -> PlantCommand:
        """NDI + UDE + FDD + allocation on one sample (the command applies until the next)."""
        c = self.c
        dt = self.dt_s
        gamma, theta, q = (float(v) for v in sample.y[:3])
        de_meas = float(sample.u_measured[0])
        first = self._last_us is None
        self._last_us = now_us
        # FDD: measured elevator vs the expected (lagged) position of the last command
        if not self.ftc:
            w1 = 1.0
        else:
            w1 = self.fdd.w if first else self.fdd.update(de_meas, self._cmd[0])
        # alpha-offset observer (gust), on the gamma residual
        if first:
            self._gamma_hat = gamma
        sin_t, cos_t = math.sin(theta), math.cos(theta)
        dcos = cos_t - math.cos(c["theta0"])
        if self.ude and not first:
            r = gamma - self._gamma_hat
            alpha_p = theta - gamma + self._alpha_w_hat - c["alpha0"]
            f1p = -c["a0"] * alpha_p - c["a1"] * dcos
            self._gamma_hat += dt * (f1p + self.l1 * r)
            self._alpha_w_hat += dt * (self.l2 * r)
        aw = self._alpha_w_hat if self.ude else 0.0
        gamma_f = self._gamma_hat if (self.ude and self.filtered_gamma) else gamma
        alpha = theta - gamma_f + aw - c["alpha0"]
        f1 = -c["a0"] * alpha - c["a1"] * dcos
        f2 = c["a2"] * alpha + c["a3"] * q + c["a1"] * c["a4"] * dcos
        g12 = -c["a0"] + c["a1"] * sin_t
        y1 = f1
        y2 = c["a0"] * f1 + g12 * q
        lf3h = c["a0"] * y2 + c["a1"] * cos_t * q * q + g12 * f2
        lg = g12 * c["be"]
        # UDE on measured quantities only: phi = Lf3h + Lg u_meas (u_meas: the elevator
        # equivalent of the measured surface positions), trapezoidal hold of [y'', phi]
        u_meas = (c["be"] * de_meas + c["bs"] * float(sample.u_measured[1])) / c["be"]
        cur = (y2, lf3h + lg * u_meas)
        if self.ude:
            if self._prev is not None:
                self._xi = self._ad @ self._xi + self._bd @ (0.5 * (np.array(self._prev) + np.array(cur)))
            else:
                # start at rest with d1_hat = 0: C xi = -(2 / tau) y''
                self._xi = np.array([-2.0 * self.tau_s * y2, 0.0])
            self._prev = cur
            d1_hat = self._cu[0] * self._xi[0] + self._cu[1] * self._xi[1] + (2.0 / self.tau_s) * y2
        else:
            d1_hat = 0.0
        # NDI
        yd, yd1, yd2, yd3 = self._reference(gamma)
        e, e1, e2 = gamma - yd, y1 - yd1, y2 - yd2
        nu = yd3 - self.k1 * e - self.k2 * e1 - self.k3 * e2
        u0 = (-lf3h - d1_hat + nu) / lg
        # allocation N(w1, w2)
        w2 = 1.0
        lim = self.delta_max_rad
        de_c = u0
        ds_c = (1.0 - w1) * c["be"] / (w2 * c["bs"]) * u0
        de_s, ds_s = min(lim, max(-lim, de_c)), min(lim, max(-lim, ds_c))
        u0_ach = (w1 * c["be"] * de_s + w2 * c["bs"] * ds_s) / c["be"]
        self._cmd = (de_s, ds_s)
        # lumped disturbance relative to the nominal model without the alpha offset (paper's d1)
        alpha_n = theta - gamma - c["alpha0"]
        f1n = -c["a0"] * alpha_n - c["a1"] * dcos
        f2n = c["a2"] * alpha_n + c["a3"] * q + c["a1"] * c["a4"] * dcos
        y2n = c["a0"] * f1n + g12 * q
        lf3h_n = c["a0"] * y2n + c["a1"] * cos_t * q * q + g12 * f2n
        self._st = {"gamma_ref_rad": yd, "gamma_cmd_rad": self.gamma_cmd_rad,
                    "gamma_dot_hat_radps": y1, "gamma_ddot_hat_radps2": y2,
                    "alpha_w_hat_rad": aw, "d1_hat": d1_hat,
                    "d1_hat_total": d1_hat + (lf3h - lf3h_n), "nu": nu, "u0_rad": u0,
                    "u0_ach_rad": u0_ach, "lg": lg, "w1_hat": w1, "w1_ls": self.fdd.w_ls,
                    "fdd_settled": float(self.fdd.settled),
                    # a surface counts as saturated only if it still acts (w > 0)
                    "saturated": float((abs(de_c) > lim and w1 > 0.0) or abs(ds_c) > lim),
                    "mode": 0.0 if w1 >= 1.0 else (2.0 if w1 <= 0.05 else 1.0),
                    "ftc": float(self.ftc), "ude": float(self.ude)}
        return PlantCommand(now_us, np.array([de_s, ds_s]))

    def status(self) -> dict[str, float]:
        """Estimates, fault estimate and mode (0 healthy, 1 partial, 2 elevator failed)."""
        return dict(self._st)
