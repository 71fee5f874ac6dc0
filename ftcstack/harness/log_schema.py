"""The multirotor flight log's layout, written once: which topic (or world truth) fills which
columns, in order, from the topics' log declarations
(:data:`ftcstack.log_fields.TOPIC_LOG_FIELDS`).

A block is (column prefix, fields, source): the source is the topic the SITL wiring reads this
tick (None = absent: the block's columns get each field's ``missing`` value). The plant's truth
is declared here (the world's ``vehicles.base.PlantTruth`` is not a stack topic), like the
simulated time and the autopilot's measured battery voltage. :func:`log_columns` gives the
columns (name, unit, description); :class:`LogRowWriter` fills one preallocated row in place.
Each block maps onto one ULog message format later (docs/LOG_FORMAT.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

import numpy as np

from ftcstack.frames import to_euler
from ftcstack.log_fields import (FAULT_REPORT_SENSORS, FRD, NED, RPY, TOPIC_LOG_FIELDS,
                                 LogField)
from ftcstack.topics import (ActuatorCommand, ActuatorSetpoint,
                             AllocatorStatus, AttitudeSetpoint, BatteryHealth, FaultReport,
                             RateSetpoint, ReliabilityReport, StateEstimate, TrajectorySetpoint,
                             VehicleStatus, VirtualCommand)

#: injected faults logged as truth.fault_* (the FDD's sensors, the pack and the power module)
TRUTH_FAULT_NAMES: tuple[str, ...] = FAULT_REPORT_SENSORS + ("battery", "battery_sensor")

_TRUE = "true state (plant)"

#: the simulated time (read from the SITL vehicle)
TIME_FIELDS: tuple[LogField, ...] = (LogField("t_s", "s", "simulated time since boot", "t_s"),)

#: the plant's true kinematics (vehicles.base.PlantTruth)
TRUTH_KINEMATICS: tuple[LogField, ...] = (
    LogField("pos_{}_m", "m", f"{_TRUE}: position NED rel. home", "pos_ned_m", 3, labels=NED),
    LogField("vel_{}_m_s", "m/s", f"{_TRUE}: velocity NED", "vel_ned_m_s", 3, labels=NED),
    LogField("{}_rad", "rad", f"{_TRUE}: Euler ZYX angle", "euler_rad", 3, labels=RPY),
    LogField("rate_{}_rad_s", "rad/s", f"{_TRUE}: body rate FRD", "rate_frd_rad_s", 3, labels=FRD),
)

#: the plant's rotors, battery, wind and ground contact
TRUTH_PLANT: tuple[LogField, ...] = (
    LogField("rotor{}_rad_s", "rad/s", "true rotor {} speed", "actuator_output", 0),
    LogField("rotor{}_thrust_n", "N", "true rotor {} thrust", "actuator_thrust_n", 0),
    LogField("battery_v", "V", "true terminal voltage", "battery_voltage_v"),
    LogField("battery_a", "A", "true battery current", "battery_current_a"),
    LogField("battery_soc", "1", "true state of charge", "battery_soc"),
    LogField("wind_{}_m_s", "m/s", "wind NED", "wind_ned_m_s", 3, labels=NED),
    LogField("on_ground", "bool", "resting on the ground", "on_ground", ulog_type="bool"),
)

#: the injected truth (the plant's faults), for scoring
TRUTH_FAULTS: tuple[LogField, ...] = (
    LogField("rotor{}_eff", "1", "true thrust effectiveness of rotor {} "
             "(1 healthy, e, p, 0 off; intermittent 0/1 by phase; NaN stuck)",
             "thrust_effectiveness", 0, missing=1.0),
    LogField("fault_{}", "bool", "an injected {} fault is active", "sensor_faults",
             len(TRUTH_FAULT_NAMES), labels=TRUTH_FAULT_NAMES, member=True, ulog_type="bool"),
)

#: the plant's battery beside the monitor's estimate (NaN where the plant does not model it)
TRUTH_BATTERY: tuple[LogField, ...] = (
    LogField("battery_v_d", "V", "true RC-branch voltage V_d", "battery_v_d_v"),
    LogField("battery_ocv", "V", "true open-circuit voltage (pack)", "battery_ocv_v"),
    LogField("battery_soh", "1", "true state of health of the installed pack", "battery_soh"),
    LogField("battery_capacity_ah", "Ah", "true present capacity", "battery_capacity_ah"),
)

#: the battery voltage the autopilot measured (its power-module reading, held)
SENSOR_FIELDS: tuple[LogField, ...] = (
    LogField("battery_v", "V", "measured battery voltage", "battery_voltage_v"),
)

#: a block's source: (SITL vehicle, autopilot, plant truth) -> the topic, None = absent
Source = Callable[[Any, Any, Any], Any]


def _allocated(ap: Any, topic: Any) -> Any:
    """The allocator's outputs count only on a tick with a virtual command."""
    return topic if ap.virtual_cmd is not None else None


