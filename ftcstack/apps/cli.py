"""The ``ftcstack`` command: launch, fleet, fleet-goal, demo, plot, bench, airframes, scenario,
campaign.

A bad config file or argument ends the command with one line naming the file and field (or the
argument) on stderr and exit code 2; nothing else is printed as a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ftcstack.config import ConfigError, list_airframes, load_airframe

if TYPE_CHECKING:                     # numpy is imported lazily (a fast --help)
    import numpy as np


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def _world(args: argparse.Namespace):
    from vehicles.base import WorldConfig
    return WorldConfig(seed=args.seed, exact_plant=args.exact_plant)


def _add_vehicle_args(p: argparse.ArgumentParser, default_airframe: str = "octo_x8_coax") -> None:
    p.add_argument("--airframe", default=default_airframe,
                   help=f"airframe name in configs/vehicles or a YAML path (default {default_airframe})")
    p.add_argument("--seed", type=int, default=0, help="seed of the plant's perturbation, noise and wind")
    p.add_argument("--exact-plant", action="store_true",
                   help="the plant uses the nominal airframe (no seeded perturbation)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="run as fast as possible (deterministic)")
    mode.add_argument("--speedup", type=_positive, default=None,
                      help="real time, N simulated seconds per wall second")


def default_links(instance: int) -> list[str]:
    """PX4 SITL's: ground station 127.0.0.1:14550, API/offboard 127.0.0.1:14540+i."""
    return ["udpout:127.0.0.1:14550", f"udpout:127.0.0.1:{14540 + instance}"]


def _instance_params(args: argparse.Namespace):  # noqa: ANN202 - (ParamStore, Path)
    """The instance's ParamStore from its params file (unknown / bad entries skipped with a
    line on stderr) and the file's path (default params/instance<N>.yaml)."""
    from ftcstack.params import ParamStore
    params = ParamStore()
    params_path = Path(args.params or f"params/instance{args.instance}.yaml")
    if params_path.exists():
        for problem in params.load(params_path):
            print(f"ftcstack: {problem} (skipped)", file=sys.stderr)
    return params, params_path


def _open_links(parsed: list, tlog_dir: Path | None = None, instance: int = 0) -> list | None:
    """Open the MAVLink links (a .tlog each into ``tlog_dir``); None after printing why."""
    from ftcstack.mavlink.links import LinkAddressError, open_link
    links = []
    try:
        for k, addr in enumerate(parsed):
            tlog = tlog_dir / f"i{instance}_link{k}_{addr.kind}_{addr.port}.tlog" if tlog_dir else None
            links.append(open_link(addr, tlog))
    except LinkAddressError as err:
        print(f"ftcstack: {err}", file=sys.stderr)
        for link in links:
            link.close()
        return None
    return links


def _stop_flag() -> dict:
    """{"flag": False}, set True by SIGTERM / SIGINT (the loop then stops cleanly)."""
    stop = {"flag": False}

    def on_signal(signum, _frame):  # noqa: ANN001
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return stop


def _print_running(instance: int, name: str, clock, parsed: list, extra: str = "") -> None:  # noqa: ANN001
    print(f"ftcstack: vehicle {instance} (sysid {1 + instance}) {name} running"
          f" ({'lockstep' if clock is None else f'real time x{clock.speedup:g}'}); MAVLink "
          f"{', '.join(str(a) for a in parsed)}{extra}; Ctrl-C to stop", flush=True)


