"""Fleet logs: the per-vehicle FLEET LOG CSV and figures over a whole fleet (numpy only).

With ``--fleet`` every vehicle streams ``<log>.fleet.csv``: a header line of column names
(:data:`FLEET_LOG_COLUMNS`, in that order), then 10 rows/s, flushed every second, NaN written
as ``nan``. A vehicle killed with SIGKILL leaves its last flushed rows, possibly ending in a
partial line; :func:`read_fleet_log` drops that line.

:func:`load_fleet` puts the logs of a fleet's members on one wall-clock grid (``wall_s`` is
``time.time()`` when a row was written, the only clock the processes share); the figures
(:func:`d_min`, :func:`d_max`, :func:`speed_spread`, :func:`centroid_distance`,
:func:`convergence_time`) are taken over the members present at each grid time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

#: the FLEET LOG columns, in file order (the writer imports this: single source of truth)
FLEET_LOG_COLUMNS: tuple[str, ...] = (
    "t_s", "wall_s", "sysid",
    "truth.pos_n_m", "truth.pos_e_m", "truth.pos_d_m",
    "truth.vel_n_m_s", "truth.vel_e_m_s", "truth.vel_d_m_s",
    "est.pos_n_m", "est.pos_e_m", "est.pos_d_m",
    "est.vel_n_m_s", "est.vel_e_m_s", "est.vel_d_m_s",
    "fleet.weight", "fleet.active", "fleet.n_alive", "fleet.n_members", "fleet.n_weighted",
    "fleet.n_supported", "fleet.r_eff_m", "fleet.r0_m",
    "fleet.centroid_n_m", "fleet.centroid_e_m", "fleet.centroid_d_m",
    "fleet.acc_n_m_s2", "fleet.acc_e_m_s2", "fleet.acc_d_m_s2",
    "fleet.vsp_n_m_s", "fleet.vsp_e_m_s", "fleet.vsp_d_m_s",
    "fleet.rx", "fleet.dropped_malformed", "fleet.dropped_stale", "fleet.dropped_out_of_order",
    "fleet.joined", "fleet.left",
    "status.nav_state", "status.armed", "status.landed_state",
    "fleet.r0_law_m",
)

#: columns put on the grid by the previous sample (counts, flags, modes and the law's
#: piecewise-constant inputs: a weight is 1, w* or 0, never in between); the rest linearly
STEP_COLUMNS: frozenset[str] = frozenset({
    "sysid", "fleet.weight", "fleet.active", "fleet.n_alive", "fleet.n_members",
    "fleet.n_weighted", "fleet.n_supported", "fleet.r_eff_m", "fleet.r0_m", "fleet.rx",
    "fleet.dropped_malformed", "fleet.dropped_stale", "fleet.dropped_out_of_order",
    "fleet.joined", "fleet.left", "status.nav_state", "status.armed", "status.landed_state",
    "fleet.r0_law_m",
})

_AXES = ("n", "e", "d")
_TOL_S = 1e-6
#: longest wall-time span of one fleet flight load_fleet accepts, s (a grid guard)
_MAX_SPAN_S = 7 * 86400.0


def _parse_float(text: str) -> float:
    text = text.strip()
    return math.nan if text == "" else float(text)


def read_fleet_log(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of one FLEET LOG CSV, by header name (float64 arrays, one value per row).

    A last line without its newline (the writer was killed mid-line) is dropped, so is a last
    line of the wrong field count; a malformed line anywhere else raises ValueError. Empty
    fields read as NaN. Columns beyond :data:`FLEET_LOG_COLUMNS` are kept."""
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    lines = text.split("\n")
    if not text.endswith("\n"):
        lines = lines[:-1]                    # partial last line (or a partial header)
    lines = [ln.rstrip("\r") for ln in lines]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ValueError(f"{path}: no header line")
    header = [h.strip() for h in lines[0].split(",")]
    if len(set(header)) != len(header) or "" in header:
        raise ValueError(f"{path}: bad header (empty or repeated column names)")
    rows: list[list[float]] = []
    body = lines[1:]
    for k, line in enumerate(body):
        if not line.strip():
            continue
        fields = line.split(",")
        try:
            if len(fields) != len(header):
                raise ValueError(f"{len(fields)} fields, header has {len(header)}")
            rows.append([_parse_float(f) for f in fields])
        except ValueError as err:
            if k == len(body) - 1:
                break                          # a torn last line: drop it
            raise ValueError(f"{path}: line {k + 2}: {err}") from None
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(header))
    return {name: data[:, j].copy() for j, name in enumerate(header)}


