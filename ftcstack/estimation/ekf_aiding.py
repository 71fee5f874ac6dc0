"""The EKF's barometer and magnetometer updates and the fake position without GPS."""

from __future__ import annotations

import math

import numpy as np

from ftcstack.estimation.ekf_state import P as _P
from ftcstack.frames import isa_altitude_m, isa_height_per_pa, wrap_pi


class AidingFusionMixin:
    """Baro height and mag heading updates, the fake position without GPS.

    A mixin of :class:`ftcstack.estimation.ekf.AttitudePositionEkf`: it works on the
    filter's own state (attributes set in its constructor and ``reset``)."""

    # baro -------------------------------------------------------------
    def _fuse_baro(self, pressure_pa: float) -> bool:
        """z = h_isa(p) - h_ref = -p_d + noise; H = -1 at p_d."""
        if not math.isfinite(pressure_pa) or pressure_pa <= 0.0:
            return False
        h = isa_altitude_m(pressure_pa)
        pd = self._x[9]
        if self._baro_ref_m != self._baro_ref_m:  # NaN: no baro during alignment
            self._baro_ref_m = h + pd
            return False
        y = (h - self._baro_ref_m) + pd
        sigma = max(self.baro_noise_pa * isa_height_per_pa(pressure_pa), self.baro_noise_floor_m)
        P = self._P
        s = float(P[_P + 2, _P + 2]) + sigma * sigma
        self.baro_test_ratio = y * y / s / self._gate_baro
        if "baro" in self.excluded:
            return False
        if not self.baro_test_ratio <= 1.0:       # NaN is rejected too
            self.baro_rejected += 1
            now = self._now_us
            if self._baro_fail_since_us is None:
                self._baro_fail_since_us = now
            elif now - self._baro_fail_since_us > self.baro_reset_timeout_s * 1e6:
                # persistent rejection: the height has diverged; reset it to the baro (PX4's
                # height reset), decorrelating it from the other states
                self._x[9] = -(h - self._baro_ref_m)
                P[_P + 2, :] = 0.0
                P[:, _P + 2] = 0.0
                P[_P + 2, _P + 2] = sigma * sigma
                self.baro_resets += 1
                self._baro_fail_since_us = None
                return True
            return False
        self._baro_fail_since_us = None
        self._fuse_scalar(-P[:, _P + 2], s, y)
        self.baro_fused += 1
        return True

    # mag --------------------------------------------------------------
    def _fuse_mag(self, field_frd: np.ndarray) -> bool:
        """Heading: m' = R m_b; y = decl - atan2(m'_e, m'_n); fused as a pure yaw observation,
        H_theta = [0, 0, 1] (rotation about NED down), as PX4 ekf2 fuses mag heading, so that
        magnetic errors cannot tilt the attitude. (The full Jacobian couples the tilt through
        the inclination, -m'_d m'_n / m_h^2 ~ 2 at Zurich; in closed-loop flights it let the
        heading updates drag pitch by ~1.2 deg into a false accel bias: measured, seed 0.)"""
        bx, by, bz = field_frd.tolist()
        qw, qx, qy, qz = self._x[0], self._x[1], self._x[2], self._x[3]
        xx = qx * qx; yy = qy * qy; zz = qz * qz
        xy = qx * qy; xz = qx * qz; yz = qy * qz
        wxq = qw * qx; wyq = qw * qy; wzq = qw * qz
        mn = (1.0 - 2.0 * (yy + zz)) * bx + 2.0 * (xy - wzq) * by + 2.0 * (xz + wyq) * bz
        me = 2.0 * (xy + wzq) * bx + (1.0 - 2.0 * (xx + zz)) * by + 2.0 * (yz - wxq) * bz
        md = 2.0 * (xz - wyq) * bx + 2.0 * (yz + wxq) * by + (1.0 - 2.0 * (xx + yy)) * bz
        mh2 = mn * mn + me * me
        if not (mh2 > 0.01 * (mh2 + md * md)):   # horizontal field < 10 % of the total
            return False
        y = wrap_pi(self.mag_declination_rad - math.atan2(me, mn))
        h0 = 0.0
        h1 = 0.0
        P = self._P
        pht = P[:, 0] * h0 + P[:, 1] * h1 + P[:, 2]
        sigma = max(self.mag_noise_gauss / math.sqrt(mh2), self.mag_heading_noise_floor_rad)
        s = float(h0 * pht[0] + h1 * pht[1] + pht[2]) + sigma * sigma
        self.mag_test_ratio = y * y / s / self._gate_mag
        if "mag" in self.excluded:
            return False
        if not self.mag_test_ratio <= 1.0:
            self.mag_rejected += 1
            return False
        self._fuse_scalar(pht, s, y)
        self.mag_fused += 1
        return True

    # no aiding --------------------------------------------------------
    def _fuse_fake_pos(self, now_us: int) -> bool:
        """Without GPS: fuse the held horizontal position (bounds P, keeps the tilt honest)."""
        if now_us - self._last_fake_us < self.fake_pos_interval_s * 1e6:
            return False
        self._last_fake_us = now_us
        x = self._x
        if self._fake_pos is None:
            self._fake_pos = (x[7], x[8])
        sig = self.fake_pos_noise_m if not self.origin_set else self.fake_pos_noise_inflight_m
        r = sig * sig
        self._fuse_block([_P, _P + 1], [self._fake_pos[0] - x[7], self._fake_pos[1] - x[8]], [r, r])
        return True
