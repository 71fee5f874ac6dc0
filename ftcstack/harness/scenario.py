"""Scenarios: a flight plan, a fault schedule and what the stack must achieve; run and scored.

A scenario is ``configs/scenarios/NAME.yaml`` (or any YAML path). ``ftcstack scenario NAME``
runs it in lockstep (deterministic for a seed) and scores it; ``ftcstack campaign`` runs a set
of scenarios over seeds and writes one table. File format (every field validated; a bad one
ends the load with one line ``FILE: field 'faults[0].kind': expected one of ..., got ...``)::

    name: x8_motor1_off_hover_square      # free text id (the file stem by convention)
    description: "..."
    airframe: octo_x8_coax                # configs/vehicles name or a YAML path
    seed: 1                               # default seed; ``seeds`` the set the acceptance
    seeds: [1, 2, 3, 4, 5]                # test and ``campaign --seeds scenario`` use
    overrides:                            # airframe fields by dotted path (validated as the
      esc_telemetry: false                # airframe file is); esc_telemetry is a shortcut
      rotors.0.beta: 0.8                  # for sensors.esc_telemetry; list items by index
    params: {MPC_XY_CRUISE: 3.0}          # stack parameters (ftcstack/params.py table)
    world:
      exact_plant: false                  # false: a seeded perturbed plant
      wind:
        steady_ned_m_s: [2.0, 0.0, 0.0]
        turbulence_std_m_s: 1.0           # Dryden-like, 0 = off
        turbulence_length_m: 50.0
        gust: {start_s: 30.0, duration_s: 2.0, peak_ned_m_s: [0.0, 4.0, 0.0]}
      battery: {initial_soc: 0.9, soh: 0.8}   # the installed pack's truth (vehicles/battery.py;
                                          # cycles: N too); defaults: the airframe's new pack
    plan:                                 # sequential steps driven through the commander
      - {do: takeoff, altitude_m: 10}     # arm when prearm checks pass, climb, hold ("hover")
      - {do: hold, duration_s: 20}
      - {do: square, side_m: 10, speed_m_s: 2}   # a square from the current point (N, E, S, W)
      - {do: goto, ne_m: [5, 5], altitude_m: 10, speed_m_s: 2}
      - {do: circle, radius_m: 500, speed_m_s: 2.75, altitude_m: 20, until: cutoff}
                                          # laps of a 36-gon (within 0.4 % of the radius),
                                          # clockwise from above; centre_ne_m or start + r north;
                                          # laps: N | until: cutoff (TRUE loaded voltage at the
                                          # cut-off) | until: failsafe (commander left the plan
                                          # and landed)
      - {do: patrol, side_m: 40, speed_m_s: 5, centre_ne_m: [150, 0], until: failsafe}
                                          # a square around centre_ne_m (default home), laps
      - {do: land}                        # land, wait until disarmed
      - {do: wait_landed}                 # wait for the stack to land by itself (timeout_s)
    faults:                               # vehicles/faults.py FaultSpec fields, and
      - {target: motor, instance: 1, kind: off, at_s: 10, relative_to: hover}
      - {target: gyro, kind: bias_step, vector: [0.05, 0, 0], at_s: 20, duration_s: 30}
    expect:                               # what the scorer checks (all optional)
      isolated_actuators: [1]             # motor numbers that must be (and the only ones) isolated
      isolated_sensors: []                # sensor names ("gyro", "gps", ...) likewise
      max_detection_delay_s: 0.5          # fault start -> a report isolates the right unit
      max_alt_dev_m: 0.5                  # fault window deviations (see below)
      max_pos_dev_m: 1.0
      max_att_dev_deg: 5.0
      max_yaw_dev_deg: 10.0
      max_tilt_deg: 35.0                  # largest tilt from the first fault to the end
      max_touchdown_m_s: 2.0
      max_estimate_error: 0.05            # |effectiveness estimate - injected truth| ...
      max_estimate_settle_s: 2.0          # ... holds from this long after the fault start on
      zero_false_alarms: true
      must_land: true                     # on the ground and disarmed at the end
      must_complete: true                 # every plan step done
      max_soc_error: 0.03                 # battery (metrics["battery"], battery_metrics):
      soc_error_from_s: 60                #   EKF |SoC - truth| from this time (boot) to touchdown
      max_endurance_error: 0.05           #   every FE prediction from endurance_from_frac of the
      endurance_from_frac: 0.25           #   true endurance on (takeoff -> true cut-off)
      max_soh_error: 0.05                 #   |SoH estimate - truth| at the end
      battery_failsafe: flight_time       #   the first acting battery failsafe (battery_level, none)
      land_above_critical: true           #   touchdown SoC (truth, estimate) above the critical level
      max_home_distance_m: 2.0            #   touchdown distance from home
    max_time_s: 300                       # simulated time limit
    log_rate_hz: 50

``at_s`` counts from boot (``relative_to: boot``) or from the end of the takeoff step
(``relative_to: hover``). Faults reach the plant through the one injection hook
``SitlVehicle.inject(spec)``.

Scoring (all from what the stack published, against the injected truth):

* detection delay of a fault: first tick at or after its start whose FaultReport says
  ``detected``; isolation delay: first such tick that isolates its unit (``isolated_actuators``
  holds motor - 1, ``isolated_sensors`` the sensor name). ``expect.max_detection_delay_s``
  bounds the isolation delay ("detected and isolated within");
* false alarms: every onset of a unit in the isolated sets with no fault on that unit active
  (or ended less than FALSE_ALARM_GRACE_S ago), plus every onset of ``detected`` while no fault
  at all is active;
* estimate: |effectiveness - truth| of a faulted motor (truth 0 off, e for effectiveness and
  prop_damage); settle time = from the fault start until the error stays within the tolerance
  to the end of the fault window;
* deviations in the fault window (first fault start to the end of the plan step in which the
  last fault starts, while airborne), each relative to its mean over the second before the
  first fault (this removes the standing estimator offset and tracking bias): altitude and
  horizontal position of the truth from the trajectory setpoint (the hold point or the path),
  attitude as the larger of the roll and pitch changes (``att_dev_deg``; the tilt-vector change
  hypot(d roll, d pitch) is reported as ``tilt_dev_deg``), yaw change; tilt = the largest tilt
  until the end.
  Without faults the window runs from the end of the takeoff to the start of the landing.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ftcstack.commander import MissionItem
from ftcstack.config import (AirframeConfig, ConfigError, airframe_path, configs_dir,
                             load_dataclass, read_yaml, spec)
from ftcstack.harness.flightlog import FlightLog
from ftcstack.params import ParamStore
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import LandedState, NavState

#: sensor names of FaultReport.isolated_sensors (= FaultTarget values of the sensors)
SENSOR_NAMES: tuple[str, ...] = ("gyro", "accel", "gps", "baro", "mag", "esc_telemetry")
#: an isolation this soon after a fault on the unit ended is not a false alarm (clear debounce)
FALSE_ALARM_GRACE_S = 2.0
#: the baseline of the deviations: this long before the first fault
BASELINE_S = 1.0
#: after a failed plan the vehicle is landed; it gets this long to touch down
LANDING_GRACE_S = 120.0
#: airframe override shortcuts
OVERRIDE_ALIASES = {"esc_telemetry": "sensors.esc_telemetry"}

# --------------------------------------------------------------------------- schema


@dataclass(frozen=True, kw_only=True)
class GustConfig:
    start_s: float = spec(lo=0.0, hi=1e6, unit="s", doc="gust start, simulated s since boot")
    duration_s: float = spec(2.0, lo=0.01, hi=600.0, unit="s")
    peak_ned_m_s: tuple[float, ...] = spec(length=3, lo=-50.0, hi=50.0, unit="m/s")


@dataclass(frozen=True, kw_only=True)
class WindScenario:
    steady_ned_m_s: tuple[float, ...] = spec((0.0, 0.0, 0.0), length=3, lo=-50.0, hi=50.0, unit="m/s")
    turbulence_std_m_s: float = spec(0.0, lo=0.0, hi=10.0, unit="m/s")
    turbulence_length_m: float = spec(50.0, lo=1.0, hi=2000.0, unit="m")
    gust: GustConfig | None = spec(None)


@dataclass(frozen=True, kw_only=True)
class BatteryScenario:
    """The installed pack's truth (vehicles.base.BatteryWorld); None = the airframe's."""

    initial_soc: float | None = spec(None, lo=0.0, hi=1.0, doc="start SoC (None: airframe)")
    soh: float = spec(1.0, lo=0.05, hi=1.0, doc="true state of health (capacity / nominal)")
    cycles: int | None = spec(None, lo=0, hi=100000, doc="true cycle count (None: airframe)")


@dataclass(frozen=True, kw_only=True)
class WorldScenario:
    exact_plant: bool = spec(False, doc="true: the nominal airframe, no seeded perturbation")
    wind: WindScenario = spec(default_factory=WindScenario)
    battery: BatteryScenario = spec(default_factory=BatteryScenario)


STEP_KINDS = ("takeoff", "hold", "square", "goto", "circle", "patrol", "land", "wait_landed")
#: plan steps that fly laps (``laps: N`` or ``until: cutoff | failsafe``)
LOOP_STEPS = ("circle", "patrol")


@dataclass(frozen=True, kw_only=True)
class PlanStep:
    """One plan step (see the module doc); ``timeout_s`` None = a default from the step."""

    do: Literal["takeoff", "hold", "square", "goto", "circle", "patrol", "land", "wait_landed"]
    altitude_m: float | None = spec(None, lo=0.5, hi=500.0, unit="m")
    duration_s: float | None = spec(None, lo=0.0, hi=1e5, unit="s")
    side_m: float | None = spec(None, lo=0.5, hi=5000.0, unit="m")
    speed_m_s: float | None = spec(None, lo=0.1, hi=30.0, unit="m/s")
    ne_m: tuple[float, ...] | None = spec(None, length=2, lo=-1e5, hi=1e5, unit="m")
    radius_m: float | None = spec(None, lo=1.0, hi=1e5, unit="m", doc="circle radius")
    centre_ne_m: tuple[float, ...] | None = spec(
        None, length=2, lo=-1e5, hi=1e5, unit="m",
        doc="circle / patrol centre, local NE (circle default: the start point + radius north; "
            "patrol default: home)")
    laps: int | None = spec(None, lo=1, hi=100000, doc="circle / patrol: laps to fly")
    until: Literal["cutoff", "failsafe"] | None = spec(
        None, doc="circle / patrol: fly laps until the TRUE loaded terminal voltage reaches the "
                  "cut-off (cutoff), or until the commander leaves the plan on a failsafe and "
                  "lands (failsafe)")
    timeout_s: float | None = spec(None, lo=0.1, hi=1e5, unit="s")

    def _validate(self) -> tuple[str, str] | None:
        need = {"takeoff": ("altitude_m",), "hold": ("duration_s",), "square": ("side_m",),
                "goto": ("ne_m",), "circle": ("radius_m",), "patrol": ("side_m",)}.get(self.do, ())
        for name in need:
            if getattr(self, name) is None:
                return name, f"missing (a '{self.do}' step needs {name})"
        if self.do in LOOP_STEPS:
            if (self.laps is None) == (self.until is None):
                return "laps", (f"expected either laps: N or until: cutoff|failsafe (a '{self.do}' "
                                f"step), got {'both' if self.laps is not None else 'neither'}")
        else:
            for name in ("laps", "until", "radius_m", "centre_ne_m"):
                if getattr(self, name) is not None:
                    return name, f"expected only on a circle or patrol step, got it on '{self.do}'"
        return None

    def lap_length_m(self) -> float:
        """Path length of one lap of a circle (flown as an orbit) or patrol (the square), m."""
        if self.do == "circle":
            return 2.0 * math.pi * float(self.radius_m or 0.0)
        return 4.0 * float(self.side_m or 0.0)

    def default_timeout_s(self) -> float:
        speed = self.speed_m_s or 2.0
        if self.do in LOOP_STEPS:
            if self.laps is None:
                return math.inf                    # until: cutoff / failsafe (max_time_s bounds it)
            return 60.0 + 3.0 * self.laps * self.lap_length_m() / speed
        if self.do == "takeoff":
            return 60.0 + 2.0 * (self.altitude_m or 0.0)
        if self.do == "hold":
            return math.inf
        if self.do == "square":
            return 30.0 + 3.0 * 4.0 * (self.side_m or 0.0) / speed
        if self.do == "goto":
            n, e = self.ne_m or (0.0, 0.0)
            return 30.0 + 3.0 * math.hypot(n, e) / speed
        return 180.0


_TARGETS = ("motor", "gyro", "accel", "gps", "baro", "mag", "esc_telemetry", "battery",
            "battery_sensor")


@dataclass(frozen=True, kw_only=True)
class FaultEntry:
    """One scheduled fault: the FaultSpec fields with ``at_s`` / ``relative_to``."""

    target: str = spec(doc="motor | gyro | accel | gps | baro | mag | esc_telemetry | battery | "
                           "battery_sensor")
    kind: str = spec(doc="see vehicles/faults.py ALLOWED_KINDS")
    instance: int = spec(1, lo=0, hi=64, doc="motor number 1..N (0 = all); battery weak_cell: "
                                             "the cell; sensors 1")
    value: float | None = spec(None, lo=-1e6, hi=1e6)
    vector: tuple[float, ...] | None = spec(None, lo=-1e3, hi=1e3,
                                            doc="gyro/accel: x, y, z; battery_sensor: V, A")
    at_s: float = spec(lo=0.0, hi=1e6, unit="s")
    relative_to: Literal["boot", "hover"] = spec("boot")
    duration_s: float | None = spec(None, lo=0.0, lo_open=True, hi=1e6, unit="s")
    period_s: float = spec(1.0, lo=0.0, lo_open=True, hi=1e4, unit="s")
    duty_cycle: float = spec(0.5, lo=0.0, hi=1.0)
    label: str = spec("")

    def _validate(self) -> tuple[str, str] | None:
        from ftcstack.harness.sitl import ALLOWED_KINDS, FaultSpec, FaultTarget   # the world's contract
        if self.target not in _TARGETS:
            return "target", f"expected one of {', '.join(_TARGETS)}, got {self.target!r}"
        kinds = sorted(k.value for k in ALLOWED_KINDS[FaultTarget(self.target)])
        if self.kind not in kinds:
            return "kind", f"expected one of {', '.join(kinds)} (for {self.target}), got {self.kind!r}"
        n_vec = 2 if self.target == "battery_sensor" else 3
        if self.vector is not None and len(self.vector) != n_vec:
            return "vector", f"expected a list of {n_vec} items, got {len(self.vector)}"
        try:
            self.to_spec(0.0, FaultSpec)
        except ValueError as err:
            text = str(err)
            where = next((f for f in ("instance", "vector", "duration_s", "period_s", "duty_cycle",
                                      "value") if f in text), "kind")
            return where, text
        return None

    def to_spec(self, offset_s: float, spec_cls: Any = None):  # noqa: ANN201 - FaultSpec
        """The FaultSpec of this entry, starting ``offset_s + at_s`` s after boot."""
        if spec_cls is None:
            from ftcstack.harness.sitl import FaultSpec as spec_cls
        return spec_cls(target=self.target, kind=self.kind, instance=self.instance,
                        value=math.nan if self.value is None else self.value,
                        vector=(tuple(self.vector) if self.vector is not None
                                else (0.0, 0.0) if self.target == "battery_sensor" else (0.0, 0.0, 0.0)),
                        start_s=offset_s + self.at_s,
                        duration_s=math.inf if self.duration_s is None else self.duration_s,
                        period_s=self.period_s, duty_cycle=self.duty_cycle,
                        label=self.label or f"{self.target} {self.instance} {self.kind}")


@dataclass(frozen=True, kw_only=True)
class ExpectConfig:
    """What the scorer checks; None / false = not checked."""

    isolated_actuators: tuple[int, ...] | None = spec(None, lo=1, hi=64, doc="motor numbers")
    isolated_sensors: tuple[str, ...] | None = spec(None)
    max_detection_delay_s: float | None = spec(None, lo=0.0, hi=1e4, unit="s")
    max_alt_dev_m: float | None = spec(None, lo=0.0, hi=1e4, unit="m")
    max_pos_dev_m: float | None = spec(None, lo=0.0, hi=1e4, unit="m")
    max_att_dev_deg: float | None = spec(None, lo=0.0, hi=180.0, unit="deg")
    max_yaw_dev_deg: float | None = spec(None, lo=0.0, hi=180.0, unit="deg")
    max_tilt_deg: float | None = spec(None, lo=0.0, hi=180.0, unit="deg")
    max_touchdown_m_s: float | None = spec(None, lo=0.0, hi=100.0, unit="m/s")
    max_estimate_error: float | None = spec(None, lo=0.0, hi=1.0)
    max_estimate_settle_s: float | None = spec(None, lo=0.0, hi=1e4, unit="s")
    zero_false_alarms: bool = spec(False)
    must_land: bool = spec(False)
    must_complete: bool = spec(False)
    # battery (issue 5; metrics["battery"], see battery_metrics)
    max_soc_error: float | None = spec(None, lo=0.0, hi=1.0,
                                       doc="EKF |SoC - truth| from soc_error_from_s to touchdown")
    soc_error_from_s: float = spec(60.0, lo=0.0, hi=1e5, unit="s", doc="simulated s since boot")
    max_endurance_error: float | None = spec(
        None, lo=0.0, hi=10.0, doc="|predicted - true end of discharge| / true endurance, every "
                                   "prediction from endurance_from_frac of the flight to the cut-off")
    endurance_from_frac: float = spec(0.25, lo=0.0, hi=1.0)
    max_soh_error: float | None = spec(None, lo=0.0, hi=1.0, doc="|SoH estimate - truth| at the end")
    battery_failsafe: Literal["flight_time", "battery_level", "none"] | None = spec(
        None, doc="the first battery failsafe that must act (none: no battery failsafe action)")
    land_above_critical: bool = spec(False, doc="true and estimated SoC at touchdown above the "
                                                "critical level (BAT_CRIT_THR of the usable charge)")
    max_home_distance_m: float | None = spec(None, lo=0.0, hi=1e5, unit="m",
                                             doc="touchdown distance from home (truth)")

    def _validate(self) -> tuple[str, str] | None:
        for i, name in enumerate(self.isolated_sensors or ()):
            if name not in SENSOR_NAMES:
                return f"isolated_sensors[{i}]", f"expected one of {', '.join(SENSOR_NAMES)}, got {name!r}"
        return None


@dataclass(frozen=True, kw_only=True)
class ScenarioConfig:
    """One scenario file (see the module doc)."""

    name: str = spec()
    description: str = spec("")
    airframe: str = spec()
    seed: int = spec(0, lo=0, hi=2**31 - 1)
    seeds: tuple[int, ...] = spec((), lo=0, hi=2**31 - 1)
    overrides: Any = spec(None, doc="airframe fields by dotted path")
    params: Any = spec(None, doc="NAME: value")
    world: WorldScenario = spec(default_factory=WorldScenario)
    plan: tuple[PlanStep, ...] = spec()
    faults: tuple[FaultEntry, ...] = spec(())
    expect: ExpectConfig = spec(default_factory=ExpectConfig)
    max_time_s: float = spec(600.0, lo=1.0, hi=1e5, unit="s")
    log_rate_hz: float = spec(50.0, lo=1.0, hi=1000.0, unit="Hz")

    def _validate(self) -> tuple[str, str] | None:
        if not self.plan:
            return "plan", "expected at least one step"
        if self.plan[0].do != "takeoff":
            return "plan[0].do", f"the first step must be 'takeoff', got {self.plan[0].do!r}"
        for i, step in enumerate(self.plan[1:], 1):
            if step.do == "takeoff":
                return f"plan[{i}].do", "only the first step may be 'takeoff'"
        for key, kind in (("overrides", "airframe field"), ("params", "parameter")):
            value = getattr(self, key)
            if value is not None and not isinstance(value, dict):
                return key, f"expected a mapping of {kind}: value, got {value!r}"
        return None

    @property
    def seed_list(self) -> tuple[int, ...]:
        return self.seeds or (self.seed,)


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: its file, config, and the airframe with the overrides applied."""

    path: Path
    config: ScenarioConfig
    airframe: AirframeConfig
    params: dict[str, float]


