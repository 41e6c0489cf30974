"""Fixed wall particles (Adami, Hu & Adams 2012, "A generalized wall boundary condition for smoothed particle
hydrodynamics", J. Comput. Phys. 231): the second wall model beside the study's Lennard-Jones segments
(`sph.walls = "particles"`).

Layers of particles at spacing dr fill the outside of the bed and of both end walls to the depth of the support
2h, so that a fluid particle next to a wall has a full kernel. Before every force evaluation each wall particle w
takes its pressure from the fluid particles f around it (Adami eq. 27, static walls):
    p_w = ( sum_f p_f W_wf + g . sum_f rho_f (r_w - r_f) W_wf ) / sum_f W_wf,   g = (0, -g),
and the density of that pressure from the Tait equation, rho_w = rho0 (1 + p_w / B)^(1/gamma). A fluid particle
then feels the wall particles through the same pressure term and continuity as a fluid neighbour (wall velocity
0), and the Shepard filter averages over them too. Free slip: no viscous term with the wall, the study's
frictionless wall. No slip: the artificial viscosity with the wall particle moving at 2 v_wall - u~ = -u~, u~ the
Shepard average of the fluid velocity around it (Adami eq. 22-23). Neither pressure is clamped: clamping the
fluid's at 0 in wall pairs (so that a wall would never pull) broke the balance of continuity and momentum and
let a receding particle in tension gain energy (measured: the dry-bed run-back scene rose by 1.9 % of its
potential energy and failed; unclamped 4e-5). The extrapolated wall is not derived from a potential, so it does
a little work on the water (the hard scenes gain up to 5e-4 of their potential energy, against 5e-5 with the
Lennard-Jones walls).

A pressure-only wall has no restoring force where the water's pressure vanishes: a particle displaced toward the
wall feels a push proportional to the ambient pressure, and in a thin fast front that is about 0 (measured: the
Koshizuka & Oka front's bottom particles sank to 0.04 dr of the bed by 0.26 s, and at h0/20 a particle left
through the bed at 0.17 s). So the study's Lennard-Jones segments stay in place as a backstop, at their reach
dr/2: a particle at its lattice distance dr/2 or farther never feels them, and the kernel is whole either way.
The gate is a Lennard-Jones segment in both models: it is thin, with water on both sides.

The wall particles sit on regular lattices ("rects", one per wall), so the wall particles within reach of a
point are found from its coordinates, without a neighbour list.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from sph.geometry import Geometry
from sph.kernel import w
from sph.problem import RHO0
from sph.terms import GAMMA, tait_pressure

SLIPS = ("free-slip", "no-slip")


class WallParticles(NamedTuple):
    """The wall particles: positions, P/rho^2 and the velocity the fluid sees (filled by `extrapolate`), and the
    lattices they sit on, one row (x of the first column, y of the first row, columns, rows, index of the
    first particle, spacing) per wall."""
    x: np.ndarray
    y: np.ndarray
    pr: np.ndarray  # P_w / rho_w^2
    p: np.ndarray   # P_w
    rho: np.ndarray  # rho_w
    u: np.ndarray
    v: np.ndarray
    rects: np.ndarray  # (walls, 6), float64


def layers(dr: float, h: float) -> int:
    """Layers that fill the support 2h behind a wall whose first layer sits dr/2 behind it."""
    return int(math.ceil(2.0 * h / dr - 0.5 + 1e-9))


def build(geometry: Geometry, dr: float, h: float) -> WallParticles:
    """The bed (reaching past both end walls, so that it fills the corners) and the two end walls up to the tank
    top, each a lattice of spacing dr whose first layer is dr/2 outside the fluid."""
    n, L = layers(dr, h), geometry.length
    ny = int(math.ceil(geometry.height / dr))
    nxb = int(math.ceil((L + 2 * n * dr) / dr))
    rects = []
    offset = 0
    for x0, y0, nx, nyr in ((-(n - 0.5) * dr, -(n - 0.5) * dr, nxb, n), (-(n - 0.5) * dr, 0.5 * dr, n, ny),
                            (L + 0.5 * dr, 0.5 * dr, n, ny)):
        rects.append((x0, y0, nx, nyr, offset, dr))
        offset += nx * nyr
    xs, ys = [], []
    for x0, y0, nx, nyr, *_ in rects:
        X, Y = np.meshgrid(x0 + dr * np.arange(nx), y0 + dr * np.arange(nyr))
        xs.append(X.ravel())
        ys.append(Y.ravel())
    x, y = np.concatenate(xs), np.concatenate(ys)
    return WallParticles(x, y, np.zeros(x.size), np.zeros(x.size), np.full(x.size, RHO0), np.zeros(x.size),
                         np.zeros(x.size), np.array(rects, dtype=np.float64))


def none() -> WallParticles:
    """No wall particles (the Lennard-Jones model), with the arrays' types."""
    e = np.zeros(0)
    return WallParticles(*(e.copy() for _ in range(7)), np.zeros((0, 6)))


