"""The parameter table: every tunable of the stack, declared once with its metadata.

Like PX4's ``module.yaml`` and ArduPilot's ``@Param`` blocks: a name with a module prefix
(``MIS_`` mission, ``MPC_`` multicopter position control, ``COM_`` commander, ``NAV_``
navigation, ``SIM_`` the simulated world, ``SYS_`` system), a type, default, range, unit and
description. The MAVLink parameter protocol and docs/PARAMETERS.md are generated from this table.
A retired name is never reused.

A :class:`ParamStore` holds the values of one vehicle; it can be saved to and loaded from a
params file (YAML, ``name: value``); unknown names or out-of-range values in the file are
reported (file, name, expected range) and skipped, never fatal.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar, Iterable, Literal, Mapping

import yaml


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter declaration. ``type`` follows MAVLink: INT32 or REAL32."""

    name: str
    type: Literal["INT32", "REAL32"]
    default: float
    min: float
    max: float
    unit: str
    description: str
    #: True: read once when the stack is built; a PARAM_SET is stored and takes effect after
    #: a reboot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN or a restart), as PX4 flags such parameters
    reboot_required: bool = False

    def check(self, value: float) -> str | None:
        """None if ``value`` is acceptable, else why not."""
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            return f"{self.name}: expected a finite number, got {value!r}"
        if self.type == "INT32" and float(value) != int(value):
            return f"{self.name}: expected an integer, got {value!r}"
        if not (self.min <= value <= self.max):
            return f"{self.name}: {value!r} out of range [{self.min:g}, {self.max:g}]"
        return None


def _p(name: str, type_: str, default: float, lo: float, hi: float, unit: str, desc: str,
       reboot_required: bool = False) -> Param:
    return Param(name, type_, default, lo, hi, unit, desc, reboot_required)  # type: ignore[arg-type]


