"""The ``ftcstack`` command: launch, fleet, fleet-goal, demo, plot, bench, airframes, scenario,
campaign.

A bad config file or argument ends the command with one line naming the file and field (or the
argument) on stderr and exit code 2; nothing else is printed as a traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from ftcstack.apps.demo import _stop_vehicle  # noqa: F401 - the tests stop vehicles with it
from ftcstack.apps.parser import build_parser
from ftcstack.config import ConfigError, load_airframe


def _world(args: argparse.Namespace):  # noqa: ANN202 - vehicles.base.WorldConfig
    from vehicles.base import WorldConfig
    return WorldConfig(seed=args.seed, exact_plant=args.exact_plant)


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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser(cmd_launch)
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
