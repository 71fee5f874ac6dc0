"""Shared by the EKF's modules: the error-state layout and two closed forms."""

from __future__ import annotations

import math

from scipy.special import chdtri, erfc

#: error-state indices: attitude error, velocity, position, gyro bias, accel bias (15 states)
TH, V, P, BG, BA = 0, 3, 6, 9, 12
N = 15


def gate_threshold(sigma: float, dof: int) -> float:
    """Chi-square quantile with the tail probability of a ``sigma``-sigma two-sided scalar gate
    (PX4's ``EKF2_*_GATE`` in sigma), for ``dof`` degrees of freedom."""
    return float(chdtri(dof, erfc(sigma / math.sqrt(2.0))))


def exp_coeffs(a2: float) -> tuple[float, float]:
    """Quaternion exponential of a rotation vector r with |r|^2 = a2: Exp(r) = [c, s r],
    c = cos(|r|/2), s = sin(|r|/2)/|r| (Taylor series below 1e-6 rad)."""
    if a2 > 1e-12:
        a = math.sqrt(a2)
        return math.cos(0.5 * a), math.sin(0.5 * a) / a
    return 1.0 - a2 / 8.0, 0.5 - a2 / 48.0
