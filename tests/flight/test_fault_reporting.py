"""Fault reporting over MAVLink, in process (MemoryLink, lockstep, the vehicle's clock): the
FaultReport / ReliabilityReport topics as SYS_STATUS health bits, ESC_INFO failure flags and
online mask, NAMED_VALUE_FLOAT numbers, and the STATUSTEXT severity of FDD events.

Most tests feed the endpoint a chosen FaultReport through a test-only substitute of ``ap.fdd``
(the autopilot's FDD stage: ``step(...) -> FaultReport``, ``drain_events()``), so the mapping is
checked exactly and independently of the bank; the last test drives the real chain (a motor
turned off by MAV_CMD_INJECT_FAILURE, found by the stack's own FDD).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as C

from ftcstack.config import load_airframe
from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.mavlink.links import MemoryLink
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import FaultReport, LandedState, NavState, ReliabilityReport, StatusEvent

NAN = float("nan")
BITS = {
    "gyro": C.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": C.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "mag": C.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": C.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "gps": C.MAV_SYS_STATUS_SENSOR_GPS, "motors": C.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
}
GENERIC = D.ESC_FAILURE_GENERIC


class FakeFdd:
    """Test-only stand-in for the autopilot's FDD stage: runs the real stage (whose other
    attributes it passes through) but publishes ``self.report``, and adds ``self.events``."""

    def __init__(self, real, report: FaultReport) -> None:  # noqa: ANN001
        self.real = real
        self.report = report
        self.events: list = []

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self.real, name)

    def step(self, now_us: int, *args, **kwargs) -> FaultReport:  # noqa: ANN002, ANN003
        self.real.step(now_us, *args, **kwargs)
        self.report = dataclasses.replace(self.report, timestamp_us=now_us)
        return self.report

    def drain_events(self) -> list:
        out, self.events = self.events, []
        return out + self.real.drain_events()


class Gcs:
    """A pymavlink ground station (245/190, project dialect) on a vehicle's MemoryLink."""

    def __init__(self, airframe: str = "octo_x8_coax", esc_telemetry: bool = True) -> None:
        af = load_airframe(airframe)
        if not esc_telemetry:
            af = dataclasses.replace(af, sensors=dataclasses.replace(af.sensors, esc_telemetry=False))
        self.sim = SitlVehicle(af)
        self.link = MemoryLink()
        self.ep = self.sim.attach_mavlink([self.link], sysid=1)
        self.mav = D.MAVLink(None, srcSystem=245, srcComponent=190)
        self.parser = D.MAVLink(None)
        self.parser.robust_parsing = True

    @property
    def ap(self):  # noqa: ANN201
        return self.sim.autopilot

    def tick(self, n: int = 1) -> list:
        out = []
        for _ in range(n):
            self.sim.tick()
            for b in self.link.take():
                out += self.parser.parse_buffer(b) or []
        return out

    def run_s(self, seconds: float) -> list:
        return self.tick(int(round(seconds * 1e6 / self.sim.tick_us)))

    def command(self, cmd: int, *params: float) -> tuple[int, list]:
        p = list(params) + [0.0] * (7 - len(params))
        self.link.inject(self.mav.command_long_encode(1, 1, cmd, 0, *p).pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        replies = self.tick()
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert len(acks) == 1, f"no single COMMAND_ACK for {cmd} in its tick"
        return acks[0].result, replies

    def request(self, msg_id: int) -> list:
        """REQUEST_MESSAGE: every message of that id sent in the same tick (batches)."""
        res, replies = self.command(C.MAV_CMD_REQUEST_MESSAGE, msg_id)
        assert res == C.MAV_RESULT_ACCEPTED, res
        return [m for m in replies if m.get_msgId() == msg_id]

    def health(self) -> int:
        (s,) = self.request(C.MAVLINK_MSG_ID_SYS_STATUS)
        assert s.onboard_control_sensors_present & s.onboard_control_sensors_enabled == \
            s.onboard_control_sensors_present
        return s.onboard_control_sensors_health

    def esc_info(self) -> tuple[int, list[int]]:
        """(online mask, failure_flags of every ESC in motor order) from one ESC_INFO request."""
        msgs = sorted(self.request(D.MAVLINK_MSG_ID_ESC_INFO), key=lambda m: m.index)
        assert msgs, "no ESC_INFO"
        flags: list[int] = []
        for m in msgs:
            flags += list(m.failure_flags)
        assert len({m.info for m in msgs}) == 1
        return msgs[0].info, flags[:msgs[0].count]

    def wait_ready(self, max_s: float = 10.0) -> None:
        for _ in range(int(max_s * 1e6 / self.sim.tick_us)):
            self.tick()
            if self.ap.status.prearm_ok:
                self.run_s(0.3)
                return
        raise AssertionError("vehicle never became ready to arm")

    def fake_fdd(self) -> FakeFdd:
        """Replace the FDD stage by a FakeFdd publishing the real stage's healthy report."""
        real = self.ap.fault_report
        assert real is not None and not real.isolated_actuators and not real.isolated_sensors
        fake = FakeFdd(self.ap.fdd, real)
        self.ap.fdd = fake
        return fake


def _healthy_bits(health: int) -> set[str]:
    return {name for name, bit in BITS.items() if health & bit}


# --------------------------------------------------------------------------- SYS_STATUS, ESC_INFO


def test_isolated_motor_clears_motor_outputs_and_flags_its_esc() -> None:
    g = Gcs("octo_x8_coax")
    g.wait_ready()
    n = g.ap.n_actuators
    assert _healthy_bits(g.health()) == set(BITS)
    assert g.esc_info() == (0xFF, [0] * n)
    fdd = g.fake_fdd()
    healthy = fdd.report

    # motor 1 isolated as dead (dropped by the mixer): unhealthy outputs, ESC 1 GENERIC + offline
    eff = np.ones(n)
    eff[0] = 0.0
    fdd.report = dataclasses.replace(healthy, detected=True, actuator_group_fault=True,
                                     isolated_actuators=(0,), effectiveness=eff.copy(),
                                     effectiveness_accepted=eff.copy())
    g.tick()
    assert _healthy_bits(g.health()) == set(BITS) - {"motors"}
    assert g.esc_info() == (0xFE, [GENERIC] + [0] * (n - 1))

    # motor 5 isolated at 50 % (still used): flagged, still online; the second ESC batch carries it
    eff = np.ones(n)
    eff[4] = 0.5
    fdd.report = dataclasses.replace(healthy, detected=True, isolated_actuators=(4,),
                                     effectiveness=eff.copy(), effectiveness_accepted=eff.copy())
    g.tick()
    assert "motors" not in _healthy_bits(g.health())
    assert g.esc_info() == (0xFF, [0, 0, 0, 0, GENERIC, 0, 0, 0])

    # ESC-telemetry evidence on motor 3 without isolation: ESC flag only, outputs still healthy
    esc = np.zeros(n, dtype=bool)
    esc[2] = True
    fdd.report = dataclasses.replace(healthy, esc_fault=esc)
    g.tick()
    assert _healthy_bits(g.health()) == set(BITS)
    assert g.esc_info() == (0xFF, [0, 0, GENERIC, 0, 0, 0, 0, 0])

    # the report clears: everything returns
    fdd.report = healthy
    g.tick()
    assert _healthy_bits(g.health()) == set(BITS)
    assert g.esc_info() == (0xFF, [0] * n)


def test_esc_info_without_esc_telemetry_only_while_a_motor_is_flagged() -> None:
    g = Gcs("quad_x4", esc_telemetry=False)
    g.wait_ready()
    msgs = g.run_s(2.0)
    assert "ESC_INFO" not in {m.get_type() for m in msgs}
    fdd = g.fake_fdd()
    healthy = fdd.report
    fdd.report = dataclasses.replace(healthy, detected=True, isolated_actuators=(1,))
    msgs = g.run_s(2.5)
    info = [m for m in msgs if m.get_type() == "ESC_INFO"]
    assert len(info) >= 2 and all(m.count == 4 and m.info == 0 and m.counter == 0 for m in info)
    assert all(list(m.failure_flags) == [0, GENERIC, 0, 0] for m in info)
    gaps = np.diff([m.time_usec for m in info])                # vehicle clock, 1 Hz stream
    assert np.allclose(gaps, 1e6, atol=g.sim.tick_us)
    fdd.report = healthy
    g.tick()
    msgs = g.run_s(2.0)
    assert "ESC_INFO" not in {m.get_type() for m in msgs}


@pytest.mark.parametrize("sensor", ["gyro", "accel", "mag", "baro", "gps"])
def test_an_isolated_sensor_turns_its_health_bit_off_until_cleared(sensor: str) -> None:
    g = Gcs("quad_x4")
    g.wait_ready()
    assert _healthy_bits(g.health()) == set(BITS)
    fdd = g.fake_fdd()
    healthy = fdd.report
    fdd.report = dataclasses.replace(healthy, detected=True, sensor_group_fault=True,
                                     isolated_sensors=(sensor,))
    g.tick()
    assert _healthy_bits(g.health()) == set(BITS) - {sensor}
    fdd.report = dataclasses.replace(healthy, detected=True, isolated_sensors=("esc_telemetry",))
    g.tick()
    assert _healthy_bits(g.health()) == set(BITS)        # no SYS_STATUS bit for ESC telemetry
    fdd.report = healthy
    g.tick()
    assert _healthy_bits(g.health()) == set(BITS)


# --------------------------------------------------------------------------- NAMED_VALUE_FLOAT


def _f32(x: float) -> float:
    return float(np.float32(x))


def test_named_value_float_carries_the_reports_numbers_at_the_set_rate() -> None:
    g = Gcs("octo_x8_coax")
    g.wait_ready()
    n = g.ap.n_actuators
    fdd = g.fake_fdd()
    rng = np.random.default_rng(7)
    eff = rng.uniform(0.2, 1.0, n)
    acc = np.where(eff > 0.6, eff, 1.0)
    fdd.report = dataclasses.replace(fdd.report, effectiveness=eff, effectiveness_accepted=acc,
                                     saturation_depth_eff=1.37, cutback_gain=1 / 1.37,
                                     residual_stat=2.25)
    rel = ReliabilityReport(0, rng.uniform(1e-6, 1e-4, n), rng.uniform(0.9, 1.0, n), 0.987654,
                            40_000.0, 0.123456, rng.uniform(0.5, 1.5, n))
    step = g.ap.step

    def step_with_reliability(now_us, frame):  # noqa: ANN001, ANN202 - the stage publishes it
        cmd = step(now_us, frame)
        g.ap.reliability_report = dataclasses.replace(rel, timestamp_us=now_us)
        return cmd
    g.ap.step = step_with_reliability

    msgs = [m for m in g.run_s(4.0) if m.get_type() == "NAMED_VALUE_FLOAT"]
    expect = {f"EFF{i + 1}": eff[i] for i in range(n)}
    expect |= {f"EFA{i + 1}": acc[i] for i in range(n)}
    expect |= {f"RI{i + 1}": rel.reliability[i] for i in range(n)}
    expect |= {f"WU{i + 1}": rel.weights[i] for i in range(n)}
    expect |= {"AEFF": 1.37, "KEFF": 1 / 1.37, "RSTAT": 2.25, "RG": 0.987654, "RGH": 0.123456}
    by_time: dict[int, dict[str, float]] = {}
    for m in msgs:
        by_time.setdefault(m.time_boot_ms, {})[m.name] = m.value
    times = sorted(by_time)
    # every name, each time the stream is due, with the report's value (float32 on the wire)
    for t in times:
        assert by_time[t] == {k: _f32(v) for k, v in expect.items()}, t
    assert all(len(name) <= 10 for name in expect)
    rate = (len(times) - 1) / ((times[-1] - times[0]) * 1e-3)
    assert rate == pytest.approx(1.0, rel=0.05)                        # default 1 Hz

    # SET_MESSAGE_INTERVAL: 5 Hz
    res, _ = g.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, C.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 200_000)
    assert res == C.MAV_RESULT_ACCEPTED
    eff2 = eff.copy()
    eff2[3] = 0.05
    fdd.report = dataclasses.replace(fdd.report, effectiveness=eff2)
    msgs = [m for m in g.run_s(3.0) if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "EFF4"]
    stamps = [m.time_boot_ms * 1e-3 for m in msgs]
    assert (len(stamps) - 1) / (stamps[-1] - stamps[0]) == pytest.approx(5.0, rel=0.05)
    assert msgs[-1].value == _f32(0.05)


