"""The commander's shared vehicle state: what its parts (mode machine, navigator, failsafe
table) all read and write, like PX4's ``vehicle_status`` plus the navigator's reference.

One record per commander; the parts never hold one another, only this record.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ftcstack.commander.trajectory import Orbit, Segment
from ftcstack.topics import AttitudeSetpoint, LandedState, NavState, StateEstimate

#: modes whose setpoints come from outside (an offboard computer or sticks)
EXTERNAL_MODES = frozenset({NavState.OFFBOARD, NavState.POSCTL, NavState.ALTCTL,
                            NavState.STABILIZED, NavState.MANUAL})
AUTO_MODES = {NavState.AUTO_TAKEOFF, NavState.AUTO_LOITER, NavState.AUTO_MISSION,
              NavState.AUTO_RTL, NavState.AUTO_LAND}


@dataclass(slots=True)
class CommanderState:
    """Arming, mode and landed state, the estimate, the reference being flown and the events
    (human-readable texts or StatusEvents, drained by the loop as STATUSTEXT)."""

    hover_thrust_n: float
    armed: bool = False
    nav_state: NavState = NavState.AUTO_LOITER
    landed_state: LandedState = LandedState.ON_GROUND
    arm_time_us: int = -1
    takeoff_time_us: int = -1
    now_us: int = 0
    est: StateEstimate | None = None
    events: list = field(default_factory=list)
    #: attitude setpoint that bypasses the position controller (OFFBOARD attitude, STABILIZED)
    attitude_override: AttitudeSetpoint | None = None
    #: the auto segment being flown, the orbit
    segment: Segment | None = None
    orbit: Orbit | None = None
    hold_pos: np.ndarray | None = None
    yaw_sp: float = float("nan")
    #: descending at the landing speed profile (Land, the end of a Return or a mission)
    landing: bool = False
    #: an external setpoint asks to go down (land detector)
    descent_demanded: bool = False
    #: GPS lost or isolated (sensor FDD): no position control
    position_lost: bool = False
    #: the reason of the last failsafe ('' = none)
    failsafe: str = ""
    #: the commander landed because authority ran out, since when
    degraded_landing: bool = False
    deg_land_us: int = -1

    def event(self, text: object) -> None:
        self.events.append(text)

    def flying(self) -> bool:
        return self.armed and self.landed_state != LandedState.ON_GROUND
