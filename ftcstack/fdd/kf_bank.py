"""A bank of linear Kalman filters, batched over the filters (after Nabil, Sobaih & Abou Zalam,
"Active Fault Tolerant Control of Unmanned Underwater Vehicles", Int. J. Automation and Power
Engineering 2(3), 2013).

Each filter k of the bank runs its own linear model on the same measurements

    x_k(t+1) = F_k x_k(t) + g_k(t) + w_k,     w_k ~ N(0, Q_k)
    z(t)     = H_k(t) x_k(t) + c_k(t) + v_k,  v_k ~ N(0, R_k)

so that each filter encodes one hypothesis (no fault, actuator group, actuator j, sensor group,
sensor i: the included columns of B / rows of C of Nabil et al., with the fault magnitudes gamma as
augmented states). Structured residuals follow: the innovation nu_k = z - H_k x_k^- - c_k and its
normalised statistic (NIS) ``nis_k = nu_k^T S_k^-1 nu_k``, S_k = H_k P_k^- H_k^T + R_k, is
chi-square with dim(z) degrees of freedom when hypothesis k holds, and grows when it does not.

* :class:`KalmanFilterBank`: the general form. All filters share one padded state dimension n
  (a filter with fewer states leaves its extra states at 0 with zero covariance and zero rows in
  F/H, so they never move); every operation is one batched numpy call over the K filters.
  Box constraints on states (e.g. 0 <= gamma <= 1) are enforced by projection after each update
  (the estimate-projection constrained KF, Simon 2010).
* :class:`ScalarParameterBank`: the special case the multirotor's per-tick bank needs: K filters
  each estimating one scalar parameter theta_k seen through its own regressor column h_k in a
  common innovation with a common *diagonal* covariance S (``nu = h_k theta_k + v``). The update
  is the same Kalman update as the general form with n = 1, written with the Sherman-Morrison
  identity (S + p h h^T)^-1 = S^-1 - p S^-1 h h^T S^-1 / (1 + p h^T S^-1 h), so it needs no
  matrix inverse: ~15 vector operations per tick for any K.

:func:`chi2_quantile` gives the detection threshold from the noise.
"""

from __future__ import annotations

import math
import numpy as np

try:    # the gufunc behind np.linalg.inv, without its ~3 us of Python checks per call
    from numpy.linalg import _umath_linalg as _ul

    def _inv(a: np.ndarray) -> np.ndarray:
        """Batched inverse of (K, m, m) float64, = np.linalg.inv (the same LAPACK routine); a
        non-finite result (singular input) is redone by np.linalg.inv, which raises."""
        if a.dtype != np.float64:
            return np.linalg.inv(a)
        out = _ul.inv(a, signature="d->d")     # (np.errstate would cost more than the inverse)
        t = float(np.add.reduce(out, axis=None))
        return out if t - t == 0.0 else np.linalg.inv(a)
except ImportError:                      # pragma: no cover - another numpy layout
    _inv = np.linalg.inv


def chi2_quantile(p: float, dof: float) -> float:
    """Quantile of the chi-square distribution with ``dof`` degrees of freedom at probability
    ``p`` (the detection threshold for a false-alarm probability 1 - p per test)."""
    if not (0.0 < p < 1.0) or not dof > 0.0:
        raise ValueError(f"chi2_quantile needs 0 < p < 1 and dof > 0, got p={p}, dof={dof}")
    from scipy.stats import chi2
    return float(chi2.ppf(p, dof))