#: The table. Order is the MAVLink param_index order (stable: new params are appended).
PARAMS: tuple[Param, ...] = (
    _p("MIS_TAKEOFF_ALT", "REAL32", 2.5, 0.5, 500.0, "m",
       "Takeoff altitude above home (MAVSDK set/get_takeoff_altitude use it)"),
    _p("MPC_TKO_SPEED", "REAL32", 1.5, 0.3, 5.0, "m/s", "Takeoff climb speed"),
    _p("MPC_LAND_SPEED", "REAL32", 0.7, 0.2, 2.0, "m/s", "Landing descent speed near the ground"),
    _p("MPC_LAND_ALT1", "REAL32", 5.0, 0.0, 100.0, "m",
       "Altitude below which the landing descent slows from MPC_Z_V_AUTO_DN towards MPC_LAND_SPEED"),
    _p("MPC_LAND_ALT2", "REAL32", 2.0, 0.0, 100.0, "m",
       "Altitude below which the landing descent is MPC_LAND_SPEED"),
    _p("MPC_LAND_ALT3", "REAL32", 1.0, 0.0, 10.0, "m",
       "Altitude (estimated, above home) below which the landing crawls at MPC_LAND_CRWL"),
    _p("MPC_LAND_CRWL", "REAL32", 0.3, 0.1, 1.0, "m/s", "Landing crawl speed just above the ground"),
    _p("MPC_Z_V_AUTO_DN", "REAL32", 1.5, 0.3, 5.0, "m/s", "Automatic descent speed"),
    _p("MPC_Z_V_AUTO_UP", "REAL32", 3.0, 0.3, 8.0, "m/s", "Automatic climb speed"),
    _p("MPC_XY_CRUISE", "REAL32", 5.0, 0.5, 20.0, "m/s", "Default horizontal speed in auto modes"),
    _p("MPC_ACC_HOR", "REAL32", 2.0, 0.5, 10.0, "m/s^2", "Horizontal acceleration of auto trajectories"),
    _p("MPC_ACC_VERT", "REAL32", 2.0, 0.5, 10.0, "m/s^2", "Vertical acceleration of auto trajectories"),
    _p("NAV_ACC_RAD", "REAL32", 0.5, 0.05, 20.0, "m", "Acceptance radius of a waypoint"),
    _p("COM_DISARM_LAND", "REAL32", 2.0, -1.0, 20.0, "s",
       "Disarm this long after landing is detected (< 0: never)"),
    _p("COM_DISARM_PRFLT", "REAL32", 10.0, -1.0, 60.0, "s",
       "Disarm this long after arming if no takeoff (< 0: never)"),
    _p("COM_SPOOLUP_TIME", "REAL32", 1.0, 0.0, 5.0, "s",
       "After arming the motors ramp to idle over this time; takeoff starts after it"),
    _p("LNDMC_Z_VEL_MAX", "REAL32", 0.25, 0.05, 2.0, "m/s",
       "Land detector: largest vertical speed counted as landed"),
    _p("LNDMC_TRIG_TIME", "REAL32", 1.0, 0.1, 10.0, "s", "Land detector: time the conditions must hold"),
    _p("EKF2_MAG_DECL", "REAL32", 3.547, -180.0, 180.0, "deg",
       "Magnetic declination used by the EKF (default: WMM2025 at the PX4 SITL home, 2026.0)"),
    _p("RTL_RETURN_ALT", "REAL32", 60.0, 0.0, 1000.0, "m",
       "Return mode climbs to at least this height above home before flying home"),
    _p("MPC_Z_VEL_MAX_UP", "REAL32", 3.0, 0.5, 8.0, "m/s", "Largest climb speed"),
    _p("MPC_Z_VEL_MAX_DN", "REAL32", 1.5, 0.5, 4.0, "m/s", "Largest descent speed"),
    _p("MPC_VEL_MANUAL", "REAL32", 10.0, 1.0, 20.0, "m/s", "Horizontal speed at full stick (POSCTL)"),
    _p("MPC_MAN_TILT_MAX", "REAL32", 35.0, 5.0, 70.0, "deg", "Tilt at full stick (STABILIZED)"),
    _p("MPC_MAN_Y_MAX", "REAL32", 150.0, 10.0, 400.0, "deg/s", "Yaw rate at full stick"),
    _p("COM_OF_LOSS_T", "REAL32", 1.0, 0.0, 60.0, "s", "Offboard setpoints older than this = lost"),
    _p("COM_OBL_ACT", "INT32", 0, 0, 2, "", "Offboard loss action: 0 Land, 1 Hold, 2 Return"),
    _p("NAV_DLL_ACT", "INT32", 0, 0, 3, "",
       "Data-link loss action: 0 Disabled, 1 Hold, 2 Return, 3 Land"),
    _p("COM_DL_LOSS_T", "REAL32", 10.0, 1.0, 300.0, "s", "No GCS heartbeat this long = data link lost"),
    _p("GF_ACTION", "INT32", 1, 0, 5, "",
       "Geofence breach action: 0 None, 1 Warning, 2 Hold, 3 Return, 5 Land"),
    _p("GF_MAX_HOR_DIST", "REAL32", 0.0, 0.0, 10000.0, "m", "Largest distance from home (0 = no limit)"),
    _p("GF_MAX_VER_DIST", "REAL32", 0.0, 0.0, 10000.0, "m", "Largest height above home (0 = no limit)"),
    _p("SYS_FAILURE_EN", "INT32", 0, 0, 1, "", "Enable MAV_CMD_INJECT_FAILURE (SITL fault injection)"),
    _p("CA_REL_MODE", "INT32", 0, 0, 2, "",
       "Reliability-aware mixer weights W_u: 0 unweighted, 1 heuristic (w_i = lambda_i / "
       "lambda_max), 2 optimal (maximise R_g at CA_REL_HORIZON)"),
    _p("CA_REL_HORIZON", "REAL32", 300.0, 1.0, 1.0e7, "s",
       "Reliability horizon t_m: R_g(t_m) is reported and, in mode 2, maximised"),
    _p("CA_REL_U_MAX", "REAL32", 0.8, 0.2, 1.0, "",
       "Mode 2: largest planned rotor load (thrust / rated max), headroom left for control"),
    _p("CA_REL_W_MIN", "REAL32", 0.05, 0.001, 1.0, "", "Mode 1: smallest heuristic weight"),
    _p("CA_REL_W_TAU", "REAL32", 1.0, 0.0, 60.0, "s",
       "Time constant with which the mixer weights move to a new target"),
    _p("CA_MARGIN_MIN", "REAL32", 0.05, 0.001, 0.9, "",
       "Attainable set: smallest moment margin (fraction of the healthy one) that counts as "
       "control of an axis; below it on yaw, yaw is given up"),
    _p("CA_RP_TOL", "REAL32", 0.05, 0.0, 0.5, "",
       "Attainable set: compensability tolerance on the roll/pitch moment residual at hover "
       "(fraction of the healthy roll/pitch margin)"),
    _p("CA_TW_MIN", "REAL32", 1.05, 1.0, 2.0, "",
       "Attainable set: smallest thrust-to-weight left for hover to count as possible"),
    _p("CA_ATT_DE", "REAL32", 0.02, 0.001, 0.5, "",
       "Attainable set: recompute when an effectiveness moved by more than this"),
    _p("CA_DEG_ACT", "INT32", 1, 0, 1, "",
       "Reaction when yaw is given up (attainable set yaw_free): 0 continue, 1 land. Relaxed "
       "hover or no compensability always land"),
    _p("CA_SPIN_COMP", "INT32", 1, 0, 1, "",
       "Yaw given up: compensate the spin in the rate loop (kinematic coupling, motor-lag "
       "phase lead r tau); 0 = off"),
    _p("CA_DEG_HOLD_S", "REAL32", 2.0, 0.0, 30.0, "s",
       "Degraded landing (authority lost): hold the vertical speed at zero this long first"),
    _p("CA_DEG_RAMP_S", "REAL32", 2.0, 0.0, 30.0, "s",
       "Degraded landing: ramp the descent speed in over this time after the hold"),
    _p("CA_SHIFT_BND", "INT32", 1, 0, 2, "",
       "Re-allocation: the rate integrators give back the whole torque change the mixer makes "
       "up for (0), at most what they gathered since their pre-fault trim when yaw is given up "
       "(1), always (2)"),
    _p("CA_SHIFT_K", "REAL32", 0.5, 0.0, 1.5, "",
       "Re-allocation: share of the mixer's torque change the rate integrators give back"),
    _p("MC_RH_KXY", "REAL32", 0.5, 0.05, 1.0, "",
       "Relaxed hover: scale of the horizontal position and velocity P gains"),
    _p("MC_RH_TILT", "REAL32", 30.0, 5.0, 45.0, "deg",
       "Relaxed hover: tilt limit of the position controller's thrust vector"),
    _p("MC_RH_BIAS", "REAL32", 0.5, 0.0, 1.0, "",
       "Relaxed hover: torque bias at full spin, as a fraction of a rotor's hover thrust on "
       "the dead rotor's arm (runs the opposite rotor off idle)"),
    _p("FD_SNS_SET_T", "REAL32", 0.05, 0.0, 5.0, "s",
       "Sensor FDD: a raw-data residual (dropout, stuck, noise level) must hold this long to set"),
    _p("FD_SNS_CLR_T", "REAL32", 3.0, 0.1, 60.0, "s",
       "Sensor FDD: a sensor fault clears after its residuals stay quiet this long"),
    _p("FD_INNOV_SET_T", "REAL32", 1.0, 0.1, 10.0, "s",
       "Sensor FDD: an EKF innovation test ratio must stay > 1 this long to isolate the sensor"),
    _p("FD_STEP_K", "REAL32", 8.0, 3.0, 50.0, "",
       "Sensor FDD: IMU bias-step threshold (t statistic of the jump between two local fits)"),
    _p("FD_STEP_WIN", "INT32", 16, 6, 64, "",
       "Sensor FDD: IMU step detector half-window, samples (detection delay = this many ticks); "
       "sizes the detector's sample buffers", reboot_required=True),
    _p("FD_NOISE_K", "REAL32", 3.0, 1.5, 50.0, "",
       "Sensor FDD: IMU noise burst when the local-fit residual std exceeds this x data sheet"),
    _p("FD_STUCK_N", "INT32", 5, 2, 1000, "",
       "Sensor FDD: this many identical consecutive samples of a noisy sensor = stuck"),
    _p("FD_GPS_TOUT", "REAL32", 0.5, 0.1, 10.0, "s", "Sensor FDD: no usable GPS fix this long = GPS lost"),
    _p("FD_SNS_TOUT", "REAL32", 0.3, 0.05, 10.0, "s", "Sensor FDD: no baro / mag sample this long = dropout"),
    _p("FD_SNS_ACT", "INT32", 1, 0, 1, "",
       "Sensor FDD action: 1 exclude isolated baro/mag from fusion and re-estimate IMU bias steps, "
       "0 detect and report only"),
    _p("COM_POS_LOSS_T", "REAL32", 30.0, 0.0, 600.0, "s",
       "GPS lost in flight: hold altitude and heading, land after this long (GPS back before: resume)"),
    _p("FD_SAT_WIN", "REAL32", 3.0, 0.05, 20.0, "s",
       "DFTC: moving window T of the effective saturation depth a_eff (the cutback outlasts a "
       "saturation by up to T)"),
    _p("FD_SAT_R", "REAL32", 2.0, 1.01, 5.0, "",
       "DFTC: exponent r of kappa(a) = a^r in a_eff (r > 1)"),
    _p("FD_SAT_AMAX", "REAL32", 10.0, 1.0, 1000.0, "",
       "DFTC: cap of the saturation depth a(t) (nothing attainable along the demand)"),
    _p("FD_SAT_DIV", "INT32", 2, 1, 50, "",
       "DFTC: a(t) (one LP) is recomputed every this many ticks (2: 125 Hz at a 250 Hz loop)"),
    _p("FD_SAT_AXES", "INT32", 0, 0, 1, "",
       "DFTC torque axes of a(t), T_min and the direction policies: 0 roll/pitch (yaw free), "
       "1 roll/pitch/yaw"),
    _p("FD_SAT_THR", "INT32", 0, 0, 1, "",
       "DFTC attainable torque: 0 thrust free (the mixer's roll/pitch-before-thrust priority), "
       "1 at the commanded collective thrust"),
    _p("MC_DFTC_EN", "INT32", 1, 0, 1, "",
       "DFTC bandwidth cutback: 1 = attitude and horizontal guidance P gains scaled by K_eff; "
       "0 = off (anti-windup stays on)"),
    _p("MC_DFTC_KMIN", "REAL32", 0.2, 0.01, 1.0, "", "DFTC: smallest cutback gain K_eff"),
    _p("MC_DFTC_TMIN", "REAL32", 0.4, 0.05, 60.0, "s",
       "DFTC abort: minimum-time indicator T_min above this is an abort indicator (X8: healthy "
       "aggressive steps <= 0.2 s, turbulence + gust < 0.05 s, a coaxial pair at 10 % 0.7-0.9 s)"),
    _p("MC_DFTC_TDEB", "REAL32", 0.2, 0.0, 30.0, "s",
       "DFTC abort: T_min must stay above MC_DFTC_TMIN this long (debounce)"),
    _p("MC_DFTC_ABORT", "INT32", 1, 0, 2, "",
       "DFTC abort action in flight: 0 none (warn only), 1 Return (Land if impossible), 2 Land"),
    _p("CA_DIR_POLICY", "INT32", 0, 0, 2, "",
       "Unattainable torque: 0 per-axis least squares (priorities), 1 preserve the commanded "
       "direction, 2 minimum-time direction"),
    _p("FD_ACT_EN", "INT32", 1, 0, 1, "", "Actuator FDD (KF bank): 1 enabled, 0 reports healthy"),
    _p("FD_PFA", "REAL32", 1e-6, 1e-12, 0.1, "",
       "Actuator FDD: false-alarm probability per test; threshold = chi-square quantile"),
    _p("FD_SET_T", "REAL32", 0.06, 0.0, 5.0, "s", "Actuator FDD: residual over threshold this long = detected"),
    _p("FD_CLR_T", "REAL32", 1.0, 0.0, 30.0, "s", "Actuator FDD: residual below threshold this long = cleared"),
    _p("FD_ISO_T", "REAL32", 0.04, 0.0, 5.0, "s", "Actuator FDD: same hypothesis best this long = isolated"),
    _p("FD_NIS_TAU", "REAL32", 0.05, 0.005, 2.0, "s", "Actuator FDD: averaging time constant of the NIS"),
    _p("FD_LPF_HZ", "REAL32", 20.0, 1.0, 100.0, "Hz", "Actuator FDD: low-pass of the virtual-input residual"),
    _p("FD_D_TAU", "REAL32", 3.0, 0.1, 600.0, "s",
       "Actuator FDD: time constant of the disturbance state that absorbs model errors"),
    _p("FD_TH_RW", "REAL32", 3.0, 0.01, 100.0, "1/sqrt(s)", "Actuator FDD: random walk of a thrust-loss estimate"),
    _p("FD_TH_MIN", "REAL32", 0.15, 0.01, 1.0, "", "Actuator FDD: smallest thrust loss isolated"),
    _p("FD_R_TRQ", "REAL32", 0.02, 0.0, 10.0, "N m", "Actuator FDD: unmodelled torque noise (1 sigma)"),
    _p("FD_R_THR", "REAL32", 0.6, 0.0, 100.0, "N", "Actuator FDD: unmodelled thrust noise (1 sigma, aero)"),
    _p("FD_WIND_SD", "REAL32", 1.0, 0.0, 20.0, "m/s",
       "Actuator FDD: unknown vertical-wind change (1 sigma) whose drag enters the thrust residual"),
    _p("FD_R_REL", "REAL32", 1.0, 0.0, 10.0, "",
       "Actuator FDD: scale of the relative model error (airframe perturbation bounds)"),
    _p("FD_SETTLE_T", "REAL32", 0.3, 0.0, 10.0, "s", "Actuator FDD: estimate settled over this window = accepted"),
    _p("FD_SETTLE_TOL", "REAL32", 0.03, 0.001, 0.5, "", "Actuator FDD: largest change over the settle window"),
    _p("FD_DEAD_E", "REAL32", 0.2, 0.0, 0.5, "", "Actuator FDD: accepted effectiveness below this = dead (0)"),
    _p("FD_ARM_T", "REAL32", 2.0, 0.0, 30.0, "s", "Actuator FDD: no detection this long after lift-off"),
    _p("FD_MIN_ALT", "REAL32", 1.0, 0.0, 100.0, "m", "Actuator FDD: no detection below this height above home"),
    _p("FD_ISO_TOUT", "REAL32", 1.5, 0.1, 30.0, "s",
       "Actuator FDD: detected but not isolated this long = unexplained, re-adapt"),
    _p("FD_ESC_TOL", "REAL32", 0.2, 0.02, 1.0, "", "Actuator FDD: ESC speed error (fraction) flagged as a fault"),
    _p("FD_ESC_T", "REAL32", 0.06, 0.0, 5.0, "s", "Actuator FDD: ESC speed error this long = ESC fault"),
    _p("FD_ESC_DEAD_T", "REAL32", 0.2, 0.02, 5.0, "s",
       "Actuator FDD: ESC reports no current into a slowed motor commanded above idle this long = dead"),
    # battery health monitor (ftcstack/health/battery.py)
    _p("BAT1_CAPACITY", "REAL32", -1.0, -1.0, 100000.0, "mAh",
       "Nominal (new-pack) capacity C_0; SoH scales it. -1 = the airframe's battery.capacity_mah"),
    _p("BAT1_R_INTERNAL", "REAL32", -1.0, -1.0, 2.0, "ohm",
       "Initial internal resistance of the pack (then estimated). -1 = the airframe's R_0 x (1 + g N)"),
    _p("BAT1_V_EMPTY", "REAL32", -1.0, -1.0, 4.5, "V",
       "Cell cut-off: end of discharge when the loaded terminal voltage reaches cells x this. "
       "-1 = the airframe's cell_v_empty"),
    _p("BAT1_V_CHARGED", "REAL32", -1.0, -1.0, 4.5, "V",
       "Full cell voltage (boot plausibility check). -1 = the airframe's cell_v_full"),
    _p("BAT_SOC_INIT", "REAL32", -1.0, -1.0, 1.0, "",
       "Initial SoC guess; -1 = from the resting voltage at boot (OCV inverted at (V + R_int I) / cells)"),
    _p("BAT_SOC_STD0", "REAL32", 0.2, 0.001, 1.0, "", "Battery EKF: initial SoC 1-sigma"),
    _p("BAT_SOH_INIT", "REAL32", -1.0, -1.0, 1.5, "",
       "Initial SoH guess; -1 = from the airframe's cycle count, 1 - capacity_fade_per_cycle x cycles"),
    _p("BAT_SOH_STD0", "REAL32", 0.15, 0.001, 0.5, "", "Battery EKF: initial SoH 1-sigma"),
    _p("BAT_SOH_RW", "REAL32", 2e-5, 0.0, 0.01, "1/sqrt(s)", "Battery EKF: SoH random walk"),
    _p("BAT_SOH_EOL", "REAL32", 0.8, 0.1, 1.0, "",
       "End-of-life SoH: remaining useful life = (SoH - this) / capacity_fade_per_cycle cycles"),
    _p("BAT_R_STD0", "REAL32", 0.5, 0.01, 2.0, "",
       "Battery EKF: initial 1-sigma of R_int, as a fraction of its initial value"),
    _p("BAT_RD_STD0", "REAL32", 0.2, 0.0, 2.0, "",
       "Battery EKF: initial 1-sigma of the RC-branch correction delta (R_d = delta x R_int x "
       "airframe R_d / R_int)"),
    _p("BAT_R_RW", "REAL32", 2e-4, 0.0, 0.1, "1/sqrt(s)",
       "Battery EKF: random walk of R_int (fraction of R_int) and of delta"),
    _p("BAT_VD_STD", "REAL32", 0.02, 0.0, 1.0, "V",
       "Battery EKF: stationary 1-sigma of the unmodelled RC-branch voltage (process noise)"),
    _p("BAT_V_NOISE", "REAL32", 0.03, 0.001, 1.0, "V",
       "Battery EKF: pack voltage measurement noise plus model error (1-sigma)"),
    _p("BAT_I_NOISE", "REAL32", 0.05, 0.0, 10.0, "A", "Battery EKF: current measurement noise (1-sigma)"),
    _p("BAT_GATE", "REAL32", 25.0, 1.0, 1000.0, "",
       "Battery EKF: innovation gate (chi-square, 1 dof); a reading beyond it is not fused"),
    _p("BAT_PRED_MODE", "INT32", 0, 0, 2, "",
       "Remaining-time prediction: 0 model-based (estimated model at constant power), 1 / 2 "
       "first / second-order SoC-trajectory fit (Theilliol, Zhang, Chamseddine et al.; model-based "
       "when R^2 < BAT_FIT_R2_MIN)"),
    _p("BAT_PRED_TAU", "REAL32", 120.0, 5.0, 3600.0, "s",
       "Averaging time constant of the flight load (power) the prediction holds"),
    _p("BAT_PRED_KSIG", "REAL32", 1.5, 0.0, 5.0, "",
       "The cut-off is reached at the load peaks: mean power + this x the std of its fast fluctuations"),
    _p("BAT_FIT_R2_MIN", "REAL32", 0.9, 0.0, 1.0, "",
       "SoC-trajectory fit accepted when its weighted R^2 is at least this"),
    _p("BAT_LOW_THR", "REAL32", 0.15, 0.12, 0.5, "",
       "Low battery warning when the remaining fraction is below this (PX4)"),
    _p("BAT_CRIT_THR", "REAL32", 0.07, 0.05, 0.25, "",
       "Critical battery level (remaining fraction below this; PX4)"),
    _p("BAT_EMERGEN_THR", "REAL32", 0.05, 0.03, 0.2, "",
       "Emergency battery level (remaining fraction below this; PX4)"),
    _p("BAT_CELL_IMB", "REAL32", 0.2, 0.01, 2.0, "V",
       "Cell taps: a max - min cell spread above this for 2 s sets MAV_BATTERY_FAULT_CELL_FAIL"),
    # battery failsafes (commander.battery_check)
    _p("COM_LOW_BAT_ACT", "INT32", 0, 0, 3, "",
       "Battery failsafe (PX4 semantics, levels from BAT_LOW/CRIT/EMERGEN_THR): 0 warn only, "
       "1 Return at critical and emergency, 2 Land at critical, 3 Return at critical, Land at "
       "emergency; low is always a warning"),
    _p("COM_FLTT_LOW_ACT", "INT32", 3, 0, 3, "",
       "Remaining flight time low (predicted time to end of discharge < time to fly home and "
       "land + COM_FLTT_MARGIN): 0 none, 1 warn, 3 Return (2 = warn)"),
    _p("COM_FLTT_MARGIN", "REAL32", 90.0, 0.0, 1800.0, "s",
       "Remaining flight time failsafe: reserve kept beyond the time to fly home and land"),
    _p("COM_FLTT_ARM_S", "REAL32", 30.0, 0.0, 600.0, "s",
       "Remaining flight time failsafe: not evaluated during the climb-out nor this long after "
       "takeoff (takeoff current spikes)"),
    _p("COM_BAT_DEB_S", "REAL32", 2.0, 0.0, 60.0, "s",
       "Battery failsafes: a battery level or a low remaining flight time must hold this long "
       "before it is acted on (a single current spike never triggers)"),
    # --- fleet flocking (ftcstack/fleet/flocking.py; the fault-tolerant flocking of Theilliol, Zhang,
    # Chamseddine et al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed")
    _p("FLK_R0", "REAL32", 2.2, 0.5, 100.0, "m",
       "Flocking safety distance r0: the repulsion f(d^2) = (d^2 - r0^2)^-theta blows up at "
       "d = r0; at least two vehicle spans (r0_for_span)"),
    _p("FLK_R0SPAN", "REAL32", 2.5, 2.0, 10.0, "",
       "r0_for_span: r0 = this factor x the airframe tip-to-tip span (>= 2)"),
    _p("FLK_THETA", "REAL32", 1.5, 1.01, 5.0, "", "Flocking repulsion exponent theta (> 1)"),
    _p("FLK_KREP", "REAL32", 1.0, 0.0, 100.0, "",
       "Flocking repulsion gain K_rep on lambda_i sum f(d_ij^2)(x_i - x_j) (1 = the paper's)"),
    _p("FLK_KA", "REAL32", 1.0, 0.0, 20.0, "1/s",
       "Flocking alignment kernel gain k_a in a_ij = k_a / (1 + (d_ij/L_a)^2)^beta"),
    _p("FLK_BETA", "REAL32", 0.25, 0.0, 5.0, "", "Flocking alignment kernel exponent beta"),
    _p("FLK_ALEN", "REAL32", 1.0, 0.1, 1000.0, "m", "Flocking alignment kernel length L_a"),
    _p("FLK_HC", "REAL32", 2.0, 0.0, 20.0, "m/s^2",
       "Flocking formation-keeping attraction H_c toward the weighted healthy centroid q*"),
    _p("FLK_RK", "REAL32", 1.5, 0.6, 20.0, "",
       "Flocking formation radius R(n, r0) = FLK_RK r0 sqrt(n), n members with w > 0"),
    _p("FLK_R", "REAL32", 0.0, 0.0, 10000.0, "m",
       "Flocking fixed formation radius R (0 = R(n, r0) from FLK_RK)"),
    _p("FLK_RS", "REAL32", 2.2, 0.0, 1000.0, "m",
       "Flocking radius widening R_s per member with a momentary actuator fault (w = w*)"),
    _p("FLK_WSTAR", "REAL32", 0.5, 0.01, 0.99, "",
       "Flocking fault weight w* of a member with a momentary actuator fault (1 healthy, "
       "0 out of order)"),
    _p("FLK_AMAX", "REAL32", 4.0, 0.1, 30.0, "m/s^2",
       "Flocking acceleration bound (repulsion has first claim on it)"),
    _p("FLK_VMAX", "REAL32", 8.0, 0.1, 50.0, "m/s", "Flocking velocity setpoint bound"),
    _p("FLK_TLEAD", "REAL32", 0.5, 0.0, 10.0, "s",
       "Flocking velocity setpoint lead: v_sp = v + a T_lead"),
    _p("FLK_WL", "REAL32", 1.0, 0.0, 10.0, "",
       "Flocking virtual-leader (fleet goal) weight w_L"),
    _p("FLK_GKP", "REAL32", 0.3, 0.0, 10.0, "1/s",
       "Flocking rendezvous gain: leader velocity = FLK_GKP x (goal - q*), <= FLK_VMAX"),
    _p("FLK_RBL", "REAL32", 0.2, 0.0, 0.9, "",
       "Flocking formation term boundary layer: the attraction ramps from 0 at "
       "(1 - FLK_RBL) R_eff to H_c at R_eff (0 = the seed's step)"),
    _p("FLK_NSIG", "REAL32", 2.0, 0.0, 6.0, "",
       "Fleet navigation margin: the law's repulsion pole is r0 + FLK_NSIG sqrt(2) eph (eph "
       "the GNSS horizontal 1-sigma: two members' independent errors), so that D_min on truth "
       "stays above r0"),
    _p("FLK_RATE", "REAL32", 20.0, 1.0, 100.0, "Hz",
       "Fleet state publication rate (ftcstack/<fleet>/<sysid>/state)"),
    _p("FLK_LOSS_T", "REAL32", 1.0, 0.1, 10.0, "s",
       "FLEET mode: no fleet guidance for this long -> Hold (failsafe)"),
)

