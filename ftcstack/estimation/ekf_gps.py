"""The EKF's GPS fusion: quality checks, the local origin, gated position and velocity
updates against the delayed state, and the resets after persistent rejection."""

from __future__ import annotations

import math

from ftcstack.estimation.ekf_state import P as _P, V as _V
from ftcstack.estimation.geo import LocalFrame
from ftcstack.topics import GpsSample


class GpsFusionMixin:
    """GPS quality checks, origin, gated position/velocity updates and resets.

    A mixin of :class:`ftcstack.estimation.ekf.AttitudePositionEkf`: it works on the
    filter's own state (attributes set in its constructor and ``reset``)."""

    # GPS --------------------------------------------------------------
    def _gps_ok(self, g: GpsSample) -> bool:
        """PX4-like quality checks: 3D fix, satellites, accuracies, finite values."""
        vs = sum(g.vel_ned_m_s.tolist())
        return (vs - vs == 0.0 and g.fix_type >= 3 and g.satellites_used >= self.gps_min_sats
                and math.isfinite(g.lat_deg) and math.isfinite(g.lon_deg)
                and math.isfinite(g.alt_amsl_m) and g.eph_m <= self.gps_max_eph_m
                and g.epv_m <= self.gps_max_epv_m
                and g.speed_accuracy_m_s <= self.gps_max_sacc_m_s)

    def _gps_quality(self, g: GpsSample) -> bool:
        """Track how long the GPS has passed its checks; True if this sample passes."""
        if self._gps_ok(g):
            if self._gps_good_since_us is None:
                self._gps_good_since_us = g.timestamp_us
            return True
        self._gps_good_since_us = None
        return False

    def _handle_gps(self, g: GpsSample) -> bool:
        ok = self._gps_quality(g)
        if not ok:
            if self.origin_set:
                self.gps_quality_rejected += 1
            return False
        if not self.origin_set:
            if g.timestamp_us - self._gps_good_since_us >= self.gps_good_time_s * 1e6:
                self._set_origin(g)
            return False
        return self._fuse_gps(g)

    def _gps_r(self, g: GpsSample) -> tuple[float, float, float]:
        """Measurement variances (horizontal pos, vertical pos, velocity) from the receiver's
        accuracy figures, floored; NaN/0 accuracies fall back to the data-sheet figures."""
        eph = g.eph_m if g.eph_m > 0.0 else self.gps_horizontal_std_m
        epv = g.epv_m if g.epv_m > 0.0 else self.gps_vertical_std_m
        sacc = g.speed_accuracy_m_s if g.speed_accuracy_m_s > 0.0 else self.gps_velocity_std_m_s
        rh = max(eph, self.gps_pos_noise_floor_m) ** 2
        rv = max(epv, self.gps_pos_noise_floor_m) ** 2
        rs = max(sacc, self.gps_vel_noise_floor_m_s) ** 2
        return rh, rv, rs

    def _set_origin(self, g: GpsSample) -> None:
        """Origin = this fix (lat/lon) at the current down position; reset p_h and v to GPS."""
        t_fix = g.timestamp_us - int(round(g.delay_s * 1e6))
        past = self._delayed(t_fix)
        self._frame = LocalFrame(g.lat_deg, g.lon_deg, g.alt_amsl_m + past[2])
        self.origin_set = True
        vn, ve, vd = g.vel_ned_m_s.tolist()
        self._reset_to_gps(past, (0.0, 0.0), (vn, ve, vd), g, reset_vel=True)
        self._last_gps_fuse_us = self._now_us
        self._hpos_fail_since_us = None
        self._vel_fail_since_us = None

    def _reset_to_gps(self, past: list[float], z_h: tuple[float, float],
                      z_v: tuple[float, float, float], g: GpsSample, reset_vel: bool) -> None:
        """Reset the horizontal position (and velocity) so the delayed state matches GPS."""
        x = self._x
        c = self._corr
        rh, _, rs = self._gps_r(g)
        P = self._P
        for k in range(2):
            delta = z_h[k] - past[k]
            x[7 + k] += delta
            c[k] += delta
            i = _P + k
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = rh
        if reset_vel:
            for k in range(3):
                delta = z_v[k] - past[3 + k]
                x[4 + k] += delta
                c[3 + k] += delta
                i = _V + k
                P[i, :] = 0.0
                P[:, i] = 0.0
                P[i, i] = rs
        self.gps_resets += 1

    def _gps_test_ratios(self, yn: float, ye: float, yd: float, yvn: float, yve: float,
                         yvd: float, rh: float, rv: float,
                         rs: float) -> tuple[float, float, float]:
        """Test ratios d^2 / gate of the horizontal position (S 2x2), vertical position and
        velocity (S 3x3, d^2 by the explicit inverse, cofactors) innovations; stored too."""
        P = self._P
        # horizontal position: d^2 = y^T S^-1 y, S 2x2
        (s00, s01), (s10, s11) = P[_P:_P + 2, _P:_P + 2].tolist()
        s00 += rh
        s11 += rh
        s01 = 0.5 * (s01 + s10)
        det = s00 * s11 - s01 * s01
        d2 = (yn * yn * s11 - 2.0 * yn * ye * s01 + ye * ye * s00) / det
        self.gps_hpos_test_ratio = hr = d2 / self._gate_2
        # vertical
        sv = float(P[_P + 2, _P + 2]) + rv
        self.gps_vpos_test_ratio = vr = yd * yd / sv / self._gate_1
        # velocity: S 3x3, d^2 by the explicit inverse (cofactors)
        (a, b, c), (_, e, f), (_, _, i) = P[_V:_V + 3, _V:_V + 3].tolist()
        a += rs; e += rs; i += rs
        c00 = e * i - f * f; c01 = c * f - b * i; c02 = b * f - c * e
        c11 = a * i - c * c; c12 = b * c - a * f; c22 = a * e - b * b
        det3 = a * c00 + b * c01 + c * c02
        d2v = (yvn * (c00 * yvn + c01 * yve + c02 * yvd) + yve * (c01 * yvn + c11 * yve + c12 * yvd)
               + yvd * (c02 * yvn + c12 * yve + c22 * yvd)) / det3
        self.gps_vel_test_ratio = sr = d2v / self._gate_3
        return hr, vr, sr

    def _fuse_gps(self, g: GpsSample) -> bool:
        """Gate horizontal position (2 dof), vertical position (1), velocity (3); fuse the
        groups that pass in one block update."""
        frame = self._frame
        zn, ze, zd = frame.to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m)
        zvn, zve, zvd = g.vel_ned_m_s.tolist()
        past = self._delayed(g.timestamp_us - int(round(g.delay_s * 1e6)))
        yn, ye, yd = zn - past[0], ze - past[1], zd - past[2]
        yvn, yve, yvd = zvn - past[3], zve - past[4], zvd - past[5]
        rh, rv, rs = self._gps_r(g)
        now = self._now_us
        hr, vr, sr = self._gps_test_ratios(yn, ye, yd, yvn, yve, yvd, rh, rv, rs)
        if "gps" in self.excluded:
            return False
        if self._last_gps_fuse_us is not None \
                and now - self._last_gps_fuse_us > self.no_aid_timeout_s * 1e6:
            # GPS back after dead reckoning: reset position and velocity to it (PX4 does the
            # same when aiding resumes), instead of waiting for the rejection timeout
            self._reset_to_gps(past, (zn, ze), (zvn, zve, zvd), g, reset_vel=True)
            self._hpos_fail_since_us = None
            self._vel_fail_since_us = None
            self._last_gps_fuse_us = now
            return True

        idx: list[int] = []
        y: list[float] = []
        r: list[float] = []
        if sr <= 1.0:
            idx += [_V, _V + 1, _V + 2]; y += [yvn, yve, yvd]; r += [rs, rs, rs]
            self._vel_fail_since_us = None
        else:
            self.gps_vel_rejected += 1
            if self._vel_fail_since_us is None:
                self._vel_fail_since_us = now
        if hr <= 1.0:
            idx += [_P, _P + 1]; y += [yn, ye]; r += [rh, rh]
            self._hpos_fail_since_us = None
        else:
            self.gps_hpos_rejected += 1
            if self._hpos_fail_since_us is None:
                self._hpos_fail_since_us = now
        if vr <= 1.0:
            idx.append(_P + 2); y.append(yd); r.append(rv)
        else:
            self.gps_vpos_rejected += 1
        if idx:
            self._fuse_block(idx, y, r)
            self.gps_fused += 1
            self._last_gps_fuse_us = now
        # persistent rejection: the filter has lost GPS, reset to it (PX4 does the same)
        timeout = self.gps_reset_timeout_s * 1e6
        if self._hpos_fail_since_us is not None and now - self._hpos_fail_since_us > timeout:
            reset_vel = (self._vel_fail_since_us is not None
                         and now - self._vel_fail_since_us > timeout)
            self._reset_to_gps(self._delayed(g.timestamp_us - int(round(g.delay_s * 1e6))),
                               (zn, ze), (zvn, zve, zvd), g, reset_vel)
            self._hpos_fail_since_us = None
            if reset_vel:
                self._vel_fail_since_us = None
            self._last_gps_fuse_us = now
            return True
        return bool(idx)
