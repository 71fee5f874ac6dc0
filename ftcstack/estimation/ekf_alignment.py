"""The EKF's alignment at rest: roll/pitch from the accelerometer, yaw from the
tilt-compensated magnetometer plus the declination, the gyro bias from the gyro mean."""

from __future__ import annotations

import math

from ftcstack.estimation.ekf_state import BA as _BA, BG as _BG, P as _P, TH as _TH, V as _V
from ftcstack.frames import isa_altitude_m, wrap_pi
from ftcstack.topics import ImuSample, SensorFrame


class AlignmentMixin:
    """Alignment at rest: attitude, gyro bias and the baro reference.

    A mixin of :class:`ftcstack.estimation.ekf.AttitudePositionEkf`: it works on the
    filter's own state (attributes set in its constructor and ``reset``)."""

    # ------------------------------------------------------------------ alignment
    def _clear_alignment_sums(self) -> None:
        """Restart the at-rest averages of the alignment (accelerometer, gyro, magnetometer,
        barometer)."""
        self._align_n = 0
        self._align_acc = [0.0, 0.0, 0.0]
        self._align_gyr = [0.0, 0.0, 0.0]
        self._align_mag = [0.0, 0.0, 0.0]
        self._align_mag_n = 0
        self._baro_sum = 0.0
        self._baro_n = 0

    def _align(self, imu: ImuSample, frame: SensorFrame) -> None:
        """Average accel, gyro, mag (and baro) at rest; finish after ``align_time_s``."""
        gx, gy, gz = imu.gyro_frd_rad_s.tolist()
        ax, ay, az = imu.accel_frd_m_s2.tolist()
        chk = gx + gy + gz + ax + ay + az
        if chk - chk != 0.0 or not 0.0 < imu.dt_s <= self.max_imu_dt_s:
            self.imu_rejected += 1
            return
        self._last_gyro = (gx, gy, gz)
        self._last_accel = (ax, ay, az)
        g = self.gravity_m_s2
        at_rest = (gx * gx + gy * gy + gz * gz <= self.align_max_rate_rad_s ** 2
                   and abs(math.sqrt(ax * ax + ay * ay + az * az) - g)
                   <= self.align_max_accel_dev_m_s2)
        if not at_rest or self._align_start_us is None:
            self._align_start_us = imu.timestamp_us
            self._clear_alignment_sums()
            if not at_rest:
                return
        acc = self._align_acc
        gyr = self._align_gyr
        acc[0] += ax; acc[1] += ay; acc[2] += az
        gyr[0] += gx; gyr[1] += gy; gyr[2] += gz
        self._align_n += 1
        if frame.mag is not None:
            mx, my, mz = frame.mag.field_frd_gauss.tolist()
            m = self._align_mag
            m[0] += mx; m[1] += my; m[2] += mz
            self._align_mag_n += 1
        if frame.baro is not None:
            self._baro_sum += isa_altitude_m(frame.baro.pressure_pa)
            self._baro_n += 1
        span_s = self._align_n * imu.dt_s
        if span_s + 1e-9 >= self.align_time_s and self._align_mag_n > 0:
            self._finish_alignment(imu.dt_s)

    def _finish_alignment(self, dt: float) -> None:
        n = self._align_n
        ax, ay, az = (v / n for v in self._align_acc)
        mx, my, mz = (v / self._align_mag_n for v in self._align_mag)
        roll = math.atan2(-ay, -az)
        pitch = math.atan2(ax, math.sqrt(ay * ay + az * az))
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        # field de-rotated by pitch and roll (yaw-zero level frame)
        hx = cp * mx + sp * (sr * my + cr * mz)
        hy = cr * my - sr * mz
        yaw = wrap_pi(self.mag_declination_rad - math.atan2(hy, hx))
        cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        cr2, sr2 = math.cos(0.5 * roll), math.sin(0.5 * roll)
        cp2, sp2 = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
        qw = cr2 * cp2 * cy + sr2 * sp2 * sy
        qx = sr2 * cp2 * cy - cr2 * sp2 * sy
        qy = cr2 * sp2 * cy + sr2 * cp2 * sy
        qz = cr2 * cp2 * sy - sr2 * sp2 * cy
        if self.align_gyro_bias_at_rest:
            bg = [v / n for v in self._align_gyr]
            # std of the mean of n samples of white noise (rate noise = density * sqrt(rate))
            sg = self.gyro_noise_rad_s_sqrt_hz * math.sqrt(1.0 / dt) / math.sqrt(n)
            bg_std = max(3.0 * sg, 0.05 * self.gyro_bias_init_rad_s, 1e-5)
        else:
            bg = [0.0, 0.0, 0.0]
            bg_std = max(self.gyro_bias_init_rad_s, 1e-5)
        self._x = [qw, qx, qy, qz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] + bg + [0.0, 0.0, 0.0]
        P = self._P
        P[:] = 0.0
        d = self._p_diag
        d[_TH:_TH + 2] = self.init_tilt_std_rad ** 2
        d[_TH + 2] = self.init_yaw_std_rad ** 2
        d[_V:_V + 3] = self.init_vel_std_m_s ** 2
        d[_P:_P + 3] = self.init_pos_std_m ** 2
        d[_BG:_BG + 3] = bg_std ** 2
        d[_BA:_BA + 3] = max(self.accel_bias_init_m_s2, 1e-4) ** 2
        self._baro_ref_m = self._baro_sum / self._baro_n if self._baro_n else math.nan
        self._corr = [0.0] * 6
        self.aligned = True
