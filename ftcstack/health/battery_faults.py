"""Battery fault evidence (MAV_BATTERY_FAULT bits) of the battery health monitor: transient
bits stay set FAULT_HOLD_S after their last evidence, deep discharge and a failed cell latch."""

from __future__ import annotations

import math

import numpy as np

from ftcstack.topics import BatteryReading

# MAV_BATTERY_FAULT bits (common.xml)
FAULT_DEEP_DISCHARGE = 1
FAULT_SPIKES = 2
FAULT_CELL_FAIL = 4
FAULT_OVER_CURRENT = 8
FAULT_OVER_TEMPERATURE = 16
FAULT_UNDER_TEMPERATURE = 32
FAULT_INCOMPATIBLE_VOLTAGE = 64

FAULT_HOLD_S = 2.0         # a transient fault bit stays set this long after its last evidence
OVER_TEMP_DEGC = 60.0
UNDER_TEMP_DEGC = -10.0


def _held_since(cond: bool, since_s: float, t_s: float) -> float:
    """When a condition that holds now began: ``since_s`` kept, ``t_s`` if it begins now; NaN
    while it does not hold (so ``t_s - since`` >= a hold time tests a debounced condition)."""
    if not cond:
        return math.nan
    return t_s if since_s != since_s else since_s


class FaultEvidence:
    """When each transient fault was last seen, and the latched faults."""

    def __init__(self) -> None:
        self.seen: dict[int, float] = {}
        self.latched = 0
        self._deep_t_s = math.nan
        self._cell_imb_t_s = math.nan

    def check(self, t_s: float, v: float, i: float, reading: BatteryReading, i_over: float,
              v_cut: float, cells_n: int, cell_v_empty: float, cell_imb: float) -> None:
        """MAV_BATTERY_FAULT evidence, checked at the prediction rate: over-current above
        ``i_over``, temperatures, the loaded voltage below ``v_cut`` for 2 s (latched), a cell
        imbalance above ``cell_imb`` or one cell at cut-off for 2 s (latched)."""
        seen = self.seen
        if i > i_over:
            seen[FAULT_OVER_CURRENT] = t_s
        temp = reading.temperature_degc
        if isinstance(temp, (int, float)) and math.isfinite(temp):
            if temp > OVER_TEMP_DEGC:
                seen[FAULT_OVER_TEMPERATURE] = t_s
            elif temp < UNDER_TEMP_DEGC:
                seen[FAULT_UNDER_TEMPERATURE] = t_s
        # deep discharge: loaded voltage below the cut-off for 2 s (latched)
        self._deep_t_s = _held_since(v < v_cut, self._deep_t_s, t_s)
        if t_s - self._deep_t_s >= 2.0:
            self.latched |= FAULT_DEEP_DISCHARGE
        cells = reading.cell_voltages_v
        try:
            cv = np.asarray(cells, dtype=float)
        except (TypeError, ValueError):
            cv = np.full(cells_n, np.nan)
        if cv.shape == (cells_n,) and np.all(np.isfinite(cv)):
            imb = float(cv.max() - cv.min())
            ve = cell_v_empty
            low = float(cv.min()) < ve and float(cv.mean()) > ve + 0.1      # one cell at cut-off
            self._cell_imb_t_s = _held_since(imb > cell_imb or low, self._cell_imb_t_s, t_s)
            if t_s - self._cell_imb_t_s >= 2.0:
                self.latched |= FAULT_CELL_FAIL

    def bitmask(self, t_s: float) -> int:
        """The latched bits and those seen within FAULT_HOLD_S."""
        bits = self.latched
        for bit, t_seen in self.seen.items():
            if t_s - t_seen <= FAULT_HOLD_S:
                bits |= bit
        return bits
