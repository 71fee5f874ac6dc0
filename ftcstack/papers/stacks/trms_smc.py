"""Adaptive second-order sliding-mode FTC of the twin-rotor MIMO system (ARFTC of the adaptive
robust FTC thesis).

Sees only :class:`ftcstack.topics.PlantSample` ``y = [psi (rad), phi (rad), tau1, tau2]`` (the
two encoders and the two rotor tachos, vehicles/trms.py) and returns ``PlantCommand`` ``u = [v1,
v2]`` (main, tail drive voltage, V, +-u_max_V) at ``tick_hz``. Its nominal model is the manual's
TRMS model (configs/plants/trms.yaml, equations (M1)-(M10) of vehicles/trms.py), same table.

Estimation. Per axis a model-based observer of [angle, rate, d] (angle'' = the model's
acceleration from (M1)-(M8) + d, d a slow acceleration-error state, so e'' is unbiased), and per
rotor a Kalman filter on [tau, K, u_F] (below) that also filters the tacho noise.

Control law (per axis; elevation psi: main rotor, azimuth phi: tail rotor). The plant has
relative degree 3 from the drive voltage (two integrations and the rotor lag), so, like the
thesis (eq 2.6: a reference model of the plant's relative degree; eq 2.14: sliding variables):

    yr from the reference model (s + wn)^-3 of the set-point,  e = y - yr
    s = e'' + 3 lam e' + 3 lam^2 e + lam^3 int(e)            relative degree 1 w.r.t. u
    s' = A(x) + G(x) u - yr''' + 3 lam e'' + 3 lam^2 e' + lam^3 e
                                        (A, G: (M1)-(M10) differentiated along the state)
    sigma = s' + beta s                                      second-order sliding mode on s
    sigma' = -eps sat(sigma / delta) - k sigma               Gao's reaching law
    =>  u' = (-eps sat(sigma / delta) - k sigma - beta s') / G,   u = integral of u'

so the drive voltage u the law wants at the rotor is continuous (integrated; the thesis' point
against the chattering ASMC); the unknown s'' terms are left to eps; the error integral is
clamped while u saturates (anti-windup). The azimuth law feeds forward the main rotor's
reaction-moment rate (M8) from the elevation's u.

FTC part (``ftc=True``), the thesis' failure model u_j = K_j v_j (loss of effectiveness) or
u_j = u_Fj (lock-in-place), written u_j = K_j v_j + u_Fj: K and u_F are estimated per rotor by
the adaptive identifier :meth:`_identify` (a Kalman filter on the exact discrete rotor lag, small
random walk, covariance reset on an innovation-mean change test), and the command is the law's u
inverted through them, v = (u - u_F_hat) / K_hat (low-passed estimates, K_hat >= lock_K); the
attainable range K_hat [-u_max, u_max] + u_F_hat bounds u. While K_hat < lock_K the rotor has no
authority (locked or dead: the compensability condition fails on that axis; for the TRMS the
tail lock leaves the azimuth uncontrolled): its error integral is frozen, u follows the
estimated locked output and the command is that output plus a +-probe_V sine (zero mean; it
keeps the identifier excited so the release is seen) until K_hat is back above lock_K + 0.3,
then control resumes bumplessly. ``ftc=False`` is the baseline: the same estimators and law with
the compensation off (K = 1, u_F = 0, no lock handling); the identifier still runs (its filtered
momenta are the baseline's too) and is reported in :meth:`status`, unused by the law.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import cont2discrete

from ftcstack.config import PlantTable
from ftcstack.topics import PlantCommand, PlantSample


def _sgn_s(w: float, width: float) -> float:
    """sign(w) smoothed over ``width``."""
    return math.tanh(w / width)


def _ackermann_obs(f: np.ndarray, poles: list[float]) -> np.ndarray:
    """Observer gain L placing the eigenvalues of (I - L H) F at ``poles`` (H = [1, 0, 0]),
    Ackermann's formula on the pair (F, H F)."""
    n = f.shape[0]
    h = np.zeros(n)
    h[0] = 1.0
    # filtered form x+ = F x + L (y - H F x): error e+ = (F - L H F) e; place (F - L H F)
    hf = h @ f
    obs = np.vstack([hf @ np.linalg.matrix_power(f, k) for k in range(n)])
    phi = np.eye(n)
    for z in poles:
        phi = phi @ (f - z * np.eye(n))
    en = np.zeros(n)
    en[-1] = 1.0
    return phi @ np.linalg.solve(obs, en)


