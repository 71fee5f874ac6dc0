"""The EKF's interface to fault detection: exclusion of a sensor, IMU bias resets, the
EstimatorRequests of the FaultReport, and the innovation health (EkfHealth) the FDD reads."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ftcstack.estimation.ekf_state import BA as _BA, BG as _BG, TH as _TH
from ftcstack.topics import EstimatorRequest


@dataclass(frozen=True, slots=True)
class EkfHealth:
    """Innovation health of the last update of each sensor (for FDD and telemetry).

    ``*_test_ratio`` = d^2 / gate threshold (Mahalanobis distance squared of the innovation over
    its chi-square gate; > 1 = rejected; NaN = no update yet). Counters count since reset.
    """

    timestamp_us: int
    aligned: bool
    origin_set: bool
    gps_hpos_test_ratio: float
    gps_vpos_test_ratio: float
    gps_vel_test_ratio: float
    baro_test_ratio: float
    mag_test_ratio: float
    gps_hpos_rejected: int
    gps_vpos_rejected: int
    gps_vel_rejected: int
    gps_quality_rejected: int
    baro_rejected: int
    mag_rejected: int
    gps_fused: int
    baro_fused: int
    mag_fused: int
    gps_resets: int
    imu_rejected: int
    time_since_gps_fusion_s: float   # inf = never


class FddHooksMixin:
    """The filter's FDD interface: sensor exclusion, bias resets, EstimatorRequests, EkfHealth.

    A mixin of :class:`ftcstack.estimation.ekf.AttitudePositionEkf`: it works on the
    filter's own state (attributes set in its constructor and ``reset``)."""

    # ------------------------------------------------------------------ FDD hooks
    #: sensors :meth:`exclude` accepts
    EXCLUDABLE = frozenset({"gps", "baro", "mag"})

    def exclude(self, sensor: str, excluded: bool = True) -> None:
        """Stop (or resume) fusing ``sensor`` ("gps", "baro", "mag"). An excluded sensor's
        innovation and test ratio are still computed (so FDD can see it recover); it is
        neither fused nor used for the persistent-rejection resets."""
        if sensor not in self.EXCLUDABLE:
            raise ValueError(f"exclude: unknown sensor {sensor!r} (one of {sorted(self.EXCLUDABLE)})")
        if excluded:
            self.excluded.add(sensor)
        else:
            self.excluded.discard(sensor)

    def reset_bias(self, sensor: str, bias_frd: np.ndarray | None, std: float,
                   att_std_rad: float = 0.0) -> None:
        """Re-estimate an IMU bias after FDD found it changed (``sensor`` "gyro": b_g in rad/s,
        "accel": b_a in m/s^2): set it (None keeps it), decorrelate it from the other states
        and give it the 1-sigma ``std`` (clipped to the covariance bounds), so that the filter
        re-converges in seconds instead of at the bias random walk's pace. ``att_std_rad`` > 0
        also raises the attitude std to at least that (the error accumulated meanwhile)."""
        if sensor not in ("gyro", "accel"):
            raise ValueError(f"reset_bias: sensor must be 'gyro' or 'accel', got {sensor!r}")
        if not (math.isfinite(std) and std > 0.0):
            raise ValueError(f"reset_bias: std must be > 0, got {std}")
        i0, x0 = (_BG, 10) if sensor == "gyro" else (_BA, 13)
        if bias_frd is not None:
            b = np.asarray(bias_frd, dtype=float).reshape(-1)
            if b.shape != (3,) or not np.all(np.isfinite(b)):
                raise ValueError(f"reset_bias: bias must be 3 finite numbers, got {b}")
            self._x[x0:x0 + 3] = b.tolist()
        P = self._P
        for i in range(i0, i0 + 3):
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = std * std
        if att_std_rad > 0.0:
            for i in range(_TH, _TH + 3):
                if P[i, i] < att_std_rad * att_std_rad:
                    k = att_std_rad / math.sqrt(max(P[i, i], 1e-20))
                    P[i, :] *= k
                    P[:, i] *= k
        self._condition()
        self.bias_resets += 1

    def apply_requests(self, requests: Sequence[EstimatorRequest]) -> None:
        """Apply the FDD's requests in order: ``exclude`` / ``include`` a sensor
        (:meth:`exclude`), ``reset_bias`` of the gyro or accel (:meth:`reset_bias`)."""
        for r in requests:
            if r.kind == "exclude":
                self.exclude(r.sensor, True)
            elif r.kind == "include":
                self.exclude(r.sensor, False)
            elif r.kind == "reset_bias":
                if r.att_std_rad is None:
                    self.reset_bias(r.sensor, r.bias_frd, r.std)
                else:
                    self.reset_bias(r.sensor, r.bias_frd, r.std, att_std_rad=r.att_std_rad)
            else:
                raise ValueError(f"apply_requests: unknown request {r.kind!r} ({r.sensor})")

    def health(self) -> EkfHealth:
        """Snapshot of the innovation test ratios and counters."""
        since = (math.inf if self._last_gps_fuse_us is None
                 else (self._now_us - self._last_gps_fuse_us) * 1e-6)
        return EkfHealth(
            timestamp_us=self._now_us, aligned=self.aligned, origin_set=self.origin_set,
            gps_hpos_test_ratio=self.gps_hpos_test_ratio,
            gps_vpos_test_ratio=self.gps_vpos_test_ratio,
            gps_vel_test_ratio=self.gps_vel_test_ratio, baro_test_ratio=self.baro_test_ratio,
            mag_test_ratio=self.mag_test_ratio, gps_hpos_rejected=self.gps_hpos_rejected,
            gps_vpos_rejected=self.gps_vpos_rejected, gps_vel_rejected=self.gps_vel_rejected,
            gps_quality_rejected=self.gps_quality_rejected, baro_rejected=self.baro_rejected,
            mag_rejected=self.mag_rejected, gps_fused=self.gps_fused, baro_fused=self.baro_fused,
            mag_fused=self.mag_fused, gps_resets=self.gps_resets, imu_rejected=self.imu_rejected,
            time_since_gps_fusion_s=since)
