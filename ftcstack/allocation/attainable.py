"""The post-fault attainable set of a multirotor: what the remaining actuators can still do.

Small linear programs (``scipy.optimize.linprog``, HiGHS) over the rotor thrusts u (N) with the
effective effectiveness B_eff = B diag(e) (the re-allocation of Theilliol, Zhang, Chamseddine et
al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed") and the thrust
bounds u_min <= u <= u_max of :meth:`MultirotorMotorOutput.thrust_bounds` (dead rotors, e_i = 0, are
fixed at 0: they are out of the problem). With v = B_eff u = [Mx, My, Mz, T] and W = m g:

* hover:          exists u with v = [0, 0, 0, W]                               (feasibility)
* compensability: min_u max(|Mx|, |My|) s.t. T = W (yaw free): the residual roll/pitch moment
                  ``rp_residual_nm``; compensable when it is below ``rp_tol_frac`` of the
                  healthy roll/pitch margin (the idle thrust of a rotor that should be stopped
                  leaves a few hundredths of N m, which the spin's gyroscopic term absorbs)
* T/W left:       max T s.t. Mx = My = Mz = 0 (``thrust_max_n``), and with Mz free
                  (``thrust_max_yaw_free_n``), over W
* margins:        per axis k at T = W with the other moments 0: [min M_k, max M_k]; the
                  symmetric margin min(max M_k, -min M_k) (``margin_nm``), 0 when zero moment
                  is not attainable; ``margin_frac`` = margin / the healthy airframe's margin.
                  Roll/pitch margins are also computed with yaw free (``margin_rp_yaw_free_nm``).
* box:            the largest r with every corner r (±a_x, ±a_y, ±a_z) attainable at T = W,
                  a = the healthy margins (``box_frac``; the set is convex, a projection of a
                  box, so the corners suffice).

Classification (``mode``):

* ``full``:          hover with zero moments and every margin_frac >= ``margin_min_frac``
* ``yaw_free``:      roll/pitch margins (yaw free) >= margin_min_frac, but yaw is not
                     controllable (no margin): the allocator gives yaw up (it is last already)
                     and the controllers stop fighting it
* ``relaxed_hover``: compensable but with no roll/pitch margin at a fixed heading: only the
                     spinning *relaxed hover* of Theilliol et al. (quadrotor with a motor lost)
* ``none``:          not compensable: nothing can hold the vehicle

Off the per-tick path: :class:`AttainableSetMonitor` recomputes only when the effectiveness
moves by more than a threshold (about 15 LPs, ~20-40 ms, once per reconfiguration).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np
from scipy.optimize import linprog

from ftcstack.allocation.effectiveness import multirotor_effectiveness
from ftcstack.allocation.motor_output import MultirotorMotorOutput
from ftcstack.config import AirframeConfig
from ftcstack.params import ParamStage, ParamStore
from ftcstack.topics import AttainableSet

G_M_S2 = 9.80665
MODES = ("full", "yaw_free", "relaxed_hover", "none")
#: the monitor re-checks the battery's sag every this many calls (once a second at 250 Hz)
SAG_RECHECK_CALLS = 250


@dataclass(frozen=True, slots=True)
class AttainableSettings:
    """Classification thresholds of the attainable set (CA_MARGIN_MIN, CA_RP_TOL, CA_TW_MIN)
    and the monitor's recompute threshold (CA_ATT_DE)."""

    margin_min_frac: float
    rp_tol_frac: float
    tw_min: float
    de_threshold: float

    @classmethod
    def from_params(cls, params: Mapping[str, float]) -> "AttainableSettings":
        return cls(float(params["CA_MARGIN_MIN"]), float(params["CA_RP_TOL"]),
                   float(params["CA_TW_MIN"]), float(params["CA_ATT_DE"]))


def _lp(c: np.ndarray, a_eq: np.ndarray | None, b_eq: np.ndarray | None,
        bounds: list[tuple[float, float]], a_ub: np.ndarray | None = None,
        b_ub: np.ndarray | None = None) -> tuple[bool, np.ndarray | None, float]:
    """min c x (HiGHS). Returns (feasible, x, objective)."""
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status != 0:
        return False, None, math.nan
    return True, res.x, float(res.fun)


