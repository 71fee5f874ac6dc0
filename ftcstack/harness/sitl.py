"""SITL wiring: the only modules (with plant_sitl.py and the CLI) that hold both the world
(``vehicles``) and the stack. :class:`SitlVehicle` steps a plant and its stack in lockstep,
logs truth beside the estimate, applies the fault schedule and paces the loop in real time
when asked; the multirotor is built here, the papers' plants in ftcstack/harness/plant_sitl.py.

Order of one tick at time ``t`` (tick = the stack's period; the multirotor: 1 / IMU rate)::

    faults.update(t - tick)                   # scheduled faults start / clear
    obs     = plant.step(command_prev, t)     # world integrates (t - tick, t]
    autopilot.step(t, obs)                    # stack reacts; its command applies next tick

so the stack has the one-tick transport delay of a real loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ftcstack.autopilot import MultirotorAutopilot
from ftcstack.clock import LockstepClock
from ftcstack.commander import MissionItem
from ftcstack.config import AirframeConfig
from ftcstack.harness.failure_injection import (MULTIROTOR_FAILURES, FailureRefused, FailureTable,
                                                FaultSchedule, failure_spec)
from ftcstack.harness.flightlog import FlightLog
from ftcstack.harness.log_schema import log_columns as schema_columns, row_writer
from ftcstack.params import ParamStore
from ftcstack.topics import LandedState, NavState
from vehicles.base import Plant, PlantTruth, WindConfig, WorldConfig  # noqa: F401 - WindConfig for scenario
from vehicles.faults import ALLOWED_KINDS, INDEXED_TARGETS, FaultSpec, FaultTarget  # noqa: F401 - ALLOWED_KINDS too
from vehicles.multirotor import MultirotorPlant


def log_columns(n_act: int) -> list[tuple[str, str, str]]:
    """The columns of a multirotor flight log, in order (see docs/LOG_FORMAT.md): built from
    the topics' log declarations by :data:`ftcstack.harness.log_schema.LOG_LAYOUT`."""
    return schema_columns(n_act)


@dataclass
class FlightResult:
    """What a finished run hands back (the log plus a few figures)."""

    log: FlightLog
    sim_time_s: float
    wall_time_s: float
    ticks: int
    events: list[tuple[float, str]] = field(default_factory=list)
    touchdown_speed_m_s: float = float("nan")