# --------------------------------------------------------------------------- STATUSTEXT severity


def test_fdd_events_become_statustext_with_their_severity() -> None:
    g = Gcs("quad_x4")
    g.wait_ready()
    fdd = g.fake_fdd()
    fdd.events = ["motor 3: fault detected", "motor 3: isolated",
                  "motor 3: effectiveness 0.48, re-allocated", "gyro: fault cleared",
                  "motor 2 lost: cannot hold, landing",
                  StatusEvent("reliability: load moved to motor 4", C.MAV_SEVERITY_DEBUG)]
    texts = [(m.text, m.severity) for m in g.tick(2) if m.get_type() == "STATUSTEXT"]
    assert texts == [("motor 3: fault detected", C.MAV_SEVERITY_WARNING),
                     ("motor 3: isolated", C.MAV_SEVERITY_WARNING),
                     ("motor 3: effectiveness 0.48, re-allocated", C.MAV_SEVERITY_NOTICE),
                     ("gyro: fault cleared", C.MAV_SEVERITY_NOTICE),
                     ("motor 2 lost: cannot hold, landing", C.MAV_SEVERITY_CRITICAL),
                     ("reliability: load moved to motor 4", C.MAV_SEVERITY_DEBUG)]
    # and they are in the flight log as plain text
    logged = [text for _, text in g.sim.log.events]
    assert "motor 3: isolated" in logged and "reliability: load moved to motor 4" in logged


