"""Mission protocol over MAVLink (ftcstack.mavlink.mission_protocol), driven like a ground station:
a pymavlink encoder (245/190) writes into a MemoryLink, the vehicle (SitlVehicle quad_x4 +
MavlinkEndpoint) is ticked in lockstep and its replies are parsed from the link.

Covers upload/download round trip with mission_type echoed, validation errors (the old mission
kept), clear all, a mission flown after COMMAND_LONG arm + MISSION_START (every item reached,
RTL lands and disarms), fence upload and a breach in flight, and re-request/timeout of a
missing item.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from ftcstack.config import load_airframe
from ftcstack.mavlink.endpoint import MavlinkEndpoint
from ftcstack.mavlink.links import MemoryLink
from ftcstack.mavlink.mission_protocol import MAX_RETRIES, RETRY_US
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import LandedState, NavState
from vehicles.base import WorldConfig

REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


class Gcs:
    """A ground station on a MemoryLink in lockstep with one vehicle (the endpoint is stepped
    by ``SitlVehicle.tick`` after the autopilot, as in ``ftcstack launch``)."""

    def __init__(self, seed: int = 1) -> None:
        self.sim = SitlVehicle(load_airframe("quad_x4"), WorldConfig(seed=seed))
        self.link = MemoryLink()
        self.ep: MavlinkEndpoint = self.sim.attach_mavlink([self.link])   # sim.tick() steps it
        self.mav = M.MAVLink(None, srcSystem=245, srcComponent=190)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.log: list = []          # (t_us, msg) of everything the vehicle sent

    @property
    def cmd(self):
        return self.sim.autopilot.commander

    def send(self, msg) -> None:
        self.link.inject(bytes(msg.pack(self.mav)))
        self.mav.seq = (self.mav.seq + 1) % 256

    def tick(self, n: int = 1) -> list:
        out = []
        for _ in range(n):
            self.sim.tick()
            for data in self.link.take():
                for m in self.parser.parse_buffer(data) or []:
                    out.append(m)
                    self.log.append((self.sim.now_us, m))
        assert self.ep.handler_errors == 0
        return out

    def wait_for(self, mtype: str, max_s: float = 2.0, pred=lambda m: True):
        for _ in range(int(max_s * 250)):
            for m in self.tick():
                if m.get_type() == mtype and pred(m):
                    return m
        raise AssertionError(f"no {mtype} within {max_s} s")

    def until(self, pred, max_s: float) -> None:
        for _ in range(int(max_s * 250)):
            self.tick()
            if pred():
                return
        raise AssertionError(f"condition not met within {max_s} s")

    def ready(self) -> None:
        self.until(lambda: self.sim.autopilot.estimator.origin_set
                   and self.sim.autopilot.status.prearm_ok, 20.0)

    def geo(self, north: float, east: float) -> tuple[int, int]:
        lat, lon, _ = self.sim.autopilot.estimator.ned_to_geodetic(np.array([north, east, 0.0]))
        return int(round(lat * 1e7)), int(round(lon * 1e7))

    def item(self, seq: int, command: int, north: float = 0.0, east: float = 0.0,
             alt: float = 10.0, frame: int = REL, params=(0.0, 0.0, 0.0, float("nan")),
             mission_type: int = 0, latlon: tuple[int, int] | None = None):
        x, y = latlon if latlon is not None else self.geo(north, east)
        return self.mav.mission_item_int_encode(1, 1, seq, frame, command, 0, 1, *params,
                                                x, y, alt, mission_type)

    def upload(self, items: list, mission_type: int = 0):
        """MAVSDK-style upload: count, then each requested item; returns the MISSION_ACK."""
        self.send(self.mav.mission_count_encode(1, 1, len(items), mission_type))
        while True:
            m = self.wait_for_any(("MISSION_REQUEST_INT", "MISSION_ACK"))
            assert m.target_system == 245 and m.target_component == 190
            assert m.mission_type == mission_type
            if m.get_type() == "MISSION_ACK":
                return m
            self.send(items[m.seq])

    def wait_for_any(self, types: tuple[str, ...], max_s: float = 2.0):
        for _ in range(int(max_s * 250)):
            for m in self.tick():
                if m.get_type() in types:
                    return m
        raise AssertionError(f"none of {types} within {max_s} s")

    def download(self, mission_type: int = 0) -> list:
        self.send(self.mav.mission_request_list_encode(1, 1, mission_type))
        count = self.wait_for("MISSION_COUNT")
        assert count.mission_type == mission_type and count.target_system == 245
        items = []
        for seq in range(count.count):
            self.send(self.mav.mission_request_int_encode(1, 1, seq, mission_type))
            it = self.wait_for("MISSION_ITEM_INT")
            assert it.seq == seq and it.mission_type == mission_type
            items.append(it)
        self.send(self.mav.mission_ack_encode(1, 1, M.MAV_MISSION_ACCEPTED, mission_type))
        return items

    def command(self, command: int, *p: float) -> int:
        params = list(p) + [0.0] * (7 - len(p))
        self.send(self.mav.command_long_encode(1, 1, command, 0, *params))
        ack = self.wait_for("COMMAND_ACK", pred=lambda m: m.command == command)
        return ack.result


def statustexts(g: Gcs) -> list[str]:
    """STATUSTEXTs the vehicle sent; chunks of one long text (same id != 0) joined."""
    out: list[str] = []
    slot: dict[int, int] = {}
    for _, m in g.log:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id == 0:
            out.append(m.text)
        elif m.id in slot:
            out[slot[m.id]] += m.text
        else:
            slot[m.id] = len(out)
            out.append(m.text)
    return out


FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")


def same(a, b) -> bool:
    for f in FIELDS:
        u, v = getattr(a, f), getattr(b, f)
        if isinstance(u, float) and math.isnan(u):
            if not math.isnan(v):
                return False
        elif u != v:
            return False
    return True


def square(g: Gcs, side: float = 10.0, alt: float = 10.0) -> list:
    """4 waypoints (hold 0.5 s at the first, yaw 90 deg at the second) + RTL."""
    wps = [(side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    items = [g.item(0, M.MAV_CMD_NAV_WAYPOINT, *wps[0], alt, params=(0.5, 1.0, 0.0, float("nan"))),
             g.item(1, M.MAV_CMD_NAV_WAYPOINT, *wps[1], alt, params=(0.0, 1.0, 0.0, 90.0)),
             g.item(2, M.MAV_CMD_NAV_WAYPOINT, *wps[2], alt),
             g.item(3, M.MAV_CMD_NAV_WAYPOINT, *wps[3], alt),
             g.mav.mission_item_int_encode(1, 1, 4, M.MAV_FRAME_MISSION,
                                           M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 1,
                                           0, 0, 0, 0, 0, 0, 0, 0)]
    return items


@pytest.fixture()
def gcs() -> Gcs:
    g = Gcs()
    g.ready()
    return g


def test_upload_download_round_trip(gcs: Gcs) -> None:
    g = gcs
    items = square(g)
    ack = g.upload(items)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == M.MAV_MISSION_TYPE_MISSION
    back = g.download()
    assert len(back) == 5 and all(same(a, b) for a, b in zip(items, back))
    # the commander got the same mission in local NED (relative altitude above home)
    mission = g.cmd.mission
    assert [m.kind for m in mission] == ["waypoint"] * 4 + ["rtl"]
    home_d = g.cmd.home_ned_m[2]
    for m, (n, e) in zip(mission, [(10, 0), (10, 10), (0, 10), (0, 0)]):
        assert abs(m.pos_ned_m[0] - n) < 0.02 and abs(m.pos_ned_m[1] - e) < 0.02
        assert abs(m.pos_ned_m[2] - (home_d - 10.0)) < 1e-6
    assert mission[0].hold_s == 0.5 and math.isnan(mission[0].yaw_rad)
    assert abs(mission[1].yaw_rad - math.pi / 2) < 1e-9
    # a fence and rally points go to stores of their own; the mission is untouched
    fence = [g.item(k, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, n, e, 0.0,
                    params=(4.0, 0, 0, 0), mission_type=1)
             for k, (n, e) in enumerate([(-30, -30), (30, -30), (30, 30), (-30, 30)])]
    assert g.upload(fence, mission_type=1).type == M.MAV_MISSION_ACCEPTED
    rally = [g.item(0, M.MAV_CMD_NAV_RALLY_POINT, 5.0, 5.0, 0.0, params=(0, 0, 0, 0), mission_type=2)]
    ack = g.upload(rally, mission_type=2)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 2
    assert all(same(a, b) for a, b in zip(fence, g.download(1)))
    assert len(g.download(2)) == 1 and len(g.download(0)) == 5
    # MISSION_CURRENT: 5 items, not started; MISSION_SET_CURRENT answered with the new seq
    cur = g.ep.services["missions"].current_message()
    assert (cur.seq, cur.total, cur.mission_state) == (0, 5, M.MISSION_STATE_NOT_STARTED)
    g.send(g.mav.mission_set_current_encode(1, 1, 2))
    assert g.wait_for("MISSION_CURRENT").seq == 2


def test_legacy_mission_item_upload_and_download(gcs: Gcs) -> None:
    g = gcs
    lat, lon = g.geo(20.0, -5.0)
    g.send(g.mav.mission_count_encode(1, 1, 1, 0))
    req = g.wait_for("MISSION_REQUEST_INT")
    assert req.seq == 0
    g.send(g.mav.mission_item_encode(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                     M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, float("nan"),
                                     lat * 1e-7, lon * 1e-7, 15.0, 0))
    assert g.wait_for("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    pos = g.cmd.mission[0].pos_ned_m        # float32 lat/lon: ~0.2 m resolution at 47 deg
    assert abs(pos[0] - 20.0) < 0.25 and abs(pos[1] + 5.0) < 0.25
    g.send(g.mav.mission_request_encode(1, 1, 0, 0))
    it = g.wait_for("MISSION_ITEM")                # the same float32 values come back
    assert it.x == np.float32(lat * 1e-7) and it.y == np.float32(lon * 1e-7) and it.z == 15.0


def test_invalid_items_keep_old_mission(gcs: Gcs) -> None:
    g = gcs
    good = square(g)
    assert g.upload(good).type == M.MAV_MISSION_ACCEPTED
    old = list(g.cmd.mission)
    wp = M.MAV_CMD_NAV_WAYPOINT
    cases = {
        M.MAV_MISSION_UNSUPPORTED: g.item(1, M.MAV_CMD_NAV_SPLINE_WAYPOINT, 5, 5),
        M.MAV_MISSION_UNSUPPORTED_FRAME: g.item(1, wp, 5, 5, frame=M.MAV_FRAME_LOCAL_NED),
        M.MAV_MISSION_INVALID_PARAM5_X: g.item(1, wp, latlon=(910_000_000, 85_000_000)),
        M.MAV_MISSION_INVALID_PARAM6_Y: g.item(1, wp, latlon=(473_977_420, 1_810_000_000)),
        M.MAV_MISSION_INVALID_PARAM7: g.item(1, wp, 5, 5, alt=float("nan")),
        M.MAV_MISSION_INVALID_PARAM1: g.item(1, wp, 5, 5, params=(-1.0, 0, 0, 0)),
        M.MAV_MISSION_INVALID_PARAM2: g.item(1, M.MAV_CMD_DO_CHANGE_SPEED, frame=M.MAV_FRAME_MISSION,
                                             params=(1.0, 80.0, -1.0, 0.0)),
    }
    for expected, bad in cases.items():
        items = [g.item(0, wp, 1, 1), bad, g.item(2, wp, 2, 2)]
        ack = g.upload(items)
        assert ack.type == expected, (expected, ack)
        assert g.cmd.mission == old
        assert all(same(a, b) for a, b in zip(good, g.download()))
    # a wrong sequence number ends the upload
    g.send(g.mav.mission_count_encode(1, 1, 3, 0))
    assert g.wait_for("MISSION_REQUEST_INT").seq == 0
    g.send(g.item(2, wp, 3, 3))
    ack = g.wait_for("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE and g.cmd.mission == old
    texts = statustexts(g)
    assert any("rejected" in t and "kept" in t for t in texts)


def test_upload_denied_without_ekf_origin() -> None:
    g = Gcs()
    g.tick(5)
    assert not g.sim.autopilot.estimator.origin_set
    g.send(g.mav.mission_count_encode(1, 1, 2, 0))
    ack = g.wait_for("MISSION_ACK", max_s=0.1)
    assert ack.type == M.MAV_MISSION_DENIED and g.cmd.mission == []


def test_clear_all_per_type(gcs: Gcs) -> None:
    g = gcs
    assert g.upload(square(g)).type == M.MAV_MISSION_ACCEPTED
    circle = [g.item(0, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 0, 0, params=(50.0, 0, 0, 0),
                     mission_type=1)]
    assert g.upload(circle, mission_type=1).type == M.MAV_MISSION_ACCEPTED
    g.send(g.mav.mission_clear_all_encode(1, 1, 0))
    ack = g.wait_for("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    assert g.cmd.mission == [] and g.download(0) == []
    assert len(g.download(1)) == 1                   # the fence is another store
    cur = g.ep.services["missions"].current_message()
    assert cur.mission_state == M.MISSION_STATE_NO_MISSION and cur.total == 0xFFFF
    g.send(g.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_ALL))
    assert g.wait_for("MISSION_ACK").mission_type == M.MAV_MISSION_TYPE_ALL
    assert g.download(1) == []
    # an empty upload (count 0) clears too
    assert g.upload(square(g)).type == M.MAV_MISSION_ACCEPTED
    assert g.upload([]).type == M.MAV_MISSION_ACCEPTED and g.cmd.mission == []


def test_mission_flown_every_item_reached_rtl_lands(gcs: Gcs) -> None:
    g = gcs
    g.ep.params.set("RTL_RETURN_ALT", 10.0)
    items = square(g)
    assert g.upload(items).type == M.MAV_MISSION_ACCEPTED
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
    assert g.command(M.MAV_CMD_MISSION_START, 0.0, 0.0) == M.MAV_RESULT_ACCEPTED
    t0 = g.sim.now_us
    track = []
    g.until(lambda: (track.append(g.sim.plant.truth().pos_ned_m.copy()) or True)
            and not g.cmd.armed, 120.0)
    reached = [m.seq for t, m in g.log if t > t0 and m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [0, 1, 2, 3, 4]
    currents = [m for t, m in g.log if t > t0 and m.get_type() == "MISSION_CURRENT"]
    seqs = sorted({m.seq for m in currents})
    assert seqs == [0, 1, 2, 3, 4] and all(m.total == 5 for m in currents)
    assert any(m.mission_state == M.MISSION_STATE_ACTIVE for m in currents)
    assert currents[-1].mission_state == M.MISSION_STATE_COMPLETE
    track = np.array(track)
    home = g.cmd.home_ned_m
    for n, e in [(10, 0), (10, 10), (0, 10)]:
        d = np.hypot(track[:, 0] - home[0] - n, track[:, 1] - home[1] - e)
        assert d.min() < 1.0, (n, e, d.min())
    assert np.min(track[:, 2] - home[2]) < -9.0             # flew at 10 m
    end = track[-1] - home
    assert math.hypot(end[0], end[1]) < 1.0 and abs(end[2]) < 0.3   # landed at home
    texts = statustexts(g)
    assert "Disarmed" in texts


def test_fence_polygon_breach_in_flight(gcs: Gcs) -> None:
    g = gcs
    ms = g.ep.services["missions"]
    corners = [(-15, -15), (15, -15), (15, 15), (-15, 15)]
    fence = [g.item(k, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, n, e, 0.0,
                    params=(4.0, 0, 0, 0), mission_type=1) for k, (n, e) in enumerate(corners)]
    fence.append(g.item(4, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, -8.0, 8.0, 0.0,
                        params=(3.0, 0, 0, 0), mission_type=1))
    ack = g.upload(fence, mission_type=1)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 1
    home = g.cmd.home_ned_m
    assert not ms.fence_violated(home)
    assert ms.fence_violated(home + np.array([16.0, 0.0, 0.0]))
    assert ms.fence_violated(home + np.array([0.0, -15.5, 0.0]))
    assert ms.fence_violated(home + np.array([-8.0, 9.0, 0.0]))      # in the exclusion circle
    assert not ms.fence_violated(home + np.array([-8.0, 12.0, 0.0]))
    # a vertex count that does not match the vertices sent is refused, the fence kept
    bad = [g.item(k, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, n, e, 0.0,
                  params=(4.0, 0, 0, 0), mission_type=1) for k, (n, e) in enumerate(corners[:3])]
    assert g.upload(bad, mission_type=1).type == M.MAV_MISSION_INVALID_PARAM1
    assert len(g.download(1)) == 5
    # fly out of it: GF_ACTION 2 = Hold
    g.ep.params.set("GF_ACTION", 2)
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
    assert g.command(M.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 7) == M.MAV_RESULT_ACCEPTED
    g.until(lambda: g.cmd.nav_state == NavState.AUTO_LOITER and g.cmd.landed_state == LandedState.IN_AIR, 30.0)
    lat, lon = g.geo(40.0, 0.0)
    g.send(g.mav.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                    M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, float("nan"),
                                    lat, lon, float("nan")))
    assert g.wait_for("COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    north = []
    g.until(lambda: g.cmd.fence_breached, 20.0)
    g.until(lambda: north.append(g.sim.plant.truth().pos_ned_m[0] - home[0]) or len(north) > 1500, 7.0)
    texts = statustexts(g)
    assert any(t.startswith("Geofence breached") for t in texts)
    assert g.cmd.nav_state == NavState.AUTO_LOITER            # held, not gone on to 40 m
    assert 15.0 < max(north) < 25.0 and abs(north[-1] - north[-250]) < 0.3
    health = [m for _, m in g.log if m.get_type() == "SYS_STATUS"][-1]
    assert not health.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE


def test_missing_item_rerequested_then_timeout(gcs: Gcs) -> None:
    g = gcs
    assert g.upload(square(g)).type == M.MAV_MISSION_ACCEPTED
    old = list(g.cmd.mission)
    items = [g.item(k, M.MAV_CMD_NAV_WAYPOINT, 3.0 * k, 0) for k in range(3)]
    g.send(g.mav.mission_count_encode(1, 1, 3, 0))
    assert g.wait_for("MISSION_REQUEST_INT").seq == 0
    g.send(items[0])
    r1 = g.wait_for("MISSION_REQUEST_INT")
    t1 = g.sim.now_us
    assert r1.seq == 1
    # the item is "lost": the vehicle asks again after RETRY_US of vehicle time
    again = g.wait_for("MISSION_REQUEST_INT", max_s=1.0)
    dt = g.sim.now_us - t1
    assert again.seq == 1 and RETRY_US <= dt <= RETRY_US + 2 * g.sim.tick_us, dt
    # a duplicate of item 0 (our request lost, the GCS resends) is answered by the request again
    g.send(items[0])
    assert g.wait_for("MISSION_REQUEST_INT", max_s=0.1).seq == 1
    g.send(items[1])
    assert g.wait_for("MISSION_REQUEST_INT").seq == 2
    g.send(items[2])
    assert g.wait_for("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert len(g.cmd.mission) == 3
    # the final ACK is resent if the last item comes again
    g.send(items[2])
    assert g.wait_for("MISSION_ACK", max_s=0.1).type == M.MAV_MISSION_ACCEPTED
    # a GCS that goes silent: MAX_RETRIES re-requests, then the upload is cancelled
    new = list(g.cmd.mission)
    assert new != old
    g.send(g.mav.mission_count_encode(1, 1, 2, 0))
    t0 = g.sim.now_us
    msgs = []
    ack = None
    for _ in range(int((MAX_RETRIES + 3) * RETRY_US / g.sim.tick_us)):
        for m in g.tick():
            if m.get_type() == "MISSION_REQUEST_INT":
                msgs.append(m)
            elif m.get_type() == "MISSION_ACK":
                ack = m
        if ack is not None:
            break
    assert ack is not None and ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert len(msgs) == 1 + MAX_RETRIES and all(m.seq == 0 for m in msgs)
    assert (g.sim.now_us - t0) >= (MAX_RETRIES + 1) * RETRY_US
    assert g.cmd.mission == new and not g.ep.services["missions"].upload_in_progress


def test_new_upload_while_flying_mission_restarts_from_item_0(gcs: Gcs) -> None:
    g = gcs
    assert g.upload(square(g)).type == M.MAV_MISSION_ACCEPTED
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
    assert g.command(M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
    g.until(lambda: g.cmd.mission_seq == 1 and g.cmd.landed_state == LandedState.IN_AIR, 40.0)
    t0 = g.sim.now_us
    new = [g.item(0, M.MAV_CMD_NAV_WAYPOINT, -6.0, -6.0, 8.0),
           g.item(1, M.MAV_CMD_NAV_LAND, 0, 0, 0, latlon=(0, 0))]
    assert g.upload(new).type == M.MAV_MISSION_ACCEPTED
    assert g.cmd.nav_state == NavState.AUTO_MISSION and g.cmd.mission_seq == 0
    assert [m.kind for m in g.cmd.mission] == ["waypoint", "land"]
    g.until(lambda: not g.cmd.armed, 60.0)
    reached = [m.seq for t, m in g.log if t > t0 and m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [0, 1]
    end = g.sim.plant.truth().pos_ned_m - g.cmd.home_ned_m
    assert abs(end[0] + 6.0) < 1.0 and abs(end[1] + 6.0) < 1.0 and abs(end[2]) < 0.3


def test_stored_mission_and_fence_survive_a_stack_reboot(gcs: Gcs) -> None:
    g = gcs
    assert g.upload(square(g)).type == M.MAV_MISSION_ACCEPTED
    circle = [g.item(0, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 0, 0, params=(5.0, 0, 0, 0),
                     mission_type=1)]
    assert g.upload(circle, mission_type=1).type == M.MAV_MISSION_ACCEPTED
    old_cmd = g.cmd
    assert g.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0) == M.MAV_RESULT_ACCEPTED
    g.tick(2)
    assert g.cmd is not old_cmd and g.cmd.mission == []
    g.until(lambda: g.sim.autopilot.estimator.origin_set and len(g.cmd.mission) == 5, 20.0)
    assert [m.kind for m in g.cmd.mission] == ["waypoint"] * 4 + ["rtl"]
    assert g.cmd.fence_check is not None
    assert g.cmd.fence_check(g.cmd.home_ned_m + np.array([6.0, 0.0, 0.0]))
    assert len(g.download()) == 5


def test_item_kinds_converted_to_local_ned(gcs: Gcs) -> None:
    g = gcs
    home_amsl = g.ep.home_alt_amsl()
    home_d = g.cmd.home_ned_m[2]
    nan = float("nan")
    items = [g.item(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 12.0, latlon=(0, 0), params=(0, 0, 0, nan)),
             g.mav.mission_item_int_encode(1, 1, 1, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED,
                                           0, 1, 1.0, 3.5, -1.0, 0, 0, 0, 0, 0),
             g.item(2, M.MAV_CMD_NAV_LOITER_TIME, 5.0, -4.0, home_amsl + 12.0,
                    frame=M.MAV_FRAME_GLOBAL_INT, params=(3.0, 0, 0, 0)),
             g.item(3, M.MAV_CMD_NAV_LAND, 0, 0, 0, latlon=(0, 0))]
    assert g.upload(items).type == M.MAV_MISSION_ACCEPTED
    takeoff, speed, loiter, land = g.cmd.mission
    assert takeoff.kind == "takeoff" and abs(takeoff.pos_ned_m[2] - (home_d - 12.0)) < 1e-6
    assert math.isnan(takeoff.pos_ned_m[0]) and math.isnan(takeoff.pos_ned_m[1])
    assert speed.kind == "speed" and speed.speed_m_s == 3.5
    assert loiter.kind == "loiter_time" and loiter.hold_s == 3.0
    assert abs(loiter.pos_ned_m[0] - 5.0) < 0.02 and abs(loiter.pos_ned_m[1] + 4.0) < 0.02
    assert abs(loiter.pos_ned_m[2] - (home_d - 12.0)) < 1e-3       # AMSL frame, same height
    assert land.kind == "land" and all(math.isnan(v) for v in land.pos_ned_m)
