"""The view adapters: :class:`~ftcstack.mavlink.vehicle_view.MultirotorView` over a
:class:`ftcstack.harness.sitl.SitlVehicle` and :class:`~ftcstack.mavlink.vehicle_view.PlantView`
over a :class:`ftcstack.harness.plant_sitl.PlantSitlVehicle`.

The only place the ground link touches a vehicle. What is read (all public attributes):

* SitlVehicle: ``autopilot`` (re-read at each call: a reboot swaps it), ``log.event``,
  ``inject_failure``;
* MultirotorAutopilot: ``params``, ``airframe`` (``mav_type``, ``battery``,
  ``motor.esc_current_limit_a``), ``tick_hz``, ``tick_us``, ``n_actuators``,
  ``hover_thrust_n``, ``status``, ``estimate``, ``trajectory_sp``, ``command``,
  ``fault_report``, ``reliability_report``, ``battery_health``, ``battery_monitor.model``
  (the pack the monitor uses), ``frame``, ``last_gps``, ``last_mag``, ``last_baro``,
  ``last_battery``, ``frame.esc``, ``fleet``, ``sensor_health()``, ``load_fraction()``,
  ``throttle_fraction()``, ``drain_events()``;
* its estimator: ``origin_set``, ``origin_alt_amsl_m``, ``geodetic_to_ned``, ``ned_to_geodetic``;
* its commander: the state fields ``armed``, ``nav_state``, ``landed_state``, ``failsafe``,
  ``fence_breached``, ``datalink_lost``, ``mission``, ``mission_seq``, ``mission_finished``,
  ``home_ned_m``, ``reached``; the settable hooks ``home_ned_m``, ``cruise_speed_m_s``,
  ``fence_check``; and the requests ``arm``, ``disarm``, ``kill``, ``takeoff``, ``land``,
  ``return_to_launch``, ``hold``, ``set_mode``, ``goto``, ``orbit``, ``set_mission``,
  ``start_mission``, ``set_current_mission_item``, ``offboard_setpoint``,
  ``manual_control``, ``set_datalink``;
* the fleet member: ``goal_from_geodetic``, ``set_goal`` (the goal range-checked by
  :func:`ftcstack.fleet.encoding.encode_goal` first, as on the wire);
* PlantSitlVehicle: ``spec`` (``name``, ``mav_type``), ``params``, ``tick_hz``, ``armed``,
  ``events``, ``status``, ``log.event``, ``drain_events()``, ``attitude()``,
  ``set_reference()``, ``inject_failure()``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ftcstack.fleet.encoding import encode_goal
from ftcstack.mavlink.vehicle_view import BatteryPack, FlightState, OrbitState
from ftcstack.params import ParamStore
from ftcstack.topics import (ActuatorCommand, AttitudeSetpoint, BaroSample, BatteryHealth,
                             BatteryReading, EscTelemetry, FaultReport, GpsSample, MagSample, NavState,
                             ReliabilityReport, SensorFrame, StateEstimate, TrajectorySetpoint,
                             VehicleStatus)

#: the papers' rigs' place: PX4 SITL's default home (lat deg, lon deg, alt AMSL m)
PLANT_HOME = (47.397742, 8.545594, 488.0)


class SitlMultirotorAdapter:
    """:class:`~ftcstack.mavlink.vehicle_view.MultirotorView` of a SITL multirotor."""

    def __init__(self, vehicle: Any) -> None:
        self._vehicle = vehicle
        self._ap_seen = vehicle.autopilot
        self._boots = 0
        self._orbit: tuple[Any, OrbitState] | None = None   # (commander, orbit it accepted)
        self._esc_last: EscTelemetry | None = None

    @property
    def _ap(self) -> Any:
        return self._vehicle.autopilot

    # ---------------------------------------------------------------- VehicleView
    @property
    def mav_type(self) -> int:
        return int(self._ap.airframe.mav_type)

    @property
    def tick_hz(self) -> float:
        return float(self._ap.tick_hz)

    @property
    def params(self) -> ParamStore:
        return self._ap.params

    def drain_events(self) -> list[str]:
        return self._ap.drain_events()

    def log_event(self, t_s: float, text: str) -> None:
        self._vehicle.log.event(t_s, text)

    def home_global(self) -> tuple[float, float, float] | None:
        ekf = self._ap.estimator
        if not ekf.origin_set:
            return None
        return ekf.ned_to_geodetic(self._ap.commander.home_ned_m)

    def home_alt_amsl(self) -> float:
        return float(self._ap.estimator.origin_alt_amsl_m) - float(self._ap.commander.home_ned_m[2])

    # ---------------------------------------------------------------- topics
    @property
    def boot_number(self) -> int:
        ap = self._ap
        if ap is not self._ap_seen:
            self._ap_seen = ap
            self._boots += 1
        return self._boots

    @property
    def tick_us(self) -> int:
        return int(self._ap.tick_us)

    @property
    def n_actuators(self) -> int:
        return int(self._ap.n_actuators)

    @property
    def hover_thrust_n(self) -> float:
        return float(self._ap.hover_thrust_n)

    @property
    def esc_current_limit_a(self) -> float:
        return float(self._ap.airframe.motor.esc_current_limit_a)

    def status(self) -> VehicleStatus:
        return self._ap.status

    def flight_state(self) -> FlightState:
        c = self._ap.commander
        return FlightState(c.armed, c.nav_state, c.landed_state, c.failsafe, c.fence_breached,
                           c.datalink_lost, len(c.mission), c.mission_seq, c.mission_finished)

    def estimate(self) -> StateEstimate | None:
        return self._ap.estimate

    def home_ned_m(self) -> np.ndarray:
        return self._ap.commander.home_ned_m

    def trajectory_setpoint(self) -> TrajectorySetpoint | None:
        return self._ap.trajectory_sp

    def actuator_command(self) -> ActuatorCommand:
        return self._ap.command

    def fault_report(self) -> FaultReport | None:
        return self._ap.fault_report

    def reliability_report(self) -> ReliabilityReport | None:
        return self._ap.reliability_report

    def battery_health(self) -> BatteryHealth | None:
        return self._ap.battery_health

    def battery_pack(self) -> BatteryPack:
        b = self._ap.airframe.battery
        m = self._ap.battery_monitor.model
        return BatteryPack(int(b.cells), float(m.capacity_ah), float(m.cell_v_empty),
                           float(m.cell_v_full), float(b.c_rating), int(b.cycles))

    def sensor_health(self) -> dict[str, bool]:
        return self._ap.sensor_health()

    def sensor_frame(self) -> SensorFrame | None:
        return self._ap.frame

    def last_gps(self) -> GpsSample | None:
        return self._ap.last_gps

    def last_mag(self) -> MagSample | None:
        return self._ap.last_mag

    def last_baro(self) -> BaroSample | None:
        return self._ap.last_baro

    def last_battery(self) -> BatteryReading | None:
        return self._ap.last_battery

    def last_esc(self) -> EscTelemetry | None:
        f = self._ap.frame
        esc = f.esc if f is not None else None
        if esc is not None:             # the frame holds a report only in ticks with a new one
            self._esc_last = esc
        return self._esc_last

    def load_fraction(self) -> float:
        return float(self._ap.load_fraction())

    def throttle_fraction(self) -> float:
        return float(self._ap.throttle_fraction())

    def orbit_state(self) -> OrbitState | None:
        c = self._ap.commander
        if self._orbit is None or self._orbit[0] is not c or c.nav_state != NavState.ORBIT:
            return None
        return self._orbit[1]

    def in_fleet(self) -> bool:
        return self._ap.fleet is not None

    # ---------------------------------------------------------------- geodesy
    def has_origin(self) -> bool:
        return bool(self._ap.estimator.origin_set)

    def origin_alt_amsl_m(self) -> float:
        return self._ap.estimator.origin_alt_amsl_m

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        return self._ap.estimator.geodetic_to_ned(lat_deg, lon_deg, alt_amsl_m)

    def ned_to_geodetic(self, ned_m: np.ndarray) -> tuple[float, float, float]:
        return self._ap.estimator.ned_to_geodetic(ned_m)

    # ---------------------------------------------------------------- requests
    def arm(self, force: bool) -> tuple[bool, str]:
        return self._ap.commander.arm(force=force)

    def disarm(self, force: bool) -> tuple[bool, str]:
        return self._ap.commander.disarm(force=force)

    def kill(self) -> tuple[bool, str]:
        return self._ap.commander.kill()

    def takeoff(self, altitude_m: float) -> tuple[bool, str]:
        return self._ap.commander.takeoff(altitude_m)

    def land(self) -> tuple[bool, str]:
        return self._ap.commander.land()

    def return_to_launch(self) -> tuple[bool, str]:
        return self._ap.commander.return_to_launch()

    def hold(self) -> tuple[bool, str]:
        return self._ap.commander.hold()

    def set_mode(self, state: NavState) -> tuple[bool, str]:
        return self._ap.commander.set_mode(state)

    def goto(self, pos_ned_m: np.ndarray, yaw_rad: float, speed_m_s: float) -> tuple[bool, str]:
        return self._ap.commander.goto(pos_ned_m, yaw_rad, speed_m_s)

    def orbit(self, centre_ned_m: np.ndarray, radius_m: float, speed_m_s: float) -> tuple[bool, str]:
        c = self._ap.commander
        ok, why = c.orbit(centre_ned_m, radius_m, speed_m_s)
        if ok:
            centre = np.asarray(centre_ned_m, float)[:2].copy()
            self._orbit = (c, OrbitState(centre, float(radius_m), float(speed_m_s)))
        return ok, why

    def set_home(self, pos_ned_m: np.ndarray) -> None:
        self._ap.commander.home_ned_m = pos_ned_m

    def set_cruise_speed(self, speed_m_s: float) -> None:
        self._ap.commander.cruise_speed_m_s = speed_m_s

    def set_mission(self, items: list) -> None:
        self._ap.commander.set_mission(items)

    def start_mission(self, first: int) -> tuple[bool, str]:
        return self._ap.commander.start_mission(first)

    def set_current_mission_item(self, seq: int) -> tuple[bool, str]:
        return self._ap.commander.set_current_mission_item(seq)

    def take_reached(self) -> list[int]:
        reached = self._ap.commander.reached
        out = list(reached)
        reached.clear()
        return out

    def set_fence_check(self, check: Callable[[np.ndarray], bool]) -> None:
        self._ap.commander.fence_check = check

    def offboard_trajectory(self, now_us: int, sp: TrajectorySetpoint) -> None:
        self._ap.commander.offboard_setpoint(now_us, trajectory=sp)

    def offboard_attitude(self, now_us: int, sp: AttitudeSetpoint) -> None:
        self._ap.commander.offboard_setpoint(now_us, attitude=sp)

    def manual_control(self, now_us: int, x: float, y: float, z: float, r: float) -> None:
        self._ap.commander.manual_control(now_us, x, y, z, r)

    def set_datalink_lost(self, lost: bool) -> None:
        self._ap.commander.set_datalink(lost)

    def inject_failure(self, unit: int, failure_type: int, instance: int, value: float,
                       extra: tuple[float, float, float]) -> tuple[int, str]:
        return self._vehicle.inject_failure(unit, failure_type, instance, value, extra)

    def set_fleet_goal(self, flags: int, vel_ned_m_s: tuple[float, float, float], lat_deg: float,
                       lon_deg: float, alt_amsl_m: float) -> None:
        member = self._ap.fleet
        if member is None:
            raise ValueError("this vehicle is not in a fleet (launch --fleet)")
        goal = member.goal_from_geodetic(flags, vel_ned_m_s, lat_deg, lon_deg, alt_amsl_m)
        encode_goal(goal)                       # the same range checks as on the wire
        member.set_goal(goal)


class PlantRigAdapter:
    """:class:`~ftcstack.mavlink.vehicle_view.PlantView` of one of the papers' plants."""

    def __init__(self, vehicle: Any) -> None:
        self._vehicle = vehicle

    @property
    def mav_type(self) -> int:
        return int(self._vehicle.spec.mav_type)

    @property
    def tick_hz(self) -> float:
        return float(self._vehicle.tick_hz)

    @property
    def params(self) -> ParamStore:
        return self._vehicle.params

    @property
    def name(self) -> str:
        return str(self._vehicle.spec.name)

    def drain_events(self) -> list[str]:
        return self._vehicle.drain_events()

    def log_event(self, t_s: float, text: str) -> None:
        self._vehicle.log.event(t_s, text)

    def home_global(self) -> tuple[float, float, float] | None:
        return PLANT_HOME

    def home_alt_amsl(self) -> float:
        return PLANT_HOME[2]

    def armed(self) -> bool:
        return bool(self._vehicle.armed)

    def set_armed(self, armed: bool) -> None:
        v = self._vehicle
        if armed != v.armed:
            v.armed = armed
            v.events.append("Armed: closed loop on" if armed else "Disarmed: closed loop off")

    def attitude(self) -> tuple[float, float, float]:
        return self._vehicle.attitude()

    def stack_status(self) -> dict[str, float]:
        return self._vehicle.status

    def set_reference(self, roll: float, pitch: float, yaw: float) -> str:
        return self._vehicle.set_reference(roll, pitch, yaw)

    def inject_failure(self, unit: int, failure_type: int, instance: int,
                       value: float) -> tuple[int, str]:
        return self._vehicle.inject_failure(unit, failure_type, instance, value)
