"""Flight metrics computed from a log (truth and estimate side by side).

All position errors are in the local NED frame whose origin is the vehicle's start point: the
plant's truth is relative to the true start, the estimate relative to the EKF origin (the first
GPS fix, taken at the start). A GNSS offset common to the origin fix and later fixes is
unobservable to any autopilot and does not count as estimator error.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ftcstack.topics import NavState


def _rot_from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(k, 3, 3) FRD->NED rotation matrices from ZYX Euler angles."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    r = np.empty((len(roll), 3, 3))
    r[:, 0, 0] = cp * cy
    r[:, 0, 1] = sr * sp * cy - cr * sy
    r[:, 0, 2] = cr * sp * cy + sr * sy
    r[:, 1, 0] = cp * sy
    r[:, 1, 1] = sr * sp * sy + cr * cy
    r[:, 1, 2] = cr * sp * sy - sr * cy
    r[:, 2, 0] = -sp
    r[:, 2, 1] = sr * cp
    r[:, 2, 2] = cr * cp
    return r


def attitude_error_rad(cols: dict[str, np.ndarray], mask: np.ndarray) -> np.ndarray:
    """Rotation angle between the true and estimated attitude, per sample."""
    rt = _rot_from_euler(cols["truth.roll_rad"][mask], cols["truth.pitch_rad"][mask],
                         cols["truth.yaw_rad"][mask])
    re = _rot_from_euler(cols["est.roll_rad"][mask], cols["est.pitch_rad"][mask],
                         cols["est.yaw_rad"][mask])
    trace = np.einsum("kij,kij->k", rt, re)  # trace(Rt^T Re)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


@dataclass
class SquareFlightMetrics:
    """Figures of a takeoff / square / land flight (SI units)."""

    flight_time_s: float
    est_att_rms_deg: float
    est_pos_h_rms_m: float
    est_pos_v_rms_m: float
    hold_alt_max_err_m: float
    hold_alt_rms_err_m: float
    cross_track_rms_est_m: float
    cross_track_rms_truth_m: float
    cross_track_max_truth_m: float
    touchdown_speed_m_s: float
    landed_and_disarmed: bool

    def as_dict(self) -> dict[str, float]:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def _cross_track(n: np.ndarray, e: np.ndarray, seq: np.ndarray,
                 corners: list[tuple[float, float]], start: tuple[float, float]) -> np.ndarray:
    """Horizontal distance of each sample from the straight leg it is flying (leg k goes from
    corner k-1 (or ``start``) to corner k)."""
    out = np.empty(len(n))
    pts = [start] + corners
    for k in range(len(corners)):
        sel = seq == k
        (a_n, a_e), (b_n, b_e) = pts[k], pts[k + 1]
        d_n, d_e = b_n - a_n, b_e - a_e
        length = math.hypot(d_n, d_e)
        if length < 1e-9:
            out[sel] = np.hypot(n[sel] - a_n, e[sel] - a_e)
            continue
        out[sel] = np.abs((n[sel] - a_n) * d_e - (e[sel] - a_e) * d_n) / length
    return out


def square_flight_metrics(cols: dict[str, np.ndarray], altitude_m: float,
                          corners: list[tuple[float, float]], hold_window_s: tuple[float, float],
                          touchdown_speed_m_s: float) -> SquareFlightMetrics:
    """Metrics of a square flown as a mission. ``hold_window_s``: (start, end) of the
    post-takeoff hold (after settling) over which the altitude hold is judged. The legs are the
    mission items (``status.mission_seq`` while in AUTO_MISSION)."""
    armed = cols["status.armed"] > 0.5
    flying = armed & (cols["status.landed_state"] != 1)
    mission = (cols["status.nav_state"] == int(NavState.AUTO_MISSION)) & flying
    seq = cols["status.mission_seq"][mission].astype(int)
    start = (0.0, 0.0)
    ct_est = _cross_track(cols["est.pos_n_m"][mission], cols["est.pos_e_m"][mission], seq, corners, start)
    ct_tru = _cross_track(cols["truth.pos_n_m"][mission], cols["truth.pos_e_m"][mission], seq, corners, start)
    return _flight_metrics(cols, altitude_m, hold_window_s, touchdown_speed_m_s, ct_est, ct_tru)


@dataclass(frozen=True)
class FlownLeg:
    """A straight leg as a ground script flew it: vehicle times (s since boot, the log's
    ``t_s``) from the command to the arrival, and its ends in the log's local NED (m)."""

    t_start_s: float
    t_end_s: float
    start_ne_m: tuple[float, float]
    end_ne_m: tuple[float, float]