@njit(inline="always", cache=True)
def index_range(c, first, n, reach, dr):
    """The lattice indices a with |first + a dr - c| < reach (inclusive bounds; empty when lo > hi)."""
    lo = max(int(math.ceil((c - reach - first) / dr)), 0)
    hi = min(int(math.floor((c + reach - first) / dr)), n - 1)
    return lo, hi


@njit(inline="always", cache=True)
def lattice_window(rects, q, xc, yc, reach):
    """The block of lattice q's particles within `reach` of (xc, yc) in each coordinate: (index of its first
    particle, columns, first and last column, first and last row); loop rows b and columns a over it, particle
    offset + b columns + a."""
    x0, y0, ncol, nrow = rects[q, 0], rects[q, 1], int(rects[q, 2]), int(rects[q, 3])
    offset, spacing = int(rects[q, 4]), rects[q, 5]
    a_lo, a_hi = index_range(xc, x0, ncol, reach, spacing)
    b_lo, b_hi = index_range(yc, y0, nrow, reach, spacing)
    return offset, ncol, a_lo, a_hi, b_lo, b_hi


@njit(cache=True)
def extrapolate(x, y, u, v, rho, wx, wy, wpr, wp, wrho, wu, wv, rects, h, rho0, b, g, no_slip):
    """Each wall particle's pressure (Adami eq. 27), its density and P/rho^2, and the velocity the fluid sees
    (-u~ with no slip, else 0), from every fluid particle (x, y, u, v, rho) within 2h. One thread, in particle
    order: the sums are scattered from the fluid, and only particles near a wall find any."""
    nw = wx.shape[0]
    sw = np.zeros(nw)
    sp = np.zeros(nw)
    su = np.zeros(nw)
    sv = np.zeros(nw)
    reach = 2.0 * h
    support2 = reach * reach
    for j in range(x.shape[0]):
        xj, yj, rj = x[j], y[j], rho[j]
        pj = tait_pressure(rj, rho0, b)
        for q in range(rects.shape[0]):
            off, ncol, a_lo, a_hi, b_lo, b_hi = lattice_window(rects, q, xj, yj, reach)
            for bb in range(b_lo, b_hi + 1):
                for aa in range(a_lo, a_hi + 1):
                    k = off + bb * ncol + aa
                    dx = wx[k] - xj
                    dy = wy[k] - yj
                    d2 = dx * dx + dy * dy
                    if d2 < support2:
                        wk = w(math.sqrt(d2), h)
                        sw[k] += wk
                        sp[k] += (pj - rj * g * dy) * wk  # g . (r_w - r_f) = -g dy
                        su[k] += u[j] * wk
                        sv[k] += v[j] * wk
    for k in range(nw):
        p = sp[k] / sw[k] if sw[k] > 0.0 else 0.0
        rw = rho0 * (1.0 + p / b) ** (1.0 / GAMMA)
        wp[k] = p
        wrho[k] = rw
        wpr[k] = p / (rw * rw)
        wu[k] = -su[k] / sw[k] if no_slip and sw[k] > 0.0 else 0.0
        wv[k] = -sv[k] / sw[k] if no_slip and sw[k] > 0.0 else 0.0