@dataclass
class FleetTrace:
    """A fleet's logs on one wall-clock grid. ``T`` grid times, ``N`` members (in the order of
    the paths given to :func:`load_fleet`). Outside a member's own rows (before its first,
    after its last) its values are NaN and ``present`` is False."""

    t_wall: np.ndarray         # (T,) s since wall0, step 1/rate_hz
    wall0: float               # unix time of t_wall[0] (the first row of any member), s
    sysids: np.ndarray         # (N,) int (0 for a log with no rows)
    t_vehicle: np.ndarray      # (T, N) each member's vehicle clock (t_s), s
    pos_truth: np.ndarray      # (T, N, 3) fleet frame NED, m
    vel_truth: np.ndarray      # (T, N, 3) m/s
    pos_est: np.ndarray        # (T, N, 3) what the member published, m
    vel_est: np.ndarray        # (T, N, 3) m/s
    weight: np.ndarray         # (T, N) w_i published
    active: np.ndarray         # (T, N) bool: in FLEET nav state
    present: np.ndarray        # (T, N) bool: between the member's first and last row
    r_eff: np.ndarray          # (T, N) R_eff the member's law used, m
    r0: np.ndarray             # (T, N) r0 the member's law used, m
    n_alive: np.ndarray        # (T, N) liveliness tokens the member saw
    t_all: float = math.nan    # first grid time with every member present (NaN if none)
    paths: list[Path] = field(default_factory=list)
    raw: list[dict[str, np.ndarray]] = field(default_factory=list)   # each log as read
    cols: list[dict[str, np.ndarray]] = field(default_factory=list)  # every column on the grid

    @property
    def rate_hz(self) -> float:
        """The grid rate."""
        return 1.0 / float(self.t_wall[1] - self.t_wall[0]) if len(self.t_wall) > 1 else math.nan


def _increasing(wall: np.ndarray) -> np.ndarray:
    """Indices of the rows whose wall_s is finite and above every earlier one (a wall clock
    that steps back would otherwise break the interpolation)."""
    keep = []
    last = -math.inf
    for k, w in enumerate(wall):
        if math.isfinite(w) and w > last:
            keep.append(k)
            last = w
    return np.asarray(keep, dtype=np.intp)


def _grid_column(t: np.ndarray, wall: np.ndarray, values: np.ndarray, step: bool) -> np.ndarray:
    """``values`` (at ``wall``) at the grid times ``t``: previous sample or linear; NaN outside
    [wall[0], wall[-1]]."""
    out = np.full(len(t), np.nan)
    if len(wall) == 0:
        return out
    inside = (t >= wall[0] - _TOL_S) & (t <= wall[-1] + _TOL_S)
    if step:
        idx = np.searchsorted(wall, t[inside] + _TOL_S, side="right") - 1
        out[inside] = values[np.clip(idx, 0, len(wall) - 1)]
    elif len(wall) == 1:
        out[inside] = values[0]
    else:
        out[inside] = np.interp(np.clip(t[inside], wall[0], wall[-1]), wall, values)
    return out


