"""Body-rate PID on angular acceleration and the nominal rigid-body inversion (PX4
``RateControl``): the last stage of the multirotor cascade (:mod:`ftcstack.control`)."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ftcstack.config import AirframeConfig, PidAxisGains
from ftcstack.control.common import Tick
from ftcstack.control.pid import DerivativeFilter, Pid
from ftcstack.topics import (AllocatorStatus, RateSetpoint, ReconfigurationCommand, StateEstimate,
                             VirtualCommand)

_isfinite = math.isfinite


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
        #: min(1, |r| / ``bias_spin_rad_s``) (from the step's command, see set_yaw_free)
        self.torque_bias_nm = (0.0, 0.0)
        self.bias_spin_rad_s = 15.0
        self.jx, self.jy, self.jz = (float(j) for j in inertia_kg_m2)
        self.pid = tuple(Pid.from_gains(g) for g in gains)
        self.dfilt = tuple(DerivativeFilter(d_cutoff_hz) for _ in range(3))
        self._e_ref2 = math.radians(400.0) ** 2
        self._tick = Tick(dt_s)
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

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig,
                      params: Mapping[str, float] | None = None) -> RateController:
        """The stage interface; the rate loop reads no parameter (CA_SPIN_COMP comes with the
        step's ReconfigurationCommand)."""
        return cls.from_config(airframe)

    def _apply(self, command: ReconfigurationCommand) -> None:
        """The reconfiguration stage's command: yaw free, spin compensation, torque bias, and
        the bumpless re-allocation's integrator shift (after the yaw-free change)."""
        self.set_yaw_free(command.yaw_free, command.spin_comp)
        self.torque_bias_nm = command.torque_bias_nm
        if command.integrator_shift_nm is not None:
            self.shift_integral(command.integrator_shift_nm, bounded=command.shift_bounded)

    def set_yaw_free(self, yaw_free: bool, spin_comp: bool | None = None) -> None:
        """Give yaw up (or take it back): Mz demand 0, yaw integrator reset. With the body
        spinning at r about z (relaxed hover, Theilliol et al.) and ``spin_comp``, the roll/pitch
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
             limits: AllocatorStatus | None = None,
             command: ReconfigurationCommand | None = None) -> VirtualCommand:
        """One tick; returns ``VirtualCommand(v=[Mx, My, Mz, T])`` (N m, N). ``command`` (the
        reconfiguration stage's, None = as before) is applied first (see :meth:`_apply`)."""
        if command is not None:
            self._apply(command)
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


__all__ = ["RateController"]
