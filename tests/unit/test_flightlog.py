from __future__ import annotations

import numpy as np
import pytest

from ftcstack.harness.flightlog import FlightLog, read_log


def test_roundtrip_and_growth(tmp_path) -> None:
    log = FlightLog([("t_s", "s", "time"), ("x", "m", "x")], meta={"seed": 3}, chunk_rows=4)
    for k in range(10):
        row = log.new_row()
        row[:] = (k * 0.1, k * k)
    log.event(0.5, "hello")
    p = log.save(tmp_path / "a.npz")
    cols, meta = read_log(p)
    assert list(cols) == ["t_s", "x"]
    assert cols["x"] == pytest.approx(np.arange(10) ** 2)
    assert meta["seed"] == 3 and meta["rows"] == 10 and meta["events"] == [[0.5, "hello"]]
    p2 = log.save(tmp_path / "b.npz")
    assert p.read_bytes() == p2.read_bytes()  # fixed zip timestamps: byte-identical


def test_not_a_log(tmp_path) -> None:
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="not an ftcstack log"):
        read_log(bad)


def test_log_columns_come_from_the_topics_declarations() -> None:
    """One schema: every column is a LogField of a block of the layout, names are unique, and
    a topic's columns carry its prefix and its own declared unit."""
    from ftcstack.harness.log_schema import LOG_LAYOUT, log_columns
    from ftcstack.harness.sitl import log_columns as sitl_columns
    from ftcstack.log_fields import TOPIC_LOG_FIELDS
    from ftcstack.topics import FaultReport

    for n in (4, 6, 8):
        cols = log_columns(n)
        assert cols == sitl_columns(n)
        names = [c[0] for c in cols]
        assert len(set(names)) == len(names)
        assert len(cols) == sum(f.count(n) for _, fields, _ in LOG_LAYOUT for f in fields)
    fdd = [c for c in log_columns(8) if c[0].startswith("fdd.")]
    assert fdd == [c for f in TOPIC_LOG_FIELDS[FaultReport] for c in f.columns("fdd", 8)]
    assert ("fdd.motor8_isolated", "bool", "FDD: motor 8 isolated as faulty") in fdd
    assert ("fdd.esc_telemetry_isolated", "bool", "FDD: esc_telemetry isolated as faulty") in fdd


def test_row_writer_fills_every_column_in_place() -> None:
    """The row writer writes every column of the preallocated row: from the topics on a flying
    vehicle, the declared ``missing`` values where a topic is absent (est.valid 0, NaN else)."""
    from ftcstack.config import load_airframe
    from ftcstack.harness.log_schema import row_writer
    from ftcstack.harness.sitl import SitlVehicle

    sim = SitlVehicle(load_airframe("quad_x4"), log_rate_hz=50.0)
    names = sim.log.names
    writer = row_writer(sim.autopilot.n_actuators)
    assert writer.width == len(names)
    row = np.full(len(names), -12345.0)
    writer.fill(row, sim, sim.autopilot, sim.plant.truth())      # before the first tick
    assert not np.any(row == -12345.0)
    assert row[names.index("est.valid")] == 0.0 and np.isnan(row[names.index("fdd.detected")])
    for _ in range(300):
        sim.tick()
    row[:] = -12345.0
    writer.fill(row, sim, sim.autopilot, sim.plant.truth())
    assert not np.any(row == -12345.0)
    assert row[names.index("t_s")] == sim.t_s
    assert row[names.index("fdd.detected")] == 0.0 and row[names.index("truth.fault_gyro")] == 0.0
    assert list(row[[names.index(f"truth.rotor{k}_eff") for k in range(1, 5)]]) == [1.0] * 4
