"""Reproduction runs of the papers' scenarios (docs/REPRODUCTION.md): wiring like
sitl.py (each run holds a plant from vehicles/ and a stack from ftcstack.papers.stacks, lockstep,
seeded). ``ftcstack scenario NAME`` runs one: it writes ``metrics.json`` and a PNG into the
output folder and returns ``{"metrics": {...}, "checks": {name: bool}, "png": path}``."""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

#: scenario name -> "module:function" (function(seed: int, out: Path) -> dict)
SCENARIOS: dict[str, str] = {
    "s001_ndi_ude_gust5": "ftcstack.papers.runners.s001_ndi_ude:run_gust5",
    "s001_ndi_ude_gust15": "ftcstack.papers.runners.s001_ndi_ude:run_gust15",
    "s001_ndi_ude_gust25": "ftcstack.papers.runners.s001_ndi_ude:run_gust25",
    "s000_dftc_rlv": "ftcstack.papers.runners.s000_dftc:run",
    "s004_uuv_kf_bank": "ftcstack.papers.runners.s004_uuv:run",
    "s002_trms_asmc": "ftcstack.papers.runners.s002_trms:run",
}


def available() -> list[str]:
    """The names whose module exists in this checkout."""
    out = []
    for name, target in SCENARIOS.items():
        mod = target.split(":")[0]
        if importlib.util.find_spec(mod) is not None:
            out.append(name)
    return out


def run(name: str, seed: int = 0, out: str | Path | None = None) -> dict:
    """Run one reproduction scenario (KeyError if unknown)."""
    mod, func = SCENARIOS[name].split(":")
    out_dir = Path(out or f"runs/scenario/{name}_s{seed}")
    out_dir.mkdir(parents=True, exist_ok=True)
    return getattr(importlib.import_module(mod), func)(seed=seed, out=out_dir)
