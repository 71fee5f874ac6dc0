"""Fault injection of the multirotor plant (the world breaks; the stack only sees the sensors).

Actuator faults (:class:`vehicles.base.ActuatorFault`):

* ``EFFECTIVENESS`` (value e in [0, 1]): B_f = B diag(e) as in the FTC literature (Nabil,
  Sobaih & Abou Zalam, "Active Fault Tolerant Control of Unmanned Underwater Vehicles",
  2013: B_f = B (I - Gamma)): at a given duty the rotor's *steady* thrust and drag torque are e
  times the healthy ones. Modelled as a degraded ESC/motor that reaches only sqrt(e) of the speed
  the command would give: once per tick the ESC applies the duty that holds, at steady state,
  ``w_f = sqrt(e) w_h(d, V)`` (``w_h`` = steady speed of the healthy motor at duty d and voltage
  V, from the motor equations below), so ``T_f = k_T w_f^2 = e T_h``. The rotor turns slower and
  draws less current: ESC telemetry shows it. e = 0 leaves the rotor connected at zero duty.
* ``STUCK`` (value = duty; NaN = the duty commanded at injection): the ESC holds that duty
  whatever is commanded.
* ``OFF``: the motor is disconnected (no current, no torque); the rotor spins down by its drag.
* ``INTERMITTENT``: OFF during the first ``duty_cycle * period_s`` of every ``period_s`` (phase
  from the injection), healthy otherwise; evaluated per tick.
* ``PROP_DAMAGE`` (value p): the thrust and the drag (yaw) torque the rotor puts on the body are
  scaled by p, while the motor, its ESC and its load are modelled as before: the rotor keeps the
  commanded speed and current (as behind a speed-governed ESC; the small load change of a real
  damaged blade is neglected), so ESC telemetry cannot see the fault, only the motion can.

``truth().thrust_effectiveness`` is the injected truth per rotor (1, e, p, 0; INTERMITTENT 0/1
by phase; NaN for STUCK).

Sensor faults (gyro, accel, gps, baro, mag: :class:`vehicles.sensors.SensorFault`), ESC
telemetry off, battery faults (weak_cell, capacity_loss) and power-module faults (offset, gain)
come as :class:`vehicles.faults.FaultSpec` through :meth:`MultirotorFaults.apply_fault`.
"""

from __future__ import annotations

import math

import numpy as np

from vehicles.base import ActuatorFault, ActuatorFaultKind
from vehicles.faults import FaultKind, FaultSpec, FaultTarget
from vehicles.sensors import SensorFault


