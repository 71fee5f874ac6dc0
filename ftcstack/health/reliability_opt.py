"""The reliability monitor's optimisers (mode 2 of CA_REL_MODE, see
:mod:`ftcstack.health.reliability`): stage 1 the loads that maximise R_g at the horizon for the
mean demand, stage 2 the mixer weights themselves over the demand's first and second moments.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, minimize

from ftcstack.health.reliability_diagram import Diagram, unit_unreliability


@dataclass(frozen=True)
class LoadPlan:
    """Result of :func:`optimal_loads`: the planned normalised loads and ln Q_g at the horizon."""

    loads: np.ndarray          # (n,) normalised; 0 for failed actuators
    log_unreliability: float   # ln Q_g(T_h) with these loads
    success: bool
    message: str


def optimal_loads(diagram: Diagram, lambda0: np.ndarray, beta: np.ndarray,
                  service_s: float, int_u2_s: np.ndarray, horizon_s: float,
                  a_eq: np.ndarray, b_eq: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  alive: np.ndarray | None = None, starts: Sequence[np.ndarray] = (),
                  n_random_starts: int = 2, planning_s: float | None = None) -> LoadPlan:
    """Maximise R_g(T_h) over the future constant loads u (normalised) of the live actuators.

    minimise ln Q_g(x(u)),  x_i = lambda0_i (T_h + beta_i (int_u2_i + u_i^2 tau)),
    subject to a_eq[:, live] u_live = b_eq and lo <= u <= hi, with tau = T_h - t (or
    ``planning_s`` when the horizon has passed). Failed actuators (``alive`` False) carry no
    load and have Q_i = 1. SLSQP from the given ``starts``, plus (when
    ``n_random_starts`` > 0 or no start is given) the least-norm solution and
    ``n_random_starts`` seeded perturbations of it along the null space of a_eq; the best
    feasible result wins.
    """
    n = len(lambda0)
    alive = np.ones(n, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
    idx = np.flatnonzero(alive)
    a = np.asarray(a_eq, dtype=float)[:, idx]
    b = np.asarray(b_eq, dtype=float)
    lo_l, hi_l = np.asarray(lo, dtype=float)[idx], np.asarray(hi, dtype=float)[idx]
    t_h = max(horizon_s, service_s)
    tau = t_h - service_s
    if tau <= 0.0:
        tau = float(planning_s) if planning_s else 1.0
        t_h = service_s + tau
    lam0_l, beta_l = lambda0[idx], beta[idx]
    x_fixed = lambda0 * (t_h + beta * int_u2_s)            # exposure without the future load
    x_fixed[~alive] = np.inf
    k = lam0_l * beta_l * tau                              # x_i = x_fixed_i + k_i u_i^2

    def objective(u: np.ndarray) -> tuple[float, np.ndarray]:
        x = x_fixed.copy()
        x[idx] += k * u * u
        q = unit_unreliability(x)
        qg, dq = diagram.unreliability_grad(q.tolist())
        if not qg > 0.0:
            return -745.0, np.zeros_like(u)               # R_g = 1 to machine precision
        # d ln Q_g / du_i = (dQ_g/dQ_i) exp(-x_i) 2 k_i u_i / Q_g
        g = dq[idx] * np.exp(-x[idx]) * 2.0 * k * u / qg
        return math.log(qg), g

    cons = ({"type": "eq", "fun": lambda u: a @ u - b, "jac": lambda u: a},)
    bounds = Bounds(lo_l, hi_l)
    candidates = [np.asarray(s, dtype=float)[idx] for s in starts]
    u_ln = np.linalg.lstsq(a, b, rcond=None)[0]
    if not candidates or n_random_starts > 0:
        candidates.append(u_ln)
    if n_random_starts > 0:
        null = _null_space(a)
        rng = np.random.default_rng(12345)                 # fixed: deterministic starts
        span = float(np.mean(hi_l - lo_l))
        for _ in range(n_random_starts):
            if null.shape[1] == 0:
                break
            candidates.append(u_ln + null @ rng.normal(0.0, 0.5 * span, null.shape[1]))
    best: tuple[float, np.ndarray] | None = None
    message = "no feasible start"
    tol = 1e-6 * max(1.0, float(np.max(np.abs(b))))
    for u0 in candidates:
        u0 = np.clip(u0, lo_l, hi_l)
        res = minimize(objective, u0, jac=True, method="SLSQP", bounds=bounds,
                       constraints=cons, options={"maxiter": 100, "ftol": 1e-12})
        u = np.clip(res.x, lo_l, hi_l)
        if not np.all(np.isfinite(u)) or float(np.max(np.abs(a @ u - b))) > tol:
            message = f"SLSQP: {res.message}"
            continue
        f = objective(u)[0]
        if best is None or f < best[0]:
            best = (f, u)
            message = str(res.message)
    loads = np.zeros(n)
    if best is None:
        return LoadPlan(loads, math.nan, False, message)
    loads[idx] = best[1]
    return LoadPlan(loads, best[0], True, message)


@dataclass(frozen=True)
class WeightPlan:
    """Result of :func:`optimal_weights`."""

    weights: np.ndarray        # (n,) W_u diagonal (min 1 over the live actuators)
    mean_loads: np.ndarray     # (n,) predicted mean normalised load
    rms_loads: np.ndarray      # (n,) predicted RMS normalised load
    log_unreliability: float   # ln Q_g(T_h) predicted
    success: bool
    message: str


def optimal_weights(diagram: Diagram, lambda0: np.ndarray, beta: np.ndarray,
                    service_s: float, int_u2_s: np.ndarray, horizon_s: float,
                    b_eff: np.ndarray, thrust_max_n: np.ndarray, v_mean: np.ndarray,
                    v_second: np.ndarray, lo: np.ndarray, hi: np.ndarray, alive: np.ndarray,
                    starts: Sequence[np.ndarray], planning_s: float | None = None,
                    log_w_span: float = 4.0, max_iter: int = 40,
                    candidates: Sequence[np.ndarray] = ()) -> WeightPlan:
    """The explicit form of Theilliol, Zhang, Chamseddine et al.'s reliability-aware allocation: choose W_u to maximise R_g(T_h) with
    u = W^-1 (B W^-1)^+ v = P(W) v, P = W^-2 B^T (B W^-2 B^T)^-1, over the demand's statistics.

    The future mean square load is m_i = (P C P^T)_ii / T_max^2 with C = E[v v^T] (the second
    moments of the last period's demand), so the spread of the loads that the weights also
    decide is counted, not only the mean. Variables ln w_i of the live actuators (the first one
    fixed at 0: W_u matters up to scale) within +-``log_w_span``; constraints
    lo <= P v_mean / T_max <= hi. SLSQP from each of ``starts`` (weight vectors); the best of
    the SLSQP results, the starts themselves and the ``candidates`` (evaluated only, e.g. the
    unweighted mixer's W_u = I) wins, so the plan is never worse on this objective than any
    weight set it was offered (a truncated SLSQP run can end above its start).
    """
    alive = np.asarray(alive, dtype=bool)
    idx = np.flatnonzero(alive)
    n = len(lambda0)
    b = b_eff[:, idx]
    inv_tmax = 1.0 / thrust_max_n[idx]
    t_h = max(horizon_s, service_s)
    tau = t_h - service_s
    if tau <= 0.0:
        tau = float(planning_s) if planning_s else 1.0
        t_h = service_s + tau
    x_fixed = lambda0 * (t_h + beta * int_u2_s)
    x_fixed[~alive] = np.inf
    k = lambda0[idx] * beta[idx] * tau
    lo_l, hi_l = lo[idx], hi[idx]

    problem = _WeightProblem(diagram, b, inv_tmax, x_fixed, idx, k, v_mean, v_second, lo_l, hi_l)
    span = float(log_w_span)
    best, message = _best_weights(problem, idx, span, starts, candidates, max_iter)
    weights = np.ones(n)
    if best is None:
        return WeightPlan(weights, np.zeros(n), np.zeros(n), math.nan, False, message)
    w_l = np.exp(np.concatenate(([0.0], best[1])))
    w_l /= float(np.min(w_l))
    weights[idx] = w_l
    weights[~alive] = float(np.max(w_l))
    mean, msq = problem.moments(best[1])
    mean_all, rms_all = np.zeros(n), np.zeros(n)
    mean_all[idx], rms_all[idx] = mean, np.sqrt(np.maximum(msq, 0.0))
    return WeightPlan(weights, mean_all, rms_all, best[0], True, message)


class _WeightProblem:
    """Stage 2's objective ln Q_g(T_h) and its load-bound margins as functions of
    theta = ln w of the live actuators (the first fixed at 0), with analytic gradients."""

    def __init__(self, diagram: Diagram, b: np.ndarray, inv_tmax: np.ndarray,
                 x_fixed: np.ndarray, idx: np.ndarray, k: np.ndarray, v_mean: np.ndarray,
                 v_second: np.ndarray, lo_l: np.ndarray, hi_l: np.ndarray) -> None:
        self.diagram, self.b, self.inv_tmax, self.x_fixed = diagram, b, inv_tmax, x_fixed
        self.idx, self.k, self.v_mean, self.v_second = idx, k, v_mean, v_second
        self.lo_l, self.hi_l = lo_l, hi_l

    # With D = W^-2 = diag(d), M = B D B^T, P = D B^T M^-1:
    #   mean_i = d_i b_i^T M^-1 v_mean / T_max,   m_i = d_i^2 b_i^T G b_i / T_max^2,
    #   G = M^-1 C M^-1, and with S = B^T M^-1 B, H = B^T G B, y = B^T M^-1 v_mean:
    #   dm_i/dd_j    = (2 d_i H_ii delta_ij - 2 d_i^2 S_ij H_ij) / T_max^2
    #   dmean_i/dd_j = (y_i delta_ij - d_i S_ij y_j) / T_max,     dd_j/dtheta_j = -2 d_j.
    def parts(self, theta: np.ndarray) -> tuple[np.ndarray, ...]:
        d = np.exp(-2.0 * np.concatenate(([0.0], theta)))
        m_inv = np.linalg.inv((self.b * d) @ self.b.T)
        bt_minv = self.b.T @ m_inv
        s_mat = bt_minv @ self.b
        h_mat = bt_minv @ self.v_second @ bt_minv.T
        y = bt_minv @ self.v_mean
        return d, s_mat, h_mat, y

    def moments(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d, _, h_mat, y = self.parts(theta)
        return d * y * self.inv_tmax, d * d * np.diag(h_mat) * self.inv_tmax * self.inv_tmax

    def objective(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        d, s_mat, h_mat, _ = self.parts(theta)
        h_diag = np.diag(h_mat)
        msq = d * d * h_diag * self.inv_tmax * self.inv_tmax
        x = self.x_fixed.copy()
        x[self.idx] += self.k * msq
        qg, dq = self.diagram.unreliability_grad(unit_unreliability(x).tolist())
        if not qg > 0.0:
            return -745.0, np.zeros_like(theta)
        df_dm = dq[self.idx] * np.exp(-x[self.idx]) * self.k / qg * self.inv_tmax * self.inv_tmax
        dm_dd = np.diag(2.0 * d * h_diag) - 2.0 * (d * d)[:, None] * s_mat * h_mat
        grad = (df_dm @ dm_dd) * (-2.0 * d)
        return math.log(qg), grad[1:]

    def margins(self, theta: np.ndarray) -> np.ndarray:
        mean, _ = self.moments(theta)
        return np.concatenate((mean - self.lo_l, self.hi_l - mean))

    def margins_jac(self, theta: np.ndarray) -> np.ndarray:
        d, s_mat, _, y = self.parts(theta)
        dmean_dd = (np.diag(y) - d[:, None] * s_mat * y[None, :]) * self.inv_tmax[:, None]
        jac = (dmean_dd * (-2.0 * d)[None, :])[:, 1:]
        return np.vstack((jac, -jac))


def _best_weights(problem: _WeightProblem, idx: np.ndarray, span: float,
                  starts: Sequence[np.ndarray], candidates: Sequence[np.ndarray],
                  max_iter: int) -> tuple[tuple[float, np.ndarray] | None, str]:
    """The best feasible theta among the candidates, the starts and SLSQP from each start:
    ((ln Q_g, theta) or None, the message)."""
    bounds = Bounds(np.full(len(idx) - 1, -span), np.full(len(idx) - 1, span))
    cons = ({"type": "ineq", "fun": problem.margins, "jac": problem.margins_jac},)
    best: tuple[float, np.ndarray] | None = None
    message = "no feasible start"

    def offer(theta: np.ndarray, why: str) -> bool:
        nonlocal best, message
        if not np.all(np.isfinite(theta)) or float(np.min(problem.margins(theta))) < -1e-6:
            return False
        f = problem.objective(theta)[0]
        if best is None or f < best[0]:
            best = (f, theta)
            message = why
        return True

    def to_theta(w0: np.ndarray) -> np.ndarray:
        lw = np.log(np.asarray(w0, dtype=float)[idx])
        return np.clip(lw[1:] - lw[0], -span, span)

    for w0 in candidates:
        try:
            offer(to_theta(w0), "offered candidate kept")
        except (np.linalg.LinAlgError, ValueError):
            continue
    for w0 in starts:
        theta0 = to_theta(w0)
        try:
            offer(theta0, "start kept")
        except (np.linalg.LinAlgError, ValueError):
            pass
        try:
            res = minimize(problem.objective, theta0, jac=True, method="SLSQP", bounds=bounds,
                           constraints=cons,
                           options={"maxiter": int(max_iter), "ftol": 1e-11})
        except (np.linalg.LinAlgError, ValueError) as err:
            message = f"SLSQP: {err}" if best is None else message
            continue
        theta = np.clip(res.x, -span, span)
        try:
            if not offer(theta, str(res.message)) and best is None:
                message = f"SLSQP: {res.message} (infeasible)"
        except (np.linalg.LinAlgError, ValueError) as err:
            message = f"SLSQP: {err}" if best is None else message
    return best, message


def _null_space(a: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of the null space of ``a`` (columns)."""
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > rtol * (s[0] if s.size else 1.0)))
    return vt[rank:].T
