"""Actuator FDD (placeholder until the KF bank lands in this session: reports healthy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class ActuatorDiagnosis:
    detected: bool
    group_fault: bool
    isolated: tuple[int, ...]
    residual_stat: float
    actuator_stats: np.ndarray
    effectiveness: np.ndarray
    effectiveness_std: np.ndarray
    effectiveness_accepted: np.ndarray
    esc_fault: np.ndarray


class ActuatorFdd:
    def __init__(self, n: int) -> None:
        self.n = n
        self.events: list[str] = []
        self._healthy = ActuatorDiagnosis(False, False, (), 0.0, np.zeros(n), np.ones(n),
                                          np.zeros(n), np.ones(n), np.zeros(n, dtype=bool))

    @classmethod
    def from_airframe(cls, airframe, params) -> "ActuatorFdd":  # noqa: ANN001
        return cls(len(airframe.rotors))

    def step(self, now_us, frame, est, actuator_sp, command, in_air) -> ActuatorDiagnosis:  # noqa: ANN001
        return self._healthy
