"""gcs_tools against real vehicle processes (``ftcstack launch``, quad_x4, real time x4), run
the way a user runs them (``python -m gcs_tools.NAME``), each on a free loopback UDP port; the
vehicles are stopped by pid (SIGTERM) in the fixture. Plus the tools' pure functions."""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from ftcstack.harness.flightlog import read_log
from gcs_tools import common, mission, plot
from gcs_tools.common import M

ROOT = Path(__file__).resolve().parents[2]
SPEEDUP = 4
HOME = (47.397742, 8.545594)     # PX4 SITL's default home (ftcstack's too)


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@dataclass
class VehicleProc:
    proc: subprocess.Popen
    port: int
    folder: Path

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.port}"

    @property
    def log(self) -> Path:
        return self.folder / "vehicle.npz"

    @property
    def params(self) -> Path:
        return self.folder / "params.yaml"

    def tool(self, name: str, *args: str, via_subprocess: bool = False,
             timeout: float = 120) -> subprocess.CompletedProcess:
        """Run ``python -m gcs_tools.NAME --connect URL --sysid 1 ARGS``: in this process by
        default (the same ``main`` and exit code, without the interpreter start-up), or as a
        real subprocess."""
        argv = ["--connect", self.url, "--sysid", "1", *args]
        return run_tool(name, argv, via_subprocess, timeout)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def run_tool(name: str, argv: list[str], via_subprocess: bool = False,
             timeout: float = 120) -> subprocess.CompletedProcess:
    if via_subprocess:
        return subprocess.run([sys.executable, "-m", f"gcs_tools.{name}", *argv],
                              capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    module = importlib.import_module(f"gcs_tools.{name}")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = common.run(module.main, argv, prog=f"gcs_tools.{name}")
        except SystemExit as exc:              # argparse errors
            code = int(exc.code or 0)
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())


def _launch(folder: Path) -> VehicleProc:
    folder.mkdir(parents=True, exist_ok=True)
    port = _free_udp_port()
    cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", "quad_x4",
           "--speedup", str(SPEEDUP), "--mavlink", f"udpout:127.0.0.1:{port}",
           "--params", str(folder / "params.yaml"), "--log", str(folder / "vehicle.npz"),
           "--tlog-dir", str(folder / "tlog")]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=open(folder / "stderr.txt", "w"),
                            cwd=folder, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    return VehicleProc(proc, port, folder)


@pytest.fixture
def vehicle(tmp_path: Path):
    v = _launch(tmp_path / "vehicle")
    try:
        yield v
    finally:
        v.stop()


@pytest.fixture(scope="module")
def ground_vehicle(tmp_path_factory):
    """One vehicle on the ground shared by the params / mission / monitor / inject tests,
    handed out once its EKF has aligned (health all ok), so a mission can be converted."""
    v = _launch(tmp_path_factory.mktemp("ground"))
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            r = v.tool("monitor", "--once")
            if r.returncode == 0 and "health   all ok" in r.stdout:
                break
            time.sleep(0.3)
        yield v
    finally:
        v.stop()


