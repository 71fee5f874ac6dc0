"""Actuator reliability and the reliability-aware mixer weights (REFERENCE §003 "Reliability").

Model, per actuator i (rotor), over its *service time* t (time armed, motors spinning):

    u_i(tau)    = T_i / T_max                 normalised load: allocated rotor thrust over the
                                              rotor's rated maximum (duty_max at a full pack)
    lambda_i(t) = lambda0_i (1 + beta_i mean(u_i^2)),   mean(u_i^2) = (1/t) int_0^t u_i^2 dtau
    x_i(t)      = int_0^t lambda0_i (1 + beta_i u_i^2) dtau = lambda_i(t) t     (exposure)
    R_i(t)      = exp(-x_i(t))

(the running-mean rate of §003 times t is exactly the integral of the instantaneous rate, so
R_i = exp(-int lambda) holds with either reading). ``int u^2`` is accumulated incrementally, one
multiply-add per sample. Over [t, T] the present rate is extrapolated (§003:
R_i(T) = R_i(t) exp(-lambda_i(t)(T - t)) = exp(-lambda_i(t) T)). An actuator whose accepted FDD
effectiveness is below :data:`FAILED_EFFECTIVENESS` counts as failed (R_i = 0).

System reliability R_g from the airframe's reliability block diagram
(:class:`ftcstack.config.ReliabilityBlock`): series R = prod R_c, parallel
R = 1 - prod (1 - R_c). It is evaluated on the *unreliabilities* Q = 1 - R with expm1/log1p
(series Q = -expm1(sum log1p(-Q_c)), parallel Q = prod Q_c), so the tiny differences of
lambda ~ 1e-5 /s over minutes (~1e-8) are resolved, and the optimiser works on ln Q_g.

Mixer weights W_u (the allocator minimises ||W_u u|| among the solutions of B u = v; larger
weight = used less), parameter ``CA_REL_MODE``:

* 0, unweighted: W_u = I.
* 1, heuristic (§003): w_i = lambda_i / lambda_max (grows with lambda_i, -> 1 at the largest
  rate), floored at ``CA_REL_W_MIN``: the least reliable actuators carry less.
* 2, optimal (§003 "choose W_u to maximise R_g(t_m)"), in two stages at a low rate (the
  ``reliability_opt`` task, never per tick):

  1. :func:`optimal_loads`: the loads u* = argmin ln Q_g(T_h; u) s.t.
     B_eff diag(T_max) u = v_mean, u_idle <= u <= ``CA_REL_U_MAX``, v_mean the mean virtual
     demand [Mx, My, Mz, T] of the last period, with the exposure at the horizon
     T_h = max(``CA_REL_HORIZON``, t): x_i = lambda0_i (T_h + beta_i (int_0^t u_i^2 +
     u_i^2 (T_h - t))). SLSQP from several starts (not convex: inside a parallel pair the
     optimum can be a corner). u* becomes weights through the KKT condition of
     min ||W_u u||^2 s.t. B_eff u = v (W_u^2 u = B_eff^T mu): w_i^2 = B_eff[T, i] / (u*_i T_max)
     with mu = (0, 0, 0, 1) makes u* the allocator's solution at v_mean (tested).
  2. :func:`optimal_weights`: §003's explicit form over W_u itself, u = P(W) v =
     W^-2 B^T (B W^-2 B^T)^-1 v, on the demand's mean *and* second moments C = E[v v^T], so
     the mean square load m_i = (P C P^T)_ii / T_max^2 counts the spread of the loads that the
     weights also distribute (in closed loop that spread decides between near-equal plans);
     analytic gradients, SLSQP from stage 1's weights and the heuristic's, afterwards
     warm-started from the weights in use for a few iterations each period. The best of the
     SLSQP results, the starts and W_u = I is kept, so a plan is never worse than the
     heuristic or the unweighted mixer on this objective (a truncated SLSQP run can end above
     its start). Unsaturated, P(W) v *is* the allocator's solution (its exact QP without
     active bounds), so the objective is the one the report evaluates, on the last period's
     demand. Stage 1 runs again when the live actuators change.

  The first plan is made before any flight, for the hover demand ``prior_demand`` = m g
  (:meth:`ReliabilityMonitor.from_airframe`), and until a plan exists mode 2 uses the
  heuristic's weights: the optimal mode had lost to the heuristic in closed loop only because
  it flew its first ~4 s (takeoff, the largest thrust) unweighted, waiting for the first
  period's demand.

  What the model says: in series the more reliable actuators carry more; inside a parallel
  (coaxial) pair the optimum can load the *weaker* motor more (REFERENCE §003's check), because
  the pair fails only if both fail and loading an already likely-to-fail motor costs the pair
  little: d ln Q_i / dx_i = 1 / (e^x_i - 1), so per unit of exposure the motor with the larger
  x_i = lambda_i T is the cheaper one to load, which outweighs its larger lambda0_i once
  lambda T is of order 1 (Qball-like rates 1e-3 / 3e-3 /s over 300 s). With small lambda T
  (lambda ~ 1e-5 /s, T of hours or less) ln(1 - R(u)) is convex in u and an even split inside
  a pair with equal rates is optimal; the load then moves between the arms (the X8's one
  force-free "saddle" direction: one diagonal up, the other down), as the heuristic does too,
  and the optimum differs from it only in who takes the yaw balance (~3e-5 of R_g at 40,000 s
  with the shipped rates; tests/test_reliability.py's closed-loop tests, docs/ARCHITECTURE.md).

Weight changes are blended in with time constant ``CA_REL_W_TAU`` (no step in the rotor
thrusts). The :class:`ReliabilityReport` is published at the task rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, minimize

from ftcstack.config import AirframeConfig, ReliabilityBlock
from ftcstack.params import ParamStore
from ftcstack.topics import ReliabilityReport

#: an accepted effectiveness below this counts as a failed actuator (R_i = 0)
FAILED_EFFECTIVENESS = 0.1

#: row of the multirotor effectiveness matrix holding the collective thrust
THRUST_ROW = 3


# --------------------------------------------------------------------------- block diagrams


class Diagram:
    """A compiled reliability block diagram over actuator indices 0..n-1 (motor number - 1).

    ``unreliability(q)`` gives Q_g from the units' Q_i; ``unreliability_grad(q)`` also dQ_g/dQ_i.
    Python floats on a small tree (an X8: 13 nodes, ~10 us for value and gradient).
    """

    def __init__(self, block: ReliabilityBlock, n_units: int) -> None:
        problem = block.check(n_units)
        if problem is not None:
            raise ValueError(f"reliability diagram {block}: {problem}")
        self.block = block
        self.n = n_units
        # post-order node list: (kind, unit index or child node indices)
        self._nodes: list[tuple[str, int | tuple[int, ...]]] = []
        self._root = self._compile(block)
        # the value as one generated Python expression over q (integers and fixed tokens only):
        # ~1 us for an X8 against ~8 us walking the node list
        self._q_fast = eval(f"lambda q: {self._expr(block)}",                 # noqa: S307
                            {"_log1p": math.log1p, "_expm1": math.expm1, "_lsum": _log_sum})

    def _expr(self, b: ReliabilityBlock) -> str:
        if b.kind == "motor":
            return f"q[{int(b.motor) - 1}]"
        parts = [self._expr(c) for c in b.blocks]
        if b.kind == "parallel":
            return "(" + " * ".join(parts) + ")"
        return "(-_expm1(_lsum(" + ", ".join(parts) + ")))"

    def _compile(self, b: ReliabilityBlock) -> int:
        if b.kind == "motor":
            self._nodes.append(("u", b.motor - 1))
        else:
            kids = tuple(self._compile(c) for c in b.blocks)
            self._nodes.append(("s" if b.kind == "series" else "p", kids))
        return len(self._nodes) - 1

    def _forward(self, q: Sequence[float]) -> list[float]:
        qs: list[float] = []
        for kind, arg in self._nodes:
            if kind == "u":
                qs.append(q[arg])                                 # type: ignore[index]
            elif kind == "p":
                prod = 1.0
                for k in arg:                                     # type: ignore[union-attr]
                    prod *= qs[k]
                qs.append(prod)
            else:
                acc = 0.0
                for k in arg:                                     # type: ignore[union-attr]
                    acc += math.log1p(-qs[k]) if qs[k] < 1.0 else -math.inf
                qs.append(-math.expm1(acc))
        return qs

    def unreliability(self, q: Sequence[float]) -> float:
        """Q_g = 1 - R_g from the units' unreliabilities Q_i = 1 - R_i (each in [0, 1])."""
        return self._q_fast(q)

    def reliability(self, r: np.ndarray) -> float:
        """R_g from the units' reliabilities (a convenience; precision of 1 - R_i)."""
        return 1.0 - self.unreliability((1.0 - np.asarray(r, dtype=float)).tolist())

    def unreliability_grad(self, q: Sequence[float]) -> tuple[float, np.ndarray]:
        """(Q_g, dQ_g/dQ_i) by reverse accumulation over the tree."""
        qs = self._forward(q)
        adj = [0.0] * len(qs)
        adj[self._root] = 1.0
        grad = np.zeros(self.n)
        for idx in range(len(self._nodes) - 1, -1, -1):
            kind, arg = self._nodes[idx]
            a = adj[idx]
            if kind == "u":
                grad[arg] += a                                    # type: ignore[index]
                continue
            if a == 0.0:
                continue
            kids = arg                                            # type: ignore[assignment]
            if kind == "p":                  # dQ/dQ_c = prod_{j != c} Q_j
                for c in kids:
                    prod = 1.0
                    for j in kids:
                        if j != c:
                            prod *= qs[j]
                    adj[c] += a * prod
            else:                            # dQ/dQ_c = prod_{j != c} (1 - Q_j)
                for c in kids:
                    prod = 1.0
                    for j in kids:
                        if j != c:
                            prod *= 1.0 - qs[j]
                    adj[c] += a * prod
        return qs[self._root], grad


