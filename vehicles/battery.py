"""Li-Po pack: the equivalent circuit of the battery prognostics chapter of Theilliol, Zhang,
Chamseddine et al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed"
(after Chen & Rincon-Mora 2006), per cell.

Each of the ``cells`` cells in series (j = 1..n) has its own state of charge and RC branch::

    SoC_j' = -I / (3600 C_j)                      (I > 0 discharging; C_j in Ah)
    V_d,j' = -V_d,j / (R_d,j C_d,j) + I / C_d,j   (integrated exactly for I held over a step)
    V_OCV(SoC) = sum_{i=0..k} lambda_i SoC^i + lambda_ln SoC ln SoC     (0 ln 0 = 0)
    V_j = V_OCV(SoC_j) - V_d,j - R_j I,           V_pack = sum_j V_j

A healthy pack has C_j = C_0 SoH, R_j = R_int / n, R_d,j = R_d / n, C_d,j = n C_d (so the pack
obeys the contract's pack-level equations exactly: V_pack = n V_OCV - V_d - R_int I). A weak
cell differs in C_j, R_j and R_d,j (same time constant).

**OCV(SoC).** ``lambda`` is fitted (least squares with the equality V_OCV(1) = 4.20 V, the CC-CV
end-of-charge voltage, :func:`fit_ocv`) to the measured OCV table of a 4.2 V LiCoO2/graphite
Li-ion cell, the Samsung SDI EB535151VU (1500 mAh, CV charge 4.20 V, 25 degC): the
``samsung_ocv_cap_eb535151vu`` table of the Linux kernel (drivers/power/supply/
samsung-sdi-battery.c, "data from vendor boardfile board-janice-bm.c"), :data:`OCV_DATA`. It is
the cell chemistry of RC Li-Po packs (LiCoO2 cathode, graphite anode; the "polymer" is the gel
electrolyte/pouch). Cubic + ln term (k = 3): max |error| 38.7 mV over the 29 points (at SoC 0.99,
where the fit is pinned 22 mV above the table's rested 4.178 V at SoC 1), RMS 17 mV; the table
itself is not smooth (vendor fuel-gauge table). OCV(0) = 3.283 V, OCV(0.1) = 3.636 V, OCV(0.5) =
3.807 V, dOCV/dSoC >= 0.197 V. The fitted numbers are the defaults of
``ftcstack.config.BatteryConfig.ocv_coeffs/ocv_ln_coeff`` (tests/test_battery_model.py re-fits
and compares).

**Below empty.** The plant keeps drawing (the stack decides when to stop): SoC is reported
clipped at 0 while the cell's charge goes on to -1 % of its capacity, over which its OCV falls
linearly from OCV(0) to 0 V (the voltage collapses); it can go no lower (charge clipped there).
Charging (I < 0) is clipped at SoC 1.

**Internal resistance and RC branch.** R_int from the airframe (measured-pack class figures);
R_d, C_d default to Chen & Rincon-Mora's short-transient branch of their polymer cell at mid SoC
(R_TS = 0.04669 ohm, C_TS = 703.6 F against R_series = 0.07446 ohm) scaled to the pack:
R_d = R_int R_TS / R_series = 0.627 R_int, tau = R_TS C_TS = 32.9 s.

**Ageing (SoH).** With the airframe's f = ``capacity_fade_per_cycle`` and g =
``resistance_growth_per_cycle``, a pack of N cycles has SoH = 1 - f N and resistances
x (1 + g N) (the contract's rule). The installed pack's truth (``WorldConfig.battery``) may
differ: true SoH = soh (1 - f N) and every resistance (R_int, R_d) x (1 + g N_eq) with the
equivalent cycle count N_eq = (1 - SoH) / f (N_eq = N if f = 0): an aged pack is modelled as
one that lost capacity and gained resistance at the shipped rates (defaults f = 5e-4, g = 1.5e-3:
80 % capacity after 400 cycles, R x 1.6 there; assumed typical Li-Po cycle-life figures).

**Faults** (:meth:`LipoPack.set_weak_cell`, :meth:`LipoPack.capacity_loss`): a weak cell j of
capacity factor c has C_j x c and R_j, R_d,j x (1 + (g / f)(1 - c)) (the same capacity/resistance
rule as ageing; x (1 + 3 (1 - c)) with the defaults), C_d,j / that factor (tau unchanged); its SoC
fraction is kept. A sudden capacity loss of fraction v removes v of every cell's remaining charge
as if that share of the pack's parallel material dropped out: C_j x (1 - v), R_j, R_d,j / (1 - v),
SoC fractions unchanged. Clearing restores the nominal cells (SoC fractions kept).

The pack is truth: the stack only sees the power module's reading of V and I.
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.config import BatteryConfig

#: measured OCV (V) against remaining capacity (fraction) of the Samsung SDI EB535151VU cell
#: (4.2 V LiCoO2 Li-ion, 1500 mAh, 25 degC): Linux drivers/power/supply/samsung-sdi-battery.c,
#: samsung_ocv_cap_eb535151vu (vendor data, board-janice-bm.c). (SoC, V), SoC descending.
OCV_DATA: tuple[tuple[float, float], ...] = (
    (1.00, 4.178), (0.99, 4.148), (0.95, 4.105), (0.92, 4.078), (0.89, 4.057), (0.85, 4.013),
    (0.82, 3.988), (0.77, 3.962), (0.70, 3.920), (0.65, 3.891), (0.62, 3.874), (0.59, 3.839),
    (0.55, 3.816), (0.50, 3.798), (0.40, 3.778), (0.30, 3.764), (0.25, 3.743), (0.20, 3.711),
    (0.18, 3.691), (0.15, 3.685), (0.12, 3.680), (0.10, 3.662), (0.09, 3.638), (0.07, 3.593),
    (0.06, 3.566), (0.04, 3.497), (0.02, 3.405), (0.01, 3.352), (0.00, 3.300))
#: the cell's CC-CV end-of-charge voltage (the fit's value at SoC 1), V
OCV_FULL_V = 4.20
#: polynomial order k of the fit
OCV_FIT_ORDER = 3
#: stated max |fit - data| over OCV_DATA (V); tests/test_battery_model.py checks it
OCV_FIT_MAX_ERROR_V = 0.039
#: charge (fraction of capacity) a cell can give below SoC 0 while its voltage collapses
OVERDISCHARGE_SOC = 0.01

#: Chen & Rincon-Mora (2006) polymer cell at mid SoC: series and short-transient R, C
CHEN_R_SERIES_OHM = 0.07446
CHEN_R_TS_OHM = 0.04669
CHEN_C_TS_F = 703.6


def _ocv_basis(soc: np.ndarray, order: int) -> np.ndarray:
    s = np.asarray(soc, dtype=float)
    sl = np.where(s > 0.0, s * np.log(np.where(s > 0.0, s, 1.0)), 0.0)
    return np.column_stack([s ** i for i in range(order + 1)] + [sl])


def fit_ocv(data=OCV_DATA, order: int = OCV_FIT_ORDER, v_full: float | None = OCV_FULL_V
            ) -> tuple[tuple[float, ...], float]:
    """Least-squares fit of V = sum_{i<=order} lambda_i s^i + lambda_ln s ln s to ``data``
    ((SoC, V) pairs), with the equality V(1) = ``v_full`` (None: unconstrained), solved through
    the KKT system [[A^T A, a1], [a1^T, 0]] [lambda; mu] = [A^T v; v_full].
    Returns (lambda_0..lambda_order, lambda_ln)."""
    arr = np.asarray(data, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < order + 2:
        raise ValueError(f"fit_ocv: need at least {order + 2} (SoC, V) pairs")
    a = _ocv_basis(arr[:, 0], order)
    v = arr[:, 1]
    if v_full is None:
        x = np.linalg.lstsq(a, v, rcond=None)[0]
    else:
        a1 = _ocv_basis(np.array([1.0]), order)[0]
        n = a.shape[1]
        kkt = np.zeros((n + 1, n + 1))
        kkt[:n, :n] = a.T @ a
        kkt[:n, n] = a1
        kkt[n, :n] = a1
        x = np.linalg.solve(kkt, np.concatenate([a.T @ v, [v_full]]))[:n]
    return tuple(float(c) for c in x[:-1]), float(x[-1])


def ocv_cell_v(soc: float, coeffs, ln_coeff: float) -> float:
    """Cell OCV (V) at ``soc``: Horner on ``coeffs`` + ln_coeff soc ln soc; soc > 1 is held at
    1; below 0 (over-discharge, down to -OVERDISCHARGE_SOC) linear from OCV(0) to 0 V."""
    if soc <= 0.0:
        v0 = coeffs[0]
        f = 1.0 + soc / OVERDISCHARGE_SOC
        return v0 * f if f > 0.0 else 0.0
    if soc > 1.0:
        soc = 1.0
    v = 0.0
    for c in reversed(coeffs):
        v = v * soc + c
    return v + ln_coeff * soc * math.log(soc)


def pack_ageing(config: BatteryConfig, soh: float = 1.0, cycles: int | None = None
                ) -> tuple[float, float]:
    """(true SoH, resistance factor) of an installed pack (module doc, ageing):
    SoH = soh (1 - f N), factor = 1 + g N_eq, N_eq = (1 - SoH) / f (N if f = 0)."""
    n = config.cycles if cycles is None else int(cycles)
    f = float(config.capacity_fade_per_cycle)
    g = float(config.resistance_growth_per_cycle)
    soh_true = float(soh) * (1.0 - f * n)
    if not 0.05 <= soh_true <= 1.0:
        raise ValueError(f"battery SoH {soh_true:.3f} (soh {soh}, {n} cycles) outside [0.05, 1]")
    n_eq = (1.0 - soh_true) / f if f > 0.0 else float(n)
    return soh_true, 1.0 + g * n_eq


class LipoPack:
    """The pack (module doc). ``soc``: the string's SoC = its weakest cell's (clipped to
    [0, 1]); ``charge_drawn_c``: net charge drawn (C); ``soh``: present capacity / nominal.

    Args:
        config: the airframe's battery block (nominal pack, OCV coefficients, RC, ageing rates).
        initial_soc: start SoC of every cell (None: ``config.initial_soc``).
        soh, cycles: the installed pack's truth (see :func:`pack_ageing`).
    """

    def __init__(self, config: BatteryConfig, initial_soc: float | None = None, *,
                 soh: float = 1.0, cycles: int | None = None) -> None:
        self.config = config
        self.cells = n = int(config.cells)
        s0 = float(config.initial_soc if initial_soc is None else initial_soc)
        if not (math.isfinite(s0) and 0.0 <= s0 <= 1.0):
            raise ValueError(f"initial_soc must be in [0, 1], got {s0}")
        self.nominal_capacity_ah = float(config.capacity_mah) * 1e-3
        self.installed_soh, self._r_age = pack_ageing(config, soh, cycles)
        self._coeffs = tuple(float(c) for c in config.ocv_coeffs)
        self._ln = float(config.ocv_ln_coeff)
        r_int = float(config.internal_resistance_ohm)
        rd = float(config.rc_resistance_ohm)
        cd = float(config.rc_capacitance_f)
        self._tau_s = rd * cd                  # pack R_d C_d = cell R_d,j C_d,j (any j)
        self._r_cell0 = r_int / n * self._r_age
        self._rd_cell0 = rd / n * self._r_age
        self._x = [s0] * n                     # cell SoC (may dip to -OVERDISCHARGE_SOC)
        self._vd = [0.0] * n                   # cell RC voltage
        self._cap_f = [1.0] * n                # weak-cell capacity factor
        self._res_f = [1.0] * n                # weak-cell resistance factor
        self._loss = 1.0                       # capacity-loss factor (1 - v)
        self.weak_cells: dict[int, float] = {}
        self.capacity_lost_frac = 0.0
        self.charge_drawn_c = 0.0
        self._h_cached = -1.0
        self._decay = 1.0
        self._rebuild()

    # ------------------------------------------------------------------ configuration

    def _rebuild(self) -> None:
        n = self.cells
        c_as = self.nominal_capacity_ah * 3600.0 * self.installed_soh * self._loss
        rl = 1.0 / self._loss
        self._inv_cap = [1.0 / (c_as * self._cap_f[j]) for j in range(n)]     # 1 / (A s)
        self._r = [self._r_cell0 * self._res_f[j] * rl for j in range(n)]
        self._rd = [self._rd_cell0 * self._res_f[j] * rl for j in range(n)]
        self._r_pack = sum(self._r)
        # cells with the same parameters and state stay identical: integrate one per group
        groups: dict[tuple, list[int]] = {}
        for j in range(n):
            groups.setdefault((self._cap_f[j], self._res_f[j], self._x[j], self._vd[j]), []).append(j)
        self._groups = [(g[0], len(g), tuple(g)) for g in groups.values()]
        self._uniform = len(self._groups) == 1

    def set_weak_cell(self, cell: int, capacity_factor: float | None) -> None:
        """Cell ``cell`` (1..n) gets capacity x ``capacity_factor`` in (0, 1] and resistance x
        (1 + (g / f)(1 - c)) (module doc); None restores it."""
        if not 1 <= int(cell) <= self.cells:
            raise ValueError(f"no cell {cell} (1..{self.cells})")
        j = int(cell) - 1
        if capacity_factor is None:
            self.weak_cells.pop(int(cell), None)
            self._cap_f[j] = self._res_f[j] = 1.0
        else:
            c = float(capacity_factor)
            if not (math.isfinite(c) and 0.0 < c <= 1.0):
                raise ValueError(f"weak_cell: capacity factor must be in (0, 1], got {c}")
            f = float(self.config.capacity_fade_per_cycle)
            g = float(self.config.resistance_growth_per_cycle)
            ratio = g / f if f > 0.0 else 0.0
            self.weak_cells[int(cell)] = c
            self._cap_f[j] = c
            self._res_f[j] = 1.0 + ratio * (1.0 - c)
        self._rebuild()

    def capacity_loss(self, fraction: float | None) -> None:
        """Lose ``fraction`` in [0, 1) of the remaining charge at once (module doc); None or 0
        restores the capacity."""
        v = 0.0 if fraction is None else float(fraction)
        if not (math.isfinite(v) and 0.0 <= v < 1.0):
            raise ValueError(f"capacity_loss: fraction must be in [0, 1), got {v}")
        self.capacity_lost_frac = v
        self._loss = 1.0 - v
        self._rebuild()

    @property
    def has_fault(self) -> bool:
        return bool(self.weak_cells) or self.capacity_lost_frac > 0.0

    # ------------------------------------------------------------------ state

    @property
    def soc(self) -> float:
        s = min(self._x)
        return 0.0 if s < 0.0 else s

    @property
    def cell_soc(self) -> list[float]:
        """Per-cell SoC, clipped to [0, 1]."""
        return [0.0 if x < 0.0 else x for x in self._x]

    @property
    def capacity_ah(self) -> float:
        """The string's present capacity: its smallest cell's (Ah)."""
        return 1.0 / (3600.0 * max(self._inv_cap))

    @property
    def soh(self) -> float:
        """Present capacity / the airframe's nominal capacity."""
        return self.capacity_ah / self.nominal_capacity_ah

    @property
    def internal_resistance_ohm(self) -> float:
        """Pack series resistance R_int (true, with ageing and faults)."""
        return self._r_pack

    @property
    def rc_resistance_ohm(self) -> float:
        return sum(self._rd)

    @property
    def rc_time_constant_s(self) -> float:
        return self._tau_s

    @property
    def v_d(self) -> float:
        """Pack RC-branch voltage V_d (V)."""
        vd = self._vd
        if self._uniform:
            return self.cells * vd[0]
        return sum([m * vd[j] for j, m, _ in self._groups])

    def open_circuit_voltage(self) -> float:
        """sum_j OCV(SoC_j) (V)."""
        c, ln, x = self._coeffs, self._ln, self._x
        if self._uniform:
            return self.cells * ocv_cell_v(x[0], c, ln)
        return sum([m * ocv_cell_v(x[j], c, ln) for j, m, _ in self._groups])

    def affine(self) -> tuple[float, float]:
        """(v0, r0) with V_pack(I) = v0 - r0 I at the present state (one OCV evaluation per
        cell): v0 = OCV - V_d, r0 = R_int."""
        return self.open_circuit_voltage() - self.v_d, self._r_pack

    def terminal_voltage(self, current_a: float) -> float:
        """V_pack = sum_j (OCV(SoC_j) - V_d,j) - R_int I (I > 0 discharging), V."""
        v0, r0 = self.affine()
        return v0 - r0 * current_a

    def cell_voltages(self, current_a: float) -> np.ndarray:
        """True terminal voltage of each cell at ``current_a`` (V)."""
        c, ln = self._coeffs, self._ln
        return np.array([ocv_cell_v(x, c, ln) - vd - r * current_a
                         for x, vd, r in zip(self._x, self._vd, self._r)])

    def step(self, current_a: float, dt_s: float) -> None:
        """Hold ``current_a`` for ``dt_s``: SoC_j -= I dt / C_j (clipped to
        [-OVERDISCHARGE_SOC, 1]); V_d,j = V_d,j a + R_d,j I (1 - a), a = exp(-dt / tau)."""
        if dt_s != self._h_cached:
            self._h_cached = dt_s
            self._decay = math.exp(-dt_s / self._tau_s) if self._tau_s > 0.0 else 0.0
        a = self._decay
        q = current_a * dt_s
        self.charge_drawn_c += q
        lo = -OVERDISCHARGE_SOC
        b = current_a * (1.0 - a)
        if self._uniform:
            x = self._x[0] - q * self._inv_cap[0]
            x = lo if x < lo else (1.0 if x > 1.0 else x)
            vd = self._vd[0] * a + self._rd[0] * b
            n = self.cells
            self._x = [x] * n
            self._vd = [vd] * n
            return
        xs, vds = self._x, self._vd
        for j, _, members in self._groups:
            x = xs[j] - q * self._inv_cap[j]
            x = lo if x < lo else (1.0 if x > 1.0 else x)
            vd = vds[j] * a + self._rd[j] * b
            for k in members:
                xs[k] = x
                vds[k] = vd


__all__ = ["LipoPack", "OCV_DATA", "OCV_FULL_V", "OCV_FIT_ORDER", "OCV_FIT_MAX_ERROR_V",
           "OVERDISCHARGE_SOC", "fit_ocv", "ocv_cell_v", "pack_ageing"]
