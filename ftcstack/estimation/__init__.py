"""ftcstack.estimation: the state estimator (15-state error-state EKF) and its geodesy."""

from ftcstack.estimation.ekf import AttitudePositionEkf, EkfHealth, EkfSettings
from ftcstack.estimation.geo import EARTH_RADIUS_M, LocalFrame, MapProjection

__all__ = [
    "AttitudePositionEkf", "EkfHealth", "EkfSettings", "EARTH_RADIUS_M", "LocalFrame",
    "MapProjection",
]