def _log_sum(*qs: float) -> float:
    """sum_c log1p(-Q_c), -inf if some Q_c = 1 (the series' log reliability)."""
    acc = 0.0
    for q in qs:
        if q >= 1.0:
            return -math.inf
        acc += math.log1p(-q)
    return acc


def exposure(lambda0: np.ndarray, beta: np.ndarray, service_s: float, int_u2_s: np.ndarray,
             horizon_s: float | None = None) -> np.ndarray:
    """x_i = lambda_i(t) T with lambda_i(t) = lambda0_i (1 + beta_i int u^2 / t), T = horizon_s
    (default t). At t = 0 the nominal rate: x_i = lambda0_i T."""
    t_h = service_s if horizon_s is None else horizon_s
    if service_s <= 0.0:
        return lambda0 * t_h
    return lambda0 * (1.0 + beta * int_u2_s / service_s) * t_h


def unit_unreliability(x: np.ndarray) -> np.ndarray:
    """Q_i = 1 - exp(-x_i), accurate for tiny x (x = inf: failed, Q = 1)."""
    return -np.expm1(-x)


# --------------------------------------------------------------------------- weights


def heuristic_weights(failure_rate_per_s: np.ndarray, w_min: float) -> np.ndarray:
    """REFERENCE §003 heuristic: w_i = lambda_i / lambda_max, floored at ``w_min``; all ones when
    every rate is zero."""
    lam = np.asarray(failure_rate_per_s, dtype=float)
    lam_max = float(np.max(lam)) if lam.size else 0.0
    if not lam_max > 0.0:
        return np.ones_like(lam)
    return np.maximum(lam / lam_max, w_min)


