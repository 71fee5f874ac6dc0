"""Helpers shared by the test modules (importable as ``support``: tests/conftest.py puts the
tests folder on sys.path). Test modules import helpers from here, never from one another.

* :mod:`support.processes` — free UDP ports, launched ``ftcstack launch`` vehicles, ``wait_for``;
* :mod:`support.mavproxy` — MAVProxy driven through its stdin;
* :mod:`support.netns` — Linux network namespaces joined by a veth pair (fleet tests).
"""
