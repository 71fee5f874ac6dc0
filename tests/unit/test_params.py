from __future__ import annotations

import math
from pathlib import Path

from ftcstack.params import PARAMS, ParamStore, markdown_table

ROOT = Path(__file__).resolve().parents[2]


def test_docs_match_the_table() -> None:
    assert markdown_table() in (ROOT / "docs" / "PARAMETERS.md").read_text()


def test_table_is_well_formed() -> None:
    names = [p.name for p in PARAMS]
    assert len(names) == len(set(names))
    for p in PARAMS:
        assert len(p.name) <= 16, p.name  # MAVLink param_id is 16 chars
        assert p.min <= p.default <= p.max, p.name
        assert p.description


def test_set_validates_and_file_problems_are_reported(tmp_path: Path) -> None:
    s = ParamStore()
    assert s.set("MIS_TAKEOFF_ALT", 12.5) is None and s["MIS_TAKEOFF_ALT"] == 12.5
    assert "out of range" in s.set("MIS_TAKEOFF_ALT", -1.0)
    assert "unknown" in s.set("NOPE", 1.0)
    assert "finite" in s.set("MPC_XY_CRUISE", math.nan)
    assert s["MIS_TAKEOFF_ALT"] == 12.5
    f = tmp_path / "p.yaml"
    f.write_text("MPC_XY_CRUISE: 3.0\nBOGUS_PARAM: 1\nNAV_ACC_RAD: 1000\n")
    problems = s.load(f)
    assert s["MPC_XY_CRUISE"] == 3.0
    assert len(problems) == 2 and all(str(f) in p for p in problems)
    assert any("BOGUS_PARAM" in p for p in problems) and any("NAV_ACC_RAD" in p for p in problems)
    s.save(tmp_path / "out.yaml")
    t = ParamStore()
    assert t.load(tmp_path / "out.yaml") == [] and t["MPC_XY_CRUISE"] == 3.0
    (tmp_path / "bad.yaml").write_text("[1, 2")
    assert "cannot read" in ParamStore().load(tmp_path / "bad.yaml")[0]
