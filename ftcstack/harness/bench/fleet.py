"""Fleet benchmarks: zenoh state latency between processes and how many fleet vehicles keep
real time on this machine."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ftcstack.harness.bench.stack import stats_us

#: the repository root (the vehicle processes import this copy of ftcstack)
_ROOT = Path(__file__).resolve().parents[3]

_FLEET_SENDER = """
import sys, time
import numpy as np
from ftcstack.fleet.link import FleetLink
from ftcstack.topics import FleetMemberState
sysid, endpoint, rate_hz, duration_s = int(sys.argv[1]), sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
link = FleetLink("bench", sysid, connect=[endpoint])
print("up", flush=True)
sys.stdin.readline()
period, seq, t_next = 1.0 / rate_hz, 0, time.monotonic()
t_end = t_next + duration_s
while t_next < t_end:
    seq += 1
    link.publish(FleetMemberState(sysid, seq, time.monotonic_ns() // 1000, np.zeros(3), np.zeros(3),
                                  0.0, 1.0, float("nan"), float("nan"), 3))
    t_next += period
    time.sleep(max(0.0, t_next - time.monotonic()))
link.close()
"""


def bench_fleet_link(n_vehicles: int = 10, rate_hz: float = 20.0, duration_s: float = 10.0) -> dict:
    """Fleet state exchange latency between processes on loopback (ftcstack.fleet.link): one
    receiving link here (listening on a free TCP port, multicast off) and ``n_vehicles - 1``
    sender processes at ``rate_hz``; latency = receipt minus send time, both CLOCK_MONOTONIC
    (one clock on one machine), from ``publish`` to the receiver's accepted-sample hook."""
    from ftcstack.fleet.link import FleetLink

    with socket.socket() as s_:
        s_.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s_.getsockname()[1]}"
    lat_ns: list[int] = []
    rx = FleetLink("bench", 1, listen=[endpoint],
                   on_state=lambda st: lat_ns.append((time.monotonic_ns() // 1000 - st.timestamp_us) * 1000))
    env = dict(os.environ, PYTHONPATH=str(_ROOT)
               + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [subprocess.Popen([sys.executable, "-c", _FLEET_SENDER, str(i), endpoint, str(rate_hz),
                               str(duration_s)], env=env, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for i in range(2, n_vehicles + 1)]
    try:
        for p in procs:
            p.stdout.readline()
        t0 = time.monotonic()
        while len(rx.alive()) < n_vehicles and time.monotonic() - t0 < 30.0:
            time.sleep(0.01)
        for p in procs:
            p.stdin.write("go\n")
            p.stdin.flush()
        for p in procs:
            p.wait(timeout=duration_s + 30.0)
        counters = rx.counters
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        rx.close()
    med, p99 = stats_us(lat_ns)
    sent = int(round(rate_hz * duration_s)) * (n_vehicles - 1)
    out = {"section": "fleet_link", "vehicles": n_vehicles, "rate_hz": rate_hz, "samples": len(lat_ns),
           "expected": sent, "median_ms": med / 1000.0, "p99_ms": p99 / 1000.0,
           "max_ms": max(lat_ns, default=0) / 1e6, "counters": counters}
    print(f"\n== fleet link (zenoh, loopback TCP, {n_vehicles} vehicles as processes at {rate_hz:.0f} Hz)")
    print(f"  state latency publish -> receiver: median {out['median_ms']:.3f} ms, p99 "
          f"{out['p99_ms']:.3f} ms, max {out['max_ms']:.3f} ms ({len(lat_ns)} of ~{sent} samples; "
          f"dropped: {counters['dropped_malformed']} malformed, {counters['dropped_stale']} stale, "
          f"{counters['dropped_out_of_order']} out of order)")
    return out


def fleet_cli_available() -> bool:
    """True if ``ftcstack launch`` has the fleet flags (``--fleet``, ``--zenoh-listen``)."""
    res = subprocess.run([sys.executable, "-m", "ftcstack.apps.cli", "launch", "--help"],
                         capture_output=True, text=True, timeout=60, env=_child_env())
    return "--fleet" in res.stdout and "--zenoh-listen" in res.stdout


def _child_env() -> dict[str, str]:
    root = str(_ROOT)
    return dict(os.environ, PYTHONUNBUFFERED="1",
                PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))


def fleet_vehicle_cmd(instance: int, out_dir: str | Path, *, fleet: str | None = "bench",
                      airframe: str = "quad_x4", speedup: float = 1.0,
                      duration_s: float | None = None, listen: list[str] | tuple = (),
                      connect: list[str] | tuple = (), mavlink: list[str] | tuple = (),
                      spawn: tuple[float, float] | None = None) -> list[str]:
    """The ``ftcstack launch`` command line of fleet member ``instance`` (sysid instance + 1):
    params ``<out_dir>/p<k>.yaml``, log ``<out_dir>/i<k>.npz`` (fleet log
    ``<out_dir>/i<k>.fleet.csv``); ``spawn``: (N, E) m from the fleet origin; ``fleet`` None:
    no fleet flags at all."""
    out = Path(out_dir)
    cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", airframe,
           "--instance", str(instance), "--params", str(out / f"p{instance}.yaml"),
           "--log", str(out / f"i{instance}.npz"), "--speedup", f"{speedup:g}"]
    if duration_s is not None:
        cmd += ["--duration", f"{duration_s:g}"]
    for addr in mavlink:
        cmd += ["--mavlink", addr]
    if fleet is not None:
        cmd += ["--fleet", fleet]
        for ep in listen:
            cmd += ["--zenoh-listen", ep]
        for ep in connect:
            cmd += ["--zenoh-connect", ep]
        if spawn is not None:
            cmd += ["--spawn", f"{spawn[0]:g},{spawn[1]:g}"]
    return cmd


def read_fleet_csv(path: str | Path) -> dict[str, np.ndarray]:
    """One vehicle's FLEET LOG CSV by column (:func:`gcs_tools.fleet_analysis.read_fleet_log`)."""
    from gcs_tools.fleet_analysis import read_fleet_log
    return read_fleet_log(path)


def realtime_factor(t_s: np.ndarray, wall_s: np.ndarray, skip: float = 0.25,
                    late_s: float = 0.02) -> tuple[float, float]:
    """Real-time factor and late-row share of a vehicle over the last ``1 - skip`` of its rows'
    wall span: the factor is the least-squares slope of vehicle time against wall time
    (1.0 = real time x1); a row is late when its wall-time gap to the row before exceeds their
    vehicle-time gap by more than ``late_s``. NaN, NaN with fewer than 10 rows."""
    t, w = np.asarray(t_s, float), np.asarray(wall_s, float)
    ok = np.isfinite(t) & np.isfinite(w)
    t, w = t[ok], w[ok]
    if t.size < 10:
        return float("nan"), float("nan")
    keep = w >= w[0] + skip * (w[-1] - w[0])
    t, w = t[keep], w[keep]
    if t.size < 10:
        return float("nan"), float("nan")
    slope = float(np.polyfit(w - w[0], t - t[0], 1)[0])
    late = np.diff(w) - np.diff(t) > late_s
    return slope, float(np.mean(late))


def _free_tcp_ports(n: int) -> int:
    """A base port P with P..P+n-1 all free for TCP on 127.0.0.1 now."""
    for _ in range(200):
        with socket.socket() as s_:
            s_.bind(("127.0.0.1", 0))
            base = s_.getsockname()[1]
        if base + n > 65535:
            continue
        socks = []
        try:
            for k in range(n):
                s_ = socket.socket()
                socks.append(s_)
                s_.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s_ in socks:
                s_.close()
    raise RuntimeError(f"no {n} consecutive free TCP ports")


def _proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process so far (Linux /proc; NaN elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def _stop_pids(procs: list[subprocess.Popen], timeout_s: float = 30.0) -> None:
    """SIGTERM every process by pid, then wait (SIGKILL after ``timeout_s``)."""
    import signal

    for p in procs:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait()


class _AttitudeClock:
    """A UDP sink for the vehicles' MAVLink (udpout to :attr:`port`) that keeps, per sysid, the
    ``time_boot_ms`` of each ATTITUDE (20 Hz) and the wall time (``time.time()``) it arrived:
    every vehicle's clock against the wall without a fleet log. The frames are read on a thread
    and parsed by their MAVLink 2 header only (no pymavlink: cheap next to the vehicles)."""

    def __init__(self) -> None:
        import threading

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.rows: dict[int, list[tuple[float, float]]] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(65535)
            except socket.timeout:
                continue
            except OSError:
                return
            wall = time.time()
            i = 0
            while i + 12 <= len(data) and data[i] == 0xFD:
                n, incompat = data[i + 1], data[i + 2]
                msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
                if msgid == 30 and n >= 4:            # ATTITUDE: time_boot_ms first
                    ms = int.from_bytes(data[i + 10:i + 14], "little")
                    self.rows.setdefault(data[i + 5], []).append((ms / 1000.0, wall))
                i += 12 + n + (13 if incompat & 1 else 0)

    def series(self, sysid: int) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle time s, wall time s) of the ATTITUDE messages received from ``sysid``."""
        rows = np.asarray(self.rows.get(sysid, []), float).reshape(-1, 2)
        return rows[:, 0], rows[:, 1]

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self.sock.close()


def _wait_running(procs: list[subprocess.Popen], outs: list[Path], timeout_s: float) -> None:
    """Until every vehicle printed "running" (RuntimeError when one exits first or on time-out)."""
    count = len(procs)
    running_at: dict[int, float] = {}
    deadline = time.monotonic() + timeout_s
    while len(running_at) < count:
        for k in range(count):
            if k not in running_at and "running" in outs[k].read_text(errors="replace"):
                running_at[k] = time.time()
            if procs[k].poll() is not None and k not in running_at:
                raise RuntimeError(f"vehicle {k} exited: {outs[k].read_text()[-2000:]}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"only {len(running_at)} of {count} vehicles started")
        time.sleep(0.02)


def _fleet_factors(sink: _AttitudeClock, tmp: str, count: int, fleet: bool, t_up: float,
                   t_stop: float) -> tuple[list[float], ...]:
    """Per vehicle over [t_up, t_stop] of wall time: real-time factor and late-row share (from
    its fleet CSV with the fleet, else from its ATTITUDE stream), peers alive, fleet rows
    received per s, and the factor from its ATTITUDE stream."""
    factors, late, alive, rx, mav = [], [], [], [], []
    for k in range(count):
        t_v, w = sink.series(k + 1)
        sel = (w >= t_up) & (w <= t_stop)
        f_mav, l_mav = realtime_factor(t_v[sel], w[sel])
        mav.append(f_mav)
        if fleet:
            log = read_fleet_csv(Path(tmp) / f"i{k}.fleet.csv")
            w = log["wall_s"]
            sel = (w >= t_up) & (w <= t_stop)
            f_, l_ = realtime_factor(log["t_s"][sel], w[sel])
            na = log["fleet.n_alive"][sel]
            alive.append(float(np.nanmax(na)) if np.isfinite(na).any() else float("nan"))
            r = log["fleet.rx"][sel]
            r = r[np.isfinite(r)]
            rx.append(float((r[-1] - r[0]) / (t_stop - t_up)) if r.size > 1 else float("nan"))
        else:
            f_, l_ = f_mav, l_mav
        factors.append(f_)
        late.append(l_)
    return factors, late, alive, rx, mav


def bench_fleet_count(count: int, duration_s: float = 20.0, airframe: str = "quad_x4",
                      fleet: bool = True, startup_timeout_s: float = 120.0,
                      out_dir: str | Path | None = None) -> dict:
    """Run ``count`` vehicle processes in real time x1 for ``duration_s`` of wall time (after
    the last one is up) and measure each one's real-time factor. ``fleet``: with the fleet on
    (member i zenoh-listens on tcp/127.0.0.1:P+i and connects to the lower ones); factor and
    late-row share from its fleet CSV over the last 3/4 of the run (:func:`realtime_factor`).
    Without the fleet (a baseline): the same figures from its MAVLink ATTITUDE stream's
    ``time_boot_ms`` against arrival time (:class:`_AttitudeClock`; every vehicle sends its
    MAVLink there in both cases). ``out_dir``: keep the logs there (default: a temporary
    folder, deleted)."""
    import contextlib
    import resource

    if fleet:
        from gcs_tools.fleet_analysis import read_fleet_log  # noqa: F401 - fail before starting
    sink = _AttitudeClock()
    sink_port = sink.port
    base = _free_tcp_ports(count) if fleet else 0
    name = f"cap{os.getpid()}n{count}"
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    procs: list[subprocess.Popen] = []
    t_spawn = time.time()
    with (tempfile.TemporaryDirectory(prefix="ftcstack_cap_") if out_dir is None
          else contextlib.nullcontext(str(out_dir))) as tmp:
        Path(tmp).mkdir(parents=True, exist_ok=True)
        outs = [Path(tmp) / f"i{k}.out" for k in range(count)]
        try:
            for k in range(count):
                cmd = fleet_vehicle_cmd(
                    k, tmp, fleet=name if fleet else None, airframe=airframe, speedup=1.0,
                    listen=[f"tcp/127.0.0.1:{base + k}"],
                    connect=[f"tcp/127.0.0.1:{base + j}" for j in range(k)],
                    mavlink=[f"udpout:127.0.0.1:{sink_port}"])
                with open(outs[k], "w") as f:
                    procs.append(subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT,
                                                  stdin=subprocess.DEVNULL, cwd=tmp,
                                                  env=_child_env()))
            _wait_running(procs, outs, startup_timeout_s)
            t_up = time.time()
            cpu0 = [_proc_cpu_s(p.pid) for p in procs]
            time.sleep(duration_s)
            t_stop = time.time()
            cpu1 = [_proc_cpu_s(p.pid) for p in procs]
            load = os.getloadavg()
        finally:
            _stop_pids(procs)
            sink.close()
        t_end = time.time()
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu_s = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        factors, late, alive, rx, mav = _fleet_factors(sink, tmp, count, fleet, t_up, t_stop)
    def worst(x: list[float], how=np.min) -> float:  # noqa: ANN001 - NaN propagates (missing)
        return float(how(np.asarray(x, float))) if x else float("nan")

    return {"count": count, "fleet": fleet, "airframe": airframe, "duration_s": duration_s,
            "factors": factors, "mavlink_factors": mav, "median_factor": worst(factors, np.median),
            "min_factor": worst(factors), "mavlink_min_factor": worst(mav),
            "late_share_max": worst(late, np.max), "n_alive_min": worst(alive),
            "rx_per_s_median": worst(rx, np.median),
            "cpu_per_vehicle": cpu_s / count / max(1e-9, t_end - t_spawn),
            "cpu_in_run": float(np.median(np.subtract(cpu1, cpu0))) / (t_stop - t_up),
            "load1": load[0],
            "startup_s": t_up - t_spawn}


def bench_fleet_capacity(counts: tuple[int, ...] = (2, 4, 6, 8, 10, 12), duration_s: float = 20.0,
                         airframe: str = "quad_x4", threshold: float = 0.98,
                         fleet: bool | None = None) -> dict:
    """How many fleet vehicles one machine runs in real time: for each count, ``count``
    ``ftcstack launch --fleet`` processes at x1 (250 Hz tick) on loopback zenoh for
    ``duration_s`` (:func:`bench_fleet_count`); a count keeps real time if every vehicle's
    factor is >= ``threshold``. ``fleet`` None: with the fleet if the CLI has it."""
    if fleet is None:
        fleet = fleet_cli_available()
    rows = []
    for k in counts:
        try:
            rows.append(bench_fleet_count(k, duration_s, airframe, fleet))
        except (RuntimeError, OSError, ValueError) as err:   # a count that did not start
            print(f"  {k} vehicles: {err}")
            rows.append(dict.fromkeys(
                ("median_factor", "min_factor", "mavlink_min_factor", "late_share_max",
                 "cpu_per_vehicle", "cpu_in_run", "n_alive_min", "rx_per_s_median", "startup_s"),
                float("nan")) | {"count": k, "fleet": fleet, "error": str(err),
                                 "load1": os.getloadavg()[0]})
    keeps = [r["count"] for r in rows if np.isfinite(r["min_factor"]) and r["min_factor"] >= threshold]
    best = 0
    for r in rows:                        # the largest count up to which every count keeps up
        if r["count"] in keeps:
            best = r["count"]
        else:
            break
    mode = "fleet on, zenoh loopback" if fleet else "no fleet: baseline"
    print(f"\n== fleet capacity ({airframe}, real time x1, {mode}, {duration_s:.0f} s per count, "
          f"{os.cpu_count()} CPUs)")
    print(f"  {'count':>5}{'median':>9}{'min':>8}{'min MAV':>9}{'late rows':>11}{'CPU run':>9}"
          f"{'CPU life':>9}{'n_alive':>9}{'rx/s':>7}{'start s':>9}{'load1':>7}")
    for r in rows:
        print(f"  {r['count']:>5}{r['median_factor']:>9.3f}{r['min_factor']:>8.3f}"
              f"{r['mavlink_min_factor']:>9.3f}"
              f"{100 * r['late_share_max']:>10.1f}%{100 * r['cpu_in_run']:>8.0f}%"
              f"{100 * r['cpu_per_vehicle']:>8.0f}%"
              f"{r['n_alive_min']:>9.0f}{r['rx_per_s_median']:>7.0f}{r['startup_s']:>9.1f}"
              f"{r['load1']:>7.2f}")
    source = "the fleet CSVs" if fleet else "MAVLink ATTITUDE time_boot_ms"
    print(f"  factor = d t_s / d wall_s over the last 3/4 of the run, from {source} (min MAV: the "
          f"worst vehicle's from its ATTITUDE stream)\n  late rows: share of 0.1 s rows > 20 ms "
          f"late on the row before (worst vehicle); CPU run / life: one core's share a vehicle used "
          f"during the run (median) / over its whole life\n  (start, run, stop; mean); start s: "
          f"until the last vehicle runs; load1: at the end of the run\n"
          f"  keeps real time: every vehicle >= {threshold}; largest count that keeps up: {best}")
    return {"section": "fleet_capacity", "airframe": airframe, "fleet": fleet, "threshold": threshold,
            "rows": rows, "largest_realtime_count": best}
