"""Robustness of the MAVLink endpoint against garbage, as the issue asks: 20,000 random and
corrupted frames sent to a hovering vehicle; nothing raises, the loop keeps its rate, the vehicle
keeps hovering within 0.3 m, and valid commands afterwards still work. Plus a flood of garbage
datagrams at a launched ``ftcstack launch`` process over a real UDP socket.

The in-process flood (seeded, deterministic; lockstep, FLOOD_PER_TICK frames injected per tick):

* ``junk``          random bytes, 1..280 long, a third of them starting with a v2/v1 marker
* ``bad_crc``       valid frames of a handled type with one byte after the header changed
* ``truncated``     valid frames cut short (the parser must resync on the next ones)
* ``wrong_length``  valid frames whose payload-length byte was changed
* ``bad_signature`` valid frames flagged as signed, with 13 random signature bytes
* ``absurd``        valid frames (correct CRC) of every message type the endpoint handles, for
                    sysid 1 (or 0 = broadcast), each field absurd: NaN, +-inf, +-3.4e38, 1e30,
                    denormals, -0.0, integer extremes, random bytes in strings and payloads
* ``nan``           the same with every float field NaN
* ``other_vehicle`` perfectly valid *flight-changing* requests (land, RTL, kill, reposition,
                    mode changes, PARAM_SET, mission clear) addressed to sysids 2..255 or to
                    other components of sysid 1: they must be ignored (no ACK, no effect)

Frames are injected as datagrams (MemoryLink.inject), 30 % of them appended to the previous
datagram, so a corrupted frame can also spoil the valid ones after it in the same datagram.

What is excluded, and why (the absurd/nan categories only; :func:`legitimate_flight_change`):
commands whose meaning does not depend on their parameters, or that accept almost any value,
and that would rightly change the flight of sysid 1: NAV_LAND, NAV_RETURN_TO_LAUNCH,
DO_FLIGHTTERMINATION (param1 > 0.5 = terminate, so 1e30 terminates by the spec), MISSION_START,
DO_REPOSITION (any in-range lat/lon is a legitimate target, and random int32 lat/lon are in range
about a third of the time), DO_ORBIT (NaN parameters mean "the defaults about here"); and any generated frame that happens to decode to a legitimate request: a
DO_SET_MODE / SET_MODE naming a real PX4 mode, a force-disarm or kill, DO_PAUSE_CONTINUE 0/1, a
PARAM_SET the range check accepts. Such frames are drawn again (their count is asserted to be
small). DO_REPOSITION with an absurd altitude is tested on its own (it must be DENIED).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as C

from ftcstack.config import load_airframe
from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.mavlink.endpoint import DEFAULT_STREAMS_HZ, MODE_BY_MAIN_SUB
from ftcstack.mavlink.links import MemoryLink
from ftcstack.params import ParamStore
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import LandedState, NavState

NAN = float("nan")
N_FRAMES = 20_000
FLOOD_PER_TICK = 40
HOVER_TOL_M = 0.3
MIX = {"junk": 0.15, "bad_crc": 0.12, "truncated": 0.10, "wrong_length": 0.08, "bad_signature": 0.05,
       "absurd": 0.30, "nan": 0.10, "other_vehicle": 0.10}
OTHER_GCS = 201                     # source sysid of the other_vehicle requests

#: commands that legitimately change the flight of sysid 1 whatever their parameters
FLIGHT_COMMANDS = frozenset((C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                             C.MAV_CMD_DO_FLIGHTTERMINATION, C.MAV_CMD_MISSION_START,
                             C.MAV_CMD_DO_REPOSITION, C.MAV_CMD_DO_ORBIT))
#: commands the endpoint implements (the flood sends these with absurd params, and random ids)
HANDLED_COMMANDS = (C.MAV_CMD_COMPONENT_ARM_DISARM, C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_DO_SET_MODE,
                    C.MAV_CMD_DO_CHANGE_SPEED, C.MAV_CMD_DO_SET_HOME, C.MAV_CMD_GET_HOME_POSITION,
                    C.MAV_CMD_REQUEST_MESSAGE, C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                    C.MAV_CMD_SET_MESSAGE_INTERVAL, C.MAV_CMD_GET_MESSAGE_INTERVAL,
                    C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, C.MAV_CMD_INJECT_FAILURE,
                    C.MAV_CMD_DO_PAUSE_CONTINUE, C.MAV_CMD_DO_SET_MISSION_CURRENT,
                    C.MAV_CMD_REQUEST_PROTOCOL_VERSION)

F32_ABSURD = (NAN, math.inf, -math.inf, 3.4e38, -3.4e38, 1e30, -1e30, 1e-45, -1e-45, -0.0, 1e12, -7e9)
INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
              "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1),
              "uint64_t": (0, 2**64 - 1), "int64_t": (-2**63, 2**63 - 1)}
_PARAMS = ParamStore()


# --------------------------------------------------------------------------- frame generation


def _absurd_scalar(ftype: str, rng: np.random.Generator, nan_only: bool):
    if ftype in ("float", "double"):
        return NAN if nan_only else F32_ABSURD[rng.integers(len(F32_ABSURD))]
    lo, hi = INT_RANGES[ftype]
    pick = rng.integers(5)
    if pick == 0:
        return lo
    if pick == 1:
        return hi
    if pick == 2:
        return hi - 1 if hi > lo else hi
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 else np.int64))


def _absurd_message(cls, rng: np.random.Generator, nan_only: bool):
    """An instance of ``cls`` with every field absurd; targets are sysid 1 (or 0)."""
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char":
            n = int(rng.integers(1, length + 1))
            values.append(bytes(rng.integers(0, 256, n, dtype=np.uint8)))
        elif length:
            values.append([_absurd_scalar(ftype, rng, nan_only) for _ in range(length)])
        else:
            values.append(_absurd_scalar(ftype, rng, nan_only))
    msg = cls(*values)
    if hasattr(msg, "target_system"):
        msg.target_system = int(rng.choice([1, 1, 1, 0]))
    if hasattr(msg, "target_component"):
        msg.target_component = int(rng.choice([1, 1, 0]))
    if cls is D.MAVLink_command_long_message or cls is D.MAVLink_command_int_message:
        if rng.random() < 0.6:
            msg.command = int(rng.choice(HANDLED_COMMANDS))
        while msg.command in FLIGHT_COMMANDS:
            msg.command = int(rng.integers(0, 65536))
    if cls is D.MAVLink_param_set_message and rng.random() < 0.5:
        msg.param_id = rng.choice([p.name for p in _PARAMS.table]).encode()   # real name, absurd value
    return msg


def _mode_of(custom_mode: int):
    return MODE_BY_MAIN_SUB.get(((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF))


def _as_int(v: float) -> int | None:
    return int(v) if math.isfinite(v) else None


def legitimate_flight_change(msg) -> str:
    """'' unless ``msg`` (for sysid 1) is a legitimate request that would change the flight."""
    if getattr(msg, "target_system", 1) not in (0, 1) or getattr(msg, "target_component", 1) not in (0, 1):
        return ""
    t = msg.get_type()
    if t in ("COMMAND_LONG", "COMMAND_INT"):
        if msg.command in FLIGHT_COMMANDS:
            return "flight command"
        p1, p2, p3 = msg.param1, msg.param2, msg.param3
        if msg.command == C.MAV_CMD_DO_SET_MODE:
            base, main, sub = _as_int(p1), _as_int(p2), _as_int(p3)
            if base is not None and base & 1 and MODE_BY_MAIN_SUB.get((main, sub if sub is not None else 0)):
                return "real mode"
        if msg.command == C.MAV_CMD_COMPONENT_ARM_DISARM and p1 == 0.0 and p2 in (2989.0, 21196.0):
            return "kill / forced disarm"
        if msg.command == C.MAV_CMD_DO_PAUSE_CONTINUE and p1 in (0.0, 1.0):
            return "pause / continue"
        if msg.command == C.MAV_CMD_COMPONENT_ARM_DISARM and p1 == 1.0:
            return "arm"
    if t == "SET_MODE" and _mode_of(msg.custom_mode) is not None:
        return "real mode"
    if t == "PARAM_SET":
        name = (msg.param_id.decode("latin-1") if isinstance(msg.param_id, bytes) else msg.param_id)
        name = name.split("\x00", 1)[0]
        decl = _PARAMS.table[_PARAMS.index_of[name]] if name in _PARAMS.index_of else None
        if decl is not None:
            v = msg.param_value
            if decl.type == "INT32" and msg.param_type != C.MAV_PARAM_TYPE_REAL32:
                v = struct.unpack("<i", struct.pack("<f", v))[0]
            if decl.check(v) is None:
                return "valid parameter value"
    return ""


def _other_vehicle_requests(gcs: D.MAVLink) -> list[bytes]:
    """Valid, flight-changing requests for other vehicles / other components of sysid 1."""
    out = []
    targets = [(2, 1), (3, 0), (17, 1), (255, 1), (1, 2), (1, 154), (1, 191)]
    for ts, tc in targets:
        for cmd, p in ((C.MAV_CMD_NAV_LAND, [0] * 7), (C.MAV_CMD_NAV_RETURN_TO_LAUNCH, [0] * 7),
                       (C.MAV_CMD_COMPONENT_ARM_DISARM, [0, 21196, 0, 0, 0, 0, 0]),
                       (C.MAV_CMD_DO_FLIGHTTERMINATION, [1, 0, 0, 0, 0, 0, 0]),
                       (C.MAV_CMD_DO_SET_MODE, [1, 4, 6, 0, 0, 0, 0]),
                       (C.MAV_CMD_DO_REPOSITION, [-1, 1, 0, NAN, 47.3979, 8.5457, 520.0]),
                       (C.MAV_CMD_DO_CHANGE_SPEED, [1, 12.0, -1, 0, 0, 0, 0])):
            out.append(gcs.command_long_encode(ts, tc, cmd, 0, *p).pack(gcs))
        out.append(gcs.command_int_encode(ts, tc, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, C.MAV_CMD_DO_REPOSITION,
                                          0, 0, -1, 1, 0, NAN, 473979000, 85457000, 30.0).pack(gcs))
        if ts != 1:                      # SET_MODE has no target_component
            out.append(gcs.set_mode_encode(ts, 1, 0x06040000).pack(gcs))
        out.append(gcs.param_set_encode(ts, tc, b"MPC_XY_CRUISE", 1.0, C.MAV_PARAM_TYPE_REAL32).pack(gcs))
        out.append(gcs.mission_clear_all_encode(ts, tc, 0).pack(gcs))
        out.append(gcs.set_position_target_local_ned_encode(0, ts, tc, 1, 0b0000111111111000,
                                                            20, 0, -30, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs))
    return out


def make_flood(handled_types: list[str], n: int, seed: int = 7) -> tuple[list[bytes], dict]:
    """``n`` frames (bytes) in a seeded random order of the MIX categories; returns them and
    statistics (count per category and per absurd message type, redraws and their reasons)."""
    rng = np.random.default_rng(seed)
    classes = [cls for cls in D.mavlink_map.values() if cls.msgname in handled_types]
    assert len(classes) == len(handled_types)
    gcs = D.MAVLink(None, srcSystem=245, srcComponent=190)
    other = D.MAVLink(None, srcSystem=OTHER_GCS, srcComponent=190)
    other_templates = _other_vehicle_requests(other)
    stats: dict = {"category": {k: 0 for k in MIX}, "types": {t: 0 for t in handled_types},
                   "redrawn": {}, "frames": n}
    names, probs = list(MIX), np.array(list(MIX.values()))
    cats = rng.choice(names, size=n, p=probs / probs.sum())

    def valid_frame(nan_only: bool = False) -> bytes:
        while True:
            cls = classes[rng.integers(len(classes))]
            msg = _absurd_message(cls, rng, nan_only)
            why = legitimate_flight_change(msg)
            if why:
                stats["redrawn"][why] = stats["redrawn"].get(why, 0) + 1
                continue
            gcs.srcSystem = int(rng.integers(1, 255))        # any source, even our own id
            if gcs.srcSystem == OTHER_GCS:
                gcs.srcSystem = 255
            frame = bytes(msg.pack(gcs))
            gcs.seq = (gcs.seq + 1) % 256
            stats["types"][cls.msgname] += 1
            return frame

    frames = []
    for cat in cats:
        stats["category"][cat] += 1
        if cat == "junk":
            k = int(rng.integers(1, 281))
            b = bytearray(rng.integers(0, 256, k, dtype=np.uint8).tobytes())
            r = rng.random()
            if r < 0.25:
                b[0] = 0xFD
            elif r < 0.33:
                b[0] = 0xFE
            frames.append(bytes(b))
        elif cat in ("absurd", "nan"):
            frames.append(valid_frame(nan_only=(cat == "nan")))
        elif cat == "other_vehicle":
            frames.append(other_templates[rng.integers(len(other_templates))])
        else:
            f = bytearray(valid_frame())
            if cat == "bad_crc":
                i = int(rng.integers(10, len(f)))
                f[i] = (f[i] + int(rng.integers(1, 256))) % 256
            elif cat == "truncated":
                f = f[:int(rng.integers(1, len(f)))]
            elif cat == "wrong_length":
                f[1] = (f[1] + int(rng.integers(1, 256))) % 256
            elif cat == "bad_signature":
                f[2] |= 0x01
                f += rng.integers(0, 256, 13, dtype=np.uint8).tobytes()
            frames.append(bytes(f))
    return frames, stats


# --------------------------------------------------------------------------- in-process flood


class Vehicle:
    def __init__(self) -> None:
        self.sim = SitlVehicle(load_airframe("quad_x4"))
        self.link = MemoryLink()
        self.ep = self.sim.attach_mavlink([self.link], sysid=1)
        self.gcs = D.MAVLink(None, srcSystem=245, srcComponent=190)
        self.parser = D.MAVLink(None)
        self.parser.robust_parsing = True

    def tick(self) -> list:
        self.sim.tick()
        return [m for b in self.link.take() for m in (self.parser.parse_buffer(b) or [])]

    def run(self, seconds: float) -> list:
        out = []
        for _ in range(int(seconds * 1e6 / self.sim.tick_us)):
            out += self.tick()
        return out

    def command(self, cmd: int, *p: float):
        p = list(p) + [0.0] * (7 - len(p))
        self.link.inject(self.gcs.command_long_encode(1, 1, cmd, 0, *p).pack(self.gcs))
        self.gcs.seq = (self.gcs.seq + 1) % 256
        acks = [m for m in self.tick() if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert len(acks) == 1, f"no single ACK for {cmd} in its tick: {acks}"
        return acks[0].result

    @property
    def cmdr(self):
        return self.sim.autopilot.commander

    def hover(self, alt_m: float) -> None:
        for _ in range(3000):
            self.tick()
            if self.sim.autopilot.status.prearm_ok:
                break
        self.run(0.3)
        assert self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1) == C.MAV_RESULT_ACCEPTED
        assert self.command(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 6, self.ep.home_alt_amsl() + alt_m) \
            == C.MAV_RESULT_ACCEPTED
        for _ in range(6000):
            self.tick()
            if self.cmdr.landed_state == LandedState.IN_AIR and self.cmdr.nav_state == NavState.AUTO_LOITER:
                break
        assert self.cmdr.nav_state == NavState.AUTO_LOITER
        self.run(3.0)


@pytest.fixture(scope="module")
def flooded() -> dict:
    return run_flood()


def run_flood() -> dict:
    """A vehicle hovering at 5 m that receives the 20,000-frame flood; what happened."""
    v = Vehicle()
    v.hover(5.0)
    handled = v.ep.handled_messages()
    frames, stats = make_flood(handled, N_FRAMES)
    # hold position: the mean true position over the last second before the flood
    hold = []
    for _ in range(int(1e6 / v.sim.tick_us)):
        v.tick()
        hold.append(v.sim.plant.truth().pos_ned_m)
    hold_pos = np.mean(hold, axis=0)
    t0_us, ticks0 = v.sim.now_us, v.sim.ticks
    bad0, err0 = v.link.bad_frames, v.ep.handler_errors
    received, max_dev, wall_ns, raised = [], 0.0, [], None
    rng = np.random.default_rng(5)
    try:
        for k in range(0, len(frames), FLOOD_PER_TICK):
            chunks: list[bytes] = []          # a third of the frames share a datagram
            for f in frames[k:k + FLOOD_PER_TICK]:
                if chunks and rng.random() < 0.3:
                    chunks[-1] += f
                else:
                    chunks.append(f)
            for c in chunks:
                v.link.inject(c)
            w0 = time.perf_counter_ns()
            received += v.tick()
            wall_ns.append(time.perf_counter_ns() - w0)
            max_dev = max(max_dev, float(np.linalg.norm(v.sim.plant.truth().pos_ned_m - hold_pos)))
    except Exception as err:  # noqa: BLE001 - recorded and asserted on
        raised = err
    # the tail of the flood (a frame cut short waits for bytes): drain one second
    v.run(1.0)
    max_dev = max(max_dev, float(np.linalg.norm(v.sim.plant.truth().pos_ned_m - hold_pos)))
    return dict(v=v, stats=stats, raised=raised, received=received, max_dev=max_dev, wall_ns=wall_ns,
                t0_us=t0_us, ticks0=ticks0, flood_ticks=len(wall_ns), bad=v.link.bad_frames - bad0,
                handler_errors=v.ep.handler_errors - err0)


def test_flood_covers_every_category_and_handled_type(flooded) -> None:
    s = flooded["stats"]
    assert s["frames"] == N_FRAMES
    assert all(s["category"][c] > 0.5 * MIX[c] * N_FRAMES for c in MIX), s["category"]
    assert all(n >= 40 for n in s["types"].values()), s["types"]
    for t in ("COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "SET_MODE", "MISSION_ITEM_INT",
              "SET_POSITION_TARGET_LOCAL_NED", "FILE_TRANSFER_PROTOCOL", "TIMESYNC", "MANUAL_CONTROL"):
        assert t in s["types"], t
    # redraws (frames that decoded to a legitimate flight change) are rare
    valid = s["category"]["absurd"] + s["category"]["nan"]
    assert sum(s["redrawn"].values()) < 0.02 * valid, s["redrawn"]


def test_flood_raises_nothing_and_the_loop_keeps_its_rate(flooded) -> None:
    assert flooded["raised"] is None, repr(flooded["raised"])
    v = flooded["v"]
    ticks = flooded["flood_ticks"]
    assert ticks == math.ceil(N_FRAMES / FLOOD_PER_TICK)
    assert v.sim.ticks - flooded["ticks0"] == ticks + int(1e6 / v.sim.tick_us)
    assert v.sim.now_us - flooded["t0_us"] == (v.sim.ticks - flooded["ticks0"]) * v.sim.tick_us
    # garbage was seen as garbage
    assert flooded["bad"] > 0.3 * N_FRAMES * (MIX["junk"] + MIX["bad_crc"])
    # the streams kept their rates on the vehicle clock during the flood
    att = [m.time_boot_ms * 1e-3 for m in flooded["received"] if m.get_type() == "ATTITUDE"]
    hz = (len(att) - 1) / (att[-1] - att[0])
    assert hz == pytest.approx(DEFAULT_STREAMS_HZ[C.MAVLINK_MSG_ID_ATTITUDE], rel=0.10)
    hb = [m for m in flooded["received"] if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert len(hb) >= int(ticks * v.sim.tick_us / 1e6)
    # the wall time of a flooded tick (plant + stack + endpoint with FLOOD_PER_TICK frames) is a
    # figure, printed, not asserted: the machines are shared (the bench's MAVLink section
    # measures the endpoint's cost)
    print(f"flooded tick: median {np.median(flooded['wall_ns']) / 1e3:.0f} us wall "
          f"(period {v.sim.tick_us} us)")


def test_flood_leaves_the_hover_alone(flooded) -> None:
    v = flooded["v"]
    assert flooded["max_dev"] < HOVER_TOL_M, flooded["max_dev"]
    c = v.cmdr
    assert c.armed and c.nav_state == NavState.AUTO_LOITER and c.landed_state == LandedState.IN_AIR
    assert v.sim.params["MPC_XY_CRUISE"] == ParamStore()["MPC_XY_CRUISE"]   # other vehicles' PARAM_SET
    # nothing addressed to the other GCS was answered (their requests were not for us)
    assert not [m for m in flooded["received"] if getattr(m, "target_system", None) == OTHER_GCS]


def test_valid_commands_work_after_the_flood(flooded) -> None:
    v = flooded["v"]
    # parameters and messages on request
    v.link.inject(v.gcs.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1).pack(v.gcs))
    got = [m for m in v.tick() if m.get_type() == "PARAM_VALUE"]
    assert got and got[-1].param_value == pytest.approx(v.sim.params["MIS_TAKEOFF_ALT"])
    assert v.command(C.MAV_CMD_REQUEST_MESSAGE, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == C.MAV_RESULT_ACCEPTED
    # land: lands and disarms
    assert v.command(C.MAV_CMD_NAV_LAND, *[NAN] * 7) == C.MAV_RESULT_ACCEPTED
    for _ in range(int(40e6 / v.sim.tick_us)):
        v.tick()
        if not v.cmdr.armed:
            break
    assert not v.cmdr.armed and v.cmdr.landed_state == LandedState.ON_GROUND
    assert v.sim.plant.truth().pos_ned_m[2] > -0.05


def test_reposition_with_an_absurd_altitude_is_refused() -> None:
    v = Vehicle()
    v.hover(3.0)
    assert v.command(C.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, 1e30) == C.MAV_RESULT_DENIED
    assert v.command(C.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, NAN, NAN, -1e30) == C.MAV_RESULT_DENIED


# --------------------------------------------------------------------------- real UDP, launched process


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _recv_msgs(sock: socket.socket, parser: D.MAVLink, seconds: float):
    """(messages, vehicle address) received within ``seconds`` of wall time."""
    end = time.monotonic() + seconds
    out, addr = [], None
    while time.monotonic() < end:
        sock.settimeout(max(0.01, end - time.monotonic()))
        try:
            data, addr = sock.recvfrom(65535)
        except socket.timeout:
            break
        out += parser.parse_buffer(data) or []
    return out, addr


def test_launched_vehicle_survives_a_udp_garbage_flood(tmp_path: Path) -> None:
    port = _free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    parser = D.MAVLink(None)
    parser.robust_parsing = True
    gcs = D.MAVLink(None, srcSystem=245, srcComponent=190)
    cmd = [sys.executable, "-m", "ftcstack.apps.cli", "launch", "--airframe", "quad_x4", "--instance", "0",
           "--mavlink", f"udpout:127.0.0.1:{port}", "--params", str(tmp_path / "params.yaml"),
           "--log", str(tmp_path / "launch.npz"), "--speedup", "4", "--tlog-dir", str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        msgs, addr = [], None
        deadline = time.monotonic() + 60
        while addr is None or not any(m.get_type() == "HEARTBEAT" for m in msgs):
            assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read() if proc.poll() else ""
            got, a = _recv_msgs(sock, parser, 0.5)
            msgs += got
            addr = a or addr
        # the flood: every kind of garbage, as datagrams, as fast as the socket takes them
        frames, _ = make_flood(["COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "PARAM_REQUEST_READ",
                                "SET_MODE", "TIMESYNC", "FILE_TRANSFER_PROTOCOL", "MISSION_COUNT",
                                "MISSION_ITEM_INT", "SET_POSITION_TARGET_LOCAL_NED", "MANUAL_CONTROL"],
                               5000, seed=11)
        rng = np.random.default_rng(3)
        for k, f in enumerate(frames):
            blob = f if k % 3 else f + rng.integers(0, 256, int(rng.integers(1, 600)), dtype=np.uint8).tobytes()
            try:
                sock.sendto(blob, addr)
            except OSError:
                pass
            if k % 200 == 0:
                _recv_msgs(sock, parser, 0.001)            # keep our receive buffer drained
        assert proc.poll() is None, proc.stderr.read()
        # it still answers: heartbeats keep coming, and a command gets its ACK
        parser = D.MAVLink(None)
        parser.robust_parsing = True
        _recv_msgs(sock, parser, 0.3)
        acked = False
        for _ in range(10):
            sock.sendto(gcs.command_long_encode(1, 1, C.MAV_CMD_REQUEST_MESSAGE, 0,
                                                C.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
                        .pack(gcs), addr)
            got, _ = _recv_msgs(sock, parser, 0.5)
            acks = [m for m in got if m.get_type() == "COMMAND_ACK" and m.command == C.MAV_CMD_REQUEST_MESSAGE]
            if acks:
                assert acks[0].result == C.MAV_RESULT_ACCEPTED
                assert any(m.get_type() == "AUTOPILOT_VERSION" for m in got)
                acked = True
                break
        assert acked, "no COMMAND_ACK after the flood"
        got, _ = _recv_msgs(sock, parser, 1.5)
        hb = [m for m in got if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
        assert len(hb) >= 3            # 1 Hz on the vehicle clock at x4: ~6 in 1.5 s of wall time
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err[-2000:]
        assert "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        sock.close()
