"""The vehicle's side of the fleet: its own state out, the others' in, the flocking law run on
the estimates (the fault-tolerant flocking of Theilliol, Zhang, Chamseddine et al., "Fault-Tolerant Control Methods Design: Applications to UAVs Testbed";
docs/FLEET.md).

A :class:`FleetMember` lives in the autopilot (the stack side: it sees the EKF estimate, the
commander's status, the FDD report, reliability and battery health, never the plant). Each
``step`` (the autopilot's ``fleet`` task, 50 Hz):

1. own position in the SHARED fleet frame: ``p_fleet = o + p_local`` with ``o`` the EKF origin
   projected about the fleet origin (:class:`~ftcstack.estimation.geo.MapProjection`, north and
   east) and ``o_d = alt_fleet_origin - alt_ekf_origin`` (down); velocities are the same in both
   frames (a translation);
2. own fault weight (:func:`member_weight`): 0 out of order (disarmed, on the ground, returning
   or landing: it leaves the flock), w* = FLK_WSTAR while the FDD has an actuator isolated (a
   momentary actuator fault: the fleet widens and supports it), 1 healthy;
3. publishes a :class:`~ftcstack.topics.FleetMemberState` at FLK_RATE (seq, own clock);
4. the law :func:`~ftcstack.fleet.flocking.flock_accel_all` for itself over the fresh states of
   the others (the link drops stale, malformed and out-of-order samples; a member whose
   liveliness token vanished is gone) -> :class:`~ftcstack.topics.FleetGuidance`;
5. the fleet goal (newest on ``ftcstack/<fleet>/goal``): migration velocity and/or rendezvous
   point as the virtual leader, an altitude for FLEET mode, and the engage flag (the autopilot
   switches a flying member to FLEET). A member re-sends the goal it holds every
   :data:`GOAL_REPEAT_S` so members that join later get it.

The bus is anything with the :class:`FleetBus` methods: :class:`ftcstack.fleet.link.FleetLink`
(zenoh) in a vehicle process, :class:`LocalFleetHub` ports for several vehicles ticked in one
process (lockstep, deterministic).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import ClassVar, Protocol

import numpy as np

from ftcstack.estimation.geo import LocalFrame, MapProjection
from ftcstack.fleet.encoding import GOAL_ALTITUDE, GOAL_RENDEZVOUS, GOAL_VELOCITY, FleetGoalMessage
from ftcstack.fleet.flocking import (FLOCKING_PARAMS, FleetGoal, FlockingParams, _stack,
                                     effective_radius, flock_accel_all, r0_for_span)
from ftcstack.params import ParamStage
from ftcstack.topics import (FaultReport, FleetGuidance, FleetMemberState, LandedState, NavState,
                             StateEstimate, VehicleStatus)

#: PX4 SITL's default home: the default fleet origin (lat deg, lon deg, alt AMSL m)
DEFAULT_FLEET_ORIGIN = (47.397742, 8.545594, 488.0)
#: a member re-sends the goal it holds this often (late joiners), s
GOAL_REPEAT_S = 2.0
#: state flags (encoding): armed, in air, actuator fault isolated, grounded / failsafe
FLAG_ARMED, FLAG_IN_AIR, FLAG_ACT_FAULT, FLAG_GROUNDED = 1, 2, 4, 8
#: modes in which a member has left the flock (it is going home or down)
LEAVING_MODES = frozenset({NavState.AUTO_RTL, NavState.AUTO_LAND})


class FleetBus(Protocol):
    """What a member needs from its transport (FleetLink, or a LocalFleetHub port)."""

    sysid: int

    def publish(self, state: FleetMemberState) -> None: ...
    def members(self, now_us: int | None = None) -> dict[int, FleetMemberState]: ...
    def alive(self) -> set[int]: ...
    def goal(self) -> FleetGoalMessage | None: ...
    def put_goal(self, goal: FleetGoalMessage) -> None: ...
    def close(self) -> None: ...

    @property
    def counters(self) -> dict[str, int]: ...


def airframe_span_m(rotor_positions_frd_m: np.ndarray) -> float:
    """Tip-to-tip span bound of a multirotor: 2 (r_max + r_prop) with r_max the largest hub
    distance from the centre and r_prop = r_max sin(pi / n_arms), the largest propeller that
    fits between neighbouring arms (coaxial pairs share an arm)."""
    xy = np.asarray(rotor_positions_frd_m, dtype=float)[:, :2]
    r = np.linalg.norm(xy, axis=1)
    r_max = float(r.max())
    arms = len({(round(x, 3), round(y, 3)) for x, y in xy})
    return 2.0 * (r_max + r_max * math.sin(math.pi / max(arms, 2)))


def member_weight(status: VehicleStatus, report: FaultReport | None, w_star: float) -> float:
    """Fault weight w_i (Theilliol, Zhang, Chamseddine et al., fault-tolerant flocking): 0 when the member is out of order (disarmed, on the
    ground, or in Return / Land: it has left the flock), w* while an actuator is isolated
    (momentary actuator fault), 1 healthy."""
    if (not status.armed or status.landed_state == LandedState.ON_GROUND
            or status.nav_state in LEAVING_MODES):
        return 0.0
    if report is not None and report.isolated_actuators:
        return float(w_star)
    return 1.0


def member_flags(status: VehicleStatus, report: FaultReport | None, weight: float) -> int:
    flags = 0
    if status.armed:
        flags |= FLAG_ARMED
    if status.landed_state != LandedState.ON_GROUND:
        flags |= FLAG_IN_AIR
    if report is not None and report.isolated_actuators:
        flags |= FLAG_ACT_FAULT
    if weight == 0.0:
        flags |= FLAG_GROUNDED
    return flags


@dataclass(frozen=True, slots=True)
class FleetMemberSettings:
    flock: FlockingParams      # the law's constants, r0 widened to the airframe's span
    pub_period_us: int         # 1 / FLK_RATE
    nav_sigma: float           # FLK_NSIG


class FleetMember(ParamStage):
    """One vehicle's fleet agent (see the module docstring). ``origin`` is the fleet origin
    (lat deg, lon deg, alt AMSL m), the same for every member."""

    PARAMS: ClassVar[tuple[str, ...]] = FLOCKING_PARAMS + ("FLK_R0SPAN", "FLK_RATE", "FLK_NSIG")

    def __init__(self, bus: FleetBus, params: Mapping[str, float], span_m: float,
                 origin: tuple[float, float, float] = DEFAULT_FLEET_ORIGIN) -> None:
        self.bus = bus
        self.sysid = int(bus.sysid)
        self.origin = tuple(float(v) for v in origin)
        self.proj = MapProjection(self.origin[0], self.origin[1])
        self.span_m = float(span_m)
        self.seq = 0
        self._last_pub_us = -10**12
        self._last_goal_put_us = -10**12
        self._engage_stamp = -1
        self.engage_seq = 0
        self.guidance: FleetGuidance | None = None
        self.own: FleetMemberState | None = None
        self._offset: np.ndarray | None = None
        self._offset_key: tuple[float, float, float] | None = None
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        """The law's constants (FLK_*), r0 at least FLK_R0SPAN airframe spans, the publication
        period (1 / FLK_RATE) and the navigation margin's FLK_NSIG."""
        flock = FlockingParams.from_store(params)
        r0 = max(flock.r0_m, r0_for_span(self.span_m, params["FLK_R0SPAN"]))
        if r0 != flock.r0_m:
            flock = replace(flock, r0_m=r0)
        self.settings = FleetMemberSettings(flock, int(round(1e6 / params["FLK_RATE"])),
                                            float(params["FLK_NSIG"]))
        self.r0_law_m = r0

    @property
    def flock(self) -> FlockingParams:
        return self.settings.flock

    @property
    def pub_period_us(self) -> int:
        return self.settings.pub_period_us

    @property
    def r0_m(self) -> float:
        return self.flock.r0_m

    # ------------------------------------------------------------------ frames
    def fleet_offset(self, origin: LocalFrame | None) -> np.ndarray | None:
        """Fleet-frame position of the vehicle's local NED origin (the EKF origin's
        :class:`~ftcstack.estimation.geo.LocalFrame`), or None before the EKF has one."""
        if origin is None:
            return None
        key = (origin.lat0_deg, origin.lon0_deg, origin.alt0_amsl_m)
        if key != self._offset_key:
            n, e = self.proj.project(key[0], key[1])
            self._offset = np.array([n, e, self.origin[2] - key[2]])
            self._offset_key = key
        return self._offset

    def goal_from_geodetic(self, flags: int, vel_ned_m_s: tuple[float, float, float],
                           lat_deg: float, lon_deg: float, alt_amsl_m: float,
                           stamp_us: int | None = None) -> FleetGoalMessage:
        """A goal from a MAVLink command: the rendezvous lat/lon (flag GOAL_RENDEZVOUS) and the
        altitude AMSL (GOAL_ALTITUDE) into the fleet frame. ValueError on bad values."""
        pos = [0.0, 0.0, 0.0]
        if flags & GOAL_RENDEZVOUS:
            if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)
                    and -90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
                raise ValueError("rendezvous latitude/longitude missing or out of range")
            pos[0], pos[1] = self.proj.project(lat_deg, lon_deg)
        if flags & GOAL_ALTITUDE:
            if not math.isfinite(alt_amsl_m):
                raise ValueError("altitude flag set but no altitude")
            pos[2] = self.origin[2] - alt_amsl_m
        stamp = int(time.time() * 1e6) if stamp_us is None else int(stamp_us)
        return FleetGoalMessage(stamp, self.sysid, int(flags),
                                tuple(float(v) for v in vel_ned_m_s), tuple(pos))

    def set_goal(self, goal: FleetGoalMessage) -> None:
        """Send a goal to the whole fleet (a MAVLink command received by this member)."""
        self.bus.put_goal(goal)
        self._last_goal_put_us = -10**12      # re-sent with the next repeat as well

    # ------------------------------------------------------------------ the step
    def nav_margin_m(self, eph_m: float) -> float:
        """The law's margin over r0 for navigation error: FLK_NSIG sqrt(2) eph (two members'
        independent GNSS errors of 1-sigma eph each, along the line joining them), in 0.1 m
        steps (so R_eff does not flicker with eph); 0 when eph is unknown."""
        if not (math.isfinite(eph_m) and eph_m > 0):
            return 0.0
        return round(self.settings.nav_sigma * math.sqrt(2.0) * eph_m, 1)

    def step(self, now_us: int, est: StateEstimate | None, status: VehicleStatus,
             report: FaultReport | None, origin: LocalFrame | None, r_g: float = float("nan"),
             rmt_s: float = float("nan"), eph_m: float = float("nan")) -> FleetGuidance | None:
        """Publish (rate-limited) and run the law; None while there is no own estimate.
        ``eph_m``: the GNSS receiver's horizontal accuracy (1-sigma), for the navigation margin."""
        offset = self.fleet_offset(origin)
        if est is None or offset is None or not est.valid:
            self.guidance = None
            return None
        pos = offset + est.pos_ned_m
        vel = np.asarray(est.vel_ned_m_s, dtype=float)
        weight = member_weight(status, report, self.flock.w_star)
        own = FleetMemberState(
            sysid=self.sysid, seq=self.seq + 1, timestamp_us=int(now_us), pos_ned_m=pos,
            vel_ned_m_s=vel.copy(), heading_rad=float(est.euler_rad[2]), weight=weight,
            r_g=r_g if (math.isfinite(r_g) and 0.0 <= r_g <= 1.0) else float("nan"),
            rmt_s=rmt_s if (math.isfinite(rmt_s) and rmt_s >= 0.0) else float("nan"),
            flags=member_flags(status, report, weight))
        self.own = own
        if now_us - self._last_pub_us >= self.pub_period_us and np.all(np.isfinite(pos)) \
                and np.all(np.isfinite(vel)):
            self.seq += 1
            # on the period grid (the fleet task's 20 ms steps would otherwise stretch a 50 ms
            # period to 60 ms: 16.7 Hz instead of 20)
            nxt = self._last_pub_us + self.pub_period_us
            self._last_pub_us = nxt if now_us - nxt < self.pub_period_us else now_us
            try:
                self.bus.publish(own)
            except Exception:  # noqa: BLE001 - a transport error must not stop the vehicle
                pass
        goal_msg = self.bus.goal()
        if goal_msg is not None and now_us - self._last_goal_put_us >= GOAL_REPEAT_S * 1e6:
            self._last_goal_put_us = now_us
            try:
                self.bus.put_goal(goal_msg)
            except Exception:  # noqa: BLE001
                pass
        if goal_msg is not None and goal_msg.engage and goal_msg.stamp_us != self._engage_stamp:
            self._engage_stamp = goal_msg.stamp_us
            self.engage_seq += 1
        others = self.bus.members(now_us).values()
        p_all, v_all, w_law = _stack(own, others)
        # the law in the horizontal plane: FLEET holds each member's altitude, and the members'
        # fleet-frame heights differ by their EKF origins' GNSS altitude errors (metres)
        p_law, v_law = p_all.copy(), v_all.copy()
        p_law[:, 2] = 0.0
        v_law[:, 2] = 0.0
        margin = self.nav_margin_m(eph_m)
        law = self.flock if margin == 0.0 else replace(self.flock, r0_m=self.flock.r0_m + margin)
        self.r0_law_m = law.r0_m
        goal = self._flock_goal(goal_msg)
        acc = flock_accel_all(p_law, v_law, w_law, law, goal, rows=[0])[0]
        v_sp = np.array([vel[0], vel[1], 0.0]) + acc * self.flock.t_lead_s
        speed = float(np.linalg.norm(v_sp))
        if speed > self.flock.v_max:
            v_sp = v_sp * (self.flock.v_max / speed)
        wsum = float(w_law.sum())
        centroid = (w_law[:, None] * p_all).sum(axis=0) / wsum if wsum > 0 else p_all.mean(axis=0)
        alt_d = float("nan")
        if goal_msg is not None and goal_msg.flags & GOAL_ALTITUDE:
            alt_d = float(goal_msg.pos_ned_m[2] - offset[2])
        g = FleetGuidance(
            timestamp_us=int(now_us), vel_sp_ned_m_s=v_sp, accel_ned_m_s2=acc, alt_sp_d_m=alt_d,
            weight=weight, n_alive=len(self.bus.alive() | {self.sysid}), n_members=len(p_all),
            n_weighted=int(np.count_nonzero(w_law > 0)),
            n_supported=int(np.count_nonzero((w_law > 0) & (w_law < 1))),
            r_eff_m=effective_radius(w_law, law), r0_m=self.flock.r0_m, r0_law_m=law.r0_m,
            centroid_ned_m=centroid, pos_fleet_ned_m=pos, engage_seq=self.engage_seq,
            goal_flags=0 if goal_msg is None else int(goal_msg.flags))
        self.guidance = g
        return g

    def _flock_goal(self, msg: FleetGoalMessage | None) -> FleetGoal | None:
        if msg is None or not msg.flags & (GOAL_VELOCITY | GOAL_RENDEZVOUS):
            return None
        vel = np.array(msg.vel_ned_m_s, dtype=float) if msg.flags & GOAL_VELOCITY else None
        pos = None
        if msg.flags & GOAL_RENDEZVOUS:
            pos = np.array(msg.pos_ned_m, dtype=float)
            if not msg.flags & GOAL_ALTITUDE:
                pos[2] = np.nan            # the law fills in the centroid's: no vertical pull
        return FleetGoal(vel_ned_m_s=vel, pos_ned_m=pos)

    def close(self) -> None:
        try:
            self.bus.close()
        except Exception:  # noqa: BLE001
            pass


