"""Fault-tolerant flocking guidance: the extended Cucker-Smale law of Theilliol, Zhang,
Chamseddine et al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed"
(fault-tolerant flocking).

Pure numpy, no I/O, no zenoh. For member i of a fleet (positions x, velocities v in the SHARED
fleet frame, NED about the fleet origin, m and m/s; fault weights w):

    v_i' = sum_j w_j a_ij (v_j - v_i)                                        (alignment)
         + K_rep lambda_i sum_{j != i} f(||x_i - x_j||^2) (x_i - x_j)        (repulsion)
         + sat( H_c sigma(d_i* - R_eff) (q* - x_i)/d_i* )                      (formation keeping)
         + w_L k_a (v_L - v_i)                                               (virtual leader, goal)

  a_ij     = k_a / (1 + (||x_i - x_j|| / L_a)^2)^beta   (Cucker-Smale kernel; a_ii = 0)
  lambda_i = ((1/n_i*) sum_{j != i} w_j ||v_i - v_j||^2)^(1/2),  n_i* = sum_j w_j (self included).
             The seed prints the sum as "i > j"; with i fixed that would depend on the numbering,
             so it is read as the sum over the other members.
  f(s)     = (s - r0^2)^(-theta), theta > 1, with s = ||x_i - x_j||^2: the reference prints f
             applied to the SQUARED distance and the safety goal d_ij > r0 on the distance; taking
             the pole at s = r0^2 satisfies both (for the paper's r0 = 1 it is the printed form).
  q*       = sum_j w_j x_j / sum_j w_j (weighted centroid of the members, self included),
             d_i* = ||q* - x_i||.
  R_eff    = R(n, r0) + R_s n_sup: n = number of members with w > 0 (out-of-order members leave
             and the radius shrinks), n_sup = members with 0 < w < 1 (momentary actuator fault:
             the radius widens by R_s each while it lasts). The seed writes sign(d* - R + R_s^i);
             here R_s^i = -R_s n_sup.
  sigma(e) = (sign(e) + 1)/2 in the seed, a step at R_eff. Flown as is, members ride the step:
             they chatter across R_eff (velocity spikes of 0.2-0.6 m/s each crossing, measured on
             five X8s) and sit ON the radius, not inside it. Here the step has a boundary layer
             of width b = FLK_RBL R_eff (the usual cure of a sliding-mode sign):
             sigma = clip((d* - R_eff + b)/b, 0, 1), so members settle just inside
             R_eff - b .. R_eff; FLK_RBL = 0 gives the seed's step.
  R(n, r0) = k_R r0 sqrt(n), or FLK_R when set (> 0). The seed never prints R(n, r0); this is
             the disc-packing form: n discs of diameter r0 fill a disc of radius
             (r0/2) sqrt(n/0.9069) ~ 0.525 r0 sqrt(n) at hexagonal density, so k_R >= 1 leaves
             each member about twice the room it needs.

Output bounded: the repulsion has first claim on the acceleration bound a_max; the other terms
share what is left (so saturation never weakens collision avoidance). The velocity-setpoint form
for a position controller is v_sp = sat(v_i + a_i T_lead, v_max) (a lead, not an integrator).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from ftcstack.params import PARAM_BY_NAME
from ftcstack.topics import FleetMemberState


def _d(name: str) -> float:
    return float(PARAM_BY_NAME[name].default)


@dataclass(frozen=True, slots=True)
class FlockingParams:
    """Constants of the law (the FLK_* rows of ftcstack/params.py)."""

    r0_m: float = _d("FLK_R0")            # safety distance r0, m
    theta: float = _d("FLK_THETA")        # repulsion exponent theta > 1
    k_rep: float = _d("FLK_KREP")         # repulsion gain K_rep (m^(2 theta) / s)
    k_align: float = _d("FLK_KA")         # alignment kernel gain k_a, 1/s
    beta: float = _d("FLK_BETA")          # alignment kernel exponent beta
    l_align_m: float = _d("FLK_ALEN")     # alignment kernel length L_a, m
    h_c: float = _d("FLK_HC")             # formation-keeping attraction H_c, m/s^2
    r_k: float = _d("FLK_RK")             # R(n, r0) = k_R r0 sqrt(n)
    r_fixed_m: float = _d("FLK_R")        # fixed R (m), 0 = R(n, r0)
    r_s_m: float = _d("FLK_RS")           # radius widening per supported member R_s, m
    w_star: float = _d("FLK_WSTAR")       # weight of a member with a momentary actuator fault
    a_max: float = _d("FLK_AMAX")         # acceleration bound, m/s^2
    v_max: float = _d("FLK_VMAX")         # velocity setpoint bound, m/s
    t_lead_s: float = _d("FLK_TLEAD")     # v_sp = v + a T_lead, s
    w_leader: float = _d("FLK_WL")        # virtual-leader weight w_L
    k_goal: float = _d("FLK_GKP")         # rendezvous gain (leader speed per metre to go), 1/s
    r_bl_frac: float = _d("FLK_RBL")      # boundary layer of the formation term, fraction of R_eff

    def __post_init__(self) -> None:
        if not self.theta > 1.0:
            raise ValueError("FLK_THETA must be > 1")
        if not (self.r0_m > 0 and self.a_max > 0 and self.v_max > 0):
            raise ValueError("FLK_R0, FLK_AMAX, FLK_VMAX must be > 0")
        if not 0.0 < self.w_star < 1.0:
            raise ValueError("FLK_WSTAR must be in (0, 1)")

    @classmethod
    def from_store(cls, params: Mapping[str, float]) -> "FlockingParams":
        """From the parameter values (a :class:`ftcstack.params.ParamStore` or any mapping
        with ``get(name)``): the FLK_* names of :data:`FLOCKING_PARAMS`, in field order."""
        return cls(*(params.get(name) for name in FLOCKING_PARAMS))


#: the parameters of :class:`FlockingParams`, in its field order
FLOCKING_PARAMS: tuple[str, ...] = (
    "FLK_R0", "FLK_THETA", "FLK_KREP", "FLK_KA", "FLK_BETA", "FLK_ALEN", "FLK_HC", "FLK_RK",
    "FLK_R", "FLK_RS", "FLK_WSTAR", "FLK_AMAX", "FLK_VMAX", "FLK_TLEAD", "FLK_WL", "FLK_GKP",
    "FLK_RBL")


@dataclass(frozen=True, slots=True)
class FleetGoal:
    """A fleet goal: a migration velocity and/or a rendezvous point (NED, fleet frame), flown as
    a virtual leader of weight FLK_WL. Leader velocity v_L = vel + sat(k_goal (pos - q*), v_max)."""

    vel_ned_m_s: np.ndarray | None = None
    pos_ned_m: np.ndarray | None = None


def r0_for_span(span_m: float, factor: float = _d("FLK_R0SPAN")) -> float:
    """Safety distance for an airframe of tip-to-tip span ``span_m``: factor x span, factor >= 2
    (r0 at least two vehicle spans, so that neighbours never touch)."""
    if span_m <= 0:
        raise ValueError("span must be > 0")
    return max(2.0, float(factor)) * float(span_m)


def formation_radius(n: int, r0_m: float, params: FlockingParams | None = None) -> float:
    """R(n, r0) = k_R r0 sqrt(n) (disc packing, see the module docstring), or FLK_R if set."""
    p = params or FlockingParams()
    if p.r_fixed_m > 0:
        return p.r_fixed_m
    return p.r_k * r0_m * math.sqrt(max(n, 1))


def effective_radius(weights: np.ndarray, params: FlockingParams) -> float:
    """R_eff = R(n, r0) + R_s n_sup with n = #(w > 0), n_sup = #(0 < w < 1)."""
    w = np.asarray(weights, dtype=float)
    n = int(np.count_nonzero(w > 0))
    n_sup = int(np.count_nonzero((w > 0) & (w < 1)))
    return formation_radius(n, params.r0_m, params) + params.r_s_m * n_sup


