"""Re-allocation and the post-fault attainable set: the LPs of
ftcstack.allocation.attainable on the three airframes, cross-checked against closed forms and
the QP allocator; the controllers' yaw-free mode; the commander's reaction."""

from __future__ import annotations


import numpy as np
import pytest

from ftcstack.allocation import (ControlAllocator, Reconfiguration,
                                 multirotor_effectiveness)
from ftcstack.allocation.attainable import (AttainableSetAnalyzer, AttainableSetMonitor,
                                            AttainableSettings, pair_table)
from ftcstack.commander import Commander
from ftcstack.config import load_airframe
from ftcstack.control import RateController
from ftcstack.params import ParamStore
from ftcstack.topics import (ActuatorSetpoint, FaultReport, LandedState, NavState, RateSetpoint,
                             StateEstimate)

G = 9.80665


@pytest.fixture(scope="module")
def analyzers() -> dict[str, AttainableSetAnalyzer]:
    return {n: AttainableSetAnalyzer.from_airframe(load_airframe(n))
            for n in ("quad_x4", "hexa_x6", "octo_x8_coax")}


def _lost(n: int, *motors: int) -> np.ndarray:
    e = np.ones(n)
    e[[m - 1 for m in motors]] = 0.0
    return e


def test_healthy_airframes_have_full_control_and_their_thrust_to_weight(analyzers) -> None:
    for name, tw in (("quad_x4", 2.212), ("hexa_x6", 2.295), ("octo_x8_coax", 2.249)):
        an = analyzers[name]
        s = an.analyse(np.ones(an.n))
        # T/W with zero moments = all rotors at u_max (B[3] u_max / W), the airframe's T/W
        assert s.thrust_to_weight == pytest.approx(float(an.b[3] @ an.u_max) / an.weight_n, rel=1e-6)
        assert s.thrust_to_weight == pytest.approx(tw, abs=2e-3)
        assert s.mode == "full" and s.hover_ok and s.yaw_control
        np.testing.assert_allclose(s.margin_frac, 1.0, rtol=1e-6)
        assert s.box_frac == pytest.approx(1.0, rel=1e-6)


def test_quad_one_motor_lost_only_relaxed_hover(analyzers) -> None:
    an = analyzers["quad_x4"]
    arm = 0.1591                       # |x| = |y| of every rotor
    tol = an.rp_tol_frac * float(np.min(an.healthy_margin_nm[:2]))
    for m in range(1, 5):
        s = an.analyse(_lost(4, m))
        print("quad lost", m, s.mode, s.thrust_to_weight_yaw_free, s.rp_residual_nm)
        assert s.mode == "relaxed_hover" and not s.hover_ok and s.compensable and not s.yaw_control
        # Mx = My = 0 needs the opposite rotor at 0 thrust; at idle it leaves arm * u_min
        assert s.rp_residual_nm == pytest.approx(arm * an.u_min[0], rel=1e-4)
        # yaw free, |Mx|, |My| <= tol: the two side rotors at u_max, the opposite at tol / arm
        assert s.thrust_to_weight_yaw_free == pytest.approx(
            (2 * an.u_max[0] + tol / arm) / an.weight_n, rel=1e-4)
        assert 1.1 < s.thrust_to_weight_yaw_free < 1.2
        assert s.box_frac_yaw_free < an.margin_min_frac


def test_hexa_pnpnpn_one_motor_lost_gives_up_yaw_and_ppnnpn_would_not(analyzers) -> None:
    an = analyzers["hexa_x6"]
    for m in range(1, 7):
        s = an.analyse(_lost(6, m))
        print("hexa lost", m, s.mode, s.thrust_to_weight_yaw_free, s.margin_rp_yaw_free_nm)
        assert s.mode == "yaw_free" and not s.hover_ok and s.compensable     # Du et al. 2015
        assert 1.5 < s.thrust_to_weight_yaw_free < 1.6
        assert np.all(s.margin_rp_yaw_free_nm[:2] > 1.5)
    # the LP, not an assumption: the same hexa with a PPNNPN spin order keeps full control
    # with rotor 1 lost (Du et al.'s counter-example)
    af = load_airframe("hexa_x6")
    angle = {i: np.arctan2(r.position_frd_m[1], r.position_frd_m[0]) for i, r in enumerate(af.rotors)}
    order = sorted(angle, key=lambda i: angle[i])         # going round
    spins = dict(zip(order, (1, 1, -1, -1, 1, -1)))       # P P N N P N
    b = multirotor_effectiveness(af)
    b[2] = np.abs(b[2]) * np.array([spins[i] for i in range(6)])
    alt = AttainableSetAnalyzer(b, an.weight_n, an.u_min, an.u_max,
                                AttainableSettings.from_params(ParamStore()))
    modes = [alt.analyse(_lost(6, m)).mode for m in range(1, 7)]
    print("PPNNPN hexa, one rotor lost:", modes)
    assert "full" in modes


