"""``ftcstack demo``: a vehicle process (``ftcstack launch``) flown over MAVLink by gcs_tools,
then reported from its log and STATUSTEXTs."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ftcstack.apps.demo_report import (DEMO_FAULT_AFTER_S, DEMO_FAULT_LEG, demo_battery_summary,
                                       demo_fault_isolated, demo_fault_summary, plot_demo_fault,
                                       print_demo_fault, _num)
from ftcstack.config import load_airframe

DEMO_SPEEDUP = 4.0
DEMO_HOLD_S, DEMO_SETTLE_S = 6.0, 2.0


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


def _stop_vehicle(proc) -> int:  # noqa: ANN001
    """SIGTERM the vehicle process by its pid; wait for it to save its log (kill after 60 s)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@dataclass
class _DemoFiles:
    """Where the demo writes: ``out/demo_<airframe>_s<seed>`` + suffixes."""

    out: Path
    stem: str
    log: Path
    params: Path
    tlog_dir: Path
    console: Path

    @classmethod
    def fresh(cls, out_dir: str, airframe: str, seed: int) -> _DemoFiles:
        """The paths, with a stale log, params file and tlogs of an earlier run removed."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        stem = f"demo_{airframe}_s{seed}"
        files = cls(out, stem, out / f"{stem}.npz", out / f"{stem}_params.yaml",
                    out / f"{stem}_tlog", out / f"{stem}_vehicle.txt")
        tlogs = files.tlog_dir.glob("*.tlog") if files.tlog_dir.is_dir() else []
        for old in [files.log, files.params, *tlogs]:
            old.unlink(missing_ok=True)               # a fresh params file, no stale outputs
        return files


@dataclass
class _DemoFlight:
    """What the ground script saw: the flown square (gcs_tools.fly), why it failed, the wall
    time, and the injection (vehicle time sent, STATUSTEXT index then, leg start)."""

    flight: Any = None
    failure: str = ""
    wall_s: float = math.nan
    t_sent_s: float = math.nan
    mark: int = 0
    leg_t0_s: float = math.nan


def _say(text: str) -> None:
    print(f"  gcs: {text}", flush=True)


def _fault_injector(gcs, motor: int | None, run: _DemoFlight) -> Callable[[int, float], None]:  # noqa: ANN001
    """The ``on_leg`` hook of the square: mid-leg DEMO_FAULT_LEG, MAV_CMD_INJECT_FAILURE motor
    OFF (PX4 semantics), recorded in ``run``."""
    from gcs_tools.common import M, Refused
    from gcs_tools.inject import inject

    def on_leg(k: int, t0_s: float) -> None:
        if motor is None or k != DEMO_FAULT_LEG - 1:
            return
        if not gcs.wait_until(lambda: gcs.vehicle_time_s >= t0_s + DEMO_FAULT_AFTER_S, 60.0):
            raise Refused("the vehicle clock stopped before the fault injection")
        run.mark = len(gcs.statustexts)
        t_sent = gcs.vehicle_time_s
        inject(gcs, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, motor)
        run.t_sent_s, run.leg_t0_s = t_sent, t0_s
        first = gcs.statustexts[run.mark][2] if len(gcs.statustexts) > run.mark else ""
        _say(f"MAV_CMD_INJECT_FAILURE motor {motor} OFF sent at t={t_sent:.2f} s: accepted"
             + (f" ({first})" if first else ""))

    return on_leg


def _wait_vehicle(gcs, proc, console: Path) -> None:  # noqa: ANN001
    """The vehicle's first HEARTBEAT (90 s); GcsError when the process exits first."""
    from gcs_tools.common import GcsError
    deadline = time.monotonic() + 90.0
    while True:
        if proc.poll() is not None:
            raise GcsError(f"the vehicle process exited with {proc.returncode} (see {console})", 2)
        try:
            gcs.wait_heartbeat(1.0)
            return
        except GcsError:
            if time.monotonic() > deadline:
                raise


