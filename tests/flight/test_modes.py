"""Closed-loop mode and failsafe behaviour (plant + full stack, lockstep), driven through the
commander as the MAVLink endpoint drives it."""

from __future__ import annotations

import math

import numpy as np

from ftcstack.commander import MissionItem
from ftcstack.config import load_airframe
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import LandedState, NavState, TrajectorySetpoint
from vehicles.base import WorldConfig

NAN = float("nan")


def _sim(seed: int = 11) -> SitlVehicle:
    return SitlVehicle(load_airframe("quad_x4"), WorldConfig(seed=seed))


def _until(sim: SitlVehicle, cond, max_s: float, every=None) -> bool:
    for _ in range(int(max_s * 250)):
        sim.tick()
        if every is not None:
            every(sim)
        if cond(sim):
            return True
    return False


def _airborne(sim: SitlVehicle, alt: float = 5.0) -> None:
    c = sim.autopilot.commander
    assert _until(sim, lambda s: s.autopilot.status.prearm_ok, 10.0)
    assert c.arm() == (True, "")
    assert c.takeoff(alt)[0]
    assert _until(sim, lambda s: c.landed_state == LandedState.IN_AIR, 30.0)


def test_return_climbs_to_rtl_alt_flies_home_and_lands() -> None:
    sim = _sim()
    c = sim.autopilot.commander
    sim.params.set("RTL_RETURN_ALT", 12.0)
    _airborne(sim, 5.0)
    c.goto(np.array([15.0, 5.0, -5.0]), speed_m_s=4.0)
    assert _until(sim, lambda s: np.linalg.norm(s.plant.truth().pos_ned_m[:2] - [15, 5]) < 0.3, 30.0)
    assert c.return_to_launch() == (True, "")
    max_alt = [0.0]
    far = [0.0]

    def watch(s: SitlVehicle) -> None:
        tr = s.plant.truth()
        max_alt[0] = max(max_alt[0], -tr.pos_ned_m[2])
        if max_alt[0] < 11.0:             # still climbing: must not have flown home yet
            far[0] = max(far[0], float(np.linalg.norm(tr.pos_ned_m[:2] - [15, 5])))
    assert _until(sim, lambda s: not s.autopilot.commander.armed, 90.0, watch)
    tr = sim.plant.truth()
    assert 11.7 < max_alt[0] < 12.5, max_alt
    assert far[0] < 1.0, far          # climbed above the start point before returning
    assert np.linalg.norm(tr.pos_ned_m[:2]) < 1.0 and tr.on_ground


def test_offboard_needs_a_stream_flies_velocity_and_fails_safe_when_it_stops() -> None:
    sim = _sim(12)
    c = sim.autopilot.commander
    _airborne(sim, 5.0)
    ok, why = c.set_mode(NavState.OFFBOARD)
    assert not ok and "streaming" in why
    start = sim.plant.truth().pos_ned_m.copy()

    def stream(s: SitlVehicle) -> None:
        if s.ticks % 12 == 0:   # ~20 Hz
            c.offboard_setpoint(s.now_us, trajectory=TrajectorySetpoint(
                s.now_us, np.full(3, NAN), np.array([1.0, 0.0, 0.0]), np.full(3, NAN), NAN, NAN))
    _until(sim, lambda s: False, 0.3, stream)
    assert c.set_mode(NavState.OFFBOARD) == (True, "")
    _until(sim, lambda s: False, 4.0, stream)
    moved = sim.plant.truth().pos_ned_m - start
    assert 2.5 < moved[0] < 4.5 and abs(moved[2]) < 0.3, moved
    # the stream stops: COM_OF_LOSS_T later the failsafe (COM_OBL_ACT 0 = Land) lands it
    assert _until(sim, lambda s: c.nav_state == NavState.AUTO_LAND, 2.0)
    assert c.failsafe == "offboard lost"
    assert _until(sim, lambda s: not c.armed, 40.0)


def test_data_link_loss_returns_when_configured() -> None:
    sim = _sim(13)
    c = sim.autopilot.commander
    sim.params.set("NAV_DLL_ACT", 2)
    sim.params.set("RTL_RETURN_ALT", 6.0)
    _airborne(sim, 5.0)
    c.goto(np.array([8.0, 0.0, -5.0]))
    _until(sim, lambda s: False, 6.0)
    c.set_datalink(True)
    assert c.nav_state == NavState.AUTO_RTL and "Data link lost" in " ".join(c.events)
    assert _until(sim, lambda s: not c.armed, 60.0)
    assert np.linalg.norm(sim.plant.truth().pos_ned_m[:2]) < 1.0


