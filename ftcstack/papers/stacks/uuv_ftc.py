"""Active FTC of the NPS UUV steering subsystem (Nabil, Sobaih & Abou Zalam
2013, "Active Fault Tolerant Control of Unmanned Underwater Vehicles"): a six-filter
Kalman bank for fault detection and isolation, effectiveness estimation, the reconfiguration
condition (eq. (70)) and eigenstructure assignment by SVD / null space (eq. (71)-(87)).

Sees only :class:`PlantSample` (``y = [r rad/s, psi rad]``) and returns :class:`PlantCommand`
(``u = [delta_rb, delta_rs]`` bow / stern rudder in rad), at ``tick_hz`` = 1 / ts_s (10 Hz).
Its model is the ZOH at ts_s of the table's nominal (Ac, Bc, C) (configs/plants/uuv_npsteering).

**Bank** (:class:`JosephKalmanBank`, a :class:`ftcstack.fdd.kf_bank.KalmanFilterBank` with the
Joseph covariance update; states padded to ``[v, r, psi, g_a1, g_a2, g_s1, g_s2]``). Each of the
six filters assumes its *included* components healthy and does not trust the *excluded* ones
(eq. (34)-(35): B_excl, C_excl): an excluded rudder or sensor gets a free effectiveness loss g in
[0, 1] (x+ = A x + B u - B diag(u) g_a, y = (I - diag(g_s)) C x linearised at the prior; a
constrained KF by estimate projection), and the sensor filters take both rudders as unknown
inputs (process noise sigma_u^2 B B^T, so only the kinematics psi_dot = r links y to x):

    filter      included                  excluded (unknown)           fires on
    act_group   both rudders, both sensors -                           any fault
    act1        rudder 1, both sensors    g_a2                         rudder 1
    act2        rudder 2, both sensors    g_a1                         rudder 2
    sen_group   both sensors              both rudders (inputs)        sensor faults
    sen1        sensor r                  both rudders, g_s2           sensor 1
    sen2        sensor psi                both rudders, g_s1           sensor 2

Residual: the NIS plus the cost of the projection, d^2 / P_jj for an effectiveness the data pull
outside [0, 1] by d (= the NIS when no bound is active). The two rudders move r and psi along
almost the same output direction in one sample (C b_1 and C b_2 are parallel to 1e-3), so a
stern-rudder loss is told from a bow one first by its sign (the bow filter would need a negative
loss) and later by the sway response. A nominal NIS over the chi2(2) ``fdd_reopen_prob``
quantile reopens every free effectiveness variance (a fault onset: the filters that exclude the
faulty part follow it at once). Threshold from the noise: the chi2 (1 - ``fdd_p_false_alarm``)
quantile with 2 x window dof, / window, on the NIS averaged over ``fdd_window`` samples.
Decision: detected when a group filter fires; the group is "sensors" if sen_group fires, else
"actuators"; the single component is the group's only single filter over threshold (latched).

**Estimation**: four estimators in the same bank (est_a1, est_a2, est_s1, est_s2), each the
nominal model with one effectiveness loss as a slowly drifting state (``est_gamma_q``), reopened
to ``fdd_gamma_p0`` at detection: an augmented-state constrained KF, the "any consistent
estimator" the paper allows in place of the paper's covariance-ratio formula (eq. (58),
(69)). The isolated component's estimator gives gamma_hat and, with ``ftc=True``, the state
estimate the controller uses from the isolation on.

**Control** u = K x_hat + K_fwd r_ref (eq. (71)) with K = W Q^-1 (eq. (80)-(81)): for each desired
eigenvalue s_j the null space of [s_j I - A, -B] holds the achievable (v_j, K v_j) (eq. (76)-(79));
v_j is the achievable vector closest (least squares) to the target eigenvector. Nominal targets:
e_v, e_r, e_psi (sway and yaw-rate modes decoupled, the heading integrator, eigenvalue 1, left
alone so K has no heading column and heading follows the yaw-rate reference). K_fwd: least-norm
gain for r -> r_ref in steady state. Reconfiguration (``ftc=True``), once the estimate has settled
(|gamma_k - gamma_k-1| < delta for ``reconf_settle_samples`` samples, eq. (70)): the same
assignment on B_f = B (I - diag(gamma_hat)) with the nominal closed-loop eigenvectors as targets
(eq. (85)-(87)), and K_fwd^f solving B_f K_fwd^f = B K_fwd (eq. (83)). ``ftc=False`` (the
baseline) keeps K, K_fwd and the nominal state estimate; the FDD still runs and reports.

References: :meth:`set_reference` takes a heading (rad) -> a trapezoidal yaw-rate profile
(``r_ref_max_deg_s``, ``r_ref_ramp_s``, Fig. 4) whose sampled integral is the heading change, or
a constant yaw rate (rad/s).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.linalg import null_space
from scipy.signal import cont2discrete

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.fdd.kf_bank import KalmanFilterBank, chi2_quantile
from ftcstack.topics import PlantCommand, PlantSample

#: (name, free effectiveness states: 0 g_a1, 1 g_a2, 2 g_s1, 3 g_s2)
FILTERS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("act_group", ()), ("act1", (1,)), ("act2", (0,)),
    ("sen_group", ()), ("sen1", (3,)), ("sen2", (2,)))
#: the sensor filters exclude both rudders as unknown inputs (process noise along B)
UNKNOWN_INPUTS = (False, False, False, True, True, True)
FILTER_NAMES = tuple(n for n, _ in FILTERS)
N_DETECT = len(FILTERS)
#: the estimators, one per component (0 rudder 1, 1 rudder 2, 2 sensor r, 3 sensor psi), each
#: with that component's effectiveness free (slow random walk, reopened at detection)
ESTIMATORS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("est_a1", (0,)), ("est_a2", (1,)), ("est_s1", (2,)), ("est_s2", (3,)))
ESTIMATOR_OF = {j: N_DETECT + j for j in range(4)}
COMPONENTS = ("rudder_bow", "rudder_stern", "sensor_r", "sensor_psi")
MODES = ("nominal", "detected", "isolated", "reconfigured")


class JosephKalmanBank(KalmanFilterBank):
    """:class:`KalmanFilterBank` with the Joseph-form covariance update
    P+ = (I - G H) P (I - G H)^T + G R G^T (symmetric and positive semi-definite in floating point:
    the plain P - G S G^T loses definiteness here, where effectiveness variances ~1e-2 meet state
    variances ~1e-10). No box (the projection is the caller's)."""

    def update(self, z: np.ndarray, h: np.ndarray, r: np.ndarray,
               c: np.ndarray | None = None) -> np.ndarray:
        nu = np.asarray(z, dtype=float).reshape(-1, h.shape[1], 1) - h @ self.x
        if c is not None:
            nu -= np.asarray(c, dtype=float).reshape(self.k, -1, 1)
        pht = self.p @ h.transpose(0, 2, 1)
        s = h @ pht + r
        s_inv = np.linalg.inv(s)
        gain = pht @ s_inv
        self.x += gain @ nu
        ikh = np.eye(self.n)[None] - gain @ h
        self.p = ikh @ self.p @ ikh.transpose(0, 2, 1) + gain @ r @ gain.transpose(0, 2, 1)
        self.nis = np.einsum("kio,kij,kjo->k", nu, s_inv, nu)
        self.innovation = nu[:, :, 0]
        return self.nis


def zoh(ac: np.ndarray, bc: np.ndarray, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation (scipy.signal.cont2discrete) of x_dot = Ac x + Bc u."""
    n, p = bc.shape
    a, b, *_ = cont2discrete((ac, bc, np.eye(n), np.zeros((n, p))), ts_s, method="zoh")
    return a, b


def assign_eigenstructure(a: np.ndarray, b: np.ndarray, eigs, targets: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """K (p x n) with eig(A + B K) = ``eigs`` (real, distinct) by the SVD / null-space method
    (eq. (76)-(81)): for s_j, N_j = null([s_j I - A, -B]) spans the achievable [v_j; K v_j];
    v_j = N_v c with c the least-squares fit of the target column ``targets[:, j]``; K = W Q^-1.
    Returns (K, Q) with Q the achieved eigenvectors (columns, unit norm)."""
    n, p = b.shape
    q_cols, w_cols = [], []
    for s, d in zip(eigs, np.asarray(targets, dtype=float).T):
        nul = null_space(np.hstack([float(s) * np.eye(n) - a, -b]))     # (n + p, p) via SVD
        c = np.linalg.lstsq(nul[:n], d, rcond=None)[0]
        v, w = nul[:n] @ c, nul[n:] @ c
        scale = np.linalg.norm(v)
        q_cols.append(v / scale)
        w_cols.append(w / scale)
    q = np.column_stack(q_cols)
    k = np.column_stack(w_cols) @ np.linalg.inv(q)
    return k, q


def yaw_rate_feedforward(a: np.ndarray, b: np.ndarray, k: np.ndarray) -> np.ndarray:
    """K_fwd (p,) least-norm with r_ss = r_ref for the closed loop A + B K whose heading state
    (index 2) is the integrator: steady state of the [v, r] block, (I - A_cl,vr)^-1 B_vr."""
    acl = a + b @ k
    g = np.linalg.solve(np.eye(2) - acl[:2, :2], b[:2])[1]      # r_ss per unit input
    return g / float(g @ g)


class UUVSteeringFTC:
    """The §004 stack: KF bank FDD + estimation + eigenstructure reconfiguration (module doc)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, ts_s: float, opts: dict,
                 ftc: bool = True) -> None:
        self.a, self.b, self.c = np.array(a), np.array(b), np.array(c)
        self.ts_s = float(ts_s)
        self.tick_hz = 1.0 / self.ts_s
        self.ftc = bool(ftc)
        o = opts
        self.eigs = np.array(o["eig_desired"], dtype=float)
        self.limit_rad = np.array(o["rudder_limit_rad"], dtype=float)
        self.r_max_rad_s = math.radians(float(o["r_ref_max_deg_s"]))
        self.ramp_s = float(o["r_ref_ramp_s"])
        self.window = int(o["fdd_window"])
        self.threshold = chi2_quantile(1.0 - float(o["fdd_p_false_alarm"]), 2 * self.window) / self.window
        self.min_exc_rad = float(o["fdd_min_excitation_rad"])
        self.exc_sigmas = float(o["fdd_excitation_sigmas"])
        self.delta = float(o["reconf_delta"])
        self.settle_n = int(o["reconf_settle_samples"])
        self.redesign_delta = float(o["reconf_redesign_delta"])
        self.min_eff = float(o["min_effectiveness"])
        # nominal design
        self.k_nom, self.v_nom = assign_eigenstructure(self.a, self.b, self.eigs, np.eye(3))
        self.kfwd_nom = yaw_rate_feedforward(self.a, self.b, self.k_nom)
        self.k, self.kfwd = self.k_nom.copy(), self.kfwd_nom.copy()
        self.gamma_used = np.zeros(2)
        # bank
        nf, nx = len(FILTERS) + len(ESTIMATORS), 7
        x0 = np.zeros((nf, nx))
        x0[:, :3] = np.array(o.get("x0", [0.0, 0.0, 0.0]), dtype=float)
        p0 = np.zeros((nf, nx, nx))
        self.q = np.zeros((nf, nx, nx))
        qm = np.array(o["fdd_q_model"], dtype=float) ** 2
        self.free = np.zeros((nf, 4), dtype=bool)
        self.gamma_p0 = float(o["fdd_gamma_p0"])
        self.gamma_var_floor = float(o["fdd_gamma_var_floor"])
        self.reopen_level = chi2_quantile(float(o["fdd_reopen_prob"]), 2)
        self.gamma_q = np.where(np.arange(nf) < N_DETECT, float(o["fdd_gamma_q"]),
                                float(o["est_gamma_q"]))
        sig_u = float(o["fdd_sigma_u_excluded_rad"])
        self.known_u = np.ones(nf)
        for i, (_, free) in enumerate(FILTERS + ESTIMATORS):
            p0[i, :3, :3] = np.diag(np.maximum(qm, 1e-12))
            self.q[i, :3, :3] = np.diag(qm)
            if i < N_DETECT and UNKNOWN_INPUTS[i]:
                self.q[i, :3, :3] += sig_u ** 2 * self.b @ self.b.T
                self.known_u[i] = 0.0
            for g in free:
                self.free[i, g] = True
                p0[i, 3 + g, 3 + g] = self.gamma_p0 if i < N_DETECT else float(o["est_gamma_p0"])
        self.bank = JosephKalmanBank(x0, p0)       # bounds: projection in _bank_update
        self.r_meas = np.diag(np.array([o["sigma_r_meas_rad_s"], o["sigma_psi_meas_rad"]],
                                       dtype=float) ** 2)
        self._nis = deque(maxlen=self.window)
        self.residual = np.zeros(N_DETECT)
        self.fired = np.zeros(N_DETECT, dtype=bool)
        self.nis = np.zeros(nf)
        # decision state
        self.detected_k: int | None = None
        self.group: str | None = None
        self.isolated: int | None = None
        self.isolated_k: int | None = None
        self.reconfigured_k: int | None = None
        self.n_redesigns = 0
        self._settle = 0
        self._g_prev = math.nan
        self.k_count = 0
        self.u = np.zeros(2)
        # reference
        self._profile = np.zeros(0)
        self._profile_k0 = 0
        self._r_const = 0.0
        self.r_ref = 0.0
        self.psi_target = math.nan

    @classmethod
    def from_table(cls, table: PlantTable | str = "uuv_npsteering", ftc: bool = True,
                   **opts) -> "UUVSteeringFTC":
        """Build from configs/plants/uuv_npsteering.yaml (nominal model, noise, FDD and
        reconfiguration settings); ``opts`` override table values by name."""
        t = load_plant_table(table) if isinstance(table, str) else table
        o = dict(t.values)
        o.update(opts)
        ac = np.array(o["a_c"], dtype=float).reshape(3, 3)
        bc = np.array(o["b_c"], dtype=float).reshape(3, 2)
        c = np.array(o["c"], dtype=float).reshape(2, 3)
        a, b = zoh(ac, bc, float(o["ts_s"]))
        return cls(a, b, c, float(o["ts_s"]), o, ftc=ftc)

    # ------------------------------------------------------------------ references
    def set_reference(self, psi_ref_rad: float | None = None, r_ref_rad_s: float | None = None
                      ) -> None:
        """Heading ``psi_ref_rad`` (rad, unwrapped): a trapezoidal yaw-rate profile from the
        present heading estimate (plateau r_ref_max, ramps r_ref_ramp_s), scaled so that
        ts * sum(r_ref) is the heading change. Or a constant yaw rate ``r_ref_rad_s`` (rad/s)."""
        if psi_ref_rad is not None:
            self.psi_target = float(psi_ref_rad)
            dpsi = self.psi_target - float(self.state_estimate()[2])
            self._profile = self._trapezoid(dpsi)
            self._profile_k0 = self.k_count
            self._r_const = 0.0
        elif r_ref_rad_s is not None:
            self._profile = np.zeros(0)
            self._r_const = float(r_ref_rad_s)
            self.psi_target = math.nan

    def _trapezoid(self, dpsi: float) -> np.ndarray:
        if abs(dpsi) < 1e-9:
            return np.zeros(1)
        rmax, tr, ts = self.r_max_rad_s, max(self.ramp_s, self.ts_s), self.ts_s
        rpk = min(rmax, math.sqrt(abs(dpsi) * rmax / tr))
        tr_eff = tr * rpk / rmax
        plateau = max(0.0, abs(dpsi) / rpk - tr_eff)
        t = np.arange(0.0, 2.0 * tr_eff + plateau + 2.0 * ts, ts)
        prof = np.minimum.reduce([np.minimum(t / tr_eff, 1.0),
                                  np.clip((2.0 * tr_eff + plateau - t) / tr_eff, 0.0, 1.0)]) * rpk
        return math.copysign(1.0, dpsi) * prof * abs(dpsi) / (ts * prof.sum())

    def _reference(self) -> float:
        i = self.k_count - self._profile_k0
        if self._profile.size:
            return float(self._profile[i]) if 0 <= i < self._profile.size else 0.0
        return self._r_const

    # ------------------------------------------------------------------ design
    def redesign(self, gamma_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K_f, K_fwd^f) for B_f = B (I - diag(gamma_a)) (eq. (82)-(87)): the nominal eigenvalues
        with the achievable eigenvectors closest to the nominal closed loop's, and
        B_f K_fwd^f = B K_fwd (least squares if a rudder is lost)."""
        eff = np.clip(1.0 - np.asarray(gamma_a, dtype=float), 0.0, 1.0)
        eff = np.where(eff < self.min_eff, 0.0, eff)
        b_f = self.b * eff
        cols = eff > 0.0
        k_f = np.zeros_like(self.k_nom)
        k_f[cols], _ = assign_eigenstructure(self.a, b_f[:, cols], self.eigs, self.v_nom)
        kfwd_f = np.zeros(2)
        kfwd_f[cols] = np.linalg.lstsq(b_f[:, cols], self.b @ self.kfwd_nom, rcond=None)[0]
        return k_f, kfwd_f

    # ------------------------------------------------------------------ estimation
    def state_estimate(self) -> np.ndarray:
        """[v, r, psi] used by the controller: the nominal (act_group) filter, after an isolation
        (ftc=True) the filter that carries the isolated component's effectiveness."""
        row = 0
        if self.ftc and self.isolated is not None:
            row = ESTIMATOR_OF[self.isolated]
        return self.bank.states[row, :3].copy()

    def gamma_estimates(self) -> np.ndarray:
        """[g_a1, g_a2, g_s1, g_s2] from the four estimators (est_a1 ... est_s2)."""
        s = self.bank.states
        return np.array([s[ESTIMATOR_OF[j], 3 + j] for j in range(4)])

    def _bank_update(self, y: np.ndarray) -> None:
        """Measurement update of every filter with y(k). The residual statistic is the NIS of
        the *constrained* posterior: e = y - H x+ (x+ projected onto 0 <= g <= 1) mapped back to
        an innovation, nu_c = S R^-1 e, nis_c = e^T R^-1 S R^-1 e. It equals the usual NIS
        nu^T S^-1 nu while no bound is active (then e = R S^-1 nu) and grows when the data
        would need an effectiveness outside [0, 1] (a healthy component cannot explain it)."""
        nf, xs = self.bank.k, self.bank.states
        h = np.zeros((nf, 2, 7))
        h[:, :, :3] = self.c
        cc = np.zeros((nf, 2))
        for s in range(2):                    # y_s = (1 - g) C_s x, linearised at the prior
            rows = self.free[:, 2 + s]
            if rows.any():
                cx = xs[rows, :3] @ self.c[s]
                g = xs[rows, 5 + s]
                h[rows, s, :3] = self.c[s] * (1.0 - g)[:, None]
                h[rows, s, 5 + s] = -cx
                cc[rows, s] = cx * g
        nis = self.bank.update(y, h, self.r_meas, cc).copy()
        # constrained KF (estimate projection onto 0 <= g <= 1, as KalmanFilterBank's box). The
        # residual statistic adds the cost of the projection: d^2 / P[j, j] for an effectiveness
        # the data pull outside [0, 1] by d (in posterior sigmas^2). Unconstrained it is the NIS;
        # a healthy component cannot explain a fault of the wrong sign, so its filter fires.
        x, pp = self.bank.x[:, :, 0], self.bank.p
        for j in range(3, 7):
            rows = self.free[:, j - 3]
            if rows.any():
                d = np.clip(x[rows, j], 0.0, 1.0) - x[rows, j]
                x[rows, j] += d
                nis[rows] += d * d / np.maximum(pp[rows, j, j], self.gamma_var_floor)
        self.nis = nis
        if nis[0] > self.reopen_level:        # an improbable nominal innovation (a fault
            for i in range(N_DETECT):         # onset?): reopen every free effectiveness so the
                for j in np.flatnonzero(self.free[i]):     # filters that exclude it follow
                    pp[i, 3 + j, 3 + j] = max(pp[i, 3 + j, 3 + j], self.gamma_p0)
        self._nis.append(nis[:N_DETECT].copy())
        self.residual = np.mean(self._nis, axis=0)
        self.fired = self.residual > self.threshold

    def _bank_predict(self, u: np.ndarray) -> None:
        nf = self.bank.k
        f = np.tile(np.eye(7), (nf, 1, 1))
        f[:, :3, :3] = self.a
        q = self.q.copy()
        for j in range(2):
            rows = self.free[:, j]
            f[rows, :3, 3 + j] = -self.b[:, j] * u[j]
            if abs(u[j]) > self.min_exc_rad:
                q[rows, 3 + j, 3 + j] = self.gamma_q[rows]
        x_hat = self.bank.states[0, :3]
        for s in range(2):                    # a sensor's scale is only seen while it reads
            rows = self.free[:, 2 + s]        # well above its noise
            if abs(self.c[s] @ x_hat) > self.exc_sigmas * math.sqrt(self.r_meas[s, s]):
                q[rows, 5 + s, 5 + s] = self.gamma_q[rows]
        g_in = np.zeros((nf, 7))
        g_in[:, :3] = self.known_u[:, None] * (self.b @ u)[None, :]
        self.bank.predict(f, q, g_in)

    def _decide(self) -> None:
        k, fired = self.k_count, self.fired
        if self.detected_k is None and (fired[0] or fired[3]):
            self.detected_k = k
            for j in range(4):                # reopen the estimators on the detection
                i = ESTIMATOR_OF[j]
                self.bank.p[i, 3 + j, 3 + j] = max(self.bank.p[i, 3 + j, 3 + j], self.gamma_p0)
        if self.detected_k is None or self.isolated is not None:
            return
        if fired[3]:                          # sen_group ignores the rudders: a sensor fault
            self.group = "sensors"
        elif self.group is None and fired[0]:
            self.group = "actuators"
        if self.group is None:
            return
        (i1, i2), base = ((4, 5), 2) if self.group == "sensors" else ((1, 2), 0)
        if fired[i1] != fired[i2]:            # the single filter that fires alone
            self.isolated = base + (0 if fired[i1] else 1)
            self.isolated_k = k

    def _reconfigure(self) -> None:
        if self.isolated is None or self.isolated > 1:
            return
        g = float(self.gamma_estimates()[self.isolated])
        self._settle = self._settle + 1 if abs(g - self._g_prev) < self.delta else 0
        self._g_prev = g
        if not self.ftc or self._settle < self.settle_n:
            return
        if self.reconfigured_k is None or abs(g - self.gamma_used[self.isolated]) > self.redesign_delta:
            gam = np.zeros(2)
            gam[self.isolated] = g
            self.k, self.kfwd = self.redesign(gam)
            self.gamma_used = gam
            self.n_redesigns += 1
            if self.reconfigured_k is None:
                self.reconfigured_k = self.k_count

    # ------------------------------------------------------------------ tick
    def step(self, now_us: int, sample: PlantSample) -> PlantCommand:
        """One 10 Hz tick: bank update with y(k), decisions, reconfiguration, u(k), prediction."""
        y = np.asarray(sample.y, dtype=float).reshape(2)
        self._bank_update(y)
        self._decide()
        self._reconfigure()
        self.r_ref = self._reference()
        u = self.k @ self.state_estimate() + self.kfwd * self.r_ref
        u = np.clip(u, -self.limit_rad, self.limit_rad)
        self.u = u
        self._bank_predict(u)
        self.k_count += 1
        return PlantCommand(int(now_us), u.copy())

    def status(self) -> dict[str, float]:
        x = self.state_estimate()
        g = self.gamma_estimates()
        mode = 3 if self.reconfigured_k is not None else (2 if self.isolated is not None else
                                                          (1 if self.detected_k is not None else 0))
        out = {"v_hat_m_s": float(x[0]), "r_hat_rad_s": float(x[1]), "psi_hat_rad": float(x[2]),
               "r_ref_rad_s": float(self.r_ref), "psi_target_rad": float(self.psi_target),
               "gamma_hat_a1": float(g[0]), "gamma_hat_a2": float(g[1]),
               "gamma_hat_s1": float(g[2]), "gamma_hat_s2": float(g[3]),
               "mode": float(mode), "isolated": float(-1 if self.isolated is None else self.isolated),
               "threshold": float(self.threshold), "ftc": float(self.ftc)}
        for name, r in zip(FILTER_NAMES, self.residual):
            out[f"residual_{name}"] = float(r)
        return out


__all__ = ["UUVSteeringFTC", "assign_eigenstructure", "yaw_rate_feedforward", "zoh", "FILTERS",
           "FILTER_NAMES", "COMPONENTS", "MODES"]
