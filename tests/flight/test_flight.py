"""Closed-loop flights (plant + full stack, lockstep, perturbed plants): takeoff to 10 m and
hold, a 10 m square at 2 m/s, land; all three airframes, three seeds each.

Acceptance: estimator RMS attitude < 1 deg, horizontal < 0.5 m, vertical < 0.3 m;
altitude within 0.2 m of the setpoint (estimate) after settling; cross-track RMS < 0.3 m
(estimate) and < 0.7 m (truth); touchdown < 0.5 m/s.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from ftcstack.config import load_airframe
from ftcstack.harness.metrics import square_flight_metrics
from ftcstack.harness.sitl import fly_square

AIRFRAMES = ["quad_x4", "hexa_x6", "octo_x8_coax"]
SEEDS = [1, 2, 3]


def _fly(name: str, seed: int, tmp_path=None):
    airframe = load_airframe(name)
    sim, pilot, result = fly_square(airframe, seed=seed)
    corners = [(m.pos_ned_m[0], m.pos_ned_m[1]) for m in pilot.mission]
    metrics = square_flight_metrics(sim.log.as_dict(), 10.0, corners, pilot.hold_window_s,
                                    result.touchdown_speed_m_s)
    return sim, pilot, result, metrics


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", AIRFRAMES)
def test_takeoff_square_land(name: str, seed: int) -> None:
    sim, pilot, result, m = _fly(name, seed)
    report = m.as_dict()
    print(name, seed, report)
    assert not pilot.failure, pilot.failure
    assert pilot.phase == "done", (pilot.phase, report)
    assert m.landed_and_disarmed
    # the plant really is perturbed (the stack does not know its true parameters)
    assert abs(sim.plant.true_params.mass_kg / sim.airframe.mass_kg - 1.0) > 1e-4
    assert m.est_att_rms_deg < 1.0, report
    assert m.est_pos_h_rms_m < 0.5, report
    assert m.est_pos_v_rms_m < 0.3, report
    assert m.hold_alt_max_err_m < 0.2, report
    assert m.cross_track_rms_est_m < 0.3, report
    assert m.cross_track_rms_truth_m < 0.7, report
    assert 0.0 < m.touchdown_speed_m_s < 0.5, report
    assert 40.0 < m.flight_time_s < 120.0, report


@pytest.mark.slow
def test_same_seed_same_log_different_seed_differs(tmp_path) -> None:
    airframe = load_airframe("octo_x8_coax")
    digests = []
    for k, seed in enumerate((7, 7, 8)):
        sim, _, _ = fly_square(airframe, seed=seed, max_time_s=30.0)
        p = sim.log.save(tmp_path / f"run{k}.npz")
        digests.append(hashlib.sha256(p.read_bytes()).hexdigest())
        if k == 0:
            first = sim.log.data().copy()
        elif k == 2:
            other = sim.log.data()
    assert digests[0] == digests[1]
    assert digests[0] != digests[2]
    n = min(len(first), len(other))
    assert not np.array_equal(first[:n], other[:n])
