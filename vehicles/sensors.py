"""Sensor models: IMU, barometer, GNSS, magnetometer, ESC telemetry, power module.

Each sensor owns a seeded :class:`numpy.random.Generator` and its own rate; a sensor whose
period is not a multiple of the autopilot tick emits at the first tick at or after it is due
(``due += period``, missed periods skipped). White noise is drawn in blocks (one generator call
per few hundred ticks) so that a sample costs a few microseconds.

Figures (rates, densities, accuracies) come from the airframe YAML's ``sensors`` section, whose
``source`` fields cite the data sheets. Models:

* IMU: ``y = x_avg + b + n``; ``x_avg`` the true specific force / body rate averaged over the
  tick, ``n`` white with std ``density / sqrt(dt)`` (= density * sqrt(rate)), ``b`` a turn-on
  bias ~ N(0, bias_init) plus a random walk ``b += rw * sqrt(dt) * N(0, 1)``.
* Barometer: ISA (ICAO Doc 7488 / US Standard Atmosphere 1976, troposphere) pressure at the true
  altitude AMSL + constant bias ~ N(0, bias_pa) + white N(0, noise_pa); ISA temperature.
* GNSS: position error = first-order Gauss-Markov (per axis, std horizontal/vertical, time
  constant ``correlation_time_s``, started from its stationary distribution) + white noise;
  velocity white noise; the fix of epoch ``t_m`` reaches the stack at the first tick
  ``>= t_m + delay_s`` and describes the truth at ``t_m`` (``GpsSample.delay_s`` = the actual
  age). lat/lon/alt via :class:`vehicles.geodesy.LocalFrame`.
* Magnetometer: the WMM2025 main field at the PX4 SITL home (see :data:`EARTH_FIELD_NED_GAUSS`)
  rotated into FRD + white noise.
* ESC telemetry: rotor speed with 1 % noise, battery-side current per ESC (1 % + 0.02 A).
* Power module: voltage and current with a constant gain error and white noise (see
  :class:`PowerModuleSensor`); cell taps optional (airframe ``sensors.power_cell_taps``; else
  the cell voltages are NaN). Faults ``offset`` (V, A added) and ``gain`` (V, A multiplied) act
  on the pack voltage and current, not on the cell taps (a separate balance-lead ADC).

Sensor faults (:class:`SensorFault`, set by the plant from a :class:`vehicles.faults.FaultSpec`)
act on the finished sample. A faulty sensor draws exactly the random numbers a healthy one
draws (a dropped sample is computed and discarded), so the generators' streams do not depend on
faults: with no fault the samples are bit-identical to a sensor without the fault layer, and a
cleared fault leaves the sensor as if it had never failed. Per kind (t = sample time):

* ``bias_step`` (gyro/accel): ``y + vector``; baro: ``p + value`` (Pa).
* ``bias_drift`` (gyro/accel): ``y + vector * (t - t_start)``.
* ``stuck``: the last sample before the fault repeated (new timestamps).
* ``dropout`` / ``loss`` / ``off``: no sample (GNSS, baro, mag); the IMU, which clocks the loop,
  still delivers one per tick but with NaN gyro/accel vectors.
* ``noise_burst``: the white noise times ``value`` (IMU: measurement noise; GNSS: the white
  position and velocity noise; the reported accuracies unchanged).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ftcstack.config import BaroConfig, GpsConfig, ImuConfig, MagConfig
from ftcstack.topics import (BaroSample, BatteryReading, EscTelemetry, GpsSample, ImuSample,
                             MagSample)
from vehicles.faults import FaultKind
from vehicles.geodesy import LocalFrame

# --------------------------------------------------------------------------- constants

#: Earth's main field at the PX4 SITL home (47.397742 N, 8.545594 E, 488 m) from the World
#: Magnetic Model WMM2025 (NOAA NCEI / BGS, coefficient file WMM_2025.COF) at epoch 2026.0:
#: declination +3.547 deg, inclination 63.520 deg, total intensity 48364 nT,
#: X (north) 21523 nT, Y (east) 1334 nT, Z (down) 43290 nT.
MAG_DECLINATION_DEG = 3.547
MAG_INCLINATION_DEG = 63.520
MAG_INTENSITY_GAUSS = 0.48364
EARTH_FIELD_NED_GAUSS = (0.21523, 0.01334, 0.43290)

#: the world's own ISA troposphere (the stack has its own in ftcstack/frames.py; the world and
#: the stack share no code beyond the contract)
ISA_P0_PA = 101325.0
ISA_T0_K = 288.15
ISA_LAPSE_K_M = 0.0065
ISA_G0 = 9.80665
ISA_R_J_KG_K = 287.05287                      # specific gas constant of dry air
ISA_EXP = ISA_G0 / (ISA_R_J_KG_K * ISA_LAPSE_K_M)   # 5.25588


def isa_pressure_pa(alt_amsl_m: float) -> float:
    """ISA troposphere: p = p0 (1 - L h / T0)^(g0 / (R L))."""
    return ISA_P0_PA * (1.0 - ISA_LAPSE_K_M * alt_amsl_m / ISA_T0_K) ** ISA_EXP


def isa_altitude_m(pressure_pa: float) -> float:
    """Inverse of :func:`isa_pressure_pa`."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXP))


