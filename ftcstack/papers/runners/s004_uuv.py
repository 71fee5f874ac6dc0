"""§004 reproduction (Nabil et al. 2013): NPS UUV steering, stern-rudder loss gamma = 0.75 at
sample k = 50, heading 20 deg through a yaw-rate profile; KF-bank FDD and eigenstructure
reconfiguration (ftcstack.papers.stacks.uuv_ftc) on the plant of vehicles/uuv.py, lockstep at 10 Hz.

Three runs with the same seed (the same noise): fault-free, faulty without reconfiguration
(the same stack class with ``ftc=False``) and faulty with reconfiguration. The command computed
from sample k is held by the plant over [k, k+1] (one-sample transport delay = the discrete model
x(k+1) = A x(k) + B u(k)); the fault is set on the plant after the stack's tick at k = 50, so
u(50) is the first input it affects and y(51) the first sample that shows it.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.papers.stacks.uuv_ftc import COMPONENTS, FILTER_NAMES, UUVSteeringFTC, zoh
from ftcstack.topics import PlantCommand
from vehicles.uuv import UUVSteeringPlant

NAME = "s004_uuv_kf_bank"


def simulate(table: PlantTable, seed: int, fault: bool, ftc: bool, n: int | None = None,
             exact: bool = False, **opts) -> dict:
    """One lockstep run; returns the logs (arrays over samples) and the plant and stack."""
    n = int(table["n_samples"]) if n is None else int(n)
    plant = UUVSteeringPlant(table, seed=seed, exact=exact)
    plant.x = np.array(table["x0"], dtype=float)
    stack = UUVSteeringFTC.from_table(table, ftc=ftc, **opts)
    period_us = int(round(1e6 / stack.tick_hz))
    k_fault = int(table["fault_sample"])
    j_fault = int(table["fault_actuator"]) - 1
    eff = 1.0 - float(table["fault_gamma"])
    cmd = PlantCommand(0, np.zeros(2))
    log = {k: [] for k in ("psi", "r", "v", "y", "u", "delta", "residual", "gamma", "r_ref",
                           "mode")}
    for k in range(n):
        now = k * period_us
        sample = plant.step(cmd, now)
        if k == 0:
            stack.set_reference(psi_ref_rad=math.radians(float(table["psi_ref_deg"])))
        cmd = stack.step(now, sample)
        if fault and k == k_fault:
            plant.set_actuator_fault(j_fault, "effectiveness", eff)
        tr = plant.truth()
        st = stack.status()
        log["psi"].append(tr["psi_rad"])
        log["r"].append(tr["r_rad_s"])
        log["v"].append(tr["v_m_s"])
        log["y"].append(sample.y)
        log["u"].append(cmd.u)
        log["delta"].append(sample.u_measured)
        log["residual"].append(stack.residual.copy())
        log["gamma"].append([st["gamma_hat_a1"], st["gamma_hat_a2"], st["gamma_hat_s1"],
                             st["gamma_hat_s2"]])
        log["r_ref"].append(st["r_ref_rad_s"])
        log["mode"].append(st["mode"])
    out = {k: np.array(v) for k, v in log.items()}
    out["t_s"] = np.arange(n) / stack.tick_hz
    out["plant"], out["stack"] = plant, stack
    return out


def first_over(res: np.ndarray, thr: float, start: int = 0) -> list[int | None]:
    """Per filter, the first sample >= start whose residual exceeds thr (None = never)."""
    out: list[int | None] = []
    for i in range(res.shape[1]):
        hit = np.flatnonzero(res[start:, i] > thr)
        out.append(int(hit[0]) + start if hit.size else None)
    return out


def _plot(path: Path, free: dict, unrec: dict, rec: dict, thr: float, k_fault: int,
          gamma_true: float) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = rec["t_s"]
    ts = t[1] - t[0]
    fig, ax = plt.subplots(5, 1, figsize=(11, 16), sharex=True)
    fig.suptitle("§004 NPS UUV steering: stern rudder gamma = 0.75 at k = 50 (Nabil et al. 2013)")
    runs = (("fault-free", free, "tab:green"), ("faulty, not reconfigured", unrec, "tab:red"),
            ("faulty, reconfigured", rec, "tab:blue"))
    for name, r, c in runs:
        ax[0].plot(t, np.degrees(r["psi"]), color=c, label=name)
        ax[1].plot(t, np.degrees(r["r"]), color=c, label=name)
    ax[0].axhline(20.0, color="k", ls=":", lw=1, label="20 deg reference")
    ax[0].set_ylabel("heading psi [deg]")
    ax[1].plot(t, np.degrees(free["r_ref"]), color="k", ls=":", lw=1, label="yaw-rate reference")
    ax[1].set_ylabel("yaw rate r [deg/s]")
    for name, r, c in runs:
        ax[2].plot(t, np.degrees(r["u"][:, 1]), color=c, label=f"stern, {name}")
        ax[2].plot(t, np.degrees(r["u"][:, 0]), color=c, ls="--", lw=1, label=f"bow, {name}")
    ax[2].set_ylabel("rudder commands [deg]")
    for i, name in enumerate(FILTER_NAMES):
        ax[3].semilogy(t, np.maximum(rec["residual"][:, i], 1e-3), label=name)
    ax[3].axhline(thr, color="k", ls="--", lw=1, label=f"threshold {thr:.1f}")
    ax[3].set_ylabel("residual (windowed NIS)")
    ax[4].plot(t, rec["gamma"][:, 1], color="tab:blue", label="gamma_a2 estimate (stern)")
    ax[4].plot(t, rec["gamma"][:, 0], color="tab:orange", label="gamma_a1 estimate (bow)")
    ax[4].plot(t, np.where(np.arange(t.size) > k_fault, gamma_true, 0.0), "k:", label="true gamma_a2")
    ax[4].set_ylabel("effectiveness loss")
    ax[4].set_xlabel("time [s] (sample k = t / 0.1 s)")
    for a in ax:
        a.axvline(k_fault * ts, color="grey", lw=0.8)
        if rec["stack"].reconfigured_k is not None:
            a.axvline(rec["stack"].reconfigured_k * ts, color="tab:blue", lw=0.8, ls="--")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best", ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _eigen_metrics(tab: PlantTable, st: UUVSteeringFTC, rec: dict, a_d: np.ndarray,
                   b_d: np.ndarray) -> dict:
    """Gains and closed-loop eigenvalues: nominal, the reconfigured design, the true faulty
    plant with and without reconfiguration, the paper's printed gains."""
    eigs = np.sort(np.array(tab["eig_desired"], dtype=float))
    g_hat = st.gamma_used.copy()
    b_f_hat = st.b * (1.0 - g_hat)
    eig_design = np.sort(np.linalg.eigvals(st.a + b_f_hat @ st.k).real)
    a_true, b_true_f = rec["plant"].discrete_model()
    eig_true = np.sort(np.linalg.eigvals(a_true + b_true_f @ st.k).real)
    eig_nominal = np.sort(np.linalg.eigvals(st.a + st.b @ st.k_nom).real)
    eig_unrec_true = np.sort(np.linalg.eigvals(a_true + b_true_f @ st.k_nom).real)
    eig_paper = np.sort_complex(np.linalg.eigvals(a_d + b_d @ np.array(tab["k_paper_printed"])))
    return {
        "reconfigured_k": st.reconfigured_k, "n_redesigns": st.n_redesigns,
        "gamma_used": float(g_hat[1]),
        "K_nominal": st.k_nom.round(6).tolist(), "Kfwd_nominal": st.kfwd_nom.round(6).tolist(),
        "K_reconfigured": st.k.round(6).tolist(), "Kfwd_reconfigured": st.kfwd.round(6).tolist(),
        "eig_nominal": eig_nominal.tolist(),
        "eig_design_reconfigured": eig_design.tolist(),
        "eig_design_max_err": float(np.abs(eig_design - eigs).max()),
        "eig_true_plant_reconfigured": eig_true.tolist(),
        "eig_true_max_err": float(np.abs(eig_true - eigs).max()),
        "eig_true_plant_not_reconfigured": eig_unrec_true.tolist(),
        "eig_paper_printed_K": [[float(z.real), float(z.imag)] for z in eig_paper],
        "feedforward_match_err": float(np.abs(b_f_hat @ st.kfwd - st.b @ st.kfwd_nom).max()),
    }


