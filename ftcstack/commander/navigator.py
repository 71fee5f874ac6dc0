"""The navigator: the auto behaviours of a multirotor (PX4's navigator): takeoff, hold, go-to,
mission, orbit, Return, land, and the FLEET mode's setpoints.

Each behaviour flies :class:`~ftcstack.commander.trajectory.Segment` s (trapezoidal speed
profile) or an :class:`~ftcstack.commander.trajectory.Orbit`. Landing descends at a velocity
setpoint (position z not controlled) along PX4's landing profile until the land detector ends
it. It reads and writes the commander's shared
:class:`~ftcstack.commander.state.CommanderState`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ftcstack.commander.land_detector import GROUND_CONTACT_US
from ftcstack.commander.state import EXTERNAL_MODES, CommanderState
from ftcstack.commander.trajectory import (ORBIT_RADIUS_MAX_M, ORBIT_SPEED_MAX_M_S, MissionItem,
                                           Orbit, Segment, orbit_step, trapezoid_s)
from ftcstack.params import ParamStage
from ftcstack.topics import FleetGuidance, LandedState, NavState, StateEstimate, TrajectorySetpoint


@dataclass(frozen=True, slots=True)
class NavigatorSettings:
    takeoff_alt_m: float       # MIS_TAKEOFF_ALT
    takeoff_speed_m_s: float   # MPC_TKO_SPEED
    acc_vert_m_s2: float       # MPC_ACC_VERT
    acc_hor_m_s2: float        # MPC_ACC_HOR
    spoolup_s: float           # COM_SPOOLUP_TIME
    cruise_m_s: float          # MPC_XY_CRUISE
    climb_m_s: float           # MPC_Z_V_AUTO_UP
    rtl_alt_m: float           # RTL_RETURN_ALT
    acceptance_m: float        # NAV_ACC_RAD
    deg_hold_s: float          # CA_DEG_HOLD_S
    deg_ramp_s: float          # CA_DEG_RAMP_S
    descent_m_s: float         # MPC_Z_V_AUTO_DN
    land_m_s: float            # MPC_LAND_SPEED
    crawl_m_s: float           # MPC_LAND_CRWL
    land_alt1_m: float         # MPC_LAND_ALT1
    land_alt2_m: float         # MPC_LAND_ALT2
    land_alt3_m: float         # MPC_LAND_ALT3
    land_trigger_s: float      # LNDMC_TRIG_TIME (the land detector's last stage)


class Navigator(ParamStage):
    """Auto behaviours. Requests return ``(accepted, reason)``."""

    PARAMS: ClassVar[tuple[str, ...]] = (
        "MIS_TAKEOFF_ALT", "MPC_TKO_SPEED", "MPC_ACC_VERT", "MPC_ACC_HOR", "COM_SPOOLUP_TIME",
        "MPC_XY_CRUISE", "MPC_Z_V_AUTO_UP", "RTL_RETURN_ALT", "NAV_ACC_RAD", "CA_DEG_HOLD_S",
        "CA_DEG_RAMP_S", "MPC_Z_V_AUTO_DN", "MPC_LAND_SPEED", "MPC_LAND_CRWL", "MPC_LAND_ALT1",
        "MPC_LAND_ALT2", "MPC_LAND_ALT3", "LNDMC_TRIG_TIME")

    def __init__(self, params: Mapping[str, float], state: CommanderState) -> None:
        self.v = state
        self.mission: list[MissionItem] = []
        self.mission_seq = -1
        self.mission_finished = False
        self._mission_hold_until_us = -1
        self.home_ned_m = np.zeros(3)
        self.cruise_speed_m_s = float("nan")   # DO_CHANGE_SPEED override; NaN = MPC_XY_CRUISE
        self.reached: list[int] = []           # mission items reached (MISSION_ITEM_REACHED)
        self.rtl_phase = ""
        self.mission_after_takeoff = -1
        self.mission_start_seq = 0
        self._seq_after_jump = -1
        self.reached_on_landing = -1      # a mission LAND item, reported reached at touchdown
        self.fleet_guidance: FleetGuidance | None = None
        self.fleet_alt_d = float("nan")   # local down held in FLEET (set at entry)
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = NavigatorSettings(*(params[n] for n in self.PARAMS))

    # ------------------------------------------------------------------ helpers
    def pos(self) -> np.ndarray:
        assert self.v.est is not None
        return self.v.est.pos_ned_m.copy()

    def start_segment(self, target: np.ndarray, speed: float, accel: float) -> None:
        v = self.v
        v.landing = False
        v.segment = Segment(v.now_us, self.current_reference(), np.asarray(target, float),
                            float(speed), float(accel))
        v.hold_pos = np.asarray(target, float).copy()

    def current_reference(self) -> np.ndarray:
        """Where the setpoint is now: the running segment's point, else the held position."""
        v = self.v
        seg = v.segment
        if seg is not None:
            s, _, _ = seg.profile((v.now_us - seg.start_us) * 1e-6)
            length = seg.length_m
            if length > 1e-9:
                return seg.p0 + (seg.p1 - seg.p0) * (s / length)
            return seg.p1.copy()
        if v.hold_pos is not None and np.all(np.isfinite(v.hold_pos)):
            return v.hold_pos.copy()
        return self.pos()

    def cruise_speed(self) -> float:
        return self.cruise_speed_m_s if math.isfinite(self.cruise_speed_m_s) \
            else self.settings.cruise_m_s

    # ------------------------------------------------------------------ behaviours
    def takeoff(self, altitude_m: float = float("nan")) -> tuple[bool, str]:
        """Climb to ``altitude_m`` above home (NaN = MIS_TAKEOFF_ALT), then hold."""
        v, s = self.v, self.settings
        if not v.armed:
            return False, "Takeoff denied: not armed"
        if v.landed_state not in (LandedState.ON_GROUND, LandedState.TAKEOFF):
            return False, "Takeoff denied: already flying"
        alt = s.takeoff_alt_m if not math.isfinite(altitude_m) else altitude_m
        p0 = self.pos()
        target = np.array([p0[0], p0[1], self.home_ned_m[2] - alt])
        v.hold_pos = p0
        v.segment = None
        self.start_segment(target, s.takeoff_speed_m_s, s.acc_vert_m_s2)
        # the climb starts once the motors have spooled up (PX4 COM_SPOOLUP_TIME)
        spooled = v.arm_time_us + int(s.spoolup_s * 1e6)
        seg = v.segment
        if seg is not None and spooled > v.now_us:
            v.segment = Segment(spooled, seg.p0, seg.p1, seg.speed_m_s, seg.accel_m_s2)
        v.nav_state = NavState.AUTO_TAKEOFF
        v.landed_state = LandedState.TAKEOFF
        v.takeoff_time_us = v.now_us
        v.event(f"Takeoff to {alt:.1f} m")
        return True, ""

    def hold(self) -> tuple[bool, str]:
        """Hold the current position (PX4 AUTO_LOITER, 'Hold')."""
        v = self.v
        if v.est is not None and v.armed and v.landed_state != LandedState.ON_GROUND:
            v.hold_pos = self.current_reference() if v.segment is None else self.pos()
            v.segment = None
            if v.landed_state in (LandedState.TAKEOFF, LandedState.LANDING):
                v.landed_state = LandedState.IN_AIR
        v.nav_state = NavState.AUTO_LOITER
        v.landing = False
        self.mission_after_takeoff = -1
        v.attitude_override = None
        return True, ""

    def goto(self, pos_ned_m: np.ndarray, yaw_rad: float = float("nan"),
             speed_m_s: float = float("nan")) -> tuple[bool, str]:
        """Fly a straight line to ``pos_ned_m`` (NaN components keep the current one), then hold."""
        v = self.v
        if not v.armed or v.landed_state == LandedState.ON_GROUND:
            return False, "Go-to denied: not flying"
        target = np.asarray(pos_ned_m, float).copy()
        ref = self.current_reference()
        target = np.where(np.isfinite(target), target, ref)
        speed = speed_m_s if math.isfinite(speed_m_s) and speed_m_s > 0 else self.cruise_speed()
        self.start_segment(target, speed, self.settings.acc_hor_m_s2)
        if math.isfinite(yaw_rad):
            v.yaw_sp = yaw_rad
        v.nav_state = NavState.AUTO_LOITER
        if v.landed_state in (LandedState.TAKEOFF, LandedState.LANDING):
            v.landed_state = LandedState.IN_AIR   # a takeoff / landing taken over: flying
        return True, ""

    def orbit(self, centre_ned_m: np.ndarray, radius_m: float, speed_m_s: float) -> tuple[bool, str]:
        """Orbit (PX4 MAV_CMD_DO_ORBIT): fly to the nearest point of the circle of
        ``radius_m`` about ``centre_ned_m`` (N, E; D = the orbit's height, NaN = the present),
        then round it at ``speed_m_s`` (> 0 clockwise seen from above, < 0 anticlockwise)."""
        v = self.v
        if not (v.armed and v.landed_state != LandedState.ON_GROUND):
            return False, "Orbit denied: not flying"
        if v.est is None or not v.est.valid or v.position_lost:
            return False, "Orbit denied: no position estimate"
        c = np.asarray(centre_ned_m, float)
        r, sp = float(radius_m), float(speed_m_s)
        if not (c.shape == (3,) and np.all(np.isfinite(c[:2])) and math.isfinite(r)
                and 1.0 <= r <= ORBIT_RADIUS_MAX_M and math.isfinite(sp)
                and 0.0 < abs(sp) <= ORBIT_SPEED_MAX_M_S):
            return False, (f"Orbit denied: radius {r:g} m (1..{ORBIT_RADIUS_MAX_M:g}) and speed "
                           f"{sp:g} m/s (0 < |v| <= {ORBIT_SPEED_MAX_M_S:g}) needed")
        ref = self.current_reference()
        down = float(c[2]) if math.isfinite(c[2]) else float(ref[2])
        th = math.atan2(float(ref[1] - c[1]), float(ref[0] - c[0]))
        if math.hypot(float(ref[0] - c[0]), float(ref[1] - c[1])) < 1e-6:
            th = 0.0
        entry = np.array([c[0] + r * math.cos(th), c[1] + r * math.sin(th), down])
        v.attitude_override = None
        self.start_segment(entry, self.cruise_speed(), self.settings.acc_hor_m_s2)
        v.orbit = Orbit(c[:2].copy(), r, sp, down, th)
        v.nav_state = NavState.ORBIT
        v.event(f"Orbit: radius {r:.0f} m at {abs(sp):.1f} m/s "
                f"{'clockwise' if sp > 0 else 'anticlockwise'}")
        return True, ""

    def land(self) -> tuple[bool, str]:
        v = self.v
        if not v.armed:
            return False, "Land denied: not armed"
        v.hold_pos = self.current_reference()
        v.segment = None
        v.landing = True
        v.nav_state = NavState.AUTO_LAND
        if v.landed_state != LandedState.ON_GROUND:
            v.landed_state = LandedState.LANDING
        v.event("Landing")
        return True, ""

    def return_to_launch(self) -> tuple[bool, str]:
        """PX4 Return: climb to RTL_RETURN_ALT above home (if lower), fly home, land."""
        v, s = self.v, self.settings
        if not v.armed or v.landed_state == LandedState.ON_GROUND:
            return False, "RTL denied: not flying"
        ref = self.current_reference()
        alt = max(s.rtl_alt_m, -(ref[2] - self.home_ned_m[2]))
        v.nav_state = NavState.AUTO_RTL
        v.attitude_override = None
        climb = np.array([ref[0], ref[1], self.home_ned_m[2] - alt])
        if climb[2] < ref[2] - 0.1:
            self.rtl_phase = "climb"
            self.start_segment(climb, s.climb_m_s, s.acc_vert_m_s2)
        else:
            self.rtl_phase = "return"
            self.start_segment(np.array([self.home_ned_m[0], self.home_ned_m[1], ref[2]]),
                               self.cruise_speed(), s.acc_hor_m_s2)
        v.event("Returning to launch")
        return True, ""

    # ------------------------------------------------------------------ mission
    def set_mission(self, items: list[MissionItem]) -> None:
        self.mission = list(items)
        self.mission_seq = -1
        self.mission_finished = False
        self.mission_after_takeoff = -1
        self.mission_start_seq = 0

    def start_mission(self, first: int = 0) -> tuple[bool, str]:
        """Fly the mission from item ``first``. Armed on the ground, the vehicle first takes
        off (to the first NAV_TAKEOFF item's altitude, else MIS_TAKEOFF_ALT), as PX4 does."""
        v = self.v
        if not self.mission:
            return False, "Mission denied: no mission"
        if not v.armed:
            return False, "Mission denied: not armed"
        if first == 0 and self.mission_start_seq > 0:
            first = self.mission_start_seq          # MISSION_SET_CURRENT before the start
        self.mission_start_seq = 0
        first = max(0, min(int(first), len(self.mission) - 1))
        self.mission_finished = False
        self.reached.clear()
        if v.landed_state == LandedState.ON_GROUND:
            alt = float("nan")
            for item in self.mission[first:]:
                if item.kind == "takeoff" and math.isfinite(item.pos_ned_m[2]):
                    alt = -(item.pos_ned_m[2] - self.home_ned_m[2])
                    break
                if item.kind == "waypoint":
                    break
            ok, why = self.takeoff(alt)
            if not ok:
                return False, why.replace("Takeoff", "Mission")
            self.mission_after_takeoff = first
            v.nav_state = NavState.AUTO_MISSION
            self.mission_seq = first
            return True, ""
        v.nav_state = NavState.AUTO_MISSION
        self.mission_seq = first - 1
        self.next_mission_item()
        return True, ""

    def set_current_mission_item(self, seq: int) -> tuple[bool, str]:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: continue the mission from ``seq``."""
        v = self.v
        if not 0 <= seq < len(self.mission):
            return False, "Set current: no such mission item"
        if v.nav_state == NavState.AUTO_MISSION and v.armed \
                and v.landed_state in (LandedState.IN_AIR, LandedState.LANDING):
            if v.landed_state == LandedState.LANDING:
                v.landed_state = LandedState.IN_AIR
            self.mission_finished = False
            self.mission_seq = -1                   # not reached: jumped over
            self._seq_after_jump = seq
            self.next_mission_item()
        else:
            self.mission_seq = seq
            self.mission_start_seq = seq
        return True, ""

    def next_mission_item(self) -> None:
        v = self.v
        if 0 <= self.mission_seq < len(self.mission):
            self.reached.append(self.mission_seq)
        if self._seq_after_jump >= 0:
            self.mission_seq, self._seq_after_jump = self._seq_after_jump, -1
        else:
            self.mission_seq += 1
        if self.mission_seq >= len(self.mission):
            self.mission_finished = True
            self.mission_seq = len(self.mission) - 1
            v.event("Mission finished")
            v.nav_state = NavState.AUTO_LOITER
            return
        item = self.mission[self.mission_seq]
        self._mission_hold_until_us = -1
        kind = item.kind
        if kind == "noop":            # camera/gimbal item of a vehicle without a payload
            self.next_mission_item()
            return
        if kind == "speed":
            if math.isfinite(item.speed_m_s) and item.speed_m_s > 0:
                self.cruise_speed_m_s = item.speed_m_s
            self.next_mission_item()
            return
        if kind == "rtl":
            self.mission_finished = True
            self.reached.append(self.mission_seq)
            self.return_to_launch()
            return
        self._fly_item(item)

    def _fly_item(self, item: MissionItem) -> None:
        """Start the segment of a takeoff or position item."""
        v, s = self.v, self.settings
        ref = self.current_reference()
        target = np.array(item.pos_ned_m, float)
        target = np.where(np.isfinite(target), target, ref)
        if math.isfinite(item.yaw_rad):
            v.yaw_sp = item.yaw_rad
        if item.kind == "takeoff":
            # climb straight up to the item's altitude (PX4 ignores its lat/lon in flight)
            self.start_segment(np.array([ref[0], ref[1], target[2]]), s.takeoff_speed_m_s,
                               s.acc_vert_m_s2)
            return
        speed = item.speed_m_s if math.isfinite(item.speed_m_s) else self.cruise_speed()
        self.start_segment(target, speed, s.acc_hor_m_s2)

    def mission_item_done(self, now_us: int) -> None:
        """The item's segment has ended: land / hold / go on."""
        v = self.v
        item = self.mission[self.mission_seq]
        if item.kind == "land":
            self.mission_finished = True
            self.reached_on_landing = self.mission_seq    # reported at touchdown (PX4)
            self.land()
            v.nav_state = NavState.AUTO_MISSION  # PX4 stays in Mission while landing
            return
        if self._mission_hold_until_us < 0:
            # reached once the vehicle (estimate) is within the acceptance radius of the item
            if item.kind in ("waypoint", "loiter_time") and v.est is not None \
                    and v.hold_pos is not None:
                acc = item.acceptance_m if math.isfinite(item.acceptance_m) and item.acceptance_m > 0 \
                    else self.settings.acceptance_m
                d = v.est.pos_ned_m - v.hold_pos
                if math.hypot(d[0], d[1]) > acc or abs(d[2]) > max(1.0, acc):
                    return
            self._mission_hold_until_us = now_us + int(item.hold_s * 1e6)
        if now_us >= self._mission_hold_until_us:
            self.next_mission_item()

    def landed(self) -> None:
        """Touchdown: a mission LAND item is reached now."""
        if self.reached_on_landing >= 0:
            self.reached.append(self.reached_on_landing)
            self.reached_on_landing = -1

    # ------------------------------------------------------------------ fleet
    def enter_fleet(self) -> None:
        """FLEET (OFFBOARD sub 1): the flocking law flies the vehicle horizontally, the altitude
        is held at the entry height or the fleet goal's."""
        v = self.v
        ref = self.current_reference() if v.est is not None else np.full(3, np.nan)
        self.fleet_alt_d = float(ref[2]) if math.isfinite(ref[2]) else float(self.pos()[2])
        v.nav_state = NavState.FLEET
        v.segment = None
        v.landing = False
        v.orbit = None
        v.attitude_override = None
        v.event("Fleet mode")

    def fleet_step(self, now_us: int, est: StateEstimate) -> TrajectorySetpoint:
        """The fleet guidance (velocity + acceleration feed-forward) at the held altitude."""
        v, g = self.v, self.fleet_guidance
        assert g is not None
        alt = g.alt_sp_d_m if math.isfinite(g.alt_sp_d_m) else self.fleet_alt_d
        v.descent_demanded = False
        vel = np.array([g.vel_sp_ned_m_s[0], g.vel_sp_ned_m_s[1], 0.0])
        acc = np.array([g.accel_ned_m_s2[0], g.accel_ned_m_s2[1], 0.0])
        v.hold_pos = np.array([est.pos_ned_m[0], est.pos_ned_m[1], alt])
        return TrajectorySetpoint(now_us, np.array([np.nan, np.nan, alt]), vel, acc,
                                  v.yaw_sp, 0.0)

    # ------------------------------------------------------------------ step
    def reference(self, now_us: int, est: StateEstimate
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, NavState]:
        """The auto reference at ``now_us``: the segment (its end starts what comes next),
        the orbit, the landing descent, without position only the vertical; a finished
        mission item moves the mission on. Also the mode once the segment's end is handled
        (the mode whose setpoint is flown this step)."""
        v = self.v
        pos_sp = self.current_reference()
        vel_sp = np.zeros(3)
        acc_sp = np.zeros(3)
        seg = v.segment
        if seg is not None:
            t = (now_us - seg.start_us) * 1e-6
            s, sv, a = seg.profile(t)
            length = seg.length_m
            if length > 1e-9:
                d = (seg.p1 - seg.p0) / length
                vel_sp = d * sv
                acc_sp = d * a
            if t >= seg.duration_s():
                v.segment = None
                v.hold_pos = seg.p1.copy()
                self._on_segment_done()
        state = v.nav_state
        if v.orbit is not None:
            if state != NavState.ORBIT:
                v.orbit = None
            elif v.segment is None and not v.landing:
                pos_sp, vel_sp, acc_sp = orbit_step(v.orbit, now_us, self.settings.acc_hor_m_s2)
                v.hold_pos = pos_sp.copy()       # a mode change holds where the orbit is
        if v.landing:
            descent = self.landing_descent_speed(-(est.pos_ned_m[2] - self.home_ned_m[2]))
            if v.degraded_landing:
                descent *= self._degraded_descent_factor(now_us)
            pos_sp = np.array([pos_sp[0], pos_sp[1], np.nan])
            vel_sp = np.array([0.0, 0.0, descent])
            acc_sp = np.zeros(3)
        if v.position_lost and state not in EXTERNAL_MODES:
            # no position: horizontal velocity damped to zero on the estimate, altitude held
            pos_sp = np.array([np.nan, np.nan, pos_sp[2]])
            vel_sp = np.array([0.0, 0.0, vel_sp[2]])
            acc_sp = np.array([0.0, 0.0, acc_sp[2]])
        if state == NavState.AUTO_MISSION and v.segment is None and not self.mission_finished \
                and 0 <= self.mission_seq < len(self.mission):
            self.mission_item_done(now_us)
        return pos_sp, vel_sp, acc_sp, state

    def _on_segment_done(self) -> None:
        v = self.v
        if v.nav_state == NavState.AUTO_TAKEOFF or (v.nav_state == NavState.AUTO_MISSION
                                                    and self.mission_after_takeoff >= 0):
            v.landed_state = LandedState.IN_AIR
            v.event("Takeoff complete")
            if self.mission_after_takeoff >= 0:
                first = self.mission_after_takeoff
                self.mission_after_takeoff = -1
                v.nav_state = NavState.AUTO_MISSION
                self.mission_seq = first - 1
                # a leading takeoff item is done by the takeoff just flown
                if self.mission[first].kind == "takeoff":
                    self.mission_seq = first       # next_mission_item reports it reached
                self.next_mission_item()
            else:
                v.nav_state = NavState.AUTO_LOITER
        elif v.nav_state == NavState.AUTO_RTL:
            if self.rtl_phase == "climb":
                self.rtl_phase = "return"
                ref = self.current_reference()
                self.start_segment(np.array([self.home_ned_m[0], self.home_ned_m[1], ref[2]]),
                                   self.cruise_speed(), self.settings.acc_hor_m_s2)
            else:
                self.rtl_phase = ""
                self.land()
                v.nav_state = NavState.AUTO_RTL   # PX4 reports Return until disarmed

    # ------------------------------------------------------------------ landing profile
    def _degraded_descent_factor(self, now_us: int) -> float:
        """A degraded landing (authority lost) first stops the vertical motion for
        CA_DEG_HOLD_S (the reconfigured vehicle settles: a quad in relaxed hover needs its full
        thrust to spin up and right itself), then ramps the descent speed in over
        CA_DEG_RAMP_S: the factor in [0, 1] on the landing profile's speed."""
        t = (now_us - self.v.deg_land_us) * 1e-6 - self.settings.deg_hold_s
        if t <= 0.0:
            return 0.0
        ramp = self.settings.deg_ramp_s
        return 1.0 if t >= ramp else t / ramp

    def landing_descent_speed(self, height_m: float) -> float:
        """PX4's landing profile: MPC_Z_V_AUTO_DN above MPC_LAND_ALT1, blending down to
        MPC_LAND_SPEED at MPC_LAND_ALT2, then MPC_LAND_CRWL below MPC_LAND_ALT3 (here from the
        estimated height above home: there is no distance sensor)."""
        s = self.settings
        fast, slow, crawl = s.descent_m_s, s.land_m_s, s.crawl_m_s
        alt1, alt2, alt3 = s.land_alt1_m, s.land_alt2_m, s.land_alt3_m
        if height_m < alt3:
            return min(crawl, slow)
        if height_m < alt2 or alt1 <= alt2:
            return slow if height_m < alt1 else fast
        if height_m < alt1:
            f = (height_m - alt2) / (alt1 - alt2)
            return slow + f * (max(fast, slow) - slow)
        return max(fast, slow)

    def landing_time_s(self, height_m: float) -> float:
        """Time of the landing descent from ``height_m`` above home to touchdown:
        t = integral dh / v(h) over :meth:`landing_descent_speed` (piecewise constant or linear
        in h between MPC_LAND_ALT3/2/1, each piece integrated exactly: ln(v1/v0) / (dv/dh) on
        the blend), plus the land detector (0.35 s ground contact + LNDMC_TRIG_TIME)."""
        s = self.settings
        h_top = max(0.0, float(height_m))
        cuts = sorted({0.0, h_top, *(min(h_top, max(0.0, a))
                                     for a in (s.land_alt1_m, s.land_alt2_m, s.land_alt3_m))})
        t = 0.0
        for h0, h1 in zip(cuts[:-1], cuts[1:]):
            dh = h1 - h0
            if dh <= 1e-9:
                continue
            eps = min(1e-6, 0.25 * dh)
            v0 = self.landing_descent_speed(h0 + eps)
            v1 = self.landing_descent_speed(h1 - eps)
            slope = (v1 - v0) / (dh - 2 * eps)
            if abs(v1 - v0) < 1e-9:
                t += dh / v0
            else:                                 # v = v0 + slope (h - h0)
                va = v0 - slope * eps
                vb = va + slope * dh
                t += math.log(vb / va) / slope
        return t + GROUND_CONTACT_US * 1e-6 + s.land_trigger_s

    def time_to_home_s(self) -> float:
        """Time the Return would take from the present estimate (s): climb to the RTL altitude
        (max(RTL_RETURN_ALT, height), MPC_Z_V_AUTO_UP, MPC_ACC_VERT), fly home at the cruise
        speed (MPC_XY_CRUISE or a DO_CHANGE_SPEED override, MPC_ACC_HOR), descend and land
        (:meth:`landing_time_s`), as :meth:`return_to_launch` flies it. Still air: a head wind
        lengthens it (COM_FLTT_MARGIN covers that). NaN without an estimate."""
        est = self.v.est
        if est is None or not np.all(np.isfinite(est.pos_ned_m)):
            return float("nan")
        s = self.settings
        d = est.pos_ned_m - self.home_ned_m
        height = -float(d[2])
        alt = max(s.rtl_alt_m, height)
        t = trapezoid_s(alt - height, s.climb_m_s, s.acc_vert_m_s2) \
            if alt - height > 0.1 else 0.0
        t += trapezoid_s(math.hypot(float(d[0]), float(d[1])), self.cruise_speed(),
                         s.acc_hor_m_s2)
        t += self.landing_time_s(alt)
        return t