# ---------------------------------------------------------------------------- flying
def test_fly_arm_takeoff_land_then_plot_the_tlog(vehicle: VehicleProc, tmp_path: Path) -> None:
    r = vehicle.tool("fly", "takeoff", "--alt", "3")          # not armed: the vehicle refuses
    assert r.returncode == 1 and "not armed" in r.stderr, r.stdout + r.stderr
    r = vehicle.tool("fly", "arm", via_subprocess=True)
    assert r.returncode == 0 and "armed" in r.stdout, r.stdout + r.stderr
    r = vehicle.tool("fly", "takeoff", "--alt", "3")
    assert r.returncode == 0 and "takeoff complete" in r.stdout, r.stdout + r.stderr
    r = vehicle.tool("monitor", "--once")
    assert r.returncode == 0, r.stderr
    assert "ARMED" in r.stdout and "IN_AIR" in r.stdout
    alt = float(r.stdout.split(" alt ", 1)[1].split()[0])
    assert abs(alt - 3.0) < 0.3, r.stdout
    target = (HOME[0] + 4e-5, HOME[1])                            # ~4.4 m north of home
    r = vehicle.tool("fly", "goto", f"{target[0]:.7f}", f"{target[1]:.7f}", "3")
    assert r.returncode == 0 and "arrived" in r.stdout, r.stdout + r.stderr
    r = vehicle.tool("monitor", "--once")
    pos = r.stdout.split("position", 1)[1].split()
    assert abs(float(pos[0]) - target[0]) < 1e-5 and abs(float(pos[1]) - target[1]) < 1.5e-5, r.stdout
    r = vehicle.tool("fly", "hold")
    assert r.returncode == 0 and "holding" in r.stdout
    r = vehicle.tool("fly", "disarm")                          # in flight: refused
    assert r.returncode == 1 and "DENIED" in r.stderr, r.stdout + r.stderr
    r = vehicle.tool("fly", "land")
    assert r.returncode == 0 and "landed and disarmed" in r.stdout, r.stdout + r.stderr
    assert vehicle.stop() == 0
    cols, _ = read_log(vehicle.log)
    assert abs(-cols["truth.pos_d_m"].min() - 3.0) < 0.3       # it really climbed to 3 m
    assert 3.0 < cols["truth.pos_n_m"].max() < 6.0              # and went north (GPS offset < 1.5 m)
    assert cols["status.armed"].max() == 1.0 and cols["status.armed"][-1] == 0.0
    assert cols["truth.on_ground"][-1] == 1.0

    tlogs = sorted((vehicle.folder / "tlog").glob("*.tlog"))
    assert tlogs
    png = tmp_path / "flight.png"
    r = subprocess.run([sys.executable, "-m", "gcs_tools.plot", str(tlogs[0]), "-o", str(png)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    s = plot.read_tlog(tlogs[0])
    assert s.sysid == 1
    assert abs(max(s.alt_rel) - 3.0) < 0.3
    modes = [m for _, m, _ in s.modes]
    assert "AUTO.TAKEOFF" in modes and "AUTO.LAND" in modes
    assert any(armed for _, _, armed in s.modes) and not s.modes[-1][2]
    assert s.bat_v and 10.0 < s.bat_v[0] < 13.0             # a 3S pack


# ---------------------------------------------------------------------------- on the ground
def test_params_get_set_show_save_load_round_trip(ground_vehicle: VehicleProc, tmp_path: Path) -> None:
    v = ground_vehicle
    r = v.tool("params", "get", "MIS_TAKEOFF_ALT", via_subprocess=True)
    assert r.returncode == 0 and r.stdout.split() == ["MIS_TAKEOFF_ALT", "2.5"], r.stdout + r.stderr
    r = v.tool("params", "set", "MIS_TAKEOFF_ALT", "7.25")
    assert r.returncode == 0 and r.stdout.split() == ["MIS_TAKEOFF_ALT", "7.25"], r.stdout + r.stderr
    r = v.tool("params", "set", "MIS_TAKEOFF_ALT", "9999")       # out of range: refused
    assert r.returncode == 1 and "out of range" in r.stderr, r.stdout + r.stderr
    assert v.tool("params", "get", "MIS_TAKEOFF_ALT").stdout.split()[1] == "7.25"
    r = v.tool("params", "set", "FD_STUCK_N", "400")              # INT32, bytewise on the wire
    assert r.returncode == 0 and r.stdout.split() == ["FD_STUCK_N", "400"], r.stdout + r.stderr
    r = v.tool("params", "get", "NO_SUCH_PARAM")
    assert r.returncode == 1 and "NO_SUCH_PARAM" in r.stderr

    r = v.tool("params", "show", "MPC_*")
    assert r.returncode == 0, r.stderr
    names = [ln.split()[0] for ln in r.stdout.splitlines()]
    assert "MPC_XY_CRUISE" in names and all(n.startswith("MPC_") for n in names)
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("MPC_XY_CRUISE"))
    assert line.split()[1:] == ["5", "REAL32"]

    saved = tmp_path / "vehicle.params"
    r = v.tool("params", "save", str(saved))
    assert r.returncode == 0, r.stderr
    rows = [ln.split("\t") for ln in saved.read_text().splitlines() if not ln.startswith("#")]
    table = {row[2]: (float(row[3]), int(row[4])) for row in rows}
    from ftcstack.params import PARAMS
    assert set(table) == {p.name for p in PARAMS}                # every parameter, once
    assert table["MIS_TAKEOFF_ALT"] == (7.25, M.MAV_PARAM_TYPE_REAL32)
    assert table["FD_STUCK_N"] == (400.0, M.MAV_PARAM_TYPE_INT32)

    assert v.tool("params", "set", "MIS_TAKEOFF_ALT", "3").returncode == 0
    assert v.tool("params", "set", "FD_STUCK_N", "5").returncode == 0
    r = v.tool("params", "load", str(saved))
    assert r.returncode == 0 and "2 changed" in r.stdout, r.stdout + r.stderr
    assert v.tool("params", "get", "MIS_TAKEOFF_ALT").stdout.split()[1] == "7.25"
    assert v.tool("params", "get", "FD_STUCK_N").stdout.split()[1] == "400"
    bad = tmp_path / "bad.params"
    bad.write_text("MIS_TAKEOFF_ALT 9999\nMPC_XY_CRUISE 4\n")          # one refused, one fine
    r = v.tool("params", "load", str(bad))
    assert r.returncode == 1 and "1 changed" in r.stdout and "out of range" in r.stderr
    assert v.tool("params", "get", "MPC_XY_CRUISE").stdout.split()[1] == "4"
    assert v.tool("params", "set", "MPC_XY_CRUISE", "5").returncode == 0


def _plan(tmp_path: Path) -> Path:
    lat, lon = HOME

    def item(cmd: int, frame: int, params: list) -> dict:
        return {"type": "SimpleItem", "command": cmd, "frame": frame, "params": params,
                "autoContinue": True, "doJumpId": 1}
    doc = {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
           "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2,
                       "plannedHomePosition": [lat, lon, 488.0], "items": [
                           item(22, 3, [0, 0, 0, None, lat, lon, 5]),
                           item(16, 3, [0, 0.5, 0, None, lat + 5e-5, lon, 5]),
                           item(178, 2, [1, 3, -1, 0, 0, 0, 0]),
                           item(16, 3, [2, 0.5, 0, 90, lat + 5e-5, lon + 7e-5, 6.5]),
                           item(20, 2, [0, 0, 0, 0, 0, 0, 0])]},
           "geoFence": {"version": 2, "polygons": [], "circles": [
               {"circle": {"center": [lat, lon], "radius": 300.0}, "inclusion": True, "version": 1}]},
           "rallyPoints": {"version": 2, "points": [[lat + 1e-4, lon, 12.0]]}}
    path = tmp_path / "square.plan"
    path.write_text(json.dumps(doc))
    return path