def scenarios_dir() -> Path:
    return configs_dir() / "scenarios"


def list_scenarios() -> list[str]:
    return sorted(p.stem for p in scenarios_dir().glob("*.yaml"))


def scenario_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return scenarios_dir() / f"{name_or_path}.yaml"


def _set_dotted(data: Any, dotted: str, value: Any) -> None:
    """Set ``a.b.0.c`` in nested dicts/lists; KeyError(text) when the path does not exist."""
    keys = dotted.split(".")
    node = data
    for k, key in enumerate(keys):
        last = k == len(keys) - 1
        if isinstance(node, list):
            if not key.isdigit() or int(key) >= len(node):
                raise KeyError(f"no item {key!r} (a list of {len(node)})")
            if last:
                node[int(key)] = value
            else:
                node = node[int(key)]
        elif isinstance(node, dict):
            if last:
                node[key] = value
            else:
                node = node.setdefault(key, {})
        else:
            raise KeyError(f"{'.'.join(keys[:k])} is not a mapping")


def apply_airframe_overrides(airframe: str, overrides: dict[str, Any], file: str | Path) -> AirframeConfig:
    """The airframe with dotted-path ``overrides`` applied, validated like the airframe file;
    errors name the scenario ``file`` and ``overrides.KEY``."""
    ap = airframe_path(airframe)
    if not ap.exists():
        from ftcstack.config import list_airframes
        raise ConfigError(file, "airframe", f"no such airframe {airframe!r} (known: {', '.join(list_airframes())})")
    data = read_yaml(ap)
    for key, value in overrides.items():
        dotted = OVERRIDE_ALIASES.get(str(key), str(key))
        try:
            _set_dotted(data, dotted, value)
        except KeyError as err:
            raise ConfigError(file, f"overrides.{key}", f"no such airframe field ({err.args[0]})") from None
    try:
        return dataclasses.replace(load_dataclass(AirframeConfig, data, ap))
    except ConfigError as err:
        if not overrides:
            raise
        key = next((k for k in overrides if OVERRIDE_ALIASES.get(str(k), str(k)) == err.field_path
                    or err.field_path.startswith(OVERRIDE_ALIASES.get(str(k), str(k)))), None)
        raise ConfigError(file, f"overrides.{key}" if key is not None else "overrides",
                          f"{err.field_path}: {err.message}" if key is None else err.message) from None


