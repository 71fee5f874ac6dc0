"""Flight logs: a documented columnar format (docs/LOG_FORMAT.md).

A log is a NumPy ``.npz`` archive (a zip of ``.npy`` arrays), one 1-D float64 array per column,
all of the same length (one entry per logged tick), plus ``__meta__``: a UTF-8 JSON document
(format name and version, airframe, seed, column list with units and descriptions, events).
Column names are ``group.field`` (``truth.pos_n_m``, ``est.roll_rad``, ...). Booleans and enums
are stored as floats. The archive is written with fixed zip timestamps, so two identical
flights give byte-identical files.

Read one with :func:`read_log` -> ``(columns: dict[str, ndarray], meta: dict)`` or plainly with
``numpy.load(path)``.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_NAME = "ftcstack-log"
FORMAT_VERSION = 1


class FlightLog:
    """An append-only table of float64 columns, grown in chunks (no per-row allocation)."""

    def __init__(self, columns: list[tuple[str, str, str]], meta: dict[str, Any] | None = None,
                 chunk_rows: int = 4096) -> None:
        """``columns``: (name, unit, description) in storage order."""
        self.columns = columns
        self.names = [c[0] for c in columns]
        self.index = {name: i for i, name in enumerate(self.names)}
        if len(self.index) != len(self.names):
            raise ValueError("duplicate column names")
        self.meta = dict(meta or {})
        self.events: list[tuple[float, str]] = []
        self._chunk_rows = chunk_rows
        self._buf = np.empty((chunk_rows, len(columns)))
        self.rows = 0

    def new_row(self) -> np.ndarray:
        """A view of the next row to fill (all columns must be written)."""
        if self.rows == self._buf.shape[0]:
            grown = np.empty((self._buf.shape[0] + self._chunk_rows, self._buf.shape[1]))
            grown[: self.rows] = self._buf[: self.rows]
            self._buf = grown
        row = self._buf[self.rows]
        self.rows += 1
        return row

    def event(self, t_s: float, text: str) -> None:
        self.events.append((round(t_s, 6), text))

    def data(self) -> np.ndarray:
        return self._buf[: self.rows]

    def column(self, name: str) -> np.ndarray:
        return self._buf[: self.rows, self.index[name]]

    def as_dict(self) -> dict[str, np.ndarray]:
        d = self.data()
        return {name: d[:, i].copy() for i, name in enumerate(self.names)}

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "rows": self.rows,
            "columns": [{"name": n, "unit": u, "description": d} for n, u, d in self.columns],
            "events": self.events,
            **self.meta,
        }
        data = self.data()
        tmp = p.with_suffix(p.suffix + ".part")
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            def put(name: str, array: np.ndarray) -> None:
                info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                bio = io.BytesIO()
                np.lib.format.write_array(bio, np.ascontiguousarray(array), allow_pickle=False)
                zf.writestr(info, bio.getvalue())

            for i, name in enumerate(self.names):
                put(name, data[:, i])
            put("__meta__", np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8))
        tmp.replace(p)
        return p


def read_log(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Columns and metadata of a log file; raises ValueError for a file that is not one."""
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not an ftcstack log (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "__meta__" not in z.files:
                raise ValueError(f"{path}: not an ftcstack log (no __meta__)")
            meta = json.loads(bytes(z["__meta__"]).decode())
            cols = {name: z[name] for name in z.files if name != "__meta__"}
    except (OSError, zipfile.BadZipFile, json.JSONDecodeError, ValueError, KeyError) as err:
        raise ValueError(f"{path}: not an ftcstack log ({err})") from None
    if meta.get("format") != FORMAT_NAME:
        raise ValueError(f"{path}: not an ftcstack log (format {meta.get('format')!r})")
    order = [c["name"] for c in meta["columns"]]
    return {name: cols[name] for name in order}, meta
