"""The command line as a user runs it: help, demo, launch with SIGTERM, plot errors, and the
README's Quick start from a fresh clone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ftcstack.harness.flightlog import read_log

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "ftcstack.apps.cli"]


@pytest.mark.parametrize("sub", [[], ["launch"], ["demo"], ["plot"], ["bench"], ["airframes"]])
def test_help(sub: list[str]) -> None:
    proc = subprocess.run(CLI + sub + ["--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "usage: ftcstack" in proc.stdout


def _is_png(path: str | Path, min_bytes: int = 20_000) -> bool:
    p = Path(path)
    return p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > min_bytes


def test_demo_motor_failure_is_detected_isolated_and_the_square_completed(tmp_path: Path) -> None:
    """The default demo (README Quick start): SYS_FAILURE_EN = 1 by PARAM_SET, motor 1 OFF by
    MAV_CMD_INJECT_FAILURE 2.5 s into leg 2; the vehicle detects and isolates it within 0.5 s
    of vehicle time (by its STATUSTEXTs and by its log's FDD columns), re-allocates, finishes
    the square and lands. ~20 s wall at x4 on an idle 2-core machine."""
    proc = subprocess.run(CLI + ["demo", "--out", str(tmp_path), "--seed", "4"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "flight completed" in proc.stdout and "touchdown speed" in proc.stdout
    assert "motor 1 OFF injected" in proc.stdout and "fault isolated correctly: True" in proc.stdout
    report = json.loads((tmp_path / "demo_octo_x8_coax_s4.json").read_text())
    assert report["completed"] and report["landed_and_disarmed"]
    assert report["touchdown_speed_m_s"] < 0.5
    cols, meta = read_log(report["log"])
    assert meta["airframe"] == "octo_x8_coax" and meta["seed"] == 4
    assert len(cols["t_s"]) > 1000
    assert _is_png(report["plot"])
    # flown over MAVLink by the ground script: four legs of the square, a tlog and its plot
    assert report["transport"] == "mavlink" and len(report["legs"]) == 4
    ends = [tuple(leg["end_ne_m"]) for leg in report["legs"]]
    assert all(abs(a - b) < 0.05 for e, w in zip(ends, [(10, 0), (10, 10), (0, 10), (0, 0)])
               for a, b in zip(e, w))
    assert 0.0 < report["cross_track_rms_truth_m"] < 0.6 and report["hold_alt_max_err_m"] < 0.2
    assert Path(report["tlog"]).stat().st_size > 100_000 and _is_png(report["tlog_plot"])
    # the param went over the param protocol: the vehicle saved it in its params file
    assert "SYS_FAILURE_EN: 1" in Path(report["params"]).read_text()
    # the fault: injected mid-leg 2 (the vehicle's log says when), in the truth columns
    f = report["fault"]
    leg2 = report["legs"][1]
    t_f = f["injected_t_s"]
    assert f["motor"] == 1 and leg2["t_start_s"] + 2.0 < t_f < leg2["t_end_s"] - 1.0
    t = cols["t_s"]
    assert cols["truth.rotor1_eff"][t < t_f - 0.05].min() == 1.0
    assert cols["truth.rotor1_eff"][(t > t_f + 0.05) & (t < leg2["t_end_s"])].max() == 0.0
    texts = [row["text"] for row in f["statustexts"]]
    assert any(x.startswith("Failure injected: motor 1") for x in texts), texts
    # detected and isolated to motor 1 (only) within 0.5 s of vehicle time
    assert 0.0 < f["detection_delay_text_s"] <= 0.5 and 0.0 < f["isolation_delay_text_s"] <= 0.5, f
    assert f["log_has_fdd"] and 0.0 < f["detection_delay_log_s"] <= 0.5 \
        and 0.0 < f["isolation_delay_log_s"] <= 0.5, f
    assert f["isolated_motors_text"] == [1] and f["isolated_motors_log"] == [1]
    assert not f["detected_before_fault"] and f["isolated_correctly"]
    # the mixer dropped it; what the fault did to the flight, in the 3 s after it (truth)
    assert f["effectiveness_flight_end"]["accepted"] < 0.1
    assert f["after_fault"]["alt_dev_max_m"] < 0.5 and f["after_fault"]["horiz_dev_max_m"] < 2.0
    assert f["before_fault"]["horiz_dev_max_m"] < 0.3
    assert _is_png(f["plot"])


def test_demo_no_fault_flies_the_healthy_square_without_false_alarms(tmp_path: Path) -> None:
    """``--no-fault`` (lockstep): nothing injected, no detection in the log, tight tracking.
    ~15 s wall."""
    proc = subprocess.run(CLI + ["demo", "--no-fault", "--lockstep", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((tmp_path / "demo_octo_x8_coax_s0.json").read_text())
    assert report["completed"] and report["landed_and_disarmed"] and report["fault"] is None
    assert not any("Failure" in row["text"] for row in report["statustexts"])
    assert any(row["text"] == "Disarmed" for row in report["statustexts"])
    cols, _ = read_log(report["log"])
    assert cols["truth.rotor1_eff"].min() == 1.0
    assert cols["fdd.detected"].max() == 0.0, "false alarm in a healthy flight"
    assert 0.0 < report["cross_track_rms_truth_m"] < 0.3 and report["touchdown_speed_m_s"] < 0.5


@pytest.mark.parametrize("argv, message", [(["--fault", "9"], "has motors 1..8"),
                                           (["--fault", "1", "--no-fault"], "not allowed with")])
def test_demo_bad_fault_argument_is_a_clear_error(tmp_path: Path, argv: list[str], message: str) -> None:
    proc = subprocess.run(CLI + ["demo", "--out", str(tmp_path), *argv], capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not list(tmp_path.glob("*.npz"))


@pytest.mark.parametrize("mode", [["--lockstep"], ["--speedup", "5"]])
def test_launch_stops_cleanly_on_sigterm(tmp_path: Path, mode: list[str]) -> None:
    log = tmp_path / "launch.npz"
    proc = subprocess.Popen(CLI + ["launch", "--airframe", "quad_x4", "--log", str(log)] + mode,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "running" in line, line + proc.stderr.read()
        time.sleep(1.5)
        assert proc.poll() is None  # still running
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "stopped at" in out
    cols, _ = read_log(log)
    t_end = cols["t_s"][-1]
    assert t_end > 0.5
    if mode == ["--speedup", "5"]:
        assert t_end < 5 * 1.5 * 4  # paced: about 5x the wall time it ran, not flat out


def test_plot_rejects_a_non_log(tmp_path: Path) -> None:
    bad = tmp_path / "x.npz"
    bad.write_text("not a log")
    proc = subprocess.run(CLI + ["plot", str(bad)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not an ftcstack log" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_argument_is_a_clear_error() -> None:
    proc = subprocess.run(CLI + ["demo", "--speedup", "-3"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "expected a number > 0" in proc.stderr


def _quick_start_lines() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    return [ln.strip() for ln in block.strip().splitlines() if ln.strip()]


def test_readme_quick_start_has_two_commands_and_ci_runs_the_second() -> None:
    lines = _quick_start_lines()
    assert len(lines) == 2 and "ftcstack demo" in lines[0] and "pytest" in lines[1]
    assert lines[1] in (ROOT / ".ci" / "run").read_text()


@pytest.mark.slow
def test_quick_start_demo_from_a_fresh_clone(tmp_path: Path) -> None:
    """Clone the committed tree, make a venv, and run the README's first command verbatim
    (with the venv's python3 first on PATH)."""
    if subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True).returncode:
        pytest.skip("not a git checkout")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True, timeout=120)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True,
                   timeout=300)
    env = dict(os.environ)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env['PATH']}"
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(["bash", "-c", _quick_start_lines()[0]], cwd=clone, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "flight completed" in proc.stdout
    assert "motor 1 OFF injected" in proc.stdout and "fault isolated correctly: True" in proc.stdout
    report = json.loads(next((clone / "runs" / "demo").glob("demo_*.json")).read_text())
    f = report["fault"]
    assert report["completed"] and report["landed_and_disarmed"]
    assert f["isolated_motors_text"] == [1] and f["isolation_delay_text_s"] <= 0.5
    assert list((clone / "runs" / "demo").glob("*.png"))
    # the demo ran the clone's code, not this checkout's
    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import ftcstack; print(ftcstack.__file__)"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert str(clone) in where.stdout, where.stdout + where.stderr


def test_bench_figures_are_flat_named_with_units() -> None:
    """Every number of the bench results under one flat name: airframes under stages.<name>,
    FDD cases by label, fleet-capacity rows by count; strings and booleans left out."""
    from ftcstack.harness.bench import compare_figures, flatten_figures
    results = [
        {"airframe": "quad_x4", "tick_hz": 250, "stages": {"attitude": {"median_us": 40.0, "overruns": 0}},
         "lockstep_speedup": 9.5},
        {"section": "fdd", "cases": [{"case": "X8 motor 1 off, ESC on", "airframe": "octo_x8_coax",
                                      "esc": True, "hover": {"ticks": 10, "stage": {"median_us": 80.0}}}]},
        {"section": "fleet_capacity", "largest_realtime_count": 4,
         "rows": [{"count": 2, "median_factor": 1.0, "factors": [0.99, 1.01], "fleet": True}]},
    ]
    flat = flatten_figures(results)
    assert flat == {"stages.quad_x4.tick_hz": 250.0, "stages.quad_x4.stages.attitude.median_us": 40.0,
                    "stages.quad_x4.stages.attitude.overruns": 0.0, "stages.quad_x4.lockstep_speedup": 9.5,
                    "fdd.x8_motor_1_off_esc_on.hover.ticks": 10.0,
                    "fdd.x8_motor_1_off_esc_on.hover.stage.median_us": 80.0,
                    "fleet_capacity.largest_realtime_count": 4.0, "fleet_capacity.n2.count": 2.0,
                    "fleet_capacity.n2.median_factor": 1.0, "fleet_capacity.n2.factors.0": 0.99,
                    "fleet_capacity.n2.factors.1": 1.01}
    old = {"meta.git_commit": "abc", "stages.quad_x4.stages.attitude.median_us": 20.0, "gone_us": 1.0}
    assert compare_figures(old, flat) == [("stages.quad_x4.stages.attitude.median_us", 20.0, 40.0, 2.0)]


def test_bench_json_then_compare_with_an_earlier_file(tmp_path: Path) -> None:
    """``bench --section flocking --json NEW --compare OLD``: NEW holds the metadata and every
    printed figure; the comparison prints earlier, now and now / earlier for the figures in
    both (OLD doctored: a known median, a zero, a figure the new run does not have)."""
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"meta.git_commit": "earlier", "meta.date_utc": "2026-01-01T00:00:00Z",
                               "flocking.median_us": 1.0, "flocking.p99_us": 0.0, "gone.median_us": 5.0}))
    new = tmp_path / "new.json"
    proc = subprocess.run(CLI + ["bench", "--section", "flocking", "--json", str(new), "--compare", str(old)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(new.read_text())
    assert {"meta.git_commit", "meta.python", "meta.numpy", "meta.date_utc"} <= set(figures)
    assert figures["meta.numpy"] and figures["meta.python"].count(".") == 2
    assert {"flocking.median_us", "flocking.p99_us", "flocking.pointmass_60s_wall_s"} <= set(figures)
    assert "flocking_accel per call: median" in proc.stdout.split("== compare")[0]
    lines = {ln.split()[0]: ln.split()[1:] for ln in proc.stdout.split("== compare", 1)[1].splitlines()[2:]
             if ln.startswith("  flocking.")}
    assert set(lines) == {"flocking.median_us", "flocking.p99_us"}
    earlier, now, ratio = (float(x) for x in lines["flocking.median_us"])
    assert earlier == 1.0 and now > 0 and ratio == pytest.approx(now, rel=1e-3)
    assert lines["flocking.p99_us"][2] == "nan"
    assert "gone.median_us" not in proc.stdout
    bad = subprocess.run(CLI + ["bench", "--compare", str(tmp_path / "none.json")], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "--compare" in bad.stderr
