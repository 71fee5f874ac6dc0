"""Dhadekar & Talole 2018 ("Robust Fault Tolerant Longitudinal Aircraft Control"): the longitudinal transport aircraft (vehicles/longitudinal.py), the
NDI + UDE + allocation stack (ftcstack/papers/stacks/ndi_ude.py) and the three-phase scenarios
(ftcstack/papers/runners/s001_ndi_ude.py). Lockstep, seeded; the scenario runs use the perturbed
plant (exact=False). Cut for the CI budget: one seed (0) per gust case (seeds 0-1 were checked
by hand, docs/REPRODUCTION.md)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lsim

from ftcstack.config import load_plant_table
from ftcstack.papers.stacks.ndi_ude import EffectivenessLS, NdiUdeController, model_coefficients, ndi_gains
from ftcstack.papers.runners import s001_ndi_ude as s001
from ftcstack.topics import PlantCommand
from vehicles.longitudinal import LongitudinalPlant

TAB = load_plant_table("transport_longitudinal")


def _quiet_table(**over: float):
    """The table without noise / input disturbance (for model-consistency checks)."""
    vals = dict(TAB.values)
    vals.update({"d_in_amp_deg": 0.0, "gamma_noise_deg": 0.0, "theta_noise_deg": 0.0,
                 "q_noise_degps": 0.0, "surface_noise_deg": 0.0})
    vals.update(over)
    return dataclasses.replace(TAB, values=vals)


def test_table_sources_and_derived_model() -> None:
    for k in TAB.values:
        assert TAB.param_sources[k] in TAB.sources, k
    c = model_coefficients(TAB)
    assert c["a0"] < 0 and c["a2"] < 0 and c["a3"] < 0 and c["be"] < 0 and c["bs"] < 0
    # short period (alpha, q) of the derived model is a damped oscillation (transport: ~1-2 rad/s)
    A = np.array([[c["a0"], 1.0], [c["a2"], c["a3"]]])
    ev = np.linalg.eigvals(A)
    wn = float(np.sqrt(np.prod(ev).real))
    zeta = float(-np.sum(ev).real / (2 * wn))
    assert 0.8 < wn < 2.0 and 0.3 < zeta < 0.9, (wn, zeta)
    assert abs(c["V"] - 252.8) < 0.1


def test_plant_trim_faults_and_gust() -> None:
    tab = _quiet_table()
    p = LongitudinalPlant(tab, seed=1, exact=True)
    dt = 2000
    s = p.step(PlantCommand(0, np.zeros(2)), 0)
    assert s.y.shape == (3,) and s.u_measured.shape == (2,)
    for k in range(1, 1001):                                  # 2 s at the trim point
        s = p.step(PlantCommand(k * dt, np.zeros(2)), k * dt)
    assert abs(s.y[0] - math.radians(1.5)) < 1e-9 and abs(s.y[1] - math.radians(3.0)) < 1e-9
    cmd = np.radians([4.0, 2.0])
    for k in range(1001, 1501):                               # 1 s of a step: lagged output
        s = p.step(PlantCommand(k * dt, cmd), k * dt)
    lag = 1.0 - math.exp(-1.0 / float(tab["actuator_tau_s"]))
    assert np.allclose(s.u_measured, cmd * lag, rtol=1e-6)
    p.set_actuator_fault(0, "effectiveness", 0.5)
    assert abs(p.sample().u_measured[0] - 0.5 * cmd[0] * lag) < 1e-9
    p.set_actuator_fault(1, "lock", float("nan"))
    locked = p.sample().u_measured[1]
    s = p.step(PlantCommand(1501 * dt, np.zeros(2)), 1501 * dt)
    assert s.u_measured[1] == locked and math.isnan(p.effectiveness(1))
    p.set_actuator_fault(1, "off")
    assert p.sample().u_measured[1] == 0.0 and p.effectiveness(1) == 0.0
    p.clear_faults()
    assert p.effectiveness(0) == 1.0 and p.effectiveness(1) == 1.0
    with pytest.raises(ValueError):
        p.set_actuator_fault(2, "off")
    # gust (eq. 33-34): half of Vm at x = dm / 2, Vm beyond dm, 0 before
    V = p.c["V"]
    p.start_gust(10_000_000)
    vm, dm = float(tab["gust_Vm_mps"]), float(tab["gust_dm_m"])
    assert p.alpha_wind(9.99) == 0.0
    assert abs(p.alpha_wind(10.0 + 0.5 * dm / V) + 0.5 * vm / V) < 1e-12
    assert abs(p.alpha_wind(10.0 + 2.0 * dm / V) + vm / V) < 1e-12
    # noise is seeded and at the stated level
    a = LongitudinalPlant(TAB, seed=3)
    b = LongitudinalPlant(TAB, seed=3)
    ya = np.array([a.sample().y for _ in range(2000)])
    yb = np.array([b.sample().y for _ in range(2000)])
    assert np.array_equal(ya, yb)
    sig = np.std(ya, axis=0)
    want = np.radians([TAB["gamma_noise_deg"], TAB["theta_noise_deg"], TAB["q_noise_degps"]])
    assert np.allclose(sig, want, rtol=0.1)


def test_gains_give_two_second_settling() -> None:
    k1, k2, k3 = ndi_gains(float(TAB["settling_s"]), float(TAB["zeta"]), float(TAB["third_pole_ratio"]))
    A = np.array([[0, 1, 0], [0, 0, 1], [-k1, -k2, -k3]])
    t = np.linspace(0, 6, 6001)
    _, y, _ = lsim((A, np.zeros((3, 1)), np.array([[1.0, 0, 0]]), np.zeros((1, 1))),
                   np.zeros_like(t), t, X0=[1.0, 0, 0])
    outside = np.nonzero(np.abs(y) > 0.02)[0]
    ts = float(t[outside[-1]])
    assert abs(ts - 2.0) < 0.01, ts
    poles = np.roots([1, k3, k2, k1])
    pair = poles[np.abs(poles.imag) > 1e-9]
    assert abs(-pair[0].real / abs(pair[0]) - 0.707) < 1e-3


def test_ndi_model_matches_plant_without_disturbance() -> None:
    """With the exact, noise-free plant and no disturbance the lumped-disturbance estimate stays
    ~0 while the aircraft climbs to 30 deg: the stack's Lf3h / Lg are the plant's y''' (what is left
    is the 500 Hz discretisation of the UDE and the observer, largest in the pull-up)."""
    tab = _quiet_table()
    plant = LongitudinalPlant(tab, seed=0, exact=True)
    stack = NdiUdeController.from_table(tab)
    stack.set_reference(math.radians(30.0))
    dt = int(1e6 / stack.tick_hz)
    s = plant.step(PlantCommand(0, np.zeros(2)), 0)
    d1, err = [], []
    for k in range(int(8 * stack.tick_hz)):
        cmd = stack.step(k * dt, s)
        st = stack.status()
        d1.append(st["d1_hat_total"])
        err.append(plant.truth()["gamma_rad"] - st["gamma_ref_rad"])
        s = plant.step(cmd, (k + 1) * dt)
    k2 = int(2 * stack.tick_hz)        # after the initial 2 s (elevator saturated in the pull-up)
    assert np.max(np.abs(d1[k2:])) < 1e-4, np.max(np.abs(d1[k2:]))   # 0.02 % of the scenario's d1
    assert np.max(np.abs(d1)) < 2e-3
    assert abs(math.degrees(err[-1])) < 0.05


def test_effectiveness_estimator_settles_and_holds() -> None:
    dt, tau, sig = 0.002, float(TAB["actuator_tau_s"]), math.radians(0.02)
    est = EffectivenessLS(n=125, tau_s=tau, dt_s=dt, sigma_rad=sig, min_rms_rad=math.radians(0.3),
                          settle_resid=0.04, unity_band=0.03)
    rng = np.random.default_rng(0)
    a = math.exp(-dt / tau)
    lagged, cmd_prev, out = 0.0, 0.0, []
    for k in range(2000):
        w = 1.0 if k < 800 else 0.5
        lagged = a * lagged + (1 - a) * cmd_prev
        y = w * lagged + sig * rng.standard_normal()
        out.append(est.update(y, cmd_prev))
        cmd_prev = math.radians(8.0) * math.sin(2.0 * k * dt) if k < 1500 else 0.0
    out = np.array(out)
    assert np.all(out[200:800] == 1.0)
    assert np.all((np.abs(out - 1.0) < 1e-9) | (np.abs(out - 0.5) < 0.02)), "no intermediate value"
    k_set = 800 + int(np.argmax(np.abs(out[800:] - 0.5) < 0.02))
    assert (k_set - 800) * dt < 0.3
    assert np.all(np.abs(out[k_set:] - 0.5) < 0.02)       # held after the excitation stops


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    out = {}
    for name, fn in (("gust5", s001.run_gust5), ("gust15", s001.run_gust15),
                     ("gust25", s001.run_gust25)):
        d = tmp_path_factory.mktemp(name)
        out[name] = fn(seed=0, out=d) | {"dir": d}
    return out


@pytest.mark.parametrize("case", ["gust5", "gust15", "gust25"])
def test_three_phase_scenario(cases: dict, case: str) -> None:
    r = cases[case]
    m, mb = r["metrics"]["ndi_ude"], r["metrics"]["ndi_alone"]
    print(case, json.dumps({k: round(v, 4) for k, v in m.items()}),
          "ndi_alone", round(mb["max_abs_err_outside_windows_deg"], 3))
    assert m["max_abs_err_outside_windows_deg"] < 1.0
    assert m["healthy_max_abs_moment_s_radps2"] == 0.0            # stabilizer idle when healthy
    assert abs(m["partial_moment_s_over_healthy_e"] - 0.5) <= 0.025
    assert m["failed_max_abs_moment_e_radps2"] <= 0.01 * m["failed_max_abs_moment_s_radps2"]
    assert abs(m["failed_moment_s_over_healthy_e"] - 1.0) <= 0.05
    assert m["d1_max_err_over_amp"] < 0.10 and m["d1_eval_fraction"] > 0.6
    assert m["w1_partial_delay_s"] < 0.5 and m["w1_failed_delay_s"] < 0.5
    assert mb["max_abs_err_outside_windows_deg"] > 2.0 * m["max_abs_err_outside_windows_deg"]
    assert all(r["checks"].values()), r["checks"]
    doc = json.loads((r["dir"] / "metrics.json").read_text())
    assert doc["checks"] == r["checks"]
    assert Path(r["png"]).stat().st_size > 10_000
