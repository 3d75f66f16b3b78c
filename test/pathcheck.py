"""Comparison of path segments shared by the path tests."""

from __future__ import annotations

import numpy as np

from dpf_control.core.paths.geometry import Line, Segment, wrap_angle


def same_segment(a: Segment, b: Segment, tol: float = 1e-9) -> bool:
    """Same kind, same geometry within ``tol`` (start angles compared modulo 2 pi)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, Line):
        return np.allclose(a.start, b.start, atol=tol) and np.allclose(a.end, b.end, atol=tol)
    return (np.allclose(a.center, b.center, atol=tol) and abs(a.radius - b.radius) <= tol
            and abs(a.sweep - b.sweep) <= tol
            and abs(wrap_angle(a.start_angle - b.start_angle)) <= tol)
