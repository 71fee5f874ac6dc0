"""Effectiveness tracking of the actuator FDD: e_j = 1 - theta_j of an isolated actuator, the
value the mixer may use (``accepted``), and recovery.

* The estimate is smoothed over a third of FD_SETTLE_T (the raw per-tick theta carries the
  random walk that lets it follow a step); per isolated actuator the windows of the smoothed
  estimate over FD_SETTLE_T and its last sixth are monotonic deques of (tick, value): sliding
  max / min in O(1) per tick.
* **Settled** (max - min over FD_SETTLE_T < FD_SETTLE_TOL, the reconfiguration condition of
  Nabil, Sobaih & Abou Zalam, "Active Fault Tolerant Control of Unmanned Underwater Vehicles",
  Int. J. Automation and Power Engineering 2(3), 2013): accepted, 0 below FD_DEAD_E.
* **Worsening** (a dead rotor spinning down never settles meanwhile): the upper bound every
  estimate of the last FD_SETTLE_T/6 supports is accepted once it is 2 FD_SETTLE_TOL below the
  value in use (the mixer never assumes more thrust than the recent evidence allows).
* **ESC no current** into a motor commanded to turn: dead (0) at once.
* **Recovery**: observable and theta under FD_TH_MIN / 2 for FD_CLR_T.

:class:`EffectivenessTracker` is a mixin of :class:`ftcstack.fdd.actuators.ActuatorFdd`.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class EffectivenessTracker:
    """Settle test, accepted effectiveness and recovery of the isolated actuators."""

    def _reset_effectiveness(self) -> None:
        n = self.n
        self.accepted = np.ones(n)
        self._accept_ok = np.ones(n, dtype=bool)       # accepted > 0
        self.e_smooth = np.ones(n)
        # per isolated actuator, the window of its smoothed estimate over FD_SETTLE_T (and the
        # last FD_SETTLE_T/6 of it) as monotonic deques of (tick, value): sliding max / min in
        # O(1) per tick (= max / min of a ring buffer of the same length)
        self._k_eff = 0
        self._win_max: list[deque] = [deque() for _ in range(n)]
        self._win_min: list[deque] = [deque() for _ in range(n)]
        self._win_up: list[deque] = [deque() for _ in range(n)]
        self.e_hist_fill = [0] * n
        self.recover_s = np.zeros(n)
        self.announced = np.ones(n)
        self.tracking = np.zeros(n, dtype=bool)
        # an isolated actuator's estimate not settled yet (since its isolation, at most
        # FD_ISO_TOUT): the no-fault disturbance d is frozen meanwhile (d and theta_j explain the
        # same residual direction; d adapting would absorb the part theta_j has not reached yet)
        self.settling = [False] * n
        self.iso_s = [0.0] * n
        self._freeze_d = False
        self._dead: tuple[int, ...] = ()                # latched dead (accepted 0), free-wheeling
        self._fw_w = [0.0] * n

    def _effectiveness(self, dt: float) -> None:
        if not self._iso_any and not self.detected and self.t_over == 0.0:
            return
        # settle test on the estimate smoothed over a third of the window; on ticks where only
        # the isolated actuators' filters ran, only their estimates move
        es = self.e_smooth
        a_s = self.coef.a_settle
        if self._full_tick:
            tmp = 1.0 - self.bank.theta
            tmp -= es
            tmp *= a_s
            es += tmp
        if not self._iso_any:
            return
        theta = self.bank.theta
        self._k_eff = k = self._k_eff + 1
        for j in self._iso_tuple:
            v = float(es[j])
            if not self._full_tick:              # (a full tick updated every estimate above)
                v += a_s * (1.0 - float(theta[j]) - v)
                es[j] = v
            self._push_window(j, k, v)
            latched = self._accept(j, dt)
            self._recovery(j, dt, latched)
        self._freeze_d = any(self.settling)

    def _push_window(self, j: int, k: int, v: float) -> None:
        """The windows: drop what the new value dominates, then what has expired."""
        c = self.coef
        k_old, k_up = k - c.settle_n, k - c.bound_n
        wmax, wmin, wup = self._win_max[j], self._win_min[j], self._win_up[j]
        while wmax and wmax[-1][1] <= v:
            wmax.pop()
        wmax.append((k, v))
        if wmax[0][0] <= k_old:
            wmax.popleft()
        while wmin and wmin[-1][1] >= v:
            wmin.pop()
        wmin.append((k, v))
        if wmin[0][0] <= k_old:
            wmin.popleft()
        while wup and wup[-1][1] <= v:
            wup.pop()
        wup.append((k, v))
        if wup[0][0] <= k_up:
            wup.popleft()
        if self.e_hist_fill[j] < c.settle_n:
            self.e_hist_fill[j] += 1

    def _accept(self, j: int, dt: float) -> bool:
        """What the mixer may use of actuator ``j``'s estimate (see the module doc); returns
        whether it was latched dead before."""
        s, c = self.settings, self.coef
        settling = self.settling
        latched = self.accepted[j] == 0.0          # dead and dropped: no longer observable
        if settling[j]:
            self.iso_s[j] += dt
            if latched or self.iso_s[j] >= s.iso_tout:
                settling[j] = False
        if latched:
            return latched
        if self.esc_dead[j]:
            # direct evidence: the ESC reports no current into a motor commanded to turn
            self._set_accepted(j, 0.0)
            settling[j] = False
            self.announced[j] = 0.0
            self.events.append(f"motor {j + 1}: ESC reports no current, dead: "
                               "effectiveness 0.00, re-allocated")
            return latched
        if not self._observable[j]:
            return latched
        spread_j = self._win_max[j][0][1] - self._win_min[j][0][1]
        upper_j = self._win_up[j][0][1]
        fill_j = self.e_hist_fill[j]
        if fill_j >= c.settle_n and spread_j < s.settle_tol:
            # settled (the reconfiguration condition): accept the estimate
            val = float(self.e_smooth[j])
            val = 0.0 if val < s.dead_e else min(1.0, val)
            self._set_accepted(j, val)
            self.tracking[j] = False
            settling[j] = False
            if abs(val - self.announced[j]) > 0.05:
                self.announced[j] = val
                self.events.append(f"motor {j + 1}: effectiveness {val:.2f}, re-allocated")
        elif fill_j >= c.bound_n and upper_j < self.accepted[j] - 2.0 * s.settle_tol:
            # a worsening fault (e.g. a dead rotor spinning down) never settles while it
            # worsens: accept the upper bound that every estimate of the last FD_SETTLE_T/6
            # supports (the mixer never assumes more than the recent evidence allows)
            val = upper_j
            val = 0.0 if val < s.dead_e else min(1.0, val)
            self._set_accepted(j, val)
            if not self.tracking[j]:
                self.tracking[j] = True
                self.events.append(f"motor {j + 1}: effectiveness falling, re-allocating "
                                   f"at {val:.2f} until it settles")
            if val == 0.0 and self.announced[j] != 0.0:
                self.announced[j] = 0.0
                self.events.append(f"motor {j + 1}: effectiveness 0.00, re-allocated")
        return latched

    def _recovery(self, j: int, dt: float, latched: bool) -> None:
        """Recovery: observable and the loss gone (``latched``: dead before this tick's
        acceptance, not observable)."""
        s = self.settings
        back = self._observable[j] and not latched and self.bank.theta[j] < 0.5 * s.th_min
        self.recover_s[j] = self.recover_s[j] + dt if back else 0.0
        if self.recover_s[j] >= s.clr_t:
            self.isolated[j] = False
            self.settling[j] = False
            self._iso_changed()
            self._set_accepted(j, 1.0)
            self.announced[j] = 1.0
            self.bank.reset(np.arange(self.n) == j)
            self.esc_seen[j] = False
            self.events.append(f"motor {j + 1}: recovered, effectiveness 1.00")

    def _set_accepted(self, j: int, val: float) -> None:
        was_dead = self.accepted[j] == 0.0
        self.accepted[j] = val
        self._accept_ok[j] = val > 0.0
        if val == 0.0 and not was_dead:
            # latched dead: from now on its predicted thrust is a free-wheeling rotor's (see
            # _freewheel), from its measured speed (ESC) or the speed of the thrust last
            # estimated; the loss relative to that model is 0
            esc_w = self._esc_w
            w0 = float(esc_w[j]) if esc_w is not None else float("nan")
            if not (math.isfinite(w0) and w0 >= 0.0):
                e = max(0.0, 1.0 - float(self.bank.theta[j]))
                w0 = math.sqrt(e * max(0.0, float(self.u_lag[j])) / self._kt)
            self._fw_w[j] = w0
            self.bank.theta[j] = 0.0
            self._dead = tuple(sorted(set(self._dead) | {j}))
        elif val > 0.0 and was_dead:
            self._dead = tuple(k for k in self._dead if k != j)


__all__ = ["EffectivenessTracker"]
