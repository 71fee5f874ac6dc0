"""Fleet commands of the CLI (docs/FLEET.md "Launching a fleet"):

* ``ftcstack launch --fleet NAME ...``: the vehicle joins a fleet (:func:`add_launch_args`,
  :func:`join_fleet`);
* ``ftcstack fleet --count N ...``: N vehicle processes as PX4 multi-vehicle SITL lays them
  out (instance i, sysid i + 1, MAVLink API port 14540 + i, every vehicle to the ground station
  port 14550), zenoh over loopback TCP (member i listens on P + i and connects to the members
  before it), waits until all are up, stops all on Ctrl-C / SIGTERM (:func:`cmd_fleet`);
* ``ftcstack fleet-goal``: the fleet goal from any machine over zenoh (:func:`cmd_fleet_goal`).

A fleet scenario (``--scenario FILE``, YAML) may set ``fleet``, ``airframe``, ``count``,
``spacing_m``, ``speedup`` and per member (by sysid) ``faults`` (``ftcstack launch --fault``
specs, times in that vehicle's clock) and ``spawn`` ([north, east] m from the fleet origin).
"""

from __future__ import annotations

import argparse
import math
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

#: the fleet frame origin by default: PX4 SITL's home (lat deg, lon deg, alt AMSL m)
from ftcstack.fleet.member import DEFAULT_FLEET_ORIGIN


class FleetArgError(ValueError):
    """A bad fleet argument or scenario field (the CLI prints it, exit 2)."""


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{what}: expected {n} finite numbers, got {text!r}")
    return vals


def _origin(text: str) -> tuple[float, ...]:
    lat, lon, alt = _floats(text, 3, "--fleet-origin LAT,LON,ALT")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 9000):
        raise argparse.ArgumentTypeError(f"--fleet-origin {text!r} out of range")
    return lat, lon, alt


def _ne(text: str) -> tuple[float, ...]:
    n, e = _floats(text, 2, "--spawn N,E")
    if abs(n) > 1e5 or abs(e) > 1e5:
        raise argparse.ArgumentTypeError(f"--spawn {text!r}: more than 100 km from the origin")
    return n, e


def _vec3(text: str) -> tuple[float, ...]:
    return _floats(text, 3, "N,E,D")


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--zenoh-connect", action="append", metavar="EP", default=None,
                   help="zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", metavar="EP", default=None,
                   help="zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    p.add_argument("--zenoh-config", metavar="FILE", default=None,
                   help="zenoh JSON5 config file (endpoints given as well replace its own)")


def add_launch_args(p: argparse.ArgumentParser) -> None:
    """The fleet flags of ``ftcstack launch``."""
    p.add_argument("--fleet", metavar="NAME", default=None,
                   help="join fleet NAME over zenoh (docs/FLEET.md); without it no fleet link")
    p.add_argument("--fleet-origin", type=_origin, default=DEFAULT_FLEET_ORIGIN,
                   metavar="LAT,LON,ALT", help="origin of the shared fleet frame (default PX4 "
                   f"SITL home {','.join(str(v) for v in DEFAULT_FLEET_ORIGIN)})")
    p.add_argument("--spawn", type=_ne, default=None, metavar="N,E",
                   help="this vehicle's home = fleet origin + (N, E) m (default: the origin)")
    add_zenoh_args(p)


def spawn_world(world, origin: tuple[float, float, float], spawn: tuple[float, float] | None):  # noqa: ANN001
    """The vehicle's world with its home at ``origin`` + spawn (N, E), at the origin's altitude."""
    if spawn is None and tuple(origin) == DEFAULT_FLEET_ORIGIN:
        return world
    from ftcstack.estimation.geo import MapProjection
    n, e = spawn or (0.0, 0.0)
    lat, lon = MapProjection(origin[0], origin[1]).reproject(n, e)
    return replace(world, home_lat_deg=lat, home_lon_deg=lon, home_alt_amsl_m=origin[2])


def join_fleet(args: argparse.Namespace, sim, sysid: int, log_path: Path):  # noqa: ANN001
    """Open the zenoh FleetLink (clock = the vehicle's) and attach the member; the fleet log
    beside the main log. Raises FleetArgError on a bad endpoint or config file."""
    from ftcstack.fleet.link import FleetLink
    if args.zenoh_config and not Path(args.zenoh_config).is_file():
        raise FleetArgError(f"--zenoh-config {args.zenoh_config}: no such file")
    try:
        link = FleetLink(args.fleet, sysid, connect=args.zenoh_connect or (),
                         listen=args.zenoh_listen or (), config_file=args.zenoh_config,
                         rate_hz=float(sim.params["FLK_RATE"]), clock_us=lambda: sim.now_us)
    except ValueError as err:
        raise FleetArgError(f"--fleet: {err}") from None
    except Exception as err:  # noqa: BLE001 - zenoh.ZError: bad endpoint, port in use, config
        raise FleetArgError(f"zenoh: {err}") from None
    return sim.attach_fleet(link, origin=args.fleet_origin, log_path=fleet_log_path(log_path))


