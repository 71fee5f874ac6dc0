"""What every part of the MAVLink endpoint shares: wire constants, field encoders, the per-link
stream schedule, event severities, and the protocols by which command handlers, message
builders and services see the endpoint (:class:`LinkContext`) and a vehicle kind plugs into it
(:class:`VehicleProfile`, :class:`Service`).

Nothing here imports another module of :mod:`ftcstack.mavlink` except the generated dialect,
so commands, telemetry, the mission protocol and the endpoint can all import it without a cycle.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar

from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.links import Link
from ftcstack.mavlink.vehicle_view import VehicleView
from ftcstack.params import ParamStage
from ftcstack.topics import NavState, StatusEvent

AUTOPILOT_COMPID = 1
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255   # 0.1.0, release type 255 = official
NAN = float("nan")
I16, U16, I32, U32 = (-32768, 32767), (0, 65535), (-2**31, 2**31 - 1), (0, 2**32 - 1)
F32_MAX = 3.4028234663852886e38

#: PX4 main/sub mode -> NavState
MODE_BY_MAIN_SUB = {(s.main_mode, s.sub_mode): s for s in NavState}
MODE_BY_MAIN_SUB.update({(1, 0): NavState.MANUAL, (2, 0): NavState.ALTCTL, (3, 0): NavState.POSCTL,
                         (4, 0): NavState.AUTO_LOITER, (5, 0): NavState.ACRO,
                         (6, 0): NavState.OFFBOARD, (7, 0): NavState.STABILIZED})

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


def event_severity(event: str) -> int:
    """MAV_SEVERITY of an event: a :class:`~ftcstack.topics.StatusEvent` keeps its own
    ``severity``, a plain str is classified by its text (:data:`SEVERITY_RULES`)."""
    if isinstance(event, StatusEvent) and 0 <= event.severity <= 7:
        return event.severity
    text = str(event).lower()
    for needles, severity in SEVERITY_RULES:
        if any(k in text for k in needles):
            return severity
    return M.MAV_SEVERITY_INFO


# ------------------------------------------------------------------ field encoders
def int_as_float(value: int) -> float:
    """PX4's bytewise encoding of an INT32 parameter in PARAM_VALUE.param_value."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def float_as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", float(value)))[0]


def finite(x: float, default: float = 0.0) -> float:
    return x if isinstance(x, (int, float)) and math.isfinite(x) else default


def wire_int(x: float, rng: tuple[int, int], invalid: int = 0) -> int:
    """``round(x)`` clamped into the wire type's range; ``invalid`` for NaN/inf. Every integer
    field goes through this, so an absurd state (a home 1e30 m up, a NaN estimate) gives a
    saturated value on the wire, never a struct.error out of the endpoint's tick."""
    if not math.isfinite(x):
        return invalid
    lo, hi = rng
    return lo if x <= lo else (hi if x >= hi else int(round(x)))


def f32(x: float) -> float:
    """A float32 field: beyond float32's range -> +-inf (struct would raise). Used where the
    value comes from a commanded position (home, setpoints), which a peer can make absurd."""
    x = float(x)
    return x if -F32_MAX <= x <= F32_MAX or x != x else math.copysign(math.inf, x)


def heading_cdeg(yaw_rad: float) -> int:
    """Heading 0..35999 cdeg from yaw (rad); UINT16_MAX when unknown."""
    if not math.isfinite(yaw_rad):
        return 65535
    return int(math.degrees(yaw_rad) % 360.0 * 100) % 36000


class MultiFrame:
    """Several messages sent as one stream item (every ESC batch, every named value, each time
    the stream is due, as PX4 does for more than 4 ESCs). ``pack`` returns the frames back to
    back with consecutive sequence numbers; the caller advances ``mav.seq`` once after it, as
    for one message (:class:`ftcstack.mavlink.links.Link` writes each frame as its own tlog
    record)."""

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


def one_or_many(msgs: list[Any]) -> Any:
    return msgs[0] if len(msgs) == 1 else MultiFrame(msgs)


# ------------------------------------------------------------------ the endpoint as handlers see it
@dataclass
class LinkState:
    """Per-link stream schedule (SET_MESSAGE_INTERVAL applies to the link it came on)."""

    link: Link
    interval_us: dict[int, int] = field(default_factory=dict)
    next_us: dict[int, int] = field(default_factory=dict)
    param_queue: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class EndpointSettings:
    """What the endpoint core derives from the parameters."""

    failure_injection_enabled: bool      # SYS_FAILURE_EN = 1: MAV_CMD_INJECT_FAILURE accepted


V_co = TypeVar("V_co", bound=VehicleView, covariant=True)


class LinkContext(Protocol[V_co]):
    """The endpoint as command handlers, message builders and services see it."""

    @property
    def view(self) -> V_co: ...
    @property
    def mav(self) -> Any: ...                   # the pymavlink MAVLink object (encoders, seq)
    @property
    def now_us(self) -> int: ...
    @property
    def sysid(self) -> int: ...
    @property
    def settings(self) -> EndpointSettings: ...

    def send(self, msg: Any, to: LinkState | None = None) -> None: ...
    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None: ...
    def set_interval(self, ls: LinkState, msg_id: int, interval_us: float) -> int: ...
    def can_build(self, msg_id: int) -> bool: ...
    def build(self, msg_id: int) -> Any: ...
    def request_reboot(self) -> None: ...


#: (endpoint, link it came on, params 1..7, COMMAND_INT frame or None) -> (MAV_RESULT, reason);
#: a None result sends no COMMAND_ACK
CommandHandler = Callable[[Any, LinkState, list[float], int | None], tuple[int | None, str]]
#: (endpoint) -> a message (or :class:`MultiFrame`), None when there is nothing to say yet
Builder = Callable[[Any], Any]
#: (endpoint, message, link it came on)
MessageHandler = Callable[[Any, Any, LinkState], None]
#: a service's own handler: (message, link it came on)
ServiceHandler = Callable[[Any, LinkState], None]


class Service(Protocol):
    """A part of a vehicle kind's link with its own state (the mission server, the data-link
    monitor): messages it handles (after the core, for a message the core handles too),
    per-tick work, messages it builds, parameters it reads."""

    name: str

    def handlers(self) -> Mapping[str, ServiceHandler]: ...
    def builders(self) -> Mapping[int, Builder]: ...
    def step(self, now_us: int) -> None: ...
    def param_stage(self) -> ParamStage | None: ...


@dataclass(frozen=True)
class VehicleProfile(Generic[V_co]):
    """What one vehicle kind adds to the endpoint core: its view adapter, the MAV_CMDs it
    handles, the messages it accepts, the streams it sends by default (Hz) and the messages it
    builds (streams and on request), and its services."""

    name: str
    make_view: Callable[[Any], V_co]
    commands: Mapping[int, CommandHandler]
    messages: Mapping[str, MessageHandler]
    streams_hz: Mapping[int, float]
    builders: Mapping[int, Builder]
    services: tuple[Callable[[Any], Service], ...] = ()
