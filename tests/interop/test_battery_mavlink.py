"""Battery over MAVLink: BATTERY_STATUS, SYS_STATUS's battery fields and BATTERY_INFO
from the battery monitor's BatteryHealth, the battery parameters through the parameter protocol,
the battery STATUSTEXTs; in process (MemoryLink, lockstep, a pymavlink parser of the project
dialect), and against a launched vehicle with MAVSDK's telemetry.battery() and pymavlink's
BATTERY_STATUS.time_remaining, checked against the vehicle's own log."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as C

from mavsdk import ComponentType, Configuration, Mavsdk  # (test extra: missing = fail, not skip)
from mavsdk.plugins.action import Action
from mavsdk.plugins.telemetry import Telemetry
from pymavlink import mavutil

from support.processes import wait_for
from ftcstack.config import load_airframe
from ftcstack.harness.flightlog import read_log
from ftcstack.mavlink import telemetry
from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.mavlink.links import MemoryLink
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import BatteryHealth, LandedState, NavState
from vehicles.base import BatteryWorld, WorldConfig

GCS_SYS, GCS_COMP = 245, 190
NAN = float("nan")


class Ground:
    """A pymavlink ground station on the in-memory link of one in-process vehicle; ``tick``
    records, for every message, the BatteryHealth the autopilot held in the tick it was sent."""

    def __init__(self, airframe: str = "octo_x8_coax", world: WorldConfig | None = None) -> None:
        self.sim = SitlVehicle(load_airframe(airframe), world)
        self.link = MemoryLink()
        self.ep = self.sim.attach_mavlink([self.link], sysid=1)
        self.mav = D.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.parser = D.MAVLink(None)
        self.parser.robust_parsing = True

    @property
    def ap(self):
        return self.sim.autopilot

    def send(self, msg) -> None:
        self.link.inject(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def tick(self, n: int = 1) -> list[tuple[float, object, BatteryHealth | None]]:
        out = []
        for _ in range(n):
            self.sim.tick()
            for b in self.link.take():
                for m in self.parser.parse_buffer(b) or []:
                    out.append((self.sim.t_s, m, self.ap.battery_health))
        return out

    def run_s(self, seconds: float) -> list:
        return self.tick(int(round(seconds * 1e6 / self.sim.tick_us)))


def _health(**kw) -> BatteryHealth:
    base = dict(timestamp_us=1_000_000, voltage_v=15.43, current_a=21.37,
                cell_voltages_v=np.full(4, NAN), soc=0.61, soc_std=0.01, soc_coulomb=0.6,
                v_d_v=0.2, soh=0.873, soh_std=0.02, r_int_ohm=0.03, consumed_mah=2345.6,
                consumed_wh=35.71, endurance_s=1100.0, remaining_s=321.7, eod_soc=0.05,
                fit_order=0, fit_r2=NAN, rul_cycles=120.0, remaining_frac=0.5849, warning=0,
                fault_bitmask=0)
    base.update(kw)
    return BatteryHealth(**base)


def _decode(ep, msg_id: int):
    """Build the message the endpoint would send now, pack it and parse it back."""
    msg = telemetry.build(ep, msg_id)
    assert msg is not None
    buf = msg.pack(C.MAVLink(None, srcSystem=1, srcComponent=1))
    back = D.MAVLink(None).parse_char(buf)
    assert back is not None and back.get_msgId() == msg_id
    return back


# ---------------------------------------------------------------------- encoding
def test_battery_status_encodes_the_battery_health() -> None:
    g = Ground()
    g.run_s(0.5)
    ep = g.ep
    g.ap.battery_health = _health()
    m = _decode(ep, C.MAVLINK_MSG_ID_BATTERY_STATUS)
    assert (m.id, m.battery_function, m.type) == (0, C.MAV_BATTERY_FUNCTION_ALL, C.MAV_BATTERY_TYPE_LIPO)
    assert m.temperature == 32767                                # no temperature sensor
    assert list(m.voltages) == [15430] + [65535] * 9             # no taps: the pack in [0] (PX4)
    assert list(m.voltages_ext) == [0, 0, 0, 0]
    assert m.current_battery == 2137 and m.current_consumed == 2346
    assert m.energy_consumed == round(35.71 * 3600 / 100)        # hJ
    assert m.battery_remaining == 59                             # ceil(58.49) as PX4
    assert m.time_remaining == 321
    assert m.charge_state == C.MAV_BATTERY_CHARGE_STATE_OK and m.fault_bitmask == 0
    # levels -> charge states; fault bits -> FAILED (cell) / UNHEALTHY (others), as the spec asks
    for warning, state in ((1, C.MAV_BATTERY_CHARGE_STATE_LOW), (2, C.MAV_BATTERY_CHARGE_STATE_CRITICAL),
                           (3, C.MAV_BATTERY_CHARGE_STATE_EMERGENCY)):
        g.ap.battery_health = _health(warning=warning)
        assert _decode(ep, C.MAVLINK_MSG_ID_BATTERY_STATUS).charge_state == state
    g.ap.battery_health = _health(warning=2, fault_bitmask=C.MAV_BATTERY_FAULT_CELL_FAIL)
    m = _decode(ep, C.MAVLINK_MSG_ID_BATTERY_STATUS)
    assert m.charge_state == C.MAV_BATTERY_CHARGE_STATE_FAILED and m.fault_bitmask == 4
    g.ap.battery_health = _health(fault_bitmask=C.MAV_BATTERY_FAULT_SPIKES)
    assert _decode(ep, C.MAVLINK_MSG_ID_BATTERY_STATUS).charge_state == C.MAV_BATTERY_CHARGE_STATE_UNHEALTHY
    # cell taps: per cell; 12 cells spill into voltages_ext; no prediction / remaining unknown
    g.ap.battery_health = _health(cell_voltages_v=np.array([3.861, 3.858, 3.86, 3.851]))
    m = _decode(ep, C.MAVLINK_MSG_ID_BATTERY_STATUS)
    assert list(m.voltages) == [3861, 3858, 3860, 3851] + [65535] * 6
    g.ap.battery_health = _health(cell_voltages_v=np.full(12, 3.7), remaining_s=NAN,
                                  remaining_frac=NAN, current_a=NAN)
    m = _decode(ep, C.MAVLINK_MSG_ID_BATTERY_STATUS)
    assert list(m.voltages) == [3700] * 10 and list(m.voltages_ext) == [3700, 3700, 0, 0]
    assert m.time_remaining == 0 and m.battery_remaining == -1 and m.current_battery == -1
    # absurd numbers saturate, never raise
    g.ap.battery_health = _health(remaining_s=1e30, consumed_mah=-5.0, current_a=1e9, warning=9)
    m = _decode(ep, C.MAVLINK_MSG_ID_BATTERY_STATUS)
    assert m.time_remaining == 2**31 - 1 and m.current_battery == 32767
    # SYS_STATUS carries the same battery numbers
    g.ap.battery_health = _health()
    s = _decode(ep, C.MAVLINK_MSG_ID_SYS_STATUS)
    assert (s.voltage_battery, s.current_battery, s.battery_remaining) == (15430, 2137, 59)


def test_battery_info_on_request_and_from_the_monitor() -> None:
    g = Ground()
    g.run_s(0.5)
    g.ap.battery_health = _health(soh=0.873)
    g.send(g.mav.command_long_encode(1, 1, C.MAV_CMD_REQUEST_MESSAGE, 0, D.MAVLINK_MSG_ID_BATTERY_INFO,
                                     0, 0, 0, 0, 0, 0))
    g.sim.autopilot.battery_monitor.step = lambda *a, **k: g.ap.battery_health   # keep it fixed
    replies = g.tick()
    acks = [m for _, m, _ in replies if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [C.MAV_RESULT_ACCEPTED]
    info = [m for _, m, _ in replies if m.get_type() == "BATTERY_INFO"]
    assert len(info) == 1
    i = info[0]
    b = g.ap.airframe.battery
    assert (i.id, i.battery_function, i.type) == (0, C.MAV_BATTERY_FUNCTION_ALL, C.MAV_BATTERY_TYPE_LIPO)
    assert i.cells_in_series == b.cells == 4
    assert i.design_capacity == pytest.approx(b.capacity_mah / 1000.0, rel=1e-6)
    assert i.state_of_health == 87
    assert i.full_charge_capacity == pytest.approx(0.873 * b.capacity_mah / 1000.0, rel=1e-6)
    assert i.discharge_minimum_voltage == pytest.approx(b.cell_v_empty)
    assert i.charging_maximum_voltage == pytest.approx(b.cell_v_full)
    assert i.nominal_voltage == pytest.approx(3.7 * b.cells, rel=1e-6)
    assert i.name.startswith("ftcstack_4S")
    # the wire format is upstream common.xml's (c_library_v2: CRC_EXTRA 26, 140 bytes)
    assert D.MAVLink_battery_info_message.crc_extra == 26
    assert D.MAVLink_battery_info_message.unpacker.size == 140


def test_battery_status_follows_the_monitor_on_the_ground_and_in_flight() -> None:
    """Every BATTERY_STATUS / SYS_STATUS is the BatteryHealth of the tick it was sent in; 1 Hz;
    in flight the current is the hover current and time_remaining the monitor's prediction."""
    g = Ground()
    msgs = g.run_s(6.0)
    cmd = g.ap.commander
    assert cmd.arm()[0] and cmd.takeoff(5.0)[0]
    while not (cmd.landed_state == LandedState.IN_AIR and cmd.nav_state == NavState.AUTO_LOITER):
        msgs += g.tick()
        assert g.sim.t_s < 30.0
    msgs += g.run_s(6.0)
    status = [(t, m, h) for t, m, h in msgs if m.get_type() == "BATTERY_STATUS"]
    stamps = [t for t, _, _ in status if t >= 1.0]
    assert (len(stamps) - 1) / (stamps[-1] - stamps[0]) == pytest.approx(1.0, rel=0.05)
    checked = flying = 0
    for t, m, h in status:
        assert h is not None
        if not math.isfinite(h.voltage_v):
            continue
        checked += 1
        assert m.voltages[0] == round(h.voltage_v * 1000) and m.voltages[1] == 65535
        assert m.current_battery == round(h.current_a * 100)
        assert m.current_consumed == round(h.consumed_mah)
        assert m.battery_remaining == math.ceil(100 * h.remaining_frac - 1e-9)
        expect_t = max(1, int(h.remaining_s)) if math.isfinite(h.remaining_s) else 0
        assert m.time_remaining == expect_t
        if h.fault_bitmask & C.MAV_BATTERY_FAULT_CELL_FAIL:
            assert m.charge_state == C.MAV_BATTERY_CHARGE_STATE_FAILED
        elif h.fault_bitmask:
            assert m.charge_state == C.MAV_BATTERY_CHARGE_STATE_UNHEALTHY
        else:
            assert m.charge_state == C.MAV_BATTERY_CHARGE_STATE_OK + h.warning
        assert m.fault_bitmask == h.fault_bitmask
        if t > g.sim.t_s - 5.0:                       # hovering
            flying += 1
            assert m.current_battery > 500            # > 5 A: the hover current, measured
            assert 60 < m.time_remaining < 3600       # a prediction exists (6200 mAh)
    assert checked >= 8 and flying >= 4
    sys_status = [(m, h) for _, m, h in msgs if m.get_type() == "SYS_STATUS" and h is not None
                  and math.isfinite(h.voltage_v)]
    assert len(sys_status) >= 20
    for m, h in sys_status:
        assert m.voltage_battery == round(h.voltage_v * 1000)
        assert m.current_battery == round(h.current_a * 100)
        assert m.battery_remaining == math.ceil(100 * h.remaining_frac - 1e-9)