def test_mission_upload_download_plan_and_waypoints(ground_vehicle: VehicleProc, tmp_path: Path) -> None:
    v = ground_vehicle
    src = _plan(tmp_path)
    r = v.tool("mission", "upload", str(src), via_subprocess=True)
    assert r.returncode == 0 and "5 mission items, 1 fence items, 1 rally points" in r.stdout, r.stdout + r.stderr
    back = tmp_path / "back.plan"
    r = v.tool("mission", "download", str(back))
    assert r.returncode == 0, r.stderr
    a, b = mission.read_plan(src), mission.read_plan(back)
    assert len(b.mission) == 5 and all(x.same_as(y) for x, y in zip(a.mission, b.mission)), (a, b)
    assert len(b.fence) == 1 and b.fence[0].same_as(a.fence[0])
    assert len(b.rally) == 1 and b.rally[0].same_as(a.rally[0])
    assert b.home is not None and abs(b.home[0] - HOME[0]) < 1e-4   # the vehicle's home

    lat, lon = HOME
    wpl = tmp_path / "route.waypoints"
    wpl.write_text("QGC WPL 110\n"
                   f"0\t1\t0\t16\t0\t0\t0\t0\t{lat}\t{lon}\t488.0\t1\n"
                   f"1\t0\t3\t22\t0\t0\t0\t0\t{lat}\t{lon}\t4\t1\n"
                   f"2\t0\t3\t16\t0\t0\t0\t0\t{lat + 4e-5:.7f}\t{lon:.7f}\t4\t1\n"
                   f"3\t0\t3\t21\t0\t0\t0\t0\t{lat + 4e-5:.7f}\t{lon:.7f}\t0\t1\n")
    r = v.tool("mission", "upload", str(wpl))
    assert r.returncode == 0 and "3 mission items" in r.stdout, r.stdout + r.stderr
    back_w = tmp_path / "back.waypoints"
    r = v.tool("mission", "download", str(back_w))
    assert r.returncode == 0, r.stderr
    a, b = mission.read_waypoints(wpl), mission.read_waypoints(back_w)
    assert [x.command for x in b.mission] == [22, 16, 21]
    assert all(x.same_as(y) for x, y in zip(a.mission, b.mission))

    # an invalid mission is refused with the vehicle's MAV_MISSION result; the old one stays
    bad = json.loads(src.read_text())
    bad["mission"]["items"][1]["command"] = 31999
    bad_path = tmp_path / "bad.plan"
    bad_path.write_text(json.dumps(bad))
    r = v.tool("mission", "upload", str(bad_path))
    assert r.returncode == 1 and "refused" in r.stderr, r.stdout + r.stderr
    r = v.tool("mission", "show")
    assert r.returncode == 0 and "3 items" in r.stdout and "NAV_LAND" in r.stdout, r.stdout
    r = v.tool("mission", "clear")
    assert r.returncode == 0
    assert "0 items" in v.tool("mission", "show").stdout


