"""MAVSDK-Python 4.x (pip ``mavsdk``: the ctypes binding of libcmavsdk) against real
``ftcstack launch`` vehicle processes.

The scripts follow MAVSDK's own examples (py/mavsdk/examples in mavlink/MAVSDK:
takeoff_and_land.py, telemetry.py, params.py, mission.py, and the classic MAVSDK-Python
offboard_velocity_ned.py / mission_raw.py / goto.py): the same calls in the same order, only the
connection URL changed to a free port of the test. Waits are generous wall-clock guards; what is
checked are the vehicle's numbers (position, mode, landed state) as MAVSDK decodes them.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time

import pytest
import yaml

from ftcstack.params import PARAMS
from support.processes import wait_for

import mavsdk  # noqa: E402, F401  (installed by the test extra: a missing client fails, never skips)
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionPlan  # noqa: E402
from mavsdk.plugins.mission import MissionItem as PlanItem  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.offboard import Offboard, OffboardError, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.param import Param, ParamError, ParamResult  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

pytestmark = pytest.mark.interop

PX4_HOME = (47.397742, 8.545594, 488.0)     # PX4 SITL's default home
M_PER_DEG_LAT = 111_320.0


def _ne_m(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    """Small-distance north/east offset in metres (equirectangular)."""
    return ((lat - lat0) * M_PER_DEG_LAT,
            (lon - lon0) * M_PER_DEG_LAT * math.cos(math.radians(lat0)))


def _offset(lat0: float, lon0: float, north_m: float, east_m: float) -> tuple[float, float]:
    return (lat0 + north_m / M_PER_DEG_LAT,
            lon0 + east_m / (M_PER_DEG_LAT * math.cos(math.radians(lat0))))


def _connect(port: int) -> tuple[Mavsdk, object]:
    """As in the examples: a ground-station Mavsdk, udpin on the API port, first autopilot."""
    configuration = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    m = Mavsdk(configuration)
    m.add_any_connection(f"udpin://0.0.0.0:{port}")
    drone = m.first_autopilot(10.0)
    assert drone is not None, "first_autopilot() found no vehicle in 10 s"
    return m, drone


def _wait_ready(telemetry: Telemetry, timeout_s: float = 20.0) -> None:
    """mission.py's readiness loop: calibration, local/global position and home ok."""
    def ok() -> bool:
        h = telemetry.health()
        return (h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
                and h.is_magnetometer_calibration_ok and h.is_local_position_ok
                and h.is_global_position_ok and h.is_home_position_ok)
    wait_for(ok, timeout_s, "health ok")


def _wait_disarmed_on_ground(telemetry: Telemetry, timeout_s: float) -> None:
    wait_for(lambda: telemetry.landed_state() == LandedState.ON_GROUND, timeout_s, "landed")
    wait_for(lambda: not telemetry.armed(), timeout_s, "auto-disarm after landing")


