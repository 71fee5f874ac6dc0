"""Control allocation: effectiveness, lexicographic allocator, fallback, motor output."""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear

from ftcstack.allocation import (
    MULTIROTOR_PRIORITIES,
    ControlAllocator,
    MultirotorMotorOutput,
    multirotor_effectiveness,
    scale_columns,
)
from ftcstack.config import load_airframe

G = 9.80665


@pytest.fixture(scope="module")
def octo():
    return load_airframe("octo_x8_coax")


@pytest.fixture(scope="module")
def b_octo(octo):
    return multirotor_effectiveness(octo)


@pytest.fixture(scope="module")
def bounds(octo):
    """Thrust bounds of the nominal motor at 15.2 V (a half-charged 4S pack)."""
    return MultirotorMotorOutput.from_airframe(octo).thrust_bounds(15.2)


# --------------------------------------------------------------------------- an independent
# reference for the lexicographic problem, no daqp and certified by its optimality conditions:
#   level 1 (roll, pitch): bounded least squares by BVLS (scipy lsq_linear), KKT checked;
#   scalar levels (thrust, yaw): the attainable interval by two LPs (HiGHS simplex) with the
#   levels above held, achieved = demand clipped to it;
#   regulariser: min ||W u||^2 s.t. B u = achieved, bounds, by a primal active-set method started
#   from an LP-feasible point, stopped only when the KKT conditions hold.


def _bvls_level(b1, v1, lo, hi):
    res = lsq_linear(b1, v1, bounds=(lo, hi), method="bvls", tol=1e-15, lsq_solver="exact")
    u = res.x
    g = b1.T @ (b1 @ u - v1)
    at_lo, at_hi = u <= lo + 1e-9, u >= hi - 1e-9
    free = ~(at_lo | at_hi)
    assert np.all(np.abs(g[free]) < 1e-9) and np.all(g[at_lo] > -1e-9) and np.all(g[at_hi] < 1e-9)
    return b1 @ u


def _lp(c, a_eq, b_eq, lo, hi):
    res = linprog(c, A_eq=a_eq, b_eq=b_eq, bounds=list(zip(lo, hi)), method="highs")
    assert res.status == 0, res.message
    return res


def _min_norm_active_set(w, e, a, lo, hi, u0, tol=1e-12):
    """min 0.5 ||diag(w) u||^2 s.t. e u = a, lo <= u <= hi, from the feasible u0."""
    u = u0.copy()
    w2 = w * w
    state = np.where(u <= lo + 1e-10, -1, np.where(u >= hi - 1e-10, 1, 0))
    u[state == -1] = lo[state == -1]
    u[state == 1] = hi[state == 1]
    for _ in range(200):
        free = state == 0
        ef = e[:, free]
        rhs = a - e[:, ~free] @ u[~free]
        m = (ef / w2[free]) @ ef.T
        lam = np.linalg.lstsq(m, rhs, rcond=1e-13)[0]
        target = u.copy()
        target[free] = (ef.T @ lam) / w2[free]
        p = target - u
        if np.abs(p).max() < 1e-9:        # stationary on this working set (to round-off)
            u = np.clip(target, lo, hi)
            g = w2 * u - e.T @ lam        # gradient of the Lagrangian: > 0 at lower, < 0 at upper
            bad = np.where(((state == -1) & (g < -tol)) | ((state == 1) & (g > tol)))[0]
            if bad.size == 0:
                assert np.abs(e @ u - a).max() < 1e-9
                return u
            worst = bad[np.argmax(np.abs(g[bad]))]
            state[worst] = 0
            continue
        alpha, block = 1.0, -1
        for i in np.where(free & (np.abs(p) > 0))[0]:
            bound = lo[i] if p[i] < 0 else hi[i]
            step = (bound - u[i]) / p[i]
            if step < alpha:
                alpha, block = max(step, 0.0), i
        u = u + alpha * p
        if block >= 0:
            state[block] = -1 if p[block] < 0 else 1
            u[block] = lo[block] if p[block] < 0 else hi[block]
    raise AssertionError("active-set reference did not converge")


