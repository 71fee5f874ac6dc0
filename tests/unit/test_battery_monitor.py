"""Battery health monitor (ftcstack/health/battery.py) against a reference simulation.

The reference pack is simulated here, independently of vehicles/battery.py, with the
Chen & Rincon-Mora equivalent-circuit equations and *true* parameters that differ from the nominal ones the monitor is
given (capacity, R_int, R_d, C_d, a small OCV offset; an aged pack: SoH 0.8 with its resistance
grown). The load is a multirotor's: constant electrical power per flight phase (the current
rises as the pack sags), a takeoff spike, hover / cruise steps, slow variations and control
noise. The power module adds white noise (0.02 V, 0.05 A) and, where said, a current gain error.

OCV: the per-cell curve is the common hobby Li-Po resting-voltage chart (4.20 V at 100 % ..
3.27 V at 0 %, 5 % steps, as published in e.g. the RC Groups / Bonka "LiPo voltage chart"),
fitted here by least squares with the contract's form sum_{i<=5} lambda_i s^i + lambda_ln s ln s
(rms 6 mV, monotone).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pytest

from ftcstack.health.battery import (FAULT_CELL_FAIL, FAULT_DEEP_DISCHARGE, FAULT_OVER_CURRENT,
                                     FAULT_SPIKES, BatteryModel, BatteryMonitor)
from ftcstack.params import ParamRouter, ParamStore
from ftcstack.topics import BatteryReading

_CHART_SOC = np.arange(100, -1, -5) / 100.0
_CHART_V = np.array([4.20, 4.15, 4.11, 4.08, 4.02, 3.98, 3.95, 3.91, 3.87, 3.85, 3.84, 3.82, 3.80,
                     3.79, 3.77, 3.75, 3.73, 3.71, 3.69, 3.61, 3.27])


def _sln(s: np.ndarray) -> np.ndarray:
    return np.where(s > 0, s * np.log(np.maximum(s, 1e-300)), 0.0)


def _fit_ocv(order: int = 5) -> tuple[tuple[float, ...], float]:
    a = np.column_stack([_CHART_SOC ** i for i in range(order + 1)] + [_sln(_CHART_SOC)])
    c, *_ = np.linalg.lstsq(a, _CHART_V, rcond=None)
    return tuple(float(x) for x in c[:-1]), float(c[-1])


OCV_COEFFS, OCV_LN = _fit_ocv()
CELLS = 4
CAP_AH = 6.2
R0 = 0.020          # pack, new
RD = 0.012          # RC branch, pack
CD = 2500.0         # F (tau 30 s)
FADE = 0.0005       # SoH lost per cycle (0.8 at 400 cycles)
GROWTH = 0.002      # R_int x (1 + g N) (x 1.8 at 400 cycles)


def nominal_model(**kw) -> BatteryModel:
    args = dict(cells=CELLS, capacity_ah=CAP_AH, r_int_ohm=R0, rc_resistance_ohm=RD,
                rc_capacitance_f=CD, ocv_coeffs=OCV_COEFFS, ocv_ln_coeff=OCV_LN, cell_v_empty=3.5,
                cell_v_full=4.2, c_rating=25.0, capacity_fade_per_cycle=FADE,
                resistance_growth_per_cycle=GROWTH, cycles=0)
    args.update(kw)
    return BatteryModel(**args)


def ocv_cell(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    v = 0.0
    for lam in reversed(OCV_COEFFS):
        v = v * s + lam
    return v + (OCV_LN * s * math.log(s) if s > 0 else 0.0)


@dataclass
class Truth:
    """True pack parameters of the reference simulation. As in the plant (vehicles/battery.py)
    the RC branch keeps its time constant and ages with R_int; here both resistances and the
    ratio R_d / R_int are also off the nominal values."""

    soh: float = 0.97
    r_int: float = R0 * 1.15
    r_d: float = RD * 1.25
    tau_d: float = RD * CD
    ocv_offset_cell_v: float = 0.004
    soc0: float = 0.95

    @classmethod
    def aged(cls, soh: float = 0.8) -> "Truth":
        """SoH 0.8 and every resistance x (1 + g N) at the equivalent cycle count (1 - SoH) / f."""
        age = 1.0 + GROWTH * (1.0 - soh) / FADE
        return cls(soh=soh, r_int=R0 * 1.15 * age, r_d=RD * 1.25 * age)


@dataclass
class Flight:
    t: np.ndarray          # s
    v_meas: np.ndarray
    i_meas: np.ndarray
    soc: np.ndarray        # true
    v_true: np.ndarray
    i_true: np.ndarray
    armed: np.ndarray
    in_air: np.ndarray
    t_takeoff: float
    t_cut: float           # true end of discharge: loaded terminal voltage reaches the cut-off
    soh: float


def simulate(truth: Truth, rate_hz: float = 25.0, seed: int = 1, p_cruise_w: float = 250.0,
             i_gain: float = 1.0, t_ground: float = 5.0, t_max: float = 3600.0,
             v_noise: float = 0.02, i_noise: float = 0.05) -> Flight:
    """Constant-power multirotor flight from ``t_ground`` until the true loaded terminal voltage
    reaches cells x 3.5 V, then 2 s more. dt = 1 / rate_hz, truth integrated at the same step."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    n = int(t_max * rate_hz)
    cap_as = 3600.0 * CAP_AH * truth.soh
    a = math.exp(-dt / truth.tau_d)
    v_cut = CELLS * 3.5
    # load profile (W): ground avionics, takeoff spike, climb, hover/cruise with steps + noise
    t = np.arange(n) * dt
    steps = rng.uniform(-0.04, 0.04, size=int(t_max / 120) + 2)
    ar = np.zeros(n)
    e = rng.standard_normal(n)
    phi = math.exp(-dt / 0.5)
    for k in range(1, n):
        ar[k] = phi * ar[k - 1] + math.sqrt(1 - phi * phi) * e[k]
    noise_v, noise_i = rng.standard_normal(n), rng.standard_normal(n)
    soc, vd = truth.soc0, 0.0
    out = {k: np.empty(n) for k in ("v", "i", "soc", "vm", "im")}
    k_end = n
    t_cut = math.nan
    t_to = t_ground + 1.0
    for k in range(n):
        tk = t[k]
        tf = tk - t_to
        if tk < t_ground + 1.0:
            p = None                                   # disarmed / spool-up: avionics current
        elif tf < 3.0:
            p = 1.6 * p_cruise_w                       # takeoff spike
        elif tf < 15.0:
            p = 1.15 * p_cruise_w                      # climb
        elif tf < 60.0:
            p = 0.9 * p_cruise_w                       # hover
        else:
            p = p_cruise_w * (1.0 + steps[int(tf // 120)] + 0.03 * math.sin(2 * math.pi * tf / 300.0))
        e_oc = CELLS * (ocv_cell(soc) + truth.ocv_offset_cell_v) - vd
        if p is None:
            i = 0.6
        else:
            p *= 1.0 + 0.03 * ar[k]
            r = truth.r_int
            disc = e_oc * e_oc - 4.0 * r * p
            i = (e_oc - math.sqrt(max(disc, 0.0))) / (2.0 * r)
        v = e_oc - truth.r_int * i
        out["v"][k], out["i"][k], out["soc"][k] = v, i, soc
        out["vm"][k] = v + v_noise * noise_v[k]
        out["im"][k] = i * i_gain + i_noise * noise_i[k]
        if p is not None and v <= v_cut and math.isnan(t_cut):
            t_cut = tk
            k_end = min(n, k + int(2 * rate_hz))
        if k + 1 >= k_end:
            k_end = k + 1
            break
        soc -= i * dt / cap_as
        vd = a * vd + truth.r_d * (1 - a) * i
    sl = slice(0, k_end)
    armed = t[sl] >= t_ground
    in_air = t[sl] >= t_to
    return Flight(t[sl], out["vm"][sl], out["im"][sl], out["soc"][sl], out["v"][sl], out["i"][sl],
                  armed, in_air, t_to, t_cut, truth.soh)


def run_monitor(mon: BatteryMonitor, fl: Flight, every: int = 1) -> dict[str, np.ndarray]:
    """Feed the flight's readings; sample the published estimates at each reading."""
    n = len(fl.t)
    rec = {k: np.full(n, np.nan) for k in ("soc", "soc_std", "cc", "soh", "r", "rem", "end", "eod",
                                           "frac", "warn", "fit1", "fit2", "model")}
    nan_cells = np.full(CELLS, np.nan)
    for k in range(n):
        t_us = int(round(fl.t[k] * 1e6))
        r = BatteryReading(t_us, float(fl.v_meas[k]), float(fl.i_meas[k]), nan_cells, math.nan)
        h = mon.step(t_us, r, bool(fl.armed[k]), bool(fl.in_air[k]))
        if k % every == 0:
            rec["soc"][k], rec["soc_std"][k], rec["cc"][k] = h.soc, h.soc_std, h.soc_coulomb
            rec["soh"][k], rec["r"][k] = h.soh, h.r_int_ohm
            rec["rem"][k], rec["end"][k] = h.remaining_s, h.endurance_s
            rec["eod"][k], rec["frac"][k], rec["warn"][k] = h.eod_soc, h.remaining_frac, h.warning
            rec["fit1"][k], rec["fit2"][k] = mon.fit_remaining_s[1], mon.fit_remaining_s[2]
            rec["model"][k] = mon.model_remaining_s
    return rec


# --------------------------------------------------------------------------- helpers


def monitor(**params: float) -> BatteryMonitor:
    store = ParamStore()
    for name, value in params.items():
        assert store.set(name, value) is None, name
    return BatteryMonitor(nominal_model(), store)


def endurance_errors(fl: Flight, rec: dict[str, np.ndarray], key: str = "end",
                     from_frac: float = 0.25) -> np.ndarray:
    """|predicted endurance - true| / true endurance at every reading from ``from_frac`` of the
    flight on (for "fit1"/"fit2"/"model" the remaining time of that predictor + elapsed)."""
    e_true = fl.t_cut - fl.t_takeoff
    k0 = int(np.searchsorted((fl.t - fl.t_takeoff) / e_true, from_frac))
    k1 = int(np.searchsorted(fl.t, fl.t_cut))
    pred = rec[key][k0:k1] if key == "end" else rec[key][k0:k1] + fl.t[k0:k1] - fl.t_takeoff
    return np.abs(pred - e_true) / e_true


_CACHE: dict[str, tuple[Flight, dict[str, np.ndarray], BatteryMonitor]] = {}


def new_pack_flight() -> tuple[Flight, dict[str, np.ndarray], BatteryMonitor]:
    """The hexarotor-like 20 min mission on the (perturbed) new pack, voltage-based start."""
    if "new" not in _CACHE:
        fl = simulate(Truth(), seed=3)
        mon = monitor()
        _CACHE["new"] = (fl, run_monitor(mon, fl), mon)
    return _CACHE["new"]


def aged_pack_flight() -> tuple[Flight, dict[str, np.ndarray], BatteryMonitor]:
    if "aged" not in _CACHE:
        fl = simulate(Truth.aged(0.8), seed=3)
        mon = monitor()                              # airframe says: a new pack (cycles 0)
        _CACHE["aged"] = (fl, run_monitor(mon, fl), mon)
    return _CACHE["aged"]


# --------------------------------------------------------------------------- the reference itself


def test_reference_simulation_is_the_contract_model() -> None:
    """Charge drawn = SoC drop x true capacity; the terminal voltage sags by R_int dI at a step."""
    fl = simulate(Truth(), seed=2, rate_hz=25.0)
    dt = fl.t[1] - fl.t[0]
    q_ah = float(np.sum(fl.i_true[:-1]) * dt / 3600.0)
    assert q_ah == pytest.approx((fl.soc[0] - fl.soc[-1]) * CAP_AH * Truth().soh, rel=1e-6)
    k = int(np.searchsorted(fl.t, fl.t_takeoff))            # the takeoff current step
    dv, di = fl.v_true[k] - fl.v_true[k - 1], fl.i_true[k] - fl.i_true[k - 1]
    assert di > 15.0
    assert -dv / di == pytest.approx(Truth().r_int, rel=0.05)
    assert fl.t_cut - fl.t_takeoff > 900.0                  # ~19 min flight to the cut-off


# --------------------------------------------------------------------------- SoC


@pytest.mark.parametrize("soc_true, soc_guess", [(0.95, 0.75), (0.75, 0.95)])
def test_ekf_soc_from_a_20pct_wrong_start_beats_coulomb_counting(soc_true: float,
                                                                 soc_guess: float) -> None:
    """EKF SoC error < 3 % after 60 s from a guess 20 % off with a +5 % current gain error;
    coulomb counting from the same start stays off and drifts with the gain error."""
    fl = simulate(Truth(soc0=soc_true), seed=4, i_gain=1.05)
    mon = monitor(BAT_SOC_INIT=soc_guess)
    rec = run_monitor(mon, fl)
    late = fl.t > 60.0
    ekf_err = np.abs(rec["soc"] - fl.soc)[late]
    cc_err = (rec["cc"] - fl.soc)[late]
    drift = cc_err[-1] - cc_err[0]
    # expected: the counted charge is 1.05 x the truth, divided by the nominal (not the true) capacity
    s_late = fl.soc[late]
    expected = -(1.05 * Truth().soh - 1.0) * (s_late[0] - s_late[-1])
    print(f"\ntrue {soc_true} guess {soc_guess}: EKF max |err| after 60 s {ekf_err.max():.4f}, "
          f"coulomb counting err {cc_err[0]:+.3f} -> {cc_err[-1]:+.3f} (drift {drift:+.4f}, "
          f"expected {expected:+.4f})")
    assert ekf_err.max() < 0.03
    assert np.all(np.abs(cc_err) > 0.1)                 # stays off
    assert drift == pytest.approx(expected, rel=0.3)    # and drifts with the 5 % gain error
    assert drift < -0.01
    # the gain error reads as capacity: SoH x 1.05 (documented), SoC unaffected
    assert rec["soh"][-1] == pytest.approx(Truth().soh * 1.05, abs=0.03)


def test_voltage_based_start_and_soc_through_the_flight() -> None:
    fl, rec, mon = new_pack_flight()
    k_arm = int(np.searchsorted(fl.t, 4.9))
    assert abs(rec["soc"][k_arm] - fl.soc[k_arm]) < 0.02    # resting voltage at boot
    err = np.abs(rec["soc"] - fl.soc)[fl.t > 60.0]
    assert err.max() < 0.03
    # the filter's 1-sigma covers the error most of the time
    assert np.mean(err < 2.0 * rec["soc_std"][fl.t > 60.0]) > 0.8
    assert mon.rejected == 0 and mon.gated == 0


def test_internal_resistance_is_estimated() -> None:
    """R_int from the fast part of the voltage response (the truth is 15 % above nominal; the aged
    pack's 2.1x nominal)."""
    for fl, rec, mon, truth in ((*new_pack_flight(), Truth()), (*aged_pack_flight(), Truth.aged(0.8))):
        k = int(np.searchsorted(fl.t, fl.t_takeoff + 30.0))
        assert rec["r"][k] == pytest.approx(truth.r_int, rel=0.05)
        assert rec["r"][-1] == pytest.approx(truth.r_int, rel=0.05)
        assert mon.x_rd == pytest.approx(truth.r_d, rel=0.2)


# --------------------------------------------------------------------------- prediction


def test_endurance_prediction_within_5pct_from_a_quarter_of_the_flight() -> None:
    fl, rec, _ = new_pack_flight()
    e_true = fl.t_cut - fl.t_takeoff
    err = endurance_errors(fl, rec)
    fit1, fit2 = endurance_errors(fl, rec, "fit1"), endurance_errors(fl, rec, "fit2")
    print(f"\ntrue endurance {e_true:.0f} s; max |error| from 25 %: model-based {err.max():.3f}, "
          f"SoC fit order 1 {np.nanmax(fit1):.3f}, order 2 {np.nanmax(fit2):.3f}")
    e_frac = (fl.t - fl.t_takeoff) / e_true
    for f in (0.1, 0.25, 0.5, 0.75, 0.9):
        k = int(np.searchsorted(e_frac, f))
        print(f"  at {f:4.0%}: predicted endurance {rec['end'][k]:6.0f} s "
              f"({(rec['end'][k] - e_true) / e_true:+.1%}), remaining {rec['rem'][k]:5.0f} s "
              f"(true {fl.t_cut - fl.t[k]:5.0f})")
    assert err.max() < 0.05
    assert np.all(np.isfinite(rec["end"][fl.in_air]))


def test_trajectory_fit_mode_reports_its_order_and_r2() -> None:
    """BAT_PRED_MODE 2: the second-order WLS fit of the battery prognosis (Theilliol, Zhang, Chamseddine et al.) is used once it fits (R^2 >= 0.9)."""
    fl = simulate(Truth(), seed=5, t_max=900.0)
    mon = monitor(BAT_PRED_MODE=2)
    run_monitor(mon, fl)
    h = mon.last
    assert h.fit_order == 2 and h.fit_r2 > 0.99
    assert np.isfinite(h.remaining_s) and h.remaining_s == mon.fit_remaining_s[2]
    assert mon.fit_remaining_s[1] > 0


def test_planned_load_prediction_before_takeoff() -> None:
    mon = monitor()
    nan_cells = np.full(CELLS, np.nan)
    v = CELLS * ocv_cell(0.9) - R0 * 0.6
    for k in range(100):
        mon.step(k * 40_000, BatteryReading(k * 40_000, v, 0.6, nan_cells, math.nan), False, False)
    assert math.isnan(mon.last.remaining_s)                  # no load known yet
    mon.set_planned_load(16.0)
    h1 = mon.step(4_000_000, BatteryReading(4_000_000, v, 0.6, nan_cells, math.nan), False, False)
    mon.set_planned_load(32.0)
    h2 = mon.step(4_040_000, BatteryReading(4_040_000, v, 0.6, nan_cells, math.nan), False, False)
    # 0.9 - eod of a 6.2 Ah pack at ~16 A: about 18 min; twice the load: less than half
    assert 900.0 < h1.remaining_s < 1300.0
    assert h2.remaining_s < 0.5 * h1.remaining_s
    assert h2.eod_soc > h1.eod_soc
    mon.set_planned_load(float("nan"))                       # bad input = back to measured
    assert mon._planned_current_a is None


# --------------------------------------------------------------------------- SoH


def test_aged_pack_recognised_and_its_endurance_shortened() -> None:
    fl, rec, mon = aged_pack_flight()
    fl_new, rec_new, mon_new = new_pack_flight()
    e_true = fl.t_cut - fl.t_takeoff
    err = endurance_errors(fl, rec)
    print(f"\naged pack: SoH estimate {rec['soh'][-1]:.3f} (true 0.800, +-{mon.last.soh_std:.3f}), "
          f"resistance indicator {mon.soh_resistance:.3f}; true endurance {e_true:.0f} s "
          f"(new pack {fl_new.t_cut - fl_new.t_takeoff:.0f} s); max |endurance error| from 25 %: "
          f"{err.max():.3f}; RUL {mon.last.rul_cycles:.0f} cycles "
          f"(new pack {mon_new.last.rul_cycles:.0f})")
    assert abs(rec["soh"][-1] - 0.8) < 0.05
    assert abs(rec_new["soh"][-1] - Truth().soh) < 0.05
    # the endurance predicted in the same flight phase is shorter, close to the aged truth
    for t in (300.0, 500.0):
        k, k_new = int(np.searchsorted(fl.t, t)), int(np.searchsorted(fl_new.t, t))
        assert rec["end"][k] < 0.8 * rec_new["end"][k_new]
    k = int(np.searchsorted(fl.t, fl.t_takeoff + 0.5 * e_true))
    assert abs(rec["end"][k] - e_true) / e_true < 0.15
    assert mon.last.rul_cycles < 0.3 * mon_new.last.rul_cycles


@pytest.mark.parametrize("soh", [1.0, 0.8])
def test_against_the_plant_pack_model(soh: float) -> None:
    """The same monitor on the world's pack (vehicles/battery.py, an independent implementation
    of the contract, Samsung-fitted OCV, the hexa airframe's battery), a steady constant-power
    cruise with a takeoff spike: SoC, SoH and the endurance prediction."""
    from ftcstack.config import load_airframe
    from vehicles.battery import LipoPack

    af = load_airframe("hexa_x6")
    b = af.battery
    pack = LipoPack(b, 0.95, soh=soh)
    mon = BatteryMonitor.from_airframe(af, ParamStore())
    rng = np.random.default_rng(11)
    dt, t, ar = 0.04, 0.0, 0.0
    nan_cells = np.full(b.cells, np.nan)
    p_cruise = b.capacity_mah / 1000.0 * b.cells * 3.7 * 3.6 / 1.2 * 0.85    # ~20 min
    v_cut = b.cells * b.cell_v_empty
    soc_err, ends = [], []
    while t < 3600.0:
        in_air = t > 6.0
        if in_air:
            p = p_cruise * (1.6 if t < 9.0 else 1.0) * (1.0 + 0.02 * ar)
            v0, r0 = pack.affine()
            i = (v0 - math.sqrt(max(v0 * v0 - 4.0 * r0 * p, 0.0))) / (2.0 * r0)
        else:
            i = b.avionics_current_a
        ar = 0.9 * ar + math.sqrt(1.0 - 0.81) * rng.standard_normal()
        v = pack.terminal_voltage(i)
        if in_air and v <= v_cut:
            break
        t_us = int(round(t * 1e6))
        h = mon.step(t_us, BatteryReading(t_us, v + 0.02 * rng.standard_normal(),
                                          i + 0.05 * rng.standard_normal(), nan_cells, math.nan),
                     t > 5.0, in_air)
        if t > 60.0:
            soc_err.append(abs(h.soc - pack.soc))
        ends.append((t, h.endurance_s))
        pack.step(i, dt)
        t += dt
    e_true = t - 6.0
    end = np.array(ends)
    late = end[:, 0] > 6.0 + 0.25 * e_true
    end_err = float(np.max(np.abs(end[late, 1] - e_true)) / e_true)
    print(f"\nplant pack SoH {soh}: true endurance {e_true:.0f} s, SoC max |err| {max(soc_err):.4f}, "
          f"SoH {mon.x_soh:.3f}, R_int {mon.x_r:.4f} (true {pack.internal_resistance_ohm:.4f}), "
          f"max endurance error from 25 % {end_err:.3f}")
    assert max(soc_err) < 0.03
    assert mon.x_soh == pytest.approx(pack.soh, abs=0.05)
    assert mon.x_r == pytest.approx(pack.internal_resistance_ohm, rel=0.05)
    assert end_err < 0.05


# --------------------------------------------------------------------------- levels and faults


def test_remaining_fraction_and_warning_levels() -> None:
    fl, rec, _ = new_pack_flight()
    warn = rec["warn"][fl.in_air]
    frac = rec["frac"][fl.in_air]
    assert np.all(np.diff(warn) >= 0)                        # armed: the level only rises
    firsts = [int(np.argmax(warn >= lvl)) for lvl in (1, 2, 3)]
    assert all(warn[f] >= lvl for f, lvl in zip(firsts, (1, 2, 3)))
    assert firsts[0] < firsts[1] < firsts[2]
    for f, thr in zip(firsts, (0.15, 0.07, 0.05)):
        assert frac[f] < thr and frac[f - 1] >= thr - 0.01
    assert rec["frac"][-1] < 0.03                            # empty at the cut-off
    # the emergency level comes before the true cut-off
    t_air = fl.t[fl.in_air]
    assert t_air[firsts[2]] < fl.t_cut


def _readings(mon: BatteryMonitor, n: int, v: float, i: float, cells: np.ndarray | None = None,
              t0_us: int = 0, armed: bool = True) -> None:
    c = np.full(CELLS, np.nan) if cells is None else cells
    for k in range(n):
        t = t0_us + k * 10_000
        mon.step(t, BatteryReading(t, v, i, c, math.nan), armed, armed)


def test_fault_bits_from_the_readings() -> None:
    mon = monitor()
    v = CELLS * ocv_cell(0.8) - R0 * 15.0
    cells = np.full(CELLS, v / CELLS)
    _readings(mon, 300, v, 15.0, cells)
    assert mon.last.fault_bitmask == 0
    weak = cells.copy()
    weak[2] -= 0.3                                          # cell 3 sags 0.3 V below the others
    _readings(mon, 400, v - 0.3, 15.0, weak, t0_us=3_000_000)
    assert mon.last.fault_bitmask & FAULT_CELL_FAIL
    _readings(mon, 200, v - 0.5, 200.0, None, t0_us=7_000_000)   # 200 A > 25 C x 6.2 Ah
    assert mon.last.fault_bitmask & FAULT_OVER_CURRENT
    deep = monitor()
    _readings(deep, 400, CELLS * 3.3, 15.0)                 # loaded voltage under the cut-off
    assert deep.last.fault_bitmask & FAULT_DEEP_DISCHARGE


def test_bad_readings_are_ignored_and_counted() -> None:
    mon = monitor()
    v = CELLS * ocv_cell(0.7) - R0 * 10.0
    _readings(mon, 200, v, 10.0)
    before = (mon.x_soc, mon.consumed_ah, mon.fused)
    nan_cells = np.full(CELLS, np.nan)
    t = 2_000_000
    bad = [BatteryReading(t, math.nan, 10.0, nan_cells, math.nan),
           BatteryReading(t, v, math.inf, nan_cells, math.nan),
           BatteryReading(t, v, -50.0, nan_cells, math.nan),          # charging a flying pack
           BatteryReading(t, 1000.0, 10.0, nan_cells, math.nan),      # absurd voltage
           BatteryReading(t, 0.0, 10.0, nan_cells, math.nan),
           BatteryReading(t, v, 1e6, nan_cells, math.nan),
           BatteryReading(1_000_000, v, 10.0, nan_cells, math.nan),   # back in time
           BatteryReading(t, "x", 10.0, nan_cells, math.nan),         # type: ignore[arg-type]
           BatteryReading(t, v, None, nan_cells, math.nan),           # type: ignore[arg-type]
           BatteryReading(t, v, 10.0, "no taps", "hot"),              # type: ignore[arg-type]
           object()]                                                  # type: ignore[list-item]
    for r in bad:
        h = mon.step(t, r, True, True)                                # type: ignore[arg-type]
        assert math.isfinite(h.soc)
    assert mon.rejected == len(bad) - 1                     # the odd cell/temperature fields are fine
    assert mon.x_soc == pytest.approx(before[0], abs=1e-3)
    assert mon.last.fault_bitmask & FAULT_SPIKES
    # a single voltage spike inside the plausible range is gated, not fused
    g0 = mon.gated
    mon.step(t + 20_000, BatteryReading(t + 20_000, v - 3.0, 10.0, nan_cells, math.nan), True, True)
    assert mon.gated == g0 + 1
    with pytest.raises(ValueError, match="capacity_ah"):
        nominal_model(capacity_ah=-1.0)
    with pytest.raises(ValueError, match="cell_v_empty"):
        nominal_model(cell_v_empty=4.3)


def test_capacity_loss_is_followed_after_the_gate_releases() -> None:
    """A sudden loss of 30 % of the remaining charge: the innovations are first gated, then SoC
    is re-acquired from the voltage and the filter follows."""
    fl = simulate(Truth(), seed=6, t_max=500.0)
    k = int(np.searchsorted(fl.t, 300.0))
    # rebuild the truth after 300 s with the SoC cut by 30 % (same load, same noise)
    mon = monitor()
    rec = run_monitor(mon, Flight(fl.t[:k], fl.v_meas[:k], fl.i_meas[:k], fl.soc[:k],
                                  fl.v_true[:k], fl.i_true[:k], fl.armed[:k], fl.in_air[:k],
                                  fl.t_takeoff, math.nan, fl.soh))
    soc_cut = fl.soc[k] * 0.7
    dt = fl.t[1] - fl.t[0]
    soc, nan_cells = soc_cut, np.full(CELLS, np.nan)
    vd = mon.x_vd
    rng = np.random.default_rng(0)
    for j in range(int(60.0 / dt)):
        t_us = int(round((fl.t[k] + j * dt) * 1e6))
        i = 16.0
        v = CELLS * (ocv_cell(soc) + 0.004) - vd - Truth().r_int * i + 0.02 * rng.standard_normal()
        mon.step(t_us, BatteryReading(t_us, v, i, nan_cells, math.nan), True, True)
        soc -= i * dt / (3600.0 * CAP_AH * Truth().soh)
    assert rec["soc"][k - 1] == pytest.approx(fl.soc[k - 1], abs=0.03)
    assert mon.reacquired == 1 and mon.gated >= 50
    assert mon.x_soc == pytest.approx(soc, abs=0.03)
    assert mon.x_soh == pytest.approx(Truth().soh, abs=0.03)     # the jump is not read as ageing


def test_params_and_airframe() -> None:
    """from_airframe reads the airframe's battery block with the BAT1_* overrides; a changed
    threshold reaches the monitor at once through the ParamRouter (the one parameter path)."""
    from ftcstack.config import load_airframe

    af = load_airframe("hexa_x6")
    store = ParamStore()
    assert store.set("BAT1_CAPACITY", 5000.0) is None
    mon = BatteryMonitor.from_airframe(af, store)
    router = ParamRouter(store)
    router.register("battery", mon)
    assert mon.model.capacity_ah == pytest.approx(5.0)
    assert mon.model.cells == af.battery.cells
    assert mon.model.ocv_coeffs == tuple(af.battery.ocv_coeffs)
    v_rest = af.battery.cells * mon.model.ocv_cell(0.4)
    _readings(mon, 50, v_rest, 0.0, armed=False)
    assert mon.last.soc == pytest.approx(0.4, abs=0.02)
    assert mon.last.warning == 0
    assert store.set("BAT_LOW_THR", 0.5) is None             # picked up at once: 0.4 < 0.5
    _readings(mon, 50, v_rest, 0.0, t0_us=1_000_000, armed=False)
    assert mon.last.warning == 1
    assert store.set("BAT1_V_EMPTY", 3.3) is None
    assert mon.model.cell_v_empty == pytest.approx(3.3)
    router.close()
    with pytest.raises(ValueError, match="ocv_coeffs"):
        BatteryModel.from_airframe(type("Af", (), {"name": "old", "battery": object()})())


# --------------------------------------------------------------------------- cost


@pytest.mark.benchmark
def test_benchmark_battery_monitor_cost_per_tick() -> None:
    """Per-tick cost at a 250 Hz loop with 100 Hz power-module readings (the autopilot calls
    ``step`` every tick); prints median / mean / p99, not asserted."""
    fl = simulate(Truth(), seed=7, rate_hz=100.0, t_max=300.0)
    mon = monitor()
    nan_cells = np.full(CELLS, np.nan)
    readings = [BatteryReading(int(round(t * 1e6)), float(v), float(i), nan_cells, math.nan)
                for t, v, i in zip(fl.t, fl.v_meas, fl.i_meas)]
    tick_us, n_ticks = 4000, int(fl.t[-1] * 250)
    times = np.empty(n_ticks)
    j = 0
    for k in range(n_ticks):
        now = k * tick_us
        r = None
        if j < len(readings) and readings[j].timestamp_us <= now:
            r = readings[j]
            j += 1
        t0 = time.perf_counter_ns()
        mon.step(now, r, True, now > 6_000_000)
        times[k] = time.perf_counter_ns() - t0
    us = times / 1e3
    print(f"\nbattery monitor per 250 Hz tick (100 Hz readings): median {np.median(us):.2f} us, "
          f"mean {us.mean():.2f} us, p99 {np.percentile(us, 99):.1f} us")
    assert math.isfinite(mon.last.soc)
