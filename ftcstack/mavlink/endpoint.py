"""The MAVLink endpoint of one vehicle: a PX4 SITL look-alike (MAVLink 2, common dialect).

Called once per control tick by the SITL loop (``step(now_us)``), after the autopilot:

1. read every link, bounded (``MAX_BYTES_PER_TICK`` per link), and handle each message:
   commands (COMMAND_LONG/INT -> COMMAND_ACK from 1/1 to the sender, in the same tick),
   params, missions (:mod:`ftcstack.mavlink.mission_protocol`), offboard setpoints, manual
   control, TIMESYNC, FTP (a fast NAK so MAVProxy falls back to PARAM_REQUEST_LIST);
2. send the streams that are due on each link (HEARTBEAT 1 Hz and PX4-like default rates,
   changed per link by SET_MESSAGE_INTERVAL), timed on the vehicle's clock;
3. STATUSTEXT for the commander's events.

It reads the stack's topics and writes requests to the commander; it never blocks (sockets are
non-blocking) and nothing a peer sends can raise out of ``step``: a handler that fails is
counted (``handler_errors``) and answered with MAV_RESULT_FAILED where a command was asked.
"""

from __future__ import annotations

import logging
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from ftcstack.mavlink.links import Link
from ftcstack.params import Param, ParamStore
from ftcstack.topics import NavState

log = logging.getLogger(__name__)
M = mavlink2

MAX_BYTES_PER_TICK = 16384
AUTOPILOT_COMPID = 1
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255   # 0.1.0, release type 255 = official
FTP_NAK, FTP_ERR_FILE_NOT_FOUND = 129, 10

#: PX4 main/sub mode -> NavState
MODE_BY_MAIN_SUB = {(s.main_mode, s.sub_mode): s for s in NavState}
MODE_BY_MAIN_SUB.update({(1, 0): NavState.MANUAL, (2, 0): NavState.ALTCTL, (3, 0): NavState.POSCTL,
                         (4, 0): NavState.AUTO_LOITER, (5, 0): NavState.ACRO,
                         (6, 0): NavState.OFFBOARD, (7, 0): NavState.STABILIZED})

#: default streams (Hz), like PX4's "onboard"/"normal" mode sets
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
    291: 2.0, 290: 1.0,   # ESC_STATUS, ESC_INFO (project dialect ftcstack.mavlink.dialect)
    372: 0.1,             # BATTERY_INFO (project dialect): static / slow, "very low rate"
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1.0,   # FDD / reliability numbers (telemetry.named_values)
}

#: STATUSTEXT severity of an event by its text (lower-case substrings, first match wins), for
#: events that do not carry their own (an event object with a ``severity`` attribute, e.g.
#: :class:`ftcstack.topics.StatusEvent`, keeps it): failsafes, kills and "cannot hold" CRITICAL;
#: a detection, isolation or loss WARNING; an estimate, re-allocation or recovery NOTICE;
#: everything else INFO.
SEVERITY_RULES: tuple[tuple[tuple[str, ...], int], ...] = (
    (("ailsafe", "kill", "cannot hold", "abort", "emergency"), M.MAV_SEVERITY_CRITICAL),
    (("landing detected", "takeoff detected"), M.MAV_SEVERITY_INFO),
    (("recovered", "cleared", "regained", "restored"), M.MAV_SEVERITY_NOTICE),
    (("fault", "detected", "isolated", "lost", "given up", "failed", "breached", "refused",
      "not compensable", "stuck", "dropout", "relaxed hover", "expected"),
     M.MAV_SEVERITY_WARNING),
    (("effectiveness", "re-allocat", "reallocat", "reconfigur", "estimate"),
     M.MAV_SEVERITY_NOTICE),
)


def event_severity(event: Any) -> int:
    """MAV_SEVERITY of an event (a str, or an object with ``severity`` and ``str(event)``)."""
    sev = getattr(event, "severity", None)
    if isinstance(sev, int) and 0 <= sev <= 7:
        return sev
    text = str(event).lower()
    for needles, severity in SEVERITY_RULES:
        if any(k in text for k in needles):
            return severity
    return M.MAV_SEVERITY_INFO

