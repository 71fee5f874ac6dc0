"""SITL wiring of the papers' own plants: a plant from vehicles/ and its stack from
ftcstack.papers.stacks, a configuration of :class:`ftcstack.harness.sitl.SitlVehicle` (the same
lockstep / real-time loop: the stack's command from sample k applies during k..k+1; the same
log, fault schedule and reboot), spoken to over MAVLink by
:class:`ftcstack.mavlink.plant_endpoint.PlantMavlinkEndpoint`, so ``ftcstack launch --airframe
uuv_npsteering`` is a vehicle that MAVProxy, MAVSDK and pymavlink connect to like a PX4 SITL one.
MAV_CMD_INJECT_FAILURE unit 101 (motor) = one of the plant's actuators (instance 1..n, 0 = all;
OFF, STUCK, WRONG = effectiveness param4 in [0, 1); table ACTUATOR_FAILURES in
ftcstack/harness/failure_injection.py).

Each plant is described by a :class:`PlantVehicleSpec` in :data:`PLANT_VEHICLES`: the plant and
stack classes, the MAVLink vehicle type, the actuator names, how its state maps onto ATTITUDE
(roll, pitch, yaw) and how a SET_ATTITUDE_TARGET becomes the stack's reference.
"""

from __future__ import annotations

import copy
import importlib
import importlib.util
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ftcstack.frames import wrap_pi
from ftcstack.config import load_plant_table
from ftcstack.harness.failure_injection import ACTUATOR_FAILURES
from ftcstack.harness.flightlog import FlightLog
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.params import ParamStore, plant_vehicle_table
from ftcstack.topics import PlantCommand, PlantSample
from vehicles.faults import FaultSpec


def _load(target: str) -> Any:
    mod, name = target.split(":")
    return getattr(importlib.import_module(mod), name)


@dataclass(frozen=True)
class PlantVehicleSpec:
    """How one of the papers' plants is a MAVLink vehicle."""

    name: str                      # the plant table (configs/plants/NAME.yaml) = --airframe
    plant: str                     # "vehicles.module:Class"
    stack: str                     # "ftcstack.papers.stacks.module:Class"
    mav_type: int                  # MAV_TYPE of the HEARTBEAT
    actuators: tuple[str, ...]     # actuator names, in u order (failure instance = index + 1)
    #: (stack status dict, last PlantSample) -> (roll, pitch, yaw) rad for ATTITUDE
    attitude: Callable[[dict, Any], tuple[float, float, float]]
    #: (stack, roll, pitch, yaw) -> "" or why it was refused (SET_ATTITUDE_TARGET)
    reference: Callable[[Any, float, float, float], str]
    reference_doc: str = ""        # what SET_ATTITUDE_TARGET sets (docs/MAVLINK.md)
    stack_opts: dict = field(default_factory=dict)


#: filled by the plants that exist in this checkout (see plant_vehicle_names)
PLANT_VEHICLES: dict[str, PlantVehicleSpec] = {}


def register(spec: PlantVehicleSpec) -> None:
    PLANT_VEHICLES[spec.name] = spec


def plant_vehicle_names() -> list[str]:
    """Names that can be launched: registered and with their plant and stack modules present."""
    out = []
    for name, spec in PLANT_VEHICLES.items():
        mods = [spec.plant.split(":")[0], spec.stack.split(":")[0]]
        if all(importlib.util.find_spec(m) is not None for m in mods):
            out.append(name)
    return out


class PlantAutopilot:
    """The autopilot of one of the papers' plants: the paper's stack behind an arming switch,
    one step per sample (the stack's rate). ``armed`` False: the stack is not stepped and the
    command is the plant's trim (zeros); arming resets nothing of the plant (like a running rig
    switched to closed loop). ``events`` (drained by the endpoint as STATUSTEXT)."""

    def __init__(self, spec: PlantVehicleSpec, table: Any, params: ParamStore) -> None:
        self.spec = spec
        self.params = params
        self.stack = _load(spec.stack).from_table(table, ftc=True, **spec.stack_opts)
        self.tick_hz = float(self.stack.tick_hz)
        self.tick_us = int(round(1e6 / self.tick_hz))
        self.n_actuators = len(spec.actuators)
        self.armed = False
        self.command = PlantCommand(0, np.zeros(self.n_actuators))
        self.sample: PlantSample | None = None
        self.status: dict = {}
        self.events: list[str] = []

    def step(self, now_us: int, sample: PlantSample) -> None:
        self.sample = sample
        if self.armed:
            self.command = self.stack.step(now_us, sample)
        else:
            self.command = PlantCommand(now_us, np.zeros(self.n_actuators))
        self.status = self.stack.status()

    def drain_events(self) -> list[str]:
        out, self.events = self.events, []
        return out

    def param_stages(self) -> dict:
        """The stages that read parameters: none (the paper's stack is built from its plant
        table; the vehicle's only parameters are its endpoint's)."""
        return {}

    def close(self) -> None:
        """Nothing subscribes to the store (see :meth:`param_stages`)."""

    def attitude(self) -> tuple[float, float, float]:
        return self.spec.attitude(self.status, self.sample)

    def set_reference(self, roll: float, pitch: float, yaw: float) -> str:
        return self.spec.reference(self.stack, roll, pitch, yaw)


