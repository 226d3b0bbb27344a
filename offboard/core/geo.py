"""Local NED metres -> latitude / longitude on the flat earth about an origin, pure.

Ground stations draw the vehicle from GLOBAL_POSITION_INT (degrees, metres above mean sea
level); the vehicle reports LOCAL_POSITION_NED (metres from its local origin). The map uses
the very flat-earth model that places global mission items
(:meth:`offboard.core.mission.items.Home.ned_from_global`: a sphere of the WGS-84 equatorial
radius ``a``), so a vehicle drawn on a waypoint is on that waypoint::

    lat = lat0 + north / a,   lon = lon0 + east / (a cos lat0),   alt = alt0 - down

(angles in radians). Against the WGS-84 tangent plane this is off by at most 0.7 % of the
north-south distance (the meridian radius is smaller than ``a``), the same for the map and the
missions: both change together or not at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.core.mission.items import EARTH_RADIUS_M

MAX_ORIGIN_LAT_DEG = 89.0
"""No origin closer to a pole than this (cos lat0 -> 0): the mission config's own bound."""


@dataclass(frozen=True)
class GeoPoint:
    """A position on the globe.

    Attributes:
        lat_deg: latitude, degrees north (-90..90).
        lon_deg: longitude, degrees east, in [-180, 180).
        alt_m: altitude above mean sea level, m.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float


def wrap_lon_deg(lon_deg: float) -> float:
    """``lon_deg`` wrapped into [-180, 180)."""
    return (lon_deg + 180.0) % 360.0 - 180.0


def global_from_local_ned(
    origin: GeoPoint, north_m: float, east_m: float, down_m: float
) -> GeoPoint:
    """The point ``north_m``, ``east_m``, ``down_m`` (local NED, m) from ``origin``.

    Raises:
        ValueError: ``origin`` lies within 1 degree of a pole.
    """
    if not abs(origin.lat_deg) <= MAX_ORIGIN_LAT_DEG:
        raise ValueError(f"origin latitude {origin.lat_deg:g} deg: too close to a pole")
    lat_deg = origin.lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    east_scale_m = EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg))
    lon_deg = origin.lon_deg + math.degrees(east_m / east_scale_m)
    return GeoPoint(lat_deg, wrap_lon_deg(lon_deg), origin.alt_m - down_m)


__all__ = ["MAX_ORIGIN_LAT_DEG", "GeoPoint", "global_from_local_ned", "wrap_lon_deg"]
