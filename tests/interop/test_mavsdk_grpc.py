"""The gRPC flavour of MAVSDK-Python (pip ``mavsdk-grpc``, module ``mavsdk_grpc``: the classic
``System().connect(system_address=...)`` asyncio API with its bundled ``mavsdk_server``), which
most published MAVSDK-Python scripts use, against real ``ftcstack launch`` vehicles.

The coroutines are MAVSDK-Python's examples/takeoff_and_land.py and examples/telemetry.py with
the connection URL changed, plus ``System(port=...)`` so that each test's mavsdk_server has a
gRPC port of its own (parallel tests), and bounded waits instead of "run forever".
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest

import mavsdk_grpc  # noqa: E402,F401  (installed by the test extra)
from mavsdk_grpc import System  # noqa: E402

pytestmark = [pytest.mark.interop,
              # mavsdk_grpc.system uses importlib.resources.path to find mavsdk_server
              pytest.mark.filterwarnings("ignore:path is deprecated:DeprecationWarning")]


def _stop_server(drone: System) -> None:
    """Stop the mavsdk_server this System started (the package does it only in __del__)."""
    proc = getattr(drone, "_server_process", None)
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except Exception:  # noqa: BLE001
            proc.kill()


async def _connected(drone: System) -> None:
    print("Waiting for drone to connect...")
    async for state in drone.core.connection_state():
        if state.is_connected:
            print("-- Connected to drone!")
            break


def test_takeoff_and_land(vehicles, free_port) -> None:
    """examples/takeoff_and_land.py at --speedup 2 (its 10 s hover is 10 s of vehicle time),
    then waits for the auto-disarm; status texts and altitudes are checked."""
    speedup = 2.0
    port, grpc_port = free_port(), free_port()
    vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=speedup, params={"MIS_TAKEOFF_ALT": 3.0})
    texts: list[str] = []
    top = {"alt": 0.0}

    async def print_status_text(drone: System) -> None:
        try:
            async for status_text in drone.telemetry.status_text():
                print(f"Status: {status_text.type}: {status_text.text}")
                texts.append(status_text.text)
        except asyncio.CancelledError:
            return

    async def track_altitude(drone: System) -> None:
        async for position in drone.telemetry.position():
            top["alt"] = max(top["alt"], position.relative_altitude_m)

    async def run() -> float:
        drone = System(port=grpc_port)
        try:
            await drone.connect(system_address=f"udpin://0.0.0.0:{port}")
            status_text_task = asyncio.ensure_future(print_status_text(drone))
            altitude_task = asyncio.ensure_future(track_altitude(drone))
            await _connected(drone)

            print("Waiting for drone to have a global position estimate...")
            async for health in drone.telemetry.health():
                if health.is_global_position_ok and health.is_home_position_ok:
                    print("-- Global position estimate OK")
                    break

            print("-- Arming")
            await drone.action.arm()

            print("-- Taking off")
            await drone.action.takeoff()

            await asyncio.sleep(10 / speedup)
            async for position in drone.telemetry.position():
                hover_alt = position.relative_altitude_m
                break
            async for in_air in drone.telemetry.in_air():
                assert in_air
                break

            print("-- Landing")
            await drone.action.land()
            t_land = time.monotonic()
            async for armed in drone.telemetry.armed():
                if not armed:
                    break
            print(f"-- Disarmed {time.monotonic() - t_land:.1f} s wall after land()")
            async for landed in drone.telemetry.landed_state():
                assert landed.name == "ON_GROUND"
                break
            await asyncio.sleep(0.3)           # let the last status texts arrive
            status_text_task.cancel()
            altitude_task.cancel()
            return hover_alt
        finally:
            _stop_server(drone)

    t0 = time.monotonic()
    hover_alt = asyncio.run(asyncio.wait_for(run(), timeout=90))
    print(f"\nmavsdk_grpc takeoff_and_land: {time.monotonic() - t0:.1f} s wall at x{speedup:g}")
    assert hover_alt == pytest.approx(3.0, abs=0.3)          # MIS_TAKEOFF_ALT
    assert top["alt"] < 3.5, "overshoot"
    for expected in ("Armed", "Takeoff to 3.0 m", "Landing", "Disarmed"):
        assert any(expected in t for t in texts), (expected, texts)


def test_telemetry(vehicles, free_port) -> None:
    """examples/telemetry.py (battery, gps_info, in_air, position tasks) plus the other streams
    a script reads, in real time (--speedup 1); values and rates checked."""
    port, grpc_port = free_port(), free_port()
    vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=1.0)
    seen: dict[str, list] = {k: [] for k in ("battery", "gps_info", "in_air", "position",
                                              "flight_mode", "attitude_euler", "home",
                                              "landed_state", "health_all_ok", "armed")}

    async def collect(name: str, stream) -> None:
        async for value in stream:
            seen[name].append((time.monotonic(), value))

    async def run() -> None:
        drone = System(port=grpc_port)
        try:
            await drone.connect(system_address=f"udpin://0.0.0.0:{port}")
            await _connected(drone)
            tasks = [asyncio.create_task(collect(name, getattr(drone.telemetry, name)()))
                     for name in seen]
            await asyncio.sleep(3.0)
            for task in tasks:
                task.cancel()
            info = await drone.info.get_version()
            print(f"flight sw {info.flight_sw_major}.{info.flight_sw_minor}.{info.flight_sw_patch}")
            assert (info.flight_sw_major, info.flight_sw_minor) == (0, 1)
            ident = await drone.info.get_identification()
            assert ident.hardware_uid
        finally:
            _stop_server(drone)

    asyncio.run(asyncio.wait_for(run(), timeout=60))
    for name, values in seen.items():
        assert values, f"no {name} received in 3 s"
    battery = seen["battery"][-1][1]
    print(f"Battery: {battery.remaining_percent}")
    assert 9.0 < battery.voltage_v < 17.5 and 50.0 <= battery.remaining_percent <= 100.0
    gps_info = seen["gps_info"][-1][1]
    assert gps_info.fix_type.name == "FIX_3D" and gps_info.num_satellites >= 6
    assert all(v is False for _, v in seen["in_air"])
    position = seen["position"][-1][1]
    assert abs(position.latitude_deg - 47.397742) < 5e-5
    assert abs(position.longitude_deg - 8.545594) < 7e-5
    assert abs(position.relative_altitude_m) < 0.5
    # position updates come at the vehicle's GLOBAL_POSITION_INT rate (10 Hz in real time)
    stamps = [t for t, _ in seen["position"]]
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert 7.0 < rate < 13.0, f"position at {rate:.1f} Hz"
    assert seen["flight_mode"][-1][1].name == "HOLD"
    att = seen["attitude_euler"][-1][1]
    assert abs(att.roll_deg) < 3.0 and abs(att.pitch_deg) < 3.0
    home = seen["home"][-1][1]
    assert math.hypot((home.latitude_deg - position.latitude_deg) * 111320,
                      (home.longitude_deg - position.longitude_deg) * 75000) < 1.0
    assert seen["landed_state"][-1][1].name == "ON_GROUND"
    assert seen["health_all_ok"][-1][1] is True
    assert seen["armed"][-1][1] is False
