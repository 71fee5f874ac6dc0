"""Multirotor telemetry of power and health: BATTERY_STATUS / BATTERY_INFO from the battery
monitor's BatteryHealth (docs/MAVLINK.md "Battery"), ESC_STATUS / ESC_INFO from the ESC
telemetry and the FDD's FaultReport, and the NAMED_VALUE_FLOAT numbers of the FDD and the
reliability monitor (docs/MAVLINK.md "Fault reporting").

ESC_STATUS / ESC_INFO / BATTERY_INFO (not in pymavlink 2.4.50's common dialect) are message
objects of the project dialect :mod:`ftcstack.mavlink.dialect` (common + those, as in upstream
common.xml); the endpoint's common-dialect MAVLink object packs them like any other (a message
packs with its own CRC_EXTRA). Builders take the endpoint (:class:`~ftcstack.mavlink.wire.LinkContext`
over a :class:`~ftcstack.mavlink.vehicle_view.MultirotorView`) and return None when there is
nothing to say yet.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.mavlink.vehicle_view import MultirotorView
from ftcstack.mavlink.wire import I32, NAN, LinkContext, f32, one_or_many, wire_int
from ftcstack.topics import BatteryHealth, EscTelemetry

Ctx = LinkContext[MultirotorView]


# ------------------------------------------------------------------ battery
def battery_health(ep: Ctx) -> BatteryHealth | None:
    """The battery monitor's latest :class:`~ftcstack.topics.BatteryHealth` once it has a
    measured voltage (None before: no reading yet, or the monitor still booting)."""
    h = ep.view.battery_health()
    if h is None or not math.isfinite(h.voltage_v):
        return None
    return h


def battery_remaining_pct(ep: Ctx) -> int:
    """Remaining charge in % as PX4 reports it: ceil(100 x the monitor's remaining_frac)
    (the usable charge left, :class:`~ftcstack.topics.BatteryHealth`); -1 = not known yet."""
    h = ep.view.battery_health()
    frac = float(h.remaining_frac) if h is not None else math.nan
    if not math.isfinite(frac):
        return -1
    return int(max(0, min(100, math.ceil(100.0 * frac - 1e-9))))


def battery_vi(ep: Ctx) -> tuple[float, float] | None:
    """(pack voltage V, current A) as the stack last measured them: the monitor's, else the
    latest power-module reading (the frame holds a reading only in ticks with a new sample)."""
    h = battery_health(ep)
    if h is not None:
        return float(h.voltage_v), float(h.current_a)
    bat = ep.view.last_battery()
    if bat is None:
        return None
    return float(bat.voltage_v), float(bat.current_a)


#: BatteryHealth.warning -> MAV_BATTERY_CHARGE_STATE (as PX4's BATTERY_STATUS stream maps
#: battery_status.warning)
CHARGE_STATE = (M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW,
                M.MAV_BATTERY_CHARGE_STATE_CRITICAL, M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)


def battery_cell_mv(pack_v: float, cells_v: np.ndarray | None) -> tuple[list[int], list[int]]:
    """BATTERY_STATUS voltages[10] and voltages_ext[4] in mV, as PX4 fills them: per cell when
    every cell is measured (cell taps), otherwise the whole pack in voltages[0] and UINT16_MAX
    in the other nine. voltages_ext (cells 11-14) per the MAVLink spec: 0 = not provided, a
    measured 0 sent as 1 (PX4 puts UINT16_MAX there)."""
    volts = [65535] * 10
    ext = [0] * 4
    if cells_v is not None and len(cells_v) and np.all(np.isfinite(cells_v)):
        for k, v in enumerate(cells_v[:14]):
            if k < 10:
                volts[k] = wire_int(v * 1000, (0, 65534), 65535)
            else:
                ext[k - 10] = wire_int(v * 1000, (1, 65534), 0)
    else:
        volts[0] = wire_int(pack_v * 1000, (0, 65534), 65535)
    return volts, ext


def _time_remaining(t_rem: float) -> int:
    """PX4: max((int)time_remaining_s, 1), 0 when unknown (NaN)."""
    if math.isfinite(t_rem) and t_rem >= 0:
        return wire_int(float(math.floor(t_rem)), (1, I32[1]), 0)
    return I32[1] if t_rem == math.inf else 0


def battery_status(ep: Ctx) -> Any:
    """BATTERY_STATUS (id 0, MAV_BATTERY_FUNCTION_ALL, LIPO) from the battery monitor: cell
    voltages (:func:`battery_cell_mv`), current cA, consumed mAh and energy hJ, remaining % =
    ceil(100 remaining_frac) (PX4 rounds up), time_remaining = the predicted time to the end of
    discharge (s, truncated, >= 1; 0 = unknown, as PX4), charge_state from the warning level, FAILED /
    UNHEALTHY when fault bits are set (MAV_BATTERY_FAULT says the battery must), fault_bitmask.
    Temperature from the power module, INT16_MAX when not measured. Before the monitor has a
    voltage: the raw reading, remaining -1, charge state UNDEFINED."""
    h = battery_health(ep)
    bat = ep.view.last_battery()
    if h is None and bat is None:
        return None
    temp_c = float(bat.temperature_degc) if bat is not None else NAN
    temp = wire_int(temp_c * 100, (-32768, 32766), 32767)
    if h is None:
        volts, ext = battery_cell_mv(float(bat.voltage_v), bat.cell_voltages_v)
        return ep.mav.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, temp, volts,
            wire_int(bat.current_a * 100, (-1, 32767), -1), -1, -1, -1, 0,
            M.MAV_BATTERY_CHARGE_STATE_UNDEFINED, ext, 0, 0)
    volts, ext = battery_cell_mv(float(h.voltage_v), h.cell_voltages_v)
    remaining = battery_remaining_pct(ep)
    time_remaining = _time_remaining(float(h.remaining_s))
    warning = wire_int(float(h.warning), (0, 3), 0)
    charge = CHARGE_STATE[warning]
    faults = int(h.fault_bitmask) & 0xFFFFFFFF
    if faults & M.MAV_BATTERY_FAULT_CELL_FAIL:
        charge = M.MAV_BATTERY_CHARGE_STATE_FAILED
    elif faults:
        charge = M.MAV_BATTERY_CHARGE_STATE_UNHEALTHY
    return ep.mav.battery_status_encode(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, temp, volts,
        wire_int(h.current_a * 100, (-1, 32767), -1), wire_int(h.consumed_mah, (-1, I32[1]), -1),
        wire_int(h.consumed_wh * 36.0, (-1, I32[1]), -1), remaining, time_remaining, charge, ext,
        M.MAV_BATTERY_MODE_UNKNOWN, faults)


def battery_info(ep: Ctx) -> Any:
    """BATTERY_INFO (project dialect, upstream common.xml 372): the nominal pack the battery
    monitor uses (cells, design capacity, per-cell empty / full voltages, nominal 3.7 V/cell,
    C-rating current) and the monitor's estimates: state_of_health = round(100 SoH) (UINT8_MAX
    unknown), full_charge_capacity = SoH x design capacity (NaN unknown); cycle_count from the
    airframe battery block's ``cycles``. On request and at a low default rate."""
    b = ep.view.battery_pack()
    h = ep.view.battery_health()
    cap_ah = b.capacity_ah
    soh = float(h.soh) if h is not None else NAN
    soh_pct = wire_int(100.0 * soh, (0, 254), 255) if math.isfinite(soh) and soh >= 0 else 255
    full = soh * cap_ah if math.isfinite(soh) and soh > 0 else NAN
    cycle_count = wire_int(float(b.cycles), (0, 65534), 65535)
    i_max = float(b.c_rating) * cap_ah
    return D.MAVLink_battery_info_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, soh_pct, wire_int(b.cells, (0, 255)),
        cycle_count, 0, b.cell_v_empty, 0.0, 0.0, b.cell_v_full, 0.0, 3.7 * b.cells, i_max, 0.0,
        cap_ah, f32(full), b"", b"", f"ftcstack_{b.cells}S{int(round(cap_ah * 1000))}mAh".encode()[:50])


