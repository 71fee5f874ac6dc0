"""YAML -> typed, validated config objects.

Every config object is a frozen dataclass whose fields carry their range and unit in
``field(metadata=...)`` (see :func:`spec`). :func:`load_dataclass` walks the dataclass, checks
each value's type and range, and raises :class:`ConfigError` naming the file, the field path and
what was expected, e.g.::

    configs/vehicles/quad_x4.yaml: field 'motor.kt_n_s2_rad2': expected a number > 0, got -1.0

The CLI turns a ConfigError into that one line on stderr and exit code 2. The generic loader
(:class:`ConfigError`, :func:`spec`, :func:`load_dataclass`, :func:`read_yaml`) is
:mod:`ftcstack.config.loader`; this package is the airframe schema and where files live.

Airframe files live in ``configs/vehicles/NAME.yaml`` (a copy of the shipped ones is bundled in
the package so ``ftcstack demo`` works from an installed wheel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ftcstack.config.loader import ConfigError, load_dataclass, read_yaml, spec


# --------------------------------------------------------------------------- airframe schema


@dataclass(frozen=True, kw_only=True)
class RotorConfig:
    """One rotor, numbered by its position in the list (1..N)."""

    position_frd_m: tuple[float, ...] = spec(length=3, lo=-5.0, hi=5.0, unit="m",
                                             doc="rotor hub position in body FRD")
    spin: Literal["cw", "ccw"] = spec(doc="spin direction seen from above")
    lambda0_per_s: float = spec(lo=0.0, hi=1.0, unit="1/s",
                                doc="nominal failure rate lambda_i0 (Theilliol et al.)")
    beta: float = spec(lo=0.0, hi=100.0, doc="load factor beta_i of lambda_i = lambda_i0 (1 + g)")
    thrust_efficiency: float = spec(1.0, lo=0.1, hi=1.0,
                                    doc="thrust factor (a coaxial lower rotor works in the upper "
                                        "rotor's wake)")


@dataclass(frozen=True, kw_only=True)
class MotorConfig:
    """BLDC motor + propeller, shared by all rotors of an airframe."""

    kt_n_s2_rad2: float = spec(lo=0.0, lo_open=True, hi=1e-2, unit="N/(rad/s)^2",
                               doc="thrust coefficient: T = k_T w^2")
    kq_nm_s2_rad2: float = spec(lo=0.0, lo_open=True, hi=1e-3, unit="N m/(rad/s)^2",
                                doc="drag torque coefficient: Q = k_Q w^2")
    kv_rpm_per_v: float = spec(lo=10.0, hi=10000.0, unit="rpm/V", doc="motor velocity constant")
    resistance_ohm: float = spec(lo=0.001, hi=10.0, unit="ohm", doc="winding resistance")
    time_constant_s: float = spec(lo=0.001, hi=1.0, unit="s",
                                  doc="speed time constant at hover (sets rotor inertia)")
    duty_idle: float = spec(lo=0.0, hi=0.5, doc="duty when armed and idle")
    duty_max: float = spec(1.0, lo=0.1, hi=1.0, doc="largest duty the ESC gives")
    friction_nm_s_rad: float = spec(0.0, lo=0.0, hi=1e-2, unit="N m s/rad",
                                    doc="viscous friction D_f")
    esc_current_limit_a: float = spec(20.0, lo=0.5, hi=500.0, unit="A",
                                      doc="ESC phase-current limit (the ESC lowers the duty)")


@dataclass(frozen=True, kw_only=True)
class BatteryConfig:
    """Li-Po pack, equivalent circuit of Theilliol, Zhang, Chamseddine et al., "Fault-Tolerant
    Control Methods Design: Applications to UAVs Testbed" (Chen & Rincon-Mora 2006), per cell::

        SoC' = -I / (3600 C_T),  C_T = C_0 SoH;   V_d' = -V_d / (R_d C_d) + I / C_d
        V_OCV,cell = sum_i ocv_coeffs[i] SoC^i + ocv_ln_coeff SoC ln SoC
        V_pack = cells V_OCV,cell - V_d - R_int I          (V_d, R_int, R_d, C_d whole pack)

    The OCV defaults are the fit of ``vehicles/battery.py`` (Samsung SDI EB535151VU table, 4.2 V
    at SoC 1, checked by tests/test_battery_model.py); R_d, C_d default to Chen & Rincon-Mora's
    short-transient branch scaled to this pack (R_d = 0.627 R_int, R_d C_d = 32.9 s). Ageing:
    SoH = 1 - capacity_fade_per_cycle N, R x (1 + resistance_growth_per_cycle N)."""

    cells: int = spec(lo=1, hi=14, doc="cells in series")
    capacity_mah: float = spec(lo=100.0, hi=100000.0, unit="mAh")
    c_rating: float = spec(lo=1.0, hi=200.0, doc="maximum continuous discharge, C")
    internal_resistance_ohm: float = spec(lo=0.0, hi=2.0, unit="ohm", doc="whole pack")
    cell_v_full: float = spec(4.2, lo=3.0, hi=4.5, unit="V")
    cell_v_empty: float = spec(3.5, lo=2.5, hi=4.0, unit="V")
    avionics_current_a: float = spec(0.5, lo=0.0, hi=20.0, unit="A")
    initial_soc: float = spec(1.0, lo=0.0, hi=1.0)
    ocv_coeffs: tuple[float, ...] = spec((3.283208, -2.430836, 3.848135, -0.500507),
                                         lo=-1000.0, hi=1000.0, unit="V",
                                         doc="lambda_0..lambda_k of the cell OCV polynomial in SoC")
    ocv_ln_coeff: float = spec(-2.42389, lo=-100.0, hi=100.0, unit="V",
                               doc="lambda_ln of the cell OCV term SoC ln SoC")
    rc_resistance_ohm: float = spec(0.0157, lo=0.0, hi=2.0, unit="ohm",
                                    doc="R_d of the RC (polarisation) branch, whole pack")
    rc_capacitance_f: float = spec(2090.0, lo=1.0, hi=1e7, unit="F",
                                   doc="C_d of the RC branch, whole pack")
    capacity_fade_per_cycle: float = spec(5e-4, lo=0.0, hi=0.1, unit="1/cycle",
                                          doc="SoH lost per charge cycle (80 % after 400)")
    resistance_growth_per_cycle: float = spec(1.5e-3, lo=0.0, hi=0.1, unit="1/cycle",
                                              doc="g of R = R_0 (1 + g N)")
    cycles: int = spec(0, lo=0, hi=100000, doc="the pack's cycle count as the user knows it")

    def _validate(self) -> tuple[str, str] | None:
        if not self.ocv_coeffs:
            return "ocv_coeffs", "expected at least one coefficient (lambda_0)"
        prev = -math.inf
        for k in range(101):
            s = k / 100.0
            v = sum(c * s ** i for i, c in enumerate(self.ocv_coeffs))
            v += self.ocv_ln_coeff * s * math.log(s) if s > 0.0 else 0.0
            if not v > prev:
                return "ocv_coeffs", f"the OCV curve must rise with SoC on [0, 1] (not at SoC {s:.2f})"
            prev = v
        if 1.0 - self.capacity_fade_per_cycle * self.cycles < 0.05:
            return "cycles", "capacity_fade_per_cycle * cycles leaves no capacity (SoH < 0.05)"
        return None


@dataclass(frozen=True, kw_only=True)
class ImuConfig:
    rate_hz: float = spec(lo=50.0, hi=4000.0, unit="Hz", doc="IMU rate = autopilot tick rate")
    gyro_noise_rad_s_sqrt_hz: float = spec(lo=0.0, hi=1.0, unit="rad/s/sqrt(Hz)")
    gyro_bias_rw_rad_s2_sqrt_hz: float = spec(lo=0.0, hi=1.0, unit="rad/s^2/sqrt(Hz)")
    gyro_bias_init_rad_s: float = spec(lo=0.0, hi=1.0, unit="rad/s", doc="1-sigma turn-on bias")
    accel_noise_m_s2_sqrt_hz: float = spec(lo=0.0, hi=10.0, unit="m/s^2/sqrt(Hz)")
    accel_bias_rw_m_s3_sqrt_hz: float = spec(lo=0.0, hi=10.0, unit="m/s^3/sqrt(Hz)")
    accel_bias_init_m_s2: float = spec(lo=0.0, hi=5.0, unit="m/s^2")
    source: str = spec("", doc="data sheet the figures come from")


@dataclass(frozen=True, kw_only=True)
class BaroConfig:
    rate_hz: float = spec(lo=1.0, hi=500.0, unit="Hz")
    noise_pa: float = spec(lo=0.0, hi=100.0, unit="Pa", doc="RMS pressure noise")
    bias_pa: float = spec(lo=0.0, hi=500.0, unit="Pa", doc="1-sigma constant offset")
    source: str = spec("")


@dataclass(frozen=True, kw_only=True)
class GpsConfig:
    rate_hz: float = spec(lo=0.5, hi=50.0, unit="Hz")
    delay_s: float = spec(lo=0.0, hi=1.0, unit="s", doc="latency of the fix")
    horizontal_std_m: float = spec(lo=0.0, hi=50.0, unit="m",
                                   doc="1-sigma of the Gauss-Markov position error (horizontal)")
    vertical_std_m: float = spec(lo=0.0, hi=50.0, unit="m")
    correlation_time_s: float = spec(lo=0.1, hi=10000.0, unit="s",
                                     doc="time constant of the first-order Gauss-Markov error")
    white_noise_m: float = spec(lo=0.0, hi=10.0, unit="m", doc="white position noise on top")
    velocity_std_m_s: float = spec(lo=0.0, hi=5.0, unit="m/s")
    source: str = spec("")


@dataclass(frozen=True, kw_only=True)
class MagConfig:
    rate_hz: float = spec(lo=1.0, hi=500.0, unit="Hz")
    noise_gauss: float = spec(lo=0.0, hi=1.0, unit="gauss")
    source: str = spec("")


@dataclass(frozen=True, kw_only=True)
class SensorsConfig:
    imu: ImuConfig
    baro: BaroConfig
    gps: GpsConfig
    mag: MagConfig
    esc_telemetry: bool = spec(True, doc="ESCs report rotor speed and current")
    power_cell_taps: bool = spec(False, doc="the power module measures each cell (balance taps)")


@dataclass(frozen=True, kw_only=True)
class DragConfig:
    linear_n_s_m: tuple[float, ...] = spec(length=3, lo=0.0, hi=100.0, unit="N s/m",
                                           doc="body-axis linear drag")
    quadratic_n_s2_m2: tuple[float, ...] = spec(length=3, lo=0.0, hi=100.0, unit="N s^2/m^2")
    rotational_nm_s_rad: tuple[float, ...] = spec(length=3, lo=0.0, hi=10.0, unit="N m s/rad",
                                                  doc="rotational damping about FRD axes")


@dataclass(frozen=True, kw_only=True)
class PidAxisGains:
    p: float = spec(lo=0.0, hi=1000.0)
    i: float = spec(0.0, lo=0.0, hi=1000.0)
    d: float = spec(0.0, lo=0.0, hi=1000.0)
    i_limit: float = spec(1.0, lo=0.0, hi=1000.0, doc="integrator clamp (output units)")


@dataclass(frozen=True, kw_only=True)
class MultirotorGains:
    """Cascade gains (PX4 naming in docs): position P -> velocity PID -> attitude P -> rate PID."""

    pos_p: tuple[float, ...] = spec(length=3, lo=0.0, hi=50.0, unit="1/s", doc="N, E, D")
    vel_xy: PidAxisGains = spec(default_factory=lambda: PidAxisGains(p=1.8, i=0.4, d=0.2))
    vel_z: PidAxisGains = spec(default_factory=lambda: PidAxisGains(p=4.0, i=2.0, d=0.0))
    att_p: tuple[float, ...] = spec(length=3, lo=0.0, hi=50.0, unit="1/s", doc="roll, pitch, yaw")
    rate_roll: PidAxisGains = spec(default_factory=lambda: PidAxisGains(p=0.15, i=0.2, d=0.003))
    rate_pitch: PidAxisGains = spec(default_factory=lambda: PidAxisGains(p=0.15, i=0.2, d=0.003))
    rate_yaw: PidAxisGains = spec(default_factory=lambda: PidAxisGains(p=0.2, i=0.1, d=0.0))
    max_tilt_deg: float = spec(35.0, lo=5.0, hi=80.0, unit="deg")
    max_rate_deg_s: tuple[float, ...] = spec((220.0, 220.0, 200.0), length=3, lo=1.0, hi=2000.0)
    max_vel_xy_m_s: float = spec(12.0, lo=0.5, hi=50.0, unit="m/s")
    max_vel_up_m_s: float = spec(3.0, lo=0.2, hi=20.0, unit="m/s")
    max_vel_down_m_s: float = spec(1.5, lo=0.2, hi=20.0, unit="m/s")
    max_accel_xy_m_s2: float = spec(5.0, lo=0.5, hi=30.0, unit="m/s^2")


@dataclass(frozen=True, kw_only=True)
class PerturbationConfig:
    """Relative 1-sided bounds of the plant's seeded deviation from the nominal airframe:
    a true value is nominal * (1 + U(-b, b))."""

    mass: float = spec(0.10, lo=0.0, hi=0.5)
    inertia: float = spec(0.15, lo=0.0, hi=0.5)
    kt: float = spec(0.05, lo=0.0, hi=0.5, doc="per motor")
    motor_time_constant: float = spec(0.10, lo=0.0, hi=0.5, doc="per motor")


@dataclass(frozen=True)
class ReliabilityBlock:
    """A reliability block diagram (Theilliol et al., the reliability-aware allocation), the
    airframe's ``reliability`` entry.

    Grammar (YAML)::

        BLOCK := MOTOR                     # an integer 1..N: rotor N of ``rotors``
               | {series: [BLOCK, ...]}    # works while every block works
               | {parallel: [BLOCK, ...]}  # works while any block works

    Every rotor appears exactly once. Omitted: all rotors in series (a quadrotor or a hexarotor
    without redundancy). Example, the coaxial X8 (pairs in parallel, arms in series):
    ``reliability: {series: [{parallel: [1, 5]}, {parallel: [2, 6]}, ...]}``.
    """

    kind: Literal["motor", "series", "parallel"]
    motor: int = 0                                   # 1-based rotor number (kind "motor")
    blocks: tuple["ReliabilityBlock", ...] = ()      # the sub-blocks (series / parallel)

    @classmethod
    def from_yaml(cls, value: Any, file: str, path: str) -> "ReliabilityBlock":
        """Parse one BLOCK of the grammar above; a malformed one is a one-line ConfigError."""
        if isinstance(value, int) and not isinstance(value, bool):
            if value < 1:
                raise ConfigError(file, path, f"expected a motor number >= 1, got {value!r}")
            return cls("motor", motor=value)
        if isinstance(value, dict) and len(value) == 1:
            (kind, items), = value.items()
            if kind in ("series", "parallel"):
                if not isinstance(items, list) or not items:
                    raise ConfigError(file, f"{path}.{kind}",
                                      f"expected a non-empty list of blocks, got {items!r}")
                return cls(kind, blocks=tuple(
                    cls.from_yaml(v, file, f"{path}.{kind}[{i}]") for i, v in enumerate(items)))
        raise ConfigError(file, path, "expected a motor number, {series: [...]} or "
                                      f"{{parallel: [...]}}, got {value!r}")

    @classmethod
    def all_series(cls, n_motors: int) -> "ReliabilityBlock":
        """Motors 1..n in series (the default)."""
        return cls("series", blocks=tuple(cls("motor", motor=i + 1) for i in range(n_motors)))

    def motors(self) -> tuple[int, ...]:
        """The motor numbers in the diagram, in order of appearance (with repeats)."""
        if self.kind == "motor":
            return (self.motor,)
        return tuple(m for b in self.blocks for m in b.motors())

    def check(self, n_motors: int) -> str | None:
        """None if every motor 1..n appears exactly once, else what is wrong."""
        seen = self.motors()
        bad = sorted({m for m in seen if m > n_motors})
        if bad:
            return f"motor {bad[0]} does not exist (rotors are 1..{n_motors})"
        dup = sorted({m for m in seen if seen.count(m) > 1})
        if dup:
            return f"motor {dup[0]} appears more than once"
        missing = sorted(set(range(1, n_motors + 1)) - set(seen))
        if missing:
            return f"motor(s) {', '.join(map(str, missing))} missing (every rotor exactly once)"
        return None

    def __str__(self) -> str:
        if self.kind == "motor":
            return str(self.motor)
        return f"{{{self.kind}: [{', '.join(str(b) for b in self.blocks)}]}}"


@dataclass(frozen=True)
class StageOverrides:
    """``stages:`` of an airframe: a replacement class per stage role of the stack, e.g.
    ``{allocation: "mypkg.mixers:MyAllocator"}`` (``module:Class``, imported with importlib)
    or the name of an entry point of the group ``ftcstack.stages`` (an installed package's).
    The roles and the interface each must offer are :data:`ftcstack.stages.ROLES`; they are
    resolved (and a failure reported as a ConfigError naming ``file`` and ``stages.<role>``)
    when the stack is built."""

    classes: tuple[tuple[str, str], ...] = ()
    file: str = field(default="<config>", compare=False)

    @classmethod
    def from_yaml(cls, value: Any, file: str, path: str) -> "StageOverrides":
        if not isinstance(value, dict):
            raise ConfigError(file, path, f"expected a mapping role -> 'module:Class', got {value!r}")
        out = []
        for role, target in value.items():
            if not isinstance(role, str) or not isinstance(target, str) or not target.strip():
                raise ConfigError(file, f"{path}.{role}",
                                  f"expected 'module:Class' or an entry point name, got {target!r}")
            out.append((role, target.strip()))
        return cls(tuple(out), str(file))

    def get(self, role: str) -> str | None:
        """The replacement named for ``role`` (None = the stack's own class)."""
        return dict(self.classes).get(role)


@dataclass(frozen=True, kw_only=True)
class AirframeConfig:
    """A multirotor airframe (configs/vehicles/NAME.yaml). See README 'Config format'."""

    name: str
    kind: Literal["multirotor"]
    mav_type: int = spec(lo=0, hi=100, doc="MAVLink MAV_TYPE (2 quad, 13 hexa, 14 octo)")
    description: str = spec("")
    sources: tuple[str, ...] = spec(default_factory=tuple, doc="where the values come from")
    mass_kg: float = spec(lo=0.05, hi=100.0, unit="kg")
    inertia_kg_m2: tuple[float, ...] = spec(length=3, lo=1e-5, hi=100.0, unit="kg m^2",
                                            doc="principal moments Ixx, Iyy, Izz (FRD)")
    rotors: tuple[RotorConfig, ...] = spec()
    motor: MotorConfig = spec()
    battery: BatteryConfig = spec()
    drag: DragConfig = spec()
    sensors: SensorsConfig = spec()
    gains: MultirotorGains = spec()
    perturbation: PerturbationConfig = spec(default_factory=PerturbationConfig)
    reliability: ReliabilityBlock | None = spec(
        None, doc="reliability block diagram of the rotors (ReliabilityBlock); none = all in series")
    stages: StageOverrides | None = spec(
        None, doc="replacement stage classes by role (StageOverrides); none = the stack's own")

    def _validate(self) -> tuple[str, str] | None:
        if len(self.rotors) < 3:
            return "rotors", f"expected at least 3 rotors, got {len(self.rotors)}"
        if self.reliability is not None:
            problem = self.reliability.check(len(self.rotors))
            if problem is not None:
                return "reliability", problem
        if self.inertia_kg_m2[0] + self.inertia_kg_m2[1] < self.inertia_kg_m2[2] * 0.999:
            return "inertia_kg_m2", "violates the triangle inequality Ixx + Iyy >= Izz"
        if self.battery.cell_v_empty >= self.battery.cell_v_full:
            return "battery.cell_v_empty", "must be below battery.cell_v_full"
        return None

    @property
    def reliability_diagram(self) -> ReliabilityBlock:
        """The declared reliability block diagram, or all rotors in series."""
        if self.reliability is None:
            return ReliabilityBlock.all_series(len(self.rotors))
        return self.reliability


# --------------------------------------------------------------------------- where files live

#: airframes, scenarios and plant tables: package data (``ftcstack/configs``; the checkout's
#: top-level ``configs`` is a link to it), so a non-editable install flies too
PACKAGED_CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def configs_dir() -> Path:
    """The package's configs folder (vehicles/, scenarios/, plants/)."""
    return PACKAGED_CONFIGS


def airframe_path(name_or_path: str | Path) -> Path:
    """Resolve an airframe name (``octo_x8_coax``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return configs_dir() / "vehicles" / f"{name_or_path}.yaml"


def list_airframes() -> list[str]:
    return sorted(p.stem for p in (configs_dir() / "vehicles").glob("*.yaml"))


def load_airframe(name_or_path: str | Path) -> AirframeConfig:
    """Load and validate an airframe; raises ConfigError (file, field, expectation)."""
    p = airframe_path(name_or_path)
    if not p.exists():
        raise ConfigError(p, "", f"no such airframe file (known airframes: {', '.join(list_airframes())})")
    return load_dataclass(AirframeConfig, read_yaml(p), p)


# --------------------------------------------------------------------------- plant tables
@dataclass(frozen=True)
class PlantTable:
    """A parameter table of one of the papers' plants (configs/plants/NAME.yaml): every value
    with its unit and its source. ``values[name]`` is a float or an ndarray."""

    name: str
    description: str
    sources: dict
    values: dict
    units: dict
    param_sources: dict
    notes: dict

    def __getitem__(self, key: str):  # noqa: ANN204
        return self.values[key]

    def markdown(self) -> str:
        """The table as markdown (name | value | unit | source | note), then the sources."""
        import numpy as np
        rows = ["| name | value | unit | source | note |", "| --- | --- | --- | --- | --- |"]
        for k, v in self.values.items():
            val = np.array2string(np.asarray(v), separator=", ") if np.ndim(v) else f"{v:g}"
            rows.append(f"| {k} | {val} | {self.units[k]} | {self.param_sources[k]} | "
                        f"{self.notes.get(k, '')} |")
        rows.append("")
        rows += [f"- **{k}**: {v}" for k, v in self.sources.items()]
        return "\n".join(rows) + "\n"


def plant_table_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return configs_dir() / "plants" / f"{name_or_path}.yaml"


def load_plant_table(name_or_path: str | Path) -> PlantTable:
    """Load configs/plants/NAME.yaml: ``name``, ``description``, ``sources`` (key -> citation)
    and ``params`` (name -> {value: number or list, unit: str, source: a key of sources,
    note: optional str}). ConfigError names the file and the field."""
    import numpy as np
    p = plant_table_path(name_or_path)
    if not p.exists():
        raise ConfigError(p, "", "no such plant table")
    doc = read_yaml(p)
    if not isinstance(doc, dict):
        raise ConfigError(p, "", "expected a mapping")
    for key in ("name", "description", "sources", "params"):
        if key not in doc:
            raise ConfigError(p, key, "missing")
    sources = doc["sources"]
    if not isinstance(sources, dict) or not sources:
        raise ConfigError(p, "sources", "expected a mapping key -> citation")
    params = doc["params"]
    if not isinstance(params, dict) or not params:
        raise ConfigError(p, "params", "expected a mapping name -> {value, unit, source}")
    values, units, srcs, notes = {}, {}, {}, {}
    for name, entry in params.items():
        where = f"params.{name}"
        if not isinstance(entry, dict) or set(entry) - {"value", "unit", "source", "note"}:
            raise ConfigError(p, where, "expected {value, unit, source[, note]}")
        for req in ("value", "unit", "source"):
            if req not in entry:
                raise ConfigError(p, f"{where}.{req}", "missing")
        v = entry["value"]
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(p, f"{where}.value", f"expected a number or a list of numbers, got {v!r}") from None
        if isinstance(v, bool) or not np.all(np.isfinite(arr)):
            raise ConfigError(p, f"{where}.value", f"expected finite numbers, got {v!r}")
        if str(entry["source"]) not in sources:
            raise ConfigError(p, f"{where}.source", f"{entry['source']!r} is not a key of sources")
        values[name] = float(arr) if arr.ndim == 0 else arr
        units[name] = str(entry["unit"])
        srcs[name] = str(entry["source"])
        if "note" in entry:
            notes[name] = str(entry["note"])
    return PlantTable(str(doc["name"]), str(doc["description"]), dict(sources), values, units,
                      srcs, notes)
