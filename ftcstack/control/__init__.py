"""Multirotor cascade, after PX4's ``mc_pos_control`` / ``mc_att_control`` / ``mc_rate_control``:

    TrajectorySetpoint --PositionController--> AttitudeSetpoint
                       --AttitudeController--> RateSetpoint
                       --RateController-----> VirtualCommand v = [Mx, My, Mz, T]

Unlike PX4 (normalised thrust and torque in [-1, 1]) every stage works in physical units, using
the airframe's *nominal* mass and inertia: the position loop outputs an acceleration (m/s^2) and
the collective thrust ``T = m_nom |a - g|`` in N; the rate loop outputs an angular acceleration
(rad/s^2) turned into torque by ``M = J_nom dw + w x J_nom w``. The plant's true mass/inertia
differ (up to 10 % / 15 %): the velocity-z integrator absorbs the hover-thrust error, the rate
loop's P gain simply scales by J_nom/J_true.

Gains (``airframe.gains``, :class:`ftcstack.config.MultirotorGains`) and their units here:

* ``pos_p`` 1/s: velocity setpoint per metre of position error.
* ``vel_xy``/``vel_z``: p 1/s (m/s^2 per m/s), i 1/s^2, d dimensionless (on the measured
  acceleration), i_limit m/s^2 (PX4's MPC_*_VEL_*_ACC gains have these same units).
* ``att_p`` 1/s: rate setpoint (rad/s) per rad of attitude error.
* ``rate_*``: p 1/s (rad/s^2 per rad/s), i 1/s^2, d dimensionless (rad/s^2 per rad/s^2, on the
  low-pass filtered measured rate derivative), i_limit rad/s^2.

No stage reads the clock: ``dt`` comes from successive ``now_us``, clamped to [0.2, 20] ms like
PX4 (the first call uses the nominal IMU period).

Modules: :mod:`.position`, :mod:`.attitude`, :mod:`.rate` (one stage each), :mod:`.common`
(constants, the nominal thrust ceiling, the dt rule), :mod:`.pid`, :mod:`.ground_contact` (the
land detector's setpoint ramp). Each stage is built with ``from_airframe(airframe, params)``
(or ``from_config(airframe, ...)``) and advanced with ``step(now_us, ...)``; the fault reaction
reaches them as the step's :class:`~ftcstack.topics.ReconfigurationCommand`.
"""

from ftcstack.control.attitude import AttitudeController
from ftcstack.control.common import estimate_thrust_max_n
from ftcstack.control.pid import DerivativeFilter, Pid
from ftcstack.control.position import PositionController
from ftcstack.control.rate import RateController

__all__ = [
    "AttitudeController",
    "DerivativeFilter",
    "Pid",
    "PositionController",
    "RateController",
    "estimate_thrust_max_n",
]
