"""Telemetry messages built from the stack's topics (never from the plant's truth).

``build(endpoint, msg_id)`` returns a pymavlink message or None (nothing to say yet, e.g. no
GPS fix). Times: ``time_boot_ms`` / ``time_usec`` are the vehicle's own clock (simulated time
since boot), so rates and latencies measured on them are exact in lockstep and in real time.

ESC_STATUS / ESC_INFO / BATTERY_INFO (not in pymavlink 2.4.50's common dialect) are message
objects of the project dialect :mod:`ftcstack.mavlink.dialect` (common + those, as in upstream
common.xml);
the endpoint's common-dialect MAVLink object packs them like any other (a message packs with its
own CRC_EXTRA). Fault reporting (docs/MAVLINK.md "Fault reporting"): the FaultReport sets the
SYS_STATUS health bits of isolated sensors / motor outputs and ESC_INFO's failure flags and
online mask; NAMED_VALUE_FLOAT carries the effectiveness, a_eff, K_eff and R_g / R_i / W_u
numbers (:func:`named_values`). Battery (docs/MAVLINK.md "Battery"): BATTERY_STATUS, SYS_STATUS's
battery fields and BATTERY_INFO come from the battery monitor's BatteryHealth. Integer fields are saturated to their wire range and float32 fields that come
from commanded positions are clamped: an absurd commanded state (a home or setpoint 1e30 m
away) gives saturated values on the wire, not an exception out of a build or pack.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.topics import EscTelemetry, FaultReport, NavState, px4_custom_mode

NAN = float("nan")
I16, U16, I32, U32 = (-32768, 32767), (0, 65535), (-2**31, 2**31 - 1), (0, 2**32 - 1)


def _int(x: float, rng: tuple[int, int], invalid: int = 0) -> int:
    """``round(x)`` clamped into the wire type's range; ``invalid`` for NaN/inf. Every integer
    field goes through this, so an absurd state (a home 1e30 m up, a NaN estimate) gives a
    saturated value on the wire, never a struct.error out of the endpoint's tick."""
    if not math.isfinite(x):
        return invalid
    lo, hi = rng
    return lo if x <= lo else (hi if x >= hi else int(round(x)))


F32_MAX = 3.4028234663852886e38


def _f32(x: float) -> float:
    """A float32 field: beyond float32's range -> +-inf (struct would raise). Used where the
    value comes from a commanded position (home, setpoints), which a peer can make absurd."""
    x = float(x)
    return x if -F32_MAX <= x <= F32_MAX or x != x else math.copysign(math.inf, x)


def _heading_cdeg(yaw_rad: float) -> int:
    """Heading 0..35999 cdeg from yaw (rad); UINT16_MAX when unknown."""
    if not math.isfinite(yaw_rad):
        return 65535
    return int(math.degrees(yaw_rad) % 360.0 * 100) % 36000


def _heartbeat(ep: Any) -> Any:
    ap = ep.ap
    c = ap.commander          # live state: a command's effect shows in the next HEARTBEAT
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if c.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    nav = c.nav_state
    if nav in (NavState.POSCTL, NavState.ALTCTL, NavState.AUTO_LOITER, NavState.AUTO_MISSION,
               NavState.AUTO_RTL, NavState.AUTO_LAND, NavState.AUTO_TAKEOFF, NavState.OFFBOARD,
               NavState.FLEET):
        base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    if nav.main_mode == 4:
        base |= M.MAV_MODE_FLAG_AUTO_ENABLED
    if c.failsafe and c.armed:
        status = M.MAV_STATE_CRITICAL
    elif c.armed:
        status = M.MAV_STATE_ACTIVE
    else:
        status = M.MAV_STATE_STANDBY
    return ep.mav.heartbeat_encode(ep.mav_type, M.MAV_AUTOPILOT_PX4, base,
                                   px4_custom_mode(nav), status)


def fault_report(ep: Any) -> FaultReport | None:
    """The FDD stage's latest FaultReport (None before the first tick)."""
    return getattr(ep.ap, "fault_report", None)


