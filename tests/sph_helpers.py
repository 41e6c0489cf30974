"""Helpers of the SPH tests: reference pair searches for the cell list and the Verlet lists."""
import numpy as np

from sph.neighbours import CellGrid, bin_particles


def pairs_cell_list(x, y, radius, grid: CellGrid):
    """All pairs (i < j) closer than `radius` (<= grid.size), found through the cell list."""
    n = x.size
    cell = np.empty(n, np.int64)
    start = np.empty(grid.ncells + 1, np.int64)
    order = np.empty(n, np.int64)
    bin_particles(x, y, grid.x0, grid.y0, 1.0 / grid.size, grid.ncx, grid.ncy, cell, start, order)
    out = set()
    for i in range(n):
        c = cell[i]
        cx, cy = c % grid.ncx, c // grid.ncx
        for row in (cy - 1, cy, cy + 1):
            lo, hi = start[row * grid.ncx + cx - 1], start[row * grid.ncx + cx + 2]
            for j in order[lo:hi]:
                if j > i and (x[i] - x[j]) ** 2 + (y[i] - y[j]) ** 2 < radius**2:
                    out.add((i, int(j)))
    return out


def pairs_brute_force(x, y, radius):
    """All pairs (i < j) closer than `radius`, by checking every pair (the reference)."""
    d2 = (x[:, None] - x[None, :]) ** 2 + (y[:, None] - y[None, :]) ** 2
    i, j = np.nonzero(np.triu(d2 < radius**2, k=1))
    return set(zip(i.tolist(), j.tolist()))
