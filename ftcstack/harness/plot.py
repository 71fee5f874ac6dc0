"""``ftcstack plot LOG``: a PNG of position, attitude, rates and actuator commands over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftcstack.log_fields import FAULT_REPORT_SENSORS as SENSOR_NAMES



def _save(fig, out: Path, dpi: int) -> Path:  # noqa: ANN001 - a matplotlib Figure
    """Lay out, write ``out`` (its folder made), close the figure; returns ``out``."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out

def plot_log(log_path: str | Path, png_path: str | Path | None = None) -> Path:
    """Write a PNG next to the log (or at ``png_path``); returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ftcstack.harness.flightlog import read_log

    cols, meta = read_log(log_path)
    out = Path(png_path) if png_path else Path(log_path).with_suffix(".png")
    t = cols["t_s"]
    fig, axes = plt.subplots(5, 1, figsize=(11, 15), sharex=True)
    fig.suptitle(f"ftcstack flight: {meta.get('airframe', '?')}, seed {meta.get('seed', '?')}")

    ax = axes[0]
    for axis, color in (("n", "tab:blue"), ("e", "tab:orange"), ("d", "tab:green")):
        ax.plot(t, cols[f"truth.pos_{axis}_m"], color=color, label=f"{axis.upper()} truth")
        ax.plot(t, cols[f"est.pos_{axis}_m"], color=color, ls="--", label=f"{axis.upper()} estimate")
        ax.plot(t, cols[f"sp.pos_{axis}_m"], color=color, ls=":", lw=1, label=f"{axis.upper()} setpoint")
    ax.set_ylabel("position NED [m]")
    ax.legend(ncol=3, fontsize=7, loc="best")

    ax = axes[1]
    for name, color in (("roll", "tab:blue"), ("pitch", "tab:orange"), ("yaw", "tab:green")):
        ax.plot(t, np.degrees(cols[f"truth.{name}_rad"]), color=color, label=f"{name} truth")
        ax.plot(t, np.degrees(cols[f"est.{name}_rad"]), color=color, ls="--", label=f"{name} est.")
        ax.plot(t, np.degrees(cols[f"sp.att_{name}_rad"]), color=color, ls=":", lw=1, label=f"{name} sp")
    ax.set_ylabel("attitude [deg]")
    ax.legend(ncol=3, fontsize=7, loc="best")

    ax = axes[2]
    for name, color in (("x", "tab:blue"), ("y", "tab:orange"), ("z", "tab:green")):
        ax.plot(t, np.degrees(cols[f"truth.rate_{name}_rad_s"]), color=color, label=f"{name} truth")
        ax.plot(t, np.degrees(cols[f"sp.rate_{name}_rad_s"]), color=color, ls=":", lw=1, label=f"{name} sp")
    ax.set_ylabel("body rate FRD [deg/s]")
    ax.legend(ncol=3, fontsize=7, loc="best")

    ax = axes[3]
    duty = sorted(k for k in cols if k.startswith("act.duty"))
    for k in duty:
        ax.plot(t, cols[k], lw=0.8, label=k.split(".")[1])
    ax.set_ylabel("ESC duty [-]")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(ncol=4, fontsize=7, loc="best")

    ax = axes[4]
    ax.plot(t, cols["truth.battery_v"], label="battery V (truth)")
    ax.plot(t, cols["sensor.battery_v"], ls="--", label="battery V (measured)")
    ax.set_ylabel("battery [V]")
    ax2 = ax.twinx()
    ax2.plot(t, cols["truth.battery_a"], color="tab:red", lw=0.8, label="current A")
    ax2.set_ylabel("current [A]")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_xlabel("time [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
    return _save(fig, out, dpi=90)


def plot_scenario(result, png_path: str | Path) -> Path:  # noqa: ANN001 - scenario.ScenarioResult
    """``ftcstack scenario``'s PNG: altitude / position deviation from the setpoint, attitude,
    per-motor true vs estimated effectiveness, and which unit the FDD isolated when; fault
    starts are red dashed lines, first isolations green dotted ones."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = result.log.as_dict()
    tr = result.trace
    t = cols["t_s"]
    out = Path(png_path)
    fig, axes = plt.subplots(4, 1, figsize=(11, 13), sharex=True)
    fig.suptitle(f"scenario {result.name}: {result.airframe}, seed {result.seed}, "
                 f"{'PASS' if result.passed else 'FAIL'}")

    ax = axes[0]
    ax.plot(t, -(cols["truth.pos_d_m"] - cols["sp.pos_d_m"]), label="altitude - setpoint")
    ax.plot(t, np.hypot(cols["truth.pos_n_m"] - cols["sp.pos_n_m"],
                        cols["truth.pos_e_m"] - cols["sp.pos_e_m"]), label="horizontal distance to setpoint")
    ax.set_ylabel("deviation [m]")
    ax.legend(fontsize=7, loc="best")

    ax = axes[1]
    for name, color in (("roll", "tab:blue"), ("pitch", "tab:orange")):
        ax.plot(t, np.degrees(cols[f"truth.{name}_rad"]), color=color, label=f"{name} truth")
        ax.plot(t, np.degrees(cols[f"sp.att_{name}_rad"]), color=color, ls=":", lw=1, label=f"{name} sp")
    ax.set_ylabel("attitude [deg]")
    ax2 = ax.twinx()
    ax2.plot(t, np.degrees(cols["truth.yaw_rad"]), color="tab:green", lw=0.8, label="yaw truth")
    ax2.set_ylabel("yaw [deg]")
    ax.legend(fontsize=7, loc="upper left")
    ax2.legend(fontsize=7, loc="upper right")

    ax = axes[2]
    n = tr.eff.shape[1]
    cmap = plt.get_cmap("tab10")
    for i in range(n):
        ax.plot(tr.t_s, tr.true_eff[:, i], color=cmap(i % 10), lw=1.5, label=f"m{i + 1} true")
        ax.plot(tr.t_s, tr.eff[:, i], color=cmap(i % 10), lw=0.8, ls="--", label=f"m{i + 1} est.")
    ax.set_ylabel("effectiveness [-]")
    ax.set_ylim(-0.05, 1.15)
    ax.legend(ncol=8, fontsize=6, loc="lower left")

    ax = axes[3]
    units = [f"motor{i + 1}" for i in range(n)] + list(SENSOR_NAMES) + ["detected"]
    masks = [tr.iso_act[:, i] for i in range(n)] + [tr.iso_sen[:, j] for j in range(len(SENSOR_NAMES))] \
        + [tr.detected]
    for k, m in enumerate(masks):
        ax.fill_between(tr.t_s, k - 0.4, k + 0.4, where=m, color="tab:red" if k < len(masks) - 1
                        else "tab:purple", step="post", lw=0)
    ax.set_yticks(range(len(units)))
    ax.set_yticklabels(units, fontsize=7)
    ax.set_ylim(-0.6, len(units) - 0.4)
    ax.set_ylabel("isolated")
    ax.set_xlabel("time [s]")

    for f in result.metrics.get("faults", []):
        for a in axes:
            a.axvline(f["start_s"], color="tab:red", ls="--", lw=1)
            if f.get("isolation_delay_s") is not None:
                a.axvline(f["start_s"] + f["isolation_delay_s"], color="tab:green", ls=":", lw=1.2)
    for a in axes:
        a.grid(True, alpha=0.3)
    return _save(fig, out, dpi=80)


