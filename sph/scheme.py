"""Assemble the enabled terms into Numba loops: the rates of change of every fluid particle.

`make_rates(switches)` compiles one gather loop per set of switches; a switch is a compile-time constant of the
closure, so a term that is off is not in the machine code at all (it costs nothing). Each particle sums its own
pair contributions in a fixed order (the cell order), so results are bit-identical for any thread count.
"""
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit, prange

from sph.kernel import w, w_and_dw_dr, w_and_dw_dr_tc
from sph.terms import (artificial_viscosity, continuity, lennard_jones, mu_ij, pressure_factor, sound_speed,
                       tait_pressure, tensile_correction, tensile_share, wall_offset, xsph_velocity)


@dataclass(frozen=True)
class Switches:
    """Which terms the scheme computes; each False term is compiled out."""
    viscosity: bool = True
    tensile: bool = True
    xsph: bool = True
    pairing_fix: bool = True  # Thomas & Couchman (1992) gradient


@dataclass(frozen=True)
class Constants:
    """Per-run constants of the pair terms."""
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
    tensile_n: int
    w_dr: float  # W(dr, h), for the tensile term
    xsph_eps: float
    lj_r0: float
    lj_strength: float
    g: float

    def as_tuple(self):
        return (self.h, self.mass, self.rho0, self.c0, self.b, self.alpha, self.beta, self.eta2, self.tensile_eps,
                self.tensile_eps_negative, self.tensile_n, self.w_dr, self.xsph_eps, self.lj_r0, self.lj_strength,
                self.g)


@lru_cache(maxsize=None)
def make_rates(switches: Switches):
    """Compile the rates loop for one set of switches (cached per process)."""
    VISCOSITY, TENSILE, XSPH = switches.viscosity, switches.tensile, switches.xsph
    kernel_pair = w_and_dw_dr_tc if switches.pairing_fix else w_and_dw_dr

    @njit(parallel=True, fastmath=True, cache=False)
    def rates(x, y, u, v, rho, order, nbr, count, walls, consts, ax, ay, drho, xu, xv, mu_max, n_neighbours):
        """Fill, per fluid particle: acceleration (ax, ay), d rho/dt, XSPH velocity (xu, xv), the largest
        |mu_ij| (for the viscous time-step limit) and the number of neighbours within 2h. Pairs come from the
        Verlet list (nbr, count) in cell order (`sph.neighbours.build_neighbour_list`)."""
        (h, m, rho0, c0, b, alpha, beta, eta2, t_eps, t_eps_neg, t_n, w_dr, x_eps, r0, lj_d, g) = consts
        n = order.shape[0]
        support2 = 4.0 * h * h
        r02 = r0 * r0
        # sorted copies, so that the pair loop reads memory in cell order; per-particle P/rho^2 and c
        xs = np.empty(n)
        ys = np.empty(n)
        us = np.empty(n)
        vs = np.empty(n)
        rs = np.empty(n)
        prs = np.empty(n)
        trs = np.empty(n)
        cs = np.empty(n)
        for k in prange(n):
            i = order[k]
            xs[k] = x[i]
            ys[k] = y[i]
            us[k] = u[i]
            vs[k] = v[i]
            rs[k] = rho[i]
            prs[k] = tait_pressure(rho[i], rho0, b) / (rho[i] * rho[i])
            trs[k] = tensile_share(prs[k], t_eps, t_eps_neg)
            cs[k] = sound_speed(rho[i], rho0, c0)
        for k in prange(n):
            i = order[k]
            xi, yi, ui, vi, ri, pri, ci = xs[k], ys[k], us[k], vs[k], rs[k], prs[k], cs[k]
            fx = 0.0
            fy = 0.0
            dr_ = 0.0
            sx = 0.0
            sy = 0.0
            mu_m = 0.0
            n_in = 0
            for q in range(count[k]):
                kk = nbr[k, q]
                dx = xi - xs[kk]
                dy = yi - ys[kk]
                r2 = dx * dx + dy * dy
                if r2 >= support2:
                    continue
                n_in += 1
                r = np.sqrt(r2)
                wij, dwij = kernel_pair(r, h)
                dwr = dwij / r
                gx = dwr * dx
                gy = dwr * dy
                du = ui - us[kk]
                dv = vi - vs[kk]
                dr_ += continuity(m, du, dv, gx, gy)
                coef = pressure_factor(pri, prs[kk])
                mu = mu_ij(du * dx + dv * dy, r2, h, eta2)
                mu_m = max(mu_m, abs(mu))
                if VISCOSITY:
                    coef += artificial_viscosity(mu, 0.5 * (ci + cs[kk]), 0.5 * (ri + rs[kk]), alpha, beta)
                if TENSILE:
                    coef += tensile_correction(trs[k], trs[kk], wij, w_dr, t_n)
                if XSPH:
                    sx += xsph_velocity(m, rs[kk], du, wij, x_eps)
                    sy += xsph_velocity(m, rs[kk], dv, wij, x_eps)
                fx -= m * coef * gx
                fy -= m * coef * gy
            for s_ in range(walls.shape[0]):  # Lennard-Jones walls and gate, from the nearest point
                dx, dy = wall_offset(xi, yi, walls[s_, 0], walls[s_, 1], walls[s_, 2], walls[s_, 3])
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
            mu_max[i] = mu_m
            n_neighbours[i] = n_in

    return rates


@njit(parallel=True, cache=True)
def shepard_filter(x, y, rho, order, cell, start, ncx, h, m, out):
    """Shepard (zeroth-order) density filter: rho_i = sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij, j including i."""
    n = order.shape[0]
    support2 = 4.0 * h * h
    w0 = w(0.0, h)
    for k in prange(n):
        i = order[k]
        c = cell[i]
        cx = c % ncx
        cy = c // ncx
        num = m * w0
        den = m / rho[i] * w0
        for row in range(cy - 1, cy + 2):
            lo = start[row * ncx + cx - 1]
            hi = start[row * ncx + cx + 2]
            for kk in range(lo, hi):
                j = order[kk]
                if j == i:
                    continue
                dx = x[i] - x[j]
                dy = y[i] - y[j]
                r2 = dx * dx + dy * dy
                if r2 < support2:
                    wij = w(np.sqrt(r2), h)
                    num += m * wij
                    den += m / rho[j] * wij
        out[i] = num / den
