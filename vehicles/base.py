"""The one plant interface every simulated vehicle implements.

A plant owns the world's truth. Per stack tick the SITL wiring calls::

    observation = plant.step(command, t_us)   # integrate physics over one tick, sample sensors

with the command and observation topics of the plant's family:

* the multirotor (:class:`vehicles.multirotor.MultirotorPlant`): ``command`` an
  :class:`ftcstack.topics.ActuatorCommand` (ESC duty per rotor), observation a
  :class:`ftcstack.topics.SensorFrame` (IMU, GPS, baro, mag, power module, ESC telemetry),
  truth a :class:`PlantTruth`;
* the papers' plants (vehicles/longitudinal.py, rlv.py, trms.py, uuv.py): ``command`` a
  :class:`ftcstack.topics.PlantCommand` (``u`` in the order and units the plant module
  documents), observation a :class:`ftcstack.topics.PlantSample` (``y``, ``u_measured``), truth
  a flat ``dict[str, float]`` (the plant's state by name).

``truth()`` is for the harness (logs, metrics, tests); it is never handed to the stack.

Faults are injected here (the world breaks): every plant takes an :class:`ActuatorFault` on one
of its ``actuators`` (:meth:`Plant.inject_actuator_fault` / :meth:`Plant.clear_actuator_fault`)
and a :class:`vehicles.faults.FaultSpec` on any target in its ``fault_targets``
(:meth:`Plant.apply_fault` / :meth:`Plant.clear_fault`, what the SITL fault schedule calls); the
stack only ever sees their consequences in the observations.

This module imports nothing of the stack but :mod:`ftcstack.topics`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Callable, ClassVar, Generic, TypeVar

import numpy as np

from ftcstack.topics import ActuatorCommand, ActuatorSpec, PlantCommand, PlantSample, SensorFrame
from vehicles.faults import FaultKind, FaultSpec, FaultTarget

#: the command a plant takes, the observation it returns, its truth
CommandT = TypeVar("CommandT", ActuatorCommand, PlantCommand)
ObservationT = TypeVar("ObservationT", SensorFrame, PlantSample)
TruthT = TypeVar("TruthT")


class ActuatorFaultKind(str, Enum):
    """Actuator fault models (the failure model of the adaptive robust FTC thesis: loss of
    effectiveness, lock-in-place, float/off)."""

    EFFECTIVENESS = "effectiveness"  #: steady output at a given command scaled by ``value`` in
                                     #: [0, 1]: B_f = B diag(e) (motor: thrust and torque x e)
    STUCK = "stuck"                  #: frozen at ``value`` in the actuator's command unit
                                     #: (multirotor: the ESC holds that duty; papers' plants:
                                     #: jammed at that position); NaN = where it is at injection
    OFF = "off"                      #: no output at all (motor stopped)
    PROP_DAMAGE = "prop_damage"      #: rotor spins as commanded but gives ``value`` of its thrust
    INTERMITTENT = "intermittent"    #: OFF for ``duty_cycle * period_s`` at the start of every
                                     #: ``period_s`` (phase from ``phase_start_s``), healthy else


@dataclass(frozen=True)
class ActuatorFault:
    """A fault on actuator ``index`` (0-based; motor number - 1). ``period_s``, ``duty_cycle``
    and ``phase_start_s`` (plant seconds; NaN = the time of injection) only matter for
    INTERMITTENT."""

    index: int
    kind: ActuatorFaultKind
    value: float = 0.0
    period_s: float = 1.0
    duty_cycle: float = 0.5
    phase_start_s: float = float("nan")


@dataclass(frozen=True)
class WindConfig:
    """Wind in NED: steady + a discrete 1-cos gust + optional Dryden-like turbulence."""

    steady_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_start_s: float = float("nan")      # NaN = no gust
    gust_duration_s: float = 2.0            # 1-cos gust length in time
    gust_peak_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence_std_m_s: float = 0.0         # 0 = off
    turbulence_length_m: float = 50.0       # Dryden length scale (low altitude)


@dataclass(frozen=True)
class BatteryWorld:
    """The installed pack's truth (defaults = the airframe's nominal pack, new).

    ``initial_soc``: None = ``airframe.battery.initial_soc``. ``soh``: true state of health of
    the pack (capacity C_T = C_0 soh); ``cycles``: its true cycle count (None = the airframe's
    ``battery.cycles``). True SoH = soh (1 - f N), resistances x (1 + g N_eq) with the equivalent
    cycle count N_eq = (1 - SoH) / f (f, g: the airframe's capacity_fade_per_cycle and
    resistance_growth_per_cycle; N_eq = N when f = 0), see :class:`vehicles.battery.LipoPack`."""

    initial_soc: float | None = None
    soh: float = 1.0
    cycles: int | None = None

    def __post_init__(self) -> None:
        s = self.initial_soc
        if s is not None and not (math.isfinite(s) and 0.0 <= s <= 1.0):
            raise ValueError(f"battery.initial_soc must be in [0, 1], got {s}")
        if not (math.isfinite(self.soh) and 0.05 <= self.soh <= 1.0):
            raise ValueError(f"battery.soh must be in [0.05, 1], got {self.soh}")
        if self.cycles is not None and not (isinstance(self.cycles, int) and self.cycles >= 0):
            raise ValueError(f"battery.cycles must be an integer >= 0, got {self.cycles!r}")


@dataclass(frozen=True)
class WorldConfig:
    """What is around the vehicle: home, gravity, air, wind, physics rate, seed."""

    home_lat_deg: float = 47.397742   # PX4 SITL default home (Zurich)
    home_lon_deg: float = 8.545594
    home_alt_amsl_m: float = 488.0
    gravity_m_s2: float = 9.80665
    air_density_kg_m3: float = 1.225
    physics_rate_hz: float = 500.0    # >= 500 Hz, an integer multiple of the IMU rate
    wind: WindConfig = field(default_factory=WindConfig)
    seed: int = 0
    exact_plant: bool = False         # True: the plant uses the nominal airframe, no perturbation
    battery: BatteryWorld = field(default_factory=BatteryWorld)   # the installed pack's truth


@dataclass(frozen=True)
class PlantTruth:
    """The plant's true state (never handed to the stack)."""

    time_s: float
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    q_frd_to_ned: np.ndarray
    rate_frd_rad_s: np.ndarray
    accel_ned_m_s2: np.ndarray
    euler_rad: np.ndarray
    actuator_output: np.ndarray     # rotor speed rad/s (multirotor) or deflection rad
    actuator_thrust_n: np.ndarray   # per rotor (multirotor), else empty
    battery_voltage_v: float
    battery_current_a: float
    battery_soc: float
    wind_ned_m_s: np.ndarray
    on_ground: bool
    touchdown_speed_m_s: float      # vertical speed at the last touchdown (NaN = none yet)
    #: injected truth per actuator: the true thrust effectiveness over this tick (1 healthy,
    #: e for EFFECTIVENESS, p for PROP_DAMAGE, 0 OFF, INTERMITTENT 0/1 in its off/on phase,
    #: NaN STUCK: not a multiplicative fault)
    thrust_effectiveness: np.ndarray = field(default_factory=lambda: np.empty(0))
    #: injected truth per sensor: names of the sensors with an active fault (e.g. "gyro";
    #: "battery" for a pack fault, "battery_sensor" for a power-module fault)
    sensor_faults: tuple[str, ...] = ()
    #: battery truth (vehicles/battery.py): RC-branch voltage V_d (pack), open-circuit voltage
    #: (pack), SoH = present capacity / nominal, per-cell terminal voltages, present capacity
    battery_v_d_v: float = float("nan")
    battery_ocv_v: float = float("nan")
    battery_soh: float = float("nan")
    battery_cell_v: np.ndarray = field(default_factory=lambda: np.empty(0))
    battery_capacity_ah: float = float("nan")


