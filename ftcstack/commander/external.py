"""Setpoints from outside the commander: Offboard (SET_POSITION_TARGET_* / SET_ATTITUDE_TARGET
from a companion computer) and the pilot's sticks (MANUAL_CONTROL) in Position, Altitude,
Stabilized and Manual (a multicopter's Manual flies like Stabilized, as in PX4).

Sticks: x pitch/forward and y roll/right in [-1, 1], z throttle in [0, 1], r yaw in [-1, 1].
POSCTL/ALTCTL map them to velocities (centred sticks hold the position; ALTCTL holds no
horizontal position), STABILIZED to tilt (MPC_MAN_TILT_MAX) and collective thrust
(2 z hover thrust); the yaw stick is a rate (MPC_MAN_Y_MAX).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ftcstack import frames
from ftcstack.commander.state import CommanderState
from ftcstack.params import ParamStage
from ftcstack.topics import AttitudeSetpoint, NavState, StateEstimate, TrajectorySetpoint

#: sticks older than this count as centred
STICKS_TIMEOUT_US = 500_000


@dataclass(frozen=True, slots=True)
class ExternalSettings:
    yaw_rate_max_deg_s: float   # MPC_MAN_Y_MAX
    tilt_max_deg: float         # MPC_MAN_TILT_MAX
    vel_manual_m_s: float       # MPC_VEL_MANUAL
    vel_up_max_m_s: float       # MPC_Z_VEL_MAX_UP
    vel_down_max_m_s: float     # MPC_Z_VEL_MAX_DN


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if not v >= lo else (hi if v > hi else v)  # NaN -> lo


class ExternalSetpoints(ParamStage):
    """The last offboard setpoint and sticks, and the setpoints they give."""

    PARAMS: ClassVar[tuple[str, ...]] = ("MPC_MAN_Y_MAX", "MPC_MAN_TILT_MAX", "MPC_VEL_MANUAL",
                                         "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN")

    def __init__(self, params: Mapping[str, float], state: CommanderState) -> None:
        self.v = state
        self.offboard_traj: TrajectorySetpoint | None = None
        self.offboard_att: AttitudeSetpoint | None = None
        self.offboard_rx_us = -1
        self.manual = (0.0, 0.0, 0.5, 0.0)   # x, y in [-1, 1], z in [0, 1], r in [-1, 1]
        self.manual_rx_us = -1
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = ExternalSettings(*(params[n] for n in self.PARAMS))

    def offboard_setpoint(self, now_us: int, trajectory: TrajectorySetpoint | None = None,
                          attitude: AttitudeSetpoint | None = None) -> None:
        """A setpoint from SET_POSITION_TARGET_* (trajectory) or SET_ATTITUDE_TARGET."""
        self.offboard_rx_us = now_us
        self.offboard_traj = trajectory
        self.offboard_att = attitude

    def manual_control(self, now_us: int, x: float, y: float, z: float, r: float) -> None:
        """MANUAL_CONTROL sticks (see the module docstring)."""
        self.manual = (_clip(x, -1.0, 1.0), _clip(y, -1.0, 1.0), _clip(z, 0.0, 1.0),
                       _clip(r, -1.0, 1.0))
        self.manual_rx_us = now_us

    def offboard_step(self, now_us: int, est: StateEstimate) -> TrajectorySetpoint:
        """The offboard setpoint (the loss failsafe is checked before): an attitude target
        bypasses the position controller; a trajectory axis with neither position nor
        velocity holds where it is."""
        v = self.v
        if self.offboard_att is not None:
            att = self.offboard_att
            v.descent_demanded = att.thrust_n < 0.8 * v.hover_thrust_n
            v.attitude_override = AttitudeSetpoint(now_us, att.q_frd_to_ned,
                                                   att.yaw_rate_ff_rad_s, att.thrust_n)
            return TrajectorySetpoint(now_us, np.full(3, np.nan), np.zeros(3), np.zeros(3),
                                      float("nan"), 0.0)
        v.attitude_override = None
        sp = self.offboard_traj
        assert sp is not None
        v.descent_demanded = bool((math.isfinite(sp.vel_ned_m_s[2]) and sp.vel_ned_m_s[2] > 0.1)
                                  or (math.isfinite(sp.pos_ned_m[2])
                                      and sp.pos_ned_m[2] > est.pos_ned_m[2] + 0.3))
        pos = sp.pos_ned_m.copy()
        vel = np.where(np.isfinite(sp.vel_ned_m_s), sp.vel_ned_m_s, 0.0)
        no_pos = ~np.isfinite(pos)
        # an axis with neither position nor velocity holds where it is
        hold = no_pos & ~np.isfinite(sp.vel_ned_m_s)
        if hold.any():
            pos[hold] = est.pos_ned_m[hold]
        acc = np.where(np.isfinite(sp.accel_ned_m_s2), sp.accel_ned_m_s2, 0.0)
        yaw = sp.yaw_rad if math.isfinite(sp.yaw_rad) else v.yaw_sp
        if math.isfinite(sp.yaw_rate_rad_s) and not math.isfinite(sp.yaw_rad):
            yaw = float("nan")
        else:
            v.yaw_sp = yaw
        return TrajectorySetpoint(now_us, pos, vel, acc, yaw,
                                  sp.yaw_rate_rad_s if math.isfinite(sp.yaw_rate_rad_s) else 0.0)

    def manual_step(self, now_us: int, est: StateEstimate) -> TrajectorySetpoint:
        """POSCTL/ALTCTL: sticks -> velocity (centred sticks hold position); STABILIZED:
        sticks -> tilt, throttle -> collective thrust."""
        v, s = self.v, self.settings
        x, y, z, r = self.manual
        if now_us - self.manual_rx_us > STICKS_TIMEOUT_US:
            x, y, z, r = 0.0, 0.0, 0.5, 0.0          # no sticks: centred
        yaw_rate = r * math.radians(s.yaw_rate_max_deg_s)
        v.descent_demanded = z < 0.4
        if v.nav_state in (NavState.STABILIZED, NavState.MANUAL):
            return self._stabilized(now_us, est, x, y, z, yaw_rate)
        v.attitude_override = None
        yaw = float(est.euler_rad[2])
        vmax = s.vel_manual_m_s
        vn = (x * math.cos(yaw) - y * math.sin(yaw)) * vmax
        ve = (x * math.sin(yaw) + y * math.cos(yaw)) * vmax
        dz = z - 0.5
        vd = -2.0 * dz * (s.vel_up_max_m_s if dz > 0 else s.vel_down_max_m_s)
        vel = np.array([vn, ve, vd])
        pos = np.full(3, np.nan)
        if v.hold_pos is None:
            v.hold_pos = est.pos_ned_m.copy()
        moving = np.array([abs(x) > 0.05 or abs(y) > 0.05] * 2 + [abs(dz) > 0.05])
        v.hold_pos = np.where(moving, est.pos_ned_m, v.hold_pos)
        if v.nav_state == NavState.ALTCTL:
            moving[:2] = True                        # no horizontal position hold in ALTCTL
        pos = np.where(moving, np.nan, v.hold_pos)
        vel = np.where(moving, vel, 0.0)
        if abs(r) > 0.05 or not math.isfinite(v.yaw_sp):
            v.yaw_sp = yaw
        return TrajectorySetpoint(now_us, pos, vel, np.zeros(3),
                                  float("nan") if abs(r) > 0.05 else v.yaw_sp, yaw_rate)

    def _stabilized(self, now_us: int, est: StateEstimate, x: float, y: float, z: float,
                    yaw_rate: float) -> TrajectorySetpoint:
        """Sticks -> roll/pitch (Euler 3-2-1 at the present yaw), throttle -> thrust."""
        tilt = math.radians(self.settings.tilt_max_deg)
        roll, pitch = y * tilt, -x * tilt
        q = np.array(frames.from_euler(roll, pitch, float(est.euler_rad[2])))
        self.v.attitude_override = AttitudeSetpoint(now_us, q, yaw_rate,
                                                    2.0 * z * self.v.hover_thrust_n)
        return TrajectorySetpoint(now_us, np.full(3, np.nan), np.zeros(3), np.zeros(3),
                                  float("nan"), yaw_rate)
