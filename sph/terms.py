"""The physical terms of the study's WCSPH scheme (Jian et al. 2015, section 2), one small function each.

Every function acts on one pair (i, j) or one particle and is inlined into the Numba loops of `sph.scheme`;
`sph.reference` holds the same equations written with NumPy over all pairs, for the tests.
"""
import numpy as np
from numba import njit

GAMMA = 7.0  # Tait exponent


@njit(inline="always", cache=True)
def tait_pressure(rho, rho0, b):
    """Tait equation of state (eq. 8): P = B ((rho/rho0)^gamma - 1), B = c0^2 rho0 / gamma."""
    r = rho / rho0
    r2 = r * r
    return b * (r2 * r2 * r2 * r - 1.0)


@njit(inline="always", cache=True)
def sound_speed(rho, rho0, c0):
    """Local sound speed of the Tait fluid, c = c0 (rho/rho0)^((gamma - 1)/2)."""
    r = rho / rho0
    return c0 * r * r * r


@njit(inline="always", cache=True)
def continuity(m_j, du, dv, gx, gy):
    """Continuity (eq. 4): d rho_i/dt += m_j (v_i - v_j) . grad_i W_ij."""
    return m_j * (du * gx + dv * gy)


@njit(inline="always", cache=True)
def pressure_factor(pr_i, pr_j):
    """Symmetric pressure term of the momentum equation (eq. 11): P_i/rho_i^2 + P_j/rho_j^2, from each
    particle's P/rho^2 (computed once per particle)."""
    return pr_i + pr_j


@njit(inline="always", cache=True)
def artificial_viscosity(mu, c_ij, inv_rho_ij, alpha, beta):
    """Monaghan (1994): Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij for approaching particles
    (v_ij . r_ij < 0, so mu_ij < 0), else 0, with mu_ij = h v_ij . r_ij / (r_ij^2 + eta^2) (`mu_ij`), mean
    sound speed c_ij and the reciprocal 1/rho_ij of the mean density."""
    pi = (-alpha * c_ij * mu + beta * mu * mu) * inv_rho_ij
    return pi if mu < 0.0 else 0.0


@njit(inline="always", cache=True)
def mu_ij(vr, inv_r2_eta2, h):
    """mu_ij = h v_ij . r_ij / (r_ij^2 + eta^2), from 1/(r_ij^2 + eta^2); shared by the viscosity and the viscous
    time-step limit."""
    return h * vr * inv_r2_eta2


@njit(inline="always", cache=True)
def tensile_share(pr, eps, eps_negative):
    """One particle's share R_i of the Monaghan (2000) term: eps P_i/rho_i^2 for P_i >= 0 (the study's 0.01),
    eps_negative |P_i|/rho_i^2 where P_i < 0 (Monaghan's 0.2), so that the term repels in tension too."""
    return eps * pr if pr >= 0.0 else -eps_negative * pr


@njit(inline="always", cache=True)
def tensile_correction(r_i, r_j, w_ij, w_dr, n):
    """Monaghan (2000) anti-clumping term (eq. 10): f_ij = (R_i + R_j) (W_ij/W(dr))^n; with both pressures
    positive R_i + R_j = 0.01 (P_i/rho_i^2 + P_j/rho_j^2) as the study writes it."""
    f = w_ij / w_dr
    fn = 1.0
    for _ in range(n):
        fn *= f
    return (r_i + r_j) * fn


@njit(inline="always", cache=True)
def density_diffusion(delta_c, rho_ji, hydro_ji, dwr, r2_over_e, m_over_rho_j):
    """delta-SPH density diffusion (Molteni & Colagrossi 2009), one pair's share of
    d rho_i/dt += 2 delta h c0 sum_j (rho_ji - rho^H_ji) (r_ij . grad_i W_ij) / (r_ij^2 + eta^2) (m_j/rho_j) * (-1),
    with delta_c = 2 delta h c0, rho_ji = rho_j - rho_i, dwr = (dW/dr)/r, and the hydrostatic difference
    rho^H_ji = rho0 g (y_i - y_j) / c0^2 taken out (Fourtakas et al. 2019, linearised), so that still water at
    rest stays at rest: the term smooths only the density noise."""
    return -delta_c * (rho_ji - hydro_ji) * dwr * r2_over_e * m_over_rho_j


@njit(inline="always", cache=True)
def xsph_velocity(m_over_rho_j, du, w_ij, eps):
    """XSPH (eq. 9): dr_i/dt = v_i - eps sum_j (m_j / rho_j) v_ij W_ij; this is one pair's share of the sum."""
    return -eps * m_over_rho_j * du * w_ij


@njit(inline="always", cache=True)
def lennard_jones(r2, r0, strength):
    """Monaghan (1994) repulsive wall force per unit mass over r: f = D ((r0/r)^12 - (r0/r)^4) / r^2 for r < r0
    (multiply by the separation vector from the wall to fluid particle i to get its acceleration)."""
    q2 = r0 * r0 / r2
    q4 = q2 * q2
    return strength * (q4 * q4 * q4 - q4) / r2


@njit(cache=True)
def wall_frames(walls, reach):
    """Each wall segment (xa, ya, xb, yb) as (xa, ya, ex, ey, 1/|e|^2, x_lo, x_hi, y_lo, y_hi) with e = b - a
    and the segment's bounding box widened by `reach`, for `wall_offset` and `near_wall` (the division done
    once per segment, not once per particle and segment)."""
    out = np.empty((walls.shape[0], 9))
    for k in range(walls.shape[0]):
        xa, ya, xb, yb = walls[k, 0], walls[k, 1], walls[k, 2], walls[k, 3]
        ex, ey = xb - xa, yb - ya
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = xa, ya, ex, ey, 1.0 / (ex * ex + ey * ey)
        out[k, 5], out[k, 6] = min(xa, xb) - reach, max(xa, xb) + reach
        out[k, 7], out[k, 8] = min(ya, yb) - reach, max(ya, yb) + reach
    return out


@njit(inline="always", cache=True)
def near_wall(x, y, frame):
    """True where (x, y) lies in the segment's widened bounding box: only there can it be within reach."""
    return frame[5] < x < frame[6] and frame[7] < y < frame[8]


@njit(inline="always", cache=True)
def wall_offset(x, y, frame):
    """Vector from the nearest point of a wall segment to the particle (x, y); `frame` is the segment's row of
    `wall_frames`."""
    xa, ya, ex, ey = frame[0], frame[1], frame[2], frame[3]
    s = ((x - xa) * ex + (y - ya) * ey) * frame[4]
    s = min(max(s, 0.0), 1.0)
    return x - (xa + s * ex), y - (ya + s * ey)