class Plant(abc.ABC, Generic[CommandT, ObservationT, TruthT]):
    """A simulated vehicle: :class:`vehicles.multirotor.MultirotorPlant`,
    :class:`vehicles.longitudinal.LongitudinalPlant`, :class:`vehicles.rlv.RLVAttitudePlant`,
    :class:`vehicles.trms.TrmsPlant`, :class:`vehicles.uuv.UUVSteeringPlant`."""

    #: the actuators, in command order (index 0 = actuator 1)
    actuators: tuple[ActuatorSpec, ...]
    #: the FaultSpec targets :meth:`apply_fault` takes (default: the plant's actuators)
    fault_targets: ClassVar[frozenset[FaultTarget]] = frozenset({FaultTarget.ACTUATOR})

    @abc.abstractmethod
    def step(self, command: CommandT, t_us: int) -> ObservationT:
        """Integrate from the current time to ``t_us`` holding ``command``; return what the
        sensors measured there (the multirotor: the samples due in that interval)."""

    @abc.abstractmethod
    def truth(self) -> TruthT:
        """The true state now (for the harness, never for the stack)."""

    @abc.abstractmethod
    def inject_actuator_fault(self, fault: ActuatorFault) -> None:
        """Inject ``fault`` on actuator ``fault.index`` (replacing any there). A kind the plant
        does not model raises ValueError."""

    @abc.abstractmethod
    def clear_actuator_fault(self, index: int | None = None) -> None:
        """Repair actuator ``index`` (None = every actuator)."""

    def apply_fault(self, spec: FaultSpec) -> None:
        """Apply a :class:`vehicles.faults.FaultSpec` now (the caller does the timing). This
        default takes target ``actuator`` (instance 0 = every actuator) onto
        :meth:`inject_actuator_fault`; plants with sensor and battery faults override it."""
        if spec.target != FaultTarget.ACTUATOR:
            raise ValueError(f"{type(self).__name__}: no {spec.target.value} faults "
                             f"(targets: {', '.join(sorted(t.value for t in self.fault_targets))})")
        kind = _ACTUATOR_KINDS[spec.kind]
        for i in self._actuator_indices(spec.instance):
            self.inject_actuator_fault(ActuatorFault(i, kind, float(spec.value)))

    def clear_fault(self, target: FaultTarget | str, instance: int = 0) -> None:
        """Clear the fault of ``target`` (actuator ``instance``, 0 = all)."""
        if FaultTarget(target) != FaultTarget.ACTUATOR:
            raise ValueError(f"{type(self).__name__}: no {FaultTarget(target).value} faults")
        if int(instance) == 0:
            self.clear_actuator_fault(None)
        else:
            for i in self._actuator_indices(instance):
                self.clear_actuator_fault(i)

    def _actuator_indices(self, instance: int) -> list[int]:
        n = len(self.actuators)
        if not 0 <= int(instance) <= n:
            raise ValueError(f"no actuator {instance} (1..{n}, 0 = all)")
        return list(range(n)) if int(instance) == 0 else [int(instance) - 1]


