"""Walk the whole parameter table of each vehicle kind, over MAVLink.

For every parameter of a kind's table: pick another valid value (inside [min, max], not the
default, an integer for INT32), set it with a PARAM_SET (pymavlink, the project dialect, an
in-process :class:`~ftcstack.mavlink.links.MemoryLink`), then for every stage that declares it
(``autopilot.param_stages()``: role -> :class:`~ftcstack.params.ParamStage`, plus the MAVLink
endpoint when it is one) its ``derived_state()`` must equal that of the same role in a vehicle
freshly built with the new value, and differ from the one built with the default. A parameter
flagged ``reboot_required`` must leave the running stages alone and hold the same after
MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN. A parameter that no stage declares fails (the kind's table
must hold only what its stack reads). Each value is then set back to its exact default (in the
store: a PARAM_SET carries a float32) and the stages must be back at the default state.

Speed: one fresh vehicle per *batch*, not per parameter: a batch holds parameters whose
declaring roles are disjoint, so each role sees one changed value per batch (the number of
builds is the largest PARAMS of a stage, ~30, not the ~150 of the table).
"""

from __future__ import annotations

import dataclasses
import math
import struct
from typing import Any, Callable, Mapping, Protocol

import numpy as np
import pytest

from ftcstack.fleet.member import LocalFleetHub
from ftcstack.params import Param, ParamRouter, ParamStage, ParamStore

#: the integrator flips it once every stage of the multirotor stack is a ParamStage and
#: MultirotorAutopilot.param_stages() exists (the refactor branches)
ENFORCE_PARAM_WALK = True

MULTIROTOR_KINDS = ("quad_x4", "hexa_x6", "octo_x8_coax")
GCS_SYS, GCS_COMP = 245, 190


# ---------------------------------------------------------------------------- values
#: values for the ``-1 = from the airframe`` sentinels: plausible for every airframe (3S/4S
#: Li-Po, 5-6 Ah) and different from what the airframes give
SENTINEL_VALUES = {"BAT1_CAPACITY": 4500.0, "BAT1_R_INTERNAL": 0.03, "BAT1_V_EMPTY": 3.4,
                   "BAT1_V_CHARGED": 4.15, "BAT_SOC_INIT": 0.8, "BAT_SOH_INIT": 0.9}


def other_value(p: Param) -> float:
    """A valid value near the default, != it (so that orderings between parameters, e.g. the
    landing altitudes or the battery levels, still hold): the next integer for INT32 (enums: the
    next choice), 1.2 x (else 0.8 x) the default for REAL32, a tenth of the range above a zero
    default; the ``-1 = from the airframe`` sentinels get :data:`SENTINEL_VALUES`."""
    if p.type == "INT32":
        d = int(p.default)
        return d + 1 if d + 1 <= p.max else d - 1
    d, lo, hi = float(p.default), float(p.min), float(p.max)
    if d == lo == -1.0:
        return SENTINEL_VALUES.get(p.name, hi / 2.0)
    if d == 0.0:
        return lo + 0.1 * (hi - lo) if hi > 0.0 else hi - 0.1 * (hi - lo)
    for v in (1.2 * d, 0.8 * d):
        if lo <= v <= hi:
            return v
    return 0.5 * (lo + hi) if 0.5 * (lo + hi) != d else lo


