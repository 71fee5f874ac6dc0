"""MAVLink endpoint, in process: a SitlVehicle with a MemoryLink, driven tick by tick (lockstep,
no sockets) by a pymavlink "ground station" 245/190 using the project dialect (common + ESC_*).

Every latency and rate here is on the vehicle's clock: an ACK "in the same tick" is in the bytes
the vehicle sent during the tick in which the command was injected; rates come from the
messages' own time_boot_ms / time_usec.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as C

from ftcstack.config import load_airframe
from ftcstack.mavlink import dialect as dialect_pkg
from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.mavlink.endpoint import DEFAULT_STREAMS_HZ, MavlinkEndpoint
from ftcstack.mavlink.links import MemoryLink
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.params import PARAMS, ParamRouter, ParamStore
from ftcstack.topics import LandedState, NavState, px4_custom_mode

from support.gcs import GCS_COMP, GCS_SYS, NAN, Gcs

FORCE, KILL = 2989, 21196


def _rate_hz(stamps_s: list[float]) -> float:
    assert len(stamps_s) >= 3, stamps_s
    return (len(stamps_s) - 1) / (stamps_s[-1] - stamps_s[0])


def _stamps(msgs, mtype: str) -> list[float]:
    out = []
    for m in msgs:
        if m.get_type() != mtype:
            continue
        out.append(m.time_boot_ms * 1e-3 if hasattr(m, "time_boot_ms") else m.time_usec * 1e-6)
    return out


# --------------------------------------------------------------------------- dialect


def test_dialect_module_regenerates_identically(tmp_path: Path) -> None:
    fresh = dialect_pkg.generate(tmp_path / "ftcstack_v20.py")
    assert fresh.read_bytes() == dialect_pkg.MODULE.read_bytes(), \
        "ftcstack_v20.py is stale: run python -m ftcstack.mavlink.dialect"


def test_dialect_is_common_plus_upstream_esc_messages() -> None:
    extra = set(D.mavlink_map) - set(C.mavlink_map)
    assert extra == {290, 291, 372}       # ESC_INFO, ESC_STATUS, BATTERY_INFO
    # every common message keeps its CRC_EXTRA (the dialect is a strict superset)
    assert all(D.mavlink_map[k].crc_extra == v.crc_extra for k, v in C.mavlink_map.items())
    # CRC_EXTRA of upstream common.xml (mavlink/c_library_v2 MAVLINK_MSG_ID_ESC_*_CRC)
    assert (D.MAVLink_esc_info_message.crc_extra, D.MAVLink_esc_status_message.crc_extra) == (251, 10)
    assert D.MAVLink_esc_status_message.fieldnames == ["index", "time_usec", "rpm", "voltage", "current"]
    # a common-dialect MAVLink object encodes a dialect message that the dialect parses back
    mav = C.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = D.MAVLink_esc_status_message(4, 123, [1, -2, 3, 4], [1.0] * 4, [0.5] * 4).pack(mav)
    back = D.MAVLink(None).parse_char(buf)
    assert back.get_type() == "ESC_STATUS" and back.index == 4 and list(back.rpm) == [1, -2, 3, 4]


# --------------------------------------------------------------------------- HEARTBEAT


@pytest.mark.parametrize("airframe", ["quad_x4", "hexa_x6", "octo_x8_coax"])
def test_heartbeat_identity(airframe: str) -> None:
    g = Gcs(airframe)
    msgs = g.run_s(3.2)
    hbs = [(m, m.get_srcSystem(), m.get_srcComponent()) for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hbs) in (3, 4)
    hb, sysid, compid = hbs[-1]
    assert (sysid, compid) == (1, 1)
    assert hb.type == load_airframe(airframe).mav_type
    assert hb.autopilot == C.MAV_AUTOPILOT_PX4
    assert hb.base_mode & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == C.MAV_STATE_STANDBY
    assert hb.custom_mode == px4_custom_mode(NavState.AUTO_LOITER) == 0x03040000


def test_heartbeat_is_1hz_on_the_vehicle_clock_and_shows_arming() -> None:
    g = Gcs()
    g.wait_ready()
    times = []
    for _ in range(int(6.0e6 / g.sim.tick_us)):
        if any(m.get_type() == "HEARTBEAT" for m in g.tick()):
            times.append(g.sim.now_us * 1e-6)
    assert np.allclose(np.diff(times), 1.0, atol=0.1 * 1.0)
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1) == C.MAV_RESULT_ACCEPTED
    hb = g.heartbeat()
    assert hb.base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.system_status == C.MAV_STATE_ACTIVE
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 0) == C.MAV_RESULT_ACCEPTED
    hb = g.heartbeat()
    assert not hb.base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == C.MAV_STATE_STANDBY


def test_do_set_mode_gives_px4_custom_mode_for_each_mode() -> None:
    """DO_SET_MODE as MAVSDK sends it (p1 = CUSTOM|SAFETY|AUTO flags, p2 main, p3 sub), in the air;
    the HEARTBEAT of the same tick carries (main << 16) | (sub << 24)."""
    from ftcstack.commander import MissionItem
    g = Gcs()
    g.hover(5.0)
    g.cmdr.set_mission([MissionItem((30.0, 0.0, -5.0), speed_m_s=1.0)])
    base = C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | C.MAV_MODE_FLAG_SAFETY_ARMED | C.MAV_MODE_FLAG_AUTO_ENABLED
    seen = {}
    for state in (NavState.POSCTL, NavState.ALTCTL, NavState.STABILIZED, NavState.AUTO_LOITER,
                  NavState.OFFBOARD, NavState.AUTO_LOITER, NavState.AUTO_MISSION, NavState.AUTO_RTL,
                  NavState.AUTO_LAND):
        if state == NavState.OFFBOARD:       # PX4: setpoints must stream before OFFBOARD
            z = float(g.sim.autopilot.estimate.pos_ned_m[2])
            for _ in range(10):
                g.send(g.mav.set_position_target_local_ned_encode(
                    0, 1, 1, C.MAV_FRAME_LOCAL_NED, 0b0000111111111000, 0, 0, z, 0, 0, 0, 0, 0, 0, 0, 0))
                g.tick()
        ack, _ = g.command(C.MAV_CMD_DO_SET_MODE, base, state.main_mode, state.sub_mode)
        assert ack.result == C.MAV_RESULT_ACCEPTED, state
        hb = g.heartbeat()
        seen[state] = hb.custom_mode
        assert hb.custom_mode == (state.main_mode << 16) | (state.sub_mode << 24), state
        assert hb.base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED
        assert bool(hb.base_mode & C.MAV_MODE_FLAG_AUTO_ENABLED) == (state.main_mode == 4)
        g.run_s(0.2)
    assert seen[NavState.AUTO_RTL] == 0x05040000 and seen[NavState.OFFBOARD] == 0x00060000
    # AUTO main mode alone means Hold; a retry of the current mode is accepted and changes nothing
    assert g.result(C.MAV_CMD_DO_SET_MODE, base, 4, 0) == C.MAV_RESULT_ACCEPTED
    assert g.heartbeat().custom_mode == 0x03040000
    assert g.result(C.MAV_CMD_DO_SET_MODE, base, 4, 3) == C.MAV_RESULT_ACCEPTED
    assert g.heartbeat().custom_mode == 0x03040000
    # refused: an unknown mode, and base_mode without CUSTOM_MODE_ENABLED; mode unchanged
    for p in ((base, 9, 0), (C.MAV_MODE_FLAG_SAFETY_ARMED, 4, 6)):
        ack, replies = g.command(C.MAV_CMD_DO_SET_MODE, *p)
        assert ack.result == C.MAV_RESULT_DENIED and g.statustexts(replies)
        assert g.heartbeat().custom_mode == 0x03040000
    # modes the commander does not fly are refused consistently (DENIED + reason, mode kept)
    for state in (NavState.MANUAL, NavState.ACRO, NavState.AUTO_READY):
        ack, replies = g.command(C.MAV_CMD_DO_SET_MODE, base, state.main_mode, state.sub_mode)
        if ack.result != C.MAV_RESULT_ACCEPTED:
            assert ack.result == C.MAV_RESULT_DENIED and g.statustexts(replies)
            assert g.heartbeat().custom_mode == 0x03040000
        else:
            assert g.heartbeat().custom_mode == px4_custom_mode(state)
            g.result(C.MAV_CMD_DO_SET_MODE, base, 4, 3)


# --------------------------------------------------------------------------- streams


def test_default_streams_run_at_their_rates() -> None:
    g = Gcs()
    msgs = g.run_s(6.0)
    checks = {"ATTITUDE": C.MAVLINK_MSG_ID_ATTITUDE, "GLOBAL_POSITION_INT": C.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
              "HIGHRES_IMU": C.MAVLINK_MSG_ID_HIGHRES_IMU, "ESC_STATUS": D.MAVLINK_MSG_ID_ESC_STATUS,
              "ESC_INFO": D.MAVLINK_MSG_ID_ESC_INFO, "LOCAL_POSITION_NED": C.MAVLINK_MSG_ID_LOCAL_POSITION_NED}
    for name, mid in checks.items():
        stamps = [s for s in _stamps(msgs, name) if s >= 2.0]     # after the EKF origin is set
        assert _rate_hz(stamps) == pytest.approx(DEFAULT_STREAMS_HZ[mid], rel=0.10), name
    assert DEFAULT_STREAMS_HZ[D.MAVLINK_MSG_ID_ESC_STATUS] == 2.0
    assert DEFAULT_STREAMS_HZ[D.MAVLINK_MSG_ID_ESC_INFO] == 1.0
    present = {m.get_type() for m in msgs}
    for name in ("SYS_STATUS", "ATTITUDE_QUATERNION", "GPS_RAW_INT", "HOME_POSITION", "EXTENDED_SYS_STATE",
                 "VFR_HUD", "ALTITUDE", "BATTERY_STATUS", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS",
                 "ODOMETRY", "SYSTEM_TIME", "ESC_STATUS", "ESC_INFO"):
        assert name in present, name


@pytest.mark.parametrize("name,mid,hz", [
    ("ATTITUDE", C.MAVLINK_MSG_ID_ATTITUDE, 50.0),
    ("ATTITUDE", C.MAVLINK_MSG_ID_ATTITUDE, 5.0),
    ("ATTITUDE", C.MAVLINK_MSG_ID_ATTITUDE, 30.0),          # 33.3 ms: not a whole number of ticks
    ("GLOBAL_POSITION_INT", C.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 2.0),
    ("HIGHRES_IMU", C.MAVLINK_MSG_ID_HIGHRES_IMU, 100.0),
    ("ESC_STATUS", D.MAVLINK_MSG_ID_ESC_STATUS, 10.0),
])
def test_set_message_interval_sets_the_rate(name: str, mid: int, hz: float) -> None:
    g = Gcs(links=2)
    g.run_s(2.0)
    assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz) == C.MAV_RESULT_ACCEPTED
    ack, replies = g.command(C.MAV_CMD_GET_MESSAGE_INTERVAL, mid)
    iv = [m for m in replies if m.get_type() == "MESSAGE_INTERVAL"]
    assert ack.result == C.MAV_RESULT_ACCEPTED and iv[0].message_id == mid
    assert iv[0].interval_us == pytest.approx(1e6 / hz, abs=1)
    msgs = g.run_s(4.0)
    assert _rate_hz(_stamps(msgs, name)) == pytest.approx(hz, rel=0.10)
    # the other link keeps the default rate (SET_MESSAGE_INTERVAL applies to its own link)
    other = g.run_s(4.0, link=1)
    assert _rate_hz(_stamps(other, name)) == pytest.approx(DEFAULT_STREAMS_HZ[mid], rel=0.10)


def test_message_interval_stop_and_default() -> None:
    g = Gcs()
    g.run_s(2.0)
    mid = C.MAVLINK_MSG_ID_ATTITUDE
    assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1) == C.MAV_RESULT_ACCEPTED
    assert not _stamps(g.run_s(2.0), "ATTITUDE")
    ack, replies = g.command(C.MAV_CMD_GET_MESSAGE_INTERVAL, mid)
    assert [m.interval_us for m in replies if m.get_type() == "MESSAGE_INTERVAL"] == [-1]
    assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 0) == C.MAV_RESULT_ACCEPTED
    assert _rate_hz(_stamps(g.run_s(3.0), "ATTITUDE")) == pytest.approx(DEFAULT_STREAMS_HZ[mid], rel=0.10)
    # a stream that is off by default can be turned on, and unknown ids are UNSUPPORTED
    assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 1e6) \
        == C.MAV_RESULT_ACCEPTED
    assert len([m for m in g.run_s(3.05) if m.get_type() == "AUTOPILOT_VERSION"]) == 3
    assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 1e5) == C.MAV_RESULT_UNSUPPORTED
    assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, NAN, 1e5) == C.MAV_RESULT_DENIED
    # the HEARTBEAT cannot be stopped or slowed below 1 Hz (a garbage flood once silenced it);
    # faster is fine
    hb = C.MAVLINK_MSG_ID_HEARTBEAT
    for interval in (-1, 1.5e6, 3e38):
        assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, hb, interval) == C.MAV_RESULT_DENIED
    def heartbeats(seconds: float) -> int:       # over the vehicle's clock (no stamp in it)
        return sum(m.get_type() == "HEARTBEAT" for m in g.run_s(seconds))
    assert heartbeats(4.0) in (4, 5)
    assert g.result(C.MAV_CMD_SET_MESSAGE_INTERVAL, hb, 5e5) == C.MAV_RESULT_ACCEPTED
    assert heartbeats(4.0) in (8, 9)


# --------------------------------------------------------------------------- ESC telemetry


def test_esc_status_and_info_follow_the_esc_telemetry() -> None:
    g = Gcs()
    g.hover(5.0)
    res, st = g.request(D.MAVLINK_MSG_ID_ESC_STATUS)
    esc = g.sim.autopilot.frame.esc
    assert res == C.MAV_RESULT_ACCEPTED and st.index == 0 and st.time_usec == esc.timestamp_us
    rpm = np.asarray(esc.rotor_speed_rad_s) * 60.0 / (2 * math.pi)
    assert np.allclose(st.rpm, rpm, atol=0.51)
    assert min(st.rpm) > 1000                                 # hovering rotors
    assert np.allclose(st.current, esc.current_a, rtol=1e-6, atol=1e-6)
    bus_v = g.sim.autopilot.last_battery.voltage_v
    assert np.allclose(st.voltage, bus_v, rtol=1e-6)
    res, info = g.request(D.MAVLINK_MSG_ID_ESC_INFO)
    assert info.count == 4 and info.info == 0b1111 and info.index == 0
    assert info.connection_type == D.ESC_CONNECTION_TYPE_DSHOT
    assert list(info.temperature) == [32767] * 4 and list(info.failure_flags) == [0] * 4
    g.run_s(0.6)
    later = g.request(D.MAVLINK_MSG_ID_ESC_INFO)[1]         # one report per tick received
    assert later.counter - info.counter == (later.time_usec - info.time_usec) // g.sim.tick_us > 100


def test_esc_messages_for_eight_motors_come_in_two_batches() -> None:
    g = Gcs("octo_x8_coax")
    msgs = g.run_s(4.0)
    st = [m for m in msgs if m.get_type() == "ESC_STATUS"]
    assert sorted({m.index for m in st}) == [0, 4]
    # both batches every time the stream is due: same timestamp, consecutive sequence numbers
    for a, b in zip(st[::2], st[1::2]):
        assert (a.index, b.index) == (0, 4) and a.time_usec == b.time_usec
        assert (a.get_seq() + 1) % 256 == b.get_seq()
    assert _rate_hz([m.time_usec * 1e-6 for m in st if m.index == 4]) == pytest.approx(2.0, rel=0.1)
    info = [m for m in msgs if m.get_type() == "ESC_INFO"]
    assert {m.index for m in info} == {0, 4} and all(m.count == 8 and m.info == 0xFF for m in info)


def test_no_esc_messages_without_esc_telemetry() -> None:
    af = load_airframe("quad_x4")
    af = dataclasses.replace(af, sensors=dataclasses.replace(af.sensors, esc_telemetry=False))
    g = Gcs(af)
    msgs = g.run_s(3.0)
    assert not {"ESC_STATUS", "ESC_INFO"} & {m.get_type() for m in msgs}
    assert "ATTITUDE" in {m.get_type() for m in msgs}
    assert g.request(D.MAVLINK_MSG_ID_ESC_STATUS) == (C.MAV_RESULT_TEMPORARILY_REJECTED, None)


# --------------------------------------------------------------------------- AUTOPILOT_VERSION


@pytest.mark.parametrize("how", ["request_message", "request_autopilot_capabilities"])
def test_autopilot_version_on_request(how: str) -> None:
    g = Gcs()
    g.tick(5)
    if how == "request_message":
        ack, replies = g.command(C.MAV_CMD_REQUEST_MESSAGE, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    else:
        ack, replies = g.command(C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == C.MAV_RESULT_ACCEPTED
    av = [m for m in replies if m.get_type() == "AUTOPILOT_VERSION"]
    assert len(av) == 1
    caps = av[0].capabilities
    for bit in (C.MAV_PROTOCOL_CAPABILITY_MISSION_INT, C.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                C.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, C.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                C.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                C.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET):
        assert caps & bit, bit
    assert av[0].flight_sw_version != 0 and av[0].uid != 0
    assert (av[0].get_srcSystem(), av[0].get_srcComponent()) == (1, 1)


def test_request_message_for_streams_and_unknown_ids() -> None:
    g = Gcs()
    g.run_s(2.0)
    for mid in (C.MAVLINK_MSG_ID_HOME_POSITION, C.MAVLINK_MSG_ID_SYS_STATUS, C.MAVLINK_MSG_ID_ATTITUDE,
                D.MAVLINK_MSG_ID_ESC_INFO):
        res, msg = g.request(mid)
        assert res == C.MAV_RESULT_ACCEPTED and msg is not None, mid
    assert g.request(9999) == (C.MAV_RESULT_UNSUPPORTED, None)
    assert g.request(NAN)[0] == C.MAV_RESULT_UNSUPPORTED


# --------------------------------------------------------------------------- commands


def test_commands_on_the_ground() -> None:
    g = Gcs()
    g.tick(10)
    # not ready yet: temporarily rejected, with the reason
    ack, replies = g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == C.MAV_RESULT_TEMPORARILY_REJECTED and g.statustexts(replies)
    g.wait_ready()
    # an ACK goes from 1/1 to the sender
    ack, _ = g.command(C.MAV_CMD_DO_CHANGE_SPEED, 1, 4.0, -1)
    assert (ack.get_srcSystem(), ack.get_srcComponent(), ack.target_system, ack.target_component) \
        == (1, 1, GCS_SYS, GCS_COMP)
    assert ack.result == C.MAV_RESULT_ACCEPTED and g.cmdr.cruise_speed() == 4.0
    assert g.result(C.MAV_CMD_DO_CHANGE_SPEED, 1, 100.0) == C.MAV_RESULT_DENIED
    assert g.result(C.MAV_CMD_DO_CHANGE_SPEED, 1, NAN) == C.MAV_RESULT_DENIED
    assert g.result(C.MAV_CMD_DO_CHANGE_SPEED, 1, -1) == C.MAV_RESULT_ACCEPTED     # -1: no change
    assert g.cmdr.cruise_speed() == 4.0
    assert g.result(C.MAV_CMD_DO_CHANGE_SPEED, 1, -2) == C.MAV_RESULT_ACCEPTED     # -2: default
    assert g.cmdr.cruise_speed() == g.sim.params["MPC_XY_CRUISE"]
    # flight commands that need a flying vehicle
    assert g.result(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7) == C.MAV_RESULT_DENIED          # not armed
    assert g.result(C.MAV_CMD_NAV_LAND, *[NAN] * 7) == C.MAV_RESULT_DENIED             # not armed
    assert g.result(C.MAV_CMD_NAV_RETURN_TO_LAUNCH) == C.MAV_RESULT_DENIED
    assert g.result(C.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 47.3978, 8.5456, NAN) == C.MAV_RESULT_DENIED
    assert g.result(C.MAV_CMD_MISSION_START, 0, 0) == C.MAV_RESULT_DENIED             # no mission
    # home
    res, home = g.request(C.MAVLINK_MSG_ID_HOME_POSITION)
    ack, replies = g.command(C.MAV_CMD_GET_HOME_POSITION)
    got = [m for m in replies if m.get_type() == "HOME_POSITION"]
    assert ack.result == C.MAV_RESULT_ACCEPTED and got and got[0].latitude == home.latitude
    lat, lon = home.latitude * 1e-7 + 1e-4, home.longitude * 1e-7 - 1e-4
    alt = home.altitude * 1e-3 + 2.0
    # COMMAND_INT keeps 1e-7 deg; COMMAND_LONG's float32 params only ~4e-6 deg at 47 deg
    assert g.result(C.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, lat, lon, alt, use_int=True,
                    frame=C.MAV_FRAME_GLOBAL_INT) == C.MAV_RESULT_ACCEPTED
    new = g.request(C.MAVLINK_MSG_ID_HOME_POSITION)[1]
    assert (new.latitude, new.longitude) == pytest.approx((round(lat * 1e7), round(lon * 1e7)), abs=2)
    assert new.altitude * 1e-3 == pytest.approx(alt, abs=0.01)
    assert g.result(C.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, lat, lon, alt) == C.MAV_RESULT_ACCEPTED
    new = g.request(C.MAVLINK_MSG_ID_HOME_POSITION)[1]
    assert (new.latitude, new.longitude) == pytest.approx((round(lat * 1e7), round(lon * 1e7)), abs=40)
    assert g.result(C.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, 91.0, 0.0, 0.0) == C.MAV_RESULT_DENIED
    assert g.result(C.MAV_CMD_DO_SET_HOME, 1) == C.MAV_RESULT_ACCEPTED                # current position
    cur = g.request(C.MAVLINK_MSG_ID_HOME_POSITION)[1]
    assert abs(cur.latitude - home.latitude) < 30 and abs(cur.longitude - home.longitude) < 30
    # failure injection is refused unless SYS_FAILURE_EN = 1
    ack, replies = g.command(C.MAV_CMD_INJECT_FAILURE, 101, 1, 1)
    assert ack.result == C.MAV_RESULT_DENIED and any("SYS_FAILURE_EN" in t for t in g.statustexts(replies))
    g.send(g.mav.param_set_encode(1, 1, b"SYS_FAILURE_EN", struct.unpack("<f", struct.pack("<i", 1))[0],
                                  C.MAV_PARAM_TYPE_INT32))
    g.tick()
    assert g.result(C.MAV_CMD_INJECT_FAILURE, 101, 1, 1) == C.MAV_RESULT_ACCEPTED
    assert g.result(C.MAV_CMD_INJECT_FAILURE, 101, 0, 1) == C.MAV_RESULT_ACCEPTED     # cleared
    # arming: accepted, and a retry is harmless (one "Armed" event)
    ack, replies = g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN)
    assert ack.result == C.MAV_RESULT_ACCEPTED and g.cmdr.armed
    ack2, replies2 = g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN)
    assert ack2.result == C.MAV_RESULT_ACCEPTED and g.cmdr.armed
    assert g.statustexts(replies + replies2).count("Armed") == 1
    assert g.result(C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == C.MAV_RESULT_DENIED     # armed
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 0) == C.MAV_RESULT_ACCEPTED
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 0) == C.MAV_RESULT_ACCEPTED        # retry
    assert not g.cmdr.armed
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 7) == C.MAV_RESULT_DENIED
    # reboot: accepted on the ground, a fresh autopilot announces itself
    assert g.result(C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0) == C.MAV_RESULT_ACCEPTED   # no-op
    assert g.result(C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 2) == C.MAV_RESULT_UNSUPPORTED
    old = g.sim.autopilot
    ack, replies = g.command(C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
    assert ack.result == C.MAV_RESULT_ACCEPTED
    assert g.sim.autopilot is not old and "Rebooted" in g.statustexts(replies)
    # unknown commands
    for cmd in (31999, 0, 65535):
        assert g.result(cmd, 1, 2, 3) == C.MAV_RESULT_UNSUPPORTED, cmd


def test_arming_in_mission_mode_needs_force() -> None:
    from ftcstack.commander import MissionItem
    g = Gcs()
    g.wait_ready()
    g.cmdr.set_mission([MissionItem((10.0, 0.0, -5.0))])
    base = C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert g.result(C.MAV_CMD_DO_SET_MODE, base, 4, 4) == C.MAV_RESULT_ACCEPTED
    ack, replies = g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
    assert ack.result == C.MAV_RESULT_DENIED and g.statustexts(replies)
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE) == C.MAV_RESULT_ACCEPTED
    assert g.cmdr.armed
    # MISSION_START from the ground takes off; a retry is idempotent
    assert g.result(C.MAV_CMD_MISSION_START, 0, 0) == C.MAV_RESULT_ACCEPTED
    assert g.cmdr.landed_state == LandedState.TAKEOFF and g.cmdr.nav_state == NavState.AUTO_MISSION
    g.run_s(2.0)
    seg = g.cmdr._segment
    assert g.result(C.MAV_CMD_MISSION_START, NAN, NAN) == C.MAV_RESULT_ACCEPTED
    assert g.cmdr._segment is seg and g.cmdr.nav_state == NavState.AUTO_MISSION


def test_flight_commands_and_retries() -> None:
    g = Gcs()
    g.wait_ready()
    g.sim.params.set("MIS_TAKEOFF_ALT", 4.0)
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1) == C.MAV_RESULT_ACCEPTED
    # takeoff with all params NaN (MAVSDK): MIS_TAKEOFF_ALT above home
    ack, replies = g.command(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7)
    assert ack.result == C.MAV_RESULT_ACCEPTED
    g.run_s(1.5)
    seg = g.cmdr._segment
    ack2, replies2 = g.command(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7)           # retry while climbing
    assert ack2.result == C.MAV_RESULT_ACCEPTED and g.cmdr._segment is seg
    assert [t for t in g.statustexts(replies + replies2) if t.startswith("Takeoff")] == ["Takeoff to 4.0 m"]
    g.wait(lambda: g.cmdr.landed_state == LandedState.IN_AIR and g.cmdr.nav_state == NavState.AUTO_LOITER, 20)
    g.run_s(2.0)
    assert -g.sim.plant.truth().pos_ned_m[2] == pytest.approx(4.0, abs=0.3)
    # disarm refused in the air (DENIED + reason)
    ack, replies = g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == C.MAV_RESULT_DENIED and g.statustexts(replies) and g.cmdr.armed
    assert g.result(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7) == C.MAV_RESULT_DENIED       # already flying
    # DO_REPOSITION (COMMAND_INT, relative altitude): 6 m north, 6 m up
    ekf = g.sim.autopilot.estimator
    p = g.sim.autopilot.estimate.pos_ned_m
    lat, lon, _ = ekf.ned_to_geodetic(np.array([p[0] + 6.0, p[1], p[2]]))
    ack, _ = g.command(C.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, 6.0, use_int=True,
                       frame=C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    assert ack.result == C.MAV_RESULT_ACCEPTED
    g.run_s(9.0)
    t = g.sim.plant.truth().pos_ned_m
    assert t[0] - p[0] == pytest.approx(6.0, abs=0.5) and -t[2] == pytest.approx(6.0, abs=0.4)
    assert g.result(C.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 100.0, 0.0, NAN) == C.MAV_RESULT_DENIED
    # RTL, retried; then LAND (target_component 0 = any), retried; lands and disarms
    assert g.result(C.MAV_CMD_NAV_RETURN_TO_LAUNCH) == C.MAV_RESULT_ACCEPTED
    g.run_s(0.5)
    seg = g.cmdr._segment
    assert g.result(C.MAV_CMD_NAV_RETURN_TO_LAUNCH) == C.MAV_RESULT_ACCEPTED
    assert g.cmdr._segment is seg and g.cmdr.nav_state == NavState.AUTO_RTL
    assert g.result(C.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, tc=0) == C.MAV_RESULT_ACCEPTED
    ack, replies = g.command(C.MAV_CMD_NAV_LAND, *[NAN] * 7)
    assert ack.result == C.MAV_RESULT_ACCEPTED and "Landing" not in g.statustexts(replies)
    msgs = g.wait(lambda: not g.cmdr.armed, 30.0)
    assert g.cmdr.landed_state == LandedState.ON_GROUND
    ess = [m for m in msgs if m.get_type() == "EXTENDED_SYS_STATE"]
    assert ess[-1].landed_state == C.MAV_LANDED_STATE_ON_GROUND and ess[-1].vtol_state == 0
    assert C.MAV_LANDED_STATE_LANDING in {m.landed_state for m in ess}


def test_kill_in_flight() -> None:
    g = Gcs()
    g.hover(3.0)
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE - 1) == C.MAV_RESULT_DENIED
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 0, KILL) == C.MAV_RESULT_ACCEPTED
    assert not g.cmdr.armed
    assert not g.heartbeat().base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED


def test_takeoff_with_amsl_altitude_and_command_int() -> None:
    g = Gcs()
    g.wait_ready()
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1) == C.MAV_RESULT_ACCEPTED
    home_amsl = g.ep.home_alt_amsl()
    assert g.result(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 6, home_amsl + 2000.0) == C.MAV_RESULT_DENIED
    assert g.result(C.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 3.0, use_int=True,
                    frame=C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == C.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.cmdr.landed_state == LandedState.IN_AIR and g.cmdr.nav_state == NavState.AUTO_LOITER, 20)
    g.run_s(1.5)
    assert -g.sim.plant.truth().pos_ned_m[2] == pytest.approx(3.0, abs=0.3)


def test_takeoff_with_zero_params_like_mavproxy() -> None:
    g = Gcs()
    g.wait_ready()
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0) == C.MAV_RESULT_ACCEPTED
    assert g.result(C.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0) == C.MAV_RESULT_ACCEPTED


def test_command_addressing() -> None:
    g = Gcs()
    g.wait_ready()
    # other vehicles' and other components' commands: no ACK, no effect
    for ts, tc in ((2, 1), (255, 0), (1, 2), (1, 100)):
        ack, replies = g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1, ts=ts, tc=tc)
        assert ack is None and not g.cmdr.armed, (ts, tc)
        assert not [m for m in replies if m.get_type() == "COMMAND_ACK"]
    # target_system 0 (broadcast) and target_component 0 (any) are ours
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1, tc=0) == C.MAV_RESULT_ACCEPTED and g.cmdr.armed
    assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 0, ts=0, tc=0) == C.MAV_RESULT_ACCEPTED
    assert not g.cmdr.armed
    # a command from another GCS is answered to that GCS
    other = D.MAVLink(None, srcSystem=255, srcComponent=230)
    g.link.inject(other.command_long_encode(1, 0, C.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0).pack(other))
    acks = [m for m in g.tick() if m.get_type() == "COMMAND_ACK"]
    assert [(a.target_system, a.target_component, a.result) for a in acks] == [(255, 230, 0)]


# --------------------------------------------------------------------------- params


def _int_as_float(v: int) -> float:
    return struct.unpack("<f", struct.pack("<i", v))[0]


def _float_as_int(f: float) -> int:
    return struct.unpack("<i", struct.pack("<f", f))[0]


def _pname(m) -> str:
    return m.param_id if isinstance(m.param_id, str) else m.param_id.decode()


def test_param_list_has_the_right_count_and_unique_indices() -> None:
    g = Gcs()
    g.tick(3)
    g.send(g.mav.param_request_list_encode(1, 1))
    values = [m for m in g.run_s(2.0) if m.get_type() == "PARAM_VALUE"]
    n = len(g.sim.params)
    assert len(values) == n
    assert sorted(m.param_index for m in values) == list(range(n))
    assert {m.param_count for m in values} == {n}
    names = [_pname(m) for m in values]
    assert len(set(names)) == n
    for name in ("MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "MPC_Z_VEL_MAX_UP", "RTL_RETURN_ALT",
                 "COM_DISARM_LAND", "SYS_FAILURE_EN"):
        assert name in names
    by_name = {_pname(m): m for m in values}
    for decl in g.sim.params.table:
        m = by_name[decl.name]
        if decl.type == "INT32":
            assert m.param_type == C.MAV_PARAM_TYPE_INT32
            assert _float_as_int(m.param_value) == int(g.sim.params[decl.name])     # bytewise
        else:
            assert m.param_type == C.MAV_PARAM_TYPE_REAL32
            assert m.param_value == pytest.approx(g.sim.params[decl.name], rel=1e-6)


def test_param_read_and_set() -> None:
    g = Gcs()
    g.tick(3)
    idx = g.sim.params.index_of["MPC_XY_CRUISE"]
    g.send(g.mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1))
    by_name = [m for m in g.tick() if m.get_type() == "PARAM_VALUE"]
    g.send(g.mav.param_request_read_encode(1, 1, b"", idx))
    by_index = [m for m in g.tick() if m.get_type() == "PARAM_VALUE"]
    assert [(_pname(m), m.param_index) for m in by_name + by_index] == [("MPC_XY_CRUISE", idx)] * 2
    # unknown names are not answered (PX4 behaviour)
    g.send(g.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
    assert not [m for m in g.tick() if m.get_type() == "PARAM_VALUE"]
    # in range: set and echoed
    g.send(g.mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 7.5, C.MAV_PARAM_TYPE_REAL32))
    echo = [m for m in g.tick() if m.get_type() == "PARAM_VALUE"]
    assert [(_pname(m), m.param_value) for m in echo] == [("MPC_XY_CRUISE", 7.5)]
    assert g.sim.params["MPC_XY_CRUISE"] == 7.5
    # out of range, NaN: refused, the old value echoed, a STATUSTEXT says why
    for bad in (500.0, -1.0, NAN, float("inf")):
        g.send(g.mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", bad, C.MAV_PARAM_TYPE_REAL32))
        replies = g.tick()
        echo = [m for m in replies if m.get_type() == "PARAM_VALUE"]
        assert [m.param_value for m in echo] == [7.5], bad
        assert any("MPC_XY_CRUISE" in t for t in g.statustexts(replies)), bad
    assert g.sim.params["MPC_XY_CRUISE"] == 7.5
    # INT32, PX4 bytewise
    g.send(g.mav.param_set_encode(1, 1, b"GF_ACTION", _int_as_float(3), C.MAV_PARAM_TYPE_INT32))
    echo = [m for m in g.tick() if m.get_type() == "PARAM_VALUE"]
    assert len(echo) == 1 and echo[0].param_type == C.MAV_PARAM_TYPE_INT32
    assert _float_as_int(echo[0].param_value) == 3 and g.sim.params["GF_ACTION"] == 3
    for bad_int in (99, -1):
        g.send(g.mav.param_set_encode(1, 1, b"GF_ACTION", _int_as_float(bad_int), C.MAV_PARAM_TYPE_INT32))
        replies = g.tick()
        echo = [m for m in replies if m.get_type() == "PARAM_VALUE"]
        assert [_float_as_int(m.param_value) for m in echo] == [3] and g.statustexts(replies)
    # wrong type: a non-integer REAL32 for an INT32 param is refused
    g.send(g.mav.param_set_encode(1, 1, b"GF_ACTION", 2.5, C.MAV_PARAM_TYPE_REAL32))
    replies = g.tick()
    assert [_float_as_int(m.param_value) for m in replies if m.get_type() == "PARAM_VALUE"] == [3]
    assert g.statustexts(replies) and g.sim.params["GF_ACTION"] == 3
    # unknown name: refused with a STATUSTEXT, no PARAM_VALUE
    g.send(g.mav.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, C.MAV_PARAM_TYPE_REAL32))
    replies = g.tick()
    assert not [m for m in replies if m.get_type() == "PARAM_VALUE"] and g.statustexts(replies)
    # a PARAM_SET for another vehicle is ignored
    g.send(g.mav.param_set_encode(2, 1, b"MPC_XY_CRUISE", 3.0, C.MAV_PARAM_TYPE_REAL32))
    assert not [m for m in g.tick() if m.get_type() == "PARAM_VALUE"]
    assert g.sim.params["MPC_XY_CRUISE"] == 7.5


# --------------------------------------------------------------------------- SYS_STATUS


HEALTH_BITS = {
    "gyro": C.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": C.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "mag": C.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": C.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "gps": C.MAV_SYS_STATUS_SENSOR_GPS, "motors": C.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
    "battery": C.MAV_SYS_STATUS_SENSOR_BATTERY, "fence": C.MAV_SYS_STATUS_GEOFENCE,
    "ahrs": C.MAV_SYS_STATUS_AHRS, "prearm": C.MAV_SYS_STATUS_PREARM_CHECK,
}


def _flagged_store(*names: str) -> ParamStore:
    """A ParamStore whose table flags ``names`` reboot_required (the shipped table unchanged)."""
    table = tuple(dataclasses.replace(p, reboot_required=p.name in names) for p in PARAMS)
    return ParamStore(table)


def test_param_set_of_a_reboot_required_param_is_stored_echoed_and_warned() -> None:
    """PX4 semantics: the value is stored and echoed at once, a STATUSTEXT WARNING says it acts
    after a reboot; a parameter without the flag gets no such text."""
    sim = SitlVehicle(load_airframe("quad_x4"), params=_flagged_store("FD_STEP_WIN"))
    link = MemoryLink()
    sim.attach_mavlink([link], sysid=1)
    gcs = D.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
    parser = D.MAVLink(None)

    def set_and_reply(name: bytes, value: float, ptype: int) -> list:
        link.inject(gcs.param_set_encode(1, 1, name, value, ptype).pack(gcs))
        sim.tick()
        return [m for b in link.take() for m in parser.parse_buffer(b) or []]

    sim.tick()
    link.take()
    replies = set_and_reply(b"FD_STEP_WIN", _int_as_float(20), C.MAV_PARAM_TYPE_INT32)
    echo = [m for m in replies if m.get_type() == "PARAM_VALUE"]
    assert [(_pname(m), _float_as_int(m.param_value)) for m in echo] == [("FD_STEP_WIN", 20)]
    assert sim.params["FD_STEP_WIN"] == 20
    texts = [(m.severity, m.text) for m in replies if m.get_type() == "STATUSTEXT"]
    assert texts == [(C.MAV_SEVERITY_WARNING, "FD_STEP_WIN: reboot required to take effect")]
    replies = set_and_reply(b"MPC_XY_CRUISE", 6.0, C.MAV_PARAM_TYPE_REAL32)
    assert not [m for m in replies if m.get_type() == "STATUSTEXT"]
    # refused (out of range): no reboot text, the old value echoed
    replies = set_and_reply(b"FD_STEP_WIN", _int_as_float(-5), C.MAV_PARAM_TYPE_INT32)
    assert [_float_as_int(m.param_value) for m in replies if m.get_type() == "PARAM_VALUE"] == [20]
    assert not any("reboot required" in m.text for m in replies if m.get_type() == "STATUSTEXT")


def test_endpoint_reads_its_params_through_param_stages() -> None:
    """SYS_FAILURE_EN, COM_DL_LOSS_T and MIS_TAKEOFF_ALT reach the link only through the
    endpoint's ParamStage (it composes its services'): registered in a given router,
    re-derived on a change, the same derived state as a freshly built endpoint; the endpoint
    leaves a router it was given open; a plant's endpoint reads SYS_FAILURE_EN only."""
    sim = SitlVehicle(load_airframe("quad_x4"))
    router = ParamRouter(sim.params)
    ep = MavlinkEndpoint(sim, [MemoryLink()], router=router)
    assert ep.param_stages() == {"mavlink": ep} and set(router.stages()) == {"mavlink"}
    assert set(ep.PARAMS) == {"SYS_FAILURE_EN", "COM_DL_LOSS_T", "MIS_TAKEOFF_ALT"}
    for name in ep.PARAMS:
        assert router.readers(name) == ["mavlink"], name
    before = ep.derived_state()
    assert before["endpoint"] == {"failure_injection_enabled": False}
    for name, value in (("SYS_FAILURE_EN", 1), ("COM_DL_LOSS_T", 4.0), ("MIS_TAKEOFF_ALT", 7.0)):
        assert sim.params.set(name, value) is None
    fresh = MavlinkEndpoint(sim, [MemoryLink()])          # its own router
    assert ep.derived_state() == fresh.derived_state() != before
    assert ep.settings.failure_injection_enabled is True
    assert ep.derived_state()["datalink"] == {"loss_timeout_s": 4.0}
    assert ep.derived_state()["missions"] == {"takeoff_alt_m": 7.0}
    listeners = sim.params.listener_count
    fresh.close()
    assert sim.params.listener_count == listeners - 1
    ep.close()
    assert sim.params.listener_count == listeners - 1     # the given router stays
    router.close()
    from ftcstack.harness.plant_sitl import PLANT_VEHICLES, PlantSitlVehicle
    plant = PlantSitlVehicle(PLANT_VEHICLES[sorted(PLANT_VEHICLES)[0]])
    assert plant.attach_mavlink([MemoryLink()]).PARAMS == ("SYS_FAILURE_EN",)


