"""The adaptive robust FTC thesis' ARFTC on its own plant: the TRMS (vehicles/trms.py, the Feedback
Instruments manual's model), the adaptive second-order sliding-mode FTC
(ftcstack/papers/stacks/trms_smc.py) and scenario s002_trms_asmc (main rotor K = 0.4 at t_f, tail
locked at its trim for 5 s). Lockstep, seeded, perturbed plants unless a test says exact.

Cut for the CI budget: the acceptance scenario runs on 2 seeds (0 with the PNG, 3 the one with
the smallest TV margin of seeds 0-7 while tuning); the healthy (no-fault) comparison on 1 seed."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ftcstack.config import load_plant_table
from ftcstack.papers.stacks.trms_smc import TrmsArftc
from ftcstack.papers.runners import SCENARIOS, available
from ftcstack.papers.runners import run as run_scenario
from ftcstack.papers.runners.s002_trms import metrics, simulate
from ftcstack.topics import PlantCommand, PlantSample
from vehicles.trms import TrmsPlant


@pytest.fixture(scope="module")
def table():
    return load_plant_table("trms")


# ---------------------------------------------------------------- the parameter table
def test_every_value_has_a_source_and_assumed_ones_say_why(table) -> None:
    assert {"feedback_manual", "thesis002", "assumed"} <= set(table.sources)
    for name in table.values:
        assert table.param_sources[name] in table.sources, name
        if table.param_sources[name] == "assumed":
            assert len(table.notes.get(name, "")) > 15, f"{name}: assumed without a reason"
    # the manual's values the model is built from
    assert table["I1_kgm2"] == 0.068 and table["Mg_Nm"] == 0.32 and table["Kc_Nm"] == -0.2
    assert table["u_max_V"] == 2.5 and table["K_main"] == 0.4 and table["lock_len_s"] == 5.0


# ---------------------------------------------------------------- the plant
def _hold(plant: TrmsPlant, u: np.ndarray, seconds: float, t0_us: int = 0) -> int:
    t = t0_us
    for _ in range(int(seconds * 100)):
        t += 10_000
        plant.step(PlantCommand(t, u), t)
    return t


def test_trim_is_an_equilibrium_of_the_exact_model(table) -> None:
    plant = TrmsPlant(table, seed=0, exact=True)
    u = plant.trim(0.2, 0.5)
    assert 0.4 < u[0] < 0.8 and -2.0 < u[1] < -1.0      # main lifts, tail balances M_R
    _hold(plant, u, 5.0)
    tr = plant.truth()
    assert abs(tr["psi_rad"] - 0.2) < 1e-6 and abs(tr["phi_rad"] - 0.5) < 1e-6
    assert abs(tr["M1"] - 0.32 * math.sin(0.2)) < 1e-9       # (M1) = (M3) at rest
    assert abs(tr["M2"] - tr["M_R"]) < 1e-9                    # (M6) at rest


def test_cross_couplings_main_rotor_turns_the_beam_and_gyro_acts(table) -> None:
    plant = TrmsPlant(table, seed=0, exact=True)
    u = plant.trim(0.2, 0.0)
    _hold(plant, u + np.array([0.3, 0.0]), 3.0)       # more main rotor, tail unchanged
    assert plant.truth()["phi_rad"] > 0.05            # -M_R: Kc < 0 turns it positive
    x = plant.x.copy()
    x[3] = 1.0                                        # azimuth rate: gyroscopic (M5) on psi
    d_gyro = plant.deriv(x, u)[1]
    x[3] = 0.0
    d0 = plant.deriv(x, u)[1]
    m1 = plant.moments(x)["M1"]
    assert m1 > 0.0
    assert d_gyro - d0 == pytest.approx(-table["Kgy_s"] * m1 * math.cos(x[0]) / table["I1_kgm2"],
                                        rel=1e-9)


def test_faults_act_on_the_applied_voltage(table) -> None:
    plant = TrmsPlant(table, seed=0, exact=True)
    plant.trim(0.2)
    v = np.array([1.0, -1.0])
    plant.step(PlantCommand(0, v), 10_000)
    assert plant.truth()["u1_V"] == pytest.approx(1.0)
    plant.set_actuator_fault(0, "effectiveness", 0.4)
    plant.set_actuator_fault(1, "lock", float("nan"))       # at the voltage applied now
    plant.step(PlantCommand(0, np.array([2.0, 2.0])), 20_000)
    tr = plant.truth()
    assert tr["u1_V"] == pytest.approx(0.8) and tr["u2_V"] == pytest.approx(-1.0)
    plant.step(PlantCommand(0, np.array([9.0, 0.0])), 30_000)      # limits before faults
    assert plant.truth()["u1_V"] == pytest.approx(0.4 * 2.5)
    plant.set_actuator_fault(1, "off")
    plant.step(PlantCommand(0, np.array([1.0, 1.0])), 40_000)
    assert plant.truth()["u2_V"] == 0.0
    plant.clear_faults()
    plant.step(PlantCommand(0, np.array([1.0, 1.0])), 50_000)
    assert plant.truth()["u1_V"] == 1.0 and plant.truth()["u2_V"] == 1.0
    with pytest.raises(ValueError):
        plant.set_actuator_fault(0, "effectiveness", 1.5)


def test_sensors_are_quantised_encoders_and_noisy_tachos(table) -> None:
    plant = TrmsPlant(table, seed=3)
    plant.trim(0.2, 0.5)
    q = 2 * math.pi / table["encoder_counts_per_rev"]
    ys = np.array([plant.sample().y for _ in range(400)])
    assert np.allclose(ys[:, :2] / q, np.round(ys[:, :2] / q), atol=1e-9)
    assert abs(ys[:, 0].mean() - 0.2) < 2 * q and ys[:, 0].std() > 0.0
    assert ys[:, 2].std() == pytest.approx(table["tacho_noise"], rel=0.2)
    assert np.all(np.isnan(plant.sample().u_measured))


def test_perturbed_plant_differs_from_the_table_but_stays_close(table) -> None:
    a, b = TrmsPlant(table, seed=1), TrmsPlant(table, seed=1, exact=True)
    rel = [abs(a.p[k] / b.p[k] - 1.0) for k in ("I1_kgm2", "Mg_Nm", "k1", "Kc_Nm")]
    assert max(rel) > 0.0 and max(rel) <= 2 * table["perturb_rel"] + 1e-12


# ---------------------------------------------------------------- the stack interface
def test_stack_interface_and_the_baseline_is_the_same_class(table) -> None:
    st = TrmsArftc.from_table(table)
    base = TrmsArftc.from_table(table, ftc=False)
    assert type(st) is type(base) and st.ftc and not base.ftc and st.tick_hz == 100.0
    st.set_reference(0.2, 0.5)
    cmd = st.step(0, PlantSample(0, np.zeros(4), np.full(2, np.nan)))
    assert isinstance(cmd, PlantCommand) and cmd.u.shape == (2,)
    status = st.status()
    assert all(isinstance(v, float) for v in status.values())
    assert {"K_hat_main", "uF_hat_tail_V", "locked_tail", "psi_ref_rad"} <= set(status)


# ---------------------------------------------------------------- the scenario
def test_healthy_plant_ftc_costs_nothing_and_never_declares_a_failure(table) -> None:
    ftc, base = simulate(True, 1, table, faults=False), simulate(False, 1, table, faults=False)
    m_f, m_b = metrics(ftc, table), metrics(base, table)
    assert ftc["locked_main"].max() == 0.0 and ftc["locked_tail"].max() == 0.0
    assert ftc["K_hat_main"].min() > 0.9 and ftc["K_hat_tail"].min() > 0.9
    for k in ("psi_sse_rad", "phi_sse_rad"):
        assert m_f[k] < 0.01 and m_b[k] < 0.01
    assert m_f["TV_total_V"] < 1.2 * m_b["TV_total_V"]


def test_s002_scenario_acceptance_seed0(tmp_path: Path) -> None:
    assert "s002_trms_asmc" in SCENARIOS and "s002_trms_asmc" in available()
    res = run_scenario("s002_trms_asmc", seed=0, out=tmp_path)
    assert all(res["checks"].values()), res["checks"]
    m = res["metrics"]
    a, b = m["arftc"], m["baseline"]
    # acceptance: elevation tracked during the lock, azimuth bounded then converging, less TV
    assert a["psi_peak_err_during_lock_rad"] < 0.05 < b["psi_peak_err_during_lock_rad"]
    assert a["phi_peak_err_during_lock_rad"] < 0.3 < b["phi_peak_err_during_lock_rad"]
    assert a["phi_conv_time_s"] < 15.0 and a["phi_sse_rad"] < 0.02
    assert a["TV_total_V"] < b["TV_total_V"]
    for who in (a, b):              # every §002 metric reported for both
        for key in ("psi_overshoot_pct", "phi_overshoot_pct", "psi_conv_time_s",
                    "phi_conv_time_s", "psi_sse_rad", "phi_sse_rad", "CE_u1_V2s", "CE_u2_V2s",
                    "TV_u1_V", "TV_u2_V"):
            assert math.isfinite(who[key])
    assert 0.0 < m["arftc_tail_lock_identified_after_s"] < 3.0
    assert 0.0 <= m["arftc_tail_release_identified_after_s"] < 3.0
    assert Path(res["png"]).stat().st_size > 20_000
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["metrics"]["arftc"]["TV_total_V"] == pytest.approx(a["TV_total_V"])


def test_s002_second_seed_less_tv_and_tracking(table) -> None:
    ftc, base = simulate(True, 3, table), simulate(False, 3, table)
    a, b = metrics(ftc, table), metrics(base, table)
    assert a["psi_peak_err_during_lock_rad"] < 0.05
    assert a["phi_peak_err_during_lock_rad"] < 0.3
    assert a["phi_conv_time_s"] < 15.0 and a["phi_sse_rad"] < 0.02
    assert a["TV_total_V"] < b["TV_total_V"]
    assert ftc["locked_main"].max() == 0.0 and ftc["locked_tail"].max() == 1.0