def lex_reference(b, v, lo, hi, w):
    """The lexicographic solution for levels (roll, pitch) > thrust > yaw > ||W u||."""
    a = np.zeros(4)
    a[[0, 1]] = _bvls_level(b[[0, 1]], v[[0, 1]], lo, hi)
    held = [0, 1]
    for axis in (3, 2):
        lo_ax = _lp(b[axis], b[held], a[held], lo, hi).fun
        hi_ax = -_lp(-b[axis], b[held], a[held], lo, hi).fun
        a[axis] = min(max(v[axis], lo_ax), hi_ax)
        held.append(axis)
    u0 = _lp(np.zeros(b.shape[1]), b, a, lo, hi).x
    u = _min_norm_active_set(w, b, a, lo, hi, np.clip(u0, lo, hi))
    assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
    return u


# --------------------------------------------------------------------------- effectiveness


def test_effectiveness_matches_hand_computed_octo_columns(octo, b_octo):
    d = 0.2121
    k = 3.79e-7 / 2.08e-5   # k_Q / k_T of the YAML, m
    # motor: (x, y, spin) from the YAML comment: 1 front-right CCW, 2 rear-left CCW,
    # 3 front-left CW, 4 rear-right CW; 5..8 below 1..4 with the opposite spin
    expect = {
        1: [-d, d, k, 1], 2: [d, -d, k, 1], 3: [d, d, -k, 1], 4: [-d, -d, -k, 1],
        5: [-d, d, -k, 1], 6: [d, -d, -k, 1], 7: [d, d, k, 1], 8: [-d, -d, k, 1],
    }
    assert b_octo.shape == (4, 8)
    for motor, col in expect.items():
        # the lower rotors' thrust efficiency scales the force rows, not the drag torque
        eta = octo.rotors[motor - 1].thrust_efficiency
        col = np.array(col) * [eta, eta, 1.0, eta]
        np.testing.assert_allclose(b_octo[:, motor - 1], col, rtol=0, atol=1e-12)
    # a front-right rotor pushing up rolls left (-Mx) and pitches nose up (+My); a CCW rotor
    # yaws the body clockwise seen from above (+Mz in FRD)
    assert b_octo[0, 0] < 0 < b_octo[1, 0] and b_octo[2, 0] > 0
    # equal thrust on all rotors: no torque; total thrust = sum of the efficiencies
    eta_sum = sum(r.thrust_efficiency for r in octo.rotors)
    np.testing.assert_allclose(b_octo @ np.ones(8), [0, 0, 0, eta_sum], atol=1e-12)


def test_effectiveness_agrees_with_the_plant_model(octo, b_octo):
    from vehicles.base import WorldConfig
    from vehicles.multirotor import MultirotorPlant

    plant = MultirotorPlant(octo, WorldConfig(exact_plant=True))
    np.testing.assert_allclose(plant.nominal_effectiveness(), b_octo, rtol=1e-12, atol=1e-15)


def test_thrust_efficiency_and_scale_columns(octo, b_octo):
    rotors = list(octo.rotors)
    rotors[5] = dataclasses.replace(rotors[5], thrust_efficiency=0.5)
    b = multirotor_effectiveness(dataclasses.replace(octo, rotors=tuple(rotors)))
    ratio = 0.5 / octo.rotors[5].thrust_efficiency
    np.testing.assert_allclose(b[[0, 1, 3], 5], ratio * b_octo[[0, 1, 3], 5], atol=1e-15)
    assert b[2, 5] == b_octo[2, 5]
    np.testing.assert_allclose(np.delete(b, 5, axis=1), np.delete(b_octo, 5, axis=1))
    e = np.array([1.0, 0.0, 0.5, 1.0, 1.2, -0.1, 1.0, 0.25])
    s = scale_columns(b_octo, e)
    np.testing.assert_allclose(s, b_octo * np.clip(e, 0, 1))
    assert s is not b_octo and np.all(s[:, 1] == 0.0)
    with pytest.raises(ValueError):
        scale_columns(b_octo, np.ones(7))


# --------------------------------------------------------------------------- allocator


