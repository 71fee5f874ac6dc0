"""The small commands of ``ftcstack``: plot, bench, scenario, campaign, airframes."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ftcstack.config import ConfigError, list_airframes, load_airframe


def cmd_plot(args: argparse.Namespace) -> int:
    from ftcstack.harness.plot import plot_log
    try:
        png = plot_log(args.log, args.output)
    except ValueError as err:
        print(f"ftcstack plot: {err}", file=sys.stderr)
        return 2
    print(png)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the bench (``--section``s, default all); ``--json`` writes the figures,
    ``--compare`` prints them against an earlier figures file."""
    from ftcstack.harness.bench import flatten_figures, format_comparison, load_figures, run_bench
    from ftcstack.harness.bench.figures import bench_metadata, write_figures
    earlier = None
    if args.compare:
        try:
            earlier = load_figures(args.compare)
        except (OSError, ValueError) as err:
            print(f"ftcstack bench: --compare: {err}", file=sys.stderr)
            return 2
    names = [args.airframe] if args.airframe else None
    results = run_bench(names, args.section)
    if args.json:
        write_figures(args.json, results, args.section)
    if earlier is not None:
        now = {**bench_metadata(args.section), **flatten_figures(results)}
        print("\n" + format_comparison(earlier, now))
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    """Run one scenario in lockstep; print and write its metrics, log and PNG (exit 0 pass,
    1 an expectation failed, 2 a bad file)."""
    from ftcstack.papers import runners as reproduce
    from ftcstack.harness.scenario import list_scenarios, run_scenario
    if args.list or not args.name:
        for name in list_scenarios() + reproduce.available():
            print(name)
        return 0 if args.list else 2
    if args.name in reproduce.SCENARIOS:          # the papers' own plants (docs/REPRODUCTION.md)
        if args.name not in reproduce.available():
            print(f"ftcstack: scenario {args.name}: not built in this checkout", file=sys.stderr)
            return 2
        seed = 0 if args.seed is None else args.seed
        res = reproduce.run(args.name, seed=seed, out=args.out)
        print(json.dumps(res.get("metrics", {}), indent=2, default=float))
        checks = res.get("checks", {})
        for what, ok in checks.items():
            print(f"  {'PASS' if ok else 'FAIL'}  {what}")
        print(f"  png      {res.get('png')}")
        return 0 if all(checks.values()) else 1
    result = run_scenario(args.name, seed=args.seed)
    out = Path(args.out or f"runs/scenario/{result.name}_s{result.seed}")
    paths = result.save(out, plot=not args.no_plot)
    print(result.summary())
    for what, path in paths.items():
        print(f"  {what:<8} {path}")
    return 0 if result.passed else 1


def cmd_campaign(args: argparse.Namespace) -> int:
    """Scenarios x seeds, a progress bar on stderr, one table (CSV + markdown) written and printed."""
    from ftcstack.harness.scenario import (campaign_table_csv, campaign_table_markdown, list_scenarios,
                                   parse_seeds, progress_bar, run_campaign)
    names = list_scenarios() if args.all else list(args.names)
    if not names:
        print("ftcstack campaign: name scenarios or give --all", file=sys.stderr)
        return 2
    try:
        seeds = None if args.seeds in (None, "scenario") else parse_seeds(args.seeds)
    except ValueError as err:
        print(f"ftcstack campaign: --seeds: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def progress(done: int, total: int, row: dict) -> None:
        print(progress_bar(done, total, row), file=sys.stderr, flush=True)

    rows = run_campaign(names, seeds, jobs=max(1, args.jobs), out_dir=out / "runs", progress=progress)
    table = campaign_table_markdown(rows)
    (out / "campaign.md").write_text(table + "\n")
    campaign_table_csv(rows, out / "campaign.csv")
    print(table)
    print(f"table: {out / 'campaign.csv'}, {out / 'campaign.md'}")
    return 0 if all(r.get("pass") for r in rows) else 1


def cmd_airframes(args: argparse.Namespace) -> int:
    status = 0
    for name in list_airframes():
        try:
            a = load_airframe(name)
            print(f"{name:<16} {len(a.rotors)} rotors, {a.mass_kg:g} kg  {a.description}")
        except ConfigError as err:
            print(f"{name:<16} INVALID: {err}")
            status = 2
    return status