# ============================================================================ takeoff and land
@pytest.mark.parametrize("speedup", [1.0, 2.0], ids=["realtime", "speedup2"])
def test_telemetry_params_takeoff_10m_goto_hold_land(vehicles, free_port, speedup) -> None:
    """Telemetry, params, set_takeoff_altitude, arm, takeoff to 10 m, goto_location, hold, land,
    auto-disarm; in real time and at --speedup 2."""
    port = free_port()
    v = vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=speedup)
    t0 = time.monotonic()
    m, drone = _connect(port)
    t_found = time.monotonic() - t0
    try:
        assert drone.has_autopilot() and drone.is_connected()
        assert drone.get_system_id() == v.sysid == 1
        action = Action(drone)
        telemetry = Telemetry(drone)
        param = Param(drone)
        _wait_ready(telemetry)

        # ---------------- telemetry (telemetry.py example: polled getters)
        pos = wait_for(lambda: telemetry.position(), 5, "position")
        n, e = _ne_m(PX4_HOME[0], PX4_HOME[1], pos.latitude_deg, pos.longitude_deg)
        assert math.hypot(n, e) < 5.0, f"not at PX4's default home: {n:.1f} N {e:.1f} E"
        assert abs(pos.absolute_altitude_m - PX4_HOME[2]) < 5.0
        assert abs(pos.relative_altitude_m) < 0.5
        att = telemetry.attitude_euler()
        assert abs(att.roll_deg) < 3 and abs(att.pitch_deg) < 3 and -180 <= att.yaw_deg <= 180
        q = telemetry.attitude_quaternion()
        assert abs(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z - 1.0) < 1e-3
        bat = wait_for(lambda: telemetry.battery() if telemetry.battery().voltage_v > 0 else None,
                       5, "battery")
        assert 9.0 < bat.voltage_v < 17.5, bat         # a 3S/4S pack
        assert 50.0 <= bat.remaining_percent <= 100.0, bat
        assert telemetry.flight_mode() == FlightMode.HOLD
        assert telemetry.armed() is False
        assert telemetry.landed_state() == LandedState.ON_GROUND
        assert telemetry.in_air() is False
        home = telemetry.home()
        hn, he = _ne_m(pos.latitude_deg, pos.longitude_deg, home.latitude_deg, home.longitude_deg)
        assert math.hypot(hn, he) < 1.0 and abs(home.absolute_altitude_m - pos.absolute_altitude_m) < 1.0
        gps = telemetry.gps_info()
        assert gps.fix_type >= 3 and gps.num_satellites >= 6, gps
        assert telemetry.health_all_ok() is True
        assert telemetry.health().is_armable is True

        # ---------------- params (params.py example: get/set float and int)
        assert param.get_param_float("MPC_XY_CRUISE") == pytest.approx(5.0)
        param.set_param_float("MPC_XY_CRUISE", 6.5)
        assert param.get_param_float("MPC_XY_CRUISE") == pytest.approx(6.5)
        assert param.get_param_int("GF_ACTION") == 1
        param.set_param_int("GF_ACTION", 2)
        assert param.get_param_int("GF_ACTION") == 2
        with pytest.raises(ParamError) as err:
            param.get_param_int("MPC_XY_CRUISE")                 # a REAL32 read as int
        assert err.value.result == ParamResult.WRONG_TYPE
        with pytest.raises(ParamError):
            param.set_param_float("MPC_XY_CRUISE", 50.0)        # out of range [0.5, 20]: refused
        assert param.get_param_float("MPC_XY_CRUISE") == pytest.approx(6.5)
        all_params = param.get_all_params()
        names = {p.name for p in all_params.int_params} | {p.name for p in all_params.float_params}
        assert names == {p.name for p in PARAMS}
        ints = {p.name: p.value for p in all_params.int_params}
        assert ints["GF_ACTION"] == 2 and set(ints) == {p.name for p in PARAMS if p.type == "INT32"}
        # persisted (atomically) in this instance's params file
        saved = yaml.safe_load(v.params_path.read_text())
        assert saved["MPC_XY_CRUISE"] == pytest.approx(6.5) and saved["GF_ACTION"] == 2
        param.set_param_int("GF_ACTION", 1)

        # ---------------- takeoff_and_land.py
        assert action.get_takeoff_altitude() == pytest.approx(2.5)
        action.set_takeoff_altitude(10.0)
        assert action.get_takeoff_altitude() == pytest.approx(10.0)
        assert param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(10.0)
        assert action.get_return_to_launch_altitude() == pytest.approx(60.0)

        action.arm()
        wait_for(lambda: telemetry.armed(), 3, "armed")
        action.takeoff()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.TAKEOFF, 3, "Takeoff mode")
        wait_for(lambda: telemetry.in_air(), 10, "in air")
        # climbs to MIS_TAKEOFF_ALT, then holds (PX4: Takeoff -> Hold)
        wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 30, "Hold after takeoff")
        alt = telemetry.position().relative_altitude_m
        assert alt == pytest.approx(10.0, abs=0.5)
        # EXTENDED_SYS_STATE (2 Hz) may come a little after the HEARTBEAT with the new mode
        wait_for(lambda: telemetry.landed_state() == LandedState.IN_AIR, 2, "landed state IN_AIR")

        # ---------------- goto.py: goto_location takes an AMSL altitude
        home = telemetry.home()
        lat, lon = _offset(home.latitude_deg, home.longitude_deg, 20.0, 10.0)
        target_amsl = home.absolute_altitude_m + 12.0
        action.goto_location(lat, lon, target_amsl, 90.0)

        def arrived() -> bool:
            p = telemetry.position()
            v = telemetry.velocity_ned()
            dn, de = _ne_m(lat, lon, p.latitude_deg, p.longitude_deg)
            return (math.hypot(dn, de) < 0.3 and abs(p.absolute_altitude_m - target_amsl) < 0.3
                    and math.hypot(v.north_m_s, v.east_m_s) < 0.2)
        wait_for(arrived, 30, "arrival at the goto target (within 0.3 m, stopped)")
        wait_for(lambda: abs(((telemetry.attitude_euler().yaw_deg - 90.0) + 180) % 360 - 180) < 5,
                 10, "yaw 90 deg")

        # ---------------- hold: stays put
        action.hold()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3, "Hold")
        worst_h = worst_v = 0.0
        t_end = time.monotonic() + 4.0 / speedup          # 4 s of vehicle time
        while time.monotonic() < t_end:
            p = telemetry.position()
            dn, de = _ne_m(lat, lon, p.latitude_deg, p.longitude_deg)
            worst_h = max(worst_h, math.hypot(dn, de))
            worst_v = max(worst_v, abs(p.absolute_altitude_m - target_amsl))
            time.sleep(0.05)
        print(f"\nhold: worst {worst_h:.2f} m horizontal, {worst_v:.2f} m vertical from the target")
        assert worst_h < 0.3 and worst_v < 0.3

        # ---------------- land, auto-disarm (COM_DISARM_LAND)
        action.land()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.LAND, 3, "Land mode")
        wait_for(lambda: telemetry.landed_state() == LandedState.LANDING, 3, "landing state")
        _wait_disarmed_on_ground(telemetry, 40)
        p = telemetry.position()
        dn, de = _ne_m(lat, lon, p.latitude_deg, p.longitude_deg)
        assert math.hypot(dn, de) < 1.0 and abs(p.relative_altitude_m) < 0.5
        print(f"\nMAVSDK: first_autopilot after {t_found:.2f} s wall; whole flight "
              f"{time.monotonic() - t0:.1f} s wall at x{speedup:g}")
    finally:
        m.destroy()