def load_scenario(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load and validate a scenario (and its airframe with the overrides; ``overrides`` here
    add to / replace the file's). Raises ConfigError with file and field."""
    p = scenario_path(name_or_path)
    if not p.exists():
        raise ConfigError(p, "", f"no such scenario file (known scenarios: {', '.join(list_scenarios())})")
    cfg = load_dataclass(ScenarioConfig, read_yaml(p), p)
    merged = {**(cfg.overrides or {}), **(overrides or {})}
    airframe = apply_airframe_overrides(cfg.airframe, merged, p)
    n = len(airframe.rotors)
    for i, f in enumerate(cfg.faults):
        if f.target == "motor" and f.instance > n:
            raise ConfigError(p, f"faults[{i}].instance",
                              f"expected a motor number 1..{n} of {airframe.name} (0 = all), got {f.instance}")
    params: dict[str, float] = {}
    store = ParamStore()
    for name, value in (cfg.params or {}).items():
        problem = store.set(str(name), value)
        if problem:
            raise ConfigError(p, f"params.{name}", problem)
        params[str(name)] = value
    return Scenario(p, cfg, airframe, params)


def world_from_scenario(cfg: ScenarioConfig, seed: int):  # noqa: ANN201 - WorldConfig
    from ftcstack.harness.sitl import WindConfig, WorldConfig
    w = cfg.world.wind
    gust = w.gust
    wind = WindConfig(steady_ned_m_s=tuple(w.steady_ned_m_s),
                      gust_start_s=gust.start_s if gust else math.nan,
                      gust_duration_s=gust.duration_s if gust else 2.0,
                      gust_peak_ned_m_s=tuple(gust.peak_ned_m_s) if gust else (0.0, 0.0, 0.0),
                      turbulence_std_m_s=w.turbulence_std_m_s,
                      turbulence_length_m=w.turbulence_length_m)
    b = cfg.world.battery
    battery_cls = type(WorldConfig().battery)          # vehicles.base.BatteryWorld
    battery = battery_cls(initial_soc=b.initial_soc, soh=b.soh, cycles=b.cycles)
    return WorldConfig(seed=seed, exact_plant=cfg.world.exact_plant, wind=wind, battery=battery)


# --------------------------------------------------------------------------- the pilot


@dataclass
class StepRecord:
    """What became of one plan step (simulated seconds)."""

    index: int
    do: str
    t_start_s: float
    t_end_s: float = math.nan
    ok: bool = False
    note: str = ""


class PlanPilot:
    """Drives the commander through the plan, one step after the other, in lockstep (like
    :class:`ftcstack.harness.sitl.ScriptedPilot`). ``on_hover(t)`` is called when the takeoff ends.

    ``circle`` and ``patrol`` fly laps as missions of straight legs (a lap per mission, started
    again when it is finished, or ``laps`` laps in one). ``until: cutoff`` ends the step at the
    first tick the plant's TRUE terminal voltage under load is below the cut-off cells x
    cell_v_empty (``BAT1_V_EMPTY`` when set: the cut-off the monitor is told), ``t_cutoff_s``;
    this harness reads the truth, the stack never does. ``until: failsafe`` ends it when the
    commander has left the mission on its own (Return / Land: ``left_plan``) and the vehicle
    has landed and disarmed. A vehicle that leaves a ``laps`` step that way fails the step (the
    pilot does not interfere with the commander's Return)."""

    SETTLED_M_S = 0.3
    GOTO_ACCEPT_M = 0.5
    CUTOFF_EVERY = 5          # ticks between checks of the true voltage (until: cutoff), 50 Hz at 250 Hz

    def __init__(self, steps: tuple[PlanStep, ...], on_hover=None) -> None:  # noqa: ANN001
        self.steps = steps
        self.on_hover = on_hover
        self.index = 0
        self.started = False
        self.records: list[StepRecord] = []
        self.failure = ""
        self.completed = False
        self.t_hover_s = math.nan
        self._target = np.zeros(3)
        #: the instant the true loaded terminal voltage reached the cut-off (until: cutoff)
        self.t_cutoff_s = math.nan
        #: (time s, nav state name) when the commander left a circle / patrol mission
        self.left_plan: tuple[float, str] | None = None
        self.laps_done = 0
        self._lap_items: list[MissionItem] = []
        self._v_cut = math.nan

    @property
    def finished(self) -> bool:
        return self.completed or bool(self.failure)

    def step_at(self, t_s: float) -> StepRecord | None:
        for r in self.records:
            if r.t_start_s <= t_s and (not math.isfinite(r.t_end_s) or t_s < r.t_end_s):
                return r
        return None

    def _fail(self, sim: SitlVehicle, why: str) -> None:
        rec = self.records[-1] if self.records else None
        if rec is not None and not math.isfinite(rec.t_end_s):
            rec.t_end_s, rec.note = sim.t_s, why
        self.failure = why
        cmd = sim.autopilot.commander
        if cmd.armed and cmd.landed_state != LandedState.ON_GROUND and cmd.nav_state != NavState.AUTO_LAND:
            cmd.land()

    def __call__(self, sim: SitlVehicle) -> None:
        if self.finished:
            return
        cmd = sim.autopilot.commander
        est = sim.autopilot.estimate
        t = sim.t_s
        step = self.steps[self.index]
        if not self.started:
            if step.do == "takeoff":
                if not (sim.autopilot.status.prearm_ok and t > 1.0):
                    if t > 60.0:
                        self._fail(sim, f"step 0 (takeoff): not ready to arm ({sim.autopilot.status.prearm_reason})")
                    return
                ok, why = cmd.arm()
                if ok:
                    ok, why = cmd.takeoff(float(step.altitude_m))
            elif not cmd.armed and step.do not in ("land", "wait_landed"):
                ok, why = False, "vehicle not flying"
            else:
                ok, why = self._start(step, sim, est)
            self.records.append(StepRecord(self.index, step.do, t))
            self.started = True
            if not ok:
                self._fail(sim, f"step {self.index} ({step.do}): {why}")
                return
        rec = self.records[-1]
        elapsed = t - rec.t_start_s
        if step.do in LOOP_STEPS:
            verdict = self._loop(step, sim, t)
            if verdict:                              # left a laps step: failed, no interference
                rec.t_end_s, rec.note = t, verdict
                self.failure = f"step {self.index} ({step.do}): {verdict}"
                return
            done = verdict == ""
        else:
            done = self._done(step, sim, est, elapsed)
        if done:
            rec.t_end_s, rec.ok = t, True
            if step.do == "takeoff":
                self.t_hover_s = t
                if self.on_hover is not None:
                    self.on_hover(t)
            self.index += 1
            self.started = False
            if self.index == len(self.steps):
                self.completed = True
            return
        if not cmd.armed and step.do not in ("land", "wait_landed") and elapsed > 0.5 \
                and not (step.do in LOOP_STEPS and self.left_plan is not None):
            self._fail(sim, f"step {self.index} ({step.do}): the vehicle landed and disarmed")
            return
        timeout = step.timeout_s if step.timeout_s is not None else step.default_timeout_s()
        if elapsed > timeout:
            self._fail(sim, f"step {self.index} ({step.do}): timed out after {timeout:g} s")

    def _start(self, step: PlanStep, sim: SitlVehicle, est) -> tuple[bool, str]:  # noqa: ANN001
        cmd = sim.autopilot.commander
        if step.do == "hold":
            return True, ""
        if step.do == "land":
            return cmd.land() if cmd.armed else (True, "")
        if step.do == "wait_landed":
            return True, ""
        if est is None:
            return False, "no estimate"
        p = est.pos_ned_m
        if step.do == "square":
            s = float(step.side_m)
            speed = float(step.speed_m_s or 2.0)
            corners = [(s, 0.0), (s, s), (0.0, s), (0.0, 0.0)]
            cmd.set_mission([MissionItem((p[0] + n, p[1] + e, p[2]), speed_m_s=speed) for n, e in corners])
            return cmd.start_mission()
        if step.do in LOOP_STEPS:
            return self._start_loop(step, sim, p)
        if step.do == "goto":
            n, e = step.ne_m
            d = -float(step.altitude_m) if step.altitude_m is not None else math.nan
            self._target = np.array([n, e, d if math.isfinite(d) else p[2]])
            return cmd.goto(np.array([n, e, d]), speed_m_s=float(step.speed_m_s or math.nan))
        return False, f"unknown step {step.do!r}"

    def _start_loop(self, step: PlanStep, sim: SitlVehicle, p: np.ndarray) -> tuple[bool, str]:
        """Build one lap of a circle / patrol from the present position ``p`` and start it."""
        cmd = sim.autopilot.commander
        speed = float(step.speed_m_s or math.nan)
        d = -float(step.altitude_m) if step.altitude_m is not None else float(p[2])
        self.laps_done = 0
        self.left_plan = None
        b = sim.airframe.battery
        v_empty = float(sim.params["BAT1_V_EMPTY"]) if "BAT1_V_EMPTY" in sim.params else -1.0
        self._v_cut = b.cells * (v_empty if v_empty > 0 else b.cell_v_empty)
        if step.do == "circle":
            # PX4's Orbit (the commander's MAV_CMD_DO_ORBIT): a smooth circle at a constant
            # speed, clockwise seen from above, entered at its nearest point
            r = float(step.radius_m)
            cn, ce = (tuple(step.centre_ne_m) if step.centre_ne_m is not None
                      else (float(p[0]) + r, float(p[1])))
            speed = speed if math.isfinite(speed) else float(sim.params["MPC_XY_CRUISE"])
            return cmd.orbit(np.array([cn, ce, d]), r, speed)
        # patrol: a square from the south-west corner: north, east, south, west (clockwise)
        h = 0.5 * float(step.side_m)
        cn, ce = (tuple(step.centre_ne_m) if step.centre_ne_m is not None
                  else (float(cmd.home_ned_m[0]), float(cmd.home_ned_m[1])))
        pts = [(cn + h, ce - h), (cn + h, ce + h), (cn - h, ce + h), (cn - h, ce - h)]
        far = math.hypot(float(p[0]) - pts[-1][0], float(p[1]) - pts[-1][1]) > 1.0
        entry = [pts[-1]] if far else []
        self._lap_items = [MissionItem((n, e, d), speed_m_s=speed) for n, e in pts]
        laps = step.laps if step.laps is not None else 1
        items = [MissionItem((n, e, d), speed_m_s=speed) for n, e in entry] + self._lap_items * laps
        cmd.set_mission(items)
        return cmd.start_mission()

    def _loop(self, step: PlanStep, sim: SitlVehicle, t: float) -> str | None:
        """A circle / patrol tick: None = go on, "" = the step is done, else why it failed."""
        cmd = sim.autopilot.commander
        if self.left_plan is None:
            # the truth at 50 Hz (the log's rate; PlantTruth costs ~50 us to build)
            if step.until == "cutoff" and sim.ticks % self.CUTOFF_EVERY == 0 \
                    and sim.plant.truth().battery_voltage_v < self._v_cut:
                self.t_cutoff_s = t
                return ""
            if step.do == "circle":
                if cmd.nav_state != NavState.ORBIT:
                    self.left_plan = (t, cmd.nav_state.name)
                    return None if step.until == "failsafe" else \
                        f"the commander left the plan ({cmd.nav_state.name})"
                o = cmd._orbit
                self.laps_done = int(o.laps) if o is not None else self.laps_done
                return "" if step.laps is not None and self.laps_done >= step.laps else None
            lap_over = cmd.mission_finished and cmd.nav_state == NavState.AUTO_LOITER
            if cmd.nav_state != NavState.AUTO_MISSION and not lap_over:
                self.left_plan = (t, cmd.nav_state.name)
                if step.until != "failsafe":
                    return f"the commander left the plan ({cmd.nav_state.name})"
                return None
            if lap_over:
                self.laps_done += step.laps if step.laps is not None else 1
                if step.laps is not None:
                    return ""
                cmd.set_mission(list(self._lap_items))               # until: another lap
                ok, why = cmd.start_mission()
                if not ok:
                    return f"lap {self.laps_done + 1} not started: {why}"
            return None
        # until: failsafe, the commander is bringing it down: done once landed and disarmed
        return "" if not cmd.armed else None

    def _done(self, step: PlanStep, sim: SitlVehicle, est, elapsed: float) -> bool:  # noqa: ANN001
        cmd = sim.autopilot.commander
        settled = est is not None and float(np.linalg.norm(est.vel_ned_m_s)) < self.SETTLED_M_S
        if step.do == "takeoff":
            return cmd.landed_state == LandedState.IN_AIR and cmd.nav_state == NavState.AUTO_LOITER
        if step.do == "hold":
            return elapsed >= float(step.duration_s)
        if step.do == "square":
            return cmd.mission_finished and settled
        if step.do == "goto":
            return est is not None and settled and \
                float(np.linalg.norm(est.pos_ned_m - self._target)) < self.GOTO_ACCEPT_M
        return not cmd.armed            # land, wait_landed


# --------------------------------------------------------------------------- recording


class _Columns:
    """Preallocated, growing float columns (one row per tick)."""

    def __init__(self, widths: dict[str, int], rows: int = 65536) -> None:
        self.widths = widths
        self.data = {k: np.full((rows, w), np.nan) for k, w in widths.items()}
        self.n = 0

    def row(self) -> dict[str, np.ndarray]:
        if self.n == len(next(iter(self.data.values()))):
            for k, a in self.data.items():
                self.data[k] = np.concatenate([a, np.full_like(a, np.nan)])
        i = self.n
        self.n += 1
        return {k: a[i] for k, a in self.data.items()}

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: a[: self.n].copy() for k, a in self.data.items()}


@dataclass
class ScenarioTrace:
    """Per-tick record of what the stack reported and the injected truth (for the scorer).

    ``iso_act`` (k, n) and ``iso_sen`` (k, len(SENSOR_NAMES)) are 0/1 masks of the isolated
    units; ``eff``/``eff_std`` the effectiveness estimate; ``true_eff`` the injected truth
    (NaN = not a multiplicative fault)."""

    t_s: np.ndarray
    detected: np.ndarray
    iso_act: np.ndarray
    iso_sen: np.ndarray
    eff: np.ndarray
    eff_std: np.ndarray
    true_eff: np.ndarray

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        np.savez_compressed(p, **dataclasses.asdict(self), sensor_names=np.array(SENSOR_NAMES))
        return p


class TraceRecorder:
    """Called after each tick: stores the FaultReport and the plant's injected truth."""

    def __init__(self, n_act: int) -> None:
        self.n = n_act
        self.cols = _Columns({"t": 1, "det": 1, "iso_act": n_act, "iso_sen": len(SENSOR_NAMES),
                              "eff": n_act, "eff_std": n_act, "true_eff": n_act})
        self._sensor_index = {s: i for i, s in enumerate(SENSOR_NAMES)}
        self._true_eff = np.ones(n_act)
        self._last_touchdown = math.nan
        #: every new touchdown speed the plant reported (sampled at the log rate)
        self.touchdown_speeds: list[float] = []

    def __call__(self, sim: SitlVehicle) -> None:
        r = self.cols.row()
        r["t"][0] = sim.t_s
        rep = sim.autopilot.fault_report
        if rep is not None:
            r["det"][0] = float(rep.detected)
            r["iso_act"][:] = 0.0
            for i in rep.isolated_actuators:
                if 0 <= i < self.n:
                    r["iso_act"][i] = 1.0
            r["iso_sen"][:] = 0.0
            for name in rep.isolated_sensors:
                j = self._sensor_index.get(name)
                if j is not None:
                    r["iso_sen"][j] = 1.0
            r["eff"][:] = rep.effectiveness
            r["eff_std"][:] = rep.effectiveness_std
        else:
            r["det"][0] = 0.0
            r["iso_act"][:] = 0.0
            r["iso_sen"][:] = 0.0
        if sim.ticks % sim.log_divider == 1 or sim.log_divider == 1:   # truth at the log rate
            truth = sim.plant.truth()
            self._true_eff = truth.thrust_effectiveness
            v = abs(float(truth.touchdown_speed_m_s))
            if math.isfinite(v) and v != self._last_touchdown:
                self._last_touchdown = v
                self.touchdown_speeds.append(v)
        r["true_eff"][:] = self._true_eff

    def trace(self) -> ScenarioTrace:
        a = self.cols.arrays()
        return ScenarioTrace(a["t"][:, 0], a["det"][:, 0] > 0.5, a["iso_act"] > 0.5,
                             a["iso_sen"] > 0.5, a["eff"], a["eff_std"], a["true_eff"])


def fault_unit(spec) -> str:  # noqa: ANN001
    t = getattr(spec.target, "value", spec.target)
    return f"motor{spec.instance}" if t == "motor" else str(t)


def true_effectiveness(spec) -> float:  # noqa: ANN001
    """The injected thrust effectiveness of a motor fault (NaN = not multiplicative)."""
    kind = getattr(spec.kind, "value", spec.kind)
    if kind == "off":
        return 0.0
    if kind in ("effectiveness", "prop_damage"):
        return float(spec.value)
    return math.nan


# --------------------------------------------------------------------------- scoring


def _unit_masks(trace: ScenarioTrace) -> dict[str, np.ndarray]:
    units = {f"motor{i + 1}": trace.iso_act[:, i] for i in range(trace.iso_act.shape[1])}
    units.update({name: trace.iso_sen[:, j] for j, name in enumerate(SENSOR_NAMES)})
    return units


def _unit_matches(spec, unit: str) -> bool:  # noqa: ANN001
    if getattr(spec.target, "value", spec.target) == "motor" and spec.instance == 0:
        return unit.startswith("motor")
    return fault_unit(spec) == unit


def _onsets(mask: np.ndarray) -> np.ndarray:
    m = mask.astype(bool)
    prev = np.concatenate([[False], m[:-1]])
    return np.flatnonzero(m & ~prev)


def false_alarms(trace: ScenarioTrace, faults: list, grace_s: float = FALSE_ALARM_GRACE_S
                 ) -> list[tuple[float, str]]:
    """(time, unit) of every false alarm (see the module doc); ``unit`` 'detected' for a
    detection with no fault active."""
    out: list[tuple[float, str]] = []
    t = trace.t_s
    for unit, mask in _unit_masks(trace).items():
        for k in _onsets(mask):
            tk = float(t[k])
            if not any(_unit_matches(f, unit) and f.start_s <= tk <= f.end_s + grace_s for f in faults):
                out.append((tk, unit))
    for k in _onsets(trace.detected):
        tk = float(t[k])
        if not any(f.start_s <= tk <= f.end_s + grace_s for f in faults):
            out.append((tk, "detected"))
    return sorted(out)


@dataclass
class FaultOutcome:
    """Score of one injected fault."""

    unit: str
    kind: str
    start_s: float
    detection_delay_s: float | None = None   # first 'detected' at or after the start
    isolation_delay_s: float | None = None   # first isolation of the right unit
    true_effectiveness: float | None = None
    estimate_final: float | None = None
    estimate_error: float | None = None      # |estimate - truth| at the end of the window
    estimate_settle_s: float | None = None   # error within tolerance from then on (None = never)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: floats rounded, non-finite ones as None."""
        return {k: ((round(v, 4) if math.isfinite(v) else None) if isinstance(v, float) else v)
                for k, v in dataclasses.asdict(self).items()}


def score_faults(trace: ScenarioTrace, faults: list, window_end_s: float, tol: float = 0.05
                 ) -> list[FaultOutcome]:
    """Detection/isolation delay and estimate error of each fault (see the module doc)."""
    t = trace.t_s
    units = _unit_masks(trace)
    out = []
    for f in faults:
        o = FaultOutcome(fault_unit(f), getattr(f.kind, "value", f.kind), float(f.start_s))
        after = t >= f.start_s - 1e-9
        k = np.flatnonzero(after & trace.detected)
        if len(k):
            o.detection_delay_s = float(t[k[0]] - f.start_s)
        cand = [m for u, m in units.items() if _unit_matches(f, u)]
        if cand:
            iso = np.any(np.stack(cand), axis=0)
            k = np.flatnonzero(after & iso)
            if len(k):
                o.isolation_delay_s = float(t[k[0]] - f.start_s)
        truth = true_effectiveness(f) if getattr(f.target, "value", f.target) == "motor" else math.nan
        if math.isfinite(truth) and f.instance >= 1:
            i = f.instance - 1
            o.true_effectiveness = truth
            sel = after & (t <= window_end_s)
            if np.any(sel):
                err = np.abs(trace.eff[sel, i] - truth)
                err = np.where(np.isfinite(err), err, np.inf)
                ts = t[sel]
                last = ts[-1]
                tail = ts >= last - 0.5
                o.estimate_final = float(np.nanmean(trace.eff[sel, i][tail]))
                o.estimate_error = float(abs(o.estimate_final - truth))
                bad = np.flatnonzero(err > tol)
                if len(bad) == 0:
                    o.estimate_settle_s = 0.0
                elif bad[-1] < len(err) - 1:
                    o.estimate_settle_s = float(ts[bad[-1] + 1] - f.start_s)
        out.append(o)
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def deviation_metrics(cols: dict[str, np.ndarray], t0_s: float, t1_s: float,
                      t_end_s: float | None = None) -> dict[str, float]:
    """Deviations in [t0, t1] relative to the second before t0 (module doc); tilt until
    ``t_end_s`` (default the log's end). NaN when the window holds no airborne sample."""
    t = cols["t_s"]
    air = cols["truth.on_ground"] < 0.5
    win = (t >= t0_s) & (t <= t1_s) & air
    base = (t >= t0_s - BASELINE_S) & (t < t0_s)
    if not np.any(base):
        base = win & (t <= t0_s + 0.1)
    res = {"alt_dev_m": math.nan, "pos_dev_m": math.nan, "att_dev_deg": math.nan,
           "tilt_dev_deg": math.nan, "yaw_dev_deg": math.nan, "tilt_max_deg": math.nan}
    tilt_rows = (t >= t0_s) & (t <= (t_end_s if t_end_s is not None else t[-1] if len(t) else 0.0)) & air
    if np.any(tilt_rows):
        tilt = np.arccos(np.clip(np.cos(cols["truth.roll_rad"][tilt_rows]) *
                                 np.cos(cols["truth.pitch_rad"][tilt_rows]), -1.0, 1.0))
        res["tilt_max_deg"] = float(np.degrees(np.max(tilt)))
    if not np.any(win):
        return res
    dev = np.stack([cols[f"truth.pos_{a}_m"] - cols[f"sp.pos_{a}_m"] for a in "ned"], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # an all-NaN column -> NaN -> 0
        b = np.nanmean(dev[base], axis=0) if np.any(base) else np.zeros(3)
    b = np.where(np.isfinite(b), b, 0.0)
    d = dev[win] - b
    if np.any(np.isfinite(d[:, 2])):
        res["alt_dev_m"] = float(np.nanmax(np.abs(d[:, 2])))
    h = np.hypot(d[:, 0], d[:, 1])
    if np.any(np.isfinite(h)):
        res["pos_dev_m"] = float(np.nanmax(h))
    r, p, y = (cols[f"truth.{a}_rad"] for a in ("roll", "pitch", "yaw"))
    src = base if np.any(base) else win
    r0, p0 = float(np.mean(r[src])), float(np.mean(p[src]))
    y0 = float(np.angle(np.mean(np.exp(1j * y[src]))))
    # attitude deviation per axis (the larger of |d roll| and |d pitch|, as FTC papers plot
    # them); the tilt-vector deviation hypot(d roll, d pitch) beside it (reported, ~1.4x more
    # for a diagonal motor's loss)
    res["att_dev_deg"] = float(np.degrees(max(np.max(np.abs(r[win] - r0)),
                                              np.max(np.abs(p[win] - p0)))))
    res["tilt_dev_deg"] = float(np.degrees(np.max(np.hypot(r[win] - r0, p[win] - p0))))
    res["yaw_dev_deg"] = float(np.degrees(np.max(np.abs(_wrap(y[win] - y0)))))
    return res


def touchdown_speed(cols: dict[str, np.ndarray], plant_speeds: list[float]) -> float:
    """The hardest touchdown of the flight, m/s: the largest of the plant's reported touchdown
    speeds (it keeps only the last one, and a settling vehicle makes small hops after the real
    contact) and of the true descent speed in the last logged row before each ground contact."""
    og = cols["truth.on_ground"] > 0.5
    edges = np.flatnonzero(og[1:] & ~og[:-1])
    from_log = [float(cols["truth.vel_d_m_s"][k]) for k in edges]
    return max([abs(v) for v in plant_speeds] + [v for v in from_log if v > 0.0], default=math.nan)


#: STATUSTEXTs of the battery story (commander.battery_check, the Return and the landing)
BATTERY_EVENT_PREFIXES = ("Battery ", "Remaining flight time", "Returning to launch", "Landing")
#: the true cut-off is not looked for in the log this soon after the takeoff (lift-off surge)
LIFTOFF_S = 5.0
#: fractions of the flight at which the endurance-prediction curve is reported
FE_CURVE_FRACS = tuple(round(0.1 * k, 1) for k in range(1, 11))


def _battery_failsafe_kind(text: str) -> str | None:
    """'flight_time' / 'battery_level' for a battery STATUSTEXT that acts (Return / Land)."""
    if not (text.endswith(": Return") or text.endswith(": Land")):
        return None
    if text.startswith("Remaining flight time"):
        return "flight_time"
    if text.startswith("Battery "):
        return "battery_level"
    return None


def battery_metrics(cols: dict[str, np.ndarray], events: list[tuple[float, str]], v_cut_v: float,
                    crit_thr: float, t_cutoff_s: float = math.nan, soc_from_s: float = 60.0,
                    fe_from_frac: float = 0.25) -> dict[str, Any]:
    """The battery story of a flight log (bat.* estimates against truth.battery_*); {} without
    a flight or an estimate.

    * true endurance = takeoff (first airborne row) -> the first instant the TRUE terminal
      voltage under load is below ``v_cut_v`` (``t_cutoff_s`` when the pilot saw it at 50 Hz,
      else the first such airborne log row LIFTOFF_S after the takeoff); NaN when the flight
      ended before. A momentary load peak counts (a patrol's stop-and-go corners);
    * SoC error: max |bat.soc - truth| from ``soc_from_s`` (since boot) to touchdown; coulomb
      counting: its error (truth - bat.soc_cc) at the end and its drift, the least-squares
      slope of that error against the charge drawn (truth SoC drop): a current gain error g
      gives g;
    * endurance: error of every prediction from ``fe_from_frac`` of the true endurance to the
      cut-off, (t + bat.rmt_s - t_cut) / true endurance (> 0: predicted too long), and the curve
      at FE_CURVE_FRACS;
    * touchdown: true and estimated SoC, the critical level in SoC = eod + crit_thr (1 - eod)
      (eod = the monitor's eod_soc under the flight load: at the first battery failsafe, else at
      the cut-off or the last airborne row), distance from where it stood before the takeoff;
    * events: the battery STATUSTEXTs with their times, the first acting failsafe and its kind."""
    t = cols["t_s"]
    air = cols["truth.on_ground"] < 0.5
    soc_est, soc_true = cols["bat.soc"], cols["truth.battery_soc"]
    if not np.any(air) or not np.any(np.isfinite(soc_est)):
        return {}
    k_to = int(np.flatnonzero(air)[0])
    k_air_last = int(np.flatnonzero(air)[-1])
    k_td = min(k_air_last + 1, len(t) - 1)
    t_to, t_td = float(t[k_to]), float(t[k_td])
    landed = bool(not air[k_td])
    source = "plan" if math.isfinite(t_cutoff_s) else "log"
    if not math.isfinite(t_cutoff_s):                 # not the lift-off surge (an X8: ~110 A)
        below = np.flatnonzero(air & (t >= t_to + LIFTOFF_S) & (cols["truth.battery_v"] < v_cut_v))
        t_cutoff_s = float(t[below[0]]) if len(below) else math.nan
    e_true = t_cutoff_s - t_to
    t_end = t_cutoff_s if math.isfinite(t_cutoff_s) else t_td
    k_end = min(int(np.searchsorted(t, t_end)), len(t) - 1)
    out: dict[str, Any] = {"takeoff_s": t_to, "touchdown_s": t_td if landed else math.nan,
                           "cutoff_s": t_cutoff_s, "cutoff_source": source,
                           "true_endurance_s": e_true, "v_cut_v": v_cut_v}
    sel = (t >= soc_from_s) & (t <= t_td) & np.isfinite(soc_est)
    err = np.abs(soc_est - soc_true)
    out["soc_error_max"] = float(np.max(err[sel])) if np.any(sel) else math.nan
    out["soc_error_max_at_s"] = float(t[sel][np.argmax(err[sel])]) if np.any(sel) else math.nan
    out["soc_error_end"] = float(err[k_end])
    cc_err = soc_true - cols["bat.soc_cc"]
    out["soc_cc_error_end"] = float(cc_err[k_end])
    fit = np.isfinite(cc_err) & np.isfinite(soc_true) & (t <= t_end)
    if np.count_nonzero(fit) > 10:
        drawn = soc_true[np.flatnonzero(fit)[0]] - soc_true[fit]
        if float(np.ptp(drawn)) > 1e-3:
            out["soc_cc_drift"] = float(np.polyfit(drawn, cc_err[fit], 1)[0])
    out.setdefault("soc_cc_drift", math.nan)
    rmt = cols["bat.rmt_s"]
    if math.isfinite(e_true) and e_true > 0:
        rel = (t + rmt - t_cutoff_s) / e_true
        win = (t >= t_to + fe_from_frac * e_true) & (t <= t_cutoff_s) & np.isfinite(rel)
        out["endurance_error_max"] = float(np.max(np.abs(rel[win]))) if np.any(win) else math.nan
        curve = []
        for f in FE_CURVE_FRACS:
            k = min(int(np.searchsorted(t, t_to + f * e_true)), len(t) - 1)
            curve.append([f, float(rel[k]), float(cols["bat.fe_s"][k]), float(t[k])])
        out["endurance_curve"] = curve               # [fraction, error, predicted FE s, t s]
    else:
        out["endurance_error_max"] = math.nan
        out["endurance_curve"] = []
    k_soh = k_end if math.isfinite(t_cutoff_s) else k_air_last
    out["soh_end"] = float(cols["bat.soh"][k_soh])
    out["soh_true"] = float(cols["truth.battery_soh"][k_soh])
    out["soh_error_end"] = abs(out["soh_end"] - out["soh_true"])
    out["r_int_end_ohm"] = float(cols["bat.r_int"][k_soh])
    story = [(float(te), str(text)) for te, text in events if str(text).startswith(BATTERY_EVENT_PREFIXES)]
    out["events"] = [[round(te, 2), text] for te, text in story]
    acting = [(te, _battery_failsafe_kind(text)) for te, text in story if _battery_failsafe_kind(text)]
    out["failsafe_kind"] = acting[0][1] if acting else "none"
    out["failsafe_s"] = acting[0][0] if acting else math.nan
    out["failsafe_after_takeoff_s"] = acting[0][0] - t_to if acting else math.nan
    t_eod = acting[0][0] if acting else t_end
    k_eod = min(int(np.searchsorted(t, t_eod)), k_air_last)
    eod = float(cols["bat.eod_soc"][k_eod])
    out["eod_soc_flight"] = eod
    out["critical_soc"] = eod + crit_thr * (1.0 - eod) if math.isfinite(eod) else math.nan
    out["touchdown_soc_true"] = float(soc_true[k_td]) if landed else math.nan
    out["touchdown_soc_est"] = float(soc_est[k_td]) if landed else math.nan
    k_home = max(k_to - 1, 0)                         # where it stood before the takeoff
    out["touchdown_home_m"] = float(math.hypot(cols["truth.pos_n_m"][k_td] - cols["truth.pos_n_m"][k_home],
                                               cols["truth.pos_e_m"][k_td] - cols["truth.pos_e_m"][k_home])) \
        if landed else math.nan
    w = cols["bat.warning"][k_to:k_td + 1]
    out["warning_max"] = int(np.nanmax(w)) if np.any(np.isfinite(w)) else 0
    return out


@dataclass(frozen=True)
class Check:
    """One expectation: what, the measured figure, the bound, and whether it holds."""

    name: str
    measured: Any
    bound: Any
    ok: bool

    def line(self) -> str:
        return f"{'PASS' if self.ok else 'FAIL'}  {self.name}: {_fmt(self.measured)} (expect {self.bound})"


def _fmt(v: Any) -> str:
    if v is None:
        return "never"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3f}"
    return str(v)


def _le(name: str, value: float | None, bound: float) -> Check:
    ok = value is not None and math.isfinite(value) and value <= bound
    return Check(name, value, f"<= {bound:g}", bool(ok))


def evaluate(metrics: dict[str, Any], expect: ExpectConfig) -> list[Check]:
    """The checks of ``expect`` on a metrics dict (as :func:`score` builds it)."""
    checks: list[Check] = []
    faults = metrics["faults"]
    if expect.isolated_actuators is not None:
        want = sorted(f"motor{m}" for m in expect.isolated_actuators)
        got = sorted(u for u in metrics["isolated_units"] if u.startswith("motor"))
        checks.append(Check("isolated actuators", got, want, got == want))
    if expect.isolated_sensors is not None:
        want = sorted(expect.isolated_sensors)
        got = sorted(u for u in metrics["isolated_units"] if not u.startswith("motor"))
        checks.append(Check("isolated sensors", got, want, got == want))
    if expect.max_detection_delay_s is not None:
        for f in faults:
            checks.append(_le(f"isolation delay {f['unit']} ({f['kind']}) [s]",
                              f["isolation_delay_s"], expect.max_detection_delay_s))
    for key, name in (("max_alt_dev_m", "alt_dev_m"), ("max_pos_dev_m", "pos_dev_m"),
                      ("max_att_dev_deg", "att_dev_deg"), ("max_yaw_dev_deg", "yaw_dev_deg"),
                      ("max_tilt_deg", "tilt_max_deg"), ("max_touchdown_m_s", "touchdown_speed_m_s")):
        bound = getattr(expect, key)
        if bound is not None:
            checks.append(_le(name, metrics[name], bound))
    if expect.max_estimate_error is not None or expect.max_estimate_settle_s is not None:
        tol = expect.max_estimate_error
        for f in faults:
            if f["true_effectiveness"] is None:
                continue
            if tol is not None:
                checks.append(_le(f"estimate error {f['unit']}", f["estimate_error"], tol))
            if expect.max_estimate_settle_s is not None:
                checks.append(_le(f"estimate settle {f['unit']} [s]", f["estimate_settle_s"],
                                  expect.max_estimate_settle_s))
    if expect.zero_false_alarms:
        n = metrics["false_alarm_count"]
        checks.append(Check("false alarms", n, 0, n == 0))
    if expect.must_land:
        checks.append(Check("landed and disarmed", metrics["landed"], True, bool(metrics["landed"])))
    if expect.must_complete:
        checks.append(Check("plan completed", metrics["completed"], True, bool(metrics["completed"])))
    bat = metrics.get("battery") or {}
    if expect.max_soc_error is not None:
        checks.append(_le(f"battery SoC error after {expect.soc_error_from_s:g} s",
                          bat.get("soc_error_max"), expect.max_soc_error))
    if expect.max_endurance_error is not None:
        checks.append(_le(f"endurance prediction error from {100 * expect.endurance_from_frac:g} % "
                          "of the flight [fraction]", bat.get("endurance_error_max"),
                          expect.max_endurance_error))
    if expect.max_soh_error is not None:
        checks.append(_le("battery SoH error at the end", bat.get("soh_error_end"), expect.max_soh_error))
    if expect.battery_failsafe is not None:
        got = bat.get("failsafe_kind", "none")
        checks.append(Check("first battery failsafe", got, expect.battery_failsafe,
                            got == expect.battery_failsafe))
    if expect.land_above_critical:
        crit = bat.get("critical_soc")
        soc = [bat.get("touchdown_soc_true"), bat.get("touchdown_soc_est")]
        ok = all(isinstance(v, float) and math.isfinite(v) for v in [crit, *soc]) and min(soc) > crit
        checks.append(Check("touchdown SoC (truth, estimate) above the critical level",
                            [None if v is None else round(v, 4) for v in soc],
                            f"> {_fmt(crit)}", bool(ok)))
    if expect.max_home_distance_m is not None:
        checks.append(_le("touchdown distance from home [m]", bat.get("touchdown_home_m"),
                          expect.max_home_distance_m))
    return checks


def is_battery_scenario(cfg: ScenarioConfig) -> bool:
    """Whether a scenario is about the battery (its metrics get a ``battery`` block, its run a
    battery plot): battery expectations, circle / patrol steps, battery faults or a world pack."""
    e = cfg.expect
    return (any(v is not None for v in (e.max_soc_error, e.max_endurance_error, e.max_soh_error,
                                        e.battery_failsafe, e.max_home_distance_m))
            or e.land_above_critical or any(st.do in LOOP_STEPS for st in cfg.plan)
            or any(f.target in ("battery", "battery_sensor") for f in cfg.faults)
            or cfg.world.battery != BatteryScenario())


def score(trace: ScenarioTrace, faults: list, cols: dict[str, np.ndarray], records: list[StepRecord],
          t_hover_s: float, landed: bool, completed: bool, failure: str, touchdown_m_s: float,
          tol: float = 0.05) -> dict[str, Any]:
    """All metrics of a run (JSON-ready dict)."""
    t_last = float(trace.t_s[-1]) if len(trace.t_s) else 0.0
    if faults:
        t0 = min(f.start_s for f in faults)
        t_last_fault = max(f.start_s for f in faults)
        step = next((r for r in records if r.t_start_s <= t_last_fault
                     and (not math.isfinite(r.t_end_s) or t_last_fault < r.t_end_s)), None)
        t1 = step.t_end_s if step is not None and math.isfinite(step.t_end_s) else t_last
    else:
        t0 = t_hover_s if math.isfinite(t_hover_s) else 0.0
        land = next((r.t_start_s for r in records if r.do in ("land", "wait_landed")), math.nan)
        t1 = land if math.isfinite(land) else t_last
    outcomes = score_faults(trace, faults, t1, tol)
    alarms = false_alarms(trace, faults)
    isolated = sorted(u for u, m in _unit_masks(trace).items() if np.any(m))
    dev = deviation_metrics(cols, t0, t1)
    delays = [o.isolation_delay_s for o in outcomes]
    detections = [o.detection_delay_s for o in outcomes]

    def worst(values: list[float | None]) -> float | None:
        return max(values) if values and all(v is not None for v in values) else None

    m: dict[str, Any] = {
        "window_s": [round(t0, 3), round(t1, 3)],
        "detection_delay_s": worst(detections),   # the slowest fault's; None = one never
        "isolation_delay_s": worst(delays),
        "isolation_correct": bool(all(d is not None for d in delays)
                                  and not any(u != "detected" for _, u in alarms)),
        "isolated_units": isolated,
        "false_alarm_count": len(alarms),
        "false_alarms": [[round(tk, 3), u] for tk, u in alarms[:50]],
        "estimate_error_max": max((o.estimate_error for o in outcomes if o.estimate_error is not None),
                                  default=None),
        **dev,
        "touchdown_speed_m_s": touchdown_m_s,
        "landed": bool(landed),
        "completed": bool(completed),
        "failure": failure,
        "steps": [{k: round(v, 4) if isinstance(v, float) else v for k, v in dataclasses.asdict(r).items()}
                  for r in records],
        "faults": [o.as_dict() for o in outcomes],
    }
    return {k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else
                (None if isinstance(v, float) else v)) for k, v in m.items()}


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
                         + (f", estimate {_fmt(f['estimate_final'])} (truth {f['true_effectiveness']:g}, "
                            f"settled {_after(f['estimate_settle_s'])})"
                            if f["true_effectiveness"] is not None else ""))
        lines.append(f"  isolated {m['isolated_units'] or 'nothing'}; false alarms {m['false_alarm_count']}")
        lines.append(f"  window {m['window_s'][0]:.1f}-{m['window_s'][1]:.1f} s: altitude dev "
                     f"{_fmt(m['alt_dev_m'])} m, position dev {_fmt(m['pos_dev_m'])} m, attitude dev "
                     f"{_fmt(m['att_dev_deg'])} deg (tilt vector {_fmt(m.get('tilt_dev_deg', math.nan))} deg), yaw dev {_fmt(m['yaw_dev_deg'])} deg, max tilt "
                     f"{_fmt(m['tilt_max_deg'])} deg")
        lines.append(f"  touchdown {_fmt(m['touchdown_speed_m_s'])} m/s, landed {m['landed']}, "
                     f"plan completed {m['completed']}")
        b = m.get("battery") or {}
        if b:
            lines.append(f"  battery: takeoff {_fmt(b['takeoff_s'])} s, true cut-off {_fmt(b['cutoff_s'])} s "
                         f"(true endurance {_fmt(b['true_endurance_s'])} s), SoC error max "
                         f"{_fmt(b['soc_error_max'])} (after {b.get('soc_from_s', 60.0):g} s), coulomb "
                         f"error at the end {_fmt(b['soc_cc_error_end'])} (drift "
                         f"{_fmt(b['soc_cc_drift'])} per SoC drawn), SoH {_fmt(b['soh_end'])} (truth "
                         f"{_fmt(b['soh_true'])})")
            if b.get("endurance_curve") and b.get("cutoff_source") == "plan":   # flown to the cut-off
                lines.append("  endurance prediction error [% of the true endurance] at "
                             + ", ".join(f"{100 * f:.0f} %: {_pct(e)}" for f, e, *_ in b["endurance_curve"])
                             + f"; max from {100 * b.get('fe_from_frac', 0.25):g} %: "
                             + _pct(b["endurance_error_max"]))
            lines.append(f"  battery failsafe: {b['failsafe_kind']}"
                         + (f" at {b['failsafe_s']:.1f} s ({b['failsafe_after_takeoff_s']:.1f} s after takeoff)"
                            if b["failsafe_kind"] != "none" else "")
                         + f"; touchdown SoC truth {_fmt(b['touchdown_soc_true'])}, estimate "
                         f"{_fmt(b['touchdown_soc_est'])} (critical level {_fmt(b['critical_soc'])}), "
                         f"{_fmt(b['touchdown_home_m'])} m from home")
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


