"""Scenario scoring: the per-tick trace, fault scoring, deviation and battery metrics, checks.

Scoring (all from what the stack published, against the injected truth):

* detection delay of a fault: first tick at or after its start whose FaultReport says
  ``detected``; isolation delay: first such tick that isolates its unit (``isolated_actuators``
  holds motor - 1, ``isolated_sensors`` the sensor name). ``expect.max_detection_delay_s``
  bounds the isolation delay ("detected and isolated within");
* false alarms: every onset of a unit in the isolated sets with no fault on that unit active
  (or ended less than FALSE_ALARM_GRACE_S ago), plus every onset of ``detected`` while no fault
  at all is active;
* estimate: |effectiveness - truth| of a faulted motor (truth 0 off, e for effectiveness and
  prop_damage); settle time = from the fault start until the error stays within the tolerance
  to the end of the fault window;
* deviations in the fault window (first fault start to the end of the plan step in which the
  last fault starts, while airborne), each relative to its mean over the second before the
  first fault (this removes the standing estimator offset and tracking bias): altitude and
  horizontal position of the truth from the trajectory setpoint (the hold point or the path),
  attitude as the larger of the roll and pitch changes (``att_dev_deg``; the tilt-vector change
  hypot(d roll, d pitch) is reported as ``tilt_dev_deg``), yaw change; tilt = the largest tilt
  until the end.
  Without faults the window runs from the end of the takeoff to the start of the landing.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ftcstack.frames import wrap_pi
from ftcstack.harness.scenario.pilot import StepRecord
from ftcstack.harness.scenario.schema import (LOOP_STEPS, SENSOR_NAMES, BatteryScenario, ExpectConfig,
                                              ScenarioConfig)
from ftcstack.harness.sitl import SitlVehicle

#: an isolation this soon after a fault on the unit ended is not a false alarm (clear debounce)
FALSE_ALARM_GRACE_S = 2.0
#: the baseline of the deviations: this long before the first fault
BASELINE_S = 1.0

# --------------------------------------------------------------------------- recording


class _Columns:
    """Preallocated, growing float columns (one row per tick)."""

    def __init__(self, widths: dict[str, int], rows: int = 65536) -> None:
        self.widths = widths
        self.data = {k: np.full((rows, w), np.nan) for k, w in widths.items()}
        self.n = 0

    def row(self) -> dict[str, np.ndarray]:
        if self.n == len(next(iter(self.data.values()))):
            for k, a in self.data.items():
                self.data[k] = np.concatenate([a, np.full_like(a, np.nan)])
        i = self.n
        self.n += 1
        return {k: a[i] for k, a in self.data.items()}

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: a[: self.n].copy() for k, a in self.data.items()}


@dataclass
class ScenarioTrace:
    """Per-tick record of what the stack reported and the injected truth (for the scorer).

    ``iso_act`` (k, n) and ``iso_sen`` (k, len(SENSOR_NAMES)) are 0/1 masks of the isolated
    units; ``eff``/``eff_std`` the effectiveness estimate; ``true_eff`` the injected truth
    (NaN = not a multiplicative fault)."""

    t_s: np.ndarray
    detected: np.ndarray
    iso_act: np.ndarray
    iso_sen: np.ndarray
    eff: np.ndarray
    eff_std: np.ndarray
    true_eff: np.ndarray

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        np.savez_compressed(p, **dataclasses.asdict(self), sensor_names=np.array(SENSOR_NAMES))
        return p


class TraceRecorder:
    """Called after each tick: stores the FaultReport and the plant's injected truth."""

    def __init__(self, n_act: int) -> None:
        self.n = n_act
        self.cols = _Columns({"t": 1, "det": 1, "iso_act": n_act, "iso_sen": len(SENSOR_NAMES),
                              "eff": n_act, "eff_std": n_act, "true_eff": n_act})
        self._sensor_index = {s: i for i, s in enumerate(SENSOR_NAMES)}
        self._true_eff = np.ones(n_act)
        self._last_touchdown = math.nan
        #: every new touchdown speed the plant reported (sampled at the log rate)
        self.touchdown_speeds: list[float] = []

    def __call__(self, sim: SitlVehicle) -> None:
        r = self.cols.row()
        r["t"][0] = sim.t_s
        rep = sim.autopilot.fault_report
        if rep is not None:
            r["det"][0] = float(rep.detected)
            r["iso_act"][:] = 0.0
            for i in rep.isolated_actuators:
                if 0 <= i < self.n:
                    r["iso_act"][i] = 1.0
            r["iso_sen"][:] = 0.0
            for name in rep.isolated_sensors:
                j = self._sensor_index.get(name)
                if j is not None:
                    r["iso_sen"][j] = 1.0
            r["eff"][:] = rep.effectiveness
            r["eff_std"][:] = rep.effectiveness_std
        else:
            r["det"][0] = 0.0
            r["iso_act"][:] = 0.0
            r["iso_sen"][:] = 0.0
        if sim.ticks % sim.log_divider == 1 or sim.log_divider == 1:   # truth at the log rate
            truth = sim.plant.truth()
            self._true_eff = truth.thrust_effectiveness
            v = abs(float(truth.touchdown_speed_m_s))
            if math.isfinite(v) and v != self._last_touchdown:
                self._last_touchdown = v
                self.touchdown_speeds.append(v)
        r["true_eff"][:] = self._true_eff

    def trace(self) -> ScenarioTrace:
        a = self.cols.arrays()
        return ScenarioTrace(a["t"][:, 0], a["det"][:, 0] > 0.5, a["iso_act"] > 0.5,
                             a["iso_sen"] > 0.5, a["eff"], a["eff_std"], a["true_eff"])