def cmd_launch(args: argparse.Namespace) -> int:
    from ftcstack.harness.plant_sitl import plant_vehicle_names
    if args.airframe in plant_vehicle_names():        # one of the papers' own plants
        return _launch_plant(args)
    airframe = load_airframe(args.airframe)
    from ftcstack.clock import RealTimeClock
    from ftcstack.mavlink.links import LinkAddress, LinkAddressError
    from ftcstack.harness.sitl import SitlVehicle

    if not 0 <= args.instance <= 253:
        print(f"ftcstack: --instance must be in 0..253, got {args.instance}", file=sys.stderr)
        return 2
    addresses = args.mavlink or default_links(args.instance)
    try:
        parsed = [LinkAddress.parse(a) for a in addresses]
    except LinkAddressError as err:
        print(f"ftcstack: {err}", file=sys.stderr)
        return 2
    params, params_path = _instance_params(args)
    from ftcstack.apps.fleet_cli import FleetArgError, join_fleet, spawn_world
    world = _world(args)
    if args.fleet or args.spawn is not None:
        world = spawn_world(world, args.fleet_origin, args.spawn)
    sim = SitlVehicle(airframe, world, params=params, log_rate_hz=args.log_rate)
    from vehicles.faults import parse_fault
    for text in args.fault or []:
        try:
            sim.inject(parse_fault(text))
        except ValueError as err:
            msg = str(err)
            print(f"ftcstack: {msg if msg.startswith('bad fault') else f'bad fault {text!r}: {msg}'}",
                  file=sys.stderr)
            return 2
    links = _open_links(parsed, Path(args.tlog_dir) if args.tlog_dir else None, args.instance)
    if links is None:
        return 2
    log_path = Path(args.log or f"logs/launch_{airframe.name}_i{args.instance}.npz")
    if args.fleet:
        try:
            join_fleet(args, sim, 1 + args.instance, log_path)
        except FleetArgError as err:
            print(f"ftcstack: {err}", file=sys.stderr)
            for link in links:
                link.close()
            return 2
    sim.attach_mavlink(links, sysid=1 + args.instance, params_path=params_path)
    clock = None if args.lockstep else RealTimeClock(sim.tick_us, args.speedup or 1.0)
    stop = _stop_flag()
    _print_running(args.instance, airframe.name, clock, parsed,
                   f"; fleet {args.fleet!r}" if args.fleet else "")
    max_time = args.duration if args.duration else 1e9
    try:
        sim.run(lambda s: stop["flag"], max_time, clock=clock)
    finally:
        sim.endpoint.close()
        sim.close_fleet()
        sim.log.save(log_path)
        print(f"ftcstack: stopped at t={sim.t_s:.2f} s; log {log_path}", flush=True)
    return 0


def _launch_plant(args: argparse.Namespace) -> int:
    """``ftcstack launch --airframe <plant>``: one of the papers' plants as a MAVLink vehicle
    (ftcstack/harness/plant_sitl.py, docs/MAVLINK.md "The papers' plants")."""
    from ftcstack.clock import RealTimeClock
    from ftcstack.mavlink.links import LinkAddress, LinkAddressError
    from ftcstack.harness.plant_sitl import PLANT_VEHICLES, PlantSitlVehicle
    if args.fault or args.fleet:
        print("ftcstack: --fault / --fleet are for multirotors; inject a plant's actuator fault "
              "with MAV_CMD_INJECT_FAILURE (unit 101)", file=sys.stderr)
        return 2
    if not 0 <= args.instance <= 253:
        print(f"ftcstack: --instance must be in 0..253, got {args.instance}", file=sys.stderr)
        return 2
    try:
        parsed = [LinkAddress.parse(a) for a in (args.mavlink or default_links(args.instance))]
    except LinkAddressError as err:
        print(f"ftcstack: {err}", file=sys.stderr)
        return 2
    params, params_path = _instance_params(args)
    sim = PlantSitlVehicle(PLANT_VEHICLES[args.airframe], seed=args.seed,
                           exact_plant=args.exact_plant, params=params)
    links = _open_links(parsed)
    if links is None:
        return 2
    sim.attach_mavlink(links, sysid=1 + args.instance, params_path=params_path)
    clock = None if args.lockstep else RealTimeClock(sim.tick_us, args.speedup or 1.0)
    stop = _stop_flag()
    log_path = Path(args.log or f"logs/launch_{args.airframe}_i{args.instance}.npz")
    _print_running(args.instance, args.airframe, clock, parsed)
    try:
        sim.run(lambda s: stop["flag"], args.duration or 1e9, clock=clock)
    finally:
        sim.endpoint.close()
        sim.log.save(log_path)
        print(f"ftcstack: stopped at t={sim.t_s:.2f} s; log {log_path}", flush=True)
    return 0