def _fdd_metrics(tab: PlantTable, st: UUVSteeringFTC, free: dict, rec: dict) -> dict:
    """Residuals against the threshold, detection / isolation, the effectiveness estimate."""
    k_fault = int(tab["fault_sample"])
    gamma_true = float(tab["fault_gamma"])
    thr = st.threshold
    names = list(FILTER_NAMES)
    g2 = rec["gamma"][:, 1]
    k_est = k_fault + 50
    return {
        "first_over_threshold_k": dict(zip(names, first_over(rec["residual"], thr))),
        "first_over_after_fault_k": dict(zip(names, first_over(rec["residual"], thr,
                                                               start=k_fault + 1))),
        "detected_k": st.detected_k,
        "isolated": None if st.isolated is None else COMPONENTS[st.isolated],
        "isolated_k": st.isolated_k,
        "prefault_max_residual": float(rec["residual"][:k_fault + 1].max()),
        "faultfree_run_max_residual": float(free["residual"].max()),
        "gamma_hat_a2_final": float(g2[-1]), f"gamma_hat_a2_k{k_est}": float(g2[k_est]),
        "gamma_a2_max_err_from_k%d" % k_est: float(np.abs(g2[k_est:] - gamma_true).max()),
        "gamma_hat_a1_max": float(rec["gamma"][:, 0].max()),
    }