PARAM_BY_NAME: dict[str, Param] = {p.name: p for p in PARAMS}


def table_for(names: Iterable[str]) -> tuple[Param, ...]:
    """The table restricted to ``names``, in table order (MAVLink param_index order of a vehicle
    kind). Each vehicle kind exposes only the parameters its stack reads: its composition root
    builds its :class:`ParamStore` from ``table_for(declared_names(stage classes) + extras)``.
    An unknown name is an error (a stage declaring a parameter the table lacks)."""
    wanted = set(names)
    unknown = sorted(wanted - PARAM_BY_NAME.keys())
    if unknown:
        raise ValueError(f"parameters not in the table: {unknown}")
    return tuple(p for p in PARAMS if p.name in wanted)


def declared_names(stages: Iterable[Any]) -> tuple[str, ...]:
    """Every name in the ``PARAMS`` of ``stages`` (ParamStage classes or instances), each once,
    in order of first declaration."""
    seen: dict[str, None] = {}
    for stage in stages:
        for name in stage.PARAMS:
            seen.setdefault(name, None)
    return tuple(seen)


#: what a vehicle built on one of the papers' plants reads (its MAVLink endpoint: failure
#: injection, and the airframe id ground stations show); the papers' stacks take their settings
#: from the plant table (configs/plants/NAME.yaml), not from parameters
PLANT_VEHICLE_PARAMS: tuple[str, ...] = ("SYS_FAILURE_EN",)


