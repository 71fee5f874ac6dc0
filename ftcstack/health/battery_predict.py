"""End-of-discharge prediction of the battery health monitor (every ``PRED_PERIOD_S``).

* model-based (``fit_order`` 0): the load is held at constant *power* P (a multirotor draws the
  same power for the same thrust, so its current rises as the pack sags). With V_d at its
  quasi-steady value R_d I and R = R_int + R_d, I(s) = (E - sqrt(E^2 - 4 R P)) / (2 R),
  E = cells OCV(s). The end of discharge is where the loaded terminal voltage first reaches
  V_cut = cells BAT1_V_EMPTY at a load peak P_pk; there I = P_pk / V_cut exactly, so
  eod_soc = OCV^-1((V_cut + R P_pk / V_cut) / cells), and the time left is
  t = integral_{eod_soc}^{SoC} 3600 C_0 SoH / I(s) ds (Simpson, ``PRED_NODES`` nodes).
* SoC-trajectory fit (``fit_order`` 1 / 2; Theilliol, Zhang, Chamseddine et al.,
  "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed", battery prognosis
  and health management): mu(t) = sum_{j<=m} delta_j t^j fitted to the in-flight SoC
  estimates by weighted least squares, delta = (H^T R^-1 H)^-1 H^T R^-1 Y with R = diag(EKF
  SoC variance), from running sums (O(1) per sample), extrapolated to the first crossing of
  eod_soc after now.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ftcstack.health.battery_model import BatteryModel

PRED_NODES = 33            # Simpson nodes of the time-to-cut-off integral (odd)


def time_to_cutoff(m: BatteryModel, v_cut: float, c0_as: float, soc: float, soh: float,
               r_tot: float, p_w: float, p_peak_w: float,
               ocv_inverse_soc: Callable[[float], float]) -> tuple[float, float]:
    """(eod_soc, time to the cut-off s) at constant power ``p_w``, the cut-off reached at
    the load peaks ``p_peak_w`` (module docstring)."""
    r_tot = max(r_tot, 1e-6)
    e_eod = v_cut + r_tot * p_peak_w / v_cut
    s_eod = ocv_inverse_soc(e_eod / m.cells)
    s_now = soc
    if s_now <= s_eod:
        return s_eod, 0.0
    nodes = np.linspace(s_eod, s_now, PRED_NODES)
    e = m.cells * m.ocv_cell_array(nodes)
    disc = e * e - 4.0 * r_tot * p_w
    if np.any(disc < 0.0):                   # the power is not deliverable before s_eod
        bad = np.nonzero(disc < 0.0)[0]
        s_eod = float(nodes[bad[-1]])
        if s_now <= s_eod:
            return s_eod, 0.0
        nodes = np.linspace(s_eod, s_now, PRED_NODES)
        e = m.cells * m.ocv_cell_array(nodes)
        disc = np.maximum(e * e - 4.0 * r_tot * p_w, 0.0)
    cur = (e - np.sqrt(disc)) / (2.0 * r_tot)
    f = (c0_as * soh) / np.maximum(cur, 1e-6)
    hstep = (s_now - s_eod) / (PRED_NODES - 1)
    t = hstep / 3.0 * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum())
    return s_eod, float(t)


class TrajectoryFit:
    """Weighted least-squares polynomial fit of SoC(t) (order 1 or 2) from running sums."""

    def __init__(self) -> None:
        self.sums = [0.0] * 9      # S w t^0..4, S w y t^0..2, S w y^2
        self.n = 0

    def add(self, t_s: float, soc: float, var: float) -> None:
        """One sample (t s, SoC, its variance: the weight 1 / var)."""
        t = t_s / 1000.0                          # ks: keeps t^4 tame
        w = 1.0 / max(var, 1e-10)
        sm = self.sums
        wt = w
        for j in range(5):
            sm[j] += wt
            if j < 3:
                sm[5 + j] += wt * soc
            wt *= t
        sm[8] += w * soc * soc
        self.n += 1

    def fit(self, order: int, t_now_s: float, eod: float) -> tuple[float, float]:
        """(R^2, time to eod_soc from now, s) of the weighted LS fit of ``order`` (1 or 2)."""
        n = order + 1
        if self.n < 3 * n:
            return math.nan, math.nan
        sm = self.sums
        a = np.array([[sm[i + j] for j in range(n)] for i in range(n)])
        b = np.array(sm[5:5 + n])
        try:
            d = np.linalg.solve(a, b)
        except np.linalg.LinAlgError:
            return math.nan, math.nan
        ss_res = sm[8] - 2.0 * float(d @ b) + float(d @ a @ d)
        ss_tot = sm[8] - sm[5] * sm[5] / sm[0]
        r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else math.nan
        tn = t_now_s / 1000.0
        if order == 1:
            if d[1] >= 0:
                return r2, math.nan
            t_e = (eod - d[0]) / d[1]
        else:
            c2, c1, c0 = d[2], d[1], d[0] - eod
            if abs(c2) < 1e-12:
                if c1 >= 0:
                    return r2, math.nan
                t_e = -c0 / c1
            else:
                disc = c1 * c1 - 4.0 * c2 * c0
                if disc < 0:
                    return r2, math.nan
                sq = math.sqrt(disc)
                roots = sorted(((-c1 - sq) / (2 * c2), (-c1 + sq) / (2 * c2)))
                later = [x for x in roots if x >= tn]
                if not later:
                    return r2, math.nan
                t_e = later[0]
        return r2, max(0.0, (t_e - tn) * 1000.0)
