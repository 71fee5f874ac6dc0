"""Scenarios (ftcstack/harness/scenario/): the loader and its errors, the scorer on synthetic traces
whose answer is known, ``ftcstack scenario`` / ``ftcstack campaign`` on a short scenario, and
the fault acceptance scenarios (configs/scenarios, every seed each file lists)."""

from __future__ import annotations

import csv
import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ftcstack.apps.cli import main
from ftcstack.config import ConfigError
from ftcstack.harness.flightlog import read_log
from ftcstack.harness.scenario import (SENSOR_NAMES, ExpectConfig, ScenarioTrace, deviation_metrics,
                               evaluate, false_alarms, list_scenarios, load_scenario, parse_seeds,
                               run_scenario, score_faults, touchdown_speed)
from vehicles.faults import FaultSpec

GOOD = """\
name: tiny
airframe: quad_x4
seed: 3
plan:
  - {do: takeoff, altitude_m: 3}
  - {do: hold, duration_s: 3}
  - {do: land}
faults:
  - {target: motor, instance: 2, kind: effectiveness, value: 0.8, at_s: 1, relative_to: hover}
expect:
  max_tilt_deg: 30
  must_land: true
  must_complete: true
max_time_s: 40
"""


def _write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


# ----------------------------------------------------------------------------- loader


def test_shipped_scenarios_load() -> None:
    names = list_scenarios()
    assert len(names) >= 12
    for name in names:
        sc = load_scenario(name)
        assert sc.config.name == name, f"{name}: name field differs from the file name"
        assert sc.config.plan[0].do == "takeoff"


def test_good_file_loads_with_overrides(tmp_path: Path) -> None:
    p = _write(tmp_path, GOOD + "overrides: {esc_telemetry: false, rotors.1.beta: 0.9}\n"
                                "params: {MPC_XY_CRUISE: 3.0}\n")
    sc = load_scenario(p)
    assert sc.airframe.sensors.esc_telemetry is False
    assert sc.airframe.rotors[1].beta == 0.9 and sc.airframe.rotors[0].beta != 0.9
    assert sc.params == {"MPC_XY_CRUISE": 3.0}
    f = sc.config.faults[0]
    spec = f.to_spec(7.5)
    assert (spec.start_s, spec.instance, spec.value, spec.duration_s) == (8.5, 2, 0.8, math.inf)


BAD = [
    ("faults:\n  - {target: motor, kind: explode, at_s: 1}\n", "faults[0].kind",
     "expected one of effectiveness, intermittent, off, prop_damage, stuck (for motor), got 'explode'"),
    ("faults:\n  - {target: rotor, kind: 'off', at_s: 1}\n", "faults[0].target", "got 'rotor'"),
    ("faults:\n  - {target: motor, instance: 5, kind: 'off', at_s: 1}\n", "faults[0].instance",
     "motor number 1..4"),
    ("faults:\n  - {target: motor, kind: effectiveness, value: 1.5, at_s: 1}\n", "faults[0].value",
     "must be in [0, 1]"),
    ("faults:\n  - {target: gyro, kind: bias_step, vector: [1, 2], at_s: 1}\n", "faults[0].vector",
     "expected a list of 3 items"),
    ("faults:\n  - {target: motor, kind: 'off', at_s: 1, relative_to: takeoff}\n",
     "faults[0].relative_to", "expected one of 'boot', 'hover'"),
    ("faults:\n  - {target: motor, kind: 'off'}\n", "faults[0].at_s", "missing"),
    ("expect: {max_alt_dev_m: -1}\n", "expect.max_alt_dev_m", "expected a number in [0.0, 10000.0]"),
    ("expect: {isolated_sensors: [lidar]}\n", "expect.isolated_sensors[0]", "got 'lidar'"),
    ("expect: {must_lnd: true}\n", "expect.must_lnd", "unknown field"),
    ("overrides: {esc_telemetry: maybe}\n", "overrides.esc_telemetry", "expected true or false"),
    ("overrides: {rotors.9.beta: 1}\n", "overrides.rotors.9.beta", "no such airframe field"),
    ("params: {NOPE_PARAM: 1}\n", "params.NOPE_PARAM", "NOPE_PARAM"),
    ("world: {wind: {turbulence_std_m_s: -1}}\n", "world.wind.turbulence_std_m_s", "got -1"),
    ("fualts: []\n", "fualts", "unknown field"),
]


