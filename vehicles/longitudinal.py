"""Longitudinal transport aircraft at constant speed: the world of Dhadekar & Talole,
"Fault Tolerant Longitudinal Aircraft Control" (IFAC ACODS 2018), eq. (1)-(3), with the Boeing 747 coefficients of configs/plants/
transport_longitudinal.yaml (Heffley & Jewell 1972, condition 7, via Caughey Table 5.3).

State x = [gamma, theta, q, de_lag, ds_lag] (rad, rad, rad/s, rad, rad):

    alpha   = theta - gamma + alpha_w(t)                       air-relative angle of attack
    gamma'  = -a0 (alpha - alpha0) - a1 (cos theta - cos theta0)                   (f1)
    theta'  = q
    q'      = a2 (alpha - alpha0) + a3 q + a1 a4 (cos theta - cos theta0)        (f2)
              + be de + bs ds + (be + bs) d_in(t)
    de_lag' = (sat(de_cmd) - de_lag) / tau_act,   ds_lag' likewise

with a0 = Z_alpha, a1 = g/V, a2 = M_alpha + M_alphadot Z_alpha, a3 = M_q + M_alphadot,
a4 = M_alphadot, be = M_delta_e + M_alphadot Z_delta_e, bs = stab_to_elev_effectiveness * be
(dimensional derivatives as in Nelson Table 4.2: Z_alpha = -(CL_alpha + CD) Q S / (m V),
M_alpha = Cm_alpha Q S c / Iy, M_q = Cm_q (c / 2V) Q S c / Iy, ...). de, ds are the surface
positions after the fault: effectiveness w: de = w de_lag; "lock": de = the locked value; "off":
de = 0 (w = 0, the paper's total failure).

Disturbances (paper Sec. 5): d_in(t) = d_in_amp sin(d_in_omega t), in radians of equivalent
surface deflection (our reading of "5 sin(2t)": 5 deg); the discrete 1-cos gust (eq. 33)
V_w = Vm/2 (1 - cos(pi x / dm)) for 0 <= x <= dm, Vm after, x = V (t - t_gust), entering as
alpha_w = -V_w / V (eq. 34) in both f1 and f2 (a wind along the pitch axis changes the lift and
the moment). ``start_gust(now_us)`` schedules it.

Order and units (the :class:`ftcstack.topics.PlantSample` / ``PlantCommand`` contract):

- ``u`` = [de_cmd elevator, ds_cmd stabilizer] (rad), each clipped to +-delta_max.
- ``y`` = [gamma, theta, q] (rad, rad, rad/s) with white noise (gamma/theta/q_noise).
- ``u_measured`` = [de, ds] (rad): the measured surface positions (after the fault), with
  surface_noise: this is how the stack's FDD sees w1.

Integration: fixed-step RK4 at ``plant_dt_s`` (the command held over the stack's tick).
``exact=False`` perturbs this plant's own copy of the aero derivatives (perturb_rel, seeded).
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.config import PlantTable
from ftcstack.topics import ActuatorKind, ActuatorSpec, PlantCommand, PlantSample
from vehicles.base import FaultTableMixin, Plant

#: aerodynamic derivatives the plant perturbs when ``exact=False``
_PERTURBED = ("CL_alpha", "Cm_alpha", "Cm_alphadot", "Cm_q", "Cm_delta_e", "CL_delta_e")
_KINDS = ("effectiveness", "lock", "off")


def model_coefficients(p: dict) -> dict[str, float]:
    """a0..a4, be, bs (Dhadekar & Talole 2018) from the flight condition and the derivatives in ``p``."""
    V = float(p["mach"]) * float(p["sound_speed_mps"])
    m = float(p["weight_N"]) / float(p["g_mps2"])
    qbar = 0.5 * float(p["rho_kgpm3"]) * V * V
    S, c, Iy = float(p["S_m2"]), float(p["cbar_m"]), float(p["Iy_kgm2"])
    z_alpha = -(float(p["CL_alpha"]) + float(p["CD"])) * qbar * S / (m * V)
    z_de = -float(p["CL_delta_e"]) * qbar * S / (m * V)
    k_m = qbar * S * c / Iy
    m_alpha = float(p["Cm_alpha"]) * k_m
    m_alphadot = float(p["Cm_alphadot"]) * c / (2.0 * V) * k_m
    m_q = float(p["Cm_q"]) * c / (2.0 * V) * k_m
    m_de = float(p["Cm_delta_e"]) * k_m
    be = m_de + m_alphadot * z_de
    return {"V": V, "a0": z_alpha, "a1": float(p["g_mps2"]) / V,
            "a2": m_alpha + m_alphadot * z_alpha, "a3": m_q + m_alphadot, "a4": m_alphadot,
            "be": be, "bs": float(p["stab_to_elev_effectiveness"]) * be,
            "alpha0": math.radians(float(p["alpha0_deg"])),
            "theta0": math.radians(float(p["theta0_deg"]))}


class LongitudinalPlant(FaultTableMixin, Plant[PlantCommand, PlantSample, dict[str, float]]):
    """The §001 world: (gamma, theta, q) + two first-order surface actuators, faults on the
    surface outputs, the 1-cos gust and the sinusoidal input disturbance."""

    n_u = 2
    n_y = 3

    def __init__(self, table: PlantTable, seed: int = 0, exact: bool = False) -> None:
        self.table = table
        self.rng = np.random.default_rng(seed)
        p = dict(table.values)
        if not exact:
            rel = float(table["perturb_rel"])
            for k in _PERTURBED:
                p[k] = float(p[k]) * (1.0 + rel * float(np.clip(self.rng.standard_normal(), -2, 2)))
        self.p = p
        self.c = model_coefficients(p)
        self.dt_s = float(table["plant_dt_s"])
        self.tau_act_s = float(table["actuator_tau_s"])
        self.delta_max_rad = math.radians(float(table["delta_max_deg"]))
        lim = self.delta_max_rad
        self.actuators = tuple(ActuatorSpec(n, ActuatorKind.SURFACE, -lim, lim)
                               for n in ("elevator", "stabilizer"))
        self.sig_y = np.radians([float(table["gamma_noise_deg"]), float(table["theta_noise_deg"]),
                                 float(table["q_noise_degps"])])
        self.sig_u = math.radians(float(table["surface_noise_deg"]))
        self.d_amp_rad = math.radians(float(table["d_in_amp_deg"]))
        self.d_omega = float(table["d_in_omega_radps"])
        self.gust_vm_mps = float(table["gust_Vm_mps"])
        self.gust_dm_m = float(table["gust_dm_m"])
        self.gust_t0_s: float | None = None
        self.x = [math.radians(float(table["gamma0_deg"])), math.radians(float(table["theta0_deg"])),
                  0.0, 0.0, 0.0]
        self.t_us = 0
        self.u_cmd = [0.0, 0.0]
        self._faults: dict[int, tuple[str, float]] = {}

    # --- faults and scheduled disturbances --------------------------------------------------
    def set_actuator_fault(self, index: int, kind: str, value: float = float("nan")) -> None:
        """Fault surface ``index`` (0 elevator, 1 stabilizer): "effectiveness" (value in [0, 1]
        scales the output), "lock" (value = locked position in rad, NaN = the current one),
        "off" (output 0)."""
        if index not in (0, 1) or kind not in _KINDS:
            raise ValueError(f"bad actuator fault {index!r} {kind!r}")
        if kind == "effectiveness":
            value = float(np.clip(value, 0.0, 1.0))
        elif kind == "lock" and math.isnan(value):
            value = self._outputs(self.x)[index]
        self._faults[index] = (kind, float(value) if kind != "off" else 0.0)

    def start_gust(self, now_us: int) -> None:
        """Start the discrete 1-cos gust (eq. 33) at ``now_us``."""
        self.gust_t0_s = now_us * 1e-6

    def effectiveness(self, index: int) -> float:
        """The true w_i (1 healthy; 0 off; NaN locked)."""
        kind, val = self._faults.get(index, ("effectiveness", 1.0))
        return {"effectiveness": val, "off": 0.0}.get(kind, float("nan"))

    # --- model --------------------------------------------------------------------------------
    def alpha_wind(self, t_s: float) -> float:
        """alpha_w = -V_w / V (eq. 33-34), rad."""
        if self.gust_t0_s is None or t_s < self.gust_t0_s:
            return 0.0
        x = self.c["V"] * (t_s - self.gust_t0_s)
        vw = self.gust_vm_mps if x > self.gust_dm_m else \
            0.5 * self.gust_vm_mps * (1.0 - math.cos(math.pi * x / self.gust_dm_m))
        return -vw / self.c["V"]

    def d_in(self, t_s: float) -> float:
        """Input-channel disturbance (rad of equivalent deflection)."""
        return self.d_amp_rad * math.sin(self.d_omega * t_s)

    def _outputs(self, x: list[float]) -> list[float]:
        out = [x[3], x[4]]
        for i, (kind, val) in self._faults.items():
            out[i] = out[i] * val if kind == "effectiveness" else val
        return out

    def deriv(self, x: list[float], t_s: float) -> list[float]:
        c = self.c
        gamma, theta, q = x[0], x[1], x[2]
        de, ds = self._outputs(x)
        alpha = theta - gamma + self.alpha_wind(t_s) - c["alpha0"]
        dcos = math.cos(theta) - math.cos(c["theta0"])
        f1 = -c["a0"] * alpha - c["a1"] * dcos
        f2 = c["a2"] * alpha + c["a3"] * q + c["a1"] * c["a4"] * dcos
        qd = f2 + c["be"] * de + c["bs"] * ds + (c["be"] + c["bs"]) * self.d_in(t_s)
        return [f1, q, qd, (self.u_cmd[0] - x[3]) / self.tau_act_s,
                (self.u_cmd[1] - x[4]) / self.tau_act_s]

    # --- stepping --------------------------------------------------------------------------------
    def step(self, cmd: PlantCommand, now_us: int) -> PlantSample:
        """Integrate (t_us, now_us] with ``cmd`` held (RK4), return the sample at ``now_us``."""
        lim = self.delta_max_rad
        u = np.asarray(cmd.u, dtype=float)
        self.u_cmd = [min(lim, max(-lim, float(u[0]))), min(lim, max(-lim, float(u[1])))]
        t_end = now_us * 1e-6
        t = self.t_us * 1e-6
        n = max(1, int(math.ceil((t_end - t) / self.dt_s - 1e-9))) if t_end > t else 0
        h = (t_end - t) / n if n else 0.0
        x = self.x
        for _ in range(n):
            k1 = self.deriv(x, t)
            k2 = self.deriv([a + 0.5 * h * b for a, b in zip(x, k1)], t + 0.5 * h)
            k3 = self.deriv([a + 0.5 * h * b for a, b in zip(x, k2)], t + 0.5 * h)
            k4 = self.deriv([a + h * b for a, b in zip(x, k3)], t + h)
            x = [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                 for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
            t += h
        self.x = x
        self.t_us = now_us
        return self.sample()

    def sample(self) -> PlantSample:
        """Noisy outputs and measured surface positions now."""
        y = np.array(self.x[:3]) + self.sig_y * self.rng.standard_normal(3)
        um = np.array(self._outputs(self.x)) + self.sig_u * self.rng.standard_normal(2)
        return PlantSample(self.t_us, y, um)

    def truth(self) -> dict[str, float]:
        """True state, surfaces, disturbances and effectiveness now (SI, rad)."""
        t = self.t_us * 1e-6
        de, ds = self._outputs(self.x)
        aw = self.alpha_wind(t)
        xd = self.deriv(self.x, t)
        return {"gamma_rad": self.x[0], "theta_rad": self.x[1], "q_radps": self.x[2],
                "alpha_rad": self.x[1] - self.x[0] + aw, "alpha_wind_rad": aw,
                "gamma_dot_radps": xd[0], "q_dot_radps2": xd[2],
                "delta_e_rad": de, "delta_s_rad": ds,
                "delta_e_lag_rad": self.x[3], "delta_s_lag_rad": self.x[4],
                "delta_e_cmd_rad": self.u_cmd[0], "delta_s_cmd_rad": self.u_cmd[1],
                "d_in_rad": self.d_in(t), "w1": self.effectiveness(0), "w2": self.effectiveness(1),
                "moment_e_radps2": self.c["be"] * de, "moment_s_radps2": self.c["bs"] * ds}
