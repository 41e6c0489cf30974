"""The CUDA kernels of the WCSPH step (numba-cuda, float64), one thread per particle or per cell.

The physics is not written again: the kernels call the CPU backend's Numba functions (`sph.terms`, `sph.kernel`,
`sph.scheme._per_particle`, `sph.guards._verdict`), which numba-cuda compiles for the device. The rates kernel's
pair body is the CPU loop's, statement for statement, around those calls; it is not one shared function because
the CPU loop, with a pair function inlined into it, no longer gave the same bits (fastmath lets LLVM reassociate
its sums differently for the new shape), and the CPU backend's answers must not move. What is the device's
own is the neighbour search and the reductions:

- the cell list: each particle's cell (as `sph.neighbours.bin_particles` numbers them), an atomic count per cell, a
  one-block scan to the cell starts, a slot per particle and an insertion sort of each cell by particle index, so
  that the order is the CPU's stable counting sort and the same on every launch; a pair loop visits the three
  cell ranges of `order` around a particle, as `sph.neighbours.build_neighbour_list` does, and skips the
  candidates beyond 2h (whose terms are zero);
- reductions (largest acceleration, |mu_ij|, displacement, density deviation, first bad particle, pair count):
  each block combines its threads in shared memory and the blocks combine by one atomic max, min or integer add;
  none of these depends on the order, so a run gives the same bits on every launch.
"""
import math
from functools import lru_cache

from numba import config, cuda, float64, int64

from sph.guards import _verdict
from sph.kernel import w, w_and_dw_dr, w_and_dw_dr_tc
from sph.scheme import Switches, _per_particle
from sph.terms import (artificial_viscosity, continuity, density_diffusion, lennard_jones, mu_ij, near_wall,
                       pressure_factor, sound_speed, tensile_correction, tensile_share, wall_offset, xsph_velocity)

# threads per block (a power of two); the simulator runs each thread as a Python thread, so it gets fewer
BLOCK = 32 if config.ENABLE_CUDASIM else 128
SCAN = 32 if config.ENABLE_CUDASIM else 1024  # threads of the one-block scan of the cell counts
MIN, SUM = 0, 1  # how `_combine` combines the integers
# slots of the float reductions `red`, one set per phase of a step, so that a step resets them once: the rates at
# its start, the predictor's (H), the corrector's; F_NONE is for values not wanted
F_A2, F_MU, F_HMOVED, F_HSTEP, F_MOVED, F_STEP, F_DEV, F_NONE = range(8)
I_FIRST, I_OUT, I_PAIRS, I_NONE = range(4)  # slots of the integer ones `redi` (I_PAIRS adds up over the run)


