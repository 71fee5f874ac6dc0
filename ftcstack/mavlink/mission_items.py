"""Mission, fence and rally items: what the mission protocol accepts (:func:`check_item`), how a
mission item becomes the commander's :class:`~ftcstack.commander.MissionItem`
(:func:`to_commander`) and where an uploaded fence is (:class:`FenceZones`).

Mission items are placed in the EKF's local NED frame: ``ned = geodetic_to_ned(lat, lon,
alt_amsl)`` with ``alt_amsl = z + home_alt_amsl`` for the ``*_RELATIVE_ALT*`` frames. Fence
(``MAV_MISSION_TYPE_FENCE``): polygon vertices (``NAV_FENCE_POLYGON_VERTEX_INCLUSION`` /
``_EXCLUSION``, param1 = vertex count, consecutive vertices form one polygon), circles
(``NAV_FENCE_CIRCLE_INCLUSION`` / ``_EXCLUSION``, param1 = radius) and a return point: outside
every inclusion zone (when there is one) or inside any exclusion zone = breach (horizontal only;
the height limit is GF_MAX_VER_DIST).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as M

from ftcstack.commander import MissionItem
from ftcstack.mavlink.vehicle_view import MultirotorView

MISSION, FENCE, RALLY = M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
TYPE_ALL = M.MAV_MISSION_TYPE_ALL
TYPES = (MISSION, FENCE, RALLY)
TYPE_NAMES = {MISSION: "Mission", FENCE: "Fence", RALLY: "Rally"}

MAX_SPEED_M_S = 20.0       # DO_CHANGE_SPEED limit (as the command handler's)

ACCEPTED = M.MAV_MISSION_ACCEPTED
GLOBAL_FRAMES = frozenset((M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
RELATIVE_FRAMES = frozenset((M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
#: frames accepted for items without a position (RTL, DO_CHANGE_SPEED)
ANY_FRAME = GLOBAL_FRAMES | {M.MAV_FRAME_MISSION}

#: mission commands -> (commander kind, needs a position)
MISSION_COMMANDS: dict[int, tuple[str, bool]] = {
    M.MAV_CMD_NAV_WAYPOINT: ("waypoint", True),
    M.MAV_CMD_NAV_TAKEOFF: ("takeoff", True),
    M.MAV_CMD_NAV_LAND: ("land", True),
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: ("rtl", False),
    M.MAV_CMD_NAV_LOITER_TIME: ("loiter_time", True),
    M.MAV_CMD_DO_CHANGE_SPEED: ("speed", False),
}
#: payload items a vehicle without camera or gimbal accepts and passes over (PX4 does; MAVSDK's
#: mission plugin adds them to every item): gimbal manager, camera, digicam, ROI, mount
NOOP_COMMANDS = frozenset((
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE,
    M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE,
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
    M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_SET_CAMERA_MODE,
    M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_DO_SET_ROI_NONE,
))
for _cmd in NOOP_COMMANDS:
    MISSION_COMMANDS[_cmd] = ("noop", False)
POLY_INCL, POLY_EXCL = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCL, CIRCLE_EXCL = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
FENCE_COMMANDS = frozenset((POLY_INCL, POLY_EXCL, CIRCLE_INCL, CIRCLE_EXCL, M.MAV_CMD_NAV_FENCE_RETURN_POINT))
RALLY_COMMANDS = frozenset((M.MAV_CMD_NAV_RALLY_POINT,))


def _latlon_error(lat: float, lon: float) -> tuple[int, str] | None:
    """MAV_MISSION result for an out-of-range (or NaN) latitude/longitude, else None."""
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        return M.MAV_MISSION_INVALID_PARAM5_X, f"latitude {lat!r} out of range"
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        return M.MAV_MISSION_INVALID_PARAM6_Y, f"longitude {lon!r} out of range"
    return None


@dataclass(frozen=True, slots=True)
class RawItem:
    """One item as uploaded (MISSION_ITEM_INT fields; x/y are lat/lon * 1e7 in global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7


@dataclass
class Upload:
    """An upload in progress (one at a time, like PX4)."""

    mission_type: int
    count: int
    sender: tuple[int, int]
    ls: Any
    items: list[RawItem] = field(default_factory=list)
    last_request_us: int = 0
    retries: int = 0
    poly_cmd: int = 0          # the polygon being received (fence)
    poly_count: int = 0
    poly_left: int = 0


def _check_mission(frame: int, command: int, p1: float, p2: float, z: float, lat: float,
                   lon: float, home_alt_amsl: float) -> tuple[int, str]:
    spec = MISSION_COMMANDS.get(command)
    if spec is None:
        return M.MAV_MISSION_UNSUPPORTED, f"command {command} not supported"
    kind, positional = spec
    if frame not in (GLOBAL_FRAMES if positional else ANY_FRAME):
        return M.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {frame} not supported"
    if kind == "waypoint":
        if math.isfinite(p1) and p1 < 0:
            return M.MAV_MISSION_INVALID_PARAM1, "hold time < 0"
        if math.isfinite(p2) and p2 < 0:
            return M.MAV_MISSION_INVALID_PARAM2, "acceptance radius < 0"
    if kind == "speed" and math.isfinite(p2) and p2 > MAX_SPEED_M_S:
        return M.MAV_MISSION_INVALID_PARAM2, f"speed {p2:g} m/s above {MAX_SPEED_M_S:g}"
    if kind == "loiter_time" and not (math.isfinite(p1) and p1 >= 0):
        return M.MAV_MISSION_INVALID_PARAM1, "loiter time must be >= 0"
    if positional:
        optional = kind in ("takeoff", "land", "loiter_time")   # 0/0 = where it is
        if not (optional and lat == 0 and lon == 0):
            bad = _latlon_error(lat, lon)
            if bad is not None:
                return bad
        if kind in ("waypoint", "loiter_time") and not (math.isfinite(z) and abs(z) < 1e5):
            return M.MAV_MISSION_INVALID_PARAM7, f"altitude {z!r} invalid"
        if kind == "takeoff" and math.isfinite(z):
            alt = z if frame in RELATIVE_FRAMES else z - home_alt_amsl
            if not 0.5 <= alt <= 1000.0:
                return M.MAV_MISSION_INVALID_PARAM7, \
                    f"takeoff altitude {alt:.1f} m above home out of range"
    return ACCEPTED, ""


def _check_fence(up: Upload, frame: int, command: int, p1: float, lat: float,
                 lon: float) -> tuple[int, str]:
    if command not in FENCE_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED, f"command {command} is not a fence item"
    if frame not in GLOBAL_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {frame} not supported"
    bad = _latlon_error(lat, lon)
    if bad is not None:
        return bad
    if command in (POLY_INCL, POLY_EXCL):
        if up.poly_left:
            if command != up.poly_cmd or p1 != up.poly_count:
                return M.MAV_MISSION_INVALID_PARAM1, \
                    f"polygon of {up.poly_count} vertices interrupted"
        else:
            if not (math.isfinite(p1) and p1 >= 3 and p1 == int(p1)):
                return M.MAV_MISSION_INVALID_PARAM1, "polygon needs >= 3 vertices"
            up.poly_cmd, up.poly_count, up.poly_left = command, int(p1), int(p1)
        up.poly_left -= 1
        return ACCEPTED, ""
    if up.poly_left:
        return M.MAV_MISSION_INVALID_PARAM1, f"polygon of {up.poly_count} vertices interrupted"
    if command in (CIRCLE_INCL, CIRCLE_EXCL) and not (math.isfinite(p1) and p1 > 0):
        return M.MAV_MISSION_INVALID_PARAM1, "circle radius must be > 0"
    return ACCEPTED, ""


def check_item(up: Upload, frame: int, command: int, msg: Any, lat: float, lon: float,
               home_alt_amsl: float) -> tuple[int, str]:
    """MAV_MISSION result for one uploaded item (and why); a fence item advances the upload's
    polygon state."""
    p1, p2 = float(msg.param1), float(msg.param2)
    if up.mission_type == MISSION:
        return _check_mission(frame, command, p1, p2, float(msg.z), lat, lon, home_alt_amsl)
    if up.mission_type == FENCE:
        return _check_fence(up, frame, command, p1, lat, lon)
    if command not in RALLY_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED, f"command {command} is not a rally point"
    if frame not in GLOBAL_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {frame} not supported"
    bad = _latlon_error(lat, lon)
    if bad is not None:
        return bad
    return ACCEPTED, ""


def to_commander(it: RawItem, v: MultirotorView, takeoff_alt_m: float) -> MissionItem:
    """RawItem -> commander MissionItem in the EKF's local NED frame (``takeoff_alt_m`` above
    home for a takeoff without altitude, MIS_TAKEOFF_ALT)."""
    kind = MISSION_COMMANDS[it.command][0]
    nan = float("nan")
    if kind == "rtl":
        return MissionItem((nan, nan, nan), kind="rtl")
    if kind == "noop":
        return MissionItem((nan, nan, nan), kind="noop")
    if kind == "speed":
        speed = it.param2 if math.isfinite(it.param2) and it.param2 > 0 else nan
        return MissionItem((nan, nan, nan), speed_m_s=speed, kind="speed")
    if not v.has_origin():
        raise RuntimeError("no position fix (EKF origin)")
    z = it.z
    if kind == "takeoff" and not math.isfinite(z):
        alt_amsl = v.home_alt_amsl() + takeoff_alt_m
    elif not math.isfinite(z):
        alt_amsl = nan
    else:
        alt_amsl = z + v.home_alt_amsl() if it.frame in RELATIVE_FRAMES else z
    origin_alt = v.origin_alt_amsl_m()
    if kind in ("takeoff", "land", "loiter_time") and it.x == 0 and it.y == 0:
        n = e = nan                                   # at the current position
    else:
        ned = v.geodetic_to_ned(it.lat_deg, it.lon_deg, origin_alt)
        n, e = float(ned[0]), float(ned[1])
    d = float(origin_alt - alt_amsl) if math.isfinite(alt_amsl) else nan
    if kind == "land":
        d = nan                                       # fly there at the current height
    yaw = math.radians(it.param4) if kind == "waypoint" and math.isfinite(it.param4) else nan
    hold = 0.0
    if kind == "waypoint" and math.isfinite(it.param1) or kind == "loiter_time":
        hold = it.param1
    acc = it.param2 if kind == "waypoint" and math.isfinite(it.param2) and it.param2 > 0 else nan
    return MissionItem((n, e, d), yaw_rad=yaw, hold_s=hold, kind=kind, acceptance_m=acc)


@dataclass
class FenceZones:
    """An uploaded fence placed in the local NED frame (horizontal: north, east)."""

    incl_polys: list[list[tuple[float, float]]] = field(default_factory=list)
    excl_polys: list[list[tuple[float, float]]] = field(default_factory=list)
    incl_circles: list[tuple[float, float, float]] = field(default_factory=list)  # n, e, r^2
    excl_circles: list[tuple[float, float, float]] = field(default_factory=list)

    @classmethod
    def place(cls, items: list[RawItem], v: MultirotorView) -> FenceZones:
        zones = cls()
        alt0 = v.origin_alt_amsl_m()
        poly: list[tuple[float, float]] = []
        for it in items:
            ned = v.geodetic_to_ned(it.lat_deg, it.lon_deg, alt0)
            ne = (float(ned[0]), float(ned[1]))
            if it.command in (POLY_INCL, POLY_EXCL):
                poly.append(ne)
                if len(poly) == int(it.param1):
                    (zones.incl_polys if it.command == POLY_INCL else zones.excl_polys).append(poly)
                    poly = []
            elif it.command in (CIRCLE_INCL, CIRCLE_EXCL):
                (zones.incl_circles if it.command == CIRCLE_INCL else zones.excl_circles).append(
                    (ne[0], ne[1], it.param1 * it.param1))
        return zones

    def violated(self, n: float, e: float) -> bool:
        """True outside all inclusion zones (when there is any) or inside an exclusion zone.
        Ray casting for polygons."""
        for cn, ce, r2 in self.excl_circles:
            if (n - cn) ** 2 + (e - ce) ** 2 <= r2:
                return True
        for poly in self.excl_polys:
            if _inside(poly, n, e):
                return True
        if not self.incl_polys and not self.incl_circles:
            return False
        for cn, ce, r2 in self.incl_circles:
            if (n - cn) ** 2 + (e - ce) ** 2 <= r2:
                return False
        for poly in self.incl_polys:
            if _inside(poly, n, e):
                return False
        return True


def _inside(poly: list[tuple[float, float]], n: float, e: float) -> bool:
    """Point in polygon (even-odd ray casting along +north)."""
    inside = False
    nj, ej = poly[-1]
    for ni, ei in poly:
        if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei) + ni:
            inside = not inside
        nj, ej = ni, ei
    return inside