def test_battery_params_through_the_param_protocol() -> None:
    g = Ground()
    g.run_s(0.3)
    p = g.sim.params
    assert "BAT_LOW_THR" in p and "COM_LOW_BAT_ACT" in p and "COM_FLTT_MARGIN" in p
    decl = p.by_name["BAT_LOW_THR"]
    new = round(min(decl.max, max(decl.min, 0.25)), 3)
    assert new != p["BAT_LOW_THR"]
    g.send(g.mav.param_set_encode(1, 1, b"BAT_LOW_THR", new, C.MAV_PARAM_TYPE_REAL32))
    echo = [m for _, m, _ in g.tick() if m.get_type() == "PARAM_VALUE"]
    assert [(m.param_id, m.param_value) for m in echo] == [("BAT_LOW_THR", pytest.approx(new))]
    g.send(g.mav.param_request_read_encode(1, 1, b"BAT_LOW_THR", -1))
    back = [m for _, m, _ in g.tick() if m.get_type() == "PARAM_VALUE"]
    assert len(back) == 1 and back[0].param_value == pytest.approx(new)
    assert g.ap.battery_monitor.derived_state()["_thr"][0] == pytest.approx(new)  # the monitor follows
    # an INT32 (PX4 bytewise) failsafe action, and a value out of its range refused
    as_float = struct.unpack("<f", struct.pack("<i", 3))[0]
    g.send(g.mav.param_set_encode(1, 1, b"COM_LOW_BAT_ACT", as_float, C.MAV_PARAM_TYPE_INT32))
    g.tick()
    assert p["COM_LOW_BAT_ACT"] == 3
    bad = struct.unpack("<f", struct.pack("<i", 7))[0]
    g.send(g.mav.param_set_encode(1, 1, b"COM_LOW_BAT_ACT", bad, C.MAV_PARAM_TYPE_INT32))
    replies = g.tick()
    assert p["COM_LOW_BAT_ACT"] == 3
    assert any(m.get_type() == "STATUSTEXT" and "COM_LOW_BAT_ACT" in m.text for _, m, _ in replies)


