"""§000 reproduction: DFTC bandwidth cutback on the RLV attitude plant (``s000_dftc_rlv``).

Wiring only: :class:`vehicles.rlv.RLVAttitudePlant` (perturbed, seeded) and
:class:`ftcstack.papers.stacks.dftc_attitude.DFTCAttitudeStack` stepped lockstep at the stack's rate (the
command computed from sample k acts during k..k+1); the failure is scheduled on the plant (the
left elevon jams at neutral at ``scn_fault_t_s``) and the stack is never told.

Cases (all from configs/plants/rlv_attitude.yaml):

* manoeuvre M (``scn_step_rad`` as a cosine guidance profile over ``scn_step_dur_s``, rate
  feed-forward), healthy and failed, baseline (``ftc=False``) and DFTC;
* the abort case: an instantaneous step ``scn_big_step_rad``, healthy (achievable: no abort) and
  failed (T_min over ``tmin_abort_s``: the autocommander aborts);
* the failed M with the other two direction policies ("preferred" pitch, "min_time").

"40 % of the moment authority" is measured on the TRUE plant (its perturbed B and limits):
s*_failed(d) / s*_healthy(d), the attainable set's extent along the manoeuvre's rest-to-rest
torque direction d = J e / |J e| (an LP, :class:`ftcstack.allocation.torque_lp.AttainableTorque`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.allocation.torque_lp import AttainableTorque
from ftcstack.papers.stacks.dftc_attitude import DFTCAttitudeStack
from vehicles.rlv import RLVAttitudePlant, quat_from_euler

TABLE = "rlv_attitude"
#: log columns
COLS = ("t_s", "phi_rad", "theta_rad", "psi_rad", "phi_c_rad", "theta_c_rad", "psi_c_rad",
        "err_deg", "depth", "depth_eff", "k_eff", "t_min_s", "aborted")


def reference(t_s: float, start_s: float, step_rad: np.ndarray,
              dur_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Guidance command: gamma_c = step (1 - cos(pi x)) / 2, x = (t - start) / dur in [0, 1]
    and its rate; ``dur_s`` <= 0 = an instantaneous step at ``start_s``."""
    if dur_s <= 0.0:
        return (step_rad.copy() if t_s >= start_s else np.zeros(3)), np.zeros(3)
    x = min(max((t_s - start_s) / dur_s, 0.0), 1.0)
    rate = step_rad * (math.pi / (2.0 * dur_s)) * math.sin(math.pi * x) if 0.0 < x < 1.0 \
        else np.zeros(3)
    return step_rad * (1.0 - math.cos(math.pi * x)) / 2.0, rate


def attitude_error_deg(gamma: np.ndarray, gamma_c: np.ndarray) -> float:
    """Rotation angle (deg) between the true and the commanded attitude."""
    q, qc = quat_from_euler(gamma), quat_from_euler(gamma_c)
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(q @ qc)))))


def authority_ratio(plant: RLVAttitudePlant, direction: np.ndarray) -> dict[str, float]:
    """s*(d) of the plant's true attainable set, healthy and with its present faults (a locked
    effector pinned at its jam position, an 'off' one at 0, effectiveness scaling B)."""
    scale = float(np.max(np.abs(plant.B)))
    lp = AttainableTorque(plant.n_u, (0, 1, 2), s_max_nm=1e3)
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    s_h = lp.max_torque_nm(plant.B / scale, plant.u_min, plant.u_max, d) * scale
    lo, hi = plant.u_min.copy(), plant.u_max.copy()
    lo[plant.locked] = plant.lock_pos[plant.locked] - 1e-9
    hi[plant.locked] = plant.lock_pos[plant.locked] + 1e-9
    s_f = lp.max_torque_nm(plant.effective_b() / scale, lo, hi, d) * scale
    return {"s_healthy_nm": s_h, "s_failed_nm": s_f, "ratio": s_f / s_h if s_h > 0 else math.nan}


