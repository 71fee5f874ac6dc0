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

``instance``: motor number 1..N of the airframe YAML, 0 = all motors (as PX4); sensors have one
instance (1).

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
}


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``target`` unit ``instance`` breaks as ``kind`` from ``start_s`` (simulated
    seconds since boot) for ``duration_s`` (inf = until cleared).

    ``value``: the magnitude of effectiveness / prop_damage / stuck / noise_burst / baro
    bias_step (see the module doc); ``vector``: the (x, y, z) FRD bias of a gyro/accel
    bias_step, or its rate per second for bias_drift. ``period_s``/``duty_cycle``: an
    intermittent motor is off for ``duty_cycle * period_s`` at the start of every period.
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
        problem = self.problem()
        if problem:
            raise ValueError(problem)

    def problem(self) -> str:
        """'' if the spec is consistent, else why not (one line)."""
        if self.kind not in ALLOWED_KINDS[self.target]:
            kinds = ", ".join(sorted(k.value for k in ALLOWED_KINDS[self.target]))
            return f"{self.target.value}: kind '{self.kind.value}' not supported (one of: {kinds})"
        if self.target != FaultTarget.MOTOR and self.instance != 1:
            return f"{self.target.value}: instance must be 1, got {self.instance}"
        if self.target == FaultTarget.MOTOR and self.instance < 0:
            return f"motor: instance must be 0 (all) or a motor number, got {self.instance}"
        if self.kind in (FaultKind.EFFECTIVENESS, FaultKind.PROP_DAMAGE) and not 0.0 <= self.value <= 1.0:
            return f"{self.kind.value}: value must be in [0, 1], got {self.value}"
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


__all__ = ["ALLOWED_KINDS", "FaultKind", "FaultSpec", "FaultTarget"]