class KalmanFilterBank:
    """K linear Kalman filters with a common padded state dimension n, batched.

    Args:
        x0: (K, n) initial states.
        p0: (K, n, n) initial covariances (zero rows/columns for unused states).
        lower, upper: (K, n) box constraints on the states (None = unbounded; use +-inf).
    """

    def __init__(self, x0: np.ndarray, p0: np.ndarray, lower: np.ndarray | None = None,
                 upper: np.ndarray | None = None) -> None:
        x0 = np.array(x0, dtype=float)
        p0 = np.array(p0, dtype=float)
        if x0.ndim != 2 or p0.shape != (x0.shape[0], x0.shape[1], x0.shape[1]):
            raise ValueError(f"x0 must be (K, n) and p0 (K, n, n), got {x0.shape}, {p0.shape}")
        self.k, self.n = x0.shape
        self.x = x0[:, :, None].copy()          # (K, n, 1) column vectors
        self.p = p0.copy()
        self.lower = None if lower is None else np.broadcast_to(lower, x0.shape)[:, :, None].copy()
        self.upper = None if upper is None else np.broadcast_to(upper, x0.shape)[:, :, None].copy()
        self.nis = np.zeros(self.k)
        self.innovation: np.ndarray | None = None

    @property
    def states(self) -> np.ndarray:
        """(K, n) the present estimates (a view)."""
        return self.x[:, :, 0]

    def std(self) -> np.ndarray:
        """(K, n) 1-sigma of each state."""
        return np.sqrt(np.maximum(np.diagonal(self.p, axis1=1, axis2=2), 0.0))

    def predict(self, f: np.ndarray | None, q: np.ndarray, g: np.ndarray | None = None) -> None:
        """x <- F x + g, P <- F P F^T + Q. ``f`` (K, n, n) or (n, n) or None (= identity);
        ``q`` (K, n, n); ``g`` (K, n) known input term (e.g. B u) or None."""
        if f is not None:
            self.x = f @ self.x
            self.p = f @ self.p @ np.swapaxes(f, -1, -2) if f.ndim == 3 else f @ self.p @ f.T
        if g is not None:
            self.x += np.asarray(g, dtype=float).reshape(self.k, self.n, 1)
        self.p += q

    def update(self, z: np.ndarray, h: np.ndarray, r: np.ndarray,
               c: np.ndarray | None = None) -> np.ndarray:
        """Fuse measurement ``z`` (m,) or (K, m) through ``h`` (K, m, n) with noise ``r``
        (K, m, m) or (m, m), known offset ``c`` (K, m) or None. Returns the NIS per filter (K,)
        computed with the prior (the structured-residual statistic); projects onto the box."""
        z = np.asarray(z, dtype=float)
        if self.k == 1 and c is None and h.ndim == 3 and r.ndim == 3 and z.ndim == 1:
            return self._update_one(z, h[0], r[0])
        nu = z.reshape(-1, z.shape[-1], 1) - h @ self.x
        if c is not None:
            nu -= np.asarray(c, dtype=float).reshape(self.k, -1, 1)
        pht = self.p @ h.transpose(0, 2, 1)    # (K, n, m)
        s = h @ pht
        s += r                                  # (K, m, m)
        s_inv = _inv(s)
        gain = pht @ s_inv                      # (K, n, m)
        self.x += gain @ nu
        self.p -= gain @ pht.transpose(0, 2, 1)
        self.nis = np.add.reduce(nu * (s_inv @ nu), axis=(1, 2))
        self.innovation = nu[:, :, 0]
        if self.lower is not None:
            np.maximum(self.x, self.lower, out=self.x)
        if self.upper is not None:
            np.minimum(self.x, self.upper, out=self.x)
        return self.nis


    def _update_one(self, z: np.ndarray, h: np.ndarray, r: np.ndarray) -> np.ndarray:
        """:meth:`update` for a bank of one filter, on 2-D views (the same operations, so the
        same numbers, without the batch axis's overhead)."""
        x, p = self.x[0], self.p[0]
        nu = z.reshape(-1, 1) - h @ x
        pht = p @ h.T
        s = h @ pht
        s += r
        s_inv = _inv(s[None])[0]
        gain = pht @ s_inv
        x += gain @ nu
        p -= gain @ pht.T
        self.nis = np.add.reduce(nu * (s_inv @ nu), axis=None, keepdims=False).reshape(1)
        self.innovation = nu.T
        if self.lower is not None:
            np.maximum(self.x, self.lower, out=self.x)
        if self.upper is not None:
            np.minimum(self.x, self.upper, out=self.x)
        return self.nis