# ------------------------------------------------------------------ ESC (project dialect)
ESC_BATCH = 4                         # ESC_STATUS / ESC_INFO carry 4 ESCs each (index 0, 4, ...)
ESC_STALE_US = 500_000                # a report older than this: ESC offline
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
INT16_MAX = 32767


def esc_sample(ep: Ctx) -> EscTelemetry | None:
    """The latest ESC telemetry the stack received (None: ESC telemetry off / never heard or
    older than ESC_STALE_US)."""
    esc = ep.view.last_esc()
    if esc is None or ep.now_us - esc.timestamp_us > ESC_STALE_US:
        return None
    return esc


def esc_status(ep: Ctx) -> Any:
    """ESC_STATUS per batch of 4: rpm = rotor speed * 60 / 2 pi (0 when not reported), current
    per ESC; voltage = the bus voltage measured by the power module (the ESC model reports speed
    and current only; every ESC sits on the battery bus)."""
    esc = esc_sample(ep)
    if esc is None:
        return None
    w, cur = esc.rotor_speed_rad_s, esc.current_a
    n = len(w)
    bat = ep.view.last_battery()
    bus_v = float(bat.voltage_v) if bat is not None and math.isfinite(bat.voltage_v) else NAN
    msgs = []
    for first in range(0, n, ESC_BATCH):
        rpm, volt, amp = [0] * ESC_BATCH, [0.0] * ESC_BATCH, [0.0] * ESC_BATCH
        for k in range(ESC_BATCH):
            i = first + k
            if i >= n:
                break
            wi, ci = float(w[i]), float(cur[i])
            rpm[k] = wire_int(wi * RAD_S_TO_RPM, I32)
            volt[k] = bus_v
            amp[k] = ci if math.isfinite(ci) else NAN
        msgs.append(D.MAVLink_esc_status_message(first, esc.timestamp_us, rpm, volt, amp))
    return one_or_many(msgs)