# ============================================================================ offboard
def _offboard_velocity_moves(offboard: Offboard, telemetry: Telemetry, speedup: float,
                             climb_timeout_s: float = 10.0) -> None:
    """The moves of offboard_velocity_ned.py (shortened), each checked on the vehicle's
    velocity and position."""
    def vel_close(vn: float, ve: float, vd: float, tol: float = 0.3) -> bool:
        v = telemetry.velocity_ned()
        return abs(v.north_m_s - vn) < tol and abs(v.east_m_s - ve) < tol and abs(v.down_m_s - vd) < tol

    print("-- Go up 2 m/s")
    alt0 = telemetry.position().relative_altitude_m
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -2.0, 0.0))
    wait_for(lambda: vel_close(0.0, 0.0, -2.0), climb_timeout_s, "climbing at 2 m/s")
    time.sleep(2.0 / speedup)
    assert telemetry.position().relative_altitude_m > alt0 + 3.0

    print("-- Go North 2 m/s, turn to face East")
    n0 = telemetry.position_velocity_ned().position.north_m
    offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 90.0))
    wait_for(lambda: vel_close(2.0, 0.0, 0.0), 10, "north at 2 m/s")
    wait_for(lambda: abs(telemetry.attitude_euler().yaw_deg - 90.0) < 5.0, 10, "facing East")
    time.sleep(1.0 / speedup)
    assert telemetry.position_velocity_ned().position.north_m > n0 + 2.0

    print("-- Stop, turn to face South")
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 180.0))
    wait_for(lambda: vel_close(0.0, 0.0, 0.0, 0.15), 10, "stopped")
    wait_for(lambda: abs(abs(telemetry.attitude_euler().yaw_deg) - 180.0) < 5.0, 10, "facing South")