def fault_unit(spec) -> str:  # noqa: ANN001
    t = getattr(spec.target, "value", spec.target)
    return f"motor{spec.instance}" if t == "motor" else str(t)


def true_effectiveness(spec) -> float:  # noqa: ANN001
    """The injected thrust effectiveness of a motor fault (NaN = not multiplicative)."""
    kind = getattr(spec.kind, "value", spec.kind)
    if kind == "off":
        return 0.0
    if kind in ("effectiveness", "prop_damage"):
        return float(spec.value)
    return math.nan


# --------------------------------------------------------------------------- scoring


def _unit_masks(trace: ScenarioTrace) -> dict[str, np.ndarray]:
    units = {f"motor{i + 1}": trace.iso_act[:, i] for i in range(trace.iso_act.shape[1])}
    units.update({name: trace.iso_sen[:, j] for j, name in enumerate(SENSOR_NAMES)})
    return units


def _unit_matches(spec, unit: str) -> bool:  # noqa: ANN001
    if getattr(spec.target, "value", spec.target) == "motor" and spec.instance == 0:
        return unit.startswith("motor")
    return fault_unit(spec) == unit


def _onsets(mask: np.ndarray) -> np.ndarray:
    m = mask.astype(bool)
    prev = np.concatenate([[False], m[:-1]])
    return np.flatnonzero(m & ~prev)


def false_alarms(trace: ScenarioTrace, faults: list, grace_s: float = FALSE_ALARM_GRACE_S
                 ) -> list[tuple[float, str]]:
    """(time, unit) of every false alarm (see the module doc); ``unit`` 'detected' for a
    detection with no fault active."""
    out: list[tuple[float, str]] = []
    t = trace.t_s
    for unit, mask in _unit_masks(trace).items():
        for k in _onsets(mask):
            tk = float(t[k])
            if not any(_unit_matches(f, unit) and f.start_s <= tk <= f.end_s + grace_s for f in faults):
                out.append((tk, unit))
    for k in _onsets(trace.detected):
        tk = float(t[k])
        if not any(f.start_s <= tk <= f.end_s + grace_s for f in faults):
            out.append((tk, "detected"))
    return sorted(out)


@dataclass
class FaultOutcome:
    """Score of one injected fault."""

    unit: str
    kind: str
    start_s: float
    detection_delay_s: float | None = None   # first 'detected' at or after the start
    isolation_delay_s: float | None = None   # first isolation of the right unit
    true_effectiveness: float | None = None
    estimate_final: float | None = None
    estimate_error: float | None = None      # |estimate - truth| at the end of the window
    estimate_settle_s: float | None = None   # error within tolerance from then on (None = never)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: floats rounded, non-finite ones as None."""
        return {k: ((round(v, 4) if math.isfinite(v) else None) if isinstance(v, float) else v)
                for k, v in dataclasses.asdict(self).items()}


