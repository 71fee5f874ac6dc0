"""MAVSDK's failure plugin end to end : a launched ``ftcstack launch`` X8
(octo_x8_coax, --speedup 2), MAVSDK-Python 4.x (pip ``mavsdk``, the ctypes binding).

As with PX4: failure injection is refused until SYS_FAILURE_EN = 1 (MAVSDK's plugin reads the
param itself and says DISABLED; a raw MAV_CMD_INJECT_FAILURE sent anyway is DENIED by the
vehicle). Then: param set through the param plugin, arm, takeoff to 10 m, the failure plugin
turns motor 1 OFF; the vehicle must hold (horizontal within 1 m and altitude within 0.5 m of
where it was, over the next 10 s of vehicle time, from MAVSDK telemetry), a STATUSTEXT of WARNING
or worse naming motor 1 must come from the stack's own FDD (not the injection's ACK text), and
it must land and disarm. Wall-clock waits are guards only; the checks are on the vehicle's
numbers as MAVSDK decodes them.
"""

from __future__ import annotations

import json
import math
import threading
import time

import pytest

from support.processes import wait_for

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.failure import Failure, FailureError, FailureResult, FailureType, FailureUnit  # noqa: E402
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, StatusTextType, Telemetry  # noqa: E402

pytestmark = pytest.mark.interop

SPEEDUP = 2.0
M_PER_DEG_LAT = 111_320.0
MAV_CMD_INJECT_FAILURE, MAV_RESULT_DENIED = 420, 2
FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OFF = 101, 1


def _ne_m(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    return ((lat - lat0) * M_PER_DEG_LAT,
            (lon - lon0) * M_PER_DEG_LAT * math.cos(math.radians(lat0)))


def test_failure_plugin_motor_off_x8_holds_reports_and_lands(vehicles, free_port) -> None:
    port = free_port()
    v = vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=SPEEDUP, airframe="octo_x8_coax")
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    m.add_any_connection(f"udpin://0.0.0.0:{port}")
    try:
        problems = _fly(m, v)
    finally:
        m.destroy()          # as tests/test_mavsdk.py: MAVSDK 4.1 aborts if a System outlives it
    assert not problems, problems


def _fly(m, v) -> list[str]:  # noqa: ANN001
    try:
        return _fly_checks(m, v)
    except Exception as err:  # noqa: BLE001
        return [f"{type(err).__name__}: {err}"]