def test_offboard_velocity_ned_from_ground(vehicles, free_port) -> None:
    """offboard_velocity_ned.py as published: arm, initial setpoint, start offboard on the
    ground, go up 2 m/s, ..., stop."""
    speedup = 2.0
    port = free_port()
    vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=speedup)
    m, drone = _connect(port)
    try:
        action, offboard, telemetry = Action(drone), Offboard(drone), Telemetry(drone)
        _wait_ready(telemetry)
        action.arm()
        offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        offboard.start()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 3, "Offboard mode")
        _offboard_velocity_moves(offboard, telemetry, speedup, climb_timeout_s=4.0)
        offboard.stop()
    finally:
        m.destroy()


def test_offboard_velocity_ned_after_takeoff(vehicles, free_port) -> None:
    """Offboard velocity control in flight: takeoff, initial setpoint, start offboard, move up /
    north / stop with yaw, stop offboard (-> Hold), land, auto-disarm. --speedup 2."""
    speedup = 2.0
    port = free_port()
    vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=speedup, params={"MIS_TAKEOFF_ALT": 3.0})
    m, drone = _connect(port)
    try:
        action, offboard, telemetry = Action(drone), Offboard(drone), Telemetry(drone)
        _wait_ready(telemetry)
        with pytest.raises(OffboardError):
            offboard.start()                    # no setpoint yet: refused by MAVSDK itself
        action.arm()
        action.takeoff()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD and telemetry.in_air(), 20,
                 "takeoff done")
        print("-- Setting initial setpoint")
        offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        print("-- Starting offboard")
        offboard.start()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 3, "Offboard mode")
        assert offboard.is_active()
        _offboard_velocity_moves(offboard, telemetry, speedup)
        print("-- Stopping offboard")
        offboard.stop()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3, "Hold after offboard")
        assert not offboard.is_active()
        action.land()
        _wait_disarmed_on_ground(telemetry, 40)
    finally:
        m.destroy()


