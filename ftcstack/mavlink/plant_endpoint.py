"""MAVLink for the papers' own plants (issue 7; docs/MAVLINK.md "The papers' plants"): the same
links, framing, parameter protocol, FTP NAK, STATUSTEXT and COMMAND_ACK rules as the multirotor
endpoint (this class is a :class:`~ftcstack.mavlink.endpoint.MavlinkEndpoint`), with the
vehicle-level subset a ground tool needs from a rig that is not a multirotor:

* streams: HEARTBEAT 1 Hz (MAV_TYPE of the plant, autopilot PX4, custom mode OFFBOARD while the
  closed loop runs (armed), MANUAL otherwise), SYS_STATUS 2 Hz, ATTITUDE 20 Hz (the plant's
  angles mapped onto roll / pitch / yaw, see ftcstack/harness/plant_sitl.py), GLOBAL_POSITION_INT 2 Hz
  and HOME_POSITION on request (the rig sits at PX4 SITL's home), EXTENDED_SYS_STATE 1 Hz,
  NAMED_VALUE_FLOAT 2 Hz (the stack's status: estimates, fault estimates; names cut to 10
  characters), AUTOPILOT_VERSION on request;
* commands: ARM_DISARM (closed loop on / off), DO_SET_MODE (OFFBOARD / Hold accepted: both fly
  the reference), INJECT_FAILURE (unit 101 = actuator, needs SYS_FAILURE_EN = 1 like PX4),
  CONDITION_YAW (heading reference, deg), REQUEST_MESSAGE, SET_MESSAGE_INTERVAL,
  GET_HOME_POSITION; anything else UNSUPPORTED;
* SET_ATTITUDE_TARGET: the attitude quaternion's roll / pitch / yaw become the stack's
  reference (what each plant takes from it: PlantVehicleSpec.reference_doc).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.endpoint import AUTOPILOT_COMPID, LinkState, MavlinkEndpoint
from ftcstack.mavlink.links import Link

#: the rig's place: PX4 SITL's default home (lat deg, lon deg, alt AMSL m)
HOME = (47.397742, 8.545594, 488.0)
PLANT_STREAMS_HZ = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
                    M.MAVLINK_MSG_ID_ATTITUDE: 20.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 2.0,
                    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
                    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 2.0}
_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_GEOFENCE)
_CAPS = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
         | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
         | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)


def _euler_from_quaternion(q: list[float]) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def short_names(keys: tuple[str, ...] | list[str]) -> dict[str, str]:
    """NAMED_VALUE_FLOAT names (10 chars) for the stack's status keys: a key of <= 10 chars as
    is, a longer one as its first 6 and last 4 characters (``gamma_hat_a2`` -> ``gamma_t_a2``),
    a clash numbered (``xxxxxxxx~1``). Documented per plant in docs/MAVLINK.md."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for key in keys:
        name = key if len(key) <= 10 else key[:6] + key[-4:]
        k = 1
        while name in used:
            name = f"{name[:8]}~{k}"
            k += 1
        used.add(name)
        out[key] = name
    return out


