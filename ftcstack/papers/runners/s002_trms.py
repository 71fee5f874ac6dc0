"""Scenario s002_trms_asmc (the adaptive robust FTC thesis' ARFTC): TRMS set-point tracking on both axes, the
main rotor loses 60 % (K = 0.4) at t_f and the tail rotor is locked at its trim input for 5 s;
the adaptive second-order sliding-mode FTC (ftcstack.papers.stacks.trms_smc, ``ftc=True``) beside the
same controller with its FTC part off (``ftc=False``). Wiring only: plant (vehicles.trms) and
stack stepped lockstep, the command computed from sample k applies during k..k+1; the faults
are scheduled on the plant, the stack has to find them itself.

Metrics (the thesis') of e = y - yr on truth, per axis and controller: max overshoot
of the set-point step (% of the step), peak |e| after the failure, convergence time (elevation:
after t_f; azimuth: after the tail's release, the last time |e| > conv_band_rad), steady-state
error (mean |e| over the last sse_window_s), control energy CE = integral v^2 dt and total
variation TV = sum |v_k+1 - v_k| of each command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.papers.stacks.trms_smc import TrmsArftc
from ftcstack.topics import PlantCommand
from vehicles.trms import TrmsPlant

NAME = "s002_trms_asmc"


def simulate(ftc: bool, seed: int = 0, table: PlantTable | None = None,
             t_end_s: float | None = None,
             faults: bool = True, exact: bool = False) -> dict[str, np.ndarray]:
    """One lockstep run; returns the log arrays (t, truth angles, references, commands,
    applied inputs, estimates)."""
    tab = table or load_plant_table("trms")
    plant = TrmsPlant(tab, seed=seed, exact=exact)
    stack = TrmsArftc.from_table(tab, ftc=ftc)
    dt_us = int(round(1e6 / stack.tick_hz))
    t_end = float(t_end_s if t_end_s is not None else tab["t_end_s"])
    n = int(round(t_end * stack.tick_hz))
    t_f, t_lock = float(tab["t_fault_s"]), float(tab["lock_len_s"])
    k_f, k_rel = int(round(t_f * stack.tick_hz)), int(round((t_f + t_lock) * stack.tick_hz))
    k_ref = int(round(float(tab["ref_step_s"]) * stack.tick_hz))
    keys = ("t", "psi", "phi", "psi_ref", "phi_ref", "v1", "v2", "u1", "u2", "K_hat_main",
            "K_hat_tail", "uF_hat_main", "uF_hat_tail", "locked_main", "locked_tail", "tau1",
            "tau2")
    log = {k: np.zeros(n) for k in keys}
    cmd = PlantCommand(0, np.zeros(2))
    sample = plant.step(cmd, 0)
    for k in range(n):
        now = k * dt_us
        if k == k_ref:
            stack.set_reference(float(tab["ref_psi_rad"]), float(tab["ref_phi_rad"]))
        if faults and k == k_f:
            plant.set_actuator_fault(0, "effectiveness", float(tab["K_main"]))
            plant.set_actuator_fault(1, "lock", float("nan"))      # at its current (trim) input
        if faults and k == k_rel:
            plant.clear_faults(1)
        cmd = stack.step(now, sample)
        st = stack.status()
        tr = plant.truth()
        log["t"][k] = now * 1e-6
        log["psi"][k], log["phi"][k] = tr["psi_rad"], tr["phi_rad"]
        log["tau1"][k], log["tau2"][k] = tr["tau1"], tr["tau2"]
        log["psi_ref"][k], log["phi_ref"][k] = st["psi_ref_rad"], st["phi_ref_rad"]
        log["v1"][k], log["v2"][k] = cmd.u
        log["K_hat_main"][k], log["K_hat_tail"][k] = st["K_hat_main"], st["K_hat_tail"]
        log["uF_hat_main"][k], log["uF_hat_tail"][k] = st["uF_hat_main_V"], st["uF_hat_tail_V"]
        log["locked_main"][k], log["locked_tail"][k] = st["locked_main"], st["locked_tail"]
        sample = plant.step(cmd, now + dt_us)          # cmd applies during k..k+1
        tr = plant.truth()
        log["u1"][k], log["u2"][k] = tr["u1_V"], tr["u2_V"]
    return log


def metrics(log: dict[str, np.ndarray], table: PlantTable | None = None) -> dict[str, float]:
    """The §002 metrics of one run (see the module docstring)."""
    tab = table or load_plant_table("trms")
    t = log["t"]
    dt = float(t[1] - t[0])
    t_f, t_rel = float(tab["t_fault_s"]), float(tab["t_fault_s"]) + float(tab["lock_len_s"])
    band, win = float(tab["conv_band_rad"]), float(tab["sse_window_s"])
    out: dict[str, float] = {}
    for ax, ref_key, step in (("psi", "ref_psi_rad", "psi_ref"), ("phi", "ref_phi_rad", "phi_ref")):
        e = log[ax] - log[step]
        amp = float(tab[ref_key])
        pre = t < t_f
        out[f"{ax}_overshoot_pct"] = float(max(0.0, (np.max(log[ax][pre]) - amp) / amp * 100.0))
        post = t >= t_f
        out[f"{ax}_peak_err_after_fault_rad"] = float(np.max(np.abs(e[post])))
        lock = (t >= t_f) & (t < t_rel)
        out[f"{ax}_peak_err_during_lock_rad"] = float(np.max(np.abs(e[lock])))
        t0 = t_f if ax == "psi" else t_rel
        after = t >= t0
        bad = np.nonzero(after & (np.abs(e) > band))[0]
        out[f"{ax}_conv_time_s"] = float(t[bad[-1]] + dt - t0) if bad.size else 0.0
        out[f"{ax}_sse_rad"] = float(np.mean(np.abs(e[t >= t[-1] - win])))
        out[f"{ax}_rms_err_after_fault_rad"] = float(np.sqrt(np.mean(e[post] ** 2)))
    for j in (1, 2):
        v = log[f"v{j}"]
        out[f"CE_u{j}_V2s"] = float(np.sum(v * v) * dt)
        out[f"TV_u{j}_V"] = float(np.sum(np.abs(np.diff(v))))
    out["TV_total_V"] = out["TV_u1_V"] + out["TV_u2_V"]
    out["CE_total_V2s"] = out["CE_u1_V2s"] + out["CE_u2_V2s"]
    return out


def _plot(logs: dict[str, dict], table: PlantTable, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t_f = float(table["t_fault_s"])
    t_rel = t_f + float(table["lock_len_s"])
    fig, axs = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
    style = {"ARFTC (ftc on)": "tab:red", "baseline (ftc off)": "tab:blue"}
    for name, lg in logs.items():
        c = style[name]
        axs[0].plot(lg["t"], lg["psi"], color=c, label=name)
        axs[1].plot(lg["t"], lg["phi"], color=c, label=name)
        axs[2].plot(lg["t"], lg["v1"], color=c, label=f"v1 {name}")
        axs[3].plot(lg["t"], lg["v2"], color=c, label=f"v2 {name}")
        axs[3].plot(lg["t"], lg["u2"], color=c, ls=":", lw=1, label=f"u2 applied {name}")
    lg = next(iter(logs.values()))
    axs[0].plot(lg["t"], lg["psi_ref"], "k--", lw=1, label="reference")
    axs[1].plot(lg["t"], lg["phi_ref"], "k--", lw=1, label="reference")
    axs[0].set_ylabel("elevation psi (rad)")
    axs[1].set_ylabel("azimuth phi (rad)")
    axs[2].set_ylabel("main input v1 (V)")
    axs[3].set_ylabel("tail input (V)")
    axs[3].set_xlabel("t (s)")
    for a in axs:
        a.axvspan(t_f, t_rel, color="orange", alpha=0.2)
        a.axvline(t_f, color="gray", lw=0.8)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    axs[0].set_title("TRMS, main rotor K = 0.4 from t_f (grey line), tail locked at trim "
                     "(shaded 5 s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(seed: int = 0, out: Path | str = Path(".")) -> dict:
    """Both controllers on the same seeded, perturbed plant; metrics.json and the PNG."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tab = load_plant_table("trms")
    logs = {"ARFTC (ftc on)": simulate(True, seed, tab),
            "baseline (ftc off)": simulate(False, seed, tab)}
    m_ftc = metrics(logs["ARFTC (ftc on)"], tab)
    m_base = metrics(logs["baseline (ftc off)"], tab)
    a = logs["ARFTC (ftc on)"]
    t = a["t"]
    t_f = float(tab["t_fault_s"])
    t_rel = t_f + float(tab["lock_len_s"])
    lock = (t >= t_f) & (t < t_rel)
    last = t >= t[-1] - float(tab["sse_window_s"])
    # at a steady command only K v + u_F is identifiable: the effectiveness at the operating
    # point (what the compensation needs) is (K_hat v + u_F_hat) / v
    k_eff = float(np.mean((a["K_hat_main"][last] * a["v1"][last] + a["uF_hat_main"][last])
                          / a["v1"][last]))
    locked_t = t[lock & (a["locked_tail"] > 0.5)]
    after = (t >= t_rel) & (a["locked_tail"] < 0.5)
    metrics_all = {
        "seed": seed, "arftc": m_ftc, "baseline": m_base,
        "arftc_K_hat_main_end": float(a["K_hat_main"][-1]),
        "arftc_uF_hat_main_end_V": float(a["uF_hat_main"][-1]),
        "arftc_K_eff_main_end": k_eff,
        "arftc_main_ever_locked": bool(np.any(a["locked_main"] > 0.5)),
        "arftc_tail_lock_identified_after_s": float(locked_t[0] - t_f) if locked_t.size else -1.0,
        "arftc_tail_release_identified_after_s":
            float(t[after][0] - t_rel) if np.any(after) else -1.0}
    checks = {
        "ARFTC tracks elevation during the lock (|e_psi| < 0.05 rad)":
            m_ftc["psi_peak_err_during_lock_rad"] < 0.05,
        "ARFTC elevation error during the lock below the baseline's":
            m_ftc["psi_peak_err_during_lock_rad"] < m_base["psi_peak_err_during_lock_rad"],
        "ARFTC azimuth error bounded while the tail is locked (|e_phi| < 0.3 rad)":
            m_ftc["phi_peak_err_during_lock_rad"] < 0.3,
        "ARFTC azimuth converges after the release (within 15 s, then |e| < 0.02 rad)":
            m_ftc["phi_conv_time_s"] < 15.0 and m_ftc["phi_sse_rad"] < 0.02,
        "ARFTC elevation steady-state error < 0.01 rad": m_ftc["psi_sse_rad"] < 0.01,
        "less total variation of the inputs than the baseline":
            m_ftc["TV_total_V"] < m_base["TV_total_V"],
        "main rotor effectiveness identified (K_eff within 0.1 of 0.4)":
            abs(k_eff - float(tab["K_main"])) < 0.1,
        "tail lock identified during the lock, release after it, main rotor never 'locked'":
            bool(locked_t.size) and bool(np.any(after))
            and not metrics_all["arftc_main_ever_locked"],
    }
    png = out / f"{NAME}.png"
    _plot(logs, tab, png)
    (out / "metrics.json").write_text(json.dumps({"metrics": metrics_all, "checks": checks},
                                                 indent=2, default=float))
    return {"metrics": metrics_all, "checks": checks, "png": str(png)}
