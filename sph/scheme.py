"""Assemble the enabled terms into Numba loops: the rates of change of every fluid particle.

`make_rates(switches)` compiles one gather loop per set of switches; a switch is a compile-time constant of the
closure, so a term that is off is not in the machine code at all (it costs nothing). Each particle sums its own
pair contributions in a fixed order (its Verlet list, in cell order), so results are bit-identical for any
thread count. The pair loop has no branches (selects only), so that LLVM vectorizes it.
"""
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.core.extending import intrinsic

from sph.kernel import w, w_and_dw_dr, w_and_dw_dr_tc
from sph.wall_particles import lattice_window
from sph.terms import (artificial_viscosity, continuity, density_diffusion, lennard_jones, mu_ij, near_wall,
                       pressure_factor, sound_speed, tait_pressure, tensile_correction, tensile_share, wall_frames,
                       wall_offset, xsph_velocity)


@dataclass(frozen=True)
class Switches:
    """Which terms the scheme computes; each False term is compiled out. `tensile_n` is compiled in too, so
    that the power (W_ij/W(dr))^n unrolls."""
    viscosity: bool = True
    tensile: bool = True
    xsph: bool = True
    pairing_fix: bool = True  # Thomas & Couchman (1992) gradient
    tensile_n: int = 4
    density_diffusion: bool = False  # delta-SPH (`sph.density_diffusion` > 0)
    time_step_limit: bool = True  # the largest |mu_ij| for the viscous step limit; off when `sph.dt` is fixed
    wall_particles: bool = False  # walls of fixed particles (`sph.wall_particles`) before the Lennard-Jones backstop
    no_slip: bool = False  # with wall particles: the viscous term with the walls (no slip); off = free slip


class Constants(NamedTuple):
    """Per-run constants of the pair terms, passed to the Numba loop as one named tuple."""
    h: float
    mass: float
    rho0: float
    c0: float
    b: float  # Tait B = c0^2 rho0 / gamma
    alpha: float
    beta: float
    eta2: float
    tensile_eps: float
    tensile_eps_negative: float
    w_dr: float  # W(dr, h), for the tensile term
    xsph_eps: float
    lj_r0: float
    lj_strength: float
    g: float
    delta: float = 0.0  # delta-SPH coefficient


@intrinsic
def _bits(typingctx, x):
    """The IEEE-754 bits of a float64 as an int64: for x >= 0 they order as x does, and an integer max
    reduction vectorizes where a float one does not."""
    return types.int64(types.float64), lambda context, builder, sig, args: builder.bitcast(args[0], ir.IntType(64))


@intrinsic
def _from_bits(typingctx, x):
    """Inverse of `_bits`."""
    return types.float64(types.int64), lambda context, builder, sig, args: builder.bitcast(args[0], ir.DoubleType())


@njit(inline="always", cache=True)
def _per_particle(rho, rho0, b, m):
    """P/rho^2 and m/rho of one particle, from one division (computed where used: a separate pass over the
    particles would cost a thread barrier and two arrays)."""
    inv = 1.0 / rho
    return tait_pressure(rho, rho0, b) * inv * inv, m * inv