class SitlVehicle:
    """One simulated vehicle: plant + stack + log, advanced one stack period per :meth:`tick`.

    Generic over the stack: this constructor builds the multirotor (a
    :class:`~vehicles.multirotor.MultirotorPlant` flown by a
    :class:`~ftcstack.autopilot.MultirotorAutopilot`); the papers' plants are a configuration of
    it (:class:`ftcstack.harness.plant_sitl.PlantSitlVehicle`: their plant, their stack behind a
    small arming autopilot, their log row and MAVLink endpoint). Both share this loop (lockstep
    or paced by a clock), the log, the fault schedule (:meth:`inject`), MAV_CMD_INJECT_FAILURE
    (:meth:`inject_failure`, table :attr:`failure_table`), the MAVLink attach and the reboot.

    ``autopilot`` is the stack the loop drives: it has ``tick_us``, ``tick_hz``, ``params``,
    ``command`` (applied during the next tick), ``step(now_us, observation)`` and
    ``drain_events()``; ``close()`` (its parameter listeners removed) and ``attach_fleet``
    when it has them."""

    #: how MAV_CMD_INJECT_FAILURE maps onto fault specs on this vehicle; the end of its
    #: unsupported-unit text
    failure_table: FailureTable = MULTIROTOR_FAILURES
    failure_where: str = ""

    def __init__(self, airframe: AirframeConfig, world: WorldConfig | None = None,
                 params: ParamStore | None = None, log_rate_hz: float = 50.0,
                 keep_samples: bool = False) -> None:
        self.airframe = airframe
        self.world = world or WorldConfig()
        self.keep_samples = keep_samples
        autopilot = MultirotorAutopilot(airframe, params, keep_samples=keep_samples)
        log = FlightLog(log_columns(autopilot.n_actuators), meta={
            "airframe": airframe.name, "seed": self.world.seed,
            "exact_plant": self.world.exact_plant, "tick_hz": autopilot.tick_hz,
            "physics_rate_hz": self.world.physics_rate_hz, "log_rate_hz": log_rate_hz,
            "home": [self.world.home_lat_deg, self.world.home_lon_deg, self.world.home_alt_amsl_m],
        })
        self._assemble(MultirotorPlant(airframe, self.world), autopilot, log, log_rate_hz)

    def _assemble(self, plant: Plant, autopilot, log: FlightLog,  # noqa: ANN001 - a stack
                  log_rate_hz: float) -> None:
        """The state every configuration shares (call once from the constructor)."""
        self.plant = plant
        self.autopilot = autopilot
        self.params = autopilot.params
        self.tick_us = autopilot.tick_us
        self.log = log
        self.log_divider = max(1, int(round(autopilot.tick_hz / log_rate_hz)))
        self.now_us = 0
        self.ticks = 0
        self.plant_ns: list[int] = []
        self.autopilot_ns: list[int] = []
        self.endpoint_ns: list[int] = []
        #: the MAVLink endpoint, when the vehicle speaks MAVLink (see attach_mavlink)
        self.endpoint = None
        #: the fault schedule (see inject)
        self.faults = FaultSchedule(plant, self.log.event)
        #: the fleet (attach_fleet): the stack's member, the plant home in the fleet frame, the
        #: streamed fleet log
        self.fleet_member = None
        self._fleet_home = np.zeros(3)
        self._fleet_log = None
        self._fleet_div = 0

    def _new_autopilot(self):  # noqa: ANN202 - the configuration's stack
        """A fresh stack on the same params (the reboot)."""
        return MultirotorAutopilot(self.airframe, self.params, keep_samples=self.keep_samples)

    @property
    def t_s(self) -> float:
        return self.now_us * 1e-6

    @property
    def tick_hz(self) -> float:
        return self.autopilot.tick_hz

    def tick(self) -> None:
        if self.faults.busy:
            self.faults.update(self.t_s)
        self.now_us += self.tick_us
        t0 = time.perf_counter_ns()
        frame = self.plant.step(self.autopilot.command, self.now_us)
        if self.keep_samples:
            self.plant_ns.append(time.perf_counter_ns() - t0)
        if self.keep_samples:
            t1 = time.perf_counter_ns()
            self.autopilot.step(self.now_us, frame)
            self.autopilot_ns.append(time.perf_counter_ns() - t1)
        else:
            self.autopilot.step(self.now_us, frame)
        if self.endpoint is not None:
            if self.keep_samples:
                t2 = time.perf_counter_ns()
                self.endpoint.step(self.now_us)
                self.endpoint_ns.append(time.perf_counter_ns() - t2)
            else:
                self.endpoint.step(self.now_us)
            if self.endpoint.reboot_requested:
                self.reboot_stack()
        else:
            for text in self.autopilot.drain_events():
                self.log.event(self.t_s, text)
        if self.ticks % self.log_divider == 0:
            self._log_row()
        if self._fleet_log is not None and self.ticks % self._fleet_div == 0:
            self._fleet_row()
        self.ticks += 1
    def _log_row(self) -> None:
        """One log row, filled in place from the topics by the layout's row writer."""
        ap = self.autopilot
        row_writer(ap.n_actuators).fill(self.log.new_row(), self, ap, self.plant.truth())

    # ------------------------------------------------------------------ fleet
    def attach_fleet(self, bus, origin: tuple[float, float, float] | None = None,  # noqa: ANN001
                     log_path=None, log_rate_hz: float = 10.0):  # noqa: ANN001
        """Join a fleet on ``bus`` (a FleetLink or a LocalFleetHub port, sysid = the bus's):
        the stack gets a :class:`~ftcstack.fleet.member.FleetMember` (FLEET mode, state
        publication; kept across a reboot); ``log_path`` streams the fleet log (CSV,
        docs/FLEET.md) with the plant's truth in the fleet frame beside what the member
        publishes. Multirotors only (a stack with ``attach_fleet``)."""
        if not hasattr(self.autopilot, "attach_fleet"):
            raise ValueError(f"{type(self.autopilot).__name__} cannot join a fleet")
        from ftcstack.estimation.geo import MapProjection
        from ftcstack.fleet.member import DEFAULT_FLEET_ORIGIN, FleetMember, airframe_span_m
        origin = tuple(origin) if origin is not None else DEFAULT_FLEET_ORIGIN
        span = airframe_span_m(np.array([r.position_frd_m for r in self.airframe.rotors]))
        member = FleetMember(bus, self.params, span, origin)
        self.autopilot.attach_fleet(member)
        self.fleet_member = member
        n, e = MapProjection(origin[0], origin[1]).project(self.world.home_lat_deg,
                                                           self.world.home_lon_deg)
        self._fleet_home = np.array([n, e, origin[2] - self.world.home_alt_amsl_m])
        if log_path is not None:
            from ftcstack.harness.fleet_log import FleetLogWriter
            self._fleet_log = FleetLogWriter(log_path, flush_every=max(1, int(round(log_rate_hz))))
            self._fleet_div = max(1, int(round(self.autopilot.tick_hz / log_rate_hz)))
        return member

    def _fleet_row(self) -> None:
        ap, member = self.autopilot, self.fleet_member
        tr = self.plant.truth()
        nan3 = (np.nan,) * 3
        own = member.own if member is not None else None
        g = ap.fleet_guidance
        cnt = member.bus.counters if member is not None else {}
        st = ap.status
        row = [self.t_s, time.time(), float(member.sysid if member else np.nan),
               *(self._fleet_home + tr.pos_ned_m), *tr.vel_ned_m_s,
               *(own.pos_ned_m if own is not None else nan3),
               *(own.vel_ned_m_s if own is not None else nan3),
               own.weight if own is not None else np.nan,
               float(st.nav_state == NavState.FLEET)]
        if g is not None:
            row += [g.n_alive, g.n_members, g.n_weighted, g.n_supported, g.r_eff_m, g.r0_m,
                    *g.centroid_ned_m, *g.accel_ned_m_s2, *g.vel_sp_ned_m_s]
        else:
            row += [len(member.bus.alive()) if member else np.nan] + [np.nan] * 14
        row += [cnt.get(k, np.nan) for k in ("received", "dropped_malformed", "dropped_stale",
                                             "dropped_out_of_order", "joined", "left")]
        row += [float(int(st.nav_state)), float(st.armed), float(int(st.landed_state)),
                g.r0_law_m if g is not None else np.nan]
        self._fleet_log.write(row)

    def close_fleet(self) -> None:
        """Flush and close the fleet log, leave the fleet (the link's session closes)."""
        if self._fleet_log is not None:
            self._fleet_log.close()
            self._fleet_log = None
        if self.fleet_member is not None:
            self.fleet_member.close()

    # ------------------------------------------------------------------ MAVLink, SITL hooks
    def attach_mavlink(self, links: list, sysid: int = 1, params_path=None):  # noqa: ANN001
        """Give the vehicle a MAVLink endpoint on ``links`` (ftcstack.mavlink.links)."""
        self.endpoint = self._new_endpoint(links, sysid, params_path)
        return self.endpoint

    def _new_endpoint(self, links: list, sysid: int, params_path):  # noqa: ANN001, ANN202
        from ftcstack.mavlink.endpoint import MavlinkEndpoint
        return MavlinkEndpoint(self, links, sysid=sysid, params_path=params_path)

    def drain_events(self) -> list[str]:
        """The stack's events since the last call (the endpoint sends them as STATUSTEXT)."""
        return self.autopilot.drain_events()

    def reboot_stack(self) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: the old stack is closed (``close()`` removes its
        parameter listeners from the store), a fresh one is built on the same params and the
        fleet member, if any, re-attached to it (it publishes again and FLEET is available);
        the world goes on. The endpoint's view reads ``autopilot`` afresh on every call."""
        self.autopilot.close()
        self.autopilot = self._new_autopilot()
        if self.fleet_member is not None:
            self.autopilot.attach_fleet(self.fleet_member)
        if self.endpoint is not None:
            self.endpoint.reboot_requested = False
            self.endpoint.statustext("Rebooted")

    # ------------------------------------------------------------------ fault injection
    def inject(self, spec: FaultSpec) -> None:
        """The one fault-injection hook (scenario schedule, MAV_CMD_INJECT_FAILURE, ``launch
        --fault``): apply ``spec`` to the plant at the simulated time ``spec.start_s`` (at once
        if that is now or past) and clear it ``spec.duration_s`` after it was applied. Faults
        act from the first tick starting at or after their time. Each start and clear is a log
        event ("fault injected: motor 1 off"), never a message to the stack."""
        if not isinstance(spec, FaultSpec):
            raise TypeError(f"inject() takes a FaultSpec, got {type(spec).__name__}")
        targets = self.plant.fault_targets
        if spec.target not in targets:
            raise ValueError(f"{spec.target.value}: not a fault target of this vehicle "
                             f"(one of: {', '.join(sorted(t.value for t in targets))})")
        n = len(self.plant.actuators)
        if spec.target in INDEXED_TARGETS and spec.instance > n:
            what = spec.target.value
            raise ValueError(f"{what} {spec.instance}: no such {what} (1..{n}, 0 = all)")
        if spec.target == FaultTarget.ESC_TELEMETRY and getattr(self.plant, "esc", None) is None:
            raise ValueError("esc_telemetry: this airframe has no ESC telemetry")
        self.faults.add(spec, self.t_s)

    def clear_faults(self, target: FaultTarget | str | None = None,
                     instance: int | None = None) -> None:
        """Clear active and pending faults of ``target`` (None = every target), ``instance``
        (None = every instance; motor/actuator 0 = all of them)."""
        self.faults.clear(target, instance, self.t_s)

    def active_faults(self) -> list[FaultSpec]:
        """The faults acting on the plant now (a motor-0 spec once), in order of application."""
        return self.faults.active_specs()

    def pending_faults(self) -> list[FaultSpec]:
        """Faults scheduled for later, by start time."""
        return list(self.faults.pending)

    def fault_text(self, spec: FaultSpec) -> str:
        """What MAV_CMD_INJECT_FAILURE's STATUSTEXT says was injected."""
        return spec.describe()

    def inject_failure(self, unit: int, failure_type: int, instance: int, value: float,
                       extra: tuple[float, float, float] = (math.nan, math.nan, math.nan)
                       ) -> tuple[int, str]:
        """MAV_CMD_INJECT_FAILURE -> :meth:`inject` (mapping: :attr:`failure_table`,
        ftcstack/harness/failure_injection.py, docs/MAVLINK.md). ``value`` = param4, ``extra``
        = param5..7. Returns (MAV_RESULT, text); the text (sent as STATUSTEXT with the ACK)
        says what was injected or cleared."""
        from pymavlink.dialects.v20 import common as M
        table = self.failure_table
        try:
            spec = failure_spec(table, unit, failure_type, instance, value, *extra,
                                n_actuators=len(self.plant.actuators), start_s=self.t_s,
                                where=self.failure_where)
            if spec is not None:
                self.inject(spec)
        except FailureRefused as e:
            return (M.MAV_RESULT_UNSUPPORTED if e.unsupported else M.MAV_RESULT_DENIED), str(e)
        except (ValueError, TypeError) as e:
            return M.MAV_RESULT_DENIED, f"Failure injection: {e}"
        if spec is None:
            target = table.units[int(unit)]
            indexed = target in INDEXED_TARGETS
            self.clear_faults(target, instance if indexed else None)
            return M.MAV_RESULT_ACCEPTED, (f"Failure cleared: {target.value}"
                                           + (f" {instance or 'all'}" if indexed else ""))
        return M.MAV_RESULT_ACCEPTED, f"Failure injected: {self.fault_text(spec)}"

    # ------------------------------------------------------------------ running
    def run(self, until: Callable[["SitlVehicle"], bool], max_time_s: float,
            clock: LockstepClock | None = None,
            on_tick: Callable[["SitlVehicle"], None] | None = None) -> FlightResult:
        """Tick until ``until(self)`` is true or ``max_time_s`` of simulated time has passed.
        ``clock``: None/LockstepClock = as fast as possible; RealTimeClock paces the loop."""
        wall0 = time.perf_counter()
        max_ticks = int(max_time_s * 1e6 / self.tick_us)
        start = self.ticks
        while self.ticks - start < max_ticks:
            self.tick()
            if clock is not None and clock.realtime:
                clock.now_us = self.now_us
                clock.pace()
            if on_tick is not None:
                on_tick(self)
            if until(self):
                break
        wall = time.perf_counter() - wall0
        truth = self.plant.truth()
        touchdown = truth.touchdown_speed_m_s if isinstance(truth, PlantTruth) else math.nan
        return FlightResult(self.log, self.t_s, wall, self.ticks - start, list(self.log.events),
                            touchdown)

