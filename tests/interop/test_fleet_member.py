"""The vehicle's fleet member and FLEET mode, in lockstep (several SitlVehicles ticked in one
process on a LocalFleetHub), plus the goal encoding, the fault weight and the fleet scenario."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ftcstack.config import load_airframe
from ftcstack.estimation.geo import MapProjection
from ftcstack.fleet.encoding import (GOAL_ALTITUDE, GOAL_ENGAGE, GOAL_SIZE, GOAL_VELOCITY,
                                     FleetGoalMessage, decode_goal, encode_goal)
from ftcstack.apps.fleet_cli import FleetArgError, FleetPlan, load_fleet_scenario
from ftcstack.fleet.member import (DEFAULT_FLEET_ORIGIN, LocalFleetHub, airframe_span_m,
                                   member_weight)
from ftcstack.params import ParamStore
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import LandedState, NavState, VehicleStatus
from vehicles.base import WorldConfig


def _status(armed=True, landed=LandedState.IN_AIR, nav=NavState.FLEET) -> VehicleStatus:  # noqa: ANN001
    return VehicleStatus(0, armed, nav, landed, -1, False, 0, 0, True, "")


class _Report:
    def __init__(self, iso: tuple[int, ...]) -> None:
        self.isolated_actuators = iso


def test_fault_weight_rules() -> None:
    assert member_weight(_status(), None, 0.5) == 1.0
    assert member_weight(_status(), _Report((2,)), 0.5) == 0.5
    assert member_weight(_status(), _Report(()), 0.5) == 1.0
    for st in (_status(armed=False), _status(landed=LandedState.ON_GROUND),
               _status(nav=NavState.AUTO_RTL), _status(nav=NavState.AUTO_LAND)):
        assert member_weight(st, _Report((2,)), 0.5) == 0.0


def test_span_and_r0_of_the_x8() -> None:
    af = load_airframe("octo_x8_coax")
    span = airframe_span_m(np.array([r.position_frd_m for r in af.rotors]))
    assert 0.9 < span < 1.2                   # 0.30 m arms, 4 coaxial arms: 2 (0.3 + 0.21)


def test_goal_round_trip_and_rejects() -> None:
    g = FleetGoalMessage(1_700_000_000_000_000, 3, GOAL_VELOCITY | GOAL_ALTITUDE | GOAL_ENGAGE,
                         (1.0, -0.5, 0.0), (0.0, 0.0, -12.0))
    data = encode_goal(g)
    assert len(data) == GOAL_SIZE == 62
    assert decode_goal(data) == g
    for bad in (data[:-1], b"FS" + data[2:], data[:2] + b"\x02" + data[3:]):
        with pytest.raises(ValueError):
            decode_goal(bad)
    with pytest.raises(ValueError):
        encode_goal(replace(g, vel_ned_m_s=(math.nan, 0.0, 0.0)))
    with pytest.raises(ValueError):
        encode_goal(replace(g, flags=16))


def test_fleet_scenario_errors_name_the_field(tmp_path: Path) -> None:
    p = tmp_path / "f.yaml"
    p.write_text("count: 3\nmembers:\n  2: {faults: ['motor:3:effectiveness=0.5@10+5']}\n")
    plan = load_fleet_scenario(p, FleetPlan())
    assert plan.count == 3 and plan.faults == {2: ["motor:3:effectiveness=0.5@10+5"]}
    assert plan.spawn(1) == (0.0, 0.0) and plan.spawn(3) == (6.0, 0.0)
    for text, field in (("count: 0\n", "count"), ("bogus: 1\n", "bogus"),
                        ("members:\n  9: {}\n", "members.9"),
                        ("members:\n  1: {faults: ['motor:x:off']}\n", "members.1.faults[0]"),
                        ("members: [1, 2\n", "not valid YAML")):
        p.write_text(text)
        with pytest.raises(FleetArgError, match=field.replace("[", r"\[").replace("]", r"\]")):
            load_fleet_scenario(p, FleetPlan())


def _fleet(n: int, spacing: float = 12.0) -> tuple[LocalFleetHub, list[SitlVehicle]]:
    af = load_airframe("octo_x8_coax")
    hub = LocalFleetHub()
    proj = MapProjection(*DEFAULT_FLEET_ORIGIN[:2])
    sims = []
    for k in range(n):
        lat, lon = proj.reproject(0.0, k * spacing)
        world = replace(WorldConfig(seed=k), home_lat_deg=lat, home_lon_deg=lon)
        s = SitlVehicle(af, world, params=ParamStore(), log_rate_hz=5)
        s.attach_fleet(hub.port(k + 1))
        sims.append(s)
    return hub, sims


def _run(sims: list[SitlVehicle], t_s: float) -> None:
    t_end = sims[0].t_s + t_s
    while sims[0].t_s < t_end:
        for s in sims:
            s.tick()


def test_lockstep_fleet_engages_flocks_and_shrinks_when_a_member_dies() -> None:
    hub, sims = _fleet(3)
    _run(sims, 2.0)
    c0 = sims[0].autopilot.commander
    assert c0.set_mode(NavState.FLEET) == (False, "Fleet denied: not flying")
    for s in sims:
        c = s.autopilot.commander
        assert c.arm()[0] and c.takeoff(8.0)[0]
    _run(sims, 9.0)
    # member 3 still climbing out when the engage goal arrives: it joins when it can
    sims[2].autopilot.commander.takeoff(12.0)
    hub.goal = FleetGoalMessage(1, 0, GOAL_VELOCITY | GOAL_ENGAGE, (1.0, 0.0, 0.0))
    _run(sims, 1.0)
    assert [s.autopilot.status.nav_state for s in sims[:2]] == [NavState.FLEET] * 2
    _run(sims, 19.0)
    assert all(s.autopilot.status.nav_state == NavState.FLEET for s in sims)
    g = [s.autopilot.fleet_guidance for s in sims]
    r3 = g[0].r_eff_m
    assert all(x.n_alive == 3 and x.n_weighted == 3 for x in g)
    vel = np.array([s.plant.truth().vel_ned_m_s for s in sims])
    print("speeds", vel.round(2), "R_eff", r3, "r0 law", g[0].r0_law_m)
    assert np.all(np.abs(vel[:, 0] - 1.0) < 0.2) and np.all(np.abs(vel[:, 1]) < 0.2)
    assert g[0].r0_law_m > g[0].r0_m >= 2.0
    hub.kill(3)                       # its token vanishes: the others shrink at once
    dead = sims.pop()
    _run(sims, 0.1)
    g = [s.autopilot.fleet_guidance for s in sims]
    assert all(x.n_alive == 2 and x.n_members == 2 for x in g)
    assert g[0].r_eff_m == pytest.approx(r3 * math.sqrt(2 / 3))
    # a member that lands leaves with w = 0: the other one's law counts only itself
    assert sims[1].autopilot.commander.land()[0]
    _run(sims, 0.5)
    assert sims[1].fleet_member.own.weight == 0.0
    assert sims[0].autopilot.fleet_guidance.n_weighted == 1
    assert sims[0].autopilot.status.nav_state == NavState.FLEET
    del dead


def test_fleet_mode_needs_a_fleet_link_and_guidance() -> None:
    sim = SitlVehicle(load_airframe("quad_x4"), WorldConfig(seed=0), params=ParamStore())
    c = sim.autopilot.commander
    assert c.set_mode(NavState.FLEET)[1].startswith("Fleet denied: no fleet link")
    hub, sims = _fleet(1)
    s = sims[0]
    _run(sims, 2.0)
    s.autopilot.commander.arm()
    s.autopilot.commander.takeoff(5.0)
    _run(sims, 8.0)
    assert s.autopilot.commander.set_mode(NavState.FLEET) == (True, "")
    s.autopilot.attach_fleet(None)    # guidance stops: Hold after FLK_LOSS_T
    s.autopilot.fleet_guidance = None
    _run(sims, 1.5)
    assert s.autopilot.status.nav_state == NavState.AUTO_LOITER
    assert s.autopilot.commander.failsafe == "fleet guidance lost"


def test_fleet_goal_cli_reaches_a_member_and_bad_input_is_refused(tmp_path: Path) -> None:
    import socket
    import subprocess
    import sys
    import time

    from ftcstack.fleet.link import FleetLink
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    fleet = f"g{__import__('os').getpid()}"
    cli = [sys.executable, "-m", "ftcstack.apps.cli", "fleet-goal", "--fleet", fleet,
           "--zenoh-connect", f"tcp/127.0.0.1:{port}"]
    root = Path(__file__).resolve().parents[2]
    with FleetLink(fleet, 1, listen=[f"tcp/127.0.0.1:{port}"]) as link:
        r = subprocess.run(cli + ["--velocity", "1.5,0,0", "--altitude", "12", "--engage"],
                           cwd=root, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        t_end = time.monotonic() + 5
        while link.goal() is None and time.monotonic() < t_end:
            time.sleep(0.05)
        g = link.goal()
        assert g is not None and g.issuer == 0
        assert g.flags == GOAL_VELOCITY | GOAL_ALTITUDE | GOAL_ENGAGE
        assert g.vel_ned_m_s == (1.5, 0.0, 0.0) and g.pos_ned_m[2] == -12.0
    for bad, text in ((["--velocity", "1,2"], "expected 3 finite numbers"), ([], "give --velocity"),
                      (["--velocity", "500,0,0"], "above 100 m/s")):
        r = subprocess.run(cli + bad, cwd=root, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr


def test_mavlink_fleet_goal_denied_outside_a_fleet_and_on_bad_flags() -> None:
    from ftcstack.mavlink import commands
    from ftcstack.mavlink.adapters import SitlMultirotorAdapter
    from ftcstack.mavlink.commands import DENIED, fleet_goal
    hub, sims = _fleet(1)
    view = SitlMultirotorAdapter(sims[0])
    nan = math.nan
    assert fleet_goal(view, [3.5, 0, 0, 0, nan, nan, nan], None)[0] == DENIED
    assert fleet_goal(view, [2, 0, 0, 0, nan, nan, nan], None) == (
        DENIED, "Fleet goal denied: rendezvous latitude/longitude missing or out of range")
    res, text = fleet_goal(view, [1 | 2, 1, 0, 0, 47.3978, 8.5456, nan], None)
    assert res == commands.ACCEPTED and text == "Fleet goal: velocity, rendezvous"
    g = hub.goal
    assert g.issuer == 1 and g.pos_ned_m[0] == pytest.approx(6.5, abs=0.2)
    sims[0].autopilot.attach_fleet(None)
    res, text = fleet_goal(view, [1, 1, 0, 0, nan, nan, nan], None)
    assert res == DENIED and "not in a fleet" in text


# ---------------------------------------------------------------- reboot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)
def _reboot_over_mavlink(sim: SitlVehicle, link) -> int:  # noqa: ANN001 - a MemoryLink
    from pymavlink.dialects.v20 import common as M
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
    link.inject(gcs.command_long_encode(sim.endpoint.sysid, 1, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
                                        0, 1, 0, 0, 0, 0, 0, 0).pack(gcs))
    old = sim.autopilot
    sim.tick()
    assert sim.autopilot is not old, "the reboot did not rebuild the stack"
    return sim.params.listener_count


def test_a_fleet_member_publishes_again_and_can_enter_fleet_after_a_reboot() -> None:
    """Reboot over MAVLink on the ground: the new stack has the same fleet member (it publishes
    again, the other member sees it) and FLEET is available to it once flying."""
    from ftcstack.mavlink.links import MemoryLink
    hub, sims = _fleet(2)
    link = MemoryLink()
    sims[0].attach_mavlink([link], sysid=1)
    _run(sims, 2.0)
    _reboot_over_mavlink(sims[0], link)
    ap = sims[0].autopilot
    assert ap.fleet is sims[0].fleet_member and ap.commander.fleet_available
    seq = sims[0].fleet_member.own
    _run(sims, 2.0)
    assert sims[0].fleet_member.own is not seq           # publishing again
    for s in sims:
        c = s.autopilot.commander
        assert c.arm()[0] and c.takeoff(6.0)[0]
    _run(sims, 8.0)
    assert sims[0].autopilot.commander.set_mode(NavState.FLEET) == (True, "")
    _run(sims, 1.0)
    g = sims[0].autopilot.fleet_guidance
    assert sims[0].autopilot.status.nav_state == NavState.FLEET
    assert g is not None and g.n_alive == 2


def test_reboots_do_not_grow_the_param_listeners() -> None:
    """Each reboot closes the old stack before building the new one (``close()`` removes its
    router's listener from the store), so three reboots leave the store with the listeners of
    one stack."""
    from ftcstack.autopilot import MultirotorAutopilot
    from ftcstack.mavlink.links import MemoryLink
    sim = SitlVehicle(load_airframe("quad_x4"), WorldConfig(seed=0), params=ParamStore())
    link = MemoryLink()
    sim.attach_mavlink([link], sysid=1)
    sim.tick()
    closed = []
    real_close = MultirotorAutopilot.close
    ap = sim.autopilot
    ap.close = lambda: (closed.append(ap), real_close(ap))
    base = sim.params.listener_count
    _reboot_over_mavlink(sim, link)
    assert closed == [ap]                                  # the old stack was closed
    counts = [sim.params.listener_count] + [_reboot_over_mavlink(sim, link) for _ in range(2)]
    assert counts == [base] * 3
    assert sim.autopilot.param_router.stages()            # the new stack is routed
