"""The reservoir share on a grid at a physical smoothing length: the one field every interface measurement is
taken from (comparisons.interfaces), made the same way from any solver's samples of the water.

A sample j is a piece of water: its centre r_j, volume V_j and reservoir share psi_j (an SPH particle: V = m/rho,
psi = 1 for reservoir water, 0 for tail water; a VOF cell: V = area x alpha, psi = the normalised tracer). On a
grid of spacing L/2:

    phi(r) = sum_j V_j W(|r - r_j|, L)                       water fraction, about 1 inside the water
    psi(r) = sum_j V_j psi_j W(|r - r_j|, L) / phi(r)        reservoir share (Shepard 1968 normalisation)

with the Wendland (1995) C2 kernel in 2D, W(r, L) = 7 / (4 pi L^2) (1 - q/2)^4 (1 + 2q) for q = r/L < 2. L is
the scene's `interface.smoothing`, a physical length that does not shrink with the run's spacing, so a finer
run sharpens the flow and not the measurement. A sample set coarser than L cannot resolve it: VOF cells wider
than L/2 are split into sub-cells of their own value (the piecewise-constant field, integrated exactly enough);
SPH particles cannot be split, so a run with dr > L is smoothed at dr instead (`smoothing_used`), and the report
marks it. Samples are mirrored in the bed and the end walls within 2L, so that phi is about 1 at a wall.

The grid covers the mixing zone only: the columns (of width L/2) whose water holds both bodies (column share
between MIXED and 1 - MIXED) or where the column share crosses one half, widened by ZONE_MARGIN L on each side,
from the bed to 2L above the highest sample there. Points with phi < KEPT_PHI are left out, so that the free
surface (phi = 0.5) can still be contoured from the stored points.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

MIXED = 0.02           # a column holds both bodies when each has at least this share of its water
ZONE_MARGIN = 4.0      # L on each side of the mixed columns
KEPT_PHI = 0.05        # grid points with less water than this are not stored
DIGITS = 4             # phi and psi are stored to 1e-4
EMPTY = 1e-6           # VOF cells with less water than this are not samples
_W_NORM = 7.0 / (4.0 * math.pi)


@njit(cache=True)
def _wendland(r, L):
    q = r / L
    if q >= 2.0:
        return 0.0
    a = 1.0 - 0.5 * q
    return _W_NORM / (L * L) * a * a * a * a * (1.0 + 2.0 * q)


@njit(cache=True)
def _scatter(px, py, vol, share, L, x0, dx, nx, ny, phi, res):
    reach = 2.0 * L
    for k in range(px.shape[0]):
        i_lo = max(int(math.ceil((px[k] - reach - x0) / dx)), 0)
        i_hi = min(int(math.floor((px[k] + reach - x0) / dx)), nx - 1)
        j_lo = max(int(math.ceil((py[k] - reach) / dx)), 0)
        j_hi = min(int(math.floor((py[k] + reach) / dx)), ny - 1)
        for j in range(j_lo, j_hi + 1):
            gy = j * dx - py[k]
            for i in range(i_lo, i_hi + 1):
                gx = x0 + i * dx - px[k]
                wk = vol[k] * _wendland(math.sqrt(gx * gx + gy * gy), L)
                phi[j, i] += wk
                res[j, i] += wk * share[k]


@dataclass(frozen=True)
class ShareField:
    """phi and psi on the grid x (columns) by y (rows); psi is NaN where phi = 0."""
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    psi: np.ndarray
    smoothing: float


def smoothing_used(smoothing: float, spacing: float) -> float:
    """The smoothing length a field is made with: the scene's L, or the run's spacing where that is coarser."""
    return max(float(smoothing), float(spacing))


def mixing_zone(x, vol, share, L: float, length: float) -> tuple[float, float] | None:
    """[x_lo, x_hi] of the mixing zone (module docstring); None when no column holds both bodies."""
    width = 0.5 * L
    n = int(math.ceil(length / width))
    idx = np.clip((np.asarray(x) / width).astype(np.int64), 0, n - 1)
    water = np.bincount(idx, weights=vol, minlength=n)
    reservoir = np.bincount(idx, weights=vol * share, minlength=n)
    wet = water > 0
    s = np.where(wet, reservoir / np.where(wet, water, 1.0), np.nan)
    mixed = wet & (s > MIXED) & (s < 1.0 - MIXED)
    cols = np.nonzero(wet)[0]
    crossing = cols[:-1][(s[cols[:-1]] >= 0.5) & (s[cols[1:]] < 0.5)] if cols.size > 1 else cols[:0]
    chosen = np.union1d(np.nonzero(mixed)[0], np.union1d(crossing, crossing + 1))
    if chosen.size == 0:
        return None
    lo = max(0.0, chosen.min() * width - ZONE_MARGIN * L)
    hi = min(length, (chosen.max() + 1) * width + ZONE_MARGIN * L)
    return lo, hi


def share_field(x, y, vol, share, smoothing: float, length: float) -> ShareField | None:
    """phi and psi at smoothing length `smoothing` on the mixing zone's grid (module docstring); None when the
    samples hold no mixing zone (one body only)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    vol, share = np.asarray(vol, float), np.asarray(share, float)
    L = float(smoothing)
    zone = mixing_zone(x, vol, share, L, length)
    if zone is None:
        return None
    dx = 0.5 * L
    reach = 2.0 * L
    x_lo, x_hi = math.floor(zone[0] / dx) * dx, math.ceil(zone[1] / dx) * dx
    near = (x >= x_lo - reach) & (x <= x_hi + reach)
    x, y, vol, share = x[near], y[near], vol[near], share[near]
    mx, my, mv, ms = [x], [y], [vol], [share]
    for sel, fx, fy in ((y < reach, x, -y), (x < reach, -x, y), (x > length - reach, 2 * length - x, y)):
        for lst, a in ((mx, fx), (my, fy), (mv, vol), (ms, share)):
            lst.append(a[sel])
    px, py, pv, ps = (np.concatenate(a) for a in (mx, my, mv, ms))
    nx = int(round((x_hi - x_lo) / dx)) + 1
    ny = int(math.ceil((float(y.max()) + reach) / dx)) + 1 if y.size else 1
    phi, res = np.zeros((ny, nx)), np.zeros((ny, nx))
    _scatter(px, py, pv, ps, L, x_lo, dx, nx, ny, phi, res)
    with np.errstate(invalid="ignore", divide="ignore"):
        psi = np.where(phi > 0, res / phi, np.nan)
    return ShareField(x_lo + np.arange(nx) * dx, np.arange(ny) * dx, phi, psi, L)


