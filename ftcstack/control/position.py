"""Position P -> velocity PID -> thrust vector -> attitude and collective thrust (PX4
``PositionControl``), in physical units: the first stage of the multirotor cascade
(:mod:`ftcstack.control`)."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ftcstack import frames as quat
from ftcstack.config import AirframeConfig, PidAxisGains
from ftcstack.control.common import G_M_S2, THRUST_AXIS, Tick, estimate_thrust_max_n
from ftcstack.control.pid import Pid
from ftcstack.topics import (AllocatorStatus, AttitudeSetpoint, ReconfigurationCommand,
                             StateEstimate, TrajectorySetpoint)

_isfinite = math.isfinite
_sqrt = math.sqrt


def _axis_vel(p_sp: float, p: float, v_sp: float, a_sp: float, kp: float) -> tuple[float, float, bool]:
    """One axis of the velocity setpoint: (position correction, feed-forward, velocity-controlled).

    Finite position: ``kp (p_sp - p)`` + feed-forward velocity (NaN = 0). NaN position, finite
    velocity: fly the velocity. Only an acceleration: acceleration control (no velocity loop).
    All NaN: brake to zero velocity.
    """
    if _isfinite(p_sp):
        return kp * (p_sp - p), (v_sp if _isfinite(v_sp) else 0.0), True
    if _isfinite(v_sp):
        return 0.0, v_sp, True
    if _isfinite(a_sp):
        return 0.0, 0.0, False
    return 0.0, 0.0, True


def _constrain_xy(v0x: float, v0y: float, v1x: float, v1y: float, vmax: float) -> tuple[float, float]:
    """PX4 ``ControlMath::constrainXY``: ``v0 + v1`` limited to norm ``vmax``, giving ``v0`` (the
    position correction) priority over ``v1`` (the feed-forward)."""
    sx, sy = v0x + v1x, v0y + v1y
    if sx * sx + sy * sy <= vmax * vmax:
        return sx, sy
    n0 = _sqrt(v0x * v0x + v0y * v0y)
    if n0 >= vmax:
        return v0x / n0 * vmax, v0y / n0 * vmax
    dx, dy = v1x - v0x, v1y - v0y
    if dx * dx + dy * dy < 1e-6:
        return v0x / n0 * vmax, v0y / n0 * vmax
    n1 = _sqrt(v1x * v1x + v1y * v1y)
    if n0 < 1e-3:
        return v1x / n1 * vmax, v1y / n1 * vmax
    ux, uy = v1x / n1, v1y / n1
    m = ux * v0x + uy * v0y
    c = v0x * v0x + v0y * v0y - vmax * vmax
    s = -m + _sqrt(m * m - c)
    return v0x + ux * s, v0y + uy * s


class PositionController:
    """Position P -> velocity PID -> thrust vector -> attitude + collective thrust (PX4
    ``PositionControl``), in physical units.

    Per tick::

        v_sp = clamp(pos_p (p_sp - p) + v_ff)              |v_xy| <= max_vel_xy (position first),
                                                             -max_up <= v_z <= max_down
        a_sp = vel_p (v_sp - v) + vel_d (a_ff - a_meas) + a_ff (+ I_xy)   |a_xy| <= max_accel_xy
        k_h  = (g - I_z) / g       hover thrust H = m_nom g k_h learnt by the z integrator
        t    = k_h (a_sp - g e_z)  (thrust per nominal mass, NED)  T_min/m <= -t_z <= T_max/m,
               |t_xy| <= -t_z tan(max_tilt), |t| <= T_max/m (vertical thrust has priority)
        T    = m_nom |t|,  body z = -t/|t|,  q_sp = bodyzToAttitude(body z, yaw_sp)

    Anti-windup: xy by PX4's tracking anti-reset-windup (``e_lim = e - (a_sp - a_produced)
    2/vel_p``); z conditionally: no integration towards more thrust while the thrust is at
    ``T_max`` or the allocator reports ``limit_positive[3]``, none towards less thrust at
    ``T_min`` or ``limit_negative[3]``. NaN yaw holds the heading latched at its first NaN tick
    (advanced by a finite ``yaw_rate_rad_s``).
    """

    def __init__(self, *, mass_kg: float, pos_p: tuple[float, float, float], vel_xy: PidAxisGains,
                 vel_z: PidAxisGains, max_vel_xy_m_s: float, max_vel_up_m_s: float,
                 max_vel_down_m_s: float, max_accel_xy_m_s2: float, max_tilt_rad: float,
                 thrust_min_n: float, thrust_max_n: float, dt_s: float,
                 gravity_m_s2: float = G_M_S2) -> None:
        if mass_kg <= 0.0:
            raise ValueError(f"mass_kg must be > 0, got {mass_kg}")
        if not 0.0 <= thrust_min_n < mass_kg * gravity_m_s2 < thrust_max_n:
            raise ValueError(f"need 0 <= thrust_min_n < weight < thrust_max_n, got {thrust_min_n}, "
                             f"{mass_kg * gravity_m_s2:.2f}, {thrust_max_n}")
        if not 0.0 < max_tilt_rad < 0.5 * math.pi:
            raise ValueError(f"max_tilt_rad must be in (0, pi/2), got {max_tilt_rad}")
        self.mass_kg = float(mass_kg)
        self.g = float(gravity_m_s2)
        self.pos_p = tuple(float(k) for k in pos_p)
        self.pid_x = Pid.from_gains(vel_xy)
        self.pid_y = Pid.from_gains(vel_xy)
        self.pid_z = Pid.from_gains(vel_z)
        self.arw_gain = 2.0 / vel_xy.p if vel_xy.p > 0.0 else 0.0
        self.max_vel_xy = float(max_vel_xy_m_s)
        self.max_vel_up = float(max_vel_up_m_s)
        self.max_vel_down = float(max_vel_down_m_s)
        self.max_accel_xy = float(max_accel_xy_m_s2)
        self.max_tilt_rad = float(max_tilt_rad)
        self.tan_tilt = math.tan(max_tilt_rad)
        self.thrust_min_n = float(thrust_min_n)
        self.thrust_max_n = float(thrust_max_n)
        self._t_min = thrust_min_n / mass_kg
        self._t_max = thrust_max_n / mass_kg
        self._tick = Tick(dt_s)
        self._yaw_hold: float | None = None
        # diagnostics of the last step
        self.vel_sp_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.saturated_xy = False
        self.saturated_up = False
        self.saturated_down = False
        #: DFTC cutback K_eff in (0, 1] (Zhu et al. 2002): scales the horizontal guidance gains
        #: (position P and velocity P, xy) after the attitude loop's; from the step's command
        self.cutback = 1.0
        #: relaxed hover (yaw given up, the body spinning; from the step's command): scale of
        #: the horizontal guidance gains (position P and velocity P, xy), like ``cutback``
        self.xy_gain = 1.0
        #: the limits of the last command applied (thrust ceiling N, tilt rad)
        self._limits_in = (self.thrust_max_n, self.max_tilt_rad)

    @classmethod
    def from_config(cls, airframe: AirframeConfig, *, dt_s: float | None = None,
                    thrust_max_n: float | None = None, thrust_min_frac: float = 0.12,
                    gravity_m_s2: float = G_M_S2) -> PositionController:
        """From the airframe's gains and nominal mass. ``thrust_max_n`` defaults to
        :func:`estimate_thrust_max_n`; ``thrust_min_n = thrust_min_frac * thrust_max_n``
        (PX4 MPC_THR_MIN 0.12); ``dt_s`` defaults to the IMU period."""
        g = airframe.gains
        t_max = estimate_thrust_max_n(airframe) if thrust_max_n is None else float(thrust_max_n)
        return cls(mass_kg=airframe.mass_kg, pos_p=g.pos_p, vel_xy=g.vel_xy, vel_z=g.vel_z,
                   max_vel_xy_m_s=g.max_vel_xy_m_s, max_vel_up_m_s=g.max_vel_up_m_s,
                   max_vel_down_m_s=g.max_vel_down_m_s, max_accel_xy_m_s2=g.max_accel_xy_m_s2,
                   max_tilt_rad=math.radians(g.max_tilt_deg), thrust_min_n=thrust_min_frac * t_max,
                   thrust_max_n=t_max,
                   dt_s=1.0 / airframe.sensors.imu.rate_hz if dt_s is None else dt_s,
                   gravity_m_s2=gravity_m_s2)

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig,
                      params: Mapping[str, float] | None = None) -> PositionController:
        """The stage interface; the position loop reads no parameter (its fault-time limits and
        gains come with the step's ReconfigurationCommand)."""
        return cls.from_config(airframe)

    def set_limits(self, thrust_max_n: float, max_tilt_rad: float) -> None:
        """New collective-thrust ceiling (N) and tilt limit (rad), e.g. from the post-fault
        attainable set. The ceiling is kept above the thrust floor, the tilt in (0, pi/2)."""
        if not (_isfinite(thrust_max_n) and _isfinite(max_tilt_rad)):
            raise ValueError(f"limits must be finite, got {thrust_max_n}, {max_tilt_rad}")
        self.thrust_max_n = max(float(thrust_max_n), 1.5 * self.thrust_min_n)
        self._t_max = self.thrust_max_n / self.mass_kg
        self.max_tilt_rad = min(max(float(max_tilt_rad), math.radians(5.0)), math.radians(80.0))
        self.tan_tilt = math.tan(self.max_tilt_rad)

    def reset(self, vel_integral_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Reset the integrators (e.g. at arming), the yaw hold and the clock."""
        self.pid_x.reset(vel_integral_ned[0])
        self.pid_y.reset(vel_integral_ned[1])
        self.pid_z.reset(vel_integral_ned[2])
        self._yaw_hold = None
        self._tick.last_us = None

    @property
    def vel_integral_ned(self) -> np.ndarray:
        """Velocity-loop integrators (m/s^2, NED); z < 0 = extra upward thrust."""
        return np.array([self.pid_x.integral, self.pid_y.integral, self.pid_z.integral])

    def _apply(self, command: ReconfigurationCommand) -> None:
        """The reconfiguration stage's limits (applied when they change) and gains."""
        limits = (command.thrust_max_n, command.tilt_max_rad)
        if limits != self._limits_in:
            self.set_limits(*limits)
            self._limits_in = limits
        self.cutback = command.cutback_gain
        self.xy_gain = command.xy_gain

    def step(self, now_us: int, est: StateEstimate, sp: TrajectorySetpoint,
             limits: AllocatorStatus | None = None,
             command: ReconfigurationCommand | None = None) -> AttitudeSetpoint:
        """One tick; returns the attitude and collective thrust (N) setpoint. ``command`` (the
        reconfiguration stage's, None = as before) brings the thrust and tilt limits, the DFTC
        cutback and the horizontal guidance gain."""
        if command is not None:
            self._apply(command)
        dt = self._tick.dt(now_us)
        k_cut = self.cutback * self.xy_gain
        vsx, vsy, vsz, ctl_x, ctl_y, ctl_z = self._velocity_setpoint(est, sp, k_cut)
        ex, ey, ez, acx, acy, acz, iz = self._acceleration(est, sp, vsx, vsy, vsz,
                                                           ctl_x, ctl_y, ctl_z, k_cut)
        # hover thrust learnt by the z integrator: H = m_nom (g - I_z); thrust = H/g (a_sp - g e_z)
        # (PX4's hover-thrust scaling, so every acceleration is scaled for the true mass)
        g = self.g
        k_h = (g - iz) / g
        if k_h < 0.2:
            k_h = 0.2
        tx, ty, tz, h2 = self._thrust_vector(acx, acy, acz, k_h)
        if dt > 0.0:
            if ctl_x or ctl_y:
                self._integrate_xy(dt, ex, ey, acx, acy, tx / k_h, ty / k_h, ctl_x, ctl_y)
            if ctl_z:
                self._integrate_z(dt, ez, limits)
        yaw, yaw_rate = self._yaw(est, sp, dt)
        thrust_n = self.mass_kg * _sqrt(h2 + tz * tz)
        q_sp = quat.from_body_z_and_yaw(-tx, -ty, -tz, yaw)
        return AttitudeSetpoint(now_us, np.array(q_sp), yaw_rate, thrust_n)

    def _velocity_setpoint(self, est: StateEstimate, sp: TrajectorySetpoint,
                           k_cut: float) -> tuple[float, float, float, bool, bool, bool]:
        """v_sp = clamp(pos_p (p_sp - p) + v_ff), the xy position gains scaled by ``k_cut``."""
        px, py, pz = est.pos_ned_m.tolist()
        spx, spy, spz = sp.pos_ned_m.tolist()
        svx, svy, svz = sp.vel_ned_m_s.tolist()
        sax, say, saz = sp.accel_ned_m_s2.tolist()
        kpx, kpy, kpz = self.pos_p
        if k_cut != 1.0:
            kpx *= k_cut
            kpy *= k_cut
        cx, fx, ctl_x = _axis_vel(spx, px, svx, sax, kpx)
        cy, fy, ctl_y = _axis_vel(spy, py, svy, say, kpy)
        cz, fz, ctl_z = _axis_vel(spz, pz, svz, saz, kpz)
        vsx, vsy = _constrain_xy(cx, cy, fx, fy, self.max_vel_xy)
        vsz = cz + fz
        if vsz < -self.max_vel_up:
            vsz = -self.max_vel_up
        elif vsz > self.max_vel_down:
            vsz = self.max_vel_down
        self.vel_sp_ned = (vsx, vsy, vsz)
        return vsx, vsy, vsz, ctl_x, ctl_y, ctl_z

    def _acceleration(self, est: StateEstimate, sp: TrajectorySetpoint, vsx: float, vsy: float,
                      vsz: float, ctl_x: bool, ctl_y: bool, ctl_z: bool, k_cut: float
                      ) -> tuple[float, float, float, float, float, float, float]:
        """Velocity PID -> acceleration setpoint (z without I_z): (e, a_sp, I_z)."""
        vx, vy, vz = est.vel_ned_m_s.tolist()
        ax, ay, az = est.accel_ned_m_s2.tolist()
        sax, say, saz = sp.accel_ned_m_s2.tolist()
        pid_x, pid_y, pid_z = self.pid_x, self.pid_y, self.pid_z
        ex = vsx - vx if ctl_x else 0.0
        ey = vsy - vy if ctl_y else 0.0
        ez = vsz - vz if ctl_z else 0.0
        # D acts on d(e)/dt = a_ff - a_meas, so the feed-forward acceleration is not fought
        sax = sax if _isfinite(sax) else 0.0
        say = say if _isfinite(say) else 0.0
        saz = saz if _isfinite(saz) else 0.0
        acx = (pid_x.output(ex, ax - sax) if ctl_x else 0.0) + sax
        acy = (pid_y.output(ey, ay - say) if ctl_y else 0.0) + say
        if k_cut != 1.0:     # velocity P scaled by K_eff (I and D untouched: wind is still held)
            acx -= (1.0 - k_cut) * pid_x.kp * ex if ctl_x else 0.0
            acy -= (1.0 - k_cut) * pid_y.kp * ey if ctl_y else 0.0
        iz = pid_z.integral
        acz = (pid_z.output(ez, az - saz) - iz if ctl_z else 0.0) + saz   # without I_z
        return ex, ey, ez, acx, acy, acz, iz

    def _thrust_vector(self, acx: float, acy: float, acz: float,
                       k_h: float) -> tuple[float, float, float, float]:
        """Limits: horizontal acceleration, thrust range, tilt (vertical first), thrust
        ceiling. Returns (t_x, t_y, t_z, |t_xy|^2) per nominal mass; sets the saturation flags."""
        hx, hy = acx, acy
        h2 = hx * hx + hy * hy
        amax = self.max_accel_xy
        if h2 > amax * amax:
            s = amax / _sqrt(h2)
            hx *= s
            hy *= s
        g = self.g
        tx, ty, tz = k_h * hx, k_h * hy, k_h * (acz - g)
        h2 = tx * tx + ty * ty
        t_min, t_max = self._t_min, self._t_max
        sat_up = sat_dn = sat_xy = False
        if tz > -t_min:
            tz = -t_min
            sat_dn = True
        elif tz < -t_max:
            tz = -t_max
            sat_up = True
        hmax = -tz * self.tan_tilt
        if h2 > hmax * hmax:
            s = hmax / _sqrt(h2)
            tx *= s
            ty *= s
            h2 = hmax * hmax
            sat_xy = True
        havail2 = t_max * t_max - tz * tz
        if h2 > havail2:
            s = _sqrt(havail2 / h2) if h2 > 0.0 else 0.0
            tx *= s
            ty *= s
            h2 = havail2
            sat_xy = True
        self.saturated_xy, self.saturated_up, self.saturated_down = sat_xy, sat_up, sat_dn
        return tx, ty, tz, h2

    def _integrate_xy(self, dt: float, ex: float, ey: float, acx: float, acy: float,
                      px_: float, py_: float, ctl_x: bool, ctl_y: bool) -> None:
        """Tracking anti-reset-windup (Rundqwist 1990), as PX4: e -= (a_sp - a_made) 2/vel_p,
        ``px_, py_`` the acceleration the limited thrust vector makes."""
        if acx * acx + acy * acy > px_ * px_ + py_ * py_ + 1e-12:
            k = self.arw_gain
            ex -= (acx - px_) * k
            ey -= (acy - py_) * k
        if ctl_x:
            self.pid_x.integrate(ex, dt)
        if ctl_y:
            self.pid_y.integrate(ey, dt)

    def _integrate_z(self, dt: float, ez: float, limits: AllocatorStatus | None) -> None:
        """No integration towards more thrust at T_max or with the allocator's positive thrust
        limit, none towards less at T_min or its negative limit (I_z < 0 = more thrust)."""
        more_thrust_blocked = self.saturated_up
        less_thrust_blocked = self.saturated_down
        if limits is not None:
            more_thrust_blocked = more_thrust_blocked or bool(limits.limit_positive[THRUST_AXIS])
            less_thrust_blocked = less_thrust_blocked or bool(limits.limit_negative[THRUST_AXIS])
        self.pid_z.integrate(ez, dt, block_pos=less_thrust_blocked, block_neg=more_thrust_blocked)

    def _yaw(self, est: StateEstimate, sp: TrajectorySetpoint, dt: float) -> tuple[float, float]:
        """(yaw, yaw rate) setpoint: NaN yaw holds the heading latched at its first NaN tick,
        advanced by a finite yaw rate."""
        yaw = sp.yaw_rad
        yaw_rate = sp.yaw_rate_rad_s if _isfinite(sp.yaw_rate_rad_s) else 0.0
        if _isfinite(yaw):
            self._yaw_hold = None
        else:
            if self._yaw_hold is None:
                self._yaw_hold = quat.yaw_of(est.q_frd_to_ned.tolist())
            elif yaw_rate != 0.0:
                self._yaw_hold = quat.wrap_pi(self._yaw_hold + yaw_rate * dt)
            yaw = self._yaw_hold
        return yaw, yaw_rate


__all__ = ["PositionController"]
