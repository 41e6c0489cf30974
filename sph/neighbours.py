"""Cell-list neighbour search: a counting sort of particles into square cells of side >= 2h.

`CellGrid` covers the tank with one ghost column and row on every side. After `bin_particles`, the particles
of cell c are order[start[c]:start[c+1]]; cells are numbered row by row (c = cy * ncx + cx), so the three cells
(cx-1..cx+1) of one row are one contiguous range of `order`: a search visits three ranges, not nine cells.
"""
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from numba.cpython.unsafe.numbers import trailing_zeros


@dataclass(frozen=True)
class CellGrid:
    x0: float
    y0: float
    size: float
    ncx: int
    ncy: int

    @classmethod
    def covering(cls, length: float, height: float, size: float) -> "CellGrid":
        """Cells of side `size` over [0, length] x [0, height], plus one ghost cell on each side."""
        ncx = int(np.ceil(length / size)) + 2
        ncy = int(np.ceil(height / size)) + 2
        return cls(-size, -size, size, ncx, ncy)

    @property
    def ncells(self) -> int:
        return self.ncx * self.ncy


@njit(parallel=True, cache=True)
def bin_particles(x, y, x0, y0, inv_size, ncx, ncy, cell, start, order):
    """Counting sort: fill cell[i], start (ncells + 1) and order. A particle outside the grid gets cell -1
    and is left out of `order` (callers treat it as having left the domain). Returns the count binned. The
    cells are found in parallel, counted and filled in one thread (in particle order, so that each cell's
    particles keep their order)."""
    ncells = ncx * ncy
    n = x.shape[0]
    for i in prange(n):
        cx = int(np.floor((x[i] - x0) * inv_size))
        cy = int(np.floor((y[i] - y0) * inv_size))
        inside = 1 <= cx <= ncx - 2 and 1 <= cy <= ncy - 2
        cell[i] = cy * ncx + cx if inside else -1
    start[:] = 0
    for i in range(n):
        start[cell[i] + 1] += 1  # cell -1 counts in start[0], reset below
    start[0] = 0
    for c in range(ncells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    for i in range(n):
        c = cell[i]
        if c >= 0:
            order[fill[c]] = i
            fill[c] += 1
    return start[ncells]


def pairs_cell_list(x, y, radius, grid: CellGrid):
    """All pairs (i < j) closer than `radius` (<= grid.size), found through the cell list (for tests)."""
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


@njit(parallel=True, cache=True)
def build_neighbour_list(x, y, active, order, cell, start, ncx, radius, lanes, nbr, count):
    """Verlet list: nbr[i, :count[i]] are the particles closer to particle i than `radius` (the support plus a
    skin), in the order of the cell ranges, so that sums over it are the same for any thread count; a still
    particle (active[i] == 0, `sph.activity`) gets no list of its own but is in the lists of others. Each list
    is padded to a multiple of `lanes` with the first particles of the same cells beyond `radius`, where there
    are enough: they contribute exactly zero (the kernel vanishes beyond 2h), and the vectorized pair loop then
    has no scalar remainder. Each run of up to 64 candidates is tested without branches into a bit mask, and
    only the set bits are stored: the pairs from the row's start, the first lanes - 1 far particles at its end,
    each with a slot that takes the overflow. Returns the row width the lists need; when it exceeds nbr's width
    they are incomplete and the caller must widen nbr and rebuild."""
    n = order.shape[0]
    width = nbr.shape[1]
    spill = width - lanes - 1  # pairs overflow here; far particles at spill + 1 ..., overflowing at width - 1
    r2max = radius * radius
    one = np.uint64(1)
    need = 0
    for k in prange(n):
        i = order[k]
        if active[i] == 0:
            count[i] = 0
            continue
        cnt, far = _list_row(x, y, i, k, order, cell[i], start, ncx, r2max, lanes, nbr[i], spill, one)
        need = max(need, cnt + lanes + 1)
        if cnt <= spill:
            pad = min((lanes - cnt % lanes) % lanes, far)
            for q in range(pad):  # forward: each slot is read before it is written
                nbr[i, cnt + q] = nbr[i, spill + 1 + q]
            cnt += pad
        count[i] = cnt
    return need


@njit(cache=True)
def _list_row(x, y, i, k, order, c, start, ncx, r2max, lanes, row, spill, one):
    """One particle's list (for `build_neighbour_list`; i = order[k]): returns the pairs stored and the far
    particles kept (at most lanes - 1)."""
    xi, yi = x[i], y[i]
    cx, cy = c % ncx, c // ncx
    cnt = 0
    far = 0
    for r in range(cy - 1, cy + 2):
        lo = start[r * ncx + cx - 1]
        hi = start[r * ncx + cx + 2]
        for base in range(lo, hi, 64):
            top = min(hi, base + 64)
            near = np.uint64(0)
            for kk in range(base, top):
                j = order[kk]
                dx = xi - x[j]
                dy = yi - y[j]
                near |= np.uint64(dx * dx + dy * dy < r2max) << np.uint64(kk - base)
            beyond = ~near & ((one << np.uint64(top - base - 1) << one) - one)  # the far ones of this run
            if base <= k < top:
                near &= ~(one << np.uint64(k - base))  # not i itself
            while near:
                nbr_j = order[base + np.int64(trailing_zeros(near))]
                row[min(cnt, spill)] = nbr_j
                cnt += 1
                near &= near - one
            while beyond and far < lanes - 1:
                row[spill + 1 + far] = order[base + np.int64(trailing_zeros(beyond))]
                far += 1
                beyond &= beyond - one
    return cnt, far