def _battery_soc_panel(ax, t: np.ndarray, cols: dict) -> None:  # noqa: ANN001 - ax: a matplotlib Axes
    """SoC: truth, EKF with its 2-sigma band, coulomb counting, predicted end-of-discharge SoC."""
    soc, sd = cols["bat.soc"], cols["bat.soc_std"]
    ax.plot(t, cols["truth.battery_soc"], color="k", lw=1.5, label="SoC truth")
    ax.plot(t, soc, color="tab:blue", lw=1.0, label="SoC EKF")
    ax.fill_between(t, soc - 2 * sd, soc + 2 * sd, color="tab:blue", alpha=0.2, lw=0, label="EKF 2-sigma")
    ax.plot(t, cols["bat.soc_cc"], color="tab:orange", ls="--", lw=1.0, label="SoC coulomb counting")
    if "bat.eod_soc" in cols:
        ax.plot(t, cols["bat.eod_soc"], color="tab:red", ls=":", lw=1.0, label="predicted end-of-discharge SoC")
    ax.set_ylabel("state of charge [-]")
    ax.legend(fontsize=7, loc="best")


def _battery_voltage_panel(ax, t: np.ndarray, cols: dict, m: dict) -> None:  # noqa: ANN001 - ax: a matplotlib Axes
    """Pack voltage measured and true (loaded), true OCV, the cut-off; true current."""
    ax.plot(t, cols["sensor.battery_v"], color="tab:blue", lw=0.6, alpha=0.7, label="V measured")
    ax.plot(t, cols["truth.battery_v"], color="k", lw=0.8, label="V truth (terminal, loaded)")
    if "truth.battery_ocv" in cols:
        ax.plot(t, cols["truth.battery_ocv"], color="tab:green", lw=1.0, ls="--", label="OCV truth")
    v_cut = m.get("v_cut_v")
    if isinstance(v_cut, (int, float)):
        ax.axhline(v_cut, color="tab:red", ls=":", lw=1.0, label="cut-off")
    ax.set_ylabel("pack voltage [V]")
    ax2 = ax.twinx()
    ax2.plot(t, cols["truth.battery_a"], color="tab:purple", lw=0.5, alpha=0.6, label="current truth")
    ax2.set_ylabel("current [A]")
    ax.legend(fontsize=7, loc="lower left")


