"""The nominal battery the health monitor assumes: the airframe's pack (cells, capacity,
Chen & Rincon-Mora equivalent circuit: R_int, one RC branch, the OCV curve
OCV(s) = sum_i lambda_i s^i + lambda_ln s ln s) with the BAT1_* overrides.

Chen & Rincon-Mora, "Accurate electrical battery model capable of predicting runtime and I-V
performance", IEEE Trans. Energy Conversion 21(2), 2006.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

#: the BAT1_* parameters that override the airframe's pack (where > 0)
MODEL_PARAMS: tuple[str, ...] = ("BAT1_CAPACITY", "BAT1_V_EMPTY", "BAT1_V_CHARGED")


def _soc_clip(s: float) -> float:
    return 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)



@dataclass(frozen=True, slots=True)
class BatteryModel:
    """The nominal battery the monitor assumes (airframe YAML + BAT1_* overrides). Pack-level
    resistances/capacitance, per-cell OCV coefficients (V), ``capacity_ah`` = C_0 of a new pack."""

    cells: int
    capacity_ah: float
    r_int_ohm: float                 # new-pack internal resistance R_0
    rc_resistance_ohm: float
    rc_capacitance_f: float
    ocv_coeffs: tuple[float, ...]    # lambda_0 .. lambda_k
    ocv_ln_coeff: float
    cell_v_empty: float
    cell_v_full: float
    c_rating: float = 25.0
    capacity_fade_per_cycle: float = 0.0
    resistance_growth_per_cycle: float = 0.0
    cycles: int = 0

    def __post_init__(self) -> None:
        problems = []
        if not (isinstance(self.cells, int) and self.cells >= 1):
            problems.append(f"cells must be an integer >= 1, got {self.cells!r}")
        for name in ("capacity_ah", "rc_capacitance_f", "cell_v_empty", "cell_v_full", "c_rating"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("r_int_ohm", "rc_resistance_ohm"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                problems.append(f"{name} must be a finite number >= 0, got {v!r}")
        if not self.ocv_coeffs or not all(math.isfinite(c) for c in self.ocv_coeffs):
            problems.append("ocv_coeffs must be a non-empty list of finite numbers, "
                            f"got {self.ocv_coeffs!r}")
        if not math.isfinite(self.ocv_ln_coeff):
            problems.append(f"ocv_ln_coeff must be finite, got {self.ocv_ln_coeff!r}")
        if self.cell_v_empty >= self.cell_v_full:
            problems.append("cell_v_empty must be below cell_v_full")
        if problems:
            raise ValueError("BatteryModel: " + "; ".join(problems))

    # ------------------------------------------------------------------ OCV
    def ocv_cell(self, s: float) -> float:
        """Cell OCV (V): sum lambda_i s^i + lambda_ln s ln s, s clipped to [0, 1] (0 ln 0 = 0)."""
        s = _soc_clip(s)
        c = self.ocv_coeffs
        v = 0.0
        for lam in reversed(c):
            v = v * s + lam
        return v + (self.ocv_ln_coeff * s * math.log(s) if s > 0.0 else 0.0)

    def ocv_cell_array(self, s: np.ndarray) -> np.ndarray:
        s = np.clip(s, 0.0, 1.0)
        v = np.polyval(np.asarray(self.ocv_coeffs[::-1]), s)
        with np.errstate(divide="ignore", invalid="ignore"):
            ln = np.where(s > 0.0, s * np.log(np.maximum(s, 1e-300)), 0.0)
        return v + self.ocv_ln_coeff * ln

    @property
    def r_present_ohm(self) -> float:
        """R_0 (1 + g N): the pack's expected internal resistance at its known cycle count."""
        return self.r_int_ohm * (1.0 + self.resistance_growth_per_cycle * self.cycles)

    @property
    def soh_present(self) -> float:
        """1 - f N: the pack's expected SoH at its known cycle count (>= 0.05)."""
        return max(0.05, 1.0 - self.capacity_fade_per_cycle * self.cycles)

    @classmethod
    def from_airframe(cls, airframe: Any, params: Any = None) -> "BatteryModel":
        """From ``airframe.battery`` (BatteryConfig), BAT1_CAPACITY / BAT1_R_INTERNAL /
        BAT1_V_EMPTY / BAT1_V_CHARGED overriding where >= 0 (> 0 for the capacity)."""
        b = airframe.battery
        missing = [f for f in ("ocv_coeffs", "ocv_ln_coeff", "rc_resistance_ohm", "rc_capacitance_f")
                   if not hasattr(b, f)]
        if missing:
            raise ValueError(f"airframe {getattr(airframe, 'name', '?')!r}: battery block lacks "
                             f"{', '.join(missing)} (the equivalent-circuit fields of the Chen & Rincon-Mora model)")

        def over(name: str, default: float, positive: bool = False) -> float:
            if params is None or name not in params:
                return float(default)
            v = float(params[name])
            return v if (v > 0 if positive else v >= 0) else float(default)

        return cls(
            cells=int(b.cells),
            capacity_ah=over("BAT1_CAPACITY", b.capacity_mah, positive=True) / 1000.0,
            r_int_ohm=float(b.internal_resistance_ohm),
            rc_resistance_ohm=float(b.rc_resistance_ohm),
            rc_capacitance_f=float(b.rc_capacitance_f),
            ocv_coeffs=tuple(float(c) for c in b.ocv_coeffs),
            ocv_ln_coeff=float(b.ocv_ln_coeff),
            cell_v_empty=over("BAT1_V_EMPTY", b.cell_v_empty, positive=True),
            cell_v_full=over("BAT1_V_CHARGED", b.cell_v_full, positive=True),
            c_rating=float(b.c_rating),
            capacity_fade_per_cycle=float(getattr(b, "capacity_fade_per_cycle", 0.0)),
            resistance_growth_per_cycle=float(getattr(b, "resistance_growth_per_cycle", 0.0)),
            cycles=int(getattr(b, "cycles", 0)),
        )


def with_overrides(nominal: BatteryModel, params: Mapping[str, float]) -> BatteryModel:
    """``nominal`` with BAT1_CAPACITY (mAh) / BAT1_V_EMPTY / BAT1_V_CHARGED where > 0.
    ValueError when the result is inconsistent (e.g. V_empty above V_charged)."""
    cap = float(params["BAT1_CAPACITY"])
    ve = float(params["BAT1_V_EMPTY"])
    vf = float(params["BAT1_V_CHARGED"])
    return replace(nominal, capacity_ah=cap / 1000.0 if cap > 0 else nominal.capacity_ah,
                   cell_v_empty=ve if ve > 0 else nominal.cell_v_empty,
                   cell_v_full=vf if vf > 0 else nominal.cell_v_full)