class PlantSitlVehicle(SitlVehicle):
    """One of the papers' plants with its stack: a configuration of
    :class:`~ftcstack.harness.sitl.SitlVehicle` (its loop, clock, log, fault schedule,
    MAV_CMD_INJECT_FAILURE through :data:`ACTUATOR_FAILURES`, reboot) with the plant from
    vehicles/, a :class:`PlantAutopilot`, its own log row and
    :class:`~ftcstack.mavlink.plant_endpoint.PlantMavlinkEndpoint`. ``armed``, ``status``,
    ``events``, ``attitude()``, ``set_reference()`` are the autopilot's (what the endpoint
    uses); ``stack`` is the paper's stack."""

    failure_table = ACTUATOR_FAILURES

    def __init__(self, spec: PlantVehicleSpec, seed: int = 0, exact_plant: bool = False,
                 params: ParamStore | None = None, log_rate_hz: float = 20.0) -> None:
        self.spec = spec
        self.airframe = None
        self.keep_samples = False
        self.failure_where = f" on {spec.name}"
        self.table = load_plant_table(spec.name)
        plant = _load(spec.plant)(self.table, seed=seed, exact=exact_plant)
        if params is None:
            params = ParamStore(plant_vehicle_table())
        autopilot = PlantAutopilot(spec, self.table, params)
        self._truth_keys = sorted(plant.truth())
        self._status_keys = self._numeric_status_keys(plant, autopilot)
        cols = [("t_s", "s", "simulated time since boot"), ("armed", "bool", "closed loop on")]
        cols += [(f"truth.{k}", "", "plant truth") for k in self._truth_keys]
        cols += [(f"u.{a}", "", f"command to {a}") for a in spec.actuators]
        cols += [(f"stack.{k}", "", "stack status") for k in self._status_keys]
        log = FlightLog(cols, meta={"plant": spec.name, "seed": seed, "tick_hz": autopilot.tick_hz})
        self._assemble(plant, autopilot, log, log_rate_hz)

    @staticmethod
    def _numeric_status_keys(plant: Any, autopilot: PlantAutopilot) -> list[str]:
        """The stack's numeric status entries (the log's stack.* columns). A stack that reports
        only once it has run is asked on a copy stepped once."""
        status = autopilot.stack.status()
        if not status:
            p, stack = copy.deepcopy(plant), copy.deepcopy(autopilot.stack)
            stack.step(autopilot.tick_us, p.step(autopilot.command, autopilot.tick_us))
            status = stack.status()
        return sorted(k for k, v in status.items() if isinstance(v, (int, float, bool, np.floating)))

    def _new_autopilot(self) -> PlantAutopilot:
        return PlantAutopilot(self.spec, self.table, self.params)

    def _new_endpoint(self, links: list, sysid: int, params_path):  # noqa: ANN001, ANN202
        from ftcstack.mavlink.plant_endpoint import PlantMavlinkEndpoint
        return PlantMavlinkEndpoint(self, links, sysid=sysid, params_path=params_path)

    def _log_row(self) -> None:
        ap = self.autopilot
        tr = self.plant.truth()
        row = [self.t_s, float(ap.armed)] + [float(tr.get(k, math.nan)) for k in self._truth_keys]
        row += [float(v) for v in ap.command.u]
        row += [float(ap.status.get(k, math.nan)) for k in self._status_keys]
        r = self.log.new_row()
        r[:] = row

    def fault_text(self, spec: FaultSpec) -> str:
        """"bow_rudder effectiveness 0.50": the actuator by name."""
        which = (range(len(self.spec.actuators)) if spec.instance == 0 else [spec.instance - 1])
        names = ", ".join(self.spec.actuators[i] for i in which)
        kind = spec.kind.value
        return f"{names} {kind}" + (f" {spec.value:.2f}" if kind == "effectiveness" else "")

    # ------------------------------------------------------------------ the endpoint's view
    @property
    def stack(self) -> Any:
        return self.autopilot.stack

    @property
    def armed(self) -> bool:
        return self.autopilot.armed

    @armed.setter
    def armed(self, value: bool) -> None:
        self.autopilot.armed = bool(value)

    @property
    def status(self) -> dict:
        return self.autopilot.status

    @property
    def events(self) -> list[str]:
        return self.autopilot.events

    @property
    def sample(self) -> PlantSample | None:
        return self.autopilot.sample

    @property
    def command(self) -> PlantCommand:
        return self.autopilot.command

    @property
    def n_actuators(self) -> int:
        return self.autopilot.n_actuators

    def attitude(self) -> tuple[float, float, float]:
        return self.autopilot.attitude()

    def set_reference(self, roll: float, pitch: float, yaw: float) -> str:
        return self.autopilot.set_reference(roll, pitch, yaw)


