"""Rotor thrust setpoints (N) -> ESC duty, using the measured battery voltage.

Steady-state BLDC + propeller (the motor draw model of Theilliol, Zhang, Chamseddine et al.,
"Fault-Tolerant Control Methods Design: Applications to UAVs Testbed", with J_m w' = 0 and no
static friction), for the airframe's nominal motor (:class:`ftcstack.config.MotorConfig`):

    w    = sqrt(T / k_T)                        rotor speed for thrust T
    i    = (k_Q w^2 + D_f w) / K_E              current that balances drag + viscous friction
    duty = (K_E w + R i) / V                    winding voltage over the measured pack voltage
    K_E  = 60 / (2 pi KV)                       back-EMF (= torque) constant, V s/rad

so duty V = a w^2 + b w with a = R k_Q / K_E and b = K_E + R D_f / K_E. The thrust at a given
duty d is T = k_T w^2 with the positive root w = (-b + sqrt(b^2 + 4 a d V)) / (2 a). The
allocator's bounds are the thrusts at ``duty_idle`` and ``duty_max`` at the measured voltage, so
a sagging pack shrinks the attainable set (and the allocator knows it).

The effort is the isolated rotor's thrust k_T w^2; a rotor's ``thrust_efficiency`` (coaxial
wake) is in the effectiveness matrix B, not here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np

from ftcstack.config import AirframeConfig, MotorConfig
from ftcstack.params import ParamStage
from ftcstack.topics import ActuatorCommand, ActuatorSetpoint


class MultirotorMotorOutput:
    """Thrust (N) <-> duty for ``n_rotors`` identical motors. Pure arithmetic, vectorised.

    ``nominal_voltage_v`` is used until a valid (finite, > 0) voltage has been measured; later
    an invalid reading keeps the last valid one.
    """

    def __init__(self, motor: MotorConfig, n_rotors: int, nominal_voltage_v: float) -> None:
        if n_rotors < 1:
            raise ValueError("n_rotors must be >= 1")
        if not (math.isfinite(nominal_voltage_v) and nominal_voltage_v > 0.0):
            raise ValueError("nominal_voltage_v must be finite and > 0")
        self.n = int(n_rotors)
        self.kt = motor.kt_n_s2_rad2
        self.kq = motor.kq_nm_s2_rad2
        self.ke = 60.0 / (2.0 * math.pi * motor.kv_rpm_per_v)
        self.r = motor.resistance_ohm
        self.df = motor.friction_nm_s_rad
        self.duty_idle = motor.duty_idle
        self.duty_max = motor.duty_max
        if self.duty_idle >= self.duty_max:
            raise ValueError("duty_idle must be below duty_max")
        self._a = self.r * self.kq / self.ke            # V s^2/rad^2
        self._b = self.ke + self.r * self.df / self.ke   # V s/rad
        self._voltage = float(nominal_voltage_v)

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig) -> MultirotorMotorOutput:
        """Nominal motor of the airframe; nominal voltage = cells x mean of full and empty."""
        bat = airframe.battery
        v_nom = bat.cells * 0.5 * (bat.cell_v_full + bat.cell_v_empty)
        return cls(airframe.motor, len(airframe.rotors), v_nom)

    def _volts(self, voltage_v: float | None) -> float:
        if voltage_v is not None and math.isfinite(voltage_v) and voltage_v > 0.0:
            self._voltage = float(voltage_v)
        return self._voltage

    @property
    def voltage_v(self) -> float:
        """The voltage in use (last valid measurement)."""
        return self._voltage

    def thrust_at_duty(self, duty: float | np.ndarray, voltage_v: float) -> float | np.ndarray:
        """Steady-state thrust (N) at ``duty`` (clipped to [0, 1]) and pack voltage ``voltage_v``.

        w = 2 d V / (b + sqrt(b^2 + 4 a d V)), the positive root of a w^2 + b w = d V written
        without cancellation."""
        a, b = self._a, self._b
        if isinstance(duty, np.ndarray):
            dv = np.clip(duty, 0.0, 1.0) * voltage_v
            w = 2.0 * dv / (b + np.sqrt(b * b + 4.0 * a * dv))
            return self.kt * w * w
        dv = min(max(float(duty), 0.0), 1.0) * voltage_v
        w = 2.0 * dv / (b + math.sqrt(b * b + 4.0 * a * dv))
        return self.kt * w * w

    def thrust_bounds(self, voltage_v: float | None) -> tuple[np.ndarray, np.ndarray]:
        """(u_min, u_max) per rotor (N): thrust at ``duty_idle`` and ``duty_max`` at the measured
        voltage (the last valid one if ``voltage_v`` is None or invalid). New arrays."""
        v = self._volts(voltage_v)
        lo = self.thrust_at_duty(self.duty_idle, v)
        hi = self.thrust_at_duty(self.duty_max, v)
        return np.full(self.n, lo), np.full(self.n, hi)

    def duty(self, thrust_n: np.ndarray, voltage_v: float | None) -> np.ndarray:
        """ESC duty in [duty_idle, duty_max] giving ``thrust_n`` (N, per rotor) at the voltage.

        A thrust <= 0 or NaN gives ``duty_idle``. (A loop over Python floats: 1.4 us for 8 rotors
        against 4 us for the same arithmetic on 8-element numpy arrays.)"""
        inv_v = 1.0 / self._volts(voltage_v)
        inv_kt, a, b = 1.0 / self.kt, self._a, self._b
        lo, hi = self.duty_idle, self.duty_max
        sqrt = math.sqrt
        out = []
        for t in thrust_n.tolist():
            w = sqrt(t * inv_kt) if t > 0.0 else 0.0
            d = (a * w + b) * w * inv_v
            out.append(lo if d < lo else (hi if d > hi else d))
        return np.array(out)

    def current_a(self, thrust_n: np.ndarray) -> np.ndarray:
        """Steady-state winding current (A) per rotor at ``thrust_n`` (for power estimates)."""
        w = np.sqrt(np.maximum(thrust_n, 0.0) / self.kt)
        return (self.kq * w * w + self.df * w) / self.ke

    def command(self, now_us: int, setpoint: ActuatorSetpoint, voltage_v: float | None,
                armed: bool = True) -> ActuatorCommand:
        """The :class:`ActuatorCommand` for the plant: duties, or NaN (stopped) when disarmed."""
        if not armed:
            return ActuatorCommand(now_us, np.full(self.n, np.nan))
        return ActuatorCommand(now_us, self.duty(setpoint.effort, voltage_v))


@dataclass(frozen=True, slots=True)
class MotorOutputSettings:
    """What :meth:`MotorOutputStage.configure` derives from the parameters."""

    spoolup_time_s: float            # COM_SPOOLUP_TIME


class MotorOutputStage(ParamStage):
    """The output task: the allocated rotor thrusts -> ESC duty (:class:`MultirotorMotorOutput`
    ``model``); disarmed: stopped (NaN); armed without a setpoint: idle, ramped from stopped
    over ``COM_SPOOLUP_TIME`` after arming, ``d = d_idle min(1, (t - t_arm) / t_spool)``."""

    PARAMS: ClassVar[tuple[str, ...]] = ("COM_SPOOLUP_TIME",)

    def __init__(self, model: MultirotorMotorOutput, params: Mapping[str, float]) -> None:
        self.model = model
        self.n = model.n
        self.configure(params)

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig,
                      params: Mapping[str, float]) -> "MotorOutputStage":
        return cls(MultirotorMotorOutput.from_airframe(airframe), params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = MotorOutputSettings(params["COM_SPOOLUP_TIME"])

    def thrust_bounds(self, voltage_v: float | None) -> tuple[np.ndarray, np.ndarray]:
        """The allocator's per-rotor thrust bounds (N) at the measured voltage."""
        return self.model.thrust_bounds(voltage_v)

    def step(self, now_us: int, setpoint: ActuatorSetpoint | None, voltage_v: float | None,
             armed: bool, spooling_up: bool, arm_time_us: int) -> ActuatorCommand:
        """The ActuatorCommand of this tick (``spooling_up``: within the spool-up time after
        arming at ``arm_time_us``)."""
        if not armed:
            duty = np.full(self.n, np.nan)
        elif setpoint is None:
            idle = self.model.duty_idle
            if spooling_up:   # ramp from stopped to idle
                spool = self.settings.spoolup_time_s
                idle *= min(1.0, (now_us - arm_time_us) * 1e-6 / spool) if spool > 0 else 1.0
            duty = np.full(self.n, idle)
        else:
            duty = self.model.duty(setpoint.effort, voltage_v)
        return ActuatorCommand(now_us, duty)