def sensor_bits(ep: Any) -> tuple[int, int, int]:
    """SYS_STATUS present / enabled / health from the stack's real state: a sensor's bit is
    healthy when ``sensor_health()`` says so and the FDD has not isolated it
    (``FaultReport.isolated_sensors``); MOTOR_OUTPUTS is unhealthy while any actuator is
    isolated (``FaultReport.isolated_actuators``)."""
    ap = ep.ap
    b = ep.SENSOR_BITS
    present = (b["gyro"] | b["accel"] | b["mag"] | b["baro"] | b["gps"] | b["rate"] | b["att"]
               | b["yaw"] | b["z"] | b["xy"] | b["motors"] | b["ahrs"] | b["battery"]
               | b["prearm"] | b["fence"])
    enabled = present
    health = 0
    h = ap.sensor_health()
    report = fault_report(ep)
    isolated = set(report.isolated_sensors) if report is not None else set()
    for name in ("gyro", "accel", "mag", "baro", "gps", "battery"):
        if h.get(name, False) and name not in isolated:
            health |= b[name]
    est = ap.estimate
    if est is not None and est.valid:
        health |= b["ahrs"] | b["rate"] | b["att"] | b["yaw"] | b["z"] | b["xy"]
    if h.get("motors", True) and not (report is not None and report.isolated_actuators):
        health |= b["motors"]
    if not ap.commander.fence_breached:
        health |= b["fence"]
    if ap.status.prearm_ok or ap.status.armed:
        health |= b["prearm"]
    return present, enabled, health


def battery_health(ep: Any) -> Any:
    """The battery monitor's latest :class:`~ftcstack.topics.BatteryHealth` once it has a
    measured voltage (None before: no reading yet, or the monitor still booting)."""
    h = getattr(ep.ap, "battery_health", None)
    if h is None or not math.isfinite(h.voltage_v):
        return None
    return h


def battery_vi(ep: Any) -> tuple[float, float] | None:
    """(pack voltage V, current A) as the stack last measured them: the monitor's, else the
    latest power-module reading (the frame holds a reading only in ticks with a new sample)."""
    h = battery_health(ep)
    if h is not None:
        return float(h.voltage_v), float(h.current_a)
    bat = ep.ap.last_battery
    if bat is None:
        return None
    return float(bat.voltage_v), float(bat.current_a)


def _sys_status(ep: Any) -> Any:
    """SYS_STATUS: sensor bits (:func:`sensor_bits`), load, and the battery as the monitor has
    it: voltage_battery mV, current_battery cA (-1 unknown), battery_remaining % (-1 unknown)."""
    present, enabled, health = sensor_bits(ep)
    vi = battery_vi(ep)
    volt = _int(vi[0] * 1000, (0, 65534), 65535) if vi is not None else 65535
    cur = _int(vi[1] * 100, (-1, 32767), -1) if vi is not None else -1
    remaining = ep.battery_remaining_pct()
    load = _int(ep.ap.load_fraction() * 1000, (0, 1000))
    return ep.mav.sys_status_encode(present, enabled, health, load, volt, cur, remaining,
                                    0, 0, 0, 0, 0, 0)


def _extended_sys_state(ep: Any) -> Any:
    return ep.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, int(ep.ap.status.landed_state))