def test_octo_one_motor_lost_full_control(analyzers) -> None:
    an = analyzers["octo_x8_coax"]
    for m in range(1, 9):
        s = an.analyse(_lost(8, m))
        assert s.mode == "full", (m, s.mode)
        assert s.thrust_to_weight == pytest.approx(1.558 if m <= 4 else 1.699, abs=2e-3)
        assert float(np.min(s.margin_frac)) >= 0.49


OCTO_PAIRS = {
    "full": {(1, 2), (1, 6), (2, 5), (3, 4), (3, 8), (4, 7), (5, 6), (5, 7), (5, 8), (6, 7),
             (6, 8), (7, 8)},
    "yaw_free": {(1, 7), (1, 8), (2, 7), (2, 8), (3, 5), (3, 6), (4, 5), (4, 6)},
    "relaxed_hover": {(1, 5), (2, 6), (3, 7), (4, 8)},        # a whole arm: a quad
    "none": {(1, 3), (1, 4), (2, 3), (2, 4)},                 # two tops on one side: T/W ~1
}


def test_octo_pair_table() -> None:
    table = pair_table(load_airframe("octo_x8_coax"))
    print("\nX8, two motors lost (1-based): mode, T/W zero moments, T/W yaw free, margin frac")
    for pair, s in table.items():
        print(f"  {pair}: {s.mode:13s} {s.thrust_to_weight:.3f} {s.thrust_to_weight_yaw_free:.3f} "
              f"{np.round(s.margin_frac, 3)}")
    got = {mode: {p for p, s in table.items() if s.mode == mode} for mode in OCTO_PAIRS}
    assert got == OCTO_PAIRS
    assert len(table) == 28
    for p in OCTO_PAIRS["none"]:
        assert table[p].thrust_to_weight_yaw_free < 1.05


def test_octo_lp_thrust_limit_agrees_with_the_qp_allocator(analyzers) -> None:
    """Independent check: the DAQP allocator meets [0, 0, 0, T] with motor 1 dead just below
    the LP's largest thrust and cannot just above it."""
    an = analyzers["octo_x8_coax"]
    e = _lost(8, 1)
    t_max = an.analyse(e).thrust_max_n
    alloc = ControlAllocator(multirotor_effectiveness(load_airframe("octo_x8_coax")),
                             priorities=((0, 1, 2, 3),))
    for k, (scale, met) in enumerate(((0.995, True), (1.005, False))):
        v = np.array([0.0, 0.0, 0.0, scale * t_max])
        _, st = alloc.step(k * 4000, v, an.u_min, an.u_max, effectiveness=e)
        assert (np.abs(st.unallocated).max() < 1e-5) == met, (scale, st.unallocated)


def test_monitor_recomputes_only_when_the_effectiveness_moves(analyzers) -> None:
    an = analyzers["octo_x8_coax"]
    mon = AttainableSetMonitor(an, ParamStore())         # CA_ATT_DE 0.02
    e = np.ones(8)
    assert mon.update(0, e, an.u_min, an.u_max).mode == "full" and not mon.changed
    e[4] = 0.99
    mon.update(1, e, an.u_min, an.u_max)
    assert not mon.changed and mon.recomputes == 0
    e[[0, 6]] = 0.0
    s = mon.update(2, e, an.u_min, an.u_max)
    assert mon.changed and s.mode == "yaw_free" and s.dead.tolist()[0] and s.dead.tolist()[6]
    mon.update(3, e.copy(), an.u_min, an.u_max)
    assert not mon.changed and mon.recomputes == 1