def test_unsaturated_demand_is_met_exactly(octo, b_octo, bounds):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    weight = octo.mass_kg * G
    rng = np.random.default_rng(3)
    for k in range(20):
        v = np.array([rng.normal(0, 0.2), rng.normal(0, 0.2), rng.normal(0, 0.05),
                      weight * rng.uniform(0.8, 1.2)])
        sp, st = alloc.step(k * 4000, v, lo, hi)
        u = sp.effort
        assert np.abs(b_octo @ u - v).max() < 1e-9
        assert np.all(u >= lo) and np.all(u <= hi)
        assert st.solver_ok and st.fallback_count == 0
        np.testing.assert_allclose(st.achieved, b_octo @ u, atol=1e-12)
        np.testing.assert_allclose(st.unallocated, v - b_octo @ u, atol=1e-12)
        assert not st.limit_positive.any() and not st.limit_negative.any()
        assert not st.saturated_upper.any() and not st.saturated_lower.any()
    # with all levels met the regulariser decides: min ||u|| over B u = v is the pseudo-inverse
    v = np.array([0.1, -0.05, 0.02, weight])
    sp, _ = alloc.step(100_000, v, lo, hi)
    np.testing.assert_allclose(sp.effort, np.linalg.pinv(b_octo) @ v, atol=1e-9)


def test_saturating_yaw_is_given_up_first(octo, b_octo, bounds):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    weight = octo.mass_kg * G
    v = np.array([0.3, -0.2, 1.5, weight])       # 1.5 N m of yaw is far beyond the motors
    sp, st = alloc.step(0, v, lo, hi)
    u = sp.effort
    ach = b_octo @ u
    # met levels are held as exact equalities (snapped after the HiQP), not to its 1e-8 bias
    np.testing.assert_allclose(ach[[0, 1, 3]], v[[0, 1, 3]], atol=1e-9)
    assert 0.0 < ach[2] < v[2]
    # and the yaw kept is the largest attainable with roll, pitch and thrust held (an LP)
    lp = linprog(-b_octo[2], A_eq=b_octo[[0, 1, 3]], b_eq=v[[0, 1, 3]],
                 bounds=list(zip(lo, hi)), method="highs")
    assert lp.status == 0 and ach[2] == pytest.approx(-lp.fun, abs=1e-6)
    assert st.limit_positive.tolist() == [False, False, True, False]
    assert not st.limit_negative.any()
    assert st.unallocated[2] == pytest.approx(v[2] - ach[2], abs=1e-12)
    assert st.saturated_upper.any() or st.saturated_lower.any()
    assert np.all(u >= lo) and np.all(u <= hi) and st.solver_ok
    # negative direction
    sp, st = alloc.step(4000, v * np.array([1, 1, -1, 1]), lo, hi)
    assert st.limit_negative.tolist() == [False, False, True, False]
    assert not st.limit_positive.any()


def test_attitude_before_thrust_at_both_ends_of_the_range(octo, b_octo, bounds):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    # top: full thrust asked together with a large roll torque -> roll kept, thrust reduced
    v_top = np.array([1.2, 0.0, 0.0, 8 * hi[0]])
    sp, st = alloc.step(0, v_top, lo, hi)
    ach = b_octo @ sp.effort
    assert ach[0] == pytest.approx(1.2, abs=1e-6) and ach[1] == pytest.approx(0.0, abs=1e-6)
    assert ach[3] < v_top[3] - 1.0
    assert st.limit_positive[3] and not st.limit_positive[0] and not st.limit_negative[0]
    # bottom: idle thrust asked with a large pitch torque -> pitch kept, thrust raised
    v_low = np.array([0.0, -1.0, 0.0, 8 * lo[0]])
    sp, st = alloc.step(4000, v_low, lo, hi)
    ach = b_octo @ sp.effort
    assert ach[1] == pytest.approx(-1.0, abs=1e-6)
    assert ach[3] > v_low[3] + 1.0 and st.limit_negative[3]


def _random_problem(rng, b, weight, lo, hi, k):
    if k % 2 == 0:
        v = np.array([rng.normal(0, 0.2), rng.normal(0, 0.2), rng.normal(0, 0.05),
                      weight * rng.uniform(0.8, 1.3)])
    else:
        v = np.array([rng.normal(0, 0.8), rng.normal(0, 0.8), rng.normal(0, 0.4),
                      weight * rng.uniform(0.3, 2.5)])
    e = np.ones(b.shape[1])
    if k % 3 == 0:
        e[rng.integers(b.shape[1])] = rng.choice([0.0, rng.uniform(0.3, 0.9)])
    w = rng.uniform(0.5, 2.0, b.shape[1]) if k % 4 < 2 else np.ones(b.shape[1])
    scale = rng.uniform(0.8, 1.05)
    return v, lo * scale, hi * scale, e, w


