"""Orientation estimation from IMU data: a ROS-free core and a thin ROS 2 layer.

Conventions: :mod:`orientation_estimator.core.conventions`.
"""

__version__ = '0.1.0'
