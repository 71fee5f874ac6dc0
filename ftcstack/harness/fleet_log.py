"""The streamed fleet log (docs/FLEET.md "Fleet log"): CSV, a header line of
:data:`~gcs_tools.fleet_analysis.FLEET_LOG_COLUMNS`, one row per call, flushed every
``flush_every`` rows (once a second at 10 rows/s), so a process killed with SIGKILL leaves
everything up to its last second. Read back with :func:`gcs_tools.fleet_analysis.read_fleet_log`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from gcs_tools.fleet_analysis import FLEET_LOG_COLUMNS


class FleetLogWriter:
    """Append rows of ``len(FLEET_LOG_COLUMNS)`` numbers; NaN written as ``nan``."""

    def __init__(self, path: str | Path, flush_every: int = 10) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", encoding="ascii", buffering=1 << 16)
        self._f.write(",".join(FLEET_LOG_COLUMNS) + "\n")
        self._f.flush()
        self._n = 0
        self._flush_every = max(1, int(flush_every))
        self.rows = 0

    def write(self, row: Sequence[float]) -> None:
        if len(row) != len(FLEET_LOG_COLUMNS):
            raise ValueError(f"fleet log row of {len(row)} values, {len(FLEET_LOG_COLUMNS)} columns")
        self._f.write(",".join(_fmt(v) for v in row) + "\n")
        self.rows += 1
        self._n += 1
        if self._n >= self._flush_every:
            self._n = 0
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()


def _fmt(v: float) -> str:
    x = float(v)
    if math.isnan(x):
        return "nan"
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(x)
