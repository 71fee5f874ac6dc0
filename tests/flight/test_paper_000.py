"""§000 DFTC bandwidth cutback on the RLV attitude plant (Zhu et al. 2002; the acceptance), lockstep, seeded,
perturbed plant (exact=False). Cut for the CI budget: seed 0 for every case, seeds 1-2 only for
the cutback verdict; 25 s runs for the manoeuvre (it settles ~6 s after its start,
the scenario runs 40 s) and 15 s for the abort and healthy cases; the scenario's extra policy
runs ("preferred", "min_time") are left to `ftcstack scenario s000_dftc_rlv`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftcstack.config import load_plant_table
from ftcstack.papers.stacks.dftc_attitude import DFTCAttitudeStack
from ftcstack.papers.runners import s000_dftc as s0
from ftcstack.topics import PlantCommand
from vehicles.rlv import RLVAttitudePlant, euler_rate_matrix

SEED = 0


@pytest.fixture(scope="module")
def table():
    return load_plant_table("rlv_attitude")


@pytest.fixture(scope="module")
def runs(table):
    big = np.asarray(table["scn_big_step_rad"], dtype=float)
    return {
        "failed_baseline": s0.simulate(table, ftc=False, fail=True, duration_s=25.0, seed=SEED),
        "failed_dftc": s0.simulate(table, ftc=True, fail=True, duration_s=25.0, seed=SEED),
        "healthy_baseline": s0.simulate(table, ftc=False, fail=False, duration_s=15.0, seed=SEED),
        "healthy_dftc": s0.simulate(table, ftc=True, fail=False, duration_s=15.0, seed=SEED),
        "abort_healthy": s0.simulate(table, ftc=True, fail=False, step_rad=big, step_dur_s=0.0,
                                     duration_s=15.0, seed=SEED),
        "abort_failed": s0.simulate(table, ftc=True, fail=True, step_rad=big, step_dur_s=0.0,
                                    duration_s=15.0, seed=SEED),
    }


def test_every_parameter_has_a_source_and_unit(table) -> None:
    assert table.values and set(table.values) == set(table.param_sources) == set(table.units)
    for k, src in table.param_sources.items():
        assert src in table.sources, k
        if src == "assumed":
            assert table.notes.get(k), f"{k}: an assumed value needs a note saying why"
    assert np.asarray(table["B_nm_per_unit"]).shape == (3, 7)


def test_plant_kinematics_and_faults(table) -> None:
    """Quaternion integration = d gamma/dt = R(gamma) omega; lock holds, off gives no moment."""
    p = RLVAttitudePlant(table, seed=3, exact=True)
    p.q = np.array([1.0, 0.0, 0.0, 0.0])
    p.omega = np.array([0.02, 0.05, -0.01])
    g0 = p.gamma.copy()
    p.step(None, 0)
    p.step(None, 10_000)                           # 10 ms free motion
    rate = euler_rate_matrix(0.5 * (g0 + p.gamma)) @ p.omega
    np.testing.assert_allclose((p.gamma - g0) / 0.01, rate, rtol=2e-3, atol=1e-6)
    # lock: the left elevon stays where it jammed whatever it is commanded
    p.set_actuator_fault(0, "lock", 0.1)
    u = np.full(7, 0.3)
    for k in range(2, 60):
        s = p.step(PlantCommand(k * 10_000, u), k * 10_000)
    assert p.delta[0] == pytest.approx(0.1)
    assert p.delta[1] == pytest.approx(0.3, abs=1e-3)       # healthy one followed
    assert abs(s.u_measured[0] - 0.1) < 0.01
    # off: no moment from it (truth torque = the others' only)
    p.clear_faults()
    p.set_actuator_fault(5, "off")
    tau = p.effective_b() @ p.delta
    assert tau[1] == pytest.approx((p.B[:, :5] @ p.delta[:5])[1])
    with pytest.raises(ValueError):
        p.set_actuator_fault(0, "effectiveness", 1.5)


def test_plant_is_seeded_and_perturbed(table) -> None:
    a, b = RLVAttitudePlant(table, seed=5), RLVAttitudePlant(table, seed=5)
    c = RLVAttitudePlant(table, seed=6)
    np.testing.assert_array_equal(a.B, b.B)
    assert not np.allclose(a.B, c.B)
    n = RLVAttitudePlant(table, seed=5, exact=True)
    np.testing.assert_array_equal(n.B, np.asarray(table["B_nm_per_unit"]))
    np.testing.assert_array_equal(a.step(None, 0).y, b.step(None, 0).y)


def test_allocation_keeps_the_commanded_direction(table) -> None:
    """tau = sigma(tau_c) tau_c: outside the set the achieved torque is parallel to the command
    and on the boundary (sigma = 1/a); inside it is the command."""
    st = DFTCAttitudeStack.from_table(table)
    lo, hi = st.u_min, st.u_max
    for tau_c in (np.array([2e5, -3e5, 1e5]), np.array([9e5, 2.4e6, -4e5])):
        d = tau_c / np.linalg.norm(tau_c)
        s_star = st.attainable_nm(d, lo, hi)
        a = np.linalg.norm(tau_c) / s_star
        u = st._allocate(tau_c * min(1.0, 1.0 / a), lo, hi, np.ones(3))
        tau = st.B @ u
        assert np.all(u <= hi + 1e-9) and np.all(u >= lo - 1e-9)
        np.testing.assert_allclose(tau, tau_c * min(1.0, 1.0 / a), rtol=2e-3,
                                   atol=1e-3 * np.linalg.norm(tau_c))
    assert a > 1.0                                  # the second one was outside


def test_failure_leaves_40_percent_of_the_authority(runs) -> None:
    auth = runs["failed_dftc"]["authority"]
    assert 0.35 <= auth["ratio"] <= 0.45, auth


def test_without_cutback_the_loop_diverges_with_dftc_it_settles(runs, table) -> None:
    tol = math.degrees(float(table["scn_settle_tol_rad"]))
    b = s0.response_metrics(runs["failed_baseline"], tol)
    f = s0.response_metrics(runs["failed_dftc"], tol)
    # baseline: saturated PI outer loop winds up, the vehicle tumbles (error never settles)
    assert b["overshoot_theta_deg"] > 20.0, b
    assert b["max_err_deg"] > 90.0 and not math.isfinite(b["settle_s"]), b
    assert b["last10_err_max_deg"] > 30.0, b
    # DFTC: cutback engaged, small overshoot, settled within 1 deg and stays there
    assert f["k_eff_min"] < 0.5 and f["depth_eff_max"] > 1.0, f
    assert f["overshoot_theta_deg"] < 10.0, f
    assert math.isfinite(f["settle_s"]) and f["settle_s"] < 12.0, f
    assert f["last10_err_max_deg"] < 0.5, f
    assert not f["aborted"], f


@pytest.mark.parametrize("seed", [1, 2])
def test_cutback_result_holds_on_other_seeds(table, seed) -> None:
    """Other perturbed plants and noise (25 s runs): same verdict, same 40 %."""
    b = s0.simulate(table, ftc=False, fail=True, duration_s=25.0, seed=seed)
    f = s0.simulate(table, ftc=True, fail=True, duration_s=25.0, seed=seed)
    assert 0.35 <= f["authority"]["ratio"] <= 0.45, f["authority"]
    mb, mf = s0.response_metrics(b), s0.response_metrics(f)
    assert mb["max_err_deg"] > 90.0 and not math.isfinite(mb["settle_s"]), mb
    assert math.isfinite(mf["settle_s"]) and mf["settle_s"] < 12.0, mf
    assert mf["last10_err_max_deg"] < 0.5 and mf["overshoot_theta_deg"] < 10.0, mf


def test_dftc_changes_nothing_when_healthy(runs) -> None:
    h0, h1 = runs["healthy_baseline"]["log"], runs["healthy_dftc"]["log"]
    assert float(np.min(h1["k_eff"])) == 1.0
    np.testing.assert_allclose(h1["theta_rad"], h0["theta_rad"], atol=1e-12)
    m = s0.response_metrics(runs["healthy_dftc"])
    assert m["overshoot_theta_deg"] < 8.0 and m["final_err_deg"] < 0.2, m


def test_abort_fires_only_when_the_set_cannot_do_the_manoeuvre(runs, table) -> None:
    thr = float(table["tmin_abort_s"])
    # achievable: healthy step [30, 60] deg, failed manoeuvre M, healthy M: no abort
    for key in ("abort_healthy", "failed_dftc", "healthy_dftc"):
        assert runs[key]["abort_time_s"] is None, key
    # not achievable: the same step with the left elevon jammed
    ab = runs["abort_failed"]
    t = ab["log"]["t_s"]
    assert ab["abort_time_s"] is not None
    assert ab["t_start_s"] < ab["abort_time_s"] < ab["t_start_s"] + 2.0
    assert np.all(ab["log"]["t_min_s"][t <= ab["t_start_s"]] <= thr)      # not before
    over = t[(ab["log"]["t_min_s"] > thr)]
    assert over.size and over[0] <= ab["abort_time_s"]
    # the rest-to-rest minimum time of the step on the failed set is over the threshold,
    # on the healthy set under it (T_min at the manoeuvre start, before anything moved)
    j = np.diag(DFTCAttitudeStack.from_table(table).J)
    e = np.asarray(table["scn_big_step_rad"], dtype=float)
    auth = ab["authority"]
    t_rr = [2.0 * math.sqrt(np.linalg.norm(j * e) / s) for s in (auth["s_healthy_nm"], auth["s_failed_nm"])]
    assert t_rr[0] < thr < t_rr[1], t_rr
    # after the abort the attitude is held: error settles around the held attitude
    m = s0.response_metrics(ab)
    assert m["final_err_deg"] < 1.0, m


def test_effector_monitor_flags_only_the_jammed_elevon(table) -> None:
    r = s0.simulate(table, ftc=True, fail=True, duration_s=7.0, seed=1)
    assert r["status"]["n_stuck"] == 1.0
    assert r["status"]["stuck_mask"] == 1.0              # bit 0 = elevon_L


def test_effector_monitor_quiet_when_healthy(runs) -> None:
    for key in ("healthy_dftc", "abort_healthy"):     # incl. a step that saturates every surface
        assert runs[key]["status"]["n_stuck"] == 0.0, key


def test_plot_and_metrics_written(runs, table, tmp_path) -> None:
    r = dict(runs)
    r["failed_dftc_preferred"] = r["failed_dftc_min_time"] = r["failed_dftc"]
    png = tmp_path / "s000.png"
    s0._plot(r, table, png)
    assert png.stat().st_size > 20_000