class AttainableSetAnalyzer:
    """LPs on one airframe's B, for any effectiveness vector and thrust bounds.

    ``settings``: ``margin_min_frac``, the smallest margin (fraction of the healthy one) that
    counts as control of an axis; ``rp_tol_frac``, the compensability tolerance on the
    roll/pitch residual (fraction of the healthy roll/pitch margin); ``tw_min``, the smallest
    thrust-to-weight left for hover to count as possible."""

    def __init__(self, b_nominal: np.ndarray, weight_n: float, u_min: np.ndarray,
                 u_max: np.ndarray, settings: AttainableSettings) -> None:
        b = np.asarray(b_nominal, dtype=float)
        if b.ndim != 2 or b.shape[0] != 4 or not np.all(np.isfinite(b)):
            raise ValueError("b_nominal must be a finite (4, n) multirotor effectiveness")
        if not (math.isfinite(weight_n) and weight_n > 0.0):
            raise ValueError(f"weight_n must be finite and > 0, got {weight_n}")
        self.b = b
        self.n = b.shape[1]
        self.weight_n = float(weight_n)
        self.set_thresholds(settings)
        self.u_min = self._check_bounds(u_min, u_max)[0]
        self.u_max = np.asarray(u_max, dtype=float).copy()
        healthy = self._margins(np.ones(self.n), self.u_min, self.u_max, yaw_free=False)
        if not np.all(healthy > 0.0):
            raise ValueError(f"the healthy airframe has no moment margin at hover: {healthy}")
        self.healthy_margin_nm = healthy
        self.healthy_box = self._box(np.ones(self.n), self.u_min, self.u_max, healthy)
        self.healthy_box_rp = self._box(np.ones(self.n), self.u_min, self.u_max, healthy,
                                        yaw_free=True)

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, settings: AttainableSettings | None = None,
                      voltage_v: float | None = None) -> AttainableSetAnalyzer:
        """Nominal B and mass of ``airframe``; bounds at ``voltage_v`` (default 3.7 V/cell);
        ``settings`` default: from the parameter table's defaults."""
        mo = MultirotorMotorOutput.from_airframe(airframe)
        v = airframe.battery.cells * 3.7 if voltage_v is None else voltage_v
        lo, hi = mo.thrust_bounds(v)
        if settings is None:
            settings = AttainableSettings.from_params(ParamStore())
        return cls(multirotor_effectiveness(airframe), airframe.mass_kg * G_M_S2, lo, hi, settings)

    def set_thresholds(self, settings: AttainableSettings) -> None:
        """New classification thresholds (checked); the LPs themselves do not depend on them."""
        mmin, rp_tol, tw_min = settings.margin_min_frac, settings.rp_tol_frac, settings.tw_min
        if not 0.0 < mmin < 1.0 or not 0.0 <= rp_tol < 1.0:
            raise ValueError("margin_min_frac must be in (0, 1), rp_tol_frac in [0, 1)")
        if not (math.isfinite(tw_min) and tw_min >= 1.0):
            raise ValueError(f"tw_min must be >= 1, got {tw_min}")
        self.margin_min_frac = float(mmin)
        self.rp_tol_frac = float(rp_tol)
        self.tw_min = float(tw_min)

    def _check_bounds(self, u_min, u_max) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
        lo = np.asarray(u_min, dtype=float)
        hi = np.asarray(u_max, dtype=float)
        if lo.shape != (self.n,) or hi.shape != (self.n,) or not np.all(np.isfinite(lo)) \
                or not np.all(np.isfinite(hi)) or np.any(lo < 0.0) or np.any(hi <= lo):
            raise ValueError(f"thrust bounds must be ({self.n},), finite, 0 <= u_min < u_max")
        return lo, hi

    def _setup(self, e: np.ndarray, lo: np.ndarray, hi: np.ndarray):  # noqa: ANN202
        e = np.clip(np.nan_to_num(np.asarray(e, dtype=float), nan=0.0), 0.0, 1.0)
        if e.shape != (self.n,):
            raise ValueError(f"effectiveness has shape {e.shape}, expected ({self.n},)")
        b = self.b * e
        dead = e <= 0.0
        bounds = [(0.0, 0.0) if dead[i] else (float(lo[i]), float(hi[i])) for i in range(self.n)]
        return b, bounds, dead

    # ------------------------------------------------------------------ single LPs
    def _axis_range(self, b, bounds, k: int, free: tuple[int, ...], tol: float = 0.0  # noqa: ANN001
                    ) -> tuple[float, float]:
        """[min, max] of M_k at T = W with the moments not in ``free`` and not k held at 0
        (within +-``tol`` N m when tol > 0)."""
        rows = [j for j in range(3) if j != k and j not in free]
        if tol > 0.0 and rows:
            a_ub = np.vstack([b[rows], -b[rows]])
            b_ub = np.full(2 * len(rows), tol)
            a_eq, b_eq = b[3:4], np.array([self.weight_n])
        else:
            a_ub = b_ub = None
            a_eq = np.vstack([b[rows], b[3:4]]) if rows else b[3:4]
            b_eq = np.zeros(len(rows) + 1)
            b_eq[-1] = self.weight_n
        ok_hi, _, f_hi = _lp(-b[k], a_eq, b_eq, bounds, a_ub, b_ub)
        ok_lo, _, f_lo = _lp(b[k], a_eq, b_eq, bounds, a_ub, b_ub)
        if not (ok_hi and ok_lo):
            return math.nan, math.nan
        return f_lo, -f_hi

    def _margins(self, e, lo, hi, yaw_free: bool, tol: float = 0.0) -> np.ndarray:  # noqa: ANN001
        b, bounds, _ = self._setup(e, lo, hi)
        out = np.zeros(3)
        for k in range(3):
            if yaw_free and k == 2:
                continue
            m_lo, m_hi = self._axis_range(b, bounds, k, (2,) if yaw_free else (), tol)
            out[k] = max(0.0, min(m_hi, -m_lo)) if math.isfinite(m_lo) else 0.0
        return out

    def _box(self, e, lo, hi, ref: np.ndarray, yaw_free: bool = False) -> float:  # noqa: ANN001
        """Largest r with all corners r * (±ref) attainable at T = W (variables [u_1..u_K, r])."""
        b, bounds, _ = self._setup(e, lo, hi)
        axes = (0, 1) if yaw_free else (0, 1, 2)
        corners = list(itertools.product((-1.0, 1.0), repeat=len(axes)))
        n, kc = self.n, len(corners)
        nrow = len(axes) + 1
        a_eq = np.zeros((kc * nrow, kc * n + 1))
        b_eq = np.zeros(kc * nrow)
        for c, signs in enumerate(corners):
            r0 = c * nrow
            for j, ax in enumerate(axes):
                a_eq[r0 + j, c * n:(c + 1) * n] = b[ax]
                a_eq[r0 + j, -1] = -signs[j] * ref[ax]
            a_eq[r0 + nrow - 1, c * n:(c + 1) * n] = b[3]
            b_eq[r0 + nrow - 1] = self.weight_n
        cost = np.zeros(kc * n + 1)
        cost[-1] = -1.0
        ok, _, f = _lp(cost, a_eq, b_eq, bounds * kc + [(0.0, None)])
        return max(0.0, -f) if ok else 0.0

    # ------------------------------------------------------------------ the summary
    def analyse(self, effectiveness: np.ndarray, u_min: np.ndarray | None = None,
                u_max: np.ndarray | None = None, now_us: int = 0) -> AttainableSet:
        """All the LPs of the module docstring for one effectiveness vector (and bounds,
        default the constructor's). Returns the :class:`~ftcstack.topics.AttainableSet`."""
        lo, hi = (self.u_min, self.u_max) if u_min is None or u_max is None \
            else self._check_bounds(u_min, u_max)
        e = np.clip(np.nan_to_num(np.asarray(effectiveness, dtype=float), nan=0.0), 0.0, 1.0)
        b, bounds, dead = self._setup(e, lo, hi)
        w, n = self.weight_n, self.n
        tol = self.rp_tol_frac * float(np.min(self.healthy_margin_nm[:2]))
        hover_ok, _, _ = _lp(np.zeros(n), b, np.array([0.0, 0.0, 0.0, w]), bounds)
        ok, _, f = _lp(-b[3], b[:3], np.zeros(3), bounds)
        t_max = -f if ok else 0.0
        rp_ub = np.vstack([b[:2], -b[:2]])
        ok, _, f = _lp(-b[3], None, None, bounds, rp_ub, np.full(4, tol))
        t_max_yf = -f if ok else 0.0
        # compensability: min s, -s <= Mx, My <= s, T = W (variables [u, s])
        a_ub = np.hstack([rp_ub, -np.ones((4, 1))])
        a_eq = np.hstack([b[3:4], np.zeros((1, 1))])
        cost = np.zeros(n + 1)
        cost[-1] = 1.0
        ok, _, f = _lp(cost, a_eq, np.array([w]), bounds + [(0.0, None)], a_ub, np.zeros(4))
        residual = f if ok else math.inf
        compensable = bool(ok and residual <= tol)
        margin = self._margins(e, lo, hi, yaw_free=False) if hover_ok else np.zeros(3)
        margin_rp = self._margins(e, lo, hi, yaw_free=True, tol=tol) if compensable else np.zeros(3)
        frac = margin / self.healthy_margin_nm
        box = self._box(e, lo, hi, self.healthy_margin_nm) / self.healthy_box if hover_ok else 0.0
        box_rp = (self._box(e, lo, hi, self.healthy_margin_nm, yaw_free=True) / self.healthy_box_rp
                  if compensable else 0.0)
        mmin, tw_min = self.margin_min_frac, self.tw_min
        if hover_ok and float(np.min(frac)) >= mmin and t_max >= tw_min * w:
            mode = "full"
        elif compensable and box_rp >= mmin and t_max_yf >= tw_min * w:
            mode = "yaw_free"
        elif compensable and t_max_yf >= tw_min * w:
            mode = "relaxed_hover"
        else:
            mode = "none"
        return AttainableSet(
            timestamp_us=int(now_us), effectiveness=e.copy(), dead=dead.copy(), mode=mode,
            hover_ok=bool(hover_ok), compensable=compensable, yaw_control=mode == "full",
            thrust_max_n=float(t_max), thrust_max_yaw_free_n=float(t_max_yf),
            thrust_to_weight=float(t_max / w), thrust_to_weight_yaw_free=float(t_max_yf / w),
            margin_nm=margin, margin_frac=frac, margin_rp_yaw_free_nm=margin_rp,
            box_frac=float(box), box_frac_yaw_free=float(box_rp), rp_residual_nm=float(residual),
            max_tilt_rad=_max_tilt(t_max if mode == "full" else t_max_yf, w))


