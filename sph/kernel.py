"""The 2D cubic spline kernel (Monaghan & Lattanzio 1985), support 2h.

W(q) = sigma / h^2 * (1 - 1.5 q^2 + 0.75 q^3)   for 0 <= q < 1
     = sigma / h^2 * 0.25 (2 - q)^3              for 1 <= q < 2,     q = r / h,  sigma = 10 / (7 pi)
and 0 beyond; dW/dr is its radial derivative. The Numba functions have NumPy twins (w_np, dw_dr_np) for the
tests.
"""
import math

import numpy as np
from numba import njit

SIGMA_2D = 10.0 / (7.0 * math.pi)


@njit(inline="always", cache=True)
def w(r, h):
    """Kernel value W(r, h)."""
    q = r / h
    s = SIGMA_2D / (h * h)
    if q < 1.0:
        return s * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return s * 0.25 * t * t * t
    return 0.0


@njit(inline="always", cache=True)
def w_and_dw_dr(r, h):
    """W and dW/dr together for any r >= 0 (both zero from 2h on), without branches so that the pair loop
    vectorizes: with a = max(2 - q, 0) and b = max(1 - q, 0), W = sigma/h^2 (a^3/4 - b^3), which is the
    piecewise form above, and dW/dq = sigma/h^2 (3 b^2 - 3 a^2/4)."""
    q = r / h
    a = max(2.0 - q, 0.0)
    b = max(1.0 - q, 0.0)
    s = SIGMA_2D / (h * h)
    return s * (0.25 * a * a * a - b * b * b), s / h * (3.0 * b * b - 0.75 * a * a)


@njit(inline="always", cache=True)
def w_and_dw_dr_tc(r, h):
    """W and the Thomas & Couchman (1992) gradient: dW/dr held at its q = 2/3 extremum for q < 2/3, so that the
    repulsion between two particles does not vanish as they approach (no pairing)."""
    wv, dw = w_and_dw_dr(r, h)
    return wv, -SIGMA_2D / (h * h * h) if r < 2.0 / 3.0 * h else dw  # -3 q + 2.25 q^2 at q = 2/3


def w_np(r, h):
    q = np.asarray(r, dtype=float) / h
    s = SIGMA_2D / h**2
    return s * np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2, 0.25 * (2 - q) ** 3, 0.0))


def dw_dr_np(r, h, thomas_couchman=False):
    q = np.asarray(r, dtype=float) / h
    if thomas_couchman:
        q = np.maximum(q, 2.0 / 3.0)
    s = SIGMA_2D / h**3
    return s * np.where(q < 1, -3 * q + 2.25 * q**2, np.where(q < 2, -0.75 * (2 - q) ** 2, 0.0))
