"""Upkeep of the Verlet lists: binning, the list build, how long a list lasts, and the reordering of the particles.

A list of radius (2 + SKIN) h holds every pair within the support 2h while no two particles that may be
neighbours have moved more than the skin SKIN h relative to each other since it was built (`NeighbourLists.bound`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from sph.activity import ACTIVE
from sph.geometry import Geometry
from sph.neighbours import CellGrid, bin_particles, build_neighbour_list, empty_boxes, relative_reach, still_cells
from sph.problem import RunFailed
from sph.state import State

SKIN = 0.2  # Verlet-list skin, in units of h: the list reaches 2.2 h
LANES = 4  # Verlet lists are padded to a multiple of this: the vector width of the pair loop (4 doubles)


@njit(parallel=True, cache=True)
def max_displacement(x, y, x0, y0):
    """Largest distance any particle has moved from (x0, y0)."""
    d2 = 0.0
    for i in prange(x.shape[0]):
        d2 = max(d2, (x[i] - x0[i]) ** 2 + (y[i] - y0[i]) ** 2)
    return np.sqrt(d2)


class NeighbourLists:
    """The cell grid and the Verlet list (nbr, count) of a run's particles, with the positions it was built at
    (built_at) and what is known of the motion since: `moved`, the largest displacement (None: not known),
    `reach`, a bound on the relative displacement of neighbours (`bound`), and `step_length`, the largest
    distance a particle moved in the last step."""

    def __init__(self, state: State, geometry: Geometry, h: float, tracking: bool):
        self.state, self.h, self.tracking = state, h, tracking
        self.radius = (2.0 + SKIN) * h
        # the grid reaches twice the tank height; a splash above that is binned in its top row
        self.grid = g = CellGrid.covering(geometry.length, 2.0 * geometry.height, self.radius)
        n = state.size
        self._cell = np.empty(n, np.int64)
        self._start = np.empty(g.ncells + 1, np.int64)
        self._order = np.empty(n, np.int64)
        self.nbr = np.empty((n, 40), np.uint32)  # unsigned: no negative-index wraparound in the pair loop
        self.count = np.zeros(n, np.int64)
        self.built_at: tuple[np.ndarray, np.ndarray] | None = None
        self._still_cells = np.zeros(g.ncells, np.uint8)  # cells that held a still particle at the build
        self._boxes = tuple(np.empty(g.ncells) for _ in range(4))  # scratch of `relative_reach`
        self._window = tuple(np.empty(g.ncells) for _ in range(4))
        self._runs = np.empty(n, np.int64)
        self.reach = math.inf
        self.step_length = 0.0
        self.moved: float | None = None
        self.sorted_prefix: int | None = None  # with tracking: n_active at the last reordering; None: not sorted

    def bin(self, x: np.ndarray, y: np.ndarray, ids: np.ndarray | None = None):
        """Sort the particles (x, y), all of them or those with indices `ids`, into the cells: the first x.size
        entries of the cell and order arrays, and the cell starts."""
        g, k = self.grid, x.size
        nb = bin_particles(x, y, g.x0, g.y0, 1.0 / g.size, g.ncx, g.ncy, self._cell[:k], self._start, self._order[:k])
        if nb < k:
            i = int(np.nonzero(self._cell[:k] < 0)[0][0])
            raise RunFailed(f"particle {i if ids is None else ids[i]} left the tank at ({x[i]:.4g}, {y[i]:.4g}) m")

    def build(self, x: np.ndarray, y: np.ndarray):
        """Bin the particles and build the Verlet list of radius (2 + SKIN) h at these positions."""
        g, st = self.grid, self.state
        self.bin(x, y)
        while (need := build_neighbour_list(x, y, st.active, self._order, self._cell, self._start, g.ncx,
                                            self.radius, LANES, self.nbr, self.count)) > self.nbr.shape[1]:
            self.nbr = np.empty((x.size, need + 8), np.uint32)
        self.built_at = (x.copy(), y.copy())
        self._still_cells = still_cells(self._cell, st.n_active, g.ncells)
        empty_boxes(self._still_cells, *self._boxes)

    def origin(self) -> tuple[np.ndarray, np.ndarray]:
        """The positions the list was built at (a force evaluation builds one where there is none)."""
        assert self.built_at is not None, "no Verlet list built yet"
        return self.built_at

    def bound(self, x: np.ndarray, y: np.ndarray, moved: float | None = None, reach: float = math.inf,
              spare: float = 0.0) -> float:
        """A bound on how far any two particles that may be neighbours at (x, y) have moved relative to each
        other since the list was built, at least `spare` below the skin, or inf when there is none and the list
        must be rebuilt: twice the largest displacement `moved` (computed when not given), else `reach` (a bound
        the caller carried forward from an earlier state), else `relative_reach`."""
        if self.built_at is None:
            return math.inf
        if moved is None:
            moved = max_displacement(x, y, *self.built_at)
        room = SKIN * self.h - spare
        bound = min(2.0 * moved, reach)
        if bound < room:
            return bound
        g = self.grid
        bound = relative_reach(x, y, *self.built_at, self._cell, self.state.n_active, self._still_cells, g.ncx,
                               g.ncy, g.size, 2.0 * self.h, moved, self._boxes, self._window, self._runs)
        return bound if bound < room else math.inf

    def reorder(self):
        """Reorder the particles into cell order, so that the pair loop reads neighbours that lie close in memory,
        and build the list on them. With activity tracking the active particles come first (each part in cell
        order). The still particles do not move, so once they are in cell order only the active ones and those
        activated since the last reordering are sorted again, and the arrays of the still ones are left alone
        when none was activated."""
        st, prefix = self.state, self.sorted_prefix
        if self.tracking and prefix is not None:
            new = np.flatnonzero(st.active[prefix:] == ACTIVE) + prefix
            moving = np.concatenate([np.arange(prefix), new])
            self.bin(st.x[moving], st.y[moving], moving)
            o = moving[self._order[:moving.size]]
            if new.size:
                o = np.concatenate([o, np.flatnonzero(st.active[prefix:] != ACTIVE) + prefix])
        else:
            self.bin(st.x, st.y)
            o = self._order.copy()
            if self.tracking:
                o = np.concatenate([o[st.active[o] == ACTIVE], o[st.active[o] != ACTIVE]])
        st.take(o)
        if o.size == st.size and self.tracking:
            st.sync_still()
        if self.tracking:
            self.sorted_prefix = st.n_active
        self.build(st.x, st.y)
        self.moved = 0.0
        self.reach = 0.0

    def checkpoint_arrays(self) -> dict:
        """Where the list was built (resuming rebuilds the same list) and its bound."""
        where = {} if self.built_at is None else {"list_x": self.built_at[0], "list_y": self.built_at[1]}
        return {**where, "reach": self.reach, "step_length": self.step_length}

    def restore(self, data: dict):
        """The list of a checkpoint (`checkpoint_arrays`), rebuilt at the stored positions; one written before
        the bound was stored gets none (inf: checked again)."""
        if "list_x" in data:
            self.build(data["list_x"], data["list_y"])
        self.reach = float(data.get("reach", math.inf))
        self.step_length = float(data.get("step_length", 0.0))