def _fly_checks(m, v) -> list[str]:  # noqa: ANN001
    drone = m.first_autopilot(10.0)
    assert drone is not None, "first_autopilot() found no vehicle in 10 s"
    assert drone.get_system_id() == v.sysid
    action, telemetry, param = Action(drone), Telemetry(drone), Param(drone)
    texts: list[tuple[float, StatusTextType, str]] = []
    lock = threading.Lock()

    def on_text(st, _ud) -> None:  # noqa: ANN001
        with lock:
            texts.append((time.monotonic(), st.type, st.text))
    telemetry.subscribe_status_text(on_text)

    def ready() -> bool:
        h = telemetry.health()
        return h.is_local_position_ok and h.is_global_position_ok and h.is_home_position_ok \
            and h.is_armable
    wait_for(ready, 20, "health ok / armable")

    # ---------------- refused before SYS_FAILURE_EN = 1, as PX4 does
    assert param.get_param_int("SYS_FAILURE_EN") == 0
    failure = Failure(drone)
    with pytest.raises(FailureError) as err:
        failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
    # DISABLED: the plugin had read SYS_FAILURE_EN = 0 itself; DENIED: it had not yet and the
    # vehicle refused the command (both are PX4's behaviour seen through MAVSDK)
    assert err.value.result in (FailureResult.DISABLED, FailureResult.DENIED)
    direct = MavlinkDirect(drone)
    fields = {"target_system": v.sysid, "target_component": 1, "command": MAV_CMD_INJECT_FAILURE,
              "confirmation": 0, "param1": FAILURE_UNIT_SYSTEM_MOTOR, "param2": FAILURE_TYPE_OFF,
              "param3": 1, "param4": 0, "param5": 0, "param6": 0, "param7": 0}
    ack = direct.send_command(MavlinkMessage("COMMAND_LONG", target_system_id=v.sysid,
                                             target_component_id=1, fields_json=json.dumps(fields)))
    assert json.loads(ack.fields_json)["result"] == MAV_RESULT_DENIED, ack
    wait_for(lambda: any("SYS_FAILURE_EN" in t for _, _, t in texts), 3, "refusal STATUSTEXT")

    # ---------------- enable through the param plugin. MAVSDK 4.1's failure plugin caches the
    # param it read when created (a later set does not reach it): create it anew, as after a
    # PX4 param change
    param.set_param_int("SYS_FAILURE_EN", 1)
    assert param.get_param_int("SYS_FAILURE_EN") == 1
    failure = Failure(drone)

    # ---------------- arm, take off to 10 m, hold
    action.set_takeoff_altitude(10.0)
    action.arm()
    wait_for(lambda: telemetry.armed(), 3, "armed")
    action.takeoff()
    wait_for(lambda: telemetry.in_air(), 10, "in air")
    wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 30, "Hold after takeoff")
    wait_for(lambda: abs(telemetry.position().relative_altitude_m - 10.0) < 0.2
             and math.hypot(telemetry.velocity_ned().north_m_s, telemetry.velocity_ned().east_m_s) < 0.1,
             10, "settled at 10 m")
    time.sleep(1.0 / SPEEDUP)

    # ---------------- motor 1 OFF through the failure plugin
    p0 = telemetry.position()
    t_inject = time.monotonic()
    failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)     # raises unless SUCCESS
    worst_h = worst_v = 0.0
    worst_roll = 0.0
    t_end = t_inject + 10.0 / SPEEDUP                                   # 10 s of vehicle time
    while time.monotonic() < t_end:
        p = telemetry.position()
        dn, de = _ne_m(p0.latitude_deg, p0.longitude_deg, p.latitude_deg, p.longitude_deg)
        worst_h = max(worst_h, math.hypot(dn, de))
        worst_v = max(worst_v, abs(p.relative_altitude_m - p0.relative_altitude_m))
        att = telemetry.attitude_euler()
        worst_roll = max(worst_roll, math.hypot(att.roll_deg, att.pitch_deg))
        time.sleep(0.02)
    with lock:
        after = [(t - t_inject, typ, txt) for t, typ, txt in texts if t >= t_inject]
    print(f"\nmotor 1 off: worst {worst_h:.2f} m horizontal, {worst_v:.2f} m vertical, "
          f"{worst_roll:.1f} deg tilt over 10 s; STATUSTEXT after the injection: "
          f"{[(round(dt, 2), typ.name, txt) for dt, typ, txt in after]}")
    fdd_texts = [txt for _, typ, txt in after if "motor 1" in txt.lower()
                 and not txt.startswith("Failure") and typ >= StatusTextType.WARNING]
    problems = []
    if not fdd_texts:
        problems.append("no WARNING-or-worse STATUSTEXT from the stack about motor 1")
    if not (worst_h < 1.0 and worst_v < 0.5):
        problems.append(f"did not hold: {worst_h:.2f} m horizontal (< 1), {worst_v:.2f} m "
                        f"vertical (< 0.5)")

    # ---------------- land, auto-disarm (checked whatever the hold did)
    action.land()
    wait_for(lambda: telemetry.flight_mode() == FlightMode.LAND, 3, "Land mode")
    try:
        wait_for(lambda: telemetry.landed_state() == LandedState.ON_GROUND, 40, "landed")
        wait_for(lambda: not telemetry.armed(), 10, "auto-disarm after landing")
        p = telemetry.position()
        dn, de = _ne_m(p0.latitude_deg, p0.longitude_deg, p.latitude_deg, p.longitude_deg)
        print(f"landed {math.hypot(dn, de):.2f} m from the injection point")
        if not (math.hypot(dn, de) < 2.0 and abs(p.relative_altitude_m) < 0.5):
            problems.append(f"landed {math.hypot(dn, de):.2f} m away, {p.relative_altitude_m:.2f} m up")
    except AssertionError as err:
        problems.append(f"did not land and disarm: {err}")
    return problems
