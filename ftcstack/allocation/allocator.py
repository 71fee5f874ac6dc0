"""Constrained control allocation with strict (lexicographic) priorities, solved by DAQP.

Problem (the two-stage method of Theilliol, Zhang, Chamseddine et al., "Fault-Tolerant Control
Methods Design: Applications to UAVs Testbed", generalised to priority levels). With the virtual
axes split into priority levels L_1 > L_2 > ... > L_K (for a multirotor
``[roll, pitch] > [thrust] > [yaw]``, see :data:`MULTIROTOR_PRIORITIES`):

    Psi_0 = {u : u_min <= u <= u_max}
    Psi_k = argmin_{u in Psi_{k-1}} || W_v,k (B_eff,k u - v_k) ||^2          k = 1..K
    u*    = argmin_{u in Psi_K}     || W_u (u - u_pref) ||^2

B_eff = B diag(effectiveness). This is the eps -> 0 limit of
min ||W_v (B_eff u - v)||^2 + eps ||W_u (u - u_pref)||^2 with priorities that are *strict*, not
weights: a lower level can never degrade a higher one. Each level's achieved B_eff,k u is unique
(a strictly convex function of it is minimised over a convex set), so Psi_k is Psi_{k-1} cut by
the equality B_eff,k u = achieved_k, exactly the brief's "stage 2 subject to equality
constraints that keep stage 1's achieved values".

Solution path per step (all DAQP, called directly through two reused ``daqp.Model``
workspaces that keep their active sets between steps as the warm start):

1. *Exact QP* ``E``: min ||W_u (u - u_pref)||^2 s.t. B_eff u = v (hard equalities), bounds.
   If it is feasible every level is met and its solution is u* (error ~1e-14). This is the
   ordinary unsaturated case, including saturation that the redundant actuators absorb.
2. Otherwise the *hierarchical QP* (DAQP's HiQP: one constraint block per level, each softened,
   its least-squares slack minimised, then frozen as a hard constraint for the levels below;
   rho_soft = 1e-9) gives the achieved value of every level. Levels met to ``tol_v`` are snapped
   to their demand, and
3. ``E`` is solved again with B_eff u = achieved (the final regulariser level, exact given the
   achieved values). If it reports infeasible (achieved values off by the HiQP tolerance), the
   HiQP solution itself is used.

After a saturated step the next one starts at 2 (skipping a likely-infeasible 1; the result is
the same). The result is clipped to the bounds (DAQP's primal tolerance is 1e-6) and
``achieved``/``unallocated``/flags are computed from the clipped u. Accuracy against an
independent exact solution (tests/test_allocation.py; 2000 random octo problems): ~1e-14
unsaturated, < 5e-7 saturated (the HiQP slack bias, rho_soft times the multiplier, which a
smaller rho_soft does not cure: below 1e-9 DAQP loses accuracy elsewhere).

Thrust versus attitude (multirotor default ``roll/pitch > thrust > yaw``): when even roll, pitch
and thrust cannot all be met, attitude is kept and collective thrust gives way, at the top of
the range (full throttle plus a large roll demand: thrust is reduced) and at the bottom (idle
plus a large roll demand: thrust is raised), as PX4's ``ControlAllocationSequentialDesaturation``
with airmode (roll/pitch desaturated by shifting thrust, yaw reduced last) and ArduPilot's
``AP_MotorsMatrix`` (throttle moved to make room for roll/pitch) do: a multirotor that loses
attitude control loses everything, a thrust error is a transient altitude error. Yaw comes
last (a quadrotor with a dead motor flies "relaxed hover" spinning in yaw, Theilliol et al.). As
with airmode, the vehicle may therefore climb a little at zero throttle when it is asked for
large torques, so the controllers must not demand torque on the ground (disarmed/landed). Within
the roll/pitch level the (W_v-weighted) least-squares torque is kept, which does not preserve
the direction of an unattainable torque; the DFTC cutback (Zhu et al., AIAA GNC 2002) uses
``unallocated``/``limit_*`` to scale demands back into the attainable set. Another order (e.g.
``((0, 1, 3), (2,))``: thrust weighted together with roll/pitch) is a constructor argument.

Fallback: if DAQP fails or returns non-finite values, the clipped weighted pseudo-inverse
u = u_pref + W_u^-1 (B_eff W_u^-1)^+ (v - B_eff u_pref) is used (Theilliol et al.), counted in
``AllocatorStatus.fallback_count`` and logged at most once per second (simulated time).

Solver choice and timings: :mod:`ftcstack.allocation.solver_choice`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence

import daqp
import numpy as np

from ftcstack.allocation.effectiveness import MULTIROTOR_AXES, multirotor_effectiveness
from ftcstack.allocation.torque_lp import AttainableTorque
from ftcstack.config import AirframeConfig
from ftcstack.topics import ActuatorSetpoint, AllocatorStatus, ReconfigurationCommand

log = logging.getLogger(__name__)

#: multirotor priority levels over v = [Mx, My, Mz, T]: roll/pitch, then thrust, then yaw
MULTIROTOR_PRIORITIES: tuple[tuple[int, ...], ...] = ((0, 1), (3,), (2,))

_SENSE_EQUALITY = 5     # daqp constraint sense: equality
_DAQP_OK_MIN = 1        # daqp exitflag >= 1: optimal (1), soft-optimal (2), no DOF left (3)


class ControlAllocator:
    """Lexicographic bounded least-squares allocator (see the module docstring).

    Parameters
    ----------
    b_nominal : (n_v, n_a) nominal effectiveness B (effort unit -> virtual axes).
    priorities : levels of virtual-axis indices, highest first; every axis exactly once.
        ``None`` = one level holding all axes (plain weighted least squares).
    axis_weights : (n_v,) diagonal of W_v (relative weight of axes within one level).
    actuator_weights : (n_a,) default diagonal of W_u (> 0; larger = used less), e.g. the
        reliability weights of Theilliol et al.'s reliability-aware allocation.
    u_pref : (n_a,) preferred effort the regulariser pulls towards (default 0: least effort).
    axes : names of the virtual axes (for logs).
    tol_u : saturation flag tolerance on the effort (effort unit).
    tol_v : an axis counts as met when |v - achieved| <= tol_v (axis unit); also the limit-flag
        threshold.
    iter_limit : DAQP iteration limit per solve (bounds the worst-case time).

    Internally the QPs are posed in z = W_u u, so the Hessian is the identity and a change of
    effectiveness or weights is one column scaling of the constraint matrix,
    A = diag(s) B[order] diag(effectiveness / w): no refactorisation of H.
    """

    def __init__(
        self,
        b_nominal: np.ndarray,
        *,
        priorities: Sequence[Sequence[int]] | None = None,
        axis_weights: np.ndarray | None = None,
        actuator_weights: np.ndarray | None = None,
        u_pref: np.ndarray | None = None,
        axes: tuple[str, ...] | None = None,
        tol_u: float = 1e-6,
        tol_v: float = 1e-6,
        iter_limit: int = 500,
        rho_soft: float = 1e-9,
        log_interval_us: int = 1_000_000,
    ) -> None:
        b = np.array(b_nominal, dtype=float)
        if b.ndim != 2 or b.shape[0] < 1 or b.shape[1] < 1 or not np.all(np.isfinite(b)):
            raise ValueError("b_nominal must be a finite (n_v, n_a) matrix")
        n_v, n_a = b.shape
        self.n_v, self.n_a = n_v, n_a
        self.axes = tuple(axes) if axes is not None else tuple(f"v{i}" for i in range(n_v))
        if len(self.axes) != n_v:
            raise ValueError(f"axes has {len(self.axes)} names, B has {n_v} rows")
        levels = self._init_rows(b, priorities, axis_weights)
        self._init_columns(actuator_weights, u_pref)

        self.tol_u = float(tol_u)
        self.tol_v = float(tol_v)
        self._tol_rows = (self.tol_v * self._row_scale).tolist()
        self._log_interval_us = int(log_interval_us)
        self._last_log_us: int | None = None
        self._suppressed = 0
        self.fallback_count = 0
        self._prev_saturated = False
        #: DFTC direction policy for an unattainable torque (Zhu et al. 2002, see
        #: ftcstack.allocation.reconfiguration; each step's ReconfigurationCommand sets it from
        #: CA_DIR_POLICY): 0 = the priority levels' per-axis least squares,
        #: 1 = preserve the commanded direction, tau = sigma tau_c, 2 = minimum time,
        #: tau = sigma (w * tau_c) with w = ``direction_weights`` (from the saturation monitor);
        #: sigma = min(1, largest attainable at the commanded thrust, an LP). Only the torque
        #: rows ``direction_axes`` are shaped (roll/pitch by default; yaw is then left to its
        #: priority level); ``unallocated`` and the limit flags stay relative to the demand.
        self.direction_policy = 0
        self.direction_axes: tuple[int, ...] = (0, 1)
        self.direction_weights: np.ndarray | None = None
        self.direction_scale = math.nan      # sigma of the last shaped step (NaN = not shaped)
        self._attainable: dict[tuple[int, ...], AttainableTorque] = {}
        #: (u_min, u_max) of the last step: with B_eff the attainable set (ftcstack.fdd.saturation)
        self.last_bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._init_qp(levels, {"iter_limit": int(iter_limit), "rho_soft": float(rho_soft)})

    def _init_rows(self, b: np.ndarray, priorities: Sequence[Sequence[int]] | None,
                   axis_weights: np.ndarray | None) -> list[tuple[int, ...]]:
        """Priority levels, row order and row scale of the constraint rows A = diag(s) B[order]."""
        n_v = self.n_v
        levels = ([tuple(range(n_v))] if priorities is None
                  else [tuple(int(i) for i in lv) for lv in priorities])
        order = [i for lv in levels for i in lv]
        if sorted(order) != list(range(n_v)) or any(len(lv) == 0 for lv in levels):
            raise ValueError(f"priorities {levels} must list every axis 0..{n_v - 1} exactly once")
        self.priorities = tuple(levels)
        self._order = np.array(order, dtype=np.intp)

        wv = np.ones(n_v) if axis_weights is None else np.asarray(axis_weights, dtype=float)
        if wv.shape != (n_v,) or not (_positive_finite(wv)):
            raise ValueError("axis_weights must be (n_v,) positive and finite")
        # Row scale of the constraint rows A = diag(s) B[order]: W_v times one scalar per level
        # (1 / the level's largest nominal row norm), which leaves each level's weighted
        # least-squares solution unchanged and puts DAQP's tolerances on a common scale.
        scale = np.empty(n_v)
        for lv in levels:
            rows = wv[list(lv), None] * b[list(lv)]
            norm = float(np.max(np.linalg.norm(rows, axis=1)))
            scale[list(lv)] = wv[list(lv)] / (norm if norm > 0.0 else 1.0)
        self._row_scale = scale[self._order].copy()
        self._a_nominal = self._row_scale[:, None] * b[self._order]
        self._b_nominal = b
        self._b_eff = b.copy()
        return levels

    def _init_columns(self, actuator_weights: np.ndarray | None, u_pref: np.ndarray | None) -> None:
        """Effectiveness, actuator weights W_u and the preferred effort (the z = W_u u columns)."""
        n_a = self.n_a
        self._eff = np.ones(n_a)
        self._eff_nominal = True
        w = np.ones(n_a) if actuator_weights is None else np.array(actuator_weights, dtype=float)
        if w.shape != (n_a,) or not _positive_finite(w):
            raise ValueError("actuator_weights must be (n_a,) positive and finite")
        self._w_default = w.copy()
        self._w = w.copy()
        self._w_inv = 1.0 / w
        self._w_is_default = True
        self._w_unit = self._w_default_unit = bool(np.all(w == 1.0))
        self._u_pref = np.zeros(n_a) if u_pref is None else np.array(u_pref, dtype=float)
        if self._u_pref.shape != (n_a,) or not np.all(np.isfinite(self._u_pref)):
            raise ValueError("u_pref must be (n_a,) and finite")
        self._a = self._a_nominal * self._w_inv
        self._neg_u_pref = -self._u_pref
        self._has_pref = bool(np.any(self._u_pref != 0.0))
        self._f = w * self._neg_u_pref            # z-space: ||z - W_u u_pref||^2
        self._h = np.eye(n_a)

    def _init_qp(self, levels: list[tuple[int, ...]], settings: dict[str, float]) -> None:
        """The two reused DAQP workspaces: the exact QP E and the hierarchical QP."""
        n_a, n_v = self.n_a, self.n_v
        # constraint vectors: first n_a entries are the simple bounds (on z), then the n_v rows
        m = n_a + n_v
        self._bu = np.zeros(m)   # shared by both DAQP models (they keep a pointer to it)
        self._bl = np.zeros(m)
        self._bu_z, self._bl_z = self._bu[:n_a], self._bl[:n_a]      # views
        self._bu_v, self._bl_v = self._bu[n_a:], self._bl[n_a:]
        self._target = np.zeros(n_v)     # demand in scaled, ordered rows
        sense_e = np.zeros(m, dtype=np.intc)
        sense_e[n_a:] = _SENSE_EQUALITY
        breaks = [n_a]
        for lv in levels:
            breaks.append(breaks[-1] + len(lv))

        # placeholder feasible data for the set-up (bounds [0, 1], v = A * 0.5)
        self._bu_z[:] = 1.0
        self._bl_z[:] = 0.0
        self._bu_v[:] = self._bl_v[:] = self._a @ np.full(n_a, 0.5)
        self._qp_e = daqp.Model()
        self._qp_e.settings = settings
        flag, _ = self._qp_e.setup(self._h, self._f, self._a, self._bu, self._bl, sense_e)
        if flag < 0:
            raise RuntimeError(f"daqp set-up failed (exitflag {flag})")
        self._qp_e.settings = settings
        self._qp_h = daqp.Model()
        self._qp_h.settings = settings
        flag, _ = self._qp_h.setup(self._h, self._f, self._a, self._bu, self._bl,
                                   np.zeros(m, dtype=np.intc),
                                   break_points=np.array(breaks, dtype=np.intc))
        if flag < 0:
            raise RuntimeError(f"daqp set-up failed (exitflag {flag})")
        self._qp_h.settings = settings

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_airframe(
        cls,
        airframe: AirframeConfig,
        params: Mapping[str, float] | None = None,
        *,
        priorities: Sequence[Sequence[int]] | None = MULTIROTOR_PRIORITIES,
        actuator_weights: np.ndarray | None = None,
        **kwargs,
    ) -> ControlAllocator:
        """Allocator for a multirotor airframe: effort = rotor thrust (N), v = [Mx, My, Mz, T].

        ``params`` is accepted for the stage interface (``from_airframe(airframe, params)``) and
        not read: the allocator reads no parameter (its direction policy comes with each step's
        ReconfigurationCommand). Other keyword arguments go to the constructor."""
        return cls(multirotor_effectiveness(airframe), priorities=priorities,
                   actuator_weights=actuator_weights, axes=MULTIROTOR_AXES, **kwargs)

    @property
    def b_nominal(self) -> np.ndarray:
        """The nominal effectiveness (a copy)."""
        return self._b_nominal.copy()

    @property
    def b_effective(self) -> np.ndarray:
        """B_eff of the last step (a copy)."""
        return self._b_eff.copy()

    # ------------------------------------------------------------------ per step

    def _set_columns(self, effectiveness: np.ndarray | None, weights: np.ndarray | None) -> None:
        """Take new effectiveness / weights; rescale A's columns if either changed."""
        changed = False
        e = self._eff
        if effectiveness is None:
            if not self._eff_nominal:
                e.fill(1.0)
                self._eff_nominal = changed = True
        elif effectiveness.shape != e.shape:
            raise ValueError(f"effectiveness shape {effectiveness.shape}, expected {e.shape}")
        elif (effectiveness != e).any():
            np.fmax(effectiveness, 0.0, out=e)     # NaN -> 0 (dropped)
            np.minimum(e, 1.0, out=e)
            self._eff_nominal = False
            changed = True
        w = self._w
        if weights is None:
            if not self._w_is_default:
                w[:] = self._w_default
                self._w_is_default = changed = True
                self._w_unit = self._w_default_unit
        elif weights.shape != w.shape:
            raise ValueError(f"weights shape {weights.shape}, expected {w.shape}")
        elif (weights != w).any():
            if not _positive_finite(weights):
                raise ValueError(f"weights must be ({self.n_a},) positive and finite")
            w[:] = weights
            self._w_is_default = self._w_unit = False
            changed = True
        if not changed:
            return
        np.divide(1.0, w, out=self._w_inv)
        np.multiply(self._a_nominal, e * self._w_inv, out=self._a)
        self._b_eff = self._b_nominal * e      # a new array: published statuses keep theirs
        if self._has_pref:
            np.multiply(w, self._neg_u_pref, out=self._f)
            self._qp_e.update(A=self._a, f=self._f)
            self._qp_h.update(A=self._a, f=self._f)
        else:
            self._qp_e.update(A=self._a)
            self._qp_h.update(A=self._a)

    def step(
        self,
        now_us: int,
        v_demand: np.ndarray,
        u_min: np.ndarray,
        u_max: np.ndarray,
        effectiveness: np.ndarray | None = None,
        weights: np.ndarray | None = None,
        command: ReconfigurationCommand | None = None,
    ) -> tuple[ActuatorSetpoint, AllocatorStatus]:
        """Allocate ``v_demand`` (n_v,) within [u_min, u_max] (n_a,) each.

        ``effectiveness`` (n_a,) in [0, 1] scales B's columns (None = all 1); ``weights`` (n_a,)
        is W_u's diagonal (None = the constructor's); ``command`` (the reconfiguration stage's)
        sets the DFTC direction policy, axes and weights. Returns the effort (rotor thrust in N
        for a multirotor) and the status; the status carries B_eff and the bounds of this step
        (the bounds are the arrays passed in, kept until the next step).
        """
        if command is not None:
            self.direction_policy = command.direction_policy
            self.direction_axes = command.direction_axes
            self.direction_weights = command.direction_weights
        if (effectiveness is not None or weights is not None or not self._eff_nominal
                or not self._w_is_default):
            self._set_columns(effectiveness, weights)
        v = v_demand if type(v_demand) is np.ndarray else np.asarray(v_demand, dtype=float)
        target = self._target
        np.multiply(v[self._order], self._row_scale, out=target)
        if self._w_unit:
            self._bu_z[:] = u_max
            self._bl_z[:] = u_min
        else:
            np.multiply(u_max, self._w, out=self._bu_z)
            np.multiply(u_min, self._w, out=self._bl_z)
        self._bu_v[:] = target
        self._bl_v[:] = target
        self.last_bounds = (u_min, u_max)
        self.direction_scale = math.nan
        z, iterations = self._solve(v, target, u_min, u_max)
        ok = z is not None
        if ok:
            u = z if self._w_unit else np.multiply(z, self._w_inv, out=z)
            np.maximum(u, u_min, out=u)
            np.minimum(u, u_max, out=u)
            achieved = self._b_eff @ u
            unallocated = v - achieved
            if not math.isfinite(sum(unallocated.tolist())):
                ok = False
        if not ok:
            u = self._fallback(now_us, v, u_min, u_max)
            achieved = self._b_eff @ u
            unallocated = v - achieved
        tol_u, tol_v = self.tol_u, self.tol_v
        status = AllocatorStatus(
            now_us, achieved, unallocated, u >= u_max - tol_u, u <= u_min + tol_u,
            unallocated > tol_v, unallocated < -tol_v, ok, self.fallback_count, iterations,
            b_effective=self._b_eff, u_min=u_min, u_max=u_max)
        return ActuatorSetpoint(now_us, u), status

    def _solve(self, v: np.ndarray, target: np.ndarray, u_min: np.ndarray,
               u_max: np.ndarray) -> tuple[np.ndarray | None, int]:
        """Steps 1-3 of the module docstring, with the direction policy's shaping of an
        unattainable torque (bounds and demand already in the buffers): (z or None, iterations)."""
        iterations = 0
        z = None
        if not self._prev_saturated or self.direction_policy:
            qp = self._qp_e
            qp.update(bupper=self._bu, blower=self._bl)
            x, _, flag, info = qp.solve()
            iterations = info["iterations"]
            if flag >= _DAQP_OK_MIN:
                z = x
        if z is None and self.direction_policy and self.n_v == 4:
            shaped = self._shape_direction(v, u_min, u_max)
            if shaped is not None:                 # the torque is not attainable: scaled back
                np.multiply(shaped[self._order], self._row_scale, out=target)
                self._bu_v[:] = target
                self._bl_v[:] = target
                qp = self._qp_e
                qp.update(bupper=self._bu, blower=self._bl)
                x, _, flag, info = qp.solve()
                iterations += info["iterations"]
                if flag >= _DAQP_OK_MIN:
                    z = x
                    self._prev_saturated = True
        if z is None:
            z, iters, all_met = self._solve_hierarchical(target)
            iterations += iters
            self._prev_saturated = not all_met
        return z, iterations

    def _shape_direction(self, v: np.ndarray, u_min: np.ndarray,
                         u_max: np.ndarray) -> np.ndarray | None:
        """The demand with its torque rows scaled back into the attainable set along the
        policy's direction (see ``direction_policy``), or None when the torque is attainable."""
        axes = self.direction_axes
        lp = self._attainable.get(axes)
        if lp is None:
            lp = self._attainable[axes] = AttainableTorque(self.n_a, axes)
        tau = v[list(axes)]
        if not np.all(np.isfinite(tau)):
            return None
        sigma = lp.max_scale(self._b_eff, u_min, u_max, tau, float(v[3]))
        if sigma >= 1.0:
            return None                            # attainable (e.g. only yaw was short)
        d = tau
        w = self.direction_weights
        if self.direction_policy == 2 and w is not None and w.shape == (3,):
            wa = np.clip(w[list(axes)], 0.0, 1.0)
            if float(wa.max()) > 0.0 and not np.all(wa == wa.max()):
                d = tau * (wa / float(wa.max()))      # per-axis reweighting, the command's signs
                sigma = lp.max_scale(self._b_eff, u_min, u_max, d, float(v[3]))
        sigma = min(sigma, 1.0) * (1.0 - 1e-6)     # strictly inside: the exact QP is feasible
        self.direction_scale = sigma
        shaped = v.copy()
        shaped[list(axes)] = sigma * d
        return shaped

    def _solve_hierarchical(self, target: np.ndarray) -> tuple[np.ndarray | None, int, bool]:
        """Steps 2-3 of the module docstring (bounds and demand already in the buffers).

        Returns (z or None on failure, iterations, all rows met)."""
        self._qp_h.update(bupper=self._bu, blower=self._bl)
        x, _, flag, info = self._qp_h.solve()
        iterations = info["iterations"]
        if flag < _DAQP_OK_MIN:
            return None, iterations, False
        # achieved per (scaled, ordered) row; rows that met their demand are snapped to it
        achieved = (self._a @ x).tolist()
        if not math.isfinite(sum(achieved)):
            return None, iterations, False
        all_met = True
        for i, (a, t, tol) in enumerate(zip(achieved, target.tolist(), self._tol_rows)):
            if abs(a - t) <= tol:
                achieved[i] = t
            else:
                all_met = False
        self._bu_v[:] = achieved
        self._bl_v[:] = achieved
        qp = self._qp_e
        qp.update(bupper=self._bu, blower=self._bl)
        x2, _, flag2, info2 = qp.solve()
        iterations += info2["iterations"]
        if flag2 >= _DAQP_OK_MIN:
            return x2, iterations, all_met
        return x, iterations, all_met

    def _fallback(self, now_us: int, v: np.ndarray, u_min: np.ndarray,
                  u_max: np.ndarray) -> np.ndarray:
        """Clipped weighted pseudo-inverse u = u_p + W^-1 (B W^-1)^+ (v - B u_p) (Theilliol et al.).

        Non-finite demands count as 0; a non-finite result entry becomes its lower bound."""
        self.fallback_count += 1
        w_inv = self._w_inv
        b = self._b_eff
        v_clean = np.where(np.isfinite(v), v, 0.0)
        try:
            p = w_inv[:, None] * np.linalg.pinv(b * w_inv)
            u = self._u_pref + p @ (v_clean - b @ self._u_pref)
        except np.linalg.LinAlgError:
            u = self._u_pref.copy()
        lo = np.broadcast_to(np.asarray(u_min, dtype=float), u.shape)
        hi = np.broadcast_to(np.asarray(u_max, dtype=float), u.shape)
        u = np.where(np.isfinite(u), u, lo)
        u = np.minimum(np.maximum(u, lo), hi)
        u = np.where(np.isfinite(u), u, 0.0)   # non-finite bounds: nothing sensible to keep
        self._prev_saturated = False
        self._log_fallback(now_us)
        return u

    def _log_fallback(self, now_us: int) -> None:
        if self._last_log_us is not None and now_us - self._last_log_us < self._log_interval_us:
            self._suppressed += 1
            return
        log.warning("allocation solver failed at t=%d us: clipped pseudo-inverse used "
                    "(%d fallbacks in all, %d similar messages suppressed)",
                    now_us, self.fallback_count, self._suppressed)
        self._last_log_us = now_us
        self._suppressed = 0


def _positive_finite(x: np.ndarray) -> bool:
    """All entries > 0 and finite."""
    return bool(x.min() > 0.0) and math.isfinite(float(x.max()))
