"""Direct fault-tolerant RLV attitude control by bandwidth cutback (Zhu, Lawrence, Fisher,
Shtessel, Hodel & Lu, AIAA GNC 2002, "Direct Fault Tolerant RLV Attitude Control - A Singular Perturbation Approach").

Sees only :class:`~ftcstack.topics.PlantSample` (``y = [phi, theta, psi, p, q, r]`` rad, rad/s;
``u_measured`` = effector read-back) and returns :class:`~ftcstack.topics.PlantCommand`
(``u = [elevon_L, elevon_R, rudder_L, rudder_R, rcs_roll, rcs_pitch, rcs_yaw]``, rad / 1).
Its model (J, B, limits, actuator lags) is the nominal plant table (``configs/plants/rlv_attitude.yaml``).

Per tick (``tick_hz``, one sample of transport delay in the wiring)::

    e       = gamma_c - gamma                                  (phi, psi wrapped)
    xi     += K^2 K_I e dt                                     (outer integrator, bandwidth-scaled)
    omega_c = R(gamma)^-1 (gamma_c_dot + K K_outer e + xi)     (outer loop; K_I = 0 and no
                                                               feed-forward: the paper's)
    tau_c   = K_inner J (omega_c - omega)                      (inner loop, the paper's)
    a(t)    = |tau_c| / s*(tau_c / |tau_c|)                    (s*: attainable set along tau_c, LP)
    a_eff   = (1/T) int_{t-T}^t a^r dtau,  K = K_eff = 1/a_eff if a_eff > 1 else 1   (ftc=True)
    tau     = sigma(tau_c) tau_c, sigma = min(1, 1/a)          (direction policy "direction")
    u       = argmin |B u - tau|^2 + eps |u|^2, u_min <= u <= u_max      (box QP, DAQP)

``K`` scales the outer loop's bandwidth: its eigenvalues scale by K, so the proportional gain by
K and the integral gain by K^2 (with K_I = 0 this is exactly the paper's K_eff K_outer).
Baseline = the same class with ``ftc=False`` (K == 1, autocommander off). The attainable set S
is the box of u mapped by B with the effectors that the allocation unit sees not following their
command (the
effector monitor: read-back vs its own actuator model, persistently off by more than
``mon_tol``) pinned at their read-back position: S is "as determined by the control allocation
unit" (§000); no fault is identified beyond "this effector does not move".

Direction policies (``policy``): ``"direction"`` (scale the vector, above), ``"preferred"``
(the allocation QP weights the ``preferred_axis`` torque error by ``dftc_pref_weight``: that
axis is met first, the others best effort), ``"min_time"`` (when a > 1, the torque is the
attainable one along the candidate line of least T_min: the command's or J e, rest-to-rest
all axes together).

Minimum-time indicator (§000 section 4): per axis e_i'' = tau_i / J_ii brought to rest at the
target by bang-bang control (:func:`ftcstack.fdd.saturation.bang_bang_time_s`) with the
attainable torque along each candidate line (both ends); T_min = min over candidates of max over
axes. The autocommander aborts when T_min > ``tmin_abort_s`` for ``tmin_debounce_s``: the
manoeuvre is abandoned and the attitude held where it is (mode "abort").

``status()``: attitude (rad), rates (rad/s), depth a, a_eff, K_eff, T_min (s), mode (0 track,
1 cutback, 2 abort), aborted, n_stuck / stuck_mask (bit i = effector i seen not following),
commanded and allocated torques (N m).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import daqp
import numpy as np

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.allocation.torque_lp import AttainableTorque
from ftcstack.frames import wrap_pi
from ftcstack.fdd.saturation import EffectiveDepth, bang_bang_time_s, cutback_gain
from ftcstack.topics import PlantCommand, PlantSample

POLICIES = ("direction", "preferred", "min_time")
MODES = {"track": 0.0, "cutback": 1.0, "abort": 2.0}
A_MAX = 10.0
T_MIN_DIV = 5            # T_min every 5 ticks (10 Hz at 50 Hz)


def euler_rate_matrix_inv(gamma: np.ndarray) -> np.ndarray:
    """R(gamma)^-1: body rates from Euler-angle rates (3-2-1)."""
    sp, cp = math.sin(gamma[0]), math.cos(gamma[0])
    st, ct = math.sin(gamma[1]), math.cos(gamma[1])
    return np.array([[1.0, 0.0, -st], [0.0, cp, sp * ct], [0.0, -sp, cp * ct]])


def euler_rate_matrix(gamma: np.ndarray) -> np.ndarray:
    """R(gamma) of d gamma/dt = R omega."""
    sp, cp = math.sin(gamma[0]), math.cos(gamma[0])
    ct, tt = math.cos(gamma[1]), math.tan(gamma[1])
    return np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])


class EffectorMonitor:
    """Which effectors follow their command: each effector's own model (clip, first-order lag
    tau_act, rate limit) driven by the commands is compared with the read-back; off by more than
    ``tol`` for ``persist_s`` -> latched as stuck at its (filtered) read-back position."""

    def __init__(self, u_min: np.ndarray, u_max: np.ndarray, rate_max: np.ndarray,
                 tau_act: np.ndarray, tol: np.ndarray, persist_s: float) -> None:
        self.u_min, self.u_max = u_min, u_max
        self.rate_max, self.tau_act = rate_max, tau_act
        self.tol, self.persist_s = tol, float(persist_s)
        n = len(u_min)
        self.pred = np.zeros(n)
        self.off_s = np.zeros(n)
        self.stuck = np.zeros(n, dtype=bool)
        self.pos = np.zeros(n)

    def update(self, u_cmd_prev: np.ndarray, u_meas: np.ndarray, dt: float) -> None:
        """Advance the model over the last interval (command ``u_cmd_prev`` held) and compare."""
        n_sub = 4
        h = dt / n_sub
        for _ in range(n_sub):
            self.pred += h * np.clip((u_cmd_prev - self.pred) / self.tau_act, -self.rate_max, self.rate_max)
        meas = np.where(np.isfinite(u_meas), u_meas, self.pred)
        self.pos += 0.3 * (meas - self.pos)
        bad = np.abs(meas - self.pred) > self.tol
        self.off_s = np.where(bad, self.off_s + dt, 0.0)
        self.stuck |= self.off_s >= self.persist_s
        # a stuck effector's model sits where it is (no false 'recovery' transient)
        self.pred = np.where(self.stuck, meas, self.pred)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.u_min.copy(), self.u_max.copy()
        p = np.clip(self.pos, self.u_min, self.u_max)
        lo[self.stuck] = p[self.stuck] - 1e-6
        hi[self.stuck] = p[self.stuck] + 1e-6
        return lo, hi


class DFTCAttitudeStack:
    """Inner rate / outer attitude loop with DFTC bandwidth cutback, attainable-set allocation,
    T_min and the autocommander (module docstring). ``ftc=False`` = the baseline (K_eff == 1)."""

    def __init__(self, table: PlantTable, ftc: bool = True, policy: str = "direction",
                 preferred_axis: int = 1, abort: bool | None = None, monitor: bool = True) -> None:
        if policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
        t = table
        self.table = t
        self.ftc = bool(ftc)
        self.policy = policy
        self.preferred_axis = int(preferred_axis)
        #: the autocommander is part of DFTC: off in the baseline unless asked for
        self.abort_enabled = self.ftc if abort is None else bool(abort)
        self.monitor_enabled = bool(monitor)
        self.tick_hz = float(t["tick_hz"])
        self.dt_s = 1.0 / self.tick_hz
        jxz = float(t["J_xz_kg_m2"])
        self.J = np.array([[t["J_xx_kg_m2"], 0.0, jxz], [0.0, t["J_yy_kg_m2"], 0.0],
                           [jxz, 0.0, t["J_zz_kg_m2"]]], dtype=float)
        self.J_diag = np.diag(self.J).copy()
        self.B = np.array(t["B_nm_per_unit"], dtype=float)
        self.n_u = self.B.shape[1]
        self.u_min = np.asarray(t["u_min"], dtype=float)
        self.u_max = np.asarray(t["u_max"], dtype=float)
        self.k_inner = float(t["K_inner_rad_s"])
        self.k_outer = float(t["K_outer_rad_s"])
        self.k_i_outer = float(t["K_I_outer_rad_s2"])
        self.k_min = float(t["dftc_k_min"])
        self.pref_weight = float(t["dftc_pref_weight"])
        self.t_abort_s = float(t["tmin_abort_s"])
        self.t_deb_s = float(t["tmin_debounce_s"])
        self.e_tol = float(t["tmin_e_tol_rad"])
        self.window = EffectiveDepth(float(t["dftc_window_s"]), self.dt_s, float(t["dftc_r"]))
        self.monitor = EffectorMonitor(self.u_min, self.u_max, np.asarray(t["rate_max_per_s"], float),
                                       np.asarray(t["tau_act_s"], float), np.asarray(t["mon_tol"], float),
                                       float(t["mon_persist_s"]))
        #: the LP works on B / b_scale (DAQP's LP mode needs O(1) data; N m ~ 1e5-1e6)
        self.b_scale = float(np.max(np.abs(self.B)))
        self._b_scaled = self.B / self.b_scale
        self.lp = AttainableTorque(self.n_u, (0, 1, 2), at_thrust=False, s_max_nm=1e3)
        bn2 = float(np.sum(self.B ** 2)) / self.n_u
        self._eps = float(t["dftc_alloc_eps"]) * bn2
        self._sense = np.zeros(self.n_u, dtype=np.intc)
        self.gamma_c = np.zeros(3)
        self.gamma_c_dot = np.zeros(3)
        self.xi = np.zeros(3)
        self.u_cmd = np.zeros(self.n_u)
        self.depth = 0.0
        self.depth_eff = 0.0
        self.k_eff = 1.0
        self.t_min_s = 0.0
        self.tau_c = np.zeros(3)
        self.tau_alloc = np.zeros(3)
        self.aborted = False
        self.abort_time_us: int | None = None
        self._over_s = 0.0
        self._tick = 0
        self._last_us: int | None = None
        self.gamma = np.zeros(3)
        self.omega = np.zeros(3)

    @classmethod
    def from_table(cls, table: PlantTable | str = "rlv_attitude", ftc: bool = True,
                   **opts) -> "DFTCAttitudeStack":
        """``opts``: policy ("direction" | "preferred" | "min_time"), preferred_axis (0, 1, 2),
        abort (autocommander; default = ``ftc``), monitor (effector monitor on). ``ftc=False``
        is the baseline: no cutback (K_eff == 1) and no autocommander; T_min is still computed."""
        t = load_plant_table(table) if isinstance(table, str) else table
        return cls(t, ftc=ftc, **opts)

    # ------------------------------------------------------------------ interface
    def set_reference(self, gamma_c_rad: Sequence[float],
                      rate_rad_s: Sequence[float] | None = None) -> None:
        """Commanded Euler angles [phi, theta, psi] (rad) and, optionally, their rate
        d gamma_c/dt (rad/s, the guidance's feed-forward; default 0). Ignored after an abort."""
        g = np.asarray(gamma_c_rad, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gamma_c must be 3 finite angles (rad), got {gamma_c_rad}")
        r = np.zeros(3) if rate_rad_s is None else np.asarray(rate_rad_s, dtype=float)
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise ValueError(f"rate must be 3 finite Euler-angle rates (rad/s), got {rate_rad_s}")
        if not self.aborted:
            self.gamma_c = g.copy()
            self.gamma_c_dot = r.copy()

    def status(self) -> dict[str, float]:
        mode = "abort" if self.aborted else ("cutback" if self.k_eff < 1.0 else "track")
        out = {"phi_rad": float(self.gamma[0]), "theta_rad": float(self.gamma[1]),
               "psi_rad": float(self.gamma[2]), "p_rad_s": float(self.omega[0]),
               "q_rad_s": float(self.omega[1]), "r_rad_s": float(self.omega[2]),
               "depth": float(self.depth), "depth_eff": float(self.depth_eff),
               "k_eff": float(self.k_eff), "t_min_s": float(self.t_min_s),
               "mode": MODES[mode], "aborted": float(self.aborted),
               "n_stuck": float(np.count_nonzero(self.monitor.stuck)),
               "stuck_mask": float(sum(1 << i for i in np.flatnonzero(self.monitor.stuck)))}
        for i, name in enumerate(("L", "M", "N")):
            out[f"tau_c_{name}_nm"] = float(self.tau_c[i])
            out[f"tau_alloc_{name}_nm"] = float(self.tau_alloc[i])
        return out

    # ------------------------------------------------------------------ attainable set
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.monitor.bounds() if self.monitor_enabled else (self.u_min, self.u_max)

    def attainable_nm(self, direction: np.ndarray, lo: np.ndarray | None = None,
                      hi: np.ndarray | None = None) -> float:
        """s*(d): the largest torque along the unit ``direction`` in the attainable set."""
        if lo is None or hi is None:
            lo, hi = self._bounds()
        s = self.lp.max_torque_nm(self._b_scaled, lo, hi, np.asarray(direction, dtype=float))
        return s * self.b_scale

    def _allocate(self, tau_t: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  w: np.ndarray) -> np.ndarray:
        """u = argmin (B u - tau)' W (B u - tau) + eps |u|^2 over the box (DAQP)."""
        bw = self.B.T * w[None, :]
        h = bw @ self.B + self._eps * np.eye(self.n_u)
        f = -bw @ tau_t
        x, _, flag, _ = daqp.solve(h, f, np.zeros((0, self.n_u)), hi.copy(), lo.copy(), self._sense)
        if flag < 1:
            return np.clip(np.linalg.pinv(self.B) @ tau_t, lo, hi)
        return np.asarray(x, dtype=float)

    # ------------------------------------------------------------------ T_min
    def min_time_s(self, e: np.ndarray, gamma_dot: np.ndarray, tau_c: np.ndarray,
                   lo: np.ndarray, hi: np.ndarray) -> tuple[float, np.ndarray | None]:
        """T_min and the best candidate line (unit vector, None when at the target)."""
        dist = np.maximum(np.abs(e) - self.e_tol, 0.0)
        sign = np.where(e >= 0.0, 1.0, -1.0)
        vel = gamma_dot * sign                      # positive = closing
        if not (np.any(dist > 0.0) or np.any(np.abs(gamma_dot) > 10.0 * self.e_tol)):
            return 0.0, None
        # an axis at its target and (almost) at rest needs nothing (noise must not count)
        done = (dist <= 0.0) & (np.abs(gamma_dot) <= 10.0 * self.e_tol)
        cands = [self.J_diag * e]
        if float(np.linalg.norm(tau_c)) > 1e-9:
            cands.append(tau_c.copy())
        best, best_d = math.inf, None
        for d in cands:
            n = float(np.linalg.norm(d))
            if not n > 0.0:
                continue
            d = d / n
            s_pos = self.attainable_nm(d, lo, hi)
            s_neg = self.attainable_nm(-d, lo, hi)
            mag = np.abs(d) / self.J_diag
            same = (d * sign) > 0.0
            acc = np.where(same, s_pos, s_neg) * mag
            brake = np.where(same, s_neg, s_pos) * mag
            t_axes = bang_bang_time_s(dist, vel, acc, brake)
            t = float(np.max(np.where(done, 0.0, t_axes)))
            if t < best:
                best, best_d = t, d
        return best, best_d

    # ------------------------------------------------------------------ tick
    def step(self, now_us: int, sample: PlantSample) -> PlantCommand:
        dt = self.dt_s
        if self._last_us is not None and now_us > self._last_us:
            dt = min((now_us - self._last_us) * 1e-6, 0.1)
        first = self._last_us is None
        self._last_us = int(now_us)
        y = np.asarray(sample.y, dtype=float)
        gamma, omega = y[:3], y[3:6]
        self.gamma, self.omega = gamma, omega
        if self.monitor_enabled and not first:
            self.monitor.update(self.u_cmd, np.asarray(sample.u_measured, dtype=float), dt)
        lo, hi = self._bounds()

        e = self.gamma_c - gamma
        e[0] = wrap_pi(float(e[0]))
        e[2] = wrap_pi(float(e[2]))
        k = self.k_eff if self.ftc else 1.0
        self.xi += (k * k * self.k_i_outer * dt) * e
        omega_c = euler_rate_matrix_inv(gamma) @ (self.gamma_c_dot + k * self.k_outer * e + self.xi)
        tau_c = self.k_inner * (self.J @ (omega_c - omega))
        self.tau_c = tau_c

        # depth of saturation along the command
        norm = float(np.linalg.norm(tau_c))
        if norm < 1e-9 or not math.isfinite(norm):
            a = 0.0 if norm < 1e-9 else A_MAX
            s_star = math.inf
        else:
            s_star = self.attainable_nm(tau_c / norm, lo, hi)
            a = A_MAX if s_star <= norm / A_MAX else norm / s_star
        self.depth = a

        # T_min (and the min-time direction)
        gamma_dot = euler_rate_matrix(gamma) @ omega
        best_d = None
        if self._tick % T_MIN_DIV == 0 or self.policy == "min_time":
            self.t_min_s, best_d = self.min_time_s(e, gamma_dot, tau_c, lo, hi)

        # direction policy -> torque target and weights
        w = np.ones(3)
        if self.policy == "direction" or a <= 1.0:
            tau_t = tau_c * min(1.0, 1.0 / a) if a > 0.0 else tau_c
        elif self.policy == "preferred":
            tau_t = tau_c
            w[self.preferred_axis] = self.pref_weight
        else:                                       # min_time
            if best_d is None:
                tau_t = tau_c / a
            else:
                d = best_d if float(best_d @ tau_c) >= 0.0 else -best_d
                tau_t = d * min(norm, self.attainable_nm(d, lo, hi))
        u = self._allocate(tau_t, lo, hi, w)
        self.u_cmd = u
        self.tau_alloc = self.B @ u

        # DFTC: effective depth and cutback gain
        self.depth_eff = self.window.update(a, dt)
        self.k_eff = cutback_gain(self.depth_eff, self.k_min)

        # autocommander
        if self.abort_enabled and not self.aborted:
            self._over_s = self._over_s + dt if self.t_min_s > self.t_abort_s else 0.0
            if self._over_s >= self.t_deb_s:
                self.aborted = True
                self.abort_time_us = int(now_us)
                self.gamma_c = gamma.copy()         # abandon the manoeuvre: hold the attitude
                self.gamma_c_dot = np.zeros(3)
                self.xi[:] = 0.0
        self._tick += 1
        return PlantCommand(int(now_us), u.copy())
