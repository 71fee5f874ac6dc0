"""The multirotor's setpoint and mode messages: SET_POSITION_TARGET_LOCAL_NED /
SET_POSITION_TARGET_GLOBAL_INT (offboard trajectory), SET_ATTITUDE_TARGET (offboard attitude
and thrust), MANUAL_CONTROL (sticks) and the legacy SET_MODE, each handed to the commander
through the vehicle's :class:`~ftcstack.mavlink.vehicle_view.MultirotorView`
(:data:`OFFBOARD_MESSAGES`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.commands import request_mode
from ftcstack.mavlink.vehicle_view import MultirotorView
from ftcstack.mavlink.wire import MODE_BY_MAIN_SUB, LinkContext, LinkState, MessageHandler, finite
from ftcstack.topics import AttitudeSetpoint, TrajectorySetpoint

Ctx = LinkContext[MultirotorView]

LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                M.MAV_FRAME_BODY_OFFSET_NED)
RELATIVE_ALT_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


def local_target(now_us: int, type_mask: int, pos: tuple, vel: tuple, acc: tuple, yaw: float,
                 yaw_rate: float) -> TrajectorySetpoint:
    """A TrajectorySetpoint from POSITION_TARGET fields: ignored (type_mask) or non-finite
    components are NaN (= not controlled)."""
    ignore = lambda bit: bool(type_mask & bit)
    nan = float("nan")
    pos_v = np.array([nan] * 3 if ignore(7) else [finite(v, nan) for v in pos])
    vel_v = np.array([nan] * 3 if ignore(7 << 3) else [finite(v, nan) for v in vel])
    acc_v = np.array([nan] * 3 if ignore(7 << 6) else [finite(v, nan) for v in acc])
    yaw_v = nan if ignore(1 << 10) else finite(yaw, nan)
    rate_v = nan if ignore(1 << 11) else finite(yaw_rate, nan)
    return TrajectorySetpoint(now_us, pos_v, vel_v, acc_v, yaw_v, rate_v)


def _set_position_target_local(ep: Ctx, msg: Any, ls: LinkState) -> None:
    """Body frames are rotated by the estimated yaw: v_ned = R_z(yaw) v_body; *_OFFSET_NED
    positions are added to the estimated position."""
    if msg.coordinate_frame not in LOCAL_FRAMES:
        return
    sp = local_target(ep.now_us, msg.type_mask, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz),
                      (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate)
    est = ep.view.estimate()
    if msg.coordinate_frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED) and est is not None:
        yaw = float(est.euler_rad[2])
        c, s_ = math.cos(yaw), math.sin(yaw)

        def rot(v: np.ndarray) -> np.ndarray:
            return np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1], v[2]])
        pos = rot(sp.pos_ned_m) + est.pos_ned_m if msg.coordinate_frame == M.MAV_FRAME_BODY_OFFSET_NED \
            else sp.pos_ned_m
        sp = TrajectorySetpoint(sp.timestamp_us, pos, rot(sp.vel_ned_m_s), rot(sp.accel_ned_m_s2),
                                sp.yaw_rad, sp.yaw_rate_rad_s)
    elif msg.coordinate_frame == M.MAV_FRAME_LOCAL_OFFSET_NED and est is not None:
        sp = TrajectorySetpoint(sp.timestamp_us, sp.pos_ned_m + est.pos_ned_m, sp.vel_ned_m_s,
                                sp.accel_ned_m_s2, sp.yaw_rad, sp.yaw_rate_rad_s)
    ep.view.offboard_trajectory(ep.now_us, sp)


def _set_position_target_global(ep: Ctx, msg: Any, ls: LinkState) -> None:
    v = ep.view
    if not v.has_origin():
        return
    pos = (float("nan"),) * 3
    if not msg.type_mask & 7:
        alt = float(msg.alt)
        if msg.coordinate_frame in RELATIVE_ALT_FRAMES:
            alt += v.home_alt_amsl()
        pos = tuple(v.geodetic_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt))
    sp = local_target(ep.now_us, msg.type_mask & ~7 if not msg.type_mask & 7 else msg.type_mask,
                      pos, (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz),
                      msg.yaw, msg.yaw_rate)
    v.offboard_trajectory(ep.now_us, sp)


def _set_attitude_target(ep: Ctx, msg: Any, ls: LinkState) -> None:
    """Normalised thrust 0..1 -> collective thrust: 0.5 = hover (PX4 MPC_THR_HOVER default),
    T = thrust / 0.5 * m g."""
    q = np.array([finite(v) for v in msg.q])
    n = float(np.linalg.norm(q))
    if not n > 0.5:
        return
    thrust = finite(msg.thrust, 0.5)
    thrust = min(max(thrust, 0.0), 1.0)
    thrust_n = thrust / 0.5 * ep.view.hover_thrust_n
    yaw_rate = 0.0 if msg.type_mask & 4 else finite(msg.body_yaw_rate)
    ep.view.offboard_attitude(ep.now_us, AttitudeSetpoint(ep.now_us, q / n, yaw_rate, thrust_n))


def _manual_control(ep: Ctx, msg: Any, ls: LinkState) -> None:
    ep.view.manual_control(ep.now_us, msg.x / 1000.0, msg.y / 1000.0, msg.z / 1000.0,
                           msg.r / 1000.0)


def _set_mode(ep: Ctx, msg: Any, ls: LinkState) -> None:
    """Legacy SET_MODE: custom_mode carries PX4 main/sub like HEARTBEAT."""
    main = (msg.custom_mode >> 16) & 0xFF
    sub = (msg.custom_mode >> 24) & 0xFF
    state = MODE_BY_MAIN_SUB.get((main, sub))
    if state is not None:
        ok, why = request_mode(ep.view, state)
        if not ok:
            ep.statustext(why, M.MAV_SEVERITY_WARNING)


OFFBOARD_MESSAGES: Mapping[str, MessageHandler] = {
    "SET_POSITION_TARGET_LOCAL_NED": _set_position_target_local,
    "SET_POSITION_TARGET_GLOBAL_INT": _set_position_target_global,
    "SET_ATTITUDE_TARGET": _set_attitude_target,
    "MANUAL_CONTROL": _manual_control,
    "SET_MODE": _set_mode,
}
