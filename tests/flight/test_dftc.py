"""DFTC by bandwidth cutback (Zhu, Lawrence, Fisher, Shtessel, Hodel & Lu, "Direct Fault Tolerant
RLV Attitude Control - A Singular Perturbation Approach", AIAA GNC 2002): saturation depth a(t),
effective depth a_eff, cutback gain K_eff, the minimum-time indicator T_min and its abort, and
the mixer's direction policies. Unit tests on made-up inputs, then closed loop (lockstep,
seeded): an X8 whose front-right coaxial pair (motors 1 and 5) is at 10 % effectiveness, known
to the mixer, flown through aggressive OFFBOARD attitude steps with and without the cutback;
a healthy X8 in turbulence and a gust (no abort); the abort's debounce and fallback.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from ftcstack.allocation import ControlAllocator
from ftcstack.commander import Commander
from ftcstack.config import load_airframe
from ftcstack.fdd.actuators import ActuatorDiagnosis
from ftcstack.fdd.saturation import (AttainableTorque, EffectiveDepth, SaturationMonitor,
                                     bang_bang_time_s, cutback_gain)
from ftcstack.params import ParamStore
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import (AllocatorStatus, AttitudeSetpoint, LandedState, NavState,
                             StateEstimate, VirtualCommand)
from vehicles.base import ActuatorFault, ActuatorFaultKind, WindConfig, WorldConfig

# ----------------------------------------------------------------------------- made-up inputs

#: a toy mixer: 4 actuators in [0, 1]; Mx = u1 - u2, My = u3 - u4, Mz = 0, T = sum u
B_TOY = np.array([[1.0, -1.0, 0.0, 0.0],
                  [0.0, 0.0, 1.0, -1.0],
                  [0.0, 0.0, 0.0, 0.0],
                  [1.0, 1.0, 1.0, 1.0]])
U0, U1 = np.zeros(4), np.ones(4)


#: what the monitor reads of the allocator's status: B_eff and the bounds of its last step
_TOY_STATUS = AllocatorStatus(0, np.zeros(4), np.zeros(4), np.zeros(4, bool), np.zeros(4, bool),
                              np.zeros(4, bool), np.zeros(4, bool), True, 0,
                              b_effective=B_TOY, u_min=U0, u_max=U1)


def _monitor(params: ParamStore | None = None) -> SaturationMonitor:
    return SaturationMonitor(4, (0.01, 0.01, 0.02), 250.0, params or ParamStore())


def _cmd(mx: float, my: float, t: float = 2.0) -> VirtualCommand:
    return VirtualCommand(0, np.array([mx, my, 0.0, t]))


def test_attainable_torque_analytic_and_against_an_independent_lp() -> None:
    lp = AttainableTorque(4, (0, 1))
    # thrust free: |Mx| <= 1 and |My| <= 1 independently
    assert lp.max_torque_nm(B_TOY, U0, U1, np.array([1.0, 0.0])) == pytest.approx(1.0, abs=1e-7)
    d = np.array([1.0, 1.0]) / math.sqrt(2.0)
    assert lp.max_torque_nm(B_TOY, U0, U1, d) == pytest.approx(math.sqrt(2.0), abs=1e-7)
    # at a collective thrust of 3.5: u3 + u4 <= 2 forces u1 + u2 >= 1.5, so Mx <= 0.5
    lp_t = AttainableTorque(4, (0, 1), at_thrust=True)
    assert lp_t.max_torque_nm(B_TOY, U0, U1, np.array([1.0, 0.0]), 3.5) == pytest.approx(0.5, abs=1e-6)
    # a real airframe with a weak motor, random directions and thrusts, against scipy's HiGHS
    af = load_airframe("octo_x8_coax")
    b = ControlAllocator.from_airframe(af).b_nominal * np.array([0.3, 1, 1, 1, 0.3, 1, 1, 0.6])
    lo, hi = np.full(8, 0.06), np.full(8, 8.5)
    rng = np.random.default_rng(5)
    lp_free, lp_at = AttainableTorque(8, (0, 1)), AttainableTorque(8, (0, 1), at_thrust=True)
    for _ in range(40):
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        t = float(rng.uniform(15.0, 45.0))
        for at_t, solver in ((False, lp_free), (True, lp_at)):
            rows = [0, 1, 3] if at_t else [0, 1]
            a_eq = np.zeros((len(rows), 9))
            a_eq[:, :8] = b[rows]
            a_eq[:2, 8] = -d
            b_eq = np.zeros(len(rows))
            if at_t:
                b_eq[2] = t
            ref = linprog(np.r_[np.zeros(8), -1.0], A_eq=a_eq, b_eq=b_eq,
                          bounds=[(l, h) for l, h in zip(lo, hi)] + [(0.0, 1e3)])
            assert ref.status in (0, 2)                    # 2: not even zero torque at t
            want = ref.x[8] if ref.status == 0 else 0.0
            assert solver.max_torque_nm(b, lo, hi, d, t) == pytest.approx(want, abs=1e-5)
    assert lp_free.solves == lp_at.solves == 40


def test_depth_window_and_cutback_gain_on_made_up_inputs() -> None:
    params = ParamStore()
    r, win = params["FD_SAT_R"], params["FD_SAT_WIN"]
    mon = _monitor(params)
    n = int(round(win * 250.0))
    # a torque twice the attainable one along its direction: a = 2 for a full window
    for k in range(n):
        st = mon.step(k * 4000, _cmd(2.0, 0.0), _TOY_STATUS)
    assert st.depth == pytest.approx(2.0, rel=1e-6)
    assert st.depth_eff == pytest.approx(2.0 ** r, rel=1e-6)
    assert st.cutback_gain == pytest.approx(2.0 ** -r, rel=1e-6)
    # attainable (a = 0.5) for half a window: half of the window still holds 2^r
    for k in range(n, n + n // 2):
        st = mon.step(k * 4000, _cmd(0.5 / math.sqrt(2.0), 0.5 / math.sqrt(2.0)), _TOY_STATUS)
    assert st.depth == pytest.approx(0.5 / math.sqrt(2.0), rel=1e-6)   # |tau| 0.5 of sqrt(2)
    assert st.depth_eff == pytest.approx(0.5 * 2.0 ** r + 0.5 * st.depth ** r, rel=1e-6)
    # not flying (no demand): a = 0; a full window later nothing is left and K_eff = 1
    for k in range(n + n // 2, 3 * n):
        st = mon.step(k * 4000, None, None)
    assert st.depth == 0.0 and st.depth_eff == pytest.approx(0.0, abs=1e-12)
    assert st.cutback_gain == 1.0 and math.isnan(st.min_time_s)
    # intermittent saturation: a = 3 half of the time (duty cycle) -> a_eff = 0.5 * 3^r
    w = EffectiveDepth(1.0, 0.01, 3.0)
    for k in range(100):
        w.update(3.0 if k % 2 else 0.0)
    assert w.value == pytest.approx(0.5 * 27.0, rel=1e-9)
    assert cutback_gain(w.value) == pytest.approx(1.0 / 13.5)
    assert cutback_gain(0.9) == 1.0 and cutback_gain(50.0, k_min=0.2) == 0.2
    assert w.kappa(1.0) == 1.0 and w.kappa(0.5) < 0.5 and w.kappa(2.0) > 2.0
    with pytest.raises(ValueError):
        EffectiveDepth(1.0, 0.01, 1.0)          # r must exceed 1


def test_bang_bang_minimum_time() -> None:
    # rest to rest, symmetric: 2 sqrt(d / A) (J e'' = tau: A = tau / J)
    t = bang_bang_time_s(np.array([0.5]), np.array([0.0]), np.array([2.0]), np.array([2.0]))
    assert t[0] == pytest.approx(2.0 * math.sqrt(0.5 / 2.0))
    # asymmetric, moving away at first: the two phases end exactly at rest on the target
    d, v0, acc, brake = 0.7, -0.4, 3.0, 1.2
    total = float(bang_bang_time_s(np.array([d]), np.array([v0]), np.array([acc]), np.array([brake]))[0])
    # phase 1 accelerate to v_p, phase 2 brake: solve v_p from the times the formula implies
    for t1 in np.linspace(0.0, total, 20001):
        vp = v0 + acc * t1
        if vp > 0 and abs(t1 + vp / brake - total) < 2e-4:
            x = v0 * t1 + 0.5 * acc * t1 ** 2 + vp ** 2 / (2.0 * brake)
            assert x == pytest.approx(d, abs=2e-3)
            break
    else:
        pytest.fail("no consistent bang-bang switch for the formula's time")
    # overshooting (too fast to stop in time) takes longer than the same start at rest
    t_over = bang_bang_time_s(np.array([0.1]), np.array([2.0]), np.array([5.0]), np.array([5.0]))[0]
    assert t_over > 2.0 / 5.0
    # no authority: never; at the target and at rest: 0
    assert math.isinf(bang_bang_time_s(np.array([0.1]), np.array([0.0]), np.array([0.0]), np.array([1.0]))[0])
    assert bang_bang_time_s(np.array([0.0]), np.array([0.0]), np.array([1.0]), np.array([1.0]))[0] == 0.0


def test_direction_policies_in_the_mixer() -> None:
    af = load_airframe("quad_x4")
    eff = np.array([0.3, 1.0, 1.0, 1.0])
    lo, hi = np.full(4, 0.05), np.full(4, 8.0)
    v = np.array([-1.2, 0.9, 0.0, af.mass_kg * 9.80665])    # beyond reach in this direction
    results = {}
    for policy in (0, 1, 2):
        al = ControlAllocator.from_airframe(af)
        al.direction_policy = policy
        al.direction_weights = np.array([1.0, 0.5, 1.0])
        sp, st = al.step(0, v, lo, hi, eff)
        results[policy] = (st.achieved[:2], st)
    lp = AttainableTorque(4, (0, 1))
    b_eff = ControlAllocator.from_airframe(af).b_nominal * eff

    def cos(a: np.ndarray, b: np.ndarray) -> float:
        return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))

    tau = v[:2]
    s_star = lp.max_torque_nm(b_eff, lo, hi, tau / np.linalg.norm(tau))
    assert s_star < np.linalg.norm(tau)                               # truly unattainable
    ls, st0 = results[0]
    keep, st1 = results[1]
    assert cos(ls, tau) < 0.999                                       # LS bends the direction
    assert cos(keep, tau) > 1.0 - 1e-8                                 # preserved
    assert np.linalg.norm(keep) == pytest.approx(s_star, rel=1e-4)     # as far as attainable
    # anti-windup flags stay relative to the demand for every policy
    for _, st in results.values():
        assert st.limit_negative[0] and st.limit_positive[1]
    mt, _ = results[2]
    assert cos(mt, tau * np.array([1.0, 0.5])) > 1.0 - 1e-8             # the reweighted direction
    # an attainable demand is left alone by every policy
    small = np.array([0.1, -0.05, 0.0, af.mass_kg * 9.80665])
    for policy in (1, 2):
        al = ControlAllocator.from_airframe(af)
        al.direction_policy = policy
        _, st = al.step(0, small, lo, hi, eff)
        assert np.allclose(st.achieved[:2], small[:2], atol=1e-6) and math.isnan(al.direction_scale)


# ----------------------------------------------------------------------------- closed loop

class _KnownEffectiveness:
    """Test-only stand-in for the actuator FDD: reports a fixed, accepted effectiveness, so the
    mixer knows the plant's fault exactly (the DFTC under test, not the FDD)."""

    def __init__(self, effectiveness: np.ndarray) -> None:
        n = len(effectiveness)
        e = np.asarray(effectiveness, dtype=float)
        self.events: list[str] = []
        self._diag = ActuatorDiagnosis(False, False, (), 0.0, np.zeros(n), e, np.zeros(n), e,
                                       np.zeros(n, dtype=bool))

    def step(self, *args, **kwargs) -> ActuatorDiagnosis:  # noqa: ANN002, ANN003
        return self._diag


