"""Scenario campaigns: every scenario x seed (optionally in processes), their table and progress line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ftcstack.harness.scenario.runner import ScenarioResult, run_scenario
from ftcstack.harness.scenario.schema import load_scenario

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
