"""What the stages of the multirotor cascade share: constants, the nominal thrust ceiling and the
timestamp-to-dt rule (clamped to [0.2, 20] ms like PX4; the first call uses the nominal IMU
period)."""

from __future__ import annotations

import math

from ftcstack.config import AirframeConfig

G_M_S2 = 9.80665
DT_MIN_S = 2e-4
DT_MAX_S = 2e-2
THRUST_AXIS = 3  # index of the collective thrust in v = [Mx, My, Mz, T]

_sqrt = math.sqrt


def estimate_thrust_max_n(airframe: AirframeConfig, cell_v: float = 3.7) -> float:
    """Nominal full-throttle collective thrust (N) at ``cell_v`` volts per cell.

    Steady motor speed from the torque balance ``k_Q w^2 + D_f w = k_e (V d_max - k_e w) / R``
    with ``k_e = 60 / (2 pi KV)``; thrust ``sum_i eta_i k_T w^2``. Only the position loop's
    thrust ceiling; the allocator's limit flags report the true one.
    """
    m = airframe.motor
    ke = 60.0 / (2.0 * math.pi * m.kv_rpm_per_v)
    v = airframe.battery.cells * cell_v * m.duty_max
    a = m.kq_nm_s2_rad2
    b = m.friction_nm_s_rad + ke * ke / m.resistance_ohm
    c = -ke * v / m.resistance_ohm
    w = (-b + _sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return sum(r.thrust_efficiency for r in airframe.rotors) * m.kt_n_s2_rad2 * w * w


class Tick:
    """dt from successive timestamps: first call -> nominal, else clamped to [DT_MIN, DT_MAX];
    a repeated timestamp gives 0 (nothing integrates)."""

    __slots__ = ("nominal", "last_us")

    def __init__(self, nominal_s: float) -> None:
        self.nominal = nominal_s
        self.last_us: int | None = None

    def dt(self, now_us: int) -> float:
        last = self.last_us
        self.last_us = now_us
        if last is None:
            return self.nominal
        dt = (now_us - last) * 1e-6
        if dt <= 0.0:
            return 0.0
        return DT_MIN_S if dt < DT_MIN_S else (DT_MAX_S if dt > DT_MAX_S else dt)


__all__ = ["DT_MAX_S", "DT_MIN_S", "G_M_S2", "THRUST_AXIS", "Tick", "estimate_thrust_max_n"]
