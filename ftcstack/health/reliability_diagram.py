"""Reliability block diagrams and the per-actuator exposure model of the reliability monitor
(see :mod:`ftcstack.health.reliability`): x_i = lambda0_i (t + beta_i int u_i^2),
Q_i = 1 - exp(-x_i), system unreliability Q_g from the airframe's block diagram, the
heuristic weights and the weights that make given loads the allocator's solution.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ftcstack.config import ReliabilityBlock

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
    """The reliability-aware allocation heuristic (Theilliol, Zhang, Chamseddine et al.): w_i = lambda_i / lambda_max, floored at ``w_min``; all ones when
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