# ============================================================================ mission_raw
def test_mission_raw_four_waypoints_and_rtl(vehicles, free_port) -> None:
    """mission_raw.py items (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_WAYPOINT) for a 4-waypoint
    square + NAV_RETURN_TO_LAUNCH: upload, download (identical), arm, start (takes off as PX4
    does), progress reported up to 5/5, mission finished, RTL lands and disarms. --speedup 6."""
    speedup = 6.0
    port = free_port()
    vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=speedup,
             params={"MIS_TAKEOFF_ALT": 5.0, "RTL_RETURN_ALT": 8.0, "MPC_XY_CRUISE": 5.0})
    m, drone = _connect(port)
    try:
        action, mission_raw, telemetry = Action(drone), MissionRaw(drone), Telemetry(drone)
        _wait_ready(telemetry)
        home = telemetry.home()
        corners = [(15.0, 0.0), (15.0, 15.0), (0.0, 15.0), (5.0, 5.0)]
        mission_items = []
        for seq, (n, e) in enumerate(corners):
            lat, lon = _offset(home.latitude_deg, home.longitude_deg, n, e)
            mission_items.append(MissionItem(
                seq,            # start seq at 0
                6,              # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                16,             # MAV_CMD_NAV_WAYPOINT
                1 if seq == 0 else 0,   # first one is current
                1,              # auto-continue
                0,              # param1: hold time
                1.0,            # param2: acceptance radius
                0,              # param3: pass through
                float("nan"),   # param4: yaw
                int(round(lat * 1e7)), int(round(lon * 1e7)),
                6.0,            # altitude above home
                0))             # mission_type MISSION
        mission_items.append(MissionItem(4, 2, 20, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0))  # RTL

        print("-- Uploading mission")
        mission_raw.upload_mission(mission_items)
        downloaded = mission_raw.download_mission()
        assert len(downloaded) == 5
        for up, down in zip(mission_items, downloaded):
            assert (down.seq, down.frame, down.command, down.x, down.y) == \
                (up.seq, up.frame, up.command, up.x, up.y)
            assert down.z == pytest.approx(up.z) and down.mission_type == 0
        assert downloaded[0].param2 == pytest.approx(1.0)

        progress: list[tuple[int, int]] = []
        lock = threading.Lock()

        def on_progress(p, user_data=None) -> None:
            with lock:
                progress.append((p.current, p.total))
        handle = mission_raw.subscribe_mission_progress(on_progress)

        action.arm()
        print("-- Starting mission")
        mission_raw.start_mission()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.MISSION
                 or telemetry.flight_mode() == FlightMode.TAKEOFF, 3, "Mission mode")
        visited = set()

        def near_corner() -> bool:
            p = telemetry.position()
            n, e = _ne_m(home.latitude_deg, home.longitude_deg, p.latitude_deg, p.longitude_deg)
            for k, (cn, ce) in enumerate(corners):
                if math.hypot(n - cn, e - ce) < 1.5 and abs(p.relative_altitude_m - 6.0) < 1.0:
                    visited.add(k)
            return mission_raw.is_mission_finished()
        wait_for(near_corner, 60, "mission finished", period_s=0.02)
        assert visited == {0, 1, 2, 3}, f"corners passed: {sorted(visited)}"
        wait_for(lambda: telemetry.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5, "Return mode")
        _wait_disarmed_on_ground(telemetry, 60)
        p = telemetry.position()
        n, e = _ne_m(home.latitude_deg, home.longitude_deg, p.latitude_deg, p.longitude_deg)
        assert math.hypot(n, e) < 1.0, "RTL did not land at home"
        mission_raw.unsubscribe_mission_progress(handle)
        with lock:
            seen = list(progress)
        assert seen and all(total == 5 for _, total in seen), seen
        currents = [c for c, _ in seen]
        assert currents == sorted(currents), f"progress went backwards: {currents}"
        assert {1, 2, 3, 4} <= set(currents) and currents[-1] == 5, currents
    finally:
        m.destroy()


# ============================================================================ mission.py
def _make_mission_item(latitude_deg, longitude_deg, relative_altitude_m, speed_m_s,
                       is_fly_through, gimbal_pitch_deg, gimbal_yaw_deg, camera_action) -> PlanItem:
    """mission.py's make_mission_item."""
    item = PlanItem()
    item.latitude_deg = latitude_deg
    item.longitude_deg = longitude_deg
    item.relative_altitude_m = relative_altitude_m
    item.speed_m_s = speed_m_s
    item.is_fly_through = is_fly_through
    item.gimbal_pitch_deg = gimbal_pitch_deg
    item.gimbal_yaw_deg = gimbal_yaw_deg
    item.camera_action = camera_action
    item.loiter_time_s = 0.0
    item.camera_photo_interval_s = 1.0
    item.acceptance_radius_m = 1.0
    item.yaw_deg = 0.0
    item.camera_photo_distance_m = 0.0
    item.vehicle_action = PlanItem.VehicleAction.NONE
    return item


