"""The attainable torque along a direction: one small LP on the mixer's B_eff and bounds.

Used by the mixer's DFTC direction policies (:mod:`ftcstack.allocation.allocator`) and by the
saturation monitor's depth of saturation (``ftcstack.fdd.saturation``), after the bandwidth
cutback of Zhu, Lawrence, Fisher, Shtessel, Hodel & Lu, "Direct Fault Tolerant RLV Attitude
Control - A Singular Perturbation Approach", AIAA GNC 2002::

    s*(d) = max s   s.t.  B_tau u = s d,  u_min <= u <= u_max  [, b_T u = T_c]   (LP, DAQP)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import daqp
import numpy as np

#: torque rows of v = [Mx, My, Mz, T] for FD_SAT_AXES 0 (roll/pitch) and 1 (roll/pitch/yaw)
SAT_AXES: tuple[tuple[int, ...], ...] = ((0, 1), (0, 1, 2))
THRUST_ROW = 3


class AttainableTorque:
    """Largest torque along a direction that the mixer can produce (an LP).

    Variables x = (u, s): maximise s subject to ``B[axes] u - s d = 0``,
    ``u_min <= u <= u_max``, ``0 <= s <= s_max_nm`` and, with ``at_thrust``, ``B[T] u = T``
    (the thrust clipped into [b_T u_min, b_T u_max] shrunk by 0.1 %). Without it the thrust is
    free, as the allocator's priorities (roll/pitch before thrust) make it: a roll/pitch demand
    that needs another collective thrust is still met, thrust gives way. One DAQP workspace,
    reused (its active set is the warm start), in DAQP's proximal-point LP mode (H = 0).
    """

    def __init__(self, n_a: int, axes: Sequence[int] = SAT_AXES[0], at_thrust: bool = False,
                 s_max_nm: float = 1e3) -> None:
        if n_a < 1:
            raise ValueError(f"n_a must be >= 1, got {n_a}")
        self.n_a = int(n_a)
        self.axes = tuple(int(a) for a in axes)
        if not self.axes or any(a not in (0, 1, 2) for a in self.axes):
            raise ValueError(f"axes must be torque rows of (0, 1, 2), got {axes}")
        self.at_thrust = bool(at_thrust)
        k = len(self.axes)
        n = self.n_a
        rows = self.axes + ((THRUST_ROW,) if self.at_thrust else ())
        self._rows = np.array(rows, dtype=np.intp)
        #: the same rows as a slice when they are contiguous (a view: no fancy-index copy)
        self._row_sel = slice(rows[0], rows[-1] + 1) if rows == tuple(range(rows[0], rows[-1] + 1)) \
            else self._rows
        self._a = np.zeros((len(rows), n + 1))
        m = n + 1 + len(rows)
        self._bu = np.zeros(m)
        self._bl = np.zeros(m)
        self._bu[n] = float(s_max_nm)
        sense = np.zeros(m, dtype=np.intc)
        sense[n + 1:] = 5           # equalities
        f = np.zeros(n + 1)
        f[n] = -1.0
        # placeholder feasible data: B = 0 (torque), 1 (thrust), u in [0, 1], T = n / 2
        self._bu[:n] = 1.0
        if self.at_thrust:
            self._a[k, :n] = 1.0
            self._bu[-1] = self._bl[-1] = 0.5 * n
        settings = {"eps_prox": -1.0, "iter_limit": 200}
        self._qp = daqp.Model()
        self._qp.settings = settings
        flag, _ = self._qp.setup(np.zeros((n + 1, n + 1)), f, self._a, self._bu, self._bl, sense)
        if flag < 0:
            raise RuntimeError(f"daqp set-up failed (exitflag {flag})")
        self._qp.settings = settings
        self.solves = 0

    def max_torque_nm(self, b_eff: np.ndarray, u_min: np.ndarray, u_max: np.ndarray,
                      direction: np.ndarray, thrust_n: float = math.nan) -> float:
        """s*(d) for a unit ``direction`` (len(axes),): the attainable torque (N m) along it
        (at ``thrust_n`` when ``at_thrust``; NaN = mid-range). 0.0 when not even zero torque is
        attainable (or the solver fails)."""
        n = self.n_a
        k = len(self.axes)
        a = self._a
        a[:, :n] = b_eff[self._row_sel]
        a[:k, n] = -direction
        self._bu[:n] = u_max
        self._bl[:n] = u_min
        if self.at_thrust:
            t_lo = float(a[k, :n] @ u_min)
            t_hi = float(a[k, :n] @ u_max)
            margin = 1e-3 * (t_hi - t_lo)
            t = thrust_n if math.isfinite(thrust_n) else 0.5 * (t_lo + t_hi)
            self._bu[-1] = self._bl[-1] = min(max(t, t_lo + margin), t_hi - margin)
        self._qp.update(A=a, bupper=self._bu, blower=self._bl)
        x, _, flag, _ = self._qp.solve()
        self.solves += 1
        if flag < 1:
            return 0.0
        s = float(x[n])
        return s if s > 0.0 and math.isfinite(s) else 0.0

    def max_scale(self, b_eff: np.ndarray, u_min: np.ndarray, u_max: np.ndarray,
                  torque: np.ndarray, thrust_n: float = math.nan) -> float:
        """sigma* = largest sigma with sigma * ``torque`` attainable (inf for a zero torque);
        a(t) = 1 / sigma*."""
        norm = float(np.linalg.norm(torque))
        if not norm > 1e-12 or not math.isfinite(norm):
            return math.inf
        return self.max_torque_nm(b_eff, u_min, u_max, torque / norm, thrust_n) / norm



__all__ = ["AttainableTorque", "SAT_AXES", "THRUST_ROW"]