def _fly_square(args: argparse.Namespace, gcs, motor: int | None, run: _DemoFlight) -> None:  # noqa: ANN001
    """SYS_FAILURE_EN = 1 (with a fault), the square; a refused flight is recorded in ``run``
    (and a vehicle landing on its own waited for)."""
    from gcs_tools import fly
    from gcs_tools import params as gcs_params
    from gcs_tools.common import Refused
    try:
        if motor is not None:
            echo = gcs_params.set_(gcs, "SYS_FAILURE_EN", 1)
            _say(f"SYS_FAILURE_EN = {echo.value} (PARAM_SET): fault injection enabled")
        run.flight = fly.square(gcs, args.side, args.altitude, args.speed, hold_s=DEMO_HOLD_S,
                                log=_say, on_leg=_fault_injector(gcs, motor, run))
    except Refused as err:
        run.failure = str(err)
        run.flight = getattr(err, "flight", None)
        _say(f"FAILED: {run.failure}")
        if gcs.armed and gcs.mode in ("AUTO.LAND", "AUTO.RTL"):
            _say(f"the vehicle is in {gcs.mode} on its own; waiting for its disarm")
            try:
                _say(f"disarmed at t={fly.wait_disarmed(gcs, 120.0):.2f} s")
            except Refused as err2:
                _say(str(err2))


