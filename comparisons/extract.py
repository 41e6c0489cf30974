"""Reduce any solver's fields to the common measured quantities.

Definitions (the same for every solver):
- free surface eta(x): height of water above the bed in each column (VOF: sum of alpha * dy; SPH: the top of
  the kernel-interpolated fluid fraction's 0.5 level, see `eta_from_particles`);
- front: the most downstream x where eta > h1 + threshold * h0, with threshold 0.02 on a dry bed (a single
  particle layer of an h0/20 resolution counts) and 0.1 on a wet bed (above the surface noise of still tail
  water, about one particle at coarse SPH resolutions, and below every bore jump (h2 - h1)/h0 of the shipped
  scenes, the smallest being 0.14 at h1/h0 = 0.7);
- front speed: the least-squares slope of x_front(t) over the scene's window.
"""
from __future__ import annotations

import numpy as np

FRONT_THRESHOLD_DRY = 0.02  # of h0
FRONT_THRESHOLD_WET = 0.1  # of h0


def front_from_profile(x: np.ndarray, eta: np.ndarray, h0: float, h1: float) -> float:
    """Most downstream x with eta > h1 + threshold * h0, linearly interpolated to the crossing; NaN if none."""
    x, eta = np.asarray(x, float), np.asarray(eta, float)
    level = h1 + (FRONT_THRESHOLD_WET if h1 > 0 else FRONT_THRESHOLD_DRY) * h0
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


def field_table(t: float, x: np.ndarray, y: np.ndarray, phi, psi, u, v, max_columns: int = 2000) -> dict:
    """The `field.csv` rows of one time from gridded fields (rows = y): wet points (phi >= 0.5) only, every
    k-th column so that at most `max_columns` remain."""
    step = max(1, int(np.ceil(x.size / max_columns)))
    cols = slice(None, None, step)
    phi, psi, u, v = (np.asarray(a, float)[:, cols] for a in (phi, psi, u, v))
    yy, xx = np.meshgrid(y, x[cols], indexing="ij")
    wet = phi >= 0.5
    return {"t": np.full(int(wet.sum()), float(t)), "x": xx[wet], "y": yy[wet], "phi": phi[wet], "psi": psi[wet],
            "u": u[wet], "v": v[wet]}


def pressure_table(t: np.ndarray, probes, p: np.ndarray) -> dict[str, np.ndarray]:
    """The contract's pressure table from the pressure p (nt, probes) at the times t of every probe (x, y)."""
    t, p = np.asarray(t, float), np.asarray(p, float).reshape(len(t), len(probes))
    n = t.size
    return {"t": np.tile(t, len(probes)), "probe": np.repeat(np.arange(len(probes)), n),
            "x": np.repeat([x for x, _ in probes], n).astype(float),
            "y": np.repeat([y for _, y in probes], n).astype(float), "p": p.T.ravel()}