def _attitude(ep: Any) -> Any:
    est = ep.ap.estimate
    if est is None:
        return None
    r, p, y = est.euler_rad
    w = est.rate_frd_rad_s
    return ep.mav.attitude_encode(ep.now_us // 1000, r, p, y, w[0], w[1], w[2])


def _attitude_quaternion(ep: Any) -> Any:
    est = ep.ap.estimate
    if est is None:
        return None
    q = est.q_frd_to_ned
    w = est.rate_frd_rad_s
    return ep.mav.attitude_quaternion_encode(ep.now_us // 1000, q[0], q[1], q[2], q[3],
                                             w[0], w[1], w[2], [0.0, 0.0, 0.0, 0.0])


def _local_position(ep: Any) -> Any:
    est = ep.ap.estimate
    if est is None or not ep.ap.estimator.origin_set:
        return None
    p, v = est.pos_ned_m, est.vel_ned_m_s
    return ep.mav.local_position_ned_encode(ep.now_us // 1000, p[0], p[1], p[2], v[0], v[1], v[2])


def _global_position(ep: Any) -> Any:
    est = ep.ap.estimate
    ekf = ep.ap.estimator
    if est is None or not ekf.origin_set:
        return None
    lat, lon, alt = ekf.ned_to_geodetic(est.pos_ned_m)
    rel = -(est.pos_ned_m[2] - ep.ap.commander.home_ned_m[2])
    v = est.vel_ned_m_s
    return ep.mav.global_position_int_encode(
        (ep.now_us // 1000) & 0xFFFFFFFF, _int(lat * 1e7, I32), _int(lon * 1e7, I32),
        _int(alt * 1000, I32), _int(rel * 1000, I32), _int(v[0] * 100, I16), _int(v[1] * 100, I16),
        _int(v[2] * 100, I16), _heading_cdeg(est.euler_rad[2]))


def _gps_raw(ep: Any) -> Any:
    g = ep.ap.last_gps
    if g is None:
        return ep.mav.gps_raw_int_encode(ep.now_us, M.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, 65535, 65535,
                                         65535, 65535, 0)
    v = g.vel_ned_m_s
    speed = math.hypot(v[0], v[1])
    cog = _heading_cdeg(math.atan2(v[1], v[0])) if speed > 0.2 else 65535
    return ep.mav.gps_raw_int_encode(
        g.timestamp_us, int(g.fix_type), _int(g.lat_deg * 1e7, I32), _int(g.lon_deg * 1e7, I32),
        _int(g.alt_amsl_m * 1000, I32), _int(g.eph_m * 100, U16, 65535),
        _int(g.epv_m * 100, U16, 65535), _int(speed * 100, U16, 65535), cog,
        _int(g.satellites_used, (0, 254), 255), _int(g.alt_amsl_m * 1000, I32),
        _int(g.eph_m * 1000, U32), _int(g.epv_m * 1000, U32), _int(g.speed_accuracy_m_s * 1000, U32),
        0, 0)


def _home_position(ep: Any) -> Any:
    if not ep.ap.estimator.origin_set:
        return None
    lat, lon, alt = ep.home_global()
    h = ep.ap.commander.home_ned_m
    return ep.mav.home_position_encode(_int(lat * 1e7, I32), _int(lon * 1e7, I32),
                                       _int(alt * 1000, I32), _f32(h[0]), _f32(h[1]), _f32(h[2]),
                                       [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, ep.now_us)


def _vfr_hud(ep: Any) -> Any:
    est = ep.ap.estimate
    if est is None or not ep.ap.estimator.origin_set:
        return None
    v = est.vel_ned_m_s
    gs = math.hypot(v[0], v[1])
    _, _, alt = ep.ap.estimator.ned_to_geodetic(est.pos_ned_m)
    thr = ep.ap.throttle_fraction()
    hdg = _heading_cdeg(est.euler_rad[2]) // 100 if math.isfinite(est.euler_rad[2]) else 0
    return ep.mav.vfr_hud_encode(gs, gs, hdg, _int(thr * 100, (0, 100)), alt, -v[2])


def _altitude(ep: Any) -> Any:
    est = ep.ap.estimate
    if est is None or not ep.ap.estimator.origin_set:
        return None
    _, _, amsl = ep.ap.estimator.ned_to_geodetic(est.pos_ned_m)
    local = -est.pos_ned_m[2]
    rel = -(est.pos_ned_m[2] - ep.ap.commander.home_ned_m[2])
    return ep.mav.altitude_encode(ep.now_us, _f32(amsl), _f32(amsl), _f32(local), _f32(rel), NAN, NAN)


#: BatteryHealth.warning -> MAV_BATTERY_CHARGE_STATE (as PX4's BATTERY_STATUS stream maps
#: battery_status.warning)
CHARGE_STATE = (M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW,
                M.MAV_BATTERY_CHARGE_STATE_CRITICAL, M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)


def battery_cell_mv(ep: Any, pack_v: float, cells_v: np.ndarray | None) -> tuple[list[int], list[int]]:
    """BATTERY_STATUS voltages[10] and voltages_ext[4] in mV, as PX4 fills them: per cell when
    every cell is measured (cell taps), otherwise the whole pack in voltages[0] and UINT16_MAX
    in the other nine. voltages_ext (cells 11-14) per the MAVLink spec: 0 = not provided, a
    measured 0 sent as 1 (PX4 puts UINT16_MAX there)."""
    volts = [65535] * 10
    ext = [0] * 4
    if cells_v is not None and len(cells_v) and np.all(np.isfinite(cells_v)):
        for k, v in enumerate(cells_v[:14]):
            if k < 10:
                volts[k] = _int(v * 1000, (0, 65534), 65535)
            else:
                ext[k - 10] = _int(v * 1000, (1, 65534), 0)
    else:
        volts[0] = _int(pack_v * 1000, (0, 65534), 65535)
    return volts, ext


def _battery_status(ep: Any) -> Any:
    """BATTERY_STATUS (id 0, MAV_BATTERY_FUNCTION_ALL, LIPO) from the battery monitor: cell
    voltages (:func:`battery_cell_mv`), current cA, consumed mAh and energy hJ, remaining % =
    ceil(100 remaining_frac) (PX4 rounds up), time_remaining = the predicted time to the end of
    discharge (s, truncated, >= 1; 0 = unknown, as PX4), charge_state from the warning level, FAILED /
    UNHEALTHY when fault bits are set (MAV_BATTERY_FAULT says the battery must), fault_bitmask.
    Temperature from the power module, INT16_MAX when not measured. Before the monitor has a
    voltage: the raw reading, remaining -1, charge state UNDEFINED."""
    h = battery_health(ep)
    bat = ep.ap.last_battery
    if h is None and bat is None:
        return None
    temp_c = float(bat.temperature_degc) if bat is not None else NAN
    temp = _int(temp_c * 100, (-32768, 32766), 32767)
    if h is None:
        volts, ext = battery_cell_mv(ep, float(bat.voltage_v), bat.cell_voltages_v)
        return ep.mav.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, temp, volts,
            _int(bat.current_a * 100, (-1, 32767), -1), -1, -1, -1, 0,
            M.MAV_BATTERY_CHARGE_STATE_UNDEFINED, ext, 0, 0)
    volts, ext = battery_cell_mv(ep, float(h.voltage_v), h.cell_voltages_v)
    remaining = ep.battery_remaining_pct()
    t_rem = float(h.remaining_s)
    # PX4: max((int)time_remaining_s, 1), 0 when unknown (NaN)
    time_remaining = _int(float(math.floor(t_rem)), (1, I32[1]), 0) if math.isfinite(t_rem) and t_rem >= 0 \
        else (I32[1] if t_rem == math.inf else 0)
    warning = _int(float(h.warning), (0, 3), 0)
    charge = CHARGE_STATE[warning]
    faults = int(h.fault_bitmask) & 0xFFFFFFFF
    if faults & M.MAV_BATTERY_FAULT_CELL_FAIL:
        charge = M.MAV_BATTERY_CHARGE_STATE_FAILED
    elif faults:
        charge = M.MAV_BATTERY_CHARGE_STATE_UNHEALTHY
    return ep.mav.battery_status_encode(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, temp, volts,
        _int(h.current_a * 100, (-1, 32767), -1), _int(h.consumed_mah, (-1, I32[1]), -1),
        _int(h.consumed_wh * 36.0, (-1, I32[1]), -1), remaining, time_remaining, charge, ext,
        M.MAV_BATTERY_MODE_UNKNOWN, faults)


def _battery_info(ep: Any) -> Any:
    """BATTERY_INFO (project dialect, upstream common.xml 372): the airframe's nominal pack
    (cells, design capacity, per-cell empty / full voltages, nominal 3.7 V/cell, C-rating
    current) and the monitor's estimates: state_of_health = round(100 SoH) (UINT8_MAX unknown),
    full_charge_capacity = SoH x design capacity (NaN unknown); cycle_count from the airframe
    battery block's ``cycles`` when it has one (UINT16_MAX otherwise). On request and at a low
    default rate."""
    b = ep.ap.airframe.battery
    h = getattr(ep.ap, "battery_health", None)
    model = getattr(getattr(ep.ap, "battery_monitor", None), "model", None)
    cap_ah = float(getattr(model, "capacity_ah", b.capacity_mah / 1000.0))
    v_empty = float(getattr(model, "cell_v_empty", b.cell_v_empty))
    v_full = float(getattr(model, "cell_v_full", b.cell_v_full))
    soh = float(h.soh) if h is not None else NAN
    soh_pct = _int(100.0 * soh, (0, 254), 255) if math.isfinite(soh) and soh >= 0 else 255
    full = soh * cap_ah if math.isfinite(soh) and soh > 0 else NAN
    cycles = getattr(b, "cycles", None)
    cycle_count = _int(float(cycles), (0, 65534), 65535) if isinstance(cycles, (int, float)) else 65535
    i_max = float(b.c_rating) * cap_ah
    return D.MAVLink_battery_info_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, soh_pct, _int(b.cells, (0, 255)),
        cycle_count, 0, v_empty, 0.0, 0.0, v_full, 0.0, 3.7 * b.cells, i_max, 0.0, cap_ah,
        _f32(full), b"", b"", f"ftcstack_{b.cells}S{int(round(cap_ah * 1000))}mAh".encode()[:50])


def _highres_imu(ep: Any) -> Any:
    f = ep.ap.frame
    if f is None:
        return None
    a, g = f.imu.accel_frd_m_s2, f.imu.gyro_frd_rad_s
    m = ep.ap.last_mag.field_frd_gauss if ep.ap.last_mag is not None else (NAN, NAN, NAN)
    baro = ep.ap.last_baro
    p_hpa = baro.pressure_pa / 100.0 if baro is not None else NAN
    temp = baro.temperature_degc if baro is not None else NAN
    from ftcstack.frames import isa_altitude_m
    palt = isa_altitude_m(baro.pressure_pa) if baro is not None else NAN
    return ep.mav.highres_imu_encode(f.timestamp_us, a[0], a[1], a[2], g[0], g[1], g[2],
                                     m[0], m[1], m[2], p_hpa, 0.0, palt, temp, 0x1FFF, 0)


def _pwm(duty: float) -> int:
    return 0 if not math.isfinite(duty) else int(round(1000 + 1000 * min(max(duty, 0.0), 1.0)))


def _servo_output_raw(ep: Any) -> Any:
    d = ep.ap.command.command
    pwm = [_pwm(x) for x in d[:16]] + [0] * (16 - min(16, len(d)))
    return ep.mav.servo_output_raw_encode(ep.now_us & 0xFFFFFFFF, 0, *pwm)


def _actuator_output_status(ep: Any) -> Any:
    d = ep.ap.command.command
    act = [float(x) if math.isfinite(x) else 0.0 for x in d[:32]] + [0.0] * (32 - min(32, len(d)))
    return ep.mav.actuator_output_status_encode(ep.now_us, min(32, len(d)), act)


def _odometry(ep: Any) -> Any:
    est = ep.ap.estimate
    if est is None or not ep.ap.estimator.origin_set:
        return None
    q = est.q_frd_to_ned
    w, x, y, z = q
    v = est.vel_ned_m_s
    # velocity in the child frame (body FRD), as PX4 sends it: v_b = R^T v_ned
    r00 = 1 - 2 * (y * y + z * z); r01 = 2 * (x * y - w * z); r02 = 2 * (x * z + w * y)
    r10 = 2 * (x * y + w * z); r11 = 1 - 2 * (x * x + z * z); r12 = 2 * (y * z - w * x)
    r20 = 2 * (x * z - w * y); r21 = 2 * (y * z + w * x); r22 = 1 - 2 * (x * x + y * y)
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
                                  p[0], p[1], p[2], [w, x, y, z], vb[0], vb[1], vb[2],
                                  rate[0], rate[1], rate[2], pos_cov, vel_cov, 0,
                                  M.MAV_ESTIMATOR_TYPE_NAIVE, 100 if est.valid else 0)


def _position_target_local(ep: Any) -> Any:
    sp = ep.ap.trajectory_sp
    if sp is None:
        return None
    mask = 0
    p, v, a = sp.pos_ned_m, sp.vel_ned_m_s, sp.accel_ned_m_s2
    if not np.all(np.isfinite(p)):
        mask |= 7
    return ep.mav.position_target_local_ned_encode(
        (ep.now_us // 1000) & 0xFFFFFFFF, M.MAV_FRAME_LOCAL_NED, mask, *(_f32(x) for x in p),
        *(_f32(x) for x in v), *(_f32(x) for x in a), _f32(sp.yaw_rad), _f32(sp.yaw_rate_rad_s))


def _position_target_global(ep: Any) -> Any:
    sp = ep.ap.trajectory_sp
    ekf = ep.ap.estimator
    if sp is None or not ekf.origin_set or not np.all(np.isfinite(sp.pos_ned_m)):
        return None
    lat, lon, alt = ekf.ned_to_geodetic(sp.pos_ned_m)
    v, a = sp.vel_ned_m_s, sp.accel_ned_m_s2
    return ep.mav.position_target_global_int_encode(
        ep.now_us // 1000, M.MAV_FRAME_GLOBAL_INT, 0, _int(lat * 1e7, I32), _int(lon * 1e7, I32),
        _f32(alt), _f32(v[0]), _f32(v[1]), _f32(v[2]), _f32(a[0]), _f32(a[1]), _f32(a[2]),
        _f32(sp.yaw_rad), _f32(sp.yaw_rate_rad_s))


def _system_time(ep: Any) -> Any:
    return ep.mav.system_time_encode(int(time.time() * 1e6), ep.now_us // 1000)


def _mission_current(ep: Any) -> Any:
    return ep.missions.current_message()


# ------------------------------------------------------------------ ESC (project dialect)
ESC_BATCH = 4                         # ESC_STATUS / ESC_INFO carry 4 ESCs each (index 0, 4, ...)
ESC_STALE_US = 500_000                # a report older than this: ESC offline
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
INT16_MAX = 32767


class MultiFrame:
    """Several messages sent as one stream item: every ESC batch each time the stream is due,
    as PX4 does for more than 4 ESCs. ``pack`` returns the frames back to back with consecutive
    sequence numbers; the caller advances ``mav.seq`` once after it, as for one message
    (:class:`ftcstack.mavlink.links.Link` writes each frame as its own tlog record)."""

    __slots__ = ("msgs",)

    def __init__(self, msgs: list[Any]) -> None:
        self.msgs = msgs

    def get_type(self) -> str:
        return self.msgs[0].get_type()

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        out = bytearray()
        for k, m in enumerate(self.msgs):
            if k:
                mav.seq = (mav.seq + 1) % 256
            out += m.pack(mav, force_mavlink1=force_mavlink1)
        return bytes(out)


def _one_or_many(msgs: list[Any]) -> Any:
    return msgs[0] if len(msgs) == 1 else MultiFrame(msgs)


def esc_sample(ep: Any) -> EscTelemetry | None:
    """The latest ESC telemetry the stack received (None: ESC telemetry off / never heard or
    older than ESC_STALE_US). The SensorFrame holds it only in ticks with a new sample, so the
    last one is kept on the endpoint."""
    f = ep.ap.frame
    esc = f.esc if f is not None else None
    if esc is not None:
        ep._esc_last = esc
    else:
        esc = getattr(ep, "_esc_last", None)
    if esc is None or ep.now_us - esc.timestamp_us > ESC_STALE_US:
        return None
    return esc


def _esc_status(ep: Any) -> Any:
    """ESC_STATUS per batch of 4: rpm = rotor speed * 60 / 2 pi (0 when not reported), current
    per ESC; voltage = the bus voltage measured by the power module (the ESC model reports speed
    and current only; every ESC sits on the battery bus)."""
    esc = esc_sample(ep)
    if esc is None:
        return None
    w, cur = esc.rotor_speed_rad_s, esc.current_a
    n = len(w)
    bat = ep.ap.last_battery
    bus_v = float(bat.voltage_v) if bat is not None and math.isfinite(bat.voltage_v) else NAN
    msgs = []
    for first in range(0, n, ESC_BATCH):
        rpm, volt, amp = [0] * ESC_BATCH, [0.0] * ESC_BATCH, [0.0] * ESC_BATCH
        for k in range(ESC_BATCH):
            i = first + k
            if i >= n:
                break
            wi, ci = float(w[i]), float(cur[i])
            rpm[k] = _int(wi * RAD_S_TO_RPM, I32)
            volt[k] = bus_v
            amp[k] = ci if math.isfinite(ci) else NAN
        msgs.append(D.MAVLink_esc_status_message(first, esc.timestamp_us, rpm, volt, amp))
    return _one_or_many(msgs)


def esc_fault_flags(ep: Any, n: int) -> tuple[list[int], int]:
    """Per-ESC ESC_FAILURE_* flags from the FDD and the ESC-dead mask.

    ESC_FAILURE_GENERIC for an actuator the FDD isolated (``isolated_actuators``) or flagged
    from ESC-telemetry evidence (``esc_fault``: commanded vs measured speed/current); ``dead``
    has bit i set when actuator i is isolated with accepted effectiveness 0 (dropped by the
    mixer), which ESC_INFO reports offline."""
    flags = [0] * n
    dead = 0
    report = fault_report(ep)
    if report is None:
        return flags, dead
    esc_fault = np.asarray(report.esc_fault, dtype=bool)
    accepted = np.asarray(report.effectiveness_accepted, dtype=float)
    for i in report.isolated_actuators:
        if 0 <= i < n:
            flags[i] |= D.ESC_FAILURE_GENERIC
            if i < len(accepted) and accepted[i] <= 0.0:
                dead |= 1 << i
    for i in np.flatnonzero(esc_fault[:n]):
        flags[int(i)] |= D.ESC_FAILURE_GENERIC
    return flags, dead


def _esc_info(ep: Any) -> Any:
    """ESC_INFO per batch of 4: count = motors; info = online bitmask, bit i = ESC i online (a
    finite report no older than ESC_STALE_US, and not isolated as dead by the FDD), the same
    uint8 in every batch as PX4 sends its esc_online_flags; failure_flags: OVER_CURRENT when
    the reported (battery-side) current exceeds the ESC's phase-current limit
    motor.esc_current_limit_a (the phase current, >= the battery-side one, then surely does),
    GENERIC for a motor the FDD isolated or flagged from ESC evidence (:func:`esc_fault_flags`);
    the ESC model has no error counters or temperature sensor (error_count 0, temperature
    INT16_MAX = not supplied). counter = reports received: the ESC reports once per control
    tick, so it is the tick number of the latest report (mod 2^16).

    Without ESC telemetry ESC_INFO is sent only while the FDD flags a motor: info 0 (no ESC
    reports), counter 0, time_usec = now, failure_flags from the FDD alone."""
    esc = esc_sample(ep)
    n = ep.ap.n_actuators
    fdd_flags, dead = esc_fault_flags(ep, n)
    if esc is None:
        if not any(fdd_flags):
            return None
        stamp, counter, online = ep.now_us, 0, 0
        cur = np.full(n, np.nan)
    else:
        w, cur = esc.rotor_speed_rad_s, esc.current_a
        n = len(w)
        fdd_flags = (fdd_flags + [0] * n)[:n]
        stamp = esc.timestamp_us
        counter = (esc.timestamp_us // ep.ap.tick_us) & 0xFFFF
        online = 0
        for i in range(min(n, 8)):
            if math.isfinite(float(w[i])) and math.isfinite(float(cur[i])):
                online |= 1 << i
        online &= ~dead & 0xFF
    limit = float(ep.ap.airframe.motor.esc_current_limit_a)
    msgs = []
    for first in range(0, n, ESC_BATCH):
        flags = [0] * ESC_BATCH
        for k in range(min(ESC_BATCH, n - first)):
            ci = float(cur[first + k])
            flags[k] = fdd_flags[first + k]
            if math.isfinite(ci) and ci > limit:
                flags[k] |= D.ESC_FAILURE_OVER_CURRENT
        msgs.append(D.MAVLink_esc_info_message(first, stamp, counter, min(n, 255),
                                               D.ESC_CONNECTION_TYPE_DSHOT, online, flags,
                                               [0] * ESC_BATCH, [INT16_MAX] * ESC_BATCH))
    return _one_or_many(msgs)


# ------------------------------------------------------------------ FDD / reliability numbers
#: NAMED_VALUE_FLOAT stream content (names <= 10 chars; n = motor number 1..N)
NAMED_VALUES_DOC = (
    ("EFFn", "FaultReport.effectiveness[n-1]: online effectiveness estimate, 0 dead .. 1 healthy"),
    ("EFAn", "FaultReport.effectiveness_accepted[n-1]: what the mixer uses"),
    ("AEFF", "FaultReport.saturation_depth_eff: a_eff (REFERENCE 000)"),
    ("KEFF", "FaultReport.cutback_gain: K_eff"),
    ("RSTAT", "FaultReport.residual_stat: normalised residual (NIS/dof, ~1 healthy)"),
    ("RG", "ReliabilityReport.system_reliability: R_g(t)"),
    ("RGH", "ReliabilityReport.horizon_reliability: R_g at horizon_s"),
    ("RIn", "ReliabilityReport.reliability[n-1]: R_i(t)"),
    ("WUn", "ReliabilityReport.weights[n-1]: mixer weight W_u"),
)


def named_values(ep: Any) -> list[tuple[str, float]]:
    """(name, value) pairs of the NAMED_VALUE_FLOAT stream, in send order (see
    NAMED_VALUES_DOC); the reliability entries only once a ReliabilityReport exists."""
    out: list[tuple[str, float]] = []
    report = fault_report(ep)
    if report is not None:
        out += [(f"EFF{i + 1}", float(x)) for i, x in enumerate(report.effectiveness)]
        out += [(f"EFA{i + 1}", float(x)) for i, x in enumerate(report.effectiveness_accepted)]
        out += [("AEFF", float(report.saturation_depth_eff)), ("KEFF", float(report.cutback_gain)),
                ("RSTAT", float(report.residual_stat))]
    rel = getattr(ep.ap, "reliability_report", None)
    if rel is not None:
        out += [("RG", float(rel.system_reliability)), ("RGH", float(rel.horizon_reliability))]
        out += [(f"RI{i + 1}", float(x)) for i, x in enumerate(rel.reliability)]
        out += [(f"WU{i + 1}", float(x)) for i, x in enumerate(rel.weights)]
    return out


def _named_value_float(ep: Any) -> Any:
    """The FDD and reliability numbers as NAMED_VALUE_FLOAT, all names each time the stream is
    due (one stream item, like the ESC batches), time_boot_ms = the vehicle clock."""
    values = named_values(ep)
    if not values:
        return None
    t_ms = (ep.now_us // 1000) & 0xFFFFFFFF
    return _one_or_many([ep.mav.named_value_float_encode(t_ms, name.encode()[:10], _f32(v))
                         for name, v in values])


BUILDERS: dict[int, Callable[[Any], Any]] = {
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
    M.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: _highres_imu,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: _servo_output_raw,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: _actuator_output_status,
    M.MAVLINK_MSG_ID_ODOMETRY: _odometry,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: _position_target_local,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: _position_target_global,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: _mission_current,
    D.MAVLINK_MSG_ID_ESC_STATUS: _esc_status,
    D.MAVLINK_MSG_ID_ESC_INFO: _esc_info,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: _named_value_float,
    D.MAVLINK_MSG_ID_BATTERY_INFO: _battery_info,
}


def can_build(msg_id: int) -> bool:
    return msg_id in BUILDERS or msg_id in ON_REQUEST


def build(ep: Any, msg_id: int) -> Any:
    fn = BUILDERS.get(msg_id) or ON_REQUEST.get(msg_id)
    return fn(ep) if fn is not None else None


def _autopilot_version(ep: Any) -> Any:
    caps = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
    from ftcstack.mavlink.endpoint import FLIGHT_SW_VERSION
    uid = 0x4654_4300_0000_0000 | ep.sysid      # "FTC" + sysid
    return ep.mav.autopilot_version_encode(caps, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                           [0] * 8, 0, 0, uid, [0] * 18)


#: messages sent only on request (REQUEST_MESSAGE), besides every stream above
ON_REQUEST: dict[int, Callable[[Any], Any]] = {
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}
