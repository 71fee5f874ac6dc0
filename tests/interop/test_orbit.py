"""Orbit (PX4's MAV_CMD_DO_ORBIT): the commander flies a circle at a constant speed, tangential
velocity and centripetal acceleration fed forward; entered at the circle's nearest point; any
other mode ends it where the reference is. Driven over MAVLink (in-memory link, vehicle clock).
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as C

from ftcstack.topics import NavState, px4_custom_mode
from support.gcs import NAN, Gcs


def _orbit_cmd(g: Gcs, radius: float, speed: float, lat: float = NAN, lon: float = NAN,
               alt: float = NAN) -> int:
    return g.result(C.MAV_CMD_DO_ORBIT, radius, speed, 0, 0, lat, lon, alt)


def test_do_orbit_flies_the_circle_at_its_speed_and_hold_ends_it() -> None:
    """Quad at 5 m, DO_ORBIT radius 8 m clockwise at 3 m/s about the present position (NaN
    centre = here, PX4's meaning) at 8 m AMSL-relative height: ACCEPTED, HEARTBEAT in PX4's
    POSCTL/ORBIT custom mode; after the entry and the speed ramp the true path stays within
    0.4 m of the radius at 3 m/s +- 0.15 and turns clockwise (bearing from north increasing);
    Hold then stops on the circle."""
    g = Gcs("quad_x4")
    g.hover(5.0)
    centre = g.sim.plant.truth().pos_ned_m.copy()
    alt_amsl = g.ep.home_alt_amsl() + 8.0
    assert _orbit_cmd(g, 8.0, 3.0, alt=alt_amsl) == C.MAV_RESULT_ACCEPTED
    assert g.cmdr.nav_state == NavState.ORBIT
    hb = g.heartbeat()
    assert hb.custom_mode == px4_custom_mode(NavState.ORBIT) == (3 << 16) | (1 << 24)
    g.run_s(12.0)                        # entry (8 m out), climb to 8 m and the ramp to 3 m/s
    radii, speeds, bearings, heights = [], [], [], []
    for _ in range(int(2.0 * math.pi * 8.0 / 3.0 * 250)):     # one lap at 3 m/s
        g.tick()
        tr = g.sim.plant.truth()
        d = tr.pos_ned_m - centre
        radii.append(math.hypot(d[0], d[1]))
        speeds.append(math.hypot(tr.vel_ned_m_s[0], tr.vel_ned_m_s[1]))
        bearings.append(math.atan2(d[1], d[0]))
        heights.append(-float(tr.pos_ned_m[2]))
    radii, speeds = np.array(radii), np.array(speeds)
    print(f"orbit r = 8 m at 3 m/s: radius {radii.min():.2f}..{radii.max():.2f} m, "
          f"speed {speeds.min():.2f}..{speeds.max():.2f} m/s")
    assert np.max(np.abs(radii - 8.0)) < 0.4
    assert np.max(np.abs(speeds - 3.0)) < 0.15
    turn = np.unwrap(bearings)
    assert turn[-1] - turn[0] > 1.9 * math.pi                  # clockwise from above: increasing
    assert abs(np.mean(heights) - 8.0) < 0.2
    o = g.cmdr._orbit
    assert o is not None and o.laps > 1.0
    # Hold: stops where the reference is, on the circle
    assert g.result(C.MAV_CMD_DO_SET_MODE, 1, 4, 3) == C.MAV_RESULT_ACCEPTED
    g.run_s(8.0)
    assert g.cmdr.nav_state == NavState.AUTO_LOITER and g.cmdr._orbit is None
    tr = g.sim.plant.truth()
    d = tr.pos_ned_m - centre
    assert abs(math.hypot(d[0], d[1]) - 8.0) < 2.0 and math.hypot(*tr.vel_ned_m_s[:2]) < 0.3


def test_do_orbit_refusals_and_anticlockwise() -> None:
    """On the ground: DENIED; radius beyond PX4's MC_ORBIT_RAD_MAX default (1000 m) or a speed
    beyond 20 m/s: DENIED, mode unchanged; Orbit is not selectable by DO_SET_MODE; a negative
    radius orbits anticlockwise; a second DO_ORBIT with NaN centre keeps the present centre."""
    g = Gcs("quad_x4")
    g.wait_ready()
    assert _orbit_cmd(g, 10.0, 2.0) == C.MAV_RESULT_DENIED            # not flying
    g.hover(5.0)
    assert _orbit_cmd(g, 2000.0, 2.0) == C.MAV_RESULT_DENIED
    assert _orbit_cmd(g, 10.0, 25.0) == C.MAV_RESULT_DENIED
    assert g.cmdr.nav_state == NavState.AUTO_LOITER
    assert g.result(C.MAV_CMD_DO_SET_MODE, 1, 3, 1) != C.MAV_RESULT_ACCEPTED   # POSCTL/ORBIT
    centre = g.sim.plant.truth().pos_ned_m.copy()
    assert _orbit_cmd(g, -6.0, 2.0) == C.MAV_RESULT_ACCEPTED
    g.run_s(10.0)
    bearings = []
    for _ in range(4 * 250):
        g.tick()
        d = g.sim.plant.truth().pos_ned_m - centre
        bearings.append(math.atan2(d[1], d[0]))
    turn = np.unwrap(bearings)
    assert turn[-1] - turn[0] < -1.0                               # anticlockwise: decreasing
    c0 = g.cmdr._orbit.centre_ne.copy()
    assert _orbit_cmd(g, NAN, 1.5) == C.MAV_RESULT_ACCEPTED          # new speed, same centre/radius
    o = g.cmdr._orbit
    assert np.allclose(o.centre_ne, c0) and o.radius_m == 6.0 and o.speed_m_s == -1.5