DEMO_SPEEDUP = 4.0
DEMO_HOLD_S, DEMO_SETTLE_S = 6.0, 2.0
#: the demo's fault: MAV_CMD_INJECT_FAILURE motor OFF on the 2nd leg (north-east corner -> east),
#: this long after its DO_REPOSITION (vehicle time, mid-leg at cruise speed); judged over a window
DEMO_FAULT_LEG, DEMO_FAULT_AFTER_S, DEMO_FAULT_WINDOW_S = 2, 2.5, 3.0
_FAULT_TEXT = re.compile(r"motor|fault|failure|actuator|effectiveness|alloc|isolat|\bESC\b|yaw|"
                         r"cannot hold|control", re.IGNORECASE)


class _TextClock:
    """Vehicle time of each STATUSTEXT the ground script receives: the ``time_boot_ms`` of the
    first time-stamped message after it (an upper bound, at most one ATTITUDE period (20 Hz)
    late), so delays computed from it are never understated."""

    def __init__(self, v) -> None:  # noqa: ANN001 - gcs_tools.common.Vehicle
        self.v = v
        self.times_s: list[float] = []
        v.on_message = self

    def __call__(self, msg) -> None:  # noqa: ANN001
        if msg.get_srcSystem() != self.v.sysid or msg.get_type() == "STATUSTEXT":
            return
        tb = getattr(msg, "time_boot_ms", None)
        if isinstance(tb, int) and tb > 0 and len(self.times_s) < len(self.v.statustexts):
            self.times_s += [tb * 1e-3] * (len(self.v.statustexts) - len(self.times_s))

    def texts(self, start: int = 0) -> list[tuple[float, str]]:
        """(vehicle time s, text) of the STATUSTEXTs from index ``start`` on (the last ones,
        with nothing after them, get the latest vehicle time)."""
        end_s = self.v.vehicle_time_s
        times = self.times_s + [end_s] * (len(self.v.statustexts) - len(self.times_s))
        return [(times[k], text) for k, (_, _, text) in enumerate(self.v.statustexts) if k >= start]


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
    from ftcstack.harness.metrics import cross_track_legs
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
    # -- the log's FDD columns (when the log has them)
    has_fdd = f"fdd.motor{motor}_isolated" in cols and not np.all(np.isnan(cols[f"fdd.motor{motor}_isolated"]))
    out["log_has_fdd"] = bool(has_fdd)
    if has_fdd:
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
        k_end = int(np.flatnonzero(cols["status.armed"] > 0.5)[-1]) if (cols["status.armed"] > 0.5).any()             else len(t) - 1
        for label, k in (("window_end", k_win), ("flight_end", k_end)):
            out[f"effectiveness_{label}"] = {
                "estimate": _num(cols[f"fdd.eff{motor}"][k]),
                "std": _num(cols[f"fdd.eff{motor}_std"][k]),
                "accepted": _num(cols[f"fdd.eff{motor}_accepted"][k])}
    est = [float(mm[1]) for _, text in related
           if (mm := re.search(rf"\bmotor {motor}: effectiveness ([0-9.]+)", text))]
    out["effectiveness_text"] = est[-1] if est else None
    # -- what the fault did to the flight (truth)
    flying = (cols["status.armed"] > 0.5) & (cols["status.landed_state"] != 1)

    def deviations(t0: float, t1: float) -> dict:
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

    out["window_s"] = window_s
    out["after_fault"] = deviations(t_f, t_f + window_s) if math.isfinite(t_f) else {}
    out["before_fault"] = deviations(t_f - window_s, t_f) if math.isfinite(t_f) else {}
    return out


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


def _print_demo_fault(fault: dict | None, completed: bool) -> None:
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