def weights_for_loads(thrust_n: np.ndarray, b_eff: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """W_u diagonal that makes the allocator's min ||W_u u|| solution equal ``thrust_n`` at the
    demand b_eff @ thrust_n: w_i^2 = B_eff[T, i] / u_i (KKT with mu on the thrust row only),
    normalised to min 1 over the live actuators; dead ones get the largest weight."""
    w = np.ones(len(thrust_n))
    live = alive & (thrust_n > 0.0) & (b_eff[THRUST_ROW] > 0.0)
    if not live.any():
        return w
    w_live = np.sqrt(b_eff[THRUST_ROW, live] / thrust_n[live])
    w_live /= float(np.min(w_live))
    w[live] = w_live
    w[~live] = float(np.max(w_live))
    return w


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
    """REFERENCE §003's explicit form: choose W_u to maximise R_g(T_h) with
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

    # With D = W^-2 = diag(d), M = B D B^T, P = D B^T M^-1:
    #   mean_i = d_i b_i^T M^-1 v_mean / T_max,   m_i = d_i^2 b_i^T G b_i / T_max^2,
    #   G = M^-1 C M^-1, and with S = B^T M^-1 B, H = B^T G B, y = B^T M^-1 v_mean:
    #   dm_i/dd_j    = (2 d_i H_ii delta_ij - 2 d_i^2 S_ij H_ij) / T_max^2
    #   dmean_i/dd_j = (y_i delta_ij - d_i S_ij y_j) / T_max,     dd_j/dtheta_j = -2 d_j.
    def parts(theta: np.ndarray):
        d = np.exp(-2.0 * np.concatenate(([0.0], theta)))
        m_inv = np.linalg.inv((b * d) @ b.T)
        bt_minv = b.T @ m_inv
        s_mat = bt_minv @ b
        h_mat = bt_minv @ v_second @ bt_minv.T
        y = bt_minv @ v_mean
        return d, s_mat, h_mat, y

    def moments(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d, _, h_mat, y = parts(theta)
        return d * y * inv_tmax, d * d * np.diag(h_mat) * inv_tmax * inv_tmax

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        d, s_mat, h_mat, _ = parts(theta)
        h_diag = np.diag(h_mat)
        msq = d * d * h_diag * inv_tmax * inv_tmax
        x = x_fixed.copy()
        x[idx] += k * msq
        qg, dq = diagram.unreliability_grad(unit_unreliability(x).tolist())
        if not qg > 0.0:
            return -745.0, np.zeros_like(theta)
        df_dm = dq[idx] * np.exp(-x[idx]) * k / qg * inv_tmax * inv_tmax
        dm_dd = np.diag(2.0 * d * h_diag) - 2.0 * (d * d)[:, None] * s_mat * h_mat
        grad = (df_dm @ dm_dd) * (-2.0 * d)
        return math.log(qg), grad[1:]

    def margins(theta: np.ndarray) -> np.ndarray:
        mean, _ = moments(theta)
        return np.concatenate((mean - lo_l, hi_l - mean))

    def margins_jac(theta: np.ndarray) -> np.ndarray:
        d, s_mat, _, y = parts(theta)
        dmean_dd = (np.diag(y) - d[:, None] * s_mat * y[None, :]) * inv_tmax[:, None]
        jac = (dmean_dd * (-2.0 * d)[None, :])[:, 1:]
        return np.vstack((jac, -jac))

    span = float(log_w_span)
    bounds = Bounds(np.full(len(idx) - 1, -span), np.full(len(idx) - 1, span))
    cons = ({"type": "ineq", "fun": margins, "jac": margins_jac},)
    best: tuple[float, np.ndarray] | None = None
    message = "no feasible start"

    def offer(theta: np.ndarray, why: str) -> bool:
        nonlocal best, message
        if not np.all(np.isfinite(theta)) or float(np.min(margins(theta))) < -1e-6:
            return False
        f = objective(theta)[0]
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
            res = minimize(objective, theta0, jac=True, method="SLSQP", bounds=bounds,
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
    weights = np.ones(n)
    if best is None:
        return WeightPlan(weights, np.zeros(n), np.zeros(n), math.nan, False, message)
    w_l = np.exp(np.concatenate(([0.0], best[1])))
    w_l /= float(np.min(w_l))
    weights[idx] = w_l
    weights[~alive] = float(np.max(w_l))
    mean, msq = moments(best[1])
    mean_all, rms_all = np.zeros(n), np.zeros(n)
    mean_all[idx], rms_all[idx] = mean, np.sqrt(np.maximum(msq, 0.0))
    return WeightPlan(weights, mean_all, rms_all, best[0], True, message)


def _null_space(a: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of the null space of ``a`` (columns)."""
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > rtol * (s[0] if s.size else 1.0)))
    return vt[rank:].T