def test_a_low_pack_is_announced_and_reported() -> None:
    """A pack at 12 % SoC: the monitor finds it from the resting voltage, the commander
    announces the level once (STATUSTEXT), BATTERY_STATUS reports the same charge state."""
    g = Ground(world=WorldConfig(battery=BatteryWorld(initial_soc=0.12)))
    msgs = g.run_s(8.0)
    h = g.ap.battery_health
    assert h.warning >= 1 and h.remaining_frac < 0.15
    texts = [(m.text, m.severity) for _, m, _ in msgs if m.get_type() == "STATUSTEXT"
             and m.text.startswith("Battery")]
    assert len(texts) == 1, texts
    name = ("low", "critical", "emergency")[h.warning - 1]
    assert texts[0][0].startswith(f"Battery {name}")
    assert texts[0][1] == (C.MAV_SEVERITY_WARNING if h.warning == 1 else C.MAV_SEVERITY_CRITICAL)
    last = [m for _, m, _ in msgs if m.get_type() == "BATTERY_STATUS"][-1]
    if not h.fault_bitmask:
        assert last.charge_state == C.MAV_BATTERY_CHARGE_STATE_OK + h.warning
    assert 0 <= last.battery_remaining <= 15          # ceil of a fraction below 0.15


# ---------------------------------------------------------------------- a launched vehicle
@pytest.mark.interop
def test_mavsdk_battery_and_time_remaining_match_the_log(vehicles, free_port) -> None:
    """MAVSDK telemetry.battery() (voltage, remaining %) and pymavlink BATTERY_STATUS
    (time_remaining) from a launched vehicle, in flight, against the vehicle's own log. Vehicle
    times of the MAVSDK samples come from the pymavlink link's latest time_boot_ms (ATTITUDE at
    20 Hz), so a sample is compared with the log rows within +-0.25 s of it (the log is at
    50 Hz, a BATTERY_STATUS is built from the health of its tick)."""
    port_sdk, port_raw = free_port(), free_port()
    speedup = 2.0
    v = vehicles(links=[f"udpout:127.0.0.1:{port_sdk}", f"udpout:127.0.0.1:{port_raw}"],
                 speedup=speedup, airframe="octo_x8_coax")
    raw = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port_raw}", source_system=GCS_SYS,
                                     source_component=GCS_COMP)
    configuration = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    m = Mavsdk(configuration)
    m.add_any_connection(f"udpin://0.0.0.0:{port_sdk}")
    try:
        _mavsdk_flight(m, raw, v, speedup)
    finally:
        m.destroy()
        raw.close()