__all__ = ["Check", "ExpectConfig", "battery_metrics", "is_battery_scenario", "parse_seeds", "run_campaign", "FaultEntry", "PlanPilot", "PlanStep", "Scenario",
           "ScenarioConfig", "ScenarioResult", "ScenarioTrace", "deviation_metrics", "evaluate",
           "false_alarms", "list_scenarios", "load_scenario", "run_scenario", "score",
           "score_faults", "scenario_path"]


# --------------------------------------------------------------------------- campaigns

#: the campaign table's columns: (header, metrics key or a function of the report)
CAMPAIGN_COLUMNS: tuple[tuple[str, str], ...] = (
    ("scenario", "scenario"), ("seed", "seed"), ("pass", "passed"),
    ("detect_delay_s", "detection_delay_s"), ("isolate_delay_s", "isolation_delay_s"),
    ("isolation_ok", "isolation_correct"),
    ("est_err", "estimate_error_max"), ("false_alarms", "false_alarm_count"),
    ("alt_dev_m", "alt_dev_m"), ("pos_dev_m", "pos_dev_m"), ("att_dev_deg", "att_dev_deg"), ("tilt_dev_deg", "tilt_dev_deg"),
    ("tilt_max_deg", "tilt_max_deg"), ("touchdown_m_s", "touchdown_speed_m_s"),
    ("completed", "completed"), ("landed", "landed"), ("failed_checks", "failed_checks"),
    ("wall_s", "wall_time_s"),
)