def _regulariser_stationarity(u, b, w, lo, hi, tol=1e-7):
    """max |W^2 u - B^T lambda| over the actuators strictly inside their bounds, lambda fitted:
    zero iff u minimises ||W u|| (locally, over those actuators) among allocations with the
    same B u."""
    g = w * w * u
    free = (u > lo + tol) & (u < hi - tol)
    if not free.any():
        return 0.0
    lam = np.linalg.lstsq(b[:, free].T, g[free], rcond=None)[0]
    return float(np.abs(g[free] - b[:, free].T @ lam).max())


def test_matches_independent_lexicographic_solution(octo, b_octo, bounds):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    weight = octo.mass_kg * G
    rng = np.random.default_rng(0)
    saturated = 0
    for k in range(100):
        v, lo_k, hi_k, e, w = _random_problem(rng, b_octo, weight, lo, hi, k)
        be = b_octo * e
        u_ref = lex_reference(be, v, lo_k, hi_k, w)
        sp, st = alloc.step(k * 4000, v, lo_k, hi_k, effectiveness=e, weights=w)
        assert st.solver_ok
        assert np.abs(sp.effort - u_ref).max() < 1e-6, k
        np.testing.assert_allclose(st.achieved, be @ u_ref, atol=1e-6)
        met = np.abs(be @ u_ref - v) < 1e-9
        assert np.all(np.abs(st.unallocated[met]) < 1e-6), k    # axes the reference meets
        assert not (st.limit_positive[met].any() or st.limit_negative[met].any())
        assert _regulariser_stationarity(sp.effort, be, w, lo_k, hi_k) < 1e-8, k
        saturated += bool(np.abs(be @ u_ref - v).max() > 1e-6)
    assert 20 <= saturated <= 80     # both kinds of problem were exercised


def test_warm_started_sequence_equals_fresh_solves(octo, b_octo, bounds):
    lo, hi = bounds
    weight = octo.mass_kg * G
    rng = np.random.default_rng(5)
    seq = ControlAllocator.from_airframe(octo)
    for k in range(40):
        v, lo_k, hi_k, e, w = _random_problem(rng, b_octo, weight, lo, hi, k)
        u_seq = seq.step(k, v, lo_k, hi_k, e, w)[0].effort
        u_new = ControlAllocator.from_airframe(octo).step(k, v, lo_k, hi_k, e, w)[0].effort
        assert np.abs(u_seq - u_new).max() < 1e-7, k


def test_dead_motor_redistributes_and_hover_stays_attainable(octo, b_octo, bounds):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    weight = octo.mass_kg * G
    v = np.array([0.05, -0.03, 0.01, weight])
    u_healthy = alloc.step(0, v, lo, hi)[0].effort
    e = np.ones(8)
    e[0] = 0.0                                     # motor 1 (front-right, CCW, top) dead
    sp, st = alloc.step(4000, v, lo, hi, effectiveness=e)
    u = sp.effort
    # motor 1 produces nothing, so the other seven alone must give the full demand
    np.testing.assert_allclose(b_octo[:, 1:] @ u[1:], v, atol=1e-9)
    np.testing.assert_allclose(st.achieved, v, atol=1e-9)
    assert not st.limit_positive.any() and not st.limit_negative.any() and st.solver_ok
    assert u[0] == pytest.approx(lo[0], abs=1e-9)   # the dead motor is not asked for thrust
    assert np.all(u >= lo) and np.all(u <= hi)
    # the coaxial partner below (motor 5) and the other motors take over
    assert u[4] > u_healthy[4] + 0.5
    assert np.abs(u[1:] - u_healthy[1:]).max() > 0.5
    # a partial loss: the same demand through B diag(e)
    e[0] = 0.4
    sp, st = alloc.step(8000, v, lo, hi, effectiveness=e)
    np.testing.assert_allclose((b_octo * e) @ sp.effort, v, atol=1e-9)
    # back to healthy (effectiveness None) gives the healthy allocation again
    np.testing.assert_allclose(alloc.step(12000, v, lo, hi)[0].effort, u_healthy, atol=1e-9)


