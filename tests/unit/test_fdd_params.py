"""The FDD parts on the one parameter path (ftcstack.params.ParamStage): after ``store.set`` and
``configure(store)`` each part's derived state equals that of a part freshly built with the new
value and differs from the old one; the parts declare every parameter they read; a
ParamRouter passes a change on; the requests to the estimator are applied in order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftcstack.config import load_airframe
from ftcstack.estimation import AttitudePositionEkf
from ftcstack.fdd.actuators import ActuatorFdd
from ftcstack.fdd.saturation import SaturationMonitor
from ftcstack.fdd.sensors import SensorFdd
from ftcstack.fdd.stage import FaultDetection
from ftcstack.params import PARAM_BY_NAME, ParamRouter, ParamStore
from ftcstack.topics import EstimatorRequest

AIRFRAME = load_airframe("octo_x8_coax")


def _same(a: object, b: object) -> bool:
    """Deep equality of derived states (dicts, tuples, floats; NaN == NaN)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    return a == b


BUILDERS = {
    "actuators": lambda store: ActuatorFdd(AIRFRAME, store),
    "sensors": lambda store: SensorFdd(AIRFRAME, store),
    "saturation": lambda store: SaturationMonitor.from_airframe(AIRFRAME, store),
}

#: (part, parameter, new value): thresholds, time constants, array sizes, derived quantiles
CHANGES = [
    ("actuators", "FD_PFA", 1e-4), ("actuators", "FD_NIS_TAU", 0.2),
    ("actuators", "FD_LPF_HZ", 35.0), ("actuators", "FD_SETTLE_T", 0.6),
    ("actuators", "FD_R_REL", 2.0), ("actuators", "FD_ESC_TOL", 0.3),
    ("actuators", "FD_ACT_EN", 0),
    ("sensors", "FD_STEP_WIN", 24), ("sensors", "FD_SNS_SET_T", 0.2),
    ("sensors", "FD_NOISE_K", 5.0), ("sensors", "FD_SNS_ACT", 0),
    ("saturation", "FD_SAT_WIN", 1.0), ("saturation", "FD_SAT_AXES", 1),
    ("saturation", "MC_DFTC_KMIN", 0.5),
]


@pytest.mark.parametrize("part, name, value", CHANGES)
def test_configure_after_set_equals_a_fresh_build(part: str, name: str, value: float) -> None:
    store = ParamStore()
    stage = BUILDERS[part](store)
    assert name in stage.PARAMS
    old = stage.derived_state()
    assert store.set(name, value) is None
    stage.configure(store)
    new = stage.derived_state()
    fresh = BUILDERS[part](store).derived_state()
    assert _same(new, fresh), name
    assert not _same(new, old), f"{name} changed nothing in the derived state"
    assert store.listener_count == 0                  # the stage did not subscribe itself


def test_the_actuator_threshold_follows_fd_pfa() -> None:
    store = ParamStore()
    fdd = ActuatorFdd(AIRFRAME, store)
    before = fdd.threshold
    store.set("FD_PFA", 1e-3)
    fdd.configure(store)
    assert fdd.threshold < before
    assert fdd.threshold == ActuatorFdd(AIRFRAME, store).threshold


def test_sensor_step_window_rebuilds_the_detector() -> None:
    store = ParamStore()
    fdd = SensorFdd(AIRFRAME, store)
    store.set("FD_STEP_WIN", 10)
    fdd.configure(store)
    assert fdd.imu.n == 10 and fdd.imu.length == 20


def test_parts_declare_what_they_read_and_register_with_a_router() -> None:
    store = ParamStore()
    fdd = FaultDetection(AIRFRAME, store)
    parts = fdd.param_stages()
    assert set(parts) == {"fdd.actuators", "fdd.sensors", "fdd.saturation"}
    for stage in parts.values():
        assert stage.PARAMS and all(n in PARAM_BY_NAME for n in stage.PARAMS)
    assert set(fdd.PARAMS) == {n for s in parts.values() for n in s.PARAMS}
    router = ParamRouter(store)
    for role, stage in parts.items():
        router.register(role, stage)
    assert router.readers("FD_PFA") == ["fdd.actuators"]
    before = fdd.derived_state()
    store.set("FD_PFA", 1e-3)
    store.set("FD_SAT_R", 3.0)
    after = fdd.derived_state()
    assert _same(after, FaultDetection(AIRFRAME, store).derived_state())
    assert not _same(after["fdd.actuators"], before["fdd.actuators"])
    assert fdd.saturation.settings.r == 3.0
    router.close()
    assert store.listener_count == 0


def test_estimator_requests_are_applied_in_order() -> None:
    ekf = AttitudePositionEkf.from_config(AIRFRAME)
    ekf.apply_requests((EstimatorRequest("exclude", "baro"), EstimatorRequest("exclude", "mag"),
                        EstimatorRequest("include", "baro")))
    assert ekf.excluded == {"mag"}
    ekf.apply_requests((EstimatorRequest("reset_bias", "gyro", np.array([0.01, 0.0, 0.0]), 0.02,
                                         att_std_rad=0.05),))
    assert ekf.bias_resets == 1 and np.allclose(np.diag(ekf.covariance)[9:12], 0.02 ** 2)
    with pytest.raises(ValueError, match="unknown request"):
        ekf.apply_requests((EstimatorRequest("reboot", "gyro"),))
