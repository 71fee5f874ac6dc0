"""Run a scenario in lockstep and score it; the scored result (report, files, summary)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftcstack.harness.flightlog import FlightLog
from ftcstack.harness.scenario.pilot import PlanPilot
from ftcstack.harness.scenario.schema import load_scenario, world_from_scenario
from ftcstack.harness.scenario.scoring import (Check, ScenarioTrace, TraceRecorder, fmt_value,
                                               battery_metrics, evaluate, is_battery_scenario,
                                               score, touchdown_speed)
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.params import ParamStore

#: after a failed plan the vehicle is landed; it gets this long to touch down
LANDING_GRACE_S = 120.0

# --------------------------------------------------------------------------- the runner


@dataclass
class ScenarioResult:
    """A scored run. ``metrics`` is JSON-ready; ``checks`` the expectations; ``passed`` all."""

    name: str
    seed: int
    metrics: dict[str, Any]
    checks: list[Check]
    log: FlightLog
    trace: ScenarioTrace
    faults: list
    wall_time_s: float
    sim_time_s: float
    airframe: str
    events: list[tuple[float, str]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(c.ok for c in self.checks)

    def report(self) -> dict[str, Any]:
        """metrics.json: the run, the checks and the metrics (non-finite numbers as null)."""
        return _clean({"scenario": self.name, "seed": self.seed, "airframe": self.airframe,
                "passed": self.passed, "sim_time_s": round(self.sim_time_s, 3),
                "wall_time_s": round(self.wall_time_s, 2),
                "checks": [{"name": c.name, "measured": c.measured, "bound": c.bound, "ok": c.ok}
                           for c in self.checks],
                **self.metrics})

    def save(self, out_dir: str | Path, plot: bool = True) -> dict[str, Path]:
        """Write metrics.json, the flight log, the trace and (``plot``) the PNG into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"metrics": out / "metrics.json", "log": out / "flight.npz",
                 "trace": out / "trace.npz"}
        paths["metrics"].write_text(json.dumps(self.report(), indent=2, default=_json_default))
        self.log.save(paths["log"])
        self.trace.save(paths["trace"])
        if plot:
            from ftcstack.harness.plot import plot_battery, plot_scenario
            paths["plot"] = plot_scenario(self, out / "scenario.png")
            if self.metrics.get("battery"):
                paths["battery_plot"] = plot_battery(self.log.as_dict(), out / "battery.png",
                                                     self.metrics["battery"],
                                                     title=f"scenario {self.name}: {self.airframe}, "
                                                           f"seed {self.seed}")
        return paths

    def summary(self) -> str:
        m = self.metrics
        lines = [f"scenario {self.name} (seed {self.seed}, {self.airframe}): "
                 f"{'PASS' if self.passed else 'FAIL'} in {self.sim_time_s:.1f} s simulated "
                 f"({self.wall_time_s:.1f} s wall)"]
        if m["failure"]:
            lines.append(f"  plan: {m['failure']}")
        for f in m["faults"]:
            lines.append(f"  fault {f['unit']} {f['kind']} at {f['start_s']:.2f} s: detected "
                         f"{_after(f['detection_delay_s'])}, isolated {_after(f['isolation_delay_s'])}"
                         + (f", estimate {fmt_value(f['estimate_final'])} (truth {f['true_effectiveness']:g}, "
                            f"settled {_after(f['estimate_settle_s'])})"
                            if f["true_effectiveness"] is not None else ""))
        lines.append(f"  isolated {m['isolated_units'] or 'nothing'}; false alarms {m['false_alarm_count']}")
        lines.append(f"  window {m['window_s'][0]:.1f}-{m['window_s'][1]:.1f} s: altitude dev "
                     f"{fmt_value(m['alt_dev_m'])} m, position dev {fmt_value(m['pos_dev_m'])} m, attitude dev "
                     f"{fmt_value(m['att_dev_deg'])} deg (tilt vector {fmt_value(m.get('tilt_dev_deg', math.nan))} deg), yaw dev {fmt_value(m['yaw_dev_deg'])} deg, max tilt "
                     f"{fmt_value(m['tilt_max_deg'])} deg")
        lines.append(f"  touchdown {fmt_value(m['touchdown_speed_m_s'])} m/s, landed {m['landed']}, "
                     f"plan completed {m['completed']}")
        b = m.get("battery") or {}
        if b:
            lines.append(f"  battery: takeoff {fmt_value(b['takeoff_s'])} s, true cut-off {fmt_value(b['cutoff_s'])} s "
                         f"(true endurance {fmt_value(b['true_endurance_s'])} s), SoC error max "
                         f"{fmt_value(b['soc_error_max'])} (after {b.get('soc_from_s', 60.0):g} s), coulomb "
                         f"error at the end {fmt_value(b['soc_cc_error_end'])} (drift "
                         f"{fmt_value(b['soc_cc_drift'])} per SoC drawn), SoH {fmt_value(b['soh_end'])} (truth "
                         f"{fmt_value(b['soh_true'])})")
            if b.get("endurance_curve") and b.get("cutoff_source") == "plan":   # flown to the cut-off
                lines.append("  endurance prediction error [% of the true endurance] at "
                             + ", ".join(f"{100 * f:.0f} %: {_pct(e)}" for f, e, *_ in b["endurance_curve"])
                             + f"; max from {100 * b.get('fe_from_frac', 0.25):g} %: "
                             + _pct(b["endurance_error_max"]))
            lines.append(f"  battery failsafe: {b['failsafe_kind']}"
                         + (f" at {b['failsafe_s']:.1f} s ({b['failsafe_after_takeoff_s']:.1f} s after takeoff)"
                            if b["failsafe_kind"] != "none" else "")
                         + f"; touchdown SoC truth {fmt_value(b['touchdown_soc_true'])}, estimate "
                         f"{fmt_value(b['touchdown_soc_est'])} (critical level {fmt_value(b['critical_soc'])}), "
                         f"{fmt_value(b['touchdown_home_m'])} m from home")
            for te, text in b["events"]:
                lines.append(f"    {te:8.2f} s  {text}")
        lines += ["  " + c.line() for c in self.checks]
        return "\n".join(lines)


