"""Fault specifications: what breaks, how, when (the world side of fault injection).

One :class:`FaultSpec` describes one fault on one unit. All three ways in (a scenario YAML's
schedule, MAV_CMD_INJECT_FAILURE, ``ftcstack launch --fault``) build FaultSpecs and hand them to
the one injection hook ``SitlVehicle.inject(spec)``, which applies them to the plant at the
simulated time ``start_s`` (and clears them after ``duration_s``).

Targets and kinds (``value`` unit in brackets)::

    motor         off | effectiveness [e in 0..1: thrust and torque at a given command scaled
                  by e; the rotor turns slower, ESC telemetry sees it] | stuck [duty 0..1; NaN =
                  the duty at injection] | prop_damage [p in 0..1: thrust at unchanged speed] |
                  intermittent [off for duty_cycle of every period_s]
    gyro, accel   bias_step [vector, rad/s | m/s^2] | bias_drift [vector per second] | stuck |
                  dropout | noise_burst [value = noise multiplier]
    gps           loss (no fixes) | dropout (alias) | noise_burst
    baro          stuck | dropout | bias_step [value, Pa]
    mag           off (no samples) | dropout (alias) | stuck
    esc_telemetry off (the ESCs stop reporting)
    battery       weak_cell [instance = cell 1..n; value = that cell's capacity factor in (0, 1],
                  its resistance grows by the ageing rule, vehicles/battery.py] |
                  capacity_loss [value = fraction in (0, 1) of the remaining charge lost at once]
    battery_sensor  offset [vector dV_V, dI_A added to the power module's reading] |
                  gain [vector gV, gI multiplying it, e.g. 1,1.05 = +5 % current gain error]
    actuator      (the papers' plants) off | effectiveness [e in 0..1: the actuator's force and
                  moment scaled by e] | stuck [jammed at value, the actuator's command unit;
                  NaN = where it is]

``instance``: motor number 1..N of the airframe YAML, 0 = all motors (as PX4); actuator: its
number 1..n in the plant's command order, 0 = all; battery
weak_cell: the cell number 1..n; other sensors and faults have one instance (1).

Compact text form (``ftcstack launch --fault``, :func:`parse_fault`)::

    TARGET[:INSTANCE]:KIND[=VALUE][@START_S][+DURATION_S]

    motor:1:off@10                  motor 1 off at t = 10 s, for good
    motor:5:effectiveness=0.5@12    motor 5 at 50 % effectiveness from 12 s
    motor:0:stuck@8                 every motor stuck at its duty of t = 8 s (stuck=0.4: duty 0.4)
    motor:2:intermittent=1.0,0.3@5  motor 2 off for the first 30 % of every 1 s, from 5 s
    gyro:bias_step=0,0,0.05@20+5    gyro bias step (FRD, rad/s) from 20 s to 25 s
    accel:bias_drift=0.01,0,0@10    accel bias growing at 0.01 m/s^2 per s along x
    gps:loss@30+10 | baro:bias_step=200@15 | mag:off@40 | esc_telemetry:off@0
    battery:2:weak_cell=0.7@0       cell 2 at 70 % capacity from boot
    battery:capacity_loss=0.2@300   a fifth of the remaining charge lost at t = 300 s
    battery_sensor:gain=1,1.05      current reads 5 % high | battery_sensor:offset=0,0.5@0

(no ``@``: at once; no ``+``: until cleared). MAV_CMD_INJECT_FAILURE is mapped onto FaultSpecs
by the harness (ftcstack/harness/failure_injection.py, one table per vehicle kind; docs/MAVLINK.md).

This module imports nothing of the stack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum


class FaultTarget(str, Enum):
    MOTOR = "motor"
    GYRO = "gyro"
    ACCEL = "accel"
    GPS = "gps"
    BARO = "baro"
    MAG = "mag"
    ESC_TELEMETRY = "esc_telemetry"
    BATTERY = "battery"
    BATTERY_SENSOR = "battery_sensor"
    ACTUATOR = "actuator"          #: an actuator of a papers' plant (rudder, surface, drive)


class FaultKind(str, Enum):
    OFF = "off"
    EFFECTIVENESS = "effectiveness"
    STUCK = "stuck"
    PROP_DAMAGE = "prop_damage"
    INTERMITTENT = "intermittent"
    BIAS_STEP = "bias_step"
    BIAS_DRIFT = "bias_drift"
    DROPOUT = "dropout"
    NOISE_BURST = "noise_burst"
    LOSS = "loss"
    WEAK_CELL = "weak_cell"
    CAPACITY_LOSS = "capacity_loss"
    OFFSET = "offset"
    GAIN = "gain"


#: the kinds each target accepts
ALLOWED_KINDS: dict[FaultTarget, frozenset[FaultKind]] = {
    FaultTarget.MOTOR: frozenset({FaultKind.OFF, FaultKind.EFFECTIVENESS, FaultKind.STUCK,
                                  FaultKind.PROP_DAMAGE, FaultKind.INTERMITTENT}),
    FaultTarget.GYRO: frozenset({FaultKind.BIAS_STEP, FaultKind.BIAS_DRIFT, FaultKind.STUCK,
                                 FaultKind.DROPOUT, FaultKind.NOISE_BURST}),
    FaultTarget.ACCEL: frozenset({FaultKind.BIAS_STEP, FaultKind.BIAS_DRIFT, FaultKind.STUCK,
                                  FaultKind.DROPOUT, FaultKind.NOISE_BURST}),
    FaultTarget.GPS: frozenset({FaultKind.LOSS, FaultKind.DROPOUT, FaultKind.NOISE_BURST}),
    FaultTarget.BARO: frozenset({FaultKind.STUCK, FaultKind.DROPOUT, FaultKind.BIAS_STEP}),
    FaultTarget.MAG: frozenset({FaultKind.OFF, FaultKind.DROPOUT, FaultKind.STUCK}),
    FaultTarget.ESC_TELEMETRY: frozenset({FaultKind.OFF}),
    FaultTarget.BATTERY: frozenset({FaultKind.WEAK_CELL, FaultKind.CAPACITY_LOSS}),
    FaultTarget.BATTERY_SENSOR: frozenset({FaultKind.OFFSET, FaultKind.GAIN}),
    FaultTarget.ACTUATOR: frozenset({FaultKind.OFF, FaultKind.EFFECTIVENESS, FaultKind.STUCK}),
}
#: targets numbered like actuators: ``instance`` = actuator number 1..n, 0 = all of them
INDEXED_TARGETS = frozenset({FaultTarget.MOTOR, FaultTarget.ACTUATOR})
#: targets whose ``vector`` is 2 numbers (the power module: voltage, current)
VECTOR2_TARGETS = frozenset({FaultTarget.BATTERY_SENSOR})


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``target`` unit ``instance`` breaks as ``kind`` from ``start_s`` (simulated
    seconds since boot) for ``duration_s`` (inf = until cleared).

    ``value``: the magnitude of effectiveness / prop_damage / stuck / noise_burst / baro
    bias_step / battery weak_cell (capacity factor) / capacity_loss (fraction) (see the module
    doc); ``vector``: the (x, y, z) FRD bias of a gyro/accel bias_step, or its rate per second
    for bias_drift; battery_sensor: (dV, dI) offset or (gV, gI) gain (2 numbers; a third given
    by a 3-vector form must be 0). ``period_s``/``duty_cycle``: an intermittent motor is off
    for ``duty_cycle * period_s`` at the start of every period.
    """

    target: FaultTarget
    kind: FaultKind
    instance: int = 1
    value: float = math.nan
    vector: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_s: float = 0.0
    duration_s: float = math.inf
    period_s: float = 1.0
    duty_cycle: float = 0.5
    label: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", FaultTarget(self.target))
        object.__setattr__(self, "kind", FaultKind(self.kind))
        vec = tuple(float(v) for v in self.vector)
        if self.target in VECTOR2_TARGETS and len(vec) == 3 and vec[2] == 0.0:
            vec = vec[:2]                # a 3-vector form (scenario files) of (dV, dI, 0)
        object.__setattr__(self, "vector", vec)
        problem = self.problem()
        if problem:
            raise ValueError(problem)

    def problem(self) -> str:
        """'' if the spec is consistent, else why not (one line)."""
        if self.kind not in ALLOWED_KINDS[self.target]:
            kinds = ", ".join(sorted(k.value for k in ALLOWED_KINDS[self.target]))
            return f"{self.target.value}: kind '{self.kind.value}' not supported (one of: {kinds})"
        if self.target == FaultTarget.BATTERY and self.kind == FaultKind.WEAK_CELL:
            if self.instance < 1:
                return f"battery weak_cell: instance must be a cell number >= 1, got {self.instance}"
            if not (math.isfinite(self.value) and 0.0 < self.value <= 1.0):
                return f"battery weak_cell: value (capacity factor) must be in (0, 1], got {self.value}"
        elif self.target not in INDEXED_TARGETS and self.instance != 1:
            return f"{self.target.value}: instance must be 1, got {self.instance}"
        if self.kind == FaultKind.CAPACITY_LOSS and not (
                math.isfinite(self.value) and 0.0 < self.value < 1.0):
            return f"battery capacity_loss: value (fraction) must be in (0, 1), got {self.value}"
        if self.target in VECTOR2_TARGETS:
            if len(self.vector) != 2 or not all(math.isfinite(v) for v in self.vector):
                return f"battery_sensor {self.kind.value}: vector must be 2 finite numbers (V, A), got {self.vector}"
            if self.kind == FaultKind.GAIN and not all(v > 0.0 for v in self.vector):
                return f"battery_sensor gain: both gains must be > 0, got {self.vector}"
        if self.target in INDEXED_TARGETS and self.instance < 0:
            return (f"{self.target.value}: instance must be 0 (all) or an {self.target.value} "
                    f"number, got {self.instance}")
        if self.kind in (FaultKind.EFFECTIVENESS, FaultKind.PROP_DAMAGE) and not 0.0 <= self.value <= 1.0:
            return f"{self.kind.value}: value must be in [0, 1], got {self.value}"
        if self.target == FaultTarget.MOTOR and self.kind == FaultKind.STUCK and not (
                math.isnan(self.value) or 0.0 <= self.value <= 1.0):
            return f"motor stuck: value (duty) must be in [0, 1] or NaN (the duty at injection), got {self.value}"
        if self.kind == FaultKind.NOISE_BURST and not (math.isfinite(self.value) and self.value >= 1.0):
            return f"noise_burst: value (noise multiplier) must be >= 1, got {self.value}"
        if self.kind in (FaultKind.BIAS_STEP, FaultKind.BIAS_DRIFT) and self.target in (
                FaultTarget.GYRO, FaultTarget.ACCEL):
            if len(self.vector) != 3 or not all(math.isfinite(v) for v in self.vector):
                return f"{self.kind.value}: vector must be 3 finite numbers, got {self.vector}"
        if self.target == FaultTarget.BARO and self.kind == FaultKind.BIAS_STEP and not math.isfinite(self.value):
            return f"baro bias_step: value (Pa) must be finite, got {self.value}"
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            return f"start_s must be >= 0, got {self.start_s}"
        if not self.duration_s > 0.0:
            return f"duration_s must be > 0, got {self.duration_s}"
        if self.kind == FaultKind.INTERMITTENT and not (
                self.period_s > 0.0 and 0.0 < self.duty_cycle < 1.0):
            return f"intermittent: period_s > 0 and 0 < duty_cycle < 1, got {self.period_s}, {self.duty_cycle}"
        return ""

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def describe(self) -> str:
        """Short human text: 'motor 1 off', 'motor all effectiveness 0.5', 'gyro bias_step
        (0, 0, 0.05)'."""
        who = self.target.value
        if self.target in INDEXED_TARGETS:
            who += f" {self.instance or 'all'}"
        elif self.kind == FaultKind.WEAK_CELL:
            who += f" cell {self.instance}"
        what = self.kind.value
        if self.kind in (FaultKind.BIAS_STEP, FaultKind.BIAS_DRIFT) and self.target in (
                FaultTarget.GYRO, FaultTarget.ACCEL):
            what += " (" + ", ".join(f"{v:g}" for v in self.vector) + ")"
            if self.kind == FaultKind.BIAS_DRIFT:
                what += " per s"
        elif self.target in VECTOR2_TARGETS:
            what += " (" + ", ".join(f"{v:g}" for v in self.vector) + ")"
        elif self.kind == FaultKind.INTERMITTENT:
            what += f" (off {self.duty_cycle:g} of every {self.period_s:g} s)"
        elif self.kind == FaultKind.STUCK and self.target == FaultTarget.MOTOR:
            what += " at the present duty" if math.isnan(self.value) else f" at duty {self.value:g}"
        elif math.isfinite(self.value) and self.kind != FaultKind.STUCK:
            what += f" {self.value:g}"
        return f"{who} {what}"


