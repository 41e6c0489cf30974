"""Simulate only what moves: which fluid particles are integrated.

A particle is still (inactive) until a disturbance can have reached it; then it is active for the rest of the run.
Inactive particles keep their hydrostatic density and zero velocity and get no neighbour loop of their own, but
they stay in the cell list, so active particles feel them as neighbours. A particle becomes active where either
bound, widened by a margin m, reaches it:

- domain of dependence: gate_x - sqrt(g h0) t <= x <= gate_x + sqrt(g h1) t, the reach of the long-wave speeds of
  the reservoir and of the tail water since the release (shallow-water characteristics, Stoker 1957: the reservoir
  is still ahead of the rarefaction head x = gate_x - sqrt(g h0) t);
- kinematic: the x-extent of the active particles that move faster than a threshold speed. This follows the bore,
  which outruns sqrt(g h1). The margin keeps the still water away from the pressure field that runs ahead of the
  moving water (about a depth): a still particle next to a moving one would act as a wall. The threshold must lie
  above the start-up noise of the hydrostatic lattice, or each newly activated band activates the next.
"""
import math

from numba import njit

STILL, ACTIVE = 0, 1


def dependence_bounds(t: float, gate_x: float, h0: float, h1: float, g: float, margin: float) -> tuple[float, float]:
    """[x_lo, x_hi]: where a long wave from the gate can have reached by time t, plus the margin."""
    return (gate_x - math.sqrt(g * h0) * t - margin, gate_x + math.sqrt(g * max(h1, 0.0)) * t + margin)


@njit(cache=True)
def spread_activity(x, u, v, active, x_lo, x_hi, speed2, margin):
    """Activate the still particles within [x_lo, x_hi] or within `margin` of the x-extent of the active particles
    with u^2 + v^2 > speed2. Returns how many were activated and the interval [lo, hi] used."""
    lo, hi = x_lo, x_hi
    n = x.shape[0]
    for i in range(n):
        if active[i] == ACTIVE and u[i] * u[i] + v[i] * v[i] > speed2:
            lo = min(lo, x[i] - margin)
            hi = max(hi, x[i] + margin)
    new = 0
    for i in range(n):
        if active[i] == STILL and lo <= x[i] <= hi:
            active[i] = ACTIVE
            new += 1
    return new, lo, hi
