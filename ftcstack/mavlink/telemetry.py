"""Multirotor telemetry built from the stack's topics (never from the plant's truth), through
the vehicle's :class:`~ftcstack.mavlink.vehicle_view.MultirotorView`.

Each builder takes the endpoint and returns a pymavlink message or None (nothing to say yet,
e.g. no GPS fix); :data:`MULTIROTOR_BUILDERS` is the multirotor's table of them (power, ESC and
FDD numbers: :mod:`ftcstack.mavlink.telemetry_power`). Times: ``time_boot_ms`` / ``time_usec``
are the vehicle's own clock (simulated time since boot), so rates and latencies measured on
them are exact in lockstep and in real time. Fault reporting (docs/MAVLINK.md "Fault
reporting"): the FaultReport clears the SYS_STATUS health bits of isolated sensors / motor
outputs. Integer fields are saturated to their wire range and float32 fields that come from
commanded positions are clamped: an absurd commanded state (a home or setpoint 1e30 m away)
gives saturated values on the wire, not an exception out of a build or pack.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as M

from ftcstack.frames import isa_altitude_m, to_dcm
from ftcstack.mavlink import telemetry_power as power
from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.mavlink.vehicle_view import MultirotorView
from ftcstack.mavlink.wire import (
    FLIGHT_SW_VERSION,
    I16,
    I32,
    NAN,
    SENSOR_BITS,
    U16,
    U32,
    Builder,
    LinkContext,
    f32,
    heading_cdeg,
    wire_int,
)
from ftcstack.topics import NavState, px4_custom_mode

Ctx = LinkContext[MultirotorView]

#: nav states flown under position control (HEARTBEAT base_mode STABILIZE | GUIDED)
GUIDED_STATES = frozenset((NavState.POSCTL, NavState.ALTCTL, NavState.AUTO_LOITER,
                           NavState.AUTO_MISSION, NavState.AUTO_RTL, NavState.AUTO_LAND,
                           NavState.AUTO_TAKEOFF, NavState.OFFBOARD, NavState.FLEET))


def _heartbeat(ep: Ctx) -> Any:
    st = ep.view.flight_state()   # live state: a command's effect shows in the next HEARTBEAT
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if st.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    nav = st.nav_state
    if nav in GUIDED_STATES:
        base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    if nav.main_mode == 4:
        base |= M.MAV_MODE_FLAG_AUTO_ENABLED
    if st.failsafe and st.armed:
        status = M.MAV_STATE_CRITICAL
    elif st.armed:
        status = M.MAV_STATE_ACTIVE
    else:
        status = M.MAV_STATE_STANDBY
    return ep.mav.heartbeat_encode(ep.view.mav_type, M.MAV_AUTOPILOT_PX4, base,
                                   px4_custom_mode(nav), status)


def sensor_bits(ep: Ctx) -> tuple[int, int, int]:
    """SYS_STATUS present / enabled / health from the stack's real state: a sensor's bit is
    healthy when ``sensor_health()`` says so and the FDD has not isolated it
    (``FaultReport.isolated_sensors``); MOTOR_OUTPUTS is unhealthy while any actuator is
    isolated (``FaultReport.isolated_actuators``)."""
    v = ep.view
    b = SENSOR_BITS
    present = (b["gyro"] | b["accel"] | b["mag"] | b["baro"] | b["gps"] | b["rate"] | b["att"]
               | b["yaw"] | b["z"] | b["xy"] | b["motors"] | b["ahrs"] | b["battery"]
               | b["prearm"] | b["fence"])
    enabled = present
    health = 0
    h = v.sensor_health()
    report = v.fault_report()
    isolated = set(report.isolated_sensors) if report is not None else set()
    for name in ("gyro", "accel", "mag", "baro", "gps", "battery"):
        if h.get(name, False) and name not in isolated:
            health |= b[name]
    est = v.estimate()
    if est is not None and est.valid:
        health |= b["ahrs"] | b["rate"] | b["att"] | b["yaw"] | b["z"] | b["xy"]
    if h.get("motors", True) and not (report is not None and report.isolated_actuators):
        health |= b["motors"]
    if not v.flight_state().fence_breached:
        health |= b["fence"]
    status = v.status()
    if status.prearm_ok or status.armed:
        health |= b["prearm"]
    return present, enabled, health


def _sys_status(ep: Ctx) -> Any:
    """SYS_STATUS: sensor bits (:func:`sensor_bits`), load, and the battery as the monitor has
    it: voltage_battery mV, current_battery cA (-1 unknown), battery_remaining % (-1 unknown)."""
    present, enabled, health = sensor_bits(ep)
    vi = power.battery_vi(ep)
    volt = wire_int(vi[0] * 1000, (0, 65534), 65535) if vi is not None else 65535
    cur = wire_int(vi[1] * 100, (-1, 32767), -1) if vi is not None else -1
    remaining = power.battery_remaining_pct(ep)
    load = wire_int(ep.view.load_fraction() * 1000, (0, 1000))
    return ep.mav.sys_status_encode(present, enabled, health, load, volt, cur, remaining,
                                    0, 0, 0, 0, 0, 0)


def _extended_sys_state(ep: Ctx) -> Any:
    return ep.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED,
                                            int(ep.view.status().landed_state))


def _attitude(ep: Ctx) -> Any:
    est = ep.view.estimate()
    if est is None:
        return None
    r, p, y = est.euler_rad
    w = est.rate_frd_rad_s
    return ep.mav.attitude_encode(ep.now_us // 1000, r, p, y, w[0], w[1], w[2])


def _attitude_quaternion(ep: Ctx) -> Any:
    est = ep.view.estimate()
    if est is None:
        return None
    q = est.q_frd_to_ned
    w = est.rate_frd_rad_s
    return ep.mav.attitude_quaternion_encode(ep.now_us // 1000, q[0], q[1], q[2], q[3],
                                             w[0], w[1], w[2], [0.0, 0.0, 0.0, 0.0])


def _placed_estimate(ep: Ctx) -> Any:
    """The estimate once the EKF has its origin (None before)."""
    est = ep.view.estimate()
    if est is None or not ep.view.has_origin():
        return None
    return est


def _local_position(ep: Ctx) -> Any:
    est = _placed_estimate(ep)
    if est is None:
        return None
    p, v = est.pos_ned_m, est.vel_ned_m_s
    return ep.mav.local_position_ned_encode(ep.now_us // 1000, p[0], p[1], p[2], v[0], v[1], v[2])


def _global_position(ep: Ctx) -> Any:
    est = _placed_estimate(ep)
    if est is None:
        return None
    lat, lon, alt = ep.view.ned_to_geodetic(est.pos_ned_m)
    rel = -(est.pos_ned_m[2] - ep.view.home_ned_m()[2])
    v = est.vel_ned_m_s
    return ep.mav.global_position_int_encode(
        (ep.now_us // 1000) & 0xFFFFFFFF, wire_int(lat * 1e7, I32), wire_int(lon * 1e7, I32),
        wire_int(alt * 1000, I32), wire_int(rel * 1000, I32), wire_int(v[0] * 100, I16),
        wire_int(v[1] * 100, I16), wire_int(v[2] * 100, I16), heading_cdeg(est.euler_rad[2]))


def _gps_raw(ep: Ctx) -> Any:
    g = ep.view.last_gps()
    if g is None:
        return ep.mav.gps_raw_int_encode(ep.now_us, M.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, 65535, 65535,
                                         65535, 65535, 0)
    v = g.vel_ned_m_s
    speed = math.hypot(v[0], v[1])
    cog = heading_cdeg(math.atan2(v[1], v[0])) if speed > 0.2 else 65535
    return ep.mav.gps_raw_int_encode(
        g.timestamp_us, int(g.fix_type), wire_int(g.lat_deg * 1e7, I32),
        wire_int(g.lon_deg * 1e7, I32), wire_int(g.alt_amsl_m * 1000, I32),
        wire_int(g.eph_m * 100, U16, 65535), wire_int(g.epv_m * 100, U16, 65535),
        wire_int(speed * 100, U16, 65535), cog, wire_int(g.satellites_used, (0, 254), 255),
        wire_int(g.alt_amsl_m * 1000, I32), wire_int(g.eph_m * 1000, U32),
        wire_int(g.epv_m * 1000, U32), wire_int(g.speed_accuracy_m_s * 1000, U32), 0, 0)


def _home_position(ep: Ctx) -> Any:
    home = ep.view.home_global()
    if home is None:
        return None
    lat, lon, alt = home
    h = ep.view.home_ned_m()
    return ep.mav.home_position_encode(wire_int(lat * 1e7, I32), wire_int(lon * 1e7, I32),
                                       wire_int(alt * 1000, I32), f32(h[0]), f32(h[1]), f32(h[2]),
                                       [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, ep.now_us)


def _vfr_hud(ep: Ctx) -> Any:
    est = _placed_estimate(ep)
    if est is None:
        return None
    v = est.vel_ned_m_s
    gs = math.hypot(v[0], v[1])
    _, _, alt = ep.view.ned_to_geodetic(est.pos_ned_m)
    thr = ep.view.throttle_fraction()
    hdg = heading_cdeg(est.euler_rad[2]) // 100 if math.isfinite(est.euler_rad[2]) else 0
    return ep.mav.vfr_hud_encode(gs, gs, hdg, wire_int(thr * 100, (0, 100)), alt, -v[2])


def _altitude(ep: Ctx) -> Any:
    est = _placed_estimate(ep)
    if est is None:
        return None
    _, _, amsl = ep.view.ned_to_geodetic(est.pos_ned_m)
    local = -est.pos_ned_m[2]
    rel = -(est.pos_ned_m[2] - ep.view.home_ned_m()[2])
    return ep.mav.altitude_encode(ep.now_us, f32(amsl), f32(amsl), f32(local), f32(rel), NAN, NAN)


def _highres_imu(ep: Ctx) -> Any:
    f = ep.view.sensor_frame()
    if f is None:
        return None
    a, g = f.imu.accel_frd_m_s2, f.imu.gyro_frd_rad_s
    mag = ep.view.last_mag()
    m = mag.field_frd_gauss if mag is not None else (NAN, NAN, NAN)
    baro = ep.view.last_baro()
    p_hpa = baro.pressure_pa / 100.0 if baro is not None else NAN
    temp = baro.temperature_degc if baro is not None else NAN
    palt = isa_altitude_m(baro.pressure_pa) if baro is not None else NAN
    return ep.mav.highres_imu_encode(f.timestamp_us, a[0], a[1], a[2], g[0], g[1], g[2],
                                     m[0], m[1], m[2], p_hpa, 0.0, palt, temp, 0x1FFF, 0)


def _pwm(duty: float) -> int:
    return 0 if not math.isfinite(duty) else int(round(1000 + 1000 * min(max(duty, 0.0), 1.0)))


def _servo_output_raw(ep: Ctx) -> Any:
    d = ep.view.actuator_command().command
    pwm = [_pwm(x) for x in d[:16]] + [0] * (16 - min(16, len(d)))
    return ep.mav.servo_output_raw_encode(ep.now_us & 0xFFFFFFFF, 0, *pwm)


def _actuator_output_status(ep: Ctx) -> Any:
    d = ep.view.actuator_command().command
    act = [float(x) if math.isfinite(x) else 0.0 for x in d[:32]] + [0.0] * (32 - min(32, len(d)))
    return ep.mav.actuator_output_status_encode(ep.now_us, min(32, len(d)), act)


def _odometry(ep: Ctx) -> Any:
    """ODOMETRY in LOCAL_NED with the velocity in the child frame (body FRD), as PX4 sends it:
    v_b = R(q)^T v_ned; covariances from the estimate's standard deviations."""
    est = _placed_estimate(ep)
    if est is None:
        return None
    q = est.q_frd_to_ned
    v = est.vel_ned_m_s
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = to_dcm(q)
    vb = (r00 * v[0] + r10 * v[1] + r20 * v[2], r01 * v[0] + r11 * v[1] + r21 * v[2],
          r02 * v[0] + r12 * v[1] + r22 * v[2])
    p = est.pos_ned_m
    rate = est.rate_frd_rad_s
    pos_cov = [NAN] + [0.0] * 20
    vel_cov = [NAN] + [0.0] * 20
    ps, vs, at = est.pos_std_m, est.vel_std_m_s, est.att_std_rad
    pos_cov[0], pos_cov[6], pos_cov[11] = ps[0] ** 2, ps[1] ** 2, ps[2] ** 2
    pos_cov[15], pos_cov[18], pos_cov[20] = at[0] ** 2, at[1] ** 2, at[2] ** 2
    vel_cov[0], vel_cov[6], vel_cov[11] = vs[0] ** 2, vs[1] ** 2, vs[2] ** 2
    return ep.mav.odometry_encode(ep.now_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                                  p[0], p[1], p[2], [q[0], q[1], q[2], q[3]], vb[0], vb[1], vb[2],
                                  rate[0], rate[1], rate[2], pos_cov, vel_cov, 0,
                                  M.MAV_ESTIMATOR_TYPE_NAIVE, 100 if est.valid else 0)


