"""Scenarios s001_ndi_ude_gust5|15|25 (Dhadekar & Talole 2018, "Robust Fault Tolerant
Longitudinal Aircraft Control", Sec. 5):
30 s of flight-path-angle tracking, gamma_d = 30 deg; 0-10 s healthy, 10-20 s elevator at 50 %,
20-30 s elevator failed (w1 = 0); the 1-cos gust starts at 5, 15 or 25 s; the 5 sin(2t) input
disturbance throughout. Wiring only: the plant (vehicles.longitudinal, seeded, perturbed) and
the stack (ftcstack.papers.stacks.ndi_ude) stepped lockstep, the command computed from sample k applies
during k..k+1; faults and the gust are scheduled on the plant (the stack's FDD finds w1 itself).
The same scenario is flown with NDI alone (``ude=False``) for the comparison.

Metrics (truth): e = gamma - gamma_ref (gamma_ref: the stack's shaped gamma_d), max |e| outside
the ``accept_window_s`` windows after t = 0, each phase change and the gust onset; the moment
split (least-squares slope of bs ds and be de against be de_lag, the moment a healthy elevator
would give for the same command) per phase; the lumped disturbance d1_true = y''' - Lf3h -
Lg u_act of the nominal model on the true state (y''' by central differences of the true gamma,
u_act from the true surface positions) against the stack's estimate, away from the
windows and from saturation (+-0.3 s)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ftcstack.config import PlantTable, load_plant_table
from ftcstack.papers.stacks.ndi_ude import NdiUdeController, model_coefficients
from ftcstack.topics import PlantCommand
from vehicles.longitudinal import LongitudinalPlant

TABLE = "transport_longitudinal"
_KEYS = ("t", "gamma", "theta", "q", "gamma_ref", "gamma_cmd", "de_cmd", "ds_cmd", "de", "ds",
         "de_lag", "ds_lag", "w1", "w1_hat", "d1_hat", "alpha_w", "alpha_w_hat", "saturated", "u0")


def simulate(gust_t_s: float | None, *, ude: bool = True, ftc: bool = True, seed: int = 0,
             exact: bool = False, t_end_s: float | None = None,
             table: PlantTable | None = None) -> dict[str, np.ndarray]:
    """One lockstep run; returns the log arrays (rad, s)."""
    tab = table or load_plant_table(TABLE)
    plant = LongitudinalPlant(tab, seed=seed, exact=exact)
    stack = NdiUdeController.from_table(tab, ftc=ftc, ude=ude)
    dt_us = int(round(1e6 / stack.tick_hz))
    n = int(round(float(t_end_s or tab["t_end_s"]) * stack.tick_hz))
    k_part = int(round(float(tab["t_partial_s"]) * stack.tick_hz))
    k_fail = int(round(float(tab["t_failure_s"]) * stack.tick_hz))
    k_gust = -1 if gust_t_s is None else int(round(gust_t_s * stack.tick_hz))
    log = {k: np.zeros(n) for k in _KEYS}
    stack.set_reference(math.radians(float(tab["gamma_cmd_deg"])))
    sample = plant.step(PlantCommand(0, np.zeros(2)), 0)
    for k in range(n):
        now = k * dt_us
        if k == k_part:
            plant.set_actuator_fault(0, "effectiveness", float(tab["w_partial"]))
        if k == k_fail:
            plant.set_actuator_fault(0, "effectiveness", 0.0)
        if k == k_gust:
            plant.start_gust(now)
        tr = plant.truth()
        cmd = stack.step(now, sample)
        st = stack.status()
        log["t"][k] = now * 1e-6
        log["gamma"][k], log["theta"][k], log["q"][k] = tr["gamma_rad"], tr["theta_rad"], tr["q_radps"]
        log["de"][k], log["ds"][k] = tr["delta_e_rad"], tr["delta_s_rad"]
        log["de_lag"][k], log["ds_lag"][k] = tr["delta_e_lag_rad"], tr["delta_s_lag_rad"]
        log["w1"][k], log["alpha_w"][k] = tr["w1"], tr["alpha_wind_rad"]
        log["gamma_ref"][k], log["gamma_cmd"][k] = st["gamma_ref_rad"], st["gamma_cmd_rad"]
        log["de_cmd"][k], log["ds_cmd"][k] = cmd.u
        log["w1_hat"][k], log["d1_hat"][k] = st["w1_hat"], st["d1_hat_total"]
        log["alpha_w_hat"][k], log["saturated"][k], log["u0"][k] = (
            st["alpha_w_hat_rad"], st["saturated"], st["u0_rad"])
        sample = plant.step(cmd, now + dt_us)          # cmd applies during k..k+1
    return log


def lumped_disturbance_true(log: dict[str, np.ndarray], table: PlantTable) -> np.ndarray:
    """d1 = y''' - Lf3h(x) - Lg(x) u_act on the true state with the nominal model (rad/s^3),
    u_act the elevator-equivalent of the true surface positions (be de + bs ds) / be: the input
    disturbance, the gust and the model error; y''' by the central 5-point third difference of
    the true gamma (NaN at the ends)."""
    c = model_coefficients(table)
    t, g = log["t"], log["gamma"]
    h = float(t[1] - t[0])
    y3 = np.full_like(g, np.nan)
    y3[2:-2] = (g[4:] - 2.0 * g[3:-1] + 2.0 * g[1:-3] - g[:-4]) / (2.0 * h ** 3)
    th, q = log["theta"], log["q"]
    alpha = th - g - c["alpha0"]
    dcos = np.cos(th) - math.cos(c["theta0"])
    f1 = -c["a0"] * alpha - c["a1"] * dcos
    f2 = c["a2"] * alpha + c["a3"] * q + c["a1"] * c["a4"] * dcos
    g12 = -c["a0"] + c["a1"] * np.sin(th)
    y2 = c["a0"] * f1 + g12 * q
    lf3h = c["a0"] * y2 + c["a1"] * np.cos(th) * q * q + g12 * f2
    u_act = (c["be"] * log["de"] + c["bs"] * log["ds"]) / c["be"]
    return y3 - lf3h - g12 * c["be"] * u_act


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.dot(x, y) / max(np.dot(x, x), 1e-30))


def metrics(log: dict[str, np.ndarray], gust_t_s: float | None, table: PlantTable) -> dict[str, float]:
    """The acceptance figures of one run (module docstring)."""
    c = model_coefficients(table)
    t = log["t"]
    win = float(table["accept_window_s"])
    events = [0.0, float(table["t_partial_s"]), float(table["t_failure_s"])]
    if gust_t_s is not None:
        events.append(float(gust_t_s))
    outside = np.ones(t.size, dtype=bool)
    for ev in events:
        outside &= ~((t >= ev) & (t < ev + win))
    err_deg = np.degrees(log["gamma"] - log["gamma_ref"])
    out: dict[str, float] = {
        "max_abs_err_outside_windows_deg": float(np.max(np.abs(err_deg[outside]))),
        "rms_err_outside_windows_deg": float(np.sqrt(np.mean(err_deg[outside] ** 2))),
        "max_abs_err_all_deg": float(np.max(np.abs(err_deg))),
        "gamma_end_deg": float(np.degrees(log["gamma"][-1])),
        "max_abs_gamma_minus_cmd_after_8s_outside_deg": float(np.max(np.abs(np.degrees(
            log["gamma"] - log["gamma_cmd"])[outside & (t >= 8.0)]))),
        "saturated_fraction": float(np.mean(log["saturated"])),
        "max_abs_de_cmd_deg": float(np.degrees(np.max(np.abs(log["de_cmd"])))),
        "max_abs_ds_cmd_deg": float(np.degrees(np.max(np.abs(log["ds_cmd"])))),
    }
    # recovery: time after each event from which |e| < accept_err_deg until the next event
    bound = float(table["accept_err_deg"])
    evs = sorted(events)
    for i, ev in enumerate(evs):
        nxt = evs[i + 1] if i + 1 < len(evs) else t[-1] + 1.0
        seg = (t >= ev) & (t < nxt)
        bad = np.nonzero(seg & (np.abs(err_deg) >= bound))[0]
        label = "gust" if gust_t_s is not None and ev == float(gust_t_s) else f"t{ev:g}"
        out[f"recovery_after_{label}_s"] = float(t[bad[-1]] - ev + (t[1] - t[0])) if bad.size else 0.0
        out[f"peak_err_after_{label}_deg"] = float(np.max(np.abs(err_deg[seg])))
    phases = {"healthy": (0.0, events[1]), "partial": (events[1], events[2]),
              "failed": (events[2], t[-1] + 1.0)}
    m_e, m_s = c["be"] * log["de"], c["bs"] * log["ds"]
    m_healthy = c["be"] * log["de_lag"]          # what a healthy elevator gives for the command
    for name, (a, b) in phases.items():
        sel = outside & (t >= a) & (t < b)
        out[f"{name}_moment_s_over_healthy_e"] = _slope(m_healthy[sel], m_s[sel])
        out[f"{name}_moment_e_over_healthy_e"] = _slope(m_healthy[sel], m_e[sel])
        out[f"{name}_max_abs_moment_e_radps2"] = float(np.max(np.abs(m_e[sel])))
        out[f"{name}_max_abs_moment_s_radps2"] = float(np.max(np.abs(m_s[sel])))
        out[f"{name}_max_abs_err_deg"] = float(np.max(np.abs(err_deg[sel])))
        sw = (t >= a + 1.0) & (t < b)
        out[f"{name}_w1_hat_mean_after_1s"] = float(np.mean(log["w1_hat"][sw]))
    sel1 = outside & (t < events[1])
    sel2 = outside & (t >= events[1]) & (t < events[2])
    out["partial_rms_moment_s_over_healthy_rms_moment_e"] = float(
        np.sqrt(np.mean(m_s[sel2] ** 2)) / np.sqrt(np.mean(m_e[sel1] ** 2)))
    # FDD delays: first settled estimate within 0.05 of the truth after each change
    for name, ev, w in (("partial", events[1], float(table["w_partial"])), ("failed", events[2], 0.0)):
        ok = np.nonzero((t >= ev) & (np.abs(log["w1_hat"] - w) <= 0.05))[0]
        out[f"w1_{name}_delay_s"] = float(t[ok[0]] - ev) if ok.size else float("nan")
    # lumped disturbance estimate, away from the windows and from saturation
    d1 = lumped_disturbance_true(log, table)
    sat = log["saturated"] > 0.5
    near_sat = np.zeros_like(sat)
    k_pad = int(round(0.3 / float(t[1] - t[0])))
    for i in np.nonzero(sat)[0]:
        near_sat[max(0, i - k_pad): i + k_pad + 1] = True
    stencil = np.ones(t.size, dtype=bool)          # the 5-point stencil must not straddle an event
    for ev in events:
        stencil &= ~((t >= ev - 0.005) & (t < ev))
    sel = outside & stencil & ~near_sat & np.isfinite(d1)
    amp = float(np.max(np.abs(d1[sel]))) if sel.any() else float("nan")
    derr = np.abs(log["d1_hat"][sel] - d1[sel])
    out["d1_amplitude"] = amp
    out["d1_max_err_over_amp"] = float(np.max(derr) / amp) if sel.any() else float("nan")
    out["d1_rms_err_over_amp"] = float(np.sqrt(np.mean(derr ** 2)) / amp) if sel.any() else float("nan")
    out["d1_p99_err_over_amp"] = float(np.percentile(derr, 99) / amp) if sel.any() else float("nan")
    out["d1_eval_fraction"] = float(np.mean(sel))
    return out


def checks(m: dict[str, float], mb: dict[str, float], table: PlantTable) -> dict[str, bool]:
    """The acceptance points of the Dhadekar & Talole reproduction from the FTC run ``m`` and the NDI-alone run ``mb``."""
    bound = float(table["accept_err_deg"])
    half = float(table["w_partial"])
    return {
        "gamma_err_below_bound_outside_windows": m["max_abs_err_outside_windows_deg"] < bound,
        "healthy_stabilizer_idle": m["healthy_max_abs_moment_s_radps2"] == 0.0,
        "partial_stab_moment_half_of_healthy_within_5pct":
            abs(m["partial_moment_s_over_healthy_e"] - half) <= 0.05 * half,
        "failed_elevator_does_nothing": m["failed_max_abs_moment_e_radps2"]
            <= 0.01 * m["failed_max_abs_moment_s_radps2"],
        "failed_stabilizer_carries_it": abs(m["failed_moment_s_over_healthy_e"] - 1.0) <= 0.05,
        "ude_error_below_10pct_of_amplitude": m["d1_max_err_over_amp"] < 0.10,
        "ndi_alone_larger_error": mb["max_abs_err_outside_windows_deg"]
            > m["max_abs_err_outside_windows_deg"],
    }


def _plot(log: dict, base: dict, d1: np.ndarray, gust_t_s: float | None, table: PlantTable,
          png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = log["t"]
    fig, axs = plt.subplots(4, 1, figsize=(10, 12), sharex=True)
    deg = np.degrees
    axs[0].plot(t, deg(log["gamma"]), "tab:red", label="gamma (NDI + UDE + allocation)")
    axs[0].plot(base["t"], deg(base["gamma"]), "tab:blue", lw=0.8, label="gamma (NDI alone)")
    axs[0].plot(t, deg(log["gamma_ref"]), "k--", lw=1, label="gamma_d (shaped)")
    axs[0].plot(t, deg(log["gamma_cmd"]), "k:", lw=1, label="gamma_d setpoint")
    axs[0].set_ylabel("gamma (deg)")
    lim = float(table["delta_max_deg"])
    axs[1].plot(t, deg(log["de"]), "tab:green", label="elevator de (measured output)")
    axs[1].plot(t, deg(log["ds"]), "tab:purple", label="stabilizer ds")
    axs[1].plot(t, deg(log["de_cmd"]), "tab:green", ls=":", lw=0.8, label="de command")
    axs[1].axhline(lim, color="gray", lw=0.8)
    axs[1].axhline(-lim, color="gray", lw=0.8)
    axs[1].set_ylabel("deflection (deg)")
    axs[2].plot(t, d1, "k", lw=1, label="d1 (truth, nominal-model lumped disturbance)")
    axs[2].plot(t, log["d1_hat"], "tab:orange", lw=0.8, label="d1_hat (UDE + alpha_w observer)")
    axs[2].set_ylabel("d1 (rad/s^3)")
    finite = np.isfinite(d1)
    lo, hi = np.percentile(d1[finite], [0.5, 99.5])
    axs[2].set_ylim(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo))
    axs[3].plot(t, log["w1"], "k", label="w1 truth")
    axs[3].plot(t, log["w1_hat"], "tab:red", ls="--", label="w1 estimate (FDD)")
    axs[3].set_ylabel("elevator effectiveness")
    axs[3].set_xlabel("t (s)")
    for a in axs:
        for ev in (float(table["t_partial_s"]), float(table["t_failure_s"])):
            a.axvline(ev, color="gray", lw=0.8)
        if gust_t_s is not None:
            a.axvline(gust_t_s, color="tab:cyan", lw=1.0)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    axs[0].set_title(f"§001 747 flight-path tracking: elevator 50 % at 10 s, failed at 20 s, "
                     f"gust at {gust_t_s:g} s (cyan)")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def run_case(gust_t_s: float, seed: int = 0, out: Path | str = Path("."),
             name: str | None = None, png: bool = True) -> dict:
    """FTC run and NDI-alone run of one gust case; metrics.json and the PNG in ``out``."""
    tab = load_plant_table(TABLE)
    name = name or f"s001_ndi_ude_gust{gust_t_s:g}"
    log = simulate(gust_t_s, seed=seed, table=tab)
    base = simulate(gust_t_s, ude=False, seed=seed, table=tab)
    m, mb = metrics(log, gust_t_s, tab), metrics(base, gust_t_s, tab)
    ch = checks(m, mb, tab)
    metrics_out = {"ndi_ude": m, "ndi_alone": mb, "seed": seed, "gust_t_s": gust_t_s}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps({"metrics": metrics_out, "checks": ch}, indent=2))
    path = out / f"{name}.png"
    if png:
        _plot(log, base, lumped_disturbance_true(log, tab), gust_t_s, tab, path)
    return {"metrics": metrics_out, "checks": ch, "png": str(path)}


def run_gust5(seed: int = 0, out: Path | str = Path(".")) -> dict:
    """Case 1: gust at 5 s (healthy phase)."""
    return run_case(5.0, seed=seed, out=out, name="s001_ndi_ude_gust5")


def run_gust15(seed: int = 0, out: Path | str = Path(".")) -> dict:
    """Case 2: gust at 15 s (elevator at 50 %)."""
    return run_case(15.0, seed=seed, out=out, name="s001_ndi_ude_gust15")


def run_gust25(seed: int = 0, out: Path | str = Path(".")) -> dict:
    """Case 3: gust at 25 s (elevator failed)."""
    return run_case(25.0, seed=seed, out=out, name="s001_ndi_ude_gust25")
