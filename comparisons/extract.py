"""Reduce any solver's fields to the common measured quantities.

Definitions (the same for every solver):
- free surface eta(x): height of water above the bed in each column (VOF: sum of alpha * dy; SPH: the top of
  the kernel-interpolated fluid fraction's 0.5 level, see `eta_from_particles`);
- front: the most downstream x where eta > h1 + FRONT_THRESHOLD * h0 (h1 = 0 for a dry bed), so that a wet
  bed's still tail water is not taken for the front;
- front speed: the least-squares slope of x_front(t) over the scene's window.
"""
from __future__ import annotations

import numpy as np

FRONT_THRESHOLD = 0.02  # of h0


def front_from_profile(x: np.ndarray, eta: np.ndarray, h0: float, h1: float,
                       threshold: float = FRONT_THRESHOLD) -> float:
    """Most downstream x with eta > h1 + threshold * h0, linearly interpolated to the crossing; NaN if none."""
    x, eta = np.asarray(x, float), np.asarray(eta, float)
    level = h1 + threshold * h0
    above = np.nonzero(eta > level)[0]
    if above.size == 0:
        return float("nan")
    i = above[-1]
    if i + 1 >= x.size:
        return float(x[i])
    # crossing between i (above) and i + 1 (at or below)
    f = (eta[i] - level) / (eta[i] - eta[i + 1])
    return float(x[i] + f * (x[i + 1] - x[i]))


def front_speed(t: np.ndarray, x_front: np.ndarray, window: tuple[float, ...] = ()) -> float:
    """Least-squares slope dx_front/dt over t0 <= t <= t1 (the whole record when window is empty)."""
    t, x = np.asarray(t, float), np.asarray(x_front, float)
    keep = np.isfinite(x)
    if window:
        keep &= (t >= window[0]) & (t <= window[1])
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(t[keep], x[keep], 1)[0])
