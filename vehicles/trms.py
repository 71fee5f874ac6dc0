"""Twin-rotor MIMO system (Feedback Instruments TRMS 33-220): the world of
the adaptive robust fault-tolerant control thesis (ARFTC / AMMFTC / FTAC on the TRMS).

The manufacturer's nonlinear model (configs/plants/trms.yaml, source ``feedback_manual``),
equations numbered here (M1)-(M10):

    (M1) I1 psi'' = M1 - M_FG - M_Bpsi - M_G               elevation (vertical plane)
    (M2) M1 = a1 tau1 |tau1| + b1 tau1                      main rotor thrust moment
    (M3) M_FG = Mg sin(psi)                                 gravity
    (M4) M_Bpsi = B1psi psi' + B2psi sign(psi')             friction (opposing the motion)
    (M5) M_G = Kgy M1 phi' cos(psi)                         gyroscopic moment
    (M6) I2 phi'' = M2 - M_Bphi - M_R                       azimuth (horizontal plane)
    (M7) M2 = a2 tau2 |tau2| + b2 tau2,  M_Bphi = B1phi phi' + B2phi sign(phi')
    (M8) M_R = Kc (T0 s + 1)/(Tp s + 1) tau1                main rotor reaction on azimuth
         = Kc [ (T0/Tp) tau1 + (1 - T0/Tp) x_R ],  x_R' = (tau1 - x_R)/Tp
    (M9) T11 tau1' = k1 u1 - T10 tau1                       main motor / rotor momentum
    (M10) T21 tau2' = k2 u2 - T20 tau2                      tail motor

The manual writes tau^2; we use tau|tau| so a reversed rotor pushes the other way. sign() is
smoothed as tanh(w / 0.01 rad/s) for the fixed-step RK4 (``plant_dt_s``).

Order and units (the :class:`ftcstack.topics.PlantSample` / ``PlantCommand`` contract):

- ``u`` = [u1 main rotor input (V), u2 tail rotor input (V)], each clipped to +-``u_max_V``.
- ``y`` = [psi elevation (rad), phi azimuth (rad), tau1, tau2]: the two encoder angles
  (``angle_noise_rad`` white noise, then quantised to ``encoder_counts_per_rev``) and the two
  rotor tachogenerators in the model's momentum units (``tacho_noise``).
- ``u_measured`` = [NaN, NaN]: the drive voltages actually applied are not measured.

Actuator faults act on the applied voltage (the thesis' failure model): "effectiveness"
u = K v (K = value in [0, 1]), "lock" u = value (NaN: the voltage applied at injection),
"off" u = 0. ``exact=False`` perturbs this plant's own copy of the physical parameters
(``perturb_rel``, seeded) so the stack's nominal model is never exactly right.
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.config import PlantTable
from ftcstack.topics import ActuatorKind, ActuatorSpec, PlantCommand, PlantSample
from vehicles.base import FaultTableMixin, Plant

#: parameters the plant perturbs when ``exact=False``
_PERTURBED = ("I1_kgm2", "I2_kgm2", "a1", "b1", "a2", "b2", "Mg_Nm", "B1psi_Nms", "B1phi_Nms",
              "Kc_Nm", "k1", "k2")
_SIGN_W_RADPS = 0.01


def _sgn(w: float) -> float:
    return math.tanh(w / _SIGN_W_RADPS)


class TrmsPlant(FaultTableMixin, Plant[PlantCommand, PlantSample, dict[str, float]]):
    """The TRMS world: state x = [psi, psi', phi, phi', tau1, tau2, x_R] (rad, rad/s, model
    units), RK4 at ``plant_dt_s``, faults on the two drive voltages."""

    n_u = 2
    n_y = 4
    _NAMES = ("main_rotor", "tail_rotor")

    def __init__(self, table: PlantTable, seed: int = 0, exact: bool = False) -> None:
        self.table = table
        self.rng = np.random.default_rng(seed)
        p = {k: float(table[k]) for k in _PERTURBED}
        p.update({k: float(table[k]) for k in ("B2psi_Nm", "B2phi_Nm", "Kgy_s", "T11_s", "T10",
                                              "T21_s", "T20", "Tp_s", "T0_s", "u_max_V")})
        if not exact:
            rel = float(table["perturb_rel"])
            for k in _PERTURBED:
                p[k] *= 1.0 + rel * float(np.clip(self.rng.standard_normal(), -2.0, 2.0))
        self.p = p
        self.dt_s = float(table["plant_dt_s"])
        self.q_rad = 2.0 * math.pi / float(table["encoder_counts_per_rev"])
        self.angle_noise_rad = float(table["angle_noise_rad"])
        self.tacho_noise = float(table["tacho_noise"])
        u_max = p["u_max_V"]          # no ActuatorKind for a drive voltage: THRUSTER, bounds in V
        self.actuators = tuple(ActuatorSpec(n, ActuatorKind.THRUSTER, -u_max, u_max)
                               for n in self._NAMES)
        self.x = np.zeros(7)
        self.t_us = 0
        self.u_applied = np.zeros(2)
        self.u_cmd = np.zeros(2)
        self._faults: dict[int, tuple[str, float]] = {}

    # ------------------------------------------------------------------ faults
    def set_actuator_fault(self, index: int, kind: str, value: float = float("nan")) -> None:
        """Fault actuator ``index`` (0 main, 1 tail): "effectiveness" (u = value v, value in
        [0, 1]), "lock" (u = value V; NaN = the voltage applied now) or "off" (u = 0)."""
        if index not in (0, 1):
            raise ValueError(f"actuator index {index} not in (0, 1)")
        if kind == "effectiveness":
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"effectiveness {value} not in [0, 1]")
        elif kind == "lock":
            if math.isnan(value):
                value = float(self.u_applied[index])
        elif kind == "off":
            value = 0.0
        else:
            raise ValueError(f"unknown actuator fault kind {kind!r}")
        self._faults[index] = (kind, float(value))

    def _apply_faults(self, v: np.ndarray) -> np.ndarray:
        u = np.clip(v, -self.p["u_max_V"], self.p["u_max_V"])
        for i, (kind, val) in self._faults.items():
            if kind == "effectiveness":
                u[i] = val * u[i]
            elif kind == "lock":
                u[i] = val
            else:
                u[i] = 0.0
        return u

    # ------------------------------------------------------------------ dynamics
    def moments(self, x: np.ndarray) -> dict[str, float]:
        """The moments of (M1)-(M8) at state x (N m)."""
        p = self.p
        psi, dpsi, _phi, dphi, tau1, tau2, xr = x
        m1 = p["a1"] * tau1 * abs(tau1) + p["b1"] * tau1
        m2 = p["a2"] * tau2 * abs(tau2) + p["b2"] * tau2
        r = p["T0_s"] / p["Tp_s"]
        return {"M1": m1, "M2": m2,
                "M_FG": p["Mg_Nm"] * math.sin(psi),
                "M_Bpsi": p["B1psi_Nms"] * dpsi + p["B2psi_Nm"] * _sgn(dpsi),
                "M_G": p["Kgy_s"] * m1 * dphi * math.cos(psi),
                "M_Bphi": p["B1phi_Nms"] * dphi + p["B2phi_Nm"] * _sgn(dphi),
                "M_R": p["Kc_Nm"] * (r * tau1 + (1.0 - r) * xr)}

    def deriv(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x' of (M1)-(M10) for applied voltages u."""
        p = self.p
        m = self.moments(x)
        return np.array([
            x[1],
            (m["M1"] - m["M_FG"] - m["M_Bpsi"] - m["M_G"]) / p["I1_kgm2"],
            x[3],
            (m["M2"] - m["M_Bphi"] - m["M_R"]) / p["I2_kgm2"],
            (p["k1"] * u[0] - p["T10"] * x[4]) / p["T11_s"],
            (p["k2"] * u[1] - p["T20"] * x[5]) / p["T21_s"],
            (x[4] - x[6]) / p["Tp_s"]])

    def trim(self, psi_rad: float, phi_rad: float = 0.0) -> np.ndarray:
        """Set the state to the equilibrium at (psi, phi) and return its inputs [u1, u2] (V)."""
        p = self.p
        need = p["Mg_Nm"] * math.sin(psi_rad)            # M1 = Mg sin psi
        tau1 = _inv_map(p["a1"], p["b1"], need)
        tau2 = _inv_map(p["a2"], p["b2"], p["Kc_Nm"] * tau1)   # M2 = M_R at rest
        self.x = np.array([psi_rad, 0.0, phi_rad, 0.0, tau1, tau2, tau1])
        u = np.array([p["T10"] * tau1 / p["k1"], p["T20"] * tau2 / p["k2"]])
        self.u_applied = u.copy()
        return u

    def step(self, cmd: PlantCommand, now_us: int) -> PlantSample:
        """Hold ``cmd.u`` (through limits and faults) from the last step to ``now_us``
        (RK4 at ``plant_dt_s``) and return the sensors' sample at ``now_us``."""
        self.u_cmd = np.asarray(cmd.u, dtype=float).copy()
        u = self._apply_faults(self.u_cmd.copy())
        self.u_applied = u
        span = (now_us - self.t_us) * 1e-6
        if span > 0.0:
            n = max(1, int(round(span / self.dt_s)))
            h = span / n
            x = self.x
            for _ in range(n):
                k1 = self.deriv(x, u)
                k2 = self.deriv(x + 0.5 * h * k1, u)
                k3 = self.deriv(x + 0.5 * h * k2, u)
                k4 = self.deriv(x + h * k3, u)
                x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            self.x = x
        self.t_us = now_us
        return self.sample()

    def sample(self) -> PlantSample:
        """What the encoders and tachos read now."""
        ang = self.x[[0, 2]] + self.angle_noise_rad * self.rng.standard_normal(2)
        ang = np.round(ang / self.q_rad) * self.q_rad
        tach = self.x[[4, 5]] + self.tacho_noise * self.rng.standard_normal(2)
        return PlantSample(self.t_us, np.concatenate([ang, tach]), np.full(2, np.nan))

    def truth(self) -> dict[str, float]:
        """True state, applied inputs and moments (for logs and metrics; never to the stack)."""
        out = {"psi_rad": float(self.x[0]), "dpsi_radps": float(self.x[1]),
               "phi_rad": float(self.x[2]), "dphi_radps": float(self.x[3]),
               "tau1": float(self.x[4]), "tau2": float(self.x[5]), "x_R": float(self.x[6]),
               "u1_V": float(self.u_applied[0]), "u2_V": float(self.u_applied[1]),
               "v1_V": float(self.u_cmd[0]), "v2_V": float(self.u_cmd[1])}
        out.update({k: float(v) for k, v in self.moments(self.x).items()})
        return out


def _inv_map(a: float, b: float, m: float) -> float:
    """tau with a tau|tau| + b tau = m (the thrust maps (M2), (M7) inverted)."""
    s = 1.0 if m >= 0.0 else -1.0
    return s * (-b + math.sqrt(b * b + 4.0 * a * abs(m))) / (2.0 * a)