def plant_vehicle_table() -> tuple[Param, ...]:
    """The parameter table of a plant vehicle (``ftcstack launch --airframe <plant>``)."""
    return table_for(PLANT_VEHICLE_PARAMS)


class ParamStore:
    """Values of one vehicle's parameters, with change callbacks (e.g. the commander re-reads)."""

    def __init__(self, table: tuple[Param, ...] = PARAMS) -> None:
        self.table = table
        self.by_name = {p.name: p for p in table}
        self.index_of = {p.name: i for i, p in enumerate(table)}
        self._values: dict[str, float] = {p.name: p.default for p in table}
        self._listeners: list[Callable[[str, float], None]] = []

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def __len__(self) -> int:
        return len(self.table)

    def get(self, name: str) -> float:
        return self._values[name]

    def set(self, name: str, value: float) -> str | None:
        """Set a value; returns None on success, else the reason it was refused (value kept)."""
        decl = self.by_name.get(name)
        if decl is None:
            return f"unknown parameter {name!r}"
        problem = decl.check(value)
        if problem:
            return problem
        value = int(value) if decl.type == "INT32" else float(value)
        self._values[name] = value
        for listener in self._listeners:
            listener(name, value)
        return None

    def on_change(self, listener: Callable[[str, float], None]) -> Callable[[], None]:
        """Call ``listener(name, value)`` after every accepted set; returns the function that
        removes it again (a rebuilt stack must not leave its old listeners behind)."""
        self._listeners.append(listener)

        def remove() -> None:
            if listener in self._listeners:
                self._listeners.remove(listener)
        return remove

    @property
    def listener_count(self) -> int:
        return len(self._listeners)

    def items(self) -> list[tuple[str, float]]:
        return [(p.name, self._values[p.name]) for p in self.table]

    # ------------------------------------------------------------------ files
    def load(self, path: str | Path) -> list[str]:
        """Load ``name: value`` pairs from a YAML params file. Returns the problems found (each
        naming the file and the parameter); good entries are applied, bad ones skipped."""
        p = Path(path)
        problems: list[str] = []
        try:
            data = yaml.safe_load(p.read_text()) or {}
        except (OSError, yaml.YAMLError) as err:
            return [f"{p}: cannot read params file: {err}"]
        if not isinstance(data, dict):
            return [f"{p}: expected a mapping of NAME: value"]
        for name, value in data.items():
            problem = self.set(str(name), value)
            if problem:
                problems.append(f"{p}: {problem}")
        return problems

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(dict(self.items()), sort_keys=False))


