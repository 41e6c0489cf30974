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
    """Counting sort: fill cell[i], start (ncells + 1) and order. A particle above the grid is binned in its
    top row (the tank is open above: a splash may fly higher than any grid; binning stays monotone in y, so
    particles within a cell of each other stay in neighbouring cells and every pair is still found); one beside
    or below the grid gets cell -1 and is left out of `order` (callers treat it as having left the domain).
    Returns the count binned. The cells are found in parallel, counted and filled in one thread (in particle
    order, so that each cell's particles keep their order)."""
    ncells = ncx * ncy
    n = x.shape[0]
    for i in prange(n):
        cx = int(np.floor((x[i] - x0) * inv_size))
        cy = min(int(np.floor((y[i] - y0) * inv_size)), ncy - 2)
        inside = 1 <= cx <= ncx - 2 and 1 <= cy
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


@njit(cache=True)
def still_cells(cell, first, ncells):
    """1 for each cell that holds one of the particles first, first + 1, ... (the still ones, `sph.activity`)."""
    flag = np.zeros(ncells, np.uint8)
    for i in range(first, cell.shape[0]):
        flag[cell[i]] = 1
    return flag


@njit(cache=True)
def empty_boxes(still, lo_x, hi_x, lo_y, hi_y):
    """The displacement boxes of `relative_reach` before any particle moved: [0, 0] in the cells of still particles,
    else empty."""
    for c in range(still.shape[0]):
        lo_x[c] = lo_y[c] = 0.0 if still[c] else np.inf
        hi_x[c] = hi_y[c] = 0.0 if still[c] else -np.inf


@njit(cache=True)
def relative_reach(x, y, x0, y0, cell, n, still, ncx, ncy, size, support, moved, boxes, window, runs):
    """An upper bound on how far two particles that may come closer than `support` have moved relative to each
    other since a Verlet list of radius R = support + skin was built with them at (x0, y0), in cells of side
    size >= R (cell[i] then): a list holds every pair closer than `support` at (x, y) while this is below the
    skin.

    A pair missing from the list was farther than R apart and is closer than support now, so its relative
    displacement |d_i - d_j| (d = (x, y) - (x0, y0)) exceeds the skin, and for particles whose cells were more
    than two apart it exceeds 2 size - support. The bound is therefore infinite when 2 max|d| >= 2 size -
    support (`moved` = max|d|), and else the largest over the moving cells of the difference between a
    displacement in the cell's box [lo_x, hi_x] x [lo_y, hi_y] and one in the hull of the boxes of the 5 x 5
    cells around it (each axis's largest difference, combined as a vector).
    Water moves together over a few cells, so the bound grows far more slowly than 2 max|d|, the usual test
    (Verlet 1967). Particles n, n + 1, ... are still (d = 0) and mark their cells in `still`; boxes (as
    `empty_boxes` leaves them, and left so) and window (four each) are scratch arrays of one entry per cell,
    runs one of at least n entries."""
    if 2.0 * moved >= 2.0 * size - support:
        return np.inf
    lo_x, hi_x, lo_y, hi_y = boxes
    w_lo_x, w_hi_x, w_lo_y, w_hi_y = window
    # the moving particles into their cells' boxes, by runs of one cell (they lie in cell order after a
    # reordering; in any order the boxes are the same); runs holds each run's cell
    col_lo, col_hi, row_lo, row_hi = ncx, 0, ncy, 0
    nruns = 0
    i = 0
    while i < n:
        c = cell[i]
        ax0, ax1, ay0, ay1 = lo_x[c], hi_x[c], lo_y[c], hi_y[c]
        while i < n and cell[i] == c:
            dx = x[i] - x0[i]
            dy = y[i] - y0[i]
            ax0 = min(ax0, dx)
            ax1 = max(ax1, dx)
            ay0 = min(ay0, dy)
            ay1 = max(ay1, dy)
            i += 1
        lo_x[c], hi_x[c], lo_y[c], hi_y[c] = ax0, ax1, ay0, ay1
        runs[nruns] = c
        nruns += 1
        col_lo = min(col_lo, c % ncx)
        col_hi = max(col_hi, c % ncx)
        row_lo = min(row_lo, c // ncx)
        row_hi = max(row_hi, c // ncx)
    # the hull over five columns in the rows around the moving cells, then over five rows at each moving cell
    a, b = max(col_lo - 2, 0), min(col_hi + 3, ncx)
    for r in range(max(row_lo - 2, 0), min(row_hi + 3, ncy)):
        for cx in range(a, b):
            c = r * ncx + cx
            bx0, bx1, by0, by1 = np.inf, -np.inf, np.inf, -np.inf
            for d in range(r * ncx + max(cx - 2, a), r * ncx + min(cx + 3, b)):
                bx0 = min(bx0, lo_x[d])
                bx1 = max(bx1, hi_x[d])
                by0 = min(by0, lo_y[d])
                by1 = max(by1, hi_y[d])
            w_lo_x[c], w_hi_x[c], w_lo_y[c], w_hi_y[c] = bx0, bx1, by0, by1
    reach2 = 0.0
    for k in range(nruns):
        c = runs[k]
        cx, cy = c % ncx, c // ncx
        hx0, hx1, hy0, hy1 = np.inf, -np.inf, np.inf, -np.inf
        for r in range(max(cy - 2, 0), min(cy + 3, ncy)):
            d = r * ncx + cx
            hx0 = min(hx0, w_lo_x[d])
            hx1 = max(hx1, w_hi_x[d])
            hy0 = min(hy0, w_lo_y[d])
            hy1 = max(hy1, w_hi_y[d])
        ex = max(hi_x[c] - hx0, hx1 - lo_x[c])
        ey = max(hi_y[c] - hy0, hy1 - lo_y[c])
        reach2 = max(reach2, ex * ex + ey * ey)
    for k in range(nruns):  # back to the boxes of the still particles alone
        c = runs[k]
        lo_x[c] = lo_y[c] = 0.0 if still[c] else np.inf
        hi_x[c] = hi_y[c] = 0.0 if still[c] else -np.inf
    return np.sqrt(reach2)
