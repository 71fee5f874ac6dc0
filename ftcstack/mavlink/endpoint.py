"""The MAVLink endpoint of one vehicle: a PX4 SITL look-alike (MAVLink 2, common dialect).

One core for every vehicle kind; a :class:`~ftcstack.mavlink.wire.VehicleProfile` supplies the
kind's view adapter, MAV_CMD table, extra messages, streams (default rates) and message
builders, and services (multirotor: :data:`~ftcstack.mavlink.multirotor.MULTIROTOR_PROFILE`,
the default; the papers' plants: :data:`~ftcstack.mavlink.plant_endpoint.PLANT_PROFILE`). The
endpoint reads and asks the vehicle only through that view
(:mod:`ftcstack.mavlink.vehicle_view`).

Called once per control tick by the SITL loop (``step(now_us)``), after the stack:

1. read every link, bounded (``MAX_BYTES_PER_TICK`` per link), and handle each message:
   commands (COMMAND_LONG/INT -> COMMAND_ACK from 1/1 to the sender, in the same tick),
   params, TIMESYNC, FTP (a fast NAK so MAVProxy falls back to PARAM_REQUEST_LIST), and the
   profile's messages and services (missions, offboard setpoints, manual control);
2. STATUSTEXT for the stack's events, the services' per-tick work;
3. send the streams that are due on each link (HEARTBEAT 1 Hz and the profile's default rates,
   changed per link by SET_MESSAGE_INTERVAL), timed on the vehicle's clock.

It never blocks (sockets are non-blocking) and nothing a peer sends can raise out of ``step``:
a handler that fails is counted (``handler_errors``) and answered with MAV_RESULT_FAILED where
a command was asked. Its parameters (SYS_FAILURE_EN, and the services' own) are read through
:class:`~ftcstack.params.ParamStage` ``configure`` (:meth:`MavlinkEndpoint.param_stages`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import struct
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Generic

from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.commands import CORE_COMMANDS
from ftcstack.mavlink.links import Link
from ftcstack.mavlink.multirotor import MULTIROTOR_PROFILE
from ftcstack.mavlink.telemetry import DEFAULT_STREAMS_HZ
from ftcstack.mavlink.wire import (
    AUTOPILOT_COMPID,
    MODE_BY_MAIN_SUB,
    Builder,
    CommandHandler,
    EndpointSettings,
    LinkState,
    Service,
    V_co,
    VehicleProfile,
    event_severity,
    float_as_int,
    int_as_float,
)
from ftcstack.params import Param, ParamRouter, ParamStage, ParamStore

__all__ = [
    "DEFAULT_STREAMS_HZ",
    "MAX_BYTES_PER_TICK",
    "MODE_BY_MAIN_SUB",
    "LinkState",
    "MavlinkEndpoint",
    "event_severity",
]

log = logging.getLogger(__name__)

MAX_BYTES_PER_TICK = 16384
FTP_NAK, FTP_ERR_FILE_NOT_FOUND = 129, 10
HEARTBEAT_HZ = 1.0
INT_PARAM_TYPES = (M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_UINT32, M.MAV_PARAM_TYPE_INT16,
                   M.MAV_PARAM_TYPE_UINT16, M.MAV_PARAM_TYPE_INT8, M.MAV_PARAM_TYPE_UINT8)

Handler = Callable[[Any, LinkState], None]


class MavlinkEndpoint(ParamStage, Generic[V_co]):
    """MAVLink for one vehicle of the kind ``profile`` describes (default: a
    :class:`ftcstack.harness.sitl.SitlVehicle` multirotor). ``router``: the composition root's
    :class:`~ftcstack.params.ParamRouter` to register the endpoint's parameter stages in; None
    = the endpoint routes its own (closed by :meth:`close`)."""

    #: what the core reads; an endpoint's PARAMS add its services' (set per instance)
    CORE_PARAMS = ("SYS_FAILURE_EN",)
    PARAMS = CORE_PARAMS
    settings: EndpointSettings

    def __init__(self, vehicle: Any, links: list[Link], sysid: int = 1,
                 params_path: str | Path | None = None,
                 profile: VehicleProfile[V_co] = MULTIROTOR_PROFILE,
                 router: ParamRouter | None = None) -> None:
        self.profile = profile
        self.view: V_co = profile.make_view(vehicle)
        self.params: ParamStore = self.view.params
        self.sysid = sysid
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPID)
        self.params_path = Path(params_path) if params_path else None
        self.now_us = 0
        self.handler_errors = 0
        self.messages_in = 0
        self.reboot_requested = False
        self._tick_cache: dict[int, bytes] = {}   # packed stream messages of this tick
        self._tick_cache_us = -1
        self._statustext_id = 0
        self.services: dict[str, Service] = {}
        self.configure(self.params)
        for make in profile.services:             # each configures itself when built
            service = make(self)
            self.services[service.name] = service
        self.PARAMS = tuple(dict.fromkeys(self.CORE_PARAMS + tuple(
            name for stage in self._service_stages() for name in stage.PARAMS)))
        self.commands: dict[int, CommandHandler] = {**CORE_COMMANDS, **profile.commands}
        self.builders: dict[int, Builder] = dict(profile.builders)
        self.streams_hz: dict[int, float] = dict(profile.streams_hz)
        self.streams_hz.setdefault(M.MAVLINK_MSG_ID_HEARTBEAT, HEARTBEAT_HZ)
        self._handlers = self._handler_table(profile.messages)
        for service in self.services.values():
            self.builders.update(service.builders())
        self.links = [self._link_state(link) for link in links]
        self._own_router = router is None
        self.router = ParamRouter(self.params) if router is None else router
        for role, stage in self.param_stages().items():
            self.router.register(role, stage)

    # ------------------------------------------------------------------ parameters
    def configure(self, params: Mapping[str, float]) -> None:
        """The core's settings, then each service's (the endpoint composes them: one stage)."""
        self.settings = EndpointSettings(int(params["SYS_FAILURE_EN"]) == 1)
        for stage in self._service_stages():
            stage.configure(params)

    def derived_state(self) -> dict[str, Any]:
        out: dict[str, Any] = {"endpoint": dataclasses.asdict(self.settings)}
        for name, service in self.services.items():
            stage = service.param_stage()
            if stage is not None:
                out[name] = stage.derived_state()
        return out

    def _service_stages(self) -> list[ParamStage]:
        stages = (service.param_stage() for service in self.services.values())
        return [stage for stage in stages if stage is not None]

    def param_stages(self) -> dict[str, ParamStage]:
        """role -> stage for registration: the endpoint, reading for its services too."""
        return {"mavlink": self}

    # ------------------------------------------------------------------ set-up
    def _handler_table(self, messages: Mapping[str, Callable[[Any, Any, LinkState], None]]
                       ) -> dict[str, list[Handler]]:
        """message type -> handlers, in order: the core's, the profile's, the services'."""
        table: dict[str, list[Handler]] = {
            "COMMAND_LONG": [self._on_command_long],
            "COMMAND_INT": [self._on_command_int],
            "PARAM_REQUEST_LIST": [self._on_param_request_list],
            "PARAM_REQUEST_READ": [self._on_param_request_read],
            "PARAM_SET": [self._on_param_set], "TIMESYNC": [self._on_timesync],
            "FILE_TRANSFER_PROTOCOL": [self._on_ftp],
        }
        for name, fn in messages.items():
            table.setdefault(name, []).append(lambda msg, ls, fn=fn: fn(self, msg, ls))
        for service in self.services.values():
            for name, handler in service.handlers().items():
                table.setdefault(name, []).append(handler)
        return table

    def handled_messages(self) -> list[str]:
        """The message types this endpoint acts on."""
        return sorted(name for name, handlers in self._handlers.items() if handlers)

    def _link_state(self, link: Link) -> LinkState:
        ls = LinkState(link)
        for mid, hz in self.streams_hz.items():
            if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
                continue
            ls.interval_us[mid] = int(1e6 / hz)
            # staggered phases (on the 4 ms grid) so the streams do not all fall in one tick
            ls.next_us[mid] = (mid * 7919 * 4000) % ls.interval_us[mid]
        ls.interval_us[M.MAVLINK_MSG_ID_HEARTBEAT] = int(1e6 / self.streams_hz[M.MAVLINK_MSG_ID_HEARTBEAT])
        return ls

    # ------------------------------------------------------------------ sending
    def _pack(self, msg: Any) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(buf)

    def send(self, msg: Any, to: LinkState | None = None) -> None:
        """Send on one link (a reply) or on all links (a broadcast)."""
        data = self._pack(msg)
        for ls in ([to] if to is not None else self.links):
            ls.link.send(data)

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT on all links; texts over 50 chars go in chunks with an id (MAVLink 2)."""
        raw = text.encode("utf-8", "replace")
        if len(raw) <= 50:
            self.send(self.mav.statustext_encode(severity, raw, 0, 0))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        for k in range(0, len(raw), 50):
            self.send(self.mav.statustext_encode(severity, raw[k:k + 50], self._statustext_id, k // 50))
        if len(raw) % 50 == 0:
            self.send(self.mav.statustext_encode(severity, b"", self._statustext_id, len(raw) // 50))

    def ack(self, ls: LinkState, msg: Any, command: int, result: int, progress: int = 0,
            reason: str = "") -> None:
        self.send(self.mav.command_ack_encode(command, result, progress, 0,
                                              msg.get_srcSystem(), msg.get_srcComponent()), ls)
        if reason:
            sev = M.MAV_SEVERITY_WARNING if result != M.MAV_RESULT_ACCEPTED else M.MAV_SEVERITY_INFO
            self.statustext(reason, sev)

    def request_reboot(self) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN accepted: the SITL loop reboots the stack."""
        self.reboot_requested = True

    # ------------------------------------------------------------------ the tick
    def step(self, now_us: int) -> None:
        self.now_us = now_us
        for ls in self.links:
            try:
                received = ls.link.poll(MAX_BYTES_PER_TICK)
            except Exception:  # noqa: BLE001 - a transport error must not stop the loop
                self.handler_errors += 1
                received = []
            for msg, peer in received:
                self.messages_in += 1
                self._dispatch(msg, ls)
        # every part is guarded: whatever state a peer's requests left behind, the loop goes on
        parts = [self._send_events] + [s.step for s in self.services.values()] \
            + [self._send_all_streams]
        for part in parts:
            try:
                part(now_us)
            except Exception as err:  # noqa: BLE001
                self.handler_errors += 1
                log.warning("MAVLink endpoint %s failed: %s", part.__qualname__, err)

    def _send_events(self, now_us: int) -> None:
        for event in self.view.drain_events():
            text = str(event)
            self.view.log_event(now_us * 1e-6, text)
            self.statustext(text, event_severity(event))

    def _send_all_streams(self, now_us: int) -> None:
        for ls in self.links:
            self._send_params(ls)
            self._send_streams(ls, now_us)

    def _dispatch(self, msg: Any, ls: LinkState) -> None:
        mtype = msg.get_type()
        handlers = self._handlers.get(mtype)
        if not handlers:
            return
        fields = msg.fieldnames
        if "target_system" in fields and msg.target_system not in (0, self.sysid):
            return                       # for another vehicle
        if "target_component" in fields and msg.target_component not in (0, AUTOPILOT_COMPID):
            return
        try:
            for handler in handlers:
                handler(msg, ls)
        except Exception as err:  # noqa: BLE001 - nothing a peer sends may crash the loop
            self.handler_errors += 1
            log.warning("MAVLink handler %s failed: %s", mtype, err)
            if mtype in ("COMMAND_LONG", "COMMAND_INT"):
                self.ack(ls, msg, int(msg.command) & 0xFFFF, M.MAV_RESULT_FAILED)

    # ------------------------------------------------------------------ commands
    def _on_command_long(self, msg: Any, ls: LinkState) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg, ls, int(msg.command), p, frame=None)

    def _on_command_int(self, msg: Any, ls: LinkState) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z]
        self._command(msg, ls, int(msg.command), p, frame=int(msg.frame))

    def _command(self, msg: Any, ls: LinkState, cmd: int, p: list[float], frame: int | None) -> None:
        handler = self.commands.get(cmd)
        if handler is None:
            self.ack(ls, msg, cmd, M.MAV_RESULT_UNSUPPORTED)
            return
        result, reason = handler(self, ls, p, frame)
        if result is not None:
            self.ack(ls, msg, cmd, result, reason=reason)

    # ------------------------------------------------------------------ params
    def _param_value(self, index: int) -> Any:
        decl: Param = self.params.table[index]
        value = self.params[decl.name]
        if decl.type == "INT32":
            return self.mav.param_value_encode(decl.name.encode(), int_as_float(value),
                                               M.MAV_PARAM_TYPE_INT32, len(self.params), index)
        return self.mav.param_value_encode(decl.name.encode(), float(value),
                                           M.MAV_PARAM_TYPE_REAL32, len(self.params), index)

    def _on_param_request_list(self, msg: Any, ls: LinkState) -> None:
        ls.param_queue = list(range(len(self.params)))

    def _send_params(self, ls: LinkState) -> None:
        for _ in range(min(len(ls.param_queue), 25)):   # bounded per tick
            self.send(self._param_value(ls.param_queue.pop(0)), ls)

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("utf-8", "replace")
        return str(raw).split("\x00", 1)[0]

    def _on_param_request_read(self, msg: Any, ls: LinkState) -> None:
        name = self._param_name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(self.params):
                self.send(self._param_value(msg.param_index), ls)
            return
        index = self.params.index_of.get(name)
        if index is not None:
            self.send(self._param_value(index), ls)
        # unknown names are not answered (PX4 does the same; the client times out)

    def _on_param_set(self, msg: Any, ls: LinkState) -> None:
        """Set, persist and echo (PARAM_VALUE, the old value if refused). A parameter flagged
        ``reboot_required`` is stored and echoed like any other, and a STATUSTEXT WARNING says
        it takes effect after a reboot (as PX4 does)."""
        name = self._param_name(msg.param_id)
        index = self.params.index_of.get(name)
        if index is None:
            shown = "".join(ch if 32 <= ord(ch) < 127 else "?" for ch in name)[:16]
            self.statustext(f"Param set: unknown parameter {shown}", M.MAV_SEVERITY_WARNING)
            return
        decl = self.params.table[index]
        value: float = msg.param_value
        if decl.type == "INT32":
            if msg.param_type in INT_PARAM_TYPES:
                value = float_as_int(msg.param_value)      # PX4 bytewise encoding
            elif not (math.isfinite(value) and float(value).is_integer()):
                self.statustext(f"Param set refused: {name}: expected an integer, got {value:g}",
                                M.MAV_SEVERITY_WARNING)
                self.send(self._param_value(index), ls)
                return
        problem = self.params.set(name, value)
        if problem:
            self.statustext(f"Param set refused: {problem}", M.MAV_SEVERITY_WARNING)
        else:
            self.save_params()
        self.send(self._param_value(index), ls)            # echo (the old value if refused)
        if not problem and decl.reboot_required:
            self.statustext(f"{name}: reboot required to take effect", M.MAV_SEVERITY_WARNING)

    def save_params(self) -> None:
        """Persist the values of this instance atomically (tmp file + rename)."""
        if self.params_path is None:
            return
        self.params_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.params_path.with_suffix(self.params_path.suffix + ".tmp")
        self.params.save(tmp)
        tmp.replace(self.params_path)

    # ------------------------------------------------------------------ small protocols
    def _on_timesync(self, msg: Any, ls: LinkState) -> None:
        if msg.tc1 == 0:
            self.send(self.mav.timesync_encode(self.now_us * 1000, msg.ts1), ls)

    def _on_ftp(self, msg: Any, ls: LinkState) -> None:
        """MAVLink FTP is not offered: NAK every request (FileNotFound) at once, so MAVProxy
        falls back to PARAM_REQUEST_LIST without its ~10 s wait."""
        payload = bytes(msg.payload)
        if len(payload) < 12:
            return
        seq = struct.unpack_from("<H", payload, 0)[0]
        session, opcode = payload[2], payload[3]
        if opcode in (FTP_NAK, 128):
            return
        reply = bytearray(251)
        struct.pack_into("<HBBBBBB", reply, 0, (seq + 1) & 0xFFFF, session, FTP_NAK, 1, opcode, 0, 0)
        reply[12] = FTP_ERR_FILE_NOT_FOUND
        self.send(self.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(),
                                                         msg.get_srcComponent(), list(reply)), ls)

    def home_alt_amsl(self) -> float:
        """Home altitude AMSL (m) as the vehicle has it."""
        return self.view.home_alt_amsl()

    # ------------------------------------------------------------------ streams
    def can_build(self, msg_id: int) -> bool:
        """Whether this endpoint offers message ``msg_id`` (streams, REQUEST_MESSAGE)."""
        return msg_id in self.builders

    def build(self, msg_id: int) -> Any:
        """Message ``msg_id`` now (None: nothing to say yet, or not offered)."""
        fn = self.builders.get(msg_id)
        return fn(self) if fn is not None else None

    def _send_streams(self, ls: LinkState, now_us: int) -> None:
        if self._tick_cache_us != now_us:       # one packed copy per message per tick
            self._tick_cache = {}
            self._tick_cache_us = now_us
        cache = self._tick_cache
        for mid, interval in ls.interval_us.items():
            if interval <= 0:
                continue
            due = ls.next_us.get(mid, 0)
            if now_us < due:
                continue
            # schedule on a fixed grid so the mean rate is exact
            ls.next_us[mid] = (due + interval) if now_us - due < interval else now_us + interval
            data = cache.get(mid)
            if data is None:
                try:
                    msg = self.build(mid)
                    if msg is None:
                        continue
                    data = cache[mid] = self._pack(msg)
                except Exception as err:  # noqa: BLE001 - one bad message must not stop the rest
                    self.handler_errors += 1
                    log.warning("MAVLink stream %d failed: %s", mid, err)
                    continue
            ls.link.send(data)

    def set_interval(self, ls: LinkState, msg_id: int, interval_us: float) -> int:
        """SET_MESSAGE_INTERVAL semantics: -1 stop, 0 default rate, > 0 interval in us. The
        HEARTBEAT cannot be stopped or slowed below 1 Hz (DENIED): ground tools count a vehicle
        lost without it (MAVLink: heartbeats at 1 Hz or faster)."""
        if not self.can_build(msg_id):
            return M.MAV_RESULT_UNSUPPORTED
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT and (interval_us < 0 or interval_us > 1_000_000):
            return M.MAV_RESULT_DENIED
        if interval_us < 0:
            ls.interval_us[msg_id] = 0
        elif interval_us == 0:
            hz = self.streams_hz.get(msg_id, 0.0)
            ls.interval_us[msg_id] = int(1e6 / hz) if hz else 0
        else:
            ls.interval_us[msg_id] = max(int(interval_us), int(1e6 / self.view.tick_hz))
        ls.next_us[msg_id] = self.now_us
        return M.MAV_RESULT_ACCEPTED

    def close(self) -> None:
        for ls in self.links:
            ls.link.close()
        if self._own_router:
            self.router.close()
