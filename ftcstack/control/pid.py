"""A small scalar PID with integrator clamp and conditional integration, and a low-pass
filtered derivative of a measurement.

Plain floats on purpose: a cascade uses a handful of axes and per-call numpy overhead on
3-vectors would dominate (see ftcstack.frames). A vector controller holds one :class:`Pid`
per axis.

Control law (derivative on measurement, so a setpoint step gives no derivative kick)::

    u = kp * e + I - kd * dy/dt
    I <- clamp(I + ki * e * dt, -i_limit, i_limit)   unless blocked in e's direction

Conditional integration (anti-windup): the caller says which direction the actuator behind this
axis is saturated in (e.g. from :class:`ftcstack.topics.AllocatorStatus` ``limit_positive`` /
``limit_negative``); the integrator then does not move further that way but may unwind.
"""

from __future__ import annotations

import math

from ftcstack.config import PidAxisGains


class Pid:
    """Scalar PID: ``u = kp e + I - kd * d(meas)/dt`` with clamped, conditional integration.

    Units: ``kp`` = output / error, ``ki`` = output / (error s), ``kd`` = output / (error / s),
    ``i_limit`` in output units.
    """

    __slots__ = ("kp", "ki", "kd", "i_limit", "integral")

    def __init__(self, kp: float, ki: float = 0.0, kd: float = 0.0, i_limit: float = math.inf) -> None:
        if kp < 0.0 or ki < 0.0 or kd < 0.0 or i_limit < 0.0:
            raise ValueError(f"PID gains must be >= 0, got kp={kp} ki={ki} kd={kd} i_limit={i_limit}")
        self.kp = float(kp)
        self.ki = float(ki)
        self.kd = float(kd)
        self.i_limit = float(i_limit)
        self.integral = 0.0

    @classmethod
    def from_gains(cls, g: PidAxisGains) -> Pid:
        """From a config :class:`ftcstack.config.PidAxisGains`."""
        return cls(g.p, g.i, g.d, g.i_limit)

    def reset(self, integral: float = 0.0) -> None:
        """Set the integrator (clamped)."""
        lim = self.i_limit
        self.integral = lim if integral > lim else (-lim if integral < -lim else float(integral))

    def output(self, error: float, meas_rate: float = 0.0) -> float:
        """``kp e + I - kd * meas_rate`` (does not change the state)."""
        return self.kp * error + self.integral - self.kd * meas_rate

    def integrate(self, error: float, dt: float, block_pos: bool = False, block_neg: bool = False) -> None:
        """``I += ki e dt`` then clamp to ``i_limit``. ``block_pos``: the output cannot go higher,
        so I must not increase; ``block_neg``: must not decrease."""
        d = self.ki * error * dt
        if (d > 0.0 and block_pos) or (d < 0.0 and block_neg):
            return
        i = self.integral + d
        lim = self.i_limit
        self.integral = lim if i > lim else (-lim if i < -lim else i)

    def step(self, error: float, meas_rate: float, dt: float,
             block_pos: bool = False, block_neg: bool = False) -> float:
        """Output with the current integrator, then integrate (PX4 order). Returns ``u``."""
        u = self.kp * error + self.integral - self.kd * meas_rate
        self.integrate(error, dt, block_pos, block_neg)
        return u


class DerivativeFilter:
    """Derivative of a sampled signal through a first-order low-pass (cutoff ``cutoff_hz``)::

        d_raw = (y_k - y_{k-1}) / dt
        d    <- d + a (d_raw - d),  a = dt / (dt + 1 / (2 pi f_c))

    The first sample only initialises (derivative 0); ``dt <= 0`` returns the last value.
    ``cutoff_hz <= 0`` disables filtering.
    """

    __slots__ = ("tau", "prev", "value", "_init")

    def __init__(self, cutoff_hz: float) -> None:
        self.tau = 1.0 / (2.0 * math.pi * cutoff_hz) if cutoff_hz > 0.0 else 0.0
        self.prev = 0.0
        self.value = 0.0
        self._init = False

    def reset(self) -> None:
        self._init = False
        self.value = 0.0

    def update(self, y: float, dt: float) -> float:
        """Feed sample ``y`` taken ``dt`` s after the previous one; returns the filtered dy/dt."""
        if not self._init:
            self._init = True
            self.prev = y
            return self.value
        if dt <= 0.0:
            return self.value
        raw = (y - self.prev) / dt
        self.prev = y
        self.value += dt / (dt + self.tau) * (raw - self.value)
        return self.value
