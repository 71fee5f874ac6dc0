"""Depth of saturation, effective depth, DFTC cutback gain and the minimum-time indicator
(direct fault-tolerant control by bandwidth cutback: Zhu, Lawrence, Fisher, Shtessel, Hodel & Lu,
"Direct Fault Tolerant RLV Attitude Control - A Singular Perturbation Approach", AIAA GNC 2002).

No fault identification here: the loss of authority is *inferred from saturation*.

* Attainable torque along a direction (:class:`AttainableTorque`), from the mixer's current
  B_eff = B diag(effectiveness) and the rotor bounds::

      s*(d) = max s   s.t.  B_tau u = s d,  u_min <= u <= u_max  [, b_T u = T_c]   (LP, DAQP)

  ``B_tau`` are the roll/pitch rows (``FD_SAT_AXES`` = 0, default: yaw is free, as the
  allocator's priorities roll/pitch > thrust > yaw give it up first) or roll/pitch/yaw (= 1).
  The thrust is free by default (``FD_SAT_THR`` = 0): the allocator meets a roll/pitch demand
  by moving the collective thrust, so that is the attitude loop's real authority; with
  ``FD_SAT_THR`` = 1 the torque is taken at the commanded collective thrust T_c (clipped into
  [b_T u_min, b_T u_max]), which reads a thrust demand beyond the torque-free range as a
  deep saturation.
* Depth a(t) = |tau_c| / s*(tau_c / |tau_c|), capped at ``FD_SAT_AMAX``; a <= 1 = attainable.
* Effective depth over the moving window T = ``FD_SAT_WIN``:
  a_eff(t) = (1/T) int_{t-T}^{t} kappa(a) dtau, kappa(a) = a^r, r = ``FD_SAT_R`` > 1
  (a ring buffer of kappa dt, samples before the first tick count as 0).
* Cutback gain K_eff = 1 / a_eff when a_eff > 1 else 1 (floored at ``MC_DFTC_KMIN``); the
  autopilot scales the attitude P gains and the horizontal guidance (position and velocity P)
  gains by it when ``MC_DFTC_EN`` = 1.
* Minimum-time indicator T_min: per axis a double integrator J_i e_i'' = tau_i brought to rest
  at the target by bang-bang control (:func:`bang_bang_time_s`, with the present rate and
  different accelerating / braking authority), over a few candidate torque directions (the
  command's, and J e: every axis arriving together rest-to-rest); T_min = min over the
  candidates of max over the axes. The cheaper candidate weights are handed to the mixer's
  minimum-time direction policy (``CA_DIR_POLICY`` = 2).

Cost (octo, CPU time per call on the 2-core dev box, a loaded machine): one LP ~10 us; a(t)
is recomputed every ``FD_SAT_DIV`` ticks (default 2: 125 Hz at a 250 Hz loop), T_min at 25 Hz
(4 LPs) and only when the tracking error or rate is not negligible: the monitor costs ~15 us per
tick in hover and ~25-30 us in saturated flight (mean; median in hover ~6 us replayed, ~15-20 us
in flight, after the parameters are read once per tick, the LP rows are a slice, not a fancy
index, and the window a list). The mixer's direction policies add one
LP (policy 1) or two (policy 2) on the saturated ticks only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np

from ftcstack.allocation.torque_lp import SAT_AXES, THRUST_ROW, AttainableTorque
from ftcstack.config import AirframeConfig
from ftcstack.params import ParamStage
from ftcstack.topics import AllocatorStatus, AttitudeTracking, VirtualCommand

#: errors below this (rad) and rates below E_TOL * 10 / s count as "at the target" for T_min
E_TOL_RAD = 0.01
T_MIN_RATE_HZ = 25.0
#: (B_eff, u_min, u_max) of the allocator's last step
_Geometry = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True, slots=True)
class SaturationState:
    """a(t), a_eff, K_eff (computed; applied only when MC_DFTC_EN = 1) and T_min (s, NaN =
    not computed: not flying / no tracking information)."""

    depth: float
    depth_eff: float
    cutback_gain: float
    min_time_s: float


def bang_bang_time_s(dist: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                     brake: np.ndarray) -> np.ndarray:
    """Minimum time to bring a double integrator to rest at the target, per axis (arrays).

    ``dist`` >= 0 to go, ``vel`` towards the target (negative = moving away), at most ``acc``
    towards the target and ``brake`` away from it (> 0). Without overshoot
    (vel^2 / (2 brake) <= dist)::

        v_p = sqrt((dist + vel^2 / (2 acc)) 2 acc brake / (acc + brake)),
        T = (v_p - vel) / acc + v_p / brake

    otherwise brake to rest (vel / brake) past the target by d' = vel^2 / (2 brake) - dist and
    come back rest-to-rest, sqrt(2 d' (acc + brake) / (acc brake)). Rest-to-rest with
    acc = brake = A gives 2 sqrt(dist / A). Zero authority gives inf.
    """
    dist = np.asarray(dist, dtype=float)
    vel = np.asarray(vel, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        acc = np.asarray(acc, dtype=float)
        brake = np.asarray(brake, dtype=float)
        both = acc + brake
        prod = acc * brake
        stop = np.where(vel > 0.0, vel * vel / (2.0 * brake), 0.0)
        over = stop > dist
        vp = np.sqrt(np.maximum(dist + vel * vel / (2.0 * acc), 0.0) * 2.0 * prod / both)
        t_direct = (vp - vel) / acc + vp / brake
        back = np.maximum(stop - dist, 0.0)
        t_over = vel / brake + np.sqrt(2.0 * back * both / prod)
        t = np.where(over, t_over, t_direct)
        zero = (dist <= 0.0) & (vel == 0.0)
        t = np.where(zero, 0.0, t)
        t = np.where((~zero) & ((acc <= 0.0) | (brake <= 0.0)), np.inf, t)
    return np.where(np.isnan(t), np.inf, t)


class EffectiveDepth:
    """a_eff(t) = (1/T) int_{t-T}^{t} a^r dtau over a ring buffer of ``n`` samples of
    kappa(a) dt (T = n * dt_nominal)."""

    def __init__(self, window_s: float, dt_s: float, r: float) -> None:
        if not (window_s > 0.0 and dt_s > 0.0 and r > 1.0):
            raise ValueError(f"need window_s > 0, dt_s > 0, r > 1; got {window_s}, {dt_s}, {r}")
        self.window_s = float(window_s)
        self.dt_s = float(dt_s)
        self.r = float(r)
        self.n = max(1, int(round(window_s / dt_s)))
        self._buf = [0.0] * self.n       # a list: per-sample access is cheaper than numpy's
        self._i = 0
        self._sum = 0.0

    def reset(self) -> None:
        self._buf = [0.0] * self.n
        self._i = 0
        self._sum = 0.0

    def kappa(self, a: float) -> float:
        """kappa(a) = a^r (class K: kappa(0) = 0, kappa(1) = 1, < a below 1, > a above)."""
        return a ** self.r if a > 0.0 else 0.0

    def update(self, a: float, dt_s: float | None = None) -> float:
        """Add a sample of a held for ``dt_s`` (default the nominal dt); returns a_eff."""
        dt = self.dt_s if dt_s is None else dt_s
        v = self.kappa(a) * dt
        i = self._i
        self._sum += v - self._buf[i]
        self._buf[i] = v
        i += 1
        if i == self.n:
            i = 0
            self._sum = float(np.add.reduce(np.array(self._buf)))  # no drift of the running sum
        self._i = i
        return self.value

    @property
    def value(self) -> float:
        return max(0.0, self._sum) / self.window_s


def cutback_gain(a_eff: float, k_min: float = 0.0) -> float:
    """K_eff = 1 / a_eff when a_eff > 1, else 1 (not below ``k_min``)."""
    k = 1.0 / a_eff if a_eff > 1.0 else 1.0
    return k if k > k_min else k_min


@dataclass(frozen=True, slots=True)
class SaturationSettings:
    """What :meth:`SaturationMonitor.configure` derives from the FD_SAT_* / MC_DFTC_KMIN
    parameters."""

    window_s: float      #: FD_SAT_WIN, the moving window T of a_eff
    r: float             #: FD_SAT_R, kappa(a) = a^r
    a_max: float         #: FD_SAT_AMAX, cap of a(t)
    div: int             #: FD_SAT_DIV, a(t) every this many ticks
    axes_mode: int       #: FD_SAT_AXES: 0 roll/pitch, 1 roll/pitch/yaw
    at_thrust: bool      #: FD_SAT_THR: attainable torque at the commanded thrust
    k_min: float         #: MC_DFTC_KMIN, floor of K_eff


class SaturationMonitor(ParamStage):
    """a(t), a_eff, K_eff and T_min each tick from the stack's own last virtual demand, the
    mixer's B_eff and bounds of its last step (the :class:`AllocatorStatus` fields
    ``b_effective``, ``u_min``, ``u_max``) and, for T_min, the attitude tracking error and body
    rate of the last attitude step (:class:`AttitudeTracking`).

    Publishes ``direction_weights`` (per torque axis, for the mixer's minimum-time policy)."""

    PARAMS: ClassVar[tuple[str, ...]] = ("FD_SAT_WIN", "FD_SAT_R", "FD_SAT_AMAX", "FD_SAT_DIV",
                                         "FD_SAT_AXES", "FD_SAT_THR", "MC_DFTC_KMIN")

    def __init__(self, n_a: int, inertia_kg_m2: Sequence[float], tick_hz: float,
                 params: Mapping[str, float]) -> None:
        self.n_a = int(n_a)
        self.inertia = np.asarray(inertia_kg_m2, dtype=float)
        if self.inertia.shape != (3,) or not np.all(self.inertia > 0.0):
            raise ValueError(f"inertia_kg_m2 must be 3 positive numbers, got {inertia_kg_m2}")
        self.tick_hz = float(tick_hz)
        self.dt_s = 1.0 / self.tick_hz
        self.events: list[str] = []
        self._lp: dict[tuple[int, bool], AttainableTorque] = {}
        self._window: EffectiveDepth | None = None
        self._tick = 0
        self._last_us: int | None = None
        self.depth = 0.0
        self.depth_eff = 0.0
        self.gain = 1.0
        self.min_time_s = math.nan
        self._tmin_div = max(1, int(round(self.tick_hz / T_MIN_RATE_HZ)))
        self._err: np.ndarray | None = None
        self._rate: np.ndarray | None = None
        #: per-axis weights of the torque command for the minimum-time direction (CA_DIR_POLICY 2)
        self.direction_weights = np.ones(3)
        self.state = SaturationState(0.0, 0.0, 1.0, math.nan)
        self.configure(params)

    @classmethod
    def from_airframe(cls, airframe: AirframeConfig, params: Mapping[str, float]) -> "SaturationMonitor":
        return cls(len(airframe.rotors), airframe.inertia_kg_m2, airframe.sensors.imu.rate_hz,
                   params)

    # ------------------------------------------------------------------ parameters
    def configure(self, params: Mapping[str, float]) -> None:
        """Settings from the parameters; a new window T or exponent r restarts a_eff's window."""
        self.settings = s = SaturationSettings(
            window_s=float(params["FD_SAT_WIN"]), r=float(params["FD_SAT_R"]),
            a_max=float(params["FD_SAT_AMAX"]), div=max(1, int(float(params["FD_SAT_DIV"]))),
            axes_mode=1 if float(params["FD_SAT_AXES"]) >= 1.0 else 0,
            at_thrust=float(params["FD_SAT_THR"]) >= 1.0, k_min=float(params["MC_DFTC_KMIN"]))
        w = self._window
        if w is None or w.window_s != s.window_s or w.r != s.r:
            self._window = EffectiveDepth(s.window_s, self.dt_s, s.r)

    def attainable(self, axes_mode: int, at_thrust: bool = False) -> AttainableTorque:
        """The LP for FD_SAT_AXES ``axes_mode`` (0 roll/pitch, 1 roll/pitch/yaw) and FD_SAT_THR
        ``at_thrust``, built once."""
        key = (axes_mode, bool(at_thrust))
        lp = self._lp.get(key)
        if lp is None:
            lp = self._lp[key] = AttainableTorque(self.n_a, SAT_AXES[axes_mode], bool(at_thrust))
        return lp

    def _track(self, tracking: AttitudeTracking | None) -> None:
        """The attitude loop's error (rad, FRD) and body rate (rad/s) of its last step."""
        if tracking is None or tracking.error_frd_rad is None or tracking.rate_frd_rad_s is None:
            self._err = self._rate = None
            return
        self._err = np.asarray(tracking.error_frd_rad, dtype=float)
        self._rate = np.asarray(tracking.rate_frd_rad_s, dtype=float)

    def reset(self) -> None:
        if self._window is not None:
            self._window.reset()
        self.depth = self.depth_eff = 0.0
        self.gain = 1.0
        self.min_time_s = math.nan

    # ------------------------------------------------------------------ per tick
    def step(self, now_us: int, virtual_cmd: VirtualCommand | None,
             allocator_status: AllocatorStatus | None,
             tracking: AttitudeTracking | None = None) -> SaturationState:
        """One tick on the last virtual demand, the last allocator status (None = not flying)
        and the last attitude tracking state (None = the attitude loop did not run)."""
        self._track(tracking)
        cfg = self.settings
        w = self._window
        dt = self.dt_s
        if self._last_us is not None and now_us > self._last_us:
            dt = min((now_us - self._last_us) * 1e-6, 0.1)
        self._last_us = now_us
        tick = self._tick
        self._tick = tick + 1
        mode = cfg.axes_mode
        flying = virtual_cmd is not None and allocator_status is not None
        geo: _Geometry | None = None
        if flying and allocator_status.b_effective is not None:
            geo = (allocator_status.b_effective, allocator_status.u_min, allocator_status.u_max)
        if geo is None:
            self.depth = 0.0
            self.min_time_s = math.nan
        else:
            if tick % cfg.div == 0:
                self.depth = self._depth(geo, virtual_cmd.v, mode)
            if tick % self._tmin_div == 0:
                self.min_time_s = self._min_time(geo, virtual_cmd.v, mode)
        self.depth_eff = w.update(self.depth, dt)
        self.gain = cutback_gain(self.depth_eff, cfg.k_min)
        self.state = SaturationState(self.depth, self.depth_eff, self.gain, self.min_time_s)
        return self.state

    def _depth(self, geo: _Geometry, v: np.ndarray, mode: int) -> float:
        """a = |tau_c| / s*(tau_c direction), capped at FD_SAT_AMAX."""
        b_eff, u_min, u_max = geo
        a_max = self.settings.a_max
        tau = v[:len(SAT_AXES[mode])]                       # rows (0, 1) or (0, 1, 2)
        norm = math.sqrt(float(tau.dot(tau)))               # = np.linalg.norm(tau)
        if not math.isfinite(norm):
            return a_max
        if norm < 1e-9:
            return 0.0
        s = self.attainable(mode, self.settings.at_thrust).max_torque_nm(b_eff, u_min, u_max, tau / norm, float(v[THRUST_ROW]))
        if s <= norm / a_max:
            return a_max
        return norm / s

    def _min_time(self, geo: _Geometry, v: np.ndarray, mode: int) -> float:
        """T_min over the candidate directions (see the module docstring); also sets
        ``direction_weights`` to the best candidate's."""
        e, wr = self._err, self._rate
        if e is None or wr is None:
            return math.nan
        axes = list(SAT_AXES[mode])
        e = e[axes]
        wr = wr[axes]
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(wr))):
            return math.nan
        dist = np.maximum(np.abs(e) - E_TOL_RAD, 0.0)
        sign = np.where(e >= 0.0, 1.0, -1.0)
        vel = wr * sign                                   # d e/dt = -w: positive = closing
        if not (np.any(dist > 0.0) or np.any(np.abs(wr) > 10.0 * E_TOL_RAD)):
            self.direction_weights.fill(1.0)
            return 0.0
        b_eff, u_min, u_max = geo
        j = self.inertia[axes]
        thrust = float(v[THRUST_ROW])
        lp = self.attainable(mode, self.settings.at_thrust)
        tau_c = v[axes]
        cands = [j * e]
        if float(np.linalg.norm(tau_c)) > 1e-9:
            cands.append(tau_c.copy())
        best = math.inf
        best_i = 0
        for i, d in enumerate(cands):
            n = float(np.linalg.norm(d))
            if not n > 0.0:
                continue
            d = d / n
            s_pos = lp.max_torque_nm(b_eff, u_min, u_max, d, thrust)
            s_neg = lp.max_torque_nm(b_eff, u_min, u_max, -d, thrust)
            mag = np.abs(d) / j
            same = (d * sign) > 0.0
            acc = np.where(same, s_pos, s_neg) * mag
            brake = np.where(same, s_neg, s_pos) * mag
            t = float(np.max(bang_bang_time_s(dist, vel, acc, brake)))
            if t < best:
                best, best_i = t, i
        # weights for the mixer: the chosen direction relative to the command, per axis
        wts = np.ones(3)
        if best_i == 0 and len(cands) > 1:
            ratio = np.abs(cands[0]) / np.maximum(np.abs(tau_c), 1e-9)
            top = float(np.max(ratio))
            if top > 0.0 and math.isfinite(top):
                wts[axes] = ratio / top
        self.direction_weights = wts
        return best
