"""The stage seam: an airframe's ``stages:`` names a replacement class for a role of the stack
(an out-of-tree module, imported with importlib); the stack flies with it, and a name that
cannot be imported or a class without the stage interface is a ConfigError naming the file and
the field. Also the one parameter path: the stack's ParamStages, the router, close()."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from ftcstack.allocation import ControlAllocator
from ftcstack.autopilot import MultirotorAutopilot
from ftcstack.config import ConfigError, airframe_path, load_airframe
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.params import ParamStage, ParamStore
from ftcstack.topics import LandedState

#: an out-of-tree allocator: the stack's own, counting its steps, with a parameter of its own
#: (a ParamStage: registered with the router under its role)
MODULE = textwrap.dedent('''
    from ftcstack.allocation import ControlAllocator
    from ftcstack.params import ParamStage


    class CountingAllocator(ControlAllocator, ParamStage):
        PARAMS = ("CA_DIR_POLICY",)
        steps = 0

        @classmethod
        def from_airframe(cls, airframe, params):
            stage = super().from_airframe(airframe, params)
            stage.configure(params)
            return stage

        def configure(self, params):
            self.settings = {"policy_seen": int(params["CA_DIR_POLICY"])}

        def step(self, *args, **kwargs):
            type(self).steps += 1
            return super().step(*args, **kwargs)


    class NoInterface:
        pass
''')


def _airframe_file(tmp_path: Path, stages: dict[str, str]) -> Path:
    data = yaml.safe_load(airframe_path("quad_x4").read_text())
    data["stages"] = stages
    path = tmp_path / "quad_seam.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture()
def seam_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    (tmp_path / "seam_stages_mod.py").write_text(MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "seam_stages_mod"
    sys.modules.pop("seam_stages_mod", None)


def test_a_replacement_allocator_flies_a_hover(tmp_path: Path, seam_module: str) -> None:
    af = load_airframe(_airframe_file(tmp_path, {"allocation": f"{seam_module}:CountingAllocator"}))
    sim = SitlVehicle(af)
    ap = sim.autopilot
    cls = type(ap.allocator)
    assert cls.__name__ == "CountingAllocator" and cls.__module__ == seam_module
    assert ap.param_stages()["allocation"] is ap.allocator         # a ParamStage: registered
    c = ap.commander
    for _ in range(int(10.0 * 250)):
        sim.tick()
        if ap.status.prearm_ok:
            break
    assert c.arm()[0] and c.takeoff(2.0)[0]
    for _ in range(int(12.0 * 250)):
        sim.tick()
    assert c.landed_state == LandedState.IN_AIR
    assert abs(-sim.plant.truth().pos_ned_m[2] - 2.0) < 0.5         # holding the takeoff height
    assert cls.steps > 1000                                           # the mixer that flew it
    sim.params.set("CA_DIR_POLICY", 1)                                 # routed to its configure
    assert ap.allocator.settings == {"policy_seen": 1}


def test_import_failures_name_the_file_and_the_field(tmp_path: Path, seam_module: str) -> None:
    cases = {"allocation": "no_such_module_xyz:Mixer", "rate": f"{seam_module}:Missing",
             "position": f"{seam_module}:NoInterface", "mixer": f"{seam_module}:NoInterface",
             "estimator": "not_an_entry_point_name"}
    for role, target in cases.items():
        path = _airframe_file(tmp_path, {role: target})
        with pytest.raises(ConfigError) as err:
            MultirotorAutopilot(load_airframe(path))
        assert err.value.file == str(path) and err.value.field_path == f"stages.{role}", err.value
    msg = str(err.value)
    assert "entry point" in msg
    with pytest.raises(ConfigError, match="lacks the position stage interface"):
        MultirotorAutopilot(load_airframe(_airframe_file(tmp_path, {"position": f"{seam_module}:NoInterface"})))
    with pytest.raises(ConfigError, match="stages"):
        load_airframe(_airframe_file(tmp_path, ["not", "a", "mapping"]))


def test_param_stages_one_route_and_close() -> None:
    store = ParamStore()
    n0 = store.listener_count
    ap = MultirotorAutopilot(load_airframe("quad_x4"), store)
    stages = ap.param_stages()
    assert {"estimator", "attainable", "reconfiguration", "output"} <= set(stages)
    assert all(isinstance(s, ParamStage) for s in stages.values())
    assert isinstance(ap.allocator, ControlAllocator)
    # a change reaches configure: the derived state equals a freshly built stack's
    for name, value in (("EKF2_MAG_DECL", -4.0), ("MC_RH_TILT", 20.0), ("CA_ATT_DE", 0.05),
                        ("COM_SPOOLUP_TIME", 2.0), ("FD_SAT_AXES", 1)):
        store.set(name, value)
    fresh = MultirotorAutopilot(load_airframe("quad_x4"), store)
    for role, stage in stages.items():
        assert stage.derived_state() == fresh.param_stages()[role].derived_state(), role
    fresh.close()
    ap.close()
    assert store.listener_count == n0