def score_faults(trace: ScenarioTrace, faults: list, window_end_s: float, tol: float = 0.05
                 ) -> list[FaultOutcome]:
    """Detection/isolation delay and estimate error of each fault (see the module doc)."""
    t = trace.t_s
    units = _unit_masks(trace)
    out = []
    for f in faults:
        o = FaultOutcome(fault_unit(f), getattr(f.kind, "value", f.kind), float(f.start_s))
        after = t >= f.start_s - 1e-9
        k = np.flatnonzero(after & trace.detected)
        if len(k):
            o.detection_delay_s = float(t[k[0]] - f.start_s)
        cand = [m for u, m in units.items() if _unit_matches(f, u)]
        if cand:
            iso = np.any(np.stack(cand), axis=0)
            k = np.flatnonzero(after & iso)
            if len(k):
                o.isolation_delay_s = float(t[k[0]] - f.start_s)
        truth = true_effectiveness(f) if getattr(f.target, "value", f.target) == "motor" else math.nan
        if math.isfinite(truth) and f.instance >= 1:
            i = f.instance - 1
            o.true_effectiveness = truth
            sel = after & (t <= window_end_s)
            if np.any(sel):
                err = np.abs(trace.eff[sel, i] - truth)
                err = np.where(np.isfinite(err), err, np.inf)
                ts = t[sel]
                last = ts[-1]
                tail = ts >= last - 0.5
                o.estimate_final = float(np.nanmean(trace.eff[sel, i][tail]))
                o.estimate_error = float(abs(o.estimate_final - truth))
                bad = np.flatnonzero(err > tol)
                if len(bad) == 0:
                    o.estimate_settle_s = 0.0
                elif bad[-1] < len(err) - 1:
                    o.estimate_settle_s = float(ts[bad[-1] + 1] - f.start_s)
        out.append(o)
    return out


