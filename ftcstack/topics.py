"""Topics: the messages passed between stages, and the contract between world and stack.

Every topic is a frozen, slotted dataclass (like PX4's uORB messages) with ``timestamp_us``, the
vehicle's own clock (simulated microseconds since boot) at which it was produced. Units are SI
and written into the field names; frames are stated in the names:

* ``ned``: local North-East-Down world frame, origin at the home position.
* ``frd``: body Forward-Right-Down frame.
* quaternions are Hamilton ``[w, x, y, z]`` rotating a vector from FRD body to NED
  (``v_ned = q * v_frd * q^-1``), as in PX4.

Arrays are numpy float64 arrays; a topic never shares an array with a stage's internal state
(stages copy or build new arrays), so a published topic does not change later.

``vehicles/`` imports this module and nothing else of the stack.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import math

import numpy as np

# --------------------------------------------------------------------------- declarations


class ActuatorKind(IntEnum):
    """What an actuator is; decides the unit of its command."""

    ROTOR = 0      #: command = normalised ESC duty cycle in [0, 1]
    SURFACE = 1    #: command = deflection in rad
    THRUSTER = 2   #: command = normalised thrust in [-1, 1] (RCS jet, UUV thruster)


@dataclass(frozen=True, slots=True)
class ActuatorSpec:
    """One actuator as the plant declares it (numbered 1..N in the airframe YAML; index = N-1).

    ``command_min``/``command_max`` bound the command in the unit of ``kind``.
    """

    name: str
    kind: ActuatorKind
    command_min: float
    command_max: float


# --------------------------------------------------------------------------- world -> stack


@dataclass(frozen=True, slots=True)
class ImuSample:
    """IMU output averaged over the sample interval ``dt_s`` (like an IMU's anti-alias filter).

    ``accel_frd_m_s2`` is the specific force (gravity not included): a vehicle at rest, level,
    reads ``[0, 0, -g]``.
    """

    timestamp_us: int
    dt_s: float
    gyro_frd_rad_s: np.ndarray   # (3,)
    accel_frd_m_s2: np.ndarray   # (3,)


@dataclass(frozen=True, slots=True)
class BaroSample:
    """Barometer: static pressure and temperature."""

    timestamp_us: int
    pressure_pa: float
    temperature_degc: float


@dataclass(frozen=True, slots=True)
class GpsSample:
    """GNSS receiver fix (WGS-84). ``timestamp_us`` is when the fix reaches the autopilot;
    the fix describes the vehicle ``delay_s`` earlier (receiver latency)."""

    timestamp_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: np.ndarray      # (3,)
    eph_m: float                 # horizontal position accuracy (1 sigma)
    epv_m: float                 # vertical position accuracy (1 sigma)
    speed_accuracy_m_s: float
    fix_type: int                # 0 no fix, 2 2D, 3 3D (MAVLink GPS_FIX_TYPE)
    satellites_used: int
    delay_s: float


@dataclass(frozen=True, slots=True)
class MagSample:
    """Magnetometer field in body axes, gauss."""

    timestamp_us: int
    field_frd_gauss: np.ndarray  # (3,)


@dataclass(frozen=True, slots=True)
class BatteryReading:
    """Battery monitor (power module) reading. ``current_a`` > 0 while discharging."""

    timestamp_us: int
    voltage_v: float
    current_a: float
    cell_voltages_v: np.ndarray  # (n_cells,), NaN where the monitor has no cell taps
    temperature_degc: float      # NaN = not measured


@dataclass(frozen=True, slots=True)
class EscTelemetry:
    """ESC telemetry per actuator (index = motor number - 1). NaN = not reported."""

    timestamp_us: int
    rotor_speed_rad_s: np.ndarray  # (n,)
    current_a: np.ndarray          # (n,)


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """Everything the world hands the autopilot in one tick. ``None`` = no new sample."""

    timestamp_us: int
    imu: ImuSample
    baro: BaroSample | None = None
    gps: GpsSample | None = None
    mag: MagSample | None = None
    battery: BatteryReading | None = None
    esc: EscTelemetry | None = None


# --------------------------------------------------------------------------- stack -> world


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """Command per actuator in the unit of its :class:`ActuatorKind`. NaN = actuator disarmed
    (a rotor stopped, a surface at its trim)."""

    timestamp_us: int
    command: np.ndarray  # (n_actuators,)


# --------------------------------------------------------------------------- stack internal


@dataclass(frozen=True, slots=True)
class StateEstimate:
    """Estimator output (EKF). Position relative to home; ``*_std`` are 1-sigma."""

    timestamp_us: int
    q_frd_to_ned: np.ndarray        # (4,) [w, x, y, z]
    rate_frd_rad_s: np.ndarray      # (3,) bias-corrected gyro
    pos_ned_m: np.ndarray           # (3,)
    vel_ned_m_s: np.ndarray         # (3,)
    accel_ned_m_s2: np.ndarray      # (3,) kinematic acceleration (gravity removed)
    gyro_bias_rad_s: np.ndarray     # (3,)
    accel_bias_m_s2: np.ndarray     # (3,)
    pos_std_m: np.ndarray           # (3,)
    vel_std_m_s: np.ndarray         # (3,)
    att_std_rad: np.ndarray         # (3,) small-angle attitude error std
    euler_rad: np.ndarray           # (3,) roll, pitch, yaw (ZYX), for logs and telemetry
    valid: bool                     # False until the filter has aligned and has a position fix


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """Position-control setpoint in NED, like PX4's TrajectorySetpoint: NaN = not controlled
    (a NaN position with a finite velocity flies the velocity)."""

    timestamp_us: int
    pos_ned_m: np.ndarray            # (3,)
    vel_ned_m_s: np.ndarray          # (3,) feed-forward or target velocity
    accel_ned_m_s2: np.ndarray       # (3,) feed-forward
    yaw_rad: float                   # NaN = hold current yaw
    yaw_rate_rad_s: float            # NaN = 0


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """Attitude and collective thrust. ``thrust_n`` is along body -z (up when level)."""

    timestamp_us: int
    q_frd_to_ned: np.ndarray         # (4,)
    yaw_rate_ff_rad_s: float
    thrust_n: float


@dataclass(frozen=True, slots=True)
class RateSetpoint:
    """Body-rate setpoint (FRD) and collective thrust along body -z."""

    timestamp_us: int
    rate_frd_rad_s: np.ndarray       # (3,)
    thrust_n: float


@dataclass(frozen=True, slots=True)
class VirtualCommand:
    """Demanded virtual inputs. For a multirotor ``v = [Mx, My, Mz, T]``: body torques about FRD
    axes (N m) and collective thrust along body -z (N). Other plants declare their own axes
    (``axes`` names them, e.g. ``("pitch_moment",)``)."""

    timestamp_us: int
    v: np.ndarray
    axes: tuple[str, ...] = ("roll_nm", "pitch_nm", "yaw_nm", "thrust_n")


@dataclass(frozen=True, slots=True)
class ActuatorSetpoint:
    """Allocated actuator effort in the allocator's unit (rotor thrust in N for multirotors)."""

    timestamp_us: int
    effort: np.ndarray               # (n_actuators,)


@dataclass(frozen=True, slots=True)
class AllocatorStatus:
    """What the mixer could and could not do this tick (ArduPilot's ``limit`` flags).

    ``unallocated = v_demanded - B_eff @ u``; ``saturated_*`` per actuator; ``limit_*`` per
    virtual axis: True when the axis could not be met and in which direction, so integrators stop
    winding up in that direction.
    """

    timestamp_us: int
    achieved: np.ndarray             # (n_v,) B_eff @ u
    unallocated: np.ndarray          # (n_v,)
    saturated_upper: np.ndarray      # (n_a,) bool
    saturated_lower: np.ndarray      # (n_a,) bool
    limit_positive: np.ndarray       # (n_v,) bool: demand above what was achieved
    limit_negative: np.ndarray       # (n_v,) bool: demand below what was achieved
    solver_ok: bool                  # False = fallback (clipped weighted pseudo-inverse) used
    fallback_count: int              # fallbacks since boot
    iterations: int = 0
    #: the problem solved: B_eff (n_v, n_a) with the effectiveness applied, and the per-actuator
    #: bounds u_min, u_max (N) of this tick (consumers must not modify them)
    b_effective: np.ndarray | None = None
    u_min: np.ndarray | None = None
    u_max: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class EstimatorRequest:
    """What the FDD asks of the estimator (applied by the loop right after the FDD stage).

    ``kind``: ``"exclude"`` / ``"include"`` a sensor from fusion, or ``"reset_bias"`` of
    ``sensor`` (``"gyro"`` / ``"accel"``) to ``bias_frd`` (FRD; rad/s or m/s^2) with 1-sigma
    ``std`` (and, for the gyro, the attitude std ``att_std_rad`` it implies)."""

    kind: str
    sensor: str
    bias_frd: np.ndarray | None = None
    std: float = math.nan
    att_std_rad: float | None = None


@dataclass(frozen=True, slots=True)
class AttitudeTracking:
    """The attitude loop's tracking state of one tick: the attitude error (rad, FRD) and the
    body rate (rad/s, FRD) it was computed with (for the FDD's minimum-time indicator)."""

    timestamp_us: int
    error_frd_rad: np.ndarray
    rate_frd_rad_s: np.ndarray


@dataclass(frozen=True, slots=True)
class FaultReport:
    """Fault detection and diagnosis output, one per tick (``ftcstack.fdd``).

    Actuator indices are 0-based (motor number - 1). Sensor names are ``"gyro"``, ``"accel"``,
    ``"gps"``, ``"baro"``, ``"mag"``, ``"esc_telemetry"`` (one instance each for now).

    * ``residual_stat``: normalised residual statistic of the no-fault filter (NIS / dof,
      ~1 when healthy); ``actuator_stats`` the same per single-actuator hypothesis filter.
    * ``effectiveness``: online estimate in [0, 1] (1 = healthy, 0 = dead) with 1-sigma
      ``effectiveness_std``; ``effectiveness_accepted`` what the mixer uses: an estimate enters
      only once it has settled (the reconfiguration condition of Nabil, Sobaih & Abou Zalam,
      "Active Fault Tolerant Control of Unmanned Underwater Vehicles", 2013), 1 elsewhere.
    * ``esc_fault``: direct ESC-telemetry evidence per actuator (commanded vs measured speed or
      current), all False when ESC telemetry is off.
    * ``saturation_depth`` a(t) = |commanded| / |attainable along the same direction| and its
      moving-window effective depth ``saturation_depth_eff`` a_eff (Zhu et al., "Direct Fault
      Tolerant RLV Attitude Control - A Singular Perturbation Approach", AIAA GNC 2002);
      ``cutback_gain`` K_eff = 1 / a_eff when a_eff > 1 else 1; ``min_time_s`` the
      minimum-time indicator T_min (NaN = not computed).
    """

    timestamp_us: int
    detected: bool                       # any fault flagged (debounced)
    actuator_group_fault: bool           # the actuator-group filter fires
    sensor_group_fault: bool             # the sensor-group filter fires
    isolated_actuators: tuple[int, ...]  # actuators isolated as faulty
    isolated_sensors: tuple[str, ...]    # sensors isolated as faulty
    residual_stat: float
    actuator_stats: np.ndarray           # (n_a,)
    effectiveness: np.ndarray            # (n_a,)
    effectiveness_std: np.ndarray        # (n_a,)
    effectiveness_accepted: np.ndarray   # (n_a,)
    esc_fault: np.ndarray                # (n_a,) bool
    saturation_depth: float
    saturation_depth_eff: float
    cutback_gain: float
    min_time_s: float
    #: requests to the estimator (sensor exclusions, bias resets): the loop applies them
    estimator_requests: tuple[EstimatorRequest, ...] = ()
    #: per torque axis weights of the minimum-time direction policy (CA_DIR_POLICY 2)
    direction_weights: np.ndarray | None = None
    #: the GPS is isolated as lost (for the commander's position-loss failsafe)
    gps_lost: bool = False


@dataclass(frozen=True, slots=True)
class FleetMemberState:
    """One fleet member's state as exchanged over zenoh (:mod:`ftcstack.fleet`): position and
    velocity in the SHARED fleet frame (NED about the fleet origin every member is given), from
    the member's own estimate; its health summary. ``timestamp_us`` is the sender's vehicle
    clock; ``received_us`` the receiver's when it arrived (0 on the sender)."""

    sysid: int
    seq: int
    timestamp_us: int
    pos_ned_m: np.ndarray        # (3,) m, fleet frame
    vel_ned_m_s: np.ndarray      # (3,) m/s, fleet frame
    heading_rad: float
    weight: float                # fault weight w_i: 1 healthy, w* momentary actuator fault, 0 out of order
    r_g: float                   # system reliability R_g (NaN unknown)
    rmt_s: float                 # battery remaining flight time, s (NaN unknown)
    flags: int                   # bit 0 armed, 1 in air, 2 actuator fault isolated, 3 grounded/failsafe
    received_us: int = 0


@dataclass(frozen=True, slots=True)
class FleetGuidance:
    """The fleet member's output (:mod:`ftcstack.fleet.member`) at the fleet guidance rate: the
    flocking law's acceleration and velocity setpoint (NED; the fleet frame and the vehicle's
    local frame differ by a translation only, so the vectors are the same in both), the
    altitude the fleet flies (down, m, in the vehicle's LOCAL frame; NaN = hold the altitude at
    FLEET entry) and the law's bookkeeping for logs and the ground."""

    timestamp_us: int
    vel_sp_ned_m_s: np.ndarray   # (3,) v_sp = sat(v + a T_lead, v_max)
    accel_ned_m_s2: np.ndarray   # (3,) a, the law's output (|a| <= FLK_AMAX)
    alt_sp_d_m: float            # local down of the fleet altitude, NaN = hold at entry
    weight: float                # own fault weight w_i as published
    n_alive: int                 # liveliness tokens seen (self included)
    n_members: int               # members the law used (self + fresh others)
    n_weighted: int              # of those with w > 0
    n_supported: int             # of those with 0 < w < 1
    r_eff_m: float               # R_eff = R(n, r0) + R_s n_sup
    r0_m: float                  # safety distance r0 (>= 2 spans), judged on truth
    r0_law_m: float              # the law's pole: r0 + the navigation margin (FLK_NSIG)
    centroid_ned_m: np.ndarray   # (3,) weighted centroid q*, fleet frame (estimates)
    pos_fleet_ned_m: np.ndarray  # (3,) own position in the fleet frame (estimate)
    engage_seq: int              # goals with the engage flag seen (the autopilot enters FLEET)
    goal_flags: int              # flags of the goal in force (0 none)


@dataclass(frozen=True, slots=True)
class BatteryHealth:
    """The battery health monitor's output (:mod:`ftcstack.health.battery`), from the measured
    pack voltage and current only (the battery PHM of Theilliol, Zhang, Chamseddine et al.,
    "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed"). Times in s, NaN = not known
    yet; ``current_a`` > 0 while discharging. Published at the monitor's rate."""

    timestamp_us: int
    voltage_v: float            # measured terminal voltage (pack), V
    current_a: float            # measured pack current, A
    cell_voltages_v: np.ndarray  # (n_cells,) measured per cell; NaN where there are no taps
    soc: float                  # EKF state of charge, 0..1
    soc_std: float              # its 1-sigma
    soc_coulomb: float          # coulomb counting from the same initial guess (comparison only)
    v_d_v: float                # EKF RC-branch (diffusion) voltage, V
    soh: float                  # state of health = estimated capacity / nominal capacity
    soh_std: float
    r_int_ohm: float            # internal resistance in use (estimated), ohm
    consumed_mah: float         # charge drawn since boot (measured current), mAh
    consumed_wh: float          # energy drawn since boot, Wh
    endurance_s: float          # predicted flight endurance FE: takeoff -> end of discharge, s
    remaining_s: float          # remaining mission/flight time RMT: now -> end of discharge, s
    eod_soc: float              # SoC at which the loaded terminal voltage reaches the cut-off
    fit_order: int              # prediction used: 0 model-based, 1 / 2 SoC-trajectory fit order
    fit_r2: float               # R^2 of the trajectory fit (NaN when none)
    rul_cycles: float           # remaining useful life: charge cycles to end of life, NaN = unknown
    remaining_frac: float       # what BATTERY_STATUS reports as remaining (0..1)
    warning: int                # MAV_BATTERY_CHARGE_STATE-like level: 0 ok, 1 low, 2 critical, 3 emergency
    fault_bitmask: int          # MAV_BATTERY_FAULT bits the monitor sees (e.g. cell imbalance)


@dataclass(frozen=True, slots=True)
class ReliabilityReport:
    """Actuator and system reliability (the reliability-aware allocation of Theilliol et al.,
    "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed";
    ``ftcstack.health.reliability``).

    lambda_i(t) = lambda0_i (1 + beta_i mean(u_i^2)) (1/s, u normalised to the actuator's
    maximum), R_i(t) = exp(-integral lambda_i), ``system_reliability`` R_g from the airframe's
    reliability block diagram; ``horizon_reliability`` R_g extrapolated to ``horizon_s`` with the
    present rates; ``weights`` the mixer weights W_u in use.
    """

    timestamp_us: int
    failure_rate_per_s: np.ndarray       # (n_a,) lambda_i(t)
    reliability: np.ndarray              # (n_a,) R_i(t)
    system_reliability: float            # R_g(t)
    horizon_s: float
    horizon_reliability: float           # R_g(horizon_s)
    weights: np.ndarray                  # (n_a,) W_u diagonal


@dataclass(frozen=True, slots=True)
class AttainableSet:
    """What the actuators left can still do (``ftcstack.allocation.attainable``, small LPs
    recomputed when the effectiveness in use changes). Moments in N m (FRD), thrust in N, all at
    hover thrust T = m_nom g unless said otherwise.

    ``mode``: "full" (hover with zero moments, margin on all three axes), "yaw_free" (roll/pitch
    controllable, yaw given up), "relaxed_hover" (only the spinning relaxed hover of Theilliol
    et al.), "none" (not compensable: cannot hold the vehicle)."""

    timestamp_us: int
    effectiveness: np.ndarray            # (n_a,) the effectiveness analysed
    dead: np.ndarray                     # (n_a,) bool: effectiveness 0, out of the allocation
    mode: str
    hover_ok: bool                       # T = m g with Mx = My = Mz = 0 attainable
    compensable: bool                    # T = m g with Mx = My = 0 attainable (yaw free)
    yaw_control: bool                    # False = yaw given up
    thrust_max_n: float                  # largest T with zero moments
    thrust_max_yaw_free_n: float         # largest T with Mx = My = 0, Mz free
    thrust_to_weight: float
    thrust_to_weight_yaw_free: float
    margin_nm: np.ndarray                # (3,) symmetric moment margin per axis (others 0)
    margin_frac: np.ndarray              # (3,) margin_nm / the healthy airframe's
    margin_rp_yaw_free_nm: np.ndarray    # (3,) roll/pitch margins with yaw free (z: 0)
    box_frac: float                      # largest box r * healthy margins at T = W / healthy r
    box_frac_yaw_free: float             # the same for the roll/pitch box, yaw free
    rp_residual_nm: float                # min max(|Mx|, |My|) at hover, yaw free
    max_tilt_rad: float                  # acos(W / T_max): tilt the thrust left can carry


@dataclass(frozen=True, slots=True)
class ReconfigurationCommand:
    """What the reconfiguration stage (``ftcstack.allocation.reconfiguration``) hands the
    controllers and the mixer each tick, from the FaultReport and the AttainableSet: the one
    way the fault reaction reaches them (no stage sets another's attributes).

    * ``effectiveness``: the effectiveness in use (n_a,), what the mixer, the attainable set and
      the reliability monitor take (the FDD's accepted estimate).
    * ``yaw_free``: yaw given up (attitude: tilt only; rate: no yaw torque, yaw integrator off);
      ``spin_comp``: the rate loop compensates the spin when yaw is given up.
    * ``torque_bias_nm``: relaxed-hover roll/pitch torque bias at full spin (N m, FRD xy).
    * ``thrust_max_n``, ``tilt_max_rad``: the position controller's collective-thrust ceiling
      and tilt limit.
    * ``xy_gain``: scale of the horizontal guidance gains (relaxed hover), ``cutback_gain``:
      DFTC K_eff applied to the attitude P and the horizontal guidance gains.
    * ``integrator_shift_nm``: bumpless re-allocation, the torque (N m, FRD) the rate
      integrators give back this tick (None = no change of effectiveness this tick);
      ``shift_bounded``: at most what they gathered since their pre-fault trim.
    * ``direction_policy``, ``direction_axes``, ``direction_weights``: the mixer's DFTC
      direction policy for an unattainable torque (0 per-axis least squares, 1 keep the
      direction, 2 minimum time with the per-axis weights), on the torque rows ``direction_axes``.
    """

    timestamp_us: int
    effectiveness: np.ndarray
    yaw_free: bool
    spin_comp: bool
    torque_bias_nm: tuple[float, float]
    thrust_max_n: float
    tilt_max_rad: float
    xy_gain: float
    cutback_gain: float
    integrator_shift_nm: np.ndarray | None
    shift_bounded: bool
    direction_policy: int
    direction_axes: tuple[int, ...]
    direction_weights: np.ndarray | None


class LandedState(IntEnum):
    """MAVLink MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class NavState(IntEnum):
    """Navigation states, numbered as PX4's custom mode ``(main << 8) | sub`` (see
    :func:`px4_custom_mode`): main MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4 (sub READY 1, TAKEOFF 2,
    LOITER 3, MISSION 4, RTL 5, LAND 6), ACRO 5, OFFBOARD 6, STABILIZED 7; POSCTL sub 1 = ORBIT;
    OFFBOARD sub 1 = FLEET (ftcstack's own: PX4 tools show it as Offboard)."""

    MANUAL = 0x0100
    ALTCTL = 0x0200
    POSCTL = 0x0300
    ORBIT = 0x0301            # PX4: main POSCTL, sub ORBIT (entered by MAV_CMD_DO_ORBIT)
    AUTO_READY = 0x0401
    AUTO_TAKEOFF = 0x0402
    AUTO_LOITER = 0x0403
    AUTO_MISSION = 0x0404
    AUTO_RTL = 0x0405
    AUTO_LAND = 0x0406
    ACRO = 0x0500
    OFFBOARD = 0x0600
    FLEET = 0x0601            # ftcstack: main OFFBOARD, sub 1: the fleet's flocking law flies it
    STABILIZED = 0x0700

    @property
    def main_mode(self) -> int:
        return int(self) >> 8

    @property
    def sub_mode(self) -> int:
        return int(self) & 0xFF


def px4_custom_mode(state: NavState) -> int:
    """HEARTBEAT.custom_mode of PX4: ``(main << 16) | (sub << 24)``."""
    return (state.main_mode << 16) | (state.sub_mode << 24)


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """Commander output: arming, mode, landed state, and why the last request was refused."""

    timestamp_us: int
    armed: bool
    nav_state: NavState
    landed_state: LandedState
    mission_seq: int                 # current mission item (-1 = none)
    mission_finished: bool
    arm_time_us: int                 # -1 = not armed
    takeoff_time_us: int             # -1 = not flown yet
    prearm_ok: bool                  # arming checks pass now
    prearm_reason: str               # "" when prearm_ok


@dataclass(frozen=True, slots=True)
class TaskTiming:
    """Per-task timing of the loop (wall clock, ns), for the bench and the log."""

    name: str
    rate_hz: float
    budget_us: float
    last_ns: int
    overruns: int
    runs: int


class StatusEvent(str):
    """An event line (commander / FDD ``events``) that carries its MAVLink STATUSTEXT severity
    (MAV_SEVERITY: 2 CRITICAL, 4 WARNING, 5 NOTICE, 6 INFO). It *is* the str of its text, so
    every consumer of plain-str events keeps working; a plain str gets its severity from its
    text (``ftcstack.mavlink.endpoint.event_severity``)."""

    __slots__ = ("severity",)

    def __new__(cls, text: str, severity: int = 6) -> "StatusEvent":
        obj = super().__new__(cls, text)
        obj.severity = int(severity)
        return obj


def nan3() -> np.ndarray:
    """A fresh (3,) NaN vector (for 'not controlled' setpoint fields)."""
    return np.full(3, np.nan)


__all__ = [name for name in dir() if not name.startswith("_") and name not in {"annotations", "dataclass", "IntEnum", "np"}]


# ---------------------------------------------------------------------- the papers' own plants
@dataclass(frozen=True, slots=True)
class PlantSample:
    """What the stack of one of the papers' plants (longitudinal aircraft, RLV attitude, UUV
    steering, TRMS) sees in one sample: the measured outputs ``y`` and the measured actuator
    outputs ``u_measured`` (NaN where the plant has no such measurement), in the order and SI
    units its plant module documents. Never the plant's state itself."""

    timestamp_us: int
    y: np.ndarray
    u_measured: np.ndarray


@dataclass(frozen=True, slots=True)
class PlantCommand:
    """The stack's actuator commands to one of the papers' plants (order and units as its plant
    module documents; the plant applies its limits, lags and faults)."""

    timestamp_us: int
    u: np.ndarray