class ScalarParameterBank:
    """K Kalman filters, each estimating one scalar theta_k (random walk) from a common
    innovation ``nu`` (m,) with a common diagonal covariance ``s`` (m,) through its own
    regressor ``h[:, k]``::

        theta_k(t+1) = theta_k(t) + w,  w ~ N(0, q_k)
        nu_k(t)      = h_k(t) theta_k(t) + v,  v ~ N(0, diag(s))

    Update per filter (exact KF, Sherman-Morrison form, all K at once)::

        a_k = h_k^T S^-1 h_k,   c_k = h_k^T S^-1 e_k,   e_k = nu_k - h_k theta_k^-
        nis_k = e_k^T S^-1 e_k - p_k c_k^2 / (1 + p_k a_k)      (= e^T (S + p h h^T)^-1 e)
        theta_k += p_k c_k / (1 + p_k a_k),   p_k <- p_k / (1 + p_k a_k)

    then theta is projected onto [lower, upper].
    """

    def __init__(self, k: int, p0: float, lower: float = -math.inf, upper: float = math.inf) -> None:
        if k < 1 or not p0 > 0.0:
            raise ValueError(f"ScalarParameterBank needs k >= 1 and p0 > 0, got {k}, {p0}")
        self.k = int(k)
        self.p0 = float(p0)
        self.theta = np.zeros(self.k)
        self.p = np.full(self.k, self.p0)
        self.lower = float(lower)
        self.upper = float(upper)
        self.nis = np.zeros(self.k)

    def reset(self, mask: np.ndarray | None = None, theta: float = 0.0) -> None:
        """Restart the filters in ``mask`` (all if None) at ``theta`` with covariance p0."""
        if mask is None:
            self.theta.fill(theta)
            self.p.fill(self.p0)
        else:
            self.theta[mask] = theta
            self.p[mask] = self.p0

    def predict(self, q: np.ndarray | float) -> None:
        self.p += q

    def update(self, nu: np.ndarray, h: np.ndarray, s_inv: np.ndarray,
               active: np.ndarray | None = None) -> np.ndarray:
        """``nu`` (m,) or (m, K) innovation(s) before this bank's own term, ``h`` (m, K),
        ``s_inv`` (m,) the inverse diagonal covariance. ``active`` (K,) bool: filters not active
        keep theta and p (an unobservable parameter is held, not updated). Returns nis (K,)."""
        sc = s_inv[:, None]
        hw = h * sc                                       # S^-1 h
        e = h * self.theta
        np.subtract(nu[:, None] if nu.ndim == 1 else nu, e, out=e)
        a = np.add.reduce(hw * h, 0)
        hw *= e
        c = np.add.reduce(hw, 0)
        p = self.p
        den = p * a
        den += 1.0
        pc = p * c
        e *= e
        e *= sc
        nis = np.add.reduce(e, 0)
        c *= pc
        c /= den
        nis -= c                                          # e^T S^-1 e - p c^2 / (1 + p a)
        self.nis = nis
        pc /= den                                         # the step p c / (1 + p a)
        theta = self.theta
        if active is None or np.count_nonzero(active) == self.k:
            theta += pc
            np.divide(p, den, out=p)
        else:
            np.add(theta, pc, out=theta, where=active)
            np.divide(p, den, out=p, where=active)
        np.maximum(theta, self.lower, out=theta)          # = np.clip, without its overhead
        np.minimum(theta, self.upper, out=theta)
        return self.nis


__all__ = ["KalmanFilterBank", "ScalarParameterBank", "chi2_quantile"]
