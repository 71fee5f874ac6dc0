"""The multirotor plant's true parameters: the nominal airframe with a seeded perturbation, the
BLDC motor's steady state, and the world's own Euler conversion.

BLDC motor + ESC at steady state (average-voltage model, duty d, terminal voltage V)::

    k_Q w^2 + (K_E^2 / R + D_f) w - K_E V d / R = 0,     K_E = 60 / (2 pi KV)

:func:`quat_to_euler` is the world's own copy of the ZYX Euler conversion: the world keeps its
own frame helpers (quaternions here and in vehicles/rlv.py, the ISA atmosphere in
vehicles/sensors.py) so it shares no code with the stack beyond the contract (the wall between
world and stack; the stack's helpers are ftcstack/frames.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftcstack.config import AirframeConfig
from vehicles.base import WorldConfig


def ke_from_kv(kv_rpm_per_v: float) -> float:
    """Back-EMF / torque constant K_E = 60 / (2 pi KV), V s/rad = N m/A."""
    return 60.0 / (2.0 * math.pi * kv_rpm_per_v)


@dataclass(frozen=True)
class MultirotorParams:
    """The plant's true parameters (nominal airframe + seeded perturbation). Arrays per rotor."""

    mass_kg: float
    inertia_kg_m2: np.ndarray          # (3,) Ixx, Iyy, Izz
    rotor_pos_frd_m: np.ndarray        # (n, 3)
    spin: np.ndarray                   # (n,) +1 CCW from above, -1 CW
    thrust_efficiency: np.ndarray      # (n,)
    kt_n_s2_rad2: np.ndarray           # (n,)
    kq_nm_s2_rad2: np.ndarray          # (n,)
    time_constant_s: np.ndarray        # (n,) speed time constant at hover
    rotor_inertia_kg_m2: np.ndarray    # (n,) J_i from time_constant_s
    ke_v_s_rad: float
    resistance_ohm: float
    friction_nm_s_rad: float
    duty_max: float
    hover_speed_rad_s: float           # equal-speed hover: sum eta k_T w^2 = m g
    drag_linear_n_s_m: np.ndarray      # (3,)
    drag_quadratic_n_s2_m2: np.ndarray # (3,)
    drag_rotational_nm_s_rad: np.ndarray  # (3,)
    gravity_m_s2: float

    @property
    def n_rotors(self) -> int:
        return len(self.kt_n_s2_rad2)

    def steady_speed(self, i: int, duty: float, volts: float) -> float:
        """Steady rotor speed at ``duty`` and terminal voltage ``volts``: root of
        k_Q w^2 + (K_E^2 / R + D_f) w - K_E V d / R = 0."""
        ke, r = self.ke_v_s_rad, self.resistance_ohm
        a = float(self.kq_nm_s2_rad2[i])
        b = ke * ke / r + self.friction_nm_s_rad
        c = -ke * volts * duty / r
        return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)

    def steady_duty(self, i: int, speed_rad_s: float, volts: float) -> float:
        """Duty holding ``speed_rad_s`` at ``volts``: V d = K_E w + R (k_Q w^2 + D_f w) / K_E."""
        ke, r = self.ke_v_s_rad, self.resistance_ohm
        w = speed_rad_s
        return (ke * w + r * (float(self.kq_nm_s2_rad2[i]) * w * w + self.friction_nm_s_rad * w) / ke) / volts


def draw_params(airframe: AirframeConfig, world: WorldConfig,
                rng: np.random.Generator | None) -> MultirotorParams:
    """True parameters: nominal * (1 + U(-b, b)) per airframe.perturbation (mass; inertia per
    axis; k_T and time constant per motor); ``rng=None`` gives the nominal airframe. Izz is
    capped at Ixx + Iyy (a physical body)."""
    pert = airframe.perturbation
    n = len(airframe.rotors)

    def u(b: float, size: int | None = None):
        if rng is None:
            return 1.0 if size is None else np.ones(size)
        return 1.0 + rng.uniform(-b, b, size)

    mass = airframe.mass_kg * float(u(pert.mass))
    inertia = np.asarray(airframe.inertia_kg_m2, dtype=float) * u(pert.inertia, 3)
    inertia[2] = min(inertia[2], inertia[0] + inertia[1])
    kt = airframe.motor.kt_n_s2_rad2 * u(pert.kt, n)
    tau = airframe.motor.time_constant_s * u(pert.motor_time_constant, n)
    kq = np.full(n, airframe.motor.kq_nm_s2_rad2)
    pos = np.array([r.position_frd_m for r in airframe.rotors], dtype=float)
    spin = np.array([1.0 if r.spin == "ccw" else -1.0 for r in airframe.rotors])
    eta = np.array([r.thrust_efficiency for r in airframe.rotors], dtype=float)
    ke = ke_from_kv(airframe.motor.kv_rpm_per_v)
    res = airframe.motor.resistance_ohm
    df = airframe.motor.friction_nm_s_rad
    g = world.gravity_m_s2
    w_hover = math.sqrt(mass * g / float(np.sum(eta * kt)))
    jm = tau * (ke * ke / res + 2.0 * kq * w_hover + df)
    d = airframe.drag
    return MultirotorParams(
        mass_kg=mass, inertia_kg_m2=inertia, rotor_pos_frd_m=pos, spin=spin,
        thrust_efficiency=eta, kt_n_s2_rad2=kt, kq_nm_s2_rad2=kq, time_constant_s=tau,
        rotor_inertia_kg_m2=jm, ke_v_s_rad=ke, resistance_ohm=res, friction_nm_s_rad=df,
        duty_max=airframe.motor.duty_max, hover_speed_rad_s=w_hover,
        drag_linear_n_s_m=np.array(d.linear_n_s_m, dtype=float),
        drag_quadratic_n_s2_m2=np.array(d.quadratic_n_s2_m2, dtype=float),
        drag_rotational_nm_s_rad=np.array(d.rotational_nm_s_rad, dtype=float),
        gravity_m_s2=g)


def max_thrust_to_weight(airframe: AirframeConfig, volts_per_cell: float = 3.7,
                         gravity_m_s2: float = 9.80665) -> float:
    """Nominal steady-state thrust at duty_max (BLDC model, terminal voltage
    ``cells * volts_per_cell``) over weight: sum eta_i k_T w_max^2 / (m g)."""
    p = draw_params(airframe, WorldConfig(gravity_m_s2=gravity_m_s2), None)
    v = airframe.battery.cells * volts_per_cell
    total = sum(float(p.thrust_efficiency[i] * p.kt_n_s2_rad2[i]) * p.steady_speed(i, p.duty_max, v) ** 2
                for i in range(p.n_rotors))
    return total / (p.mass_kg * gravity_m_s2)


def nominal_hover_duty(airframe: AirframeConfig, volts_per_cell: float = 3.7,
                       gravity_m_s2: float = 9.80665) -> float:
    """Duty of the nominal equal-speed hover at terminal voltage ``cells * volts_per_cell``."""
    p = draw_params(airframe, WorldConfig(gravity_m_s2=gravity_m_s2), None)
    return p.steady_duty(0, p.hover_speed_rad_s, airframe.battery.cells * volts_per_cell)


def quat_to_euler(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw), rad, of q FRD->NED."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


__all__ = ["MultirotorParams", "draw_params", "ke_from_kv", "max_thrust_to_weight",
           "nominal_hover_duty", "quat_to_euler"]
