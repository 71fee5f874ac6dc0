"""The vehicle as the ground link sees it: the topics the MAVLink endpoint reads and the
requests it makes, and nothing else.

:class:`VehicleView` is what the endpoint core (links, dispatch, parameter protocol, streams,
STATUSTEXT) needs from any vehicle; :class:`MultirotorView` and :class:`PlantView` add what
the multirotor's and the papers' plants' command and stream tables use. The adapters that
implement them over the SITL vehicles are in :mod:`ftcstack.mavlink.adapters`; the endpoint
never touches a vehicle any other way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ftcstack.params import ParamStore
from ftcstack.topics import (
    ActuatorCommand,
    AttitudeSetpoint,
    BaroSample,
    BatteryHealth,
    BatteryReading,
    EscTelemetry,
    FaultReport,
    GpsSample,
    LandedState,
    MagSample,
    NavState,
    ReliabilityReport,
    SensorFrame,
    StateEstimate,
    TrajectorySetpoint,
    VehicleStatus,
)


@dataclass(frozen=True, slots=True)
class FlightState:
    """The commander's state now (a request's effect shows in the next message built)."""

    armed: bool
    nav_state: NavState
    landed_state: LandedState
    failsafe: str                  # "" = none
    fence_breached: bool
    datalink_lost: bool
    mission_count: int             # items in the commander's mission
    mission_seq: int               # current item (-1 = none)
    mission_finished: bool


@dataclass(frozen=True, slots=True)
class OrbitState:
    """The orbit being flown, as it was requested (MAV_CMD_DO_ORBIT re-uses what is unset)."""

    centre_ne: np.ndarray          # (2,) m, local NED
    radius_m: float
    speed_m_s: float               # signed: > 0 clockwise


@dataclass(frozen=True, slots=True)
class BatteryPack:
    """The nominal pack (BATTERY_INFO): what the battery monitor's model uses."""

    cells: int
    capacity_ah: float
    cell_v_empty: float
    cell_v_full: float
    c_rating: float
    cycles: int


class VehicleView(Protocol):
    """What the endpoint core reads and asks of any vehicle."""

    @property
    def mav_type(self) -> int: ...            # MAV_TYPE of the HEARTBEAT
    @property
    def tick_hz(self) -> float: ...           # control rate: the fastest a stream can go
    @property
    def params(self) -> ParamStore: ...       # the parameter protocol's store

    def drain_events(self) -> list[str]: ...  # events since the last call (STATUSTEXT)
    def log_event(self, t_s: float, text: str) -> None: ...   # into the vehicle's flight log
    def home_global(self) -> tuple[float, float, float] | None: ...  # lat, lon deg, alt AMSL m
    def home_alt_amsl(self) -> float: ...


class MultirotorView(VehicleView, Protocol):
    """The multirotor stack (:class:`ftcstack.autopilot.MultirotorAutopilot` in a SITL vehicle)."""

    # ---- topics
    @property
    def boot_number(self) -> int: ...         # +1 at every stack reboot
    @property
    def tick_us(self) -> int: ...
    @property
    def n_actuators(self) -> int: ...
    @property
    def hover_thrust_n(self) -> float: ...
    @property
    def esc_current_limit_a(self) -> float: ...

    def status(self) -> VehicleStatus: ...    # the commander's output of the last tick
    def flight_state(self) -> FlightState: ...
    def estimate(self) -> StateEstimate | None: ...
    def home_ned_m(self) -> np.ndarray: ...
    def trajectory_setpoint(self) -> TrajectorySetpoint | None: ...
    def actuator_command(self) -> ActuatorCommand: ...
    def fault_report(self) -> FaultReport | None: ...
    def reliability_report(self) -> ReliabilityReport | None: ...
    def battery_health(self) -> BatteryHealth | None: ...
    def battery_pack(self) -> BatteryPack: ...
    def sensor_health(self) -> dict[str, bool]: ...
    def sensor_frame(self) -> SensorFrame | None: ...
    def last_gps(self) -> GpsSample | None: ...
    def last_mag(self) -> MagSample | None: ...
    def last_baro(self) -> BaroSample | None: ...
    def last_battery(self) -> BatteryReading | None: ...
    def last_esc(self) -> EscTelemetry | None: ...      # the latest ESC report received
    def load_fraction(self) -> float: ...
    def throttle_fraction(self) -> float: ...
    def orbit_state(self) -> OrbitState | None: ...
    def in_fleet(self) -> bool: ...

    # ---- geodesy of the estimator's local frame
    def has_origin(self) -> bool: ...
    def origin_alt_amsl_m(self) -> float: ...
    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray: ...
    def ned_to_geodetic(self, ned_m: np.ndarray) -> tuple[float, float, float]: ...

    # ---- requests; each returns (accepted, why not) where the commander says
    def arm(self, force: bool) -> tuple[bool, str]: ...
    def disarm(self, force: bool) -> tuple[bool, str]: ...
    def kill(self) -> tuple[bool, str]: ...
    def takeoff(self, altitude_m: float) -> tuple[bool, str]: ...
    def land(self) -> tuple[bool, str]: ...
    def return_to_launch(self) -> tuple[bool, str]: ...
    def hold(self) -> tuple[bool, str]: ...
    def set_mode(self, state: NavState) -> tuple[bool, str]: ...
    def goto(self, pos_ned_m: np.ndarray, yaw_rad: float, speed_m_s: float) -> tuple[bool, str]: ...
    def orbit(self, centre_ned_m: np.ndarray, radius_m: float, speed_m_s: float) -> tuple[bool, str]: ...
    def set_home(self, pos_ned_m: np.ndarray) -> None: ...
    def set_cruise_speed(self, speed_m_s: float) -> None: ...   # NaN = back to MPC_XY_CRUISE
    def set_mission(self, items: list) -> None: ...              # commander MissionItems
    def start_mission(self, first: int) -> tuple[bool, str]: ...
    def set_current_mission_item(self, seq: int) -> tuple[bool, str]: ...
    def take_reached(self) -> list[int]: ...                     # items reached since last call
    def set_fence_check(self, check: Callable[[np.ndarray], bool]) -> None: ...
    def offboard_trajectory(self, now_us: int, sp: TrajectorySetpoint) -> None: ...
    def offboard_attitude(self, now_us: int, sp: AttitudeSetpoint) -> None: ...
    def manual_control(self, now_us: int, x: float, y: float, z: float, r: float) -> None: ...
    def set_datalink_lost(self, lost: bool) -> None: ...
    def inject_failure(self, unit: int, failure_type: int, instance: int, value: float,
                       extra: tuple[float, float, float]) -> tuple[int, str]: ...
    def set_fleet_goal(self, flags: int, vel_ned_m_s: tuple[float, float, float], lat_deg: float,
                       lon_deg: float, alt_amsl_m: float) -> None: ...   # ValueError: refused


class PlantView(VehicleView, Protocol):
    """One of the papers' plants with its stack (:class:`ftcstack.harness.plant_sitl.PlantSitlVehicle`)."""

    @property
    def name(self) -> str: ...

    def armed(self) -> bool: ...               # the closed loop runs
    def set_armed(self, armed: bool) -> None: ...
    def attitude(self) -> tuple[float, float, float]: ...   # roll, pitch, yaw (rad) of the plant
    def stack_status(self) -> dict[str, float]: ...          # the stack's numbers
    def set_reference(self, roll: float, pitch: float, yaw: float) -> str: ...   # "" or why not
    def inject_failure(self, unit: int, failure_type: int, instance: int,
                       value: float) -> tuple[int, str]: ...
