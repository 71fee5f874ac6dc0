"""MAV_CMD handlers (COMMAND_LONG and COMMAND_INT), PX4 semantics: the commands every vehicle
answers (:data:`CORE_COMMANDS`: messages on request, message intervals) and the multirotor's
(:data:`MULTIROTOR_COMMANDS`, through its :class:`~ftcstack.mavlink.vehicle_view.MultirotorView`).

A handler ``(ep, ls, p, frame)`` returns ``(MAV_RESULT, reason)``; the endpoint sends the
COMMAND_ACK (from 1/1 to the sender, in the same tick) and a STATUSTEXT with the reason when
there is one. ``p`` is params 1..7 (for COMMAND_INT, 5/6 are already degrees and 7 the z).
Unset params may be NaN (PX4 style) or 0 (MAVProxy/ArduPilot style): both are accepted.
Every handler is idempotent, so a retried command (MAVSDK resends after 0.5 s) is harmless.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.vehicle_view import MultirotorView
from ftcstack.mavlink.wire import MODE_BY_MAIN_SUB, CommandHandler, LinkContext, LinkState
from ftcstack.topics import LandedState, NavState

Ctx = LinkContext[MultirotorView]

ACCEPTED, DENIED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED
UNSUPPORTED, TEMP_REJECTED = M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_TEMPORARILY_REJECTED
FORCE_ARM, KILL = 2989, 21196


def _unset(x: float) -> bool:
    return not math.isfinite(x) or x == 0.0


def _result(ok_reason: tuple[bool, str], deny: int = DENIED) -> tuple[int, str]:
    ok, reason = ok_reason
    return (ACCEPTED, "") if ok else (deny, reason)


def _arm_disarm(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    v = ep.view
    arm, force = p[0], p[1]
    if arm == 1.0:
        ok, why = v.arm(force == FORCE_ARM)
        if ok:
            return ACCEPTED, ""
        return (TEMP_REJECTED if "not ready" in why or "accuracy" in why or "converged" in why
                else DENIED), why
    if arm == 0.0:
        if force == KILL:
            return _result(v.kill())
        return _result(v.disarm(force == FORCE_ARM))
    return DENIED, f"Arm/disarm: param1 must be 0 or 1, got {arm!r}"


def _alt_above_home(ep: Ctx, z: float, frame: int | None) -> float:
    """NAV_TAKEOFF altitude: AMSL for COMMAND_LONG/GLOBAL frames, relative for *_RELATIVE_ALT."""
    if frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        return z
    return z - ep.view.home_alt_amsl()


def _takeoff(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    v = ep.view
    st = v.flight_state()
    if st.landed_state == LandedState.TAKEOFF and st.nav_state == NavState.AUTO_TAKEOFF:
        return ACCEPTED, ""                         # a retry while already climbing
    if not v.has_origin():
        return TEMP_REJECTED, "Takeoff denied: no position fix yet"
    alt = float("nan")
    if math.isfinite(p[6]) and not (frame is None and p[6] == 0.0):   # 0 = unset (MAVProxy)
        alt = _alt_above_home(ep, p[6], frame)
        if not 0.5 <= alt <= 1000.0:
            return DENIED, f"Takeoff denied: altitude {alt:.1f} m above home out of range"
    return _result(v.takeoff(alt))


def _land(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    st = ep.view.flight_state()
    if st.nav_state == NavState.AUTO_LAND and st.armed:
        return ACCEPTED, ""
    return _result(ep.view.land())


def _return_to_launch(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    st = ep.view.flight_state()
    if st.nav_state == NavState.AUTO_RTL and st.armed:
        return ACCEPTED, ""
    return _result(ep.view.return_to_launch())


def _set_mode(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    base = int(p[0]) if math.isfinite(p[0]) else 0
    if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return DENIED, "Set mode: only PX4 custom modes (base_mode bit 1) are supported"
    main = int(p[1]) if math.isfinite(p[1]) else -1
    sub = int(p[2]) if math.isfinite(p[2]) else 0
    state = MODE_BY_MAIN_SUB.get((main, sub))
    if state is None:
        return DENIED, f"Set mode: unknown PX4 mode {main}/{sub}"
    return _result(request_mode(ep.view, state))


def request_mode(v: MultirotorView, state: NavState) -> tuple[bool, str]:
    """A mode change from a ground tool (DO_SET_MODE, SET_MODE, DO_PAUSE_CONTINUE), with PX4's
    Mission semantics on top of the commander's ``set_mode``:

    * Mission while armed on the ground starts the mission (takeoff first): MAVSDK's
      ``start_mission()`` is exactly this mode switch after ``arm()``;
    * Mission again after a pause (Hold) in flight resumes at the current item, not item 0:
      MAVSDK's ``pause_mission()`` / ``start_mission()``."""
    st = v.flight_state()
    if state == NavState.AUTO_MISSION and st.mission_count and st.armed and st.nav_state != state:
        if st.landed_state == LandedState.ON_GROUND:
            return v.start_mission(0)
        if not st.mission_finished and 0 < st.mission_seq < st.mission_count:
            return v.start_mission(st.mission_seq)
    return v.set_mode(state)


