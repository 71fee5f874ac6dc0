"""One vehicle's loop, the composition root of the multirotor stack: it builds the stages,
routes the parameters to them, and passes the topics between them. The task table below is the
one place that shows the order and the rates.

Per tick (the IMU rate, e.g. 250 Hz)::

    frame --> estimator ------------------------------> StateEstimate
              fdd         (last tick's commands)         -> FaultReport -> EstimatorRequests
                reconfiguration (attainable set)         -> AttainableSet, ReconfigurationCommand
              battery     (new power-module reading)     -> BatteryHealth -> commander failsafes
              commander   (every 'commander' period) -> TrajectorySetpoint | None
              position    (every 'position' period)  -> AttitudeSetpoint
              attitude                               -> RateSetpoint, AttitudeTracking
              rate                                   -> VirtualCommand [Mx, My, Mz, T]
              allocation  (bounds from the battery)  -> ActuatorSetpoint (rotor thrust, N)
              reliability (50 Hz; loads)             -> ReliabilityReport, mixer weights
              reliability_opt (0.2 Hz, CA_REL_MODE 2) -> planned loads -> weights
              output      (thrust -> ESC duty)       -> ActuatorCommand

The ReconfigurationCommand (:mod:`ftcstack.allocation.reconfiguration`) is the one way the fault
reaction reaches the controllers and the mixer: each takes it as a step input. Parameters reach
the stages by one route, ``configure`` (:class:`~ftcstack.params.ParamRouter`); the airframe's
``stages:`` can name a replacement class per role (:mod:`ftcstack.stages`).

Each task is timed with ``perf_counter_ns`` (wall time, for the bench; it never changes the
flight) and overruns of its budget are counted. The loop never reads a clock: ``now_us`` is
passed in by the caller (lockstep or real-time pacing lives in :mod:`ftcstack.clock`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ftcstack.allocation.effectiveness import multirotor_effectiveness
from ftcstack.allocation.motor_output import MultirotorMotorOutput
from ftcstack.commander import Commander
from ftcstack.config import AirframeConfig
from ftcstack.control.ground_contact import GroundContactRamp
from ftcstack.fdd.stage import FaultDetection
from ftcstack.health.battery import BatteryMonitor
from ftcstack.health.reliability import ReliabilityMonitor
from ftcstack.params import ParamRouter, ParamStage, ParamStore
from ftcstack.stages import build_stage, check_overrides
from ftcstack.topics import (ActuatorCommand, ActuatorSetpoint, AllocatorStatus, AttainableSet,
                             AttitudeSetpoint, AttitudeTracking, BatteryHealth, FaultReport,
                             RateSetpoint, ReconfigurationCommand,
                             ReliabilityReport, SensorFrame, StateEstimate, TaskTiming,
                             TrajectorySetpoint, VehicleStatus, VirtualCommand)


@dataclass(slots=True)
class Task:
    """One row of the task table: a stage run every ``divider`` ticks, timed against a budget."""

    name: str
    rate_hz: float
    budget_us: float
    run: Callable[[int], None]
    divider: int = 1
    runs: int = 0
    overruns: int = 0
    last_ns: int = 0
    samples_ns: list[int] = field(default_factory=list)

    def timing(self) -> TaskTiming:
        return TaskTiming(self.name, self.rate_hz, self.budget_us, self.last_ns, self.overruns,
                          self.runs)


class MultirotorAutopilot:
    """The flight stack of one multirotor. Never sees the plant: only SensorFrames in."""

    #: (name, rate_hz or None = every tick, budget_us): the task table, in execution order
    TASK_TABLE: tuple[tuple[str, float | None, float], ...] = (
        ("estimator", None, 60.0),
        ("fdd", None, 50.0),
        ("battery", None, 40.0),
        ("fleet", 50.0, 300.0),
        ("commander", 50.0, 40.0),
        ("position", 50.0, 30.0),
        ("attitude", None, 15.0),
        ("rate", None, 15.0),
        ("allocation", None, 40.0),
        ("reliability", 50.0, 40.0),
        ("reliability_opt", 0.2, 10000.0),
        ("output", None, 10.0),
    )

    def __init__(self, airframe: AirframeConfig, params: ParamStore | None = None,
                 keep_samples: bool = False) -> None:
        self.airframe = airframe
        self.params = params if params is not None else ParamStore()
        self.tick_hz = airframe.sensors.imu.rate_hz
        self.tick_us = int(round(1e6 / self.tick_hz))
        self.n_actuators = len(airframe.rotors)
        self.hover_thrust_n = airframe.mass_kg * 9.80665
        self.keep_samples = keep_samples
        self.tasks = self._build_tasks()
        self._build_stages(airframe)
        self._init_topics()
        #: the one parameter path: a change of a name calls configure of the stages reading it
        self.param_router = ParamRouter(self.params)
        self._register_param_stages()

    def _register_param_stages(self) -> None:
        """Register the stages that read parameters with the router, by role: each role of the
        seam whose class is a ParamStage (the stack's own estimator, attainable set,
        reconfiguration and motor output are; a replacement may be), the FDD's parts, the
        commander's parts and the two health monitors. The fleet member is registered when
        the vehicle joins a fleet (:meth:`attach_fleet`)."""
        for role, stage in self.stage_roles().items():
            if isinstance(stage, ParamStage):
                self.param_router.register(role, stage)
        for role, stage in self.fdd.param_stages().items():
            self.param_router.register(role, stage)
        for role, stage in self.commander.param_stages().items():
            self.param_router.register(role, stage)
        self.param_router.register("battery", self.battery_monitor)
        self.param_router.register("reliability", self.reliability)

    def _build_tasks(self) -> list[Task]:
        runners = {
            "estimator": self._run_estimator,
            "fdd": self._run_fdd,
            "battery": self._run_battery,
            "fleet": self._run_fleet,
            "commander": self._run_commander,
            "position": self._run_position,
            "attitude": self._run_attitude,
            "rate": self._run_rate,
            "allocation": self._run_allocation,
            "reliability": self._run_reliability,
            "reliability_opt": self._run_reliability_opt,
            "output": self._run_output,
        }
        tasks = []
        for name, rate, budget in self.TASK_TABLE:
            rate_hz = self.tick_hz if rate is None else float(rate)
            divider = max(1, int(round(self.tick_hz / rate_hz)))
            tasks.append(Task(name, self.tick_hz / divider, budget, runners[name], divider))
        return tasks

    def _build_stages(self, airframe: AirframeConfig) -> None:
        """The stages, each by its role (the airframe's ``stages:`` may replace one)."""
        p = self.params
        check_overrides(airframe.stages)
        self.estimator = build_stage("estimator", airframe, p)
        self.attainable = build_stage("attainable", airframe, p)
        self.reconfiguration = build_stage("reconfiguration", airframe, p)
        self.position = build_stage("position", airframe, p)
        self.attitude = build_stage("attitude", airframe, p)
        self.rate = build_stage("rate", airframe, p)
        self.allocator = build_stage("allocation", airframe, p)
        self.output = build_stage("output", airframe, p)
        self.ground_contact = GroundContactRamp(self.hover_thrust_n, self._task_rate_hz("position"))
        self.commander = Commander(p, self.hover_thrust_n)
        self.fdd = FaultDetection.from_airframe(airframe, self.params)
        #: battery health monitor (the battery PHM of Theilliol, Zhang, Chamseddine et al.,
        #: "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed"): EKF on each
        #: new power-module reading, its BatteryHealth to the commander's failsafes
        self.battery_monitor = BatteryMonitor.from_airframe(airframe, p)
        #: actuator reliability and the mixer weights (the same lecture notes' reliability-aware
        #: allocation, ftcstack.health.reliability)
        self.reliability = ReliabilityMonitor.from_airframe(
            airframe, p, multirotor_effectiveness(airframe),
            MultirotorMotorOutput.from_airframe(airframe), self._task_rate_hz("reliability"))
        #: the fleet member (ftcstack.fleet.member), when the vehicle is in a fleet
        self.fleet = None

    def _init_topics(self) -> None:
        """The topics the loop passes between the stages (None until first published)."""
        n = self.n_actuators
        #: the effectiveness in use (the reconfiguration's) and the reliability weights, fed to
        #: the mixer
        self.effectiveness = np.ones(n)
        self.weights = np.ones(n)
        self.fault_report: FaultReport | None = None
        self.attainable_set: AttainableSet | None = None
        self.reconfig: ReconfigurationCommand | None = None
        self.tracking: AttitudeTracking | None = None
        self.thrust_bounds: tuple[np.ndarray, np.ndarray] | None = None
        self.frame: SensorFrame | None = None
        self.estimate: StateEstimate | None = None
        self.trajectory_sp: TrajectorySetpoint | None = None
        self.attitude_sp: AttitudeSetpoint | None = None
        self.rate_sp: RateSetpoint | None = None
        self.virtual_cmd: VirtualCommand | None = None
        self.actuator_sp: ActuatorSetpoint | None = None
        self.allocator_status: AllocatorStatus | None = None
        self.command = ActuatorCommand(0, np.full(n, np.nan))
        self.status: VehicleStatus = self.commander.status(0)
        self.battery_voltage_v = self.airframe.battery.cells * 3.7
        self._flying = False
        self._tick = 0
        self.last_gps = None
        self.last_mag = None
        self.last_baro = None
        self.last_battery = None
        self.battery_health: BatteryHealth | None = None
        self.reliability_report: ReliabilityReport | None = None
        self.fleet_guidance = None

    # ------------------------------------------------------------------ parameters
    def stage_roles(self) -> dict[str, object]:
        """role -> stage of this stack (the roles of :data:`ftcstack.stages.ROLES`)."""
        return {role: getattr(self, attr) for role, attr in self._ROLE_ATTRS.items()}

    #: the attribute holding each role's stage
    _ROLE_ATTRS: dict[str, str] = {
        "estimator": "estimator", "attainable": "attainable", "reconfiguration": "reconfiguration",
        "position": "position", "attitude": "attitude", "rate": "rate", "allocation": "allocator",
        "output": "output"}

    def param_stages(self) -> dict[str, ParamStage]:
        """role -> ParamStage registered with this stack's router."""
        return self.param_router.stages()

    def close(self) -> None:
        """Remove this stack's parameter listener (before a rebuild on the same store)."""
        self.param_router.close()

    # ------------------------------------------------------------------ the tick
    def step(self, now_us: int, frame: SensorFrame) -> ActuatorCommand:
        """Run one tick of the task table on ``frame``; return the actuator command."""
        self.frame = frame
        if frame.battery is not None:
            self.battery_voltage_v = frame.battery.voltage_v
            self.last_battery = frame.battery
        if frame.gps is not None:
            self.last_gps = frame.gps
        if frame.mag is not None:
            self.last_mag = frame.mag
        if frame.baro is not None:
            self.last_baro = frame.baro
        tick = self._tick
        perf = time.perf_counter_ns
        for task in self.tasks:
            if tick % task.divider:
                continue
            t0 = perf()
            task.run(now_us)
            dt = perf() - t0
            task.last_ns = dt
            task.runs += 1
            if dt > task.budget_us * 1000.0:
                task.overruns += 1
            if self.keep_samples:
                task.samples_ns.append(dt)
        self._tick = tick + 1
        return self.command

    # ------------------------------------------------------------------ stages
    def _run_estimator(self, now_us: int) -> None:
        assert self.frame is not None
        self.estimate = self.estimator.step(now_us, self.frame)

    def _run_fdd(self, now_us: int) -> None:
        """FDD on what the stack knows: this frame, the estimate, and last tick's commands; the
        estimator applies the report's requests; the reconfiguration follows the report."""
        assert self.frame is not None
        in_air = self._flying and not self.commander.ground_contact
        report = self.fdd.step(now_us, self.frame, self.estimate, self.estimator.health(),
                               self.actuator_sp, self.command, self.virtual_cmd,
                               self.allocator_status, self.tracking, in_air)
        self.estimator.apply_requests(report.estimator_requests)
        self.fault_report = report
        self.commander.set_position_lost(now_us, report.gps_lost)
        self._reconfigure(now_us, report, report.direction_weights)
        self.commander.dftc_check(now_us, report.min_time_s)

    def _reconfigure(self, now_us: int, report: FaultReport,
                     direction_weights: np.ndarray | None) -> None:
        """The effectiveness in use, its attainable set (once a second also for the battery's
        sag) and the ReconfigurationCommand for the controllers and the mixer."""
        _, torque_change = self.reconfiguration.accept(report, self.actuator_sp, self._flying)
        self.thrust_bounds = self.output.thrust_bounds(self.battery_voltage_v)
        u_min, u_max = self.thrust_bounds
        self.attainable_set = self.attainable.step(now_us, report.effectiveness_accepted,
                                                   u_min, u_max)
        self.reconfig = self.reconfiguration.step(now_us, report, self.attainable_set,
                                                  torque_change, direction_weights)
        self.effectiveness = self.reconfig.effectiveness

    def _run_battery(self, now_us: int) -> None:
        """Battery monitor on this tick's reading (None = no new sample: the monitor returns its
        last health at once); a new BatteryHealth goes to the commander's battery failsafes."""
        assert self.frame is not None
        in_air = self._flying and not self.commander.ground_contact
        health = self.battery_monitor.step(now_us, self.frame.battery, self.commander.armed, in_air)
        if health is not self.battery_health:
            self.battery_health = health
            self.commander.battery_check(now_us, health)

    def attach_fleet(self, member) -> None:  # noqa: ANN001 - ftcstack.fleet.member.FleetMember
        """Join a fleet: the member publishes this vehicle's state and feeds FLEET mode; its
        parameters (FLK_*) are routed to it from now on."""
        if self.fleet is not None:
            self.param_router.unregister("fleet")
        self.fleet = member
        if member is not None:
            member.configure(self.params)
            self.param_router.register("fleet", member)
        self.commander.fleet_available = member is not None

    def _run_fleet(self, now_us: int) -> None:
        """Fleet task: own state out, the law on the others' states, guidance to the commander."""
        member = self.fleet
        if member is None:
            return
        rr, bh = self.reliability_report, self.battery_health
        g = member.step(now_us, self.estimate, self.status, self.fault_report,
                        self.estimator.local_frame,
                        r_g=rr.system_reliability if rr is not None else float("nan"),
                        rmt_s=bh.remaining_s if bh is not None else float("nan"),
                        eph_m=self.last_gps.eph_m if self.last_gps is not None else float("nan"))
        self.fleet_guidance = g
        if g is not None:
            self.commander.on_fleet_guidance(now_us, g)

    def _run_commander(self, now_us: int) -> None:
        est = self.estimate
        if est is None:
            return
        thrust = self.virtual_cmd.v[3] if self.virtual_cmd is not None else 0.0
        self.commander.on_fault_state(now_us, self.fault_report, self.attainable_set)
        self.trajectory_sp = self.commander.step(now_us, est, float(thrust))
        self.status = self.commander.status(now_us)
        flying = self.trajectory_sp is not None
        if flying and not self._flying:
            for stage in (self.position, self.attitude, self.rate):
                stage.reset()
        self._flying = flying

    def _run_position(self, now_us: int) -> None:
        if not self._flying or self.estimate is None or self.trajectory_sp is None:
            self.attitude_sp = None
            return
        if self.commander.ground_contact:
            self.attitude_sp = self.ground_contact.step(now_us, self.estimate, self.attitude_sp)
            return
        if self.commander.attitude_override is not None:   # OFFBOARD attitude, STABILIZED
            self.attitude_sp = self.commander.attitude_override
            return
        self.attitude_sp = self.position.step(now_us, self.estimate, self.trajectory_sp,
                                              self.allocator_status, self.reconfig)

    def _run_attitude(self, now_us: int) -> None:
        if self.attitude_sp is None or self.estimate is None:
            self.rate_sp = None
            self.tracking = None
            return
        self.rate_sp = self.attitude.step(now_us, self.estimate, self.attitude_sp, self.reconfig)
        self.tracking = self.attitude.tracking(now_us, self.estimate)

    def _run_rate(self, now_us: int) -> None:
        if self.rate_sp is None or self.estimate is None:
            self.virtual_cmd = None
            return
        self.virtual_cmd = self.rate.step(now_us, self.estimate, self.rate_sp,
                                          self.allocator_status, self.reconfig)

    def _run_allocation(self, now_us: int) -> None:
        if self.virtual_cmd is None:
            self.actuator_sp = None
            return
        u_min, u_max = self.thrust_bounds
        self.actuator_sp, self.allocator_status = self.allocator.step(
            now_us, self.virtual_cmd.v, u_min, u_max, self.effectiveness, self.weights,
            self.reconfig)

    def _run_reliability(self, now_us: int) -> None:
        """Loads -> lambda_i, R_i, R_g (ReliabilityReport); the mixer weights W_u for the next
        ticks (CA_REL_MODE)."""
        effort = self.actuator_sp.effort if self.actuator_sp is not None else None
        flying = self._flying and self.virtual_cmd is not None
        self.reliability_report = self.reliability.step(
            now_us, effort, self.commander.armed, self.virtual_cmd.v if flying else None,
            self.effectiveness)
        np.copyto(self.weights, self.reliability.weights)

    def _run_reliability_opt(self, now_us: int) -> None:
        """CA_REL_MODE 2: re-plan the loads that maximise R_g at the horizon (low rate)."""
        self.reliability.optimise(now_us, self.effectiveness,
                                  1.0 / self._task_rate_hz("reliability_opt"))

    def _run_output(self, now_us: int) -> None:
        c = self.commander
        self.command = self.output.step(now_us, self.actuator_sp, self.battery_voltage_v, c.armed,
                                        c.spooling_up(now_us), c.arm_time_us)

    def sensor_health(self) -> dict[str, bool]:
        """Health of each sensor as the stack sees it (SYS_STATUS bits): samples arriving,
        finite, and accepted by the estimator's gates."""
        now = self.frame.timestamp_us if self.frame is not None else 0
        health = self.estimator.health()
        f = self.frame
        imu_ok = f is not None and bool(np.all(np.isfinite(f.imu.gyro_frd_rad_s))
                                        and np.all(np.isfinite(f.imu.accel_frd_m_s2)))

        def fresh(sample, max_age_s: float) -> bool:
            return sample is not None and now - sample.timestamp_us <= max_age_s * 1e6

        gps = self.last_gps
        mag_ratio = health.mag_test_ratio
        baro_ratio = health.baro_test_ratio
        cells = self.airframe.battery.cells
        return {
            "gyro": imu_ok,
            "accel": imu_ok,
            "mag": fresh(self.last_mag, 1.0) and not (mag_ratio > 1.0),
            "baro": fresh(self.last_baro, 1.0) and not (baro_ratio > 1.0),
            "gps": fresh(gps, 1.0) and gps.fix_type >= 3,
            "battery": self.last_battery is not None
            and self.last_battery.voltage_v > cells * self.airframe.battery.cell_v_empty * 0.95,
            "motors": True,
        }

    def load_fraction(self) -> float:
        """Share of the tick budget the stack used last tick (wall clock; SYS_STATUS.load)."""
        used_ns = sum(t.last_ns for t in self.tasks)
        return min(1.0, used_ns / (self.tick_us * 1000.0))

    def throttle_fraction(self) -> float:
        """Collective thrust demand / largest thrust (VFR_HUD.throttle)."""
        if self.virtual_cmd is None or not self.commander.armed:
            return 0.0
        _, u_max = self.output.thrust_bounds(self.battery_voltage_v)
        total = float(np.sum(u_max))
        return float(min(1.0, max(0.0, self.virtual_cmd.v[3] / total))) if total > 0 else 0.0

    def _task_rate_hz(self, name: str) -> float:
        return next(t.rate_hz for t in self.tasks if t.name == name)

    # ------------------------------------------------------------------ reports
    def timings(self) -> list[TaskTiming]:
        return [t.timing() for t in self.tasks]

    def drain_events(self) -> list[str]:
        events, self.commander.events = self.commander.events, []
        return self.fdd.drain_events() + events
