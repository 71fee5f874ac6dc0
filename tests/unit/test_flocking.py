"""The fault-tolerant flocking law (Theilliol, Zhang, Chamseddine et al., UAV-testbed lecture notes) on seeded point-mass fleets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftcstack.fleet.flocking import (FleetGoal, FlockEvent, FlockingParams, PointMassFleet,
                                     effective_radius, flock_accel_all, flocking_accel,
                                     flocking_velocity_setpoint, formation_radius, r0_for_span)
from ftcstack.params import PARAM_BY_NAME, ParamStore
from ftcstack.topics import FleetMemberState

P = FlockingParams()
SEEDS = range(4)


def _member(sysid: int, pos, vel, w: float = 1.0) -> FleetMemberState:
    return FleetMemberState(sysid, 0, 0, np.asarray(pos, float), np.asarray(vel, float), 0.0, w,
                            math.nan, math.nan, 0b11)


def _run(seed: int, t_end: float = 40.0, events=(), params: FlockingParams = P, n: int = 5,
         spacing: float = 10.0, speed: float = 3.0, goal: FleetGoal | None = None):
    return PointMassFleet(n, params, seed=seed, spacing_m=spacing, speed_m_s=speed,
                          goal=goal).run(t_end, events)


def test_params_from_table_and_r0_for_span() -> None:
    assert all(len(p.name) <= 16 for p in PARAM_BY_NAME.values() if p.name.startswith("FLK_"))
    store = ParamStore()
    assert store.set("FLK_R0", 3.0) is None
    assert FlockingParams.from_store(store).r0_m == 3.0
    assert FlockingParams.from_store(ParamStore()) == FlockingParams()
    # octo_x8_coax: arms 0.30 m, 11 in props -> span 0.88 m; default r0 covers >= 2 spans
    assert r0_for_span(0.88) == pytest.approx(2.5 * 0.88)
    assert r0_for_span(0.88, factor=1.0) == pytest.approx(2 * 0.88)  # never below two spans
    assert P.r0_m >= r0_for_span(0.88, factor=2.0)
    with pytest.raises(ValueError):
        FlockingParams(theta=1.0)


def test_radius_shrinks_without_out_of_order_and_widens_for_supported() -> None:
    r5 = formation_radius(5, P.r0_m, P)
    assert r5 == pytest.approx(P.r_k * P.r0_m * math.sqrt(5))
    assert effective_radius(np.ones(5), P) == pytest.approx(r5)
    r4 = formation_radius(4, P.r0_m, P)
    assert r4 < r5
    assert effective_radius(np.array([1, 1, 0, 1, 1.0]), P) == pytest.approx(r4)
    assert effective_radius(np.array([1, P.w_star, 1, 1, 1]), P) == pytest.approx(r5 + P.r_s_m)
    assert formation_radius(5, 1.0, FlockingParams(r_fixed_m=10.0)) == 10.0


def test_law_terms_signs_and_bound() -> None:
    me = _member(1, [0, 0, 0], [0, 0, 0])
    # alignment: a faster neighbour far inside the radius pulls my velocity toward its own
    a = flocking_accel(me, [_member(2, [0, 2 * P.r0_m, 0], [1, 0, 0])], P)
    assert a[0] > 0
    # weight 0 (out of order): no alignment, no centroid pull
    a0 = flocking_accel(me, [_member(2, [0, 2 * P.r0_m, 0], [1, 0, 0], w=0.0)], P)
    assert np.linalg.norm(a0) < 1e-9
    # repulsion near r0 while velocities differ: pushed away (-E), bounded by FLK_AMAX
    close = _member(2, [0, 1.05 * P.r0_m, 0], [0, -1, 0])
    a = flocking_accel(me, [close], P)
    assert a[1] < 0 and np.linalg.norm(a) <= P.a_max + 1e-9
    # formation keeping: far from the centroid -> attraction H_c toward it
    far = [_member(k, [100.0 + 3 * k, 0, 0], [0, 0, 0]) for k in range(2, 5)]
    a = flocking_accel(me, far, P)
    assert a[0] == pytest.approx(P.h_c, rel=1e-3)
    # argument order of the contract (goal before params) is accepted
    g = FleetGoal(vel_ned_m_s=np.array([0, 0, -1.0]))
    assert np.allclose(flocking_accel(me, far, g, P), flocking_accel(me, far, P, g))
    v_sp, a_ff = flocking_velocity_setpoint(me, far, P, g)
    assert np.allclose(v_sp, np.asarray(me.vel_ned_m_s) + a_ff * P.t_lead_s)
    # a neighbour with a non-finite estimate is ignored; no own estimate -> no command
    bad = _member(9, [math.nan, 0, 0], [0, 0, 0])
    assert np.allclose(flocking_accel(me, far + [bad], P), flocking_accel(me, far, P))
    assert np.all(flocking_accel(_member(1, [0, 0, math.inf], [0, 0, 0]), far, P) == 0)
    # the per-member API and the vectorised fleet form are the same law
    pos = np.array([[0, 0, 0], [5, 1, 0], [-3, 4, 0.0]])
    vel = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0.0]])
    members = [_member(k + 1, pos[k], vel[k]) for k in range(3)]
    allacc = flock_accel_all(pos, vel, np.ones(3), P)
    for k in range(3):
        others = members[:k] + members[k + 1:]
        assert np.allclose(flocking_accel(members[k], others, P), allacc[k])


@pytest.mark.parametrize("seed", SEEDS)
def test_five_agents_converge_safe_and_in_formation(seed: int) -> None:
    run = _run(seed)
    t_conv = run.convergence_time(0.2)
    print(f"seed {seed}: speed spread < 0.2 m/s from t = {t_conv:.1f} s, D_min "
          f"{run.d_min.min():.2f} m (r0 {P.r0_m}), D_max end {run.d_max[-1]:.2f} m "
          f"(2R {2 * run.r_eff[-1]:.2f})")
    assert run.spread[0] > 2.0                    # they really start with different velocities
    # acceptance <= 30 s; the paper reports 9-24 s for spread-out starts: this start (10 m grid,
    # +-3 m/s) settles in 7.2-9.0 s with the default gains (H_c 2, boundary layer 0.2 R; with
    # the seed's H_c 1 and step it was 10-14 s); 5-24 s leaves room for seeds
    assert 5.0 <= t_conv <= 24.0
    assert run.d_min.min() > P.r0_m
    after = run.t >= t_conv
    R = formation_radius(5, P.r0_m, P)
    for k in np.nonzero(after)[0][-50:]:           # last 10 s: every member within R of q*
        assert np.nanmax(run.centroid_distance(k)) <= R * 1.01
    assert run.d_max[after].max() < 2 * R


def test_paper_convergence_times_r10_r6() -> None:
    """Paper: ~15 s with R = 10, ~18 s with R = 6 (r0 = 1). The seed gives neither n nor the
    initial states; with 10 agents on a 13 m grid at +-2 m/s and k_a = 0.3 (chosen to match) the
    medians come out 15.0 s and 17.9 s. Asserted: smaller R is slower for every seed and the
    medians within 20 % of the paper's."""
    times = {}
    for R in (10.0, 6.0):
        # the seed's law as printed: H_c = 1, the step sign() (no boundary layer)
        p = FlockingParams(r0_m=1.0, r_fixed_m=R, k_align=0.3, h_c=1.0, r_bl_frac=0.0)
        runs = [_run(s, 40.0, params=p, n=10, spacing=13.0, speed=2.0) for s in range(3)]
        for r in runs:
            assert r.d_min.min() > 1.0
        times[R] = np.array([r.convergence_time(0.2) for r in runs])
    print(f"R=10: {times[10.0]} s, R=6: {times[6.0]} s")
    assert np.all(times[6.0] > times[10.0])
    assert np.median(times[10.0]) == pytest.approx(15.0, rel=0.2)
    assert np.median(times[6.0]) == pytest.approx(18.0, rel=0.2)


