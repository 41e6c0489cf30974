"""The scheme's rates written with NumPy over all pairs: a slow, plain reference for the Numba loops.

Same equations as `sph.terms` and `sph.scheme` (Jian et al. 2015, eqs. 4 and 8-11, Monaghan 1994 walls, delta-SPH),
evaluated with dense (n x n) arrays, so it is only for small particle sets in the tests.
"""
import numpy as np

from sph.kernel import dw_dr_np, w_np
from sph.terms import GAMMA


def rates_reference(x, y, u, v, rho, walls, c, switches):
    """Return (ax, ay, drho, xu, xv) for fluid particles (x, y, u, v, rho) and wall segments (n x 4);
    `c` is a `sph.scheme.Constants`."""
    h, m = c.h, c.mass
    p = c.b * ((rho / c.rho0) ** GAMMA - 1.0)
    cs = c.c0 * (rho / c.rho0) ** ((GAMMA - 1) / 2)
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    r2 = dx**2 + dy**2
    inside = (r2 < 4 * h * h) & ~np.eye(x.size, dtype=bool)
    r = np.sqrt(np.where(inside, r2, 1.0))
    dwr = np.where(inside, dw_dr_np(r, h, switches.pairing_fix) / r, 0.0)
    wij = np.where(inside, w_np(r, h), 0.0)
    gx, gy = dwr * dx, dwr * dy
    du = u[:, None] - u[None, :]
    dv = v[:, None] - v[None, :]
    drho = (m * (du * gx + dv * gy)).sum(axis=1)
    if switches.density_diffusion:  # delta-SPH, hydrostatic part removed (Fourtakas et al. 2019, linearised)
        rho_ji = rho[None, :] - rho[:, None] - c.rho0 * c.g * dy / c.c0**2
        drho += (-2 * c.delta * h * c.c0 * rho_ji * dwr * r2 / (r2 + c.eta2) * m / rho[None, :]).sum(axis=1)
    coef = p[:, None] / rho[:, None] ** 2 + p[None, :] / rho[None, :] ** 2
    vr = du * dx + dv * dy
    if switches.viscosity:
        mu = h * vr / (r2 + c.eta2)
        c_ij = 0.5 * (cs[:, None] + cs[None, :])
        rho_ij = 0.5 * (rho[:, None] + rho[None, :])
        coef = coef + np.where(vr < 0, (-c.alpha * c_ij * mu + c.beta * mu**2) / rho_ij, 0.0)
    if switches.tensile:
        pr = p / rho**2
        share = np.where(pr >= 0, c.tensile_eps * pr, -c.tensile_eps_negative * pr)
        coef = coef + (share[:, None] + share[None, :]) * (wij / c.w_dr) ** switches.tensile_n
    ax = -(m * coef * gx).sum(axis=1)
    ay = -(m * coef * gy).sum(axis=1) - c.g
    # Lennard-Jones walls: f = D ((r0/d)^12 - (r0/d)^4) / d^2 * d_vec, d_vec from the nearest wall point, d < r0
    for xa, ya, xb, yb in walls:
        ex, ey = xb - xa, yb - ya
        sp = np.clip(((x - xa) * ex + (y - ya) * ey) / (ex**2 + ey**2), 0.0, 1.0)
        wdx, wdy = x - (xa + sp * ex), y - (ya + sp * ey)
        d2 = wdx**2 + wdy**2
        near = d2 < c.lj_r0**2
        d2 = np.where(near, d2, 1.0)
        q4 = (c.lj_r0**2 / d2) ** 2
        f = np.where(near, c.lj_strength * (q4**3 - q4) / d2, 0.0)
        ax += f * wdx
        ay += f * wdy
    xu, xv = u.copy(), v.copy()
    if switches.xsph:
        xu -= c.xsph_eps * (m / rho[None, :] * du * wij).sum(axis=1)
        xv -= c.xsph_eps * (m / rho[None, :] * dv * wij).sum(axis=1)
    return ax, ay, drho, xu, xv


def shepard_reference(x, y, rho, h, m):
    """Shepard filter over all pairs: rho_i = sum_j m W_ij / sum_j (m/rho_j) W_ij (j including i)."""
    r = np.sqrt((x[:, None] - x[None, :]) ** 2 + (y[:, None] - y[None, :]) ** 2)
    wij = w_np(r, h)
    return (m * wij).sum(axis=1) / ((m / rho[None, :]) * wij).sum(axis=1)