# ---------------------------------------------------------------------- the papers' plants
def _uuv_attitude(status: dict, sample: Any) -> tuple[float, float, float]:
    return 0.0, 0.0, wrap_pi(float(status.get("psi_hat_rad", math.nan)))


def _uuv_reference(stack: Any, roll: float, pitch: float, yaw: float) -> str:
    if not math.isfinite(yaw):
        return "the UUV takes a heading (yaw)"
    psi = float(stack.status().get("psi_hat_rad", 0.0))
    stack.set_reference(psi_ref_rad=psi + wrap_pi(yaw - psi))   # the short way round
    return ""


register(PlantVehicleSpec(
    name="uuv_npsteering", plant="vehicles.uuv:UUVSteeringPlant",
    stack="ftcstack.papers.stacks.uuv_ftc:UUVSteeringFTC", mav_type=12,          # MAV_TYPE_SUBMARINE
    actuators=("bow_rudder", "stern_rudder"), attitude=_uuv_attitude, reference=_uuv_reference,
    reference_doc="heading: SET_ATTITUDE_TARGET yaw or MAV_CMD_CONDITION_YAW p1 (deg), flown "
                  "the short way round as the stack's yaw-rate profile"))


def _rlv_attitude(status: dict, sample: Any) -> tuple[float, float, float]:
    return (float(status.get("phi_rad", math.nan)), float(status.get("theta_rad", math.nan)),
            wrap_pi(float(status.get("psi_rad", math.nan))))


def _rlv_reference(stack: Any, roll: float, pitch: float, yaw: float) -> str:
    if not all(math.isfinite(a) for a in (roll, pitch, yaw)):
        return "the RLV takes a full attitude (roll, pitch, yaw)"
    if getattr(stack, "aborted", False):
        return "aborted by the autocommander: attitude held"
    stack.set_reference([roll, pitch, yaw])
    return ""


register(PlantVehicleSpec(
    name="rlv_attitude", plant="vehicles.rlv:RLVAttitudePlant",
    stack="ftcstack.papers.stacks.dftc_attitude:DFTCAttitudeStack", mav_type=9,  # MAV_TYPE_ROCKET
    actuators=("elevon_L", "elevon_R", "rudder_L", "rudder_R", "rcs_roll", "rcs_pitch", "rcs_yaw"),
    attitude=_rlv_attitude, reference=_rlv_reference,
    reference_doc="attitude: SET_ATTITUDE_TARGET roll / pitch / yaw = the commanded Euler angles "
                  "[phi, theta, psi] (refused after an autocommander abort)"))


def _trms_attitude(status: dict, sample: Any) -> tuple[float, float, float]:
    return (0.0, float(status.get("psi_hat_rad", math.nan)),
            float(status.get("phi_hat_rad", math.nan)))


def _trms_reference(stack: Any, roll: float, pitch: float, yaw: float) -> str:
    st = stack.status()
    psi = pitch if math.isfinite(pitch) else float(st.get("psi_ref_rad", 0.0))
    phi = yaw if math.isfinite(yaw) else float(st.get("phi_ref_rad", 0.0))
    if not (-1.0 <= psi <= 1.0 and -2.5 <= phi <= 2.5):
        return "TRMS set-point outside elevation +-1 rad / azimuth +-2.5 rad"
    stack.set_reference(psi, phi)
    return ""


register(PlantVehicleSpec(
    name="trms", plant="vehicles.trms:TrmsPlant", stack="ftcstack.papers.stacks.trms_smc:TrmsArftc",
    mav_type=4,                                                          # MAV_TYPE_HELICOPTER
    actuators=("main_rotor", "tail_rotor"), attitude=_trms_attitude, reference=_trms_reference,
    reference_doc="set-points: SET_ATTITUDE_TARGET pitch = elevation psi, yaw = azimuth phi "
                  "(rad; elevation within +-1, azimuth within +-2.5)"))


def _aircraft_attitude(status: dict, sample: Any) -> tuple[float, float, float]:
    theta = float(sample.y[1]) if sample is not None else 0.0
    return 0.0, theta, 0.0


def _aircraft_reference(stack: Any, roll: float, pitch: float, yaw: float) -> str:
    if not (math.isfinite(pitch) and abs(pitch) <= math.radians(30.0)):
        return "flight-path angle (pitch channel) must be within +-30 deg"
    stack.set_reference(pitch)
    return ""


register(PlantVehicleSpec(
    name="transport_longitudinal", plant="vehicles.longitudinal:LongitudinalPlant",
    stack="ftcstack.papers.stacks.ndi_ude:NdiUdeController", mav_type=1,     # MAV_TYPE_FIXED_WING
    actuators=("elevator", "stabilizer"), attitude=_aircraft_attitude,
    reference=_aircraft_reference,
    reference_doc="flight-path angle: SET_ATTITUDE_TARGET pitch = gamma_d (rad, within +-30 deg); "
                  "ATTITUDE pitch = the measured pitch angle theta"))