# --------------------------------------------------------------------------- the stage


class ReliabilityMonitor:
    """The ``reliability`` stage: accumulates the loads, publishes the ReliabilityReport and
    keeps the mixer weights (see the module docstring).

    ``step`` runs at ``rate_hz`` (cheap: a few numpy operations and two tree evaluations);
    ``optimise`` at a low rate (mode 2 only; one SLSQP solve set).
    """

    def __init__(self, lambda0_per_s: np.ndarray, beta: np.ndarray, diagram: Diagram,
                 b_nominal: np.ndarray, thrust_max_n: np.ndarray, thrust_idle_n: np.ndarray,
                 params: ParamStore, rate_hz: float,
                 prior_demand: np.ndarray | None = None) -> None:
        self.lambda0 = np.asarray(lambda0_per_s, dtype=float)
        self.beta = np.asarray(beta, dtype=float)
        self.n = len(self.lambda0)
        if (self.beta.shape != (self.n,) or b_nominal.shape[1] != self.n
                or diagram.n != self.n or rate_hz <= 0.0):
            raise ValueError("ReliabilityMonitor: inconsistent sizes or rate")
        self.diagram = diagram
        self.b_nominal = np.asarray(b_nominal, dtype=float)
        self.thrust_max_n = np.asarray(thrust_max_n, dtype=float)
        self.thrust_idle_n = np.asarray(thrust_idle_n, dtype=float)
        self._inv_max = 1.0 / self.thrust_max_n
        self.params = params
        self.dt_s = 1.0 / rate_hz
        self.service_s = 0.0
        self.int_u2_s = np.zeros(self.n)          # int u_i^2 dt over the service time
        self._u = np.zeros(self.n)
        n_v = self.b_nominal.shape[0]
        self._v_sum = np.zeros(n_v)
        self._vv_sum = np.zeros((n_v, n_v))         # sum of v v^T (demand second moments)
        self._v_count = 0
        #: the demand planned for before any has been measured (the hover thrust: mode 2 is
        #: weighted from the first flying sample, not only after the first planning period)
        self.prior_demand = (None if prior_demand is None
                             else np.asarray(prior_demand, dtype=float).reshape(n_v))
        #: the weights in use (the autopilot copies them into the mixer's input)
        self.weights = np.ones(self.n)
        self._target = np.ones(self.n)
        self._optimal_target: np.ndarray | None = None
        #: the last optimisation (mode 2): plan, demand and time, for logs and tests
        self.last_plan: LoadPlan | None = None
        self.last_plan_demand: np.ndarray | None = None
        self._plan_alive: np.ndarray | None = None
        self.last_weight_plan: WeightPlan | None = None
        self.report: ReliabilityReport | None = None

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params: ParamStore, b_nominal: np.ndarray,
                      motor_output, rate_hz: float) -> "ReliabilityMonitor":  # noqa: ANN001
        """From the airframe's rotors (lambda0_per_s, beta), its ``reliability`` diagram, the
        nominal B and the motor model (T_max at duty_max with a full pack, idle thrust)."""
        rotors = airframe.rotors
        v_full = airframe.battery.cells * airframe.battery.cell_v_full
        t_max = motor_output.thrust_at_duty(airframe.motor.duty_max, v_full)
        t_idle = motor_output.thrust_at_duty(airframe.motor.duty_idle, v_full)
        n = len(rotors)
        prior = np.zeros(b_nominal.shape[0])
        if b_nominal.shape[0] > THRUST_ROW:
            prior[THRUST_ROW] = airframe.mass_kg * 9.80665        # hover: [0, 0, 0, m g]
        return cls(np.array([r.lambda0_per_s for r in rotors]), np.array([r.beta for r in rotors]),
                   Diagram(airframe.reliability_diagram, n), b_nominal,
                   np.full(n, float(t_max)), np.full(n, float(t_idle)), params, rate_hz,
                   prior_demand=prior)

    # ------------------------------------------------------------------ per step
    def failure_rates(self) -> np.ndarray:
        """lambda_i(t) = lambda0_i (1 + beta_i mean(u_i^2)) (1/s)."""
        if self.service_s <= 0.0:
            return self.lambda0.copy()
        return self.lambda0 * (1.0 + self.beta * self.int_u2_s / self.service_s)

    def step(self, now_us: int, effort_n: np.ndarray | None, armed: bool,
             virtual_v: np.ndarray | None, effectiveness: np.ndarray) -> ReliabilityReport:
        """One sample: accumulate the load (armed: allocated thrust, or idle thrust on the
        ground), the mean demand (in flight), update rates, R_i, R_g, the weights; report."""
        dt = self.dt_s
        if armed:
            u = self._u
            if effort_n is not None:
                np.multiply(effort_n, self._inv_max, out=u)
                np.maximum(u, 0.0, out=u)
            else:
                np.multiply(self.thrust_idle_n, self._inv_max, out=u)
            self.int_u2_s += u * u * dt
            self.service_s += dt
        if virtual_v is not None and armed:
            self._v_sum += virtual_v
            self._vv_sum += np.outer(virtual_v, virtual_v)
            self._v_count += 1
        lam = self.failure_rates()
        failed = effectiveness < FAILED_EFFECTIVENESS
        x_now = lam * self.service_s
        horizon = max(float(self.params["CA_REL_HORIZON"]), self.service_s)
        x_h = lam * horizon
        if failed.any():
            x_now[failed] = np.inf
            x_h[failed] = np.inf
        rel = np.exp(-x_now)
        r_g = 1.0 - self.diagram.unreliability(unit_unreliability(x_now).tolist())
        r_gh = 1.0 - self.diagram.unreliability(unit_unreliability(x_h).tolist())
        self._update_weights(lam)
        self.report = ReliabilityReport(now_us, lam, rel, r_g, horizon, r_gh, self.weights.copy())
        return self.report

    def _update_weights(self, lam: np.ndarray) -> None:
        mode = int(self.params["CA_REL_MODE"])
        if mode == 1:
            self._target = heuristic_weights(lam, float(self.params["CA_REL_W_MIN"]))
        elif mode == 2:
            # until the first plan (no prior demand, or the mode switched on in flight) the
            # heuristic's weights, never the unweighted mixer's
            self._target = (self._optimal_target if self._optimal_target is not None
                            else heuristic_weights(lam, float(self.params["CA_REL_W_MIN"])))
        else:
            self._target = np.ones(self.n)
        w = self.weights
        diff = self._target - w
        if not diff.any():
            return
        tau = float(self.params["CA_REL_W_TAU"])
        if tau <= self.dt_s or float(np.max(np.abs(diff))) < 1e-4 * float(np.max(w)):
            w[:] = self._target
        else:
            w += diff * (self.dt_s / tau)

    # ------------------------------------------------------------------ low rate
    def optimise(self, now_us: int, effectiveness: np.ndarray,
                 period_s: float) -> WeightPlan | None:
        """Mode 2: choose the weights that maximise R_g at the horizon for the demand of the
        last period (its mean and second moments), set them as the target. Returns the weight
        plan (None when nothing was planned: another mode, no demand)."""
        v_count = self._v_count
        v_mean = self._v_sum / v_count if v_count else None
        v_second = self._vv_sum / v_count if v_count else None
        self._v_sum[:] = 0.0
        self._vv_sum[:] = 0.0
        self._v_count = 0
        if int(self.params["CA_REL_MODE"]) != 2:
            self._optimal_target = None
            return None
        if v_mean is None and self._optimal_target is None and self.prior_demand is not None:
            v_mean = self.prior_demand                      # first plan, before any flight
            v_second = np.outer(v_mean, v_mean)
        if v_mean is None or not np.all(np.isfinite(v_mean)) or not np.all(np.isfinite(v_second)):
            return None
        e = np.clip(effectiveness, 0.0, 1.0)
        alive = e >= FAILED_EFFECTIVENESS
        b_eff = self.b_nominal * e
        a_eq = b_eff * self.thrust_max_n                   # demand per unit normalised load
        lo = self.thrust_idle_n * self._inv_max
        hi = np.full(self.n, float(self.params["CA_REL_U_MAX"]))
        horizon = float(self.params["CA_REL_HORIZON"])
        warm = (self._optimal_target is not None and self._plan_alive is not None
                and np.array_equal(alive, self._plan_alive))
        if warm:
            # anytime refinement: a few SLSQP iterations from the weights in use and from the
            # heuristic's, on this period's demand statistics (~2 x 2 ms)
            starts = [self._optimal_target,
                      heuristic_weights(self.failure_rates(), float(self.params["CA_REL_W_MIN"]))]
            max_iter = 12
        else:
            # first plan, or the live actuators changed: stage 1, the loads for the mean demand
            # (multi-start, the pair optimum can be a corner), then stage 2 from those weights
            # and from the heuristic's
            plan = optimal_loads(self.diagram, self.lambda0, self.beta, self.service_s,
                                 self.int_u2_s, horizon, a_eq, v_mean, lo, hi, alive,
                                 planning_s=period_s)
            self.last_plan = plan
            self.last_plan_demand = v_mean
            starts = [heuristic_weights(self.failure_rates(), float(self.params["CA_REL_W_MIN"]))]
            if plan.success:
                starts.insert(0, weights_for_loads(plan.loads * self.thrust_max_n, b_eff, alive))
            max_iter = 40
        refined = optimal_weights(self.diagram, self.lambda0, self.beta, self.service_s,
                                  self.int_u2_s, horizon, b_eff, self.thrust_max_n, v_mean,
                                  v_second, lo, hi, alive, starts, planning_s=period_s,
                                  max_iter=max_iter, candidates=(np.ones(self.n),))
        self.last_weight_plan = refined
        self._plan_alive = alive
        if refined.success:
            self._optimal_target = refined.weights
        elif not warm and self.last_plan is not None and self.last_plan.success:
            self._optimal_target = starts[0]
        return refined
