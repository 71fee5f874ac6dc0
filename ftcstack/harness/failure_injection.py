"""Failure injection of a SITL vehicle: MAV_CMD_INJECT_FAILURE mapped onto
:class:`vehicles.faults.FaultSpec` (one mapping table per vehicle kind), and the schedule that
applies the specs to the plant at their simulated time and clears them after their duration.

The world (vehicles/faults.py) says what can break and how (FaultSpec, the ``--fault`` text
form); this module says how a ground station's command becomes such a spec. A table maps the
MAVLink FAILURE_UNIT onto a fault target and (target, FAILURE_TYPE) onto a builder of the spec;
a pair missing from the table is MAV_RESULT_UNSUPPORTED, a builder refusing a parameter
DENIED. Tables: :data:`MULTIROTOR_FAILURES` (motors, the sensors, the battery: PX4 SITL's
FailureInjector plus the ftcstack extension documented in docs/MAVLINK.md) and
:data:`ACTUATOR_FAILURES` (the papers' plants: unit motor = one of the plant's actuators).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable

from vehicles.faults import INDEXED_TARGETS, FaultKind, FaultSpec, FaultTarget

#: MAVLink FAILURE_TYPE values
FAILURE_TYPE_NAMES = {0: "OK", 1: "OFF", 2: "STUCK", 3: "GARBAGE", 4: "WRONG", 5: "SLOW",
                      6: "DELAYED", 7: "INTERMITTENT"}
#: GARBAGE on gyro/accel without a (>= 1) param4: the noise multiplier used
GARBAGE_DEFAULT_NOISE = 10.0


class FailureRefused(ValueError):
    """MAV_CMD_INJECT_FAILURE refused: ``unsupported`` True = MAV_RESULT_UNSUPPORTED, else DENIED."""

    def __init__(self, text: str, unsupported: bool = False) -> None:
        super().__init__(text)
        self.unsupported = unsupported


@dataclass(frozen=True)
class FailureRequest:
    """One MAV_CMD_INJECT_FAILURE after the unit and instance checks: the target, the
    FAILURE_TYPE name, the instance (motor/actuator number, 0 = all; 1 otherwise), param4..7."""

    target: FaultTarget
    type_name: str
    instance: int
    p4: float
    p5: float
    p6: float
    p7: float
    start_s: float

    @property
    def unset4(self) -> bool:
        """param4 not given (NaN or 0, as MAVLink leaves unused parameters)."""
        return not math.isfinite(self.p4) or self.p4 == 0.0

    def spec(self, kind: FaultKind, **kw: Any) -> FaultSpec:
        kw.setdefault("instance", self.instance)
        return FaultSpec(self.target, kind, start_s=max(0.0, float(self.start_s)),
                         label=f"MAV_CMD_INJECT_FAILURE {self.target.value} {self.type_name}", **kw)

    def refuse(self, why: str = "") -> FailureRefused:
        """DENIED with ``why``; without one UNSUPPORTED (the type on this target)."""
        return FailureRefused(why or f"Failure type {self.type_name} not supported for "
                              f"{self.target.value}", unsupported=not why)


Builder = Callable[[FailureRequest], FaultSpec]


@dataclass(frozen=True)
class FailureTable:
    """How one vehicle kind maps MAV_CMD_INJECT_FAILURE: FAILURE_UNIT -> target, and
    (target, FAILURE_TYPE name) -> the builder of its FaultSpec."""

    kind: str
    units: dict[int, FaultTarget]
    builders: dict[tuple[FaultTarget, str], Builder]


# --------------------------------------------------------------------------- multirotor
def _motor_stuck(r: FailureRequest) -> FaultSpec:
    if not r.unset4 and not 0.0 <= r.p4 <= 1.0:
        raise r.refuse("Failure injection: param4 (stuck duty) must be in [0, 1]")
    return r.spec(FaultKind.STUCK, value=math.nan if r.unset4 else r.p4)


def _motor_wrong(r: FailureRequest) -> FaultSpec:
    if not (math.isfinite(r.p4) and 0.0 <= r.p4 <= 1.0):
        raise r.refuse("Failure injection: param4 (effectiveness) must be in [0, 1]")
    kind = FaultKind.PROP_DAMAGE if r.p5 == 1.0 else FaultKind.EFFECTIVENESS
    return r.spec(kind, value=float(r.p4))


def _motor_intermittent(r: FailureRequest) -> FaultSpec:
    period = 1.0 if r.unset4 else r.p4
    duty = 0.5 if (not math.isfinite(r.p5) or r.p5 == 0.0) else r.p5
    if not (period > 0.0 and 0.0 < duty < 1.0):
        raise r.refuse("Failure injection: param4 (period s) > 0 and 0 < param5 (duty cycle) < 1")
    return r.spec(FaultKind.INTERMITTENT, period_s=period, duty_cycle=duty)


def _battery_wrong(r: FailureRequest) -> FaultSpec:
    p4, p5 = r.p4, r.p5
    cell = int(p5) if (math.isfinite(p5) and p5 >= 1.0 and float(p5).is_integer()) else 0
    if cell:
        if not (math.isfinite(p4) and 0.0 < p4 <= 1.0):
            raise r.refuse("Failure injection: param4 (cell capacity factor) must be in (0, 1]")
        return r.spec(FaultKind.WEAK_CELL, value=float(p4), instance=cell)
    if not (math.isfinite(p4) and 0.0 < p4 < 1.0):
        raise r.refuse("Failure injection: param4 (fraction of the charge lost) must be in (0, 1)")
    return r.spec(FaultKind.CAPACITY_LOSS, value=float(p4))


_SENSOR_OFF = {FaultTarget.MAG: FaultKind.OFF, FaultTarget.GPS: FaultKind.LOSS}


def _sensor_off(r: FailureRequest) -> FaultSpec:
    return r.spec(_SENSOR_OFF.get(r.target, FaultKind.DROPOUT))


def _imu_garbage(r: FailureRequest) -> FaultSpec:
    mult = GARBAGE_DEFAULT_NOISE if r.unset4 else r.p4
    if not (math.isfinite(mult) and mult >= 1.0):
        raise r.refuse("Failure injection: param4 (noise multiplier) must be >= 1")
    return r.spec(FaultKind.NOISE_BURST, value=mult)


def _imu_wrong(r: FailureRequest) -> FaultSpec:
    vec = tuple(0.0 if not math.isfinite(v) else float(v) for v in (r.p5, r.p6, r.p7))
    if not any(vec):
        if r.unset4:
            raise r.refuse("Failure injection: WRONG needs a bias: param4 (z) or param5..7 (x, y, z)")
        vec = (0.0, 0.0, float(r.p4))
    return r.spec(FaultKind.BIAS_STEP, vector=vec)


def _baro_wrong(r: FailureRequest) -> FaultSpec:
    if r.unset4:
        raise r.refuse("Failure injection: WRONG on baro needs param4 (bias, Pa)")
    return r.spec(FaultKind.BIAS_STEP, value=float(r.p4))


_T = FaultTarget
_SENSORS = (_T.GYRO, _T.ACCEL, _T.MAG, _T.BARO, _T.GPS)
#: the multirotor: PX4 SITL's FAILURE_UNIT numbers (common.xml)
MULTIROTOR_FAILURES = FailureTable("multirotor", units={
    0: _T.GYRO, 1: _T.ACCEL, 2: _T.MAG, 3: _T.BARO, 4: _T.GPS,    # FAILURE_UNIT_SENSOR_*
    100: _T.BATTERY,                                             # FAILURE_UNIT_SYSTEM_BATTERY
    101: _T.MOTOR,                                               # FAILURE_UNIT_SYSTEM_MOTOR
}, builders={
    (_T.MOTOR, "OFF"): lambda r: r.spec(FaultKind.OFF),
    (_T.MOTOR, "STUCK"): _motor_stuck,
    (_T.MOTOR, "WRONG"): _motor_wrong,
    (_T.MOTOR, "INTERMITTENT"): _motor_intermittent,
    (_T.BATTERY, "WRONG"): _battery_wrong,
    **{(t, "OFF"): _sensor_off for t in _SENSORS},
    **{(t, "STUCK"): (lambda r: r.spec(FaultKind.STUCK)) for t in _SENSORS if t != _T.GPS},
    **{(t, "GARBAGE"): _imu_garbage for t in (_T.GYRO, _T.ACCEL)},
    **{(t, "WRONG"): _imu_wrong for t in (_T.GYRO, _T.ACCEL)},
    (_T.BARO, "WRONG"): _baro_wrong,
})


# --------------------------------------------------------------------------- the papers' plants
def _actuator_wrong(r: FailureRequest) -> FaultSpec:
    if not (math.isfinite(r.p4) and 0.0 <= r.p4 < 1.0):
        raise r.refuse("Failure injection: WRONG needs param4 effectiveness in [0, 1)")
    return r.spec(FaultKind.EFFECTIVENESS, value=float(r.p4))


#: the papers' plants: FAILURE_UNIT_SYSTEM_MOTOR = one of the plant's actuators (rudder,
#: surface, RCS jet, rotor drive); OFF, STUCK (jammed where it is), WRONG (effectiveness)
ACTUATOR_FAILURES = FailureTable("actuators", units={101: _T.ACTUATOR}, builders={
    (_T.ACTUATOR, "OFF"): lambda r: r.spec(FaultKind.OFF),
    (_T.ACTUATOR, "STUCK"): lambda r: r.spec(FaultKind.STUCK),
    (_T.ACTUATOR, "WRONG"): _actuator_wrong,
})


def _instance(target: FaultTarget, instance: int, n_actuators: int) -> int:
    """The spec's instance: a motor/actuator number (0 = all) checked against ``n_actuators``;
    the other units have one instance (0 or 1 given)."""
    if target in INDEXED_TARGETS:
        if not 0 <= instance <= n_actuators:
            raise FailureRefused(f"Failure injection: no {target.value} {instance} "
                                 f"(1..{n_actuators}, 0 = all)")
        return int(instance)
    if instance not in (0, 1):
        what = "battery instance" if target == FaultTarget.BATTERY else f"{target.value} instance"
        raise FailureRefused(f"Failure injection: no {what} {instance} (0 or 1)")
    return 1


def failure_spec(table: FailureTable, unit: int, failure_type: int, instance: int,
                 p4: float = math.nan, p5: float = math.nan, p6: float = math.nan,
                 p7: float = math.nan, *, n_actuators: int, start_s: float = 0.0,
                 where: str = "") -> FaultSpec | None:
    """MAV_CMD_INJECT_FAILURE (param1 unit, param2 type, param3 instance, param4..7) through
    ``table`` -> the FaultSpec to inject, or None for FAILURE_TYPE_OK (= clear). ``where``
    ends the unsupported-unit text (" on trms"). Raises :class:`FailureRefused`."""
    target = table.units.get(int(unit))
    tname = FAILURE_TYPE_NAMES.get(int(failure_type))
    if target is None:
        raise FailureRefused(f"Failure unit {unit} not supported{where}", unsupported=True)
    if tname is None:
        raise FailureRefused(f"Failure type {failure_type} unknown")
    inst = _instance(target, int(instance), n_actuators)
    if tname == "OK":
        return None
    req = FailureRequest(target, tname, inst, p4, p5, p6, p7, start_s)
    build = table.builders.get((target, tname))
    if build is None:
        raise req.refuse()
    return build(req)


def spec_from_mavlink(unit: int, failure_type: int, instance: int, p4: float = math.nan,
                      p5: float = math.nan, p6: float = math.nan, p7: float = math.nan, *,
                      n_motors: int, start_s: float = 0.0) -> FaultSpec | None:
    """The multirotor's MAV_CMD_INJECT_FAILURE -> FaultSpec (None = clear), table
    :data:`MULTIROTOR_FAILURES`.

    Standard part as PX4 SITL (SimulatorMavlink / FailureInjector): sensors OFF = no samples
    (gyro/accel: NaN samples, the IMU clocks the loop), STUCK = the last sample repeated (not
    GPS); motors OFF, instance 0 = all. Extension (documented in docs/MAVLINK.md):

    * motor STUCK: at the present duty, or at duty param4 when in [0, 1] (0 = unset = present);
      motor WRONG: effectiveness param4 in [0, 1], or, with param5 = 1, propeller damage
      (thrust param4 at unchanged speed); motor INTERMITTENT: off for param5 (default 0.5) of
      every param4 s (default 1 s).
    * gyro/accel WRONG: bias step (param5, param6, param7) FRD if any is non-zero, else param4
      on the z axis (rad/s | m/s^2); baro WRONG: bias step param4 Pa.
    * gyro/accel GARBAGE: noise burst, param4 = noise multiplier (>= 1, default 10). (GPS
      GARBAGE stays unsupported, as in PX4: a GPS noise burst comes from a scenario or --fault.)
    * battery (FAILURE_UNIT_SYSTEM_BATTERY) WRONG: capacity loss, param4 = fraction of the
      remaining charge lost in (0, 1); with param5 = a cell number >= 1: that cell weak, param4
      = its capacity factor in (0, 1]. (Battery OFF, a dead bus, is not modelled: unsupported.)

    Raises :class:`FailureRefused` with the reason (out-of-range instance or parameter,
    unsupported combination)."""
    return failure_spec(MULTIROTOR_FAILURES, unit, failure_type, instance, p4, p5, p6, p7,
                        n_actuators=n_motors, start_s=start_s)


# --------------------------------------------------------------------------- the schedule
class FaultSchedule:
    """The faults of one plant in time: pending specs by start time, active ones by unit
    ((target, instance) -> (spec, clear time s)). A spec acts from the first tick starting at
    or after its ``start_s`` and is cleared ``duration_s`` after it was applied; each start and
    clear is an ``event(t_s, text)`` ("fault injected: motor 1 off"), never a message to the
    stack. ``plant``: a :class:`vehicles.base.Plant` (apply_fault / clear_fault)."""

    def __init__(self, plant: Any, event: Callable[[float, str], None]) -> None:
        self.plant = plant
        self.event = event
        self.pending: list[FaultSpec] = []
        self.active: dict[tuple[FaultTarget, int], tuple[FaultSpec, float]] = {}

    @property
    def busy(self) -> bool:
        """Something is pending or active (the tick has work to do)."""
        return bool(self.pending or self.active)

    def add(self, spec: FaultSpec, now_s: float) -> None:
        """Apply ``spec`` now if its start is now or past, else queue it by start time."""
        if spec.start_s <= now_s + 1e-9:
            self._apply(spec, now_s)
            return
        k = len(self.pending)
        while k > 0 and self.pending[k - 1].start_s > spec.start_s:
            k -= 1
        self.pending.insert(k, spec)

    def clear(self, target: FaultTarget | str | None, instance: int | None, now_s: float) -> None:
        """Clear active and pending faults of ``target`` (None = every target), ``instance``
        (None = every instance; motor/actuator 0 = all of them)."""
        tgt = None if target is None else FaultTarget(target)
        inst = None if instance in (None, 0) else int(instance)

        def match(t: FaultTarget, i: int) -> bool:
            return (tgt is None or t == tgt) and (inst is None or i == inst or i == 0)

        self.pending = [s for s in self.pending if not match(s.target, s.instance)]
        for key in [k for k in self.active if match(*k)]:
            self._clear_key(key, now_s)

    def active_specs(self) -> list[FaultSpec]:
        """The faults acting on the plant now (a spec on all motors once), in order of
        application."""
        seen: list[FaultSpec] = []
        for spec, _ in self.active.values():
            if not any(spec is s for s in seen):
                seen.append(spec)
        return seen

    def update(self, now_s: float) -> None:
        """Start the pending faults that are due and clear the expired ones (tick start)."""
        t = now_s + 1e-9
        for key in [k for k, (_, t_clear) in self.active.items() if t >= t_clear]:
            self._clear_key(key, now_s)
        while self.pending and self.pending[0].start_s <= t:
            self._apply(self.pending.pop(0), now_s)

    def _keys(self, spec: FaultSpec) -> list[tuple[FaultTarget, int]]:
        if spec.target in INDEXED_TARGETS and spec.instance == 0:
            return [(spec.target, i + 1) for i in range(len(self.plant.actuators))]
        return [(spec.target, spec.instance)]

    def _apply(self, spec: FaultSpec, now_s: float) -> None:
        self.plant.apply_fault(spec)
        for key in self._keys(spec):
            self.active[key] = (spec, now_s + spec.duration_s)
        self.event(now_s, f"fault injected: {spec.describe()}")

    def _clear_key(self, key: tuple[FaultTarget, int], now_s: float) -> None:
        spec, _ = self.active.pop(key)
        self.plant.clear_fault(key[0], key[1])
        indexed = key[0] in INDEXED_TARGETS
        desc = replace(spec, instance=key[1]).describe() if indexed else spec.describe()
        self.event(now_s, f"fault cleared: {desc}")


__all__ = ["ACTUATOR_FAILURES", "FAILURE_TYPE_NAMES", "FailureRefused", "FailureRequest",
           "FailureTable", "FaultSchedule", "GARBAGE_DEFAULT_NOISE", "MULTIROTOR_FAILURES",
           "failure_spec", "spec_from_mavlink"]