def parse_seeds(text: str) -> list[int]:
    """``1-5`` | ``1,3,7`` | ``2`` | a mix (``1-3,9``) -> the seeds; ValueError when malformed."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo or lo < 0:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                v = int(part)
                if v < 0:
                    raise ValueError
                seeds.append(v)
        except ValueError:
            raise ValueError(f"expected seeds like 1-5 or 1,2,3, got {text!r}") from None
    return seeds


def campaign_row(result: ScenarioResult) -> dict[str, Any]:
    rep = result.report()
    rep["failed_checks"] = "; ".join(c.name for c in result.checks if not c.ok)
    return {head: rep.get(key) for head, key in CAMPAIGN_COLUMNS}


def _campaign_job(job: tuple[int, str, int, str | None]) -> tuple[int, dict[str, Any]]:
    index, name, seed, out = job
    try:
        result = run_scenario(name, seed)
    except Exception as err:  # noqa: BLE001 - one broken run must not end the campaign
        row = {head: None for head, _ in CAMPAIGN_COLUMNS}
        row.update(scenario=str(name), seed=seed, **{"pass": False}, failed_checks=f"error: {err}")
        return index, row
    if out:
        result.save(Path(out) / f"{result.name}_s{seed}", plot=False)
    return index, campaign_row(result)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def campaign_table_markdown(rows: list[dict[str, Any]]) -> str:
    heads = [h for h, _ in CAMPAIGN_COLUMNS]
    lines = ["| " + " | ".join(heads) + " |", "| " + " | ".join("---" for _ in heads) + " |"]
    lines += ["| " + " | ".join(_cell(r.get(h)) for h in heads) + " |" for r in rows]
    passed = sum(1 for r in rows if r.get("pass"))
    lines.append(f"\n{passed} of {len(rows)} runs passed.")
    return "\n".join(lines)


def campaign_table_csv(rows: list[dict[str, Any]], path: str | Path) -> Path:
    import csv
    p = Path(path)
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[h for h, _ in CAMPAIGN_COLUMNS])
        w.writeheader()
        for r in rows:
            w.writerow({h: _cell(r.get(h)) for h in w.fieldnames})
    return p


def run_campaign(names: list[str], seeds: list[int] | None, jobs: int = 1,
                 out_dir: str | Path | None = None, progress=None) -> list[dict[str, Any]]:  # noqa: ANN001
    """Every scenario x seed (``seeds`` None = each file's ``seeds``), ``jobs`` processes;
    ``progress(done, total, row)`` after each run. Rows in (scenario, seed) order. Each
    scenario is loaded first, so a bad file fails the campaign before anything runs."""
    work: list[tuple[int, str, int, str | None]] = []
    for name in names:
        sc = load_scenario(name)
        for seed in (seeds if seeds is not None else sc.config.seed_list):
            work.append((len(work), str(name), int(seed), str(out_dir) if out_dir else None))
    done: list[tuple[int, dict[str, Any]]] = []
    if jobs <= 1 or len(work) <= 1:
        results = map(_campaign_job, work)
        pool = None
    else:
        import multiprocessing as mp
        pool = mp.get_context("spawn").Pool(min(jobs, len(work)))
        results = pool.imap_unordered(_campaign_job, work)
    try:
        for item in results:
            done.append(item)
            if progress:
                progress(len(done), len(work), item[1])
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return [row for _, row in sorted(done, key=lambda x: x[0])]


def progress_bar(done: int, total: int, row: dict[str, Any], width: int = 30) -> str:
    """One plain-text progress line: ``[#######.......]  3/10  name seed 2: PASS (4.1 s)``."""
    k = int(round(width * done / max(total, 1)))
    verdict = "PASS" if row.get("pass") else "FAIL"
    wall = row.get("wall_s")
    return (f"[{'#' * k}{'.' * (width - k)}] {done:>3}/{total}  {row.get('scenario')} seed "
            f"{row.get('seed')}: {verdict}" + (f" ({wall:.1f} s)" if isinstance(wall, float) else ""))
