"""Saturation depth (placeholder until the DFTC work lands in this session)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SaturationState:
    depth: float
    depth_eff: float
    cutback_gain: float
    min_time_s: float


class SaturationMonitor:
    def __init__(self) -> None:
        self.events: list[str] = []

    @classmethod
    def from_airframe(cls, airframe, params, allocator) -> "SaturationMonitor":  # noqa: ANN001
        return cls()

    def step(self, now_us, virtual_cmd, allocator_status) -> SaturationState:  # noqa: ANN001
        return SaturationState(0.0, 0.0, 1.0, float("nan"))
