"""The EKF's prediction: strapdown integration, covariance propagation and the delayed-state
ring buffer the GPS fusion reads."""

from __future__ import annotations

import math

import numpy as np

from ftcstack.estimation.ekf_state import BA as _BA, BG as _BG, P as _P, TH as _TH, V as _V
from ftcstack.estimation.ekf_state import exp_coeffs as _exp_coeffs
from ftcstack.topics import ImuSample


class PredictionMixin:
    """Strapdown prediction, covariance propagation, the delayed-state buffer.

    A mixin of :class:`ftcstack.estimation.ekf.AttitudePositionEkf`: it works on the
    filter's own state (attributes set in its constructor and ``reset``)."""

    # ------------------------------------------------------------------ predict
    def _set_q(self, dt: float) -> None:
        """Q = diag(sg^2 dt I, sa^2 dt I, 0, sbg^2 dt I, sba^2 dt I) (isotropic in NED)."""
        k = self.imu_noise_inflation ** 2 * dt
        kb = self.bias_rw_inflation ** 2 * dt
        qd = self._q_diag
        qd[_TH:_TH + 3] = self.gyro_noise_rad_s_sqrt_hz ** 2 * k
        qd[_V:_V + 3] = self.accel_noise_m_s2_sqrt_hz ** 2 * k
        qd[_P:_P + 3] = 0.0
        qd[_BG:_BG + 3] = self.gyro_bias_rw_rad_s2_sqrt_hz ** 2 * kb
        qd[_BA:_BA + 3] = self.accel_bias_rw_m_s3_sqrt_hz ** 2 * kb
        self._q_dt = dt

    def _predict(self, imu: ImuSample) -> bool:
        """Strapdown: q <- q * Exp(w dt); v <- v + (R (f + dtheta x f / 2) + g) dt;
        p <- p + (v + v') dt / 2; then P <- Phi P Phi^T + Q. False (nothing done) for a
        non-finite sample or a dt outside (0, max_imu_dt_s]."""
        dt = imu.dt_s
        gx, gy, gz = imu.gyro_frd_rad_s.tolist()
        ax, ay, az = imu.accel_frd_m_s2.tolist()
        chk = gx + gy + gz + ax + ay + az
        if chk - chk != 0.0 or not 0.0 < dt <= self.max_imu_dt_s:
            return False
        self._last_gyro = (gx, gy, gz)
        self._last_accel = (ax, ay, az)
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz = self._x
        wx = (gx - bgx) * dt
        wy = (gy - bgy) * dt
        wz = (gz - bgz) * dt
        fx = ax - bax
        fy = ay - bay
        fz = az - baz
        # mean body specific force over the interval (rotation correction)
        mx = fx + 0.5 * (wy * fz - wz * fy)
        my = fy + 0.5 * (wz * fx - wx * fz)
        mz = fz + 0.5 * (wx * fy - wy * fx)
        # R(q) at the start of the interval
        xx = qx * qx; yy = qy * qy; zz = qz * qz
        xy = qx * qy; xz = qx * qz; yz = qy * qz
        wxq = qw * qx; wyq = qw * qy; wzq = qw * qz
        r00 = 1.0 - 2.0 * (yy + zz); r01 = 2.0 * (xy - wzq); r02 = 2.0 * (xz + wyq)
        r10 = 2.0 * (xy + wzq); r11 = 1.0 - 2.0 * (xx + zz); r12 = 2.0 * (yz - wxq)
        r20 = 2.0 * (xz - wyq); r21 = 2.0 * (yz + wxq); r22 = 1.0 - 2.0 * (xx + yy)
        fn = r00 * mx + r01 * my + r02 * mz
        fe = r10 * mx + r11 * my + r12 * mz
        fd = r20 * mx + r21 * my + r22 * mz
        self._f_ned = (fn, fe, fd)
        vn1 = vn + fn * dt
        ve1 = ve + fe * dt
        vd1 = vd + (fd + self.gravity_m_s2) * dt
        pn += 0.5 * (vn + vn1) * dt
        pe += 0.5 * (ve + ve1) * dt
        pd += 0.5 * (vd + vd1) * dt
        # q <- q * Exp(w dt)
        a2 = wx * wx + wy * wy + wz * wz
        c, s = _exp_coeffs(a2)
        dx = wx * s; dy = wy * s; dz = wz * s
        nw = qw * c - qx * dx - qy * dy - qz * dz
        nx = qw * dx + qx * c + qy * dz - qz * dy
        ny = qw * dy - qx * dz + qy * c + qz * dx
        nz = qw * dz + qx * dy - qy * dx + qz * c
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self._x = [nw * inv, nx * inv, ny * inv, nz * inv, vn1, ve1, vd1, pn, pe, pd,
                   bgx, bgy, bgz, bax, bay, baz]
        # covariance
        if dt != self._q_dt:
            self._set_q(dt)
        rn00 = -r00 * dt; rn01 = -r01 * dt; rn02 = -r02 * dt
        rn10 = -r10 * dt; rn11 = -r11 * dt; rn12 = -r12 * dt
        rn20 = -r20 * dt; rn21 = -r21 * dt; rn22 = -r22 * dt
        fnd = fn * dt; fed = fe * dt; fdd = fd * dt
        self._phi_flat.put(self._phi_idx, (
            rn00, rn01, rn02, rn10, rn11, rn12, rn20, rn21, rn22,
            rn00, rn01, rn02, rn10, rn11, rn12, rn20, rn21, rn22,
            fdd, -fed, -fdd, fnd, fed, -fnd,       # -[f]x dt
            dt, dt, dt))
        np.matmul(self._phi, self._P, out=self._tmp)
        np.matmul(self._tmp, self._phi_t, out=self._P)
        self._p_diag += self._q_diag
        return True

    # ------------------------------------------------------------------ delayed states
    def _record(self, t_us: int) -> None:
        """Store (p, v) minus the cumulative correction at time ``t_us``."""
        x = self._x
        c = self._corr
        h = self._buf_head + 1
        if h == len(self._buf_t):
            h = 0
        self._buf_head = h
        self._buf_t[h] = t_us
        self._buf_x[h] = (x[7] - c[0], x[8] - c[1], x[9] - c[2],
                          x[4] - c[3], x[5] - c[4], x[6] - c[5])

    def _delayed(self, t_us: int) -> list[float]:
        """(p, v) at ``t_us`` (linear interpolation in the buffer, corrections applied); the
        oldest stored state if ``t_us`` is older than the buffer, the newest if in the future."""
        bt = self._buf_t
        bx = self._buf_x
        n = len(bt)
        h = self._buf_head
        i = h
        newer = -1
        for _ in range(n):
            if bt[i] <= t_us:
                break
            newer = i
            i = i - 1 if i > 0 else n - 1
        else:
            i = newer  # everything is newer: use the oldest
            newer = -1
        if bt[i] < -(1 << 61):  # reached unfilled slots: use the oldest filled one
            i, newer = (newer if newer >= 0 else h), -1
        a = bx[i]
        if newer >= 0 and bt[newer] > bt[i]:
            b = bx[newer]
            w = (t_us - bt[i]) / (bt[newer] - bt[i])
            s = [a[k] + w * (b[k] - a[k]) for k in range(6)]
        else:
            s = list(a)
        c = self._corr
        return [s[k] + c[k] for k in range(6)]