# ---------------------------------------------------------------------- in-process bus
class LocalFleetHub:
    """Several vehicles in one process (lockstep): ``hub.port(sysid)`` is a FleetBus; samples
    arrive at once with ``received_us`` = the sender's timestamp (one shared simulated clock);
    ``kill(sysid)`` makes a member's token vanish as a dead process's would."""

    def __init__(self, stale_s: float = 1.0) -> None:
        self.stale_us = int(stale_s * 1e6)
        self.states: dict[int, FleetMemberState] = {}
        self.tokens: set[int] = set()
        self.goal: FleetGoalMessage | None = None

    def port(self, sysid: int) -> "LocalFleetPort":
        self.tokens.add(int(sysid))
        return LocalFleetPort(self, int(sysid))

    def kill(self, sysid: int) -> None:
        self.tokens.discard(int(sysid))
        self.states.pop(int(sysid), None)


class LocalFleetPort:
    """One member's FleetBus on a :class:`LocalFleetHub`."""

    def __init__(self, hub: LocalFleetHub, sysid: int) -> None:
        self.hub, self.sysid = hub, sysid
        self._counters = {"received": 0, "dropped_malformed": 0, "dropped_stale": 0,
                          "dropped_out_of_order": 0, "joined": 0, "left": 0, "goals": 0}

    def publish(self, state: FleetMemberState) -> None:
        if self.sysid in self.hub.tokens:
            self.hub.states[self.sysid] = replace(state, received_us=state.timestamp_us)

    def members(self, now_us: int | None = None) -> dict[int, FleetMemberState]:
        now = 0 if now_us is None else int(now_us)
        return {s: st for s, st in self.hub.states.items()
                if s != self.sysid and s in self.hub.tokens
                and now - st.received_us <= self.hub.stale_us}

    def alive(self) -> set[int]:
        return set(self.hub.tokens)

    def goal(self) -> FleetGoalMessage | None:
        return self.hub.goal

    def put_goal(self, goal: FleetGoalMessage) -> None:
        old = self.hub.goal
        if old is None or (goal.stamp_us, goal.issuer) > (old.stamp_us, old.issuer):
            self.hub.goal = goal

    @property
    def counters(self) -> dict[str, int]:
        return dict(self._counters)

    def close(self) -> None:
        self.hub.kill(self.sysid)
