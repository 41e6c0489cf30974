"""Simulate only what moves: which fluid particles are integrated.

A particle is still (inactive) until a disturbance can have reached it; then it is active for the rest of the run.
Inactive particles keep their hydrostatic density and zero velocity and get no neighbour loop of their own, but
they stay in the cell list, so active particles feel them as neighbours. A particle becomes active where either
bound, widened by a margin m, reaches it:

- domain of dependence: gate_x - sqrt(g h0) t <= x <= gate_x + sqrt(g h1) t, the reach of the long-wave speeds of
  the reservoir and of the tail water since the release (shallow-water characteristics, Stoker 1957: the reservoir
  is still ahead of the rarefaction head x = gate_x - sqrt(g h0) t);
- kinematic: the x-extent of the columns whose depth-averaged |u| exceeds a threshold speed (the mean of u over
  the particles of a column of the cell width). This follows the bore, which outruns sqrt(g h1). A column mean,
  not a particle's speed: the start-up noise of the hydrostatic lattice moves single particles faster than the
  threshold (the more so at finer spacings), incoherently, so it averages out over a column, while a
  long wave or a bore moves the whole column. The margin keeps the still water away from the pressure field that
  runs ahead of the moving water (about a depth): a still particle next to moving water acts as a wall.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, prange

if TYPE_CHECKING:
    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.state import State

STILL, ACTIVE = 0, 1


def dependence_bounds(t: float, gate_x: float, h0: float, h1: float, g: float, margin: float) -> tuple[float, float]:
    """[x_lo, x_hi]: where a long wave from the gate can have reached by time t, plus the margin."""
    return (gate_x - math.sqrt(g * h0) * t - margin, gate_x + math.sqrt(g * max(h1, 0.0)) * t + margin)


@njit(cache=True)
def column_counts(x, width, ncols):
    """How many of the particles at x lie in each column [c width, (c + 1) width), c = 0 ... ncols - 1."""
    count = np.zeros(ncols, np.int64)
    for i in range(x.shape[0]):
        count[min(max(int(x[i] / width), 0), ncols - 1)] += 1
    return count


@njit(parallel=True, cache=True)
def spread_activity(x, u, active, n_active, still_count, x_lo, x_hi, speed, margin, width):
    """Activate the still particles within [x_lo, x_hi] or within `margin` of the x-extent of the columns (of
    width `width`, from x = 0) whose mean |u| over all their particles exceeds `speed`. The first n_active
    particles are the active ones and the rest are still (the solver's layout); still_count holds the still
    particles of each column (`column_counts`) and is updated here, so that a call costs a pass over the active
    particles, not all of them, plus a parallel pass over the still. Returns how many were activated and the
    interval [lo, hi] used."""
    ncols = still_count.shape[0]
    total = np.zeros(ncols)  # the still have u = 0
    count = still_count.astype(np.float64)
    for i in range(n_active):
        c = min(max(int(x[i] / width), 0), ncols - 1)
        total[c] += u[i]
        count[c] += 1.0
    lo, hi = x_lo, x_hi
    for c in range(ncols):
        if count[c] > 0.0 and abs(total[c]) > speed * count[c]:
            lo = min(lo, c * width - margin)
            hi = max(hi, (c + 1) * width + margin)
    new = 0
    for i in prange(n_active, x.shape[0]):
        if lo <= x[i] <= hi:
            active[i] = ACTIVE
            new += 1
    if new:
        still_count[:] = 0
        for i in range(n_active, x.shape[0]):
            if active[i] == STILL:
                still_count[min(max(int(x[i] / width), 0), ncols - 1)] += 1
    return new, lo, hi


class Activity:
    """Activity tracking of one run (`sph.activity` on): which of the particles of `state` are integrated, the
    still ones of each column of width `width`, and the particle-steps computed (`active_steps`)."""

    def __init__(self, state: State, geometry: Geometry, settings: SPHSettings, g: float, width: float):
        self.state, self.geometry, self.settings, self.g, self.width = state, geometry, settings, g, width
        self.on: bool = settings.activity
        self.active_steps = 0  # sum over steps of the active particles
        self._still_count = np.zeros(0, np.int64)  # the still particles per column (`count_still`)

    def start(self, t: float):
        """From the release on, only particles a disturbance can have reached are integrated."""
        self.state.active[:] = STILL
        self.state.n_active = 0
        self.count_still()
        self.update(t)

    def count_still(self):
        """The still particles (after the first n_active) of each column of the activity update."""
        ncols = int(self.geometry.length / self.width) + 1
        self._still_count = column_counts(self.state.x[self.state.n_active:], self.width, ncols)

    def update(self, t: float) -> int:
        """Activate by the domain of dependence at time t and by the x-extent of the moving columns
        (`spread_activity`); returns how many were activated."""
        geo, s, st = self.geometry, self.settings, self.state
        x_lo, x_hi = dependence_bounds(t, geo.gate_x, geo.h0, geo.h1, self.g, s.activity_margin * geo.h0)
        speed = s.activity_speed * math.sqrt(self.g * geo.h0)
        new, _, _ = spread_activity(st.x, st.u, st.active, st.n_active, self._still_count, x_lo, x_hi, speed,
                                    s.activity_margin * geo.h0, self.width)
        st.n_active += new
        return new

    def summary(self, steps: int) -> dict:
        """The active share at the end and over all steps (particle-steps computed / particle-steps of all)."""
        if not self.on:
            return {}
        n = self.state.x.size
        return {"active_share_end": self.state.n_active / n, "active_particle_steps": self.active_steps,
                "active_share_of_steps": self.active_steps / (n * steps) if steps else 1.0}

    def checkpoint_arrays(self) -> dict:
        return {"active_steps": self.active_steps}

    def restore(self, data: dict):
        self.active_steps = int(data["active_steps"])
        if self.on:
            self.count_still()