def _plot_demo_fault(cols: dict, fault: dict, n_motors: int, legs: list, altitude_m: float,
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


def _stop_vehicle(proc) -> int:  # noqa: ANN001
    """SIGTERM the vehicle process by its pid; wait for it to save its log (kill after 60 s)."""
    import subprocess
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def cmd_demo(args: argparse.Namespace) -> int:
    """The demo over MAVLink: a vehicle process (``ftcstack launch``) flown by gcs_tools."""
    import os
    import subprocess

    airframe = load_airframe(args.airframe)
    from ftcstack.harness.flightlog import read_log
    from ftcstack.harness.metrics import FlownLeg, hold_window_from_log, legs_flight_metrics, touchdown_speed_from_log
    from ftcstack.harness.plot import plot_log
    from gcs_tools import fly
    from gcs_tools import params as gcs_params
    from gcs_tools.common import M, GcsError, Refused, Vehicle
    from gcs_tools.inject import inject
    from gcs_tools.plot import plot_tlog

    n_motors = len(airframe.rotors)
    motor = None if args.no_fault else (1 if args.fault is None else args.fault)
    if motor is not None and not 1 <= motor <= n_motors:
        print(f"ftcstack demo: --fault {motor}: {airframe.name} has motors 1..{n_motors}", file=sys.stderr)
        return 2

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"demo_{airframe.name}_s{args.seed}"
    log_path, params_path = out / f"{stem}.npz", out / f"{stem}_params.yaml"
    tlog_dir, console_path = out / f"{stem}_tlog", out / f"{stem}_vehicle.txt"
    for old in [log_path, params_path, *(tlog_dir.glob("*.tlog") if tlog_dir.is_dir() else [])]:
        old.unlink(missing_ok=True)                   # a fresh params file, no stale outputs
    pace = ["--lockstep"] if args.lockstep else ["--speedup", f"{args.speedup:g}"]
    pace_text = "lockstep" if args.lockstep else f"real time x{args.speedup:g}"
    fault_text = "" if motor is None else \
        f"motor {motor} OFF {DEMO_FAULT_AFTER_S:g} s into leg {DEMO_FAULT_LEG}, "
    print(f"ftcstack demo: {airframe.name}, seed {args.seed}: takeoff to {args.altitude:g} m, "
          f"{args.side:g} m square at {args.speed:g} m/s, {fault_text}land; over MAVLink ({pace_text})",
          flush=True)

    gcs = Vehicle("udpin:127.0.0.1:0", sysid=1, echo_statustext=False)   # a free port, picked now
    text_clock = _TextClock(gcs)
    injected = {"t_sent_s": math.nan, "mark": 0}

    def say(text: str) -> None:
        print(f"  gcs: {text}", flush=True)

    def on_leg(k: int, t0_s: float) -> None:
        """Mid-leg DEMO_FAULT_LEG: MAV_CMD_INJECT_FAILURE motor OFF (PX4 semantics)."""
        if motor is None or k != DEMO_FAULT_LEG - 1:
            return
        if not gcs.wait_until(lambda: gcs.vehicle_time_s >= t0_s + DEMO_FAULT_AFTER_S, 60.0):
            raise Refused("the vehicle clock stopped before the fault injection")
        injected["mark"] = len(gcs.statustexts)
        t_sent = gcs.vehicle_time_s
        inject(gcs, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, motor)
        injected["t_sent_s"], injected["leg_t0_s"] = t_sent, t0_s
        first = gcs.statustexts[injected["mark"]][2] if len(gcs.statustexts) > injected["mark"] else ""
        say(f"MAV_CMD_INJECT_FAILURE motor {motor} OFF sent at t={t_sent:.2f} s: accepted"
            + (f" ({first})" if first else ""))

    cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", args.airframe,
           "--seed", str(args.seed), *(["--exact-plant"] if args.exact_plant else []),
           "--instance", "0", "--mavlink", f"udpout:127.0.0.1:{gcs.local_port}", *pace,
           "--params", str(params_path), "--log", str(log_path), "--tlog-dir", str(tlog_dir)]
    wall0 = time.perf_counter()
    console = open(console_path, "w")
    proc = subprocess.Popen(cmd, stdout=console, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    flight = None
    failure = ""
    try:
        deadline = time.monotonic() + 90.0
        while True:
            if proc.poll() is not None:
                raise GcsError(f"the vehicle process exited with {proc.returncode} (see {console_path})", 2)
            try:
                gcs.wait_heartbeat(1.0)
                break
            except GcsError:
                if time.monotonic() > deadline:
                    raise
        print(f"  vehicle pid {proc.pid}, sysid {gcs.sysid}, MAVLink udp 127.0.0.1:{gcs.local_port}", flush=True)
        try:
            if motor is not None:
                echo = gcs_params.set_(gcs, "SYS_FAILURE_EN", 1)
                say(f"SYS_FAILURE_EN = {echo.value} (PARAM_SET): fault injection enabled")
            flight = fly.square(gcs, args.side, args.altitude, args.speed, hold_s=DEMO_HOLD_S,
                                log=say, on_leg=on_leg)
        except Refused as err:
            failure = str(err)
            flight = getattr(err, "flight", None)
            say(f"FAILED: {failure}")
            if gcs.armed and gcs.mode in ("AUTO.LAND", "AUTO.RTL"):
                say(f"the vehicle is in {gcs.mode} on its own; waiting for its disarm")
                try:
                    say(f"disarmed at t={fly.wait_disarmed(gcs, 120.0):.2f} s")
                except Refused as err2:
                    say(str(err2))
        wall = time.perf_counter() - wall0
    except GcsError as err:
        print(f"ftcstack demo: {err}", file=sys.stderr)
        return 2
    finally:
        gcs.close()
        rc = _stop_vehicle(proc)
        console.close()
    if rc != 0 or not log_path.exists():
        print(f"ftcstack demo: the vehicle process ended with {rc} and no log; see {console_path}",
              file=sys.stderr)
        return 2
    cols, meta = read_log(log_path)
    png = plot_log(log_path)
    tlogs = sorted(tlog_dir.glob("*.tlog"))
    tlog_png = plot_tlog(tlogs[0], out / f"{stem}_tlog.png", sysid=1) if tlogs else None
    legs = [FlownLeg(g.t_start_s, g.t_end_s, g.start_ne_m, g.end_ne_m) for g in (flight.legs if flight else [])]
    hold = hold_window_from_log(cols, DEMO_HOLD_S, DEMO_SETTLE_S)
    m = legs_flight_metrics(cols, args.altitude, legs, hold, touchdown_speed_from_log(cols))
    ok = flight is not None and flight.completed and not failure
    fault = None
    if motor is not None and math.isfinite(injected["t_sent_s"]):
        judged = list(legs)
        if len(legs) < DEMO_FAULT_LEG and flight is not None and len(legs) == DEMO_FAULT_LEG - 1:
            hn, he = flight.home_ned_m[0], flight.home_ned_m[1]          # the leg given up
            corner = [(args.side, 0.0), (args.side, args.side), (0.0, args.side), (0.0, 0.0)]
            dn, de = corner[DEMO_FAULT_LEG - 1]
            judged.append(FlownLeg(injected["leg_t0_s"], math.inf, legs[-1].end_ne_m, (hn + dn, he + de)))
        fault = demo_fault_summary(cols, meta.get("events", []), motor, n_motors, injected["t_sent_s"],
                                   text_clock.texts(injected["mark"]), judged, args.altitude)
        fault["isolated_correctly"] = demo_fault_isolated(fault)
        fault["plot"] = str(_plot_demo_fault(cols, fault, n_motors, judged, args.altitude,
                                             out / f"{stem}_fault.png"))
    armed_rows = (cols["status.armed"] > 0.5).nonzero()[0]   # the disarm, exactly, from the log
    sim_time = float(cols["t_s"][min(armed_rows[-1] + 1, len(cols["t_s"]) - 1)]) \
        if ok and len(armed_rows) else float(cols["t_s"][-1])
    report = {"airframe": airframe.name, "seed": args.seed, "completed": ok, "failure": failure,
              "transport": "mavlink", "pace": pace_text, "sim_time_s": round(sim_time, 2),
              "wall_time_s": round(wall, 2), **m.as_dict(),
              "hold_window_s": [round(x, 3) for x in hold],
              "legs": [{"t_start_s": g.t_start_s, "t_end_s": g.t_end_s, "start_ne_m": list(g.start_ne_m),
                        "end_ne_m": list(g.end_ne_m)} for g in legs],
              "log": str(log_path), "plot": str(png), "tlog": str(tlogs[0]) if tlogs else None,
              "tlog_plot": str(tlog_png) if tlog_png else None, "params": str(params_path),
              "vehicle_console": str(console_path),
              "fault": fault, "battery": demo_battery_summary(cols),
              "statustexts": [{"t_s": _num(ts), "text": tx} for ts, tx in text_clock.texts()]}
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2))
    print(f"  flight {'completed' if ok else 'NOT completed: ' + (failure or 'unknown')}"
          f" in {sim_time:.1f} s simulated ({wall:.1f} s wall, vehicle process and MAVLink)")
    print(f"  estimator error (RMS vs truth): attitude {m.est_att_rms_deg:.2f} deg, "
          f"horizontal {m.est_pos_h_rms_m:.2f} m, vertical {m.est_pos_v_rms_m:.2f} m")
    print(f"  altitude hold after takeoff: max error {m.hold_alt_max_err_m:.3f} m")
    print(f"  square cross-track RMS: {m.cross_track_rms_est_m:.3f} m (estimate), "
          f"{m.cross_track_rms_truth_m:.3f} m (truth)")
    print(f"  touchdown speed {m.touchdown_speed_m_s:.2f} m/s; landed and disarmed: "
          f"{m.landed_and_disarmed}")
    bat = report["battery"]
    if bat is not None and None not in (bat["soc"], bat["soc_truth"]):
        fe, rmt = bat["endurance_s"], bat["remaining_s"]
        print(f"  battery at the last airborne sample (t={bat['t_s']:.1f} s): SoC {bat['soc']:.3f} "
              f"estimated, {bat['soc_truth']:.3f} true (coulomb counting {bat['soc_coulomb']:.3f}), "
              f"SoH {bat['soh']:.2f}, {bat['consumed_mah']:.0f} mAh drawn; predicted endurance "
              f"{(fe or math.nan) / 60:.1f} min, {(rmt or math.nan) / 60:.1f} min left")
    if motor is not None:
        _print_demo_fault(fault, ok)
    print(f"  log  {log_path}\n  plot {png}\n  tlog {report['tlog']}\n  tlog plot {report['tlog_plot']}")
    if fault is not None:
        print(f"  fault plot {fault['plot']}")
    return 0 if ok and (motor is None or demo_fault_isolated(fault)) else 1


