"""The bench's figures as one flat JSON object, and the comparison of two runs.

A figures file maps a name to a number; the name is the path to the figure in the bench's
results, dot-separated, and ends with its unit as the bench prints it (``_us``, ``_ms``, ``_s``,
``_hz``; counts and ratios have none)::

    {"meta.git_commit": "06737b3...", "meta.python": "3.11.7", "meta.numpy": "2.4.6",
     "meta.date_utc": "2026-12-22T02:40:00Z", "meta.sections": "stages,flocking",
     "stages.quad_x4.stages.attitude.median_us": 41.2,
     "stages.quad_x4.whole_tick.median_us": 402.5,
     "stages.quad_x4.lockstep_speedup": 9.8,
     "flocking.median_us": 38.0, ...}

Names: ``stages.<airframe>.…`` (per-airframe stage timing and lockstep speed),
``fdd.<case>.<state>.<part>.median_us``, ``battery.…``, ``mavlink.endpoint_tick.…`` /
``mavlink.command_ack.…``, ``fleet_link.…``, ``fleet_capacity.n<count>.…``, ``flocking.…``.
Lists of numbers get their index (``fleet_capacity.n4.factors.0``). Strings and booleans of
the results are left out; ``meta.*`` are strings.

:func:`compare_figures` pairs the figures present in both files: (name, old, new, new / old).
Where the bench takes medians the figure is that median, so the ratio is one of medians; a
ratio above 1 of a time is slower, of ``lockstep_speedup`` faster.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import platform
import re
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

#: the repository (for the git commit; absent in an installed copy)
_ROOT = Path(__file__).resolve().parents[3]


def _slug(text: str) -> str:
    """A figure-name component: lower case, runs of other characters as one ``_``."""
    return re.sub(r"[^a-z0-9]+", "_", str(text).lower()).strip("_")


def _walk(prefix: str, value: Any, out: dict[str, float]) -> None:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return
    if isinstance(value, (int, float, np.integer, np.floating)):
        out[prefix] = float(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            if k != "section":
                _walk(f"{prefix}.{_slug(k)}", v, out)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _walk(f"{prefix}.{i}", v, out)


def _section_key(r: dict) -> str:
    if "section" not in r:                              # bench_airframe
        return f"stages.{_slug(r['airframe'])}"
    return _slug(r["section"])


def flatten_figures(results: list[dict]) -> dict[str, float]:
    """Every number of the bench's results (:func:`ftcstack.harness.bench.run_bench`) under its
    flat name; the FDD cases by their label, the fleet-capacity rows by their count."""
    out: dict[str, float] = {}
    for r in results:
        key = _section_key(r)
        if r.get("section") == "fdd":
            for case in r["cases"]:
                _walk(f"{key}.{_slug(case['case'])}", {k: v for k, v in case.items() if k != "case"}, out)
        elif r.get("section") == "fleet_capacity":
            _walk(key, {k: v for k, v in r.items() if k != "rows"}, out)
            for row in r["rows"]:
                _walk(f"{key}.n{int(row['count'])}", row, out)
        else:
            _walk(key, r, out)
    return out


def _git_commit() -> str:
    try:
        res = subprocess.run(["git", "-C", str(_ROOT), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return res.stdout.strip() if res.returncode == 0 else "unknown"


def bench_metadata(sections: list[str] | None = None) -> dict[str, str]:
    """``meta.*`` of a figures file: git commit (or "unknown"), Python, numpy, machine, date."""
    import os
    return {"meta.git_commit": _git_commit(), "meta.python": platform.python_version(),
            "meta.numpy": np.__version__, "meta.machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
            "meta.date_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "meta.sections": ",".join(sections) if sections else "all"}


def write_figures(path: str | Path, results: list[dict], sections: list[str] | None = None) -> Path:
    """Write the metadata and :func:`flatten_figures` of ``results`` as one JSON object (NaN as
    null)."""
    flat: dict[str, Any] = dict(bench_metadata(sections))
    flat.update({k: (v if math.isfinite(v) else None) for k, v in flatten_figures(results).items()})
    p = Path(path)
    p.write_text(json.dumps(flat, indent=1) + "\n")
    return p


def load_figures(path: str | Path) -> dict[str, Any]:
    """A figures file (ValueError when it is not a JSON object)."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a figures file (expected a JSON object of name: value)")
    return data


def compare_figures(old: dict[str, Any], new: dict[str, Any]) -> list[tuple[str, float, float, float]]:
    """(name, old, new, new / old) of every number present in both (ratio NaN when old is 0 or
    either is missing / null), in the new file's order."""
    rows = []
    for name, v_new in new.items():
        v_old = old.get(name)
        if name.startswith("meta.") or not isinstance(v_new, (int, float)) \
                or not isinstance(v_old, (int, float)):
            continue
        ratio = v_new / v_old if v_old != 0 else math.nan
        rows.append((name, float(v_old), float(v_new), ratio))
    return rows


def format_comparison(old: dict[str, Any], new: dict[str, Any]) -> str:
    """The comparison table: both runs' metadata, then one line per figure in both."""
    rows = compare_figures(old, new)
    width = max((len(r[0]) for r in rows), default=10)
    lines = [f"== compare: earlier {old.get('meta.git_commit', '?')[:12]} ({old.get('meta.date_utc', '?')}) "
             f"-> now {new.get('meta.git_commit', '?')[:12]} ({new.get('meta.date_utc', '?')})",
             f"  {'figure':<{width}} {'earlier':>12} {'now':>12} {'now/earlier':>12}"]
    lines += [f"  {name:<{width}} {o:>12.4g} {n:>12.4g} {r:>12.3f}" for name, o, n, r in rows]
    lines.append(f"  {len(rows)} figures in both runs (ratio > 1 of a time: slower; of a "
                 "speed-up: faster)")
    return "\n".join(lines)
