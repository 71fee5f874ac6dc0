"""The papers' own plants as MAVLink vehicles: each of the four can be launched
(`ftcstack launch --airframe ...`), connected to with MAVProxy and MAVSDK telemetry, and a fault
injected over MAVLink. One launched process per plant (real time x4, two links), MAVProxy on
one and MAVSDK-Python 4.x (ctypes) on the other, at the same time."""

from __future__ import annotations

import math
import time

import pytest

from ftcstack.harness.plant_sitl import PLANT_VEHICLES, plant_vehicle_names
from support.mavproxy import MavProxy

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

pytestmark = pytest.mark.interop

MAV_TYPE_NAMES = {1: "FIXED_WING", 4: "HELICOPTER", 9: "ROCKET", 12: "SUBMARINE"}


def test_every_registered_plant_can_be_launched() -> None:
    assert set(plant_vehicle_names()) == set(PLANT_VEHICLES)


@pytest.mark.parametrize("name", sorted(PLANT_VEHICLES))
def test_plant_vehicle_mavproxy_mavsdk_and_failure_injection(name, vehicles, free_port,
                                                             tmp_path) -> None:  # noqa: ANN001
    spec = PLANT_VEHICLES[name]
    p_mp, p_sdk = free_port(), free_port()
    v = vehicles(links=[f"udpout:127.0.0.1:{p_mp}", f"udpout:127.0.0.1:{p_sdk}"], speedup=4.0,
                 airframe=name)
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    m.add_any_connection(f"udpin://0.0.0.0:{p_sdk}")
    mp = MavProxy(f"udpin:127.0.0.1:{p_mp}", tmp_path)
    try:
        _, g = mp.expect(r"Detected vehicle (\d+):(\d+) on link", 30)
        assert (int(g.group(1)), int(g.group(2))) == (v.sysid, 1)
        drone = m.first_autopilot(20.0)
        assert drone is not None, "MAVSDK found no autopilot"
        telemetry = Telemetry(drone)
        mp.send("arm throttle")
        mp.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"\bARMED\b")
        # refused until SYS_FAILURE_EN = 1, as PX4
        mp.send(f"long INJECT_FAILURE 101 4 {len(spec.actuators)} 0.5")
        mp.expect(r"COMMAND_ACK: INJECT_FAILURE: DENIED")
        mp.expect(r"Received (\d+) parameters", 30)       # FTP NAKed, PARAM_REQUEST_LIST
        mp.send("param set SYS_FAILURE_EN 1")
        mp.poll("param fetch SYS_FAILURE_EN", r"SYS_FAILURE_EN = 1\b")
        mp.send(f"long INJECT_FAILURE 101 4 {len(spec.actuators)} 0.5")
        mp.expect(r"COMMAND_ACK: INJECT_FAILURE: ACCEPTED")
        mp.expect(rf"Failure injected: {spec.actuators[-1]} effectiveness 0\.50")
        mp.send(f"long INJECT_FAILURE 101 4 {len(spec.actuators) + 1} 0.5")   # no such actuator
        mp.expect(r"COMMAND_ACK: INJECT_FAILURE: DENIED")
        # MAVSDK telemetry: armed, attitude streaming from the rig
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and not telemetry.armed():
            time.sleep(0.1)
        assert telemetry.armed()
        att = telemetry.attitude_euler()
        assert all(math.isfinite(x) for x in (att.roll_deg, att.pitch_deg, att.yaw_deg))
        print(f"{name}: MAV_TYPE {MAV_TYPE_NAMES.get(spec.mav_type, spec.mav_type)}, MAVSDK "
              f"attitude {att.roll_deg:.1f} / {att.pitch_deg:.1f} / {att.yaw_deg:.1f} deg")
        mp.send("disarm")
        mp.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        assert "fence breach" not in mp.text()
    finally:
        mp.close()
        m.destroy()


