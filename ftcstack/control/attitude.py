"""Quaternion attitude P control (PX4 ``AttitudeControl``): the second stage of the multirotor
cascade (:mod:`ftcstack.control`)."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ftcstack import frames as quat
from ftcstack.config import AirframeConfig
from ftcstack.topics import (AttitudeSetpoint, AttitudeTracking, RateSetpoint,
                             ReconfigurationCommand, StateEstimate)

_isfinite = math.isfinite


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
        #: DFTC cutback K_eff in (0, 1] (Zhu et al. 2002): multiplies the P gains; from the
        #: step's ReconfigurationCommand (the saturation monitor's K_eff)
        self.cutback = 1.0
        #: yaw given up (attainable set, from the step's command): tilt-only (reduced) attitude
        #: control, yaw weight 0 and no yaw-rate setpoint (PX4's tilt-prioritised control)
        self.yaw_free = False
        #: attitude error of the last step, 2 q_e.xyz (rad, FRD; yaw part weighted), for T_min
        self.error_frd_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, airframe: AirframeConfig) -> AttitudeController:
        g = airframe.gains
        return cls(att_p=g.att_p, max_rate_rad_s=tuple(math.radians(r) for r in g.max_rate_deg_s))

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig,
                      params: Mapping[str, float] | None = None) -> AttitudeController:
        """The stage interface; the attitude loop reads no parameter."""
        return cls.from_config(airframe)

    def reset(self) -> None:
        """Stateless; present for a uniform stage interface."""

    def tracking(self, now_us: int, est: StateEstimate) -> AttitudeTracking:
        """The last step's attitude error and the estimate's body rate (the FDD's T_min)."""
        return AttitudeTracking(now_us, np.array(self.error_frd_rad), est.rate_frd_rad_s)

    def step(self, now_us: int, est: StateEstimate, sp: AttitudeSetpoint,
             command: ReconfigurationCommand | None = None) -> RateSetpoint:
        """One tick; returns body rates (FRD, rad/s) and passes the thrust through. ``command``
        (the reconfiguration stage's, None = as before) brings yaw-free and the cutback."""
        if command is not None:
            self.yaw_free = command.yaw_free
            self.cutback = command.cutback_gain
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


__all__ = ["AttitudeController"]