def fleet_log_path(log_path: Path) -> Path:
    """``logs/x.npz`` -> ``logs/x.fleet.csv``."""
    p = Path(log_path)
    return p.with_name((p.name[:-4] if p.name.endswith(".npz") else p.name) + ".fleet.csv")


# ---------------------------------------------------------------------- fleet scenario
@dataclass
class FleetPlan:
    """What ``ftcstack fleet`` starts."""

    fleet: str = "default"
    airframe: str = "octo_x8_coax"
    count: int = 3
    spacing_m: float = 6.0
    speedup: float = 1.0
    faults: dict[int, list[str]] = field(default_factory=dict)     # sysid -> fault specs
    spawns: dict[int, tuple[float, float]] = field(default_factory=dict)

    def spawn(self, sysid: int) -> tuple[float, float]:
        """Member's spawn (N, E): the scenario's, else a grid of ceil(sqrt(count)) columns."""
        if sysid in self.spawns:
            return self.spawns[sysid]
        cols = max(1, math.ceil(math.sqrt(self.count)))
        k = sysid - 1
        return (k // cols) * self.spacing_m, (k % cols) * self.spacing_m


def load_fleet_scenario(path: str | Path, plan: FleetPlan) -> FleetPlan:
    """Read a fleet scenario YAML over ``plan``; FleetArgError names the file and field."""
    import yaml
    from vehicles.faults import parse_fault
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise FleetArgError(f"{path}: no such file") from None
    except yaml.YAMLError as err:
        raise FleetArgError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise FleetArgError(f"{path}: expected a mapping at the top")
    known = {"fleet", "airframe", "count", "spacing_m", "speedup", "members", "description"}
    for key in doc:
        if key not in known:
            raise FleetArgError(f"{path}: unknown field {key!r} (known: {', '.join(sorted(known))})")
    out = replace(plan, faults=dict(plan.faults), spawns=dict(plan.spawns))
    if "fleet" in doc:
        out.fleet = str(doc["fleet"])
    if "airframe" in doc:
        out.airframe = str(doc["airframe"])
    for key, lo, hi in (("count", 1, 64), ("spacing_m", 0.5, 1000.0), ("speedup", 0.05, 50.0)):
        if key in doc:
            v = doc[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
                raise FleetArgError(f"{path}: {key}: expected a number in {lo}..{hi}, got {v!r}")
            setattr(out, key, int(v) if key == "count" else float(v))
    members = doc.get("members") or {}
    if not isinstance(members, dict):
        raise FleetArgError(f"{path}: members: expected a mapping sysid -> {{faults, spawn}}")
    for sid, spec in members.items():
        where = f"{path}: members.{sid}"
        if isinstance(sid, bool) or not isinstance(sid, int) or not 1 <= sid <= out.count:
            raise FleetArgError(f"{where}: sysid must be 1..count ({out.count})")
        spec = spec or {}
        if not isinstance(spec, dict) or set(spec) - {"faults", "spawn"}:
            raise FleetArgError(f"{where}: expected {{faults: [...], spawn: [n, e]}}")
        faults = spec.get("faults") or []
        if not isinstance(faults, list):
            raise FleetArgError(f"{where}.faults: expected a list of fault specs")
        for k, text in enumerate(faults):
            try:
                parse_fault(str(text))
            except ValueError as err:
                raise FleetArgError(f"{where}.faults[{k}]: {err}") from None
        if faults:
            out.faults[sid] = [str(t) for t in faults]
        if "spawn" in spec:
            sp = spec["spawn"]
            if not (isinstance(sp, list) and len(sp) == 2
                    and all(isinstance(v, (int, float)) and math.isfinite(v) for v in sp)):
                raise FleetArgError(f"{where}.spawn: expected [north_m, east_m]")
            out.spawns[sid] = (float(sp[0]), float(sp[1]))
    return out


# ---------------------------------------------------------------------- ftcstack fleet
def add_fleet_parser(sub) -> None:  # noqa: ANN001 - argparse subparsers
    sp = sub.add_parser("fleet", help="start N vehicle processes in one zenoh fleet (PX4 "
                        "multi-vehicle SITL ports); Ctrl-C stops them all",
                        description="Starts N `ftcstack launch --fleet` processes: instance i, "
                        "sysid i+1, MAVLink to the ground station port (14550) and to the API "
                        "port 14540+i; member i listens for zenoh on tcp/127.0.0.1:P+i and "
                        "connects to the members before it. Waits until every vehicle runs, "
                        "then until Ctrl-C / SIGTERM (or --duration), and stops them all.")
    sp.add_argument("--airframe", default=None, help="airframe of every member (default octo_x8_coax)")
    sp.add_argument("--count", type=int, default=None, help="number of vehicles (default 3)")
    sp.add_argument("--spacing", type=float, default=None, help="spawn grid spacing, m (default 6)")
    sp.add_argument("--scenario", default=None, help="fleet scenario YAML (faults per member, spawns)")
    sp.add_argument("--fleet", default=None, help="fleet name (default 'default')")
    sp.add_argument("--fleet-origin", type=_origin, default=DEFAULT_FLEET_ORIGIN, metavar="LAT,LON,ALT")
    sp.add_argument("--speedup", type=float, default=None, help="real time x N (default 1)")
    sp.add_argument("--seed", type=int, default=0, help="member k gets seed + k")
    sp.add_argument("--zenoh-port", type=int, default=7447, help="member i listens on this + i")
    sp.add_argument("--mavlink-port", type=int, default=14540, help="API port of instance 0")
    sp.add_argument("--gcs-port", type=int, default=14550, help="ground station port (all)")
    sp.add_argument("--gcs-host", default="127.0.0.1", help="ground station host")
    sp.add_argument("--out", default="logs/fleet", help="logs, params and tlogs folder")
    sp.add_argument("--duration", type=float, default=None, help="stop after this many simulated s")
    sp.set_defaults(func=cmd_fleet)

    sp = sub.add_parser("fleet-goal", help="set the fleet goal over zenoh (migration velocity, "
                        "rendezvous point, altitude; --engage switches flying members to FLEET)")
    sp.add_argument("--fleet", default="default", help="fleet name")
    sp.add_argument("--velocity", type=_vec3, default=None, metavar="N,E,D",
                    help="migration velocity, m/s NED")
    sp.add_argument("--rendezvous", type=_ne, default=None, metavar="N,E",
                    help="rendezvous point, m north/east of the fleet origin")
    sp.add_argument("--altitude", type=float, default=None,
                    help="altitude the fleet flies, m above the fleet origin")
    sp.add_argument("--engage", action="store_true", help="flying members enter FLEET mode")
    sp.add_argument("--clear", action="store_true", help="clear the goal (the fleet just flocks)")
    add_zenoh_args(sp)
    sp.set_defaults(func=cmd_fleet_goal)


def _member_cmd(plan: FleetPlan, args: argparse.Namespace, k: int, out: Path) -> list[str]:
    sysid = k + 1
    n, e = plan.spawn(sysid)
    cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", plan.airframe,
           "--instance", str(k), "--seed", str(args.seed + k), "--speedup", f"{plan.speedup:g}",
           "--fleet", plan.fleet, "--fleet-origin", ",".join(f"{v!r}" for v in args.fleet_origin),
           "--spawn", f"{n!r},{e!r}",
           "--mavlink", f"udpout:{args.gcs_host}:{args.gcs_port}",
           "--mavlink", f"udpout:127.0.0.1:{args.mavlink_port + k}",
           "--zenoh-listen", f"tcp/127.0.0.1:{args.zenoh_port + k}",
           "--params", str(out / f"params_i{k}.yaml"), "--log", str(out / f"i{k}.npz")]
    for j in range(k):
        cmd += ["--zenoh-connect", f"tcp/127.0.0.1:{args.zenoh_port + j}"]
    for spec in plan.faults.get(sysid, []):
        cmd += ["--fault", spec]
    if args.duration:
        cmd += ["--duration", f"{args.duration:g}"]
    return cmd


def cmd_fleet(args: argparse.Namespace) -> int:
    plan = FleetPlan()
    try:
        if args.scenario:
            plan = load_fleet_scenario(args.scenario, plan)
    except FleetArgError as err:
        print(f"ftcstack: {err}", file=sys.stderr)
        return 2
    for key, attr in (("airframe", "airframe"), ("count", "count"), ("spacing", "spacing_m"),
                      ("fleet", "fleet"), ("speedup", "speedup")):
        v = getattr(args, key)
        if v is not None:
            setattr(plan, attr, v)
    if not 1 <= plan.count <= 64:
        print(f"ftcstack: --count must be 1..64, got {plan.count}", file=sys.stderr)
        return 2
    if not (plan.spacing_m > 0 and plan.speedup > 0):
        print("ftcstack: --spacing and --speedup must be > 0", file=sys.stderr)
        return 2
    if not (1 <= args.zenoh_port and args.zenoh_port + plan.count <= 65535
            and 1 <= args.mavlink_port and args.mavlink_port + plan.count <= 65535):
        print("ftcstack: --zenoh-port / --mavlink-port + count must fit in 1..65535", file=sys.stderr)
        return 2
    from ftcstack.config import load_airframe
    load_airframe(plan.airframe)            # ConfigError -> the CLI's one-line message
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    procs: list[subprocess.Popen] = []
    stop = {"flag": False}

    def on_signal(signum, _frame):  # noqa: ANN001
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    status = 0
    try:
        for k in range(plan.count):
            log = open(out / f"i{k}.out", "w")
            procs.append(subprocess.Popen(_member_cmd(plan, args, k, out), stdout=log,
                                          stderr=subprocess.STDOUT, start_new_session=True))
            log.close()
            # member k must listen before k + 1 connects to it (zenoh retries anyway)
            if not _wait_running(procs[-1], out / f"i{k}.out", 60.0, stop):
                print(f"ftcstack: vehicle {k} did not start: see {out / f'i{k}.out'}", file=sys.stderr)
                status = 1
                return status
        print(f"ftcstack: fleet {plan.fleet!r}: {plan.count} x {plan.airframe} running "
              f"(real time x{plan.speedup:g}); Ctrl-C to stop")
        for k in range(plan.count):
            n, e = plan.spawn(k + 1)
            print(f"  sysid {k + 1} (pid {procs[k].pid}): MAVLink API udp 127.0.0.1:{args.mavlink_port + k}, GCS "
                  f"{args.gcs_host}:{args.gcs_port}; zenoh tcp/127.0.0.1:{args.zenoh_port + k}; "
                  f"spawn N {n:g} E {e:g} m; faults {plan.faults.get(k + 1, [])}; "
                  f"log {out / f'i{k}.npz'}", flush=True)
        while not stop["flag"]:
            if all(p.poll() is not None for p in procs):
                break
            for k, p in enumerate(procs):
                if p.poll() is not None and p.returncode not in (0, None) and not getattr(p, "_told", False):
                    print(f"ftcstack: vehicle {k} (sysid {k + 1}) exited with {p.returncode}",
                          file=sys.stderr, flush=True)
                    p._told = True  # type: ignore[attr-defined]
            time.sleep(0.2)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for s, h in old.items():
            signal.signal(s, h)
        if procs:
            print(f"ftcstack: fleet stopped; logs in {out}", flush=True)
    return status


def _wait_running(proc: subprocess.Popen, out_path: Path, timeout_s: float, stop: dict) -> bool:
    """Until the vehicle prints its 'running' line (or dies / times out / Ctrl-C)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not stop["flag"]:
        if proc.poll() is not None:
            return False
        try:
            if " running " in out_path.read_text():
                return True
        except OSError:
            pass
        time.sleep(0.05)
    return False


# ---------------------------------------------------------------------- ftcstack fleet-goal
def cmd_fleet_goal(args: argparse.Namespace) -> int:
    from ftcstack.fleet.encoding import (GOAL_ALTITUDE, GOAL_ENGAGE, GOAL_RENDEZVOUS,
                                         GOAL_VELOCITY, FleetGoalMessage, encode_goal)
    flags = 0
    vel = (0.0, 0.0, 0.0)
    pos = [0.0, 0.0, 0.0]
    if not args.clear:
        if args.velocity is not None:
            flags |= GOAL_VELOCITY
            vel = tuple(args.velocity)
        if args.rendezvous is not None:
            flags |= GOAL_RENDEZVOUS
            pos[0], pos[1] = args.rendezvous
        if args.altitude is not None:
            flags |= GOAL_ALTITUDE
            pos[2] = -float(args.altitude)
        if args.engage:
            flags |= GOAL_ENGAGE
        if flags == 0:
            print("ftcstack: fleet-goal: give --velocity, --rendezvous, --altitude, --engage or "
                  "--clear", file=sys.stderr)
            return 2
    goal = FleetGoalMessage(int(time.time() * 1e6), 0, flags, vel, tuple(pos))
    try:
        encode_goal(goal)
    except ValueError as err:
        print(f"ftcstack: fleet-goal: {err}", file=sys.stderr)
        return 2
    import zenoh
    from ftcstack.fleet.link import put_goal, zenoh_config
    try:
        session = zenoh.open(zenoh_config(args.zenoh_connect or (), args.zenoh_listen or (),
                                          args.zenoh_config))
    except Exception as err:  # noqa: BLE001 - zenoh.ZError
        print(f"ftcstack: zenoh: {err}", file=sys.stderr)
        return 2
    try:
        time.sleep(0.5)            # let the session reach its peers before the put
        put_goal(session, args.fleet, goal)
        time.sleep(0.3)
    finally:
        session.close()
    print(f"ftcstack: fleet {args.fleet!r} goal sent (flags {flags:#x})")
    return 0