def esc_fault_flags(ep: Ctx, n: int) -> tuple[list[int], int]:
    """Per-ESC ESC_FAILURE_* flags from the FDD and the ESC-dead mask.

    ESC_FAILURE_GENERIC for an actuator the FDD isolated (``isolated_actuators``) or flagged
    from ESC-telemetry evidence (``esc_fault``: commanded vs measured speed/current); ``dead``
    has bit i set when actuator i is isolated with accepted effectiveness 0 (dropped by the
    mixer), which ESC_INFO reports offline."""
    flags = [0] * n
    dead = 0
    report = ep.view.fault_report()
    if report is None:
        return flags, dead
    esc_fault = np.asarray(report.esc_fault, dtype=bool)
    accepted = np.asarray(report.effectiveness_accepted, dtype=float)
    for i in report.isolated_actuators:
        if 0 <= i < n:
            flags[i] |= D.ESC_FAILURE_GENERIC
            if i < len(accepted) and accepted[i] <= 0.0:
                dead |= 1 << i
    for i in np.flatnonzero(esc_fault[:n]):
        flags[int(i)] |= D.ESC_FAILURE_GENERIC
    return flags, dead


def esc_info(ep: Ctx) -> Any:
    """ESC_INFO per batch of 4: count = motors; info = online bitmask, bit i = ESC i online (a
    finite report no older than ESC_STALE_US, and not isolated as dead by the FDD), the same
    uint8 in every batch as PX4 sends its esc_online_flags; failure_flags: OVER_CURRENT when
    the reported (battery-side) current exceeds the ESC's phase-current limit
    motor.esc_current_limit_a (the phase current, >= the battery-side one, then surely does),
    GENERIC for a motor the FDD isolated or flagged from ESC evidence (:func:`esc_fault_flags`);
    the ESC model has no error counters or temperature sensor (error_count 0, temperature
    INT16_MAX = not supplied). counter = reports received: the ESC reports once per control
    tick, so it is the tick number of the latest report (mod 2^16).

    Without ESC telemetry ESC_INFO is sent only while the FDD flags a motor: info 0 (no ESC
    reports), counter 0, time_usec = now, failure_flags from the FDD alone."""
    esc = esc_sample(ep)
    n = ep.view.n_actuators
    fdd_flags, dead = esc_fault_flags(ep, n)
    if esc is None:
        if not any(fdd_flags):
            return None
        stamp, counter, online = ep.now_us, 0, 0
        cur = np.full(n, np.nan)
    else:
        w, cur = esc.rotor_speed_rad_s, esc.current_a
        n = len(w)
        fdd_flags = (fdd_flags + [0] * n)[:n]
        stamp = esc.timestamp_us
        counter = (esc.timestamp_us // ep.view.tick_us) & 0xFFFF
        online = 0
        for i in range(min(n, 8)):
            if math.isfinite(float(w[i])) and math.isfinite(float(cur[i])):
                online |= 1 << i
        online &= ~dead & 0xFF
    limit = ep.view.esc_current_limit_a
    msgs = []
    for first in range(0, n, ESC_BATCH):
        flags = [0] * ESC_BATCH
        for k in range(min(ESC_BATCH, n - first)):
            ci = float(cur[first + k])
            flags[k] = fdd_flags[first + k]
            if math.isfinite(ci) and ci > limit:
                flags[k] |= D.ESC_FAILURE_OVER_CURRENT
        msgs.append(D.MAVLink_esc_info_message(first, stamp, counter, min(n, 255),
                                               D.ESC_CONNECTION_TYPE_DSHOT, online, flags,
                                               [0] * ESC_BATCH, [INT16_MAX] * ESC_BATCH))
    return one_or_many(msgs)


# ------------------------------------------------------------------ FDD / reliability numbers
#: NAMED_VALUE_FLOAT stream content (names <= 10 chars; n = motor number 1..N)
NAMED_VALUES_DOC = (
    ("EFFn", "FaultReport.effectiveness[n-1]: online effectiveness estimate, 0 dead .. 1 healthy"),
    ("EFAn", "FaultReport.effectiveness_accepted[n-1]: what the mixer uses"),
    ("AEFF", ("FaultReport.saturation_depth_eff: a_eff, the effective saturation depth of "
              "Zhu et al., 'Direct Fault Tolerant RLV Attitude Control - A Singular Perturbation "
              "Approach', AIAA GNC 2002")),
    ("KEFF", "FaultReport.cutback_gain: K_eff"),
    ("RSTAT", "FaultReport.residual_stat: normalised residual (NIS/dof, ~1 healthy)"),
    ("RG", "ReliabilityReport.system_reliability: R_g(t)"),
    ("RGH", "ReliabilityReport.horizon_reliability: R_g at horizon_s"),
    ("RIn", "ReliabilityReport.reliability[n-1]: R_i(t)"),
    ("WUn", "ReliabilityReport.weights[n-1]: mixer weight W_u"),
)


def named_values(ep: Ctx) -> list[tuple[str, float]]:
    """(name, value) pairs of the NAMED_VALUE_FLOAT stream, in send order (see
    NAMED_VALUES_DOC); the reliability entries only once a ReliabilityReport exists."""
    out: list[tuple[str, float]] = []
    report = ep.view.fault_report()
    if report is not None:
        out += [(f"EFF{i + 1}", float(x)) for i, x in enumerate(report.effectiveness)]
        out += [(f"EFA{i + 1}", float(x)) for i, x in enumerate(report.effectiveness_accepted)]
        out += [("AEFF", float(report.saturation_depth_eff)), ("KEFF", float(report.cutback_gain)),
                ("RSTAT", float(report.residual_stat))]
    rel = ep.view.reliability_report()
    if rel is not None:
        out += [("RG", float(rel.system_reliability)), ("RGH", float(rel.horizon_reliability))]
        out += [(f"RI{i + 1}", float(x)) for i, x in enumerate(rel.reliability)]
        out += [(f"WU{i + 1}", float(x)) for i, x in enumerate(rel.weights)]
    return out


def named_value_float(ep: Ctx) -> Any:
    """The FDD and reliability numbers as NAMED_VALUE_FLOAT, all names each time the stream is
    due (one stream item, like the ESC batches), time_boot_ms = the vehicle clock."""
    values = named_values(ep)
    if not values:
        return None
    t_ms = (ep.now_us // 1000) & 0xFFFFFFFF
    return one_or_many([ep.mav.named_value_float_encode(t_ms, name.encode()[:10], f32(v))
                        for name, v in values])