def _health(g: Gcs) -> tuple[int, int, int]:
    res, s = g.request(C.MAVLINK_MSG_ID_SYS_STATUS)
    assert res == C.MAV_RESULT_ACCEPTED
    return (s.onboard_control_sensors_present, s.onboard_control_sensors_enabled,
            s.onboard_control_sensors_health)


def _ok(bits: tuple[int, int, int], bit: int) -> bool:
    present, enabled, health = bits
    return bool(present & enabled & health & bit)


def test_sys_status_all_healthy_on_the_ground() -> None:
    g = Gcs()
    g.tick(5)
    assert not _ok(_health(g), HEALTH_BITS["prearm"])      # not armable before the EKF converged
    g.wait_ready()
    bits = _health(g)
    for name, bit in HEALTH_BITS.items():
        assert _ok(bits, bit), name
    assert bits[0] == bits[1] == bits[2]                   # everything present is enabled and healthy


@pytest.mark.parametrize("sensor,bit,then_prearm_off", [
    ("gps", "gps", True),
    ("mag", "mag", False),
    ("baro", "baro", False),
])
def test_a_sensor_that_stops_turns_its_health_bit_off(monkeypatch, sensor: str, bit: str,
                                                      then_prearm_off: bool) -> None:
    g = Gcs()
    g.wait_ready()
    assert _ok(_health(g), HEALTH_BITS[bit])
    monkeypatch.setattr(getattr(g.sim.plant, sensor), "poll", lambda *a, **k: None)
    g.run_s(1.5)
    bits = _health(g)
    assert not _ok(bits, HEALTH_BITS[bit]) and bits[0] & HEALTH_BITS[bit]    # present, not healthy
    assert _ok(bits, HEALTH_BITS["gyro"]) and _ok(bits, HEALTH_BITS["accel"])
    if then_prearm_off:              # without GPS the horizontal estimate decays: not armable
        g.run_s(8.0)
        assert not _ok(_health(g), HEALTH_BITS["prearm"])
        assert g.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1) == C.MAV_RESULT_TEMPORARILY_REJECTED


