"""The multicopter land detector in PX4's three stages (``LNDMC_*``), each held for a time:

1. ground contact: a descent is demanded, the vertical speed is below LNDMC_Z_VEL_MAX, the
   horizontal speed below 1 m/s and the thrust below 90 % of hover, for 0.35 s (the position
   controller then ramps the thrust down);
2. maybe landed: ground contact and the thrust below 30 % of hover, still;
3. landed: stage 2 held for LNDMC_TRIG_TIME.

A vertical speed above 2 LNDMC_Z_VEL_MAX while in ground contact means it was not the ground:
the contact is dropped and the descent goes on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from ftcstack.params import ParamStage
from ftcstack.topics import StateEstimate

#: time the ground-contact conditions must hold (PX4's GROUND_CONTACT_TRIGGER_TIME)
GROUND_CONTACT_US = 350_000


@dataclass(frozen=True, slots=True)
class LandDetectorSettings:
    z_vel_max_m_s: float       # LNDMC_Z_VEL_MAX
    trigger_time_s: float      # LNDMC_TRIG_TIME


class LandDetector(ParamStage):
    """Ground contact / maybe landed / landed from the estimate and the thrust demand."""

    PARAMS: ClassVar[tuple[str, ...]] = ("LNDMC_Z_VEL_MAX", "LNDMC_TRIG_TIME")

    def __init__(self, params: Mapping[str, float]) -> None:
        #: stage 1 reached: the position controller ramps the thrust down while it is set
        self.ground_contact = False
        self._contact_since_us = -1
        self._candidate_since_us = -1
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = LandDetectorSettings(params["LNDMC_Z_VEL_MAX"], params["LNDMC_TRIG_TIME"])

    def reset(self) -> None:
        """Not descending (or not flying): no ground contact."""
        self.ground_contact = False
        self._contact_since_us = -1

    def update(self, now_us: int, est: StateEstimate, thrust_n: float,
               hover_thrust_n: float) -> bool:
        """One step while a descent is demanded; True when the landing is detected (stage 3;
        the ground contact is then cleared)."""
        s = self.settings
        vz = abs(est.vel_ned_m_s[2])
        still = vz < s.z_vel_max_m_s and \
            math.hypot(est.vel_ned_m_s[0], est.vel_ned_m_s[1]) < 1.0
        if self.ground_contact and vz > 2.0 * s.z_vel_max_m_s:
            self.ground_contact = False          # it was not the ground: descend on
            self._contact_since_us = -1
        if not self.ground_contact:
            if still and thrust_n < 0.9 * hover_thrust_n:
                if self._contact_since_us < 0:
                    self._contact_since_us = now_us
                elif now_us - self._contact_since_us >= GROUND_CONTACT_US:
                    self.ground_contact = True
            else:
                self._contact_since_us = -1
        if self.ground_contact and thrust_n < 0.3 * hover_thrust_n and still:
            if self._candidate_since_us < 0:
                self._candidate_since_us = now_us
            elif now_us - self._candidate_since_us >= s.trigger_time_s * 1e6:
                self.ground_contact = False
                return True
        else:
            self._candidate_since_us = -1
        return False
