"""ftcstack.control: multirotor cascade (position -> attitude -> body rate), PID (the quaternion helpers are :mod:`ftcstack.frames`).

Each stage is built with ``from_config(airframe, ...)`` and advanced with ``step(now_us, ...)``:

* :class:`PositionController`: TrajectorySetpoint -> AttitudeSetpoint
* :class:`AttitudeController`: AttitudeSetpoint -> RateSetpoint
* :class:`RateController`: RateSetpoint -> VirtualCommand ``v = [Mx, My, Mz, T]``
"""

from ftcstack.control.multirotor import (
    AttitudeController,
    PositionController,
    RateController,
    estimate_thrust_max_n,
)
from ftcstack.control.pid import DerivativeFilter, Pid

__all__ = [
    "AttitudeController",
    "DerivativeFilter",
    "Pid",
    "PositionController",
    "RateController",
    "estimate_thrust_max_n",
]