#: FaultSpec kinds of target ``actuator`` -> the actuator fault models
_ACTUATOR_KINDS = {FaultKind.OFF: ActuatorFaultKind.OFF,
                   FaultKind.EFFECTIVENESS: ActuatorFaultKind.EFFECTIVENESS,
                   FaultKind.STUCK: ActuatorFaultKind.STUCK}


def paper_fault_kind(fault: ActuatorFault) -> tuple[str, float]:
    """An :class:`ActuatorFault` in the papers' plants' own vocabulary: ("effectiveness", e),
    ("lock", position; NaN = where it is) or ("off", 0). Other kinds raise ValueError."""
    kind = ActuatorFaultKind(fault.kind)
    if kind == ActuatorFaultKind.EFFECTIVENESS:
        return "effectiveness", float(fault.value)
    if kind == ActuatorFaultKind.STUCK:
        return "lock", float(fault.value)
    if kind == ActuatorFaultKind.OFF:
        return "off", 0.0
    raise ValueError(f"actuator fault {kind.value!r} is not modelled on this plant "
                     "(effectiveness, stuck, off)")


class FaultTableMixin:
    """The Plant fault calls of a papers' plant that keeps its faults in ``self._faults``
    (actuator index -> (kind, value)) and sets them with ``set_actuator_fault(i, kind, v)``."""

    _faults: dict[int, tuple[str, float]]
    set_actuator_fault: Callable[[int, str, float], None]

    def clear_faults(self, index: int | None = None) -> None:
        """Heal one actuator (or all)."""
        if index is None:
            self._faults.clear()
        else:
            self._faults.pop(index, None)

    def inject_actuator_fault(self, fault: ActuatorFault) -> None:
        """The :class:`Plant` interface: :meth:`set_actuator_fault`."""
        self.set_actuator_fault(int(fault.index), *paper_fault_kind(fault))

    def clear_actuator_fault(self, index: int | None = None) -> None:
        self.clear_faults(index)
