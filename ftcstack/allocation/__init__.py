"""ftcstack.allocation: effectiveness matrices, constrained allocation, motor output.

* :mod:`.effectiveness`: B from the airframe geometry (PX4's ``ActuatorEffectiveness``).
* :mod:`.allocator`: :class:`ControlAllocator`, lexicographic bounded least squares via DAQP
  (roll/pitch > thrust > yaw for multirotors), with a clipped pseudo-inverse fallback.
* :mod:`.motor_output`: rotor thrust <-> ESC duty at the measured battery voltage, and the
  allocator's thrust bounds; :class:`MotorOutputStage`, the output task (spool-up ramp).
* :mod:`.torque_lp`: the attainable torque along a direction (the DFTC direction policies and
  the saturation monitor's depth).
* :mod:`.attainable`: the post-fault attainable set; :mod:`.reconfiguration`: FaultReport +
  AttainableSet -> ReconfigurationCommand for the controllers and the mixer.
* :mod:`.solver_choice`: the measurement behind the choice of DAQP (``compare_solvers()``).
"""

from ftcstack.allocation.allocator import MULTIROTOR_PRIORITIES, ControlAllocator
from ftcstack.allocation.effectiveness import (
    MULTIROTOR_AXES,
    multirotor_effectiveness,
    scale_columns,
)
from ftcstack.allocation.motor_output import MotorOutputStage, MultirotorMotorOutput
from ftcstack.allocation.reconfiguration import Reconfiguration
from ftcstack.allocation.torque_lp import AttainableTorque

__all__ = [
    "AttainableTorque",
    "ControlAllocator",
    "MULTIROTOR_AXES",
    "MULTIROTOR_PRIORITIES",
    "MotorOutputStage",
    "MultirotorMotorOutput",
    "Reconfiguration",
    "multirotor_effectiveness",
    "scale_columns",
]