def isa_temperature_degc(alt_amsl_m: float) -> float:
    """ISA temperature T0 - L h, in deg C."""
    return ISA_T0_K - ISA_LAPSE_K_M * alt_amsl_m - 273.15


class _NormalBlock:
    """Standard normal draws served row by row from pre-generated blocks (deterministic)."""

    __slots__ = ("_rng", "_width", "_rows", "_block", "_i")

    def __init__(self, rng: np.random.Generator, width: int, rows: int = 512) -> None:
        self._rng = rng
        self._width = width
        self._rows = rows
        self._block: list[list[float]] = []
        self._i = rows

    def row(self) -> list[float]:
        if self._i >= self._rows:
            self._block = self._rng.standard_normal((self._rows, self._width)).tolist()
            self._i = 0
        r = self._block[self._i]
        self._i += 1
        return r


class _Schedule:
    """Due times k * period (+ phase); ``due(t)`` is True once per period at the first call
    with t >= the due time."""

    __slots__ = ("period_s", "next_s")

    def __init__(self, rate_hz: float, phase_s: float = 0.0) -> None:
        self.period_s = 1.0 / float(rate_hz)
        self.next_s = float(phase_s)

    def due(self, t_s: float) -> bool:
        if t_s + 1e-9 < self.next_s:
            return False
        # skip any periods missed entirely (a tick longer than the period)
        n = math.floor((t_s + 1e-9 - self.next_s) / self.period_s) + 1
        self.next_s += n * self.period_s
        return True


# --------------------------------------------------------------------------- faults


@dataclass(frozen=True)
class SensorFault:
    """An active sensor fault: ``kind`` since ``start_s`` (sensor-local time, s), magnitude
    ``value`` (noise multiplier, baro bias Pa) or ``vector`` (FRD bias or bias rate);
    ``held`` = the sample repeated by a STUCK fault (None: the first sample after injection)."""

    kind: FaultKind
    start_s: float
    value: float = math.nan
    vector: tuple[float, float, float] = (0.0, 0.0, 0.0)
    held: object = None


_NAN3 = (math.nan, math.nan, math.nan)


def _fault_vec3(f: SensorFault, out: np.ndarray, held: np.ndarray | None, t_s: float,
                noise: tuple[float, float, float]) -> np.ndarray:
    """A 3-vector sample ``out`` under fault ``f``; ``noise`` = the white noise it contains."""
    k = f.kind
    if k == FaultKind.BIAS_STEP:
        return out + np.asarray(f.vector)
    if k == FaultKind.BIAS_DRIFT:
        return out + np.asarray(f.vector) * (t_s - f.start_s)
    if k == FaultKind.STUCK:
        return out if held is None else held.copy()
    if k == FaultKind.DROPOUT:
        return np.array(_NAN3)
    if k == FaultKind.NOISE_BURST:
        return out + (f.value - 1.0) * np.asarray(noise)
    raise ValueError(f"IMU fault kind {k.value} not supported")


# --------------------------------------------------------------------------- IMU


