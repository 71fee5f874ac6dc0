"""Sensor FDD (placeholder until the sensor bank lands in this session: reports healthy)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SensorDiagnosis:
    detected: bool
    group_fault: bool
    isolated: tuple[str, ...]


class SensorFdd:
    def __init__(self) -> None:
        self.events: list[str] = []

    @classmethod
    def from_airframe(cls, airframe, params) -> "SensorFdd":  # noqa: ANN001
        return cls()

    def step(self, now_us, frame, est, ekf, in_air) -> SensorDiagnosis:  # noqa: ANN001
        return SensorDiagnosis(False, False, ())