def cmd_plot(args: argparse.Namespace) -> int:
    from ftcstack.harness.plot import plot_log
    try:
        png = plot_log(args.log, args.output)
    except ValueError as err:
        print(f"ftcstack plot: {err}", file=sys.stderr)
        return 2
    print(png)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from ftcstack.harness.bench import run_bench
    names = [args.airframe] if args.airframe else None
    results = run_bench(names)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    """Run one scenario in lockstep; print and write its metrics, log and PNG (exit 0 pass,
    1 an expectation failed, 2 a bad file)."""
    from ftcstack.papers import runners as reproduce
    from ftcstack.harness.scenario import list_scenarios, run_scenario
    if args.list or not args.name:
        for name in list_scenarios() + reproduce.available():
            print(name)
        return 0 if args.list else 2
    if args.name in reproduce.SCENARIOS:          # the papers' own plants (docs/REPRODUCTION.md)
        if args.name not in reproduce.available():
            print(f"ftcstack: scenario {args.name}: not built in this checkout", file=sys.stderr)
            return 2
        seed = 0 if args.seed is None else args.seed
        res = reproduce.run(args.name, seed=seed, out=args.out)
        print(json.dumps(res.get("metrics", {}), indent=2, default=float))
        checks = res.get("checks", {})
        for what, ok in checks.items():
            print(f"  {'PASS' if ok else 'FAIL'}  {what}")
        print(f"  png      {res.get('png')}")
        return 0 if all(checks.values()) else 1
    result = run_scenario(args.name, seed=args.seed)
    out = Path(args.out or f"runs/scenario/{result.name}_s{result.seed}")
    paths = result.save(out, plot=not args.no_plot)
    print(result.summary())
    for what, path in paths.items():
        print(f"  {what:<8} {path}")
    return 0 if result.passed else 1