def _position_target_local(ep: Ctx) -> Any:
    sp = ep.view.trajectory_setpoint()
    if sp is None:
        return None
    mask = 0
    p, v, a = sp.pos_ned_m, sp.vel_ned_m_s, sp.accel_ned_m_s2
    if not np.all(np.isfinite(p)):
        mask |= 7
    return ep.mav.position_target_local_ned_encode(
        (ep.now_us // 1000) & 0xFFFFFFFF, M.MAV_FRAME_LOCAL_NED, mask, *(f32(x) for x in p),
        *(f32(x) for x in v), *(f32(x) for x in a), f32(sp.yaw_rad), f32(sp.yaw_rate_rad_s))


def _position_target_global(ep: Ctx) -> Any:
    sp = ep.view.trajectory_setpoint()
    if sp is None or not ep.view.has_origin() or not np.all(np.isfinite(sp.pos_ned_m)):
        return None
    lat, lon, alt = ep.view.ned_to_geodetic(sp.pos_ned_m)
    v, a = sp.vel_ned_m_s, sp.accel_ned_m_s2
    return ep.mav.position_target_global_int_encode(
        ep.now_us // 1000, M.MAV_FRAME_GLOBAL_INT, 0, wire_int(lat * 1e7, I32),
        wire_int(lon * 1e7, I32), f32(alt), f32(v[0]), f32(v[1]), f32(v[2]), f32(a[0]),
        f32(a[1]), f32(a[2]), f32(sp.yaw_rad), f32(sp.yaw_rate_rad_s))


def _system_time(ep: Ctx) -> Any:
    return ep.mav.system_time_encode(int(time.time() * 1e6), ep.now_us // 1000)


#: what AUTOPILOT_VERSION says the multirotor speaks
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)


def _autopilot_version(ep: Ctx) -> Any:
    uid = 0x4654_4300_0000_0000 | ep.sysid      # "FTC" + sysid
    return ep.mav.autopilot_version_encode(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8,
                                           [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)


#: default streams of the multirotor (Hz), like PX4's "onboard"/"normal" mode sets; the
#: HEARTBEAT is sent at 1 Hz on every link by the endpoint core
DEFAULT_STREAMS_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 5.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 10.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 2.0,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 2.0,
    M.MAVLINK_MSG_ID_ODOMETRY: 10.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 5.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 5.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    D.MAVLINK_MSG_ID_ESC_STATUS: 2.0,
    D.MAVLINK_MSG_ID_ESC_INFO: 1.0,
    D.MAVLINK_MSG_ID_BATTERY_INFO: 0.1,           # static / slow, "very low rate"
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1.0,      # FDD / reliability numbers
}

#: the multirotor's messages (streams and on request; MISSION_CURRENT comes from its mission
#: server, :mod:`ftcstack.mavlink.mission_protocol`)
MULTIROTOR_BUILDERS: Mapping[int, Builder] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    M.MAVLINK_MSG_ID_ALTITUDE: _altitude,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: power.battery_status,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: _highres_imu,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: _servo_output_raw,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: _actuator_output_status,
    M.MAVLINK_MSG_ID_ODOMETRY: _odometry,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: _position_target_local,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: _position_target_global,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    D.MAVLINK_MSG_ID_ESC_STATUS: power.esc_status,
    D.MAVLINK_MSG_ID_ESC_INFO: power.esc_info,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: power.named_value_float,
    D.MAVLINK_MSG_ID_BATTERY_INFO: power.battery_info,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}


def build(ep: Any, msg_id: int) -> Any:
    """The message ``msg_id`` as endpoint ``ep`` would send it now (None: nothing to say, or
    not offered)."""
    return ep.build(msg_id)