@pytest.mark.parametrize("v", [1.0, 4.0])
def test_head_on_keeps_safety_distance(v: float) -> None:
    fleet = PointMassFleet(2, P, seed=0)
    fleet.pos[:] = [[0, -10, 0], [0.3, 10, 0]]
    fleet.vel[:] = [[0, v, 0], [0, -v, 0]]
    run = fleet.run(20.0)
    print(f"head-on {2 * v} m/s closing: D_min {run.d_min.min():.2f} m")
    assert run.d_min.min() > P.r0_m and run.spread[-1] < 0.2


def test_repulsion_is_what_keeps_r0_when_all_converge_on_a_point() -> None:
    """Five agents on a 12 m ring flying at 3 m/s toward its centre, weak alignment (k_a = 0.2):
    without the repulsion they meet (D_min ~ 0.3 m); with it D_min stays above r0."""
    d_min = {}
    for k_rep in (0.0, 1.0):
        fleet = PointMassFleet(5, FlockingParams(k_align=0.2, k_rep=k_rep), seed=0)
        ang = np.arange(5) * 2 * np.pi / 5
        fleet.pos[:] = np.stack([12 * np.cos(ang), 12 * np.sin(ang), 0 * ang], axis=1)
        fleet.vel[:] = -fleet.pos / 12 * 3.0
        d_min[k_rep] = fleet.run(30.0).d_min.min()
    print(f"ring implosion: D_min {d_min[0.0]:.2f} m without repulsion, {d_min[1.0]:.2f} m with")
    assert d_min[0.0] < P.r0_m < d_min[1.0]


