"""One vehicle's loop: reads a SensorFrame, runs the stages in a fixed order, returns the
ActuatorCommand. The task table below is the one place that shows the order and the rates.

Per tick (the IMU rate, e.g. 250 Hz)::

    frame --> estimator ------------------------------> StateEstimate
              fdd         (last tick's commands)         -> FaultReport
              battery     (new power-module reading)     -> BatteryHealth -> commander failsafes
              commander   (every 'commander' period) -> TrajectorySetpoint | None
              position    (every 'position' period)  -> AttitudeSetpoint
              attitude                               -> RateSetpoint
              rate                                   -> VirtualCommand [Mx, My, Mz, T]
              allocation  (bounds from the battery)  -> ActuatorSetpoint (rotor thrust, N)
              reliability (50 Hz; loads)             -> ReliabilityReport, mixer weights
              reliability_opt (0.2 Hz, CA_REL_MODE 2) -> planned loads -> weights
              output      (thrust -> ESC duty)       -> ActuatorCommand

Each task is timed with ``perf_counter_ns`` (wall time, for the bench; it never changes the
flight) and overruns of its budget are counted. The loop never reads a clock: ``now_us`` is
passed in by the caller (lockstep or real-time pacing lives in :mod:`ftcstack.clock`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ftcstack.allocation import ControlAllocator, MultirotorMotorOutput
from ftcstack.allocation.attainable import AttainableSetAnalyzer, AttainableSetMonitor
from ftcstack.commander import Commander
from ftcstack.config import AirframeConfig
from ftcstack.control import AttitudeController, PositionController, RateController
from ftcstack.estimation import AttitudePositionEkf
from ftcstack.fdd.stage import FaultDetection
from ftcstack.health.battery import BatteryMonitor
from ftcstack.health.reliability import ReliabilityMonitor
from ftcstack.params import ParamRouter, ParamStore
from ftcstack.topics import (ActuatorCommand, ActuatorSetpoint, AllocatorStatus, AttainableSet,
                             AttitudeSetpoint, BatteryHealth,
                             FaultReport, LandedState, NavState, RateSetpoint,
                             ReliabilityReport, SensorFrame,
                             StateEstimate, TaskTiming,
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

    #: ground contact: thrust ramps from hover to LAND_MIN_THRUST_FRAC * hover in LAND_RAMP_S
    LAND_RAMP_S = 1.0
    LAND_MIN_THRUST_FRAC = 0.1

    def __init__(self, airframe: AirframeConfig, params: ParamStore | None = None,
                 keep_samples: bool = False) -> None:
        self.airframe = airframe
        self.params = params if params is not None else ParamStore()
        self.tick_hz = airframe.sensors.imu.rate_hz
        self.tick_us = int(round(1e6 / self.tick_hz))
        self.n_actuators = len(airframe.rotors)
        self.estimator = AttitudePositionEkf.from_config(
            airframe, mag_declination_deg=self.params["EKF2_MAG_DECL"])
        self.position = PositionController.from_config(airframe)
        self.attitude = AttitudeController.from_config(airframe)
        self.rate = RateController.from_config(airframe)
        self.allocator = ControlAllocator.from_airframe(airframe)
        self.motor_output = MultirotorMotorOutput.from_airframe(airframe)
        self.hover_thrust_n = airframe.mass_kg * 9.80665
        self.commander = Commander(self.params, self.hover_thrust_n)
        #: the one parameter path: a changed parameter reconfigures the stages that read it
        self.param_router = ParamRouter(self.params)
        for role, stage in self.commander.param_stages().items():
            self.param_router.register(role, stage)
        #: per-actuator effectiveness and reliability weights fed to the mixer: the FDD stage
        #: writes its accepted effectiveness estimates here each tick, the reliability stage
        #: its weights
        self.effectiveness = np.ones(self.n_actuators)
        self.weights = np.ones(self.n_actuators)
        self.fdd = FaultDetection.from_airframe(airframe, self.params, self.allocator)
        self.fault_report: FaultReport | None = None
        #: the post-fault attainable set (small LPs, recomputed only when the effectiveness in
        #: use changes): yaw given up, thrust/tilt limits, the commander's reaction
        p = self.params
        self.attainable = AttainableSetMonitor(
            AttainableSetAnalyzer.from_airframe(airframe, margin_min_frac=p["CA_MARGIN_MIN"],
                                                rp_tol_frac=p["CA_RP_TOL"], tw_min=p["CA_TW_MIN"]),
            de_threshold=p["CA_ATT_DE"])
        self.attainable_set: AttainableSet = self.attainable.current
        self._thrust_max_nominal_n = self.position.thrust_max_n
        self._tilt_max_nominal_rad = self.position.max_tilt_rad
        self.keep_samples = keep_samples

        self.frame: SensorFrame | None = None
        self.estimate: StateEstimate | None = None
        self.trajectory_sp: TrajectorySetpoint | None = None
        self.attitude_sp: AttitudeSetpoint | None = None
        self.rate_sp: RateSetpoint | None = None
        self.virtual_cmd: VirtualCommand | None = None
        self.actuator_sp: ActuatorSetpoint | None = None
        self.allocator_status: AllocatorStatus | None = None
        self.command = ActuatorCommand(0, np.full(self.n_actuators, np.nan))
        self.status: VehicleStatus = self.commander.status(0)
        self.battery_voltage_v = airframe.battery.cells * 3.7
        self._flying = False
        self._tick = 0
        self.last_gps = None
        self.last_mag = None
        self.last_baro = None
        self.last_battery = None
        #: battery health monitor (REFERENCE §003 PHM, ftcstack.health.battery): EKF on each new
        #: power-module reading, its BatteryHealth to the commander's failsafes
        self.battery_monitor = BatteryMonitor.from_airframe(airframe, self.params)
        self.param_router.register("battery", self.battery_monitor)
        self.battery_health: BatteryHealth | None = None
        #: the fleet member (ftcstack.fleet.member), when the vehicle is in a fleet
        self.fleet = None
        self.fleet_guidance = None
        self._fleet_engage_seen = 0
        self._fleet_engage_until_us = -1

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
        self.tasks: list[Task] = []
        for name, rate, budget in self.TASK_TABLE:
            rate_hz = self.tick_hz if rate is None else float(rate)
            divider = max(1, int(round(self.tick_hz / rate_hz)))
            self.tasks.append(Task(name, self.tick_hz / divider, budget, runners[name], divider))
        #: actuator reliability and the mixer weights (REFERENCE §003, ftcstack.health.reliability)
        self.reliability = ReliabilityMonitor.from_airframe(
            airframe, self.params, self.allocator.b_nominal, self.motor_output,
            self._task_rate_hz("reliability"))
        self.param_router.register("reliability", self.reliability)
        self.reliability_report: ReliabilityReport | None = None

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
        """FDD on what the stack knows: this frame, the estimate, and last tick's commands."""
        assert self.frame is not None
        in_air = self._flying and not self.commander.ground_contact
        report = self.fdd.step(now_us, self.frame, self.estimate, self.estimator,
                               self.actuator_sp, self.command, self.virtual_cmd,
                               self.allocator_status, in_air)
        self.fault_report = report
        self.commander.set_position_lost(now_us, self.fdd.sensors.gps_lost)
        e_new = report.effectiveness_accepted
        changed = bool((e_new != self.effectiveness).any())
        dm = None
        if changed and self.actuator_sp is not None and self._flying:
            # bumpless re-allocation: the torque the rate integrators made up for comes back
            dm = self.allocator.b_nominal[:3] @ ((self.effectiveness - e_new) * self.actuator_sp.effort)
        np.copyto(self.effectiveness, e_new)
        if changed or self._tick % 250 == 0:     # and once a second for the battery's sag
            self._update_attainable(now_us)
        if dm is not None:
            # CA_SHIFT_BND 1: bounded by the pre-fault trim when yaw is given up (the mixer
            # cannot make all of the deficit up: a quad's one-sided axis; the full shift wound
            # the integrators into their limits against it), the full shift with full control
            # (X8: half the attitude transient; bounded: 1.7x the full one's)
            # CA_SHIFT_K: share of it given back (X8 motor 1 off, seeds 1-2: 0.5 -> 3.1 deg
            # per-axis peak, 1.0 -> 3.8-4.1, 0.3 -> 4.6: the P term makes up part of it, the
            # spinning-down rotor still gives some thrust)
            mode = int(self.params["CA_SHIFT_BND"])
            bounded = mode == 2 or (mode == 1 and self.attainable_set.mode != "full")
            self.rate.shift_integral(dm * self.params["CA_SHIFT_K"], bounded=bounded)
        self._apply_dftc(now_us, report)

    def _run_battery(self, now_us: int) -> None:
        """Battery monitor on this tick's reading (None = no new sample: the monitor returns its
        last health at once); a new BatteryHealth goes to the commander's battery failsafes."""
        assert self.frame is not None
        in_air = self._flying and not self.commander.ground_contact
        health = self.battery_monitor.step(now_us, self.frame.battery, self.commander.armed, in_air)
        if health is not self.battery_health:
            self.battery_health = health
            self.commander.battery_check(now_us, health)

    def _apply_dftc(self, now_us: int, report: FaultReport) -> None:
        """DFTC (REFERENCE §000): K_eff into the attitude and horizontal guidance gains
        (MC_DFTC_EN), the direction policy into the mixer (CA_DIR_POLICY), T_min to the
        commander's abort check (MC_DFTC_*). In relaxed hover (a quad with a motor lost) the
        roll/pitch authority about the dead rotor's axis is one-sided by construction, so the
        saturation monitor reads the spinning equilibrium itself as a demand short of authority:
        no cutback there (it slowed the tilt and position loops 5x: 10-16 m drift, against
        1.2-1.5 m without)."""
        p = self.params
        k = report.cutback_gain if p["MC_DFTC_EN"] else 1.0
        if self.attainable_set.mode == "relaxed_hover":
            k = 1.0
        self.attitude.cutback = k
        self.position.cutback = k
        al = self.allocator
        al.direction_policy = int(p["CA_DIR_POLICY"])
        al.direction_axes = (0, 1, 2) if p["FD_SAT_AXES"] else (0, 1)
        al.direction_weights = self.fdd.saturation.direction_weights
        self.commander.dftc_check(now_us, report.min_time_s)

    def _update_attainable(self, now_us: int) -> None:
        """Re-run the attainable-set LPs when the effectiveness changed; tell the controllers
        (yaw free, thrust and tilt limits). The commander reads ``attainable_set``."""
        u_min, u_max = self.motor_output.thrust_bounds(self.battery_voltage_v)
        att = self.attainable.update(now_us, self.effectiveness, u_min, u_max)
        if not self.attainable.changed:
            return
        self.attainable_set = att
        yaw_free = not att.yaw_control
        self.attitude.yaw_free = yaw_free
        self.rate.set_yaw_free(yaw_free, bool(self.params["CA_SPIN_COMP"]))
        # relaxed hover: the rotors left opposite the dead ones make the only torque about the
        # dead rotors' axis, one-sided from idle; a bias (the torque of MC_RH_BIAS x the hover
        # share on the dead rotors' side, the other way) runs them off idle so the spinning
        # roll/pitch loop can modulate both ways; the spin's gyroscopic term balances it
        bias = np.zeros(2)
        if att.mode == "relaxed_hover":
            share = self.hover_thrust_n / self.n_actuators
            bias = -self.allocator.b_nominal[:2, att.dead].sum(axis=1) * share * self.params["MC_RH_BIAS"]
        self.rate.torque_bias_nm = (float(bias[0]), float(bias[1]))
        if att.mode == "full" and bool(np.all(att.effectiveness >= 1.0)):
            self.position.set_limits(self._thrust_max_nominal_n, self._tilt_max_nominal_rad)
        else:
            t_max = att.thrust_max_n if att.mode == "full" else att.thrust_max_yaw_free_n
            tilt = att.max_tilt_rad if att.max_tilt_rad > 0.0 else self._tilt_max_nominal_rad
            if att.mode == "relaxed_hover":
                tilt = min(tilt, float(np.radians(self.params["MC_RH_TILT"])))
            self.position.set_limits(min(self._thrust_max_nominal_n, t_max),
                                     min(self._tilt_max_nominal_rad, tilt))

    def attach_fleet(self, member) -> None:  # noqa: ANN001 - ftcstack.fleet.member.FleetMember
        """Join a fleet: the member publishes this vehicle's state and feeds FLEET mode."""
        self.fleet = member
        self.commander.fleet_available = member is not None

    #: a member not yet able to enter FLEET (still climbing out) when an engage goal arrives
    #: enters it when it can, within this window, s
    FLEET_ENGAGE_WINDOW_S = 15.0
    #: modes a fleet goal's engage flag switches a flying member out of (into FLEET)
    _ENGAGE_FROM = frozenset({NavState.AUTO_LOITER, NavState.AUTO_MISSION, NavState.POSCTL,
                              NavState.OFFBOARD, NavState.ORBIT})

    def _run_fleet(self, now_us: int) -> None:
        """Fleet task: own state out, the law on the others' states, guidance to the commander."""
        member = self.fleet
        if member is None:
            return
        rr, bh = self.reliability_report, self.battery_health
        g = member.step(now_us, self.estimate, self.status, self.fault_report, self.estimator,
                        r_g=rr.system_reliability if rr is not None else float("nan"),
                        rmt_s=bh.remaining_s if bh is not None else float("nan"),
                        eph_m=self.last_gps.eph_m if self.last_gps is not None else float("nan"))
        self.fleet_guidance = g
        if g is None:
            return
        self.commander.fleet_setpoint(g)
        if g.engage_seq != self._fleet_engage_seen:       # a new goal with the engage flag
            self._fleet_engage_seen = g.engage_seq
            self._fleet_engage_until_us = now_us + int(self.FLEET_ENGAGE_WINDOW_S * 1e6)
        if now_us <= self._fleet_engage_until_us:
            c = self.commander
            if c.nav_state == NavState.FLEET:
                self._fleet_engage_until_us = -1
            elif c.nav_state in self._ENGAGE_FROM and c.armed \
                    and c.landed_state == LandedState.IN_AIR:
                self._fleet_engage_until_us = -1
                ok, why = c.set_mode(NavState.FLEET)
                if not ok:
                    c.events.append(why)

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
            self.attitude_sp = self._ground_contact_setpoint(now_us)
            return
        if self.commander.attitude_override is not None:   # OFFBOARD attitude, STABILIZED
            self.attitude_sp = self.commander.attitude_override
            return
        self._relaxed_hover_guidance()
        self.attitude_sp = self.position.step(now_us, self.estimate, self.trajectory_sp,
                                              self.allocator_status)

    def _relaxed_hover_guidance(self) -> None:
        """Relaxed hover (REFERENCE §003, the body spinning at ~20 rad/s): the averaged tilt
        follows the thrust-vector command slowly and not in its direction (the one-sided
        roll/pitch authority, the spin), so the horizontal guidance gains are scaled by
        MC_RH_KXY; at full gain the velocity error whirled at 1-2 m/s with a 26 deg tilt demand
        (a lead of the command by +-atan(r T) measured worse either way)."""
        self.position.xy_gain = (float(self.params["MC_RH_KXY"])
                                 if self.attainable_set.mode == "relaxed_hover" else 1.0)

    def _ground_contact_setpoint(self, now_us: int) -> AttitudeSetpoint:
        """Land detector stage 1 (ground contact): level at the current yaw, collective thrust
        ramped down to the minimum over LAND_RAMP_S (PX4 does the same once 'maybe landed')."""
        est = self.estimate
        assert est is not None
        prev = self.attitude_sp.thrust_n if self.attitude_sp is not None else self.hover_thrust_n
        dt = 1.0 / self._task_rate_hz("position")
        thrust = max(self.LAND_MIN_THRUST_FRAC * self.hover_thrust_n,
                     prev - self.hover_thrust_n * dt / self.LAND_RAMP_S)
        half_yaw = 0.5 * float(est.euler_rad[2])
        q = np.array([np.cos(half_yaw), 0.0, 0.0, np.sin(half_yaw)])
        return AttitudeSetpoint(now_us, q, 0.0, thrust)

    def _run_attitude(self, now_us: int) -> None:
        if self.attitude_sp is None or self.estimate is None:
            self.rate_sp = None
            self.fdd.saturation.set_tracking(None, None)
            return
        self.rate_sp = self.attitude.step(now_us, self.estimate, self.attitude_sp)
        self.fdd.saturation.set_tracking(self.attitude.error_frd_rad, self.estimate.rate_frd_rad_s)

    def _run_rate(self, now_us: int) -> None:
        if self.rate_sp is None or self.estimate is None:
            self.virtual_cmd = None
            return
        self.virtual_cmd = self.rate.step(now_us, self.estimate, self.rate_sp, self.allocator_status)

    def _run_allocation(self, now_us: int) -> None:
        if self.virtual_cmd is None:
            self.actuator_sp = None
            return
        u_min, u_max = self.motor_output.thrust_bounds(self.battery_voltage_v)
        self.actuator_sp, self.allocator_status = self.allocator.step(
            now_us, self.virtual_cmd.v, u_min, u_max, self.effectiveness, self.weights)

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
        if not self.commander.armed:
            duty = np.full(self.n_actuators, np.nan)
        elif self.actuator_sp is None:
            idle = self.airframe.motor.duty_idle
            if self.commander.spooling_up(now_us):   # ramp from stopped to idle
                spool = self.params["COM_SPOOLUP_TIME"]
                idle *= min(1.0, (now_us - self.commander.arm_time_us) * 1e-6 / spool) if spool > 0 else 1.0
            duty = np.full(self.n_actuators, idle)
        else:
            duty = self.motor_output.duty(self.actuator_sp.effort, self.battery_voltage_v)
        self.command = ActuatorCommand(now_us, duty)

    def sensor_health(self) -> dict[str, bool]:
        """Health of each sensor as the stack sees it (SYS_STATUS bits): samples arriving,
        finite, and accepted by the estimator's gates."""
        now = self.frame.timestamp_us if self.frame is not None else 0
        ekf = self.estimator
        f = self.frame
        imu_ok = f is not None and bool(np.all(np.isfinite(f.imu.gyro_frd_rad_s))
                                        and np.all(np.isfinite(f.imu.accel_frd_m_s2)))

        def fresh(sample, max_age_s: float) -> bool:
            return sample is not None and now - sample.timestamp_us <= max_age_s * 1e6

        gps = self.last_gps
        mag_ratio = getattr(ekf, "mag_test_ratio", 0.0)
        baro_ratio = getattr(ekf, "baro_test_ratio", 0.0)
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
        _, u_max = self.motor_output.thrust_bounds(self.battery_voltage_v)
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
