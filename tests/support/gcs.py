"""A pymavlink ground station (245/190, project dialect) driving an in-process SitlVehicle over a
MemoryLink tick by tick: shared by the in-process MAVLink tests."""

from __future__ import annotations

import math
from pathlib import Path

from pymavlink.dialects.v20 import common as C

from ftcstack.config import load_airframe
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.mavlink.dialect import ftcstack_v20 as D
from ftcstack.mavlink.links import MemoryLink
from ftcstack.topics import LandedState, NavState

NAN = float("nan")
GCS_SYS, GCS_COMP = 245, 190


class Gcs:
    """A ground station on the in-memory link of one vehicle (sysid 1)."""

    def __init__(self, airframe: str | object = "quad_x4", links: int = 1, tlog: Path | None = None):
        af = load_airframe(airframe) if isinstance(airframe, str) else airframe
        self.sim = SitlVehicle(af)
        self.links = [MemoryLink(tlog_path=tlog if k == 0 else None) for k in range(links)]
        self.link = self.links[0]
        self.ep = self.sim.attach_mavlink(self.links, sysid=1)
        self.mav = D.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.mav.robust_parsing = True
        self.parsers = [D.MAVLink(None) for _ in self.links]
        for p in self.parsers:
            p.robust_parsing = True
        self.sent_frames = 0

    # -- traffic
    def send(self, msg, link: int = 0) -> None:
        self.links[link].inject(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sent_frames += 1

    def tick(self, n: int = 1, link: int = 0) -> list:
        """Advance n ticks; the messages the vehicle sent on ``link`` (others are drained)."""
        out = []
        for _ in range(n):
            self.sim.tick()
            for k, ln in enumerate(self.links):
                for b in ln.take():
                    msgs = self.parsers[k].parse_buffer(b) or []
                    if k == link:
                        out += msgs
        return out

    def run_s(self, seconds: float, link: int = 0) -> list:
        return self.tick(int(round(seconds * 1e6 / self.sim.tick_us)), link)

    def command(self, cmd: int, *params: float, ts: int = 1, tc: int = 1, link: int = 0,
                use_int: bool = False, frame: int = C.MAV_FRAME_GLOBAL):
        """COMMAND_LONG (or COMMAND_INT, params 5/6 in degrees) injected now; returns (ack or
        None, every reply of this one tick)."""
        p = list(params) + [0.0] * (7 - len(params))
        if use_int:
            x = int(round(p[4] * 1e7)) if math.isfinite(p[4]) else 0
            y = int(round(p[5] * 1e7)) if math.isfinite(p[5]) else 0
            self.send(self.mav.command_int_encode(ts, tc, frame, cmd, 0, 0, p[0], p[1], p[2], p[3],
                                                  x, y, p[6]), link)
        else:
            self.send(self.mav.command_long_encode(ts, tc, cmd, 0, *p), link)
        replies = self.tick(link=link)
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert len(acks) <= 1, acks
        return (acks[0] if acks else None), replies

    def result(self, cmd: int, *params: float, **kw) -> int:
        ack, _ = self.command(cmd, *params, **kw)
        assert ack is not None, f"no COMMAND_ACK for {cmd} in the tick it was sent"
        return ack.result

    def request(self, msg_id: int):
        """REQUEST_MESSAGE -> (result, the message of that id sent in the same tick or None)."""
        ack, replies = self.command(C.MAV_CMD_REQUEST_MESSAGE, msg_id)
        got = [m for m in replies if m.get_msgId() == msg_id]
        return ack.result, (got[-1] if got else None)

    def heartbeat(self):
        """A HEARTBEAT on request, after one commander period: it reports the VehicleStatus
        topic, which the commander publishes at 50 Hz (up to 20 ms after a command)."""
        self.tick(int(20_000 / self.sim.tick_us) + 1)
        res, hb = self.request(C.MAVLINK_MSG_ID_HEARTBEAT)
        assert res == C.MAV_RESULT_ACCEPTED
        return hb

    # -- flight helpers
    @property
    def cmdr(self):
        return self.sim.autopilot.commander

    def wait_ready(self, max_s: float = 10.0) -> None:
        for _ in range(int(max_s * 1e6 / self.sim.tick_us)):
            self.tick()
            if self.sim.autopilot.status.prearm_ok:
                self.run_s(0.3)
                return
        raise AssertionError("vehicle never became ready to arm")

    def wait(self, pred, max_s: float) -> list:
        got = []
        for _ in range(int(max_s * 1e6 / self.sim.tick_us)):
            got += self.tick()
            if pred():
                return got
        raise AssertionError(f"condition not met within {max_s} s of vehicle time")

    def hover(self, alt_m: float = 5.0) -> None:
        """Arm, take off to ``alt_m`` above home via commands, and settle in Hold."""
        self.wait_ready()
        assert self.result(C.MAV_CMD_COMPONENT_ARM_DISARM, 1) == C.MAV_RESULT_ACCEPTED
        amsl = self.ep.home_alt_amsl() + alt_m
        assert self.result(C.MAV_CMD_NAV_TAKEOFF, *[NAN] * 6, amsl) == C.MAV_RESULT_ACCEPTED
        self.wait(lambda: self.cmdr.landed_state == LandedState.IN_AIR
                  and self.cmdr.nav_state == NavState.AUTO_LOITER, 20.0)
        self.run_s(2.0)

    def statustexts(self, msgs) -> list[str]:
        return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