def cross_track_legs(t: np.ndarray, n: np.ndarray, e: np.ndarray, flying: np.ndarray,
                     legs: list[FlownLeg]) -> np.ndarray:
    """Horizontal distance of each flying sample inside a leg's time window from that leg's
    line |(p - a) x (b - a)| / |b - a| (samples of all legs, in time order)."""
    parts = []
    for leg in legs:
        sel = flying & (t >= leg.t_start_s) & (t < leg.t_end_s)
        (a_n, a_e), (b_n, b_e) = leg.start_ne_m, leg.end_ne_m
        d_n, d_e = b_n - a_n, b_e - a_e
        length = math.hypot(d_n, d_e)
        if length < 1e-9:
            parts.append(np.hypot(n[sel] - a_n, e[sel] - a_e))
        else:
            parts.append(np.abs((n[sel] - a_n) * d_e - (e[sel] - a_e) * d_n) / length)
    return np.concatenate(parts) if parts else np.empty(0)


def legs_flight_metrics(cols: dict[str, np.ndarray], altitude_m: float, legs: list[FlownLeg],
                        hold_window_s: tuple[float, float], touchdown_speed_m_s: float
                        ) -> SquareFlightMetrics:
    """:func:`square_flight_metrics` for a square flown leg by leg from the ground (go-to
    commands over MAVLink): the cross-track error is taken over each leg's time window."""
    t = cols["t_s"]
    armed = cols["status.armed"] > 0.5
    flying = armed & (cols["status.landed_state"] != 1)
    ct_est = cross_track_legs(t, cols["est.pos_n_m"], cols["est.pos_e_m"], flying, legs)
    ct_tru = cross_track_legs(t, cols["truth.pos_n_m"], cols["truth.pos_e_m"], flying, legs)
    return _flight_metrics(cols, altitude_m, hold_window_s, touchdown_speed_m_s, ct_est, ct_tru)


def hold_window_from_log(cols: dict[str, np.ndarray], hold_s: float = 6.0, settle_s: float = 2.0
                         ) -> tuple[float, float]:
    """(start, end) of the post-takeoff hold judged for altitude: from ``settle_s`` after the
    takeoff completed (first AUTO_LOITER + IN_AIR row after a TAKEOFF row) to ``hold_s`` after."""
    t = cols["t_s"]
    nav = cols["status.nav_state"]
    landed = cols["status.landed_state"]
    took_off = np.flatnonzero(landed == 3)          # MAV_LANDED_STATE_TAKEOFF
    if not len(took_off):
        return float("nan"), float("nan")
    after = np.flatnonzero((np.arange(len(t)) > took_off[0]) & (landed == 2)
                           & (nav == int(NavState.AUTO_LOITER)))
    if not len(after):
        return float("nan"), float("nan")
    t_hold = float(t[after[0]])
    return t_hold + settle_s, t_hold + hold_s


def touchdown_speed_from_log(cols: dict[str, np.ndarray]) -> float:
    """Vertical speed (truth, m/s, down positive) in the last row before the final touchdown
    (``truth.on_ground`` going 0 -> 1); NaN if the log has no touchdown."""
    ground = cols["truth.on_ground"] > 0.5
    downs = np.flatnonzero(~ground[:-1] & ground[1:])
    if not len(downs):
        return float("nan")
    return float(cols["truth.vel_d_m_s"][downs[-1]])


def _flight_metrics(cols: dict[str, np.ndarray], altitude_m: float, hold_window_s: tuple[float, float],
                    touchdown_speed_m_s: float, ct_est: np.ndarray, ct_tru: np.ndarray
                    ) -> SquareFlightMetrics:
    t = cols["t_s"]
    armed = cols["status.armed"] > 0.5
    flying = armed & (cols["status.landed_state"] != 1)
    valid = cols["est.valid"] > 0.5
    span = valid & (t >= t[armed][0] if armed.any() else False) & \
        (t <= t[armed][-1] if armed.any() else False)
    att = attitude_error_rad(cols, span)
    dn = cols["est.pos_n_m"][span] - cols["truth.pos_n_m"][span]
    de = cols["est.pos_e_m"][span] - cols["truth.pos_e_m"][span]
    dd = cols["est.pos_d_m"][span] - cols["truth.pos_d_m"][span]
    hold = (t >= hold_window_s[0]) & (t <= hold_window_s[1]) & valid
    alt_err = -cols["est.pos_d_m"][hold] - altitude_m
    flight_time = float(t[flying][-1] - t[flying][0]) if flying.any() else 0.0
    return SquareFlightMetrics(
        flight_time_s=flight_time,
        est_att_rms_deg=math.degrees(_rms(att)),
        est_pos_h_rms_m=_rms(np.hypot(dn, de)),
        est_pos_v_rms_m=_rms(dd),
        hold_alt_max_err_m=float(np.max(np.abs(alt_err))) if len(alt_err) else float("nan"),
        hold_alt_rms_err_m=_rms(alt_err),
        cross_track_rms_est_m=_rms(ct_est),
        cross_track_rms_truth_m=_rms(ct_tru),
        cross_track_max_truth_m=float(np.max(ct_tru)) if len(ct_tru) else float("nan"),
        touchdown_speed_m_s=touchdown_speed_m_s,
        landed_and_disarmed=bool(armed.any() and not armed[-1]),
    )
