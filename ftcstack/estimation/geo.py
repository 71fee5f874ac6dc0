"""Geodesy for the estimator: WGS-84 lat/lon/alt <-> local NED (the ISA barometric formula is in
:mod:`ftcstack.frames`).

Local frame (like PX4's EKF origin): an azimuthal equidistant projection of a sphere about a
reference point (PX4 ``lib/geo``: ``MapProjection::project``/``reproject``, radius
``CONSTANTS_RADIUS_OF_EARTH`` = 6 371 000 m), so a vehicle's N/E coordinates match what PX4 and
the ground tools compute from the same lat/lon. Down is ``alt_ref - alt`` (AMSL metres).

The projection is written in a cancellation-free form: PX4 takes ``c = acos(cos_c)``, which in
double precision loses ~1 mm at metre distances; here ``c`` comes from the haversine and the
north term from ``sin(dlat) + 2 sin(lat0) cos(lat) sin^2(dlon/2)``. The equations are the same.

Being a sphere, the projection scales east and north distances by up to ~0.3 % against the
WGS-84 ellipsoid (3 cm over 10 m); PX4 accepts the same error.

Everything here works on plain floats (called per GPS sample in the hot loop).
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6371000.0
"""PX4's CONSTANTS_RADIUS_OF_EARTH (mean Earth radius), m."""



class MapProjection:
    """Azimuthal equidistant projection about (lat0, lon0) on a sphere (PX4 ``MapProjection``).

    ``project(lat, lon) -> (north_m, east_m)``; ``reproject(north_m, east_m) -> (lat, lon)``.
    The two are exact inverses (to ~1e-9 m at km range).
    """

    __slots__ = ("lat0_deg", "lon0_deg", "radius_m", "_lat0", "_lon0", "_sin_lat0", "_cos_lat0")

    def __init__(self, lat0_deg: float, lon0_deg: float, radius_m: float = EARTH_RADIUS_M) -> None:
        if not (math.isfinite(lat0_deg) and math.isfinite(lon0_deg)) or abs(lat0_deg) > 90.0:
            raise ValueError(f"bad projection reference lat={lat0_deg!r} lon={lon0_deg!r}")
        self.lat0_deg = float(lat0_deg)
        self.lon0_deg = float(lon0_deg)
        self.radius_m = float(radius_m)
        self._lat0 = math.radians(lat0_deg)
        self._lon0 = math.radians(lon0_deg)
        self._sin_lat0 = math.sin(self._lat0)
        self._cos_lat0 = math.cos(self._lat0)

    def project(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """lat/lon (deg) -> (north, east) in metres.

        x_n = k (cos lat0 sin lat - sin lat0 cos lat cos dlon) R, y_e = k cos lat sin dlon R,
        k = c / sin c, c the central angle (haversine)."""
        lat = math.radians(lat_deg)
        dlon = math.radians(lon_deg) - self._lon0
        cos_lat = math.cos(lat)
        s_half = math.sin(0.5 * dlon)
        s_dlat = math.sin(0.5 * (lat - self._lat0))
        hav = s_dlat * s_dlat + self._cos_lat0 * cos_lat * s_half * s_half
        c = 2.0 * math.asin(math.sqrt(min(max(hav, 0.0), 1.0)))
        k = c / math.sin(c) if c > 1e-12 else 1.0
        # cos lat0 sin lat - sin lat0 cos lat cos dlon, without cancellation:
        north = math.sin(lat - self._lat0) + 2.0 * self._sin_lat0 * cos_lat * s_half * s_half
        east = cos_lat * math.sin(dlon)
        return k * north * self.radius_m, k * east * self.radius_m

    def reproject(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(north, east) in metres -> lat/lon (deg); PX4 ``MapProjection::reproject``."""
        x = north_m / self.radius_m
        y = east_m / self.radius_m
        c = math.hypot(x, y)
        if c < 1e-15:
            return self.lat0_deg, self.lon0_deg
        sin_c = math.sin(c)
        cos_c = math.cos(c)
        sin_lat = cos_c * self._sin_lat0 + x * sin_c * self._cos_lat0 / c
        lat = math.asin(max(-1.0, min(1.0, sin_lat)))
        lon = self._lon0 + math.atan2(y * sin_c,
                                      c * self._cos_lat0 * cos_c - x * self._sin_lat0 * sin_c)
        lon_deg = math.degrees(lon)
        lon_deg = (lon_deg + 180.0) % 360.0 - 180.0
        return math.degrees(lat), lon_deg


class LocalFrame:
    """A local NED frame: :class:`MapProjection` about (lat0, lon0) plus down = alt0 - alt."""

    __slots__ = ("proj", "alt0_amsl_m")

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_amsl_m: float,
                 radius_m: float = EARTH_RADIUS_M) -> None:
        if not math.isfinite(alt0_amsl_m):
            raise ValueError(f"bad reference altitude {alt0_amsl_m!r}")
        self.proj = MapProjection(lat0_deg, lon0_deg, radius_m)
        self.alt0_amsl_m = float(alt0_amsl_m)

    @property
    def lat0_deg(self) -> float:
        return self.proj.lat0_deg

    @property
    def lon0_deg(self) -> float:
        return self.proj.lon0_deg

    def to_ned(self, lat_deg: float, lon_deg: float,
               alt_amsl_m: float) -> tuple[float, float, float]:
        """WGS-84 lat/lon (deg), altitude AMSL (m) -> (north, east, down) in m."""
        n, e = self.proj.project(lat_deg, lon_deg)
        return n, e, self.alt0_amsl_m - alt_amsl_m

    def to_geodetic(self, north_m: float, east_m: float,
                    down_m: float) -> tuple[float, float, float]:
        """(north, east, down) in m -> (lat_deg, lon_deg, alt_amsl_m)."""
        lat, lon = self.proj.reproject(north_m, east_m)
        return lat, lon, self.alt0_amsl_m - down_m


__all__ = ["EARTH_RADIUS_M", "MapProjection", "LocalFrame"]
