"""The ``ftcstack`` command: launch, demo, plot, bench, airframes, scenario, campaign.

A bad config file or argument ends the command with one line naming the file and field (or the
argument) on stderr and exit code 2; nothing else is printed as a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

from ftcstack.config import ConfigError, list_airframes, load_airframe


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


def cmd_launch(args: argparse.Namespace) -> int:
    airframe = load_airframe(args.airframe)
    from ftcstack.clock import RealTimeClock
    from ftcstack.mavlink.links import LinkAddress, LinkAddressError, open_link
    from ftcstack.params import ParamStore
    from ftcstack.sitl import SitlVehicle

    if not 0 <= args.instance <= 253:
        print(f"ftcstack: --instance must be in 0..253, got {args.instance}", file=sys.stderr)
        return 2
    addresses = args.mavlink or default_links(args.instance)
    try:
        parsed = [LinkAddress.parse(a) for a in addresses]
    except LinkAddressError as err:
        print(f"ftcstack: {err}", file=sys.stderr)
        return 2
    params = ParamStore()
    params_path = Path(args.params or f"params/instance{args.instance}.yaml")
    if params_path.exists():
        for problem in params.load(params_path):
            print(f"ftcstack: {problem} (skipped)", file=sys.stderr)
    sim = SitlVehicle(airframe, _world(args), params=params, log_rate_hz=args.log_rate)
    from vehicles.faults import parse_fault
    for text in args.fault or []:
        try:
            sim.inject(parse_fault(text))
        except ValueError as err:
            msg = str(err)
            print(f"ftcstack: {msg if msg.startswith('bad fault') else f'bad fault {text!r}: {msg}'}",
                  file=sys.stderr)
            return 2
    tlog_dir = Path(args.tlog_dir) if args.tlog_dir else None
    links = []
    try:
        for k, addr in enumerate(parsed):
            tlog = tlog_dir / f"i{args.instance}_link{k}_{addr.kind}_{addr.port}.tlog" if tlog_dir else None
            links.append(open_link(addr, tlog))
    except LinkAddressError as err:
        print(f"ftcstack: {err}", file=sys.stderr)
        for link in links:
            link.close()
        return 2
    sim.attach_mavlink(links, sysid=1 + args.instance, params_path=params_path)
    clock = None if args.lockstep else RealTimeClock(sim.tick_us, args.speedup or 1.0)
    stop = {"flag": False}

    def on_signal(signum, _frame):  # noqa: ANN001
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    log_path = Path(args.log or f"logs/launch_{airframe.name}_i{args.instance}.npz")
    print(f"ftcstack: vehicle {args.instance} (sysid {1 + args.instance}) {airframe.name} running"
          f" ({'lockstep' if clock is None else f'real time x{clock.speedup:g}'}); MAVLink "
          f"{', '.join(str(a) for a in parsed)}; Ctrl-C to stop", flush=True)
    max_time = args.duration if args.duration else 1e9
    try:
        sim.run(lambda s: stop["flag"], max_time, clock=clock)
    finally:
        sim.endpoint.close()
        sim.log.save(log_path)
        print(f"ftcstack: stopped at t={sim.t_s:.2f} s; log {log_path}", flush=True)
    return 0


DEMO_SPEEDUP = 4.0
DEMO_HOLD_S, DEMO_SETTLE_S = 6.0, 2.0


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
    from ftcstack.flightlog import read_log
    from ftcstack.metrics import FlownLeg, hold_window_from_log, legs_flight_metrics, touchdown_speed_from_log
    from ftcstack.plot import plot_log
    from gcs_tools import fly
    from gcs_tools.common import GcsError, Refused, Vehicle
    from gcs_tools.plot import plot_tlog

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"demo_{airframe.name}_s{args.seed}"
    log_path, params_path = out / f"{stem}.npz", out / f"{stem}_params.yaml"
    tlog_dir, console_path = out / f"{stem}_tlog", out / f"{stem}_vehicle.txt"
    for old in [log_path, params_path, *(tlog_dir.glob("*.tlog") if tlog_dir.is_dir() else [])]:
        old.unlink(missing_ok=True)                   # a fresh params file, no stale outputs
    pace = ["--lockstep"] if args.lockstep else ["--speedup", f"{args.speedup:g}"]
    pace_text = "lockstep" if args.lockstep else f"real time x{args.speedup:g}"
    print(f"ftcstack demo: {airframe.name}, seed {args.seed}: takeoff to {args.altitude:g} m, "
          f"{args.side:g} m square at {args.speed:g} m/s, land; over MAVLink ({pace_text})", flush=True)

    gcs = Vehicle("udpin:127.0.0.1:0", sysid=1, echo_statustext=False)   # a free port, picked now
    cmd = [sys.executable, "-m", "ftcstack.cli", "launch", "--airframe", args.airframe,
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
            flight = fly.square(gcs, args.side, args.altitude, args.speed, hold_s=DEMO_HOLD_S,
                                log=lambda text: print(f"  gcs: {text}", flush=True))
        except Refused as err:
            failure = str(err)
            flight = getattr(err, "flight", None)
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
    cols, _ = read_log(log_path)
    png = plot_log(log_path)
    tlogs = sorted(tlog_dir.glob("*.tlog"))
    tlog_png = plot_tlog(tlogs[0], out / f"{stem}_tlog.png", sysid=1) if tlogs else None
    legs = [FlownLeg(g.t_start_s, g.t_end_s, g.start_ne_m, g.end_ne_m) for g in (flight.legs if flight else [])]
    hold = hold_window_from_log(cols, DEMO_HOLD_S, DEMO_SETTLE_S)
    m = legs_flight_metrics(cols, args.altitude, legs, hold, touchdown_speed_from_log(cols))
    ok = flight is not None and flight.completed and not failure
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
              "vehicle_console": str(console_path)}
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
    print(f"  log  {log_path}\n  plot {png}\n  tlog {report['tlog']}\n  tlog plot {report['tlog_plot']}")
    return 0 if ok else 1


def cmd_plot(args: argparse.Namespace) -> int:
    from ftcstack.plot import plot_log
    try:
        png = plot_log(args.log, args.output)
    except ValueError as err:
        print(f"ftcstack plot: {err}", file=sys.stderr)
        return 2
    print(png)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from ftcstack.bench import run_bench
    names = [args.airframe] if args.airframe else None
    results = run_bench(names)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    """Run one scenario in lockstep; print and write its metrics, log and PNG (exit 0 pass,
    1 an expectation failed, 2 a bad file)."""
    from ftcstack.scenario import list_scenarios, run_scenario
    if args.list or not args.name:
        for name in list_scenarios():
            print(name)
        return 0 if args.list else 2
    result = run_scenario(args.name, seed=args.seed)
    out = Path(args.out or f"runs/scenario/{result.name}_s{result.seed}")
    paths = result.save(out, plot=not args.no_plot)
    print(result.summary())
    for what, path in paths.items():
        print(f"  {what:<8} {path}")
    return 0 if result.passed else 1


def cmd_campaign(args: argparse.Namespace) -> int:
    """Scenarios x seeds, a progress bar on stderr, one table (CSV + markdown) written and printed."""
    from ftcstack.scenario import (campaign_table_csv, campaign_table_markdown, list_scenarios,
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
    sp.set_defaults(func=cmd_launch)

    sp = sub.add_parser("demo", help="fly an octocopter over MAVLink: takeoff, square, land; "
                                     "print a report",
                        description="Launches a vehicle process (ftcstack launch) on a free "
                                    "loopback UDP port and flies it with gcs_tools over MAVLink "
                                    "(arm, takeoff, hold, a square of DO_REPOSITION corners, "
                                    "land, auto-disarm); then stops it (SIGTERM) and reports "
                                    "from its log. Writes the log, plots, tlog and a JSON report.")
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