def test_out_of_order_member_fleet_shrinks_and_goes_on() -> None:
    fleet = PointMassFleet(5, P, seed=1, spacing_m=10.0, speed_m_s=3.0,
                           goal=FleetGoal(vel_ned_m_s=np.array([1.5, 0, 0])))
    run = fleet.run(70.0, [FlockEvent(30.0, 2, "out")])
    r5, r4 = formation_radius(5, P.r0_m, P), formation_radius(4, P.r0_m, P)
    k_before = np.searchsorted(run.t, 29.9)
    assert run.r_eff[k_before] == pytest.approx(r5)
    assert run.r_eff[-1] == pytest.approx(r4)
    spread_before = np.nanmax(run.centroid_distance(k_before))
    # the formation settles at the inner edge of the boundary layer, (1 - FLK_RBL) R: the
    # 5-member one (5.90 m) lies outside the 4-member one's edge (5.28 m)
    assert spread_before > (1.0 - P.r_bl_frac) * r4
    t_conv = run.convergence_time(0.2, after_s=30.0)
    print(f"out of order at 30 s: re-converged at {t_conv:.1f} s, max d* "
          f"{spread_before:.2f} -> {np.nanmax(run.centroid_distance(len(run.t) - 1)):.2f} m "
          f"(R5 {r5:.2f}, R4 {r4:.2f})")
    assert t_conv < 50.0
    late = run.t >= 60.0
    for k in np.nonzero(late)[0]:
        assert np.nanmax(run.centroid_distance(k)) <= r4 * 1.01
    assert run.d_max[late].max() < 2 * r4
    assert run.d_min.min() > P.r0_m
    assert not run.active[-1, 2]
    v = run.vel[-1][run.active[-1]]
    assert np.allclose(v.mean(axis=0), [1.5, 0, 0], atol=0.05)    # the mission goes on


def test_momentary_actuator_fault_supported_radius_widens_then_returns() -> None:
    fleet = PointMassFleet(5, P, seed=1, spacing_m=10.0, speed_m_s=3.0)
    fleet.run(30.0)
    stuck = tuple(fleet.vel[1] + np.array([1.0, 0.0, 0.0]))   # actuator fault: v_1 constant
    run = fleet.run(60.0, [FlockEvent(8.0, 1, "fault", t_end_s=25.0, vel=stuck)])
    r5 = formation_radius(5, P.r0_m, P)
    during = (run.t > 8.1) & (run.t < 24.9)
    assert np.allclose(run.r_eff[during], r5 + P.r_s_m)       # widened while it lasts
    assert np.all(run.w[during, 1] == P.w_star)
    assert run.r_eff[0] == pytest.approx(r5) and run.r_eff[-1] == pytest.approx(r5)
    # supported: the healthy members follow it (their mean velocity moves toward the stuck
    # one) and it stays inside the widened formation
    v_h0 = run.vel[0][[0, 2, 3, 4]].mean(axis=0)
    k_end = np.nonzero(during)[0][-1]
    v_h1 = run.vel[k_end][[0, 2, 3, 4]].mean(axis=0)
    assert np.linalg.norm(v_h1 - np.array(stuck)) < 0.5 * np.linalg.norm(v_h0 - np.array(stuck))
    for k in np.nonzero(during)[0]:
        assert run.centroid_distance(k)[1] <= r5 + P.r_s_m
    assert run.d_min.min() > P.r0_m
    t_conv = run.convergence_time(0.2, after_s=25.0)
    print(f"fault 8-25 s: radius {r5:.2f} -> {r5 + P.r_s_m:.2f} -> {run.r_eff[-1]:.2f} m, "
          f"re-converged at {t_conv:.1f} s")
    assert t_conv < 40.0
    assert np.nanmax(run.centroid_distance(len(run.t) - 1)) <= r5 * 1.01


def test_rendezvous_goal_brings_the_centroid_to_the_point() -> None:
    goal = FleetGoal(pos_ned_m=np.array([40.0, -20.0, 0.0]))
    run = _run(2, 60.0, goal=goal)
    k = len(run.t) - 1
    q = run.pos[k].mean(axis=0)
    assert np.linalg.norm(q - goal.pos_ned_m) < 1.0
    assert np.abs(run.vel[k]).max() < 0.2 and run.d_min.min() > P.r0_m
