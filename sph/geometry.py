"""Initial particles (the reservoir and tail water on a lattice) and the walls and gate as line segments.

Fluid particles sit at the centres of dr x dr squares, so a lattice of n_x by n_y particles fills exactly
n_x dr by n_y dr. The bed (y = 0), the back wall (x = 0), the far wall (x = L) and the gate (x = gate_x) are
segments that repel fluid with the Lennard-Jones force of Monaghan (1994) taken from the nearest point of the
segment: the limit of a row of repulsive particles as their spacing goes to zero. A row at finite spacing is
corrugated, and its bumps trap the bottom layer (a spacing of dr/4 held it at rest and cut the bore velocity
by a quarter); the segment is smooth, which is the study's frictionless wall. Only what the problem holds is
built: no tail particles for a dry bed, no gate unless it is lifted or the water settles behind it.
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

    def walls(self) -> np.ndarray:
        """Bed, back wall and far wall as segments (x_a, y_a, x_b, y_b)."""
        return np.array([[0.0, 0.0, self.length, 0.0], [0.0, 0.0, 0.0, self.height],
                         [self.length, 0.0, self.length, self.height]])

    def gate(self, lift: float) -> np.ndarray:
        """The gate segment raised by `lift` from the bed."""
        return np.array([[self.gate_x, lift, self.gate_x, lift + self.height]])


@dataclass
class Particles:
    x: np.ndarray
    y: np.ndarray
    body: np.ndarray  # RESERVOIR or TAIL, the body each particle started in
    represented: dict  # the depths and volume the lattice represents exactly


def _block(x_lo, x_hi, h, dr):
    nx, ny = int(round((x_hi - x_lo) / dr)), int(round(h / dr))
    xs = x_lo + (np.arange(nx) + 0.5) * (x_hi - x_lo) / nx if nx else np.empty(0)
    ys = (np.arange(ny) + 0.5) * dr
    X, Y = np.meshgrid(xs, ys)
    return X.ravel(), Y.ravel(), ny * dr


def build_particles(geo: Geometry, dr: float) -> Particles:
    """Lattice fluid. Columns are spread to fill each width exactly; depths are whole numbers of dr (the
    represented depths are returned, so that volume checks use the real ones)."""
    xr, yr, h0_rep = _block(0.0, geo.gate_x, geo.h0, dr)
    parts = [(xr, yr, np.full(xr.size, RESERVOIR, np.int8))]
    h1_rep = 0.0
    if geo.h1 > 0:
        xt, yt, h1_rep = _block(geo.gate_x, geo.length, geo.h1, dr)
        parts.append((xt, yt, np.full(xt.size, TAIL, np.int8)))
    x = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    body = np.concatenate([p[2] for p in parts])
    return Particles(x, y, body, {"h0": h0_rep, "h1": h1_rep, "volume": x.size * dr * dr})
