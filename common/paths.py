"""Waypoints of `go` and `curve` in the body frame at the start of the command (forward, left, up; m).

Shared by the sim (which flies them) and the driver's guard (which checks them against the map).

The sim reads `go x y z` and `curve` coordinates as x forward, y left, z up
(cm), and flies a curve as straight segments along the arc through the
start point and both given points.
"""

from __future__ import annotations

import numpy as np

CURVE_SEGMENTS = 6


def go_waypoints(x_cm: int, y_cm: int, z_cm: int) -> list[np.ndarray]:
    return [np.array([x_cm, y_cm, z_cm], dtype=float) / 100.0]


def curve_waypoints(
    p1_cm: tuple[int, int, int], p2_cm: tuple[int, int, int], segments: int = CURVE_SEGMENTS
) -> list[np.ndarray]:
    a = np.asarray(p1_cm, dtype=float) / 100.0
    b = np.asarray(p2_cm, dtype=float) / 100.0
    axb = np.cross(a, b)
    area = float(np.dot(axb, axb))
    if area < 1e-12:
        return [a, b]
    centre = np.cross(np.dot(a, a) * b - np.dot(b, b) * a, axb) / (2.0 * area)
    radius = float(np.linalg.norm(centre))
    u = -centre / radius
    w = np.cross(axb / np.sqrt(area), u)
    rel = b - centre
    end = float(np.arctan2(np.dot(rel, w), np.dot(rel, u))) % (2.0 * np.pi)
    angles = np.linspace(0.0, end, segments + 1)[1:]
    points = [centre + radius * (np.cos(t) * u + np.sin(t) * w) for t in angles]
    points[-1] = b
    return points