def cmd_campaign(args: argparse.Namespace) -> int:
    """Scenarios x seeds, a progress bar on stderr, one table (CSV + markdown) written and printed."""
    from ftcstack.harness.scenario import (campaign_table_csv, campaign_table_markdown, list_scenarios,
                                   parse_seeds, progress_bar, run_campaign)
    names = list_scenarios() if args.all else list(args.names)
    if not names:
        print("ftcstack campaign: name scenarios or give --all", file=sys.stderr)
        return 2
    try:
        seeds = None if args.seeds in (None, "scenario") else parse_seeds(args.seeds)
    except ValueError as err:
        print(f"ftcstack campaign: --seeds: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def progress(done: int, total: int, row: dict) -> None:
        print(progress_bar(done, total, row), file=sys.stderr, flush=True)

    rows = run_campaign(names, seeds, jobs=max(1, args.jobs), out_dir=out / "runs", progress=progress)
    table = campaign_table_markdown(rows)
    (out / "campaign.md").write_text(table + "\n")
    campaign_table_csv(rows, out / "campaign.csv")
    print(table)
    print(f"table: {out / 'campaign.csv'}, {out / 'campaign.md'}")
    return 0 if all(r.get("pass") for r in rows) else 1


def cmd_airframes(args: argparse.Namespace) -> int:
    status = 0
    for name in list_airframes():
        try:
            a = load_airframe(name)
            print(f"{name:<16} {len(a.rotors)} rotors, {a.mass_kg:g} kg  {a.description}")
        except ConfigError as err:
            print(f"{name:<16} INVALID: {err}")
            status = 2
    return status


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ftcstack", description="Fault-tolerant flight-stack emulator")
    sub = p.add_subparsers(dest="command", required=True)

    sp = sub.add_parser("launch", help="start one vehicle instance; runs until Ctrl-C or SIGTERM")
    _add_vehicle_args(sp)
    sp.add_argument("--instance", type=int, default=0, help="instance i: MAVLink sysid 1+i")
    sp.add_argument("--mavlink", action="append", metavar="ADDR",
                    help="MAVLink link udpout:HOST:PORT | udpin:HOST:PORT | tcpin:HOST:PORT "
                         "(repeatable; default udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540+i)")
    sp.add_argument("--params", default=None,
                    help="params file of this instance (default params/instance<N>.yaml; "
                         "kept across restarts)")
    sp.add_argument("--tlog-dir", default=None, help="write a .tlog of every link into this folder")
    sp.add_argument("--log", default=None, help="log file (default logs/launch_<airframe>_i<N>.npz)")
    sp.add_argument("--log-rate", type=_positive, default=50.0, help="log rows per second")
    sp.add_argument("--duration", type=_positive, default=None, help="stop after this many simulated s")
    sp.add_argument("--fault", action="append", metavar="SPEC",
                    help="inject a fault (repeatable): TARGET[:INSTANCE]:KIND[=VALUE][@START_S]"
                         "[+DURATION_S], e.g. motor:1:off@10, motor:5:effectiveness=0.5@12, "
                         "gyro:bias_step=0,0,0.05@20+5, gps:loss@30+10 (see vehicles/faults.py)")
    from ftcstack.apps.fleet_cli import add_fleet_parser, add_launch_args
    add_launch_args(sp)
    sp.set_defaults(func=cmd_launch)
    add_fleet_parser(sub)

    sp = sub.add_parser("demo", help="fly an octocopter over MAVLink: takeoff, square with a "
                                     "motor failure, land; print a report",
                        description="Launches a vehicle process (ftcstack launch) on a free "
                                    "loopback UDP port and flies it with gcs_tools over MAVLink "
                                    "(SYS_FAILURE_EN = 1 by PARAM_SET, arm, takeoff, hold, a "
                                    "square of DO_REPOSITION corners with MAV_CMD_INJECT_FAILURE "
                                    "motor OFF on the second leg, land, auto-disarm); then stops "
                                    "it (SIGTERM) and reports from its log and STATUSTEXTs: "
                                    "injection time, detection and isolation delay, estimated "
                                    "effectiveness, deviations after the fault, completion. "
                                    "Writes the log, plots (one of the fault), tlog and a JSON "
                                    "report. Exit 0 completed (and, with a fault, isolated to "
                                    "the right motor), 1 not, 2 bad argument or no vehicle.")
    sp.add_argument("--airframe", default="octo_x8_coax",
                    help="airframe name in configs/vehicles or a YAML path (default octo_x8_coax)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the plant's perturbation, noise and wind")
    sp.add_argument("--exact-plant", action="store_true",
                    help="the plant uses the nominal airframe (no seeded perturbation)")
    mode = sp.add_mutually_exclusive_group()
    mode.add_argument("--speedup", type=_positive, default=DEMO_SPEEDUP,
                      help=f"the vehicle runs in real time x N (default {DEMO_SPEEDUP:g}: "
                           "about a quarter of the flight time in wall time)")
    mode.add_argument("--lockstep", action="store_true",
                      help="the vehicle runs as fast as it can (the ground script follows its clock)")
    sp.add_argument("--altitude", type=_positive, default=10.0, help="takeoff altitude, m")
    sp.add_argument("--side", type=_positive, default=10.0, help="square side, m")
    sp.add_argument("--speed", type=_positive, default=2.0, help="speed along the square, m/s")
    sp.add_argument("--out", default="runs/demo", help="output folder for log, plots, tlog and report")
    fault = sp.add_mutually_exclusive_group()
    fault.add_argument("--fault", type=int, default=None, metavar="MOTOR",
                       help=f"the motor turned off (MAV_CMD_INJECT_FAILURE, after SYS_FAILURE_EN = 1) "
                            f"{DEMO_FAULT_AFTER_S:g} s into leg {DEMO_FAULT_LEG} of the square (default 1)")
    fault.add_argument("--no-fault", action="store_true", help="fly the healthy demo (no fault)")
    sp.set_defaults(func=cmd_demo)

    sp = sub.add_parser("plot", help="PNG of position, attitude, rates and actuators of a log")
    sp.add_argument("log", help="a log file written by ftcstack")
    sp.add_argument("-o", "--output", default=None, help="PNG path (default: next to the log)")
    sp.set_defaults(func=cmd_plot)

    sp = sub.add_parser("bench", help="per-stage time per tick and lockstep speed")
    sp.add_argument("--airframe", default=None, help="one airframe (default: all)")
    sp.add_argument("--json", default=None, help="also write the figures to this JSON file")
    sp.set_defaults(func=cmd_bench)

    sp = sub.add_parser("airframes", help="list and validate the airframes")
    sp.set_defaults(func=cmd_airframes)

    sp = sub.add_parser("scenario", help="run a fault scenario (lockstep) and score it",
                        description="Runs configs/scenarios/NAME.yaml (or a YAML path) in "
                                    "lockstep, prints the metrics and the checks of its expect: "
                                    "block and writes metrics.json, the flight log, the FDD trace "
                                    "and a PNG. Exit 0 all checks pass, 1 one fails, 2 bad file.")
    sp.add_argument("name", nargs="?", help="scenario name or YAML path")
    sp.add_argument("--seed", type=int, default=None, help="seed (default: the file's seed)")
    sp.add_argument("--out", default=None, help="output folder (default runs/scenario/NAME_sSEED)")
    sp.add_argument("--no-plot", action="store_true", help="skip the PNG")
    sp.add_argument("--list", action="store_true", help="list the shipped scenarios")
    sp.set_defaults(func=cmd_scenario)

    sp = sub.add_parser("campaign", help="run scenarios x seeds; one table (CSV + markdown)")
    sp.add_argument("names", nargs="*", help="scenario names or YAML paths")
    sp.add_argument("--all", action="store_true", help="every scenario in configs/scenarios")
    sp.add_argument("--seeds", default="scenario",
                    help="seeds: 1-5, 1,2,3 or 'scenario' = each file's seeds list (default)")
    sp.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    sp.add_argument("--out", default="runs/campaign", help="output folder (table and per-run metrics)")
    sp.set_defaults(func=cmd_campaign)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as err:
        print(f"ftcstack: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