def _max_tilt(thrust_max_n: float, weight_n: float) -> float:
    """Largest tilt at which the thrust left still carries the weight: acos(W / T_max)."""
    if thrust_max_n <= weight_n:
        return 0.0
    return math.acos(weight_n / thrust_max_n)


class AttainableSetMonitor(ParamStage):
    """Keeps the :class:`AttainableSet` of the effectiveness in use up to date (a stage).

    ``update(now_us, effectiveness, u_min, u_max)`` re-runs the LPs only when an effectiveness
    moved by more than ``CA_ATT_DE`` (or a rotor died or came back) or the largest thrust
    bound by more than 3 % since the last analysis; otherwise it returns the cached set.
    ``changed`` tells whether the last update recomputed. :meth:`step` is the per-tick entry:
    it updates when the effectiveness changed since the last call, and every
    ``SAG_RECHECK_CALLS`` calls for the battery's sag. A parameter change re-analyses at the
    next step."""

    PARAMS: ClassVar[tuple[str, ...]] = ("CA_MARGIN_MIN", "CA_RP_TOL", "CA_TW_MIN", "CA_ATT_DE")

    def __init__(self, analyzer: AttainableSetAnalyzer, params: Mapping[str, float]) -> None:
        self.analyzer = analyzer
        self._reanalyse = False
        self.configure(params)
        self.current = analyzer.analyse(np.ones(analyzer.n))
        self._u_max_ref = float(np.max(analyzer.u_max))
        self.changed = False
        self.recomputes = 0
        self._last_in: np.ndarray | None = None
        self._healthy = True
        self._prev_e = np.ones(analyzer.n)
        self._calls = 0
        self._reanalyse = False

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig,
                      params: Mapping[str, float]) -> "AttainableSetMonitor":
        return cls(AttainableSetAnalyzer.from_airframe(airframe, AttainableSettings.from_params(params)),
                   params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = AttainableSettings.from_params(params)
        self.analyzer.set_thresholds(self.settings)
        self.de_threshold = self.settings.de_threshold
        self._reanalyse = True

    def step(self, now_us: int, effectiveness: np.ndarray, u_min: np.ndarray,
             u_max: np.ndarray) -> AttainableSet:
        """Per tick: :meth:`update` when ``effectiveness`` differs from the last call's, every
        ``SAG_RECHECK_CALLS`` calls, or after a parameter change; else the cached set."""
        changed = bool((effectiveness != self._prev_e).any())
        if changed:
            self._prev_e = np.array(effectiveness, dtype=float)
        calls = self._calls
        self._calls = calls + 1
        if self._reanalyse:
            self._reanalyse = False
            self._last_in = np.array(effectiveness, dtype=float)
            e = np.clip(np.nan_to_num(effectiveness, nan=0.0), 0.0, 1.0)
            self.current = self.analyzer.analyse(e, u_min, u_max, now_us)
            self._u_max_ref = float(u_max.max())
            self._healthy = bool(np.all(self.current.effectiveness == 1.0))
            self.changed = True
            self.recomputes += 1
            return self.current
        if changed or calls % SAG_RECHECK_CALLS == 0:
            return self.update(now_us, effectiveness, u_min, u_max)
        self.changed = False
        return self.current

    def update(self, now_us: int, effectiveness: np.ndarray, u_min: np.ndarray,
               u_max: np.ndarray) -> AttainableSet:
        cur = self.current
        umax = float(u_max.max())
        if self._last_in is not None and np.array_equal(effectiveness, self._last_in) \
                and (abs(umax - self._u_max_ref) <= 0.03 * self._u_max_ref or self._healthy):
            self.changed = False          # the per-tick path: nothing moved
            return cur
        self._last_in = np.array(effectiveness, dtype=float)
        e = np.clip(np.nan_to_num(effectiveness, nan=0.0), 0.0, 1.0)
        moved = float(np.max(np.abs(e - cur.effectiveness))) > self.de_threshold
        died = bool(np.any((e <= 0.0) != cur.dead))
        sag = abs(umax - self._u_max_ref) > 0.03 * self._u_max_ref
        self.changed = False
        if moved or died or (sag and not np.all(cur.effectiveness == 1.0)):
            self.current = self.analyzer.analyse(e, u_min, u_max, now_us)
            self._u_max_ref = umax
            self.changed = True
            self.recomputes += 1
        self._healthy = bool(np.all(self.current.effectiveness == 1.0))
        return self.current


def pair_table(airframe: AirframeConfig, voltage_v: float | None = None,
               settings: AttainableSettings | None = None) -> dict[tuple[int, int], AttainableSet]:
    """For every pair of rotors lost (1-based motor numbers), the attainable set."""
    an = AttainableSetAnalyzer.from_airframe(airframe, settings, voltage_v)
    out = {}
    for i, j in itertools.combinations(range(an.n), 2):
        e = np.ones(an.n)
        e[[i, j]] = 0.0
        out[(i + 1, j + 1)] = an.analyse(e)
    return out


__all__ = ["AttainableSetAnalyzer", "AttainableSetMonitor", "AttainableSettings", "MODES",
           "SAG_RECHECK_CALLS", "pair_table"]
