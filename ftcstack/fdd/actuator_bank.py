"""Detection and isolation of the actuator FDD: the Kalman-filter bank on the residual.

Structure after Nabil, Sobaih & Abou Zalam, "Active Fault Tolerant Control of Unmanned
Underwater Vehicles", Int. J. Automation and Power Engineering 2(3), 2013 (the filters:
:mod:`ftcstack.fdd.kf_bank`):

* the **no-fault filter** estimates a slowly adapting disturbance d (random walk, time constant
  FD_D_TAU) from ``r = d + sum_{isolated i} h_i theta_i + v``, ``h_j = -B_j u_j``; d is frozen
  while its NIS is over the threshold or an isolated actuator's estimate settles;
* on its innovation nu_0: one scalar filter per actuator (theta_j in [0, 1], "actuator j lost a
  fraction theta_j of its thrust"), the actuator-group filter (all theta at once, while a fault
  is pending) and two sensor hypotheses, "gyro" (an additive fault on the torque channels) and
  "accel" (on the thrust channel);
* **detection**: the no-fault NIS / dof averaged (FD_NIS_TAU) over the chi-square quantile at
  FD_PFA, debounced (FD_SET_T / FD_CLR_T); **isolation**: the actuator hypothesis with the
  lowest averaged NIS whose theta is significant (> FD_TH_MIN and > 3 sigma) and consistent
  (NIS under the threshold), better than both sensor hypotheses, best for FD_ISO_T; or the ESC
  telemetry flags. Detected but not isolated for FD_ISO_TOUT: re-adapt.

:class:`HypothesisBank` is a mixin of :class:`ftcstack.fdd.actuators.ActuatorFdd`.
"""

from __future__ import annotations

import math

import numpy as np

from ftcstack.fdd.kf_bank import KalmanFilterBank


