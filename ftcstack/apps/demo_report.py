"""What the demo flight showed: the fault (injection, detection, isolation, effectiveness,
deviations), the battery at the end, the printed lines and the fault PNG.

From the vehicle's log and the STATUSTEXTs the ground script received.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:                     # numpy is imported lazily (a fast --help)
    import numpy as np

#: the demo's fault: MAV_CMD_INJECT_FAILURE motor OFF on the 2nd leg (north-east corner -> east),
#: this long after its DO_REPOSITION (vehicle time, mid-leg at cruise speed); judged over a window
DEMO_FAULT_LEG, DEMO_FAULT_AFTER_S, DEMO_FAULT_WINDOW_S = 2, 2.5, 3.0
_FAULT_TEXT = re.compile(r"motor|fault|failure|actuator|effectiveness|alloc|isolat|\bESC\b|yaw|"
                         r"cannot hold|control", re.IGNORECASE)



def _first_rise(t: np.ndarray, x: np.ndarray, after_s: float) -> float:
    """Vehicle time of the first log row at or after ``after_s`` where ``x`` > 0.5 (NaN: never)."""
    import numpy as np
    rows = np.flatnonzero((t >= after_s - 1e-9) & (np.nan_to_num(x) > 0.5))
    return float(t[rows[0]]) if len(rows) else math.nan


def _num(x: float, nd: int = 3) -> float | None:
    return round(float(x), nd) if math.isfinite(x) else None


def demo_fault_summary(cols: dict, events: list, motor: int, n_motors: int, t_sent_s: float,
                       texts: list[tuple[float, str]], legs: list, altitude_m: float,
                       window_s: float = DEMO_FAULT_WINDOW_S) -> dict:
    """What the demo's fault did, from the vehicle's log and the STATUSTEXTs it sent.

    Injection time t_f: the log's "fault injected: motor M" event (else the first row with
    ``truth.rotorM_eff`` < 0.5, else the vehicle time the command was sent at). Delays from the STATUSTEXTs (the
    first "detected" text, the first "motor M ... isolated" text; vehicle time as received,
    see :class:`_TextClock`) and, where the log has them, from the FDD columns (first row of
    ``fdd.detected`` / ``fdd.motorM_isolated`` at or after t_f, 50 Hz rows). Effectiveness: the
    log's ``fdd.effM`` (estimate, 1 sigma, accepted) at the end of the window and of the flight,
    else the last "motor M: effectiveness E" text. Deviations (truth): altitude from
    ``altitude_m`` above the start, horizontal distance from the line of the leg being flown,
    max tilt; over [t_f, t_f + window_s] and, as the healthy baseline, [t_f - window_s, t_f]."""
    import numpy as np
    t = cols["t_s"]
    t_f = math.nan
    for t_ev, text in events:
        if re.search(rf"fault injected: motor {motor}\b", str(text)):
            t_f = float(t_ev)
            break
    eff_col = cols.get(f"truth.rotor{motor}_eff")
    if not math.isfinite(t_f) and eff_col is not None:
        t_f = _first_rise(t, np.nan_to_num(eff_col, nan=1.0) < 0.5, t[0])
    if not math.isfinite(t_f):
        t_f = t_sent_s
    out: dict = {"motor": motor, "kind": "off", "leg": DEMO_FAULT_LEG, "injected_t_s": _num(t_f),
                 "command_sent_t_s": _num(t_sent_s)}
    # -- the vehicle's words (over MAVLink)
    related = [(ts, text) for ts, text in texts if _FAULT_TEXT.search(text)]
    out["statustexts"] = [{"t_s": _num(ts), "text": text} for ts, text in related]
    iso_re = re.compile(r"\bmotor (\d+)\b[^0-9]*\bisolated", re.IGNORECASE)
    t_det = next((ts for ts, text in related if "detected" in text.lower()), math.nan)
    t_iso = next((ts for ts, text in related if (mm := iso_re.search(text)) and int(mm[1]) == motor),
                 math.nan)
    blamed_text = sorted({int(mm[1]) for _, text in related if (mm := iso_re.search(text))})
    out["detected_text_t_s"], out["isolated_text_t_s"] = _num(t_det), _num(t_iso)
    out["detection_delay_text_s"] = _num(t_det - t_f)
    out["isolation_delay_text_s"] = _num(t_iso - t_f)
    out["isolated_motors_text"] = blamed_text
    out.update(_fdd_columns(cols, motor, n_motors, t_f, window_s))
    est = [float(mm[1]) for _, text in related
           if (mm := re.search(rf"\bmotor {motor}: effectiveness ([0-9.]+)", text))]
    out["effectiveness_text"] = est[-1] if est else None
    out["window_s"] = window_s
    out["after_fault"] = _deviations(cols, legs, altitude_m, t_f, t_f + window_s) \
        if math.isfinite(t_f) else {}
    out["before_fault"] = _deviations(cols, legs, altitude_m, t_f - window_s, t_f) \
        if math.isfinite(t_f) else {}
    return out


def _fdd_columns(cols: dict, motor: int, n_motors: int, t_f: float, window_s: float) -> dict:
    """From the log's FDD columns (when it has them): detection and isolation delays after
    ``t_f``, the isolated motors, a detection before the fault, and motor ``motor``'s
    effectiveness (estimate, 1 sigma, accepted) ``window_s`` after the fault and at the end."""
    import numpy as np
    t = cols["t_s"]
    out: dict = {}
    has_fdd = f"fdd.motor{motor}_isolated" in cols and not np.all(np.isnan(cols[f"fdd.motor{motor}_isolated"]))
    out["log_has_fdd"] = bool(has_fdd)
    if not has_fdd:
        return out
    t_det_log = _first_rise(t, cols["fdd.detected"], t_f)
    t_iso_log = _first_rise(t, cols[f"fdd.motor{motor}_isolated"], t_f)
    out["detection_delay_log_s"] = _num(t_det_log - t_f)
    out["isolation_delay_log_s"] = _num(t_iso_log - t_f)
    out["isolated_motors_log"] = [i + 1 for i in range(n_motors)
                                  if np.nanmax(np.nan_to_num(cols[f"fdd.motor{i + 1}_isolated"])) > 0.5]
    false_rows = (t < t_f) & (np.nan_to_num(cols["fdd.detected"]) > 0.5)
    out["detected_before_fault"] = bool(false_rows.any())
    k_win = int(np.searchsorted(t, t_f + window_s))
    k_win = min(k_win, len(t) - 1)
    armed = cols["status.armed"] > 0.5
    k_end = int(np.flatnonzero(armed)[-1]) if armed.any() else len(t) - 1
    for label, k in (("window_end", k_win), ("flight_end", k_end)):
        out[f"effectiveness_{label}"] = {
            "estimate": _num(cols[f"fdd.eff{motor}"][k]),
            "std": _num(cols[f"fdd.eff{motor}_std"][k]),
            "accepted": _num(cols[f"fdd.eff{motor}_accepted"][k])}
    return out


def _deviations(cols: dict, legs: list, altitude_m: float, t0: float, t1: float) -> dict:
    """Truth over [t0, t1] while flying: max altitude error from ``altitude_m``, max distance
    from the legs being flown, max tilt."""
    import numpy as np
    from ftcstack.harness.metrics import cross_track_legs
    t = cols["t_s"]
    flying = (cols["status.armed"] > 0.5) & (cols["status.landed_state"] != 1)
    sel = (t >= t0) & (t <= t1) & flying
    alt = np.abs(-cols["truth.pos_d_m"][sel] - altitude_m)
    win = [type(g)(max(g.t_start_s, t0), min(g.t_end_s, t1), g.start_ne_m, g.end_ne_m)
           for g in legs if g.t_end_s > t0 and g.t_start_s < t1]
    ct = cross_track_legs(t, cols["truth.pos_n_m"], cols["truth.pos_e_m"], flying, win)
    tilt = np.degrees(np.arccos(np.clip(np.cos(cols["truth.roll_rad"][sel])
                                        * np.cos(cols["truth.pitch_rad"][sel]), -1, 1)))
    return {"alt_dev_max_m": _num(alt.max() if len(alt) else math.nan),
            "horiz_dev_max_m": _num(ct.max() if len(ct) else math.nan),
            "tilt_max_deg": _num(tilt.max() if len(tilt) else math.nan, 2)}


def demo_battery_summary(cols: dict) -> dict | None:
    """The battery monitor at the end of the flight (last airborne log row), against the
    plant's truth: SoC estimate and truth, coulomb counting, SoH, predicted flight endurance
    and remaining time, charge drawn. None when the log has no battery estimate."""
    import numpy as np
    if "bat.soc" not in cols or "truth.on_ground" not in cols:
        return None
    air = np.flatnonzero(cols["truth.on_ground"] < 0.5)
    ok = air[np.isfinite(cols["bat.soc"][air])] if len(air) else air
    if not len(ok):
        return None
    k = int(ok[-1])

    def val(name: str) -> float:
        return _num(float(cols[name][k])) if name in cols else None

    return {"t_s": val("t_s"), "soc": val("bat.soc"), "soc_truth": val("truth.battery_soc"),
            "soc_coulomb": val("bat.soc_cc"), "soh": val("bat.soh"), "endurance_s": val("bat.fe_s"),
            "remaining_s": val("bat.rmt_s"), "consumed_mah": val("bat.consumed_mah"),
            "voltage_v": val("truth.battery_v")}


def demo_fault_isolated(fault: dict | None) -> bool:
    """The demo's claim: the injected motor, and only it, was isolated (STATUSTEXT and, when the
    log has FDD columns, the log agree)."""
    if not fault:
        return False
    want = [fault["motor"]]
    return fault["isolated_motors_text"] == want and \
        (not fault["log_has_fdd"] or fault.get("isolated_motors_log") == want)


def print_demo_fault(fault: dict | None, completed: bool) -> None:
    if fault is None:
        print("  fault: NOT injected (the flight ended before leg "
              f"{DEMO_FAULT_LEG} or the vehicle refused it)")
        return
    m, t_f = fault["motor"], fault["injected_t_s"]

    def s(x: float | None, fmt: str = ".2f", unit: str = " s") -> str:
        return "never" if x is None else f"{x:{fmt}}{unit}"

    print(f"  fault: motor {m} OFF injected at t={t_f:.3f} s (vehicle log; leg {fault['leg']}, "
          f"MAV_CMD_INJECT_FAILURE sent at t={s(fault['command_sent_t_s'])})")
    print("  vehicle STATUSTEXT about it (vehicle time as received, +delay from the fault):")
    texts = fault["statustexts"]
    for row in texts[:10]:
        print(f"    t={row['t_s']:.2f} s (+{row['t_s'] - t_f:.2f}) {row['text']}")
    if len(texts) > 10:
        print(f"    ... {len(texts) - 10} more in the JSON report")
    line = (f"  detected after {s(fault['detection_delay_text_s'])}, motor {m} isolated after "
            f"{s(fault['isolation_delay_text_s'])} (STATUSTEXT)")
    if fault["log_has_fdd"]:
        line += (f"; log FDD columns: {s(fault.get('detection_delay_log_s'))}, "
                 f"{s(fault.get('isolation_delay_log_s'))}")
    blamed = fault.get("isolated_motors_log", fault["isolated_motors_text"])
    print(line + f"; isolated: {', '.join(f'motor {i}' for i in blamed) or 'none'}")
    eff = fault.get("effectiveness_window_end")
    said = "" if fault["effectiveness_text"] is None else \
        f"; last STATUSTEXT said {fault['effectiveness_text']:.2f}"
    if eff is not None:
        end = fault["effectiveness_flight_end"]
        held = " (held: a dropped motor is not observable)" \
            if eff["std"] is not None and eff["std"] > 0.5 else ""
        print(f"  effectiveness of motor {m} (truth 0), log FDD columns: estimate "
              f"{s(eff['estimate'], '.3f', '')}, 1-sigma {s(eff['std'], '.2f', '')}{held}, "
              f"{fault['window_s']:g} s after the fault; the mixer uses "
              f"{s(end['accepted'], '.2f', '')} at the end{said}")
    else:
        print(f"  effectiveness of motor {m} (truth 0): {s(fault['effectiveness_text'], '.2f', '')} "
              "(from STATUSTEXT; the log has no FDD columns)")
    a, b = fault["after_fault"], fault["before_fault"]
    print(f"  {fault['window_s']:g} s after the fault (truth): max altitude deviation "
          f"{s(a['alt_dev_max_m'], '.3f', ' m')}, max deviation from the leg "
          f"{s(a['horiz_dev_max_m'], '.3f', ' m')}, max tilt {s(a['tilt_max_deg'], '.1f', ' deg')} "
          f"(the {fault['window_s']:g} s before: {s(b['alt_dev_max_m'], '.3f', ' m')}, "
          f"{s(b['horiz_dev_max_m'], '.3f', ' m')}, {s(b['tilt_max_deg'], '.1f', ' deg')})")
    print(f"  square {'completed' if completed else 'NOT completed'} with motor {m} off; "
          f"fault isolated correctly: {demo_fault_isolated(fault)}")


def plot_demo_fault(cols: dict, fault: dict, n_motors: int, legs: list, altitude_m: float,
                     png: Path) -> Path:
    """The demo's fault PNG: altitude error and distance from the square's path (truth),
    roll/pitch, true vs estimated effectiveness; injection (red dashed), detection (orange) and
    isolation (green dotted) marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    t = cols["t_s"]
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    fig.suptitle(f"ftcstack demo: motor {fault['motor']} off at t = {fault['injected_t_s']} s "
                 f"(leg {fault['leg']} of the square)")
    ax = axes[0]
    flying = (cols["status.armed"] > 0.5) & (cols["status.landed_state"] != 1)
    n, e = cols["truth.pos_n_m"], cols["truth.pos_e_m"]
    path = np.full(len(t), np.inf)
    for g in legs:                  # distance to the nearest leg segment of the square
        a, b = np.asarray(g.start_ne_m), np.asarray(g.end_ne_m)
        d = b - a
        u = np.clip(((n - a[0]) * d[0] + (e - a[1]) * d[1]) / max(float(d @ d), 1e-9), 0.0, 1.0)
        path = np.minimum(path, np.hypot(n - a[0] - u * d[0], e - a[1] - u * d[1]))
    t_legs = (t >= legs[0].t_start_s) & (t <= legs[-1].t_end_s) if legs else np.zeros(len(t), bool)
    t_f = fault.get("injected_t_s")
    t0_plot = max(float(t[0]), t_f - 10.0) if t_f is not None else float(t[0])
    before_land = flying & (t >= t0_plot) & (t <= legs[-1].t_end_s if legs else True)
    ax.plot(t, np.where(before_land, -cols["truth.pos_d_m"] - altitude_m, np.nan),
            label=f"altitude - {altitude_m:g} m (until the landing)")
    ax.plot(t, np.where(t_legs & flying, path, np.nan), color="tab:purple",
            label="distance from the square's path")
    ax.set_ylabel("deviation, truth [m]")
    ax = axes[1]
    for name in ("roll", "pitch"):
        ax.plot(t, np.degrees(cols[f"truth.{name}_rad"]), lw=0.8, label=f"{name} truth")
    ax.set_ylabel("attitude [deg]")
    ax.legend(fontsize=7, loc="best")
    ax = axes[2]
    cmap = plt.get_cmap("tab10")
    for i in range(n_motors):
        c = cmap(i % 10)
        if f"truth.rotor{i + 1}_eff" in cols:
            ax.plot(t, cols[f"truth.rotor{i + 1}_eff"], color=c, lw=1.5, label=f"m{i + 1} true")
        if f"fdd.eff{i + 1}" in cols:
            ax.plot(t, cols[f"fdd.eff{i + 1}"], color=c, lw=0.8, ls="--", label=f"m{i + 1} est.")
    ax.set_ylabel("effectiveness [-]")
    ax.set_ylim(-0.05, 1.15)
    ax.legend(ncol=8, fontsize=6, loc="lower left")
    ax.set_xlabel("vehicle time [s]")
    marks = [(t_f, "tab:red", "--", "injected")]
    for key, color, ls, what in (("detection_delay_log_s", "tab:orange", "-", "detected"),
                                 ("isolation_delay_log_s", "tab:green", ":", "isolated")):
        d = fault.get(key)
        if d is None:
            d = fault.get(key.replace("_log_", "_text_"))
        if t_f is not None and d is not None:
            marks.append((t_f + d, color, ls, what))
    for x, color, ls, what in marks:
        if x is None:
            continue
        for k, a in enumerate(axes):
            a.axvline(x, color=color, ls=ls, lw=1.2, label=f"{what} t={x:.2f} s" if k == 0 else None)
    axes[0].legend(fontsize=7, loc="best")
    for a in axes:
        a.grid(True, alpha=0.3)
    if t_f is not None:
        armed = np.flatnonzero(cols["status.armed"] > 0.5)
        t_end = float(t[armed[-1]]) if len(armed) else float(t[-1])
        axes[0].set_xlim(t0_plot, t_end + 2.0)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=80)
    plt.close(fig)
    return png