def _run_s(sim: SitlVehicle, seconds: float, each=None, stop=None) -> bool:  # noqa: ANN001
    for _ in range(int(round(seconds * 250))):
        sim.tick()
        if each is not None:
            each(sim)
        if stop is not None and stop(sim):
            return True
    return False


def _airborne(sim: SitlVehicle, alt_m: float) -> None:
    c = sim.autopilot.commander
    assert _run_s(sim, 10.0, stop=lambda s: s.autopilot.status.prearm_ok)
    sim.params.set("MPC_TKO_SPEED", 5.0)
    assert c.arm()[0] and c.takeoff(alt_m)[0]
    assert _run_s(sim, 30.0, stop=lambda s: c.landed_state == LandedState.IN_AIR
                  and -s.plant.truth().pos_ned_m[2] > alt_m - 0.5)
    _run_s(sim, 1.0)


def _q(roll: float, pitch: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return np.array([cr * cp, sr * cp, cr * sp, -sr * sp])


def _tilt(euler: np.ndarray) -> np.ndarray:
    """Roll/pitch (yaw 0) whose thrust axis is the vehicle's, from the true Euler angles: what
    the attitude loop tracks of a yaw-0 setpoint (reduced attitude), whatever the yaw."""
    ph, th, ps = (float(x) for x in euler)
    zn = math.cos(ph) * math.sin(th) * math.cos(ps) + math.sin(ph) * math.sin(ps)
    ze = math.cos(ph) * math.sin(th) * math.sin(ps) - math.sin(ph) * math.cos(ps)
    zd = math.cos(ph) * math.cos(th)
    return np.array([-math.asin(max(-1.0, min(1.0, ze))), math.atan2(zn, zd)])


def _steps_with_weak_pair(cutback: int, amp: float = 0.5, seed: int = 3) -> dict:
    """X8, motors 1 and 5 (front-right coaxial pair) at 10 %, known to the mixer; OFFBOARD
    diagonal tilt steps +-amp (roll -/pitch + needs the weak pair to brake), 1.5 s each. The
    DFTC abort is set to warn only (MC_DFTC_ABORT 0): this compares the controllers."""
    sim = SitlVehicle(load_airframe("octo_x8_coax"), WorldConfig(seed=seed))
    sim.params.set("MC_DFTC_EN", cutback)
    sim.params.set("MC_DFTC_ABORT", 0)
    ap, c = sim.autopilot, sim.autopilot.commander
    _airborne(sim, 20.0)
    eff = np.array([0.1, 1, 1, 1, 0.1, 1, 1, 1], dtype=float)
    for i in (0, 4):
        sim.plant.set_actuator_fault(ActuatorFault(i, ActuatorFaultKind.EFFECTIVENESS, 0.1))
    ap.fdd.actuators = _KnownEffectiveness(eff)
    hover = ap.hover_thrust_n
    sp = {"q": _q(0.0, 0.0), "t": hover}

    def stream(s: SitlVehicle) -> None:
        if s.ticks % 5 == 0:
            c.offboard_setpoint(s.now_us, attitude=AttitudeSetpoint(s.now_us, sp["q"], 0.0, sp["t"]))
    _run_s(sim, 1.0, stream)
    assert c.set_mode(NavState.OFFBOARD) == (True, "")
    out = {"overshoot": [], "flipped": False, "a_eff_max": 0.0, "k_min": 1.0, "t_min_max": 0.0,
           "alt_min": math.inf}
    u = np.array([-1.0, 1.0]) / math.sqrt(2.0)
    prev = 0.0
    for k, target in enumerate((amp, -amp, amp, -amp)):
        r, p = -target, target
        sp["q"], sp["t"] = _q(r, p), hover / (math.cos(r) * math.cos(p))
        worst = -math.inf
        for _ in range(int(1.5 * 250)):
            sim.tick()
            stream(sim)
            tr = sim.plant.truth()
            along = float(_tilt(tr.euler_rad) @ u)          # tilt along the step axis (rad)
            worst = max(worst, (along - math.sqrt(2.0) * target) * math.copysign(1.0, target - prev))
            fr = ap.fault_report
            out["a_eff_max"] = max(out["a_eff_max"], fr.saturation_depth_eff)
            out["k_min"] = min(out["k_min"], fr.cutback_gain)
            out["t_min_max"] = max(out["t_min_max"], fr.min_time_s)
            out["alt_min"] = min(out["alt_min"], -float(tr.pos_ned_m[2]))
            tilt = math.acos(max(-1.0, min(1.0, math.cos(tr.euler_rad[0]) * math.cos(tr.euler_rad[1]))))
            if tilt > math.radians(80.0) or tr.on_ground:
                out["flipped"] = True
                break
        out["overshoot"].append(worst)
        prev = target
        if out["flipped"]:
            break
    out["dftc_events"] = [t for _, t in sim.log.events if t.startswith("DFTC")]
    out["nav"] = c.nav_state
    return out


def test_cutback_removes_the_overshoot_of_a_weak_x8() -> None:
    """With authority short of the demand, the shipped controller without the cutback (the
    allocator's anti-windup flags still on) overshoots every braking step by ~0.65 rad; with
    it, once a_eff has seen the saturation (the first braking step is the same in both: the
    cutback acts on history), the outer loop is slowed (K_eff < 1) and the repeated step
    overshoots by less than a third of that."""
    off = _steps_with_weak_pair(cutback=0, amp=0.5)
    on = _steps_with_weak_pair(cutback=1, amp=0.5)
    print("cutback off", off)
    print("cutback on ", on)
    for run in (off, on):
        assert not run["flipped"] and len(run["overshoot"]) == 4, run
    # both saw the same deep saturation (the depth is computed either way); the cut applied it
    assert off["a_eff_max"] > 1.5 and on["a_eff_max"] > 1.0
    assert on["k_min"] < 0.7 and off["k_min"] < 0.7
    # steps 2 and 4 brake with the weak pair; step 2 comes before any saturation history
    assert abs(off["overshoot"][1] - on["overshoot"][1]) < 0.05
    assert off["overshoot"][1] > 0.4 and off["overshoot"][3] > 0.4, off
    assert on["overshoot"][3] < 0.2 and off["overshoot"][3] > 3.0 * on["overshoot"][3], on
    assert on["alt_min"] > 15.0, on
    # the abort (warn only here) sees the authority short of the task: without the cutback it
    # says so; the task went on in OFFBOARD either way
    assert off["t_min_max"] > ParamStore()["MC_DFTC_TMIN"], off
    assert any("task at risk" in t for t in off["dftc_events"]), off
    for run in (off, on):
        assert run["nav"] == NavState.OFFBOARD


def _fast_steps(weak_e: float, abort: int, seed: int = 3, amp: float = 0.5,
                half_s: float = 0.5, steps: int = 12) -> dict:
    """X8 hovering at 20 m, then OFFBOARD diagonal tilt steps +-amp every ``half_s`` (an
    aggressive task); motors 1 and 5 (a coaxial pair) at ``weak_e``, known to the mixer
    (1.0 = healthy). The stream stops when the commander leaves OFFBOARD (an abort); the flight
    then goes on until the vehicle is disarmed or 90 s have passed."""
    sim = SitlVehicle(load_airframe("octo_x8_coax"), WorldConfig(seed=seed))
    sim.params.set("MC_DFTC_ABORT", abort)
    ap, c = sim.autopilot, sim.autopilot.commander
    _airborne(sim, 20.0)
    eff = np.array([weak_e, 1, 1, 1, weak_e, 1, 1, 1], dtype=float)
    if weak_e < 1.0:
        for i in (0, 4):
            sim.plant.set_actuator_fault(ActuatorFault(i, ActuatorFaultKind.EFFECTIVENESS, weak_e))
    ap.fdd.actuators = _KnownEffectiveness(eff)
    hover = ap.hover_thrust_n
    sp = {"q": _q(0.0, 0.0), "t": hover, "on": True}

    def stream(s: SitlVehicle) -> None:
        if sp["on"] and s.ticks % 5 == 0:
            c.offboard_setpoint(s.now_us, attitude=AttitudeSetpoint(s.now_us, sp["q"], 0.0, sp["t"]))
    _run_s(sim, 1.0, stream)
    assert c.set_mode(NavState.OFFBOARD) == (True, "")
    home = sim.plant.truth().pos_ned_m.copy()
    out = {"t_min": [], "alt_min": math.inf, "abort_s": math.nan}
    t0 = sim.t_s
    for k in range(steps):
        target = amp if k % 2 == 0 else -amp
        sp["q"], sp["t"] = _q(-target, target), hover / (math.cos(target) ** 2)
        for _ in range(int(half_s * 250)):
            sim.tick()
            stream(sim)
            out["t_min"].append(ap.fault_report.min_time_s)
            out["alt_min"] = min(out["alt_min"], -float(sim.plant.truth().pos_ned_m[2]))
            if c.nav_state != NavState.OFFBOARD and sp["on"]:
                sp["on"] = False
                out["abort_s"] = sim.t_s - t0
        if not sp["on"]:
            break
    out["nav_after_task"] = c.nav_state
    sp["on"] = False
    _run_s(sim, 90.0, stop=lambda s: not s.autopilot.commander.armed)
    tr = sim.plant.truth()
    out["armed"] = c.armed
    out["landed_from_home_m"] = float(np.hypot(*(tr.pos_ned_m[:2] - home[:2])))
    out["dftc_events"] = [t for _, t in sim.log.events if t.startswith("DFTC")]
    out["t_min_max"] = float(np.nanmax(out["t_min"]))
    del out["t_min"]
    return out


def test_abort_fires_in_flight_only_when_the_authority_is_short_of_the_task() -> None:
    """The same aggressive task (diagonal +-0.5 rad tilt steps every 0.5 s for 6 s) flown by a
    healthy X8 and by one whose coaxial pair 1/5 is at 10 % (full control at hover by the
    attainable set: no degraded landing). Healthy: T_min stays at a fraction of MC_DFTC_TMIN, no
    abort, the task is flown to its end. Weak: T_min stays over MC_DFTC_TMIN for MC_DFTC_TDEB,
    the commander aborts to Return within the first steps, the vehicle returns and lands at
    home without losing height on the way; with the abort set to warn only, the same task goes
    on and the vehicle drops several metres as it fails to brake."""
    thr = ParamStore()["MC_DFTC_TMIN"]
    healthy = _fast_steps(1.0, abort=1)
    weak = _fast_steps(0.1, abort=1)
    weak_warn = _fast_steps(0.1, abort=0)
    print("healthy", healthy)
    print("weak, abort RTL", weak)
    print("weak, warn only", weak_warn)
    assert healthy["t_min_max"] < 0.6 * thr and not healthy["dftc_events"], healthy
    assert healthy["nav_after_task"] == NavState.OFFBOARD and math.isnan(healthy["abort_s"])
    assert weak["dftc_events"] and "aborting: RTL" in weak["dftc_events"][0], weak
    assert weak["abort_s"] < 3.0 and weak["nav_after_task"] == NavState.AUTO_RTL, weak
    assert not weak["armed"] and weak["landed_from_home_m"] < 1.0, weak
    assert weak["alt_min"] > 19.0, weak
    assert weak_warn["dftc_events"] and "task at risk" in weak_warn["dftc_events"][0]
    assert weak_warn["nav_after_task"] == NavState.OFFBOARD
    assert weak_warn["alt_min"] < weak["alt_min"] - 4.0, weak_warn


def test_no_abort_in_turbulence_and_a_gust_and_the_abort_logic_is_debounced() -> None:
    """Healthy X8 holding position through turbulence and a 1-cos gust: T_min stays far below
    the threshold, K_eff = 1, no abort. Then the commander's abort check, fed made-up T_min:
    a momentary excursion (shorter than MC_DFTC_TDEB) never aborts; a sustained one returns
    (STATUSTEXT) after the debounce, measured on the simulated clock."""
    wind = WindConfig(steady_ned_m_s=(3.0, 0.0, 0.0), turbulence_std_m_s=1.5,
                      gust_start_s=22.0, gust_duration_s=2.0, gust_peak_ned_m_s=(0.0, 8.0, 0.0))
    sim = SitlVehicle(load_airframe("octo_x8_coax"), WorldConfig(seed=8, wind=wind))
    c = sim.autopilot.commander
    _airborne(sim, 10.0)
    t_min, k_min = [], []

    def watch(s: SitlVehicle) -> None:
        t_min.append(s.autopilot.fault_report.min_time_s)
        k_min.append(s.autopilot.fault_report.cutback_gain)
    _run_s(sim, max(0.0, 26.0 - sim.t_s), watch)
    assert sim.t_s > 25.0
    thr = sim.params["MC_DFTC_TMIN"]
    print("T_min max", np.nanmax(t_min), "K_eff min", min(k_min))
    assert np.nanmax(t_min) < 0.25 * thr and min(k_min) == 1.0
    assert not [t for _, t in sim.log.events if t.startswith("DFTC")]
    assert c.nav_state == NavState.AUTO_LOITER and c.landed_state == LandedState.IN_AIR

    # the abort check itself (the loop is paused: only the commander sees these numbers)
    deb_s = sim.params["MC_DFTC_TDEB"]
    now = sim.now_us
    c.events.clear()
    for k in range(int(0.8 * deb_s / 0.02)):             # a momentary 3 s excursion
        now += 20_000
        c.dftc_check(now, 3.0 * thr)
    c.dftc_check(now + 20_000, float("nan"))
    now += 20_000
    assert c.nav_state == NavState.AUTO_LOITER and not c.events
    start = now
    while c.nav_state == NavState.AUTO_LOITER and now - start < 5_000_000:
        now += 20_000
        c.dftc_check(now, 1.6 * thr)
    latency_s = (now - start) * 1e-6
    assert c.nav_state == NavState.AUTO_RTL, c.events
    assert deb_s <= latency_s <= deb_s + 0.05, latency_s
    assert c.failsafe == "dftc"
    assert c.events and c.events[0].startswith(f"DFTC: T_min {1.6 * thr:.1f} s > {thr:.1f} s, aborting: RTL")


def _estimate(valid: bool) -> StateEstimate:
    z = np.zeros(3)
    return StateEstimate(0, np.array([1.0, 0.0, 0.0, 0.0]), z, np.array([0.0, 0.0, -10.0]), z, z,
                         z, z, z, z, z, z, valid)


def test_abort_lands_when_a_return_is_impossible() -> None:
    """MC_DFTC_ABORT = 1 falls back to Land without a valid position; 0 only warns."""
    params = ParamStore()
    c = Commander(params, 20.0)
    c.armed = True
    c.landed_state = LandedState.IN_AIR
    c.nav_state = NavState.AUTO_LOITER
    c._est = _estimate(valid=False)                     # no position: no return possible
    for k in range(100):
        c.dftc_check(k * 20_000, 5.0)
    assert c.nav_state == NavState.AUTO_LAND and "aborting: Land" in " ".join(c.events)
    params.set("MC_DFTC_ABORT", 0)
    c2 = Commander(params, 20.0)
    c2.armed, c2.landed_state, c2.nav_state = True, LandedState.IN_AIR, NavState.AUTO_LOITER
    c2._est = _estimate(valid=True)
    for k in range(100):
        c2.dftc_check(k * 20_000, 5.0)
    assert c2.nav_state == NavState.AUTO_LOITER and "task at risk" in " ".join(c2.events)