def _global_to_local(ep: Ctx, lat: float, lon: float, alt: float,
                     frame: int | None) -> np.ndarray | None:
    """NED target; NaN/0 lat-lon keep the current position, NaN alt keeps the current height."""
    v = ep.view
    if not v.has_origin():
        return None
    est = v.estimate()
    cur = est.pos_ned_m if est is not None else np.zeros(3)
    out = np.array(cur, float)
    if not (_unset(lat) and _unset(lon)):
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError("latitude/longitude out of range")
        ned = v.geodetic_to_ned(lat, lon, v.origin_alt_amsl_m())
        out[0], out[1] = ned[0], ned[1]
    if math.isfinite(alt):
        if frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt = alt + v.home_alt_amsl()
        height = alt - v.home_alt_amsl()
        if not -100.0 <= height <= 10000.0:
            raise ValueError(f"altitude {alt:g} m AMSL is {height:g} m from home (allowed -100..10000)")
        out[2] = v.origin_alt_amsl_m() - alt
    return out


def _reposition(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    try:
        target = _global_to_local(ep, p[4], p[5], p[6], frame)
    except ValueError as err:
        return DENIED, f"Reposition denied: {err}"
    if target is None:
        return TEMP_REJECTED, "Reposition denied: no position fix yet"
    # PX4 reads DO_REPOSITION param4 as yaw in *radians* (navigator: rep->current.yaw =
    # param4), and MAVSDK's goto_location sends to_rad_from_deg(yaw_deg) to match it
    yaw = math.remainder(p[3], math.tau) if math.isfinite(p[3]) else float("nan")
    speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else float("nan")
    return _result(ep.view.goto(target, yaw, speed))


def _orbit(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    """MAV_CMD_DO_ORBIT: p1 radius (m; > 0 clockwise, < 0 anticlockwise; NaN 10 m or the
    present orbit's), p2 tangential speed (m/s; NaN 1 m/s or the present), p3 yaw behaviour
    (only "hold heading" is flown: PX4's other choices point the nose), p4 orbits (0 = until
    told otherwise), p5/p6 centre (NaN: the present position, or the present orbit's centre),
    p7 altitude (NaN: the present)."""
    o = ep.view.orbit_state()
    radius = p[0] if math.isfinite(p[0]) and p[0] != 0.0 else (
        math.copysign(o.radius_m, o.speed_m_s) if o is not None else 10.0)
    speed = abs(p[1]) if math.isfinite(p[1]) and p[1] != 0.0 else (
        abs(o.speed_m_s) if o is not None else 1.0)
    if _unset(p[4]) and _unset(p[5]) and o is not None:
        lat = lon = float("nan")
        keep_centre = True
    else:
        lat, lon, keep_centre = p[4], p[5], False
    try:
        centre = _global_to_local(ep, lat, lon, p[6], frame)
    except ValueError as err:
        return DENIED, f"Orbit denied: {err}"
    if centre is None:
        return TEMP_REJECTED, "Orbit denied: no position fix yet"
    if keep_centre and o is not None:
        centre[:2] = o.centre_ne
    if not math.isfinite(p[6]):
        centre[2] = float("nan")                 # the present height
    return _result(ep.view.orbit(np.asarray(centre, float), abs(radius),
                                 math.copysign(speed, radius)))


def _set_home(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    v = ep.view
    if p[0] == 1.0:
        est = v.estimate()
        if est is None:
            return TEMP_REJECTED, "Set home denied: no estimate yet"
        v.set_home(est.pos_ned_m.copy())
        return ACCEPTED, ""
    try:
        target = _global_to_local(ep, p[4], p[5], p[6], frame)
    except ValueError as err:
        return DENIED, f"Set home denied: {err}"
    if target is None:
        return TEMP_REJECTED, "Set home denied: no position fix yet"
    v.set_home(target)
    return ACCEPTED, ""


def _inject_failure(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    if not ep.settings.failure_injection_enabled:
        return DENIED, "Failure injection disabled (set SYS_FAILURE_EN to 1)"
    if not all(math.isfinite(x) for x in p[:3]):
        return DENIED, "Failure injection: unit, type and instance must be numbers"
    return ep.view.inject_failure(int(p[0]), int(p[1]), int(p[2]), p[3], (p[4], p[5], p[6]))


def _reboot(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    if p[0] not in (1.0, 3.0):
        return (ACCEPTED, "") if _unset(p[0]) else (UNSUPPORTED, "")
    if ep.view.flight_state().armed:
        return DENIED, "Reboot denied: disarm first"
    ep.request_reboot()
    return ACCEPTED, ""


def _mission_start(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    st = ep.view.flight_state()
    first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else 0
    if st.nav_state == NavState.AUTO_MISSION and not st.mission_finished and st.armed \
            and st.landed_state != LandedState.ON_GROUND:
        return ACCEPTED, ""                       # a retry
    return _result(ep.view.start_mission(first))


def _change_speed(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    speed = p[1]
    if not math.isfinite(speed):
        return DENIED, "Change speed: speed must be a number"
    if speed == -1:                 # MAVLink: -1 = no change
        return ACCEPTED, ""
    if speed == -2:                 # -2 = back to the default (MPC_XY_CRUISE)
        ep.view.set_cruise_speed(float("nan"))
        return ACCEPTED, ""
    if not 0.1 <= speed <= 20.0:
        return DENIED, f"Change speed denied: {speed:g} m/s out of range [0.1, 20]"
    ep.view.set_cruise_speed(speed)
    return ACCEPTED, ""


def _pause_continue(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    if p[0] == 0.0:
        return _result(ep.view.hold())
    if p[0] == 1.0:
        return _result(request_mode(ep.view, NavState.AUTO_MISSION))
    return DENIED, "Pause/continue: param1 must be 0 or 1"


def _set_mission_current(ep: Ctx, ls: LinkState, p: list[float], frame: int | None
                         ) -> tuple[int, str]:
    if not math.isfinite(p[0]) or not 0 <= p[0] < max(1, ep.view.flight_state().mission_count):
        return DENIED, "Set mission current: no such item"
    return _result(ep.view.set_current_mission_item(int(p[0])))


def _flight_termination(ep: Ctx, ls: LinkState, p: list[float], frame: int | None
                        ) -> tuple[int, str]:
    if p[0] >= 0.5:
        return _result(ep.view.kill())
    return ACCEPTED, ""


#: the fleet goal command (docs/FLEET.md "Fleet goal"): MAV_CMD_USER_1, so any MAVLink tool can
#: send it with the common dialect
MAV_CMD_FLEET_GOAL = 31010


def fleet_goal(v: MultirotorView, p: list[float], frame: int | None) -> tuple[int, str]:
    """MAV_CMD_USER_1 = fleet goal, to any member; it goes to the whole fleet over zenoh.
    p1 flags: 1 migration velocity (p2, p3, p4 = north, east, down m/s), 2 rendezvous point
    (p5 lat, p6 lon deg), 4 altitude (p7, m AMSL; relative to home with a *_RELATIVE_ALT
    frame of COMMAND_INT), 8 engage (flying members enter FLEET); 0 clears the goal."""
    if not v.in_fleet():
        return DENIED, "Fleet goal denied: this vehicle is not in a fleet (launch --fleet)"
    if not math.isfinite(p[0]) or p[0] != int(p[0]) or not 0 <= p[0] < 16:
        return DENIED, "Fleet goal denied: param1 flags must be an integer 0..15"
    flags = int(p[0])
    vel = (p[1], p[2], p[3]) if flags & 1 else (0.0, 0.0, 0.0)
    alt = p[6]
    if flags & 4 and math.isfinite(alt) and frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                       M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        alt = alt + v.home_alt_amsl()
    try:
        v.set_fleet_goal(flags, vel, p[4], p[5], alt)
    except ValueError as err:
        return DENIED, f"Fleet goal denied: {err}"
    what = [w for bit, w in ((1, "velocity"), (2, "rendezvous"), (4, "altitude"), (8, "engage"))
            if flags & bit]
    return ACCEPTED, f"Fleet goal: {', '.join(what) if what else 'cleared'}"


def _fleet_goal(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    return fleet_goal(ep.view, p, frame)


# ------------------------------------------------------------------ every vehicle
def request_message(ep: LinkContext, ls: LinkState, msg_id: float) -> tuple[int, str]:
    """Send message ``msg_id`` now on the link asking (UNSUPPORTED: not built here;
    TEMPORARILY_REJECTED: nothing to say yet)."""
    if not math.isfinite(msg_id) or not ep.can_build(int(msg_id)):
        return UNSUPPORTED, ""
    m = ep.build(int(msg_id))
    if m is None:
        return TEMP_REJECTED, ""
    ep.send(m, ls)
    return ACCEPTED, ""


def _request_message(ep: LinkContext, ls: LinkState, p: list[float], frame: int | None
                     ) -> tuple[int, str]:
    return request_message(ep, ls, p[0])


def _autopilot_capabilities(ep: LinkContext, ls: LinkState, p: list[float], frame: int | None
                            ) -> tuple[int, str]:
    return request_message(ep, ls, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)


def _get_home_position(ep: LinkContext, ls: LinkState, p: list[float], frame: int | None
                       ) -> tuple[int, str]:
    return request_message(ep, ls, M.MAVLINK_MSG_ID_HOME_POSITION)


def _message_interval(ep: LinkContext, ls: LinkState, p: list[float], frame: int | None
                      ) -> tuple[int, str]:
    if not (math.isfinite(p[0]) and math.isfinite(p[1])) or p[0] < 0 or p[0] > 0xFFFFFF:
        return DENIED, ""
    return ep.set_interval(ls, int(p[0]), p[1]), ""


def _get_message_interval(ep: LinkContext, ls: LinkState, p: list[float], frame: int | None
                          ) -> tuple[int, str]:
    if not math.isfinite(p[0]) or not ep.can_build(int(p[0])):
        return UNSUPPORTED, ""
    interval = ls.interval_us.get(int(p[0]), 0)
    ep.send(ep.mav.message_interval_encode(int(p[0]), interval if interval > 0 else -1), ls)
    return ACCEPTED, ""


#: MAV_CMDs every vehicle answers (a profile's table adds to them and may replace one)
CORE_COMMANDS: Mapping[int, CommandHandler] = {
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _autopilot_capabilities,
    M.MAV_CMD_GET_HOME_POSITION: _get_home_position,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
}

#: the multirotor's MAV_CMDs (anything else: UNSUPPORTED; PROTOCOL_VERSION (300) is not in this
#: pymavlink's common, so REQUEST_PROTOCOL_VERSION is UNSUPPORTED too)
MULTIROTOR_COMMANDS: Mapping[int, CommandHandler] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _return_to_launch,
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_DO_ORBIT: _orbit,
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_DO_SET_HOME: _set_home,
    M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
    M.MAV_CMD_INJECT_FAILURE: _inject_failure,
    M.MAV_CMD_DO_PAUSE_CONTINUE: _pause_continue,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    M.MAV_CMD_DO_FLIGHTTERMINATION: _flight_termination,
    MAV_CMD_FLEET_GOAL: _fleet_goal,
}