# --------------------------------------------------------------------------- text form


def _number(text: str, what: str, spec_text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"bad fault '{spec_text}': {what} '{text}' is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"bad fault '{spec_text}': {what} '{text}' is not finite")
    return v


def parse_fault(text: str) -> FaultSpec:
    """``TARGET[:INSTANCE]:KIND[=VALUE][@START_S][+DURATION_S]`` -> FaultSpec (module doc).
    Raises ValueError with a one-line message naming the bad part."""
    src = text.strip()
    body, start, dur = src, "", ""
    if "+" in body:
        body, dur = body.split("+", 1)
        if not dur:
            raise ValueError(f"bad fault '{src}': empty duration after '+'")
    if "@" in body:
        body, start = body.split("@", 1)
        if not start:
            raise ValueError(f"bad fault '{src}': empty start time after '@'")
    kind_part, value_text = body, ""
    if "=" in body:
        kind_part, value_text = body.split("=", 1)
    parts = kind_part.split(":")
    if len(parts) not in (2, 3) or not all(parts):
        raise ValueError(f"bad fault '{src}': expected TARGET[:INSTANCE]:KIND[=VALUE][@START][+DURATION]")
    targets = {t.value for t in FaultTarget}
    if parts[0] not in targets:
        raise ValueError(f"bad fault '{src}': unknown target '{parts[0]}' (one of: {', '.join(sorted(targets))})")
    target = FaultTarget(parts[0])
    if len(parts) == 3:
        try:
            instance = int(parts[1])
        except ValueError:
            raise ValueError(f"bad fault '{src}': instance '{parts[1]}' is not an integer") from None
    elif target in INDEXED_TARGETS:
        t = target.value
        raise ValueError(f"bad fault '{src}': {t} needs an instance ({t}:N:KIND, 0 = all)")
    elif target == FaultTarget.BATTERY and parts[-1] == FaultKind.WEAK_CELL.value:
        raise ValueError(f"bad fault '{src}': weak_cell needs a cell (battery:CELL:weak_cell=FACTOR)")
    else:
        instance = 1
    kinds = {k.value for k in ALLOWED_KINDS[target]}
    if parts[-1] not in kinds:
        raise ValueError(f"bad fault '{src}': kind '{parts[-1]}' not supported for {target.value} "
                         f"(one of: {', '.join(sorted(kinds))})")
    kind = FaultKind(parts[-1])
    kw: dict = {}
    if value_text:
        nums = [_number(v, "value", src) for v in value_text.split(",")]
        if kind in (FaultKind.BIAS_STEP, FaultKind.BIAS_DRIFT) and target in (FaultTarget.GYRO, FaultTarget.ACCEL):
            if len(nums) != 3:
                raise ValueError(f"bad fault '{src}': value '{value_text}' must be a vector x,y,z")
            kw["vector"] = tuple(nums)
        elif target in VECTOR2_TARGETS:
            if len(nums) != 2:
                raise ValueError(f"bad fault '{src}': value '{value_text}' must be a vector V,A")
            kw["vector"] = tuple(nums)
        elif kind == FaultKind.INTERMITTENT:
            if len(nums) > 2:
                raise ValueError(f"bad fault '{src}': value '{value_text}' must be PERIOD_S[,DUTY_CYCLE]")
            kw["period_s"] = nums[0]
            if len(nums) == 2:
                kw["duty_cycle"] = nums[1]
        elif len(nums) != 1:
            raise ValueError(f"bad fault '{src}': value '{value_text}' must be one number")
        else:
            kw["value"] = nums[0]
    elif kind in (FaultKind.EFFECTIVENESS, FaultKind.PROP_DAMAGE, FaultKind.NOISE_BURST,
                  FaultKind.BIAS_STEP, FaultKind.BIAS_DRIFT, FaultKind.WEAK_CELL,
                  FaultKind.CAPACITY_LOSS, FaultKind.OFFSET, FaultKind.GAIN):
        raise ValueError(f"bad fault '{src}': {kind.value} needs a value ({kind.value}=VALUE)")
    if start:
        kw["start_s"] = _number(start, "start time", src)
    if dur:
        kw["duration_s"] = _number(dur, "duration", src)
    try:
        return FaultSpec(target, kind, instance, label=src, **kw)
    except ValueError as e:
        raise ValueError(f"bad fault '{src}': {e}") from None


__all__ = ["ALLOWED_KINDS", "INDEXED_TARGETS", "FaultKind", "FaultSpec", "FaultTarget",
           "VECTOR2_TARGETS", "parse_fault"]