def test_reliability_weights_shift_load_within_coaxial_pairs(octo, b_octo, bounds):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    v = np.array([0.0, 0.0, 0.0, octo.mass_kg * G])
    u_eq = alloc.step(0, v, lo, hi)[0].effort
    w = np.ones(8)
    w[0] = 2.0                                     # motor 1 less reliable: penalised
    u = alloc.step(4000, v, lo, hi, weights=w)[0].effort
    np.testing.assert_allclose(b_octo @ u, v, atol=1e-9)
    assert u[0] < u_eq[0] - 0.5 and u[4] > u_eq[4] + 0.5


class _FailingModel:
    """Stands in for a daqp.Model that fails (exitflag -1) or returns NaN."""

    def __init__(self, nan: bool = False) -> None:
        self.nan = nan
        self.calls = 0

    def update(self, **kwargs) -> int:
        return 0

    def solve(self):
        self.calls += 1
        x = np.full(8, np.nan)
        return x, np.nan, (1 if self.nan else -1), {"iterations": 0}


@pytest.mark.parametrize("nan", [False, True])
def test_fallback_is_clipped_weighted_pseudo_inverse(octo, b_octo, bounds, caplog, nan):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    alloc._qp_e = _FailingModel(nan)
    alloc._qp_h = _FailingModel(nan)
    w = np.array([1.0, 2.0, 1.0, 1.0, 0.5, 1.0, 1.0, 3.0])
    v = np.array([0.4, 0.1, 0.9, 2.2 * octo.mass_kg * G])     # saturating
    with caplog.at_level(logging.WARNING, logger="ftcstack.allocation.allocator"):
        sp1, st1 = alloc.step(1_000_000, v, lo, hi, weights=w)
        sp2, st2 = alloc.step(1_004_000, v, lo, hi, weights=w)   # within 1 s: not logged again
        sp3, st3 = alloc.step(2_100_000, v, lo, hi, weights=w)   # more than 1 s later: logged
    assert alloc._qp_e.calls + alloc._qp_h.calls >= 3
    assert not st1.solver_ok and not st3.solver_ok
    assert (st1.fallback_count, st2.fallback_count, st3.fallback_count) == (1, 2, 3)
    assert alloc.fallback_count == 3
    assert len([r for r in caplog.records if "pseudo-inverse" in r.getMessage()]) == 2
    w_inv = 1.0 / w
    u_pinv = np.clip(w_inv * (np.linalg.pinv(b_octo * w_inv) @ v), lo, hi)
    np.testing.assert_allclose(sp1.effort, u_pinv, atol=1e-12)
    assert np.all(sp1.effort >= lo) and np.all(sp1.effort <= hi)
    np.testing.assert_allclose(st1.achieved, b_octo @ sp1.effort, atol=1e-12)
    assert st1.limit_positive[3]          # thrust asked beyond the motors


def test_non_finite_demand_uses_fallback_within_bounds(octo, bounds):
    lo, hi = bounds
    alloc = ControlAllocator.from_airframe(octo)
    sp, st = alloc.step(0, np.array([0.0, np.nan, 0.0, 20.0]), lo, hi)
    assert not st.solver_ok and st.fallback_count == 1
    assert np.all(np.isfinite(sp.effort)) and np.all(sp.effort >= lo) and np.all(sp.effort <= hi)
    # the next good demand is solved normally again
    sp, st = alloc.step(4000, np.array([0.0, 0.0, 0.0, 20.0]), lo, hi)
    assert st.solver_ok and st.fallback_count == 1


def test_single_level_allocator_for_other_plants():
    """Elevator + stabiliser on one pitch-moment axis (as in Dhadekar & Talole, "Robust Fault Tolerant Longitudinal Aircraft
    Control", IFAC-PapersOnLine 51-1, 2018), plain bounded LSQ."""
    b = np.array([[-2.0, -1.0]])
    lo, hi = np.array([-0.4, -0.2]), np.array([0.4, 0.2])
    alloc = ControlAllocator(b, actuator_weights=np.array([1.0, 1.0]), axes=("pitch_moment",))
    sp, st = alloc.step(0, np.array([0.5]), lo, hi)
    assert b @ sp.effort == pytest.approx([0.5], abs=1e-9)
    np.testing.assert_allclose(sp.effort, np.linalg.pinv(b) @ [0.5], atol=1e-9)   # min norm
    sp, st = alloc.step(1, np.array([-3.0]), lo, hi)                 # beyond reach
    np.testing.assert_allclose(sp.effort, [0.4, 0.2], atol=1e-7)
    assert st.limit_negative[0] and st.saturated_upper.all()
    # elevator lost: the stabiliser alone, effectiveness 0 on the elevator
    sp, st = alloc.step(2, np.array([0.1]), lo, hi, effectiveness=np.array([0.0, 1.0]))
    assert (-1.0 * sp.effort[1]) == pytest.approx(0.1, abs=1e-9)