class _RefModel:
    """Third-order reference model (s + wn)^-3 (thesis eq 2.6: relative degree of the plant),
    exact zero-order-hold discretisation; state [yr, yr', yr'']."""

    def __init__(self, wn: float, dt: float) -> None:
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-wn ** 3, -3 * wn ** 2, -3 * wn]])
        b = np.array([[0.0], [0.0], [wn ** 3]])
        self.a_c = a
        self.b_c = b[:, 0]
        ad, bd, *_ = cont2discrete((a, b, np.eye(3), np.zeros((3, 1))), dt, method="zoh")
        self.ad, self.bd = ad, bd[:, 0]
        self.x = np.zeros(3)

    def jerk(self, r: float) -> float:
        return float(self.a_c[2] @ self.x + self.b_c[2] * r)

    def step(self, r: float) -> None:
        self.x = self.ad @ self.x + self.bd * r


class TrmsArftc:
    """Adaptive robust (second-order sliding mode) FTC of the TRMS; see the module docstring.

    ``set_reference(psi_rad, phi_rad)`` sets the elevation and azimuth set-points (rad); they are
    smoothed by the reference model. ``step(now_us, sample)`` runs one tick (``tick_hz``)."""

    def __init__(self, table: PlantTable, ftc: bool = True, **opts: float) -> None:
        g = lambda k: float(opts.get(k, table[k]))  # noqa: E731
        v2 = lambda k: np.asarray(opts.get(k, table[k]), dtype=float)  # noqa: E731
        self.ftc = bool(ftc)
        self.tick_hz = g("tick_hz")
        self.dt = 1.0 / self.tick_hz
        self.p = {k: float(table[k]) for k in (
            "I1_kgm2", "I2_kgm2", "a1", "b1", "a2", "b2", "Mg_Nm", "B1psi_Nms", "B2psi_Nm",
            "B1phi_Nms", "B2phi_Nm", "Kgy_s", "k1", "k2", "T11_s", "T10", "T21_s", "T20",
            "Tp_s", "T0_s", "Kc_Nm", "u_max_V")}
        self.u_max = self.p["u_max_V"]
        self.lam = np.array([g("lambda_psi_radps"), g("lambda_phi_radps")])
        self.beta = v2("smc_beta")
        self.gao_eps, self.gao_k, self.gao_delta = v2("gao_eps"), v2("gao_k"), v2("gao_delta")
        self.lock_K = g("lock_K")
        self.probe_V = g("probe_V")
        self.probe_T_s = g("probe_period_s")
        # observers per axis: [angle, rate, d] with angle'' = model acceleration + d (d: the
        # model's acceleration error, so e'' is unbiased); discrete poles exp(-wn dt) (double,
        # angle and rate) and exp(-wd dt) (d)
        dt = self.dt
        self.F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        self.Bacc = np.array([0.5 * dt * dt, dt, 0.0])
        wd = g("obs_wd_radps")
        self.L = [_ackermann_obs(self.F, [float(np.exp(-w * dt))] * 2 + [float(np.exp(-wd * dt))])
                  for w in v2("obs_wn_radps")]
        # rotor identifier: exact discrete lag tau+ = a tau + b u, u = th1 v + th2 (Kalman)
        kk = np.array([self.p["k1"], self.p["k2"]])
        t1 = np.array([self.p["T11_s"], self.p["T21_s"]])
        t0 = np.array([self.p["T10"], self.p["T20"]])
        self.rot_a = np.exp(-t0 * dt / t1)
        self.rot_b = kk * (1.0 - self.rot_a) / t0
        self.id_Q = np.diag([g("adapt_q_tau") ** 2, *v2("adapt_q")])
        self.id_detect_s = g("adapt_detect_s")
        self.ctl_tau_s = g("adapt_ctl_tau_s")
        self.id_holdoff_s = g("adapt_holdoff_s")
        self.id_zthr = g("adapt_z")
        self.id_preset = g("adapt_p_reset")
        self.id_r = g("tacho_noise") ** 2
        wn = g("ref_wn_radps")
        self.ref = [_RefModel(wn, self.dt), _RefModel(wn, self.dt)]
        self.r = np.zeros(2)
        self.reset()

    @classmethod
    def from_table(cls, table: PlantTable, ftc: bool = True, **opts: float) -> "TrmsArftc":
        return cls(table, ftc=ftc, **opts)

    def reset(self) -> None:
        """Forget all state (estimates, integrals, failure estimates); the next sample restarts."""
        self.xo = np.zeros((2, 3))      # per axis [angle (rad), rate (rad/s), d (rad/s^2)]
        self.acc = np.zeros(2)          # model acceleration + d (rad/s^2)
        self.acc_model = np.zeros(2)
        self.xr = 0.0                   # reaction-filter state (M8) from the tacho
        self.tau = np.zeros(2)
        self.ie = np.zeros(2)           # integral of the tracking error (rad s)
        self.e = np.zeros(2)
        self.s = np.zeros(2)
        self.sigma = np.zeros(2)
        self.v = np.zeros(2)            # last command (applied during the last interval)
        self.u = np.zeros(2)            # the drive voltage the law wants at each rotor (V)
        self.z = np.tile(np.array([0.0, 1.0, 0.0]), (2, 1))  # per rotor [tau, K_hat, u_F_hat V]
        self.P = np.tile(np.diag([1e-4, 1e-3, 1e-3]), (2, 1, 1))
        self.th_ctl = np.tile(np.array([1.0, 0.0]), (2, 1))  # (K, u_F) used by the inversion
        self.nu_bar = np.zeros(2)                          # innovations' running mean
        self.n_reset = np.zeros(2, dtype=int)
        self.holdoff = np.zeros(2)
        self.locked = np.zeros(2, dtype=bool)
        self.was_locked = np.zeros(2, dtype=bool)
        self.t_s = 0.0
        self.started = False

    @property
    def th1(self) -> np.ndarray:
        """Estimated effectiveness per rotor (K_hat)."""
        return self.z[:, 1]

    @property
    def th2(self) -> np.ndarray:
        """Estimated fixed output per rotor (V): the lock value (0 when healthy / LOE)."""
        return self.z[:, 2]

    @property
    def ang(self) -> np.ndarray:
        return self.xo[:, 0]

    @property
    def rate(self) -> np.ndarray:
        return self.xo[:, 1]

    def set_reference(self, psi_rad: float, phi_rad: float) -> None:
        """Elevation and azimuth set-points (rad)."""
        self.r = np.array([float(psi_rad), float(phi_rad)])

    # ------------------------------------------------------------------ the nominal model
    def _accel(self, ang: np.ndarray, rate: np.ndarray, tau: np.ndarray, xr: float
               ) -> tuple[np.ndarray, dict]:
        """psi'', phi'' of the nominal (M1)-(M8) (Coulomb sign smoothed over 0.05 rad/s)."""
        p = self.p
        psi, phi = ang
        dpsi, dphi = rate
        m1 = p["a1"] * tau[0] * abs(tau[0]) + p["b1"] * tau[0]
        m2 = p["a2"] * tau[1] * abs(tau[1]) + p["b2"] * tau[1]
        h = 1.0 - p["Kgy_s"] * dphi * math.cos(psi)
        rr = p["T0_s"] / p["Tp_s"]
        mr = p["Kc_Nm"] * (rr * tau[0] + (1.0 - rr) * xr)
        ddpsi = (m1 * h - p["Mg_Nm"] * math.sin(psi) - p["B1psi_Nms"] * dpsi
                 - p["B2psi_Nm"] * _sgn_s(dpsi, 0.05)) / p["I1_kgm2"]
        ddphi = (m2 - p["B1phi_Nms"] * dphi - p["B2phi_Nm"] * _sgn_s(dphi, 0.05)
                 - mr) / p["I2_kgm2"]
        return np.array([ddpsi, ddphi]), {"m1": m1, "m2": m2, "h": h, "rr": rr}

    # ------------------------------------------------------------------ one tick
    def step(self, now_us: int, sample: PlantSample) -> PlantCommand:
        """One control tick (fixed step 1/tick_hz, lockstep) from the sample at ``now_us``; the
        command holds until the next tick."""
        p, dt = self.p, self.dt
        y = np.asarray(sample.y, dtype=float)
        tau = y[2:4].copy()          # tachos; replaced by the identifier's filtered momenta
        if not self.started:
            self.xo[:, 0] = y[0:2]
            self.z[:, 0] = tau
            self.xr = tau[0]
            for i in range(2):
                self.ref[i].x = np.array([y[i], 0.0, 0.0])
            self.started = True
        else:
            # --- observers: predict with the model acceleration, correct with the encoders
            for i in range(2):
                xp = self.F @ self.xo[i] + self.Bacc * self.acc_model[i]
                self.xo[i] = xp + self.L[i] * (y[i] - xp[0])
            self.xr += dt * (0.5 * (self.tau[0] + tau[0]) - self.xr) / p["Tp_s"]
            # --- rotor identifier (M9)/(M10) with u = th1 v + th2, v applied last interval
            tau = self._identify(tau)
        self.t_s = now_us * 1e-6
        acc_m, m = self._accel(self.ang, self.rate, tau, self.xr)
        self.tau = tau
        self.acc_model = acc_m
        acc = acc_m + self.xo[:, 2]
        self.acc = acc

        # --- sliding variables (integral form, poles (p + lambda)^3) and the jerk model
        psi = self.ang[0]
        dpsi, dphi = self.rate
        lam = self.lam
        yr = np.array([self.ref[0].x[0], self.ref[1].x[0]])
        dyr = np.array([self.ref[0].x[1], self.ref[1].x[1]])
        ddyr = np.array([self.ref[0].x[2], self.ref[1].x[2]])
        jr = np.array([self.ref[i].jerk(self.r[i]) for i in range(2)])
        e, de, dde = self.ang - yr, self.rate - dyr, acc - ddyr
        self.e = e
        s = dde + 3.0 * lam * de + 3.0 * lam ** 2 * e + lam ** 3 * self.ie
        self.s = s

        # the estimates the inversion uses: low-passed (a just-reset estimate is uncertain
        # and jumps; certainty equivalence on it would spike the command), K >= lock_K
        a_f = dt / (self.ctl_tau_s + dt)
        self.th_ctl += a_f * (np.column_stack([self.th1, self.th2]) - self.th_ctl)
        th1 = np.maximum(self.th_ctl[:, 0], self.lock_K) if self.ftc else np.ones(2)
        th2 = self.th_ctl[:, 1] if self.ftc else np.zeros(2)
        locked = self.locked if self.ftc else np.zeros(2, dtype=bool)
        v = np.zeros(2)
        # elevation: psi''' = A1 + G1 u1 ((M1)-(M5), (M9) differentiated)
        m1p = 2.0 * p["a1"] * abs(tau[0]) + p["b1"]
        dh = -p["Kgy_s"] * (acc[1] * math.cos(psi) - dphi * dpsi * math.sin(psi))
        g1 = m1p * m["h"] * p["k1"] / (p["I1_kgm2"] * p["T11_s"])
        a1 = (-m1p * m["h"] * p["T10"] * tau[0] / p["T11_s"] + m["m1"] * dh
              - p["Mg_Nm"] * math.cos(psi) * dpsi - p["B1psi_Nms"] * acc[0]) / p["I1_kgm2"]
        v[0] = self._axis(0, a1, g1, jr[0], e[0], de[0], dde[0], th1[0], th2[0], locked[0])
        # azimuth: phi''' = A2 + G2 u2 ((M6)-(M8), (M10)); the main rotor's reaction moment
        # rate from its momentum and the drive voltage just chosen for it
        dtau1 = (p["k1"] * self.u[0] - p["T10"] * tau[0]) / p["T11_s"]
        dmr = p["Kc_Nm"] * (m["rr"] * dtau1 + (1.0 - m["rr"]) * (tau[0] - self.xr) / p["Tp_s"])
        m2p = 2.0 * p["a2"] * abs(tau[1]) + p["b2"]
        g2 = m2p * p["k2"] / (p["I2_kgm2"] * p["T21_s"])
        a2 = (-m2p * p["T20"] * tau[1] / p["T21_s"] - p["B1phi_Nms"] * acc[1] - dmr) / p["I2_kgm2"]
        v[1] = self._axis(1, a2, g2, jr[1], e[1], de[1], dde[1], th1[1], th2[1], locked[1])
        self.v = v
        for i in range(2):
            self.ref[i].step(self.r[i])
        return PlantCommand(now_us, v.copy())

    def _axis(self, i: int, a: float, g: float, jr: float, e: float, de: float, dde: float,
              th1: float, th2: float, locked: bool) -> float:
        """Second-order sliding mode of axis i (thesis eq 2.14 ff.): with s' = A + G u - yr'''
        + 3 lam e'' + 3 lam^2 e' + lam^3 e and sigma = s' + beta s, Gao's reaching law
        sigma' = -eps sat(sigma / delta) - k sigma gives the control rate
        u' = (-eps sat - k sigma - beta s') / G (the unknown s'' terms are left to eps);
        u is integrated (a continuous control) and inverted through the failure estimate."""
        lam, dt = self.lam[i], self.dt
        s = self.s[i]
        sdot = a + g * self.u[i] - jr + 3.0 * lam * dde + 3.0 * lam ** 2 * de + lam ** 3 * e
        sig = sdot + self.beta[i] * s
        self.sigma[i] = sig
        du = (-self.gao_eps[i] * float(np.clip(sig / self.gao_delta[i], -1.0, 1.0))
              - self.gao_k[i] * sig - self.beta[i] * sdot) / g
        if locked:      # no authority: u follows the locked output, integral frozen; the
            # command is that output plus a small sine probe (zero mean: it keeps the
            # identifier excited so the release is seen, and costs no kick at the release)
            u_fix = float(self.th_ctl[i, 1])
            self.u[i] = u_fix
            self.was_locked[i] = True
            v = u_fix + self.probe_V * math.sin(2.0 * math.pi * self.t_s / self.probe_T_s)
            return float(np.clip(v, -self.u_max, self.u_max))
        if self.was_locked[i]:      # authority back: bumpless, from the estimates as they are
            self.was_locked[i] = False
            self.th_ctl[i] = (self.th1[i], self.th2[i])
            th1, th2 = max(float(self.th1[i]), self.lock_K), float(self.th2[i])
            self.u[i] = th1 * self.v[i] + th2
        u = self.u[i] + dt * du
        # the drive voltages this actuator can deliver now: th1 [-umax, umax] + th2
        lo, hi = th2 - th1 * self.u_max, th2 + th1 * self.u_max
        u_c = min(max(u, lo), hi)
        if u_c == u or (e > 0) != (u > u_c):        # integral anti-windup (clamping)
            self.ie[i] += dt * e
        self.u[i] = u_c
        v = (u_c - th2) / th1
        return float(np.clip(v, -self.u_max, self.u_max))

    def _identify(self, tau_meas: np.ndarray) -> np.ndarray:
        """Adaptive identification of the failure model u = th1 v + th2 (the thesis:
        loss of effectiveness th1 = K, th2 = 0; lock th1 = 0, th2 = u_F) on the rotor lags
        (M9), (M10): a Kalman filter on z = [tau, th1, th2] with the exact discrete lag
        tau_k+1 = a tau_k + b (th1 v_k + th2) (linear in z for the known command v_k),
        random-walk parameters (``adapt_q``, small: smooth estimates) whose covariance is reset
        to ``adapt_p_reset`` when the innovations' running mean leaves +-adapt_z sigma (an
        abrupt failure or repair); projection th1 in [0, 1.1], th2 in +-u_max. Returns the
        filtered rotor momenta."""
        gd = self.dt / self.id_detect_s
        for j in range(2):
            a, b, v = self.rot_a[j], self.rot_b[j], self.v[j]
            f = np.array([[a, b * v, b], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
            z = f @ self.z[j]
            P = f @ self.P[j] @ f.T + self.id_Q
            sgm = P[0, 0] + self.id_r
            nu = tau_meas[j] - z[0]
            k = P[:, 0] / sgm
            z = z + k * nu
            P = P - np.outer(k, P[0, :])
            z[1] = min(max(z[1], 0.0), 1.1)
            z[2] = min(max(z[2], -self.u_max), self.u_max)
            self.nu_bar[j] += gd * (nu - self.nu_bar[j])
            self.holdoff[j] = max(0.0, self.holdoff[j] - self.dt)
            if (abs(self.nu_bar[j]) > self.id_zthr * math.sqrt(sgm * gd / 2.0)
                    and self.holdoff[j] == 0.0):
                self.holdoff[j] = self.id_holdoff_s
                P[1:, 1:] = np.maximum(P[1:, 1:], self.id_preset)
                P[1, 2] = P[2, 1] = 0.0
                P[0, 1:] = P[1:, 0] = 0.0
                self.nu_bar[j] = 0.0
                self.n_reset[j] += 1
            self.z[j], self.P[j] = z, P
        # no authority (locked or dead) while K_hat < lock_K, with hysteresis
        self.locked = np.where(self.locked, self.th1 < self.lock_K + 0.3, self.th1 < self.lock_K)
        return self.z[:, 0].copy()

    def status(self) -> dict[str, float]:
        """Estimates (rad, rad/s), references (rad), sliding variables, failure estimates
        (K_hat, u_F_hat in V), no-authority flags and the FTC switch (floats)."""
        out = {"psi_hat_rad": float(self.ang[0]), "phi_hat_rad": float(self.ang[1]),
               "dpsi_hat_radps": float(self.rate[0]), "dphi_hat_radps": float(self.rate[1]),
               "psi_ref_rad": float(self.ref[0].x[0]), "phi_ref_rad": float(self.ref[1].x[0]),
               "s1": float(self.s[0]), "s2": float(self.s[1]),
               "sigma1": float(self.sigma[0]), "sigma2": float(self.sigma[1]),
               "K_hat_main": float(self.th1[0]), "K_hat_tail": float(self.th1[1]),
               "uF_hat_main_V": float(self.th2[0]), "uF_hat_tail_V": float(self.th2[1]),
               "fault_resets_main": float(self.n_reset[0]),
               "fault_resets_tail": float(self.n_reset[1]),
               "locked_main": float(self.locked[0]), "locked_tail": float(self.locked[1]),
               "ftc": float(self.ftc)}
        return out
