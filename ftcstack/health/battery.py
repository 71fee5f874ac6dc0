"""Battery health monitor: SoC / V_d / SoH / R_int EKF, coulomb counting, end-of-discharge
prediction, warnings (battery prognosis and health management of Theilliol, Zhang, Chamseddine
et al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed").

Inputs: the power module's measured pack voltage V and current I (``BatteryReading``; I > 0
discharging) and the airframe's *nominal* battery (``BatteryConfig``), never the plant's truth.

Model (Chen & Rincon-Mora, IEEE Trans. Energy Conversion 2006), pack of ``cells`` in series::

    SoC' = -I / (3600 C_0 SoH)                   C_0 nominal new-pack capacity (Ah)
    V_d' = -V_d / (R_d C_d) + I / C_d            RC branch (pack)
    V    = cells OCV(SoC) - V_d - R_int I        OCV(s) = sum_i lambda_i s^i + lambda_ln s ln s

EKF (one step per new reading, dt = the readings' timestamp difference, ~10 ms), state
x = [SoC, V_d, SoH, R_int, delta], I the (trapezoidal) measured current over the step::

    SoC+   = SoC - k I / SoH,  k = dt / (3600 C_0)
    V_d+   = a V_d + R_d (1 - a) I,  a = exp(-dt / tau_d),  R_d = kappa R_int delta
    SoH+   = SoH + w_h,  R_int+ = R_int + w_r,  delta+ = delta + w_d       (slow random walks)
    F = I + [row SoC: (SoH) k I / SoH^2;  row V_d: (V_d) a - 1, (R_int) kappa delta g,
             (delta) kappa R_int g],  g = (1 - a) I
    H = [cells OCV'(SoC), -1, 0, -I, 0]

kappa = R_d / R_int and tau_d = R_d C_d are the airframe's: the RC branch is assumed to age with
the ohmic resistance and keep its time constant (the world's rule, vehicles/battery.py), delta
(prior 1 +- BAT_RD_STD0) absorbs a pack whose ratio differs: at a steady current SoC, SoH and
R_d are nearly interchangeable in the voltage, only current changes on the scale of tau_d
separate them, and an R_d tied to the well-observed R_int stays within a few percent.

SoH is estimated from *capacity*: it is the factor in the SoC equation, so it is seen through the
SoC swing the voltage shows against the charge the current sensor counts (a 5 % current gain
error therefore reads as SoH x 1.05; the SoC estimate is unaffected, which is why the EKF
survives that error and coulomb counting does not). R_int is observable from the fast part of
the voltage response to current changes (R_int I is instantaneous, V_d lags by tau_d);
``soh_resistance`` (attribute, not in the topic) is the resistance-based indicator beside it,
SoH_R = 1 - f (R_int / R_0 - 1) / g from the airframe's ageing rates (capacity fade f and
resistance growth g per cycle; it also reads any non-ageing resistance offset as age, so it is
reported, not fused). Readings that are NaN, out of physical range or go back in time are
ignored and counted (``rejected``); an innovation beyond the chi-square gate ``BAT_GATE`` is not
fused (``gated``); after ``GATE_RELEASE`` gated readings in a row (a sudden capacity loss) SoC is
re-acquired from the reading (OCV inverted at V + V_d + R_int I, 1-sigma ``REACQUIRE_STD``,
uncorrelated; ``reacquired`` counts them): a linearised update cannot cross the flat middle of
the OCV curve in one step. Initial SoC: BAT_SOC_INIT, or (-1) the OCV inverted at the first
reading's (V + R_int I) / cells (resting before arming, like PX4's voltage-based start); coulomb
counting ``soc_coulomb`` starts from the same value with the initial SoH and is never corrected.
A new :class:`BatteryHealth` is built every ``PUBLISH_EVERY`` readings and after each prediction
(building one costs ~10 us, the EKF step ~5 us).

Prediction (every ``PRED_PERIOD_S``, :mod:`ftcstack.health.battery_predict`): model-based at
constant power P (the mean of V I in flight: a running mean, then an EMA of time constant
``BAT_PRED_TAU``; or the planned current x the present voltage,
:meth:`BatteryMonitor.set_planned_load`), the cut-off at a load peak P + BAT_PRED_KSIG sigma_P
(sigma_P: std of the load about its 5 s mean, winsorised at 3 sigma so phase changes do not
count); or a SoC-trajectory fit of order 1 / 2 whose weighted R^2 must reach
``BAT_FIT_R2_MIN``.

``BAT_PRED_MODE`` chooses (0 model-based, the default: it uses the estimated SoH and R_int and
the physics of the end of discharge, where the voltage knee bends the SoC trajectory and the
fits cannot see it coming; it has the smallest endurance error in the seeded reference flights
of tests/unit/test_battery_monitor.py, new and aged packs). ``remaining_s`` = t_eod - now,
``endurance_s`` = t_eod - t_takeoff, ``rul_cycles`` = (SoH - BAT_SOH_EOL) / f.
``remaining_frac`` = (SoC - eod_soc) / (1 - eod_soc) clipped to [0, 1] (the usable charge left at
the present load, what BATTERY_STATUS reports); ``warning`` 0..3 from it against BAT_LOW_THR /
BAT_CRIT_THR / BAT_EMERGEN_THR (PX4 semantics: remaining below the threshold; while armed the
level only rises). The lift-off surge is not the flight's load: the load statistics of the first
``LOAD_SETTLE_S`` in the air are dropped then, and the warning level is not raised meanwhile
(an X8 draws ~110 A for a moment at lift-off).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from ftcstack.health.battery_faults import (FAULT_CELL_FAIL, FAULT_DEEP_DISCHARGE,
                                            FAULT_INCOMPATIBLE_VOLTAGE, FAULT_OVER_CURRENT,
                                            FAULT_OVER_TEMPERATURE, FAULT_SPIKES,
                                            FAULT_UNDER_TEMPERATURE, FaultEvidence)
from ftcstack.health.battery_model import MODEL_PARAMS, BatteryModel, with_overrides
from ftcstack.health.battery_predict import TrajectoryFit, time_to_cutoff
from ftcstack.params import ParamStage
from ftcstack.topics import BatteryHealth, BatteryReading

PRED_PERIOD_S = 1.0        # prediction (and trajectory-fit sample) period, s
PUBLISH_EVERY = 10         # a new BatteryHealth every this many readings (10 Hz at 100 Hz)
REACQUIRE_STD = 0.05       # SoC 1-sigma after a re-acquisition
GATE_RELEASE = 50          # gated readings in a row before SoC is re-acquired
LOAD_FAST_TAU_S = 5.0      # the load's fast fluctuations: deviations from a mean over this, s
LOAD_SIG0 = 0.02           # initial relative std of the load's fast fluctuations
LOAD_SETTLE_S = 5.0        # lift-off surge: load statistics restarted, warning not raised, this long after takeoff
SOC_EPS = 1e-4             # OCV derivative evaluated at SoC >= this (s ln s has slope -inf at 0)


#: the parameters of the initial state, in the order of BatteryMonitor._init
_INIT_PARAMS = ("BAT1_R_INTERNAL", "BAT_SOH_INIT", "BAT_SOC_INIT", "BAT_SOC_STD0",
                "BAT_SOH_STD0", "BAT_R_STD0", "BAT_RD_STD0")
#: what configure derives (besides the model), for derived_state
_DERIVED = ("_cells", "_c0_as", "_v_cut", "_i_max", "_i_over", "_v_lo", "_v_hi", "_r_var",
            "_i_noise", "_q_h", "_q_r", "_q_d", "_kappa", "_tau_d", "_coeffs_rev", "_vd_var",
            "_gate", "_pred_mode", "_pred_tau", "_k_sig", "_r2_min", "_thr", "_cell_imb",
            "_soh_eol", "_init")


class BatteryMonitor(ParamStage):
    """SoC/SoH EKF, coulomb counting and endurance prediction (module docstring).

    ``step`` is called every tick; a ``None`` reading returns :attr:`last`. Counters:
    ``rejected`` (readings ignored as invalid), ``gated`` (innovations not fused), ``fused``.
    """

    PARAMS: ClassVar[tuple[str, ...]] = MODEL_PARAMS + (
        "BAT1_R_INTERNAL", "BAT_SOC_INIT", "BAT_SOC_STD0", "BAT_SOH_INIT", "BAT_SOH_STD0",
        "BAT_SOH_RW", "BAT_SOH_EOL", "BAT_R_STD0", "BAT_RD_STD0", "BAT_R_RW", "BAT_VD_STD",
        "BAT_V_NOISE", "BAT_I_NOISE", "BAT_GATE", "BAT_PRED_MODE", "BAT_PRED_TAU",
        "BAT_PRED_KSIG", "BAT_FIT_R2_MIN", "BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR",
        "BAT_CELL_IMB")

    def __init__(self, model: BatteryModel, params: Mapping[str, float]) -> None:
        """``model``: the airframe's nominal pack (the BAT1_* overrides are applied by
        :meth:`configure`)."""
        self._nominal = model
        self.model = with_overrides(model, params)
        self.rejected = 0
        self.gated = 0
        self.fused = 0
        self.reacquired = 0
        self._gated_run = 0
        self._planned_current_a: float | None = None
        self._t_prev_us = -1
        self._i_prev = 0.0
        self._initialised = False
        # state and covariance (10 unique entries)
        self.x_soc = math.nan
        self.x_vd = 0.0
        self.x_soh = 1.0
        self.x_r = model.r_present_ohm
        self.x_dl = 1.0
        self._p: tuple[float, ...] = (0.0,) * 15
        self.soc_coulomb = math.nan
        self._soc0 = math.nan
        self._soh0 = 1.0
        self.consumed_ah = 0.0
        self.consumed_wh = 0.0
        # load and prediction
        self._t_takeoff_us = -1
        self._load_settled = False
        self._settling = False
        self._t_last_pred_us = -(1 << 62)
        self._p_load_w = math.nan
        self._p_var = 0.0
        self._p_fast = math.nan
        self._t_load_s = 0.0
        self._v_filt = math.nan
        self.eod_soc = math.nan
        self.remaining_s = math.nan
        self.model_remaining_s = math.nan
        self.fit_remaining_s = {1: math.nan, 2: math.nan}
        self.fit_r2 = {1: math.nan, 2: math.nan}
        self.fit_order_used = 0
        self._fit = TrajectoryFit()
        self._warning = 0
        self._armed = False
        self._faults = FaultEvidence()
        self._pub_count = 0
        self._cells_nan = np.full(model.cells, np.nan)
        self._grid_s = np.linspace(0.0, 1.0, 501)
        ocv = np.maximum.accumulate(self.model.ocv_cell_array(self._grid_s))   # monotone for inversion
        self._grid_ocv = ocv + np.arange(ocv.size) * 1e-9                      # strictly increasing
        self.configure(params)
        self.last = self._publish(0, math.nan, math.nan, self._cells_nan)

    @classmethod
    def from_airframe(cls, airframe: Any, params: Mapping[str, float]) -> "BatteryMonitor":
        return cls(BatteryModel.from_airframe(airframe), params)

    # ------------------------------------------------------------------ parameters
    def configure(self, params: Mapping[str, float]) -> None:
        """The pack with the BAT1_* overrides (an inconsistent set keeps the airframe's pack)
        and the EKF / prediction / warning constants derived from it and the BAT_* values."""
        try:
            self.model = m = with_overrides(self._nominal, params)
        except ValueError:
            self.model = m = self._nominal
        p = params
        self._cells = float(m.cells)
        self._c0_as = 3600.0 * m.capacity_ah
        self._v_cut = m.cells * m.cell_v_empty
        self._i_max = 2.0 * m.c_rating * m.capacity_ah        # beyond twice the C rating: absurd
        self._i_over = m.c_rating * m.capacity_ah
        self._v_lo = m.cells * 2.0
        self._v_hi = m.cells * max(4.5, m.cell_v_full + 0.3)
        self._r_var = float(p["BAT_V_NOISE"]) ** 2
        self._i_noise = float(p["BAT_I_NOISE"])
        self._q_h = float(p["BAT_SOH_RW"]) ** 2
        self._q_r = (float(p["BAT_R_RW"]) * max(m.r_present_ohm, 1e-3)) ** 2
        self._q_d = float(p["BAT_R_RW"]) ** 2
        self._kappa = m.rc_resistance_ohm / m.r_int_ohm if m.r_int_ohm > 0 else 0.0
        self._tau_d = m.rc_resistance_ohm * m.rc_capacitance_f    # kept as the pack ages
        self._coeffs_rev = tuple(reversed(m.ocv_coeffs))
        self._vd_var = float(p["BAT_VD_STD"]) ** 2
        self._gate = float(p["BAT_GATE"])
        self._pred_mode = int(float(p["BAT_PRED_MODE"]))
        self._pred_tau = float(p["BAT_PRED_TAU"])
        self._k_sig = float(p["BAT_PRED_KSIG"])
        self._r2_min = float(p["BAT_FIT_R2_MIN"])
        self._thr = (float(p["BAT_LOW_THR"]), float(p["BAT_CRIT_THR"]),
                     float(p["BAT_EMERGEN_THR"]))
        self._cell_imb = float(p["BAT_CELL_IMB"])
        self._soh_eol = float(p["BAT_SOH_EOL"])
        # the initial state and its 1-sigma (used at the first valid reading)
        self._init = tuple(float(p[n]) for n in _INIT_PARAMS)

    def derived_state(self) -> dict[str, Any]:
        return {"model": dataclasses.asdict(self.model),
                **{n: getattr(self, n) for n in _DERIVED}}

    # ------------------------------------------------------------------ inputs
    def set_planned_load(self, current_a: float | None) -> None:
        """Planned mean current (A, at the present voltage) for the model-based prediction; its
        power is held constant. None = use the measured recent load. Non-finite / <= 0 = None."""
        if current_a is None or not math.isfinite(current_a) or current_a <= 0.0:
            self._planned_current_a = None
        else:
            self._planned_current_a = float(current_a)
        self._t_last_pred_us = -(1 << 62)                      # predict at the next reading

    def ocv_inverse_soc(self, cell_ocv_v: float) -> float:
        """SoC whose cell OCV is ``cell_ocv_v`` (monotone table inversion, clipped to [0, 1])."""
        return float(np.interp(cell_ocv_v, self._grid_ocv, self._grid_s))

    def _valid(self, v: float, i: float) -> bool:
        """Finite, pack voltage within [2.0, max(4.5, V_charged + 0.3)] V per cell, current within
        [-0.1, 2] x the C-rating current (a larger reading is a sensor fault, not the pack)."""
        if not (math.isfinite(v) and math.isfinite(i)):
            return False
        if not (self._v_lo <= v <= self._v_hi):
            return False
        return -0.1 * self._i_over <= i <= self._i_max

    # ------------------------------------------------------------------ the tick
    def step(self, now_us: int, reading: BatteryReading | None, armed: bool,
             in_air: bool) -> BatteryHealth:
        """One tick: EKF on a new reading, prediction every PRED_PERIOD_S, the published
        :class:`BatteryHealth` (``self.last``, unchanged on ticks without a reading)."""
        if in_air and self._t_takeoff_us < 0:
            self._t_takeoff_us = now_us
        self._armed = armed
        if reading is None:
            return self.last
        try:
            t_us = int(reading.timestamp_us)
            v, i = float(reading.voltage_v), float(reading.current_a)
            ok = self._valid(v, i)
        except (AttributeError, TypeError, ValueError, OverflowError):
            ok, t_us, v, i = False, -1, math.nan, math.nan
        if not ok or t_us <= self._t_prev_us:
            self.rejected += 1
            self._faults.seen[FAULT_SPIKES] = now_us * 1e-6
            return self.last
        if not self._initialised:
            if not self._initialise(t_us, v, i, armed):
                return self.last
            return self._finish(now_us, t_us, v, i, reading, in_air, force=True)
        dt = (t_us - self._t_prev_us) * 1e-6
        i_avg = 0.5 * (i + self._i_prev)
        self._t_prev_us = t_us
        self._i_prev = i
        # bookkeeping: consumed charge / energy, coulomb counting
        dq = i_avg * dt / 3600.0
        self.consumed_ah += dq
        self.consumed_wh += dq * v
        self.soc_coulomb = self._soc0 - self.consumed_ah * 3600.0 / (self._c0_as * self._soh0)
        self._ekf(dt, i_avg, v, i)
        # recent load (power), in flight. The lift-off surge (spool-up, the climb's first
        # second: a 2.8 kg X8 draws ~110 A for a moment) is not the flight's load: the
        # statistics gathered over the first LOAD_SETTLE_S in the air are dropped then (the
        # prediction goes on meanwhile, its warning level is not raised, see _publish)
        self._settling = in_air and now_us - self._t_takeoff_us < LOAD_SETTLE_S * 1e6
        if in_air and not self._settling and not self._load_settled:
            self._load_settled = True
            self._p_load_w = math.nan                            # restart from the next sample
        if in_air:
            p_now = v * i
            if self._p_load_w != self._p_load_w:                 # NaN: first in-air sample
                self._p_load_w = self._p_fast = p_now
                self._t_load_s = 0.0
                self._p_var = (LOAD_SIG0 * p_now) ** 2
            else:
                self._t_load_s += dt                              # running mean, then EMA
                tau = min(self._pred_tau, self._t_load_s)
                self._p_load_w += (p_now - self._p_load_w) * min(1.0, dt / tau)
                self._p_fast += (p_now - self._p_fast) * min(1.0, dt / LOAD_FAST_TAU_S)
                dp = p_now - self._p_fast
                dp2 = min(dp * dp, 9.0 * self._p_var)           # winsorised at 3 sigma: phase changes
                self._p_var += (dp2 - self._p_var) * min(1.0, dt / self._pred_tau)
        vf = self._v_filt                                        # 1 s mean voltage (planned load)
        self._v_filt = v if vf != vf else vf + (v - vf) * min(1.0, dt)
        return self._finish(now_us, t_us, v, i, reading, in_air, force=False)

    def _initialise(self, t_us: int, v: float, i: float, armed: bool) -> bool:
        """First valid reading: SoC from BAT_SOC_INIT, or OCV^-1 of the resting voltage
        (V + R_int I) / cells; SoH from BAT_SOH_INIT or the airframe's cycle count."""
        m = self.model
        r_user, soh0, soc0, sd_s, sd_h, sd_r0, sd_d = self._init
        self.x_r = r_user if r_user >= 0.0 else m.r_present_ohm
        self.x_soh = soh0 if soh0 > 0.0 else m.soh_present
        if soc0 < 0.0:
            cell_v = (v + self.x_r * i) / m.cells
            soc0 = self.ocv_inverse_soc(cell_v)
            if not (m.cell_v_empty - 0.8 <= cell_v <= m.cell_v_full + 0.15):
                self._faults.latched |= FAULT_INCOMPATIBLE_VOLTAGE
        self.x_soc = soc0
        self.x_vd = self.x_rd * i
        sd_r = sd_r0 * max(self.x_r, 1e-3)
        z = 0.0
        self._p = (sd_s * sd_s, z, z, z, z, self._vd_var + (sd_d * self.x_rd * i) ** 2, z, z, z,
                   sd_h * sd_h, z, z, sd_r * sd_r, z, sd_d * sd_d)
        self._soc0 = soc0
        self._soh0 = self.x_soh
        self.soc_coulomb = soc0
        self._t_prev_us = t_us
        self._i_prev = i
        self._v_filt = v
        self._initialised = True
        return True

    def _ekf(self, dt: float, i_avg: float, v: float, i: float) -> None:
        """Predict over dt with the mean current, update with (v, i). Plain floats, analytic
        Jacobians (module docstring); P is kept as its 15 unique entries."""
        x = (self.x_soc, self.x_vd, self.x_soh, self.x_r, self.x_dl)
        x, p = self._ekf_predict(dt, i_avg, x, self._p)
        (s, vd, h, r, dl), p = self._ekf_update(v, i, x, p)
        (pss, psv, psh, psr, psd, pvv, pvh, pvr, pvd, phh, phr, phd, prr, prd, pdd) = p
        # keep the state physical and P's diagonal positive
        self.x_soc = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        self.x_vd = vd
        self.x_soh = 0.05 if h < 0.05 else (2.0 if h > 2.0 else h)
        self.x_r = 0.0 if r < 0.0 else r
        self.x_dl = 0.05 if dl < 0.05 else dl
        self._p = (pss if pss > 1e-12 else 1e-12, psv, psh, psr, psd,
                   pvv if pvv > 1e-12 else 1e-12, pvh, pvr, pvd,
                   phh if phh > 1e-12 else 1e-12, phr, phd,
                   prr if prr > 1e-16 else 1e-16, prd, pdd if pdd > 1e-16 else 1e-16)

    def _ekf_predict(self, dt: float, i_avg: float, x: tuple[float, ...], p: tuple[float, ...]
                     ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The EKF's prediction over dt with the mean current ``i_avg``: (x, P)."""
        s, vd, h, r, dl = x
        kap = self._kappa
        rd = kap * r * dl                        # R_d = kappa R_int delta
        (pss, psv, psh, psr, psd, pvv, pvh, pvr, pvd, phh, phr, phd, prr, prd, pdd) = p
        # ---- predict: s+ = s - k I / h,  vd+ = a vd + rd (1 - a) I
        a = math.exp(-dt / self._tau_d) if self._tau_d > 0.0 else 0.0
        k = dt / self._c0_as
        s = s - k * i_avg / h
        g = (1.0 - a) * i_avg
        vd = a * vd + rd * g
        gr = kap * dl * g                        # d vd+ / d R_int
        gd = kap * r * g                         # d vd+ / d delta
        f = k * i_avg / (h * h)                  # d s+ / d h
        pss, psv, psh, psr, psd = (
            pss + 2.0 * f * psh + f * f * phh + (k * self._i_noise / h) ** 2,
            a * (psv + f * pvh) + gr * (psr + f * phr) + gd * (psd + f * phd),
            psh + f * phh,
            psr + f * phr,
            psd + f * phd)
        pvv, pvh, pvr, pvd = (
            a * a * pvv + gr * gr * prr + gd * gd * pdd
            + 2.0 * (a * gr * pvr + a * gd * pvd + gr * gd * prd)
            + self._vd_var * (1.0 - a * a),
            a * pvh + gr * phr + gd * phd,
            a * pvr + gr * prr + gd * prd,
            a * pvd + gr * prd + gd * pdd)
        phh += self._q_h * dt
        prr += self._q_r * dt
        pdd += self._q_d * dt
        return (s, vd, h, r, dl), (pss, psv, psh, psr, psd, pvv, pvh, pvr, pvd, phh, phr, phd,
                                   prr, prd, pdd)

    def _ekf_update(self, v: float, i: float, x: tuple[float, ...], p: tuple[float, ...]
                    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The EKF's update with the reading (v, i) (H = [c, -1, 0, -i, 0]), unless the
        chi-square gate BAT_GATE rejects it (then SoC may be re-acquired): (x, P)."""
        s, vd, h, r, dl = x
        (pss, psv, psh, psr, psd, pvv, pvh, pvr, pvd, phh, phr, phd, prr, prd, pdd) = p
        # ---- update: V = cells OCV(s) - vd - r i,  H = [c, -1, 0, -i, 0]
        m = self.model
        sc = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        ocv = 0.0
        docv = 0.0
        for lam in self._coeffs_rev:             # Horner for value and derivative
            docv = docv * sc + ocv
            ocv = ocv * sc + lam
        sd = sc if sc > SOC_EPS else SOC_EPS
        lnsd = math.log(sd)
        if sc > 0.0:
            ocv += m.ocv_ln_coeff * sc * lnsd
        docv += m.ocv_ln_coeff * (lnsd + 1.0)
        c = self._cells * docv
        y = v - (self._cells * ocv - vd - r * i)
        us = c * pss - psv - i * psr
        uv = c * psv - pvv - i * pvr
        uh = c * psh - pvh - i * phr
        ur = c * psr - pvr - i * prr
        ud = c * psd - pvd - i * prd
        sden = c * us - uv - i * ur + self._r_var
        if y * y > self._gate * sden:
            self.gated += 1
            self._gated_run += 1
            if self._gated_run >= GATE_RELEASE:      # persistent: SoC jumped (capacity loss):
                # re-acquire SoC from this reading (OCV inverted), re-opened and uncorrelated
                s = self.ocv_inverse_soc((v + vd + r * i) / self._cells)
                pss = REACQUIRE_STD ** 2
                psv = psh = psr = psd = 0.0
                self._gated_run = 0
                self.reacquired += 1
            self._faults.seen[FAULT_SPIKES] = self._t_prev_us * 1e-6
        else:
            self._gated_run = 0
            gk = y / sden
            s += us * gk
            vd += uv * gk
            h += uh * gk
            r += ur * gk
            dl += ud * gk
            inv = 1.0 / sden
            pss -= us * us * inv
            psv -= us * uv * inv
            psh -= us * uh * inv
            psr -= us * ur * inv
            psd -= us * ud * inv
            pvv -= uv * uv * inv
            pvh -= uv * uh * inv
            pvr -= uv * ur * inv
            pvd -= uv * ud * inv
            phh -= uh * uh * inv
            phr -= uh * ur * inv
            phd -= uh * ud * inv
            prr -= ur * ur * inv
            prd -= ur * ud * inv
            pdd -= ud * ud * inv
            self.fused += 1
        return (s, vd, h, r, dl), (pss, psv, psh, psr, psd, pvv, pvh, pvr, pvd, phh, phr, phd,
                                   prr, prd, pdd)

    # ------------------------------------------------------------------ prediction
    def _load_power_w(self) -> float:
        if self._planned_current_a is not None:
            v = self._v_filt if self._v_filt == self._v_filt else self._v_cut
            return self._planned_current_a * v
        return self._p_load_w

    def _predict(self, now_us: int, in_air: bool) -> None:
        p_w = self._load_power_w()
        if not (p_w == p_w) or p_w <= 0.0:
            # no load known yet: eod at the present current, no time prediction
            i = max(self._i_prev, 0.0)
            r_tot = self.x_r + self.x_rd
            self.eod_soc = self.ocv_inverse_soc((self._v_cut + r_tot * i) / self.model.cells)
            self.remaining_s = self.model_remaining_s = math.nan
            return
        p_peak = p_w + self._k_sig * math.sqrt(self._p_var) if self._planned_current_a is None else p_w
        eod, t_model = time_to_cutoff(self.model, self._v_cut, self._c0_as, self.x_soc, self.x_soh,
                                      self.x_r + self.x_rd, p_w, p_peak, self.ocv_inverse_soc)
        self.eod_soc = eod
        self.model_remaining_s = t_model
        if in_air and self._t_takeoff_us >= 0:
            t_rel = (now_us - self._t_takeoff_us) * 1e-6
            self._fit.add(t_rel, self.x_soc, self._p[0])
            for order in (1, 2):
                self.fit_r2[order], self.fit_remaining_s[order] = self._fit.fit(order, t_rel, eod)
        mode = self._pred_mode
        used, rem = 0, t_model
        if mode in (1, 2):
            r2, t_fit = self.fit_r2[mode], self.fit_remaining_s[mode]
            if r2 == r2 and r2 >= self._r2_min and t_fit == t_fit:
                used, rem = mode, t_fit
        self.fit_order_used = used
        self.remaining_s = rem

    # ------------------------------------------------------------------ output
    def _finish(self, now_us: int, t_us: int, v: float, i: float, reading: BatteryReading,
                in_air: bool, force: bool) -> BatteryHealth:
        t_s = now_us * 1e-6
        if now_us - self._t_last_pred_us >= PRED_PERIOD_S * 1e6:
            self._t_last_pred_us = now_us
            self._predict(now_us, in_air)
            m = self.model
            self._faults.check(t_s, v, i, reading, self._i_over, self._v_cut, m.cells,
                               m.cell_v_empty, self._cell_imb)
            force = True
        self._pub_count += 1
        if not force and self._pub_count < PUBLISH_EVERY:
            return self.last
        self._pub_count = 0
        cells = reading.cell_voltages_v
        self.last = self._publish(now_us, v, i, cells)
        return self.last

    def fault_bitmask(self, t_s: float) -> int:
        return self._faults.bitmask(t_s)

    @property
    def x_rd(self) -> float:
        """R_d in use: kappa R_int delta (kappa = the airframe's R_d / R_int: the branch ages with
        the ohmic resistance, delta its own correction)."""
        return self._kappa * self.x_r * self.x_dl

    @property
    def soh_resistance(self) -> float:
        """Resistance-based SoH indicator 1 - f (R_int / R_0 - 1) / g (NaN without ageing rates)."""
        m = self.model
        if m.capacity_fade_per_cycle <= 0 or m.resistance_growth_per_cycle <= 0 or m.r_int_ohm <= 0:
            return math.nan
        growth = self.x_r / m.r_int_ohm - 1.0
        return 1.0 - m.capacity_fade_per_cycle * growth / m.resistance_growth_per_cycle

    def _publish(self, now_us: int, v: float, i: float, cells: np.ndarray) -> BatteryHealth:
        soc, eod = self.x_soc, self.eod_soc
        if soc == soc:
            e = eod if eod == eod else 0.0
            frac = (soc - e) / (1.0 - e) if e < 1.0 else 0.0
            frac = 0.0 if frac < 0.0 else (1.0 if frac > 1.0 else frac)
            low, crit, emerg = self._thr
            level = 3 if frac < emerg else 2 if frac < crit else 1 if frac < low else 0
            # armed: the level only rises (no flicker with the load), not at all while the
            # lift-off surge settles (LOAD_SETTLE_S); disarmed: follows
            if not self._armed or (level > self._warning and not self._settling):
                self._warning = level
        else:
            frac = math.nan
        rem = self.remaining_s
        if rem == rem and self._t_takeoff_us >= 0:
            endurance = (now_us - self._t_takeoff_us) * 1e-6 + rem
        else:
            endurance = rem
        fade = self.model.capacity_fade_per_cycle
        rul = max(0.0, (self.x_soh - self._soh_eol) / fade) if fade > 0 and soc == soc else math.nan
        pss, phh = self._p[0], self._p[9]
        return BatteryHealth(
            timestamp_us=int(now_us), voltage_v=v, current_a=i,
            cell_voltages_v=cells if isinstance(cells, np.ndarray) else self._cells_nan,
            soc=soc, soc_std=math.sqrt(pss) if soc == soc else math.nan,
            soc_coulomb=self.soc_coulomb, v_d_v=self.x_vd, soh=self.x_soh,
            soh_std=math.sqrt(phh) if soc == soc else math.nan, r_int_ohm=self.x_r,
            consumed_mah=self.consumed_ah * 1000.0, consumed_wh=self.consumed_wh,
            endurance_s=endurance, remaining_s=rem, eod_soc=eod, fit_order=self.fit_order_used,
            fit_r2=self.fit_r2[self.fit_order_used] if self.fit_order_used else self.fit_r2[1],
            rul_cycles=rul, remaining_frac=frac, warning=self._warning,
            fault_bitmask=self.fault_bitmask(now_us * 1e-6))


__all__ = ["BatteryModel", "BatteryMonitor", "FAULT_DEEP_DISCHARGE", "FAULT_SPIKES",
           "FAULT_CELL_FAIL", "FAULT_OVER_CURRENT", "FAULT_OVER_TEMPERATURE",
           "FAULT_UNDER_TEMPERATURE", "FAULT_INCOMPATIBLE_VOLTAGE"]