def deviation_metrics(cols: dict[str, np.ndarray], t0_s: float, t1_s: float,
                      t_end_s: float | None = None) -> dict[str, float]:
    """Deviations in [t0, t1] relative to the second before t0 (module doc); tilt until
    ``t_end_s`` (default the log's end). NaN when the window holds no airborne sample."""
    t = cols["t_s"]
    air = cols["truth.on_ground"] < 0.5
    win = (t >= t0_s) & (t <= t1_s) & air
    base = (t >= t0_s - BASELINE_S) & (t < t0_s)
    if not np.any(base):
        base = win & (t <= t0_s + 0.1)
    res = {"alt_dev_m": math.nan, "pos_dev_m": math.nan, "att_dev_deg": math.nan,
           "tilt_dev_deg": math.nan, "yaw_dev_deg": math.nan, "tilt_max_deg": math.nan}
    tilt_rows = (t >= t0_s) & (t <= (t_end_s if t_end_s is not None else t[-1] if len(t) else 0.0)) & air
    if np.any(tilt_rows):
        tilt = np.arccos(np.clip(np.cos(cols["truth.roll_rad"][tilt_rows]) *
                                 np.cos(cols["truth.pitch_rad"][tilt_rows]), -1.0, 1.0))
        res["tilt_max_deg"] = float(np.degrees(np.max(tilt)))
    if not np.any(win):
        return res
    dev = np.stack([cols[f"truth.pos_{a}_m"] - cols[f"sp.pos_{a}_m"] for a in "ned"], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # an all-NaN column -> NaN -> 0
        b = np.nanmean(dev[base], axis=0) if np.any(base) else np.zeros(3)
    b = np.where(np.isfinite(b), b, 0.0)
    d = dev[win] - b
    if np.any(np.isfinite(d[:, 2])):
        res["alt_dev_m"] = float(np.nanmax(np.abs(d[:, 2])))
    h = np.hypot(d[:, 0], d[:, 1])
    if np.any(np.isfinite(h)):
        res["pos_dev_m"] = float(np.nanmax(h))
    r, p, y = (cols[f"truth.{a}_rad"] for a in ("roll", "pitch", "yaw"))
    src = base if np.any(base) else win
    r0, p0 = float(np.mean(r[src])), float(np.mean(p[src]))
    y0 = float(np.angle(np.mean(np.exp(1j * y[src]))))
    # attitude deviation per axis (the larger of |d roll| and |d pitch|, as FTC papers plot
    # them); the tilt-vector deviation hypot(d roll, d pitch) beside it (reported, ~1.4x more
    # for a diagonal motor's loss)
    res["att_dev_deg"] = float(np.degrees(max(np.max(np.abs(r[win] - r0)),
                                              np.max(np.abs(p[win] - p0)))))
    res["tilt_dev_deg"] = float(np.degrees(np.max(np.hypot(r[win] - r0, p[win] - p0))))
    res["yaw_dev_deg"] = float(np.degrees(np.max(np.abs(wrap_pi(y[win] - y0)))))
    return res


def touchdown_speed(cols: dict[str, np.ndarray], plant_speeds: list[float]) -> float:
    """The hardest touchdown of the flight, m/s: the largest of the plant's reported touchdown
    speeds (it keeps only the last one, and a settling vehicle makes small hops after the real
    contact) and of the true descent speed in the last logged row before each ground contact."""
    og = cols["truth.on_ground"] > 0.5
    edges = np.flatnonzero(og[1:] & ~og[:-1])
    from_log = [float(cols["truth.vel_d_m_s"][k]) for k in edges]
    return max([abs(v) for v in plant_speeds] + [v for v in from_log if v > 0.0], default=math.nan)


#: STATUSTEXTs of the battery story (commander.battery_check, the Return and the landing)
BATTERY_EVENT_PREFIXES = ("Battery ", "Remaining flight time", "Returning to launch", "Landing")
#: the true cut-off is not looked for in the log this soon after the takeoff (lift-off surge)
LIFTOFF_S = 5.0
#: fractions of the flight at which the endurance-prediction curve is reported
FE_CURVE_FRACS = tuple(round(0.1 * k, 1) for k in range(1, 11))


def _battery_failsafe_kind(text: str) -> str | None:
    """'flight_time' / 'battery_level' for a battery STATUSTEXT that acts (Return / Land)."""
    if not (text.endswith(": Return") or text.endswith(": Land")):
        return None
    if text.startswith("Remaining flight time"):
        return "flight_time"
    if text.startswith("Battery "):
        return "battery_level"
    return None


def _soc_errors(cols: dict[str, np.ndarray], soc_from_s: float, t_td: float, k_end: int,
                t_end: float) -> dict[str, float]:
    """SoC error max (from ``soc_from_s`` to touchdown) and at the end; the coulomb counter's
    end error and its drift (least-squares slope of the error against the charge drawn)."""
    t, soc_est, soc_true = cols["t_s"], cols["bat.soc"], cols["truth.battery_soc"]
    out: dict[str, float] = {}
    sel = (t >= soc_from_s) & (t <= t_td) & np.isfinite(soc_est)
    err = np.abs(soc_est - soc_true)
    out["soc_error_max"] = float(np.max(err[sel])) if np.any(sel) else math.nan
    out["soc_error_max_at_s"] = float(t[sel][np.argmax(err[sel])]) if np.any(sel) else math.nan
    out["soc_error_end"] = float(err[k_end])
    cc_err = soc_true - cols["bat.soc_cc"]
    out["soc_cc_error_end"] = float(cc_err[k_end])
    fit = np.isfinite(cc_err) & np.isfinite(soc_true) & (t <= t_end)
    if np.count_nonzero(fit) > 10:
        drawn = soc_true[np.flatnonzero(fit)[0]] - soc_true[fit]
        if float(np.ptp(drawn)) > 1e-3:
            out["soc_cc_drift"] = float(np.polyfit(drawn, cc_err[fit], 1)[0])
    out.setdefault("soc_cc_drift", math.nan)
    return out


def _endurance_errors(cols: dict[str, np.ndarray], t_to: float, t_cutoff_s: float, e_true: float,
                      fe_from_frac: float) -> dict[str, Any]:
    """Relative error (t + bat.rmt_s - t_cut) / true endurance of every prediction from
    ``fe_from_frac`` of the flight to the cut-off: its max and the curve at FE_CURVE_FRACS."""
    t = cols["t_s"]
    out: dict[str, Any] = {}
    rmt = cols["bat.rmt_s"]
    if math.isfinite(e_true) and e_true > 0:
        rel = (t + rmt - t_cutoff_s) / e_true
        win = (t >= t_to + fe_from_frac * e_true) & (t <= t_cutoff_s) & np.isfinite(rel)
        out["endurance_error_max"] = float(np.max(np.abs(rel[win]))) if np.any(win) else math.nan
        curve = []
        for f in FE_CURVE_FRACS:
            k = min(int(np.searchsorted(t, t_to + f * e_true)), len(t) - 1)
            curve.append([f, float(rel[k]), float(cols["bat.fe_s"][k]), float(t[k])])
        out["endurance_curve"] = curve               # [fraction, error, predicted FE s, t s]
    else:
        out["endurance_error_max"] = math.nan
        out["endurance_curve"] = []
    return out


def battery_metrics(cols: dict[str, np.ndarray], events: list[tuple[float, str]], v_cut_v: float,
                    crit_thr: float, t_cutoff_s: float = math.nan, soc_from_s: float = 60.0,
                    fe_from_frac: float = 0.25) -> dict[str, Any]:
    """The battery story of a flight log (bat.* estimates against truth.battery_*); {} without
    a flight or an estimate.

    * true endurance = takeoff (first airborne row) -> the first instant the TRUE terminal
      voltage under load is below ``v_cut_v`` (``t_cutoff_s`` when the pilot saw it at 50 Hz,
      else the first such airborne log row LIFTOFF_S after the takeoff); NaN when the flight
      ended before. A momentary load peak counts (a patrol's stop-and-go corners);
    * SoC error: max |bat.soc - truth| from ``soc_from_s`` (since boot) to touchdown; coulomb
      counting: its error (truth - bat.soc_cc) at the end and its drift, the least-squares
      slope of that error against the charge drawn (truth SoC drop): a current gain error g
      gives g;
    * endurance: error of every prediction from ``fe_from_frac`` of the true endurance to the
      cut-off, (t + bat.rmt_s - t_cut) / true endurance (> 0: predicted too long), and the curve
      at FE_CURVE_FRACS;
    * touchdown: true and estimated SoC, the critical level in SoC = eod + crit_thr (1 - eod)
      (eod = the monitor's eod_soc under the flight load: at the first battery failsafe, else at
      the cut-off or the last airborne row), distance from where it stood before the takeoff;
    * events: the battery STATUSTEXTs with their times, the first acting failsafe and its kind."""
    t = cols["t_s"]
    air = cols["truth.on_ground"] < 0.5
    soc_est, soc_true = cols["bat.soc"], cols["truth.battery_soc"]
    if not np.any(air) or not np.any(np.isfinite(soc_est)):
        return {}
    k_to = int(np.flatnonzero(air)[0])
    k_air_last = int(np.flatnonzero(air)[-1])
    k_td = min(k_air_last + 1, len(t) - 1)
    t_to, t_td = float(t[k_to]), float(t[k_td])
    landed = bool(not air[k_td])
    source = "plan" if math.isfinite(t_cutoff_s) else "log"
    if not math.isfinite(t_cutoff_s):                 # not the lift-off surge (an X8: ~110 A)
        below = np.flatnonzero(air & (t >= t_to + LIFTOFF_S) & (cols["truth.battery_v"] < v_cut_v))
        t_cutoff_s = float(t[below[0]]) if len(below) else math.nan
    e_true = t_cutoff_s - t_to
    t_end = t_cutoff_s if math.isfinite(t_cutoff_s) else t_td
    k_end = min(int(np.searchsorted(t, t_end)), len(t) - 1)
    out: dict[str, Any] = {"takeoff_s": t_to, "touchdown_s": t_td if landed else math.nan,
                           "cutoff_s": t_cutoff_s, "cutoff_source": source,
                           "true_endurance_s": e_true, "v_cut_v": v_cut_v}
    out.update(_soc_errors(cols, soc_from_s, t_td, k_end, t_end))
    out.update(_endurance_errors(cols, t_to, t_cutoff_s, e_true, fe_from_frac))
    k_soh = k_end if math.isfinite(t_cutoff_s) else k_air_last
    out["soh_end"] = float(cols["bat.soh"][k_soh])
    out["soh_true"] = float(cols["truth.battery_soh"][k_soh])
    out["soh_error_end"] = abs(out["soh_end"] - out["soh_true"])
    out["r_int_end_ohm"] = float(cols["bat.r_int"][k_soh])
    story = [(float(te), str(text)) for te, text in events if str(text).startswith(BATTERY_EVENT_PREFIXES)]
    out["events"] = [[round(te, 2), text] for te, text in story]
    acting = [(te, _battery_failsafe_kind(text)) for te, text in story if _battery_failsafe_kind(text)]
    out["failsafe_kind"] = acting[0][1] if acting else "none"
    out["failsafe_s"] = acting[0][0] if acting else math.nan
    out["failsafe_after_takeoff_s"] = acting[0][0] - t_to if acting else math.nan
    t_eod = acting[0][0] if acting else t_end
    k_eod = min(int(np.searchsorted(t, t_eod)), k_air_last)
    eod = float(cols["bat.eod_soc"][k_eod])
    out["eod_soc_flight"] = eod
    out["critical_soc"] = eod + crit_thr * (1.0 - eod) if math.isfinite(eod) else math.nan
    out["touchdown_soc_true"] = float(soc_true[k_td]) if landed else math.nan
    out["touchdown_soc_est"] = float(soc_est[k_td]) if landed else math.nan
    k_home = max(k_to - 1, 0)                         # where it stood before the takeoff
    out["touchdown_home_m"] = float(math.hypot(cols["truth.pos_n_m"][k_td] - cols["truth.pos_n_m"][k_home],
                                               cols["truth.pos_e_m"][k_td] - cols["truth.pos_e_m"][k_home])) \
        if landed else math.nan
    w = cols["bat.warning"][k_to:k_td + 1]
    out["warning_max"] = int(np.nanmax(w)) if np.any(np.isfinite(w)) else 0
    return out


@dataclass(frozen=True)
class Check:
    """One expectation: what, the measured figure, the bound, and whether it holds."""

    name: str
    measured: Any
    bound: Any
    ok: bool

    def line(self) -> str:
        return f"{'PASS' if self.ok else 'FAIL'}  {self.name}: {fmt_value(self.measured)} (expect {self.bound})"


def fmt_value(v: Any) -> str:
    if v is None:
        return "never"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3f}"
    return str(v)