def test_mission_file_errors_are_usage_errors(tmp_path: Path) -> None:
    doc = {"fileType": "Plan", "version": 1, "mission": {"items": [
        {"type": "ComplexItem", "complexItemType": "survey"}]}}
    p = tmp_path / "survey.plan"
    p.write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, "-m", "gcs_tools.mission", "upload", str(p)],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and "simple item" in r.stderr and "Traceback" not in r.stderr
    w = tmp_path / "x.waypoints"
    w.write_text("QGC WPL 110\n0\t1\t0\t16\n")
    with pytest.raises(common.UsageError, match="12 columns"):
        mission.read_waypoints(w)


def test_monitor_once_shows_mode_and_position(ground_vehicle: VehicleProc) -> None:
    # a freshly launched vehicle needs a few seconds to align its EKF (health not ok before):
    # take snapshots until it is healthy, within a generous wall guard
    deadline = time.monotonic() + 30.0
    while True:
        r = ground_vehicle.tool("monitor", "--once", via_subprocess=True)
        assert r.returncode == 0, r.stderr
        if "health   all ok" in r.stdout or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    out = r.stdout
    assert "mode AUTO.LOITER" in out and "disarmed" in out and "ON_GROUND" in out
    pos = out.split("position", 1)[1].split()
    lat, lon = float(pos[0]), float(pos[1])
    assert abs(lat - HOME[0]) < 2e-4 and abs(lon - HOME[1]) < 2e-4      # within ~20 m of home
    assert "health   all ok" in out
    volts = float(out.split("battery", 1)[1].split()[0])
    assert 10.0 < volts < 13.0


