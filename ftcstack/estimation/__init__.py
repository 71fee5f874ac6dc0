"""ftcstack.estimation: the state estimator (15-state error-state EKF) and its geodesy."""

from ftcstack.estimation.ekf import AttitudePositionEkf, EkfHealth
from ftcstack.estimation.geo import EARTH_RADIUS_M, LocalFrame, MapProjection

__all__ = [
    "AttitudePositionEkf", "EkfHealth", "EARTH_RADIUS_M", "LocalFrame", "MapProjection",
]