def _run_vehicle(args: argparse.Namespace, files: _DemoFiles, gcs, motor: int | None,  # noqa: ANN001
                 run: _DemoFlight) -> int:
    """Launch ``ftcstack launch`` on the ground script's port, fly, stop it (SIGTERM); its exit
    code. GcsError when it never answers."""
    pace = ["--lockstep"] if args.lockstep else ["--speedup", f"{args.speedup:g}"]
    cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", args.airframe,
           "--seed", str(args.seed), *(["--exact-plant"] if args.exact_plant else []),
           "--instance", "0", "--mavlink", f"udpout:127.0.0.1:{gcs.local_port}", *pace,
           "--params", str(files.params), "--log", str(files.log), "--tlog-dir", str(files.tlog_dir)]
    wall0 = time.perf_counter()
    console = open(files.console, "w")
    proc = subprocess.Popen(cmd, stdout=console, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        _wait_vehicle(gcs, proc, files.console)
        print(f"  vehicle pid {proc.pid}, sysid {gcs.sysid}, MAVLink udp 127.0.0.1:{gcs.local_port}", flush=True)
        _fly_square(args, gcs, motor, run)
        run.wall_s = time.perf_counter() - wall0
    finally:
        gcs.close()
        rc = _stop_vehicle(proc)
        console.close()
    return rc


def cmd_demo(args: argparse.Namespace) -> int:
    """The demo over MAVLink: a vehicle process (``ftcstack launch``) flown by gcs_tools."""
    airframe = load_airframe(args.airframe)
    from gcs_tools.common import GcsError, Vehicle

    n_motors = len(airframe.rotors)
    motor = None if args.no_fault else (1 if args.fault is None else args.fault)
    if motor is not None and not 1 <= motor <= n_motors:
        print(f"ftcstack demo: --fault {motor}: {airframe.name} has motors 1..{n_motors}", file=sys.stderr)
        return 2
    files = _DemoFiles.fresh(args.out, airframe.name, args.seed)
    pace_text = "lockstep" if args.lockstep else f"real time x{args.speedup:g}"
    fault_text = "" if motor is None else \
        f"motor {motor} OFF {DEMO_FAULT_AFTER_S:g} s into leg {DEMO_FAULT_LEG}, "
    print(f"ftcstack demo: {airframe.name}, seed {args.seed}: takeoff to {args.altitude:g} m, "
          f"{args.side:g} m square at {args.speed:g} m/s, {fault_text}land; over MAVLink ({pace_text})",
          flush=True)
    gcs = Vehicle("udpin:127.0.0.1:0", sysid=1, echo_statustext=False)   # a free port, picked now
    text_clock = _TextClock(gcs)
    run = _DemoFlight()
    try:
        rc = _run_vehicle(args, files, gcs, motor, run)
    except GcsError as err:
        print(f"ftcstack demo: {err}", file=sys.stderr)
        return 2
    if rc != 0 or not files.log.exists():
        print(f"ftcstack demo: the vehicle process ended with {rc} and no log; see {files.console}",
              file=sys.stderr)
        return 2
    report, m, sim_time = _demo_report(args, airframe.name, n_motors, motor, files, run, text_clock,
                                       pace_text)
    _print_demo(report, m, motor, sim_time, run.wall_s)
    ok = report["completed"]
    return 0 if ok and (motor is None or demo_fault_isolated(report["fault"])) else 1


def _judged_legs(args: argparse.Namespace, flight, legs: list, run: _DemoFlight) -> list:  # noqa: ANN001
    """The legs the fault is judged on: the flown ones, plus the fault's leg when the square
    was given up on it (to its planned corner)."""
    from ftcstack.harness.metrics import FlownLeg
    judged = list(legs)
    if len(legs) < DEMO_FAULT_LEG and flight is not None and len(legs) == DEMO_FAULT_LEG - 1:
        hn, he = flight.home_ned_m[0], flight.home_ned_m[1]          # the leg given up
        corner = [(args.side, 0.0), (args.side, args.side), (0.0, args.side), (0.0, 0.0)]
        dn, de = corner[DEMO_FAULT_LEG - 1]
        judged.append(FlownLeg(run.leg_t0_s, math.inf, legs[-1].end_ne_m, (hn + dn, he + de)))
    return judged


def _demo_report(args: argparse.Namespace, airframe: str, n_motors: int, motor: int | None,
                 files: _DemoFiles, run: _DemoFlight, text_clock: _TextClock,
                 pace_text: str) -> tuple[dict, Any, float]:
    """The JSON report (written next to the log), the flight metrics and the simulated time of
    the flight (to the disarm), from the log."""
    from ftcstack.harness.flightlog import read_log
    from ftcstack.harness.metrics import (FlownLeg, hold_window_from_log, legs_flight_metrics,
                                          touchdown_speed_from_log)
    from ftcstack.harness.plot import plot_log
    from gcs_tools.plot import plot_tlog
    cols, meta = read_log(files.log)
    png = plot_log(files.log)
    tlogs = sorted(files.tlog_dir.glob("*.tlog"))
    tlog_png = plot_tlog(tlogs[0], files.out / f"{files.stem}_tlog.png", sysid=1) if tlogs else None
    flight = run.flight
    legs = [FlownLeg(g.t_start_s, g.t_end_s, g.start_ne_m, g.end_ne_m) for g in (flight.legs if flight else [])]
    hold = hold_window_from_log(cols, DEMO_HOLD_S, DEMO_SETTLE_S)
    m = legs_flight_metrics(cols, args.altitude, legs, hold, touchdown_speed_from_log(cols))
    ok = flight is not None and flight.completed and not run.failure
    fault = None
    if motor is not None and math.isfinite(run.t_sent_s):
        judged = _judged_legs(args, flight, legs, run)
        fault = demo_fault_summary(cols, meta.get("events", []), motor, n_motors, run.t_sent_s,
                                   text_clock.texts(run.mark), judged, args.altitude)
        fault["isolated_correctly"] = demo_fault_isolated(fault)
        fault["plot"] = str(plot_demo_fault(cols, fault, n_motors, judged, args.altitude,
                                            files.out / f"{files.stem}_fault.png"))
    armed_rows = (cols["status.armed"] > 0.5).nonzero()[0]   # the disarm, exactly, from the log
    sim_time = float(cols["t_s"][min(armed_rows[-1] + 1, len(cols["t_s"]) - 1)]) \
        if ok and len(armed_rows) else float(cols["t_s"][-1])
    report = {"airframe": airframe, "seed": args.seed, "completed": ok, "failure": run.failure,
              "transport": "mavlink", "pace": pace_text, "sim_time_s": round(sim_time, 2),
              "wall_time_s": round(run.wall_s, 2), **m.as_dict(),
              "hold_window_s": [round(x, 3) for x in hold],
              "legs": [{"t_start_s": g.t_start_s, "t_end_s": g.t_end_s, "start_ne_m": list(g.start_ne_m),
                        "end_ne_m": list(g.end_ne_m)} for g in legs],
              "log": str(files.log), "plot": str(png), "tlog": str(tlogs[0]) if tlogs else None,
              "tlog_plot": str(tlog_png) if tlog_png else None, "params": str(files.params),
              "vehicle_console": str(files.console),
              "fault": fault, "battery": demo_battery_summary(cols),
              "statustexts": [{"t_s": _num(ts), "text": tx} for ts, tx in text_clock.texts()]}
    (files.out / f"{files.stem}.json").write_text(json.dumps(report, indent=2))
    return report, m, sim_time


def _print_demo(report: dict, m: Any, motor: int | None, sim_time: float, wall: float) -> None:
    """The demo's lines: completion, estimator, hold, cross-track, touchdown, battery, fault."""
    ok, failure = report["completed"], report["failure"]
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
    fault = report["fault"]
    if motor is not None:
        print_demo_fault(fault, ok)
    print(f"  log  {report['log']}\n  plot {report['plot']}\n  tlog {report['tlog']}\n"
          f"  tlog plot {report['tlog_plot']}")
    if fault is not None:
        print(f"  fault plot {fault['plot']}")
