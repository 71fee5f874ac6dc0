"""Reusable-launch-vehicle attitude plant (Zhu, Lawrence, Fisher, Shtessel, Hodel & Lu,
"Direct Fault Tolerant RLV Attitude Control - A Singular Perturbation Approach", AIAA GNC
2002, illustrative example).

Rigid body with Euler angles gamma = [phi, theta, psi] (rad, 3-2-1) and body rates
omega = [p, q, r] (rad/s)::

    d gamma / dt = R(gamma) omega,   R = [[1, s_phi t_th, c_phi t_th],
                                          [0, c_phi,     -s_phi    ],
                                          [0, s_phi/c_th, c_phi/c_th]]
    d h / dt = -omega x h + tau + tau_dist,   h = J omega          (J: X-33, see the table)
    tau = B diag(eff) delta                                         (N m)

Effectors (order of ``u``, ``PlantCommand.u`` and ``PlantSample.u_measured``):
``[elevon_L, elevon_R, rudder_L, rudder_R, rcs_roll, rcs_pitch, rcs_yaw]`` in
``[rad, rad, rad, rad, 1, 1, 1]`` (RCS: signed fraction of the jet couple's full moment). Each
effector position delta follows its (clipped) command through a first-order lag with a rate
limit: d delta/dt = clip((u_c - delta) / tau_act, -rate_max, rate_max).

Output ``PlantSample.y = [phi, theta, psi, p, q, r]`` (rad, rad/s) with white noise;
``u_measured`` = effector position read-back (surface position sensors, RCS chamber pressure)
with noise. Faults (:meth:`set_actuator_fault`): ``"effectiveness"`` (moment x value),
``"lock"`` (jammed at ``value``, NaN = where it is), ``"off"`` (no moment; the surface floats to
neutral / the jets close, so its read-back decays to 0). Integration: fixed-step RK4 at
``dt_int_s``; the attitude is integrated as a unit quaternion (dq/dt = q (x) [0, omega] / 2, the
same kinematics as d gamma/dt = R(gamma) omega without its theta = +-90 deg singularity, so a
tumbling vehicle stays integrable) and reported as Euler angles. The quaternion and Euler helpers
here are the world's own copies (the world shares no code with the stack beyond the contract;
the stack's are ftcstack/frames.py). Imports of ftcstack: topics and config only.
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.topics import ActuatorKind, ActuatorSpec, PlantCommand, PlantSample
from vehicles.base import ActuatorFault, Plant, paper_fault_kind

EFFECTORS: tuple[str, ...] = ("elevon_L", "elevon_R", "rudder_L", "rudder_R",
                              "rcs_roll", "rcs_pitch", "rcs_yaw")
FAULT_KINDS = ("effectiveness", "lock", "off")


def euler_rate_matrix(gamma: np.ndarray) -> np.ndarray:
    """R(gamma) of d gamma/dt = R omega (3-2-1 Euler angles)."""
    sp, cp = math.sin(gamma[0]), math.cos(gamma[0])
    ct, tt = math.cos(gamma[1]), math.tan(gamma[1])
    return np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])


def quat_from_euler(gamma: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] of 3-2-1 Euler angles."""
    cr, sr = math.cos(gamma[0] / 2), math.sin(gamma[0] / 2)
    cp, sp = math.cos(gamma[1] / 2), math.sin(gamma[1] / 2)
    cy, sy = math.cos(gamma[2] / 2), math.sin(gamma[2] / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """3-2-1 Euler angles (phi, psi in (-pi, pi], theta in [-pi/2, pi/2]) of [w, x, y, z]."""
    w, x, y, z = q
    return np.array([math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
                     math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
                     math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))])


def inertia_from_table(table: PlantTable) -> np.ndarray:
    """J (kg m^2) from J_xx, J_yy, J_zz, J_xz."""
    jxz = float(table["J_xz_kg_m2"])
    return np.array([[table["J_xx_kg_m2"], 0.0, jxz], [0.0, table["J_yy_kg_m2"], 0.0],
                     [jxz, 0.0, table["J_zz_kg_m2"]]], dtype=float)