def same(a: Any, b: Any) -> bool:
    """Structural equality: numpy arrays element-wise (array_equal, NaN = NaN), dicts and
    sequences recursively, floats with NaN = NaN, dataclasses by their fields."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        a = dataclasses.asdict(a)
    if dataclasses.is_dataclass(b) and not isinstance(b, type):
        b = dataclasses.asdict(b)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        if a.dtype.kind in "fc" or b.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b or (isinstance(a, (int, float)) and isinstance(b, (int, float))
                                             and not isinstance(a, bool) and a == b)


# ---------------------------------------------------------------------------- the walk
class Kind(Protocol):
    """A vehicle kind under test (a live vehicle plus a way to build fresh ones)."""

    name: str

    def table(self) -> tuple[Param, ...]: ...
    def stages(self) -> dict[str, ParamStage]: ...               # the live vehicle's
    def set(self, values: dict[str, float]) -> dict[str, float]: ...   # -> values as stored
    def restore(self, values: dict[str, float]) -> None: ...          # exact, in the store
    def reboot(self) -> None: ...
    def fresh(self, values: dict[str, float]) -> dict[str, dict]: ...  # role -> derived_state


def batches(table: tuple[Param, ...], roles_of: dict[str, list[str]]) -> list[list[Param]]:
    """Greedy grouping: in a batch no two parameters share a declaring role, and all or none
    are reboot_required."""
    out: list[tuple[set[str], bool, list[Param]]] = []
    for p in table:
        roles = set(roles_of[p.name])
        for used, reboot, members in out:
            if reboot == p.reboot_required and not used & roles:
                used |= roles
                members.append(p)
                break
        else:
            out.append((roles, p.reboot_required, [p]))
    return [members for _, _, members in out]


def walk(kind: Kind) -> tuple[list[str], dict[str, int]]:
    """Walk ``kind``'s table; returns (failures, counts)."""
    table = kind.table()
    try:
        live = kind.stages()
    except AttributeError as err:
        return [f"{kind.name}: no param_stages(): {err}"], {"params": len(table), "checked": 0}
    roles_of = {p.name: [r for r, s in live.items() if p.name in s.PARAMS] for p in table}
    failures = [f"{kind.name}: {n}: declared by no stage" for n, r in roles_of.items() if not r]
    names = {p.name for p in table}
    for role, stage in live.items():
        extra = [n for n in stage.PARAMS if n not in names]
        if extra:
            failures.append(f"{kind.name}: {role} declares parameters not in the kind's table: {extra}")
    base = kind.fresh({})
    counts = {"params": len(table), "checked": 0, "builds": 1, "batches": 0}
    for batch in batches(tuple(p for p in table if roles_of[p.name]), roles_of):
        counts["batches"] += 1
        reboot = batch[0].reboot_required
        wanted = {p.name: other_value(p) for p in batch}
        stored = kind.set(wanted)
        for p in batch:
            if not math.isclose(stored[p.name], wanted[p.name], rel_tol=1e-6, abs_tol=1e-9):
                failures.append(f"{kind.name}: {p.name}: PARAM_SET {wanted[p.name]!r} stored as {stored[p.name]!r}")
        if reboot:
            now = {r: s.derived_state() for r, s in kind.stages().items()}
            failures += [f"{kind.name}: {p.name} (reboot_required): {r} changed before the reboot"
                         for p in batch for r in roles_of[p.name] if not same(now.get(r), base.get(r))]
            kind.reboot()
        new = kind.fresh(stored)
        counts["builds"] += 1
        now = {r: s.derived_state() for r, s in kind.stages().items()}
        when = " after the reboot" if reboot else ""
        for p in batch:
            counts["checked"] += 1
            for r in roles_of[p.name]:
                if not same(now.get(r), new.get(r)):
                    failures.append(f"{kind.name}: {p.name} = {stored[p.name]:g}: {r}{when} differs from "
                                    f"a fresh build with it")
                if same(new.get(r), base.get(r)):
                    failures.append(f"{kind.name}: {p.name} = {stored[p.name]:g}: {r} derives nothing "
                                    f"from it (fresh state equals the default one)")
        kind.restore({p.name: p.default for p in batch})
        if reboot:
            kind.reboot()
        now = {r: s.derived_state() for r, s in kind.stages().items()}
        for p in batch:
            failures += [f"{kind.name}: {p.name}: {r} not back at the default state after "
                         f"setting the default again" for r in roles_of[p.name] if not same(now.get(r), base.get(r))]
    return failures, counts


# ---------------------------------------------------------------------------- the multirotor
def _int_as_float(v: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(v)))[0]       # PX4 bytewise encoding


