"""The battery acceptance flights and the battery plan steps / scorer (ftcstack/harness/scenario/).

Three long closed-loop flights (each its own test, ~1.5-3 min wall, ``slow``):

a. ``hexa_circle_endurance`` (Theilliol, Zhang, Chamseddine et al., "Fault-Tolerant Control Methods
   Design: Applications to UAVs Testbed", battery PHM): hexarotor, circle r = 500 m at 20 m, fresh full
   4S 6200 mAh pack flown until the TRUE loaded terminal voltage reaches the cut-off, the EKF
   started 20 % low (BAT_SOC_INIT 0.8) and the power module reading the current 5 % high from
   boot: EKF SoC error < 0.03 after 60 s, coulomb counting stays off and drifts with the gain
   error, every endurance prediction from 25 % of the flight on within 5 % of the true
   endurance (takeoff -> cut-off); the curve at 10 % steps is printed.
b. the same mission with an aged pack (true SoH 0.8), no sensor error: SoH recognised within
   0.05 by the end of the flight, and the endurance predicted at half the flight shortened
   against a new pack's true endurance on the same mission by about the SoH ratio. The new
   pack's endurance is that of a new ``vehicles.battery.LipoPack`` replaying the flight's true
   electrical power profile (repeated) until its loaded voltage reaches the cut-off: flight (a)
   is not needed in the same process. The prediction's own accuracy at 50 % is printed.
c. ``x8_patrol_until_failsafe``: X8 square patrol 150 m north of home with a 60 % pack; the
   remaining-flight-time failsafe returns it, it lands at home (< 2 m) with the true and the
   estimated SoC above the critical level; no failsafe during the climb or in the first
   COM_FLTT_ARM_S; the timeline is printed.

The fast tests check the plan grammar, the circle / patrol geometry on a short flight and the
battery scorer on a synthetic log whose answers are known.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from ftcstack.config import ConfigError
from ftcstack.params import ParamStore
from ftcstack.harness.scenario import (battery_metrics, load_scenario, run_scenario,
                               scenario_path)

HEXA = "hexa_circle_endurance"
X8 = "x8_patrol_until_failsafe"


def _variant(tmp_path: Path, name: str, edit) -> Path:  # noqa: ANN001 - edit(dict) -> None
    """A copy of a shipped scenario with ``edit`` applied to its YAML mapping."""
    data = yaml.safe_load(scenario_path(name).read_text())
    edit(data)
    p = tmp_path / f"{data['name']}.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _curve_text(b: dict) -> str:
    rows = ["  fraction  error [% of E]  predicted FE [s]  t [s]"]
    for f, err, fe, t in b["endurance_curve"]:
        e = "   n/a" if err is None else f"{100 * err:+6.2f}"
        rows.append(f"  {100 * f:5.0f} %   {e}          {fe if fe is not None else math.nan:8.1f}"
                    f"     {t:7.1f}")
    return "\n".join(rows)


def new_pack_endurance_s(cols: dict[str, np.ndarray], battery_config, t_takeoff_s: float,  # noqa: ANN001
                         t_end_s: float, v_cut_v: float, period_from_s: float) -> float:
    """True endurance of a NEW pack (SoH 1, full) flying the logged flight: the logged true
    electrical power V I is drawn from a ``LipoPack`` at constant power per log row (I from
    V = v0 - R I, P = V I); past ``t_end_s`` the rows from ``period_from_s`` to ``t_end_s`` are
    repeated. Returns takeoff -> the first airborne instant V < ``v_cut_v`` (s)."""
    from vehicles.battery import LipoPack
    pack = LipoPack(battery_config, initial_soc=1.0, soh=1.0, cycles=0)
    t = cols["t_s"]
    power = cols["truth.battery_v"] * cols["truth.battery_a"]
    air = cols["truth.on_ground"] < 0.5
    k_end = int(np.searchsorted(t, t_end_s))
    k_rep = int(np.searchsorted(t, period_from_s))
    dt = float(np.median(np.diff(t)))
    k, now = 0, float(t[0])
    for _ in range(10 * len(t)):
        j = k if k < k_end else k_rep + (k - k_end) % (k_end - k_rep)
        p_w = max(float(power[j]), 0.0)
        v0, r = pack.affine()
        disc = v0 * v0 - 4.0 * r * p_w
        if disc < 0.0:                            # the power is no longer deliverable
            return now - t_takeoff_s
        i = (v0 - math.sqrt(disc)) / (2.0 * r) if r > 0 else p_w / v0
        if (air[j] or k >= k_end) and now >= t_takeoff_s and v0 - r * i < v_cut_v:
            return now - t_takeoff_s
        pack.step(i, dt)
        k += 1
        now += dt
    return math.nan


# ----------------------------------------------------------------------------- fast: grammar


def _plan_file(tmp_path: Path, step: str) -> Path:
    p = tmp_path / "plan.yaml"
    p.write_text(textwrap.dedent(f"""\
        name: plan
        airframe: quad_x4
        plan:
          - {{do: takeoff, altitude_m: 5}}
          - {step}
        """))
    return p


@pytest.mark.parametrize("step, field, message", [
    ("{do: circle, speed_m_s: 2, laps: 1}", "plan[1].radius_m", "missing (a 'circle' step needs radius_m)"),
    ("{do: circle, radius_m: 10}", "plan[1].laps", "expected either laps: N or until: cutoff|failsafe"),
    ("{do: patrol, side_m: 10, laps: 2, until: failsafe}", "plan[1].laps", "got both"),
    ("{do: patrol, side_m: 10, until: empty}", "plan[1].until", "expected one of 'cutoff', 'failsafe'"),
    ("{do: goto, ne_m: [1, 1], laps: 2}", "plan[1].laps", "only on a circle or patrol step"),
    ("{do: circle, radius_m: 10, laps: 0}", "plan[1].laps", "expected an integer"),
])
def test_loop_step_grammar_errors(tmp_path: Path, step: str, field: str, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario(_plan_file(tmp_path, step))
    text = str(err.value)
    assert f"field '{field}'" in text and message in text, text
    assert "\n" not in text


def test_shipped_battery_scenarios_load_with_their_settings() -> None:
    hexa = load_scenario(HEXA)
    assert hexa.airframe.battery.capacity_mah == 6200.0
    assert hexa.params["COM_LOW_BAT_ACT"] == 0 and hexa.params["COM_FLTT_LOW_ACT"] == 0
    step = hexa.config.plan[1]
    assert (step.do, step.radius_m, step.altitude_m, step.until) == ("circle", 500.0, 20.0, "cutoff")
    # one lap ~ 20 min (the speed's rationale in the file): an orbit at constant speed
    lap_s = step.lap_length_m() / step.speed_m_s
    assert 1150.0 < lap_s < 1250.0, lap_s
    assert step.lap_length_m() == pytest.approx(2 * math.pi * 500.0)
    x8 = load_scenario(X8)
    assert x8.params["COM_FLTT_LOW_ACT"] == 3
    assert x8.config.world.battery.initial_soc == 0.6
    assert x8.config.plan[1].do == "patrol" and x8.config.plan[1].until == "failsafe"


@pytest.mark.slow
def test_circle_and_patrol_fly_their_geometry(tmp_path: Path) -> None:
    """A small circle (1 lap) and a square patrol (2 laps) on the quad: the setpoint path is
    the circle within 1 % of the radius (an orbit), the vehicle follows it, the
    patrol flies its corners around the given centre and the plan completes."""
    p = tmp_path / "loops.yaml"
    p.write_text(textwrap.dedent("""\
        name: loops
        airframe: quad_x4
        seed: 2
        plan:
          - {do: takeoff, altitude_m: 5}
          - {do: circle, radius_m: 12, speed_m_s: 3, altitude_m: 6, laps: 1}
          - {do: patrol, side_m: 6, speed_m_s: 2, centre_ne_m: [0, 10], laps: 2}
          - {do: land}
        expect: {must_land: true, must_complete: true}
        max_time_s: 200
        """))
    r = run_scenario(p)
    assert r.passed, r.summary()
    c = r.log.as_dict()
    t = c["t_s"]
    circle, patrol = r.metrics["steps"][1], r.metrics["steps"][2]
    start = np.searchsorted(t, circle["t_start_s"])
    n0, e0 = c["truth.pos_n_m"][start], c["truth.pos_e_m"][start]
    sel = (t > circle["t_start_s"] + 0.5) & (t < circle["t_end_s"])
    # the setpoint path (estimate frame) about its own centre: the orbit, within 1 % of r
    # centre by a least-squares circle fit (Kasa): 2 n cn + 2 e ce + k = n^2 + e^2
    spn, spe = c["sp.pos_n_m"][sel], c["sp.pos_e_m"][sel]
    sol = np.linalg.lstsq(np.column_stack([2 * spn, 2 * spe, np.ones_like(spn)]),
                          spn ** 2 + spe ** 2, rcond=None)[0]
    cn, ce = float(sol[0]), float(sol[1])
    assert math.hypot(cn - (n0 + 12.0), ce - e0) < 0.3         # start point + r north
    sp_r = np.hypot(c["sp.pos_n_m"][sel] - cn, c["sp.pos_e_m"][sel] - ce)
    assert sp_r.max() < 12.0 * 1.01 and sp_r.min() > 12.0 * 0.99, (sp_r.min(), sp_r.max())
    true_r = np.hypot(c["truth.pos_n_m"][sel] - cn, c["truth.pos_e_m"][sel] - ce)
    assert np.max(np.abs(true_r - 12.0)) < 1.0
    # the whole circle was flown: bearings from the centre cover 360 degrees
    bearing = np.unwrap(np.arctan2(c["truth.pos_e_m"][sel] - ce, c["truth.pos_n_m"][sel] - cn))
    assert abs(bearing[-1] - bearing[0]) > 1.95 * math.pi
    assert -(c["sp.pos_d_m"][sel]).min() > 5.9
    sel = (t > patrol["t_start_s"] + 8.0) & (t < patrol["t_end_s"])
    n, e = c["truth.pos_n_m"][sel] - n0, c["truth.pos_e_m"][sel] - e0
    assert n.min() > -3.6 and n.max() < 3.6 and e.min() > 6.4 and e.max() < 13.6
    assert n.max() > 2.5 and n.min() < -2.5 and e.max() > 12.5 and e.min() < 7.5


def test_battery_metrics_on_a_known_log() -> None:
    """The scorer on a synthetic log: takeoff at 10 s, true cut-off at 810 s (E = 800 s), the
    remaining time predicted 2 % long, coulomb counting 0.2 low plus 5 % of the drawn charge."""
    t = np.arange(0.0, 1000.0, 0.5)
    air = (t >= 10.0) & (t < 900.0)
    soc = np.clip(1.0 - 0.001 * np.maximum(t - 10.0, 0.0), 0.0, 1.0)
    cols = {
        "t_s": t, "truth.on_ground": (~air).astype(float),
        "truth.battery_v": 15.0 - (t - 10.0) / 800.0, "truth.battery_a": np.full_like(t, 10.0),
        "truth.battery_soc": soc, "truth.battery_soh": np.full_like(t, 0.8),
        "bat.soc": soc + 0.01, "bat.soc_cc": 0.8 - 1.05 * (1.0 - soc),
        "bat.rmt_s": 1.02 * (810.0 - t), "bat.fe_s": (t - 10.0) + 1.02 * (810.0 - t),
        "bat.soh": np.full_like(t, 0.83), "bat.r_int": np.full_like(t, 0.03),
        "bat.eod_soc": np.full_like(t, 0.1), "bat.warning": np.zeros_like(t),
        "truth.pos_n_m": np.where(air, 50.0, 1.0), "truth.pos_e_m": np.zeros_like(t),
    }
    events = [(5.0, "Takeoff"), (700.0, "Remaining flight time low: 90 s left, 60 s to return "
                                        "and land + 90 s reserve: Return"),
              (700.1, "Returning to launch"), (880.0, "Landing")]
    b = battery_metrics(cols, events, v_cut_v=14.0, crit_thr=0.07)
    assert b["takeoff_s"] == 10.0 and b["touchdown_s"] == 900.0
    assert b["cutoff_s"] == pytest.approx(810.5) and b["true_endurance_s"] == pytest.approx(800.5)
    assert b["soc_error_max"] == pytest.approx(0.01)
    assert b["soc_cc_drift"] == pytest.approx(0.05, abs=1e-6)
    assert b["soc_cc_error_end"] == pytest.approx(0.2 + 0.05 * (1.0 - soc[np.searchsorted(t, 810.5)]), abs=1e-6)
    # error (t + rmt - t_cut) / E is largest at 25 %: 0.02 (810 - t) - 0.5, over E
    t25 = 10.0 + 0.25 * 800.5
    assert b["endurance_error_max"] == pytest.approx((0.02 * (810.0 - t25) - 0.5) / 800.5, rel=0.02)
    assert [f for f, *_ in b["endurance_curve"]] == pytest.approx([0.1 * k for k in range(1, 11)])
    assert b["soh_end"] == 0.83 and b["soh_error_end"] == pytest.approx(0.03)
    assert b["failsafe_kind"] == "flight_time" and b["failsafe_s"] == 700.0
    assert b["critical_soc"] == pytest.approx(0.1 + 0.07 * 0.9)
    assert b["touchdown_home_m"] == pytest.approx(0.0)
    assert [text for _, text in b["events"]] == [e for _, e in events[1:]]
    cols["truth.battery_v"] = np.full_like(t, 15.0)              # never reaches the cut-off
    b = battery_metrics(cols, events[:1], v_cut_v=14.0, crit_thr=0.07)
    assert math.isnan(b["cutoff_s"]) and math.isnan(b["endurance_error_max"])
    assert b["failsafe_kind"] == "none"


# ----------------------------------------------------------------------------- the flights


@pytest.mark.slow
def test_a_hexa_circle_soc_ekf_coulomb_and_endurance() -> None:
    r = run_scenario(HEXA)
    b = r.metrics["battery"]
    print("\n" + r.summary())
    print(f"flight (a) wall time {r.wall_time_s:.1f} s for {r.sim_time_s:.0f} s simulated")
    print("endurance prediction error vs fraction of the flight (a):\n" + _curve_text(b))
    assert r.metrics["completed"] and r.metrics["landed"], r.summary()
    e_true = b["true_endurance_s"]
    assert e_true is not None and 1200.0 < e_true < 1800.0, e_true      # ~20+ min to the cut-off
    assert b["failsafe_kind"] == "none"
    # EKF from a 20 % wrong start, through a 5 % current gain error
    assert b["soc_error_max"] < 0.03, b["soc_error_max"]
    # coulomb counting from the same start stays off, and drifts further with the gain error
    c = r.log.as_dict()
    t = c["t_s"]
    cc_err = c["truth.battery_soc"] - c["bat.soc_cc"]
    after = (t > 60.0) & (t <= b["cutoff_s"])
    assert np.min(cc_err[after]) > 0.19
    assert b["soc_cc_error_end"] > 0.2 + 0.03, b["soc_cc_error_end"]
    assert 0.03 < b["soc_cc_drift"] < 0.08, b["soc_cc_drift"]   # 5 % + the module's own +-1 % gain
    # endurance prediction from a quarter of the flight on
    assert b["endurance_error_max"] < 0.05, _curve_text(b)
    assert r.passed, r.summary()


@pytest.mark.slow
def test_b_aged_pack_recognised_and_its_endurance_shortened(tmp_path: Path) -> None:
    def aged(d: dict) -> None:
        d["name"] = "hexa_circle_endurance_aged"
        d["world"] = {"battery": {"initial_soc": 1.0, "soh": 0.8}}
        d["faults"] = []
        d["params"] = {k: v for k, v in d["params"].items() if k != "BAT_SOC_INIT"}
        d["expect"] = {"max_soh_error": 0.05, "battery_failsafe": "none", "must_land": True,
                       "must_complete": True}

    r = run_scenario(_variant(tmp_path, HEXA, aged))
    b = r.metrics["battery"]
    print("\n" + r.summary())
    print(f"flight (b) wall time {r.wall_time_s:.1f} s for {r.sim_time_s:.0f} s simulated")
    print("endurance prediction error vs fraction of the flight (b):\n" + _curve_text(b))
    assert r.metrics["completed"] and r.metrics["landed"], r.summary()
    assert b["soh_true"] == pytest.approx(0.8, abs=1e-6)
    assert abs(b["soh_end"] - 0.8) < 0.05, b["soh_end"]
    e_aged = b["true_endurance_s"]
    f50 = next(row for row in b["endurance_curve"] if row[0] == 0.5)
    fe50, err50 = f50[2], f50[1]
    sc = load_scenario(HEXA)
    e_new = new_pack_endurance_s(r.log.as_dict(), sc.airframe.battery, b["takeoff_s"], b["cutoff_s"],
                                 b["v_cut_v"], b["takeoff_s"] + 60.0)
    print(f"aged pack: true endurance {e_aged:.0f} s; new pack on the same mission (replay) "
          f"{e_new:.0f} s; true ratio {e_aged / e_new:.3f}; predicted FE at 50 % {fe50:.0f} s "
          f"(error {100 * err50:+.1f} % of its own true endurance), ratio to the new pack "
          f"{fe50 / e_new:.3f}; SoH {b['soh_end']:.3f}, R_int {1000 * b['r_int_end_ohm']:.1f} mOhm")
    # the prediction's own accuracy is printed, not asserted (the requirement: recognised within 0.05,
    # prediction shortened accordingly): the aged pack (R x 1.6) first reaches the cut-off at a
    # leg's stop-and-go current surge on the flat middle of the OCV curve (true ratio ~0.53),
    # which the mean + 1.5 sigma load of the prediction does not foresee.
    # shortened by about the SoH ratio (0.8; the aged pack's higher resistance shortens it more)
    assert 0.62 < fe50 / e_new < 0.85, fe50 / e_new
    assert fe50 < e_new - 0.1 * e_new
    assert r.passed, r.summary()


@pytest.mark.slow
def test_c_x8_patrol_returns_on_the_flight_time_failsafe() -> None:
    r = run_scenario(X8)
    b = r.metrics["battery"]
    sc = load_scenario(X8)
    params = ParamStore()
    for k, v in sc.params.items():
        params.set(k, v)
    steps = r.metrics["steps"]
    print("\n" + r.summary())
    print(f"flight (c) wall time {r.wall_time_s:.1f} s for {r.sim_time_s:.0f} s simulated")
    print("timeline (c):")
    print(f"  {b['takeoff_s']:8.2f} s  lift-off")
    print(f"  {steps[0]['t_end_s']:8.2f} s  takeoff climb done (hover)")
    for te, text in r.events:
        if text.startswith(("Battery", "Remaining", "Returning", "Landing", "Mission", "Disarm")):
            print(f"  {te:8.2f} s  {text}")
    print(f"  {b['touchdown_s']:8.2f} s  touchdown {b['touchdown_home_m']:.2f} m from home, SoC truth "
          f"{b['touchdown_soc_true']:.3f} estimate {b['touchdown_soc_est']:.3f} (critical level "
          f"{b['critical_soc']:.3f}, eod_soc {b['eod_soc_flight']:.3f})")
    assert r.metrics["landed"] and r.metrics["completed"], r.summary()
    assert b["failsafe_kind"] == "flight_time", b["events"]
    fired = [te for te, text in r.events if text.startswith("Remaining flight time low")]
    assert len(fired) == 1 and fired[0] == b["failsafe_s"]
    assert any(text == "Returning to launch" and 0.0 <= te - fired[0] < 0.1 for te, text in r.events)
    # never during the takeoff: after the climb and after COM_FLTT_ARM_S
    assert fired[0] > steps[0]["t_end_s"]
    assert b["failsafe_after_takeoff_s"] > params["COM_FLTT_ARM_S"]
    # it was patrolling when it fired (at least one lap flown), home at the end
    assert fired[0] > steps[1]["t_start_s"] + 60.0
    assert b["touchdown_home_m"] < 2.0
    assert b["touchdown_soc_true"] > b["critical_soc"] and b["touchdown_soc_est"] > b["critical_soc"]
    assert b["warning_max"] < 2                                 # critical never reported in flight
    assert r.passed, r.summary()
