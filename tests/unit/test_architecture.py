"""Import boundaries (DESIGN.md): no stage imports the world, and the world imports nothing of
the stack but its contract (ftcstack.topics, plus ftcstack.config: the declarative airframe
schema it is built from)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: modules of ftcstack that wire world and stack together (the SITL harness and its front ends)
HARNESS_DIRS = {"harness", "apps"}     # and papers/runners: the papers' scenario runners
WORLD_MAY_IMPORT = {"ftcstack.topics", "ftcstack.config"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def _py_files(folder: str) -> list[Path]:
    files = sorted((ROOT / folder).rglob("*.py"))
    assert files, f"no python files under {folder}"
    return files


def test_no_stage_imports_vehicles() -> None:
    offenders = []
    for path in _py_files("ftcstack"):
        rel = path.relative_to(ROOT / "ftcstack").parts
        if rel[0] in HARNESS_DIRS or rel[:2] == ("papers", "runners"):
            continue
        bad = sorted(m for m in _imports(path) if m == "vehicles" or m.startswith("vehicles."))
        if bad:
            offenders.append(f"{path.relative_to(ROOT)}: {bad}")
    assert not offenders, offenders


def test_world_imports_only_the_contract() -> None:
    offenders = []
    for path in _py_files("vehicles"):
        for mod in _imports(path):
            if mod == "ftcstack" or mod.startswith("ftcstack."):
                top = ".".join(mod.split(".")[:2])
                if top not in WORLD_MAY_IMPORT:
                    offenders.append(f"{path.relative_to(ROOT)}: {mod}")
    assert not offenders, offenders


def test_the_check_itself_sees_an_offending_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("from vehicles.multirotor import MultirotorPlant\nimport ftcstack.control\n")
    found = _imports(bad)
    assert "vehicles.multirotor" in found and "ftcstack.control" in found
