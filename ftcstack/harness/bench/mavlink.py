"""MAVLink benchmarks: the endpoint's cost per tick and the COMMAND_ACK latency in real time."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ftcstack.config import load_airframe
from ftcstack.harness.bench.stack import stats_us


def bench_endpoint_tick(airframe: str = "quad_x4", hover_s: float = 20.0) -> dict:
    """The endpoint's wall time per tick (median, p99) at the default stream rates with two
    MemoryLinks, hovering at 5 m (armed and taken off through MAVLink commands)."""
    from pymavlink.dialects.v20 import common as C

    from ftcstack.mavlink.links import MemoryLink
    from ftcstack.harness.sitl import SitlVehicle
    from ftcstack.topics import LandedState, NavState

    sim = SitlVehicle(load_airframe(airframe), keep_samples=True)
    links = [MemoryLink(), MemoryLink()]
    ep = sim.attach_mavlink(links, sysid=1)
    gcs = C.MAVLink(None, srcSystem=245, srcComponent=190)
    out_bytes = 0

    def tick() -> None:
        nonlocal out_bytes
        sim.tick()
        for ln in links:
            out_bytes += sum(len(b) for b in ln.take())

    def command(cmd: int, *p: float) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        links[0].inject(gcs.command_long_encode(1, 1, cmd, 0, *p).pack(gcs))
        gcs.seq = (gcs.seq + 1) % 256
        tick()

    while not sim.autopilot.status.prearm_ok and sim.t_s < 10.0:
        tick()
    command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(C.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 6, ep.home_alt_amsl() + 5.0)
    c = sim.autopilot.commander
    while not (c.landed_state == LandedState.IN_AIR and c.nav_state == NavState.AUTO_LOITER) \
            and sim.t_s < 30.0:
        tick()
    sim.endpoint_ns.clear()
    out_bytes = 0
    n = int(hover_s * 1e6 / sim.tick_us)
    for _ in range(n):
        tick()
    med, p99 = stats_us(sim.endpoint_ns)
    return {"airframe": airframe, "links": len(links), "ticks": n, "median_us": med, "p99_us": p99,
            "mean_us": float(np.mean(sim.endpoint_ns)) / 1000.0,
            "bytes_per_s_per_link": out_bytes / hover_s / len(links)}


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_ack_latency(n: int = 300, airframe: str = "quad_x4", speedup: float = 1.0,
                      timeout_s: float = 60.0) -> dict:
    """COMMAND_ACK latency in real time against a launched vehicle over UDP (median, p99, max
    in ms of wall time). The command is DO_CHANGE_SPEED with speed -1 (no change: harmless and
    idempotent); commands are sent at random phases of the 4 ms tick."""
    from pymavlink.dialects.v20 import common as C

    port = _free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    gcs = C.MAVLink(None, srcSystem=245, srcComponent=190)
    parser = C.MAVLink(None)
    parser.robust_parsing = True
    rng = np.random.default_rng(1)
    with tempfile.TemporaryDirectory(prefix="ftcstack_bench_") as tmp:
        cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", airframe,
               "--instance", "0", "--mavlink", f"udpout:127.0.0.1:{port}",
               "--params", str(Path(tmp) / "params.yaml"), "--log", str(Path(tmp) / "log.npz"),
               "--speedup", str(speedup)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
        lat_ms: list[float] = []
        lost = 0
        try:
            addr = None
            deadline = time.monotonic() + timeout_s
            sock.settimeout(0.5)
            while addr is None:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("the launched vehicle never sent a HEARTBEAT")
                try:
                    data, a = sock.recvfrom(65535)
                except socket.timeout:
                    continue
                if any(m.get_type() == "HEARTBEAT" for m in parser.parse_buffer(data) or []):
                    addr = a
            time.sleep(0.5)
            for _ in range(n):
                time.sleep(float(rng.uniform(0.002, 0.012)))
                sock.setblocking(False)              # drain telemetry queued meanwhile
                try:
                    while True:
                        sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    pass
                frame = gcs.command_long_encode(1, 1, C.MAV_CMD_DO_CHANGE_SPEED, 0, 1, -1, -1,
                                                0, 0, 0, 0).pack(gcs)
                gcs.seq = (gcs.seq + 1) % 256
                t0 = time.perf_counter()
                sock.sendto(frame, addr)
                sock.settimeout(1.0)
                got = False
                while not got:
                    try:
                        data, _ = sock.recvfrom(65535)
                    except socket.timeout:
                        break
                    for m in parser.parse_buffer(data) or []:
                        if m.get_type() == "COMMAND_ACK" and m.command == C.MAV_CMD_DO_CHANGE_SPEED:
                            lat_ms.append((time.perf_counter() - t0) * 1e3)
                            got = True
                lost += not got
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            sock.close()
    a = np.asarray(lat_ms) if lat_ms else np.array([np.nan])
    return {"airframe": airframe, "speedup": speedup, "samples": len(lat_ms), "lost": lost,
            "median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(np.max(a)), "tick_ms": 1e3 / load_airframe(airframe).sensors.imu.rate_hz}


def bench_mavlink() -> dict:
    """Both MAVLink figures; printed by ``ftcstack bench``."""
    ep = bench_endpoint_tick()
    ack = bench_ack_latency()
    print(f"\n== MAVLink endpoint ({ep['airframe']}, wall-clock)")
    print(f"  endpoint per tick, default streams, {ep['links']} links, hovering: median "
          f"{ep['median_us']:.1f} us, p99 {ep['p99_us']:.1f} us, mean {ep['mean_us']:.1f} us "
          f"({ep['ticks']} ticks; {ep['bytes_per_s_per_link'] / 1000:.1f} kB/s per link)")
    print(f"  COMMAND_ACK latency, real time, UDP to a launched vehicle: median "
          f"{ack['median_ms']:.2f} ms, p99 {ack['p99_ms']:.2f} ms, max {ack['max_ms']:.2f} ms "
          f"({ack['samples']} commands, {ack['lost']} unanswered; on the vehicle clock the ACK "
          f"is in the command's tick)")
    return {"section": "mavlink", "endpoint_tick": ep, "command_ack": ack}