class MultirotorFaults:
    """The fault half of :class:`vehicles.multirotor.MultirotorPlant` (a mixin over its state:
    ``_faults``, ``_last_cmd``, ``_t_us``, the sensors, the battery)."""

    def set_actuator_fault(self, fault: ActuatorFault | None, index: int | None = None) -> None:
        """Inject ``fault`` on ``fault.index`` (replacing any there); ``None`` + ``index``
        clears that actuator's fault. A STUCK value of NaN freezes the duty commanded at the
        last step; an INTERMITTENT phase_start_s of NaN starts the phase now."""
        if fault is None:
            if index is None:
                raise ValueError("set_actuator_fault(None, index): index required")
            self._check_index(index)
            self._faults.pop(int(index), None)
        else:
            self._check_index(fault.index)
            i = int(fault.index)
            kind = ActuatorFaultKind(fault.kind)
            v = float(fault.value)
            period, dc, phase = float(fault.period_s), float(fault.duty_cycle), float(fault.phase_start_s)
            if kind in (ActuatorFaultKind.EFFECTIVENESS, ActuatorFaultKind.PROP_DAMAGE) and not 0.0 <= v <= 1.0:
                raise ValueError(f"{kind.value} fault value must be in [0, 1], got {v}")
            if kind == ActuatorFaultKind.STUCK:
                if math.isnan(v):
                    last = self._last_cmd[i]
                    v = last if last == last else 0.0
                if not math.isfinite(v):
                    raise ValueError(f"stuck fault value must be a finite duty, got {v}")
            if kind == ActuatorFaultKind.INTERMITTENT:
                if not (math.isfinite(period) and period > 0.0 and 0.0 < dc < 1.0):
                    raise ValueError(f"intermittent fault: period_s > 0 and 0 < duty_cycle < 1, "
                                     f"got {period}, {dc}")
                if math.isnan(phase):
                    phase = self._t_us * 1e-6
            self._faults[i] = ActuatorFault(i, kind, v, period, dc, phase)
        self._rebuild_rotor_tables()
        self._eff_true = self._thrust_effectiveness()

    def _thrust_effectiveness(self) -> np.ndarray:
        """Injected truth per rotor: 1 healthy, e, p, 0 off, INTERMITTENT 0/1 by its phase at
        the start of the present tick, NaN stuck."""
        eff = np.ones(self.n_rotors)
        for i, f in self._faults.items():
            k = f.kind
            if k in (ActuatorFaultKind.EFFECTIVENESS, ActuatorFaultKind.PROP_DAMAGE):
                eff[i] = f.value
            elif k == ActuatorFaultKind.OFF:
                eff[i] = 0.0
            elif k == ActuatorFaultKind.STUCK:
                eff[i] = np.nan
            elif k == ActuatorFaultKind.INTERMITTENT:
                t_s = self._t_us * 1e-6
                on = ((t_s - f.phase_start_s) % f.period_s) >= f.duty_cycle * f.period_s - 1e-9
                eff[i] = 1.0 if on else 0.0
        return eff

    def apply_fault(self, spec: FaultSpec) -> None:
        """Apply ``spec`` now (its timing is the caller's: ``SitlVehicle.inject``). Motor
        instance 0 = every motor; a sensor fault replaces the sensor's previous one."""
        t = spec.target
        if t == FaultTarget.MOTOR:
            for i in self._motor_indices(spec.instance):
                self.set_actuator_fault(ActuatorFault(i, ActuatorFaultKind(spec.kind.value),
                                                      float(spec.value), float(spec.period_s),
                                                      float(spec.duty_cycle)))
        elif t == FaultTarget.ESC_TELEMETRY:
            self._esc_off = True
        elif t == FaultTarget.BATTERY:
            if spec.kind == FaultKind.WEAK_CELL:
                self.battery.set_weak_cell(int(spec.instance), float(spec.value))
            else:
                self.battery.capacity_loss(float(spec.value))
        else:
            sf = SensorFault(spec.kind, self._t_us * 1e-6, float(spec.value),
                             tuple(float(v) for v in spec.vector))
            if t == FaultTarget.BATTERY_SENSOR:
                self.power.set_fault(sf)
                return
            if t in (FaultTarget.GYRO, FaultTarget.ACCEL):
                self.imu.set_fault(t.value, sf)
            else:
                getattr(self, t.value).set_fault(sf)

    def clear_fault(self, target: FaultTarget | str, instance: int = 0) -> None:
        """Clear the fault of ``target`` (motor ``instance``, 0 = every motor)."""
        t = FaultTarget(target)
        if t == FaultTarget.MOTOR:
            for i in self._motor_indices(instance):
                self.set_actuator_fault(None, i)
        elif t == FaultTarget.ESC_TELEMETRY:
            self._esc_off = False
        elif t == FaultTarget.BATTERY:
            cells = list(self.battery.weak_cells) if instance == 0 else [int(instance)]
            for c in cells:
                if c in self.battery.weak_cells:
                    self.battery.set_weak_cell(c, None)
            if instance in (0, 1):
                self.battery.capacity_loss(None)
        elif t == FaultTarget.BATTERY_SENSOR:
            self.power.set_fault(None)
        elif t in (FaultTarget.GYRO, FaultTarget.ACCEL):
            self.imu.set_fault(t.value, None)
        else:
            getattr(self, t.value).set_fault(None)

    def _motor_indices(self, instance: int) -> list[int]:
        if not 0 <= int(instance) <= self.n_rotors:
            raise ValueError(f"no motor {instance} (1..{self.n_rotors}, 0 = all)")
        return list(range(self.n_rotors)) if int(instance) == 0 else [int(instance) - 1]

    def sensor_fault_names(self) -> tuple[str, ...]:
        """Names of the sensors with an active fault (injected truth), in FaultTarget order."""
        active = {"gyro": self.imu.gyro_fault, "accel": self.imu.accel_fault,
                  "gps": self.gps.fault, "baro": self.baro.fault, "mag": self.mag.fault}
        names = tuple(k for k, f in active.items() if f is not None)
        return (names + (("esc_telemetry",) if self._esc_off else ())
                + (("battery",) if self.battery.has_fault else ())
                + (("battery_sensor",) if self.power.fault is not None else ()))

    def _check_index(self, index: int) -> None:
        if not 0 <= int(index) < self.n_rotors:
            raise ValueError(f"actuator index {index} out of range 0..{self.n_rotors - 1}")

    @property
    def faults(self) -> dict[int, ActuatorFault]:
        """Active faults by actuator index (a copy)."""
        return dict(self._faults)

    def inject_actuator_fault(self, fault: ActuatorFault) -> None:
        """The :class:`vehicles.base.Plant` interface: :meth:`set_actuator_fault` (every kind)."""
        self.set_actuator_fault(fault)

    def clear_actuator_fault(self, index: int | None = None) -> None:
        """Repair rotor ``index`` (None = every rotor)."""
        for i in (range(self.n_rotors) if index is None else [int(index)]):
            self.set_actuator_fault(None, i)


__all__ = ["MultirotorFaults"]
