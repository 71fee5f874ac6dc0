"""The multirotor's ground link (:data:`MULTIROTOR_PROFILE`): its view adapter, MAV_CMD table
(:mod:`ftcstack.mavlink.commands`), setpoint messages (:mod:`ftcstack.mavlink.offboard`),
streams and messages (:mod:`ftcstack.mavlink.telemetry`), and services: the data-link monitor
(:class:`DatalinkMonitor`) and the mission server (:mod:`ftcstack.mavlink.mission_protocol`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as M

from ftcstack.mavlink.adapters import SitlMultirotorAdapter
from ftcstack.mavlink.commands import MULTIROTOR_COMMANDS
from ftcstack.mavlink.mission_protocol import MissionServer
from ftcstack.mavlink.offboard import OFFBOARD_MESSAGES
from ftcstack.mavlink.telemetry import DEFAULT_STREAMS_HZ, MULTIROTOR_BUILDERS
from ftcstack.mavlink.vehicle_view import MultirotorView
from ftcstack.mavlink.wire import Builder, LinkContext, LinkState, ServiceHandler, VehicleProfile
from ftcstack.params import ParamStage


def is_gcs_heartbeat(msg: Any) -> bool:
    """A ground station's HEARTBEAT: MAV_TYPE_GCS, or a system id >= 200 (MAVProxy, scripts)."""
    return msg.type == M.MAV_TYPE_GCS or msg.get_srcSystem() >= 200


@dataclass(frozen=True)
class DatalinkSettings:
    """What the data-link monitor derives from the parameters."""

    loss_timeout_s: float         # COM_DL_LOSS_T: no GCS heartbeat this long = data link lost


class DatalinkMonitor(ParamStage):
    """GCS heartbeat loss and regain, as PX4's commander sees it: once a ground station has
    been heard, no GCS HEARTBEAT for COM_DL_LOSS_T = data link lost (the commander's NAV_DLL_ACT
    failsafe); the next GCS HEARTBEAT = regained."""

    name = "datalink"
    PARAMS = ("COM_DL_LOSS_T",)
    settings: DatalinkSettings

    def __init__(self, endpoint: LinkContext[MultirotorView]) -> None:
        self.ep = endpoint
        self.last_gcs_heartbeat_us = -1
        self.gcs_seen = False
        self.configure(endpoint.view.params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = DatalinkSettings(float(params["COM_DL_LOSS_T"]))

    def param_stage(self) -> ParamStage:
        return self

    def handlers(self) -> Mapping[str, ServiceHandler]:
        return {"HEARTBEAT": self._on_heartbeat}

    def builders(self) -> Mapping[int, Builder]:
        return {}

    def _on_heartbeat(self, msg: Any, ls: LinkState) -> None:
        if is_gcs_heartbeat(msg):
            self.last_gcs_heartbeat_us = self.ep.now_us
            self.gcs_seen = True
            if self.ep.view.flight_state().datalink_lost:
                self.ep.view.set_datalink_lost(False)

    def step(self, now_us: int) -> None:
        if not self.gcs_seen or self.ep.view.flight_state().datalink_lost:
            return
        if now_us - self.last_gcs_heartbeat_us > self.settings.loss_timeout_s * 1e6:
            self.ep.view.set_datalink_lost(True)


MULTIROTOR_PROFILE: VehicleProfile[MultirotorView] = VehicleProfile(
    name="multirotor",
    make_view=SitlMultirotorAdapter,
    commands=MULTIROTOR_COMMANDS,
    messages=OFFBOARD_MESSAGES,
    streams_hz=DEFAULT_STREAMS_HZ,
    builders=MULTIROTOR_BUILDERS,
    services=(DatalinkMonitor, MissionServer),
)
