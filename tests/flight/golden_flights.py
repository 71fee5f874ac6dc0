"""Reference lockstep flights whose logs must not change when the code is only reorganised.

Eight in-process lockstep flights at fixed seeds: takeoff-square-land of every shipped airframe
and five fault scenarios. :func:`column_digests` reduces a flight log to one SHA-256 per column
(the float64 bytes of the column, by name) plus a digest of the event list, so a refactor can
be checked bit for bit against digests recorded before it (``tests/data/golden_flights.json``).

Regenerate (only when a change is meant to alter a flight, and say which columns and why in
the commit message)::

    python tests/flight/golden_flights.py --write
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Callable

import numpy as np

DATA = Path(__file__).resolve().parent.parent / "data" / "golden_flights.json"

SQUARE_SEED = 5
SQUARE_AIRFRAMES = ("quad_x4", "hexa_x6", "octo_x8_coax")
#: (scenario, seed): X8 motor off, propeller damage, two motors, quad relaxed hover, GPS loss
SCENARIOS = (("x8_motor1_off_hover_square", 3), ("x8_prop_damage", 3),
             ("x8_two_motors_allowed", 3), ("quad_motor_off", 3), ("gps_loss", 3))


def column_digests(cols: dict[str, np.ndarray], events: list) -> dict[str, str]:
    """name -> sha256 of the column's float64 bytes; '__events__' -> sha256 of the events."""
    out = {name: hashlib.sha256(np.ascontiguousarray(v, dtype=np.float64).tobytes()).hexdigest()
           for name, v in cols.items()}
    out["__events__"] = hashlib.sha256(json.dumps([[float(t), str(x)] for t, x in events])
                                       .encode()).hexdigest()
    out["__rows__"] = str(len(next(iter(cols.values()))) if cols else 0)
    return out


def _square(name: str) -> Callable[[], tuple[dict, list]]:
    def run() -> tuple[dict, list]:
        from ftcstack.config import load_airframe
        from ftcstack.harness.sitl import fly_square
        sim, _, _ = fly_square(load_airframe(name), seed=SQUARE_SEED)
        return sim.log.as_dict(), list(sim.log.events)
    return run


def _scenario(name: str, seed: int) -> Callable[[], tuple[dict, list]]:
    def run() -> tuple[dict, list]:
        from ftcstack.harness.scenario import run_scenario
        res = run_scenario(name, seed=seed)
        return res.log.as_dict(), list(res.log.events)
    return run


def flights() -> dict[str, Callable[[], tuple[dict, list]]]:
    """key -> a function flying it and returning (log columns, events)."""
    out = {f"square/{a}/{SQUARE_SEED}": _square(a) for a in SQUARE_AIRFRAMES}
    out.update({f"scenario/{s}/{seed}": _scenario(s, seed) for s, seed in SCENARIOS})
    return out


def load_reference() -> dict[str, dict[str, str]]:
    return json.loads(DATA.read_text())


def _fly_one(key: str) -> tuple[str, dict[str, str], dict]:
    cols, events = flights()[key]()
    return key, column_digests(cols, events), cols


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="write tests/data/golden_flights.json")
    ap.add_argument("--keep", default="", help="also save each flight's columns (.npz) here")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(_fly_one, list(flights())))
    digests = {}
    for key, dig, cols in results:
        digests[key] = dig
        if args.keep:
            Path(args.keep).mkdir(parents=True, exist_ok=True)
            np.savez_compressed(Path(args.keep) / (key.replace("/", "__") + ".npz"), **cols)
    if args.write:
        DATA.parent.mkdir(parents=True, exist_ok=True)
        DATA.write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
        print(f"wrote {DATA}")
    else:
        ref = load_reference()
        for key, dig in digests.items():
            bad = [c for c, h in ref.get(key, {}).items() if dig.get(c) != h]
            print(key, "identical" if not bad else f"differs: {bad[:12]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
