"""``python -m gcs_tools.fleet_plot LOG.fleet.csv ... [-o OUT.png] [--r0 M]``: one PNG of a
fleet flight from its members' FLEET LOGs (``ftcstack launch --fleet`` writes
``<log>.fleet.csv``):

(a) trajectories N-E of each member, truth solid, published estimate dashed; start o, end s,
    the end of a member whose log stops early (killed: by wall time and by vehicle clock) x;
(b) D_min and D_max (truth) against time, with r0 and 2 R_eff (from the logs);
(c) the speed spread max |v_i - v_j| (truth; estimates thin) with the 0.2 m/s line;
(d) each member's fault weight w_i and the R_eff its law used.

The time axis is wall time since the first row of any member (the logs' ``wall_s``), the one
clock the processes share. Exit codes: 0 written, 2 unreadable or not a fleet log.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from gcs_tools.fleet_analysis import FleetTrace, d_max, d_min, load_fleet, speed_spread

#: the speed spread the flock is taken as converged below, m/s
SPREAD_LINE_M_S = 0.2
#: a member whose last row is this long before the fleet's last one was killed (marked x)
KILLED_GAP_S = 1.5


def _nanmedian_rows(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Row-wise median of ``x`` (T, N) over ``mask``-ed finite entries; NaN for none."""
    y = np.where(mask & np.isfinite(x), x, np.nan)
    out = np.full(len(y), np.nan)
    rows = np.isfinite(y).any(axis=1)
    if rows.any():
        out[rows] = np.nanmedian(y[rows], axis=1)
    return out


def killed_members(trace: FleetTrace) -> list[int]:
    """Indices of the members whose log stops early: its last row more than
    :data:`KILLED_GAP_S` before the fleet's last row by wall time AND by vehicle clock (members
    started one after the other and stopped at the same simulated time (``--duration``) end
    apart in wall time only; a Ctrl-C stop ends them together in wall time)."""
    t_end = trace.t_wall[-1]
    last_t_s = [raw["t_s"][np.isfinite(raw["t_s"])] for raw in trace.raw]
    t_s_end = max((float(v[-1]) for v in last_t_s if v.size), default=math.nan)
    out = []
    for k in range(trace.present.shape[1]):
        rows = np.flatnonzero(trace.present[:, k])
        if not rows.size or not last_t_s[k].size:
            continue
        if (t_end - trace.t_wall[rows[-1]] > KILLED_GAP_S
                and t_s_end - float(last_t_s[k][-1]) > KILLED_GAP_S):
            out.append(k)
    return out


