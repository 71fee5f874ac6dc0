"""The one parameter path of the commander's parts, the battery and reliability monitors and the
fleet member: a set + configure derives the same state as a stage freshly built with the new
value, and a different one from before."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from ftcstack.allocation import ControlAllocator, MultirotorMotorOutput
from ftcstack.commander import Commander
from ftcstack.config import load_airframe
from ftcstack.fleet.member import FleetMember, LocalFleetHub, airframe_span_m
from ftcstack.health.battery import BatteryMonitor
from ftcstack.health.reliability import ReliabilityMonitor
from ftcstack.params import ParamRouter, ParamStage, ParamStore

G = 9.80665
AF = load_airframe("quad_x4")


def _commander_part(role: str) -> Callable[[ParamStore], ParamStage]:
    return lambda p: Commander(p, 2.0 * G).param_stages()[role]


def _battery(p: ParamStore) -> ParamStage:
    return BatteryMonitor.from_airframe(AF, p)


def _reliability(p: ParamStore) -> ParamStage:
    alloc = ControlAllocator.from_airframe(AF)
    return ReliabilityMonitor.from_airframe(AF, p, alloc.b_nominal,
                                            MultirotorMotorOutput.from_airframe(AF), 50.0)


def _fleet(p: ParamStore) -> ParamStage:
    span = airframe_span_m(np.array([r.position_frd_m for r in AF.rotors]))
    return FleetMember(LocalFleetHub().port(1), p, span)


BUILDERS: dict[str, Callable[[ParamStore], ParamStage]] = {
    **{role: _commander_part(role)
       for role in ("commander", "navigator", "external", "failsafe", "land_detector")},
    "battery": _battery, "reliability": _reliability, "fleet": _fleet,
}

#: per stage, a few parameters and a valid value other than the default
CHANGES: dict[str, dict[str, float]] = {
    "commander": {"COM_DISARM_LAND": 5.0, "COM_SPOOLUP_TIME": 0.5},
    "navigator": {"MPC_XY_CRUISE": 7.0, "MIS_TAKEOFF_ALT": 4.0, "MPC_LAND_ALT1": 8.0},
    "external": {"MPC_VEL_MANUAL": 3.0, "MPC_MAN_TILT_MAX": 20.0},
    "failsafe": {"NAV_DLL_ACT": 2, "GF_ACTION": 5, "COM_LOW_BAT_ACT": 2, "FLK_LOSS_T": 2.0},
    "land_detector": {"LNDMC_TRIG_TIME": 2.0, "LNDMC_Z_VEL_MAX": 0.4},
    "battery": {"BAT_LOW_THR": 0.3, "BAT1_CAPACITY": 4000.0, "BAT_V_NOISE": 0.05},
    "reliability": {"CA_REL_MODE": 1, "CA_REL_W_TAU": 3.0},
    "fleet": {"FLK_RATE": 5.0, "FLK_NSIG": 3.0, "FLK_KA": 0.5},
}


@pytest.mark.parametrize("role", sorted(CHANGES))
def test_set_and_configure_equals_a_fresh_build(role: str) -> None:
    store = ParamStore()
    stage = BUILDERS[role](store)
    for name, value in CHANGES[role].items():
        assert name in stage.PARAMS, (role, name)
        before = stage.derived_state()
        assert store.set(name, value) is None, (role, name)
        stage.configure(store)
        after = stage.derived_state()
        assert after == BUILDERS[role](store).derived_state(), (role, name)
        assert after != before, (role, name)


def test_parts_declare_only_table_names_and_route_through_a_router() -> None:
    """Every part registers with a ParamRouter (all names in the table), and a set through the
    store reaches the part that reads it, not the ones that do not."""
    store = ParamStore()
    c = Commander(store, 2.0 * G)
    router = ParamRouter(store)
    for role, stage in c.param_stages().items():
        router.register(role, stage)
    assert router.readers("LNDMC_TRIG_TIME") == ["navigator", "land_detector"]
    nav_before = c.navigator.derived_state()
    assert store.set("LNDMC_Z_VEL_MAX", 0.5) is None
    assert c.land_detector.settings.z_vel_max_m_s == 0.5
    assert c.navigator.derived_state() == nav_before
    router.close()
    assert store.listener_count == 0


def test_failsafe_table_drives_the_actions() -> None:
    """The table's row for the parameter's value is the action the failsafe takes."""
    store = ParamStore()
    c = Commander(store, 2.0 * G)
    fs = c.param_stages()["failsafe"]
    for value, action in ((0, ""), (1, "hold"), (2, "rtl"), (3, "land")):
        assert store.set("NAV_DLL_ACT", value) is None
        fs.configure(store)
        assert fs.action("datalink") == action