#: the log, block by block in column order: (prefix, fields, source)
LOG_LAYOUT: tuple[tuple[str, tuple[LogField, ...], Source], ...] = (
    ("", TIME_FIELDS, lambda sim, ap, tr: sim),
    ("truth", TRUTH_KINEMATICS, lambda sim, ap, tr: tr),
    ("est", TOPIC_LOG_FIELDS[StateEstimate], lambda sim, ap, tr: ap.estimate),
    ("truth", TRUTH_PLANT, lambda sim, ap, tr: tr),
    ("sp", TOPIC_LOG_FIELDS[TrajectorySetpoint], lambda sim, ap, tr: ap.trajectory_sp),
    ("sp", TOPIC_LOG_FIELDS[AttitudeSetpoint], lambda sim, ap, tr: ap.attitude_sp),
    ("sp", TOPIC_LOG_FIELDS[RateSetpoint], lambda sim, ap, tr: ap.rate_sp),
    ("v", TOPIC_LOG_FIELDS[VirtualCommand], lambda sim, ap, tr: ap.virtual_cmd),
    ("v", TOPIC_LOG_FIELDS[AllocatorStatus], lambda sim, ap, tr: _allocated(ap, ap.allocator_status)),
    ("act", TOPIC_LOG_FIELDS[ActuatorSetpoint], lambda sim, ap, tr: _allocated(ap, ap.actuator_sp)),
    ("act", TOPIC_LOG_FIELDS[ActuatorCommand], lambda sim, ap, tr: ap.command),
    ("status", TOPIC_LOG_FIELDS[VehicleStatus], lambda sim, ap, tr: ap.status),
    ("sensor", SENSOR_FIELDS, lambda sim, ap, tr: ap),
    ("truth", TRUTH_FAULTS, lambda sim, ap, tr: tr),
    ("fdd", TOPIC_LOG_FIELDS[FaultReport], lambda sim, ap, tr: ap.fault_report),
    ("rel", TOPIC_LOG_FIELDS[ReliabilityReport], lambda sim, ap, tr: getattr(ap, "reliability_report", None)),
    ("bat", TOPIC_LOG_FIELDS[BatteryHealth], lambda sim, ap, tr: getattr(ap, "battery_health", None)),
    ("truth", TRUTH_BATTERY, lambda sim, ap, tr: tr),
)


def log_columns(n_act: int) -> list[tuple[str, str, str]]:
    """The columns (name, unit, description) of a multirotor flight log with ``n_act``
    actuators, in order."""
    return [col for prefix, fields, _ in LOG_LAYOUT for f in fields for col in f.columns(prefix, n_act)]


#: how a field is read: a scalar attribute, one element of an array, a run of elements, or
#: membership of labels / indices in a tuple
_SCALAR, _ELEMENT, _ARRAY, _MEMBER = range(4)


@dataclass(frozen=True, slots=True)
class _Op:
    attr: str
    mode: int
    i: int            # first column
    k: int            # number of columns
    start: int        # first element (element / array)
    keys: tuple       # the labels / indices (member)
    missing: float
    convert: str = ""


@dataclass(frozen=True, slots=True)
class _Block:
    source: Source
    a: int                    # its columns a:b
    b: int
    missing: np.ndarray       # the row slice while the source is absent
    ops: tuple[_Op, ...]