#: mission.py's six items (lat, lon, rel alt, speed, fly-through, gimbal pitch/yaw, camera)
MISSION_PY = [
    (47.398170327054473, 8.5456490218639658, 10.0, 5.0, False, 20.0, 60.0, "NONE"),
    (47.398241338125118, 8.5455360114574432, 10.0, 2.0, True, 0.0, -60.0, "TAKE_PHOTO"),
    (47.398139363821485, 8.5453846156597137, 10.0, 5.0, True, -45.0, 0.0, "START_VIDEO"),
    (47.398058617228855, 8.5454618036746979, 10.0, 2.0, False, -90.0, 30.0, "STOP_VIDEO"),
    (47.398100366082858, 8.5456969141960144, 10.0, 5.0, False, -45.0, -30.0, "START_PHOTO_INTERVAL"),
    (47.398001890458097, 8.5455576181411743, 10.0, 5.0, False, 0.0, 0.0, "STOP_PHOTO_INTERVAL"),
]


def _fly_mission_py(vehicles, free_port, with_payload: bool) -> None:
    """mission.py: upload, arm, progress callback, start, pause at item 2, continue, wait for
    the end, RTL, wait for the disarm. --speedup 6 (its 5 s pause is 5 s of vehicle time)."""
    speedup = 6.0
    port = free_port()
    vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=speedup,
             params={"MIS_TAKEOFF_ALT": 5.0, "RTL_RETURN_ALT": 12.0})
    m, drone = _connect(port)
    try:
        action, mission, telemetry = Action(drone), Mission(drone), Telemetry(drone)
        _wait_ready(telemetry)
        nan = float("nan")
        mission_items = [
            _make_mission_item(lat, lon, alt, v, through,
                               pitch if with_payload else nan, yaw if with_payload else nan,
                               getattr(PlanItem.CameraAction, cam if with_payload else "NONE"))
            for lat, lon, alt, v, through, pitch, yaw, cam in MISSION_PY]
        mission.upload_mission(MissionPlan(mission_items))
        action.arm()
        progress: list[int] = []
        pause = threading.Event()

        def mission_progress_callback(p, user_data=None) -> None:
            progress.append(p.current)
            assert p.total == len(mission_items)
            if p.current >= 2:
                pause.set()
        mission.subscribe_mission_progress(mission_progress_callback)
        mission.start_mission()
        assert pause.wait(60), f"no progress to item 2: {progress}"
        mission.pause_mission()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3, "Hold (paused)")
        paused_at = progress[-1]
        p0 = telemetry.position()
        time.sleep(5.0 / speedup)
        p1 = telemetry.position()
        dn, de = _ne_m(p0.latitude_deg, p0.longitude_deg, p1.latitude_deg, p1.longitude_deg)
        assert math.hypot(dn, de) < 3.0, "did not stop when paused"
        n_before = len(progress)
        mission.start_mission()                    # continue
        wait_for(lambda: mission.is_mission_finished(), 90, "mission finished")
        resumed = progress[n_before:]
        assert resumed and min(resumed) >= paused_at, \
            f"the mission restarted instead of continuing: {progress}"
        assert progress[-1] == len(mission_items)
        assert progress == sorted(progress), progress
        action.return_to_launch()
        wait_for(lambda: telemetry.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 3, "Return")
        _wait_disarmed_on_ground(telemetry, 90)
        home, p = telemetry.home(), telemetry.position()
        dn, de = _ne_m(home.latitude_deg, home.longitude_deg, p.latitude_deg, p.longitude_deg)
        assert math.hypot(dn, de) < 1.0
    finally:
        m.destroy()


def test_mission_py_pause_continue_rtl(vehicles, free_port) -> None:
    """mission.py's flight with the gimbal/camera fields unset (NaN / NONE): plain waypoints and
    DO_CHANGE_SPEED items; pause (Hold) and continue resumes at the current item."""
    _fly_mission_py(vehicles, free_port, with_payload=False)


def test_mission_py_as_published(vehicles, free_port) -> None:
    """mission.py exactly as published (gimbal angles and camera actions set)."""
    _fly_mission_py(vehicles, free_port, with_payload=True)