def simulate(table: PlantTable | None = None, *, ftc: bool = True, fail: bool = True,
             step_rad: np.ndarray | None = None, step_dur_s: float | None = None,
             duration_s: float | None = None, seed: int = 0, policy: str = "direction",
             abort: bool | None = None) -> dict:
    """One lockstep run; returns the log (dict of arrays, :data:`COLS`), the abort time (s or
    None), the authority ratio along the manoeuvre and the stack's final status."""
    t = table or load_plant_table(TABLE)
    step = np.asarray(t["scn_step_rad"] if step_rad is None else step_rad, dtype=float)
    dur_m = float(t["scn_step_dur_s"] if step_dur_s is None else step_dur_s)
    dur = float(t["scn_duration_s"] if duration_s is None else duration_s)
    plant = RLVAttitudePlant(t, seed=seed, exact=False)
    stack = DFTCAttitudeStack.from_table(t, ftc=ftc, policy=policy, abort=abort)
    dt_us = int(round(1e6 / stack.tick_hz))
    n = int(round(dur * stack.tick_hz))
    k_fault = int(round(float(t["scn_fault_t_s"]) * stack.tick_hz))
    t_start = float(t["scn_step_t_s"])
    fail_idx = int(t["scn_fail_idx"])
    j_diag = np.diag(stack.J)
    ratio = None
    log = np.zeros((n, len(COLS)))
    sample = plant.step(None, 0)
    for k in range(n):
        now_us = k * dt_us
        t_s = now_us * 1e-6
        if fail and k == k_fault:
            plant.set_actuator_fault(fail_idx, "lock", float(t["scn_fail_pos_rad"]))
        if ratio is None and (k >= k_fault or not fail):
            ratio = authority_ratio(plant, j_diag * step)
        g_c, rate_c = reference(t_s, t_start, step, dur_m)
        stack.set_reference(g_c, rate_c)
        cmd = stack.step(now_us, sample)
        sample = plant.step(cmd, now_us + dt_us)
        tr = plant.truth()
        st = stack.status()
        gamma = np.array([tr["phi_rad"], tr["theta_rad"], tr["psi_rad"]])
        g_ref = stack.gamma_c                       # after an abort: the held attitude
        log[k] = (t_s + dt_us * 1e-6, *gamma, *g_ref, attitude_error_deg(gamma, g_ref),
                  st["depth"], st["depth_eff"], st["k_eff"], st["t_min_s"], st["aborted"])
    out = {c: log[:, i] for i, c in enumerate(COLS)}
    return {"log": out, "abort_time_s": None if stack.abort_time_us is None
            else stack.abort_time_us * 1e-6, "authority": ratio, "status": stack.status(),
            "step_rad": step, "t_start_s": t_start}


def response_metrics(run: dict, settle_tol_deg: float = 1.0) -> dict[str, float]:
    """Overshoot of theta past its command (deg, the manoeuvre's main axis), peak attitude
    error after the manoeuvre start (deg), settling time (last time the error exceeds
    ``settle_tol_deg``, from the start; NaN if still above at the end), error and its
    peak-to-peak over the last 10 s (deg), peaks of a, a_eff, T_min; min K_eff."""
    lg = run["log"]
    t = lg["t_s"]
    after = t > run["t_start_s"]
    step = run["step_rad"]
    err = lg["err_deg"]
    over = np.nonzero(after & (err > settle_tol_deg))[0]
    settle = math.nan if (len(over) and over[-1] == len(t) - 1) else \
        (float(t[over[-1]] - run["t_start_s"]) if len(over) else 0.0)
    last = t > t[-1] - 10.0
    tmin = lg["t_min_s"][after]
    return {"overshoot_theta_deg": float(np.degrees(np.max(lg["theta_rad"]) - step[1])),
            "max_err_deg": float(np.max(err[after])),
            "settle_s": settle,
            "final_err_deg": float(err[-1]),
            "last10_err_max_deg": float(np.max(err[last])),
            "last10_err_p2p_deg": float(np.ptp(err[last])),
            "depth_max": float(np.max(lg["depth"])),
            "depth_eff_max": float(np.max(lg["depth_eff"])),
            "k_eff_min": float(np.min(lg["k_eff"])),
            "t_min_max_s": float(np.max(tmin[np.isfinite(tmin)])) if np.any(np.isfinite(tmin)) else math.nan,
            "aborted": bool(run["abort_time_s"] is not None),
            "abort_time_s": math.nan if run["abort_time_s"] is None else float(run["abort_time_s"])}


