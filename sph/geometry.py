"""Initial particles: the reservoir and tail water on a lattice, and the Lennard-Jones wall and gate rows.

Fluid particles sit at the centres of dr x dr squares, so a lattice of n_x by n_y particles fills exactly
n_x dr by n_y dr; wall particles lie on the walls (bed y = 0, back wall x = 0, far wall x = L) and the gate
on x = gate_x, spaced `wall_spacing` dr apart. Only what the problem holds is built: no tail particles for a
dry bed, no gate unless it is lifted or the water settles behind it.
"""
from dataclasses import dataclass

import numpy as np

RESERVOIR, TAIL = 0, 1


@dataclass(frozen=True)
class Geometry:
    length: float
    height: float
    gate_x: float
    h0: float
    h1: float


@dataclass
class Particles:
    x: np.ndarray
    y: np.ndarray
    body: np.ndarray  # RESERVOIR or TAIL, the body each particle started in
    wall_x: np.ndarray
    wall_y: np.ndarray
    gate_x: np.ndarray  # gate particles (empty when there is no gate)
    gate_y: np.ndarray
    represented: dict  # the depths and widths the lattice represents exactly


def _block(x_lo, x_hi, h, dr):
    nx, ny = int(round((x_hi - x_lo) / dr)), int(round(h / dr))
    xs = x_lo + (np.arange(nx) + 0.5) * (x_hi - x_lo) / nx if nx else np.empty(0)
    ys = (np.arange(ny) + 0.5) * dr
    X, Y = np.meshgrid(xs, ys)
    return X.ravel(), Y.ravel(), ny * dr


def _row(a, b, spacing):
    n = max(int(round((b - a) / spacing)), 1)
    return a + np.arange(n + 1) * (b - a) / n


def build_particles(geo: Geometry, dr: float, wall_spacing: float, with_gate: bool) -> Particles:
    """Lattice fluid, walls and (optionally) the gate. Columns are spread to fill each width exactly; depths are
    whole numbers of dr (the represented depths are returned, so volume checks use the real ones)."""
    xr, yr, h0_rep = _block(0.0, geo.gate_x, geo.h0, dr)
    parts = [(xr, yr, np.full(xr.size, RESERVOIR, np.int8))]
    h1_rep = 0.0
    if geo.h1 > 0:
        xt, yt, h1_rep = _block(geo.gate_x, geo.length, geo.h1, dr)
        parts.append((xt, yt, np.full(xt.size, TAIL, np.int8)))
    x = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    body = np.concatenate([p[2] for p in parts])
    ws = wall_spacing * dr
    bed = _row(0.0, geo.length, ws)
    side = _row(0.0, geo.height, ws)[1:]
    wall_x = np.concatenate([bed, np.zeros(side.size), np.full(side.size, geo.length)])
    wall_y = np.concatenate([np.zeros(bed.size), side, side])
    if with_gate:
        gate_y = _row(0.0, geo.height, ws)[1:]
        gate_x = np.full(gate_y.size, geo.gate_x)
    else:
        gate_x = gate_y = np.empty(0)
    return Particles(x, y, body, wall_x, wall_y, gate_x, gate_y,
                     {"h0": h0_rep, "h1": h1_rep, "volume": x.size * dr * dr})
