"""``ftcstack bench``: per-stage time per tick and lockstep speed, for each airframe, then the
MAVLink endpoint.

Wall-clock figures on a shared machine are noisy: medians and p99 over thousands of ticks are
printed, never asserted. The flight benchmarked is the demo's (takeoff, square, land), so every
stage does its real work (the estimator fuses GPS/baro/mag, the mixer solves QPs in flight).

FDD (:func:`bench_fdd`): the fault detection stage and its parts (actuator bank, sensor FDD,
saturation monitor) per tick inside lockstep flights, binned by the FaultReport into hover,
fault pending and fault isolated, for a few fault cases (:data:`FDD_CASES`).

Battery (:func:`bench_battery`): the battery health monitor's cost per tick over a 20 min
synthetic flight (EKF on each 100 Hz reading, prediction at 1 Hz).

MAVLink (:func:`bench_mavlink`): the endpoint's own cost per tick (``MavlinkEndpoint.step``:
reading, handling, streaming) at the default stream rates with two in-memory links, hovering;
and the COMMAND_ACK latency in real time: wall time from ``sendto`` of a COMMAND_LONG to the
receipt of its ACK, against a launched ``ftcstack launch`` process over UDP on localhost (on the
vehicle's clock the ACK is in the same tick as the command; the wall latency is the wait for the
next tick to start plus that tick's plant, stack and endpoint time).

Fleet link (:func:`bench_fleet_link`): zenoh state exchange latency between vehicle processes on
loopback at 20 Hz x 10 vehicles (median, p99). Flocking (:func:`bench_flocking`): one member's
law per call with 10 members, and the point-mass fleet simulator's speed. Fleet capacity
(:func:`bench_fleet_capacity`): how many ``ftcstack launch --fleet`` vehicles keep real time x1
on this machine (2..12 vehicles, each one's real-time factor from its fleet CS

``--json FILE`` writes every figure as one flat JSON object (:mod:`.figures`), ``--compare
FILE`` prints each figure present in both runs with the ratio new / old.
"""

from __future__ import annotations

from ftcstack.harness.bench.figures import (bench_metadata, compare_figures, flatten_figures,
                                            format_comparison, load_figures, write_figures)
from ftcstack.harness.bench.fleet import (bench_fleet_capacity, bench_fleet_count, bench_fleet_link,
                                          fleet_cli_available, fleet_vehicle_cmd, read_fleet_csv,
                                          realtime_factor)
from ftcstack.harness.bench.mavlink import bench_ack_latency, bench_endpoint_tick, bench_mavlink
from ftcstack.harness.bench.run import SECTIONS, print_airframe, run_bench
from ftcstack.harness.bench.stack import (FDD_CASES, bench_airframe, bench_battery, bench_fdd,
                                          bench_fdd_case, bench_flocking, stats_us)

__all__ = ["FDD_CASES", "SECTIONS", "bench_ack_latency", "bench_airframe", "bench_battery",
           "bench_endpoint_tick", "bench_fdd", "bench_fdd_case", "bench_fleet_capacity",
           "bench_fleet_count", "bench_fleet_link", "bench_flocking", "bench_mavlink",
           "bench_metadata", "compare_figures", "fleet_cli_available", "fleet_vehicle_cmd",
           "flatten_figures", "format_comparison", "load_figures", "print_airframe",
           "read_fleet_csv", "realtime_factor", "run_bench", "stats_us", "write_figures"]