def _plot(runs: dict, table: PlantTable, png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 2, figsize=(13, 11), sharex="col")
    b, f = runs["failed_baseline"]["log"], runs["failed_dftc"]["log"]
    h = runs["healthy_baseline"]["log"]
    a0 = ax[0, 0]
    a0.plot(b["t_s"], np.degrees(b["theta_rad"]), "r-", lw=1, label="theta, no cutback (DFTC off)")
    a0.plot(f["t_s"], np.degrees(f["theta_rad"]), "b-", lw=1.5, label="theta, DFTC")
    a0.plot(h["t_s"], np.degrees(h["theta_rad"]), "g:", lw=1, label="theta, healthy (either)")
    a0.plot(f["t_s"], np.degrees(f["theta_c_rad"]), "k--", lw=1, label="theta command")
    a0.plot(f["t_s"], np.degrees(f["phi_rad"]), "c-", lw=1, label="phi, DFTC")
    a0.plot(f["t_s"], np.degrees(f["phi_c_rad"]), "k:", lw=1, label="phi command")
    a0.axvline(float(table["scn_fault_t_s"]), color="m", lw=0.8, ls="--", label="left elevon jams")
    a0.set_ylim(-30, 90)
    a0.set_ylabel("deg")
    a0.set_title("Manoeuvre M with the failure (40 % authority along it)")
    a0.legend(fontsize=7, loc="lower right")
    a1 = ax[0, 1]
    a1.semilogy(b["t_s"], np.maximum(b["err_deg"], 1e-3), "r-", lw=1, label="no cutback")
    a1.semilogy(f["t_s"], np.maximum(f["err_deg"], 1e-3), "b-", lw=1.5, label="DFTC")
    a1.axhline(1.0, color="k", lw=0.6, ls=":")
    a1.set_ylabel("attitude error (deg)")
    a1.set_title("Attitude error angle (true vs command)")
    a1.legend(fontsize=8)
    a2 = ax[1, 0]
    a2.plot(b["t_s"], b["depth"], "r-", lw=0.6, label="a(t), no cutback")
    a2.plot(f["t_s"], f["depth"], "b-", lw=0.8, label="a(t), DFTC")
    a2.plot(f["t_s"], f["depth_eff"], "c-", lw=1.5, label="a_eff, DFTC")
    a2.axhline(1.0, color="k", lw=0.6, ls=":")
    a2.set_ylim(0, 11)
    a2.set_ylabel("depth of saturation")
    a2.legend(fontsize=8)
    a3 = ax[1, 1]
    a3.plot(f["t_s"], f["k_eff"], "b-", lw=1.5, label="K_eff = 1/a_eff (DFTC, failed)")
    a3.plot(runs["healthy_dftc"]["log"]["t_s"], runs["healthy_dftc"]["log"]["k_eff"], "g:",
            lw=1.2, label="K_eff, healthy")
    a3.set_ylim(0, 1.1)
    a3.set_ylabel("K_eff")
    a3.legend(fontsize=8)
    thr = float(table["tmin_abort_s"])
    a4 = ax[2, 0]
    for key, col, lab in (("abort_healthy", "g", "healthy: step [30, 60] deg"),
                          ("abort_failed", "r", "failed: step [30, 60] deg"),
                          ("failed_dftc", "b", "failed: manoeuvre M")):
        lg = runs[key]["log"]
        a4.plot(lg["t_s"], np.minimum(lg["t_min_s"], 10.0), col + "-", lw=1, label=f"T_min, {lab}")
    a4.axhline(thr, color="k", ls="--", lw=0.8, label=f"abort threshold {thr:g} s")
    at = runs["abort_failed"]["abort_time_s"]
    if at is not None:
        a4.axvline(at, color="r", ls=":", lw=1.2, label=f"abort at {at:.2f} s")
    a4.set_ylim(0, 10)
    a4.set_ylabel("T_min (s)")
    a4.set_xlabel("t (s)")
    a4.legend(fontsize=7)
    a5 = ax[2, 1]
    for key, col, lab in (("abort_healthy", "g", "healthy"), ("abort_failed", "r", "failed (aborts)")):
        lg = runs[key]["log"]
        a5.plot(lg["t_s"], np.degrees(lg["theta_rad"]), col + "-", lw=1, label=f"theta, {lab}")
        a5.plot(lg["t_s"], np.degrees(lg["theta_c_rad"]), col + "--", lw=0.8, label=f"theta command, {lab}")
    if at is not None:
        a5.axvline(at, color="r", ls=":", lw=1.2)
    a5.set_ylabel("deg")
    a5.set_xlabel("t (s)")
    a5.set_title("Abort case: step [30, 60, 0] deg (DFTC on)")
    a5.legend(fontsize=7)
    for a in ax.flat:
        a.grid(alpha=0.3)
    fig.suptitle("§000 DFTC bandwidth cutback, RLV attitude (X-33 inertia), left elevon jammed")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def run(seed: int = 0, out: Path | str = Path("runs/scenario/s000_dftc_rlv")) -> dict:
    """All cases of the module docstring; writes metrics.json and s000_dftc_rlv.png."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t = load_plant_table(TABLE)
    big = np.asarray(t["scn_big_step_rad"], dtype=float)
    short = 25.0
    runs = {
        "healthy_baseline": simulate(t, ftc=False, fail=False, seed=seed),
        "healthy_dftc": simulate(t, ftc=True, fail=False, seed=seed),
        "failed_baseline": simulate(t, ftc=False, fail=True, seed=seed),
        "failed_dftc": simulate(t, ftc=True, fail=True, seed=seed),
        "failed_dftc_preferred": simulate(t, ftc=True, fail=True, seed=seed, policy="preferred"),
        "failed_dftc_min_time": simulate(t, ftc=True, fail=True, seed=seed, policy="min_time"),
        "abort_healthy": simulate(t, ftc=True, fail=False, step_rad=big, step_dur_s=0.0,
                                  duration_s=short, seed=seed),
        "abort_failed": simulate(t, ftc=True, fail=True, step_rad=big, step_dur_s=0.0,
                                 duration_s=short, seed=seed),
    }
    tol = math.degrees(float(t["scn_settle_tol_rad"]))
    metrics: dict = {k: response_metrics(r, tol) for k, r in runs.items()}
    auth = runs["failed_dftc"]["authority"]
    metrics["authority_along_manoeuvre"] = auth
    metrics["authority_along_big_step"] = runs["abort_failed"]["authority"]
    thr = float(t["tmin_abort_s"])
    fb, fd = metrics["failed_baseline"], metrics["failed_dftc"]
    ab = runs["abort_failed"]
    t_ab = ab["log"]["t_s"]
    tmin_before = ab["log"]["t_min_s"][t_ab <= ab["t_start_s"]]
    checks = {
        "authority_is_40pct": 0.35 <= auth["ratio"] <= 0.45,
        "baseline_winds_up_or_diverges": (fb["max_err_deg"] > 30.0 or not math.isfinite(fb["settle_s"])
                                          or fb["last10_err_p2p_deg"] > 5.0),
        "dftc_settles": (math.isfinite(fd["settle_s"]) and fd["settle_s"] < 15.0
                         and fd["last10_err_max_deg"] < 0.5 and fd["overshoot_theta_deg"] < 10.0),
        "dftc_no_change_when_healthy": metrics["healthy_dftc"]["k_eff_min"] == 1.0,
        "no_abort_when_achievable": not (metrics["healthy_dftc"]["aborted"]
                                         or metrics["failed_dftc"]["aborted"]
                                         or metrics["abort_healthy"]["aborted"]),
        "abort_fires_when_not_achievable": (ab["abort_time_s"] is not None
                                            and ab["abort_time_s"] > ab["t_start_s"]
                                            and bool(np.all(tmin_before <= thr))),
    }
    png = out / "s000_dftc_rlv.png"
    _plot(runs, t, png)
    result = {"metrics": metrics, "checks": checks, "png": str(png)}
    (out / "metrics.json").write_text(json.dumps({"seed": seed, **result}, indent=2, default=float))
    return result
