"""Contacts on a sphere with known force-closure answers, for the tests of graspdb/quality.py
and graspdb/balance.py."""

import numpy as np

from graspdb.quality import friction_cone_edges

RADIUS = 0.05  # m


def sphere_grasp(outward_dirs: np.ndarray, mu: float, m: int = 8):
    """Contacts on a sphere of RADIUS at the given outward directions, inward normals."""
    dirs = outward_dirs / np.linalg.norm(outward_dirs, axis=1, keepdims=True)
    points = RADIUS * dirs
    edges = np.stack([friction_cone_edges(-d, mu, m) for d in dirs])
    return points, edges


def equator_dirs(count: int = 3) -> np.ndarray:
    ang = 2 * np.pi * np.arange(count) / count
    return np.stack([np.cos(ang), np.sin(ang), np.zeros(count)], axis=1)


def clustered_dirs() -> np.ndarray:
    # Outward directions within 20 deg of -x, so inward normals within 20 deg of +x.
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    return np.array([[-c, s, 0.0], [-c, -s * 0.5, s * 0.8], [-c, -s * 0.5, -s * 0.8]])
