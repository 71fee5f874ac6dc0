"""Multirotor cascade, after PX4's ``mc_pos_control`` / ``mc_att_control`` / ``mc_rate_control``:

    TrajectorySetpoint --PositionController--> AttitudeSetpoint
                       --AttitudeController--> RateSetpoint
                       --RateController-----> VirtualCommand v = [Mx, My, Mz, T]

Unlike PX4 (normalised thrust and torque in [-1, 1]) every stage works in physical units, using
the airframe's *nominal* mass and inertia: the position loop outputs an acceleration (m/s^2) and
the collective thrust ``T = m_nom |a - g|`` in N; the rate loop outputs an angular acceleration
(rad/s^2) turned into torque by ``M = J_nom dw + w x J_nom w``. The plant's true mass/inertia
differ (up to 10 % / 15 %): the velocity-z integrator absorbs the hover-thrust error, the rate
loop's P gain simply scales by J_nom/J_true.

Gains (``airframe.gains``, :class:`ftcstack.config.MultirotorGains`) and their units here:

* ``pos_p`` 1/s: velocity setpoint per metre of position error.
* ``vel_xy``/``vel_z``: p 1/s (m/s^2 per m/s), i 1/s^2, d dimensionless (on the measured
  acceleration), i_limit m/s^2 (PX4's MPC_*_VEL_*_ACC gains have these same units).
* ``att_p`` 1/s: rate setpoint (rad/s) per rad of attitude error.
* ``rate_*``: p 1/s (rad/s^2 per rad/s), i 1/s^2, d dimensionless (rad/s^2 per rad/s^2, on the
  low-pass filtered measured rate derivative), i_limit rad/s^2.

No stage reads the clock: ``dt`` comes from successive ``now_us``, clamped to [0.2, 20] ms like
PX4 (the first call uses the nominal IMU period).
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.config import AirframeConfig, PidAxisGains
from ftcstack import frames as quat
from ftcstack.control.pid import DerivativeFilter, Pid
from ftcstack.topics import (
    AllocatorStatus,
    AttitudeSetpoint,
    RateSetpoint,
    StateEstimate,
    TrajectorySetpoint,
    VirtualCommand,
)

G_M_S2 = 9.80665
DT_MIN_S = 2e-4
DT_MAX_S = 2e-2
THRUST_AXIS = 3  # index of the collective thrust in v = [Mx, My, Mz, T]

_isfinite = math.isfinite
_sqrt = math.sqrt


def estimate_thrust_max_n(airframe: AirframeConfig, cell_v: float = 3.7) -> float:
    """Nominal full-throttle collective thrust (N) at ``cell_v`` volts per cell.

    Steady motor speed from the torque balance ``k_Q w^2 + D_f w = k_e (V d_max - k_e w) / R``
    with ``k_e = 60 / (2 pi KV)``; thrust ``sum_i eta_i k_T w^2``. Only the position loop's
    thrust ceiling; the allocator's limit flags report the true one.
    """
    m = airframe.motor
    ke = 60.0 / (2.0 * math.pi * m.kv_rpm_per_v)
    v = airframe.battery.cells * cell_v * m.duty_max
    a = m.kq_nm_s2_rad2
    b = m.friction_nm_s_rad + ke * ke / m.resistance_ohm
    c = -ke * v / m.resistance_ohm
    w = (-b + _sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return sum(r.thrust_efficiency for r in airframe.rotors) * m.kt_n_s2_rad2 * w * w


class _Tick:
    """dt from successive timestamps: first call -> nominal, else clamped to [DT_MIN, DT_MAX];
    a repeated timestamp gives 0 (nothing integrates)."""

    __slots__ = ("nominal", "last_us")

    def __init__(self, nominal_s: float) -> None:
        self.nominal = nominal_s
        self.last_us: int | None = None

    def dt(self, now_us: int) -> float:
        last = self.last_us
        self.last_us = now_us
        if last is None:
            return self.nominal
        dt = (now_us - last) * 1e-6
        if dt <= 0.0:
            return 0.0
        return DT_MIN_S if dt < DT_MIN_S else (DT_MAX_S if dt > DT_MAX_S else dt)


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
        self._tick = _Tick(dt_s)
        self._yaw_hold: float | None = None
        # diagnostics of the last step
        self.vel_sp_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.saturated_xy = False
        self.saturated_up = False
        self.saturated_down = False
        #: DFTC cutback K_eff in (0, 1] (REFERENCE §000): scales the horizontal guidance gains
        #: (position P and velocity P, xy) after the attitude loop's; set by the autopilot
        self.cutback = 1.0
        #: relaxed hover (yaw given up, the body spinning; set by the autopilot): scale of the
        #: horizontal guidance gains (position P and velocity P, xy), like ``cutback``
        self.xy_gain = 1.0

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

    def step(self, now_us: int, est: StateEstimate, sp: TrajectorySetpoint,
             limits: AllocatorStatus | None = None) -> AttitudeSetpoint:
        """One tick; returns the attitude and collective thrust (N) setpoint."""
        dt = self._tick.dt(now_us)
        px, py, pz = est.pos_ned_m.tolist()
        vx, vy, vz = est.vel_ned_m_s.tolist()
        ax, ay, az = est.accel_ned_m_s2.tolist()
        spx, spy, spz = sp.pos_ned_m.tolist()
        svx, svy, svz = sp.vel_ned_m_s.tolist()
        sax, say, saz = sp.accel_ned_m_s2.tolist()
        kpx, kpy, kpz = self.pos_p
        k_cut = self.cutback * self.xy_gain
        if k_cut != 1.0:
            kpx *= k_cut
            kpy *= k_cut

        # velocity setpoint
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

        # velocity PID -> acceleration setpoint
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
        # hover thrust learnt by the z integrator: H = m_nom (g - I_z); thrust = H/g (a_sp - g e_z)
        # (PX4's hover-thrust scaling, so every acceleration is scaled for the true mass)
        g = self.g
        k_h = (g - iz) / g
        if k_h < 0.2:
            k_h = 0.2

        # limits: horizontal acceleration, thrust range, tilt (vertical first), thrust ceiling
        hx, hy = acx, acy
        h2 = hx * hx + hy * hy
        amax = self.max_accel_xy
        if h2 > amax * amax:
            s = amax / _sqrt(h2)
            hx *= s
            hy *= s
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

        # integrators
        if dt > 0.0:
            if ctl_x or ctl_y:
                # tracking anti-reset-windup (Rundqwist 1990), as PX4: e -= (a_sp - a_made) 2/vel_p
                px_, py_ = tx / k_h, ty / k_h
                if acx * acx + acy * acy > px_ * px_ + py_ * py_ + 1e-12:
                    k = self.arw_gain
                    ex -= (acx - px_) * k
                    ey -= (acy - py_) * k
                if ctl_x:
                    pid_x.integrate(ex, dt)
                if ctl_y:
                    pid_y.integrate(ey, dt)
            if ctl_z:
                more_thrust_blocked = sat_up
                less_thrust_blocked = sat_dn
                if limits is not None:
                    more_thrust_blocked = more_thrust_blocked or bool(limits.limit_positive[THRUST_AXIS])
                    less_thrust_blocked = less_thrust_blocked or bool(limits.limit_negative[THRUST_AXIS])
                # I_z < 0 means more upward thrust
                pid_z.integrate(ez, dt, block_pos=less_thrust_blocked, block_neg=more_thrust_blocked)

        # yaw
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

        thrust_n = self.mass_kg * _sqrt(h2 + tz * tz)
        q_sp = quat.from_body_z_and_yaw(-tx, -ty, -tz, yaw)
        return AttitudeSetpoint(now_us, np.array(q_sp), yaw_rate, thrust_n)


class AttitudeController:
    """Quaternion attitude P control, PX4 ``AttitudeControl`` (Brescianini, Hehn, D'Andrea 2013):
    roll/pitch (thrust direction) first, yaw weighted by ``yaw_w = att_p_yaw / att_p_rp``::

        q_red  = shortest rotation e_z -> e_z,sp (world frame) * q     reduced setpoint
        q_mix  = q_red^-1 q_sp  (a pure yaw);  q_sp' = q_red * (cos(yaw_w acos q_mix.w), 0, 0,
                                                                 sin(yaw_w asin q_mix.z))
        q_e    = q^-1 q_sp' (canonical),  e = 2 q_e.xyz
        w_sp   = K e + R^T e_z * yaw_rate_ff,   K = (p_roll, p_pitch, p_rp),  |w_sp_i| <= max_i
    """

    def __init__(self, *, att_p: tuple[float, float, float],
                 max_rate_rad_s: tuple[float, float, float]) -> None:
        p_r, p_p, p_y = (float(k) for k in att_p)
        rp = 0.5 * (p_r + p_p)
        if rp > 0.0:
            self.yaw_w = min(max(p_y / rp, 0.0), 1.0)
            self.gain = (p_r, p_p, rp)
        else:
            self.yaw_w = 1.0
            self.gain = (p_r, p_p, p_y)
        self.max_rate = tuple(float(r) for r in max_rate_rad_s)
        #: DFTC cutback K_eff in (0, 1] (REFERENCE §000): multiplies the P gains; set by the
        #: autopilot from the saturation monitor
        self.cutback = 1.0
        #: yaw given up (attainable set, set by the autopilot): tilt-only (reduced) attitude
        #: control, yaw weight 0 and no yaw-rate setpoint (PX4's tilt-prioritised control)
        self.yaw_free = False
        #: attitude error of the last step, 2 q_e.xyz (rad, FRD; yaw part weighted), for T_min
        self.error_frd_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, airframe: AirframeConfig) -> AttitudeController:
        g = airframe.gains
        return cls(att_p=g.att_p, max_rate_rad_s=tuple(math.radians(r) for r in g.max_rate_deg_s))

    def reset(self) -> None:
        """Stateless; present for a uniform stage interface."""

    def step(self, now_us: int, est: StateEstimate, sp: AttitudeSetpoint) -> RateSetpoint:
        """One tick; returns body rates (FRD, rad/s) and passes the thrust through."""
        q = est.q_frd_to_ned.tolist()
        qd = quat.normalize(sp.q_frd_to_ned.tolist())
        qr = quat.from_two_vectors(quat.dcm_z(q), quat.dcm_z(qd))
        if abs(qr[1]) > 1.0 - 1e-5 or abs(qr[2]) > 1.0 - 1e-5:
            q_red = qd          # thrust direction flips by 180 deg: use the full setpoint
        else:
            q_red = quat.mul(qr, q)
        mw, _, _, mz = quat.canonical(quat.mul(quat.conj(q_red), qd))
        mw = 1.0 if mw > 1.0 else (-1.0 if mw < -1.0 else mw)
        mz = 1.0 if mz > 1.0 else (-1.0 if mz < -1.0 else mz)
        yw = 0.0 if self.yaw_free else self.yaw_w
        qd = quat.mul(q_red, (math.cos(yw * math.acos(mw)), 0.0, 0.0, math.sin(yw * math.asin(mz))))
        _, ex, ey, ez = quat.canonical(quat.mul(quat.conj(q), qd))
        kx, ky, kz = self.gain
        self.error_frd_rad = (2.0 * ex, 2.0 * ey, 2.0 * ez)
        k_cut = 2.0 * self.cutback
        rx, ry, rz = k_cut * kx * ex, k_cut * ky * ey, k_cut * kz * ez
        yr = sp.yaw_rate_ff_rad_s
        if self.yaw_free:
            rz = yr = 0.0
        if yr != 0.0 and _isfinite(yr):
            zx, zy, zz = quat.ned_z_in_body(q)
            rx += zx * yr
            ry += zy * yr
            rz += zz * yr
        mx, my, mz_ = self.max_rate
        rx = mx if rx > mx else (-mx if rx < -mx else rx)
        ry = my if ry > my else (-my if ry < -my else ry)
        rz = mz_ if rz > mz_ else (-mz_ if rz < -mz_ else rz)
        return RateSetpoint(now_us, np.array([rx, ry, rz]), sp.thrust_n)


class RateController:
    """Body-rate PID (PX4 ``RateControl``) on angular acceleration, then nominal rigid-body
    inversion::

        dw_cmd_i = p_i e_i + I_i - d_i LPF(d w_i / dt),   e = w_sp - w
        I_i     += i_i e_i (1 - (e_i / 400 deg/s)^2)^+ dt, |I_i| <= i_limit_i,
                   frozen in the direction the allocator reports axis i limited
        M        = J_nom dw_cmd + w x (J_nom w)     (written out)
        v        = [Mx, My, Mz, T]
    """

    def __init__(self, *, inertia_kg_m2: tuple[float, float, float],
                 gains: tuple[PidAxisGains, PidAxisGains, PidAxisGains], dt_s: float,
                 d_cutoff_hz: float = 30.0, motor_tau_s: float = 0.0) -> None:
        if any(j <= 0.0 for j in inertia_kg_m2):
            raise ValueError(f"inertia must be > 0, got {inertia_kg_m2}")
        if not (_isfinite(motor_tau_s) and motor_tau_s >= 0.0):
            raise ValueError(f"motor_tau_s must be finite and >= 0, got {motor_tau_s}")
        #: nominal motor time constant (s), for the spin phase lead when yaw is given up
        self.motor_tau_s = float(motor_tau_s)
        #: yaw given up (attainable set): no yaw torque demanded, yaw integrator off; with
        #: ``spin_comp`` the roll/pitch loop compensates the spin r (see set_yaw_free)
        self.yaw_free = False
        self.spin_comp = True
        #: relaxed hover: body torque (N m, FRD xy) added to the demand at full spin, scaled by
        #: min(1, |r| / ``bias_spin_rad_s``) (set by the autopilot, see set_yaw_free)
        self.torque_bias_nm = (0.0, 0.0)
        self.bias_spin_rad_s = 15.0
        self.jx, self.jy, self.jz = (float(j) for j in inertia_kg_m2)
        self.pid = tuple(Pid.from_gains(g) for g in gains)
        self.dfilt = tuple(DerivativeFilter(d_cutoff_hz) for _ in range(3))
        self._e_ref2 = math.radians(400.0) ** 2
        self._tick = _Tick(dt_s)
        #: the integrators' trim: their low-pass (time constant ``trim_tau_s``), what they held
        #: before a fault; :meth:`shift_integral` gives back at most the difference
        self.trim_tau_s = 2.0
        self._i_trim = [0.0, 0.0, 0.0]

    @classmethod
    def from_config(cls, airframe: AirframeConfig, *, dt_s: float | None = None,
                    d_cutoff_hz: float = 30.0) -> RateController:
        """Nominal inertia and rate gains of the airframe; derivative low-pass ``d_cutoff_hz``
        (PX4 IMU_DGYRO_CUTOFF 30 Hz)."""
        g = airframe.gains
        return cls(inertia_kg_m2=airframe.inertia_kg_m2, gains=(g.rate_roll, g.rate_pitch, g.rate_yaw),
                   dt_s=1.0 / airframe.sensors.imu.rate_hz if dt_s is None else dt_s,
                   d_cutoff_hz=d_cutoff_hz, motor_tau_s=airframe.motor.time_constant_s)

    def set_yaw_free(self, yaw_free: bool, spin_comp: bool | None = None) -> None:
        """Give yaw up (or take it back): Mz demand 0, yaw integrator reset. With the body
        spinning at r about z (relaxed hover, REFERENCE §003) and ``spin_comp``, the roll/pitch
        torque leads the motor lag: a torque fixed in the world turns at -r in the body, and a
        first-order lag tau shifts it by atan(r tau) and shrinks it by sqrt(1 + (r tau)^2), so
        M_xy += tau r (My, -Mx), i.e. M + tau dM/dt, the exact inverse of the lag for the
        turning part (|r tau| <= 2). The spin's kinematic coupling of the body rates (the
        non-spinning frame sees d/dt W = R_z(psi) (dw_xy + r e_z x w), which turns the rate
        response by atan(r / p_rate), ~50 deg at 23 rad/s) is cancelled feed-forward on the
        setpoint, dw_xy += r (sy, -sx); cancelling it on the measured rate (r (q, -p)) measured
        worse (quad, motor 1 off: tilt diverged at r ~ 12 rad/s, against < 10 deg at 23)."""
        if yaw_free != self.yaw_free:
            self.pid[2].reset()
        self.yaw_free = bool(yaw_free)
        if spin_comp is not None:
            self.spin_comp = bool(spin_comp)

    def shift_integral(self, torque_nm: np.ndarray, bounded: bool = False) -> np.ndarray:
        """Bumpless re-allocation: for the same demand the mixer now delivers ``torque_nm``
        (N m, FRD) more than before (the effectiveness it uses changed), torque the rate loop
        had been making up for; the integrators give back their share of it::

            dI = -J_nom^-1 dM                       (bounded=False: all of it)
            dI limited per axis to [0, I_trim - I]  (bounded=True, same sign): at most what
                                                    they gathered since their pre-fault trim

        (``I_trim``: the integrators' low-pass, time constant ``trim_tau_s``). Right after a
        loss the P term, not I, is making up most of it (the fault is ~0.15 s old): the full
        J^-1 dM (X8 motor 1 off: ~3x what I held; quad: 50 rad/s^2 against 7) overshot the
        integrators into the opposite limit and tilted the vehicle further. Returns the
        shift applied (rad/s^2)."""
        out = np.zeros(3)
        for k, (pid, j, dm) in enumerate(zip(self.pid, (self.jx, self.jy, self.jz),
                                            np.asarray(torque_nm, dtype=float)[:3])):
            dm = float(dm)
            if not _isfinite(dm):
                continue
            d = want = -dm / j
            if bounded:
                room = self._i_trim[k] - pid.integral
                if want * room <= 0.0:
                    continue
                d = want if abs(want) < abs(room) else room
            pid.reset(pid.integral + d)
            out[k] = d
        return out

    def reset(self) -> None:
        """Zero the integrators and derivative filters, forget the clock."""
        for p in self.pid:
            p.reset()
        for f in self.dfilt:
            f.reset()
        self._i_trim = [0.0, 0.0, 0.0]
        self._tick.last_us = None

    @property
    def integral(self) -> np.ndarray:
        """Rate integrators (rad/s^2, FRD)."""
        return np.array([p.integral for p in self.pid])

    def step(self, now_us: int, est: StateEstimate, sp: RateSetpoint,
             limits: AllocatorStatus | None = None) -> VirtualCommand:
        """One tick; returns ``VirtualCommand(v=[Mx, My, Mz, T])`` (N m, N)."""
        dt = self._tick.dt(now_us)
        wx, wy, wz = est.rate_frd_rad_s.tolist()
        sx, sy, sz = sp.rate_frd_rad_s.tolist()
        px, py, pz = self.pid
        fx, fy, fz = self.dfilt
        ex, ey, ez = sx - wx, sy - wy, sz - wz
        ux = px.output(ex, fx.update(wx, dt))
        uy = py.output(ey, fy.update(wy, dt))
        uz = pz.output(ez, fz.update(wz, dt))
        yaw_free = self.yaw_free
        if yaw_free:
            uz = ez = 0.0
            if self.spin_comp:       # the spin's coupling, cancelled on the setpoint
                ux += wz * sy
                uy -= wz * sx
        if dt > 0.0:
            if limits is None:
                lpx = lpy = lpz = lnx = lny = lnz = False
            else:
                lpx, lpy, lpz = limits.limit_positive.tolist()[:3]
                lnx, lny, lnz = limits.limit_negative.tolist()[:3]
            r2 = self._e_ref2
            f = 1.0 - ex * ex / r2
            if f > 0.0:
                px.integrate(ex * f, dt, lpx, lnx)
            f = 1.0 - ey * ey / r2
            if f > 0.0:
                py.integrate(ey * f, dt, lpy, lny)
            f = 1.0 - ez * ez / r2
            if f > 0.0:
                pz.integrate(ez * f, dt, lpz, lnz)
            a = dt / self.trim_tau_s if self.trim_tau_s > dt else 1.0
            tr = self._i_trim
            tr[0] += a * (px.integral - tr[0])
            tr[1] += a * (py.integral - tr[1])
            tr[2] += a * (pz.integral - tr[2])
        jx, jy, jz = self.jx, self.jy, self.jz
        hx, hy, hz = jx * wx, jy * wy, jz * wz
        mx = jx * ux + (wy * hz - wz * hy)
        my = jy * uy + (wz * hx - wx * hz)
        mz = jz * uz + (wx * hy - wy * hx)
        if yaw_free:
            mz = 0.0
            bx, by = self.torque_bias_nm
            if bx != 0.0 or by != 0.0:
                f = abs(wz) / self.bias_spin_rad_s
                f = 1.0 if f > 1.0 else f
                mx += f * bx
                my += f * by
            if self.spin_comp and self.motor_tau_s > 0.0:
                k = wz * self.motor_tau_s
                k = 2.0 if k > 2.0 else (-2.0 if k < -2.0 else k)
                mx, my = mx + k * my, my - k * mx
        return VirtualCommand(now_us, np.array([mx, my, mz, sp.thrust_n]))
