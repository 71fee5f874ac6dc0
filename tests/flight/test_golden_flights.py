"""The reorganisation changes nothing in flight: eight lockstep flights at fixed seeds give, for
every log column recorded before it (by name), bit-identical values (tests/data/golden_flights.json,
recorded on the commit before the code was reorganised; see golden_flights.py).

A column that a deliberate fix changes is listed in :data:`CHANGED_ON_PURPOSE` with its reason.
"""

from __future__ import annotations

import pytest

from golden_flights import column_digests, flights, load_reference

#: (flight key, column) -> why a deliberate change alters it
CHANGED_ON_PURPOSE: dict[tuple[str, str], str] = {}

REFERENCE = load_reference()


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(REFERENCE))
def test_flight_is_bit_identical_to_the_reference(key: str) -> None:
    cols, events = flights()[key]()
    now = column_digests(cols, events)
    ref = REFERENCE[key]
    missing = [c for c in ref if c not in now]
    changed = [c for c, h in ref.items() if c in now and now[c] != h
               and (key, c) not in CHANGED_ON_PURPOSE]
    assert not missing, f"{key}: columns gone: {missing}"
    assert not changed, f"{key}: columns changed: {changed[:20]} ({len(changed)} in all)"
