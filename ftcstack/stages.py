"""The stage seam: the roles of the multirotor stack, the class that fills each, and how an
airframe names a replacement (a researcher's estimator, controller or mixer) without touching
the stack.

An airframe's ``stages:`` (:class:`ftcstack.config.StageOverrides`) maps a role to
``"package.module:Class"`` (imported with importlib; the module must be importable, e.g. on
``sys.path`` or installed) or to the name of an entry point of the group ``ftcstack.stages``
(``[project.entry-points."ftcstack.stages"] my_mixer = "mypkg.mixers:MyAllocator"`` in the
package's pyproject.toml, then ``stages: {allocation: my_mixer}``). The class must offer
``from_airframe(airframe, params)`` and the methods of its role below (the stack calls them with
the default class's signatures); a stage that reads parameters derives from
:class:`ftcstack.params.ParamStage` (``PARAMS``, ``configure``) and is registered with the
stack's :class:`~ftcstack.params.ParamRouter` under its role. A name that cannot be imported,
or a class without the interface, is a :class:`~ftcstack.config.ConfigError` naming the airframe
file and the field ``stages.<role>``.
"""

from __future__ import annotations

import importlib
import importlib.metadata
from dataclasses import dataclass
from typing import Mapping

from ftcstack.allocation.allocator import ControlAllocator
from ftcstack.allocation.attainable import AttainableSetMonitor
from ftcstack.allocation.motor_output import MotorOutputStage
from ftcstack.allocation.reconfiguration import Reconfiguration
from ftcstack.config import AirframeConfig, ConfigError, StageOverrides
from ftcstack.control import AttitudeController, PositionController, RateController
from ftcstack.estimation.ekf import AttitudePositionEkf

#: the entry point group that names installed stage classes
ENTRY_POINT_GROUP = "ftcstack.stages"


@dataclass(frozen=True, slots=True)
class StageRole:
    """One role: its default class and the methods the stack calls on it (besides
    ``from_airframe(airframe, params)``)."""

    name: str
    default: type
    methods: tuple[str, ...]
    doc: str


#: the roles a replacement can fill, in the loop's order
ROLES: dict[str, StageRole] = {r.name: r for r in (
    StageRole("estimator", AttitudePositionEkf,
              ("step", "health", "apply_requests", "geodetic_to_ned", "ned_to_geodetic"),
              "SensorFrame -> StateEstimate; EkfHealth for the FDD; the FDD's EstimatorRequests"),
    StageRole("attainable", AttainableSetMonitor, ("step",),
              "effectiveness in use + thrust bounds -> AttainableSet"),
    StageRole("reconfiguration", Reconfiguration, ("accept", "step"),
              "FaultReport + AttainableSet -> ReconfigurationCommand"),
    StageRole("position", PositionController, ("step", "reset"),
              "TrajectorySetpoint -> AttitudeSetpoint"),
    StageRole("attitude", AttitudeController, ("step", "reset", "tracking"),
              "AttitudeSetpoint -> RateSetpoint; AttitudeTracking for the FDD"),
    StageRole("rate", RateController, ("step", "reset"), "RateSetpoint -> VirtualCommand"),
    StageRole("allocation", ControlAllocator, ("step",),
              "VirtualCommand + bounds -> ActuatorSetpoint, AllocatorStatus"),
    StageRole("output", MotorOutputStage, ("step", "thrust_bounds"),
              "ActuatorSetpoint -> ActuatorCommand (ESC duty); the allocator's thrust bounds"),
)}


def _import(target: str, file: str, where: str) -> type:
    """``module:Class`` or an entry point name -> the class (ConfigError when it cannot be)."""
    if ":" in target:
        module_name, _, attr = target.partition(":")
        try:
            module = importlib.import_module(module_name)
        except Exception as err:          # noqa: BLE001 - any import failure is the config's
            raise ConfigError(file, where, f"cannot import module {module_name!r} "
                              f"({type(err).__name__}: {err})") from None
        obj = module
        for part in attr.split("."):
            obj = getattr(obj, part, None)
            if obj is None:
                raise ConfigError(file, where, f"module {module_name!r} has no {attr!r}")
        return obj
    found = [ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
             if ep.name == target]
    if not found:
        raise ConfigError(file, where, f"{target!r} is neither 'module:Class' nor an entry "
                          f"point of the group {ENTRY_POINT_GROUP!r}")
    try:
        return found[0].load()
    except Exception as err:              # noqa: BLE001
        raise ConfigError(file, where, f"entry point {target!r} ({found[0].value}) cannot be "
                          f"loaded ({type(err).__name__}: {err})") from None


def stage_class(overrides: StageOverrides | None, role: str) -> type:
    """The class that fills ``role``: the airframe's replacement (checked) or the default."""
    spec = ROLES[role]
    target = overrides.get(role) if overrides is not None else None
    if target is None:
        return spec.default
    file, where = overrides.file, f"stages.{role}"
    cls = _import(target, file, where)
    if not isinstance(cls, type):
        raise ConfigError(file, where, f"{target!r} is not a class")
    missing = [m for m in ("from_airframe",) + spec.methods if not callable(getattr(cls, m, None))]
    if missing:
        raise ConfigError(file, where, f"{target!r} lacks the {role} stage interface: no "
                          f"{', '.join(missing)} (needs from_airframe(airframe, params) and "
                          f"{', '.join(spec.methods)}: {spec.doc})")
    return cls


def check_overrides(overrides: StageOverrides | None) -> None:
    """Every role named in ``stages:`` is one of :data:`ROLES` (ConfigError otherwise)."""
    if overrides is None:
        return
    for role, _ in overrides.classes:
        if role not in ROLES:
            raise ConfigError(overrides.file, f"stages.{role}",
                              f"unknown stage role (known: {', '.join(ROLES)})")


def build_stage(role: str, airframe: AirframeConfig, params: Mapping[str, float]) -> object:
    """``stage_class(airframe.stages, role).from_airframe(airframe, params)``."""
    return stage_class(airframe.stages, role).from_airframe(airframe, params)


__all__ = ["ENTRY_POINT_GROUP", "ROLES", "StageRole", "build_stage", "check_overrides",
           "stage_class"]
