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

from dataclasses import dataclass

import numpy as np
from numba import njit

from sph.kernel import w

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


# --- particles -> fields --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FractionGrid:
    """Kernel-interpolated fluid fraction phi and reservoir fraction psi on a regular grid (rows = y)."""
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray  # sum_j (m_j/rho_j) W(r - r_j), about 1 inside the water and 0 outside
    psi: np.ndarray  # share of phi carried by reservoir particles (NaN where phi < 0.5)


@njit(cache=True)
def _scatter_fractions(px, py, vol, reservoir, h, x0, y0, dx, nx, ny, phi, res):
    reach = 2.0 * h
    for k in range(px.shape[0]):
        i_lo = max(int(np.ceil((px[k] - reach - x0) / dx)), 0)
        i_hi = min(int(np.floor((px[k] + reach - x0) / dx)), nx - 1)
        j_lo = max(int(np.ceil((py[k] - reach - y0) / dx)), 0)
        j_hi = min(int(np.floor((py[k] + reach - y0) / dx)), ny - 1)
        for j in range(j_lo, j_hi + 1):
            gy = y0 + j * dx - py[k]
            for i in range(i_lo, i_hi + 1):
                gx = x0 + i * dx - px[k]
                wk = vol[k] * w(np.sqrt(gx * gx + gy * gy), h)
                phi[j, i] += wk
                if reservoir[k]:
                    res[j, i] += wk


def fraction_grid(x, y, rho, body, mass: float, h: float, length: float, top: float, spacing: float,
                  rho_ref: float = 1000.0) -> FractionGrid:
    """phi and psi on a grid of the given spacing over [0, length] x [0, top]. Particles are mirrored in the
    bed and both end walls (within 2h), so that phi is about 1 at a wall instead of 1/2; an isolated droplet
    has phi < 0.5 and is not part of the surface."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    vol = mass / np.asarray(rho, float)
    res = np.asarray(body) == 0
    reach = 2.0 * h
    mx, my, mv, mr = [x], [y], [vol], [res]
    for sel, fx, fy in ((y < reach, x, -y), (x < reach, -x, y), (x > length - reach, 2 * length - x, y)):
        mx.append(fx[sel]), my.append(fy[sel]), mv.append(vol[sel]), mr.append(res[sel])
    px, py, pv, pr = (np.concatenate(a) for a in (mx, my, mv, mr))
    nx, ny = int(round(length / spacing)) + 1, int(np.ceil(top / spacing)) + 1
    phi = np.zeros((ny, nx))
    resf = np.zeros((ny, nx))
    _scatter_fractions(px, py, pv, pr, h, 0.0, 0.0, spacing, nx, ny, phi, resf)
    with np.errstate(invalid="ignore", divide="ignore"):
        psi = np.where(phi >= 0.5, resf / phi, np.nan)
    return FractionGrid(np.arange(nx) * spacing, np.arange(ny) * spacing, phi, psi)


def eta_from_fraction(grid: FractionGrid) -> np.ndarray:
    """Free surface per column: the highest y where phi crosses 0.5 (linear between grid points); 0 if dry."""
    phi, y = grid.phi, grid.y
    wet = phi >= 0.5
    eta = np.zeros(phi.shape[1])
    has = wet.any(axis=0)
    top = phi.shape[0] - 1 - np.argmax(wet[::-1], axis=0)  # highest wet row of each column
    cols = np.nonzero(has)[0]
    for c in cols:
        j = top[c]
        if j + 1 < phi.shape[0]:
            a, b = phi[j, c], phi[j + 1, c]
            eta[c] = y[j] + (a - 0.5) / (a - b) * (y[j + 1] - y[j])
        else:
            eta[c] = y[j]
    return eta


def interface_in_rows(share: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Reservoir/tail interface in each row of a reservoir-share field (NaN outside the water): the most
    downstream x where the share crosses 0.5 from above into tail water (linear between grid points); NaN
    where a row holds no such crossing (for instance above the tail water, where the reservoir meets air).
    The one rule for every solver: SPH passes psi, VOF the normalised tracer."""
    out = np.full(share.shape[0], np.nan)
    for j, row in enumerate(share):
        res = np.nonzero(row >= 0.5)[0]
        if res.size == 0:
            continue
        i = res[-1]
        if i + 1 < row.size and np.isfinite(row[i + 1]):
            a, b = row[i], row[i + 1]
            out[j] = x[i] + (a - 0.5) / (a - b) * (x[i + 1] - x[i])
    return out


def interface_from_fraction(grid: FractionGrid, heights: np.ndarray) -> np.ndarray:
    """The interface (see `interface_in_rows`) at the given heights, from the grid rows nearest to them."""
    rows = np.abs(grid.y[None, :] - np.asarray(heights, float)[:, None]).argmin(axis=1)
    return interface_in_rows(grid.psi[rows], grid.x)


def depth_averaged_velocity(x, u, columns: np.ndarray) -> np.ndarray:
    """Mean horizontal velocity of the (equal-mass) particles in each column bin centred on `columns`; with a
    uniform particle density this is the depth average. NaN for an empty column."""
    dx = columns[1] - columns[0]
    idx = np.floor((np.asarray(x) - columns[0]) / dx + 0.5).astype(int)
    ok = (idx >= 0) & (idx < columns.size)
    s = np.bincount(idx[ok], weights=np.asarray(u)[ok], minlength=columns.size)
    n = np.bincount(idx[ok], minlength=columns.size)
    with np.errstate(invalid="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)
