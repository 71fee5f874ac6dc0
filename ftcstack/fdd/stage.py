"""The FDD stage of the loop: actuator bank, sensor monitor and saturation depth -> FaultReport.

Per tick, after the estimator and before the commander::

    actuators  = ActuatorFdd.step(...)        # KF bank on the virtual-input residual, ESC evidence
    sensors    = SensorFdd.step(...)          # sensor residuals / EKF innovation health
    saturation = SaturationMonitor.step(...)  # a(t), a_eff, K_eff, T_min (Zhu et al. 2002)
    report     = FaultReport(...)             # one topic for the commander, mixer, MAVLink, log

Inputs are only what a real autopilot has: the sensor frame, the estimate and the estimator's
innovation health (:class:`EkfHealth`), and the stack's own last outputs (allocated rotor thrust,
ESC duty, virtual demand, the allocator's status with B_eff and the bounds, the attitude loop's
tracking state). The FDD calls no other stage: what it asks of the estimator (sensor exclusions,
bias re-estimates) goes out as ``FaultReport.estimator_requests``, applied by the loop.
``events`` collects the STATUSTEXT lines (detection, isolation, estimate, reconfiguration).

The saturation monitor is the one of Zhu, Lawrence, Fisher, Shtessel, Hodel & Lu, "Direct Fault
Tolerant RLV Attitude Control - A Singular Perturbation Approach", AIAA GNC 2002.
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

from ftcstack.config import AirframeConfig
from ftcstack.estimation.ekf import EkfHealth
from ftcstack.fdd.actuators import ActuatorFdd
from ftcstack.fdd.saturation import SaturationMonitor
from ftcstack.fdd.sensors import SensorFdd
from ftcstack.params import ParamStage
from ftcstack.topics import (ActuatorCommand, ActuatorSetpoint, AllocatorStatus, AttitudeTracking,
                             FaultReport, SensorFrame, StateEstimate, VirtualCommand)


class FaultDetection(ParamStage):
    """Composes the three FDD parts into one :class:`FaultReport` per tick.

    A parameter stage itself (``configure`` configures every part); the composition root may
    instead register the parts one by one (:meth:`param_stages`)."""

    PARAMS: ClassVar[tuple[str, ...]] = tuple(dict.fromkeys(
        ActuatorFdd.PARAMS + SensorFdd.PARAMS + SaturationMonitor.PARAMS))

    def __init__(self, airframe: AirframeConfig, params: Mapping[str, float]) -> None:
        self.actuators = ActuatorFdd(airframe, params)
        self.sensors = SensorFdd(airframe, params)
        self.saturation = SaturationMonitor.from_airframe(airframe, params)
        self.events: list[str] = []
        self.report: FaultReport | None = None

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params: Mapping[str, float]) -> "FaultDetection":
        return cls(airframe, params)

    def param_stages(self) -> dict[str, ParamStage]:
        """role -> part, for a :class:`ftcstack.params.ParamRouter`."""
        return {"fdd.actuators": self.actuators, "fdd.sensors": self.sensors,
                "fdd.saturation": self.saturation}

    def configure(self, params: Mapping[str, float]) -> None:
        for part in self.param_stages().values():
            part.configure(params)

    def derived_state(self) -> dict[str, Any]:
        return {role: part.derived_state() for role, part in self.param_stages().items()}

    def step(self, now_us: int, frame: SensorFrame, est: StateEstimate | None,
             ekf_health: EkfHealth | None, actuator_sp: ActuatorSetpoint | None,
             command: ActuatorCommand, virtual_cmd: VirtualCommand | None,
             allocator_status: AllocatorStatus | None, tracking: AttitudeTracking | None,
             in_air: bool) -> FaultReport:
        """One tick (the inputs: see the module doc; ``tracking`` and the commands are the last
        tick's)."""
        act = self.actuators.step(now_us, frame, est, actuator_sp, command, in_air)
        sen = self.sensors.step(now_us, frame, est, ekf_health, in_air)
        sat = self.saturation.step(now_us, virtual_cmd, allocator_status, tracking)
        for part in (self.actuators, self.sensors, self.saturation):
            if part.events:
                self.events.extend(part.events)
                part.events.clear()
        self.report = FaultReport(
            timestamp_us=now_us,
            detected=bool(act.detected or sen.detected),
            actuator_group_fault=bool(act.group_fault),
            sensor_group_fault=bool(sen.group_fault),
            isolated_actuators=act.isolated,
            isolated_sensors=sen.isolated,
            residual_stat=float(act.residual_stat),
            actuator_stats=act.actuator_stats,
            effectiveness=act.effectiveness,
            effectiveness_std=act.effectiveness_std,
            effectiveness_accepted=act.effectiveness_accepted,
            esc_fault=act.esc_fault,
            saturation_depth=float(sat.depth),
            saturation_depth_eff=float(sat.depth_eff),
            cutback_gain=float(sat.cutback_gain),
            min_time_s=float(sat.min_time_s),
            estimator_requests=tuple(self.sensors.requests),
            direction_weights=self.saturation.direction_weights.copy(),
            gps_lost=bool(sen.gps_lost),
        )
        return self.report

    def drain_events(self) -> list[str]:
        events, self.events = self.events, []
        return events


__all__ = ["FaultDetection"]