def test_inject_refused_unless_sys_failure_en(ground_vehicle: VehicleProc) -> None:
    v = ground_vehicle
    assert v.tool("params", "set", "SYS_FAILURE_EN", "0").returncode == 0
    r = v.tool("inject", "--type", "off", "--instance", "2", via_subprocess=True)
    assert r.returncode == 1 and "DENIED" in r.stderr and "SYS_FAILURE_EN" in r.stderr, r.stderr
    assert v.tool("params", "set", "SYS_FAILURE_EN", "1").returncode == 0
    r = v.tool("inject", "--type", "wrong", "--instance", "2", "--value", "0.6")
    assert r.returncode == 0 and "Failure injected: motor 2" in r.stdout, r.stdout + r.stderr
    r = v.tool("inject", "--type", "ok", "--instance", "0")
    assert r.returncode == 0 and "cleared" in r.stdout, r.stdout + r.stderr
    r = v.tool("inject", "--type", "off", "--instance", "9")       # quad: no motor 9
    assert r.returncode == 1 and "no motor 9" in r.stderr
    r = v.tool("inject", "--type", "wrong", "--instance", "1")     # wrong needs --value
    assert r.returncode == 2
    assert v.tool("params", "set", "SYS_FAILURE_EN", "0").returncode == 0


