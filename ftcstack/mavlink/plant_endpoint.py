"""MAVLink for the papers' own plants (docs/MAVLINK.md "The papers' plants"): the endpoint core
of :mod:`ftcstack.mavlink.endpoint` (links, framing, parameter protocol, FTP NAK, STATUSTEXT and
COMMAND_ACK rules, REQUEST_MESSAGE and message intervals) with :data:`PLANT_PROFILE`, the
vehicle-level subset a ground tool needs from a rig that is not a multirotor, read through the
rig's :class:`~ftcstack.mavlink.vehicle_view.PlantView`:

* streams: HEARTBEAT 1 Hz (MAV_TYPE of the plant, autopilot PX4, custom mode OFFBOARD while the
  closed loop runs (armed), MANUAL otherwise), SYS_STATUS 2 Hz, ATTITUDE 20 Hz (the plant's
  angles mapped onto roll / pitch / yaw, see ftcstack/harness/plant_sitl.py),
  GLOBAL_POSITION_INT 2 Hz and HOME_POSITION on request (the rig sits at PX4 SITL's home),
  EXTENDED_SYS_STATE 1 Hz, NAMED_VALUE_FLOAT 2 Hz (the stack's status: estimates, fault
  estimates; names cut to 10 characters), AUTOPILOT_VERSION on request;
* commands: ARM_DISARM (closed loop on / off), DO_SET_MODE (OFFBOARD / Hold accepted: both fly
  the reference), INJECT_FAILURE (unit 101 = actuator, needs SYS_FAILURE_EN = 1 like PX4),
  CONDITION_YAW (heading reference, deg), and the core's REQUEST_MESSAGE,
  SET/GET_MESSAGE_INTERVAL, GET_HOME_POSITION; anything else UNSUPPORTED;
* SET_ATTITUDE_TARGET: the attitude quaternion's roll / pitch / yaw become the stack's
  reference (what each plant takes from it: PlantVehicleSpec.reference_doc).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as M

from ftcstack.frames import to_euler
from ftcstack.mavlink.adapters import PLANT_HOME, PlantRigAdapter
from ftcstack.mavlink.endpoint import MavlinkEndpoint
from ftcstack.mavlink.links import Link
from ftcstack.mavlink.vehicle_view import PlantView
from ftcstack.mavlink.wire import (
    Builder,
    CommandHandler,
    LinkContext,
    LinkState,
    MessageHandler,
    VehicleProfile,
    one_or_many,
)
from ftcstack.params import ParamRouter

Ctx = LinkContext[PlantView]

#: the rig's place: PX4 SITL's default home (lat deg, lon deg, alt AMSL m)
HOME = PLANT_HOME
PLANT_STREAMS_HZ = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
                    M.MAVLINK_MSG_ID_ATTITUDE: 20.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 2.0,
                    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
                    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 2.0}
_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_GEOFENCE)
_CAPS = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
         | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
         | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
#: PX4 modes a rig accepts (OFFBOARD, Hold, Loiter: all fly the reference)
FLOWN_MODES = ((6, 0), (4, 3), (4, 0))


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


# ------------------------------------------------------------------ commands
def _arm_disarm(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    if p[0] not in (0.0, 1.0):
        return DENIED, "Arm: param1 must be 0 or 1"
    ep.view.set_armed(p[0] == 1.0)
    return ACCEPTED, ""


def _set_mode(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    main = int(p[1]) if math.isfinite(p[1]) else -1
    sub = int(p[2]) if math.isfinite(p[2]) else 0
    if (main, sub) in FLOWN_MODES:
        return ACCEPTED, ""
    return DENIED, (f"Set mode: {ep.view.name} flies OFFBOARD (the reference); "
                    f"mode {main}/{sub} refused")


def _inject_failure(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    if not ep.settings.failure_injection_enabled:
        return DENIED, "Failure injection disabled (SYS_FAILURE_EN = 0)"
    if not all(math.isfinite(x) for x in p[:3]):
        return DENIED, "Failure injection: unit, type, instance must be numbers"
    return ep.view.inject_failure(int(p[0]), int(p[1]), int(p[2]), p[3])


def _condition_yaw(ep: Ctx, ls: LinkState, p: list[float], frame: int | None) -> tuple[int, str]:
    if not math.isfinite(p[0]):
        return DENIED, "Heading: param1 must be an angle in deg"
    why = ep.view.set_reference(math.nan, math.nan, math.radians(p[0]))
    return (DENIED, why) if why else (ACCEPTED, "")


PLANT_COMMANDS: Mapping[int, CommandHandler] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_INJECT_FAILURE: _inject_failure,
    M.MAV_CMD_CONDITION_YAW: _condition_yaw,
}


def _set_attitude_target(ep: Ctx, msg: Any, ls: LinkState) -> None:
    q = [float(x) for x in msg.q]
    norm = math.sqrt(sum(x * x for x in q))
    if not (math.isfinite(norm) and abs(norm - 1.0) < 0.05):
        ep.statustext("Attitude target refused: quaternion not unit", M.MAV_SEVERITY_WARNING)
        return
    w, x, y, z = (c / norm for c in q)
    roll, pitch, yaw = to_euler((w, x, y, z))
    why = ep.view.set_reference(roll, pitch, yaw)
    if why:
        ep.statustext(f"Attitude target refused: {why}", M.MAV_SEVERITY_WARNING)


PLANT_MESSAGES: Mapping[str, MessageHandler] = {"SET_ATTITUDE_TARGET": _set_attitude_target}


# ------------------------------------------------------------------ messages
def _t_ms(ep: Ctx) -> int:
    return int(ep.now_us // 1000) & 0xFFFFFFFF


def _heartbeat(ep: Ctx) -> Any:
    armed = ep.view.armed()
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    custom = (6 << 16) if armed else (1 << 16)
    state = M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY
    return ep.mav.heartbeat_encode(ep.view.mav_type, M.MAV_AUTOPILOT_PX4, base, custom, state)


def _sys_status(ep: Ctx) -> Any:
    return ep.mav.sys_status_encode(_SENSORS, _SENSORS, _SENSORS, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0)


def _attitude(ep: Ctx) -> Any:
    r, p, y = (float(a) if math.isfinite(a) else 0.0 for a in ep.view.attitude())
    return ep.mav.attitude_encode(_t_ms(ep), r, p, y, 0.0, 0.0, 0.0)


def _home_int() -> tuple[int, int, int]:
    return int(HOME[0] * 1e7), int(HOME[1] * 1e7), int(HOME[2] * 1000)


def _global_position(ep: Ctx) -> Any:
    lat, lon, alt = _home_int()
    yaw = ep.view.attitude()[2]
    hdg = int(math.degrees(yaw) % 360 * 100) if math.isfinite(yaw) else 65535
    return ep.mav.global_position_int_encode(_t_ms(ep), lat, lon, alt, 0, 0, 0, 0, hdg)


def _home_position(ep: Ctx) -> Any:
    lat, lon, alt = _home_int()
    return ep.mav.home_position_encode(lat, lon, alt, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0,
                                       int(ep.now_us))


def _extended_sys_state(ep: Ctx) -> Any:
    landed = M.MAV_LANDED_STATE_IN_AIR if ep.view.armed() else M.MAV_LANDED_STATE_ON_GROUND
    return ep.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)


def _autopilot_version(ep: Ctx) -> Any:
    return ep.mav.autopilot_version_encode(_CAPS, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                           0, 0, ep.sysid, [0] * 18)


@functools.lru_cache(maxsize=16)
def _names_of(keys: tuple[str, ...]) -> dict[str, str]:
    return short_names(keys)


def _named_value_float(ep: Ctx) -> Any:
    """The stack's status as NAMED_VALUE_FLOAT, every number each time the stream is due
    (names: :func:`short_names`)."""
    status = ep.view.stack_status()
    names = _names_of(tuple(status))
    msgs = []
    for key, val in status.items():
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            try:
                val = float(val)
            except (TypeError, ValueError):
                continue
        msgs.append(ep.mav.named_value_float_encode(_t_ms(ep), names[key].encode(), float(val)))
    return one_or_many(msgs) if msgs else None


#: the rig's messages (streams and on request)
PLANT_BUILDERS: Mapping[int, Builder] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: _named_value_float,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}


PLANT_PROFILE: VehicleProfile[PlantView] = VehicleProfile(
    name="plant",
    make_view=PlantRigAdapter,
    commands=PLANT_COMMANDS,
    messages=PLANT_MESSAGES,
    streams_hz=PLANT_STREAMS_HZ,
    builders=PLANT_BUILDERS,
)


def PlantMavlinkEndpoint(vehicle: Any, links: list[Link], sysid: int = 1,
                         params_path: str | Path | None = None,
                         router: ParamRouter | None = None) -> MavlinkEndpoint[PlantView]:
    """The endpoint of a :class:`ftcstack.harness.plant_sitl.PlantSitlVehicle`."""
    return MavlinkEndpoint(vehicle, links, sysid=sysid, params_path=params_path,
                           profile=PLANT_PROFILE, router=router)
