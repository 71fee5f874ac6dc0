"""Commander unit tests: made-up estimates with advancing time (no plant, no loop)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftcstack.commander import Commander, MissionItem, Segment
from ftcstack.params import ParamStore
from ftcstack.topics import LandedState, NavState, StateEstimate

G = 9.80665


def _est(t_us: int, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), valid=True, yaw=0.3) -> StateEstimate:
    z3 = np.zeros(3)
    return StateEstimate(t_us, np.array([1.0, 0, 0, 0]), z3, np.array(pos, float), np.array(vel, float),
                         z3, z3, z3, np.full(3, 0.2), np.full(3, 0.05), np.full(3, 0.01),
                         np.array([0.0, 0.0, yaw]), valid)


def test_segment_profile_trapezoid() -> None:
    seg = Segment(0, np.zeros(3), np.array([10.0, 0, 0]), 2.0, 1.0)
    assert seg.duration_s() == pytest.approx(2 * 2.0 + (10 - 4.0) / 2.0)
    s, v, a = seg.profile(1.0)
    assert (s, v, a) == pytest.approx((0.5, 1.0, 1.0))
    s, v, a = seg.profile(4.0)
    assert (s, v, a) == pytest.approx((2.0 + 2 * 2.0, 2.0, 0.0))
    s, v, _ = seg.profile(seg.duration_s() + 1)
    assert (s, v) == pytest.approx((10.0, 0.0))
    # triangle profile when too short to reach the speed
    short = Segment(0, np.zeros(3), np.array([1.0, 0, 0]), 5.0, 1.0)
    assert short.duration_s() == pytest.approx(2.0)
    assert short.profile(1.0)[1] == pytest.approx(1.0)


def test_arming_needs_a_valid_estimate() -> None:
    c = Commander(ParamStore(), 2.0 * G)
    c.update_estimate(0, _est(0, valid=False))
    ok, why = c.arm()
    assert not ok and "estimator" in why
    c.update_estimate(10_000, _est(10_000))
    assert c.arm() == (True, "")
    assert c.armed and c.arm_time_us == 10_000


def test_takeoff_hold_goto_land_sequence() -> None:
    params = ParamStore()
    params.set("COM_SPOOLUP_TIME", 0.0)
    c = Commander(params, 2.0 * G)
    c.update_estimate(0, _est(0))
    assert c.takeoff(5.0)[0] is False  # not armed
    c.arm()
    assert c.takeoff(5.0) == (True, "")
    assert c.nav_state == NavState.AUTO_TAKEOFF and c.landed_state == LandedState.TAKEOFF
    t = 0
    sp = None
    # follow the setpoint perfectly
    pos = np.zeros(3)
    while c.nav_state == NavState.AUTO_TAKEOFF and t < 20_000_000:
        t += 20_000
        sp = c.step(t, _est(t, pos=pos), 2.0 * G)
        assert sp is not None
        pos = sp.pos_ned_m.copy()
        assert -sp.vel_ned_m_s[2] <= params["MPC_TKO_SPEED"] + 1e-9
    assert c.landed_state == LandedState.IN_AIR and c.nav_state == NavState.AUTO_LOITER
    assert pos[2] == pytest.approx(-5.0)
    assert c.goto(np.array([10.0, 0.0, np.nan]), speed_m_s=2.0)[0]
    vmax = 0.0
    for _ in range(600):
        t += 20_000
        sp = c.step(t, _est(t, pos=pos), 2.0 * G)
        pos = sp.pos_ned_m.copy()
        vmax = max(vmax, float(np.linalg.norm(sp.vel_ned_m_s)))
    assert pos == pytest.approx([10.0, 0.0, -5.0])
    assert vmax == pytest.approx(2.0)
    assert c.land()[0] and c.nav_state == NavState.AUTO_LAND
    sp = c.step(t + 20_000, _est(t + 20_000, pos=pos), 2.0 * G)
    assert math.isnan(sp.pos_ned_m[2]) and sp.vel_ned_m_s[2] > 0
    # on the ground: no vertical speed and low thrust for LNDMC_TRIG_TIME -> landed -> disarm
    t += 40_000
    ground = np.array([10.0, 0.0, 0.0])
    while c.armed and t < 60_000_000:
        t += 20_000
        c.step(t, _est(t, pos=ground), 0.1 * 2.0 * G)
    assert not c.armed and c.landed_state == LandedState.ON_GROUND
    assert any("Landing detected" in e for e in c.events)


def test_no_landing_detected_while_thrust_is_high() -> None:
    c = Commander(ParamStore(), 2.0 * G)
    c.update_estimate(0, _est(0))
    c.arm()
    c.takeoff(3.0)
    c.landed_state = LandedState.IN_AIR
    c.land()
    t = 0
    for _ in range(500):
        t += 20_000
        c.step(t, _est(t, pos=(0, 0, -3.0)), 2.0 * G)  # hovering at full hover thrust
    assert c.armed and c.landed_state == LandedState.LANDING


def test_mission_runs_items_in_order() -> None:
    params = ParamStore()
    params.set("COM_SPOOLUP_TIME", 0.0)
    c = Commander(params, 2.0 * G)
    c.update_estimate(0, _est(0))
    c.arm()
    c.takeoff(2.0)
    c.landed_state = LandedState.IN_AIR
    c.nav_state = NavState.AUTO_LOITER
    c._segment = None
    c._hold_pos = np.array([0.0, 0.0, -2.0])
    items = [MissionItem((3.0, 0.0, -2.0), speed_m_s=1.0), MissionItem((3.0, 3.0, -2.0), speed_m_s=1.0)]
    c.set_mission(items)
    assert c.start_mission()[0]
    seen = []
    t = 0
    pos = np.array([0.0, 0.0, -2.0])
    while not c.mission_finished and t < 60_000_000:
        t += 20_000
        sp = c.step(t, _est(t, pos=pos), 2.0 * G)
        pos = sp.pos_ned_m.copy()
        if not seen or seen[-1] != c.mission_seq:
            seen.append(c.mission_seq)
    assert seen == [0, 1] and c.mission_finished
    assert pos == pytest.approx([3.0, 3.0, -2.0])


def test_takeoff_waits_for_spool_up() -> None:
    params = ParamStore()
    c = Commander(params, 2.0 * G)
    c.update_estimate(0, _est(0))
    c.arm()
    c.takeoff(5.0)
    spool_us = int(params["COM_SPOOLUP_TIME"] * 1e6)
    t = 0
    while t < spool_us - 20_000:
        t += 20_000
        assert c.step(t, _est(t), 0.0) is None  # motors ramp to idle, no control yet
    t = spool_us + 500_000
    sp = c.step(t, _est(t), 2.0 * G)
    assert sp is not None and -sp.vel_ned_m_s[2] > 0.1  # climbing 0.5 s after spool-up


def test_landed_vehicle_gets_no_setpoint() -> None:
    params = ParamStore()
    params.set("COM_SPOOLUP_TIME", 0.0)
    params.set("COM_DISARM_LAND", 10.0)
    c = Commander(params, 2.0 * G)
    c.update_estimate(0, _est(0))
    c.arm()
    c.takeoff(3.0)
    c.landed_state = LandedState.IN_AIR
    c.land()
    t = 0
    while c.landed_state != LandedState.ON_GROUND and t < 30_000_000:
        t += 20_000
        c.step(t, _est(t), 0.1 * 2.0 * G)
    assert c.landed_state == LandedState.ON_GROUND and c.armed
    t += 20_000
    assert c.step(t, _est(t), 0.1 * 2.0 * G) is None
