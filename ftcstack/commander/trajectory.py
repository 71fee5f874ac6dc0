"""Auto trajectory primitives of the navigator.

Auto trajectories are straight segments flown with a trapezoidal speed profile
(accelerate at ``a``, cruise at ``v``, decelerate to stop at the end):
``s(t)`` along the unit direction ``d`` gives ``pos_sp = p0 + s d``, ``vel_sp = s' d``,
``acc_sp = s'' d``, so the position controller tracks a feasible reference with feed-forward
and the cross-track error stays small. An orbit moves a reference point round a circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: orbit limits: PX4's MC_ORBIT_RAD_MAX default, and a multicopter's top horizontal speed
ORBIT_RADIUS_MAX_M = 1000.0
ORBIT_SPEED_MAX_M_S = 20.0


@dataclass(frozen=True, slots=True)
class Segment:
    """A straight auto segment with a trapezoidal speed profile (SI, NED)."""

    start_us: int
    p0: np.ndarray
    p1: np.ndarray
    speed_m_s: float
    accel_m_s2: float

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0))

    def profile(self, t_s: float) -> tuple[float, float, float]:
        """Distance, speed and acceleration along the segment at ``t_s`` after its start."""
        length = self.length_m
        if length < 1e-9:
            return 0.0, 0.0, 0.0
        a, v = self.accel_m_s2, self.speed_m_s
        t_acc = v / a
        if a * t_acc * t_acc > length:       # triangle profile: never reaches v
            t_acc = math.sqrt(length / a)
            v = a * t_acc
        d_acc = 0.5 * a * t_acc * t_acc
        t_cruise = (length - 2 * d_acc) / v
        t_total = 2 * t_acc + t_cruise
        if t_s <= 0:
            return 0.0, 0.0, 0.0
        if t_s < t_acc:
            return 0.5 * a * t_s * t_s, a * t_s, a
        if t_s < t_acc + t_cruise:
            return d_acc + v * (t_s - t_acc), v, 0.0
        if t_s < t_total:
            tr = t_total - t_s
            return length - 0.5 * a * tr * tr, a * tr, -a
        return length, 0.0, 0.0

    def duration_s(self) -> float:
        length = self.length_m
        if length < 1e-9:
            return 0.0
        a, v = self.accel_m_s2, self.speed_m_s
        t_acc = v / a
        if a * t_acc * t_acc > length:
            return 2 * math.sqrt(length / a)
        return 2 * t_acc + (length - a * t_acc * t_acc) / v


@dataclass(slots=True)
class Orbit:
    """A circle flown at constant speed (PX4's Orbit, MAV_CMD_DO_ORBIT): centre (NED N, E),
    radius, speed (> 0 clockwise seen from above), height (NED D). The reference point moves
    along the circle at the speed, reached by a ramp at MPC_ACC_HOR; it feeds forward the
    tangential velocity and the centripetal acceleration v^2 / r."""

    centre_ne: np.ndarray
    radius_m: float
    speed_m_s: float
    down_m: float
    theta_rad: float = 0.0       # bearing of the reference point from the centre (0 = north)
    v_m_s: float = 0.0           # present tangential speed (signed), ramping to speed_m_s
    last_us: int = -1
    laps: float = 0.0            # angle flown / 2 pi


@dataclass(frozen=True, slots=True)
class MissionItem:
    """A local-frame mission item (NED, m). ``speed_m_s`` NaN = the cruise speed; ``yaw_rad``
    NaN = keep; ``hold_s``: time to hold at the item (NAV_WAYPOINT param1, NAV_LOITER_TIME)."""

    pos_ned_m: tuple[float, float, float]
    speed_m_s: float = float("nan")
    yaw_rad: float = float("nan")
    hold_s: float = 0.0
    #: waypoint | takeoff | land | rtl | loiter_time | speed (DO_CHANGE_SPEED: sets the cruise
    #: speed for the following items) | noop (payload items, passed over). NaN position
    #: components = keep the current one.
    kind: str = "waypoint"
    #: horizontal acceptance radius (NAV_WAYPOINT param2); NaN/0 = NAV_ACC_RAD
    acceptance_m: float = float("nan")


def trapezoid_s(length_m: float, speed_m_s: float, accel_m_s2: float) -> float:
    """Duration of a rest-to-rest move of ``length_m`` with the trapezoidal profile of
    :class:`Segment` (cruise ``speed_m_s``, acceleration ``accel_m_s2``)."""
    if length_m <= 1e-9:
        return 0.0
    t_acc = speed_m_s / accel_m_s2
    if accel_m_s2 * t_acc * t_acc > length_m:
        return 2.0 * math.sqrt(length_m / accel_m_s2)
    return 2.0 * t_acc + (length_m - accel_m_s2 * t_acc * t_acc) / speed_m_s


def orbit_step(o: Orbit, now_us: int, a_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The orbit's reference point, velocity and acceleration at ``now_us``: the tangential
    speed ramps to ``o.speed_m_s`` at ``a_max`` (MPC_ACC_HOR); feed-forward of the tangential
    velocity and of the centripetal acceleration v^2 / r."""
    dt = 0.0 if o.last_us < 0 else max(0.0, (now_us - o.last_us) * 1e-6)
    o.last_us = now_us
    dv = o.speed_m_s - o.v_m_s
    a_t = math.copysign(min(abs(dv) / dt, a_max), dv) if dt > 0.0 and dv != 0.0 else 0.0
    o.v_m_s += a_t * dt
    dth = o.v_m_s / o.radius_m * dt
    o.theta_rad = math.remainder(o.theta_rad + dth, math.tau)
    o.laps += abs(dth) / math.tau
    ct, st = math.cos(o.theta_rad), math.sin(o.theta_rad)
    pos = np.array([o.centre_ne[0] + o.radius_m * ct, o.centre_ne[1] + o.radius_m * st, o.down_m])
    tangent = np.array([-st, ct, 0.0])
    radial = np.array([ct, st, 0.0])
    vel = tangent * o.v_m_s
    acc = tangent * a_t - radial * (o.v_m_s * o.v_m_s / o.radius_m)
    return pos, vel, acc