# ============================================================================ two vehicles
def test_two_instances_flown_by_one_script(vehicles, free_port) -> None:
    """Instances 0 and 1 (sysid 1 and 2) on two API ports, one asyncio MAVSDK script with one
    Mavsdk and two connections: both arm, take off, land and disarm at the same time."""
    from mavsdk.asyncio import Mavsdk as AsyncMavsdk
    from mavsdk.asyncio import Configuration as AsyncConfiguration
    from mavsdk.asyncio import ComponentType as AsyncComponentType
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    speedup = 2.0
    ports = [free_port(), free_port()]
    for i, port in enumerate(ports):
        vehicles(instance=i, links=[f"udpout:127.0.0.1:{port}"], speedup=speedup,
                 params={"MIS_TAKEOFF_ALT": 3.0 + 2.0 * i})

    async def fly(system, expected_alt: float) -> float:
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        async for health in telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok and health.is_armable:
                break
        await action.arm()
        await action.takeoff()
        top = 0.0
        async for pos in telemetry.subscribe_position():
            top = max(top, pos.relative_altitude_m)
            if abs(pos.relative_altitude_m - expected_alt) < 0.3 and \
                    await telemetry.flight_mode() == FlightMode.HOLD:
                break
        await action.land()
        async for armed in telemetry.subscribe_armed():
            if not armed:
                break
        return top

    async def main() -> dict[int, float]:
        config = AsyncConfiguration.create_with_component_type(AsyncComponentType.GROUND_STATION)
        async with AsyncMavsdk(config) as m:
            for port in ports:
                await m.add_any_connection(f"udpin://0.0.0.0:{port}")
            systems = {}
            while len(systems) < 2:          # params.py's discovery loop, for two autopilots
                for system in await m.get_systems():
                    if await system.has_autopilot() and await system.is_connected():
                        systems[await system.get_system_id()] = system
                await asyncio.sleep(0.1)
            assert sorted(systems) == [1, 2]
            tops = await asyncio.gather(fly(systems[1], 3.0), fly(systems[2], 5.0))
        return dict(zip((1, 2), tops))

    t0 = time.monotonic()
    tops = asyncio.run(asyncio.wait_for(main(), timeout=120))
    assert tops[1] == pytest.approx(3.0, abs=0.5) and tops[2] == pytest.approx(5.0, abs=0.5), tops
    print(f"\ntwo vehicles flown in {time.monotonic() - t0:.1f} s wall at x{speedup:g}: {tops}")


# ============================================================================ failure plugin
def test_failure_plugin_follows_sys_failure_en(vehicles, free_port) -> None:
    """failure_injection.py's Failure.inject: refused while SYS_FAILURE_EN = 0, then motor OFF / OK accepted, an unsupported unit and a
    motor the quad does not have refused. --speedup 2."""
    from mavsdk.plugins.failure import Failure, FailureError, FailureResult, FailureType, FailureUnit

    port = free_port()
    vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=2.0)
    m, drone = _connect(port)
    try:
        param, telemetry = Param(drone), Telemetry(drone)
        _wait_ready(telemetry)
        assert param.get_param_int("SYS_FAILURE_EN") == 0
        with pytest.raises(FailureError) as err:
            Failure(drone).inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        # DISABLED once MAVSDK has read the param, DENIED by the vehicle if it has not yet
        assert err.value.result in (FailureResult.DISABLED, FailureResult.DENIED)
        param.set_param_int("SYS_FAILURE_EN", 1)
        failure = Failure(drone)
        failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 1)
        with pytest.raises(FailureError) as err:
            failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 9)    # a quad: motors 1..4
        assert err.value.result == FailureResult.DENIED
        with pytest.raises(FailureError) as err:
            failure.inject(FailureUnit.SENSOR_GPS, FailureType.GARBAGE, 0)
        assert err.value.result in (FailureResult.UNSUPPORTED, FailureResult.DENIED)
        assert telemetry.health_all_ok() is True
    finally:
        m.destroy()