@pytest.mark.parametrize("extra,field,message", BAD, ids=[b[1] for b in BAD])
def test_bad_field_is_one_clear_line(tmp_path: Path, extra: str, field: str, message: str) -> None:
    base = GOOD.split("faults:")[0] if extra.startswith("faults:") else GOOD
    if extra.startswith("expect:"):
        base = GOOD.split("expect:")[0] + "max_time_s: 40\n"
    p = _write(tmp_path, base + extra)
    with pytest.raises(ConfigError) as err:
        load_scenario(p)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{p}: field '{field}': "), text
    assert message in text, text


@pytest.mark.parametrize("plan,field,message", [
    ("  - {do: hold, duration_s: 3}\n", "plan[0].do", "must be 'takeoff'"),
    ("  - {do: takeoff, altitude_m: 3}\n  - {do: hold}\n", "plan[1].duration_s", "missing"),
    ("  - {do: takeoff, altitude_m: 3}\n  - {do: fly}\n", "plan[1].do", "got 'fly'"),
    ("  - {do: takeoff, altitude_m: 3}\n  - {do: goto, ne_m: [1, 2, 3]}\n", "plan[1].ne_m",
     "expected a list of 2 items"),
])
def test_bad_plan_step(tmp_path: Path, plan: str, field: str, message: str) -> None:
    p = _write(tmp_path, "name: x\nairframe: quad_x4\nplan:\n" + plan)
    with pytest.raises(ConfigError) as err:
        load_scenario(p)
    assert str(err.value).startswith(f"{p}: field '{field}': ") and message in str(err.value)


