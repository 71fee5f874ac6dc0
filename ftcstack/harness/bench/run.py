"""``ftcstack bench``: the sections in order, each printing its figures."""

from __future__ import annotations

from typing import Callable

from ftcstack.config import list_airframes, load_airframe
from ftcstack.harness.bench.fleet import bench_fleet_capacity, bench_fleet_link
from ftcstack.harness.bench.mavlink import bench_mavlink
from ftcstack.harness.bench.stack import bench_airframe, bench_battery, bench_fdd, bench_flocking

#: the sections of ``ftcstack bench`` in the order they run (``--section`` picks some); "stages"
#: is the per-airframe stage timing and lockstep speed
SECTIONS: dict[str, Callable[[], dict] | None] = {
    "stages": None, "fdd": bench_fdd, "battery": bench_battery, "mavlink": bench_mavlink,
    "fleet_link": bench_fleet_link, "fleet_capacity": bench_fleet_capacity,
    "flocking": bench_flocking,
}


def print_airframe(r: dict) -> None:
    """The stage table and lockstep speed of one airframe (:func:`bench_airframe`)."""
    print(f"\n== {r['airframe']}  (tick {r['tick_hz']:.0f} Hz; wall-clock, median / p99 us)")
    print(f"  {'stage':<12}{'rate Hz':>9}{'median':>9}{'p99':>9}{'per tick':>10}{'overruns':>10}")
    for name_, s in r["stages"].items():
        print(f"  {name_:<12}{s['rate_hz']:>9.0f}{s['median_us']:>9.1f}{s['p99_us']:>9.1f}"
              f"{s['per_tick_us']:>10.1f}{s['overruns']:>10d}")
    print(f"  {'plant':<12}{r['tick_hz']:>9.0f}{r['plant']['median_us']:>9.1f}{r['plant']['p99_us']:>9.1f}")
    print(f"  {'autopilot':<12}{r['tick_hz']:>9.0f}{r['autopilot_tick']['median_us']:>9.1f}"
          f"{r['autopilot_tick']['p99_us']:>9.1f}   (everything but the plant)")
    print(f"  {'whole tick':<12}{r['tick_hz']:>9.0f}{r['whole_tick']['median_us']:>9.1f}"
          f"{r['whole_tick']['p99_us']:>9.1f}")
    print(f"  lockstep: {r['sim_s']:.1f} s simulated in {r['wall_s']:.2f} s wall = "
          f"{r['lockstep_speedup']:.1f}x real time (with logging)")


def run_bench(airframes: list[str] | None = None, sections: list[str] | None = None) -> list[dict]:
    """Run the ``sections`` (default: all, in :data:`SECTIONS` order; the stage timing for
    ``airframes``, default all) and return their results (one dict per airframe / section)."""
    chosen = [s for s in SECTIONS if sections is None or s in sections]
    results = []
    for section in chosen:
        if section == "stages":
            for name in airframes or list_airframes():
                r = bench_airframe(load_airframe(name))
                results.append(r)
                print_airframe(r)
        else:
            results.append(SECTIONS[section]())
    return results