# ---------------------------------------------------------------------------- CLI basics
@pytest.mark.parametrize("tool", ["fly", "mission", "params", "monitor", "inject", "plot"])
def test_help_and_no_vehicle_is_exit_2(tool: str) -> None:
    r = subprocess.run([sys.executable, "-m", f"gcs_tools.{tool}", "--help"], capture_output=True,
                       text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0 and "usage: python -m gcs_tools." + tool in r.stdout
    if tool == "plot":
        return
    extra = {"fly": ["arm"], "mission": ["show"], "params": ["get", "X"], "monitor": ["--once"],
             "inject": []}[tool]
    r = run_tool(tool, ["--connect", f"udpin:127.0.0.1:{_free_udp_port()}", "--timeout", "0.5", *extra])
    assert r.returncode == 2 and "no HEARTBEAT" in r.stderr and "Traceback" not in r.stderr


def test_plot_rejects_a_non_tlog(tmp_path: Path) -> None:
    bad = tmp_path / "x.tlog"
    bad.write_bytes(os.urandom(3000))
    r = subprocess.run([sys.executable, "-m", "gcs_tools.plot", str(bad)], capture_output=True,
                       text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and "tlog" in r.stderr and "Traceback" not in r.stderr, r.stderr
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(common.UsageError, match="no messages from a vehicle"):
        plot.read_tlog(empty)


# ---------------------------------------------------------------------------- pure functions
@pytest.mark.parametrize("value", [0, 1, -1, 4001, 2 ** 31 - 1, -(2 ** 31)])
def test_px4_bytewise_int_encoding(value: int) -> None:
    import struct
    f = common.encode_param(value, M.MAV_PARAM_TYPE_INT32)
    assert struct.pack("<f", f) == struct.pack("<i", value)
    assert common.decode_param(f, M.MAV_PARAM_TYPE_INT32) == value
    assert common.decode_param(common.encode_param(2.5, M.MAV_PARAM_TYPE_REAL32),
                               M.MAV_PARAM_TYPE_REAL32) == 2.5


def test_px4_mode_names() -> None:
    assert common.mode_name(0x03040000) == "AUTO.LOITER"         # MAVSDK's Hold
    assert common.mode_name(common.px4_custom_mode(6)) == "OFFBOARD"
    assert common.parse_mode("hold") == (4, 3) and common.parse_mode("AUTO.RTL") == (4, 5)
    assert common.parse_mode("posctl") == (3, 0)
    for name, (main, sub) in common.PX4_MODES.items():
        assert common.mode_name(common.px4_custom_mode(main, sub)) == name
    with pytest.raises(common.UsageError):
        common.parse_mode("warp")


def test_latlon_offsets_invert() -> None:
    lat, lon = common.offset_latlon(*HOME, 10.0, -7.0)
    n, e = common.local_offset(*HOME, lat, lon)
    assert math.isclose(n, 10.0, abs_tol=1e-9) and math.isclose(e, -7.0, abs_tol=1e-9)
    assert math.isclose((lat - HOME[0]) * math.pi / 180 * 6371000.0, 10.0, rel_tol=1e-8)


class _FakeAutopilot:
    """A scripted autopilot on a raw UDP socket: HEARTBEAT at 20 Hz; answers COMMAND_LONG by
    ``answer(confirmation) -> list of MAV_RESULT`` (empty = ignore that send)."""

    def __init__(self, gcs_port: int, answer) -> None:  # noqa: ANN001
        import threading
        from pymavlink.dialects.v20 import common as mav2
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", gcs_port)
        self.mav = mav2.MAVLink(None, srcSystem=7, srcComponent=1)
        self.rx = mav2.MAVLink(None)
        self.answer = answer
        self.confirmations: list[int] = []
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _send(self, msg) -> None:  # noqa: ANN001
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def _run(self) -> None:
        next_hb = 0.0
        while not self.stop:
            if time.monotonic() >= next_hb:
                next_hb = time.monotonic() + 0.05
                self._send(self.mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                     1, 0x03040000, M.MAV_STATE_STANDBY))
            try:
                data, _ = self.sock.recvfrom(4096)
            except OSError:
                continue
            for msg in self.rx.parse_buffer(data) or []:
                if msg.get_type() == "COMMAND_LONG" and msg.target_system == 7:
                    self.confirmations.append(msg.confirmation)
                    for result in self.answer(msg.confirmation):
                        self._send(self.mav.command_ack_encode(msg.command, result, 0, 0,
                                                               msg.get_srcSystem(), msg.get_srcComponent()))

    def close(self) -> None:
        self.stop = True
        self.thread.join(2)
        self.sock.close()


@pytest.mark.parametrize("case", ["second_send", "in_progress_then_ok", "in_progress_stalls",
                                  "never", "denied"])
def test_command_retry_and_ack_like_mavsdk(case: str, monkeypatch) -> None:  # noqa: ANN001
    """Resend after 0.5 s with confirmation + 1, at most 4 sends; IN_PROGRESS stops the
    resends and waits (3 s, shortened here) for the final ACK."""
    monkeypatch.setattr(common, "IN_PROGRESS_WAIT_S", 1.0)
    answers = {"second_send": lambda c: [M.MAV_RESULT_ACCEPTED] if c == 1 else [],
               "in_progress_then_ok": lambda c: [M.MAV_RESULT_IN_PROGRESS, M.MAV_RESULT_ACCEPTED],
               "in_progress_stalls": lambda c: [M.MAV_RESULT_IN_PROGRESS],
               "never": lambda c: [],
               "denied": lambda c: [M.MAV_RESULT_DENIED]}
    v = common.Vehicle("udpin:127.0.0.1:0", echo_statustext=False)
    fake = _FakeAutopilot(v.local_port, answers[case])
    try:
        v.wait_heartbeat(5.0)
        assert v.sysid == 7 and v.mode == "AUTO.LOITER"
        t0 = time.monotonic()
        r = v.command(M.MAV_CMD_NAV_LAND)
        dt = time.monotonic() - t0
    finally:
        fake.close()
        v.close()
    if case == "second_send":
        assert r.accepted and r.sends == 2 and fake.confirmations == [0, 1]
        assert 0.45 < dt < 1.0                       # resent after 0.5 s
    elif case == "in_progress_then_ok":
        assert r.accepted and fake.confirmations == [0] and dt < 0.4
    elif case == "in_progress_stalls":
        assert r.result == M.MAV_RESULT_IN_PROGRESS and fake.confirmations == [0]
        assert 0.9 < dt < 1.5
    elif case == "never":
        assert r.result is None and r.name == "NO ACK" and fake.confirmations == [0, 1, 2, 3]
        assert 1.9 < dt < 2.6                        # 4 sends, 0.5 s apart
    else:
        assert r.result == M.MAV_RESULT_DENIED and r.sends == 1 and fake.confirmations == [0]