def blocks(n: int) -> int:
    return max((n + BLOCK - 1) // BLOCK, 1)


@cuda.jit(device=True)
def _combine(sh, shi, a, b, c, n, int_op, red, slot_a, slot_b, slot_c, redi, slot_n):
    """Combine over every thread: the maxima of a, b and c (>= 0) into red[slot_a], red[slot_b], red[slot_c], and
    n by int_op (MIN or SUM) into redi[slot_n]; over the block by a tree in the shared arrays sh (3 x BLOCK) and
    shi (BLOCK), then over the blocks by one atomic each. Every thread of the block must call it; a slot not
    wanted is F_NONE."""
    t = cuda.threadIdx.x
    sh[0, t], sh[1, t], sh[2, t], shi[t] = a, b, c, n
    cuda.syncthreads()
    s = BLOCK // 2
    while s > 0:
        if t < s:
            for q in range(3):
                sh[q, t] = max(sh[q, t], sh[q, t + s])
            shi[t] = min(shi[t], shi[t + s]) if int_op == MIN else shi[t] + shi[t + s]
        cuda.syncthreads()
        s //= 2
    if t == 0:
        cuda.atomic.max(red, slot_a, sh[0, 0])
        cuda.atomic.max(red, slot_b, sh[1, 0])
        cuda.atomic.max(red, slot_c, sh[2, 0])
        if int_op == MIN:
            cuda.atomic.min(redi, slot_n, shi[0])
        else:
            cuda.atomic.add(redi, slot_n, shi[0])


@cuda.jit(device=True)
def _row(start, c, ncx, row):
    """The candidates in row `row` (-1, 0, 1) around cell c: the three cells cx - 1 ... cx + 1 are one range of
    `order` (cells are numbered row by row)."""
    base = c + row * ncx
    return start[base - 1], start[base + 2]


@cuda.jit
def fill(a, value):
    k = cuda.grid(1)
    if k < a.shape[0]:
        a[k] = value


@cuda.jit
def reset(red, redi, n):
    """The reduction slots before a phase: the maxima to 0, the first bad and the first outside particle to n
    (none); the pair count I_PAIRS is left to add up."""
    k = cuda.grid(1)
    if k < red.shape[0]:
        red[k] = 0.0
    if k == I_FIRST or k == I_OUT:
        redi[k] = n


@cuda.jit
def bin_cells(x, y, x0, y0, inv_size, ncx, ncy, cell, count, redi):
    """cell[i] = cy ncx + cx of each particle (as `sph.neighbours.bin_particles`), counted in count (zeroed by the
    caller; one above the grid in its top row); a particle beside or below the grid gets -1, and the smallest
    such index goes to redi[I_OUT]."""
    i = cuda.grid(1)
    if i < x.shape[0]:
        cx = int(math.floor((x[i] - x0) * inv_size))
        cy = min(int(math.floor((y[i] - y0) * inv_size)), ncy - 2)
        if 1 <= cx <= ncx - 2 and 1 <= cy:
            c = cy * ncx + cx
            cell[i] = c
            cuda.atomic.add(count, c, 1)
        else:
            cell[i] = -1
            cuda.atomic.min(redi, I_OUT, i)


@cuda.jit
def scan_cells(count, start):
    """start[0] = 0 and start[c + 1] = count[0] + ... + count[c], in one block of SCAN threads: each sums a chunk
    of cells, the chunk sums are scanned in shared memory (Hillis & Steele 1986), and each chunk is written."""
    t = cuda.threadIdx.x
    n = count.shape[0]
    chunk = (n + SCAN - 1) // SCAN
    lo = min(t * chunk, n)
    hi = min(lo + chunk, n)
    total = 0
    for c in range(lo, hi):
        total += count[c]
    sh = cuda.shared.array(SCAN, int64)
    sh[t] = total
    cuda.syncthreads()
    off = 1
    while off < SCAN:
        v = sh[t - off] if t >= off else 0
        cuda.syncthreads()
        sh[t] += v
        cuda.syncthreads()
        off *= 2
    run = sh[t] - total
    for c in range(lo, hi):
        run += count[c]
        start[c + 1] = run
    if t == 0:
        start[0] = 0


@cuda.jit
def place(cell, start, taken, order):
    """Each binned particle into a slot of its cell's range of `order` (taken: slots handed out per cell, zeroed
    by the caller); `sort_cells` then puts each range in index order."""
    i = cuda.grid(1)
    if i < cell.shape[0]:
        c = cell[i]
        if c >= 0:
            order[start[c] + cuda.atomic.add(taken, c, 1)] = i


@cuda.jit
def sort_cells(start, order):
    """Sort each cell's range of `order` by particle index (insertion sort, one thread per cell: a cell holds
    about ten)."""
    c = cuda.grid(1)
    if c < start.shape[0] - 1:
        lo, hi = start[c], start[c + 1]
        for a in range(lo + 1, hi):
            v = order[a]
            b = a - 1
            while b >= lo and order[b] > v:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = v


@cuda.jit
def take(order, x, y, u, v, rho, body, ids, nnb, cell, x2, y2, u2, v2, rho2, body2, ids2, nnb2, cell2):
    """The particles in the order `order` (the k-th is the old order[k]), into the second set of arrays; `order`
    is then the identity (each thread reads and writes its own entry)."""
    k = cuda.grid(1)
    if k < order.shape[0]:
        i = order[k]
        x2[k], y2[k], u2[k], v2[k], rho2[k] = x[i], y[i], u[i], v[i], rho[i]
        body2[k], ids2[k], nnb2[k], cell2[k] = body[i], ids[i], nnb[i], cell[i]
        order[k] = k


@lru_cache(maxsize=None)
def make_rates(switches: Switches):
    """The rates kernel for one set of switches (cached per process), the device twin of `sph.scheme.make_rates`:
    each switch is a compile-time constant of the closure, so a term that is off is not in the machine code."""
    VISCOSITY, TENSILE, XSPH, TENSILE_N = switches.viscosity, switches.tensile, switches.xsph, switches.tensile_n
    DIFFUSION, LIMIT = switches.density_diffusion, switches.time_step_limit
    kernel_pair = w_and_dw_dr_tc if switches.pairing_fix else w_and_dw_dr

    @cuda.jit
    def rates(x, y, u, v, rho, cell, start, order, ncx, frames, consts, ax, ay, drho, xu, xv, nnb, red, redi):
        """Fill, for every particle: acceleration (ax, ay), d rho/dt, XSPH velocity (xu, xv) and the neighbours
        within 2h (nnb), from the same terms in the same order as the CPU loop, over the candidates of the cell
        list (cell, start, order). Reduces max |a|^2 into red[F_A2], max |mu_ij| into red[F_MU] (0 when the
        viscous step limit is off) and adds the pairs to redi[I_PAIRS]."""
        h, m, rho0, c0, b, g = consts.h, consts.mass, consts.rho0, consts.c0, consts.b, consts.g
        alpha, beta, eta2, w_dr, x_eps = consts.alpha, consts.beta, consts.eta2, consts.w_dr, consts.xsph_eps
        t_eps, t_eps_neg, r0, lj_d = consts.tensile_eps, consts.tensile_eps_negative, consts.lj_r0, consts.lj_strength
        delta_c = 2.0 * consts.delta * h * c0
        hydro = rho0 * g / (c0 * c0)
        support2 = 4.0 * h * h
        i = cuda.grid(1)
        a2 = 0.0
        mu_max = 0.0
        n_in = 0
        if i < x.shape[0]:
            xi, yi, ui, vi, ri = x[i], y[i], u[i], v[i], rho[i]
            pri, _ = _per_particle(ri, rho0, b, m)
            ci = sound_speed(ri, rho0, c0)
            tri = tensile_share(pri, t_eps, t_eps_neg)
            fx = 0.0
            fy = 0.0
            dr_ = 0.0
            sx = 0.0
            sy = 0.0
            for row in range(-1, 2):
                lo, hi = _row(start, cell[i], ncx, row)
                for k in range(lo, hi):
                    j = order[k]
                    dx = xi - x[j]
                    dy = yi - y[j]
                    r2 = dx * dx + dy * dy
                    if j == i or r2 >= support2:
                        continue
                    r = math.sqrt(r2)
                    wij, dwij = kernel_pair(r, h)
                    rj = rho[j]
                    prj, mrj = _per_particle(rj, rho0, b, m)
                    rho_ij = 0.5 * (ri + rj)
                    e = r2 + eta2
                    inv = 1.0 / (r * e * rho_ij)
                    dwr = dwij * inv * e * rho_ij
                    gx = dwr * dx
                    gy = dwr * dy
                    du = ui - u[j]
                    dv = vi - v[j]
                    dr_ += continuity(m, du, dv, gx, gy)
                    coef = pressure_factor(pri, prj)
                    mu = mu_ij(du * dx + dv * dy, inv * r * rho_ij, h)
                    if LIMIT:
                        mu_max = max(mu_max, abs(mu))
                    if VISCOSITY:
                        c_ij = 0.5 * (ci + sound_speed(rj, rho0, c0))
                        coef += artificial_viscosity(mu, c_ij, inv * r * e, alpha, beta)
                    if TENSILE:
                        coef += tensile_correction(tri, tensile_share(prj, t_eps, t_eps_neg), wij, w_dr, TENSILE_N)
                    if DIFFUSION:
                        dr_ += density_diffusion(delta_c, rj - ri, hydro * dy, dwr, r2 * inv * r * rho_ij, mrj)
                    if XSPH:
                        sx += xsph_velocity(mrj, du, wij, x_eps)
                        sy += xsph_velocity(mrj, dv, wij, x_eps)
                    fx -= m * coef * gx
                    fy -= m * coef * gy
                    n_in += 1
            frame = cuda.local.array(9, float64)  # a row of frames, as the CPU functions take it
            for s_ in range(frames.shape[0]):  # Lennard-Jones walls and gate, from the nearest point
                for q in range(9):
                    frame[q] = frames[s_, q]
                if near_wall(xi, yi, frame):
                    dx, dy = wall_offset(xi, yi, frame)
                    r2 = dx * dx + dy * dy
                    if r2 < r0 * r0:
                        f = lennard_jones(r2, r0, lj_d)
                        fx += f * dx
                        fy += f * dy
            ax[i] = fx
            ay[i] = fy - g
            drho[i] = dr_
            xu[i] = ui + sx
            xv[i] = vi + sy
            nnb[i] = n_in
            a2 = fx * fx + (fy - g) * (fy - g)
        sh = cuda.shared.array((3, BLOCK), float64)  # one per line: the simulator tells them apart by line
        shi = cuda.shared.array(BLOCK, int64)
        _combine(sh, shi, a2, mu_max, 0.0, n_in, SUM, red, F_A2, F_MU, F_NONE, redi, I_PAIRS)

    return rates


@cuda.jit
def predict(x, y, u, v, rho, xu, xv, ax, ay, drho, half_dt, xh, yh, uh, vh, rh, x0, y0, red, redi):
    """Predictor, as `sph.integrate._predict`: q^(n+1/2) = q^n + dt/2 F(q^n); the largest squared distance of the
    new positions from (x0, y0) into red[F_HMOVED] and from the old ones into red[F_HSTEP]."""
    i = cuda.grid(1)
    d2 = 0.0
    s2 = 0.0
    if i < x.shape[0]:
        xh[i] = x[i] + half_dt * xu[i]
        yh[i] = y[i] + half_dt * xv[i]
        uh[i] = u[i] + half_dt * ax[i]
        vh[i] = v[i] + half_dt * ay[i]
        rh[i] = rho[i] + half_dt * drho[i]
        d2 = (xh[i] - x0[i]) ** 2 + (yh[i] - y0[i]) ** 2
        s2 = (xh[i] - x[i]) ** 2 + (yh[i] - y[i]) ** 2
    sh = cuda.shared.array((3, BLOCK), float64)  # one per line: the simulator tells them apart by line
    shi = cuda.shared.array(BLOCK, int64)
    _combine(sh, shi, d2, s2, 0.0, 0, SUM, red, F_HMOVED, F_HSTEP, F_NONE, redi, I_NONE)


@cuda.jit(device=True)
def _judge(i, x, y, u, v, rho, rho0, bound, length, nnb, bulk, d2, s2, red, redi):
    """The guards' verdict on particle i (`sph.guards._verdict`; i beyond the particles: none) into the first bad
    particle redi[I_FIRST] and the largest bulk density deviation red[F_DEV], combined with the squared
    displacements d2 into red[F_MOVED] and s2 into red[F_STEP]."""
    first = x.shape[0]
    dev = 0.0
    if i < x.shape[0]:
        kind, dev = _verdict(x[i], y[i], u[i], v[i], rho[i], rho0, bound, length, nnb[i] >= bulk)
        if kind:
            first = i
    sh = cuda.shared.array((3, BLOCK), float64)  # one per line: the simulator tells them apart by line
    shi = cuda.shared.array(BLOCK, int64)
    _combine(sh, shi, d2, s2, dev, first, MIN, red, F_MOVED, F_STEP, F_DEV, redi, I_FIRST)


@cuda.jit
def correct(x, y, u, v, rho, xu, xv, ax, ay, drho, half_dt, x0, y0, rho0, bound, length, nnb, bulk, red, redi):
    """Corrector and extrapolation in place, as `sph.integrate._correct`: q^(n+1) = 2 (q^n + dt/2 F(q^(n+1/2))) -
    q^n; the largest squared distance from (x0, y0) into red[F_MOVED] and from the old positions into
    red[F_STEP], and the guards' verdict on the new state (`_judge`)."""
    i = cuda.grid(1)
    d2 = 0.0
    s2 = 0.0
    if i < x.shape[0]:
        xi, yi = x[i], y[i]
        x[i] = 2.0 * (xi + half_dt * xu[i]) - xi
        y[i] = 2.0 * (yi + half_dt * xv[i]) - yi
        s2 = (x[i] - xi) ** 2 + (y[i] - yi) ** 2
        u[i] = 2.0 * (u[i] + half_dt * ax[i]) - u[i]
        v[i] = 2.0 * (v[i] + half_dt * ay[i]) - v[i]
        rho[i] = 2.0 * (rho[i] + half_dt * drho[i]) - rho[i]
        d2 = (x[i] - x0[i]) ** 2 + (y[i] - y0[i]) ** 2
    _judge(i, x, y, u, v, rho, rho0, bound, length, nnb, bulk, d2, s2, red, redi)


@cuda.jit
def judge(x, y, u, v, rho, rho0, bound, length, nnb, bulk, red, redi):
    """The guards' verdict on every particle (`_judge`), after a Shepard filter."""
    _judge(cuda.grid(1), x, y, u, v, rho, rho0, bound, length, nnb, bulk, 0.0, 0.0, red, redi)


@cuda.jit
def displacement(x, y, x0, y0, red, redi):
    """The largest squared distance of (x, y) from (x0, y0) into red[F_MOVED]."""
    i = cuda.grid(1)
    d2 = 0.0
    if i < x.shape[0]:
        d2 = (x[i] - x0[i]) ** 2 + (y[i] - y0[i]) ** 2
    sh = cuda.shared.array((3, BLOCK), float64)  # one per line: the simulator tells them apart by line
    shi = cuda.shared.array(BLOCK, int64)
    _combine(sh, shi, d2, 0.0, 0.0, 0, SUM, red, F_MOVED, F_NONE, F_NONE, redi, I_NONE)


@cuda.jit
def shepard(x, y, rho, cell, start, order, ncx, h, m, out):
    """Shepard density filter, as `sph.scheme.shepard_filter`: rho_i = sum_j m W_ij / sum_j (m / rho_j) W_ij, j
    including i, the others from the cell list."""
    i = cuda.grid(1)
    if i < x.shape[0]:
        w0 = w(0.0, h)
        num = m * w0
        den = m / rho[i] * w0
        support2 = 4.0 * h * h
        for row in range(-1, 2):
            lo, hi = _row(start, cell[i], ncx, row)
            for k in range(lo, hi):
                j = order[k]
                dx = x[i] - x[j]
                dy = y[i] - y[j]
                r2 = dx * dx + dy * dy
                if j != i and r2 < support2:
                    wij, _ = w_and_dw_dr(math.sqrt(r2), h)
                    num += m * wij
                    den += m / rho[j] * wij
        out[i] = num / den


@cuda.jit
def closest(x, y, cell, start, order, ncx, nnb, bulk, best):
    """best[i]: the smallest squared distance from particle i to another in its cell rows when i has at least
    `bulk` neighbours within 2h, else inf (the device side of `sph.guards.min_pair_distance`)."""
    i = cuda.grid(1)
    if i < x.shape[0]:
        d_min = math.inf
        if nnb[i] >= bulk:
            for row in range(-1, 2):
                lo, hi = _row(start, cell[i], ncx, row)
                for k in range(lo, hi):
                    j = order[k]
                    d = (x[i] - x[j]) ** 2 + (y[i] - y[j]) ** 2
                    if j != i and d < d_min:
                        d_min = d
        best[i] = d_min
