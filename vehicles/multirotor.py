"""Multirotor plant: 6-DOF rigid body, BLDC motors on a sagging battery, ground, wind, sensors.

Frames: NED world (origin = home on the ground, flat world), FRD body, quaternion
``q = [w, x, y, z]`` FRD->NED (Hamilton). Per autopilot tick ``step(command, t_us)`` integrates
``n = ceil(dt * physics_rate_hz)`` equal RK4 substeps, holding the duty command.

Rigid body (m, I = diag(Ixx, Iyy, Izz) true values)::

    p' = v
    v' = g e3 + R(q) f / m,           f = [0, 0, -sum T_i] + f_drag            (FRD, N)
    f_drag,k = -(c_lin,k u_k + c_quad,k |u_k| u_k),  u = R^T (v - w_wind)     (air-relative)
    q' = q (x) [0, omega] / 2
    I omega' = M - omega x I omega - c_rot omega,   M = sum r_i x [0, 0, -T_i] + [0, 0, sum s_i Q_i]

Rotor i (spin s_i = +1 CCW seen from above -> +Mz in FRD, -1 CW)::

    T_i = p_i eta_i k_T,i w_i^2        (eta = thrust_efficiency, p = prop-damage factor)
    Q_i = p_i k_Q w_i^2                (reaction on the body; the motor's load is k_Q w_i^2)

BLDC motor + ESC (average-voltage model of the PWM inverter), duty ``d`` in [0, duty_max]::

    i_i = (V d_i - K_E w_i) / R,        K_E = 60 / (2 pi KV)
    J_i w_i' = K_E i_i - k_Q w_i^2 - D_f w_i
    I_batt = sum d_i i_i + I_avionics,  V = V_batt(I_batt)   (solved exactly: V is affine in I)

``J_i`` is set so the speed time constant linearised at hover equals the (perturbed)
``time_constant_s``: ``tau = J / (K_E^2 / R + 2 k_Q w_hover + D_f)``. The motor ODE does not
depend on the body state, so the RK4 stages of the motors are computed first and feed the body's
RK4 stages (the same numbers as one RK4 of the joint state); the battery voltage is solved at the
start of each substep and held over it (the pack's open-circuit part once per tick). Not modelled:
rotor gyroscopic torques and the spin-up reaction torque (J_i w_i'), blade flapping, ground effect.
``truth().accel_ned_m_s2`` is the tick average dv/dt.

Actuator faults (:class:`vehicles.base.ActuatorFault`): effectiveness, stuck, off,
intermittent, prop_damage, see vehicles/multirotor_faults.py; sensor, battery and power-module
faults through :class:`vehicles.faults.FaultSpec` there too.

Battery: :class:`vehicles.battery.LipoPack` (per-cell equivalent circuit of the battery prognostics
chapter of Theilliol, Zhang, Chamseddine et al., "Fault-Tolerant Control Methods Design:
Applications to UAVs Testbed"), the
installed pack's truth from ``WorldConfig.battery`` (initial SoC, SoH, cycles). Its terminal
voltage is affine in the present current (V = v0 - R_int I, v0 = OCV - V_d taken once per
tick); the pack is integrated per substep (SoC, V_d). Battery faults (target ``battery``:
weak_cell, capacity_loss) change the pack; ``battery_sensor`` faults (offset, gain) the power
module's reading.

Ground (z_ned >= 0): while on the ground the vehicle is held level (yaw kept), z = 0, vz = 0,
omega = 0; the ground gives the normal force and Coulomb friction (mu = 0.6, sticking below the
breakaway force). It lifts off when the net vertical force points up. A touchdown (crossing
z = 0 downwards) records the vertical speed interpolated at the crossing.

Actuator effort for allocation (``nominal_effectiveness``): ``u_i = k_T,i w_i^2``, the rotor's
isolated thrust (N); the body gets ``eta_i u_i`` of force, so the columns are
``[-y_i eta_i, x_i eta_i, s_i k_Q / k_T,i, eta_i]``.
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.config import AirframeConfig
from ftcstack.topics import ActuatorCommand, ActuatorKind, ActuatorSpec, SensorFrame
from vehicles.base import ActuatorFault, ActuatorFaultKind, Plant, PlantTruth, WorldConfig
from vehicles.battery import LipoPack
from vehicles.faults import FaultTarget
from vehicles.geodesy import LocalFrame
from vehicles.multirotor_faults import MultirotorFaults
from vehicles.multirotor_params import (MultirotorParams, draw_params, ke_from_kv,  # noqa: F401
                                        max_thrust_to_weight, nominal_hover_duty, quat_to_euler)
from vehicles.sensors import (BaroSensor, EscTelemetrySensor, GpsSensor, ImuSensor, MagSensor,
                              PowerModuleSensor)
from vehicles.wind import WindField

GROUND_FRICTION_MU = 0.6


class MultirotorPlant(MultirotorFaults, Plant[ActuatorCommand, SensorFrame, PlantTruth]):
    """The simulated multirotor (see module doc). Fault targets: motor, the sensors, ESC
    telemetry, battery, battery_sensor.

    Args:
        airframe: the nominal airframe (``ftcstack.config.load_airframe``).
        world: home, gravity, wind, physics rate, seed, ``exact_plant``.
        initial_pos_ned_m: start position (z < 0 = in the air; default on the ground at home).
        initial_vel_ned_m_s: start velocity.
        initial_yaw_rad: start heading (level attitude).
        initial_rotor_speed_rad_s: start rotor speeds (default 0: rotors stopped).
        initial_soc: battery state of charge (default ``world.battery.initial_soc``, then
            ``airframe.battery.initial_soc``).
        tick_s: the expected autopilot tick (sizes the GPS history; any tick works).
    """

    fault_targets = frozenset(FaultTarget) - {FaultTarget.ACTUATOR}

    def __init__(self, airframe: AirframeConfig, world: WorldConfig | None = None, *,
                 initial_pos_ned_m=(0.0, 0.0, 0.0), initial_vel_ned_m_s=(0.0, 0.0, 0.0),
                 initial_yaw_rad: float = 0.0, initial_rotor_speed_rad_s=None,
                 initial_soc: float | None = None, tick_s: float | None = None) -> None:
        world = world if world is not None else WorldConfig()
        self.airframe = airframe
        self.world = world
        n = len(airframe.rotors)
        self.n_rotors = n
        seeds = np.random.SeedSequence(world.seed).spawn(8)
        rng_params = None if world.exact_plant else np.random.default_rng(seeds[0])
        self.true_params = p = draw_params(airframe, world, rng_params)
        self.actuators = tuple(ActuatorSpec(name=f"motor{i + 1}", kind=ActuatorKind.ROTOR,
                                            command_min=0.0, command_max=p.duty_max)
                               for i in range(n))
        if tick_s is None:
            tick_s = 1.0 / airframe.sensors.imu.rate_hz

        # ---- world and subsystems
        self.wind = WindField(world.wind, seeds[7])
        bw = world.battery
        self.battery = LipoPack(airframe.battery,
                                initial_soc if initial_soc is not None else bw.initial_soc,
                                soh=bw.soh, cycles=bw.cycles)
        self.frame = LocalFrame(world.home_lat_deg, world.home_lon_deg, world.home_alt_amsl_m)
        s = airframe.sensors
        self.imu = ImuSensor(s.imu, np.random.default_rng(seeds[1]))
        self.baro = BaroSensor(s.baro, np.random.default_rng(seeds[2]))
        self.gps = GpsSensor(s.gps, np.random.default_rng(seeds[3]), self.frame, tick_s)
        self.mag = MagSensor(s.mag, np.random.default_rng(seeds[4]))
        self.esc = EscTelemetrySensor(n, np.random.default_rng(seeds[5])) if s.esc_telemetry else None
        self.power = PowerModuleSensor(airframe.battery.cells, np.random.default_rng(seeds[6]),
                                       cell_taps=s.power_cell_taps)

        # ---- motor constants (per rotor, plain floats)
        ke, res, df = p.ke_v_s_rad, p.resistance_ohm, p.friction_nm_s_rad
        self._ke = ke
        self._res = res
        self._esc_current_limit_a = float(airframe.motor.esc_current_limit_a)
        self._i_avionics = airframe.battery.avionics_current_a
        jm = p.rotor_inertia_kg_m2
        self._a_drive = [ke / (res * float(j)) for j in jm]             # (K_E / R J) per volt
        self._b_elec = [ke * ke / (res * float(j)) for j in jm]         # K_E^2 / (R J)
        self._b_fric = [df / float(j) for j in jm]                       # D_f / J
        self._faults: dict[int, ActuatorFault] = {}
        self._rebuild_rotor_tables()

        # ---- state
        self._t_us = 0
        x0, y0, z0 = (float(v) for v in initial_pos_ned_m)
        vx0, vy0, vz0 = (float(v) for v in initial_vel_ned_m_s)
        self._pos = [x0, y0, min(z0, 0.0)]
        self._vel = [vx0, vy0, vz0]
        hy = 0.5 * float(initial_yaw_rad)
        self._q = [math.cos(hy), 0.0, 0.0, math.sin(hy)]
        self._rate = [0.0, 0.0, 0.0]
        self._on_ground = self._pos[2] >= 0.0 and vz0 >= 0.0
        if self._on_ground:
            self._vel[2] = 0.0
        self._touchdown_speed = float("nan")
        if initial_rotor_speed_rad_s is None:
            self._w = [0.0] * n
        else:
            self._w = [float(v) for v in np.broadcast_to(initial_rotor_speed_rad_s, (n,))]
        self._duty = [0.0] * n
        self._conn = [False] * n
        self._last_cmd = [float("nan")] * n
        self._eff_true = np.ones(n)
        self._esc_off = False
        self._volts = self.battery.terminal_voltage(self._i_avionics)
        self._i_batt = self._i_avionics
        self._accel_ned = (0.0, 0.0, 0.0)
        self.gps.record(0.0, tuple(self._pos), tuple(self._vel))
        self._build_body_rhs()

    # ------------------------------------------------------------------ configuration

    def _rebuild_rotor_tables(self) -> None:
        """Per-rotor thrust/torque rows and drag coefficients, with PROP_DAMAGE applied."""
        p = self.true_params
        n = self.n_rotors
        g_rows = []
        c_drag = []
        for i in range(n):
            f = self._faults.get(i)
            dmg = f.value if (f is not None and f.kind == ActuatorFaultKind.PROP_DAMAGE) else 1.0
            kt = float(p.kt_n_s2_rad2[i]) * float(p.thrust_efficiency[i]) * dmg
            kq = float(p.kq_nm_s2_rad2[i]) * dmg
            x, y = float(p.rotor_pos_frd_m[i, 0]), float(p.rotor_pos_frd_m[i, 1])
            g_rows.append((kt, -y * kt, x * kt, float(p.spin[i]) * kq))
            # the motor's load torque keeps the undamaged k_Q: the ESC holds the commanded
            # speed (see module doc, PROP_DAMAGE)
            c_drag.append(float(p.kq_nm_s2_rad2[i]) / float(p.rotor_inertia_kg_m2[i]))
        self._g_rows = g_rows
        self._c_drag = c_drag
        self._thrust_coef = np.array([r[0] for r in g_rows])

    def _build_body_rhs(self) -> None:
        """The rigid-body right-hand side as a closure over the true constants (plain floats)."""
        p = self.true_params
        m = p.mass_kg
        im = 1.0 / m
        g = p.gravity_m_s2
        ixx, iyy, izz = (float(v) for v in p.inertia_kg_m2)
        iixx, iiyy, iizz = 1.0 / ixx, 1.0 / iyy, 1.0 / izz
        dl0, dl1, dl2 = (float(v) for v in p.drag_linear_n_s_m)
        dq0, dq1, dq2 = (float(v) for v in p.drag_quadratic_n_s2_m2)
        cr0, cr1, cr2 = (float(v) for v in p.drag_rotational_nm_s_rad)
        kzy, kxz, kyx = izz - iyy, ixx - izz, iyy - ixx

        def rhs(vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, thrust, mx, my, mz, ax, ay, az):
            """Derivatives (v', q', omega') and the body non-gravitational force / m."""
            r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
            r01 = 2.0 * (qx * qy - qw * qz)
            r02 = 2.0 * (qx * qz + qw * qy)
            r10 = 2.0 * (qx * qy + qw * qz)
            r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
            r12 = 2.0 * (qy * qz - qw * qx)
            r20 = 2.0 * (qx * qz - qw * qy)
            r21 = 2.0 * (qy * qz + qw * qx)
            r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
            ux, uy, uz = vx - ax, vy - ay, vz - az
            ub = r00 * ux + r10 * uy + r20 * uz
            vb = r01 * ux + r11 * uy + r21 * uz
            wb = r02 * ux + r12 * uy + r22 * uz
            fx = -(dl0 + dq0 * abs(ub)) * ub * im
            fy = -(dl1 + dq1 * abs(vb)) * vb * im
            fz = (-(dl2 + dq2 * abs(wb)) * wb - thrust) * im
            return (r00 * fx + r01 * fy + r02 * fz,
                    r10 * fx + r11 * fy + r12 * fz,
                    r20 * fx + r21 * fy + r22 * fz + g,
                    0.5 * (-qx * wp - qy * wq - qz * wr),
                    0.5 * (qw * wp + qy * wr - qz * wq),
                    0.5 * (qw * wq + qz * wp - qx * wr),
                    0.5 * (qw * wr + qx * wq - qy * wp),
                    (mx - cr0 * wp - kzy * wq * wr) * iixx,
                    (my - cr1 * wq - kxz * wr * wp) * iiyy,
                    (mz - cr2 * wr - kyx * wp * wq) * iizz,
                    fx, fy, fz)

        self._rhs = rhs
        self._g = g

    # ------------------------------------------------------------------ Plant interface


    def nominal_effectiveness(self) -> np.ndarray:
        """(4 x n) B: [Mx; My; Mz; T] per unit rotor effort u_i = k_T,i w_i^2 (N), from the
        true geometry and parameters, no faults: columns [-y eta, x eta, s k_Q / k_T, eta]."""
        p = self.true_params
        eta = p.thrust_efficiency
        return np.vstack((-p.rotor_pos_frd_m[:, 1] * eta, p.rotor_pos_frd_m[:, 0] * eta,
                          p.spin * p.kq_nm_s2_rad2 / p.kt_n_s2_rad2, eta.copy()))

    @property
    def time_us(self) -> int:
        return self._t_us

    def step(self, command: ActuatorCommand, t_us: int) -> SensorFrame:
        """Integrate from the current time to ``t_us`` holding ``command`` (duty per rotor,
        NaN = stopped); return the sensor samples (IMU always; others when due)."""
        dt_us = int(t_us) - self._t_us
        if dt_us <= 0:
            raise ValueError(f"step to t_us={t_us} does not advance the plant time {self._t_us}")
        dt = dt_us * 1e-6
        nsub = max(1, math.ceil(dt * self.world.physics_rate_hz - 1e-6))
        h = dt / nsub
        t0 = self._t_us * 1e-6
        self._apply_command(command.command)
        v0x, v0y, v0z = self._vel
        acc = [0.0] * 6
        for k in range(nsub):
            self._substep(h, t0 + k * h, acc)
        self._t_us = int(t_us)
        inv = 1.0 / dt
        vx, vy, vz = self._vel
        self._accel_ned = ((vx - v0x) * inv, (vy - v0y) * inv, (vz - v0z) * inv)
        return self._sense(int(t_us), dt, acc, inv)

    # ------------------------------------------------------------------ internals

    def _apply_command(self, cmd: np.ndarray) -> None:
        """Duty per rotor after ESC limits and faults; per-rotor drive and damping terms."""
        vals = cmd.tolist() if isinstance(cmd, np.ndarray) else list(cmd)
        n = self.n_rotors
        if len(vals) != n:
            raise ValueError(f"expected {n} actuator commands, got {len(vals)}")
        self._last_cmd = vals
        p = self.true_params
        dmax = p.duty_max
        volts = self._volts
        t_s = self._t_us * 1e-6
        faults = self._faults
        i_lim, res, ke = self._esc_current_limit_a, self._res, self._ke
        inv_v = 1.0 / self._volts if self._volts > 1e-3 else 1e9
        duty = []
        conn = []
        rows = []
        s1 = s2 = 0.0
        for i, (d, a_dr, b_el, b_fr, c_dr, g, w) in enumerate(zip(
                vals, self._a_drive, self._b_elec, self._b_fric, self._c_drag, self._g_rows, self._w)):
            c = d == d                       # NaN -> stopped (ESC disarmed, motor open)
            e = 1.0
            if faults:
                f = faults.get(i)
                if f is not None:
                    kind = f.kind
                    if kind == ActuatorFaultKind.STUCK:
                        d, c = f.value, True
                    elif kind == ActuatorFaultKind.OFF:
                        c = False
                    elif kind == ActuatorFaultKind.EFFECTIVENESS:
                        e = f.value
                    elif kind == ActuatorFaultKind.INTERMITTENT:
                        if ((t_s - f.phase_start_s) % f.period_s) < f.duty_cycle * f.period_s - 1e-9:
                            c = False
            if c:
                d = 0.0 if d < 0.0 else (dmax if d > dmax else d)
                if e != 1.0:
                    # degraded ESC/motor: the duty holding w_f = sqrt(e) w_h(d, V) at steady
                    # state, so the steady thrust and drag torque are e times the healthy ones
                    w_f = math.sqrt(e) * p.steady_speed(i, d, volts) if volts > 1e-3 else 0.0
                    d = p.steady_duty(i, w_f, volts) if volts > 1e-3 else 0.0
                # ESC current limit: the ESC lowers the effective duty so the phase current
                # (d V - K_E w) / R stays below i_max (voltage of the last substep)
                d_lim = (i_lim * res + ke * w) * inv_v
                if d > d_lim:
                    d = d_lim
                rows.append((a_dr * d, b_el + b_fr, c_dr, d) + g)
            else:
                d = 0.0
                rows.append((0.0, b_fr, c_dr, 0.0) + g)
            duty.append(d)
            conn.append(c)
            s1 += d * w
            s2 += d * d
        self._duty = duty
        self._conn = conn
        self._rows = rows
        if faults:
            self._eff_true = self._thrust_effectiveness()
        self._s1 = s1
        self._s2 = s2
        # battery: V = v0 - r0 I over this tick (affine in the present current; the OCV moves
        # by ~1e-6 V within a tick)
        self._v0, self._r0 = self.battery.affine()

    def _substep(self, h: float, t: float, acc: list[float]) -> None:
        """One RK4 substep of length h starting at time t; adds h * (specific force, rate)
        averages to ``acc``."""
        # -- battery voltage (affine in the current, solved exactly at the substep start)
        w = self._w
        ke, res = self._ke, self._res
        s1 = self._s1
        v0, r0 = self._v0, self._r0
        iav = self._i_avionics
        s2 = self._s2
        volts = (v0 + r0 * (ke * s1 / res - iav)) / (1.0 + r0 * s2 / res)
        if volts < 0.0:
            volts = 0.0
        i_batt = (volts * s2 - ke * s1) / res + iav
        self._volts = volts
        self._i_batt = i_batt
        self.battery.step(i_batt, h)

        # -- motors: RK4 stages and the rotor force/torque sums at each stage
        h2 = 0.5 * h
        h6 = h / 6.0
        t1 = x1 = y1 = z1 = 0.0
        t2 = x2 = y2 = z2 = 0.0
        t3 = x3 = y3 = z3 = 0.0
        t4 = x4 = y4 = z4 = 0.0
        wn = []
        s1n = 0.0
        for wi, (dr, b, c, du, gt, gx, gy, gz) in zip(w, self._rows):
            a = dr * volts
            k1 = a - (b + c * wi) * wi
            wb = wi + h2 * k1
            k2 = a - (b + c * wb) * wb
            wc = wi + h2 * k2
            k3 = a - (b + c * wc) * wc
            wd = wi + h * k3
            k4 = a - (b + c * wd) * wd
            w_new = wi + h6 * (k1 + 2.0 * (k2 + k3) + k4)
            if w_new < 0.0:
                w_new = 0.0
            wn.append(w_new)
            s1n += du * w_new
            s = wi * wi
            t1 += gt * s; x1 += gx * s; y1 += gy * s; z1 += gz * s
            s = wb * wb
            t2 += gt * s; x2 += gx * s; y2 += gy * s; z2 += gz * s
            s = wc * wc
            t3 += gt * s; x3 += gx * s; y3 += gy * s; z3 += gz * s
            s = wd * wd
            t4 += gt * s; x4 += gx * s; y4 += gy * s; z4 += gz * s
        self._w = wn
        self._s1 = s1n

        ax, ay, az = self.wind.velocity_ned(t + h2)
        if self._on_ground:
            if self._ground_substep(h, t1, ax, ay, az, acc):
                return           # still on the ground
        self._free_substep(h, (t1, x1, y1, z1), (t2, x2, y2, z2), (t3, x3, y3, z3),
                           (t4, x4, y4, z4), ax, ay, az, acc)

    def _free_substep(self, h, f1, f2, f3, f4, ax, ay, az, acc) -> None:
        rhs = self._rhs
        h2 = 0.5 * h
        h6 = h / 6.0
        px, py, pz = self._pos
        vx, vy, vz = self._vel
        qw, qx, qy, qz = self._q
        wp, wq, wr = self._rate
        k1 = rhs(vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, f1[0], f1[1], f1[2], f1[3], ax, ay, az)
        vx2, vy2, vz2 = vx + h2 * k1[0], vy + h2 * k1[1], vz + h2 * k1[2]
        wp2, wq2, wr2 = wp + h2 * k1[7], wq + h2 * k1[8], wr + h2 * k1[9]
        k2 = rhs(vx2, vy2, vz2, qw + h2 * k1[3], qx + h2 * k1[4], qy + h2 * k1[5], qz + h2 * k1[6],
                 wp2, wq2, wr2, f2[0], f2[1], f2[2], f2[3], ax, ay, az)
        vx3, vy3, vz3 = vx + h2 * k2[0], vy + h2 * k2[1], vz + h2 * k2[2]
        wp3, wq3, wr3 = wp + h2 * k2[7], wq + h2 * k2[8], wr + h2 * k2[9]
        k3 = rhs(vx3, vy3, vz3, qw + h2 * k2[3], qx + h2 * k2[4], qy + h2 * k2[5], qz + h2 * k2[6],
                 wp3, wq3, wr3, f3[0], f3[1], f3[2], f3[3], ax, ay, az)
        vx4, vy4, vz4 = vx + h * k3[0], vy + h * k3[1], vz + h * k3[2]
        wp4, wq4, wr4 = wp + h * k3[7], wq + h * k3[8], wr + h * k3[9]
        k4 = rhs(vx4, vy4, vz4, qw + h * k3[3], qx + h * k3[4], qy + h * k3[5], qz + h * k3[6],
                 wp4, wq4, wr4, f4[0], f4[1], f4[2], f4[3], ax, ay, az)
        # position from the stage velocities (p' = v)
        npx = px + h6 * (vx + 2.0 * (vx2 + vx3) + vx4)
        npy = py + h6 * (vy + 2.0 * (vy2 + vy3) + vy4)
        npz = pz + h6 * (vz + 2.0 * (vz2 + vz3) + vz4)
        nvx = vx + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        nvy = vy + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        nvz = vz + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        nqw = qw + h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
        nqx = qx + h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
        nqy = qy + h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
        nqz = qz + h6 * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6])
        inrm = 1.0 / math.sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
        # IMU: RK4-weighted averages over the substep (specific force in FRD, body rate)
        acc[0] += h6 * (k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10])
        acc[1] += h6 * (k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11])
        acc[2] += h6 * (k1[12] + 2.0 * (k2[12] + k3[12]) + k4[12])
        acc[3] += h6 * (wp + 2.0 * (wp2 + wp3) + wp4)
        acc[4] += h6 * (wq + 2.0 * (wq2 + wq3) + wq4)
        acc[5] += h6 * (wr + 2.0 * (wr2 + wr3) + wr4)
        self._rate = [wp + h6 * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
                      wq + h6 * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8]),
                      wr + h6 * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9])]
        if npz >= 0.0:
            # touchdown: vertical speed interpolated at the crossing of z = 0
            f = (-pz / (npz - pz)) if npz > pz else 1.0
            vtd = vz + f * (nvz - vz)
            if vtd > 0.0:
                self._touchdown_speed = vtd
            # the ground's impulse stops the vertical motion: the IMU feels it as specific force
            # (acc holds the time integral of specific force, so add the velocity change in FRD)
            qw_, qx_, qy_, qz_ = nqw * inrm, nqx * inrm, nqy * inrm, nqz * inrm
            dvz = -nvz
            acc[0] += dvz * 2.0 * (qx_ * qz_ - qw_ * qy_)
            acc[1] += dvz * 2.0 * (qy_ * qz_ + qw_ * qx_)
            acc[2] += dvz * (1.0 - 2.0 * (qx_ * qx_ + qy_ * qy_))
            self._land(npx, npy, nvx, nvy, qw_, qx_, qy_, qz_)
            return
        self._pos = [npx, npy, npz]
        self._vel = [nvx, nvy, nvz]
        self._q = [nqw * inrm, nqx * inrm, nqy * inrm, nqz * inrm]

    def _land(self, px: float, py: float, vx: float, vy: float,
              qw: float, qx: float, qy: float, qz: float) -> None:
        """Come to rest on the ground: z = 0, vz = 0, level with the current (ZYX) heading."""
        yaw = quat_to_euler(qw, qx, qy, qz)[2]
        self._pos = [px, py, 0.0]
        self._vel = [vx, vy, 0.0]
        self._q = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        self._rate = [0.0, 0.0, 0.0]
        self._on_ground = True

    def _ground_substep(self, h: float, thrust: float, ax: float, ay: float, az: float,
                        acc: list[float]) -> bool:
        """Resting/sliding on the ground (level). Returns False if the vehicle lifts off."""
        vx, vy, _ = self._vel
        qw, qx, qy, qz = self._q
        d = self._rhs(vx, vy, 0.0, qw, qx, qy, qz, 0.0, 0.0, 0.0, thrust, 0.0, 0.0, 0.0, ax, ay, az)
        a_down = d[2]                  # vertical acceleration if the ground were not there
        if a_down < 0.0:
            self._on_ground = False
            return False
        # normal force per unit mass = a_down; Coulomb friction with sticking
        fmax = GROUND_FRICTION_MU * a_down
        ahx, ahy = d[0], d[1]
        sp = math.hypot(vx, vy)
        if sp < 1e-9:
            if math.hypot(ahx, ahy) <= fmax:
                nvx = nvy = 0.0
            else:
                a = math.hypot(ahx, ahy)
                s = (a - fmax) / a
                nvx, nvy = vx + h * ahx * s, vy + h * ahy * s
        else:
            nvx = vx + h * (ahx - fmax * vx / sp)
            nvy = vy + h * (ahy - fmax * vy / sp)
            if nvx * vx + nvy * vy <= 0.0:        # friction stopped it within the substep
                nvx = nvy = 0.0
        px, py, _ = self._pos
        self._pos = [px + 0.5 * h * (vx + nvx), py + 0.5 * h * (vy + nvy), 0.0]
        self._vel = [nvx, nvy, 0.0]
        # specific force = kinematic accel - gravity, in body (level: rotate by yaw only)
        kx, ky = (nvx - vx) / h, (nvy - vy) / h
        c = 1.0 - 2.0 * qz * qz
        s = 2.0 * qw * qz
        acc[0] += h * (c * kx + s * ky)
        acc[1] += h * (-s * kx + c * ky)
        acc[2] += h * -self._g
        return True

    def motor_currents_a(self) -> list[float]:
        """Battery-side current per ESC, d_i i_i (A), at the last substep's voltage."""
        v, ke, res = self._volts, self._ke, self._res
        return [(d * (v * d - ke * w) / res) if c else 0.0
                for d, w, c in zip(self._duty, self._w, self._conn)]

    def _sense(self, t_us: int, dt: float, acc: list[float], inv: float) -> SensorFrame:
        imu = self.imu.sample(t_us, dt, (acc[3] * inv, acc[4] * inv, acc[5] * inv),
                              (acc[0] * inv, acc[1] * inv, acc[2] * inv))
        t_s = t_us * 1e-6
        pos = self._pos
        self.gps.record(t_s, pos, self._vel)
        baro = self.baro.poll(t_us, self.world.home_alt_amsl_m - pos[2])
        gps = self.gps.poll(t_us)
        mag = self.mag.poll(t_us, self._q)
        bat = self.battery
        i_batt = self._i_batt
        battery = self.power.poll(t_us, self._volts, i_batt,
                                  (lambda: bat.cell_voltages(i_batt)) if self.power.cell_taps else None)
        esc = None
        if self.esc is not None:
            esc = self.esc.sample(t_us, self._w, self.motor_currents_a())
            if self._esc_off:
                esc = None                 # sampled (noise stream unchanged) but not reported
        return SensorFrame(timestamp_us=t_us, imu=imu, baro=baro, gps=gps, mag=mag,
                           battery=battery, esc=esc)

    def truth(self) -> PlantTruth:
        """The true state now (see :class:`vehicles.base.PlantTruth`)."""
        w = np.array(self._w)
        q = np.array(self._q)
        t_s = self._t_us * 1e-6
        return PlantTruth(
            time_s=t_s,
            pos_ned_m=np.array(self._pos),
            vel_ned_m_s=np.array(self._vel),
            q_frd_to_ned=q,
            rate_frd_rad_s=np.array(self._rate),
            accel_ned_m_s2=np.array(self._accel_ned),
            euler_rad=np.array(quat_to_euler(*self._q)),
            actuator_output=w,
            actuator_thrust_n=self._thrust_coef * w * w,
            battery_voltage_v=self._volts,
            battery_current_a=self._i_batt,
            battery_soc=self.battery.soc,
            wind_ned_m_s=np.array(self.wind.velocity_ned(t_s)),
            on_ground=self._on_ground,
            touchdown_speed_m_s=self._touchdown_speed,
            thrust_effectiveness=self._eff_true.copy(),
            sensor_faults=self.sensor_fault_names(),
            battery_v_d_v=self.battery.v_d,
            battery_ocv_v=self.battery.open_circuit_voltage(),
            battery_soh=self.battery.soh,
            battery_cell_v=self.battery.cell_voltages(self._i_batt),
            battery_capacity_ah=self.battery.capacity_ah,
        )


__all__ = ["MultirotorPlant", "MultirotorParams", "draw_params", "ke_from_kv", "quat_to_euler",
           "max_thrust_to_weight", "nominal_hover_duty", "GROUND_FRICTION_MU"]