class PlantMavlinkEndpoint(MavlinkEndpoint):
    """MAVLink for a :class:`ftcstack.harness.plant_sitl.PlantSitlVehicle` (see the module docstring)."""

    def __init__(self, vehicle: Any, links: list[Link], sysid: int = 1,
                 params_path: str | Path | None = None) -> None:  # noqa: D107 - no super(): no multirotor
        self.vehicle = vehicle
        self.ap = vehicle
        self.params = vehicle.params
        self.sysid = sysid
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPID)
        self.links = [LinkState(link) for link in links]
        for ls in self.links:
            for mid, hz in PLANT_STREAMS_HZ.items():
                ls.interval_us[mid] = int(1e6 / hz)
                ls.next_us[mid] = (mid * 7919 * 4000) % ls.interval_us[mid]
        self.params_path = Path(params_path) if params_path else None
        self.now_us = 0
        self.handler_errors = 0
        self.reboot_requested = False
        self._tick_cache: dict[int, bytes] = {}
        self._tick_cache_us = -1
        self.messages_in = 0
        self.last_gcs_heartbeat_us = -1
        self.gcs_seen = False
        self._statustext_id = 0
        self.mav_type = int(vehicle.spec.mav_type)
        self._named_keys: tuple = ()
        self._named: dict[str, str] = {}
        self._handlers: dict[str, Callable[[Any, LinkState, Any], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "TIMESYNC": self._on_timesync,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
        }

    # ------------------------------------------------------------------ the tick
    def step(self, now_us: int) -> None:
        self.now_us = now_us
        for ls in self.links:
            try:
                received = ls.link.poll(65536)
            except Exception:  # noqa: BLE001 - a transport error must not stop the loop
                self.handler_errors += 1
                received = []
            for msg, peer in received:
                self.messages_in += 1
                self._dispatch(msg, ls, peer)
        for part in (self._send_events, self._send_all_streams):
            try:
                part(now_us)
            except Exception:  # noqa: BLE001
                self.handler_errors += 1

    def _send_events(self, now_us: int) -> None:
        for text in self.vehicle.drain_events():
            self.vehicle.log.event(now_us * 1e-6, text)
            self.statustext(text)

    def _on_heartbeat(self, msg: Any, ls: LinkState, peer: Any) -> None:
        if msg.type == M.MAV_TYPE_GCS or msg.get_srcSystem() >= 200:
            self.last_gcs_heartbeat_us = self.now_us
            self.gcs_seen = True

    # ------------------------------------------------------------------ commands
    def _command(self, msg: Any, ls: LinkState, cmd: int, p: list[float], frame: int | None) -> None:
        result, reason = self._handle(msg, ls, cmd, p)
        if result is not None:
            self.ack(ls, msg, cmd, result, reason=reason)

    def _handle(self, msg: Any, ls: LinkState, cmd: int, p: list[float]) -> tuple[int | None, str]:
        v = self.vehicle
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return M.MAV_RESULT_DENIED, "Arm: param1 must be 0 or 1"
            arm = p[0] == 1.0
            if arm != v.armed:
                v.armed = arm
                v.events.append("Armed: closed loop on" if arm else "Disarmed: closed loop off")
            return M.MAV_RESULT_ACCEPTED, ""
        if cmd == M.MAV_CMD_DO_SET_MODE:
            main = int(p[1]) if math.isfinite(p[1]) else -1
            sub = int(p[2]) if math.isfinite(p[2]) else 0
            if (main, sub) in ((6, 0), (4, 3), (4, 0)):
                return M.MAV_RESULT_ACCEPTED, ""
            return M.MAV_RESULT_DENIED, (f"Set mode: {v.spec.name} flies OFFBOARD (the reference); "
                                         f"mode {main}/{sub} refused")
        if cmd == M.MAV_CMD_INJECT_FAILURE:
            if int(self.params["SYS_FAILURE_EN"]) != 1:
                return M.MAV_RESULT_DENIED, "Failure injection disabled (SYS_FAILURE_EN = 0)"
            if not all(math.isfinite(x) for x in p[:3]):
                return M.MAV_RESULT_DENIED, "Failure injection: unit, type, instance must be numbers"
            return v.inject_failure(int(p[0]), int(p[1]), int(p[2]), p[3])
        if cmd == M.MAV_CMD_CONDITION_YAW:
            if not math.isfinite(p[0]):
                return M.MAV_RESULT_DENIED, "Heading: param1 must be an angle in deg"
            why = v.set_reference(math.nan, math.nan, math.radians(p[0]))
            return (M.MAV_RESULT_DENIED, why) if why else (M.MAV_RESULT_ACCEPTED, "")
        if cmd in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                   M.MAV_CMD_GET_HOME_POSITION):
            mid = {M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                   M.MAV_CMD_GET_HOME_POSITION: M.MAVLINK_MSG_ID_HOME_POSITION}.get(cmd)
            if mid is None:
                if not math.isfinite(p[0]):
                    return M.MAV_RESULT_DENIED, ""
                mid = int(p[0])
            m = self.build(mid)
            if m is None:
                return M.MAV_RESULT_UNSUPPORTED, ""
            self.send(m, ls)
            return M.MAV_RESULT_ACCEPTED, ""
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])) or not 0 <= p[0] <= 0xFFFFFF:
                return M.MAV_RESULT_DENIED, ""
            return self.set_interval(ls, int(p[0]), p[1]), ""
        return M.MAV_RESULT_UNSUPPORTED, ""

    def _on_set_attitude_target(self, msg: Any, ls: LinkState, peer: Any) -> None:
        q = [float(x) for x in msg.q]
        norm = math.sqrt(sum(x * x for x in q))
        if not (math.isfinite(norm) and abs(norm - 1.0) < 0.05):
            self.statustext("Attitude target refused: quaternion not unit", M.MAV_SEVERITY_WARNING)
            return
        roll, pitch, yaw = _euler_from_quaternion([x / norm for x in q])
        why = self.vehicle.set_reference(roll, pitch, yaw)
        if why:
            self.statustext(f"Attitude target refused: {why}", M.MAV_SEVERITY_WARNING)

    # ------------------------------------------------------------------ streams
    def build(self, mid: int) -> Any:
        """One telemetry message by id (None: not offered)."""
        v = self.vehicle
        t_ms = int(self.now_us // 1000) & 0xFFFFFFFF
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if v.armed:
                base |= M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_GUIDED_ENABLED
            custom = (6 << 16) if v.armed else (1 << 16)
            state = M.MAV_STATE_ACTIVE if v.armed else M.MAV_STATE_STANDBY
            return self.mav.heartbeat_encode(self.mav_type, M.MAV_AUTOPILOT_PX4, base, custom, state)
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return self.mav.sys_status_encode(_SENSORS, _SENSORS, _SENSORS, 0, 0, -1, -1,
                                              0, 0, 0, 0, 0, 0)
        if mid == M.MAVLINK_MSG_ID_ATTITUDE:
            r, p, y = (float(a) if math.isfinite(a) else 0.0 for a in v.attitude())
            return self.mav.attitude_encode(t_ms, r, p, y, 0.0, 0.0, 0.0)
        if mid in (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_HOME_POSITION):
            lat, lon, alt = int(HOME[0] * 1e7), int(HOME[1] * 1e7), int(HOME[2] * 1000)
            if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
                return self.mav.home_position_encode(lat, lon, alt, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0,
                                                     int(self.now_us))
            yaw = v.attitude()[2]
            hdg = int(math.degrees(yaw) % 360 * 100) if math.isfinite(yaw) else 65535
            return self.mav.global_position_int_encode(t_ms, lat, lon, alt, 0, 0, 0, 0, hdg)
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = M.MAV_LANDED_STATE_IN_AIR if v.armed else M.MAV_LANDED_STATE_ON_GROUND
            return self.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.mav.autopilot_version_encode(_CAPS, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                     0, 0, self.sysid, [0] * 18)
        return None

    def _send_streams(self, ls: LinkState, now_us: int) -> None:
        for mid, interval in ls.interval_us.items():
            if interval <= 0 or now_us < ls.next_us.get(mid, 0):
                continue
            due = ls.next_us.get(mid, 0)
            ls.next_us[mid] = (due + interval) if now_us - due < interval else now_us + interval
            if mid == M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
                self._send_named(ls)
                continue
            msg = self.build(mid)
            if msg is not None:
                self.send(msg, ls)

    def _send_named(self, ls: LinkState) -> None:
        """The stack's status as NAMED_VALUE_FLOAT, every number (names: :func:`short_names`)."""
        t_ms = int(self.now_us // 1000) & 0xFFFFFFFF
        status = self.vehicle.status
        if self._named_keys != tuple(status):
            self._named_keys = tuple(status)
            self._named = short_names(self._named_keys)
        for key, val in status.items():
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                try:
                    val = float(val)
                except (TypeError, ValueError):
                    continue
            self.send(self.mav.named_value_float_encode(t_ms, self._named[key].encode(), float(val)), ls)

    streams_hz = PLANT_STREAMS_HZ

    def can_build(self, msg_id: int) -> bool:
        return msg_id in PLANT_STREAMS_HZ or self.build(msg_id) is not None