# SYS_STATUS sensor bits
SENSOR_BITS = {
    "gyro": M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    "accel": M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "mag": M.MAV_SYS_STATUS_SENSOR_3D_MAG,
    "baro": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "gps": M.MAV_SYS_STATUS_SENSOR_GPS,
    "rate": M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL,
    "att": M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION,
    "yaw": M.MAV_SYS_STATUS_SENSOR_YAW_POSITION,
    "z": M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL,
    "xy": M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL,
    "motors": M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
    "fence": M.MAV_SYS_STATUS_GEOFENCE,
    "ahrs": M.MAV_SYS_STATUS_AHRS,
    "battery": M.MAV_SYS_STATUS_SENSOR_BATTERY,
    "prearm": M.MAV_SYS_STATUS_PREARM_CHECK,
}


def _int_as_float(value: int) -> float:
    """PX4's bytewise encoding of an INT32 parameter in PARAM_VALUE.param_value."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def _float_as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", float(value)))[0]


def _finite(x: float, default: float = 0.0) -> float:
    return x if isinstance(x, (int, float)) and math.isfinite(x) else default


@dataclass
class LinkState:
    """Per-link stream schedule (SET_MESSAGE_INTERVAL applies to the link it came on)."""

    link: Link
    interval_us: dict[int, int] = field(default_factory=dict)
    next_us: dict[int, int] = field(default_factory=dict)
    param_queue: list[int] = field(default_factory=list)


class MavlinkEndpoint:
    """MAVLink for one vehicle. ``vehicle`` is the :class:`ftcstack.harness.sitl.SitlVehicle` (the
    endpoint reads its autopilot's topics; failure injection goes through
    ``vehicle.inject_failure``, the documented SITL hook)."""

    def __init__(self, vehicle: Any, links: list[Link], sysid: int = 1,
                 params_path: str | Path | None = None) -> None:
        self.vehicle = vehicle
        self.ap = vehicle.autopilot
        self.params: ParamStore = self.ap.params
        self.sysid = sysid
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPID)
        self.links = [LinkState(link) for link in links]
        for ls in self.links:
            for mid, hz in DEFAULT_STREAMS_HZ.items():
                ls.interval_us[mid] = int(1e6 / hz)
                # staggered phases (on the 4 ms grid) so the streams do not all fall in one tick
                ls.next_us[mid] = (mid * 7919 * 4000) % ls.interval_us[mid]
            ls.interval_us[M.MAVLINK_MSG_ID_HEARTBEAT] = 1_000_000
        self.params_path = Path(params_path) if params_path else None
        self.now_us = 0
        self.handler_errors = 0
        self.reboot_requested = False
        self._tick_cache: dict[int, bytes] = {}   # packed stream messages of this tick
        self._tick_cache_us = -1
        self.messages_in = 0
        self.last_gcs_heartbeat_us = -1
        self.gcs_seen = False
        self._statustext_id = 0
        self.mav_type = int(self.ap.airframe.mav_type)
        self.SENSOR_BITS = SENSOR_BITS
        from ftcstack.mavlink.mission_protocol import MissionServer
        self.missions = MissionServer(self)
        self._handlers: dict[str, Callable[[Any, LinkState, Any], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_set_position_target_global,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "MANUAL_CONTROL": self._on_manual_control,
            "TIMESYNC": self._on_timesync,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
            "SET_MODE": self._on_set_mode_msg,
        }
        for name in self.missions.HANDLED:
            self._handlers[name] = self.missions.handle

    # ------------------------------------------------------------------ sending
    def _pack(self, msg: Any) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(buf)

    def send(self, msg: Any, to: LinkState | None = None) -> None:
        """Send on one link (a reply) or on all links (a broadcast)."""
        data = self._pack(msg)
        for ls in ([to] if to is not None else self.links):
            ls.link.send(data)

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT on all links; texts over 50 chars go in chunks with an id (MAVLink 2)."""
        raw = text.encode("utf-8", "replace")
        if len(raw) <= 50:
            self.send(self.mav.statustext_encode(severity, raw, 0, 0))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        for k in range(0, len(raw), 50):
            self.send(self.mav.statustext_encode(severity, raw[k:k + 50], self._statustext_id, k // 50))
        if len(raw) % 50 == 0:
            self.send(self.mav.statustext_encode(severity, b"", self._statustext_id, len(raw) // 50))

    def ack(self, ls: LinkState, msg: Any, command: int, result: int, progress: int = 0,
            reason: str = "") -> None:
        self.send(self.mav.command_ack_encode(command, result, progress, 0,
                                              msg.get_srcSystem(), msg.get_srcComponent()), ls)
        if reason:
            sev = M.MAV_SEVERITY_WARNING if result != M.MAV_RESULT_ACCEPTED else M.MAV_SEVERITY_INFO
            self.statustext(reason, sev)

    # ------------------------------------------------------------------ the tick
    def step(self, now_us: int) -> None:
        self.now_us = now_us
        for ls in self.links:
            try:
                received = ls.link.poll(MAX_BYTES_PER_TICK)
            except Exception:  # noqa: BLE001 - a transport error must not stop the loop
                self.handler_errors += 1
                received = []
            for msg, peer in received:
                self.messages_in += 1
                self._dispatch(msg, ls, peer)
        # every part is guarded: whatever state a peer's requests left behind, the loop goes on
        for part in (self._send_events, self._check_datalink,
                     self.missions.step, self._send_all_streams):
            try:
                part(now_us)
            except Exception as err:  # noqa: BLE001
                self.handler_errors += 1
                log.warning("MAVLink endpoint %s failed: %s", getattr(part, "__name__", part), err)

    def _send_events(self, now_us: int) -> None:
        for event in self.ap.drain_events():
            text = str(event)
            self.vehicle.log.event(now_us * 1e-6, text)
            self.statustext(text, event_severity(event))

    def _send_all_streams(self, now_us: int) -> None:
        for ls in self.links:
            self._send_params(ls)
            self._send_streams(ls, now_us)

    def _dispatch(self, msg: Any, ls: LinkState, peer: Any) -> None:
        handler = self._handlers.get(msg.get_type())
        if handler is None:
            return
        target_sys = getattr(msg, "target_system", None)
        if target_sys not in (None, 0, self.sysid):
            return                       # for another vehicle
        target_comp = getattr(msg, "target_component", None)
        if target_comp not in (None, 0, AUTOPILOT_COMPID) and msg.get_type() != "HEARTBEAT":
            return
        try:
            handler(msg, ls, peer)
        except Exception as err:  # noqa: BLE001 - nothing a peer sends may crash the loop
            self.handler_errors += 1
            log.warning("MAVLink handler %s failed: %s", msg.get_type(), err)
            if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
                self.ack(ls, msg, int(getattr(msg, "command", 0)) & 0xFFFF, M.MAV_RESULT_FAILED)

    # ------------------------------------------------------------------ link health
    def _on_heartbeat(self, msg: Any, ls: LinkState, peer: Any) -> None:
        if msg.type == M.MAV_TYPE_GCS or msg.get_srcSystem() >= 200:
            self.last_gcs_heartbeat_us = self.now_us
            if not self.gcs_seen:
                self.gcs_seen = True
            if self.ap.commander.datalink_lost:
                self.ap.commander.set_datalink(False)

    def _check_datalink(self, now_us: int) -> None:
        if not self.gcs_seen or self.ap.commander.datalink_lost:
            return
        if now_us - self.last_gcs_heartbeat_us > self.params["COM_DL_LOSS_T"] * 1e6:
            self.ap.commander.set_datalink(True)

    # ------------------------------------------------------------------ commands
    def _on_command_long(self, msg: Any, ls: LinkState, peer: Any) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg, ls, int(msg.command), p, frame=None)

    def _on_command_int(self, msg: Any, ls: LinkState, peer: Any) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z]
        self._command(msg, ls, int(msg.command), p, frame=int(msg.frame))

    def _command(self, msg: Any, ls: LinkState, cmd: int, p: list[float], frame: int | None) -> None:
        from ftcstack.mavlink import commands
        result, reason = commands.handle(self, msg, ls, cmd, p, frame)
        if result is not None:
            self.ack(ls, msg, cmd, result, reason=reason)

    def _on_set_mode_msg(self, msg: Any, ls: LinkState, peer: Any) -> None:
        """Legacy SET_MODE: custom_mode carries PX4 main/sub like HEARTBEAT."""
        main = (msg.custom_mode >> 16) & 0xFF
        sub = (msg.custom_mode >> 24) & 0xFF
        state = MODE_BY_MAIN_SUB.get((main, sub))
        if state is not None:
            from ftcstack.mavlink.commands import request_mode
            ok, why = request_mode(self, state)
            if not ok:
                self.statustext(why, M.MAV_SEVERITY_WARNING)

    # ------------------------------------------------------------------ params
    def _param_value(self, index: int) -> Any:
        decl: Param = self.params.table[index]
        value = self.params[decl.name]
        if decl.type == "INT32":
            return self.mav.param_value_encode(decl.name.encode(), _int_as_float(value),
                                               M.MAV_PARAM_TYPE_INT32, len(self.params), index)
        return self.mav.param_value_encode(decl.name.encode(), float(value),
                                           M.MAV_PARAM_TYPE_REAL32, len(self.params), index)

    def _on_param_request_list(self, msg: Any, ls: LinkState, peer: Any) -> None:
        ls.param_queue = list(range(len(self.params)))

    def _send_params(self, ls: LinkState) -> None:
        for _ in range(min(len(ls.param_queue), 25)):   # bounded per tick
            self.send(self._param_value(ls.param_queue.pop(0)), ls)

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("utf-8", "replace")
        return str(raw).split("\x00", 1)[0]

    def _on_param_request_read(self, msg: Any, ls: LinkState, peer: Any) -> None:
        name = self._param_name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(self.params):
                self.send(self._param_value(msg.param_index), ls)
            return
        index = self.params.index_of.get(name)
        if index is not None:
            self.send(self._param_value(index), ls)
        # unknown names are not answered (PX4 does the same; the client times out)

    def _on_param_set(self, msg: Any, ls: LinkState, peer: Any) -> None:
        name = self._param_name(msg.param_id)
        index = self.params.index_of.get(name)
        if index is None:
            shown = "".join(ch if 32 <= ord(ch) < 127 else "?" for ch in name)[:16]
            self.statustext(f"Param set: unknown parameter {shown}", M.MAV_SEVERITY_WARNING)
            return
        decl = self.params.table[index]
        value: float = msg.param_value
        if decl.type == "INT32":
            if msg.param_type in (M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_UINT32,
                                  M.MAV_PARAM_TYPE_INT16, M.MAV_PARAM_TYPE_UINT16,
                                  M.MAV_PARAM_TYPE_INT8, M.MAV_PARAM_TYPE_UINT8):
                value = _float_as_int(msg.param_value)      # PX4 bytewise encoding
            elif not (math.isfinite(value) and float(value).is_integer()):
                self.statustext(f"Param set refused: {name}: expected an integer, got {value:g}",
                                M.MAV_SEVERITY_WARNING)
                self.send(self._param_value(index), ls)
                return
        problem = self.params.set(name, value)
        if problem:
            self.statustext(f"Param set refused: {problem}", M.MAV_SEVERITY_WARNING)
        else:
            self.save_params()
        self.send(self._param_value(index), ls)            # echo (the old value if refused)

    def save_params(self) -> None:
        """Persist the values of this instance atomically (tmp file + rename)."""
        if self.params_path is None:
            return
        self.params_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.params_path.with_suffix(self.params_path.suffix + ".tmp")
        self.params.save(tmp)
        tmp.replace(self.params_path)

    # ------------------------------------------------------------------ offboard / manual
    def _local_target(self, type_mask: int, pos: tuple, vel: tuple, acc: tuple,
                      yaw: float, yaw_rate: float):
        from ftcstack.topics import TrajectorySetpoint
        ignore = lambda bit: bool(type_mask & bit)  # noqa: E731
        nan = float("nan")
        pos_v = np.array([nan] * 3 if ignore(7) else [_finite(v, nan) for v in pos])
        vel_v = np.array([nan] * 3 if ignore(7 << 3) else [_finite(v, nan) for v in vel])
        acc_v = np.array([nan] * 3 if ignore(7 << 6) else [_finite(v, nan) for v in acc])
        yaw_v = nan if ignore(1 << 10) else _finite(yaw, nan)
        rate_v = nan if ignore(1 << 11) else _finite(yaw_rate, nan)
        return TrajectorySetpoint(self.now_us, pos_v, vel_v, acc_v, yaw_v, rate_v)

    def _on_set_position_target_local(self, msg: Any, ls: LinkState, peer: Any) -> None:
        if msg.coordinate_frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED,
                                        M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            return
        sp = self._local_target(msg.type_mask, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz),
                                (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate)
        est = self.ap.estimate
        if msg.coordinate_frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED) and est is not None:
            yaw = float(est.euler_rad[2])
            c, s_ = math.cos(yaw), math.sin(yaw)

            def rot(v: np.ndarray) -> np.ndarray:
                return np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1], v[2]])
            pos = rot(sp.pos_ned_m) + est.pos_ned_m if msg.coordinate_frame == M.MAV_FRAME_BODY_OFFSET_NED \
                else sp.pos_ned_m
            sp = type(sp)(sp.timestamp_us, pos, rot(sp.vel_ned_m_s), rot(sp.accel_ned_m_s2),
                          sp.yaw_rad, sp.yaw_rate_rad_s)
        elif msg.coordinate_frame == M.MAV_FRAME_LOCAL_OFFSET_NED and est is not None:
            sp = type(sp)(sp.timestamp_us, sp.pos_ned_m + est.pos_ned_m, sp.vel_ned_m_s,
                          sp.accel_ned_m_s2, sp.yaw_rad, sp.yaw_rate_rad_s)
        self.ap.commander.offboard_setpoint(self.now_us, trajectory=sp)

    def _on_set_position_target_global(self, msg: Any, ls: LinkState, peer: Any) -> None:
        est = self.ap.estimator
        if not est.origin_set:
            return
        pos = (float("nan"),) * 3
        if not msg.type_mask & 7:
            alt = float(msg.alt)
            if msg.coordinate_frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                alt += self.home_alt_amsl()
            pos = tuple(est.geodetic_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt))
        sp = self._local_target(msg.type_mask & ~7 if not msg.type_mask & 7 else msg.type_mask,
                                pos, (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz),
                                msg.yaw, msg.yaw_rate)
        self.ap.commander.offboard_setpoint(self.now_us, trajectory=sp)

    def _on_set_attitude_target(self, msg: Any, ls: LinkState, peer: Any) -> None:
        from ftcstack.topics import AttitudeSetpoint
        q = np.array([_finite(v) for v in msg.q])
        n = float(np.linalg.norm(q))
        if not n > 0.5:
            return
        thrust = _finite(msg.thrust, 0.5)
        thrust = min(max(thrust, 0.0), 1.0)
        # normalised thrust 0..1 -> collective thrust: 0.5 = hover (PX4 MPC_THR_HOVER default)
        thrust_n = thrust / 0.5 * self.ap.hover_thrust_n
        yaw_rate = 0.0 if msg.type_mask & 4 else _finite(msg.body_yaw_rate)
        self.ap.commander.offboard_setpoint(
            self.now_us, attitude=AttitudeSetpoint(self.now_us, q / n, yaw_rate, thrust_n))

    def _on_manual_control(self, msg: Any, ls: LinkState, peer: Any) -> None:
        self.ap.commander.manual_control(self.now_us, msg.x / 1000.0, msg.y / 1000.0,
                                         msg.z / 1000.0, msg.r / 1000.0)

    def _on_timesync(self, msg: Any, ls: LinkState, peer: Any) -> None:
        if msg.tc1 == 0:
            self.send(self.mav.timesync_encode(self.now_us * 1000, msg.ts1), ls)

    def _on_ftp(self, msg: Any, ls: LinkState, peer: Any) -> None:
        """MAVLink FTP is not offered: NAK every request (FileNotFound) at once, so MAVProxy
        falls back to PARAM_REQUEST_LIST without its ~10 s wait."""
        payload = bytes(msg.payload)
        if len(payload) < 12:
            return
        seq = struct.unpack_from("<H", payload, 0)[0]
        session, opcode = payload[2], payload[3]
        if opcode in (FTP_NAK, 128):
            return
        reply = bytearray(251)
        struct.pack_into("<HBBBBBB", reply, 0, (seq + 1) & 0xFFFF, session, FTP_NAK, 1, opcode, 0, 0)
        reply[12] = FTP_ERR_FILE_NOT_FOUND
        self.send(self.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(),
                                                         msg.get_srcComponent(), list(reply)), ls)

    # ------------------------------------------------------------------ battery
    def battery_remaining_pct(self) -> int:
        """Remaining charge in % as PX4 reports it: ceil(100 x the monitor's remaining_frac)
        (the usable charge left, :class:`~ftcstack.topics.BatteryHealth`); -1 = not known yet."""
        h = getattr(self.ap, "battery_health", None)
        frac = float(h.remaining_frac) if h is not None else math.nan
        if not math.isfinite(frac):
            return -1
        return int(max(0, min(100, math.ceil(100.0 * frac - 1e-9))))

    # ------------------------------------------------------------------ geo helpers
    def home_alt_amsl(self) -> float:
        est = self.ap.estimator
        return float(est.origin_alt_amsl_m) - float(self.ap.commander.home_ned_m[2])

    def home_global(self) -> tuple[float, float, float]:
        est = self.ap.estimator
        h = self.ap.commander.home_ned_m
        return est.ned_to_geodetic(h)

    # ------------------------------------------------------------------ streams
    def _send_streams(self, ls: LinkState, now_us: int) -> None:
        from ftcstack.mavlink import telemetry
        if self._tick_cache_us != now_us:       # one packed copy per message per tick
            self._tick_cache = {}
            self._tick_cache_us = now_us
        cache = self._tick_cache
        for mid, interval in ls.interval_us.items():
            if interval <= 0:
                continue
            due = ls.next_us.get(mid, 0)
            if now_us < due:
                continue
            # schedule on a fixed grid so the mean rate is exact
            ls.next_us[mid] = (due + interval) if now_us - due < interval else now_us + interval
            data = cache.get(mid)
            if data is None:
                try:
                    msg = telemetry.build(self, mid)
                    if msg is None:
                        continue
                    data = cache[mid] = self._pack(msg)
                except Exception as err:  # noqa: BLE001 - one bad message must not stop the rest
                    self.handler_errors += 1
                    log.warning("MAVLink stream %d failed: %s", mid, err)
                    continue
            ls.link.send(data)

    #: default stream rates of this endpoint (Hz by message id)
    streams_hz: dict[int, float] = DEFAULT_STREAMS_HZ

    def can_build(self, msg_id: int) -> bool:
        """Whether this endpoint offers message ``msg_id`` (streams, REQUEST_MESSAGE)."""
        from ftcstack.mavlink import telemetry
        return telemetry.can_build(msg_id)

    def set_interval(self, ls: LinkState, msg_id: int, interval_us: float) -> int:
        """SET_MESSAGE_INTERVAL semantics: -1 stop, 0 default rate, > 0 interval in us. The
        HEARTBEAT cannot be stopped or slowed below 1 Hz (DENIED): ground tools count a vehicle
        lost without it (MAVLink: heartbeats at 1 Hz or faster)."""
        if not self.can_build(msg_id):
            return M.MAV_RESULT_UNSUPPORTED
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT and (interval_us < 0 or interval_us > 1_000_000):
            return M.MAV_RESULT_DENIED
        if interval_us < 0:
            ls.interval_us[msg_id] = 0
        elif interval_us == 0:
            hz = self.streams_hz.get(msg_id, 0.0)
            ls.interval_us[msg_id] = int(1e6 / hz) if hz else 0
        else:
            ls.interval_us[msg_id] = max(int(interval_us), int(1e6 / self.ap.tick_hz))
        ls.next_us[msg_id] = self.now_us
        return M.MAV_RESULT_ACCEPTED

    def close(self) -> None:
        for ls in self.links:
            ls.link.close()
