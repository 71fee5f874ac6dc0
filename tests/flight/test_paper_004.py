"""§004 (Nabil et al. 2013) on its own plant: NPS UUV steering (vehicles/uuv.py), the six-filter
KF bank + eigenstructure reconfiguration stack (ftcstack/papers/stacks/uuv_ftc.py) and the scenario
runner (ftcstack/papers/runners/s004_uuv.py). Lockstep, seeded, perturbed plant (exact=False) unless
a test says otherwise. The acceptance: test_fdd_over_ten_seeds and
test_scenario_acceptance. Runtime ~20 s (10 + 10 seeds of the 40 s scenario, FDD only)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from ftcstack.config import load_plant_table
from ftcstack.papers.stacks.uuv_ftc import FILTER_NAMES, UUVSteeringFTC, assign_eigenstructure, zoh
from ftcstack.papers.runners import SCENARIOS
from ftcstack.papers.runners.s004_uuv import first_over, run, simulate
from ftcstack.topics import PlantCommand, PlantSample
from vehicles.uuv import UUVSteeringPlant

TABLE = load_plant_table("uuv_npsteering")
EIGS = np.array([0.9094, 0.9158, 1.0])
IDX = {n: i for i, n in enumerate(FILTER_NAMES)}


def _quiet_table():
    """The table with every noise source off (for exact model checks)."""
    vals = dict(TABLE.values, sigma_w=np.zeros(3), sigma_r_meas_rad_s=0.0, sigma_psi_meas_rad=0.0)
    return dataclasses.replace(TABLE, values=vals)


def test_table_and_zoh_reproduce_the_printed_model() -> None:
    a, b = zoh(TABLE["a_c"], TABLE["b_c"], TABLE["ts_s"])
    assert np.abs(a - TABLE["a_d_printed"]).max() < 1e-4      # printed to 4 significant digits
    assert np.abs(b - TABLE["b_d_printed"]).max() < 1e-5
    for key in ("sigma_r_meas_rad_s", "sigma_psi_meas_rad", "sigma_w", "rudder_limit_rad"):
        assert TABLE.param_sources[key] in TABLE.sources and TABLE.units[key]
    assert TABLE.param_sources["rudder_limit_rad"] == "mss_npsauv"
    assert abs(TABLE["rudder_limit_rad"][0] - math.radians(20.0)) < 1e-6


def test_plant_steps_the_zoh_model_with_faults_limits_and_lags() -> None:
    plant = UUVSteeringPlant(_quiet_table(), seed=1, exact=True)
    a, b = plant.discrete_model()
    assert np.allclose(a, zoh(TABLE["a_c"], TABLE["b_c"], 0.1)[0], atol=1e-12)
    x = np.zeros(3)
    rng = np.random.default_rng(0)
    u = np.zeros(2)
    for k in range(1, 30):
        if k == 10:
            plant.set_actuator_fault(1, "effectiveness", 0.25)
        u = np.clip(u + rng.uniform(-0.005, 0.005, 2), -0.3, 0.3)  # within one 10 ms rate step
        s = plant.step(PlantCommand(k, u), k * 100_000)
        eff = np.array([1.0, 0.25 if k >= 10 else 1.0])
        x = a @ x + b @ (eff * u)
        assert np.allclose(plant.x, x, rtol=0, atol=1e-10), k   # RK4 at 10 ms = the exact ZOH
        assert np.allclose(s.y, x[1:]) and np.allclose(s.u_measured, u)
    assert plant.truth()["gamma_a2"] == pytest.approx(0.75)
    # lock at the present deflection, off, limits, rate limit, clear
    plant.set_actuator_fault(0, "lock", float("nan"))
    held = plant.delta[0]
    s = plant.step(PlantCommand(0, np.array([-0.3, 1.0])), 3_000_000)
    assert s.u_measured[0] == held
    assert s.u_measured[1] == pytest.approx(min(u[1] + 0.07, math.radians(20.0)))
    for _ in range(10):
        s = plant.step(PlantCommand(0, np.array([0.0, 1.0])), plant.t_us + 100_000)
    assert s.u_measured[1] == pytest.approx(math.radians(20.0))           # saturation
    plant.clear_faults()
    plant.set_actuator_fault(1, "off")
    assert plant.discrete_model()[1][:, 1].tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError):
        plant.set_actuator_fault(0, "effectiveness", 1.5)
    # the default plant is perturbed (seeded) and noisy; the stack never sees truth
    p1, p2 = UUVSteeringPlant(TABLE, seed=3), UUVSteeringPlant(TABLE, seed=3)
    assert np.array_equal(p1.ac, p2.ac) and not np.allclose(p1.ac, TABLE["a_c"])
    assert isinstance(p1.step(PlantCommand(0, np.zeros(2)), 100_000), PlantSample)


def test_eigenstructure_assignment_and_the_papers_printed_gains() -> None:
    st = UUVSteeringFTC.from_table(TABLE)
    assert np.abs(np.sort(np.linalg.eigvals(st.a + st.b @ st.k_nom).real) - EIGS).max() < 1e-6
    assert np.abs(st.k_nom[:, 2]).max() < 1e-12        # eigenvalue 1 = heading not fed back
    # the same steady-state yaw rate: r_ss = r_ref for the [v, r] block
    acl = st.a + st.b @ st.k_nom
    r_ss = np.linalg.solve(np.eye(2) - acl[:2, :2], st.b[:2] @ st.kfwd_nom)[1]
    assert r_ss == pytest.approx(1.0, abs=1e-12)
    for g in (0.3, 0.75, 0.9):
        k_f, kfwd_f = st.redesign(np.array([0.0, g]))
        b_f = st.b * np.array([1.0, 1.0 - g])
        eig = np.sort(np.linalg.eigvals(st.a + b_f @ k_f).real)
        assert np.abs(eig - EIGS).max() < 1e-6, (g, eig)
        assert np.allclose(b_f @ kfwd_f, st.b @ st.kfwd_nom, atol=1e-12)
        # the achievable eigenvectors closest to the nominal closed loop's (here: the same)
        _, v_f = assign_eigenstructure(st.a, b_f, st.eigs, st.v_nom)
        assert np.abs(np.abs(np.sum(v_f * st.v_nom, axis=0)) - 1.0).max() < 1e-9
    # the unreconfigured faulty loop keeps the nominal gains: a slow mode near 0.99
    b_f = st.b * np.array([1.0, 0.25])
    assert np.sort(np.linalg.eigvals(st.a + b_f @ st.k_nom).real)[1] > 0.98
    # Nabil et al. 2013: the gains printed in the paper do not place the desired eigenvalues
    a, b = zoh(TABLE["a_c"], TABLE["b_c"], 0.1)
    eig_paper = np.sort(np.linalg.eigvals(a + b @ TABLE["k_paper_printed"]).real)
    assert np.allclose(eig_paper, [0.916, 0.971, 1.012], atol=1e-3), eig_paper


def test_fdd_over_ten_seeds() -> None:
    """Stern-rudder gamma 0.75 at k = 50 (first visible in y(51)). Over 10 seeds:
    act_group and act2 over threshold within 5 samples (k <= 55), act1 and the three sensor
    filters never over threshold (whole 40 s run), isolation = stern rudder, estimate within 0.02
    of 0.75 for every k >= 100; none before the fault; fault-free runs never detect."""
    k_fault = int(TABLE["fault_sample"])
    for seed in range(10):
        r = simulate(TABLE, seed, fault=True, ftc=True)
        st = r["stack"]
        thr = st.threshold
        first = dict(zip(FILTER_NAMES, first_over(r["residual"], thr)))
        assert r["residual"][:k_fault + 1].max() < thr, seed
        for name in ("act_group", "act2"):
            assert first[name] is not None and k_fault < first[name] <= k_fault + 5, (seed, first)
        for name in ("act1", "sen_group", "sen1", "sen2"):
            assert first[name] is None, (seed, name, first)
        assert st.isolated == 1 and st.isolated_k <= k_fault + 5, (seed, st.isolated, st.isolated_k)
        err = np.abs(r["gamma"][k_fault + 50:, 1] - 0.75).max()
        assert err < 0.02, (seed, err)
        assert r["gamma"][:, 0].max() < 0.05                 # the bow rudder is not blamed
        free = simulate(TABLE, seed, fault=False, ftc=True)
        assert free["residual"].max() < thr and free["stack"].detected_k is None, seed


def test_scenario_acceptance(tmp_path) -> None:
    """The reproduction run (seed 0): every acceptance check, with the figures asserted too."""
    assert SCENARIOS["s004_uuv_kf_bank"] == "ftcstack.papers.runners.s004_uuv:run"
    out = run(seed=0, out=tmp_path)
    m, checks = out["metrics"], out["checks"]
    assert all(checks.values()), {k: v for k, v in checks.items() if not v}
    assert m["eig_design_max_err"] < 1e-6 and m["eig_true_max_err"] < 1e-2
    assert m["heading_dev_reconfigured_frac"] < 0.05 < m["heading_dev_not_reconfigured_frac"]
    assert m["isolated"] == "rudder_stern" and m["reconfigured_k"] > m["isolated_k"]
    assert abs(m["gamma_used"] - 0.75) < 0.02
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["checks"] == checks
    png = tmp_path / "s004_uuv_kf_bank.png"
    assert out["png"] == str(png) and png.stat().st_size > 20_000


def test_a_sensor_fault_goes_to_the_sensor_group() -> None:
    """psi sensor reading x 0.5 from k = 100: sen_group fires (it ignores the rudders), the
    heading sensor is isolated, its loss estimated; no rudder is reconfigured."""
    tab = dataclasses.replace(TABLE, values=dict(TABLE.values, fault_gamma=0.0))
    plant = UUVSteeringPlant(tab, seed=2)
    st = UUVSteeringFTC.from_table(tab)
    cmd = PlantCommand(0, np.zeros(2))
    for k in range(250):
        s = plant.step(cmd, k * 100_000)
        if k == 0:
            st.set_reference(psi_ref_rad=math.radians(20.0))
        cmd = st.step(k * 100_000, s)
        if k == 100:
            plant.set_sensor_fault(1, "effectiveness", 0.5)
    assert st.detected_k is not None and st.detected_k > 100
    assert st.group == "sensors" and st.isolated == 3, (st.group, st.isolated)
    assert st.status()["gamma_hat_s2"] == pytest.approx(0.5, abs=0.02)
    assert st.reconfigured_k is None


def test_stack_interface_and_baseline_flag() -> None:
    st = UUVSteeringFTC.from_table(TABLE, ftc=False)
    assert st.tick_hz == pytest.approx(10.0) and not st.ftc
    st.set_reference(r_ref_rad_s=0.01)
    cmd = st.step(0, PlantSample(0, np.zeros(2), np.zeros(2)))
    assert isinstance(cmd, PlantCommand) and cmd.u.shape == (2,)
    assert np.allclose(cmd.u, st.kfwd_nom * 0.01)
    status = st.status()
    assert all(isinstance(v, float) for v in status.values())
    assert {"psi_hat_rad", "gamma_hat_a2", "mode", "residual_act2"} <= set(status)
    # the heading profile: its sampled integral is the heading change
    psi_hat = st.state_estimate()[2]
    st.set_reference(psi_ref_rad=math.radians(20.0))
    assert st._profile.sum() * 0.1 == pytest.approx(math.radians(20.0) - psi_hat, rel=1e-12)
    assert st._profile.max() <= math.radians(float(TABLE["r_ref_max_deg_s"])) + 1e-12
    # baseline = the same class, FTC off: it isolates but keeps the nominal gains
    r = simulate(TABLE, 0, fault=True, ftc=False, n=120)
    base = r["stack"]
    assert base.isolated == 1 and base.reconfigured_k is None
    assert np.array_equal(base.k, base.k_nom) and np.array_equal(base.kfwd, base.kfwd_nom)
