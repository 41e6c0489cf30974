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
    """Kernel-interpolated fields on a regular grid (rows = y): fluid fraction phi, reservoir share psi and
    velocity (u, v); psi, u and v are NaN where phi < 0.5 (outside the water)."""
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray  # sum_j (m_j/rho_j) W(r - r_j), about 1 inside the water and 0 outside
    psi: np.ndarray  # share of phi carried by reservoir particles
    u: np.ndarray    # sum_j (m_j/rho_j) u_j W(r - r_j) / phi (Shepard-normalised)
    v: np.ndarray


@njit(cache=True)
def _scatter_fractions(px, py, pu, pv, vol, reservoir, h, x0, y0, dx, nx, ny, phi, res, mu, mv):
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
                mu[j, i] += wk * pu[k]
                mv[j, i] += wk * pv[k]
                if reservoir[k]:
                    res[j, i] += wk


def fraction_grid(x, y, rho, body, mass: float, h: float, length: float, top: float, spacing: float,
                  u=None, v=None) -> FractionGrid:
    """phi, psi, u and v on a grid of the given spacing over [0, length] x [0, top]. Particles are mirrored
    in the bed and both end walls (within 2h; the normal velocity flips), so that phi is about 1 at a wall
    instead of 1/2; an isolated droplet has phi < 0.5 and is not part of the surface. Without u, v the
    velocity is zero."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    u = np.zeros_like(x) if u is None else np.asarray(u, float)
    v = np.zeros_like(x) if v is None else np.asarray(v, float)
    vol = mass / np.asarray(rho, float)
    res = np.asarray(body) == 0
    reach = 2.0 * h
    mx, my, mu, mv, mvol, mr = [x], [y], [u], [v], [vol], [res]
    for sel, fx, fy, fu, fv in ((y < reach, x, -y, u, -v), (x < reach, -x, y, -u, v),
                                (x > length - reach, 2 * length - x, y, -u, v)):
        for lst, a in ((mx, fx), (my, fy), (mu, fu), (mv, fv), (mvol, vol), (mr, res)):
            lst.append(a[sel])
    px, py, pu, pv, pvol, pr = (np.concatenate(a) for a in (mx, my, mu, mv, mvol, mr))
    nx, ny = int(round(length / spacing)) + 1, int(np.ceil(top / spacing)) + 1
    phi, resf, mom_u, mom_v = (np.zeros((ny, nx)) for _ in range(4))
    _scatter_fractions(px, py, pu, pv, pvol, pr, h, 0.0, 0.0, spacing, nx, ny, phi, resf, mom_u, mom_v)
    wet = phi >= 0.5
    with np.errstate(invalid="ignore", divide="ignore"):
        psi, gu, gv = (np.where(wet, a / phi, np.nan) for a in (resf, mom_u, mom_v))
    return FractionGrid(np.arange(nx) * spacing, np.arange(ny) * spacing, phi, psi, gu, gv)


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