class ImuSensor:
    """Gyro + accelerometer (one sample per tick; see module doc)."""

    def __init__(self, cfg: ImuConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        self.gyro_bias_rad_s = [float(v) for v in cfg.gyro_bias_init_rad_s * rng.standard_normal(3)]
        self.accel_bias_m_s2 = [float(v) for v in cfg.accel_bias_init_m_s2 * rng.standard_normal(3)]
        self._noise = _NormalBlock(rng, 12)
        self._dt = -1.0
        self._sg = self._sa = self._rg = self._ra = 0.0
        #: active faults of the gyro / the accelerometer (None = healthy)
        self.gyro_fault: SensorFault | None = None
        self.accel_fault: SensorFault | None = None
        self._last_g: np.ndarray | None = None
        self._last_a: np.ndarray | None = None

    def set_fault(self, which: str, fault: SensorFault | None) -> None:
        """Set (or clear with None) the fault of ``which`` = 'gyro' | 'accel'; a STUCK fault
        holds the last sample delivered."""
        if which not in ("gyro", "accel"):
            raise ValueError(f"IMU has no sensor {which!r} (gyro, accel)")
        if fault is not None and fault.kind == FaultKind.STUCK:
            last = self._last_g if which == "gyro" else self._last_a
            fault = SensorFault(fault.kind, fault.start_s, fault.value, fault.vector,
                                None if last is None else last.copy())
        setattr(self, f"{which}_fault", fault)

    def _set_dt(self, dt_s: float) -> None:
        c = self.cfg
        self._dt = dt_s
        self._sg = c.gyro_noise_rad_s_sqrt_hz / math.sqrt(dt_s)
        self._sa = c.accel_noise_m_s2_sqrt_hz / math.sqrt(dt_s)
        self._rg = c.gyro_bias_rw_rad_s2_sqrt_hz * math.sqrt(dt_s)
        self._ra = c.accel_bias_rw_m_s3_sqrt_hz * math.sqrt(dt_s)

    def sample(self, t_us: int, dt_s: float, gyro: tuple[float, float, float],
               accel: tuple[float, float, float]) -> ImuSample:
        """``gyro``/``accel``: true body rate (rad/s) and specific force (m/s^2), FRD, averaged
        over the tick of length ``dt_s``."""
        if dt_s != self._dt:
            self._set_dt(dt_s)
        n = self._noise.row()
        bg = self.gyro_bias_rad_s
        ba = self.accel_bias_m_s2
        sg, sa, rg, ra = self._sg, self._sa, self._rg, self._ra
        out_g = np.array((gyro[0] + bg[0] + sg * n[0], gyro[1] + bg[1] + sg * n[1],
                          gyro[2] + bg[2] + sg * n[2]))
        out_a = np.array((accel[0] + ba[0] + sa * n[3], accel[1] + ba[1] + sa * n[4],
                          accel[2] + ba[2] + sa * n[5]))
        bg[0] += rg * n[6]
        bg[1] += rg * n[7]
        bg[2] += rg * n[8]
        ba[0] += ra * n[9]
        ba[1] += ra * n[10]
        ba[2] += ra * n[11]
        if self.gyro_fault is not None or self.accel_fault is not None:
            t_s = t_us * 1e-6
            f = self.gyro_fault
            if f is not None:
                if f.kind == FaultKind.STUCK and f.held is None:
                    self.gyro_fault = f = SensorFault(f.kind, f.start_s, f.value, f.vector, out_g)
                out_g = _fault_vec3(f, out_g, f.held, t_s, (sg * n[0], sg * n[1], sg * n[2]))
            f = self.accel_fault
            if f is not None:
                if f.kind == FaultKind.STUCK and f.held is None:
                    self.accel_fault = f = SensorFault(f.kind, f.start_s, f.value, f.vector, out_a)
                out_a = _fault_vec3(f, out_a, f.held, t_s, (sa * n[3], sa * n[4], sa * n[5]))
        self._last_g = out_g
        self._last_a = out_a
        return ImuSample(timestamp_us=t_us, dt_s=dt_s, gyro_frd_rad_s=out_g, accel_frd_m_s2=out_a)


# --------------------------------------------------------------------------- barometer


class BaroSensor:
    """Static pressure (ISA at the true altitude) + constant bias + white noise."""

    def __init__(self, cfg: BaroConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        self.bias_pa = float(cfg.bias_pa * rng.standard_normal())
        self._noise = _NormalBlock(rng, 1)
        self.schedule = _Schedule(cfg.rate_hz)
        self.fault: SensorFault | None = None
        self._last: BaroSample | None = None

    def set_fault(self, fault: SensorFault | None) -> None:
        """Set (None: clear) the fault: bias_step (value Pa), stuck (the last sample), dropout."""
        if fault is not None and fault.kind not in (FaultKind.BIAS_STEP, FaultKind.STUCK,
                                                    FaultKind.DROPOUT):
            raise ValueError(f"baro fault kind {fault.kind.value} not supported")
        if fault is not None and fault.kind == FaultKind.STUCK:
            fault = SensorFault(fault.kind, fault.start_s, fault.value, fault.vector, self._last)
        self.fault = fault

    def sample(self, t_us: int, alt_amsl_m: float) -> BaroSample:
        p = isa_pressure_pa(alt_amsl_m) + self.bias_pa + self.cfg.noise_pa * self._noise.row()[0]
        return BaroSample(timestamp_us=t_us, pressure_pa=p,
                          temperature_degc=isa_temperature_degc(alt_amsl_m))

    def poll(self, t_us: int, alt_amsl_m: float) -> BaroSample | None:
        """A sample if one is due at ``t_us`` (and the sensor is not dropped out), else None."""
        if not self.schedule.due(t_us * 1e-6):
            return None
        s = self.sample(t_us, alt_amsl_m)
        f = self.fault
        if f is not None:
            if f.kind == FaultKind.DROPOUT:
                return None
            if f.kind == FaultKind.BIAS_STEP:
                s = BaroSample(t_us, s.pressure_pa + f.value, s.temperature_degc)
            elif f.kind == FaultKind.STUCK:
                if f.held is None:       # no sample before the fault: the first one sticks
                    self.fault = SensorFault(f.kind, f.start_s, f.value, f.vector, s)
                else:
                    h = f.held
                    s = BaroSample(t_us, h.pressure_pa, h.temperature_degc)
        self._last = s
        return s


# --------------------------------------------------------------------------- GNSS


class GaussMarkov3:
    """Three independent first-order Gauss-Markov processes, sampled exactly:
    ``e_{k+1} = phi e_k + sigma sqrt(1 - phi^2) n_k``, ``phi = exp(-dt / tau)``; the initial
    state is drawn from the stationary N(0, sigma^2)."""

    def __init__(self, sigma: tuple[float, float, float], tau_s: float,
                 rng: np.random.Generator) -> None:
        self.sigma = tuple(float(s) for s in sigma)
        self.tau_s = float(tau_s)
        self._rng = rng
        self._noise = _NormalBlock(rng, 3)
        n = self._noise.row()
        self.state = [self.sigma[i] * n[i] for i in range(3)]

    def advance(self, dt_s: float) -> list[float]:
        """Propagate by ``dt_s`` and return the state (a list of 3 floats, live)."""
        if dt_s <= 0.0:
            return self.state
        phi = math.exp(-dt_s / self.tau_s)
        q = math.sqrt(max(0.0, 1.0 - phi * phi))
        n = self._noise.row()
        s = self.state
        for i in range(3):
            s[i] = phi * s[i] + self.sigma[i] * q * n[i]
        return s


class GpsSensor:
    """GNSS receiver: Gauss-Markov + white position error, velocity noise, latency.

    Feed it the truth every tick with :meth:`record`; :meth:`poll` returns a fix when one
    reaches the autopilot. The fix of epoch ``t_m = k / rate`` describes the truth at ``t_m``
    (linear interpolation in the tick history) and is delivered at the first tick at or after
    ``t_m + delay_s``.
    """

    SATELLITES = 16
    FIX_TYPE = 3

    def __init__(self, cfg: GpsConfig, rng: np.random.Generator, frame: LocalFrame,
                 tick_s: float = 0.004) -> None:
        self.cfg = cfg
        self.frame = frame
        self._rng = rng
        self.error = GaussMarkov3((cfg.horizontal_std_m, cfg.horizontal_std_m, cfg.vertical_std_m),
                                  cfg.correlation_time_s, rng)
        self._noise = _NormalBlock(rng, 6)
        self.period_s = 1.0 / cfg.rate_hz
        self._next_epoch_s = 0.0
        self._last_epoch_s = 0.0
        depth = int(math.ceil((cfg.delay_s + self.period_s) / max(tick_s, 1e-4))) + 8
        self._hist: deque[tuple[float, ...]] = deque(maxlen=max(depth, 16))
        self.eph_m = math.hypot(cfg.horizontal_std_m, cfg.white_noise_m)
        self.epv_m = math.hypot(cfg.vertical_std_m, cfg.white_noise_m)
        self.fault: SensorFault | None = None

    def set_fault(self, fault: SensorFault | None) -> None:
        """Set (None: clear) the fault: loss / dropout (no fixes), noise_burst (white noise x
        value; the reported accuracies unchanged)."""
        if fault is not None and fault.kind not in (FaultKind.LOSS, FaultKind.DROPOUT,
                                                    FaultKind.NOISE_BURST):
            raise ValueError(f"gps fault kind {fault.kind.value} not supported")
        self.fault = fault

    def record(self, t_s: float, pos: tuple[float, float, float], vel: tuple[float, float, float]) -> None:
        """Store the true NED position and velocity at ``t_s`` (call once per tick)."""
        self._hist.append((t_s, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2]))

    def _truth_at(self, t_s: float) -> tuple[float, ...]:
        h = self._hist
        if t_s <= h[0][0]:
            return h[0][1:]
        for j in range(len(h) - 1, 0, -1):
            a = h[j - 1]
            if a[0] <= t_s:
                b = h[j]
                dt = b[0] - a[0]
                f = (t_s - a[0]) / dt if dt > 0.0 else 0.0
                return tuple(a[k] + f * (b[k] - a[k]) for k in range(1, 7))
        return h[-1][1:]

    def poll(self, t_us: int) -> GpsSample | None:
        """The fix reaching the autopilot at ``t_us``, or None."""
        t_s = t_us * 1e-6
        cfg = self.cfg
        if t_s + 1e-9 < self._next_epoch_s + cfg.delay_s or not self._hist:
            return None
        # the newest epoch whose delivery time has passed (skip older ones if we fell behind)
        k = math.floor((t_s + 1e-9 - cfg.delay_s - self._next_epoch_s) / self.period_s)
        epoch = self._next_epoch_s + k * self.period_s
        self._next_epoch_s = epoch + self.period_s
        truth = self._truth_at(epoch)
        err = self.error.advance(epoch - self._last_epoch_s)
        self._last_epoch_s = epoch
        n = self._noise.row()
        wn = cfg.white_noise_m
        vs = cfg.velocity_std_m_s
        f = self.fault
        if f is not None:
            if f.kind in (FaultKind.LOSS, FaultKind.DROPOUT):
                return None          # the epoch was computed (streams unchanged) and is lost
            wn, vs = wn * f.value, vs * f.value      # NOISE_BURST
        pn = truth[0] + err[0] + wn * n[0]
        pe = truth[1] + err[1] + wn * n[1]
        pd = truth[2] + err[2] + wn * n[2]
        lat, lon, alt = self.frame.ned_to_geodetic(pn, pe, pd)
        vel = np.array((truth[3] + vs * n[3], truth[4] + vs * n[4], truth[5] + vs * n[5]))
        return GpsSample(timestamp_us=t_us, lat_deg=lat, lon_deg=lon, alt_amsl_m=alt,
                         vel_ned_m_s=vel, eph_m=self.eph_m, epv_m=self.epv_m,
                         speed_accuracy_m_s=cfg.velocity_std_m_s, fix_type=self.FIX_TYPE,
                         satellites_used=self.SATELLITES, delay_s=t_s - epoch)


# --------------------------------------------------------------------------- magnetometer


class MagSensor:
    """Earth field (NED, gauss) rotated into FRD + white noise."""

    def __init__(self, cfg: MagConfig, rng: np.random.Generator,
                 field_ned_gauss: tuple[float, float, float] = EARTH_FIELD_NED_GAUSS) -> None:
        self.cfg = cfg
        self.field_ned_gauss = tuple(float(v) for v in field_ned_gauss)
        self._noise = _NormalBlock(rng, 3)
        self.schedule = _Schedule(cfg.rate_hz)
        self.fault: SensorFault | None = None
        self._last: MagSample | None = None

    def set_fault(self, fault: SensorFault | None) -> None:
        """Set (None: clear) the fault: off / dropout (no samples), stuck (the last sample)."""
        if fault is not None and fault.kind not in (FaultKind.OFF, FaultKind.DROPOUT,
                                                    FaultKind.STUCK):
            raise ValueError(f"mag fault kind {fault.kind.value} not supported")
        if fault is not None and fault.kind == FaultKind.STUCK:
            fault = SensorFault(fault.kind, fault.start_s, fault.value, fault.vector, self._last)
        self.fault = fault

    def sample(self, t_us: int, q: tuple[float, float, float, float]) -> MagSample:
        """``q``: true attitude [w, x, y, z] FRD->NED; B_frd = R(q)^T B_ned + noise."""
        w, x, y, z = q
        bn, be, bd = self.field_ned_gauss
        r00 = 1.0 - 2.0 * (y * y + z * z)
        r01 = 2.0 * (x * y - w * z)
        r02 = 2.0 * (x * z + w * y)
        r10 = 2.0 * (x * y + w * z)
        r11 = 1.0 - 2.0 * (x * x + z * z)
        r12 = 2.0 * (y * z - w * x)
        r20 = 2.0 * (x * z - w * y)
        r21 = 2.0 * (y * z + w * x)
        r22 = 1.0 - 2.0 * (x * x + y * y)
        s = self.cfg.noise_gauss
        n = self._noise.row()
        return MagSample(timestamp_us=t_us, field_frd_gauss=np.array((
            r00 * bn + r10 * be + r20 * bd + s * n[0],
            r01 * bn + r11 * be + r21 * bd + s * n[1],
            r02 * bn + r12 * be + r22 * bd + s * n[2])))

    def poll(self, t_us: int, q: tuple[float, float, float, float]) -> MagSample | None:
        if not self.schedule.due(t_us * 1e-6):
            return None
        s = self.sample(t_us, q)
        f = self.fault
        if f is not None:
            if f.kind in (FaultKind.OFF, FaultKind.DROPOUT):
                return None
            if f.kind == FaultKind.STUCK:
                if f.held is None:       # no sample before the fault: the first one sticks
                    self.fault = SensorFault(f.kind, f.start_s, f.value, f.vector, s)
                else:
                    s = MagSample(t_us, f.held.field_frd_gauss.copy())
        self._last = s
        return s


# --------------------------------------------------------------------------- ESC telemetry


class EscTelemetrySensor:
    """Per-ESC rotor speed (1 % noise) and battery-side current (1 % + 0.02 A noise).

    A stopped rotor (speed < 1 rad/s) reports 0 speed, as an ESC that sees no commutation does.
    """

    SPEED_REL_STD = 0.01
    CURRENT_REL_STD = 0.01
    CURRENT_ABS_STD_A = 0.02

    def __init__(self, n_motors: int, rng: np.random.Generator) -> None:
        self.n = int(n_motors)
        self._noise = _NormalBlock(rng, 2 * self.n, rows=256)

    def sample(self, t_us: int, speed_rad_s, current_a) -> EscTelemetry:
        """``speed_rad_s``/``current_a``: true values per motor (sequences of floats)."""
        r = self._noise.row()
        n = self.n
        ks, kc, kc0 = self.SPEED_REL_STD, self.CURRENT_REL_STD, self.CURRENT_ABS_STD_A
        w = [(ws * (1.0 + ks * r[i]) if ws >= 1.0 else 0.0) for i, ws in enumerate(speed_rad_s)]
        c = [ci + (kc * abs(ci) + kc0) * r[n + i] for i, ci in enumerate(current_a)]
        return EscTelemetry(timestamp_us=t_us, rotor_speed_rad_s=np.array(w), current_a=np.array(c))


# --------------------------------------------------------------------------- power module


class PowerModuleSensor:
    """Power module: voltage divider / shunt read by a current-sense ADC (a digital module of
    the INA226/INA228 class, e.g. Holybro PM02D / PM03D; no cell taps by default).

    ``V_meas = V (1 + g_v) + N(0, sigma_v)``, ``I_meas = I (1 + g_i) + o_i + N(0, sigma_i)``, with
    constant gain errors g_v ~ N(0, 0.1 %), g_i ~ N(0, 1 %) and a current offset o_i ~ N(0, 0.05 A)
    drawn at start. 0.1 % on the voltage is the INA226's gain error (data sheet: 0.1 % max) or an
    analog divider calibrated against a 0.1 % multimeter (PX4's BAT1_V_DIV procedure); the
    current's 1 % is a calibrated shunt / hall sensor. The voltage figure matters for the SoC
    estimate: on the flat middle of a Li-Po curve (~3.5 mV per % SoC per cell) a 0.5 % gain
    error (an uncalibrated analog divider) is ~5 % SoC (hexa circle, seed 1: 4.7 %).

    ``cell_taps``: also measure each cell (balance leads, ``V_cell + N(0, cell_noise_v)``, a
    noise stream of its own so the pack readings are the same with taps on or off). Fault
    (:meth:`set_fault`): ``offset`` vector (dV, dI) added, ``gain`` vector (gV, gI) multiplied
    onto the finished pack reading (noise included: a mis-scaled divider / shunt).
    """

    def __init__(self, cells: int, rng: np.random.Generator, rate_hz: float = 100.0,
                 voltage_noise_v: float = 0.02, current_noise_a: float = 0.05,
                 voltage_gain_std: float = 0.001, current_gain_std: float = 0.01,
                 current_offset_std_a: float = 0.05, cell_taps: bool = False,
                 cell_noise_v: float = 0.005) -> None:
        self.cells = int(cells)
        self.schedule = _Schedule(rate_hz)
        self.voltage_gain = 1.0 + voltage_gain_std * float(rng.standard_normal())
        self.current_gain = 1.0 + current_gain_std * float(rng.standard_normal())
        self.current_offset_a = current_offset_std_a * float(rng.standard_normal())
        self.voltage_noise_v = voltage_noise_v
        self.current_noise_a = current_noise_a
        self._noise = _NormalBlock(rng, 2)
        self._nan_cells = np.full(self.cells, np.nan)
        self.cell_taps = bool(cell_taps)
        self.cell_noise_v = float(cell_noise_v)
        self._cell_noise = None
        if self.cell_taps:
            seq = getattr(rng.bit_generator, "seed_seq", None)
            # a child of the sensor's seed (does not draw from ``rng``); fixed if it has none
            child = seq.spawn(1)[0] if isinstance(seq, np.random.SeedSequence) else 0x5EED
            self._cell_noise = _NormalBlock(np.random.default_rng(child), self.cells)
        self.fault: SensorFault | None = None

    def set_fault(self, fault: SensorFault | None) -> None:
        """``offset`` / ``gain`` with ``vector`` (V, A); None clears."""
        if fault is not None:
            if fault.kind not in (FaultKind.OFFSET, FaultKind.GAIN):
                raise ValueError(f"power module fault kind {fault.kind.value} not supported")
            if len(fault.vector) < 2 or not all(math.isfinite(v) for v in fault.vector[:2]):
                raise ValueError(f"power module fault: vector (V, A) required, got {fault.vector}")
        self.fault = fault

    def sample(self, t_us: int, voltage_v: float, current_a: float,
               cell_voltages_v=None) -> BatteryReading:
        """``cell_voltages_v``: the true cell voltages (array or a callable returning it; used
        only with cell taps)."""
        n = self._noise.row()
        v = voltage_v * self.voltage_gain + self.voltage_noise_v * n[0]
        i = current_a * self.current_gain + self.current_offset_a + self.current_noise_a * n[1]
        f = self.fault
        if f is not None:
            if f.kind == FaultKind.OFFSET:
                v += f.vector[0]
                i += f.vector[1]
            else:
                v *= f.vector[0]
                i *= f.vector[1]
        if self.cell_taps and cell_voltages_v is not None:
            true_cells = cell_voltages_v() if callable(cell_voltages_v) else cell_voltages_v
            cells = (np.asarray(true_cells, dtype=float)
                     + self.cell_noise_v * np.asarray(self._cell_noise.row()))
        else:
            cells = self._nan_cells.copy()
        return BatteryReading(timestamp_us=t_us, voltage_v=v, current_a=i, cell_voltages_v=cells,
                              temperature_degc=float("nan"))

    def poll(self, t_us: int, voltage_v: float, current_a: float,
             cell_voltages_v=None) -> BatteryReading | None:
        if self.schedule.due(t_us * 1e-6):
            return self.sample(t_us, voltage_v, current_a, cell_voltages_v)
        return None


__all__ = ["SensorFault", "ImuSensor", "BaroSensor", "GpsSensor", "GaussMarkov3", "MagSensor",
           "EscTelemetrySensor", "PowerModuleSensor", "isa_pressure_pa", "isa_altitude_m",
           "isa_temperature_degc", "EARTH_FIELD_NED_GAUSS", "MAG_DECLINATION_DEG",
           "MAG_INCLINATION_DEG", "MAG_INTENSITY_GAUSS"]