@lru_cache(maxsize=None)
def make_rates(switches: Switches):
    """Compile the rates loop for one set of switches (cached per process)."""
    VISCOSITY, TENSILE, XSPH, TENSILE_N = switches.viscosity, switches.tensile, switches.xsph, switches.tensile_n
    DIFFUSION, LIMIT = switches.density_diffusion, switches.time_step_limit
    WALL_PARTICLES, NO_SLIP = switches.wall_particles, switches.no_slip and switches.viscosity
    kernel_pair = w_and_dw_dr_tc if switches.pairing_fix else w_and_dw_dr

    @njit(parallel=True, fastmath=True, error_model="numpy", cache=False)
    def rates(x, y, u, v, rho, n_own, nbr, count, walls, wall, consts, ax, ay, drho, xu, xv, mu_max, n_neighbours):
        """Fill, for the first n_own fluid particles: acceleration (ax, ay), d rho/dt, XSPH velocity (xu, xv),
        the largest |mu_ij| (for the viscous time-step limit; 0 when that switch is off) and the number of
        fluid neighbours within 2h. Pairs come from the Verlet list (nbr, count) (`sph.neighbours.build_neighbour_list`),
        the Lennard-Jones segments from `walls` and, with wall particles, those of `wall` (`sph.wall_particles`,
        their pressure extrapolated before the call) from its lattices.
        With activity tracking the solver keeps the active particles first, so the still ones after them get no
        pair loop and act only as neighbours."""
        h, m, rho0, c0, b, g = consts.h, consts.mass, consts.rho0, consts.c0, consts.b, consts.g
        alpha, beta, eta2, w_dr, x_eps = consts.alpha, consts.beta, consts.eta2, consts.w_dr, consts.xsph_eps
        t_eps, t_eps_neg, r0, lj_d = consts.tensile_eps, consts.tensile_eps_negative, consts.lj_r0, consts.lj_strength
        delta = consts.delta
        delta_c = 2.0 * delta * h * c0
        hydro = rho0 * g / (c0 * c0)
        support2 = 4.0 * h * h
        r02 = r0 * r0
        frames = wall_frames(walls, r0)
        wx, wy, wpr, wu, wv, rects = wall.x, wall.y, wall.pr, wall.u, wall.v, wall.rects
        for i in prange(n_own):
            xi, yi, ui, vi, ri = x[i], y[i], u[i], v[i], rho[i]
            pri, _ = _per_particle(ri, rho0, b, m)
            ci = sound_speed(ri, rho0, c0)
            tri = tensile_share(pri, t_eps, t_eps_neg)
            fx = 0.0
            fy = 0.0
            dr_ = 0.0
            sx = 0.0
            sy = 0.0
            mu_bits = 0  # _bits of the largest |mu_ij|
            n_in = 0
            for q in range(count[i]):
                j = nbr[i, q]
                dx = xi - x[j]
                dy = yi - y[j]
                r2 = dx * dx + dy * dy
                inside = r2 < support2  # list pairs beyond 2h get W = dW/dr = 0 from the kernel
                r = np.sqrt(r2)
                wij, dwij = kernel_pair(r, h)
                rj = rho[j]
                prj, mrj = _per_particle(rj, rho0, b, m)
                rho_ij = 0.5 * (ri + rj)
                e = r2 + eta2
                inv = 1.0 / (r * e * rho_ij)  # one division for 1/r, 1/(r^2 + eta^2) and 1/rho_ij
                dwr = dwij * inv * e * rho_ij
                gx = dwr * dx
                gy = dwr * dy
                du = ui - u[j]
                dv = vi - v[j]
                dr_ += continuity(m, du, dv, gx, gy)
                coef = pressure_factor(pri, prj)
                mu = mu_ij(du * dx + dv * dy, inv * r * rho_ij, h)
                if LIMIT:
                    mu_bits = max(mu_bits, _bits(abs(mu) if inside else 0.0))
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
                n_in += inside
            if WALL_PARTICLES:  # pressure and continuity as with a fluid neighbour at rest (sph.wall_particles)
                for q in range(rects.shape[0]):
                    off, ncol, a_lo, a_hi, b_lo, b_hi = lattice_window(rects, q, xi, yi, 2.0 * h)
                    for bb in range(b_lo, b_hi + 1):
                        for aa in range(a_lo, a_hi + 1):
                            k = off + bb * ncol + aa
                            dx = xi - wx[k]
                            dy = yi - wy[k]
                            r2 = dx * dx + dy * dy
                            if r2 < support2:
                                r = np.sqrt(r2)
                                _, dwij = kernel_pair(r, h)
                                gx = dwij / r * dx
                                gy = dwij / r * dy
                                dr_ += continuity(m, ui, vi, gx, gy)
                                coef = pri + wpr[k]
                                if NO_SLIP:
                                    du = ui - wu[k]
                                    dv = vi - wv[k]
                                    mu = mu_ij(du * dx + dv * dy, 1.0 / (r2 + eta2), h)
                                    coef += artificial_viscosity(mu, ci, 1.0 / ri, alpha, beta)
                                    if LIMIT:
                                        mu_bits = max(mu_bits, _bits(abs(mu)))
                                fx -= m * coef * gx
                                fy -= m * coef * gy
            for s_ in range(frames.shape[0]):  # Lennard-Jones walls and gate, from the nearest point
                if not near_wall(xi, yi, frames[s_]):
                    continue
                dx, dy = wall_offset(xi, yi, frames[s_])
                r2 = dx * dx + dy * dy
                if r2 < r02:
                    f = lennard_jones(r2, r0, lj_d)
                    fx += f * dx
                    fy += f * dy
            ax[i] = fx
            ay[i] = fy - g
            drho[i] = dr_
            xu[i] = ui + sx
            xv[i] = vi + sy
            mu_max[i] = _from_bits(mu_bits)
            n_neighbours[i] = n_in

    return rates


@njit(parallel=True, fastmath=True, error_model="numpy", cache=True)
def shepard_filter(x, y, rho, active, nbr, count, wall, h, m, out):
    """Shepard (zeroth-order) density filter: rho_i = sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij, j including i,
    the other j from the Verlet list (nbr, count) and the wall particles `wall` (`sph.wall_particles`, at their
    extrapolated density; none with Lennard-Jones walls), so that a particle at a wall averages over a full kernel
    instead of over the water above it alone; a still particle (active[i] == 0) keeps its density."""
    w0 = w(0.0, h)
    wx, wy, wrho, rects = wall.x, wall.y, wall.rho, wall.rects
    for i in prange(x.shape[0]):
        if active[i] == 0:
            out[i] = rho[i]
            continue
        num = m * w0
        den = m / rho[i] * w0
        for q in range(count[i]):
            j = nbr[i, q]
            dx = x[i] - x[j]
            dy = y[i] - y[j]
            wij, _ = w_and_dw_dr(np.sqrt(dx * dx + dy * dy), h)  # zero from 2h on
            num += m * wij
            den += m / rho[j] * wij
        for q in range(rects.shape[0]):  # no iteration without wall particles
            off, ncol, a_lo, a_hi, b_lo, b_hi = lattice_window(rects, q, x[i], y[i], 2.0 * h)
            for bb in range(b_lo, b_hi + 1):
                for aa in range(a_lo, a_hi + 1):
                    k = off + bb * ncol + aa
                    dx = x[i] - wx[k]
                    dy = y[i] - wy[k]
                    wij, _ = w_and_dw_dr(np.sqrt(dx * dx + dy * dy), h)
                    num += m * wij
                    den += m / wrho[k] * wij
        out[i] = num / den
