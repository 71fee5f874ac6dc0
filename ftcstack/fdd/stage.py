"""The FDD stage of the loop: actuator bank, sensor monitor and saturation depth -> FaultReport.

Per tick, after the estimator and before the commander::

    actuators  = ActuatorFdd.step(...)        # KF bank on the virtual-input residual, ESC evidence
    sensors    = SensorFdd.step(...)          # sensor bank / EKF consistency
    saturation = SaturationMonitor.step(...)  # a(t), a_eff, K_eff, T_min (REFERENCE §000)
    report     = FaultReport(...)             # one topic for the commander, mixer, MAVLink, log

Inputs are only what a real autopilot has: the sensor frame, the estimate, and the stack's own
last commands (allocated rotor thrust, ESC duty, virtual demand and the allocator's status).
``events`` collects the STATUSTEXT lines (detection, isolation, estimate, reconfiguration).
"""

from __future__ import annotations

import numpy as np

from ftcstack.config import AirframeConfig
from ftcstack.fdd.actuators import ActuatorFdd
from ftcstack.fdd.saturation import SaturationMonitor
from ftcstack.fdd.sensors import SensorFdd
from ftcstack.params import ParamStore
from ftcstack.topics import (ActuatorCommand, ActuatorSetpoint, AllocatorStatus, FaultReport,
                             SensorFrame, StateEstimate, VirtualCommand)


class FaultDetection:
    """Composes the three FDD parts into one :class:`FaultReport` per tick."""

    def __init__(self, actuators: ActuatorFdd, sensors: SensorFdd,
                 saturation: SaturationMonitor) -> None:
        self.actuators = actuators
        self.sensors = sensors
        self.saturation = saturation
        self.events: list[str] = []
        self.report: FaultReport | None = None

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params: ParamStore, allocator) -> "FaultDetection":  # noqa: ANN001
        return cls(ActuatorFdd.from_airframe(airframe, params),
                   SensorFdd.from_airframe(airframe, params),
                   SaturationMonitor.from_airframe(airframe, params, allocator))

    def step(self, now_us: int, frame: SensorFrame, est: StateEstimate | None, ekf,  # noqa: ANN001
             actuator_sp: ActuatorSetpoint | None, command: ActuatorCommand,
             virtual_cmd: VirtualCommand | None, allocator_status: AllocatorStatus | None,
             in_air: bool) -> FaultReport:
        act = self.actuators.step(now_us, frame, est, actuator_sp, command, in_air)
        sen = self.sensors.step(now_us, frame, est, ekf, in_air)
        sat = self.saturation.step(now_us, virtual_cmd, allocator_status)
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
        )
        return self.report

    def drain_events(self) -> list[str]:
        events, self.events = self.events, []
        return events


__all__ = ["FaultDetection", "np"]