def _le(name: str, value: float | None, bound: float) -> Check:
    ok = value is not None and math.isfinite(value) and value <= bound
    return Check(name, value, f"<= {bound:g}", bool(ok))


def evaluate(metrics: dict[str, Any], expect: ExpectConfig) -> list[Check]:
    """The checks of ``expect`` on a metrics dict (as :func:`score` builds it)."""
    checks: list[Check] = []
    faults = metrics["faults"]
    if expect.isolated_actuators is not None:
        want = sorted(f"motor{m}" for m in expect.isolated_actuators)
        got = sorted(u for u in metrics["isolated_units"] if u.startswith("motor"))
        checks.append(Check("isolated actuators", got, want, got == want))
    if expect.isolated_sensors is not None:
        want = sorted(expect.isolated_sensors)
        got = sorted(u for u in metrics["isolated_units"] if not u.startswith("motor"))
        checks.append(Check("isolated sensors", got, want, got == want))
    if expect.max_detection_delay_s is not None:
        for f in faults:
            checks.append(_le(f"isolation delay {f['unit']} ({f['kind']}) [s]",
                              f["isolation_delay_s"], expect.max_detection_delay_s))
    for key, name in (("max_alt_dev_m", "alt_dev_m"), ("max_pos_dev_m", "pos_dev_m"),
                      ("max_att_dev_deg", "att_dev_deg"), ("max_yaw_dev_deg", "yaw_dev_deg"),
                      ("max_tilt_deg", "tilt_max_deg"), ("max_touchdown_m_s", "touchdown_speed_m_s")):
        bound = getattr(expect, key)
        if bound is not None:
            checks.append(_le(name, metrics[name], bound))
    if expect.max_estimate_error is not None or expect.max_estimate_settle_s is not None:
        tol = expect.max_estimate_error
        for f in faults:
            if f["true_effectiveness"] is None:
                continue
            if tol is not None:
                checks.append(_le(f"estimate error {f['unit']}", f["estimate_error"], tol))
            if expect.max_estimate_settle_s is not None:
                checks.append(_le(f"estimate settle {f['unit']} [s]", f["estimate_settle_s"],
                                  expect.max_estimate_settle_s))
    if expect.zero_false_alarms:
        n = metrics["false_alarm_count"]
        checks.append(Check("false alarms", n, 0, n == 0))
    if expect.must_land:
        checks.append(Check("landed and disarmed", metrics["landed"], True, bool(metrics["landed"])))
    if expect.must_complete:
        checks.append(Check("plan completed", metrics["completed"], True, bool(metrics["completed"])))
    bat = metrics.get("battery") or {}
    if expect.max_soc_error is not None:
        checks.append(_le(f"battery SoC error after {expect.soc_error_from_s:g} s",
                          bat.get("soc_error_max"), expect.max_soc_error))
    if expect.max_endurance_error is not None:
        checks.append(_le(f"endurance prediction error from {100 * expect.endurance_from_frac:g} % "
                          "of the flight [fraction]", bat.get("endurance_error_max"),
                          expect.max_endurance_error))
    if expect.max_soh_error is not None:
        checks.append(_le("battery SoH error at the end", bat.get("soh_error_end"), expect.max_soh_error))
    if expect.battery_failsafe is not None:
        got = bat.get("failsafe_kind", "none")
        checks.append(Check("first battery failsafe", got, expect.battery_failsafe,
                            got == expect.battery_failsafe))
    if expect.land_above_critical:
        crit = bat.get("critical_soc")
        soc = [bat.get("touchdown_soc_true"), bat.get("touchdown_soc_est")]
        ok = all(isinstance(v, float) and math.isfinite(v) for v in [crit, *soc]) and min(soc) > crit
        checks.append(Check("touchdown SoC (truth, estimate) above the critical level",
                            [None if v is None else round(v, 4) for v in soc],
                            f"> {fmt_value(crit)}", bool(ok)))
    if expect.max_home_distance_m is not None:
        checks.append(_le("touchdown distance from home [m]", bat.get("touchdown_home_m"),
                          expect.max_home_distance_m))
    return checks