def _mavsdk_flight(m, raw, v, speedup: float) -> None:
    drone = m.first_autopilot(10.0)
    assert drone is not None
    telem, action = Telemetry(drone), Action(drone)
    t_boot = {"s": NAN}
    status: list[tuple[float, object]] = []
    sdk: list[tuple[float, float, float]] = []

    def pump() -> None:
        while True:
            msg = raw.recv_match(blocking=False)
            if msg is None:
                return
            if hasattr(msg, "time_boot_ms") and msg.get_srcSystem() == 1:
                t_boot["s"] = msg.time_boot_ms * 1e-3
            if msg.get_type() == "BATTERY_STATUS":
                status.append((t_boot["s"], msg))

    def ready() -> bool:
        pump()
        h = telem.health()
        return h.is_local_position_ok and h.is_global_position_ok and h.is_home_position_ok
    wait_for(ready, 30, "vehicle ready")
    action.set_takeoff_altitude(5.0)
    action.arm()
    action.takeoff()
    wait_for(lambda: (pump(), telem.in_air())[1], 20, "in air")
    t_end = time.monotonic() + 6.0 / speedup                  # 6 s of vehicle time hovering
    while time.monotonic() < t_end:
        pump()
        b = telem.battery()
        if b.voltage_v > 0 and math.isfinite(t_boot["s"]):
            sdk.append((t_boot["s"], b.voltage_v, b.remaining_percent))
        time.sleep(0.05)
    assert v.stop() == 0                                      # SIGTERM by pid: the log is closed
    cols, meta = read_log(v.log_path)
    t = cols["t_s"]

    def window(ts: float, name: str) -> np.ndarray:
        sel = (t >= ts - 0.25) & (t <= ts + 0.25)
        return cols[name][sel]

    flying = [(ts, msg) for ts, msg in status if math.isfinite(ts) and msg.time_remaining > 0]
    assert len(flying) >= 3, [(ts, msg.time_remaining) for ts, msg in status]
    for ts, msg in flying:
        rmt = window(ts, "bat.rmt_s")
        rmt = rmt[np.isfinite(rmt)]
        assert rmt.size and np.min(np.abs(rmt - msg.time_remaining)) <= 1.0, (ts, msg.time_remaining, rmt)
        volt = window(ts, "sensor.battery_v")
        assert np.min(np.abs(volt * 1000 - msg.voltages[0])) <= 30, (ts, msg.voltages[0], volt)
    assert len(sdk) >= 10
    for ts, volt, pct in sdk:
        lv = window(ts, "sensor.battery_v")
        lr = window(ts, "bat.remaining")
        assert lv.size and lr.size
        # MAVSDK keeps the latest BATTERY_STATUS (1 Hz): its sample is up to ~1 s older than ts
        older = (t >= ts - 1.3) & (t <= ts + 0.25)
        assert cols["sensor.battery_v"][older].min() - 0.03 <= volt <= cols["sensor.battery_v"][older].max() + 0.03
        rem = np.ceil(100 * cols["bat.remaining"][older] - 1e-9)
        assert rem.min() - 1 <= pct <= rem.max() + 1, (ts, pct, rem.min(), rem.max())
    print(f"\nbattery over MAVLink: {len(status)} BATTERY_STATUS, time_remaining "
          f"{flying[0][1].time_remaining}..{flying[-1][1].time_remaining} s; MAVSDK "
          f"{sdk[-1][1]:.2f} V {sdk[-1][2]:.3g} remaining")
