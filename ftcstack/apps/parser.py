"""The ``ftcstack`` argument grammar: one sub-parser per command."""

from __future__ import annotations

import argparse
import math
from typing import Callable

from ftcstack.apps.commands import cmd_airframes, cmd_bench, cmd_campaign, cmd_plot, cmd_scenario
from ftcstack.apps.demo import DEMO_SPEEDUP, cmd_demo
from ftcstack.apps.demo_report import DEMO_FAULT_AFTER_S, DEMO_FAULT_LEG
from ftcstack.apps.fleet_cli import add_fleet_parser, add_launch_args
from ftcstack.harness.bench.run import SECTIONS

#: a command: parsed arguments -> exit code
Command = Callable[[argparse.Namespace], int]


def positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v



def add_vehicle_args(p: argparse.ArgumentParser, default_airframe: str = "octo_x8_coax") -> None:
    """--airframe, --seed, --exact-plant and the pace (--lockstep | --speedup N)."""
    p.add_argument("--airframe", default=default_airframe,
                   help=f"airframe name in configs/vehicles or a YAML path (default {default_airframe})")
    p.add_argument("--seed", type=int, default=0, help="seed of the plant's perturbation, noise and wind")
    p.add_argument("--exact-plant", action="store_true",
                   help="the plant uses the nominal airframe (no seeded perturbation)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="run as fast as possible (deterministic)")
    mode.add_argument("--speedup", type=positive, default=None,
                      help="real time, N simulated seconds per wall second")



def build_parser(launch: Command) -> argparse.ArgumentParser:
    """The parser of every command; ``launch`` runs ``ftcstack launch`` (the others are
    bound here: demo, plot, bench, airframes, scenario, campaign; fleet_cli adds its own)."""
    p = argparse.ArgumentParser(prog="ftcstack", description="Fault-tolerant flight-stack emulator")
    sub = p.add_subparsers(dest="command", required=True)
    _add_launch(sub, launch)
    add_fleet_parser(sub)
    _add_demo(sub)
    _add_tools(sub)
    _add_scenarios(sub)
    return p


def _add_launch(sub, launch: Command) -> None:  # noqa: ANN001 - argparse subparsers
    """``ftcstack launch``: one vehicle instance (the fleet flags from fleet_cli)."""
    sp = sub.add_parser("launch", help="start one vehicle instance; runs until Ctrl-C or SIGTERM")
    add_vehicle_args(sp)
    sp.add_argument("--instance", type=int, default=0, help="instance i: MAVLink sysid 1+i")
    sp.add_argument("--mavlink", action="append", metavar="ADDR",
                    help="MAVLink link udpout:HOST:PORT | udpin:HOST:PORT | tcpin:HOST:PORT "
                         "(repeatable; default udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540+i)")
    sp.add_argument("--params", default=None,
                    help="params file of this instance (default params/instance<N>.yaml; "
                         "kept across restarts)")
    sp.add_argument("--tlog-dir", default=None, help="write a .tlog of every link into this folder")
    sp.add_argument("--log", default=None, help="log file (default logs/launch_<airframe>_i<N>.npz)")
    sp.add_argument("--log-rate", type=positive, default=50.0, help="log rows per second")
    sp.add_argument("--duration", type=positive, default=None, help="stop after this many simulated s")
    sp.add_argument("--fault", action="append", metavar="SPEC",
                    help="inject a fault (repeatable): TARGET[:INSTANCE]:KIND[=VALUE][@START_S]"
                         "[+DURATION_S], e.g. motor:1:off@10, motor:5:effectiveness=0.5@12, "
                         "gyro:bias_step=0,0,0.05@20+5, gps:loss@30+10 (see vehicles/faults.py)")
    add_launch_args(sp)
    sp.set_defaults(func=launch)


def _add_demo(sub) -> None:  # noqa: ANN001 - argparse subparsers
    """``ftcstack demo``: the MAVLink demo flight."""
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
    mode.add_argument("--speedup", type=positive, default=DEMO_SPEEDUP,
                      help=f"the vehicle runs in real time x N (default {DEMO_SPEEDUP:g}: "
                           "about a quarter of the flight time in wall time)")
    mode.add_argument("--lockstep", action="store_true",
                      help="the vehicle runs as fast as it can (the ground script follows its clock)")
    sp.add_argument("--altitude", type=positive, default=10.0, help="takeoff altitude, m")
    sp.add_argument("--side", type=positive, default=10.0, help="square side, m")
    sp.add_argument("--speed", type=positive, default=2.0, help="speed along the square, m/s")
    sp.add_argument("--out", default="runs/demo", help="output folder for log, plots, tlog and report")
    fault = sp.add_mutually_exclusive_group()
    fault.add_argument("--fault", type=int, default=None, metavar="MOTOR",
                       help=f"the motor turned off (MAV_CMD_INJECT_FAILURE, after SYS_FAILURE_EN = 1) "
                            f"{DEMO_FAULT_AFTER_S:g} s into leg {DEMO_FAULT_LEG} of the square (default 1)")
    fault.add_argument("--no-fault", action="store_true", help="fly the healthy demo (no fault)")
    sp.set_defaults(func=cmd_demo)


def _add_tools(sub) -> None:  # noqa: ANN001 - argparse subparsers
    """``ftcstack plot``, ``bench``, ``airframes``."""
    sp = sub.add_parser("plot", help="PNG of position, attitude, rates and actuators of a log")
    sp.add_argument("log", help="a log file written by ftcstack")
    sp.add_argument("-o", "--output", default=None, help="PNG path (default: next to the log)")
    sp.set_defaults(func=cmd_plot)

    sp = sub.add_parser("bench", help="per-stage time per tick and lockstep speed")
    sp.add_argument("--airframe", default=None, help="one airframe (default: all)")
    sp.add_argument("--section", action="append", choices=list(SECTIONS), default=None,
                    help="run only this section (repeatable; default all, in this order)")
    sp.add_argument("--json", default=None, metavar="FILE",
                    help="also write every figure to FILE (flat JSON: name with its unit -> value, "
                         "plus git commit, Python / numpy versions and date)")
    sp.add_argument("--compare", default=None, metavar="FILE",
                    help="print each figure also in this earlier --json FILE: earlier, now, now/earlier")
    sp.set_defaults(func=cmd_bench)

    sp = sub.add_parser("airframes", help="list and validate the airframes")
    sp.set_defaults(func=cmd_airframes)


def _add_scenarios(sub) -> None:  # noqa: ANN001 - argparse subparsers
    """``ftcstack scenario`` and ``campaign``."""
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

