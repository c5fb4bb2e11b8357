"""Angles in degrees: the one wrap every service uses (yaw differences, headings, turns)."""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    import numpy as np

A = TypeVar("A", float, "np.ndarray")


def wrap_deg(angle: A) -> A:
    """`angle` brought into [-180, 180); element-wise for a numpy array."""
    return (angle + 180.0) % 360.0 - 180.0
