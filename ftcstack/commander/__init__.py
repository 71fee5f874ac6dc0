"""The commander of one multirotor: arming and modes (commander), the auto behaviours
(navigator), external setpoints (external), the failsafe table (failsafe) and the land
detector (land_detector); :class:`Commander` composes them and is the API the MAVLink
endpoint, the harness and the autopilot use."""

from ftcstack.commander.commander import Commander, CommanderSettings
from ftcstack.commander.failsafe import FAILSAFE_TABLE, Failsafe, FailsafeRow
from ftcstack.commander.land_detector import LandDetector
from ftcstack.commander.navigator import Navigator
from ftcstack.commander.state import AUTO_MODES, EXTERNAL_MODES, CommanderState
from ftcstack.commander.trajectory import (ORBIT_RADIUS_MAX_M, ORBIT_SPEED_MAX_M_S, MissionItem,
                                           Orbit, Segment)

__all__ = ["AUTO_MODES", "EXTERNAL_MODES", "FAILSAFE_TABLE", "ORBIT_RADIUS_MAX_M",
           "ORBIT_SPEED_MAX_M_S", "Commander", "CommanderSettings", "CommanderState", "Failsafe",
           "FailsafeRow", "LandDetector", "MissionItem", "Navigator", "Orbit", "Segment"]
