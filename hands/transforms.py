"""Homogeneous transforms from the conventions hand descriptions use (URDF xyz/rpy, DH)."""

from __future__ import annotations

import numpy as np


def xyz_rpy(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 transform of a URDF ``<origin>``: translation xyz (m), fixed-axis roll-pitch-yaw (rad)."""
    from scipy.spatial.transform import Rotation  # here: the service reads hands without scipy

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # extrinsic x-y-z = Rz·Ry·Rx
    T[:3, 3] = xyz
    return T


def dh_tail(a: float, d: float, alpha: float) -> np.ndarray:
    """The constant part of a standard DH link after its joint rotation: Tz(d)·Tx(a)·Rx(alpha)."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0, a], [0.0, c, -s, 0.0], [0.0, s, c, d], [0.0, 0.0, 0.0, 1.0]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T
