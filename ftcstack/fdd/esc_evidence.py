"""ESC evidence of the actuator FDD (when the ESCs report telemetry, ``frame.esc``).

* **Speed**: the measured rotor speed against the nominal motor's steady speed at the commanded
  duty and measured voltage, through the motor lag (``w_lag``, the residual generator's);
  ``|w - w_lag| / max(w_lag, 0.3 max(w_lag) + 1)`` over FD_ESC_TOL for FD_ESC_T sets
  ``esc_fault``, under it for FD_CLR_T clears it. Catches off, stuck and motor-effectiveness
  faults directly; a damaged propeller (thrust lost at the same speed) only the bank sees.
* **Dead motor**: a rotor turning slower than (1 - FD_ESC_TOL) x expected, commanded above idle,
  that draws no current (|I| < max(0.05 A, FD_ESC_DEAD_FRAC x the median ESC current): a
  connected rotor the ESC brakes to a lower speed draws a regenerative one) for FD_ESC_DEAD_T
  is dead (``esc_dead``).

:class:`EscEvidence` is a mixin of :class:`ftcstack.fdd.actuators.ActuatorFdd`; the per-rotor
work runs only on ticks where a rotor is off (Python floats), a numpy vector call otherwise.
"""

from __future__ import annotations

import math

import numpy as np

#: an ESC current below this fraction of the median ESC current counts as "no current"
FD_ESC_DEAD_FRAC = 0.05


class EscEvidence:
    """ESC speed and no-current evidence per rotor (see the module doc)."""

    def _reset_esc(self) -> None:
        """ESC debounce state per rotor (Python lists: updated per rotor on faulty ticks)."""
        n = self.n
        self.esc_over = [0.0] * n
        self.esc_dead_s = [0.0] * n
        self.esc_dead = [False] * n
        self.esc_under = np.zeros(n)
        self.esc_fault = np.zeros(n, dtype=bool)
        self.esc_seen = np.zeros(n, dtype=bool)
        self._esc_over_zero = True                     # esc_over all 0
        self._esc_dead_zero = False                    # esc_dead_s all 0 and esc_dead at rest
        self._esc_fault_any = False

    def _esc_step(self, speed: np.ndarray, duty: np.ndarray, dt: float, in_air: bool,
                  current_a: np.ndarray | None = None) -> None:
        """Measured rotor speed against the nominal motor's at the commanded duty (lagged,
        ``w_lag``); a motor that draws no current while commanded above idle and turning slower
        than commanded is disconnected (dead: ``esc_dead``)."""
        w_lag = self.w_lag
        if not in_air:
            self.esc_over = [0.0] * self.n
            self.esc_dead_s = [0.0] * self.n
            self._esc_over_zero = True
            self._esc_dead_zero = False                # esc_dead is left as it was
            return
        if current_a is not None:
            self._esc_dead_test(speed, duty, dt, current_a)
        floor = 0.3 * float(w_lag.max()) + 1.0
        err = np.abs(speed - w_lag)
        err /= np.maximum(w_lag, floor)
        bad = err > self.settings.esc_tol
        self._esc_debounce(bad, err, speed, dt)

    def _esc_dead_test(self, speed: np.ndarray, duty: np.ndarray, dt: float,
                       current_a: np.ndarray) -> None:
        """The no-current test of the rotors turning slower than commanded."""
        n = self.n
        s = self.settings
        slow = speed < s.esc_slow * self.w_lag
        if np.count_nonzero(slow):
            # a rotor turning slower than commanded: does it draw current? (per rotor,
            # Python floats: this runs on faulty ticks only)
            cur = np.asarray(current_a, dtype=float).tolist()
            vals = sorted(c for c in cur if c == c)   # nanmedian of the currents
            if any(math.isfinite(c) for c in vals):
                k = len(vals)
                typical = vals[k // 2] if k % 2 else (vals[k // 2 - 1] + vals[k // 2]) / 2.0
            else:
                typical = 0.0
            thr = max(0.05, FD_ESC_DEAD_FRAC * typical)
            on = self.duty_idle + 0.05
            sl = slow.tolist()
            du = duty.tolist()
            ds = self.esc_dead_s
            t_dead = s.esc_dead_t
            for j in range(n):
                c = cur[j]
                # |c|: an open motor carries no current either way; a connected one the
                # ESC brakes towards a lower speed carries a regenerative (negative) one
                if sl[j] and c - c == 0.0 and -thr < c < thr and du[j] > on:
                    ds[j] += dt
                else:
                    ds[j] = 0.0
                self.esc_dead[j] = ds[j] >= t_dead
            self._esc_dead_zero = False
        elif not self._esc_dead_zero:
            self.esc_dead_s = [0.0] * n
            self.esc_dead = [0.0 >= s.esc_dead_t] * n
            self._esc_dead_zero = True

    def _esc_debounce(self, bad: np.ndarray, err: np.ndarray, speed: np.ndarray,
                      dt: float) -> None:
        """Debounce set / clear per rotor: esc_over = where(bad, esc_over + dt, 0),
        esc_under = where(bad, 0, esc_under + dt) (a numpy vector: one call while all is well)."""
        n = self.n
        under = self.esc_under
        if np.count_nonzero(bad):
            # per rotor (faulty ticks only)
            bl = (bad & np.isfinite(err)).tolist()
            over, fault = self.esc_over, self.esc_fault
            self._esc_over_zero = False
            t_set, t_clr = self.settings.esc_t, self.settings.clr_t
            w_lag = self.w_lag
            flipped = False
            for j in range(n):
                if bl[j]:
                    over[j] += dt
                    under[j] = 0.0
                else:
                    over[j] = 0.0
                    under[j] += dt
                if fault[j]:
                    if under[j] >= t_clr:
                        fault[j] = False
                        flipped = True
                elif over[j] >= t_set:
                    self.events.append(f"motor {j + 1}: ESC reports {float(speed[j]):.0f} rad/s, "
                                       f"expected {float(w_lag[j]):.0f}")
                    fault[j] = True
                    flipped = True
                    self.esc_seen[j] = True
        else:
            if not self._esc_over_zero:
                self.esc_over = [0.0] * n
                self._esc_over_zero = True
            under += dt
            flipped = self._esc_fault_any
            if flipped:
                fault = self.esc_fault
                fault &= under < self.settings.clr_t
        if flipped:
            self._esc_fault_any = bool(np.count_nonzero(self.esc_fault))


__all__ = ["FD_ESC_DEAD_FRAC", "EscEvidence"]