class ParamStage:
    """A stage that reads parameters: the one path by which a parameter reaches a stage.

    * ``PARAMS``: every parameter name the stage reads (all in the table);
    * ``configure(params)``: derive everything the stage uses from those values (thresholds,
      gains, coefficients) into ``self.settings``; called when the stage is built and again by
      the :class:`ParamRouter` whenever one of ``PARAMS`` changes. The only place a stage reads
      a parameter: no stage keeps the store, copies a value elsewhere or repeats a default;
    * ``derived_state()``: what ``configure`` derived, for comparison (the parameter-walk test
      checks that a changed parameter gives the state of a stage freshly built with it).

    Parameters flagged ``reboot_required`` are read in ``configure`` at build time only (the
    router does not pass their changes on).
    """

    PARAMS: ClassVar[tuple[str, ...]] = ()
    settings: Any = None

    def configure(self, params: Mapping[str, float]) -> None:
        raise NotImplementedError

    def derived_state(self) -> dict[str, Any]:
        s = self.settings
        if dataclasses.is_dataclass(s) and not isinstance(s, type):
            return dataclasses.asdict(s)
        return dict(s or {})


class ParamRouter:
    """Routes parameter changes of one :class:`ParamStore` to the stages that read them.

    The composition root (the autopilot, a plant vehicle) registers each stage under a role
    name; a change of a parameter calls ``configure`` of every stage that declares it (not for
    ``reboot_required`` ones). ``close()`` removes the router's listener from the store."""

    def __init__(self, store: "ParamStore") -> None:
        self.store = store
        self._stages: dict[str, ParamStage] = {}
        self._by_name: dict[str, list[ParamStage]] = {}
        self._remove = store.on_change(self._changed)

    def register(self, role: str, stage: ParamStage) -> ParamStage:
        unknown = [n for n in stage.PARAMS if n not in self.store]
        if unknown:
            raise ValueError(f"{role} ({type(stage).__name__}) reads parameters not in the "
                             f"table: {unknown}")
        if role in self._stages:
            raise ValueError(f"role {role!r} registered twice")
        self._stages[role] = stage
        for name in stage.PARAMS:
            if not self.store.by_name[name].reboot_required:
                self._by_name.setdefault(name, []).append(stage)
        return stage

    def unregister(self, role: str) -> None:
        """Stop routing to the stage of ``role`` (a fleet member leaving the stack)."""
        stage = self._stages.pop(role)
        for readers in self._by_name.values():
            if stage in readers:
                readers.remove(stage)

    def _changed(self, name: str, value: float) -> None:
        for stage in self._by_name.get(name, ()):
            stage.configure(self.store)

    def stages(self) -> dict[str, ParamStage]:
        """role -> stage, in registration order."""
        return dict(self._stages)

    def readers(self, name: str) -> list[str]:
        """The roles whose stage declares ``name``."""
        return [r for r, s in self._stages.items() if name in s.PARAMS]

    def close(self) -> None:
        self._remove()
        self._by_name.clear()


