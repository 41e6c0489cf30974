"""The particle arrays of one run: positions, velocities, densities, their half-step values and bookkeeping.

With activity tracking (`sph.activity`) the first n_active particles are the integrated (active) ones and the
still ones follow; every per-particle loop of a step runs over the first n_active only.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from sph.activity import ACTIVE
from sph.output import CheckpointError

FIELDS = ("x", "y", "u", "v", "rho", "body", "id")  # what frames and checkpoints hold of each particle


@njit(parallel=True, cache=True)
def _take(a, order, out):
    """out[k] = a[order[k]], in parallel (numpy's fancy indexing runs on one core)."""
    for k in prange(order.shape[0]):
        out[k] = a[order[k]]


class State:
    """The fluid particles: x, y, u, v, rho, body (the body each started in) and id (its index in the initial
    lattice: the arrays are reordered), active and n_active (`sph.activity`), nnb (neighbours within 2h at the
    last force evaluation) and half (x, y, u, v, rho at the half step)."""

    def __init__(self, x: np.ndarray, y: np.ndarray, rho: np.ndarray, body: np.ndarray):
        n = x.size
        self.x, self.y, self.rho, self.body = x, y, rho, body
        self.u = np.zeros(n)
        self.v = np.zeros(n)
        self.id = np.arange(n, dtype=np.int64)
        self.active = np.full(n, ACTIVE, np.uint8)  # all active until `Activity.start`
        self.n_active = n
        self.nnb = np.zeros(n, np.int64)
        self.half = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n))

    @property
    def size(self) -> int:
        return self.x.size

    def own(self, *arrays: np.ndarray) -> list[np.ndarray]:
        """Views of the integrated particles (the first n_active) of each array."""
        return [a[:self.n_active] for a in arrays]

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-particle fields of frames and samples."""
        return {k: getattr(self, k) for k in FIELDS}

    def take(self, order: np.ndarray):
        """Reorder the particles so that the k-th is the old order[k]; an order shorter than the arrays moves only
        that prefix."""
        for name in FIELDS + ("nnb", "active"):
            a = getattr(self, name)
            taken = np.empty(order.size, a.dtype)
            _take(a, order, taken)
            if order.size == a.size:
                setattr(self, name, taken)
            else:  # only the active prefix moved
                a[:order.size] = taken

    def sync_still(self):
        """The half-step state of the still particles is their state (the predictor skips them), and they have no
        neighbour count of their own."""
        na = self.n_active
        for half, state in zip(self.half, (self.x, self.y, self.u, self.v, self.rho)):
            half[na:] = state[na:]
        self.nnb[na:] = 0

    def checkpoint_arrays(self) -> dict[str, np.ndarray]:
        return {**{f"state_{k}": v for k, v in self.arrays().items()}, "active": self.active}

    def restore(self, data: dict[str, np.ndarray], tracking: bool):
        """The arrays of a checkpoint (`checkpoint_arrays`); with tracking its active particles must come first."""
        for k in FIELDS:
            arr = data[f"state_{k}"]
            if arr.shape != getattr(self, k).shape:
                raise CheckpointError(f"holds {arr.size} particles, the problem has {getattr(self, k).size}")
            setattr(self, k, arr.copy())
        self.active = data["active"].copy()
        self.n_active = int(np.count_nonzero(self.active))
        if tracking and not self.active[:self.n_active].all():
            raise CheckpointError("its active particles are not stored first (an older layout); start the run "
                                  "again without --resume")