def load_fleet(paths: Sequence[str | Path], rate_hz: float = 10.0) -> FleetTrace:
    """Read the members' FLEET LOGs and put them on one wall-time grid at ``rate_hz``: from the
    first row of any member to the last row of any, each member interpolated by ``wall_s``
    (linear for continuous values, previous sample for :data:`STEP_COLUMNS`)."""
    if not rate_hz > 0:
        raise ValueError("rate_hz must be > 0")
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("no fleet logs given")
    raw = [read_fleet_log(p) for p in paths]
    for p, cols in zip(paths, raw):
        missing = [c for c in FLEET_LOG_COLUMNS if c not in cols]
        if missing:
            raise ValueError(f"{p}: not a fleet log (missing {', '.join(missing[:4])}"
                             f"{', ...' if len(missing) > 4 else ''})")
    keeps = [_increasing(c["wall_s"]) for c in raw]
    walls = [c["wall_s"][k] for c, k in zip(raw, keeps)]
    firsts = [w[0] for w in walls if len(w)]
    if not firsts:
        raise ValueError("no fleet log has a row")
    wall0, wall_end = min(firsts), max(w[-1] for w in walls if len(w))
    if wall_end - wall0 > _MAX_SPAN_S:
        raise ValueError(f"the logs span {wall_end - wall0:.0f} s of wall time: not one flight "
                         "(or a bad wall_s column)")
    n_t = int(math.floor((wall_end - wall0) * rate_hz + 1e-6)) + 1
    t = np.arange(n_t) / rate_hz
    tw = wall0 + t
    n = len(paths)
    grid: list[dict[str, np.ndarray]] = []
    present = np.zeros((n_t, n), dtype=bool)
    for i, (cols, keep, wall) in enumerate(zip(raw, keeps, walls)):
        if len(wall):
            present[:, i] = (tw >= wall[0] - _TOL_S) & (tw <= wall[-1] + _TOL_S)
        grid.append({name: _grid_column(tw, wall, v[keep], name in STEP_COLUMNS)
                     for name, v in cols.items()})

    def stack(name: str) -> np.ndarray:
        return np.stack([g[name] for g in grid], axis=1)

    def vec(prefix: str, unit: str) -> np.ndarray:
        return np.stack([stack(f"{prefix}_{a}_{unit}") for a in _AXES], axis=-1)

    sysids = np.array([int(c["sysid"][k[0]]) if len(k) and math.isfinite(c["sysid"][k[0]])
                       else 0 for c, k in zip(raw, keeps)], dtype=int)
    all_in = np.flatnonzero(present.all(axis=1))
    active = stack("fleet.active")
    return FleetTrace(
        t_wall=t, wall0=float(wall0), sysids=sysids, t_vehicle=stack("t_s"),
        pos_truth=vec("truth.pos", "m"), vel_truth=vec("truth.vel", "m_s"),
        pos_est=vec("est.pos", "m"), vel_est=vec("est.vel", "m_s"),
        weight=stack("fleet.weight"), active=present & (np.nan_to_num(active) > 0.5),
        present=present, r_eff=stack("fleet.r_eff_m"), r0=stack("fleet.r0_m"),
        n_alive=stack("fleet.n_alive"),
        t_all=float(t[all_in[0]]) if all_in.size else math.nan,
        paths=paths, raw=raw, cols=grid)