# --------------------------------------------------------------------------- the demo pilot


def square_mission(side_m: float, altitude_m: float, speed_m_s: float) -> list[MissionItem]:
    """A square flown counter-clockwise from above (N, then E, ...), back to the start corner."""
    z = -altitude_m
    corners = [(side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)]
    return [MissionItem((n, e, z), speed_m_s=speed_m_s) for n, e in corners]


class ScriptedPilot:
    """Drives the commander directly through a fixed plan (arm, takeoff, mission, land), no
    ground tool in between. ``phase``: wait_ready, takeoff, hold, mission, land, done."""

    def __init__(self, altitude_m: float, mission: list[MissionItem], hold_s: float = 6.0,
                 settle_s: float = 2.0) -> None:
        self.altitude_m = altitude_m
        self.mission = mission
        self.hold_s = hold_s
        self.settle_s = settle_s
        self.phase = "wait_ready"
        self.phase_times: dict[str, float] = {}
        self.failure: str = ""

    @property
    def hold_window_s(self) -> tuple[float, float]:
        """(start, end) of the post-takeoff hold, after ``settle_s`` of settling."""
        t_hold = self.phase_times.get("hold", float("nan"))
        return t_hold + self.settle_s, t_hold + self.hold_s

    def __call__(self, sim: SitlVehicle) -> None:
        cmd = sim.autopilot.commander
        status = sim.autopilot.status
        t = sim.t_s
        if self.phase == "wait_ready":
            if status.prearm_ok and t > 1.0:
                ok, why = cmd.arm()
                if ok:
                    ok, why = cmd.takeoff(self.altitude_m)
                if not ok:
                    self.failure = why
                    return
                self._enter("takeoff", t)
        elif self.phase == "takeoff":
            if cmd.landed_state == LandedState.IN_AIR and cmd.nav_state == NavState.AUTO_LOITER:
                self._enter("hold", t)
        elif self.phase == "hold":
            if t - self.phase_times["hold"] >= self.hold_s:
                cmd.set_mission(self.mission)
                ok, why = cmd.start_mission()
                if not ok:
                    self.failure = why
                    return
                self._enter("mission", t)
        elif self.phase == "mission":
            if cmd.mission_finished and self._settled(sim, tol=0.3):
                cmd.land()
                self._enter("land", t)
        elif self.phase == "land":
            if not cmd.armed:
                self._enter("done", t)

    def _settled(self, sim: SitlVehicle, tol: float = 0.2) -> bool:
        est = sim.autopilot.estimate
        return est is not None and float(np.linalg.norm(est.vel_ned_m_s)) < tol

    def _enter(self, phase: str, t: float) -> None:
        self.phase = phase
        self.phase_times[phase] = t

    def done(self, sim: SitlVehicle) -> bool:
        return self.phase == "done" or bool(self.failure)


def fly_square(airframe: AirframeConfig, seed: int = 0, exact_plant: bool = False,
               altitude_m: float = 10.0, side_m: float = 10.0, speed_m_s: float = 2.0,
               log_rate_hz: float = 50.0, world: WorldConfig | None = None,
               clock: LockstepClock | None = None, max_time_s: float = 180.0
               ) -> tuple[SitlVehicle, ScriptedPilot, FlightResult]:
    """Takeoff to ``altitude_m``, fly a square, land: the demo's flight (driven directly)."""
    world = world or WorldConfig(seed=seed, exact_plant=exact_plant)
    sim = SitlVehicle(airframe, world, log_rate_hz=log_rate_hz)
    pilot = ScriptedPilot(altitude_m, square_mission(side_m, altitude_m, speed_m_s))
    result = sim.run(pilot.done, max_time_s, clock=clock, on_tick=pilot)
    return sim, pilot, result