class HypothesisBank:
    """The no-fault filter, the hypothesis filters and the decisions (see the module doc)."""

    def _bank_step(self, r: list[float], r_var: list[float], dt: float, armed_ok: bool) -> None:
        """One tick of the bank on the residual ``r`` (variance ``r_var``)."""
        over, s0, w, nu0, wn = self._no_fault(r, r_var, dt, armed_ok)
        iso_any = self._iso_any
        # the single-actuator and sensor hypotheses, on nu_0 (an isolated actuator's own term
        # added back). While all is quiet they would be restarted every tick: skip them (an
        # isolated actuator's own filter keeps tracking its estimate). Quiet = under the
        # threshold and nothing pending: not detected, or detected and explained by an isolation.
        quiet = not over and (not self.detected or iso_any)
        self._full_tick = not quiet
        h = None
        if quiet:
            self._rest(nu0, w)
        else:
            h = self._hypotheses(nu0, s0, w, wn, dt)
        # the actuator-group filter (all theta together), while a fault is pending and none is
        # isolated yet (with an actuator isolated the group's flag is set by the isolation, and
        # the single-actuator filters alone decide a second isolation)
        if (over or self.detected) and not iso_any:
            self._group_step(r, s0, h)
        else:
            self.group_active = False
            self.stat_group = self.stat0
            self.group_fault = iso_any
        self._decide(over, dt)
        self._effectiveness(dt)

    def _no_fault(self, r: list[float], r_var: list[float], dt: float,
                  armed_ok: bool) -> tuple[bool, list[float], list[float], list[float], list[float]]:
        """The no-fault filter: innovation, NIS average, d adapted unless a fault is pending
        or an isolated actuator's estimate is still settling. Returns (over the threshold,
        S_0, 1 / S_0, nu_0, the NIS per axis)."""
        c = self.coef
        iso_any = self._iso_any
        if iso_any:
            # the isolated actuators' term sum_j h_j theta_j, h_j = -B_j u_f_j (Python floats)
            uf = self.u_f
            theta = self.bank.theta
            it0 = it1 = it2 = it3 = 0.0
            for j in self._iso_tuple:
                col = self._nb_cols[j]
                ut = float(uf[j]) * float(theta[j])
                it0 += col[0] * ut
                it1 += col[1] * ut
                it2 += col[2] * ut
                it3 += col[3] * ut
            iso_term = (it0, it1, it2, it3)
        fq = 900.0 if self.fast_adapt_s > 0.0 else 1.0           # (30 x the random walk)^2
        p_d, d, q_d = self.p_d, self.d, c.q_d
        s0 = [0.0] * 4
        w = [0.0] * 4
        nu0 = [0.0] * 4
        wn = [0.0] * 4
        for i in range(4):
            pdi = p_d[i] + q_d[i] * fq
            p_d[i] = pdi
            si = pdi + r_var[i]
            s0[i] = si
            wi = 1.0 / si
            w[i] = wi
            ni = r[i] - d[i] - iso_term[i] if iso_any else r[i] - d[i]
            nu0[i] = ni
            wn[i] = wi * ni * ni
        self.nis0_axes = wn                                      # per axis, for logs/tuning
        nis0 = wn[0] + wn[1] + wn[2] + wn[3]
        a = c.a_nis
        self.stat0 += a * (0.25 * nis0 - self.stat0)
        over = armed_ok and self.stat0 > c.threshold
        if self.fast_adapt_s > 0.0:
            self.fast_adapt_s -= dt
            over = False
        if not over and not self._freeze_d:
            for i in range(4):
                k = p_d[i] * w[i]
                d[i] += k * nu0[i]
                p_d[i] *= (1.0 - k)
        return over, s0, w, nu0, wn

    def _rest(self, nu0: list[float], w: list[float]) -> None:
        """All quiet: the idle hypotheses rest (restarted once); an isolated actuator's own
        filter keeps tracking."""
        iso_any = self._iso_any
        if not self._bank_idle:
            self.bank.reset(~self.isolated if iso_any else None)
            self._bank_idle = True
        self.stats.fill(self.stat0)
        self.stat_gyro = self.stat_accel = self.stat0
        self.f_s = [0.0] * 4
        self.p_s = list(self.coef.p_s0)
        if iso_any:
            obs = self._observable
            np.greater(self.u_f, self._u_obs, out=obs)
            self._track_isolated(nu0, w, self.coef.a_nis)

    def _hypotheses(self, nu0: list[float], s0: list[float], w: list[float], wn: list[float],
                    dt: float) -> np.ndarray:
        """Every single-actuator filter and the two sensor hypotheses; returns h (4, n)."""
        c = self.coef
        a = c.a_nis
        bank = self.bank
        iso = self.isolated
        theta = bank.theta
        h = self._neg_b * self.u_f                           # (4, n): r = h_j theta_j
        self._bank_idle = False
        bank.predict(c.q_theta)
        obs = self._observable
        np.greater(self.u_f, self._u_obs, out=obs)
        active = obs & self._accept_ok
        nu_arr = np.array(nu0)
        if self._iso_any:
            nu_arr = nu_arr[:, None] + h * np.where(iso, theta, 0.0)
        nis = bank.update(nu_arr, h, np.array(w), active)
        st = self.stats                   # st += a (nis / 4 - st), in place on the bank's nis
        nis *= 0.25
        nis -= st
        nis *= a
        st += nis
        # sensor hypotheses: additive faults on the gyro (torque) / accel (thrust) channels
        f_s, p_s = self.f_s, self.p_s
        q_s = dt * 50.0
        r0 = c.r0
        ch = [0.0] * 4
        for i in range(4):
            psi = p_s[i] + r0[i] * q_s
            e = nu0[i] - f_s[i]
            si = s0[i] + psi
            ch[i] = e * e / si
            f_s[i] += psi / si * e
            p_s[i] = psi * (s0[i] / si)
        self.stat_gyro += a * (0.25 * (ch[0] + ch[1] + ch[2] + wn[3]) - self.stat_gyro)
        self.stat_accel += a * (0.25 * (wn[0] + wn[1] + wn[2] + ch[3]) - self.stat_accel)
        return h

    def _group_step(self, r: list[float], s0: list[float], h: np.ndarray | None) -> None:
        """The actuator-group filter (all theta together), restarted when a fault begins."""
        c = self.coef
        if h is None:
            h = self._neg_b * self.u_f
        if not self.group_active:
            self.group = KalmanFilterBank(np.zeros((1, self.n)), np.eye(self.n)[None],
                                          np.zeros((1, self.n)), np.ones((1, self.n)))
            self.group_active = True
        self.group.predict(None, self._q_group)
        sg = self._s_group
        sg[0, 0, 0], sg[0, 1, 1], sg[0, 2, 2], sg[0, 3, 3] = s0
        d = self.d
        gnis = self.group.update(np.array([r[i] - d[i] for i in range(4)]), h[None], sg)
        self.stat_group += c.a_nis * (0.25 * float(gnis[0]) - self.stat_group)
        g = self.group.states[0]
        self.group_fault = bool(g.max() > self.settings.th_min and self.stat_group < c.threshold)

    def _track_isolated(self, nu0: list[float], w: list[float], a: float) -> None:
        """The isolated actuators' own filters while all is quiet (the others are at rest):
        the same predict + update as :meth:`ScalarParameterBank.update` (e = nu_0, since the
        isolated term is added back and taken out again), per isolated actuator on floats."""
        bank = self.bank
        theta, p, stats = bank.theta, bank.p, self.stats
        uf = self.u_f
        q = self.coef.q_theta
        wn = w[0] * nu0[0] * nu0[0] + w[1] * nu0[1] * nu0[1] + w[2] * nu0[2] * nu0[2] \
            + w[3] * nu0[3] * nu0[3]
        obs, ok = self._observable, self._accept_ok
        for j in self._iso_tuple:
            c = self._nb_cols[j]
            uj = float(uf[j])
            h0, h1, h2, h3 = c[0] * uj, c[1] * uj, c[2] * uj, c[3] * uj
            aj = w[0] * h0 * h0 + w[1] * h1 * h1 + w[2] * h2 * h2 + w[3] * h3 * h3
            cj = w[0] * h0 * nu0[0] + w[1] * h1 * nu0[1] + w[2] * h2 * nu0[2] + w[3] * h3 * nu0[3]
            pj = float(p[j]) + q
            den = 1.0 + pj * aj
            nis = wn - pj * cj * cj / den
            if obs[j] and ok[j]:
                th = float(theta[j]) + pj * cj / den
                theta[j] = 0.0 if th < 0.0 else 1.0 if th > 1.0 else th
                pj /= den
            p[j] = pj
            stats[j] += a * (0.25 * nis - stats[j])

    # ------------------------------------------------------------------ decisions
    def _decide(self, over: bool, dt: float) -> None:
        s, c = self.settings, self.coef
        if over:
            self.t_over += dt
            self.t_under = 0.0
        else:
            self.t_under += dt
            self.t_over = 0.0
        if not self.detected and self.t_over >= s.set_t:
            self.detected = True
            self.t_pending = 0.0
            self.events.append(f"actuator fault detected (residual {self.stat0:.1f} > {c.threshold:.1f})")
        elif self.detected and self.t_under >= s.clr_t:
            self.detected = False
        if not self.detected or not over:
            self.cand, self.t_cand = -1, 0.0
            return
        self.t_pending += dt
        best = self._best_candidate()
        if best >= 0 and best == self.cand:
            self.t_cand += dt
        else:
            self.cand, self.t_cand = best, 0.0
        if best >= 0 and self.t_cand >= s.iso_t:
            self._isolate(best)
        elif self.t_pending >= s.iso_tout:
            self.events.append("actuator FDD: residual not explained by an actuator, re-adapting")
            self.fast_adapt_s = 1.0
            self.detected = False
            self.t_pending = 0.0

    def _best_candidate(self) -> int:
        """The actuator to isolate this tick (-1 = none): ESC-flagged first, else the
        significant, consistent hypothesis with the lowest NIS if it beats both sensor ones."""
        theta = self.bank.theta
        # significant (> FD_TH_MIN and > 3 sigma) and consistent, not isolated yet
        sig3 = np.sqrt(self.bank.p)
        sig3 *= 3.0
        np.maximum(sig3, self.settings.th_min, out=sig3)
        ok = theta > sig3
        ok &= self.stats < self.coef.threshold
        ok &= ~self.isolated
        best = -1
        esc = self.esc_fault & ~self.isolated if self._esc_fault_any else None
        if esc is not None and np.count_nonzero(esc):
            best = int(np.argmax(np.where(esc, theta, -1.0)))
        elif np.count_nonzero(ok):
            j = int(np.argmin(np.where(ok, self.stats, np.inf)))
            if self.stats[j] < min(self.stat_gyro, self.stat_accel):
                best = j
        return best

    def _isolate(self, j: int) -> None:
        self.isolated[j] = True
        self._iso_changed()
        self.settling[j] = True
        self.iso_s[j] = 0.0
        self._freeze_d = True
        # the isolating filter's estimate, one sigma on the healthy side, seeds the history: the
        # worsening-fault rule accepts it at once (the isolation debounce is the evidence), and
        # the settle rule refines it
        e_up = min(1.0, 1.0 - float(self.bank.theta[j]) + math.sqrt(float(self.bank.p[j])))
        e0 = min(e_up, float(self.e_smooth[j]))
        self.e_smooth[j] = e0
        # the window restarts, filled with it (as if FD_SETTLE_T/6 of it were recorded)
        k = self._k_eff
        for win in (self._win_max[j], self._win_min[j], self._win_up[j]):
            win.clear()
            win.append((k, e0))
        self.e_hist_fill[j] = self.coef.bound_n
        self.recover_s[j] = 0.0
        self.cand, self.t_cand = -1, 0.0
        why = " (ESC telemetry)" if self.esc_fault[j] else ""
        self.events.append(f"motor {j + 1}: fault detected")
        self.events.append(f"motor {j + 1}: isolated{why}, thrust loss {self.bank.theta[j]:.2f}")


__all__ = ["HypothesisBank"]
