"""Actuator reliability and the reliability-aware mixer weights (the reliability-aware allocation of
Theilliol, Zhang, Chamseddine et al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed").

Model, per actuator i (rotor), over its *service time* t (time armed, motors spinning):

    u_i(tau)    = T_i / T_max                 normalised load: allocated rotor thrust over the
                                              rotor's rated maximum (duty_max at a full pack)
    lambda_i(t) = lambda0_i (1 + beta_i mean(u_i^2)),   mean(u_i^2) = (1/t) int_0^t u_i^2 dtau
    x_i(t)      = int_0^t lambda0_i (1 + beta_i u_i^2) dtau = lambda_i(t) t     (exposure)
    R_i(t)      = exp(-x_i(t))

(the running-mean rate of the notes times t is exactly the integral of the instantaneous rate, so
R_i = exp(-int lambda) holds with either reading). ``int u^2`` is accumulated incrementally, one
multiply-add per sample. Over [t, T] the present rate is extrapolated (the notes:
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
* 1, heuristic (the notes): w_i = lambda_i / lambda_max (grows with lambda_i, -> 1 at the largest
  rate), floored at ``CA_REL_W_MIN``: the least reliable actuators carry less.
* 2, optimal (the notes "choose W_u to maximise R_g(t_m)"), in two stages at a low rate (the
  ``reliability_opt`` task, never per tick):

  1. :func:`optimal_loads`: the loads u* = argmin ln Q_g(T_h; u) s.t.
     B_eff diag(T_max) u = v_mean, u_idle <= u <= ``CA_REL_U_MAX``, v_mean the mean virtual
     demand [Mx, My, Mz, T] of the last period, with the exposure at the horizon
     T_h = max(``CA_REL_HORIZON``, t): x_i = lambda0_i (T_h + beta_i (int_0^t u_i^2 +
     u_i^2 (T_h - t))). SLSQP from several starts (not convex: inside a parallel pair the
     optimum can be a corner). u* becomes weights through the KKT condition of
     min ||W_u u||^2 s.t. B_eff u = v (W_u^2 u = B_eff^T mu): w_i^2 = B_eff[T, i] / (u*_i T_max)
     with mu = (0, 0, 0, 1) makes u* the allocator's solution at v_mean (tested).
  2. :func:`optimal_weights`: the notes's explicit form over W_u itself, u = P(W) v =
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
  (coaxial) pair the optimum can load the *weaker* motor more (the lecture notes' check), because
  the pair fails only if both fail and loading an already likely-to-fail motor costs the pair
  little: d ln Q_i / dx_i = 1 / (e^x_i - 1), so per unit of exposure the motor with the larger
  x_i = lambda_i T is the cheaper one to load, which outweighs its larger lambda0_i once
  lambda T is of order 1 (Qball-like rates 1e-3 / 3e-3 /s over 300 s). With small lambda T
  (lambda ~ 1e-5 /s, T of hours or less) ln(1 - R(u)) is convex in u and an even split inside
  a pair with equal rates is optimal; the load then moves between the arms (the X8's one
  force-free "saddle" direction: one diagonal up, the other down), as the heuristic does too,
  and the optimum differs from it only in who takes the yaw balance (~3e-5 of R_g at 40,000 s
  with the shipped rates; tests/flight/test_reliability.py's closed-loop tests, docs/ARCHITECTURE.md).

Weight changes are blended in with time constant ``CA_REL_W_TAU`` (no step in the rotor
thrusts). The :class:`ReliabilityReport` is published at the task rate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ftcstack.config import AirframeConfig
from ftcstack.health.reliability_diagram import (FAILED_EFFECTIVENESS, THRUST_ROW, Diagram,
                                                 exposure, heuristic_weights,
                                                 unit_unreliability, weights_for_loads)
from ftcstack.health.reliability_opt import (LoadPlan, WeightPlan, optimal_loads,
                                             optimal_weights)
from ftcstack.params import ParamStage
from ftcstack.topics import ReliabilityReport

__all__ = ["FAILED_EFFECTIVENESS", "THRUST_ROW", "Diagram", "LoadPlan", "ReliabilityMonitor",
           "ReliabilitySettings", "WeightPlan", "exposure", "heuristic_weights",
           "optimal_loads", "optimal_weights", "unit_unreliability", "weights_for_loads"]


@dataclass(frozen=True, slots=True)
class ReliabilitySettings:
    mode: int              # CA_REL_MODE: 0 unweighted, 1 heuristic, 2 optimal
    horizon_s: float       # CA_REL_HORIZON
    w_min: float           # CA_REL_W_MIN
    w_tau_s: float         # CA_REL_W_TAU
    u_max: float           # CA_REL_U_MAX


# --------------------------------------------------------------------------- the stage


class ReliabilityMonitor(ParamStage):
    """The ``reliability`` stage: accumulates the loads, publishes the ReliabilityReport and
    keeps the mixer weights (see the module docstring).

    ``step`` runs at ``rate_hz`` (cheap: a few numpy operations and two tree evaluations);
    ``optimise`` at a low rate (mode 2 only; one SLSQP solve set).
    """

    PARAMS: ClassVar[tuple[str, ...]] = ("CA_REL_MODE", "CA_REL_HORIZON", "CA_REL_W_MIN",
                                         "CA_REL_W_TAU", "CA_REL_U_MAX")

    def __init__(self, lambda0_per_s: np.ndarray, beta: np.ndarray, diagram: Diagram,
                 b_nominal: np.ndarray, thrust_max_n: np.ndarray, thrust_idle_n: np.ndarray,
                 params: Mapping[str, float], rate_hz: float,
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
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = ReliabilitySettings(
            int(params["CA_REL_MODE"]), float(params["CA_REL_HORIZON"]),
            float(params["CA_REL_W_MIN"]), float(params["CA_REL_W_TAU"]),
            float(params["CA_REL_U_MAX"]))

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params: Mapping[str, float],
                      b_nominal: np.ndarray,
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
        horizon = max(self.settings.horizon_s, self.service_s)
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
        mode = self.settings.mode
        if mode == 1:
            self._target = heuristic_weights(lam, self.settings.w_min)
        elif mode == 2:
            # until the first plan (no prior demand, or the mode switched on in flight) the
            # heuristic's weights, never the unweighted mixer's
            self._target = (self._optimal_target if self._optimal_target is not None
                            else heuristic_weights(lam, self.settings.w_min))
        else:
            self._target = np.ones(self.n)
        w = self.weights
        diff = self._target - w
        if not diff.any():
            return
        tau = self.settings.w_tau_s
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
        if self.settings.mode != 2:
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
        hi = np.full(self.n, self.settings.u_max)
        horizon = self.settings.horizon_s
        warm = (self._optimal_target is not None and self._plan_alive is not None
                and np.array_equal(alive, self._plan_alive))
        if warm:
            # anytime refinement: a few SLSQP iterations from the weights in use and from the
            # heuristic's, on this period's demand statistics (~2 x 2 ms)
            starts = [self._optimal_target,
                      heuristic_weights(self.failure_rates(), self.settings.w_min)]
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
            starts = [heuristic_weights(self.failure_rates(), self.settings.w_min)]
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
