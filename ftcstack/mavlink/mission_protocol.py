"""The MAVLink mission protocol (vehicle side), PX4 semantics.

* Upload: ``MISSION_COUNT`` -> ``MISSION_REQUEST_INT(seq)`` ... ``MISSION_ITEM_INT`` (or the
  legacy float ``MISSION_ITEM``) -> ``MISSION_ACK``; ``mission_type`` echoed everywhere. A
  missing item is re-requested after ``RETRY_US`` of vehicle time, at most ``MAX_RETRIES`` times,
  then the upload is abandoned with ``MISSION_ACK(MAV_MISSION_OPERATION_CANCELLED)``. A duplicate
  of the previous item (the GCS missed our request) is answered with the request again; any other
  wrong ``seq`` ends the upload with ``MAV_MISSION_INVALID_SEQUENCE``. After the final ACK a resent
  last item gets the same ACK again (the ACK was lost).
* Download: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT``; ``MISSION_REQUEST_INT`` ->
  ``MISSION_ITEM_INT``, ``MISSION_REQUEST`` -> ``MISSION_ITEM`` (stateless: several GCS may
  download at once). Items come back exactly as uploaded (legacy float uploads are stored in the
  INT form, lat/lon quantised to 1e-7 deg).
* ``MISSION_CLEAR_ALL`` per type (``MAV_MISSION_TYPE_ALL`` clears the three), ``MISSION_SET_CURRENT``
  (-> :meth:`Commander.set_current_mission_item`, answered by ``MISSION_CURRENT``).
* While flying: ``MISSION_ITEM_REACHED`` for every seq the commander appends to
  ``commander.reached``, and ``MISSION_CURRENT`` whenever (seq, total, state, mode) changes.

Mission, fence and rally items are three separate stores. A mission is validated item by item
(unsupported command, frame, parameters, sequence; no EKF origin -> DENIED); on any error the
old mission is kept. Mission items map one-to-one onto the commander's
:class:`~ftcstack.commander.MissionItem` list (so commander indices are MAVLink seqs), placed
by :mod:`ftcstack.mavlink.mission_items`.

A new mission uploaded while the vehicle flies a mission replaces it and the vehicle continues
with the new mission **from item 0** (from where its setpoint is now), like a fresh start: the
old seq may mean nothing in the new plan. Clearing the mission while flying it switches to Hold.

The uploaded fence (:class:`~ftcstack.mavlink.mission_items.FenceZones`) is installed as the
commander's fence check (:meth:`MissionServer.fence_violated`). Rally points
(``NAV_RALLY_POINT``) are stored and returned. The server is a service of the multirotor's
link: it reads the vehicle only through its
:class:`~ftcstack.mavlink.vehicle_view.MultirotorView` and MIS_TAKEOFF_ALT through its
:class:`~ftcstack.params.ParamStage` settings.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.mission_items import (
    ACCEPTED,
    FENCE,
    GLOBAL_FRAMES,
    MISSION,
    TYPE_ALL,
    TYPE_NAMES,
    TYPES,
    FenceZones,
    RawItem,
    Upload,
    check_item,
    to_commander,
)
from ftcstack.mavlink.vehicle_view import MultirotorView
from ftcstack.mavlink.wire import Builder, LinkContext, LinkState
from ftcstack.params import ParamStage
from ftcstack.topics import LandedState, NavState

RETRY_US = 500_000          # re-request a missing item after this much vehicle time
MAX_RETRIES = 5             # then give up (MAVSDK itself gives up after ~5 resends)
MAX_ITEMS = 1000            # per store (MAV_MISSION_NO_SPACE above)
NO_MISSION_TOTAL = 0xFFFF   # MISSION_CURRENT.total when there is no mission (MAVLink spec)


@dataclass(frozen=True)
class MissionSettings:
    """What the mission server derives from the parameters."""

    takeoff_alt_m: float          # MIS_TAKEOFF_ALT: a takeoff item without altitude climbs this


def _int_coord(v: float) -> int:
    return int(round(v * 1e7))


class MissionServer(ParamStage):
    """Mission, fence and rally stores of one vehicle and the protocol that fills them (a
    :class:`~ftcstack.mavlink.wire.Service` of the multirotor's link)."""

    name = "missions"
    PARAMS = ("MIS_TAKEOFF_ALT",)
    settings: MissionSettings

    HANDLED: tuple[str, ...] = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                                "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST",
                                "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT")

    def __init__(self, endpoint: LinkContext[MultirotorView]) -> None:
        self.ep = endpoint
        self.view = endpoint.view
        self.configure(endpoint.view.params)
        self.stores: dict[int, list[RawItem]] = {t: [] for t in TYPES}
        self._upload: Upload | None = None
        #: (sender, mission_type, count, result) of the last finished upload (ACK resend)
        self._last_done: tuple[tuple[int, int], int, int, int] | None = None
        self._last_current: tuple[int, int, int, int] | None = None
        self._was_active = False
        self._started = False
        self._fence_zones: FenceZones | None = None   # NED, placed lazily
        self.uploads_ok = 0
        self.uploads_failed = 0
        self._handlers = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
        }
        self._boot = -1
        self._reload_mission = False
        self._bind_stack()

    # ------------------------------------------------------------------ service
    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = MissionSettings(float(params["MIS_TAKEOFF_ALT"]))

    def param_stage(self) -> ParamStage:
        return self

    def handlers(self) -> Mapping[str, Callable[[Any, LinkState], None]]:
        return self._handlers

    def builders(self) -> Mapping[int, Builder]:
        return {M.MAVLINK_MSG_ID_MISSION_CURRENT: lambda ep: self.current_message()}

    # ------------------------------------------------------------------ public
    @property
    def upload_in_progress(self) -> bool:
        return self._upload is not None

    def items(self, mission_type: int = MISSION) -> list[RawItem]:
        """The stored items of one type, as uploaded."""
        return list(self.stores[mission_type])

    def step(self, now_us: int) -> None:
        """Per tick: upload timeouts/retries, MISSION_ITEM_REACHED, MISSION_CURRENT on change."""
        if self.view.boot_number != self._boot:
            self._bind_stack()                       # the stack was rebooted
        if self._reload_mission and self.view.has_origin():
            self._reload_mission = False
            result, why = self._store(MISSION, self.stores[MISSION])
            if result != ACCEPTED:
                self.ep.statustext(f"Stored mission not restored: {why}", M.MAV_SEVERITY_WARNING)
        up = self._upload
        if up is not None and now_us - up.last_request_us >= RETRY_US:
            if up.retries >= MAX_RETRIES:
                self._fail(up, M.MAV_MISSION_OPERATION_CANCELLED,
                           f"{TYPE_NAMES[up.mission_type]} upload timed out waiting for item "
                           f"{len(up.items)}")
            else:
                up.retries += 1
                self._request(up)
        for seq in self.view.take_reached():
            self.ep.send(self.ep.mav.mission_item_reached_encode(seq))
        st = self.view.flight_state()
        active = st.nav_state == NavState.AUTO_MISSION and st.armed \
            and st.landed_state != LandedState.ON_GROUND
        if active:
            self._started = True
        elif self._was_active and not st.armed:
            self._started = False            # landed and disarmed: the next start is fresh
        self._was_active = active
        key = self._current_fields()
        if key != self._last_current:
            self._last_current = key
            self.ep.send(self.ep.mav.mission_current_encode(*key))

    def current_message(self) -> Any:
        """MISSION_CURRENT (seq, total, mission_state, mission_mode) of the flown mission."""
        return self.ep.mav.mission_current_encode(*self._current_fields())

    def fence_violated(self, pos_ned: Sequence[float]) -> bool:
        """True outside all inclusion zones (when there is any) or inside an exclusion zone
        (horizontal position, local NED); the zones are placed once the EKF has its origin."""
        zones = self._fence_zones
        if zones is None:
            if not self.stores[FENCE] or not self.view.has_origin():
                return False                 # no fence, or cannot place it yet
            zones = self._fence_zones = FenceZones.place(self.stores[FENCE], self.view)
        return zones.violated(float(pos_ned[0]), float(pos_ned[1]))

    # ------------------------------------------------------------------ helpers
    def _bind_stack(self) -> None:
        """Install the fence check on the (new) stack; after a stack reboot the stored mission
        is given to the new commander once its EKF has an origin (like PX4, missions survive a
        reboot)."""
        self.view.set_fence_check(self.fence_violated)
        self._reload_mission = self._boot >= 0 and bool(self.stores[MISSION])
        self._boot = self.view.boot_number
        self._fence_zones = None
        self._started = False
        self._was_active = False

    def _send_to(self, ls: Any, msg: Any) -> None:
        self.ep.send(msg, ls)

    def _ack(self, ls: Any, sender: tuple[int, int], result: int, mission_type: int) -> None:
        self._send_to(ls, self.ep.mav.mission_ack_encode(sender[0], sender[1], result, mission_type))

    def _request(self, up: Upload) -> None:
        self._send_to(up.ls, self.ep.mav.mission_request_int_encode(
            up.sender[0], up.sender[1], len(up.items), up.mission_type))
        up.last_request_us = self.ep.now_us

    def _fail(self, up: Upload, result: int, why: str) -> None:
        self._ack(up.ls, up.sender, result, up.mission_type)
        self._last_done = (up.sender, up.mission_type, up.count, result)
        self._upload = None
        self.uploads_failed += 1
        self.ep.statustext(f"{why}; old {TYPE_NAMES[up.mission_type].lower()} kept",
                           M.MAV_SEVERITY_WARNING)

    def _current_fields(self) -> tuple[int, int, int, int]:
        st = self.view.flight_state()
        total = st.mission_count
        mode = 1 if st.nav_state == NavState.AUTO_MISSION else 2   # 1 in mission mode, 2 suspended
        if total == 0:
            return 0, NO_MISSION_TOTAL, M.MISSION_STATE_NO_MISSION, mode
        seq = min(max(st.mission_seq, 0), total - 1)
        if st.mission_finished:
            state = M.MISSION_STATE_COMPLETE
        elif st.nav_state == NavState.AUTO_MISSION and st.armed \
                and st.landed_state != LandedState.ON_GROUND:
            state = M.MISSION_STATE_ACTIVE
        elif self._started:
            state = M.MISSION_STATE_PAUSED
        else:
            state = M.MISSION_STATE_NOT_STARTED
        return seq, total, state, mode

    # ------------------------------------------------------------------ upload
    def _on_count(self, msg: Any, ls: Any) -> None:
        mtype = int(msg.mission_type)
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in TYPES:
            self._ack(ls, sender, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        up = self._upload
        if up is not None and up.sender != sender:
            self._ack(ls, sender, M.MAV_MISSION_DENIED, mtype)
            self.ep.statustext("Mission upload denied: another transfer in progress",
                               M.MAV_SEVERITY_WARNING)
            return
        count = int(msg.count)
        if count > MAX_ITEMS:
            self._upload = None
            self._ack(ls, sender, M.MAV_MISSION_NO_SPACE, mtype)
            self.ep.statustext(f"{TYPE_NAMES[mtype]} upload denied: {count} items, at most "
                               f"{MAX_ITEMS}", M.MAV_SEVERITY_WARNING)
            return
        if count == 0:                      # an empty upload clears (PX4)
            self._upload = None
            self._store(mtype, [])
            self._last_done = (sender, mtype, 0, ACCEPTED)
            self._ack(ls, sender, ACCEPTED, mtype)
            return
        if mtype == MISSION and not self.view.has_origin():
            self._upload = None
            self._ack(ls, sender, M.MAV_MISSION_DENIED, mtype)
            self.ep.statustext("Mission upload denied: no position fix (EKF origin) yet",
                               M.MAV_SEVERITY_WARNING)
            return
        # a new count from the same sender restarts its upload (MAVSDK resends the count)
        self._upload = Upload(mtype, count, sender, ls)
        self._request(self._upload)

    def _on_item(self, msg: Any, ls: Any) -> None:
        mtype = int(msg.mission_type)
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = int(msg.seq)
        up = self._upload
        if up is None or up.sender != sender or up.mission_type != mtype:
            last = self._last_done
            if up is None and last is not None and last[0] == sender and last[1] == mtype \
                    and seq == last[2] - 1:
                self._ack(ls, sender, last[3], mtype)     # our final ACK was lost
            return
        up.ls = ls
        expected = len(up.items)
        if seq == expected - 1:                        # duplicate: our request was lost
            self._request(up)
            return
        if seq != expected:
            self._fail(up, M.MAV_MISSION_INVALID_SEQUENCE,
                       f"{TYPE_NAMES[mtype]} upload: item {seq} received, {expected} expected")
            return
        legacy = msg.get_type() == "MISSION_ITEM"
        frame, command = int(msg.frame), int(msg.command)
        if legacy:
            lat, lon = float(msg.x), float(msg.y)
        else:
            lat, lon = msg.x * 1e-7, msg.y * 1e-7
        result, why = check_item(up, frame, command, msg, lat, lon, self.view.home_alt_amsl())
        if result != ACCEPTED:
            self._fail(up, result, f"{TYPE_NAMES[mtype]} item {seq} rejected: {why}")
            return
        if legacy:
            x, y = (_int_coord(lat), _int_coord(lon)) if frame in GLOBAL_FRAMES else \
                (int(lat) if math.isfinite(lat) else 0, int(lon) if math.isfinite(lon) else 0)
        else:
            x, y = int(msg.x), int(msg.y)
        up.items.append(RawItem(seq, frame, command, int(msg.current), int(msg.autocontinue),
                                float(msg.param1), float(msg.param2), float(msg.param3),
                                float(msg.param4), x, y, float(msg.z)))
        up.retries = 0
        if len(up.items) < up.count:
            self._request(up)
            return
        # complete
        if up.poly_left:
            self._fail(up, M.MAV_MISSION_INVALID_PARAM1,
                       f"Fence polygon incomplete: {up.poly_left} vertices missing")
            return
        result, why = self._store(mtype, up.items)
        if result != ACCEPTED:
            self._fail(up, result, f"{TYPE_NAMES[mtype]} upload rejected: {why}")
            return
        self._upload = None
        self._last_done = (sender, mtype, up.count, ACCEPTED)
        self.uploads_ok += 1
        self._ack(ls, sender, ACCEPTED, mtype)

    def _store(self, mtype: int, items: list[RawItem]) -> tuple[int, str]:
        """Replace one store (and, for the mission, the commander's); the old one stays on error."""
        if mtype == MISSION:
            v = self.view
            if items:
                try:
                    converted = [to_commander(it, v, self.settings.takeoff_alt_m) for it in items]
                except RuntimeError as err:          # EKF origin lost meanwhile
                    return M.MAV_MISSION_DENIED, str(err)
                except (ValueError, OverflowError, ZeroDivisionError) as err:
                    return M.MAV_MISSION_ERROR, str(err)
            else:
                converted = []
            st = v.flight_state()
            flying_mission = st.nav_state == NavState.AUTO_MISSION and st.armed \
                and st.landed_state == LandedState.IN_AIR
            v.set_mission(converted)
            self._started = False
            if flying_mission:
                if converted:
                    v.start_mission(0)           # continue with the new mission from item 0
                    self._started = True
                else:
                    v.hold()
        elif mtype == FENCE:
            self._fence_zones = None
        self.stores[mtype] = list(items)
        return ACCEPTED, ""

    # ------------------------------------------------------------------ download
    def _on_request_list(self, msg: Any, ls: Any) -> None:
        mtype = int(msg.mission_type)
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in TYPES:
            self._ack(ls, sender, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        self._send_to(ls, self.ep.mav.mission_count_encode(sender[0], sender[1],
                                                           len(self.stores[mtype]), mtype))

    def _on_request(self, msg: Any, ls: Any) -> None:
        mtype = int(msg.mission_type)
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in TYPES:
            self._ack(ls, sender, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        store = self.stores[mtype]
        seq = int(msg.seq)
        if seq >= len(store):
            self._ack(ls, sender, M.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = store[seq]
        mav = self.ep.mav
        if msg.get_type() == "MISSION_REQUEST_INT":
            out = mav.mission_item_int_encode(sender[0], sender[1], seq, it.frame, it.command,
                                              it.current, it.autocontinue, it.param1, it.param2,
                                              it.param3, it.param4, it.x, it.y, it.z, mtype)
        else:
            glob = it.frame in GLOBAL_FRAMES
            x = it.lat_deg if glob else float(it.x)
            y = it.lon_deg if glob else float(it.y)
            out = mav.mission_item_encode(sender[0], sender[1], seq, it.frame, it.command,
                                          it.current, it.autocontinue, it.param1, it.param2,
                                          it.param3, it.param4, x, y, it.z, mtype)
        self._send_to(ls, out)

    def _on_ack(self, msg: Any, ls: Any) -> None:
        """The end of a download (nothing to do), or a GCS cancelling its upload."""
        up = self._upload
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if up is not None and up.sender == sender \
                and int(msg.mission_type) == up.mission_type:
            self._upload = None
            self.uploads_failed += 1

    # ------------------------------------------------------------------ clear / current
    def _on_clear_all(self, msg: Any, ls: Any) -> None:
        mtype = int(msg.mission_type)
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == TYPE_ALL:
            for t in TYPES:
                self._store(t, [])
        elif mtype in TYPES:
            self._store(mtype, [])
        else:
            self._ack(ls, sender, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        self._ack(ls, sender, ACCEPTED, mtype)

    def set_current(self, seq: int) -> tuple[bool, str]:
        """Make ``seq`` the current mission item (flying a mission: fly to it now)."""
        return self.view.set_current_mission_item(int(seq))

    def _on_set_current(self, msg: Any, ls: Any) -> None:
        ok, why = self.set_current(msg.seq)
        if not ok:
            self.ep.statustext(why or f"Set current: no mission item {msg.seq}", M.MAV_SEVERITY_WARNING)
        # MAVSDK waits for a MISSION_CURRENT with the new seq: send it now
        self._last_current = self._current_fields()
        self.ep.send(self.ep.mav.mission_current_encode(*self._last_current))