def _clean(v: Any) -> Any:
    """A JSON-ready copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _pct(v: float | None) -> str:
    """A fraction as a signed percentage; n/a for None / NaN."""
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:+.1f} %"


def _after(v: float | None) -> str:
    return "never" if v is None else f"after {v:.3f} s"


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def run_scenario(path_or_name: str | Path, seed: int | None = None,
                 overrides: dict[str, Any] | None = None) -> ScenarioResult:
    """Run a scenario in lockstep and score it (deterministic for a seed; default: the
    file's ``seed``). ``overrides``: airframe fields by dotted path, on top of the file's."""
    wall0 = time.perf_counter()
    sc = load_scenario(path_or_name, overrides)
    cfg = sc.config
    seed = cfg.seed if seed is None else int(seed)
    params = ParamStore()
    for name, value in sc.params.items():
        params.set(name, value)
    sim = SitlVehicle(sc.airframe, world_from_scenario(cfg, seed), params=params,
                      log_rate_hz=cfg.log_rate_hz)
    sim.log.meta["scenario"] = cfg.name
    recorder = TraceRecorder(sim.autopilot.n_actuators)
    specs: list = []

    def schedule(offset_s: float, relative_to: str) -> None:
        for f in cfg.faults:
            if f.relative_to == relative_to:
                s = f.to_spec(offset_s)
                specs.append(s)
                sim.inject(s)

    schedule(0.0, "boot")
    pilot = PlanPilot(cfg.plan, on_hover=lambda t: schedule(t, "hover"))
    landing_until = [math.inf]

    def on_tick(s: SitlVehicle) -> None:
        pilot(s)
        recorder(s)

    def until(s: SitlVehicle) -> bool:
        if not pilot.finished:
            return False
        if pilot.completed:
            return True
        if not math.isfinite(landing_until[0]):
            landing_until[0] = s.t_s + LANDING_GRACE_S
        return not s.autopilot.commander.armed or s.t_s >= landing_until[0]

    res = sim.run(until, cfg.max_time_s, on_tick=on_tick)
    if not pilot.finished:
        pilot.failure = f"time limit of {cfg.max_time_s:g} s reached in step {pilot.index} " \
                        f"({cfg.plan[pilot.index].do})"
        if pilot.records and not math.isfinite(pilot.records[-1].t_end_s):
            pilot.records[-1].t_end_s = sim.t_s
    truth = sim.plant.truth()
    landed = bool(truth.on_ground) and not sim.autopilot.commander.armed
    touchdown = touchdown_speed(sim.log.as_dict(), recorder.touchdown_speeds) if landed else math.nan
    trace = recorder.trace()
    tol = cfg.expect.max_estimate_error if cfg.expect.max_estimate_error is not None else 0.05
    cols = sim.log.as_dict()
    metrics = score(trace, specs, cols, pilot.records, pilot.t_hover_s, landed,
                    pilot.completed, pilot.failure, touchdown, tol)
    if is_battery_scenario(cfg):
        b = sc.airframe.battery
        v_empty = float(params["BAT1_V_EMPTY"])
        bat = battery_metrics(cols, list(sim.log.events),
                              b.cells * (v_empty if v_empty > 0 else b.cell_v_empty),
                              float(params["BAT_CRIT_THR"]), pilot.t_cutoff_s,
                              cfg.expect.soc_error_from_s, cfg.expect.endurance_from_frac)
        if bat:
            bat["soc_from_s"] = cfg.expect.soc_error_from_s
            bat["fe_from_frac"] = cfg.expect.endurance_from_frac
        metrics["battery"] = _clean(bat)
    checks = evaluate(metrics, cfg.expect)
    return ScenarioResult(cfg.name, seed, metrics, checks, sim.log, trace, specs,
                          time.perf_counter() - wall0, res.sim_time_s, sc.airframe.name,
                          list(sim.log.events))
