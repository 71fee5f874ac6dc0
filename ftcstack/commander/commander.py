"""The commander: arming, the mode state machine and the preflight checks of one multirotor,
composed with its parts (PX4's split):

* :mod:`~ftcstack.commander.navigator`: takeoff, hold, go-to, mission, orbit, Return, land,
  FLEET setpoints;
* :mod:`~ftcstack.commander.external`: Offboard and stick setpoints;
* :mod:`~ftcstack.commander.failsafe`: the table of failsafe conditions and actions;
* :mod:`~ftcstack.commander.land_detector`: the three-stage land detector (``LNDMC_*``).

It turns requests (MAVLink, the harness) into a :class:`~ftcstack.topics.TrajectorySetpoint`
each step. Requests return ``(accepted, reason)``. The parts share one
:class:`~ftcstack.commander.state.CommanderState`; each part is a
:class:`~ftcstack.params.ParamStage` (:meth:`Commander.param_stages`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ftcstack.commander.external import ExternalSetpoints
from ftcstack.commander.failsafe import LEVEL_NAMES, SEV_CRITICAL, SEV_WARNING, Decision, Failsafe
from ftcstack.commander.land_detector import LandDetector
from ftcstack.commander.navigator import Navigator
from ftcstack.commander.state import EXTERNAL_MODES, CommanderState
from ftcstack.commander.trajectory import MissionItem
from ftcstack.params import ParamStage
from ftcstack.topics import (AttitudeSetpoint, LandedState, NavState, StateEstimate,
                             TrajectorySetpoint, VehicleStatus)


def _part(part: str, attr: str) -> property:
    """An attribute of the facade that is ``self.<part>.<attr>`` (read and write)."""
    def get(self: "Commander") -> Any:
        return getattr(getattr(self, part), attr)

    def put(self: "Commander", value: Any) -> None:
        setattr(getattr(self, part), attr, value)
    return property(get, put)


@dataclass(frozen=True, slots=True)
class CommanderSettings:
    spoolup_s: float           # COM_SPOOLUP_TIME
    disarm_land_s: float       # COM_DISARM_LAND (< 0: never)
    disarm_preflight_s: float  # COM_DISARM_PRFLT (< 0: never)


class Commander(ParamStage):
    """Modes and behaviours of one multirotor (the facade over its parts)."""

    PARAMS: ClassVar[tuple[str, ...]] = ("COM_SPOOLUP_TIME", "COM_DISARM_LAND", "COM_DISARM_PRFLT")
    SEV_CRITICAL, SEV_WARNING = SEV_CRITICAL, SEV_WARNING
    LEVEL_NAMES = LEVEL_NAMES

    # the shared state
    armed = _part("_v", "armed")
    nav_state = _part("_v", "nav_state")
    landed_state = _part("_v", "landed_state")
    arm_time_us = _part("_v", "arm_time_us")
    takeoff_time_us = _part("_v", "takeoff_time_us")
    now_us = _part("_v", "now_us")
    events = _part("_v", "events")
    attitude_override = _part("_v", "attitude_override")
    failsafe = _part("_v", "failsafe")
    position_lost = _part("_v", "position_lost")
    degraded_landing = _part("_v", "degraded_landing")
    hover_thrust_n = _part("_v", "hover_thrust_n")
    _est = _part("_v", "est")
    _segment = _part("_v", "segment")
    _orbit = _part("_v", "orbit")
    _hold_pos = _part("_v", "hold_pos")
    _yaw_sp = _part("_v", "yaw_sp")
    _landing = _part("_v", "landing")
    # the navigator's
    mission = _part("navigator", "mission")
    mission_seq = _part("navigator", "mission_seq")
    mission_finished = _part("navigator", "mission_finished")
    home_ned_m = _part("navigator", "home_ned_m")
    cruise_speed_m_s = _part("navigator", "cruise_speed_m_s")
    reached = _part("navigator", "reached")
    # the failsafes'
    datalink_lost = _part("failsafes", "datalink_lost")
    fence_breached = _part("failsafes", "fence_breached")
    fence_check = _part("failsafes", "fence_check")
    battery_level = _part("failsafes", "battery_level")
    fltt_fired = _part("failsafes", "fltt_fired")
    time_to_home_estimate_s = _part("failsafes", "time_to_home_estimate_s")
    # the land detector's: the position controller ramps thrust down while it is set
    ground_contact = _part("land_detector", "ground_contact")

    def __init__(self, params: Mapping[str, float], hover_thrust_n: float) -> None:
        self._v = CommanderState(hover_thrust_n)
        self.navigator = Navigator(params, self._v)
        self.external = ExternalSetpoints(params, self._v)
        self.failsafes = Failsafe(params)
        self.land_detector = LandDetector(params)
        self._landed_since_us = -1
        #: FLEET mode (ftcstack.fleet.member): the autopilot says whether a fleet link is
        #: attached and feeds the law's guidance every fleet tick
        self.fleet_available = False
        self._fleet_engage_seen = 0
        self._fleet_engage_until_us = -1
        self.prearm_reason = "estimator not ready"
        #: reconfiguration state seen by :meth:`on_fault_state`
        self.attainable_mode = "full"
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = CommanderSettings(params["COM_SPOOLUP_TIME"], params["COM_DISARM_LAND"],
                                          params["COM_DISARM_PRFLT"])

    def param_stages(self) -> dict[str, ParamStage]:
        """The parts by role, for the composition root's ParamRouter."""
        return {"commander": self, "navigator": self.navigator, "external": self.external,
                "failsafe": self.failsafes, "land_detector": self.land_detector}

    def configure_all(self, params: Mapping[str, float]) -> None:
        """Configure every part from ``params`` (a commander used without a ParamRouter)."""
        for stage in self.param_stages().values():
            stage.configure(params)

    # ------------------------------------------------------------------ navigator requests
    def takeoff(self, altitude_m: float = float("nan")) -> tuple[bool, str]:
        return self.navigator.takeoff(altitude_m)

    def hold(self) -> tuple[bool, str]:
        return self.navigator.hold()

    def goto(self, pos_ned_m: np.ndarray, yaw_rad: float = float("nan"),
             speed_m_s: float = float("nan")) -> tuple[bool, str]:
        return self.navigator.goto(pos_ned_m, yaw_rad, speed_m_s)

    def orbit(self, centre_ned_m: np.ndarray, radius_m: float, speed_m_s: float) -> tuple[bool, str]:
        return self.navigator.orbit(centre_ned_m, radius_m, speed_m_s)

    def land(self) -> tuple[bool, str]:
        return self.navigator.land()

    def return_to_launch(self) -> tuple[bool, str]:
        return self.navigator.return_to_launch()

    def set_mission(self, items: list[MissionItem]) -> None:
        self.navigator.set_mission(items)

    def start_mission(self, first: int = 0) -> tuple[bool, str]:
        return self.navigator.start_mission(first)

    def set_current_mission_item(self, seq: int) -> tuple[bool, str]:
        return self.navigator.set_current_mission_item(seq)

    def cruise_speed(self) -> float:
        return self.navigator.cruise_speed()

    def landing_descent_speed(self, height_m: float) -> float:
        return self.navigator.landing_descent_speed(height_m)

    def landing_time_s(self, height_m: float) -> float:
        return self.navigator.landing_time_s(height_m)

    def time_to_home_s(self) -> float:
        """The navigator's time to return and land, kept for telemetry (NaN: none, the last
        value kept)."""
        t = self.navigator.time_to_home_s()
        if self._v.est is not None and np.all(np.isfinite(self._v.est.pos_ned_m)):
            self.failsafes.time_to_home_estimate_s = t
        return t

    def fleet_setpoint(self, guidance) -> None:  # noqa: ANN001 - topics.FleetGuidance
        """The fleet member's guidance (the autopilot's fleet task)."""
        self.navigator.fleet_guidance = guidance

    #: a member not yet able to enter FLEET (still climbing out) when an engage goal arrives
    #: enters it when it can, within this window, s
    FLEET_ENGAGE_WINDOW_S = 15.0
    #: modes a fleet goal's engage flag switches a flying member out of (into FLEET)
    _ENGAGE_FROM = frozenset({NavState.AUTO_LOITER, NavState.AUTO_MISSION, NavState.POSCTL,
                              NavState.OFFBOARD, NavState.ORBIT})

    def on_fleet_guidance(self, now_us: int, guidance) -> None:  # noqa: ANN001 - FleetGuidance
        """The fleet task's guidance: it feeds FLEET mode, and a new goal with the engage flag
        switches a flying member into FLEET (now, or when it can within the engage window)."""
        self.fleet_setpoint(guidance)
        if guidance.engage_seq != self._fleet_engage_seen:      # a new goal with the engage flag
            self._fleet_engage_seen = guidance.engage_seq
            self._fleet_engage_until_us = now_us + int(self.FLEET_ENGAGE_WINDOW_S * 1e6)
        if now_us > self._fleet_engage_until_us:
            return
        if self.nav_state == NavState.FLEET:
            self._fleet_engage_until_us = -1
        elif self.nav_state in self._ENGAGE_FROM and self.armed \
                and self.landed_state == LandedState.IN_AIR:
            self._fleet_engage_until_us = -1
            ok, why = self.set_mode(NavState.FLEET)
            if not ok:
                self.events.append(why)

    def offboard_setpoint(self, now_us: int, trajectory: TrajectorySetpoint | None = None,
                          attitude: AttitudeSetpoint | None = None) -> None:
        self.external.offboard_setpoint(now_us, trajectory, attitude)

    def manual_control(self, now_us: int, x: float, y: float, z: float, r: float) -> None:
        self.external.manual_control(now_us, x, y, z, r)

    # ------------------------------------------------------------------ prearm, arming
    def prearm_check(self) -> str:
        """'' when the vehicle may arm, else the reason (STATUSTEXT text)."""
        est = self._v.est
        if est is None or not est.valid:
            return "estimator not ready"
        if float(np.max(est.pos_std_m[:2])) > 3.0:
            return "horizontal position accuracy too low"
        if float(np.max(est.att_std_rad)) > math.radians(5.0):
            return "attitude not converged"
        return ""

    def arm(self, force: bool = False) -> tuple[bool, str]:
        """Arm (PX4 rules): prearm checks must pass and the mode must not be Mission, Return or
        Land, unless ``force`` (MAV_CMD_COMPONENT_ARM_DISARM param2 = 2989)."""
        v = self._v
        if v.armed:
            return True, ""
        if not force:
            reason = self.prearm_check()
            if reason:
                return False, f"Arming denied: {reason}"
            if v.nav_state in (NavState.AUTO_MISSION, NavState.AUTO_RTL, NavState.AUTO_LAND):
                return False, "Arming denied: switch to Hold or Takeoff first"
        elif v.est is None:
            return False, "Arming denied: no estimate yet"
        if v.landed_state != LandedState.ON_GROUND:
            return False, "Arming denied: not landed"
        v.armed = True
        v.arm_time_us = v.now_us
        v.hold_pos = self.navigator.pos()
        v.yaw_sp = float(v.est.euler_rad[2]) if v.est is not None else float("nan")
        v.segment = None
        v.event("Armed")
        return True, ""

    def kill(self) -> tuple[bool, str]:
        """Disarm now, flying or not (MAV_CMD_COMPONENT_ARM_DISARM param2 = 21196)."""
        if self._v.armed:
            self._v.event("Emergency disarm (kill)")
        return self.disarm(force=True)

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        v = self._v
        if not v.armed:
            return True, ""
        if not force and v.landed_state != LandedState.ON_GROUND:
            return False, "Disarming denied: not landed"
        v.armed = False
        v.arm_time_us = -1
        v.segment = None
        v.landing = False
        v.attitude_override = None
        v.event("Disarmed")
        return True, ""

    def spooling_up(self, now_us: int) -> bool:
        """True during COM_SPOOLUP_TIME after arming: the motors ramp to idle, no control."""
        return self._v.armed and now_us - self._v.arm_time_us < self.settings.spoolup_s * 1e6

    # ------------------------------------------------------------------ modes
    def set_mode(self, state: NavState) -> tuple[bool, str]:
        """Mode change request (MAV_CMD_DO_SET_MODE with PX4 main/sub modes)."""
        v, nav = self._v, self.navigator
        if state == v.nav_state:
            return True, ""
        flying = v.flying()
        if state == NavState.AUTO_LOITER:
            v.attitude_override = None
            return nav.hold()
        if state == NavState.AUTO_TAKEOFF:
            if v.armed:
                return nav.takeoff()
            v.nav_state = state
            return True, ""
        if state == NavState.AUTO_LAND:
            if not v.armed:
                v.nav_state = state
                return True, ""
            v.attitude_override = None
            return nav.land()
        if state == NavState.AUTO_RTL:
            if not flying:
                return False, "Return denied: not flying"
            return nav.return_to_launch()
        if state == NavState.AUTO_MISSION:
            if not nav.mission:
                return False, "Mission denied: no mission uploaded"
            if not flying:
                v.nav_state = state      # PX4: Mission can be selected on the ground
                nav.mission_seq = -1
                nav.mission_finished = False
                return True, ""
            v.attitude_override = None
            return nav.start_mission()
        if state == NavState.ORBIT:
            return False, "Orbit: send MAV_CMD_DO_ORBIT (centre, radius, speed)"
        if state == NavState.FLEET:
            return self._enter_fleet()
        if state == NavState.OFFBOARD:
            return self._enter_offboard()
        # a multicopter's Manual flies like Stabilized (PX4)
        if state in (NavState.POSCTL, NavState.ALTCTL, NavState.STABILIZED, NavState.MANUAL):
            v.nav_state = state
            v.segment = None
            v.landing = False
            if v.est is not None:
                v.hold_pos = nav.pos()
            return True, ""
        return False, f"Mode {state.name} not supported"

    def _enter_offboard(self) -> tuple[bool, str]:
        v, ext = self._v, self.external
        if ext.offboard_rx_us < 0 or \
                self.failsafes.offboard_lost(v.now_us, ext.offboard_rx_us) is not None:
            return False, "Offboard denied: no setpoints streaming"
        v.nav_state = NavState.OFFBOARD
        v.segment = None
        v.landing = False
        if v.landed_state == LandedState.LANDING:     # a landing taken over: flying
            v.landed_state = LandedState.IN_AIR
        v.hold_pos = self.navigator.current_reference() if v.est is not None else None
        v.event("Offboard mode")
        return True, ""

    def _fleet_fresh(self) -> bool:
        g = self.navigator.fleet_guidance
        return self.failsafes.fleet_fresh(self._v.now_us, None if g is None else g.timestamp_us)

    def _enter_fleet(self) -> tuple[bool, str]:
        """FLEET (OFFBOARD sub 1): only from flight, with a fleet link and a fresh guidance."""
        v = self._v
        if not self.fleet_available:
            return False, "Fleet denied: no fleet link (launch with --fleet)"
        if not (v.armed and v.landed_state == LandedState.IN_AIR):
            return False, "Fleet denied: not flying"
        if not self._fleet_fresh():
            return False, "Fleet denied: no fleet guidance (no position estimate)"
        if v.position_lost:
            return False, "Fleet denied: no position"
        self.navigator.enter_fleet()
        return True, ""

    # ------------------------------------------------------------------ failsafes
    def _failsafe(self, action: str, why: str) -> None:
        """Fly a failsafe action: hold, rtl (a Land when a Return is impossible) or land."""
        v, nav = self._v, self.navigator
        v.failsafe = why
        v.attitude_override = None
        if action == "hold":
            nav.hold()
        elif action == "rtl":
            ok, _ = nav.return_to_launch()
            if not ok:
                nav.land()
        elif action == "land":
            nav.land()

    def _apply(self, decision: Decision | None) -> bool:
        """Post the decision's event, then fly its action; True if there was a decision."""
        if decision is None:
            return False
        if decision.event is not None:
            self._v.event(decision.event)
        if decision.action:
            self._failsafe(decision.action, decision.reason)
        return True

    def set_datalink(self, lost: bool) -> None:
        """The MAVLink endpoint reports GCS heartbeat loss / regain (NAV_DLL_ACT)."""
        self._apply(self.failsafes.datalink(lost, self._v))

    def set_position_lost(self, now_us: int, lost: bool) -> None:
        """Sensor FDD: GPS lost / isolated (``lost``) or usable again; called every tick.

        In the air in an auto mode, without position: hold the altitude (baro) and the heading,
        damp the horizontal velocity to zero on the dead-reckoned estimate (attitude stays
        level), and land after COM_POS_LOSS_T (like PX4's position-loss failsafe). GPS back
        before the timeout: position control resumes, holding where the vehicle is."""
        v, fs = self._v, self.failsafes
        flying = v.flying()
        auto = v.nav_state not in EXTERNAL_MODES
        if lost == v.position_lost:
            if lost:
                self._apply(fs.position_timeout(now_us, v))
            return
        v.position_lost = lost
        if lost:
            fs.pos_lost_since_us = now_us
            if flying:
                v.event(f"GPS lost: holding altitude, landing in "
                        f"{fs.settings.position_loss_s:.0f} s")
                if auto and not v.landing:
                    self.navigator.hold()        # stop the segment, altitude held from here
            return
        fs.pos_lost_since_us = -1
        if flying:
            v.event("GPS regained: position control resumed")
            if auto and not v.landing and v.est is not None:
                self.navigator.hold()
                v.hold_pos = self.navigator.pos()   # hold where it is now, not where it was

    def dftc_check(self, now_us: int, min_time_s: float) -> None:
        """The DFTC task abort on the minimum-time indicator (see Failsafe.dftc)."""
        self._apply(self.failsafes.dftc(now_us, min_time_s, self._v))

    def battery_check(self, now_us: int, health) -> None:  # noqa: ANN001 - topics.BatteryHealth
        """Battery and remaining-flight-time failsafes for each new BatteryHealth (see
        Failsafe.battery)."""
        self._v.now_us = now_us
        for decision in self.failsafes.battery(now_us, health, self._v, self.time_to_home_s):
            self._apply(decision)

    def on_fault_state(self, now_us: int, report, attainable) -> None:  # noqa: ANN001
        """React to the post-fault attainable set (:class:`~ftcstack.topics.AttainableSet`,
        computed from the FDD's accepted effectiveness; ``report`` is the
        :class:`~ftcstack.topics.FaultReport`; either may be None). Events (STATUSTEXT) on each
        change of what is attainable, e.g. "yaw control given up"; when only relaxed hover is
        left or nothing can hold the vehicle, land as gently as the remaining authority allows
        and say so; yaw given up lands too when CA_DEG_ACT = 1; otherwise the mission goes on.
        The per-motor events are the actuator FDD's."""
        if attainable is None or attainable.mode == self.attainable_mode:
            return
        v = self._v
        old, mode = self.attainable_mode, attainable.mode
        self.attainable_mode = mode
        lost = ", ".join(str(i + 1) for i in np.flatnonzero(attainable.dead).tolist())
        who = f"motor {lost} lost" if lost else "actuators degraded"
        if mode == "full":
            v.event(f"full control available (was {old})")
            return
        text, land = self.failsafes.degraded(mode, who, v.flying())
        v.event(text)
        if land and not v.landing:
            v.degraded_landing = True
            v.deg_land_us = now_us
            self.navigator.land()

    # ------------------------------------------------------------------ step
    def update_estimate(self, now_us: int, est: StateEstimate) -> None:
        v = self._v
        v.now_us = now_us
        v.est = est
        self.prearm_reason = self.prearm_check() if not v.armed else ""

    def step(self, now_us: int, est: StateEstimate, thrust_n: float) -> TrajectorySetpoint | None:
        """Advance the behaviours; ``thrust_n`` is the last collective thrust demand (land
        detector). Returns the setpoint, or None when no control is wanted: disarmed (motors
        stopped) or armed on the ground (motors at idle); :attr:`armed` tells which."""
        v = self._v
        self.update_estimate(now_us, est)
        if not v.armed:
            return None
        self._update_landed(now_us, est, thrust_n)
        if not v.armed or self.spooling_up(now_us):
            return None
        if v.landed_state == LandedState.ON_GROUND and v.nav_state in EXTERNAL_MODES:
            return self._lift_off_if_asked(now_us, est)
        if v.landed_state == LandedState.ON_GROUND and v.nav_state != NavState.AUTO_TAKEOFF:
            return None  # landed (or armed and idle): motors idle, no control
        if v.landed_state == LandedState.TAKEOFF and v.nav_state in EXTERNAL_MODES \
                and -(est.pos_ned_m[2] - self.navigator.home_ned_m[2]) > 1.0:
            v.landed_state = LandedState.IN_AIR       # off the ground under external control
        # the mode as it was when the reference was taken decides what is flown
        pos_sp, vel_sp, acc_sp, state = self.navigator.reference(now_us, est)
        self._apply(self.failsafes.geofence(est.pos_ned_m, self.navigator.home_ned_m, v))
        if state == NavState.OFFBOARD:
            return self._offboard_step(now_us, est)
        if state == NavState.FLEET:
            return self._fleet_step(now_us, est)
        # a multicopter's Manual flies like Stabilized (PX4)
        if state in (NavState.POSCTL, NavState.ALTCTL, NavState.STABILIZED, NavState.MANUAL):
            return self.external.manual_step(now_us, est)
        v.attitude_override = None
        return TrajectorySetpoint(now_us, pos_sp, vel_sp, acc_sp, v.yaw_sp, 0.0)

    def _offboard_step(self, now_us: int, est: StateEstimate) -> TrajectorySetpoint | None:
        if self._apply(self.failsafes.offboard_lost(now_us, self.external.offboard_rx_us)):
            return self.step(now_us, est, self._v.hover_thrust_n)
        return self.external.offboard_step(now_us, est)

    def _fleet_step(self, now_us: int, est: StateEstimate) -> TrajectorySetpoint | None:
        if not self._fleet_fresh() or self._v.position_lost:
            self._apply(self.failsafes.fleet_lost(self._v.position_lost))
            return self.step(now_us, est, self._v.hover_thrust_n)
        return self.navigator.fleet_step(now_us, est)

    def _lift_off_if_asked(self, now_us: int, est: StateEstimate) -> TrajectorySetpoint | None:
        """Armed on the ground in Offboard or a manual mode: stay idle until the setpoint asks
        to climb (upward velocity, a position above, or more than hover thrust), then fly it
        (PX4 takes off the same way in these modes)."""
        v = self._v
        sp = self._offboard_step(now_us, est) if v.nav_state == NavState.OFFBOARD \
            else self.external.manual_step(now_us, est)
        if sp is None or v.nav_state not in EXTERNAL_MODES:
            return sp                                  # a failsafe changed the mode
        att = v.attitude_override
        climb = (att is not None and att.thrust_n > 1.05 * v.hover_thrust_n) or \
            (att is None and ((math.isfinite(sp.vel_ned_m_s[2]) and sp.vel_ned_m_s[2] < -0.1)
                              or (math.isfinite(sp.pos_ned_m[2])
                                  and sp.pos_ned_m[2] < est.pos_ned_m[2] - 0.3)))
        if not climb:
            v.attitude_override = None
            return None
        v.landed_state = LandedState.TAKEOFF
        if v.takeoff_time_us < 0:
            v.takeoff_time_us = now_us
        v.event("Takeoff (external control)")
        return sp

    def _update_landed(self, now_us: int, est: StateEstimate, thrust_n: float) -> None:
        """Run the land detector while descending (a landing, or an external setpoint asking
        down), then auto-disarm after COM_DISARM_LAND on the ground (COM_DISARM_PRFLT when
        it never took off)."""
        v, s = self._v, self.settings
        external_descent = v.nav_state in EXTERNAL_MODES and v.descent_demanded
        if v.landed_state in (LandedState.LANDING, LandedState.IN_AIR) \
                and (v.landing or external_descent):
            if self.land_detector.update(now_us, est, thrust_n, v.hover_thrust_n):
                v.landed_state = LandedState.ON_GROUND
                self._landed_since_us = now_us
                v.event("Landing detected")
                self.navigator.landed()
        else:
            self.land_detector.reset()
        if v.landed_state == LandedState.ON_GROUND:
            delay = s.disarm_land_s if v.takeoff_time_us >= 0 else s.disarm_preflight_s
            since = self._landed_since_us if self._landed_since_us >= 0 else v.arm_time_us
            if delay >= 0 and since >= 0 and now_us - since >= delay * 1e6 \
                    and v.nav_state != NavState.AUTO_TAKEOFF:
                self.disarm()
                v.nav_state = NavState.AUTO_LOITER
                self._landed_since_us = -1

    def status(self, now_us: int) -> VehicleStatus:
        v, nav = self._v, self.navigator
        return VehicleStatus(now_us, v.armed, v.nav_state, v.landed_state, nav.mission_seq,
                             nav.mission_finished, v.arm_time_us, v.takeoff_time_us,
                             self.prearm_reason == "", self.prearm_reason)
