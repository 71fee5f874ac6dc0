"""``python -m gcs_tools.fly``: arm, disarm, takeoff, goto, land, rtl, hold, mode, and a whole
``square`` flight, over MAVLink (PX4 command set).

    python -m gcs_tools.fly --connect udpin:0.0.0.0:14550 takeoff --arm --alt 10
    python -m gcs_tools.fly goto 47.3978 8.5456 15
    python -m gcs_tools.fly square --side 10 --alt 10 --speed 2
    python -m gcs_tools.fly land

Takeoff, goto, land and rtl wait until done (``--no-wait`` returns after the ACK): takeoff until
the vehicle reports IN_AIR (takeoff complete), goto until it is within ``--radius`` and slow,
land and rtl until it has auto-disarmed. Goto (MAV_CMD_DO_REPOSITION, COMMAND_INT) takes the
altitude above home unless ``--amsl``.

``square`` = arm, takeoff, hold ``--hold`` s, DO_CHANGE_SPEED, four DO_REPOSITION corners
(legs north, east, south, west: home + (side, 0), (side, side), (0, side), (0, 0)), each waited
for from GLOBAL_POSITION_INT (given up when the vehicle disarms or switches to Land or RTL
on its own), land, wait for the auto-disarm. Times are the vehicle's (``time_boot_ms``); ``--report FILE`` writes them as JSON.

Exit codes: 0 ok, 1 the vehicle refused or failed, 2 usage or connection error.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from gcs_tools.common import (tool_parser, EXIT_OK, M, Refused, UsageError, Vehicle,
                              local_offset, offset_latlon, open_vehicle, parse_mode, run)

NAN = float("nan")
IN_AIR = M.MAV_LANDED_STATE_IN_AIR


def _log(text: str) -> None:
    print(text, flush=True)


# ---------------------------------------------------------------------------- actions
def arm(v: Vehicle, force: bool = False, ready_timeout: float = 30.0) -> None:
    """Wait for the PREARM_CHECK health bit (SYS_STATUS), arm, wait for the armed HEARTBEAT.
    A TEMPORARILY_REJECTED arm (e.g. estimator not converged) is retried until ready_timeout."""
    deadline = time.monotonic() + ready_timeout
    if not force:
        v.wait_until(v.prearm_ok, ready_timeout)
    while True:
        r = v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, [1, 2989 if force else 0])
        if r.accepted:
            break
        if r.result == M.MAV_RESULT_TEMPORARILY_REJECTED and time.monotonic() < deadline:
            v.drain(1.0)
            continue
        raise Refused(f"arm {r.name}" + (f": {r.reason()}" if r.texts else ""))
    if not v.wait(lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, ["HEARTBEAT"], 5.0):
        raise Refused("arm accepted but the HEARTBEAT never showed armed")


def disarm(v: Vehicle, force: bool = False, kill: bool = False) -> None:
    code = 21196 if kill else (2989 if force else 0)
    v.require(M.MAV_CMD_COMPONENT_ARM_DISARM, [0, code], what="disarm")
    if not v.wait(lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, ["HEARTBEAT"], 5.0):
        raise Refused("disarm accepted but the HEARTBEAT still shows armed")


def wait_in_air(v: Vehicle, timeout: float) -> float:
    """Until EXTENDED_SYS_STATE says IN_AIR (PX4: takeoff complete); returns the vehicle time."""
    if not v.wait(lambda m: m.landed_state == IN_AIR, ["EXTENDED_SYS_STATE"], timeout):
        raise Refused(f"takeoff not complete after {timeout:g} s (landed state "
                      f"{v.landed_state}, mode {v.mode})")
    return v.vehicle_time_s


def takeoff(v: Vehicle, alt_m: float | None = None, wait: bool = True, timeout: float = 300.0) -> float:
    """MAV_CMD_NAV_TAKEOFF to ``alt_m`` above home (param7 = home AMSL + alt; None: NaN, the
    vehicle's MIS_TAKEOFF_ALT). Returns the vehicle time when the takeoff completed (NaN if not
    waited)."""
    z = NAN
    if alt_m is not None:
        z = v.home().altitude * 1e-3 + alt_m
    v.require(M.MAV_CMD_NAV_TAKEOFF, [NAN, NAN, NAN, NAN, NAN, NAN, z], what="takeoff")
    return wait_in_air(v, timeout) if wait else NAN


def wait_arrival(v: Vehicle, lat: float, lon: float, alt_rel_m: float, radius_m: float = 0.5,
                 speed_tol_m_s: float = 0.3, timeout: float = 300.0,
                 abort: Callable[[], str] | None = None) -> float:
    """Until GLOBAL_POSITION_INT is within ``radius_m`` horizontally (and 1 m vertically, when
    ``alt_rel_m`` is finite) of the target, slower than ``speed_tol_m_s``. Returns the vehicle
    time of arrival. ``abort()`` (checked on each position message) returning a reason ends
    the wait with :class:`Refused`."""
    why = ""

    def arrived(m) -> bool:  # noqa: ANN001
        nonlocal why
        why = abort() if abort is not None else ""
        if why:
            return True
        n, e = local_offset(lat, lon, m.lat * 1e-7, m.lon * 1e-7)
        if math.hypot(n, e) > radius_m:
            return False
        if math.isfinite(alt_rel_m) and abs(m.relative_alt * 1e-3 - alt_rel_m) > max(1.0, radius_m):
            return False
        return math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2) * 1e-2 < speed_tol_m_s

    msg = v.wait(arrived, ["GLOBAL_POSITION_INT"], timeout)
    if why:
        raise Refused(f"gave up the way to {lat:.7f} {lon:.7f}: {why}")
    if msg is None:
        g = v.last.get("GLOBAL_POSITION_INT")
        where = ""
        if g is not None:
            n, e = local_offset(lat, lon, g.lat * 1e-7, g.lon * 1e-7)
            where = f" (still {math.hypot(n, e):.1f} m away)"
        raise Refused(f"did not arrive at {lat:.7f} {lon:.7f} within {timeout:g} s{where}")
    return msg.time_boot_ms * 1e-3


def reposition(v: Vehicle, lat: float, lon: float, alt_m: float, amsl: bool = False,
               speed_m_s: float = NAN, yaw_deg: float = NAN) -> None:
    """MAV_CMD_DO_REPOSITION as COMMAND_INT (PX4/MAVSDK goto_location): param1 ground speed
    (-1 = default), param2 bit 1 = switch to the guided mode, param4 yaw in radians as PX4
    reads it (NaN = keep)."""
    frame = M.MAV_FRAME_GLOBAL_INT if amsl else M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    speed = speed_m_s if math.isfinite(speed_m_s) and speed_m_s > 0 else -1.0
    v.require(M.MAV_CMD_DO_REPOSITION,
              [speed, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.radians(yaw_deg), lat, lon, alt_m],
              frame=frame, what="goto")


def change_speed(v: Vehicle, speed_m_s: float) -> None:
    """MAV_CMD_DO_CHANGE_SPEED: ground speed (type 1) for the following auto motion."""
    v.require(M.MAV_CMD_DO_CHANGE_SPEED, [1, speed_m_s, -1, 0], what="change speed")


def wait_disarmed(v: Vehicle, timeout: float = 300.0) -> float:
    msg = v.wait(lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, ["HEARTBEAT"], timeout)
    if msg is None:
        raise Refused(f"still armed after {timeout:g} s (mode {v.mode}, landed state {v.landed_state})")
    return v.vehicle_time_s


def land(v: Vehicle, wait: bool = True, timeout: float = 300.0) -> float:
    v.require(M.MAV_CMD_NAV_LAND, [0, 0, 0, NAN, NAN, NAN, NAN], what="land")
    return wait_disarmed(v, timeout) if wait else NAN


def rtl(v: Vehicle, wait: bool = True, timeout: float = 600.0) -> float:
    v.require(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, what="return to launch")
    return wait_disarmed(v, timeout) if wait else NAN


# ---------------------------------------------------------------------------- square
@dataclass
class Leg:
    """One straight leg flown: vehicle times (s since boot) and local NED ends (m)."""

    t_start_s: float
    t_end_s: float
    start_ne_m: tuple[float, float]
    end_ne_m: tuple[float, float]
    target_lat_lon: tuple[float, float]


@dataclass
class SquareFlight:
    """What ``square`` flew (vehicle clock; NED = the vehicle's LOCAL_POSITION_NED frame)."""

    side_m: float
    altitude_m: float
    speed_m_s: float
    home_lat_lon_alt: tuple[float, float, float] = (NAN, NAN, NAN)
    home_ned_m: tuple[float, float, float] = (NAN, NAN, NAN)
    t_armed_s: float = NAN
    t_takeoff_done_s: float = NAN
    t_hold_end_s: float = NAN
    legs: list[Leg] = field(default_factory=list)
    t_land_s: float = NAN
    t_disarmed_s: float = NAN
    completed: bool = False
    failure: str = ""

    @property
    def corners_ne_m(self) -> list[tuple[float, float]]:
        return [leg.end_ne_m for leg in self.legs]

    def as_dict(self) -> dict:
        return asdict(self)


def square(v: Vehicle, side_m: float = 10.0, alt_m: float = 10.0, speed_m_s: float = 2.0,
           hold_s: float = 6.0, radius_m: float = 0.5, leg_timeout_s: float | None = None,
           log=_log, on_leg: Callable[[int, float], None] | None = None) -> SquareFlight:  # noqa: ANN001
    """Arm, take off to ``alt_m``, hold ``hold_s`` (vehicle time), fly the square N, E, S, W
    from home at ``speed_m_s`` by DO_REPOSITION, land, wait for the auto-disarm. Raises
    :class:`Refused` (with ``.flight`` = what was flown so far) when a step fails.

    ``on_leg(k, t0_s)`` is called right after leg ``k``'s (0-based) DO_REPOSITION was accepted
    (``t0_s`` = vehicle time); it may wait on ``v`` and send commands (e.g. inject a fault
    mid-leg), then the arrival is waited for as usual; a :class:`Refused` it raises ends the
    flight like any failed step."""
    f = SquareFlight(side_m, alt_m, speed_m_s)
    try:
        _square(v, f, hold_s, radius_m, leg_timeout_s, log, on_leg)
        f.completed = True
    except Refused as err:
        f.failure = str(err)
        err.flight = f  # type: ignore[attr-defined]
        raise
    return f


def _left_the_leg(v: Vehicle) -> str:
    """Why the vehicle will not finish a go-to on its own (disarmed, or a landing / return
    mode it switched to, e.g. a failsafe or a degraded landing), with its last STATUSTEXT."""
    mode = v.mode
    if v.armed and mode not in ("AUTO.LAND", "AUTO.RTL"):
        return ""
    said = v.statustexts[-1][2] if v.statustexts else ""
    return ("disarmed" if not v.armed else f"the vehicle switched to {mode}") + \
        (f" (last STATUSTEXT: {said})" if said else "")


def _square(v: Vehicle, f: SquareFlight, hold_s: float, radius_m: float,
            leg_timeout_s: float | None, log,  # noqa: ANN001
            on_leg: Callable[[int, float], None] | None = None) -> None:
    log("waiting for the vehicle to be ready to arm")
    arm(v)
    f.t_armed_s = v.vehicle_time_s
    home = v.home()
    h_lat, h_lon, h_alt = home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3
    f.home_lat_lon_alt = (h_lat, h_lon, h_alt)
    f.home_ned_m = (float(home.x), float(home.y), float(home.z))
    log(f"armed at t={f.t_armed_s:.2f} s; home {h_lat:.7f} {h_lon:.7f} {h_alt:.2f} m AMSL")
    f.t_takeoff_done_s = takeoff(v, f.altitude_m)
    log(f"takeoff to {f.altitude_m:g} m complete at t={f.t_takeoff_done_s:.2f} s; holding {hold_s:g} s")
    t_hold = f.t_takeoff_done_s
    if not v.wait_until(lambda: v.vehicle_time_s >= t_hold + hold_s, hold_s * 4 + 30):
        raise Refused("the vehicle clock stopped during the hold")
    f.t_hold_end_s = v.vehicle_time_s
    change_speed(v, f.speed_m_s)
    offsets = [(f.side_m, 0.0), (f.side_m, f.side_m), (0.0, f.side_m), (0.0, 0.0)]
    leg_timeout = leg_timeout_s or (4.0 * f.side_m / f.speed_m_s + 60.0)
    prev = (f.home_ned_m[0], f.home_ned_m[1])
    for k, (dn, de) in enumerate(offsets):
        lat, lon = offset_latlon(h_lat, h_lon, dn, de)
        lat, lon = round(lat * 1e7) * 1e-7, round(lon * 1e7) * 1e-7       # as sent
        qn, qe = local_offset(h_lat, h_lon, lat, lon)
        end = (f.home_ned_m[0] + qn, f.home_ned_m[1] + qe)
        reposition(v, lat, lon, f.altitude_m)
        t0 = v.vehicle_time_s
        if on_leg is not None:
            on_leg(k, t0)
        t1 = wait_arrival(v, lat, lon, f.altitude_m, radius_m, timeout=leg_timeout,
                          abort=lambda: _left_the_leg(v))
        f.legs.append(Leg(t0, t1, prev, end, (lat, lon)))
        log(f"corner {k + 1}/4 ({dn:+g} N, {de:+g} E) reached at t={t1:.2f} s ({t1 - t0:.1f} s)")
        prev = end
    land(v, wait=False)
    f.t_land_s = v.vehicle_time_s
    log(f"landing at t={f.t_land_s:.2f} s")
    f.t_disarmed_s = wait_disarmed(v)
    log(f"landed and disarmed at t={f.t_disarmed_s:.2f} s")


# ---------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p, sp = tool_parser("python -m gcs_tools.fly", __doc__)

    s = sp("arm", "arm (waits for the pre-arm checks to pass)")
    s.add_argument("--force", action="store_true", help="force-arm (param2 2989), skipping checks")
    s.add_argument("--ready-timeout", type=float, default=30.0, help="wait this long for pre-arm (s)")
    s = sp("disarm", "disarm (refused in flight unless --kill)")
    s.add_argument("--force", action="store_true", help="force (param2 2989)")
    s.add_argument("--kill", action="store_true", help="emergency stop, even in flight (21196)")
    s = sp("takeoff", "take off and hold (waits until the takeoff is complete)")
    s.add_argument("--alt", type=float, default=None, help="m above home (default: MIS_TAKEOFF_ALT)")
    s.add_argument("--arm", action="store_true", help="arm first")
    s.add_argument("--no-wait", action="store_true", help="return after the ACK")
    s.add_argument("--wait-timeout", type=float, default=300.0, help="s (wall)")
    s = sp("goto", "fly to a point and hold (MAV_CMD_DO_REPOSITION)")
    s.add_argument("lat", type=float, help="latitude, deg")
    s.add_argument("lon", type=float, help="longitude, deg")
    s.add_argument("alt", type=float, help="altitude, m above home (AMSL with --amsl)")
    s.add_argument("--amsl", action="store_true", help="ALT is above mean sea level")
    s.add_argument("--speed", type=float, default=NAN, help="ground speed m/s (default: the vehicle's)")
    s.add_argument("--yaw", type=float, default=NAN, help="heading deg (default: keep)")
    s.add_argument("--radius", type=float, default=0.5, help="arrival radius, m")
    s.add_argument("--no-wait", action="store_true", help="return after the ACK")
    s.add_argument("--wait-timeout", type=float, default=300.0, help="s (wall)")
    s = sp("land", "land here (waits for the auto-disarm)")
    s.add_argument("--no-wait", action="store_true", help="return after the ACK")
    s.add_argument("--wait-timeout", type=float, default=300.0, help="s (wall)")
    s = sp("rtl", "return to launch and land (waits for the auto-disarm)")
    s.add_argument("--no-wait", action="store_true", help="return after the ACK")
    s.add_argument("--wait-timeout", type=float, default=600.0, help="s (wall)")
    sp("hold", "hold position (AUTO.LOITER)")
    s = sp("mode", "switch to a PX4 mode (MANUAL ALTCTL POSCTL AUTO.LOITER AUTO.MISSION AUTO.RTL ...)")
    s.add_argument("name", help="mode name or alias (hold, mission, rtl, land, position, ...)")
    s = sp("square", "arm, take off, fly a square by DO_REPOSITION, land, wait for disarm")
    s.add_argument("--side", type=float, default=10.0, help="side, m (default 10)")
    s.add_argument("--alt", type=float, default=10.0, help="altitude above home, m (default 10)")
    s.add_argument("--speed", type=float, default=2.0, help="ground speed, m/s (default 2)")
    s.add_argument("--hold", type=float, default=6.0, help="hover after takeoff, s (default 6)")
    s.add_argument("--radius", type=float, default=0.5, help="corner arrival radius, m")
    s.add_argument("--report", default=None, help="write what was flown (times, legs) as JSON")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    a = args.action
    if a == "square" and not (args.side > 0 and args.alt > 0 and args.speed > 0):
        raise UsageError("--side, --alt and --speed must be > 0")
    if a == "mode":
        parse_mode(args.name)                # a bad name is a usage error before connecting
    v = open_vehicle(args)
    try:
        _log(f"vehicle {v.sysid}: {v.mode}, {'armed' if v.armed else 'disarmed'}")
        if a == "arm":
            arm(v, args.force, args.ready_timeout)
            _log("armed")
        elif a == "disarm":
            disarm(v, args.force, args.kill)
            _log("disarmed")
        elif a == "takeoff":
            if args.arm and not v.armed:
                arm(v)
            t = takeoff(v, args.alt, wait=not args.no_wait, timeout=args.wait_timeout)
            _log("takeoff accepted" if args.no_wait else f"takeoff complete at t={t:.2f} s")
        elif a == "goto":
            reposition(v, args.lat, args.lon, args.alt, args.amsl, args.speed, args.yaw)
            if args.no_wait:
                _log("goto accepted")
            else:
                rel = args.alt - v.home().altitude * 1e-3 if args.amsl else args.alt
                t = wait_arrival(v, args.lat, args.lon, rel, args.radius, timeout=args.wait_timeout)
                _log(f"arrived at t={t:.2f} s")
        elif a == "land":
            t = land(v, not args.no_wait, args.wait_timeout)
            _log("land accepted" if args.no_wait else f"landed and disarmed at t={t:.2f} s")
        elif a == "rtl":
            t = rtl(v, not args.no_wait, args.wait_timeout)
            _log("return accepted" if args.no_wait else f"returned, landed and disarmed at t={t:.2f} s")
        elif a == "hold":
            v.set_mode("AUTO.LOITER")
            _log("holding")
        elif a == "mode":
            v.set_mode(args.name)
            _log(f"mode {args.name} accepted")
        elif a == "square":
            try:
                f = square(v, args.side, args.alt, args.speed, args.hold, args.radius)
            except Refused as err:
                if args.report and hasattr(err, "flight"):
                    Path(args.report).write_text(json.dumps(err.flight.as_dict(), indent=2))
                raise
            if args.report:
                Path(args.report).write_text(json.dumps(f.as_dict(), indent=2))
        return EXIT_OK
    finally:
        v.close()


if __name__ == "__main__":
    sys.exit(run(main, prog="gcs_tools.fly"))