class MultirotorOverMavlink:
    """A SitlVehicle of one airframe with a MAVLink endpoint on a MemoryLink, driven by a
    pymavlink ground station (245/190) using the project dialect, and a member of an in-process
    fleet (so the fleet member's FLK_* parameters have their reader)."""

    def __init__(self, airframe: str) -> None:
        from ftcstack.config import load_airframe
        from ftcstack.harness.sitl import SitlVehicle
        from ftcstack.mavlink.dialect import ftcstack_v20 as D
        from ftcstack.mavlink.links import MemoryLink
        self.name = airframe
        self._D, self._sitl, self._link_cls = D, SitlVehicle, MemoryLink
        self.airframe = load_airframe(airframe)
        self.sim = SitlVehicle(self.airframe)
        self.sim.attach_fleet(LocalFleetHub().port(1))
        self.link = MemoryLink()
        self.ep = self.sim.attach_mavlink([self.link], sysid=1)
        self.mav = D.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.sim.tick()
        self.link.take()

    def table(self) -> tuple[Param, ...]:
        return tuple(self.sim.params.table)

    @staticmethod
    def _stages_of(sim: Any) -> dict[str, ParamStage]:
        stages = dict(sim.autopilot.param_stages())
        if isinstance(sim.endpoint, ParamStage):
            stages.setdefault("mavlink", sim.endpoint)
        return stages

    def stages(self) -> dict[str, ParamStage]:
        return self._stages_of(self.sim)

    def _send(self, msg: Any) -> None:
        self.link.inject(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def set(self, values: dict[str, float]) -> dict[str, float]:
        D = self._D
        for name, value in values.items():
            decl = self.sim.params.by_name[name]
            if decl.type == "INT32":
                self._send(self.mav.param_set_encode(1, 1, name.encode(), _int_as_float(int(value)),
                                                     D.MAV_PARAM_TYPE_INT32))
            else:
                self._send(self.mav.param_set_encode(1, 1, name.encode(), float(value),
                                                     D.MAV_PARAM_TYPE_REAL32))
        self.sim.tick()
        self.link.take()
        return {n: self.sim.params[n] for n in values}

    def restore(self, values: dict[str, float]) -> None:
        """Back to the exact defaults through the store (a PARAM_SET would carry float32)."""
        for name, value in values.items():
            assert self.sim.params.set(name, value) is None

    def reboot(self) -> None:
        D = self._D
        old = self.sim.autopilot
        self._send(self.mav.command_long_encode(1, 1, D.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0,
                                                1, 0, 0, 0, 0, 0, 0))
        self.sim.tick()
        self.link.take()
        assert self.sim.autopilot is not old, "MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN did not rebuild the stack"

    def fresh(self, values: dict[str, float]) -> dict[str, dict]:
        store = ParamStore(self.table())
        for name, value in values.items():
            problem = store.set(name, value)
            assert problem is None, problem
        sim = self._sitl(self.airframe, params=store)
        sim.attach_fleet(LocalFleetHub().port(1))
        sim.attach_mavlink([self._link_cls()], sysid=1)
        return {r: s.derived_state() for r, s in self._stages_of(sim).items()}


def _report(failures: list[str], counts: dict[str, int]) -> None:
    for f in failures:
        print(f)
    print(f"param walk: {counts}, {len(failures)} failures")
    if failures and not ENFORCE_PARAM_WALK:
        print("NOT ENFORCED (ENFORCE_PARAM_WALK = False)")
        return
    assert not failures, f"{len(failures)} failures:\n" + "\n".join(failures)


class PlantOverMavlink(MultirotorOverMavlink):
    """A vehicle built on one of the papers' plants, its endpoint on a MemoryLink."""

    def __init__(self, plant: str) -> None:
        import ftcstack.papers.runners  # noqa: F401 - registers the plant vehicles
        from ftcstack.harness.plant_sitl import PLANT_VEHICLES, PlantSitlVehicle
        from ftcstack.mavlink.dialect import ftcstack_v20 as D
        from ftcstack.mavlink.links import MemoryLink
        self.name = plant
        self.spec = PLANT_VEHICLES[plant]
        self._D, self._plant_cls, self._link_cls = D, PlantSitlVehicle, MemoryLink
        self.sim = PlantSitlVehicle(self.spec)
        self.link = MemoryLink()
        self.ep = self.sim.attach_mavlink([self.link], sysid=1)
        self.mav = D.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.sim.tick()
        self.link.take()

    def fresh(self, values: dict[str, float]) -> dict[str, dict]:
        store = ParamStore(self.table())
        for name, value in values.items():
            problem = store.set(name, value)
            assert problem is None, problem
        sim = self._plant_cls(self.spec, params=store)
        sim.attach_mavlink([self._link_cls()], sysid=1)
        return {r: s.derived_state() for r, s in self._stages_of(sim).items()}


def _plant_names() -> list[str]:
    import ftcstack.papers.runners  # noqa: F401 - registers the plant vehicles
    from ftcstack.harness.plant_sitl import plant_vehicle_names
    return plant_vehicle_names()


@pytest.mark.parametrize("plant", _plant_names())
def test_walk_each_plant_vehicles_table_over_mavlink(plant: str) -> None:
    failures, counts = walk(PlantOverMavlink(plant))
    _report(failures, counts)
    assert counts["checked"] == counts["params"] > 0


@pytest.mark.parametrize("airframe", MULTIROTOR_KINDS)
def test_walk_the_multirotor_table_over_mavlink(airframe: str) -> None:
    failures, counts = walk(MultirotorOverMavlink(airframe))
    _report(failures, counts)
    assert counts["checked"] == counts["params"] > 100


def test_plant_vehicles_expose_only_their_table() -> None:
    """A vehicle built on one of the papers' plants exposes its endpoint's few parameters,
    not the multirotor's ~150."""
    from ftcstack.harness.plant_sitl import PLANT_VEHICLES, PlantSitlVehicle, plant_vehicle_names
    from ftcstack.params import plant_vehicle_table
    import ftcstack.papers.runners  # noqa: F401 - registers the plant vehicles
    failures = []
    for name in plant_vehicle_names():
        table = tuple(PlantSitlVehicle(PLANT_VEHICLES[name]).params.table)
        if table != plant_vehicle_table():
            failures.append(f"{name}: exposes {len(table)} parameters, not {[p.name for p in plant_vehicle_table()]}")
    _report(failures, {"plant vehicles": len(plant_vehicle_names())})


# ---------------------------------------------------------------------------- self-test
class _Good(ParamStage):
    PARAMS = ("FD_PFA", "FD_SET_T")

    def __init__(self, params: Mapping[str, float]) -> None:
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = {"pfa": params["FD_PFA"], "t": np.array([params["FD_SET_T"], 1.0])}


class _NoEffect(ParamStage):
    PARAMS = ("FD_CLR_T", "FD_ISO_T")

    def __init__(self, params: Mapping[str, float]) -> None:
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = {"clr": params["FD_CLR_T"]}                 # FD_ISO_T ignored


class _Stale(ParamStage):
    PARAMS = ("FD_NIS_TAU",)

    def __init__(self, params: Mapping[str, float]) -> None:
        self.tau = params["FD_NIS_TAU"]
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = {"tau": self.tau}                           # kept from the build


class _Boot(ParamStage):
    PARAMS = ("FD_STEP_WIN",)                                       # reboot_required

    def __init__(self, params: Mapping[str, float]) -> None:
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        self.settings = {"win": int(params["FD_STEP_WIN"])}


class _FakeKind:
    """A composition root of four stages over a small table, set directly (no MAVLink)."""

    name = "fake"
    NAMES = ("FD_PFA", "FD_SET_T", "FD_CLR_T", "FD_ISO_T", "FD_NIS_TAU", "FD_STEP_WIN", "FD_LPF_HZ")

    def __init__(self, stage_types: tuple[Callable[..., ParamStage], ...]) -> None:
        from ftcstack.params import table_for
        self.stage_types = stage_types
        self.store = ParamStore(table_for(self.NAMES))
        self._build()

    def _build(self) -> None:
        self.router = ParamRouter(self.store)
        for k, t in enumerate(self.stage_types):
            self.router.register(f"s{k}", t(self.store))

    def table(self) -> tuple[Param, ...]:
        return self.store.table

    def stages(self) -> dict[str, ParamStage]:
        return self.router.stages()

    def set(self, values: dict[str, float]) -> dict[str, float]:
        for n, v in values.items():
            assert self.store.set(n, v) is None
        return {n: self.store[n] for n in values}

    def restore(self, values: dict[str, float]) -> None:
        self.set(values)

    def reboot(self) -> None:
        self.router.close()
        self._build()

    def fresh(self, values: dict[str, float]) -> dict[str, dict]:
        store = ParamStore(self.store.table)
        for n, v in values.items():
            store.set(n, v)
        return {f"s{k}": t(store).derived_state() for k, t in enumerate(self.stage_types)}


def test_self_the_walk_finds_each_kind_of_fault() -> None:
    failures, counts = walk(_FakeKind((_Good, _NoEffect, _Stale, _Boot)))
    text = "\n".join(failures)
    assert "FD_LPF_HZ: declared by no stage" in text
    assert "FD_ISO_T = " in text and "derives nothing" in text
    assert "FD_NIS_TAU = " in text and "differs from a fresh build" in text
    assert not any(n in text for n in ("FD_PFA", "FD_SET_T", "FD_CLR_T", "FD_STEP_WIN")), text
    assert len(failures) == 3, text
    assert counts["checked"] == 6 and counts["builds"] == counts["batches"] + 1
    # one batch per parameter of the largest stage (2) plus one for the reboot parameter
    assert counts["batches"] == 3


def test_self_a_reboot_parameter_routed_live_is_found() -> None:
    class _LiveBoot(_Boot):
        pass

    kind = _FakeKind((_Good, _LiveBoot))
    kind.router._by_name.setdefault("FD_STEP_WIN", []).append(kind.router.stages()["s1"])   # a bug
    failures, _ = walk(kind)
    assert any("FD_STEP_WIN (reboot_required): s1 changed before the reboot" in f for f in failures), failures


def test_self_values_and_equality() -> None:
    from ftcstack.params import PARAMS
    for p in PARAMS:
        v = other_value(p)
        assert p.check(v) is None and v != p.default, p.name
    assert same({"a": np.array([1.0, np.nan]), "b": [1, (2.0, 3)]}, {"a": np.array([1.0, np.nan]), "b": [1, (2.0, 3)]})
    assert not same({"a": np.array([1.0, 2.0])}, {"a": np.array([1.0, 2.5])})
    assert not same({"a": 1}, {"a": 1, "b": 2}) and not same(np.zeros(2), np.zeros(3))
    assert not same(True, 1) and same(1, 1.0) and same(float("nan"), float("nan"))
