"""Reliability-aware mixer (the reliability-aware allocation of Theilliol, Zhang, Chamseddine
et al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed").

Unit level: the lecture notes' parallel-pair check (0.623 / 0.579 / 0.704), where the optimiser
puts the load in a parallel pair and in series, the block-diagram grammar and R_g against the
notes' closed forms, the incremental load integral against the analytic exposure, the weights
that make the allocator reproduce the planned loads, mode 2 weighted from the start, a plan never worse than
the weights it was offered. Closed loop (hover + 9 squares, ~300 s, lockstep, seeded; ~35 s of
wall time per flight): (a) the shipped rates, R_g at 40,000 s (the seed's horizon), X8 in each
mode and the X4, on the nominal plant: optimal > heuristic > unweighted, X4 < X8 unweighted <
X8 optimal, where the load moved; (b) Qball-like rates (1e-3 / 3e-3 /s inside every coaxial
pair), R_g over the 300 s flight, on the perturbed plant: optimal > unweighted > heuristic, the
optimum loading the weaker motor of each pair. Flight quality unchanged in both.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ftcstack.allocation import ControlAllocator, MultirotorMotorOutput
from ftcstack.config import ConfigError, ReliabilityBlock, airframe_path, load_airframe
from ftcstack.health.reliability import (Diagram, ReliabilityMonitor, exposure, heuristic_weights,
                                         optimal_loads, unit_unreliability, weights_for_loads)
from ftcstack.harness.metrics import square_flight_metrics
from ftcstack.params import ParamStore
from ftcstack.harness.sitl import ScriptedPilot, SitlVehicle, square_mission
from vehicles.base import WorldConfig

PAIR = ReliabilityBlock("parallel", blocks=(ReliabilityBlock("motor", motor=1),
                                            ReliabilityBlock("motor", motor=2)))
LAM_PAIR = np.array([1e-3, 3e-3])     # reliable, weaker (the lecture notes' check)
BETA_PAIR = np.ones(2)


def _qball_x8():
    """The X8 with Qball-like rates: 1e-3 and 3e-3 /s inside every coaxial pair (motor i+4
    under motor i, the weaker one alternating top/bottom), beta = 1 (the lecture notes' check)."""
    af = load_airframe("octo_x8_coax")
    lam = [1e-3, 3e-3, 1e-3, 3e-3, 3e-3, 1e-3, 3e-3, 1e-3]
    return dataclasses.replace(af, rotors=tuple(dataclasses.replace(r, lambda0_per_s=x, beta=1.0)
                                                for r, x in zip(af.rotors, lam)))


def _r_g(diagram: Diagram, lam0: np.ndarray, beta: np.ndarray, t_s: float,
         loads: np.ndarray) -> float:
    """R_g(t) for constant normalised loads."""
    x = exposure(lam0, beta, t_s, np.asarray(loads, float) ** 2 * t_s)
    return 1.0 - diagram.unreliability(unit_unreliability(x).tolist())


# --------------------------------------------------------------------------- the model

def test_reference_pair_check_and_where_the_optimum_loads() -> None:
    """The lecture notes' check: lambda = 1e-3, 3e-3 /s, beta = 1, t = 300 s, pair load 2 (1 + 1 = even split)."""
    d = Diagram(PAIR, 2)
    even = _r_g(d, LAM_PAIR, BETA_PAIR, 300.0, [1.0, 1.0])
    on_reliable = _r_g(d, LAM_PAIR, BETA_PAIR, 300.0, [1.5, 0.5])
    on_weaker = _r_g(d, LAM_PAIR, BETA_PAIR, 300.0, [0.5, 1.5])
    assert round(even, 3) == 0.623
    assert round(on_reliable, 3) == 0.579
    assert round(on_weaker, 3) == 0.704
    # the optimiser, free to split the pair's load of 2 in [0, 2] each
    plan = optimal_loads(d, LAM_PAIR, BETA_PAIR, 0.0, np.zeros(2), 300.0, np.ones((1, 2)),
                         np.array([2.0]), np.zeros(2), np.full(2, 2.0))
    assert plan.success, plan.message
    r_opt = 1.0 - math.exp(plan.log_unreliability)
    print("pair optimum loads (reliable, weaker):", plan.loads.round(4), "R_g", round(r_opt, 4))
    assert plan.loads[1] > 1.9 and plan.loads[0] < 0.1     # nearly all on the *weaker* motor
    assert r_opt > on_weaker > even > on_reliable
    assert abs(r_opt - _r_g(d, LAM_PAIR, BETA_PAIR, 300.0, plan.loads)) < 1e-12
    # bounded to the check's 75 % split, the optimum is exactly the check's best case
    plan = optimal_loads(d, LAM_PAIR, BETA_PAIR, 0.0, np.zeros(2), 300.0, np.ones((1, 2)),
                         np.array([2.0]), np.full(2, 0.5), np.full(2, 1.5))
    np.testing.assert_allclose(plan.loads, [0.5, 1.5], atol=1e-6)


def test_series_loads_the_reliable_actuator_and_small_rates_split_evenly() -> None:
    series = Diagram(ReliabilityBlock.all_series(2), 2)
    plan = optimal_loads(series, LAM_PAIR, BETA_PAIR, 0.0, np.zeros(2), 300.0, np.ones((1, 2)),
                         np.array([2.0]), np.zeros(2), np.full(2, 2.0))
    # min sum lambda_i u_i^2 s.t. u_1 + u_2 = 2: u proportional to 1 / lambda -> (1.5, 0.5)
    np.testing.assert_allclose(plan.loads, [1.5, 0.5], atol=1e-4)
    assert (_r_g(series, LAM_PAIR, BETA_PAIR, 300.0, plan.loads)
            > _r_g(series, LAM_PAIR, BETA_PAIR, 300.0, [1.0, 1.0]))
    # parallel pair with small lambda t: ln(1 - R(u)) is convex and the optimum tends to the
    # even split whatever the ratio of the rates, the shift to the weaker motor shrinking with
    # lambda t (R_g differences ~1e-8 here: resolved because the optimiser works on ln Q_g)
    pair = Diagram(PAIR, 2)
    shifts = []
    for scale in (1e-2, 1e-3):
        plan = optimal_loads(pair, LAM_PAIR * scale, BETA_PAIR, 0.0, np.zeros(2), 300.0,
                             np.ones((1, 2)), np.array([1.0]), np.zeros(2), np.ones(2))
        shifts.append(plan.loads[1] - 0.5)
    assert 0.0 < shifts[0] < 2e-3 and 0.0 < shifts[1] < 0.2 * shifts[0], shifts


def test_shipped_diagrams_and_closed_forms() -> None:
    rng = np.random.default_rng(4)
    x8 = load_airframe("octo_x8_coax")
    assert str(x8.reliability_diagram) == ("{series: [{parallel: [1, 5]}, {parallel: [2, 6]}, "
                                           "{parallel: [3, 7]}, {parallel: [4, 8]}]}")
    r = rng.uniform(0.2, 0.99, 8)
    closed = np.prod([1.0 - (1.0 - r[i]) * (1.0 - r[i + 4]) for i in range(4)])   # the notes
    assert abs(Diagram(x8.reliability_diagram, 8).reliability(r) - closed) < 1e-13
    for name, n in (("quad_x4", 4), ("hexa_x6", 6)):
        af = load_airframe(name)
        assert af.reliability is not None and af.reliability_diagram.kind == "series"
        r = rng.uniform(0.2, 0.99, n)
        assert abs(Diagram(af.reliability_diagram, n).reliability(r) - np.prod(r)) < 1e-13
    # tiny unreliabilities are resolved (1 - R_g would lose them): parallel Q = Q_1 Q_2
    d = Diagram(x8.reliability_diagram, 8)
    q = np.full(8, 1e-9)
    assert abs(d.unreliability(q.tolist()) / (4e-18) - 1.0) < 1e-9


def test_gradient_matches_finite_differences() -> None:
    d = Diagram(load_airframe("octo_x8_coax").reliability_diagram, 8)
    q = np.random.default_rng(1).uniform(0.05, 0.6, 8)
    qg, g = d.unreliability_grad(q.tolist())
    assert abs(qg - d.unreliability(q.tolist())) < 1e-15
    h = 1e-7
    fd = [(d.unreliability((q + h * e).tolist()) - d.unreliability((q - h * e).tolist())) / (2 * h)
          for e in np.eye(8)]
    np.testing.assert_allclose(g, fd, rtol=1e-6)


@pytest.mark.parametrize("diagram, message", [
    ({"series": [1, 2, 3, 9]}, "motor 9 does not exist"),
    ({"series": [1, 2, 3, 3]}, "motor 3 appears more than once"),
    ({"series": [1, 2, 3]}, "motor(s) 4 missing"),
    ({"serial": [1, 2, 3, 4]}, "expected a motor number, {series: [...]} or {parallel: [...]}"),
    ({"series": [1, 2, {"parallel": []}, 3, 4]}, "expected a non-empty list"),
    ({"series": [1, 2, "three", 4]}, "got 'three'"),
    ({"series": [1, 2, 0, 4]}, "expected a motor number >= 1"),
])
def test_diagram_errors_are_one_line(tmp_path: Path, diagram: dict, message: str) -> None:
    data = yaml.safe_load(airframe_path("quad_x4").read_text())
    data["reliability"] = diagram
    p = tmp_path / "quad_bad.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_airframe(p)
    text = str(err.value)
    print(text)
    assert "\n" not in text and str(p) in text and "reliability" in text and message in text


def test_omitted_diagram_is_all_series(tmp_path: Path) -> None:
    data = yaml.safe_load(airframe_path("octo_x8_coax").read_text())
    del data["reliability"]
    p = tmp_path / "x8_no_rbd.yaml"
    p.write_text(yaml.safe_dump(data))
    af = load_airframe(p)
    assert af.reliability is None
    assert af.reliability_diagram == ReliabilityBlock.all_series(8)


# --------------------------------------------------------------------------- the stage

def _monitor(name: str, params: ParamStore, rate_hz: float = 50.0):
    af = load_airframe(name)
    alloc = ControlAllocator.from_airframe(af)
    out = MultirotorMotorOutput.from_airframe(af)
    return af, alloc, out, ReliabilityMonitor.from_airframe(af, params, alloc.b_nominal, out,
                                                            rate_hz)


def test_incremental_load_integral_matches_the_analytic_exposure() -> None:
    params = ParamStore()
    params.set("CA_REL_HORIZON", 40000.0)
    af, _, _, mon = _monitor("octo_x8_coax", params)
    lam0 = np.array([r.lambda0_per_s for r in af.rotors])
    beta = np.array([r.beta for r in af.rotors])
    loads = np.linspace(0.2, 0.7, 8)
    effort = loads * mon.thrust_max_n
    ones = np.ones(8)
    mon.step(0, None, False, None, ones)              # disarmed: no service time
    assert mon.service_s == 0.0
    for k in range(3000):                             # 60 s at 50 Hz, alternating loads
        mon.step(k * 20_000, effort * (0.9 if k % 2 else 1.1), True, None, ones)
    rep = mon.report
    u2 = loads ** 2 * 0.5 * (0.81 + 1.21)
    lam = lam0 * (1.0 + beta * u2)
    np.testing.assert_allclose(rep.failure_rate_per_s, lam, rtol=1e-12)
    np.testing.assert_allclose(rep.reliability, np.exp(-lam * 60.0), rtol=1e-12)
    r_h = np.exp(-lam * 40000.0)
    closed = np.prod([1.0 - (1.0 - r_h[i]) * (1.0 - r_h[i + 4]) for i in range(4)])
    assert rep.horizon_s == 40000.0 and abs(rep.horizon_reliability - closed) < 1e-12
    # a motor the FDD has dropped: R_i = 0; the X8 survives on the pair partner
    e = ones.copy()
    e[0] = 0.0
    rep = mon.step(3000 * 20_000, effort, True, None, e)
    assert rep.reliability[0] == 0.0 and 0.0 < rep.system_reliability < 1.0
    assert rep.horizon_reliability < closed
    _, _, _, quad = _monitor("quad_x4", ParamStore())
    rep = quad.step(0, np.full(4, 3.0), True, None, np.array([1.0, 0.0, 1.0, 1.0]))
    assert rep.system_reliability == 0.0


def test_heuristic_weights() -> None:
    lam = np.array([1e-5, 5e-6, 1e-6, 0.0])
    w = heuristic_weights(lam, 0.05)
    np.testing.assert_allclose(w, [1.0, 0.5, 0.1, 0.05])
    np.testing.assert_allclose(heuristic_weights(np.zeros(3), 0.05), np.ones(3))


def test_optimal_weights_make_the_allocator_produce_the_plan() -> None:
    """mode 2 on the X8 at hover: the planned loads, turned into W_u, are what the allocator
    gives at the planned demand; the plan beats the unweighted and heuristic allocations."""
    params = ParamStore()
    params.set("CA_REL_MODE", 2)
    params.set("CA_REL_HORIZON", 40000.0)
    af, alloc, out, mon = _monitor("octo_x8_coax", params)
    v = np.array([0.0, 0.0, 0.0, af.mass_kg * 9.80665])
    ones = np.ones(8)
    mon.step(0, None, True, v, ones)
    refined = mon.optimise(0, ones, 5.0)
    plan = mon.last_plan                       # stage 1: the loads for the mean demand
    assert plan is not None and plan.success, plan
    assert refined is not None and refined.success, refined
    u_min, u_max = out.thrust_bounds(af.battery.cells * af.battery.cell_v_full)
    w = weights_for_loads(plan.loads * mon.thrust_max_n, alloc.b_nominal, ones > 0)
    sp, status = alloc.step(0, v, u_min, u_max, None, w)
    np.testing.assert_allclose(sp.effort / mon.thrust_max_n, plan.loads, atol=1e-6)
    np.testing.assert_allclose(status.achieved, v, atol=1e-6)
    d = mon.diagram
    lam0, beta = mon.lambda0, mon.beta

    def rgh(weights: np.ndarray) -> float:
        u = alloc.step(0, v, u_min, u_max, None, weights)[0].effort / mon.thrust_max_n
        return _r_g(d, lam0, beta, 40000.0, u)

    r_unw, r_heur, r_opt = rgh(ones), rgh(heuristic_weights(lam0, 0.05)), rgh(w)
    r_ref = rgh(refined.weights)               # stage 2 (no demand spread here: same optimum)
    print(f"hover plan at 40,000 s: unweighted {r_unw:.5f} heuristic {r_heur:.5f} "
          f"optimal {r_opt:.5f} refined {r_ref:.5f}; loads {plan.loads.round(3)}")
    assert r_opt > r_heur and r_opt > r_unw
    assert abs(r_ref - r_opt) < 1e-6
    # mode 0 / 1 do not plan
    params.set("CA_REL_MODE", 1)
    assert mon.optimise(0, ones, 5.0) is None


def test_qball_like_rates_optimum_loads_the_weaker_motor_of_each_pair() -> None:
    """X8 at hover with rates of order 1e-3 that differ inside each coaxial pair (1e-3 and
    3e-3 /s, beta = 1, as the notes' check), horizon 300 s: the plan puts more load on the *weaker*
    motor of every pair (the model, not the heuristic), and the heuristic, which loads the
    reliable motors, is worse than no weighting at all."""
    af = _qball_x8()
    lam = [r.lambda0_per_s for r in af.rotors]
    params = ParamStore()
    params.set("CA_REL_MODE", 2)
    params.set("CA_REL_HORIZON", 300.0)
    alloc = ControlAllocator.from_airframe(af)
    out = MultirotorMotorOutput.from_airframe(af)
    mon = ReliabilityMonitor.from_airframe(af, params, alloc.b_nominal, out, 50.0)
    v = np.array([0.0, 0.0, 0.0, af.mass_kg * 9.80665])
    ones = np.ones(8)
    mon.step(0, None, True, v, ones)
    refined = mon.optimise(0, ones, 5.0)
    assert refined.success
    u_min, u_max = out.thrust_bounds(af.battery.cells * af.battery.cell_v_full)

    def loads_and_rg(weights: np.ndarray) -> tuple[np.ndarray, float]:
        u = alloc.step(0, v, u_min, u_max, None, weights)[0].effort / mon.thrust_max_n
        return u, _r_g(mon.diagram, mon.lambda0, mon.beta, 300.0, u)

    u_opt, r_opt = loads_and_rg(refined.weights)
    u_heur, r_heur = loads_and_rg(heuristic_weights(mon.lambda0, 0.05))
    _, r_unw = loads_and_rg(ones)
    print(f"Qball-like rates, R_g(300 s): unweighted {r_unw:.4f} heuristic {r_heur:.4f} "
          f"optimal {r_opt:.4f}; optimal loads {u_opt.round(3)} heuristic {u_heur.round(3)}")
    lam = np.array(lam)
    for i in range(4):
        weak, strong = (i, i + 4) if lam[i] > lam[i + 4] else (i + 4, i)
        assert u_opt[weak] > u_opt[strong] + 0.05, (i, u_opt)
        assert u_heur[weak] < u_heur[strong], (i, u_heur)
    assert r_opt > r_unw > r_heur


def test_optimiser_respects_a_dropped_motor() -> None:
    params = ParamStore()
    params.set("CA_REL_MODE", 2)
    params.set("CA_REL_HORIZON", 40000.0)
    af, alloc, out, mon = _monitor("octo_x8_coax", params)
    e = np.ones(8)
    e[4] = 0.0                                         # motor 5 dead
    v = np.array([0.0, 0.0, 0.0, af.mass_kg * 9.80665])
    mon.step(0, None, True, v, e)
    refined = mon.optimise(0, e, 5.0)
    plan = mon.last_plan
    assert plan.success and plan.loads[4] == 0.0 and refined.success
    assert refined.mean_loads[4] == 0.0
    a = alloc.b_nominal * e * mon.thrust_max_n
    np.testing.assert_allclose(a @ plan.loads, v, atol=1e-6)


def test_mode2_is_weighted_before_the_first_flight_period() -> None:
    """The closed-loop loss of the optimal mode to the heuristic was its first seconds: it
    flew unweighted until the first planning period had measured a demand (takeoff, the
    largest thrust of the flight). Now the first plan is made for the hover demand m g before
    any flight, and until a plan exists mode 2 uses the heuristic's weights."""
    params = ParamStore()
    params.set("CA_REL_MODE", 2)
    params.set("CA_REL_HORIZON", 40000.0)
    af, alloc, out, mon = _monitor("octo_x8_coax", params)
    ones = np.ones(8)
    hover = np.array([0.0, 0.0, 0.0, af.mass_kg * 9.80665])
    np.testing.assert_allclose(mon.prior_demand, hover)
    plan = mon.optimise(0, ones, 5.0)                 # no demand measured yet
    assert plan is not None and plan.success, plan
    np.testing.assert_allclose(alloc.b_nominal @ (plan.mean_loads * mon.thrust_max_n), hover,
                               atol=1e-6)
    for k in range(500):                      # 10 s on the ground, disarmed (CA_REL_W_TAU 1 s)
        mon.step(k * 20_000, None, False, None, ones)
    np.testing.assert_allclose(mon.weights, plan.weights, rtol=1e-3)
    # without a prior: the heuristic's weights until the first plan, not W_u = I
    bare = ReliabilityMonitor(mon.lambda0, mon.beta, mon.diagram, alloc.b_nominal,
                              mon.thrust_max_n, mon.thrust_idle_n, params, 50.0)
    assert bare.prior_demand is None and bare.optimise(0, ones, 5.0) is None
    for k in range(500):
        bare.step(k * 20_000, None, True, None, ones)
    heur = heuristic_weights(bare.failure_rates(), params["CA_REL_W_MIN"])
    np.testing.assert_allclose(bare.weights / bare.weights.max(), heur / heur.max(), rtol=1e-3)


def test_weight_plan_is_never_worse_than_what_it_was_offered() -> None:
    """Stage 2 keeps the best of its SLSQP results, its starts and the offered candidates: a
    truncated run (1 iteration) from a poor start cannot return something worse than the
    heuristic's or the unweighted mixer's weights on the same demand statistics."""
    af = _qball_x8()
    alloc = ControlAllocator.from_airframe(af)
    out = MultirotorMotorOutput.from_airframe(af)
    mon = ReliabilityMonitor.from_airframe(af, ParamStore(), alloc.b_nominal, out, 50.0)
    rng = np.random.default_rng(3)
    vs = np.array([0.0, 0.0, 0.0, af.mass_kg * 9.80665]) + rng.normal(0, [0.3, 0.3, 0.05, 2.0],
                                                                       (500, 4))
    v_mean, v_second = vs.mean(0), vs.T @ vs / len(vs)
    lo, hi = mon.thrust_idle_n / mon.thrust_max_n, np.full(8, 0.8)
    alive = np.ones(8, dtype=bool)
    ones, heur = np.ones(8), heuristic_weights(mon.lambda0, 0.05)

    def plan(starts, candidates=(), max_iter=40):
        from ftcstack.health.reliability import optimal_weights
        return optimal_weights(mon.diagram, mon.lambda0, mon.beta, 0.0, np.zeros(8), 300.0,
                               alloc.b_nominal, mon.thrust_max_n, v_mean, v_second, lo, hi,
                               alive, starts, max_iter=max_iter, candidates=candidates)

    f_unw, f_heur = plan([], [ones]).log_unreliability, plan([], [heur]).log_unreliability
    poor = np.array([0.69, 0.75, 1.07, 1.53, 0.82, 1.55, 2.69, 2.99])  # feasible, far off
    f_poor = plan([], [poor]).log_unreliability
    assert math.isfinite(f_poor)                       # a feasible start
    truncated = plan([poor], [ones, heur], max_iter=1)
    assert truncated.success
    assert truncated.log_unreliability <= min(f_unw, f_heur, f_poor) + 1e-12
    full = plan([poor, heur], [ones])
    print(f"ln Q_g: unweighted {f_unw:.5f} heuristic {f_heur:.5f} poor start {f_poor:.5f} "
          f"1 iteration {truncated.log_unreliability:.5f} optimum {full.log_unreliability:.5f}")
    assert full.log_unreliability < f_unw - 1e-3 and f_unw < f_heur   # the model's Qball point


# --------------------------------------------------------------------------- closed loop

HORIZON_S = 40_000.0   # the seed's evaluation horizon: with lambda ~ 1e-5 /s differences show
QBALL_HORIZON_S = 300.0  # Qball-like rates ~1e-3 /s: R_g over the flight itself
N_SQUARES = 9          # hover 60 s + 9 squares of 10 m at 2 m/s + land: ~300 s


@dataclasses.dataclass
class Flight:
    sim: SitlVehicle
    pilot: ScriptedPilot
    metrics: object
    report: object                 # the last ReliabilityReport
    rms_load: np.ndarray           # per-motor sqrt(mean u_i^2) over the service time
    hover_thrust_n: float          # mean thrust demand over the post-takeoff hold


def _fly_300s(af, mode: int, horizon_s: float, exact_plant: bool, seed: int = 5) -> Flight:
    params = ParamStore()
    params.set("CA_REL_MODE", mode)
    params.set("CA_REL_HORIZON", horizon_s)
    sim = SitlVehicle(af, WorldConfig(seed=seed, exact_plant=exact_plant), params=params)
    pilot = ScriptedPilot(10.0, square_mission(10.0, 10.0, 2.0) * N_SQUARES, hold_s=60.0)
    hold = [0.0, 0]

    def on_tick(s: SitlVehicle) -> None:
        pilot(s)
        vc = s.autopilot.virtual_cmd
        if pilot.phase == "hold" and vc is not None:
            hold[0] += float(vc.v[3])
            hold[1] += 1

    result = sim.run(pilot.done, 400.0, on_tick=on_tick)
    corners = [(m.pos_ned_m[0], m.pos_ned_m[1]) for m in pilot.mission]
    metrics = square_flight_metrics(sim.log.as_dict(), 10.0, corners, pilot.hold_window_s,
                                    result.touchdown_speed_m_s)
    rel = sim.autopilot.reliability
    return Flight(sim, pilot, metrics, rel.report, np.sqrt(rel.int_u2_s / rel.service_s),
                  hold[0] / max(hold[1], 1))


def _shipped_flights() -> dict:
    """The shipped YAML rates, R_g at 40,000 s, on the *nominal* plant: the optimum's margin
    over the heuristic is ~3e-5 there, less than what the seeded plant's unknown k_T spread
    (+-5 % per motor) moves by changing the thrust the vehicle must command when the load
    moves between motors (measured on seed 5: +0.04 % hover thrust, -3e-5 R_g); the nominal
    plant makes the comparison one of the allocations alone (its demand is asserted equal)."""
    x8, x4 = load_airframe("octo_x8_coax"), load_airframe("quad_x4")
    runs = {m: _fly_300s(x8, m, HORIZON_S, True) for m in (0, 1, 2)}
    runs["x4"] = _fly_300s(x4, 0, HORIZON_S, True)
    return runs


def _qball_flights() -> dict:
    """Qball-like rates (1e-3 and 3e-3 /s inside every coaxial pair, beta 1), R_g over the
    300 s flight, on the seeded perturbed plant."""
    af = _qball_x8()
    return {m: _fly_300s(af, m, QBALL_HORIZON_S, False) for m in (0, 1, 2)}


def _load_table(title: str, rows: list[tuple[str, float, np.ndarray]]) -> None:
    print(f"\n{title}\nmixer        R_g        ||u_i|| motors 1..8 (RMS thrust / rated max)")
    for label, r, rms in rows:
        print(f"{label:12s} {r:.6f}  {' '.join(f'{x:.3f}' for x in rms)}")


def _check_flown(f: Flight) -> None:
    assert f.pilot.phase == "done" and not f.pilot.failure, f.pilot.failure
    assert 280.0 < f.sim.autopilot.reliability.service_s < 340.0


def _check_flight_quality_unchanged(flights: dict) -> None:
    """The weights only choose among the solutions of B u = v: the weighted flights fly as the
    unweighted one (hold, tracking, attitude, touchdown)."""
    base = flights[0].metrics
    for mode in (1, 2):
        m = flights[mode].metrics
        print(mode, m.as_dict())
        assert m.hold_alt_max_err_m < max(0.2, base.hold_alt_max_err_m + 0.05)
        assert m.cross_track_rms_truth_m < base.cross_track_rms_truth_m + 0.1
        assert m.cross_track_rms_est_m < base.cross_track_rms_est_m + 0.1
        assert m.est_att_rms_deg < base.est_att_rms_deg + 0.2
        assert 0.0 < m.touchdown_speed_m_s < 0.5
        assert m.landed_and_disarmed


@pytest.mark.slow
def test_closed_loop_shipped_rates_ordering_and_where_the_load_moved() -> None:
    shipped_flights = _shipped_flights()            # 4 flights of 300 s
    for f in shipped_flights.values():
        _check_flown(f)
    _check_flight_quality_unchanged(shipped_flights)
    r = {k: f.report.horizon_reliability for k, f in shipped_flights.items()}
    loads = {k: f.rms_load for k, f in shipped_flights.items()}
    _load_table(f"shipped rates, nominal plant, R_g({HORIZON_S:.0f} s)",
                [(lab, r[k], loads[k]) for k, lab in ((0, "unweighted"), (1, "heuristic"),
                                                     (2, "optimal"), ("x4", "X4"))])
    print("optimal - heuristic per motor:", (loads[2] - loads[1]).round(3),
          f"R_g optimal - heuristic {r[2] - r[1]:.2e}")
    # the demand does not depend on the mixer here: the R_g differences are the allocations'
    hover = [shipped_flights[m].hover_thrust_n for m in (0, 1, 2)]
    assert np.ptp(hover) < 1e-4 * np.mean(hover), hover
    unw, heur, opt = r[0], r[1], r[2]
    assert opt > heur > unw + 1e-3          # measured 0.821628 > 0.821594 > 0.816
    assert r["x4"] < unw < opt              # X4 (all in series) < X8 unweighted < X8 optimal
    # unweighted: every top rotor alike, every bottom rotor alike (the bottom, in the upper
    # rotor's wake, gets less effort from the least-norm solution)
    top, bottom = loads[0][:4], loads[0][4:]
    assert np.ptp(top) < 0.05 * top.mean() and np.ptp(bottom) < 0.05 * bottom.mean()
    assert bottom.mean() < top.mean()
    # both weighted mixers move load off the diagonal of the least reliable arms (pairs 1-5,
    # 2-6: 1e-5, 0.5e-5 /s) to the other diagonal (3-7, 4-8: 0.1e-5, 0.5e-5 /s): arms on one
    # diagonal must carry equal thrust (roll/pitch), so the load can only move between them
    for mode in (1, 2):
        u = loads[mode]
        assert max(u[[0, 1, 4, 5]]) < min(u[[2, 3, 6, 7]]), (mode, u)
    # where the optimum differs from the heuristic (whose weights are equal inside a pair):
    # the most reliable pair 3-7 (its Q_3-7 ~ 1e-3 hardly counts in the series) absorbs the
    # yaw balance of the loaded diagonal on its ccw lower rotor 7, so that pair 4-8, which
    # counts, splits its load closer to its least-exposure split (u_8 ~ 0.8 u_4, the wake)
    h, o = loads[1], loads[2]
    assert o[6] - o[2] > h[6] - h[2] + 0.03, (h, o)
    assert o[3] - o[7] > h[3] - h[7] + 0.03, (h, o)


@pytest.mark.slow
def test_closed_loop_qball_rates_optimum_beats_both() -> None:
    qball_flights = _qball_flights()                # 3 flights of 300 s
    for f in qball_flights.values():
        _check_flown(f)
    _check_flight_quality_unchanged(qball_flights)
    r = {m: f.report.horizon_reliability for m, f in qball_flights.items()}
    loads = {m: f.rms_load for m, f in qball_flights.items()}
    _load_table(f"Qball-like rates, perturbed plant (seed 5), R_g({QBALL_HORIZON_S:.0f} s)",
                [(lab, r[m], loads[m]) for m, lab in ((0, "unweighted"), (1, "heuristic"),
                                                     (2, "optimal"))])
    unw, heur, opt = r[0], r[1], r[2]
    # measured: optimal 0.4524 > unweighted 0.4496 > heuristic 0.4138
    assert opt > unw + 1e-3 and unw > heur + 1e-2
    lam = np.array([x.lambda0_per_s for x in _qball_x8().rotors])
    for i in range(4):
        weak, strong = (i, i + 4) if lam[i] > lam[i + 4] else (i + 4, i)
        # the model loads the weaker motor of the pair (cheaper in ln Q_pair per unit of
        # exposure: d ln Q_i / dx_i = 1 / (e^x_i - 1)), the heuristic the reliable one
        assert loads[2][weak] > loads[2][strong] + 0.05, (i, loads[2])
        assert loads[1][weak] < loads[1][strong] - 0.05, (i, loads[1])


def test_weight_optimiser_gradients(monkeypatch) -> None:
    """The analytic gradients of stage 2 (objective and load-bound constraints) against
    central differences, at a point off the optimum."""
    from ftcstack.health import reliability_opt as rel
    captured = []
    real = rel.minimize

    def spy(fun, x0, **kw):  # noqa: ANN001, ANN202
        if kw.get("constraints") and kw["constraints"][0]["type"] == "ineq":
            captured.append((fun, np.array(x0), kw["constraints"][0]))
        return real(fun, x0, **kw)

    monkeypatch.setattr(rel, "minimize", spy)
    params = ParamStore()
    params.set("CA_REL_MODE", 2)
    params.set("CA_REL_HORIZON", 40000.0)
    af, _, _, mon = _monitor("octo_x8_coax", params)
    rng = np.random.default_rng(0)
    ones = np.ones(8)
    for _ in range(250):
        v = np.array([0.0, 0.0, 0.0, af.mass_kg * 9.80665]) + rng.normal(0, [0.3, 0.3, 0.05, 2.0])
        mon.step(0, np.full(8, 3.4), True, v, ones)
    assert mon.optimise(0, ones, 5.0).success and captured
    fun, x0, con = captured[0]
    x0 = x0 + rng.normal(0.0, 0.3, x0.shape)
    _, g = fun(x0)
    h = 1e-6
    eye = np.eye(len(x0))
    fd = np.array([(fun(x0 + h * e)[0] - fun(x0 - h * e)[0]) / (2 * h) for e in eye])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7 * np.max(np.abs(fd)))
    fdj = np.array([(con["fun"](x0 + h * e) - con["fun"](x0 - h * e)) / (2 * h) for e in eye]).T
    np.testing.assert_allclose(con["jac"](x0), fdj, rtol=1e-5, atol=1e-7 * np.max(np.abs(fdj)))