def _checks(m: dict, st: UUVSteeringFTC) -> dict[str, bool]:
    """The paper's claims as pass/fail checks on the metrics."""
    thr, k_fault = m["threshold"], m["fault_sample"]
    first, first_after = m["first_over_threshold_k"], m["first_over_after_fault_k"]

    def det5(name: str) -> bool:
        return first_after[name] is not None and first_after[name] - k_fault <= 5

    return {
        "zoh_reproduces_printed_A_B": m["zoh_max_err_A"] < 1e-4 and m["zoh_max_err_B"] < 1e-5,
        "no_detection_before_fault": m["prefault_max_residual"] <= thr,
        "act_group_detects_within_5": det5("act_group"),
        "act2_detects_within_5": det5("act2"),
        "act1_and_sensor_filters_below_threshold": all(
            first[n] is None for n in ("act1", "sen_group", "sen1", "sen2")),
        "isolated_stern_rudder": st.isolated == 1,
        "estimate_within_0.02_from_k+50": m["gamma_a2_max_err_from_k%d" % (k_fault + 50)] < 0.02,
        "eig_design_within_1e-6": m["eig_design_max_err"] < 1e-6,
        "eig_true_within_1e-2": m["eig_true_max_err"] < 1e-2,
        "feedforward_same_steady_state": m["feedforward_match_err"] < 1e-9,
        "heading_reconfigured_within_5pct": m["heading_dev_reconfigured_frac"] < 0.05,
        "heading_not_reconfigured_outside_5pct": m["heading_dev_not_reconfigured_frac"] > 0.05,
        "fault_free_run_no_detection": m["faultfree_run_max_residual"] <= thr,
    }


def run(seed: int = 0, out: str | Path = Path("runs/scenario") / f"{NAME}_s0",
        table: PlantTable | str = "uuv_npsteering") -> dict:
    """The scenario: metrics.json + PNG in ``out``; returns {"metrics", "checks", "png"}."""
    t0 = time.perf_counter()
    tab = load_plant_table(table) if isinstance(table, str) else table
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    psi_ref = math.radians(float(tab["psi_ref_deg"]))
    free = simulate(tab, seed, fault=False, ftc=True)
    unrec = simulate(tab, seed, fault=True, ftc=False)
    rec = simulate(tab, seed, fault=True, ftc=True)
    st: UUVSteeringFTC = rec["stack"]
    # the model: ZOH of the continuous matrices vs the paper's printed discrete ones
    a_d, b_d = zoh(np.array(tab["a_c"]), np.array(tab["b_c"]), float(tab["ts_s"]))
    ts = 1.0 / st.tick_hz
    metrics = {
        "seed": seed, "n_samples": int(rec["psi"].size), "fault_sample": int(tab["fault_sample"]),
        "fault_gamma": float(tab["fault_gamma"]), "threshold": st.threshold,
        "zoh_max_err_A": float(np.abs(a_d - tab["a_d_printed"]).max()),
        "zoh_max_err_B": float(np.abs(b_d - tab["b_d_printed"]).max()),
        **_fdd_metrics(tab, st, free, rec),
        **_eigen_metrics(tab, st, rec, a_d, b_d),
        "heading_dev_reconfigured_frac": float(np.abs(rec["psi"] - free["psi"]).max() / psi_ref),
        "heading_dev_not_reconfigured_frac": float(np.abs(unrec["psi"] - free["psi"]).max()
                                                   / psi_ref),
        "final_heading_deg": {"fault_free": math.degrees(free["psi"][-1]),
                              "not_reconfigured": math.degrees(unrec["psi"][-1]),
                              "reconfigured": math.degrees(rec["psi"][-1])},
        "max_rudder_rad": float(np.abs(rec["u"]).max()),
        "max_rudder_rate_rad_s": float(np.abs(np.diff(rec["delta"], axis=0)).max() / ts),
        "runtime_s": 0.0,
    }
    checks = _checks(metrics, st)
    png = out / f"{NAME}.png"
    _plot(png, free, unrec, rec, st.threshold, metrics["fault_sample"], metrics["fault_gamma"])
    metrics["runtime_s"] = time.perf_counter() - t0
    (out / "metrics.json").write_text(json.dumps({"metrics": metrics, "checks": checks},
                                                 indent=2, default=str))
    return {"metrics": metrics, "checks": checks, "png": str(png)}


__all__ = ["run", "simulate", "first_over", "NAME"]