def test_constructor_validation(b_octo):
    with pytest.raises(ValueError):
        ControlAllocator(b_octo, priorities=((0, 1), (2,)))           # axis 3 missing
    with pytest.raises(ValueError):
        ControlAllocator(b_octo, actuator_weights=np.array([1.0] * 7 + [0.0]))
    alloc = ControlAllocator(b_octo, priorities=MULTIROTOR_PRIORITIES)
    with pytest.raises(ValueError):
        alloc.step(0, np.zeros(4), np.zeros(8), np.ones(8), weights=-np.ones(8))


# --------------------------------------------------------------------------- motor output


def test_motor_duty_thrust_round_trip_and_bldc_steady_state(octo):
    mo = MultirotorMotorOutput.from_airframe(octo)
    m = octo.motor
    for volts in (16.8, 15.2, 14.0):
        lo, hi = mo.thrust_bounds(volts)
        t = np.linspace(lo[0], hi[0], 8)
        d = mo.duty(t, volts)
        np.testing.assert_allclose(mo.thrust_at_duty(d, volts), t, rtol=1e-12, atol=1e-12)
        # the steady-state equations written out independently
        ke = 60.0 / (2.0 * math.pi * m.kv_rpm_per_v)
        w = np.sqrt(t / m.kt_n_s2_rad2)
        i = (m.kq_nm_s2_rad2 * w**2 + m.friction_nm_s_rad * w) / ke
        np.testing.assert_allclose(d * volts, ke * w + m.resistance_ohm * i, rtol=1e-12)
        np.testing.assert_allclose(mo.current_a(t), i, rtol=1e-12)
        assert d[0] == pytest.approx(m.duty_idle, abs=1e-12)
        assert d[-1] == pytest.approx(m.duty_max, abs=1e-12)
    # outside the bounds the duty is clipped
    d = mo.duty(np.array([0.0, -1.0, np.nan, 100.0]), 15.0)
    np.testing.assert_allclose(d, [m.duty_idle] * 3 + [m.duty_max])


def test_lower_voltage_needs_more_duty_and_shrinks_bounds(octo):
    mo = MultirotorMotorOutput.from_airframe(octo)
    hover = np.full(8, octo.mass_kg * G / 8)
    d_full, d_low = mo.duty(hover, 16.8), mo.duty(hover, 14.0)
    assert np.all(d_low > d_full)
    assert d_full[0] * 16.8 == pytest.approx(d_low[0] * 14.0, rel=1e-12)   # same winding voltage
    lo_full, hi_full = mo.thrust_bounds(16.8)
    lo_low, hi_low = mo.thrust_bounds(14.0)
    assert hi_low[0] < hi_full[0] and lo_low[0] < lo_full[0]
    assert hi_low[0] - lo_low[0] < hi_full[0] - lo_full[0]
    # thrust-to-weight of the full octo with a full pack, from the stack's own model
    assert 1.8 < 8 * hi_full[0] / (octo.mass_kg * G) < 3.2
    # an invalid reading keeps the last valid voltage
    assert mo.thrust_bounds(float("nan"))[1][0] == pytest.approx(hi_low[0])
    assert mo.voltage_v == 14.0


def test_motor_command_topic(octo):
    mo = MultirotorMotorOutput.from_airframe(octo)
    alloc = ControlAllocator.from_airframe(octo)
    lo, hi = mo.thrust_bounds(15.5)
    sp, _ = alloc.step(0, np.array([0.0, 0.0, 0.0, octo.mass_kg * G]), lo, hi)
    cmd = mo.command(0, sp, 15.5)
    assert cmd.command.shape == (8,)
    np.testing.assert_allclose(mo.thrust_at_duty(cmd.command, 15.5), sp.effort, rtol=1e-10)
    assert np.all(np.isnan(mo.command(0, sp, 15.5, armed=False).command))
