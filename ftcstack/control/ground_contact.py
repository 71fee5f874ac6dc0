"""Land detector stage 1 (ground contact): the setpoint that puts the vehicle down.

Level at the current yaw, the collective thrust ramped from its last value down to
``LAND_MIN_THRUST_FRAC`` x hover over ``LAND_RAMP_S`` (PX4 does the same once 'maybe landed')::

    T_k = max(f_min H, T_{k-1} - H dt / t_ramp),   q = (cos(psi/2), 0, 0, sin(psi/2))
"""

from __future__ import annotations

import numpy as np

from ftcstack.topics import AttitudeSetpoint, StateEstimate


class GroundContactRamp:
    """Ground-contact setpoint at the position task's rate ``rate_hz``; ``hover_thrust_n`` H."""

    #: ground contact: thrust ramps from hover to LAND_MIN_THRUST_FRAC * hover in LAND_RAMP_S
    LAND_RAMP_S = 1.0
    LAND_MIN_THRUST_FRAC = 0.1

    def __init__(self, hover_thrust_n: float, rate_hz: float) -> None:
        self.hover_thrust_n = float(hover_thrust_n)
        self.rate_hz = float(rate_hz)

    def step(self, now_us: int, est: StateEstimate,
             previous: AttitudeSetpoint | None) -> AttitudeSetpoint:
        """The next setpoint of the ramp from ``previous`` (None: from hover thrust)."""
        hover = self.hover_thrust_n
        prev = previous.thrust_n if previous is not None else hover
        dt = 1.0 / self.rate_hz
        thrust = max(self.LAND_MIN_THRUST_FRAC * hover, prev - hover * dt / self.LAND_RAMP_S)
        half_yaw = 0.5 * float(est.euler_rad[2])
        q = np.array([np.cos(half_yaw), 0.0, 0.0, np.sin(half_yaw)])
        return AttitudeSetpoint(now_us, q, 0.0, thrust)


__all__ = ["GroundContactRamp"]