# ---------------------------------------------------------------- references over MAVLink (in process)
def _q_from_euler(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


#: (roll, pitch, yaw) sent, and how the stack holds the reference it became
REFERENCES = {
    "transport_longitudinal": ((0.0, math.radians(12.0), 0.0),
                               lambda s: s.gamma_cmd_rad, math.radians(12.0)),
    "rlv_attitude": ((0.1, 0.2, -0.3), lambda s: tuple(s.gamma_c), (0.1, 0.2, -0.3)),
    "uuv_npsteering": ((0.0, 0.0, math.radians(20.0)), lambda s: s.psi_target, math.radians(20.0)),
    "trms": ((0.0, 0.3, -0.5), lambda s: tuple(s.r), (0.3, -0.5)),
}


@pytest.mark.parametrize("name", sorted(PLANT_VEHICLES))
def test_set_attitude_target_sets_the_plants_reference(name) -> None:  # noqa: ANN001
    from pymavlink.dialects.v20 import common as M

    from ftcstack.mavlink.links import MemoryLink
    from ftcstack.harness.plant_sitl import PlantSitlVehicle
    assert set(REFERENCES) == set(PLANT_VEHICLES)
    v = PlantSitlVehicle(PLANT_VEHICLES[name])
    link = MemoryLink()
    v.attach_mavlink([link])
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
    (roll, pitch, yaw), get, want = REFERENCES[name]
    link.inject(gcs.set_attitude_target_encode(0, 1, 1, 0, _q_from_euler(roll, pitch, yaw),
                                               0, 0, 0, 0.5).pack(gcs))
    v.tick()
    assert get(v.stack) == pytest.approx(want, abs=1e-6)
    # a reference the plant cannot take is refused with a STATUSTEXT, the old one kept
    link.take()
    link.inject(gcs.set_attitude_target_encode(0, 1, 1, 0, _q_from_euler(0.0, 1.4, 0.0),
                                               0, 0, 0, 0.5).pack(gcs))
    link.inject(gcs.set_attitude_target_encode(0, 1, 1, 0, [2.0, 0, 0, 0], 0, 0, 0, 0.5).pack(gcs))
    v.tick()
    texts = [m for m in _decode(link.take()) if m.get_type() == "STATUSTEXT"]
    assert any("not unit" in m.text for m in texts)
    if name in ("transport_longitudinal", "trms"):
        assert any("refused" in m.text for m in texts)
        assert get(v.stack) == pytest.approx(want, abs=1e-6)


def _decode(chunks: list[bytes]) -> list:
    from pymavlink.dialects.v20 import common as M
    parser = M.MAVLink(None)
    out = []
    for c in chunks:
        out += parser.parse_buffer(c) or []
    return out


def test_uuv_turns_to_a_heading_asked_over_mavlink_and_the_fdd_sees_an_injected_fault() -> None:
    """Closed loop through the MAVLink endpoint, lockstep: arm, CONDITION_YAW 20 deg, the
    heading reaches it; SYS_FAILURE_EN = 1, INJECT_FAILURE WRONG 0.25 on the stern rudder, a
    turn back: the stack's own bank isolates actuator 2 and estimates gamma ~ 0.75."""
    from pymavlink.dialects.v20 import common as M

    from ftcstack.mavlink.links import MemoryLink
    from ftcstack.harness.plant_sitl import PlantSitlVehicle
    v = PlantSitlVehicle(PLANT_VEHICLES["uuv_npsteering"], seed=1)
    link = MemoryLink()
    v.attach_mavlink([link])
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)

    def cmd(c: int, *p: float) -> int:
        ps = list(p) + [0.0] * (7 - len(p))
        link.inject(gcs.command_long_encode(1, 1, c, 0, *ps).pack(gcs))
        v.tick()
        acks = [m for m in _decode(link.take()) if m.get_type() == "COMMAND_ACK" and m.command == c]
        assert acks, f"no ACK for {c}"
        return acks[-1].result

    assert cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert cmd(M.MAV_CMD_CONDITION_YAW, 20.0) == M.MAV_RESULT_ACCEPTED
    for _ in range(int(40 * v.tick_hz)):
        v.tick()
    yaw = [m for m in _decode(link.take()) if m.get_type() == "ATTITUDE"][-1].yaw
    assert math.degrees(yaw) == pytest.approx(20.0, abs=0.5)
    assert cmd(M.MAV_CMD_INJECT_FAILURE, 101, 4, 2, 0.25) == M.MAV_RESULT_DENIED
    link.inject(gcs.param_set_encode(1, 1, b"SYS_FAILURE_EN", 1.0, M.MAV_PARAM_TYPE_REAL32).pack(gcs))
    v.tick()
    assert cmd(M.MAV_CMD_INJECT_FAILURE, 101, 4, 2, 0.25) == M.MAV_RESULT_ACCEPTED
    assert cmd(M.MAV_CMD_CONDITION_YAW, 0.0) == M.MAV_RESULT_ACCEPTED
    for _ in range(int(30 * v.tick_hz)):
        v.tick()
    st = v.stack.status()
    print(f"UUV over MAVLink: heading {math.degrees(yaw):.2f} deg; after the fault isolated "
          f"{st['isolated']:.0f}, gamma_hat_a2 {st['gamma_hat_a2']:.3f}")
    assert st["isolated"] == 1 and st["gamma_hat_a2"] == pytest.approx(0.75, abs=0.03)