def _battery_time_panel(ax, t: np.ndarray, cols: dict, t_to: float, t_cut: float) -> None:  # noqa: ANN001 - ax: a matplotlib Axes
    """Predicted flight endurance and remaining time against the true ones."""
    ax.plot(t, cols["bat.fe_s"], color="tab:blue", label="predicted flight endurance FE")
    ax.plot(t, cols["bat.rmt_s"], color="tab:orange", label="predicted remaining time RMT")
    if t_to == t_to and t_cut == t_cut:
        ax.axhline(t_cut - t_to, color="k", ls="--", lw=1.0, label=f"true endurance {t_cut - t_to:.0f} s")
        sel = (t >= t_to) & (t <= t_cut)
        ax.plot(t[sel], t_cut - t[sel], color="k", ls=":", lw=1.0, label="true remaining time")
    ax.set_ylabel("time [s]")
    fe = cols["bat.fe_s"]
    finite = fe[np.isfinite(fe)]
    if finite.size:
        ax.set_ylim(0.0, 1.3 * float(np.percentile(finite, 95)))
    ax.legend(fontsize=7, loc="best")


def _battery_health_panel(ax, t: np.ndarray, cols: dict) -> None:  # noqa: ANN001 - ax: a matplotlib Axes
    """SoH estimate and truth; R_int estimate."""
    ax.plot(t, cols["bat.soh"], color="tab:blue", label="SoH estimate")
    if "truth.battery_soh" in cols:
        ax.plot(t, cols["truth.battery_soh"], color="k", ls="--", label="SoH truth")
    ax.set_ylabel("state of health [-]")
    ax2 = ax.twinx()
    ax2.plot(t, 1000.0 * cols["bat.r_int"], color="tab:green", lw=0.8, label="R_int estimate")
    ax2.set_ylabel("R_int [mOhm]")
    ax.legend(fontsize=7, loc="upper left")
    ax2.legend(fontsize=7, loc="upper right")
    ax.set_xlabel("time [s]")


def plot_battery(log, png_path: str | Path, metrics: dict | None = None, title: str = "") -> Path:
    """Battery figure of a flight (``log``: a log path or its columns dict): true vs EKF (2-sigma
    band) vs coulomb-counted SoC; measured vs true terminal voltage with the true OCV and the
    cut-off; predicted flight endurance and remaining time against the true ones; SoH and R_int.
    ``metrics``: :func:`ftcstack.harness.scenario.battery_metrics` of the flight (true cut-off, takeoff,
    failsafe; without it the true-endurance lines are left out)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if isinstance(log, (str, Path)):
        from ftcstack.harness.flightlog import read_log
        cols, _ = read_log(log)
    else:
        cols = log
    m = metrics or {}

    def num(key: str) -> float:
        v = m.get(key)
        return float(v) if isinstance(v, (int, float)) and v is not None else float("nan")

    t = cols["t_s"]
    t_to, t_cut, t_fs = num("takeoff_s"), num("cutoff_s"), num("failsafe_s")
    out = Path(png_path)
    fig, axes = plt.subplots(4, 1, figsize=(11, 13), sharex=True)
    fig.suptitle(title or "battery")

    _battery_soc_panel(axes[0], t, cols)
    _battery_voltage_panel(axes[1], t, cols, m)
    _battery_time_panel(axes[2], t, cols, t_to, t_cut)
    _battery_health_panel(axes[3], t, cols)

    for a in axes:
        for tv, color, lab in ((t_to, "tab:gray", "takeoff"), (t_cut, "tab:red", "true cut-off"),
                               (t_fs, "tab:purple", "battery failsafe")):
            if tv == tv:
                a.axvline(tv, color=color, ls="--", lw=0.8)
        a.grid(True, alpha=0.3)
    return _save(fig, out, dpi=80)