def test_sys_status_geofence_bit_follows_a_breach() -> None:
    g = Gcs()
    g.hover(4.0)
    assert _ok(_health(g), HEALTH_BITS["fence"])
    g.sim.params.set("GF_ACTION", 1)            # warning only
    g.sim.params.set("GF_MAX_VER_DIST", 2.0)
    msgs = g.run_s(0.5)
    assert not _ok(_health(g), HEALTH_BITS["fence"])
    assert any("eofence" in t for t in g.statustexts(msgs))


# --------------------------------------------------------------------------- TIMESYNC, FTP


def test_timesync_is_answered_in_the_same_tick() -> None:
    g = Gcs()
    g.tick(100)
    g.send(g.mav.timesync_encode(0, 123456789))
    replies = [m for m in g.tick() if m.get_type() == "TIMESYNC"]
    assert len(replies) == 1 and replies[0].ts1 == 123456789
    assert replies[0].tc1 == g.sim.now_us * 1000                 # vehicle clock, ns
    g.send(g.mav.timesync_encode(5, 42))                          # a reply, not a request
    assert not [m for m in g.tick() if m.get_type() == "TIMESYNC"]


def test_ftp_gets_a_fast_nak() -> None:
    g = Gcs()
    g.tick(3)
    payload = bytearray(251)
    path = b"@PARAM/param.pck"
    struct.pack_into("<HBBBBBBI", payload, 0, 7, 0, 4, len(path), 0, 0, 0, 0)  # seq 7, OpenFileRO
    payload[12:12 + len(path)] = path
    g.send(g.mav.file_transfer_protocol_encode(0, 1, 1, list(payload)))
    naks = [m for m in g.tick() if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    assert len(naks) == 1
    p = bytes(naks[0].payload)
    seq, session, opcode, size, req_opcode = struct.unpack_from("<HBBBB", p, 0)
    assert (seq, opcode, req_opcode, p[12]) == (8, 129, 4, 10)         # NAK, FileNotFound
    assert (naks[0].target_system, naks[0].target_component) == (GCS_SYS, GCS_COMP)


# --------------------------------------------------------------------------- tlog


def _tlog_records(path: Path) -> list[bytes]:
    data = path.read_bytes()
    parser = D.MAVLink(None)
    parser.robust_parsing = True
    out, i = [], 0
    while i < len(data):
        i += 8
        msg = None
        while msg is None and i < len(data):
            msg = parser.parse_char(data[i:i + 1])
            i += 1
        if msg is not None:
            out.append(msg)
    return out


def test_tlog_is_readable_by_pymavlink_and_mavlogdump(tmp_path: Path) -> None:
    from pymavlink import mavutil
    tlog = tmp_path / "link.tlog"
    g = Gcs("octo_x8_coax", tlog=tlog)           # octo: ESC_* come two frames per send
    received = received_hb = 0
    for k in range(750):
        if k % 125 == 0:
            g.send(g.mav.heartbeat_encode(C.MAV_TYPE_GCS, C.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        msgs = g.tick()
        received += len(msgs)
        received_hb += sum(m.get_type() == "HEARTBEAT" for m in msgs)
    ack, replies = g.command(C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    received += len(replies)
    g.ep.close()
    expected = received + g.sent_frames
    conn = mavutil.mavlink_connection(str(tlog))
    types: dict[str, int] = {}
    while (m := conn.recv_match()) is not None:
        types[m.get_type()] = types.get(m.get_type(), 0) + 1
    conn.close()
    assert "BAD_DATA" not in types
    assert sum(types.values()) == expected
    assert types["HEARTBEAT"] == 6 + received_hb and types["COMMAND_LONG"] == 1
    # with the project dialect every record decodes, ESC_STATUS included
    ours = _tlog_records(tlog)
    assert len(ours) == expected
    esc = [m.index for m in ours if m.get_type() == "ESC_STATUS"]
    assert esc and esc.count(0) == esc.count(4) == len(esc) // 2      # one record per frame
    assert types["UNKNOWN_291"] == len(esc)           # plain pymavlink: counted, not decoded
    # pymavlink installs mavlogdump.py beside the interpreter (the venv's bin/) or on PATH
    beside = Path(sys.executable).parent / "mavlogdump.py"
    exe = str(beside) if beside.exists() else shutil.which("mavlogdump.py")
    assert exe is not None, "mavlogdump.py (pymavlink's script) not found"
    out = subprocess.run([exe, str(tlog)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-500:]
    lines = [ln for ln in out.stdout.splitlines() if ln.strip()]
    assert len(lines) == expected


def _protocol_members(proto: type) -> set[str]:
    names: set[str] = set()
    for klass in proto.__mro__:
        if klass.__module__ == "ftcstack.mavlink.vehicle_view":
            names |= {n for n in vars(klass) if not n.startswith("_")}
            names |= set(getattr(klass, "__annotations__", {}))
    return names


def test_view_adapters_implement_their_protocols() -> None:
    """Every topic and request of MultirotorView / PlantView exists on its adapter (the
    endpoint reaches a vehicle only through them)."""
    from ftcstack.mavlink.adapters import PlantRigAdapter, SitlMultirotorAdapter
    from ftcstack.mavlink.vehicle_view import MultirotorView, PlantView
    for proto, adapter in ((MultirotorView, SitlMultirotorAdapter), (PlantView, PlantRigAdapter)):
        members = _protocol_members(proto)
        assert {"mav_type", "params", "drain_events", "home_global"} <= members
        missing = sorted(m for m in members if not hasattr(adapter, m))
        assert not missing, (adapter.__name__, missing)
