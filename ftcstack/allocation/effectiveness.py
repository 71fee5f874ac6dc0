"""Effectiveness matrices B: how a unit of each actuator's effort moves the virtual inputs.

Kept apart from the allocation method (PX4's ``ActuatorEffectiveness/`` vs
``ControlAllocation/``): the allocator only sees B, bounds and weights.

Multirotor (rotor thrust T_i in N -> v = [Mx, My, Mz, T], FRD body axes). Rotor i at hub
position r_i = (x_i, y_i, z_i) pushes F_i = (0, 0, -T_i) (along body -z), so its moment is
r_i x F_i = (-y_i T_i, x_i T_i, 0); the drag torque of the propeller, Q_i = k_Q w^2 =
(k_Q / k_T) T_i, reacts on the body opposite to the spin: a rotor spinning counter-clockwise
seen from above (spin vector along -z) yaws the body clockwise seen from above, i.e. +Mz in FRD.
The effort u_i is the isolated rotor's thrust k_T w_i^2 (what
:mod:`ftcstack.allocation.motor_output` turns into a duty). A rotor's ``thrust_efficiency`` eta_i
(a coaxial lower rotor in the upper rotor's wake) is, as the config defines it, a *thrust*
factor at equal speed: the force rows (Mx, My, T) are scaled by it, the drag torque
k_Q w_i^2 = (k_Q / k_T) u_i is not (the plant, ``vehicles.multirotor``, models the same):

    B[:, i] = [-eta_i y_i, eta_i x_i, s_i k_Q / k_T, eta_i],   s_i = +1 (ccw), -1 (cw).

This matches PX4's ``ActuatorEffectivenessRotors`` (km > 0 for CCW rotors).
"""

from __future__ import annotations

import numpy as np

from ftcstack.config import AirframeConfig

#: names of the multirotor virtual axes, in the order of the rows of B
MULTIROTOR_AXES: tuple[str, ...] = ("roll_nm", "pitch_nm", "yaw_nm", "thrust_n")


def multirotor_effectiveness(airframe: AirframeConfig) -> np.ndarray:
    """Nominal (4, N) effectiveness of a multirotor: rotor thrust (N) -> [Mx, My, Mz, T].

    See the module docstring for the equation; rotor i (1-based in the YAML) is column i-1.
    """
    ratio = airframe.motor.kq_nm_s2_rad2 / airframe.motor.kt_n_s2_rad2  # m: Q = ratio * T
    n = len(airframe.rotors)
    b = np.empty((4, n))
    for i, rotor in enumerate(airframe.rotors):
        x, y, _z = rotor.position_frd_m
        eta = rotor.thrust_efficiency
        spin = 1.0 if rotor.spin == "ccw" else -1.0
        b[0, i] = -y * eta
        b[1, i] = x * eta
        b[2, i] = spin * ratio
        b[3, i] = eta
    return b


def scale_columns(b: np.ndarray, effectiveness: np.ndarray | None) -> np.ndarray:
    """B_eff = B diag(effectiveness) (the re-allocation after a fault of Theilliol et al.).

    ``effectiveness[i]`` in [0, 1]: 1 healthy, 0 < e < 1 partial loss, 0 dropped actuator.
    Values outside [0, 1] are clipped; ``None`` returns a copy of B. Returns a new array.
    """
    b = np.asarray(b, dtype=float)
    if effectiveness is None:
        return b.copy()
    e = np.clip(np.asarray(effectiveness, dtype=float), 0.0, 1.0)
    if e.shape != (b.shape[1],):
        raise ValueError(f"effectiveness has shape {e.shape}, expected ({b.shape[1]},)")
    return b * e