def test_bad_input_gives_clear_errors(analyzers) -> None:
    an = analyzers["quad_x4"]
    with pytest.raises(ValueError, match="effectiveness"):
        an.analyse(np.ones(3))
    with pytest.raises(ValueError, match="bounds"):
        an.analyse(np.ones(4), np.full(4, 2.0), np.full(4, 1.0))
    with pytest.raises(ValueError, match="weight"):
        AttainableSetAnalyzer(an.b, float("nan"), an.u_min, an.u_max,
                              AttainableSettings.from_params(ParamStore()))
    s = an.analyse(np.array([np.nan, 1.0, 1.0, 1.0]))       # NaN = dead
    assert s.dead.tolist() == [True, False, False, False]


# --------------------------------------------------------------------------- controllers


def _est(rate, q=(1.0, 0.0, 0.0, 0.0)) -> StateEstimate:
    z = np.zeros(3)
    return StateEstimate(0, np.array(q), np.array(rate, float), z, z, z, z, z, z, z, z, z, True)


def test_rate_controller_yaw_free_spin_lead() -> None:
    af = load_airframe("quad_x4")
    rc = RateController.from_config(af)
    tau = af.motor.time_constant_s
    sp = RateSetpoint(0, np.array([0.5, 0.0, 3.0]), 14.0)
    healthy = rc.step(4000, _est([0.0, 0.0, 0.0]), sp).v
    assert abs(healthy[2]) > 0.01
    rc.reset()
    rc.pid[2].reset(0.7)
    rc.set_yaw_free(True)
    assert rc.pid[2].integral == 0.0
    r = 20.0
    v = rc.step(4000, _est([0.0, 0.0, r]), sp).v
    assert v[2] == 0.0                                 # no yaw torque demanded
    # without spin compensation the same torque is not turned
    rc2 = RateController.from_config(af)
    rc2.set_yaw_free(True, spin_comp=False)
    v0 = rc2.step(4000, _est([0.0, 0.0, r]), sp).v
    # compensated: dw_xy += r (sy, -sx) feed-forward, then M_xy += tau r (My, -Mx)
    jx, jy = af.inertia_kg_m2[:2]
    m_ff = np.array([v0[0], v0[1] - jy * r * sp.rate_frd_rad_s[0]])
    k = r * tau
    np.testing.assert_allclose(v[:2], [m_ff[0] + k * m_ff[1], m_ff[1] - k * m_ff[0]], rtol=1e-9)
    assert v[3] == 14.0


def test_rate_controller_shift_integral_is_bumpless() -> None:
    af = load_airframe("octo_x8_coax")
    rc = RateController.from_config(af)
    rc.pid[0].reset(2.0)
    rc.shift_integral(np.array([0.04, -0.02, 0.0]))
    assert rc.pid[0].integral == pytest.approx(2.0 - 0.04 / af.inertia_kg_m2[0])
    assert rc.pid[1].integral == pytest.approx(0.02 / af.inertia_kg_m2[1])


# --------------------------------------------------------------------------- commander


def _flying_commander(**overrides: float) -> Commander:
    params = ParamStore()
    for name, value in overrides.items():
        assert params.set(name, value) is None
    c = Commander(params, 1.5 * G)
    c.update_estimate(0, _est([0.0, 0.0, 0.0]))
    c.armed = True
    c.landed_state = LandedState.IN_AIR
    c.nav_state = NavState.AUTO_MISSION
    return c