# --------------------------------------------------------------------------- the real chain


def test_injected_motor_off_is_reported_by_the_stacks_own_fdd() -> None:
    """X8 hovering at 5 m, motor 1 off via MAV_CMD_INJECT_FAILURE: within 1 s (vehicle clock)
    of the injection the stack's FDD isolates it, and MAVLink shows it: MOTOR_OUTPUTS
    unhealthy, ESC 1 flagged in ESC_INFO, EFF1 low in NAMED_VALUE_FLOAT, a WARNING or worse
    STATUSTEXT naming motor 1 that is not the injection's own acknowledgement."""
    g = Gcs("octo_x8_coax")
    g.wait_ready()
    g.ap.params.set("SYS_FAILURE_EN", 1)
    assert g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == C.MAV_RESULT_ACCEPTED
    amsl = g.ep.home_alt_amsl() + 5.0
    assert g.command(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 6, amsl)[0] == C.MAV_RESULT_ACCEPTED
    for _ in range(int(20e6 / g.sim.tick_us)):
        g.tick()
        if g.ap.commander.landed_state == LandedState.IN_AIR and \
                g.ap.commander.nav_state == NavState.AUTO_LOITER:
            break
    g.run_s(2.0)
    assert "motors" in _healthy_bits(g.health())
    res, _ = g.command(C.MAV_CMD_INJECT_FAILURE, C.FAILURE_UNIT_SYSTEM_MOTOR, C.FAILURE_TYPE_OFF, 1)
    assert res == C.MAV_RESULT_ACCEPTED
    t0 = g.sim.now_us
    seen: list = []
    isolated_at = None
    for _ in range(int(1.0e6 / g.sim.tick_us)):
        seen += g.tick()
        rep = g.ap.fault_report
        if isolated_at is None and rep is not None and 0 in rep.isolated_actuators:
            isolated_at = g.sim.now_us
    assert isolated_at is not None, "motor 1 not isolated within 1 s"
    print(f"\nmotor 1 isolated {(isolated_at - t0) * 1e-6:.3f} s after the injection")
    warn = [m.text for m in seen if m.get_type() == "STATUSTEXT" and "motor 1" in m.text.lower()
            and m.severity <= C.MAV_SEVERITY_WARNING and not m.text.startswith("Failure")]
    assert warn, [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    assert "motors" not in _healthy_bits(g.health())
    online, flags = g.esc_info()
    assert flags[0] & GENERIC and not any(f & GENERIC for f in flags[1:])
    # once the estimate has settled and the mixer dropped motor 1 (within 3 s): ESC 1 offline,
    # and the numbers on the wire are the report's
    for _ in range(int(3.0e6 / g.sim.tick_us)):
        g.tick()
        if g.ap.fault_report.effectiveness_accepted[0] == 0.0:
            break
    rep = g.ap.fault_report
    assert rep.effectiveness_accepted[0] == 0.0 and np.all(rep.effectiveness_accepted[1:] == 1.0)
    nv = {m.name: m.value for m in g.request(C.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT)}
    rep = g.ap.fault_report
    assert nv["EFA1"] == 0.0 and nv["EFF1"] == _f32(rep.effectiveness[0])
    assert all(nv[f"EFA{i + 1}"] == 1.0 for i in range(1, g.ap.n_actuators))
    online, flags = g.esc_info()
    assert online == 0xFE and flags[0] & GENERIC


@pytest.mark.parametrize("text,severity", [
    ("Armed", C.MAV_SEVERITY_INFO), ("Landing detected", C.MAV_SEVERITY_INFO),
    ("Data link lost: failsafe Land", C.MAV_SEVERITY_CRITICAL),
    ("Emergency disarm (kill)", C.MAV_SEVERITY_CRITICAL),
    ("Geofence breached: Hold", C.MAV_SEVERITY_WARNING),
    ("Data link regained", C.MAV_SEVERITY_NOTICE),
    ("GPS lost: holding altitude, landing in 30 s", C.MAV_SEVERITY_WARNING),
    ("yaw control given up", C.MAV_SEVERITY_WARNING),
    ("relaxed hover, landing", C.MAV_SEVERITY_WARNING),
    ("DFTC: minimum time exceeded, aborting: RTL", C.MAV_SEVERITY_CRITICAL),
])
def test_event_severity_of_commander_and_fdd_texts(text: str, severity: int) -> None:
    from ftcstack.mavlink.endpoint import event_severity
    assert event_severity(text) == severity
    assert event_severity(StatusEvent(text, C.MAV_SEVERITY_ALERT)) == C.MAV_SEVERITY_ALERT
