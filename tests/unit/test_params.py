from __future__ import annotations

import math
from pathlib import Path

import pytest

from ftcstack.params import (PARAM_BY_NAME, PARAMS, PLANT_VEHICLE_PARAMS, ParamStage, ParamStore,
                             declared_names, markdown_table, parameters_page, table_for)

ROOT = Path(__file__).resolve().parents[2]


def test_docs_match_the_table() -> None:
    page = (ROOT / "docs" / "PARAMETERS.md").read_text()
    assert page == parameters_page(), "regenerate: python -m ftcstack.params > docs/PARAMETERS.md"
    assert markdown_table() in page
    reboot_rows = [ln for ln in page.splitlines() if ln.startswith("| FD_STEP_WIN |")]
    assert reboot_rows and all("| yes |" in ln for ln in reboot_rows)


def test_table_for_keeps_table_order_and_rejects_unknown_names() -> None:
    names = ["FD_PFA", "MIS_TAKEOFF_ALT", "SYS_FAILURE_EN", "FD_PFA"]
    t = table_for(names)
    assert [p.name for p in t] == ["MIS_TAKEOFF_ALT", "SYS_FAILURE_EN", "FD_PFA"]
    assert all(p is PARAM_BY_NAME[p.name] for p in t)
    with pytest.raises(ValueError, match="NOPE"):
        table_for(["NOPE", "FD_PFA"])
    store = ParamStore(t)
    assert len(store) == 3 and store.index_of["FD_PFA"] == 2 and "MPC_XY_CRUISE" not in store


def test_declared_names_and_the_plant_vehicle_table() -> None:
    class A(ParamStage):
        PARAMS = ("FD_PFA", "FD_SET_T")

    class B(ParamStage):
        PARAMS = ("FD_SET_T", "MIS_TAKEOFF_ALT")

    assert declared_names([A, B()]) == ("FD_PFA", "FD_SET_T", "MIS_TAKEOFF_ALT")
    plant = table_for(PLANT_VEHICLE_PARAMS)
    assert {p.name for p in plant} == {"SYS_FAILURE_EN"}
    assert len(plant) < 5 < len(PARAMS)
    retired = {"SYS_AUTOSTART", "SIM_SPEEDUP"}          # read by nothing: retired, never reused
    assert not retired & {p.name for p in PARAMS}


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
