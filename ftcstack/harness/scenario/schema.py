"""Scenario files: the YAML schema (validated dataclasses) and the loader.

Scenarios: a flight plan, a fault schedule and what the stack must achieve; run and scored.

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
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ftcstack.config import (AirframeConfig, ConfigError, airframe_path, configs_dir,
                             list_airframes, load_dataclass, read_yaml, spec)
from ftcstack.harness.sitl import WindConfig, WorldConfig
from ftcstack.log_fields import FAULT_REPORT_SENSORS
from ftcstack.params import ParamStore

#: sensor names of FaultReport.isolated_sensors (= FaultTarget values of the sensors)
SENSOR_NAMES: tuple[str, ...] = FAULT_REPORT_SENSORS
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
    # battery (metrics["battery"], see battery_metrics)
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


def world_from_scenario(cfg: ScenarioConfig, seed: int) -> WorldConfig:
    """The world (wind, gust, turbulence, installed battery) of a scenario for a seed."""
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