def test_malformed_yaml_and_cli_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    p = _write(tmp_path, "name: x\nplan: [\n")
    with pytest.raises(ConfigError, match="malformed YAML at line"):
        load_scenario(p)
    bad = _write(tmp_path, GOOD.replace("kind: effectiveness", "kind: explode"), "bad.yaml")
    assert main(["scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "field 'faults[0].kind'" in err[0] and "got 'explode'" in err[0]
    assert main(["campaign", str(bad), "--seeds", "1-2", "--out", str(tmp_path / "c")]) == 2
    assert main(["campaign", str(p), "--seeds", "5-1", "--out", str(tmp_path / "c")]) == 2


def test_parse_seeds() -> None:
    assert parse_seeds("1-5") == [1, 2, 3, 4, 5]
    assert parse_seeds("3") == [3]
    assert parse_seeds("1-2,7") == [1, 2, 7]
    for bad in ("5-1", "a", "1-", "-3"):
        with pytest.raises(ValueError):
            parse_seeds(bad)


# ----------------------------------------------------------------------------- scorer

DT = 0.004


def _trace(t_end: float = 20.0, n: int = 4) -> ScenarioTrace:
    t = np.arange(0.0, t_end, DT) + DT
    k = len(t)
    return ScenarioTrace(t, np.zeros(k, bool), np.zeros((k, n), bool),
                         np.zeros((k, len(SENSOR_NAMES)), bool), np.ones((k, n)),
                         np.full((k, n), 0.01), np.ones((k, n)))


def _span(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a - 1e-9) & (t < b - 1e-9)


def test_scorer_detection_delay_false_alarms_and_estimate() -> None:
    tr = _trace()
    t = tr.t_s
    gyro, gps = SENSOR_NAMES.index("gyro"), SENSOR_NAMES.index("gps")
    tr.detected[_span(t, 2.0, 2.2)] = True                  # nothing active: false 'detected'
    tr.detected[_span(t, 5.0, 5.1)] = True                  # motor 3 blamed, nothing active
    tr.iso_act[_span(t, 5.0, 5.1), 2] = True
    tr.detected[_span(t, 10.1, 20.0)] = True                # the real fault: motor 1 off at 10 s
    tr.iso_act[_span(t, 10.3, 20.0), 0] = True
    tr.iso_sen[_span(t, 15.0, 15.5), gps] = True            # wrong unit while a fault is active
    tr.iso_sen[_span(t, 14.0, 14.2), gyro] = True           # 1 s after the gyro fault: legit
    tr.iso_sen[_span(t, 16.0, 16.2), gyro] = True           # 3 s after it ended: false
    ramp = _span(t, 10.5, 11.0)
    tr.eff[ramp, 0] = np.linspace(1.0, 0.02, ramp.sum())
    tr.eff[t >= 11.0, 0] = 0.02
    tr.eff[_span(t, 11.5, 11.504), 0] = 0.2                # one outlier, then settled
    faults = [FaultSpec("motor", "off", instance=1, start_s=10.0),
              FaultSpec("gyro", "bias_step", vector=(0.05, 0, 0), start_s=12.0, duration_s=1.0)]
    alarms = false_alarms(tr, faults)
    assert [(round(a, 3), u) for a, u in alarms] == [
        (2.0, "detected"), (5.0, "detected"), (5.0, "motor3"), (15.0, "gps"), (16.0, "gyro")]
    motor, gyro_o = score_faults(tr, faults, window_end_s=20.0, tol=0.05)
    assert motor.isolation_delay_s == pytest.approx(0.3, abs=DT + 1e-9)
    assert motor.detection_delay_s == pytest.approx(0.1, abs=DT + 1e-9)
    assert motor.true_effectiveness == 0.0
    assert motor.estimate_error == pytest.approx(0.02)
    assert motor.estimate_settle_s == pytest.approx(1.504, abs=DT + 1e-9)
    assert gyro_o.isolation_delay_s == pytest.approx(2.0, abs=DT + 1e-9)   # first at 14.0 s
    assert gyro_o.true_effectiveness is None
    # a fault never isolated, an estimate never settled
    tr2 = _trace()
    tr2.eff[:, 1] = np.where(tr2.t_s > 10.0, 0.7, 1.0)
    (o,) = score_faults(tr2, [FaultSpec("motor", "effectiveness", instance=2, value=0.5, start_s=10.0)],
                        20.0)
    assert o.isolation_delay_s is None and o.estimate_settle_s is None
    assert o.estimate_error == pytest.approx(0.2)


def _hover_cols(t_end: float = 20.0) -> dict[str, np.ndarray]:
    t = np.arange(0.0, t_end, 0.02)
    k = len(t)
    z = np.zeros(k)
    cols = {"t_s": t, "truth.on_ground": z.copy()}
    for a, sp in zip("ned", (0.0, 0.0, -10.0)):
        cols[f"sp.pos_{a}_m"] = np.full(k, sp)
    cols["truth.pos_n_m"] = np.where(t < 10.0, 0.3, 0.3 + np.clip(t - 10.0, 0, 1.0))
    cols["truth.pos_e_m"] = z.copy()
    cols["truth.pos_d_m"] = np.where(t < 10.0, -10.0, -10.4)
    cols["truth.roll_rad"] = np.where(t < 10.0, 0.0, np.radians(3.0))
    cols["truth.pitch_rad"] = z.copy()
    cols["truth.yaw_rad"] = np.where(t < 10.0, np.radians(179.0), np.radians(-171.0))  # 10 deg across +-pi
    return cols


def test_deviation_metrics_known_answer() -> None:
    cols = _hover_cols()
    d = deviation_metrics(cols, 10.0, 15.0)
    assert d["pos_dev_m"] == pytest.approx(1.0, abs=1e-6)      # the 0.3 m standing offset removed
    assert d["alt_dev_m"] == pytest.approx(0.4, abs=1e-6)
    assert d["att_dev_deg"] == pytest.approx(3.0, abs=1e-6)
    assert d["yaw_dev_deg"] == pytest.approx(10.0, abs=1e-6)
    assert d["tilt_max_deg"] == pytest.approx(3.0, abs=1e-6)
    cols["truth.pitch_rad"] = np.where(cols["t_s"] < 10.0, 0.0, np.radians(-4.0))
    d = deviation_metrics(cols, 10.0, 15.0)
    assert d["att_dev_deg"] == pytest.approx(4.0, abs=1e-6)     # the larger axis
    assert d["tilt_dev_deg"] == pytest.approx(5.0, abs=1e-3)    # the tilt vector
    cols["sp.pos_d_m"][:] = np.nan                              # free altitude (landing): no figure
    assert math.isnan(deviation_metrics(cols, 10.0, 15.0)["alt_dev_m"])


def test_touchdown_speed_is_the_hardest_contact() -> None:
    og = np.array([1, 1, 0, 0, 0, 1, 1, 0, 1, 1], float)        # takeoff, landing, a small hop
    vd = np.array([0, 0, -1, 0.5, 1.3, 0, 0, 0.1, 0, 0], float)
    cols = {"truth.on_ground": og, "truth.vel_d_m_s": vd}
    assert touchdown_speed(cols, [0.02]) == pytest.approx(1.3)   # the plant kept only the hop
    assert touchdown_speed(cols, [1.6, 0.02]) == pytest.approx(1.6)
    assert math.isnan(touchdown_speed({"truth.on_ground": og[:2], "truth.vel_d_m_s": vd[:2]}, []))


def test_evaluate_bounds() -> None:
    metrics = {"faults": [{"unit": "motor1", "kind": "off", "isolation_delay_s": 0.3,
                           "true_effectiveness": 0.0, "estimate_error": 0.02, "estimate_settle_s": 1.5}],
               "isolated_units": ["motor1"], "alt_dev_m": 0.4, "pos_dev_m": 1.2, "att_dev_deg": 3.0,
               "yaw_dev_deg": None, "tilt_max_deg": 3.0, "touchdown_speed_m_s": None,
               "false_alarm_count": 0, "landed": True, "completed": False}
    ok = {c.name: c.ok for c in evaluate(metrics, ExpectConfig(
        isolated_actuators=(1,), isolated_sensors=(), max_detection_delay_s=0.5, max_alt_dev_m=0.5,
        max_pos_dev_m=1.0, max_yaw_dev_deg=5.0, max_touchdown_m_s=2.0, max_estimate_error=0.05,
        max_estimate_settle_s=1.0, zero_false_alarms=True, must_land=True, must_complete=True))}
    assert ok == {"isolated actuators": True, "isolated sensors": True,
                  "isolation delay motor1 (off) [s]": True, "alt_dev_m": True, "pos_dev_m": False,
                  "yaw_dev_deg": False, "touchdown_speed_m_s": False, "estimate error motor1": True,
                  "estimate settle motor1 [s]": False, "false alarms": True,
                  "landed and disarmed": True, "plan completed": False}
    late = evaluate(metrics, ExpectConfig(max_detection_delay_s=0.25, isolated_actuators=(1, 2)))
    assert [c.ok for c in late] == [False, False]


# ----------------------------------------------------------------------------- CLI


def test_cli_scenario_and_campaign(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A short scenario (< 20 s simulated): metrics.json, log and PNG; then a 2-seed campaign
    whose seed-3 row equals the single run (lockstep + seeded = deterministic)."""
    p = _write(tmp_path, GOOD)
    out = tmp_path / "run"
    rc = main(["scenario", str(p), "--out", str(out)])
    printed = capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    assert rc == (0 if m["passed"] else 1)
    assert "scenario tiny (seed 3, quad_x4)" in printed
    assert m["seed"] == 3 and m["sim_time_s"] < 20.0
    assert m["landed"] and m["completed"] and m["passed"]
    steps = m["steps"]
    assert [s["do"] for s in steps] == ["takeoff", "hold", "land"] and all(s["ok"] for s in steps)
    (fault,) = m["faults"]
    assert fault["unit"] == "motor2" and fault["true_effectiveness"] == 0.8
    assert fault["start_s"] == pytest.approx(steps[0]["t_end_s"] + 1.0, abs=1e-6)   # hover-relative
    assert 0.0 < m["touchdown_speed_m_s"] < 1.0
    assert (out / "scenario.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cols, meta = read_log(out / "flight.npz")
    assert meta["scenario"] == "tiny" and meta["seed"] == 3
    assert any("fault injected" in text for _, text in meta["events"])
    trace = np.load(out / "trace.npz")
    tf = trace["t_s"]
    true2 = trace["true_eff"][:, 1]
    assert np.all(true2[tf < fault["start_s"] - 0.1] == 1.0)       # the plant's injected truth
    assert np.allclose(true2[(tf > fault["start_s"] + 0.1) & (tf < steps[1]["t_end_s"])], 0.8)

    camp = tmp_path / "camp"
    rc = main(["campaign", str(p), "--seeds", "3-4", "--out", str(camp)])
    io = capsys.readouterr()
    assert rc == 0
    assert "2/2" in io.err and "[" in io.err
    rows = list(csv.DictReader((camp / "campaign.csv").open()))
    assert [(r["scenario"], r["seed"]) for r in rows] == [("tiny", "3"), ("tiny", "4")]
    assert rows[0]["alt_dev_m"] == f"{m['alt_dev_m']:.3f}" and rows[0]["tilt_max_deg"] == f"{m['tilt_max_deg']:.3f}"
    assert rows[0]["tilt_max_deg"] != rows[1]["tilt_max_deg"]       # the seed matters
    assert "| tiny | 3 | yes |" in io.out and (camp / "campaign.md").read_text().startswith("| scenario |")


# ----------------------------------------------------------------------------- acceptance

#: flown (with their deeper battery checks) by tests/test_battery_scenarios.py, not twice
FLOWN_ELSEWHERE = frozenset({"hexa_circle_endurance", "x8_patrol_until_failsafe"})
#: seeds of the suite for the longest scenarios (the whole list flies in `ftcstack campaign
#: --all`; the acceptance figures came from it): the 10-min turbulence flight x 5 seeds was a fifth
#: of the CI budget, and no-fault false alarms are also checked by tests/test_fdd_actuators.py
#: (5 seeds x 120 s turbulence, ESC on and off)
SUITE_SEEDS = {"no_fault_turbulence_10min": 1}


def _acceptance_runs() -> list[tuple[str, int]]:
    runs = []
    for name in list_scenarios():
        if name in FLOWN_ELSEWHERE:
            continue
        try:
            seeds = load_scenario(name).config.seed_list
        except ConfigError:
            seeds = (0,)          # a broken file fails its test instead of the collection
        runs += [(name, seed) for seed in seeds[:SUITE_SEEDS.get(name, len(seeds))]]
    return runs


ACCEPTANCE = _acceptance_runs()


@pytest.mark.parametrize("name,seed", ACCEPTANCE, ids=[f"{n}-s{s}" for n, s in ACCEPTANCE])
def test_acceptance_scenario(name: str, seed: int) -> None:
    """The acceptance points: each scenario's ``expect:`` holds for each listed seed."""
    result = run_scenario(name, seed)
    if not result.passed:
        pytest.fail(result.summary(), pytrace=False)