# ---------------------------------------------------------------------------- figures
def _pair_norms(x: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(T, P) norms of x_i - x_j for the pairs i < j; NaN where a member of the pair is absent
    or its value is not finite."""
    n = x.shape[1]
    iu, ju = np.triu_indices(n, 1)
    d = np.linalg.norm(x[:, iu, :] - x[:, ju, :], axis=-1)
    ok = present[:, iu] & present[:, ju] & np.isfinite(d)
    return np.where(ok, d, np.nan)


def _reduce(d: np.ndarray, how: str) -> np.ndarray:
    """Row-wise nanmin / nanmax of (T, P); NaN for a row with no finite value."""
    out = np.full(d.shape[0], np.nan)
    rows = np.isfinite(d).any(axis=1)
    if rows.any():
        out[rows] = (np.nanmin if how == "min" else np.nanmax)(d[rows], axis=1)
    return out


def d_min(trace: FleetTrace, truth: bool = True) -> np.ndarray:
    """(T,) smallest distance between two present members, m (truth or published estimates);
    NaN with fewer than two."""
    return _reduce(_pair_norms(trace.pos_truth if truth else trace.pos_est, trace.present), "min")


def d_max(trace: FleetTrace, truth: bool = True) -> np.ndarray:
    """(T,) largest distance between two present members, m; NaN with fewer than two."""
    return _reduce(_pair_norms(trace.pos_truth if truth else trace.pos_est, trace.present), "max")


def speed_spread(trace: FleetTrace, truth: bool = True, horizontal: bool = False) -> np.ndarray:
    """(T,) max pairwise ||v_i - v_j|| over the present members, m/s (N-E only if
    ``horizontal``); NaN with fewer than two."""
    v = trace.vel_truth if truth else trace.vel_est
    if horizontal:
        v = v[..., :2]
    return _reduce(_pair_norms(v, trace.present), "max")


def centroid_distance(trace: FleetTrace, weighted: bool = False) -> np.ndarray:
    """(T, N) distance (truth) of each present member to the centroid of the present members
    with weight > 0: their mean, or the law's q* = sum w x / sum w if ``weighted``. NaN for an
    absent member or when no member has weight > 0."""
    x = trace.pos_truth
    w = np.where(trace.present & (np.nan_to_num(trace.weight) > 0)
                 & np.isfinite(x).all(axis=-1), np.nan_to_num(trace.weight), 0.0)
    if not weighted:
        w = (w > 0).astype(float)
    total = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.einsum("tn,tnk->tk", w, np.nan_to_num(x)) / total[:, None]
    d = np.linalg.norm(x - c[:, None, :], axis=-1)
    return np.where(trace.present & (total[:, None] > 0), d, np.nan)


def convergence_time(trace: FleetTrace, t_from: float, threshold: float = 0.2,
                     hold_s: float = 3.0, truth: bool = True, horizontal: bool = False) -> float:
    """The first grid time t >= ``t_from`` from which the speed spread stays below
    ``threshold`` (m/s) for ``hold_s`` (every grid sample in [t, t + hold_s], which must lie in
    the trace); NaN if never. A NaN spread (fewer than two members) is not below."""
    t = trace.t_wall
    ok = speed_spread(trace, truth, horizontal) < threshold
    # next_bad[k]: the first index >= k whose spread is not below the threshold (len(t) if none)
    next_bad = np.full(len(t) + 1, len(t), dtype=np.intp)
    for k in range(len(t) - 1, -1, -1):
        next_bad[k] = next_bad[k + 1] if ok[k] else k
    for k in np.flatnonzero((t >= t_from - _TOL_S) & ok):
        b = next_bad[k]
        if b < len(t):
            if t[b] - t[k] > hold_s + _TOL_S:
                return float(t[k])
        elif t[-1] - t[k] >= hold_s - _TOL_S:
            return float(t[k])
        else:
            break                                  # the hold would run past the trace
    return math.nan


def vehicle_time_at(trace: FleetTrace, k: int, t_wall: float | np.ndarray) -> float | np.ndarray:
    """Member ``k``'s vehicle clock (``t_s``) at grid time(s) ``t_wall``; NaN where it is not
    present."""
    return _map(trace.t_wall, trace.t_vehicle[:, k], trace.present[:, k], t_wall)


def wall_time_at(trace: FleetTrace, k: int, t_vehicle: float | np.ndarray) -> float | np.ndarray:
    """The grid time at which member ``k``'s vehicle clock read ``t_vehicle`` (the inverse of
    :func:`vehicle_time_at`, e.g. to place a scenario event); NaN outside its rows."""
    return _map(trace.t_vehicle[:, k], trace.t_wall, trace.present[:, k], t_vehicle)


def _map(x: np.ndarray, y: np.ndarray, present: np.ndarray,
         at: float | np.ndarray) -> float | np.ndarray:
    ok = present & np.isfinite(x) & np.isfinite(y)
    q = np.asarray(at, dtype=float)
    if not ok.any():
        out = np.full(q.shape, np.nan)
    else:
        xs, ys = x[ok], y[ok]
        out = np.interp(q, xs, ys)
        out = np.where((q >= xs[0] - _TOL_S) & (q <= xs[-1] + _TOL_S), out, np.nan)
    return float(out) if np.ndim(at) == 0 else out
