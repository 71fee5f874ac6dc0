"""NPS UUV steering subsystem, the true plant of Nabil, Sobaih & Abou Zalam,
"Active Fault Tolerant Control of Unmanned Underwater Vehicles" (Int. J. Automation and Power
Engineering 2(3), 2013), eq. (26)-(33).

State x = [v (sway, m/s), r (yaw rate, rad/s), psi (heading, rad)], continuous model

    x_dot = Ac x + Bc delta_eff + w(t),   y = (I - Gamma_s) C x + v_k

with the constants of configs/plants/uuv_npsteering.yaml (``a_c``, ``b_c``, ``c``).

* **Inputs** (:class:`PlantCommand.u`, order and unit): ``[delta_rb, delta_rs]`` = bow rudder,
  stern rudder deflection commands in rad. Each rudder is a rate-limited servo
  (``rudder_rate_limit_rad_s``) saturated at ``rudder_limit_rad`` (+-20 deg, NPS AUV II); the
  paper's model has no actuator lag, so neither has this plant. Faults (actuator index 0 = bow,
  1 = stern): ``"effectiveness"`` value e in [0, 1] scales the rudder's force and moment
  (B_f = B (I - Gamma_a), gamma = 1 - e, eq. (32)); ``"lock"`` freezes the rudder at value rad
  (NaN = where it is); ``"off"`` = no force at all (e = 0).
* **Outputs** (:class:`PlantSample.y`): ``[r (rad/s), psi (rad)]`` (eq. (27)), each with white
  Gaussian noise ``sigma_r_meas_rad_s`` / ``sigma_psi_meas_rad``; a sensor fault
  (:meth:`set_sensor_fault`, "effectiveness" e) scales the reading by e (C_f = (I - Gamma_s) C,
  eq. (33)). psi is not wrapped (the linear model's heading).
* ``PlantSample.u_measured`` = ``[delta_rb, delta_rs]`` the rudders' actual deflections in rad
  (position feedback, noise-free: an effectiveness loss does not show there, a lock does).
* Disturbance w: white noise per sample period Ts with standard deviations ``sigma_w``
  ([v, r, psi] per sample), added at each ZOH interval scaled by sqrt(dt / Ts): the discrete
  w_k of eq. (28).

Integration: fixed-step RK4 at ``substep_s`` with the rudders moving by the rate limit inside
each substep (the exact ZOH of the printed A, B when the rate limit does not bind, to ~1e-9).
``exact=False`` perturbs every nonzero entry of Ac and Bc by a seeded relative error, uniform in
+-``perturbation_rel`` (the stack keeps the table's nominal model).
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.topics import ActuatorKind, ActuatorSpec, PlantCommand, PlantSample
from vehicles.base import ActuatorFault, Plant, paper_fault_kind

FAULT_KINDS = ("effectiveness", "lock", "off")


class UUVSteeringPlant(Plant[PlantCommand, PlantSample, dict[str, float]]):
    """The NPS UUV steering plant (3 states, 2 rudders, 2 sensors); see the module docstring."""

    n_u = 2
    n_y = 2

    def __init__(self, table: PlantTable | str = "uuv_npsteering", seed: int = 0,
                 exact: bool = False) -> None:
        self.table = load_plant_table(table) if isinstance(table, str) else table
        t = self.table
        self.rng = np.random.default_rng(seed)
        self.ac = np.array(t["a_c"], dtype=float).reshape(3, 3)
        self.bc = np.array(t["b_c"], dtype=float).reshape(3, 2)
        self.c = np.array(t["c"], dtype=float).reshape(2, 3)
        if not exact:
            rel = float(t["perturbation_rel"])
            self.ac = self.ac * (1.0 + rel * self.rng.uniform(-1.0, 1.0, self.ac.shape))
            self.bc = self.bc * (1.0 + rel * self.rng.uniform(-1.0, 1.0, self.bc.shape))
        self.ts_s = float(t["ts_s"])
        self.substep_s = float(t["substep_s"])
        self.limit_rad = np.array(t["rudder_limit_rad"], dtype=float)
        self.actuators = tuple(ActuatorSpec(n, ActuatorKind.SURFACE, -float(lim), float(lim))
                               for n, lim in zip(("bow_rudder", "stern_rudder"),
                                                 np.broadcast_to(self.limit_rad, (2,))))
        self.rate_rad_s = np.array(t["rudder_rate_limit_rad_s"], dtype=float)
        self.sigma_y = np.array([t["sigma_r_meas_rad_s"], t["sigma_psi_meas_rad"]], dtype=float)
        self.sigma_w = np.array(t["sigma_w"], dtype=float)
        self.x = np.zeros(3)
        self.delta = np.zeros(2)              # actual rudder deflections [rad]
        self.t_us = 0
        self.clear_faults()

    # ------------------------------------------------------------------ faults
    def set_actuator_fault(self, index: int, kind: str, value: float = 0.0) -> None:
        """Rudder ``index`` (0 bow, 1 stern): "effectiveness" (value = e in [0, 1], gamma = 1 - e),
        "lock" (value = locked deflection rad, NaN = the present one), "off" (no force)."""
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown actuator fault kind {kind!r} (one of {FAULT_KINDS})")
        i = int(index)
        if kind == "effectiveness":
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"effectiveness must be in [0, 1], got {value}")
            self.eff_a[i] = float(value)
        elif kind == "off":
            self.eff_a[i] = 0.0
        else:
            pos = self.delta[i] if math.isnan(value) else float(value)
            self.lock_rad[i] = float(np.clip(pos, -self.limit_rad[i], self.limit_rad[i]))

    def inject_actuator_fault(self, fault: ActuatorFault) -> None:
        """The :class:`vehicles.base.Plant` interface: :meth:`set_actuator_fault`."""
        self.set_actuator_fault(int(fault.index), *paper_fault_kind(fault))

    def clear_actuator_fault(self, index: int | None = None) -> None:
        """Repair rudder ``index`` (None = both; the sensor faults stay)."""
        for i in (range(2) if index is None else [int(index)]):
            self.eff_a[i] = 1.0
            self.lock_rad[i] = np.nan

    def set_sensor_fault(self, index: int, kind: str, value: float = 0.0) -> None:
        """Sensor ``index`` (0 r, 1 psi): "effectiveness" (reading x value), "off" (reads 0)."""
        if kind not in ("effectiveness", "off"):
            raise ValueError(f"unknown sensor fault kind {kind!r}")
        self.eff_s[int(index)] = 0.0 if kind == "off" else float(value)

    def clear_faults(self) -> None:
        self.eff_a = np.ones(2)
        self.eff_s = np.ones(2)
        self.lock_rad = np.full(2, np.nan)

    # ------------------------------------------------------------------ models
    def discrete_model(self, ts_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The TRUE plant's ZOH model (A, B_f) at ``ts_s`` with the present effectiveness
        (B_f = B (I - Gamma_a)); for checks of the closed loop (wiring/tests only)."""
        from scipy.linalg import expm
        ts = self.ts_s if ts_s is None else ts_s
        m = np.zeros((5, 5))
        m[:3, :3], m[:3, 3:] = self.ac, self.bc
        e = expm(m * ts)
        eff = np.where(np.isnan(self.lock_rad), self.eff_a, 0.0)   # a locked rudder: no feedback
        return e[:3, :3], e[:3, 3:] * eff

    def _f(self, x: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return self.ac @ x + self.bc @ (self.eff_a * delta)

    # ------------------------------------------------------------------ step
    def step(self, cmd: PlantCommand, now_us: int) -> PlantSample:
        """Hold ``cmd`` from the present time to ``now_us`` (ZOH) and return the sample there."""
        dt_total = (int(now_us) - self.t_us) * 1e-6
        if dt_total < 0.0:
            raise ValueError(f"time went backwards: {now_us} < {self.t_us}")
        u = np.asarray(cmd.u, dtype=float).reshape(2)
        target = np.clip(np.nan_to_num(u), -self.limit_rad, self.limit_rad)
        locked = ~np.isnan(self.lock_rad)
        target = np.where(locked, self.lock_rad, target)
        if dt_total > 0.0:
            n = max(1, int(math.ceil(dt_total / self.substep_s - 1e-9)))
            h = dt_total / n
            x = self.x
            for _ in range(n):
                step = np.clip(target - self.delta, -self.rate_rad_s * h, self.rate_rad_s * h)
                self.delta = np.where(locked, self.lock_rad, self.delta + step)
                d = self.delta
                k1 = self._f(x, d)
                k2 = self._f(x + 0.5 * h * k1, d)
                k3 = self._f(x + 0.5 * h * k2, d)
                k4 = self._f(x + h * k3, d)
                x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            x = x + self.sigma_w * math.sqrt(dt_total / self.ts_s) * self.rng.standard_normal(3)
            self.x = x
        self.t_us = int(now_us)
        y = self.eff_s * (self.c @ self.x) + self.sigma_y * self.rng.standard_normal(2)
        return PlantSample(self.t_us, y, self.delta.copy())

    def truth(self) -> dict[str, float]:
        return {"v_m_s": float(self.x[0]), "r_rad_s": float(self.x[1]),
                "psi_rad": float(self.x[2]),
                "delta_rb_rad": float(self.delta[0]), "delta_rs_rad": float(self.delta[1]),
                "gamma_a1": float(1.0 - self.eff_a[0]), "gamma_a2": float(1.0 - self.eff_a[1]),
                "gamma_s1": float(1.0 - self.eff_s[0]), "gamma_s2": float(1.0 - self.eff_s[1])}


__all__ = ["UUVSteeringPlant", "FAULT_KINDS"]
