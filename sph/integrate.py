"""Time integration: the Monaghan (1994) predictor-corrector and the adaptive time step.

Predictor-corrector (Monaghan 1994, modified Euler), for every fluid quantity q with rate F(q):
    q^(n+1/2) = q^n + dt/2 F(q^n),   q^(n+1/2) <- q^n + dt/2 F(q^(n+1/2)),   q^(n+1) = 2 q^(n+1/2) - q^n
with the positions advanced by the XSPH velocity. The adaptive step (Monaghan & Kos 1999) is
dt = cfl * min( min_i sqrt(h / |a_i|),  min_i h / (c0 + max_j |mu_ij|) ), taken from the rates at the step start.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from sph.config import SPHSettings
from sph.guards import _verdict
from sph.problem import RunFailed


@njit(parallel=True, cache=True)
def _predict(x, y, u, v, rho, xu, xv, ax, ay, drho, half_dt, xh, yh, uh, vh, rh, x0, y0):
    """Predictor: q^(n+1/2) = q^n + dt/2 F(q^n) for the five fields in one pass; returns the largest distance
    of the new positions from (x0, y0), as `sph.lists.max_displacement` does, and from the old ones."""
    d2 = 0.0
    s2 = 0.0
    for i in prange(x.shape[0]):
        xh[i] = x[i] + half_dt * xu[i]
        yh[i] = y[i] + half_dt * xv[i]
        uh[i] = u[i] + half_dt * ax[i]
        vh[i] = v[i] + half_dt * ay[i]
        rh[i] = rho[i] + half_dt * drho[i]
        d2 = max(d2, (xh[i] - x0[i]) ** 2 + (yh[i] - y0[i]) ** 2)
        s2 = max(s2, (xh[i] - x[i]) ** 2 + (yh[i] - y[i]) ** 2)
    return np.sqrt(d2), np.sqrt(s2)


@njit(parallel=True, cache=True)
def _correct(x, y, u, v, rho, xu, xv, ax, ay, drho, half_dt, x0, y0, rho0, bound, length, n_neighbours, bulk):
    """Corrector and extrapolation in place: q^(n+1) = 2 (q^n + dt/2 F(q^(n+1/2))) - q^n. Returns the largest
    distance of the new positions from (x0, y0) and from the old ones, and the guards' verdict on the new state
    in the same pass, as `sph.guards._first_bad` gives it (the first bad particle or -1, and the largest bulk
    density deviation)."""
    n = x.shape[0]
    d2 = 0.0
    s2 = 0.0
    first = n
    dev = 0.0
    for i in prange(n):
        xi, yi = x[i], y[i]
        x[i] = 2.0 * (xi + half_dt * xu[i]) - xi
        y[i] = 2.0 * (yi + half_dt * xv[i]) - yi
        s2 = max(s2, (x[i] - xi) ** 2 + (y[i] - yi) ** 2)
        u[i] = 2.0 * (u[i] + half_dt * ax[i]) - u[i]
        v[i] = 2.0 * (v[i] + half_dt * ay[i]) - v[i]
        rho[i] = 2.0 * (rho[i] + half_dt * drho[i]) - rho[i]
        d2 = max(d2, (x[i] - x0[i]) ** 2 + (y[i] - y0[i]) ** 2)
        kind, d = _verdict(x[i], y[i], u[i], v[i], rho[i], rho0, bound, length, n_neighbours[i] >= bulk)
        first = min(first, i if kind else n)
        dev = max(dev, d)
    return np.sqrt(d2), np.sqrt(s2), first if first < n else -1, dev


@njit(parallel=True, cache=True)
def _largest_rates(ax, ay, mu):
    """max_i |a_i|^2 and max_i mu_i, for the time step."""
    a2 = 0.0
    m = 0.0
    for i in prange(ax.shape[0]):
        a2 = max(a2, ax[i] * ax[i] + ay[i] * ay[i])
        m = max(m, mu[i])
    return a2, m


class TimeIntegration:
    """The run's time t, step count and time steps: the first one and the smallest (the collapse guard)."""

    def __init__(self, settings: SPHSettings, h: float, c0: float):
        self.settings, self.h, self.c0 = settings, h, c0
        self.t = 0.0
        self.step = 0
        self.dt_first = 0.0
        self.dt_min = math.inf

    def where(self) -> str:
        """The step and time, for the messages of a failed run."""
        return f"at step {self.step}, t = {self.t:.6g} s"

    def time_step(self, ax: np.ndarray, ay: np.ndarray, mu: np.ndarray) -> float:
        """The fixed `sph.dt`, or the adaptive step from the rates of the integrated particles; fails the run
        when it collapsed below dt_collapse x the first step."""
        return self.limited(*(_largest_rates(ax, ay, mu) if self.settings.dt <= 0 else (0.0, 0.0)))

    def limited(self, a2: float, mu_max: float) -> float:
        """`time_step` from max_i |a_i|^2 and max |mu_ij| (ignored when `sph.dt` is fixed)."""
        s = self.settings
        if s.dt > 0:
            dt = s.dt
        else:
            dt_f = math.sqrt(self.h / math.sqrt(a2)) if a2 > 0 else math.inf
            dt_cv = self.h / (self.c0 + mu_max)
            dt = s.cfl * min(dt_f, dt_cv)
        if self.dt_first == 0.0:
            self.dt_first = dt
        self.dt_min = min(self.dt_min, dt)
        if dt < s.dt_collapse * self.dt_first:
            raise RunFailed(f"time step {dt:.3g} s collapsed below {s.dt_collapse} x its first value "
                            f"{self.dt_first:.3g} s {self.where()}")
        return dt

    def restart(self):
        """Back to t = 0 with no step taken (after settling)."""
        self.t, self.step, self.dt_first, self.dt_min = 0.0, 0, 0.0, math.inf

    def checkpoint_arrays(self) -> dict:
        return {"t": self.t, "step": self.step, "dt_first": self.dt_first, "dt_min": self.dt_min}

    def restore(self, data: dict):
        self.t, self.step = float(data["t"]), int(data["step"])
        self.dt_first, self.dt_min = float(data["dt_first"]), float(data["dt_min"])