def plot_fleet(paths: Sequence[str | Path], out_png: str | Path,
               r0_m: float | None = None) -> Path:
    """Write the fleet figure of the FLEET LOGs ``paths`` to ``out_png``; returns its path.
    ``r0_m`` overrides the r0 read from the logs (``fleet.r0_m``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = load_fleet(paths)
    t = tr.t_wall
    n = tr.present.shape[1]
    cmap = plt.get_cmap("tab10")
    killed = set(killed_members(tr))
    dmin, dmax = d_min(tr), d_max(tr)
    r0 = r0_m if r0_m is not None else float(np.nanmedian(tr.r0)) if np.isfinite(tr.r0).any() \
        else math.nan
    r_eff = _nanmedian_rows(tr.r_eff, tr.present)

    fig = plt.figure(figsize=(12, 14))
    gs = fig.add_gridspec(4, 1, height_ratios=[2.2, 1, 1, 1])
    ax_map = fig.add_subplot(gs[0])
    axes = [fig.add_subplot(gs[k]) for k in (1, 2, 3)]
    for a in axes[1:]:
        a.sharex(axes[0])
    lowest = np.nanmin(dmin) if np.isfinite(dmin).any() else math.nan
    fig.suptitle(f"fleet of {n}: sysids {', '.join(str(s) for s in tr.sysids)};  "
                 f"min D_min {lowest:.2f} m" + (f", r0 {r0:.2f} m" if math.isfinite(r0) else "")
                 + (f";  killed: {', '.join(str(tr.sysids[k]) for k in sorted(killed))}"
                    if killed else ""))

    ax = ax_map
    for k in range(n):
        c = cmap(k % 10)
        raw = tr.raw[k]
        tn, te = raw["truth.pos_n_m"], raw["truth.pos_e_m"]
        ok = np.isfinite(tn) & np.isfinite(te)
        if not ok.any():
            continue
        ax.plot(te[ok], tn[ok], color=c, lw=1.2, label=f"sysid {tr.sysids[k]} truth")
        en, ee = raw["est.pos_n_m"], raw["est.pos_e_m"]
        eok = np.isfinite(en) & np.isfinite(ee)
        if eok.any():
            ax.plot(ee[eok], en[eok], color=c, lw=0.9, ls="--", label=f"sysid {tr.sysids[k]} est.")
        first, last = np.flatnonzero(ok)[[0, -1]]
        ax.plot(te[first], tn[first], "o", color=c, ms=6)
        if k in killed:
            ax.plot(te[last], tn[last], "x", color="tab:red", ms=11, mew=2.5)
        else:
            ax.plot(te[last], tn[last], "s", color=c, ms=6)
    ax.plot([], [], "o", color="gray", label="start")
    ax.plot([], [], "s", color="gray", label="end")
    if killed:
        ax.plot([], [], "x", color="tab:red", mew=2.5, label="end (killed)")
    ax.set_xlabel("E [m] (fleet frame)")
    ax.set_ylabel("N [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(ncol=4, fontsize=7, loc="best")

    ax = axes[0]
    ax.plot(t, dmin, color="tab:blue", label="D_min (truth)")
    ax.plot(t, dmax, color="tab:orange", label="D_max (truth)")
    if math.isfinite(r0):
        ax.axhline(r0, color="tab:red", ls="--", lw=1, label=f"r0 = {r0:.2f} m")
    if np.isfinite(r_eff).any():
        ax.plot(t, 2 * r_eff, color="tab:green", ls=":", lw=1.2, label="2 R_eff")
    ax.set_ylabel("distance [m]")
    ax.set_ylim(bottom=0)
    ax.legend(ncol=4, fontsize=7, loc="best")

    ax = axes[1]
    ax.plot(t, speed_spread(tr), color="tab:purple", label="speed spread (truth)")
    ax.plot(t, speed_spread(tr, truth=False), color="tab:purple", lw=0.6, alpha=0.6,
            label="speed spread (estimates)")
    ax.axhline(SPREAD_LINE_M_S, color="tab:red", ls="--", lw=1, label=f"{SPREAD_LINE_M_S} m/s")
    ax.set_ylabel("max |v_i - v_j| [m/s]")
    ax.set_ylim(bottom=0)
    ax.legend(ncol=3, fontsize=7, loc="best")

    ax = axes[2]
    for k in range(n):
        ax.step(t, tr.weight[:, k], where="post", color=cmap(k % 10), lw=1.2,
                label=f"w sysid {tr.sysids[k]}")
    ax.set_ylabel("fault weight w_i")
    ax.set_ylim(-0.05, 1.1)
    ax2 = ax.twinx()
    for k in range(n):
        ax2.step(t, tr.r_eff[:, k], where="post", color=cmap(k % 10), lw=0.7, ls=":")
    ax2.set_ylabel("R_eff [m] (dotted)")
    ax.legend(ncol=5, fontsize=7, loc="lower left")
    ax.set_xlabel("wall time since the first row [s]")
    for a in [ax_map, *axes]:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def default_output(first_log: str | Path) -> Path:
    """``X.fleet.csv`` -> ``X.fleet.png`` (any other name: its suffix replaced by .png)."""
    p = Path(first_log)
    return p.with_suffix(".png")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gcs_tools.fleet_plot",
                                description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="exit codes: 0 written, 2 unreadable or not a fleet log")
    p.add_argument("logs", nargs="+", metavar="LOG.fleet.csv", help="the members' fleet logs")
    p.add_argument("-o", "--output", default=None,
                   help="PNG to write (default: the first log with .png)")
    p.add_argument("--r0", type=float, default=None, metavar="M",
                   help="safety distance r0 line, m (default: fleet.r0_m from the logs)")
    args = p.parse_args(argv)
    out = Path(args.output) if args.output else default_output(args.logs[0])
    try:
        path = plot_fleet(args.logs, out, r0_m=args.r0)
    except (OSError, ValueError) as err:
        print(f"fleet_plot: {err}", file=sys.stderr, flush=True)
        return 2
    print(path, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
