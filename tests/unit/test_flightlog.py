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