def _op(f: LogField, i: int, n_act: int) -> _Op:
    k = f.count(n_act)
    if f.member:
        keys = f.labels[:k] if f.labels else tuple(range(k))
        return _Op(f.read, _MEMBER, i, k, 0, keys, f.missing)
    if f.size == 1:
        return _Op(f.read, _ELEMENT if f.start else _SCALAR, i, 1, f.start, (), f.missing)
    return _Op(f.read, _ARRAY, i, k, f.start, (), f.missing, f.convert)


class LogRowWriter:
    """Fills one log row in place from the layout (no schema of its own: the columns are
    :func:`log_columns` of the same ``n_act``).

    The layout is compiled once per ``n_act`` into one straight-line function (its text in
    :attr:`source`, like ``dataclasses`` builds ``__init__``): a slice assignment per array
    field, an item assignment per scalar, the ``missing`` row slice for an absent topic; the
    same values, in the same columns, as reading the declarations one by one."""

    def __init__(self, n_act: int) -> None:
        self.n_act = n_act
        blocks, i = [], 0
        for _, fields, source in LOG_LAYOUT:
            a, ops = i, []
            for f in fields:
                ops.append(_op(f, i, n_act))
                i += f.count(n_act)
            missing = np.concatenate([np.full(f.count(n_act), f.missing) for f in fields])
            blocks.append(_Block(source, a, i, missing, tuple(ops)))
        self.blocks = tuple(blocks)
        self.width = i
        env: dict[str, Any] = {"nan": math.nan, "to_euler": to_euler}
        lines = ["def fill(row, sim, ap, tr):"]
        for b, blk in enumerate(self.blocks):
            env[f"source{b}"], env[f"missing{b}"] = blk.source, blk.missing
            lines += [f"    src = source{b}(sim, ap, tr)", "    if src is None:",
                      f"        row[{blk.a}:{blk.b}] = missing{b}", "    else:"]
            for op in blk.ops:
                lines += ["        " + line for line in _op_lines(op)]
        self.source = "\n".join(lines) + "\n"
        exec(compile(self.source, f"<log row writer n_act={n_act}>", "exec"), env)  # noqa: S102
        self._fill = env["fill"]

    def fill(self, row: np.ndarray, sim: Any, ap: Any, tr: Any) -> None:
        """Write every column of ``row`` (a view of the log's next row)."""
        self._fill(row, sim, ap, tr)


def _op_lines(op: _Op) -> list[str]:
    """The statements that write one field (``src`` = its topic, present)."""
    i, k, s, j = op.i, op.k, op.start, op.i + op.k
    if op.mode == _SCALAR:
        return [f"row[{i}] = src.{op.attr}"]
    if op.mode == _ELEMENT:
        return [f"row[{i}] = src.{op.attr}[{s}]"]
    if op.mode == _MEMBER:
        return [f"v = src.{op.attr}"] + [f"row[{i + m}] = {key!r} in v" for m, key in enumerate(op.keys)]
    exact = [f"if len(v) == {k}:", f"    row[{i}:{j}] = v", "el"] if s == 0 else [""]
    read = f"to_euler(src.{op.attr})" if op.convert == "euler" else f"src.{op.attr}"
    return [f"v = {read}", *exact[:-1], exact[-1] + f"if len(v) < {s + k}:",
            f"    row[{i}:{j}] = {op.missing!r}", "else:", f"    row[{i}:{j}] = v[{s}:{s + k}]"]


@lru_cache(maxsize=16)
def row_writer(n_act: int) -> LogRowWriter:
    """The (shared, stateless) row writer for ``n_act`` actuators."""
    return LogRowWriter(n_act)


__all__ = ["LOG_LAYOUT", "LogRowWriter", "SENSOR_FIELDS", "TIME_FIELDS", "TRUTH_BATTERY",
           "TRUTH_FAULTS", "TRUTH_FAULT_NAMES", "TRUTH_KINEMATICS", "TRUTH_PLANT", "log_columns",
           "row_writer"]