def test_geofence_breach_triggers_the_action() -> None:
    sim = _sim(14)
    c = sim.autopilot.commander
    sim.params.set("GF_MAX_HOR_DIST", 6.0)
    sim.params.set("GF_ACTION", 2)      # Hold
    _airborne(sim, 4.0)
    c.goto(np.array([20.0, 0.0, -4.0]), speed_m_s=3.0)
    assert _until(sim, lambda s: c.fence_breached, 20.0)
    assert c.nav_state == NavState.AUTO_LOITER and c.failsafe == "geofence"
    _until(sim, lambda s: False, 5.0)
    assert np.linalg.norm(sim.plant.truth().pos_ned_m[:2]) < 9.0   # stopped near the fence


def test_mission_started_on_the_ground_takes_off_flies_and_returns() -> None:
    sim = _sim(15)
    c = sim.autopilot.commander
    sim.params.set("RTL_RETURN_ALT", 5.0)
    assert _until(sim, lambda s: s.autopilot.status.prearm_ok, 10.0)
    c.set_mission([MissionItem((NAN, NAN, -5.0), kind="takeoff"),
                   MissionItem((6.0, 0.0, -5.0), speed_m_s=3.0),
                   MissionItem((6.0, 6.0, -5.0), speed_m_s=3.0, hold_s=1.0),
                   MissionItem((NAN, NAN, NAN), kind="rtl")])
    assert c.set_mode(NavState.AUTO_MISSION) == (True, "")
    ok, why = c.arm()
    assert not ok and "Hold" in why                 # PX4: no arming in Mission unless forced
    assert c.arm(force=True) == (True, "")
    assert c.start_mission() == (True, "")
    assert _until(sim, lambda s: not c.armed, 90.0)
    assert c.reached == [0, 1, 2, 3]
    assert np.linalg.norm(sim.plant.truth().pos_ned_m[:2]) < 1.0


def test_position_mode_sticks_move_and_centred_sticks_hold() -> None:
    sim = _sim(16)
    c = sim.autopilot.commander
    _airborne(sim, 5.0)
    assert c.set_mode(NavState.POSCTL) == (True, "")
    start = sim.plant.truth().pos_ned_m.copy()
    _until(sim, lambda s: False, 3.0, lambda s: c.manual_control(s.now_us, 0.3, 0.0, 0.5, 0.0))
    moved = sim.plant.truth().pos_ned_m - start
    assert moved[0] > 3.0 and abs(moved[2]) < 0.5, moved
    _until(sim, lambda s: False, 3.0, lambda s: c.manual_control(s.now_us, 0.0, 0.0, 0.5, 0.0))
    p1 = sim.plant.truth().pos_ned_m.copy()
    _until(sim, lambda s: False, 3.0, lambda s: c.manual_control(s.now_us, 0.0, 0.0, 0.5, 0.0))
    assert np.linalg.norm(sim.plant.truth().pos_ned_m - p1) < 0.3


def test_stabilized_sticks_command_tilt() -> None:
    sim = _sim(17)
    c = sim.autopilot.commander
    _airborne(sim, 8.0)
    assert c.set_mode(NavState.STABILIZED) == (True, "")
    _until(sim, lambda s: False, 0.6, lambda s: c.manual_control(s.now_us, 0.0, 0.5, 0.5, 0.0))
    roll = math.degrees(sim.plant.truth().euler_rad[0])
    assert 12.0 < roll < 22.0, roll    # half stick = half of MPC_MAN_TILT_MAX (35 deg)
    c.set_mode(NavState.AUTO_LOITER)
    _until(sim, lambda s: False, 3.0)
    assert abs(math.degrees(sim.plant.truth().euler_rad[0])) < 3.0


def test_kill_disarms_in_flight() -> None:
    sim = _sim(18)
    c = sim.autopilot.commander
    _airborne(sim, 3.0)
    assert c.disarm()[0] is False
    assert c.kill() == (True, "")
    assert not c.armed
    sim.tick()
    assert np.all(np.isnan(sim.autopilot.command.command))


def test_mission_land_item_is_reached_at_touchdown() -> None:
    sim = _sim(19)
    c = sim.autopilot.commander
    _airborne(sim, 4.0)
    c.set_mission([MissionItem((4.0, 0.0, -4.0), speed_m_s=3.0),
                   MissionItem((4.0, 0.0, NAN), kind="land")])
    assert c.start_mission() == (True, "")
    assert _until(sim, lambda s: c._landing, 30.0)          # descending on the land item
    assert c.reached == [0]                                   # not yet: still in the air
    assert _until(sim, lambda s: c.landed_state == LandedState.ON_GROUND, 40.0)
    assert c.reached == [0, 1]
    assert _until(sim, lambda s: not c.armed, 10.0)