def _clip_norm(a: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
    """Scale the rows of ``a`` down to norm <= limit (per row)."""
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    lim = np.asarray(limit, dtype=float).reshape(-1, 1) if np.ndim(limit) else limit
    scale = np.where(norm > lim, lim / np.maximum(norm, 1e-12), 1.0)
    return a * scale


def flock_accel_all(pos: np.ndarray, vel: np.ndarray, w: np.ndarray, params: FlockingParams,
                    goal: FleetGoal | None = None, rows: Sequence[int] | None = None
                    ) -> np.ndarray:
    """The law for every member (or only ``rows``): pos, vel (N, 3) NED m, m/s; w (N,).
    Returns (len(rows), 3) NED accelerations, m/s^2, norm <= a_max."""
    p = params
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    w = np.asarray(w, dtype=float)
    idx = np.arange(len(pos)) if rows is None else np.asarray(rows, dtype=int)
    xi, vi = pos[idx], vel[idx]
    dx = xi[:, None, :] - pos[None, :, :]                     # x_i - x_j, (m, N, 3)
    dv = vel[None, :, :] - vi[:, None, :]                     # v_j - v_i
    s = np.einsum("mnk,mnk->mn", dx, dx)                      # ||x_i - x_j||^2
    self_mask = idx[:, None] == np.arange(len(pos))[None, :]
    # alignment
    a_ij = p.k_align / (1.0 + s / p.l_align_m ** 2) ** p.beta
    a_ij = np.where(self_mask, 0.0, a_ij)
    align = np.einsum("mn,mnk->mk", w[None, :] * a_ij, dv)
    # repulsion, moderated by lambda_i
    n_star = max(float(w.sum()), 1e-9)
    dv2 = np.einsum("mnk,mnk->mn", dv, dv)
    lam = np.sqrt(np.where(self_mask, 0.0, w[None, :] * dv2).sum(axis=1) / n_star)
    gap = np.maximum(s - p.r0_m ** 2, 1e-6 * p.r0_m ** 2)     # estimated states may cross r0
    f = np.where(self_mask, 0.0, gap ** (-p.theta))
    rep = p.k_rep * lam[:, None] * np.einsum("mn,mnk->mk", f, dx)
    rep = _clip_norm(rep, p.a_max)
    # formation keeping toward the weighted centroid q*
    q = (w[:, None] * pos).sum(axis=0) / n_star if w.sum() > 0 else pos.mean(axis=0)
    to_q = q[None, :] - xi
    d_star = np.linalg.norm(to_q, axis=1)
    r_eff = effective_radius(w, p)
    bl = p.r_bl_frac * r_eff
    if bl > 0:      # boundary layer: the attraction ramps up over [R_eff - bl, R_eff]
        gain = p.h_c * np.clip((d_star - (r_eff - bl)) / bl, 0.0, 1.0)
    else:           # the seed's (H_c/2)(sign(d* - R_eff) + 1)
        gain = 0.5 * p.h_c * (np.sign(d_star - r_eff) + 1.0)
    attract = _clip_norm(gain[:, None] * to_q / np.maximum(d_star, 1e-9)[:, None], p.h_c)
    rest = align + attract
    if goal is not None and p.w_leader > 0:
        v_l = np.zeros(pos.shape[1])
        if goal.vel_ned_m_s is not None:
            v_l = v_l + np.asarray(goal.vel_ned_m_s, dtype=float)
        if goal.pos_ned_m is not None:
            target = np.asarray(goal.pos_ned_m, float)
            target = np.where(np.isfinite(target), target, q)     # NaN axis: no pull on it
            v_l = v_l + _clip_norm((p.k_goal * (target - q))[None], p.v_max)[0]
        rest = rest + p.w_leader * p.k_align * (v_l[None, :] - vi)
    budget = np.maximum(p.a_max - np.linalg.norm(rep, axis=1), 0.0)
    return rep + _clip_norm(rest, budget)


def _stack(self_state: FleetMemberState, others: Iterable[FleetMemberState]
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    def finite(m: FleetMemberState) -> bool:
        return bool(np.all(np.isfinite(m.pos_ned_m)) and np.all(np.isfinite(m.vel_ned_m_s)))

    # a member whose estimate is not finite is left out (it cannot be flocked with)
    members = [self_state, *[o for o in others if o.sysid != self_state.sysid and finite(o)]]
    pos = np.array([np.asarray(m.pos_ned_m, dtype=float) for m in members])
    vel = np.array([np.asarray(m.vel_ned_m_s, dtype=float) for m in members])
    w = np.array([float(m.weight) if math.isfinite(m.weight) else 0.0 for m in members])
    return pos, vel, np.clip(w, 0.0, 1.0)


def flocking_accel(self_state: FleetMemberState, others: Iterable[FleetMemberState],
                   params: FlockingParams | FleetGoal | None = None,
                   goal: FleetGoal | FlockingParams | None = None) -> np.ndarray:
    """NED acceleration (m/s^2, norm <= FLK_AMAX) of the law for ``self_state`` given the other
    members' states (fleet frame). ``params`` and ``goal`` may be passed in either order.
    Members with a non-finite position or velocity are ignored; a non-finite own state gives 0."""
    if isinstance(params, FleetGoal) or isinstance(goal, FlockingParams):
        params, goal = goal, params  # type: ignore[assignment]
    p = params if isinstance(params, FlockingParams) else FlockingParams()
    if not (np.all(np.isfinite(self_state.pos_ned_m))
            and np.all(np.isfinite(self_state.vel_ned_m_s))):
        return np.zeros(3)  # no own estimate: no flocking command
    pos, vel, w = _stack(self_state, others)
    return flock_accel_all(pos, vel, w, p, goal, rows=[0])[0]


def flocking_velocity_setpoint(self_state: FleetMemberState, others: Iterable[FleetMemberState],
                               params: FlockingParams | None = None,
                               goal: FleetGoal | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(v_sp, a_ff) for the vehicle's position controller: v_sp = sat(v + a T_lead, v_max),
    a_ff = a (the acceleration feed-forward), NED, fleet frame."""
    p = params or FlockingParams()
    a = flocking_accel(self_state, others, p, goal)
    v = np.asarray(self_state.vel_ned_m_s, dtype=float)
    v_sp = _clip_norm((v + a * p.t_lead_s)[None], p.v_max)[0]
    return v_sp, a


# ------------------------------------------------------------------ point-mass simulator
def pairwise_distances(pos: np.ndarray) -> np.ndarray:
    """Distances between the rows of ``pos`` (i < j), flat."""
    n = len(pos)
    if n < 2:
        return np.zeros(0)
    iu = np.triu_indices(n, 1)
    return np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)[iu]


def speed_spread(vel: np.ndarray) -> float:
    """max_{i,j} ||v_i - v_j||, m/s."""
    d = pairwise_distances(vel)
    return float(d.max()) if d.size else 0.0


@dataclass
class FlockRun:
    """A point-mass run: time (T,), pos/vel (T, N, 3), weights and membership (T, N), R_eff (T,)."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    w: np.ndarray
    active: np.ndarray
    r_eff: np.ndarray
    d_min: np.ndarray = field(init=False)
    d_max: np.ndarray = field(init=False)
    spread: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        dmin, dmax, spr = [], [], []
        for k in range(len(self.t)):
            a = self.active[k]
            d = pairwise_distances(self.pos[k][a])
            dmin.append(d.min() if d.size else np.inf)
            dmax.append(d.max() if d.size else 0.0)
            spr.append(speed_spread(self.vel[k][a & (self.w[k] >= 1.0)]))
        self.d_min, self.d_max, self.spread = np.array(dmin), np.array(dmax), np.array(spr)

    def convergence_time(self, threshold: float = 0.2, after_s: float = 0.0) -> float:
        """First time (>= after_s) from which the healthy members' speed spread stays below
        ``threshold`` to the end of the run; NaN if it never settles."""
        sel = self.t >= after_s
        bad = np.nonzero(sel & (self.spread >= threshold))[0]
        if bad.size == 0:
            return float(self.t[sel][0]) if sel.any() else math.nan
        last = bad[-1]
        return float(self.t[last + 1]) if last + 1 < len(self.t) else math.nan

    def centroid_distance(self, k: int) -> np.ndarray:
        """Distance of each active member to the weighted centroid at sample k (NaN inactive)."""
        a, w = self.active[k], self.w[k] * self.active[k]
        q = (w[:, None] * self.pos[k]).sum(0) / max(w.sum(), 1e-9)
        d = np.linalg.norm(self.pos[k] - q, axis=1)
        return np.where(a, d, np.nan)


@dataclass(frozen=True, slots=True)
class FlockEvent:
    """At ``t_s`` agent ``agent``: kind "out" (out of order: w = 0, leaves, stops), "fault"
    (momentary actuator fault: w = w*, velocity held at ``vel`` until ``t_end_s``, then w = 1)."""

    t_s: float
    agent: int
    kind: str
    t_end_s: float = math.inf
    vel: tuple[float, float, float] | None = None


class PointMassFleet:
    """N double integrators x' = v, v' = a (a from the law, evaluated on every agent's state),
    fixed step, semi-implicit Euler. Seeded initial spread (jittered grid, every pair > 1.5 r0)
    and random velocities (horizontal plane, D = 0)."""

    def __init__(self, n: int, params: FlockingParams | None = None, seed: int = 0,
                 spacing_m: float | None = None, speed_m_s: float = 2.0, dt_s: float = 0.01,
                 goal: FleetGoal | None = None) -> None:
        self.p = params or FlockingParams()
        self.dt, self.goal = dt_s, goal
        rng = np.random.default_rng(seed)
        spacing = spacing_m if spacing_m is not None else 3.0 * self.p.r0_m
        side = math.ceil(math.sqrt(n))
        cells = rng.permutation(side * side)[:n]
        jitter = rng.uniform(-0.2, 0.2, (n, 2)) * spacing  # keeps pairs >= 0.6 spacing apart
        xy = np.stack([cells // side, cells % side], axis=1) * spacing + jitter
        self.pos = np.zeros((n, 3))
        self.pos[:, :2] = xy - xy.mean(axis=0)
        self.vel = np.zeros((n, 3))
        self.vel[:, :2] = rng.uniform(-speed_m_s, speed_m_s, (n, 2))
        self.w = np.ones(n)
        self.active = np.ones(n, dtype=bool)
        self.held: dict[int, np.ndarray] = {}

    def step(self) -> None:
        idx = np.nonzero(self.active)[0]
        acc = np.zeros_like(self.vel)
        if idx.size:
            acc[idx] = flock_accel_all(self.pos[idx], self.vel[idx], self.w[idx], self.p,
                                       self.goal)
        for k, v in self.held.items():
            acc[k] = 0.0
            self.vel[k] = v
        self.vel[self.active] += acc[self.active] * self.dt
        self.pos[self.active] += self.vel[self.active] * self.dt

    def run(self, t_end_s: float, events: Sequence[FlockEvent] = (), log_every: int = 5
            ) -> FlockRun:
        """Integrate to ``t_end_s`` applying ``events``; log every ``log_every`` steps."""
        ts, ps, vs, ws, acts, rs = [], [], [], [], [], []
        steps = int(round(t_end_s / self.dt))
        for k in range(steps + 1):
            t = k * self.dt
            for ev in events:
                if ev.kind == "out" and abs(t - ev.t_s) < self.dt / 2:
                    self.w[ev.agent], self.active[ev.agent] = 0.0, False
                    self.vel[ev.agent] = 0.0
                elif ev.kind == "fault" and abs(t - ev.t_s) < self.dt / 2:
                    self.w[ev.agent] = self.p.w_star
                    v = self.vel[ev.agent] if ev.vel is None else np.asarray(ev.vel, float)
                    self.held[ev.agent] = np.array(v, dtype=float)
                elif ev.kind == "fault" and abs(t - ev.t_end_s) < self.dt / 2:
                    self.w[ev.agent] = 1.0
                    self.held.pop(ev.agent, None)
            if k % log_every == 0:
                ts.append(t)
                ps.append(self.pos.copy())
                vs.append(self.vel.copy())
                ws.append(self.w.copy())
                acts.append(self.active.copy())
                rs.append(effective_radius(self.w[self.active], self.p))
            if k < steps:
                self.step()
        return FlockRun(np.array(ts), np.array(ps), np.array(vs), np.array(ws), np.array(acts),
                        np.array(rs))