class RLVAttitudePlant(Plant[PlantCommand, PlantSample, dict[str, float]]):
    """The true RLV attitude plant (the world). ``exact=False`` perturbs its own copy of J and
    B (seeded, ``pert_inertia_frac`` / ``pert_effect_frac``); the stack keeps the nominal table."""

    n_u = len(EFFECTORS)

    def __init__(self, table: PlantTable | str = "rlv_attitude", seed: int = 0,
                 exact: bool = False) -> None:
        self.table = load_plant_table(table) if isinstance(table, str) else table
        t = self.table
        self.rng = np.random.default_rng(seed)
        pert = np.random.default_rng(seed + 10_000)     # perturbation independent of the noise
        j = inertia_from_table(t)
        b = np.array(t["B_nm_per_unit"], dtype=float)
        if not exact:
            fj = float(t["pert_inertia_frac"])
            scale = 1.0 + pert.uniform(-fj, fj, size=4)
            j = j * np.array([[scale[0], 1.0, scale[3]], [1.0, scale[1], 1.0],
                              [scale[3], 1.0, scale[2]]])
            fb = float(t["pert_effect_frac"])
            b = b * (1.0 + pert.uniform(-fb, fb, size=b.shape[1]))[None, :]
        self.J = j
        self.J_inv = np.linalg.inv(j)
        self.B = b
        self.u_min = np.asarray(t["u_min"], dtype=float)
        self.u_max = np.asarray(t["u_max"], dtype=float)
        self.actuators = tuple(
            ActuatorSpec(n, ActuatorKind.THRUSTER if n.startswith("rcs") else ActuatorKind.SURFACE,
                         float(lo), float(hi)) for n, lo, hi in zip(EFFECTORS, self.u_min, self.u_max))
        self.rate_max = np.asarray(t["rate_max_per_s"], dtype=float)
        self.tau_act = np.asarray(t["tau_act_s"], dtype=float)
        self.sigma_att = float(t["sigma_att_rad"])
        self.sigma_rate = float(t["sigma_rate_rad_s"])
        self.sigma_u = np.asarray(t["sigma_u"], dtype=float)
        self.dt_int = float(t["dt_int_s"])
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.omega = np.zeros(3)
        self.delta = np.zeros(self.n_u)
        self.tau_dist_nm = np.zeros(3)
        self.t_us: int | None = None
        self.clear_faults()

    # ------------------------------------------------------------------ faults
    def clear_faults(self) -> None:
        self.eff = np.ones(self.n_u)
        self.locked = np.zeros(self.n_u, dtype=bool)
        self.lock_pos = np.zeros(self.n_u)
        self.off = np.zeros(self.n_u, dtype=bool)

    def inject_actuator_fault(self, fault: ActuatorFault) -> None:
        """The :class:`vehicles.base.Plant` interface: :meth:`set_actuator_fault`."""
        self.set_actuator_fault(int(fault.index), *paper_fault_kind(fault))

    def clear_actuator_fault(self, index: int | None = None) -> None:
        """Repair effector ``index`` (None = all)."""
        if index is None:
            self.clear_faults()
            return
        i = int(index)
        self.eff[i], self.locked[i], self.lock_pos[i], self.off[i] = 1.0, False, 0.0, False

    def set_actuator_fault(self, index: int, kind: str, value: float = math.nan) -> None:
        """``effectiveness`` (value in [0, 1]), ``lock`` (value = jammed position in the
        effector's unit, NaN = its present one), ``off`` (no moment, floats to neutral)."""
        i = int(index)
        if not 0 <= i < self.n_u:
            raise ValueError(f"effector index {index} not in 0..{self.n_u - 1}")
        if kind == "effectiveness":
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"effectiveness must be in [0, 1], got {value}")
            self.eff[i] = float(value)
        elif kind == "lock":
            self.locked[i] = True
            pos = self.delta[i] if math.isnan(value) else float(value)
            self.lock_pos[i] = min(max(pos, self.u_min[i]), self.u_max[i])
            self.delta[i] = self.lock_pos[i]
        elif kind == "off":
            self.off[i] = True
        else:
            raise ValueError(f"fault kind must be one of {FAULT_KINDS}, got {kind!r}")

    # ------------------------------------------------------------------ dynamics
    def _deriv(self, q: np.ndarray, omega: np.ndarray, delta: np.ndarray,
               u_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d_delta = np.clip((u_c - delta) / self.tau_act, -self.rate_max, self.rate_max)
        d_delta[self.locked] = 0.0
        moment_eff = np.where(self.off, 0.0, self.eff)
        tau = self.B @ (moment_eff * delta) + self.tau_dist_nm
        h = self.J @ omega
        w_x_h = np.array([omega[1] * h[2] - omega[2] * h[1], omega[2] * h[0] - omega[0] * h[2],
                          omega[0] * h[1] - omega[1] * h[0]])    # omega x h (np.cross is slow)
        d_omega = self.J_inv @ (tau - w_x_h)
        w, x, y, z = q
        p, qq, r = omega
        d_q = 0.5 * np.array([-x * p - y * qq - z * r, w * p + y * r - z * qq,
                              w * qq - x * r + z * p, w * r + x * qq - y * p])
        return d_q, d_omega, d_delta

    def _integrate(self, u_c: np.ndarray, dt: float) -> None:
        g, w, d = self.q, self.omega, self.delta
        k1 = self._deriv(g, w, d, u_c)
        k2 = self._deriv(g + 0.5 * dt * k1[0], w + 0.5 * dt * k1[1], d + 0.5 * dt * k1[2], u_c)
        k3 = self._deriv(g + 0.5 * dt * k2[0], w + 0.5 * dt * k2[1], d + 0.5 * dt * k2[2], u_c)
        k4 = self._deriv(g + dt * k3[0], w + dt * k3[1], d + dt * k3[2], u_c)
        q = g + dt / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        self.q = q / np.linalg.norm(q)
        self.omega = w + dt / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.delta = d + dt / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        self.delta[self.locked] = self.lock_pos[self.locked]

    @property
    def gamma(self) -> np.ndarray:
        """Euler angles [phi, theta, psi] (rad) of the attitude quaternion."""
        return euler_from_quat(self.q)

    def step(self, cmd: PlantCommand | None, now_us: int) -> PlantSample:
        """Apply ``cmd`` (held) from the last step's time to ``now_us``; return the sample at
        ``now_us``. ``cmd`` None = all effectors commanded to neutral."""
        u_c = np.zeros(self.n_u) if cmd is None else np.asarray(cmd.u, dtype=float)
        if u_c.shape != (self.n_u,):
            raise ValueError(f"command must have {self.n_u} entries, got shape {u_c.shape}")
        u_c = np.clip(np.nan_to_num(u_c), self.u_min, self.u_max)
        u_c = np.where(self.off, 0.0, u_c)                 # off: floats / jets closed
        if self.t_us is not None and now_us > self.t_us:
            span = (now_us - self.t_us) * 1e-6
            n = max(1, int(math.ceil(span / self.dt_int - 1e-9)))
            dt = span / n
            for _ in range(n):
                self._integrate(u_c, dt)
        self.t_us = int(now_us)
        gamma = self.gamma
        y = np.concatenate([gamma + self.rng.normal(0.0, self.sigma_att, 3),
                            self.omega + self.rng.normal(0.0, self.sigma_rate, 3)])
        u_meas = self.delta + self.rng.normal(0.0, 1.0, self.n_u) * self.sigma_u
        return PlantSample(int(now_us), y, u_meas)

    def truth(self) -> dict[str, float]:
        """True state: angles (rad), rates (rad/s), effector positions, applied torque (N m)."""
        moment_eff = np.where(self.off, 0.0, self.eff)
        tau = self.B @ (moment_eff * self.delta)
        gamma = self.gamma
        out = {"phi_rad": float(gamma[0]), "theta_rad": float(gamma[1]),
               "psi_rad": float(gamma[2]), "qw": float(self.q[0]), "qx": float(self.q[1]),
               "qy": float(self.q[2]), "qz": float(self.q[3]), "p_rad_s": float(self.omega[0]),
               "q_rad_s": float(self.omega[1]), "r_rad_s": float(self.omega[2]),
               "L_nm": float(tau[0]), "M_nm": float(tau[1]), "N_nm": float(tau[2])}
        for name, d in zip(EFFECTORS, self.delta):
            out[f"delta_{name}"] = float(d)
        return out

    def effective_b(self) -> np.ndarray:
        """The true B diag(eff) (zero columns for 'off'); for metrics, never for the stack."""
        return self.B * np.where(self.off, 0.0, self.eff)[None, :]
