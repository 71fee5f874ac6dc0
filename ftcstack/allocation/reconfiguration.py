"""Reconfiguration: the fault reaction handed to the controllers and the mixer, one topic a tick.

From the FaultReport (the accepted effectiveness, the DFTC cutback gain) and the AttainableSet of
that effectiveness, the stage computes the :class:`~ftcstack.topics.ReconfigurationCommand`:

* bumpless re-allocation: when the effectiveness in use changes from e_old to e_new, the mixer
  delivers ``dM = B[:3] ((e_old - e_new) * u)`` more torque for the same demand (u the last
  allocated rotor thrusts), torque the rate integrators had been making up for; they give
  back ``CA_SHIFT_K dM``, bounded by their pre-fault trim (``CA_SHIFT_BND`` 1: when yaw is given
  up, 2: always, 0: never). Bounded when yaw is given up because the mixer cannot make all of
  the deficit up there (a quad's one-sided axis: the full shift wound the integrators into
  their limits against it); the full shift with full control (X8: half the attitude
  transient). CA_SHIFT_K 0.5: the P term makes up part of the change and the spinning-down
  rotor still gives some thrust (X8 motor 1 off: 0.5 gave a 3.1 deg per-axis peak, 1.0
  3.8-4.1 deg, 0.3 4.6 deg).
* the attainable set's consequences: yaw given up (attitude and rate loops), the relaxed-hover
  roll/pitch torque bias (``MC_RH_BIAS``), the position controller's thrust and tilt limits
  (``MC_RH_TILT`` in relaxed hover) and horizontal guidance gain (``MC_RH_KXY``).
* the DFTC application (Zhu, Lawrence, Fisher, Shtessel, Hodel & Lu, "Direct Fault Tolerant
  RLV Attitude Control - A Singular Perturbation Approach", AIAA GNC 2002): the cutback gain
  K_eff into the attitude and horizontal guidance gains (``MC_DFTC_EN``) and the mixer's
  direction policy for an unattainable torque (``CA_DIR_POLICY`` on the rows ``FD_SAT_AXES``,
  with the saturation monitor's per-axis weights).

Relaxed hover (Theilliol, Zhang, Chamseddine et al., "Fault-Tolerant Control Methods Design:
Applications to UAVs Testbed": a quadrotor with a motor lost spins at ~20 rad/s): the averaged
tilt follows the thrust-vector command slowly and not in its direction (the one-sided
roll/pitch authority, the spin), so the horizontal guidance gains are scaled by ``MC_RH_KXY``
(at full gain the velocity error whirled at 1-2 m/s with a 26 deg tilt demand); the roll/pitch
authority about the dead rotor's axis is one-sided by construction, so the saturation monitor
reads the spinning equilibrium itself as a demand short of authority: no DFTC cutback there (it
slowed the tilt and position loops 5x: 10-16 m drift, against 1.2-1.5 m without). The rotors
opposite the dead ones make the only torque about the dead rotors' axis, one-sided from idle;
the bias (``MC_RH_BIAS`` x the hover share on the dead rotors' side, the other way) runs them
off idle so that the spinning roll/pitch loop can modulate both ways.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np

from ftcstack.allocation.effectiveness import multirotor_effectiveness
from ftcstack.config import AirframeConfig
from ftcstack.control.common import G_M_S2, estimate_thrust_max_n
from ftcstack.params import ParamStage
from ftcstack.topics import ActuatorSetpoint, AttainableSet, FaultReport, ReconfigurationCommand


@dataclass(frozen=True, slots=True)
class ReconfigurationSettings:
    """What :meth:`Reconfiguration.configure` derives from the parameters."""

    shift_k: float                   # CA_SHIFT_K
    shift_bound_mode: int            # CA_SHIFT_BND
    spin_comp: bool                  # CA_SPIN_COMP
    rh_bias: float                   # MC_RH_BIAS
    rh_tilt_rad: float               # MC_RH_TILT in rad
    rh_kxy: float                    # MC_RH_KXY
    dftc_enabled: bool               # MC_DFTC_EN
    direction_policy: int            # CA_DIR_POLICY
    direction_axes: tuple[int, ...]  # FD_SAT_AXES: (0, 1) or (0, 1, 2)


@dataclass(frozen=True, slots=True)
class _Limits:
    """The part of the command that follows the attainable set."""

    yaw_free: bool
    torque_bias_nm: tuple[float, float]
    thrust_max_n: float
    tilt_max_rad: float


class Reconfiguration(ParamStage):
    """FaultReport + AttainableSet -> ReconfigurationCommand (see the module docstring).

    ``b_nominal`` (4, n_a) the nominal effectiveness, ``hover_thrust_n`` m_nom g, and the
    position controller's nominal thrust ceiling and tilt limit (restored with full control)."""

    PARAMS: ClassVar[tuple[str, ...]] = (
        "CA_SHIFT_K", "CA_SHIFT_BND", "CA_SPIN_COMP", "MC_RH_BIAS", "MC_RH_TILT", "MC_RH_KXY",
        "MC_DFTC_EN", "CA_DIR_POLICY", "FD_SAT_AXES")

    def __init__(self, params: Mapping[str, float], b_nominal: np.ndarray, hover_thrust_n: float,
                 thrust_max_nominal_n: float, tilt_max_nominal_rad: float) -> None:
        self.b_nominal = np.array(b_nominal, dtype=float)
        self.n_a = self.b_nominal.shape[1]
        self.hover_thrust_n = float(hover_thrust_n)
        self.thrust_max_nominal_n = float(thrust_max_nominal_n)
        self.tilt_max_nominal_rad = float(tilt_max_nominal_rad)
        #: the effectiveness in use (published arrays are never modified afterwards)
        self._effectiveness = np.ones(self.n_a)
        self._attainable: AttainableSet | None = None
        self._limits = _Limits(False, (0.0, 0.0), self.thrust_max_nominal_n,
                               self.tilt_max_nominal_rad)
        self._stale = True
        self.configure(params)

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig,
                      params: Mapping[str, float]) -> "Reconfiguration":
        """Nominal B, hover thrust and the position controller's nominal limits of ``airframe``."""
        return cls(params, multirotor_effectiveness(airframe), airframe.mass_kg * G_M_S2,
                   estimate_thrust_max_n(airframe), math.radians(airframe.gains.max_tilt_deg))

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = ReconfigurationSettings(
            shift_k=params["CA_SHIFT_K"], shift_bound_mode=int(params["CA_SHIFT_BND"]),
            spin_comp=bool(params["CA_SPIN_COMP"]), rh_bias=params["MC_RH_BIAS"],
            rh_tilt_rad=float(np.radians(params["MC_RH_TILT"])), rh_kxy=float(params["MC_RH_KXY"]),
            dftc_enabled=bool(params["MC_DFTC_EN"]),
            direction_policy=int(params["CA_DIR_POLICY"]),
            direction_axes=(0, 1, 2) if params["FD_SAT_AXES"] else (0, 1))
        self._stale = True           # the limits follow the new settings at the next step

    @property
    def effectiveness(self) -> np.ndarray:
        """The effectiveness in use (the last published array)."""
        return self._effectiveness

    # ------------------------------------------------------------------ per tick
    def accept(self, report: FaultReport, actuator_sp: ActuatorSetpoint | None,
               flying: bool) -> tuple[bool, np.ndarray | None]:
        """Take the report's accepted effectiveness: (changed, the mixer's torque change dM
        (N m) for the last allocated thrusts, None when not flying or unchanged)."""
        e_old = self._effectiveness
        e_new = report.effectiveness_accepted
        changed = bool((e_new != e_old).any())
        dm = None
        if changed:
            if actuator_sp is not None and flying:
                dm = self.b_nominal[:3] @ ((e_old - e_new) * actuator_sp.effort)
            self._effectiveness = np.array(e_new, dtype=float)
        return changed, dm

    def step(self, now_us: int, report: FaultReport, attainable: AttainableSet,
             torque_change_nm: np.ndarray | None,
             direction_weights: np.ndarray | None) -> ReconfigurationCommand:
        """The command of this tick, after :meth:`accept` and the attainable-set update.

        ``attainable``: the set of the effectiveness in use; ``torque_change_nm``: what
        :meth:`accept` returned; ``direction_weights``: the saturation monitor's per-axis
        weights (minimum-time direction policy)."""
        s = self.settings
        if attainable is not self._attainable or self._stale:
            self._limits = self._attainable_limits(attainable)
            self._attainable = attainable
            self._stale = False
        lim = self._limits
        mode = attainable.mode
        shift = None
        if torque_change_nm is not None:
            shift = torque_change_nm * s.shift_k
        bounded = s.shift_bound_mode == 2 or (s.shift_bound_mode == 1 and mode != "full")
        k = report.cutback_gain if s.dftc_enabled else 1.0
        if mode == "relaxed_hover":
            k = 1.0
        return ReconfigurationCommand(
            timestamp_us=now_us, effectiveness=self._effectiveness, yaw_free=lim.yaw_free,
            spin_comp=s.spin_comp, torque_bias_nm=lim.torque_bias_nm,
            thrust_max_n=lim.thrust_max_n, tilt_max_rad=lim.tilt_max_rad,
            xy_gain=s.rh_kxy if mode == "relaxed_hover" else 1.0, cutback_gain=k,
            integrator_shift_nm=shift, shift_bounded=bounded,
            direction_policy=s.direction_policy, direction_axes=s.direction_axes,
            direction_weights=direction_weights)

    def _attainable_limits(self, att: AttainableSet) -> _Limits:
        """Yaw free, relaxed-hover torque bias, thrust and tilt limits of an attainable set."""
        s = self.settings
        bias = np.zeros(2)
        if att.mode == "relaxed_hover":
            share = self.hover_thrust_n / self.n_a
            bias = -self.b_nominal[:2, att.dead].sum(axis=1) * share * s.rh_bias
        t_nom, tilt_nom = self.thrust_max_nominal_n, self.tilt_max_nominal_rad
        if att.mode == "full" and bool(np.all(att.effectiveness >= 1.0)):
            t_lim, tilt_lim = t_nom, tilt_nom
        else:
            t_max = att.thrust_max_n if att.mode == "full" else att.thrust_max_yaw_free_n
            tilt = att.max_tilt_rad if att.max_tilt_rad > 0.0 else tilt_nom
            if att.mode == "relaxed_hover":
                tilt = min(tilt, s.rh_tilt_rad)
            t_lim, tilt_lim = min(t_nom, t_max), min(tilt_nom, tilt)
        return _Limits(not att.yaw_control, (float(bias[0]), float(bias[1])), t_lim, tilt_lim)


__all__ = ["Reconfiguration", "ReconfigurationSettings"]