def markdown_table(table: tuple[Param, ...] = PARAMS) -> str:
    """A markdown table of ``table`` (docs/PARAMETERS.md), generated from the declarations."""
    lines = ["| name | type | default | min | max | unit | reboot | description |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for p in table:
        reboot = "yes" if p.reboot_required else ""
        lines.append(f"| {p.name} | {p.type} | {p.default:g} | {p.min:g} | {p.max:g} | {p.unit} "
                     f"| {reboot} | {p.description} |")
    return "\n".join(lines)


def parameters_page() -> str:
    """The whole of docs/PARAMETERS.md (``python -m ftcstack.params > docs/PARAMETERS.md``)."""
    return "\n".join([
        "# Parameters",
        "",
        "Generated from `ftcstack/params.py` (the one table behind the MAVLink param protocol) by "
        "`python -m ftcstack.params > docs/PARAMETERS.md`; `tests/unit/test_params.py` checks that "
        "this page matches it.",
        "",
        "A vehicle exposes only the parameters its stack reads (`table_for`): a multirotor the "
        "ones its stages declare, a vehicle built on one of the papers' plants the few of its "
        "MAVLink endpoint (below). *reboot* = read only when the stack is built: a PARAM_SET is "
        "stored and takes effect after MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN or a restart.",
        "",
        "## All parameters",
        "",
        markdown_table(PARAMS),
        "",
        "## Plant vehicles (the papers' plants)",
        "",
        markdown_table(plant_vehicle_table()),
        "",
    ])


if __name__ == "__main__":
    print(parameters_page(), end="")
