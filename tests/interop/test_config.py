"""Airframe files: the shipped ones load; a broken one fails with one message naming file and
field, and the CLI exits 2 with that message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ftcstack.config import ConfigError, airframe_path, list_airframes, load_airframe

SHIPPED = ["quad_x4", "hexa_x6", "octo_x8_coax"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_airframes_load(name: str) -> None:
    assert name in list_airframes()
    a = load_airframe(name)
    assert a.name == name
    assert len(a.rotors) == {"quad_x4": 4, "hexa_x6": 6, "octo_x8_coax": 8}[name]


def _broken(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load(airframe_path("octo_x8_coax").read_text())
    mutate(data)
    p = tmp_path / "broken.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


CASES = [
    ("wrong type", lambda d: d.__setitem__("mass_kg", "heavy"), "mass_kg", "expected a number"),
    ("missing", lambda d: d["motor"].pop("kt_n_s2_rad2"), "motor.kt_n_s2_rad2", "missing"),
    ("out of range", lambda d: d["sensors"]["imu"].__setitem__("rate_hz", 5), "sensors.imu.rate_hz",
     "expected a number in [50.0, 4000.0]"),
    ("negative", lambda d: d["motor"].__setitem__("kt_n_s2_rad2", -1.0), "motor.kt_n_s2_rad2", "in (0.0, 0.01]"),
    ("bad enum", lambda d: d["rotors"][2].__setitem__("spin", "left"), "rotors[2].spin", "one of 'cw', 'ccw'"),
    ("list length", lambda d: d.__setitem__("inertia_kg_m2", [0.1, 0.1]), "inertia_kg_m2", "3 items"),
    ("unknown", lambda d: d.__setitem__("mass_lb", 6.0), "mass_lb", "unknown field"),
    ("nested type", lambda d: d["gains"]["vel_xy"].__setitem__("p", [1]), "gains.vel_xy.p", "expected a number"),
]


@pytest.mark.parametrize("label,mutate,field,expect", CASES, ids=[c[0] for c in CASES])
def test_broken_airframe_names_file_and_field(tmp_path: Path, label, mutate, field, expect) -> None:
    p = _broken(tmp_path, mutate)
    with pytest.raises(ConfigError) as info:
        load_airframe(p)
    msg = str(info.value)
    assert str(p) in msg and f"'{field}'" in msg and expect in msg, msg
    assert "\n" not in msg


def test_malformed_yaml_gives_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\nmass_kg: [1, 2\n")
    with pytest.raises(ConfigError) as info:
        load_airframe(p)
    assert str(p) in str(info.value) and "line" in str(info.value)


def test_cli_exit_code_2_with_message(tmp_path: Path) -> None:
    p = _broken(tmp_path, lambda d: d.__setitem__("mass_kg", -3))
    proc = subprocess.run([sys.executable, "-m", "ftcstack.apps.cli", "demo", "--airframe", str(p),
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert str(p) in proc.stderr and "'mass_kg'" in proc.stderr
    assert "Traceback" not in proc.stderr