def is_battery_scenario(cfg: ScenarioConfig) -> bool:
    """Whether a scenario is about the battery (its metrics get a ``battery`` block, its run a
    battery plot): battery expectations, circle / patrol steps, battery faults or a world pack."""
    e = cfg.expect
    return (any(v is not None for v in (e.max_soc_error, e.max_endurance_error, e.max_soh_error,
                                        e.battery_failsafe, e.max_home_distance_m))
            or e.land_above_critical or any(st.do in LOOP_STEPS for st in cfg.plan)
            or any(f.target in ("battery", "battery_sensor") for f in cfg.faults)
            or cfg.world.battery != BatteryScenario())


def score(trace: ScenarioTrace, faults: list, cols: dict[str, np.ndarray], records: list[StepRecord],
          t_hover_s: float, landed: bool, completed: bool, failure: str, touchdown_m_s: float,
          tol: float = 0.05) -> dict[str, Any]:
    """All metrics of a run (JSON-ready dict)."""
    t_last = float(trace.t_s[-1]) if len(trace.t_s) else 0.0
    if faults:
        t0 = min(f.start_s for f in faults)
        t_last_fault = max(f.start_s for f in faults)
        step = next((r for r in records if r.t_start_s <= t_last_fault
                     and (not math.isfinite(r.t_end_s) or t_last_fault < r.t_end_s)), None)
        t1 = step.t_end_s if step is not None and math.isfinite(step.t_end_s) else t_last
    else:
        t0 = t_hover_s if math.isfinite(t_hover_s) else 0.0
        land = next((r.t_start_s for r in records if r.do in ("land", "wait_landed")), math.nan)
        t1 = land if math.isfinite(land) else t_last
    outcomes = score_faults(trace, faults, t1, tol)
    alarms = false_alarms(trace, faults)
    isolated = sorted(u for u, m in _unit_masks(trace).items() if np.any(m))
    dev = deviation_metrics(cols, t0, t1)
    delays = [o.isolation_delay_s for o in outcomes]
    detections = [o.detection_delay_s for o in outcomes]

    def worst(values: list[float | None]) -> float | None:
        return max(values) if values and all(v is not None for v in values) else None

    m: dict[str, Any] = {
        "window_s": [round(t0, 3), round(t1, 3)],
        "detection_delay_s": worst(detections),   # the slowest fault's; None = one never
        "isolation_delay_s": worst(delays),
        "isolation_correct": bool(all(d is not None for d in delays)
                                  and not any(u != "detected" for _, u in alarms)),
        "isolated_units": isolated,
        "false_alarm_count": len(alarms),
        "false_alarms": [[round(tk, 3), u] for tk, u in alarms[:50]],
        "estimate_error_max": max((o.estimate_error for o in outcomes if o.estimate_error is not None),
                                  default=None),
        **dev,
        "touchdown_speed_m_s": touchdown_m_s,
        "landed": bool(landed),
        "completed": bool(completed),
        "failure": failure,
        "steps": [{k: round(v, 4) if isinstance(v, float) else v for k, v in dataclasses.asdict(r).items()}
                  for r in records],
        "faults": [o.as_dict() for o in outcomes],
    }
    return {k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else
                (None if isinstance(v, float) else v)) for k, v in m.items()}
