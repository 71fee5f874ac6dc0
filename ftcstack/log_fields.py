"""The log declarations of the topics: for each logged topic of :mod:`ftcstack.topics`, the
fields the flight log holds, their units and descriptions, and how to read them
(:data:`TOPIC_LOG_FIELDS`, by topic class); one topic = one ULog message format, one
:class:`LogField` = one typed field (docs/LOG_FORMAT.md).

The declarations sit beside the topics rather than in their class bodies: ``ftcstack.topics``
stays the world's and the ground tools' whole contract (it imports nothing of the stack) and
under the size limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ftcstack.topics import (ActuatorCommand, ActuatorSetpoint, AllocatorStatus, AttitudeSetpoint,
                             BatteryHealth, FaultReport, RateSetpoint, ReliabilityReport,
                             StateEstimate, TrajectorySetpoint, VehicleStatus, VirtualCommand)


@dataclass(frozen=True, slots=True)
class LogField:
    """One logged field of a topic. A topic's fields (:data:`TOPIC_LOG_FIELDS`) are its ULog
    message format (the topic = a format, a field = a typed field, ``ulog_type[size]`` for an
    array), and the flight log's columns ``<prefix>.<name>`` (docs/LOG_FORMAT.md).

    * ``name`` / ``description``: with ``size`` > 1, ``{}`` in them is the element's label
      (``labels[k]``, else its 1-based number);
    * ``read``: the topic attribute holding the value; ``size``: 1 a scalar (``start`` picks
      one element of an array attribute), k > 1 the elements ``start .. start + k - 1`` of an
      array, 0 one per actuator (the first ``n_act``);
    * ``member``: each element is 1.0 when its label (``labels``), or with no labels its
      0-based index, is in the attribute (a tuple of names / indices), else 0.0;
    * ``missing``: the value logged while the topic is absent (and for an array attribute
      shorter than the field); ``ulog_type``: the field's ULog type;
    * ``convert``: "" the value as read, "euler" the ZYX Euler angles of a quaternion attribute
      (``ftcstack.frames.to_euler``; a derived field).
    """

    name: str
    unit: str
    description: str
    read: str
    size: int = 1
    start: int = 0
    labels: tuple[str, ...] = ()
    member: bool = False
    missing: float = math.nan
    ulog_type: str = "double"
    convert: str = ""

    def count(self, n_act: int) -> int:
        """Number of log columns (elements) of the field for ``n_act`` actuators."""
        return n_act if self.size == 0 else self.size

    def columns(self, prefix: str, n_act: int) -> list[tuple[str, str, str]]:
        """(column name, unit, description) of each element, ``prefix.name``."""
        head = f"{prefix}." if prefix else ""
        if self.size == 1:
            return [(head + self.name, self.unit, self.description)]
        labels = self.labels or tuple(str(k + 1) for k in range(self.count(n_act)))
        return [(head + self.name.format(lb), self.unit, self.description.format(lb))
                for lb in labels[: self.count(n_act)]]


def _xyz(name: str, unit: str, description: str, read: str, labels: tuple[str, ...],
         ulog_type: str = "double") -> LogField:
    """A 3-element field (NED, FRD or roll/pitch/yaw), ``{}`` = the axis label."""
    return LogField(name, unit, description, read, 3, labels=labels, ulog_type=ulog_type)


#: axis labels of the log columns
NED, FRD, RPY = ("n", "e", "d"), ("x", "y", "z"), ("roll", "pitch", "yaw")
#: the sensors a FaultReport isolates by name (``isolated_sensors``), in log order
FAULT_REPORT_SENSORS: tuple[str, ...] = ("gyro", "accel", "gps", "baro", "mag", "esc_telemetry")
#: the multirotor virtual axes of the log (v = [Mx, My, Mz, T]) and their units
_V_AXES = ("mx_nm", "my_nm", "mz_nm")


#: the log fields of ActuatorCommand
ACTUATOR_COMMAND: tuple[LogField, ...] = (
    LogField("duty{}", "1", "ESC duty command of motor {} (NaN = stopped)", "command", 0),
)

#: the log fields of StateEstimate
STATE_ESTIMATE: tuple[LogField, ...] = (
    _xyz("pos_{}_m", "m", "EKF estimate: position NED rel. home", "pos_ned_m", NED),
    _xyz("vel_{}_m_s", "m/s", "EKF estimate: velocity NED", "vel_ned_m_s", NED),
    _xyz("{}_rad", "rad", "EKF estimate: Euler ZYX angle", "euler_rad", RPY),
    _xyz("rate_{}_rad_s", "rad/s", "EKF estimate: body rate FRD", "rate_frd_rad_s", FRD),
    _xyz("gyro_bias_{}_rad_s", "rad/s", "EKF gyro bias", "gyro_bias_rad_s", FRD),
    LogField("valid", "bool", "estimate valid", "valid", missing=0.0, ulog_type="bool"),
)

#: the log fields of TrajectorySetpoint
TRAJECTORY_SETPOINT: tuple[LogField, ...] = (
    _xyz("pos_{}_m", "m", "trajectory setpoint position (NaN = free)", "pos_ned_m", NED),
    _xyz("vel_{}_m_s", "m/s", "trajectory setpoint velocity", "vel_ned_m_s", NED),
    LogField("yaw_rad", "rad", "yaw setpoint", "yaw_rad"),
)

#: the log fields of AttitudeSetpoint
ATTITUDE_SETPOINT: tuple[LogField, ...] = (
    LogField("att_{}_rad", "rad", "attitude setpoint (Euler ZYX)", "q_frd_to_ned", 3, labels=RPY,
             convert="euler"),
    LogField("thrust_n", "N", "collective thrust setpoint", "thrust_n"),
)

#: the log fields of RateSetpoint
RATE_SETPOINT: tuple[LogField, ...] = (
    _xyz("rate_{}_rad_s", "rad/s", "body-rate setpoint", "rate_frd_rad_s", FRD),
)

#: the log fields of VirtualCommand
VIRTUAL_COMMAND: tuple[LogField, ...] = (
    LogField("demand_{}", "nm", "virtual command demanded", "v", 3, labels=_V_AXES),
    LogField("demand_t_n", "n", "virtual command demanded", "v", start=3),
)

#: the log fields of ActuatorSetpoint
ACTUATOR_SETPOINT: tuple[LogField, ...] = (
    LogField("thrust{}_n", "N", "allocated thrust of rotor {}", "effort", 0),
)

#: the log fields of AllocatorStatus
ALLOCATOR_STATUS: tuple[LogField, ...] = (
    LogField("achieved_{}", "nm", "virtual command allocated (B u)", "achieved", 3, labels=_V_AXES),
    LogField("achieved_t_n", "n", "virtual command allocated (B u)", "achieved", start=3),
)

#: the log fields of FaultReport
FAULT_REPORT: tuple[LogField, ...] = (
    LogField("detected", "bool", "FDD: a fault is flagged (debounced)", "detected", ulog_type="bool"),
    LogField("actuator_group", "bool", "FDD: the actuator-group filter fires", "actuator_group_fault",
             ulog_type="bool"),
    LogField("sensor_group", "bool", "FDD: the sensor-group filter fires", "sensor_group_fault",
             ulog_type="bool"),
    LogField("residual_stat", "1", "FDD: normalised residual statistic (NIS / dof)", "residual_stat"),
    LogField("eff{}", "1", "FDD: effectiveness estimate of motor {}", "effectiveness", 0),
    LogField("eff{}_std", "1", "FDD: 1-sigma of the estimate of motor {}", "effectiveness_std", 0),
    LogField("eff{}_accepted", "1", "FDD: effectiveness of motor {} the mixer uses",
             "effectiveness_accepted", 0),
    LogField("motor{}_isolated", "bool", "FDD: motor {} isolated as faulty", "isolated_actuators", 0,
             member=True, ulog_type="bool"),
    LogField("{}_isolated", "bool", "FDD: {} isolated as faulty", "isolated_sensors",
             len(FAULT_REPORT_SENSORS), labels=FAULT_REPORT_SENSORS, member=True, ulog_type="bool"),
    LogField("sat_depth", "1", "FDD: depth of saturation a(t) (Zhu et al., AIAA GNC 2002)",
             "saturation_depth"),
    LogField("sat_depth_eff", "1", "FDD: moving-window effective depth a_eff", "saturation_depth_eff"),
    LogField("cutback_gain", "1", "FDD: DFTC cutback gain K_eff", "cutback_gain"),
    LogField("min_time_s", "s", "FDD: minimum-time indicator T_min", "min_time_s"),
)

#: the log fields of BatteryHealth
BATTERY_HEALTH: tuple[LogField, ...] = (
    LogField("soc", "1", "battery monitor: EKF state of charge", "soc"),
    LogField("soc_std", "1", "battery monitor: 1-sigma of the SoC", "soc_std"),
    LogField("soc_cc", "1", "battery monitor: coulomb-counted SoC (same initial guess)", "soc_coulomb"),
    LogField("soh", "1", "battery monitor: state of health (capacity / nominal)", "soh"),
    LogField("v_d", "V", "battery monitor: RC-branch voltage V_d", "v_d_v"),
    LogField("r_int", "ohm", "battery monitor: internal resistance in use", "r_int_ohm"),
    LogField("eod_soc", "1", "battery monitor: SoC at the end of discharge (cut-off under load)",
             "eod_soc"),
    LogField("fe_s", "s", "battery monitor: predicted flight endurance (takeoff to end of discharge)",
             "endurance_s"),
    LogField("rmt_s", "s", "battery monitor: predicted remaining time to end of discharge",
             "remaining_s"),
    LogField("remaining", "1", "battery monitor: remaining fraction (BATTERY_STATUS remaining)",
             "remaining_frac"),
    LogField("warning", "enum", "battery monitor: 0 ok, 1 low, 2 critical, 3 emergency", "warning",
             ulog_type="uint8"),
    LogField("consumed_mah", "mAh", "battery monitor: charge drawn since boot (measured)",
             "consumed_mah"),
    LogField("faults", "bitmask", "battery monitor: MAV_BATTERY_FAULT bits", "fault_bitmask",
             ulog_type="uint16"),
)

#: the log fields of ReliabilityReport
RELIABILITY_REPORT: tuple[LogField, ...] = (
    LogField("motor{}_R", "1", "reliability R_i of motor {}", "reliability", 0),
    LogField("R_g", "1", "system reliability R_g (reliability block diagram)", "system_reliability"),
    LogField("R_g_horizon", "1", "R_g extrapolated to the horizon", "horizon_reliability"),
    LogField("horizon_s", "s", "reliability horizon t_m", "horizon_s"),
    LogField("motor{}_weight", "1", "mixer weight W_u of motor {}", "weights", 0),
)

#: the log fields of VehicleStatus
VEHICLE_STATUS: tuple[LogField, ...] = (
    LogField("armed", "bool", "armed", "armed", ulog_type="bool"),
    LogField("nav_state", "enum", "NavState (PX4 main << 8 | sub)", "nav_state", ulog_type="uint16"),
    LogField("landed_state", "enum", "MAV_LANDED_STATE", "landed_state", ulog_type="uint8"),
    LogField("mission_seq", "1", "current mission item (-1 none)", "mission_seq", ulog_type="int32"),
)

#: every logged topic's fields, by topic class
TOPIC_LOG_FIELDS: dict[type, tuple[LogField, ...]] = {
    ActuatorCommand: ACTUATOR_COMMAND,
    StateEstimate: STATE_ESTIMATE,
    TrajectorySetpoint: TRAJECTORY_SETPOINT,
    AttitudeSetpoint: ATTITUDE_SETPOINT,
    RateSetpoint: RATE_SETPOINT,
    VirtualCommand: VIRTUAL_COMMAND,
    ActuatorSetpoint: ACTUATOR_SETPOINT,
    AllocatorStatus: ALLOCATOR_STATUS,
    FaultReport: FAULT_REPORT,
    BatteryHealth: BATTERY_HEALTH,
    ReliabilityReport: RELIABILITY_REPORT,
    VehicleStatus: VEHICLE_STATUS,
}