def test_commander_reacts_to_the_attainable_set(analyzers) -> None:
    x8 = analyzers["octo_x8_coax"]
    c = _flying_commander()
    c.on_fault_state(1, None, x8.analyse(_lost(8, 1)))      # full: the mission goes on
    assert c.nav_state == NavState.AUTO_MISSION and c.events == []
    c.on_fault_state(2, None, x8.analyse(_lost(8, 1, 7)))   # yaw given up: land (CA_DEG_ACT 1)
    assert c.nav_state == NavState.AUTO_LAND and c.degraded_landing
    assert "yaw control given up, landing" in c.events

    c = _flying_commander(CA_DEG_ACT=0)
    c.on_fault_state(1, None, x8.analyse(_lost(8, 1, 7)))
    assert c.nav_state == NavState.AUTO_MISSION and c.events == ["yaw control given up"]

    quad = analyzers["quad_x4"]
    c = _flying_commander()
    c.on_fault_state(1, None, quad.analyse(_lost(4, 2)))
    assert c.nav_state == NavState.AUTO_LAND
    assert "motor 2 lost: yaw control given up, relaxed hover, landing" in c.events

    c = _flying_commander()
    c.on_fault_state(1, None, x8.analyse(_lost(8, 1, 3)))
    assert c.nav_state == NavState.AUTO_LAND and "motor 1, 3 lost: cannot hold, landing" in c.events
    n = len(c.events)
    c.on_fault_state(2, None, x8.analyse(_lost(8, 1, 3)))  # no repeat while nothing changes
    assert len(c.events) == n


def test_commander_on_ground_warns_but_does_not_land(analyzers) -> None:
    c = Commander(ParamStore(), 1.5 * G)
    c.update_estimate(0, _est([0.0, 0.0, 0.0]))
    c.on_fault_state(1, None, analyzers["quad_x4"].analyse(_lost(4, 1)))
    assert c.nav_state == NavState.AUTO_LOITER and not c.degraded_landing
    assert c.events == ["motor 1 lost: yaw control given up, relaxed hover"]


# --------------------------------------------------------------------------- reconfiguration


def _report(e: np.ndarray, cutback: float = 0.5) -> FaultReport:
    """A FaultReport with the accepted effectiveness ``e`` and K_eff ``cutback``."""
    z = np.zeros(len(e))
    return FaultReport(0, False, False, False, (), (), 0.0, z, e, z, e, z.astype(bool), 2.0, 2.0,
                       cutback, float("nan"))


def test_reconfiguration_command_for_a_lost_quad_motor(analyzers) -> None:
    af = load_airframe("quad_x4")
    params = ParamStore()
    rc = Reconfiguration.from_airframe(af, params)
    healthy = analyzers["quad_x4"].analyse(np.ones(4))
    same, dm = rc.accept(_report(np.ones(4)), None, True)
    cmd = rc.step(0, _report(np.ones(4)), healthy, dm, None)
    assert not same and dm is None and not cmd.yaw_free and cmd.torque_bias_nm == (0.0, 0.0)
    assert cmd.cutback_gain == 0.5 and cmd.xy_gain == 1.0 and cmd.integrator_shift_nm is None
    t_nom, tilt_nom = cmd.thrust_max_n, cmd.tilt_max_rad
    # motor 1 lost in flight: the torque the mixer now makes up comes back from the integrators
    e = _lost(4, 1)
    u = np.full(4, af.mass_kg * G / 4)
    changed, dm = rc.accept(_report(e), ActuatorSetpoint(0, u), True)
    b = multirotor_effectiveness(af)
    assert changed and np.allclose(dm, b[:3] @ ((np.ones(4) - e) * u))
    relaxed = analyzers["quad_x4"].analyse(e)
    cmd = rc.step(1, _report(e), relaxed, dm, None)
    assert cmd.yaw_free and cmd.xy_gain == params["MC_RH_KXY"] and cmd.cutback_gain == 1.0
    np.testing.assert_allclose(cmd.integrator_shift_nm, dm * params["CA_SHIFT_K"])
    assert cmd.shift_bounded                                      # CA_SHIFT_BND 1, not full
    bias = -b[:2, 0] * af.mass_kg * G / 4 * params["MC_RH_BIAS"]  # the other way from rotor 1
    np.testing.assert_allclose(cmd.torque_bias_nm, bias)
    assert cmd.thrust_max_n < t_nom and cmd.tilt_max_rad <= np.radians(params["MC_RH_TILT"]) < tilt_nom
    # a parameter change reaches the next command through configure
    params.set("MC_RH_TILT", 10.0)
    rc.configure(params)
    assert rc.step(2, _report(e), relaxed, None, None).tilt_max_rad == pytest.approx(np.radians(10.0))