def cell_samples(xc, yc, dx: float, dy: float, alpha, share, smoothing: float):
    """VOF cells as samples (x, y, volume, share): cells wider than L/2 split into n x n sub-cells of the cell's
    own alpha and share (n = ceil(2 max(dx, dy) / L)); empty cells left out."""
    xc, yc = np.asarray(xc, float).ravel(), np.asarray(yc, float).ravel()
    alpha, share = np.asarray(alpha, float).ravel(), np.nan_to_num(np.asarray(share, float).ravel())
    wet = alpha > EMPTY
    xc, yc, alpha, share = xc[wet], yc[wet], alpha[wet], share[wet]
    n = max(1, int(math.ceil(2.0 * max(dx, dy) / smoothing - 1e-9)))
    offsets = (np.arange(n) + 0.5) / n - 0.5
    ox, oy = np.meshgrid(offsets * dx, offsets * dy)
    x = (xc[:, None] + ox.ravel()[None, :]).ravel()
    y = (yc[:, None] + oy.ravel()[None, :]).ravel()
    vol = np.repeat(alpha * dx * dy / (n * n), n * n)
    return x, y, vol, np.repeat(share, n * n)


def share_table(t: float, f: ShareField | None) -> dict[str, np.ndarray]:
    """The `share.csv` rows of one time: grid points with phi >= KEPT_PHI, phi and psi to DIGITS decimals."""
    if f is None:
        return {c: np.zeros(0) for c in ("t", "x", "y", "phi", "psi")}
    yy, xx = np.meshgrid(f.y, f.x, indexing="ij")
    kept = f.phi >= KEPT_PHI
    return {"t": np.full(int(kept.sum()), float(t)), "x": xx[kept], "y": yy[kept],
            "phi": np.round(f.phi[kept], DIGITS), "psi": np.round(f.psi[kept], DIGITS)}
