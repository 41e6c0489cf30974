"""The run loop: initial state, optional settling, release, Monaghan (1994) predictor-corrector, guards,
frames, samples, checkpoints and resume.

Predictor-corrector (Monaghan 1994, modified Euler), for every fluid quantity q with rate F(q):
    q^(n+1/2) = q^n + dt/2 F(q^n),   q^(n+1/2) <- q^n + dt/2 F(q^(n+1/2)),   q^(n+1) = 2 q^(n+1/2) - q^n
with the positions advanced by the XSPH velocity. The adaptive step (Monaghan & Kos 1999) is
dt = cfl * min( min_i sqrt(h / |a_i|),  min_i h / (c0 + max_j |mu_ij|) ), taken from the rates at the step start.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from numba import njit, prange, set_num_threads, config as numba_config

from sph.activity import ACTIVE, STILL, column_counts, dependence_bounds, spread_activity
from sph.config import SPHSettings
from sph.geometry import Geometry, build_particles
from sph.kernel import w
from sph.neighbours import CellGrid, bin_particles, build_neighbour_list, empty_boxes, relative_reach, still_cells
from sph.output import CheckpointError, load_checkpoint, save_checkpoint, write_frame, write_pvd
from sph.scheme import Constants, Switches, make_rates, shepard_filter
from sph.terms import GAMMA, wall_frames, wall_offset

RHO0 = 1000.0
SKIN = 0.2  # Verlet-list skin, in units of h: the list reaches 2.2 h
LANES = 4  # Verlet lists are padded to a multiple of this: the vector width of the pair loop (4 doubles)
ACTIVITY_EVERY = 5  # steps between activity updates at the latest (a list rebuild also updates it)
G = 9.81
CHECKPOINT = "checkpoint.npz"


@dataclass(frozen=True)
class Problem:
    """Everything the solver needs to know, in the solver's own terms (no scene)."""
    geometry: Geometry
    settings: SPHSettings
    end_time: float
    output_times: tuple[float, ...]
    sample_times: tuple[float, ...] = ()
    lift_speed: float | None = None  # None: instantaneous release
    g: float = G


@dataclass
class Result:
    status: str  # "ok" or "failed"
    reason: str
    t: float
    steps: int
    particles: int
    dt_first: float
    dt_min: float
    dt_mode: str
    c0: float
    samples: list = field(default_factory=list)  # (t, dict of arrays) from the sampler
    frames: list = field(default_factory=list)
    settle: dict = field(default_factory=dict)
    max_density_deviation: float = 0.0
    worst: dict = field(default_factory=dict)  # worst value of each stability bound over the output steps
    interactions: int = 0  # pairs within 2h, summed over particles and force evaluations
    represented: dict = field(default_factory=dict)
    wall_s: float = 0.0
    activity: dict = field(default_factory=dict)  # with activity tracking: the active share at the end and of all steps


class RunFailed(RuntimeError):
    pass


@njit(parallel=True, cache=True)
def _predict(x, y, u, v, rho, xu, xv, ax, ay, drho, half_dt, xh, yh, uh, vh, rh, x0, y0):
    """Predictor: q^(n+1/2) = q^n + dt/2 F(q^n) for the five fields in one pass; returns the largest distance
    of the new positions from (x0, y0), as `max_displacement` does, and from the old ones."""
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
    in the same pass, as `_first_bad` gives it (the first bad particle or -1, and the largest bulk density
    deviation)."""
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


@njit(parallel=True, cache=True)
def max_displacement(x, y, x0, y0):
    """Largest distance any particle has moved from (x0, y0)."""
    d2 = 0.0
    for i in prange(x.shape[0]):
        d2 = max(d2, (x[i] - x0[i]) ** 2 + (y[i] - y0[i]) ** 2)
    return np.sqrt(d2)


@njit(cache=True)
def wall_potential(x, y, walls, r0, strength):
    """Sum over particles and walls of the Lennard-Jones potential per unit mass,
    phi(r) = D ((r0/r)^12 / 12 - (r0/r)^4 / 4 + 1/6) for r < r0 (zero at r0; -dphi/dr is the wall force)."""
    total = 0.0
    frames = wall_frames(walls, r0)
    for i in range(x.shape[0]):
        for s_ in range(frames.shape[0]):
            dx, dy = wall_offset(x[i], y[i], frames[s_])
            r2 = dx * dx + dy * dy
            if r2 < r0 * r0:
                q4 = (r0 * r0 / r2) ** 2
                total += strength * (q4 * q4 * q4 / 12.0 - q4 / 4.0 + 1.0 / 6.0)
    return total


@njit(cache=True)
def min_pair_distance(x, y, nbr, count, n_neighbours, bulk):
    """Smallest distance between list neighbours, over the particles with at least `bulk` neighbours within
    2h, and one particle of that pair. Tensile clumping is a bulk failure; a particle in a corner (its support
    cut by two walls) or in a film or splash has no full set of pair forces, and there the Lennard-Jones walls,
    not the pressure, keep particles apart."""
    best, where = np.inf, 0
    for i in range(x.shape[0]):
        if n_neighbours[i] < bulk:
            continue
        for q in range(count[i]):
            j = nbr[i, q]
            d = (x[i] - x[j]) ** 2 + (y[i] - y[j]) ** 2
            if d < best:
                best, where = d, i
    return np.sqrt(best), where


@njit(inline="always", cache=True)
def _verdict(x, y, u, v, rho, rho0, bound, length, bulk):
    """The guards on one particle: kind 0 good, 1 not finite, 2 outside the tank, 3 density beyond the bound
    (checked only for a particle in the bulk: a splash particle with a truncated kernel has no material density
    to check); and its |rho/rho0 - 1| (0 outside the bulk or when not finite)."""
    if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(u) and np.isfinite(v) and np.isfinite(rho)):
        return 1, 0.0
    if x < 0.0 or x > length or y < 0.0:
        return 2, 0.0
    d = abs(rho / rho0 - 1.0) if bulk else 0.0
    return (3 if d > bound else 0), d


@njit(parallel=True, cache=True)
def _first_bad(x, y, u, v, rho, rho0, bound, length, n_neighbours, bulk):
    """The first particle that breaks a guard (`_verdict`), or -1, and the largest bulk |rho/rho0 - 1|."""
    n = x.shape[0]
    first = n
    dev = 0.0
    for i in prange(n):
        kind, d = _verdict(x[i], y[i], u[i], v[i], rho[i], rho0, bound, length, n_neighbours[i] >= bulk)
        first = min(first, i if kind else n)
        dev = max(dev, d)
    return first if first < n else -1, dev


@njit(parallel=True, cache=True)
def _take(a, order, out):
    """out[k] = a[order[k]], in parallel (numpy's fancy indexing runs on one core)."""
    for k in prange(order.shape[0]):
        out[k] = a[order[k]]


def hydrostatic_density(y, depth, b, g, rho0=RHO0):
    """Tait density under the hydrostatic pressure rho0 g (depth - y): rho = rho0 (1 + P/B)^(1/gamma)."""
    return rho0 * (1.0 + rho0 * g * np.maximum(depth - y, 0.0) / b) ** (1.0 / GAMMA)


class Solver:
    """One run: owns the particle state and advances it."""

    def __init__(self, problem: Problem):
        self.p = problem
        s = problem.settings
        geo = problem.geometry
        self.dr = s.dr or geo.h0 / 20
        self.h = s.h_factor * self.dr
        self.c0 = s.c0_factor * math.sqrt(problem.g * geo.h0)
        b = self.c0**2 * RHO0 / GAMMA
        self.consts = Constants(h=self.h, mass=RHO0 * self.dr**2, rho0=RHO0, c0=self.c0, b=b, alpha=s.alpha,
                                beta=s.beta, eta2=s.eta2_factor * self.h**2, tensile_eps=s.tensile_eps,
                                tensile_eps_negative=s.tensile_eps_negative, w_dr=w(self.dr, self.h),
                                xsph_eps=s.xsph_eps, lj_r0=0.5 * self.dr,
                                lj_strength=s.lj_strength * problem.g * geo.h0, g=problem.g,
                                delta=s.density_diffusion)
        self.switches = Switches(viscosity=s.alpha > 0 or s.beta > 0, tensile=s.tensile and s.tensile_eps > 0,
                                 xsph=s.xsph_eps > 0, pairing_fix=s.pairing_fix, tensile_n=s.tensile_n,
                                 density_diffusion=s.density_diffusion > 0, time_step_limit=s.dt <= 0)
        self.rates_fn = make_rates(self.switches)
        with_gate = problem.lift_speed is not None or s.settle
        parts = build_particles(geo, self.dr)
        self.represented = parts.represented
        self.n_active = parts.x.size  # the first n_active particles are integrated (all, without tracking)
        self.x, self.y, self.body = parts.x, parts.y, parts.body
        n = self.x.size
        self.id = np.arange(n, dtype=np.int64)  # the particle's index in the initial lattice: arrays are reordered
        self.u = np.zeros(n)
        self.v = np.zeros(n)
        depth = np.where(self.body == 0, parts.represented["h0"], parts.represented["h1"])
        self.rho = hydrostatic_density(self.y, depth, b, problem.g)
        self.active = np.full(n, ACTIVE, np.uint8)  # all active until `start_activity`
        self.active_steps = 0  # sum over steps of the active particles (particle-steps computed)
        self.gate_mode = "closed" if with_gate else "none"
        # the grid reaches twice the tank height so splashes above the tank top stay binned
        self.list_radius = (2.0 + SKIN) * self.h
        # half the neighbours of a full support (pi (2h)^2 / dr^2): fewer means a truncated kernel
        self.bulk_neighbours = int(0.5 * math.pi * (2.0 * self.h / self.dr) ** 2)
        self.grid = CellGrid.covering(geo.length, 2.0 * geo.height, self.list_radius)
        g = self.grid
        self._cell = np.empty(n, np.int64)
        self._start = np.empty(g.ncells + 1, np.int64)
        self._order = np.empty(n, np.int64)
        self._buf = {k: np.empty(n) for k in ("ax", "ay", "drho", "xu", "xv", "mu")}
        self._half = tuple(np.empty(n) for _ in range(5))  # x, y, u, v, rho at the half step
        self._nnb = np.zeros(n, np.int64)
        self._nbr = np.empty((n, 40), np.uint32)  # unsigned: no negative-index wraparound in the pair loop
        self._count = np.zeros(n, np.int64)
        self._list_xy = None
        self._still_cells = np.zeros(g.ncells, np.uint8)  # cells that held a still particle when the list was built
        self._boxes = tuple(np.empty(g.ncells) for _ in range(4))  # scratch of `relative_reach`
        self._window = tuple(np.empty(g.ncells) for _ in range(4))
        self._runs = np.empty(n, np.int64)
        self._reach = math.inf  # bound on the relative displacement of neighbours since the list was built (`_list_reach`)
        self._step_length = 0.0  # the largest distance a particle moved in the last step
        self._sorted_prefix = None  # with tracking: n_active at the last reordering, after which the still follow
        self._still_count = None  # with tracking: the still particles per column (`_count_still`)
        self._moved = None  # largest displacement of (x, y) since the list was built; None: not known
        self._energy0 = None
        self._potential0 = np.nan
        self.worst: dict = {}
        self.t = 0.0
        self.step = 0
        self.dt_first = 0.0
        self.dt_min = math.inf
        self.interactions = 0
        self.max_dev = 0.0

    # --- walls and gate -------------------------------------------------------------------------------------
    def _boundary(self, t: float) -> np.ndarray:
        """Wall segments at time t; the gate is `closed` (settling), `lifting` (raised at lift_speed from
        t = 0) or `none`."""
        walls = self.p.geometry.walls()
        if self.gate_mode == "none":
            return walls
        lift = self.p.lift_speed * t if self.gate_mode == "lifting" else 0.0
        return np.concatenate([walls, self.p.geometry.gate(lift)])

    def set_gate(self, mode: str):
        self.gate_mode = mode

    # --- one force evaluation ------------------------------------------------------------------------------
    def _bin(self, x, y, ids=None):
        """Sort the particles (x, y), all of them or those with indices `ids`, into the cells: the first x.size
        entries of self._cell and self._order, and self._start."""
        g, k = self.grid, x.size
        nb = bin_particles(x, y, g.x0, g.y0, 1.0 / g.size, g.ncx, g.ncy, self._cell[:k], self._start, self._order[:k])
        if nb < k:
            i = int(np.nonzero(self._cell[:k] < 0)[0][0])
            raise RunFailed(f"particle {i if ids is None else ids[i]} left the tank at ({x[i]:.4g}, {y[i]:.4g}) m")

    def _build_list(self, x, y):
        """Bin the particles and build the Verlet list of radius (2 + SKIN) h at these positions."""
        g = self.grid
        self._bin(x, y)
        while (need := build_neighbour_list(x, y, self.active, self._order, self._cell, self._start, g.ncx,
                                            self.list_radius, LANES, self._nbr, self._count)) > self._nbr.shape[1]:
            self._nbr = np.empty((x.size, need + 8), np.uint32)
        self._list_xy = (x.copy(), y.copy())
        self._still_cells = still_cells(self._cell, self.n_active, g.ncells)
        empty_boxes(self._still_cells, *self._boxes)

    def _list_reach(self, x, y, moved=None, reach=math.inf, spare=0.0) -> float:
        """A bound on how far any two particles that may be neighbours at (x, y) have moved relative to each
        other since the Verlet list was built, at least `spare` below the skin, or inf when there is none and
        the list must be rebuilt: twice the largest displacement `moved` (computed when not given), else `reach`
        (a bound the caller carried forward from an earlier state, `advance`), else `relative_reach`."""
        if self._list_xy is None:
            return math.inf
        if moved is None:
            moved = max_displacement(x, y, *self._list_xy)
        room = SKIN * self.h - spare
        bound = min(2.0 * moved, reach)
        if bound < room:
            return bound
        g = self.grid
        bound = relative_reach(x, y, *self._list_xy, self._cell, self.n_active, self._still_cells, g.ncx, g.ncy,
                               g.size, 2.0 * self.h, moved, self._boxes, self._window, self._runs)
        return bound if bound < room else math.inf

    def _sort(self):
        """Reorder the particle arrays into cell order, so that the pair loop reads neighbours that lie close in
        memory, and build the Verlet list on them. With activity tracking the active particles come first (each
        part in cell order): every per-particle loop of a step then runs over the first n_active only. The still
        particles do not move, so once they are in cell order only the active ones and those activated since the
        last reordering are sorted again, and the arrays of the still ones are left alone when none was
        activated."""
        prefix = self._sorted_prefix
        if self.tracking and prefix is not None:
            new = np.flatnonzero(self.active[prefix:] == ACTIVE) + prefix
            moving = np.concatenate([np.arange(prefix), new])
            self._bin(self.x[moving], self.y[moving], moving)
            o = moving[self._order[:moving.size]]
            if new.size:
                o = np.concatenate([o, np.flatnonzero(self.active[prefix:] != ACTIVE) + prefix])
        else:
            self._bin(self.x, self.y)
            o = self._order.copy()
            if self.tracking:
                o = np.concatenate([o[self.active[o] == ACTIVE], o[self.active[o] != ACTIVE]])
        names = ("x", "y", "u", "v", "rho", "body", "id", "_nnb", "active")
        for name in names:
            a = getattr(self, name)
            taken = np.empty(o.size, a.dtype)
            _take(a, o, taken)
            if o.size == a.size:
                setattr(self, name, taken)
            else:  # only the active prefix moved
                a[:o.size] = taken
        if o.size == self.x.size and self.tracking:
            self._still_in_half()
        if self.tracking:
            self._sorted_prefix = self.n_active
        self._build_list(self.x, self.y)
        self._moved = 0.0
        self._reach = 0.0

    def _still_in_half(self):
        """The half-step state of the still particles is their state (the predictor skips them), and they have no
        neighbour count of their own."""
        na = self.n_active
        for half, state in zip(self._half, (self.x, self.y, self.u, self.v, self.rho)):
            half[na:] = state[na:]
        self._nnb[na:] = 0

    def _own(self, *arrays):
        """Views of the integrated particles (the first n_active) of each array."""
        return [a[:self.n_active] for a in arrays]

    def _rates(self, x, y, u, v, rho, walls):
        """Rates at a state, in the solver's buffers (ax, ay, drho, xu, xv, mu), with the Verlet list as it is
        (built here if there is none)."""
        if self._list_xy is None:
            self._build_list(x, y)
        b = self._buf
        self.rates_fn(x, y, u, v, rho, self.n_active, self._nbr, self._count, walls, self.consts.as_tuple(), b["ax"],
                      b["ay"], b["drho"], b["xu"], b["xv"], b["mu"], self._nnb)
        self.interactions += int(self._nnb[:self.n_active].sum())  # the still have none
        return b["ax"], b["ay"], b["drho"], b["xu"], b["xv"], b["mu"]

    # --- activity tracking ----------------------------------------------------------------------------------
    @property
    def tracking(self) -> bool:
        return self.p.settings.activity

    def start_activity(self):
        """From the release on, only particles a disturbance can have reached are integrated (`sph.activity`)."""
        if self.tracking:
            self.active[:] = STILL
            self.n_active = 0
            self._sorted_prefix = None  # the still particles are not in cell order yet
            self._count_still()
            self._update_activity()
            self._sort()  # active first, and lists for them only

    def _count_still(self):
        """The still particles (after the first n_active) of each column of the activity update."""
        ncols = int(self.p.geometry.length / self.grid.size) + 1
        self._still_count = column_counts(self.x[self.n_active:], self.grid.size, ncols)

    def _update_activity(self) -> int:
        """Activate by the domain of dependence and by the x-extent of the moving columns (`sph.activity`);
        returns how many were activated."""
        geo, s = self.p.geometry, self.p.settings
        x_lo, x_hi = dependence_bounds(self.t, geo.gate_x, geo.h0, geo.h1, self.p.g, s.activity_margin * geo.h0)
        speed = s.activity_speed * math.sqrt(self.p.g * geo.h0)
        new, _, _ = spread_activity(self.x, self.u, self.active, self.n_active, self._still_count, x_lo, x_hi, speed,
                                    s.activity_margin * geo.h0, self.grid.size)
        self.n_active += new
        return new

    def _time_step(self, ax, ay, mu):
        s = self.p.settings
        if s.dt > 0:
            return s.dt
        a2, mu_max = _largest_rates(*self._own(ax, ay, mu))
        dt_f = math.sqrt(self.h / math.sqrt(a2)) if a2 > 0 else math.inf
        dt_cv = self.h / (self.c0 + mu_max)
        return s.cfl * min(dt_f, dt_cv)

    def advance(self, t_stop: float) -> float:
        """One predictor-corrector step, shortened so as not to pass t_stop. Returns the step taken. A stale
        Verlet list at the step start reorders the particles (`_sort`); one stale at the half step is rebuilt
        in place. With activity tracking, the active set is updated at each reordering and every ACTIVITY_EVERY
        steps, and a particle activated then gets its list at once."""
        # a list that would not last through this step (judged by the last step's length) is rebuilt now, with
        # the particles reordered, rather than at the half step
        reach = self._list_reach(self.x, self.y, self._moved, self._reach, 2.0 * self._step_length)
        stale = reach == math.inf
        if (self.tracking and self.n_active < self.x.size and (stale or self.step % ACTIVITY_EVERY == 0)
                and self._update_activity()):
            stale = True
        if stale:
            self._sort()
            reach = 0.0
        x, y, u, v, rho = self.x, self.y, self.u, self.v, self.rho
        ax, ay, dr_, xu, xv, mu = self._rates(x, y, u, v, rho, self._boundary(self.t))
        dt_raw = self._time_step(ax, ay, mu)
        self._check_time_step(dt_raw)
        lands = dt_raw >= t_stop - self.t
        dt = t_stop - self.t if lands else dt_raw
        hd = 0.5 * dt
        half = self._half
        own = self._own
        moved, step_h = _predict(*own(x, y, u, v, rho, xu, xv, ax, ay, dr_), hd, *own(*half), *own(*self._list_xy))
        reach_h = self._list_reach(half[0], half[1], moved, reach + 2.0 * step_h)
        if reach_h == math.inf:  # rebuilt in place at the half step: the old list's bound no longer applies
            self._build_list(half[0], half[1])
            reach, reach_h = math.inf, 0.0
        ax, ay, dr_, xu, xv, _ = self._rates(*half, self._boundary(self.t + hd))
        self._moved, step, bad, dev = _correct(*own(x, y, u, v, rho, xu, xv, ax, ay, dr_), hd,
                                               *own(*self._list_xy), *self._guard_args())
        # each particle moved at most `step` from the step start and step_h + step from the half step
        self._reach = min(reach + 2.0 * step, reach_h + 2.0 * (step_h + step))
        self._step_length = step
        self.step += 1
        self.active_steps += self.n_active
        s = self.p.settings
        if s.shepard_every and self.step % s.shepard_every == 0:
            self._reach = self._list_reach(x, y, self._moved, self._reach)
            if self._reach == math.inf:
                self._sort()
                x, y, rho = self.x, self.y, self.rho
            out = self._buf["drho"]  # free until the next evaluation
            shepard_filter(x, y, rho, self.active, self._nbr, self._count, self.h, self.consts.mass, out)
            self.rho, self._buf["drho"] = out, rho
            bad, dev = self._first_bad()  # on the filtered density
        self.t = t_stop if lands else self.t + dt  # land exactly on output and sample times
        self._guard(bad, dev)
        return dt

    def _check_time_step(self, dt):
        s = self.p.settings
        if self.dt_first == 0.0:
            self.dt_first = dt
        self.dt_min = min(self.dt_min, dt)
        if dt < s.dt_collapse * self.dt_first:
            raise RunFailed(f"time step {dt:.3g} s collapsed below {s.dt_collapse} x its first value "
                            f"{self.dt_first:.3g} s at step {self.step}, t = {self.t:.6g} s")

    def _guard_args(self) -> tuple:
        """The guards' bounds and neighbour counts, as `_first_bad` and `_correct` take them."""
        return (RHO0, self.p.settings.density_bound, self.p.geometry.length, self._nnb[:self.n_active],
                self.bulk_neighbours)

    def _first_bad(self) -> tuple[int, float]:
        return _first_bad(*self._own(self.x, self.y, self.u, self.v, self.rho), *self._guard_args())

    def _guard(self, i: int, dev: float):
        """Fail the run naming the particle, the value and the step, where the guards found particle i bad (i >= 0);
        else record the largest bulk density deviation dev."""
        s = self.p.settings
        if i >= 0:
            kind, _ = _verdict(self.x[i], self.y[i], self.u[i], self.v[i], self.rho[i], RHO0, s.density_bound,
                               self.p.geometry.length, self._nnb[i] >= self.bulk_neighbours)
            where = f"at step {self.step}, t = {self.t:.6g} s"
            if kind == 1:
                raise RunFailed(f"particle {i} has a non-finite value {where}")
            if kind == 2:
                raise RunFailed(f"particle {i} left the tank at ({self.x[i]:.4g}, {self.y[i]:.4g}) m {where}")
            raise RunFailed(f"particle {i} density {self.rho[i]:.6g} kg/m3 is beyond rho0 (1 +/- "
                            f"{s.density_bound}) {where}")
        self.max_dev = max(self.max_dev, dev)

    def energy(self) -> float:
        """Kinetic + gravitational + Tait elastic + wall spring energy, sum m (|v|^2/2 + g y + e(rho) + phi),
        with e(rho) = integral of P/rho^2 d rho from rho0 and phi the Lennard-Jones potential of each wall."""
        b, rho, m = self.consts.b, self.rho, self.consts.mass
        elastic = b * (rho ** (GAMMA - 1) / ((GAMMA - 1) * RHO0**GAMMA) + 1 / rho - GAMMA / ((GAMMA - 1) * RHO0))
        springs = wall_potential(self.x, self.y, self._boundary(self.t), self.consts.lj_r0, self.consts.lj_strength)
        return float(m * ((0.5 * (self.u**2 + self.v**2) + self.p.g * self.y + elastic).sum() + springs))

    def check_invariants(self):
        """The bounds checked at every output and sample step: particle count, energy not rising by more than
        energy_tolerance of the initial potential energy (recorded, not enforced, while a lifted gate does work
        on the water), no pair in the bulk closer than clumping_bound * dr, and (while the gate is closed) no particle on the
        wrong side of it. Worst values are kept in self.worst."""
        s = self.p.settings
        where = f"at step {self.step}, t = {self.t:.6g} s"
        if self._energy0 is None:
            self._energy0 = self.energy()
            self._potential0 = float(self.consts.mass * self.p.g * self.y.sum())
        rise = (self.energy() - self._energy0) / self._potential0
        if self._list_xy is None:
            self._build_list(self.x, self.y)
        gap, i = min_pair_distance(self.x, self.y, self._nbr, self._count, self._nnb, self.bulk_neighbours)
        gap /= self.dr
        w = self.worst
        w["energy_rise"] = max(w.get("energy_rise", -np.inf), rise)
        w["min_pair_over_dr"] = min(w.get("min_pair_over_dr", np.inf), gap)
        w["max_density_deviation"] = self.max_dev
        w["min_dt_over_first"] = self.dt_min / self.dt_first if self.dt_first else 1.0
        if self.x.size != self.body.size:
            raise RunFailed(f"particle count changed to {self.x.size} {where}")
        if rise > s.energy_tolerance and self.gate_mode != "lifting":  # a lifted gate does work on the water
            raise RunFailed(f"total energy rose by {rise:.3g} of the initial potential energy (bound "
                            f"{s.energy_tolerance}) {where}")
        if gap < s.clumping_bound:
            raise RunFailed(f"particles clump: particle {i} at ({self.x[i]:.4g}, {self.y[i]:.4g}) m has a "
                            f"neighbour {gap:.3g} dr away (bound {s.clumping_bound} dr) {where}")
        if self.gate_mode == "closed":
            self._check_gate_sides()

    def _check_gate_sides(self):
        """While the gate is closed, reservoir water stays upstream of it and tail water downstream."""
        wrong = np.nonzero((self.body == 0) == (self.x > self.p.geometry.gate_x))[0]
        if wrong.size:
            i = wrong[0]
            raise RunFailed(f"particle {i} passed through the closed gate to x = {self.x[i]:.4g} m at step "
                            f"{self.step}, t = {self.t:.6g} s")

    # --- phases ---------------------------------------------------------------------------------------------
    def settle(self) -> dict:
        """Relax with the gate closed until the RMS speed is below tol * sqrt(g h0), then zero the velocities.

        Velocities are damped as v <- v exp(-dt / tau) with tau = 2 h0 / c0 (an acoustic transit), which removes
        the start-up pressure waves of the hydrostatic lattice within a few transits."""
        geo, s = self.p.geometry, self.p.settings
        c_long = math.sqrt(self.p.g * geo.h0)
        t_max = s.settle_max_time or 3.0 * geo.h0 / c_long
        t_min = min(2.0 * geo.h0 / c_long, t_max)
        tau = 2.0 * geo.h0 / self.c0
        rms = 0.0
        while self.t < t_max:
            dt = self.advance(t_max)
            damping = math.exp(-dt / tau)
            self.u *= damping
            self.v *= damping
            rms = float(np.sqrt(np.mean(self.u**2 + self.v**2)))
            if self.t >= t_min and rms < s.settle_speed_tol * c_long:
                break
        self._check_gate_sides()
        info = {"settle_time_s": self.t, "settle_steps": self.step, "residual_rms_speed": rms,
                "residual_over_sqrt_gh0": rms / c_long}
        self.u[:] = 0.0
        self.v[:] = 0.0
        self.t, self.step, self.dt_first, self.dt_min = 0.0, 0, 0.0, math.inf
        return info

    def state_arrays(self) -> dict[str, np.ndarray]:
        return {"x": self.x, "y": self.y, "u": self.u, "v": self.v, "rho": self.rho, "body": self.body, "id": self.id}

    def pressure(self) -> np.ndarray:
        return self.consts.b * ((self.rho / RHO0) ** GAMMA - 1.0)


def simulate(problem: Problem, folder: Path, sampler: Callable[[float, dict], dict] | None = None,
             resume: bool = False, progress: bool = False) -> Result:
    """Run `problem`, writing frames and checkpoints under `folder`; never raises for a failed run."""
    s = problem.settings
    if s.threads:
        set_num_threads(min(s.threads, numba_config.NUMBA_NUM_THREADS))
    folder = Path(folder)
    frames_dir = folder / "frames"
    wall0 = time.perf_counter()
    solver = Solver(problem)
    stops = sorted(set(problem.output_times) | set(problem.sample_times) | {problem.end_time})
    samples: list = []
    frame_times: list[float] = []
    settle_info: dict = {}
    if resume:
        solver, samples, frame_times, settle_info = _restore(solver, folder / CHECKPOINT)
    else:
        if s.settle:
            settle_info = solver.settle()
        solver.start_activity()
    solver.set_gate("lifting" if problem.lift_speed is not None else "none")
    reason, status = "", "ok"
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=problem.end_time, initial=solver.t, unit="s(sim)", bar_format=(
            "{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}, {postfix}]"))
    last_ckpt = time.perf_counter()
    stop_index = sum(1 for t in stops if t <= solver.t)
    try:
        if solver.t == 0.0 and not resume:
            solver.check_invariants()  # the released state: the energy reference
            if 0.0 in problem.sample_times and sampler:
                samples.append((0.0, sampler(0.0, solver.state_arrays())))
        for t_stop in stops[stop_index:]:
            while solver.t < t_stop:
                # checkpoints only here, where every stop before t has been handled and t < t_stop
                if s.checkpoint_every_s and time.perf_counter() - last_ckpt > s.checkpoint_every_s:
                    _save(solver, folder / CHECKPOINT, samples, frame_times, settle_info)
                    last_ckpt = time.perf_counter()
                dt = solver.advance(t_stop)
                if bar is not None:
                    bar.update(dt)
                    active = f", active {solver.n_active / solver.x.size:.0%}" if solver.tracking else ""
                    bar.set_postfix_str(f"step {solver.step}, dt {dt:.2e} s{active}")
            solver.check_invariants()
            state = solver.state_arrays()
            if t_stop in problem.sample_times and sampler:
                samples.append((t_stop, sampler(t_stop, state)))
            if t_stop in problem.output_times:
                extra = {"active": solver.active} if solver.tracking else {}
                write_frame(frames_dir, len(frame_times), t_stop, {**state, "p": solver.pressure(), **extra}, s.vtk)
                frame_times.append(t_stop)
                if s.vtk:
                    write_pvd(frames_dir, frame_times)
    except RunFailed as exc:
        status, reason = "failed", str(exc)
    except KeyboardInterrupt:
        status, reason = "failed", f"interrupted at t = {solver.t:.6g} s (resume with --resume)"
    finally:
        if bar is not None:
            bar.close()
    if status == "ok":  # an interrupted or failed run keeps its last periodic checkpoint
        _save(solver, folder / CHECKPOINT, samples, frame_times, settle_info)
    return Result(status=status, reason=reason, t=solver.t, steps=solver.step, particles=solver.x.size,
                  dt_first=solver.dt_first,
                  dt_min=solver.dt_min if math.isfinite(solver.dt_min) else solver.dt_first,
                  dt_mode="fixed" if s.dt > 0 else "adaptive", c0=solver.c0, samples=samples,
                  frames=[str(frames_dir / f"frame_{i:04d}.npz") for i in range(len(frame_times))],
                  settle=settle_info, max_density_deviation=solver.max_dev, worst=dict(solver.worst),
                  interactions=solver.interactions,
                  represented=solver.represented, wall_s=time.perf_counter() - wall0,
                  activity=_activity_summary(solver))


def _activity_summary(solver: Solver) -> dict:
    """The active share at the end and over all steps (particle-steps computed / particle-steps of all)."""
    if not solver.tracking:
        return {}
    n = solver.x.size
    return {"active_share_end": solver.n_active / n, "active_particle_steps": solver.active_steps,
            "active_share_of_steps": solver.active_steps / (n * solver.step) if solver.step else 1.0}


def _save(solver: Solver, path: Path, samples, frame_times, settle_info):
    arrays = {f"state_{k}": v for k, v in solver.state_arrays().items()}
    if solver._list_xy is not None:  # where the Verlet list was built: resuming rebuilds the same list
        arrays["list_x"], arrays["list_y"] = solver._list_xy
    arrays.update(scalars=np.array([solver.t, solver.step, solver.dt_first, solver.dt_min, solver.interactions,
                                    solver.max_dev, solver.active_steps, solver._reach, solver._step_length],
                                   dtype=float),
                  active=solver.active,
                  frame_times=np.array(frame_times, dtype=float),
                  energy0=np.array([np.nan if solver._energy0 is None else solver._energy0, solver._potential0]),
                  worst=np.array([solver.worst.get(k, np.nan) for k in WORST_KEYS]),
                  settle=np.array([settle_info.get(k, np.nan) for k in SETTLE_KEYS]),
                  sample_times=np.array([t for t, _ in samples], dtype=float))
    for i, (_, data) in enumerate(samples):
        for k, v in data.items():
            arrays[f"sample_{i}_{k}"] = np.asarray(v)
    save_checkpoint(path, arrays)


WORST_KEYS = ("energy_rise", "min_pair_over_dr", "max_density_deviation", "min_dt_over_first")
SETTLE_KEYS = ("settle_time_s", "settle_steps", "residual_rms_speed", "residual_over_sqrt_gh0")


def _restore(solver: Solver, path: Path):
    data = load_checkpoint(path)
    for k in ("x", "y", "u", "v", "rho", "body", "id"):
        arr = data[f"state_{k}"]
        if arr.shape != getattr(solver, k).shape:
            raise CheckpointError(f"{path}: holds {arr.size} particles, the problem has {getattr(solver, k).size}")
        setattr(solver, k, arr.copy())
    solver.active = data["active"].copy()
    solver.n_active = int(np.count_nonzero(solver.active))
    if "list_x" in data:
        solver._build_list(data["list_x"], data["list_y"])
    if solver.tracking:
        if not solver.active[:solver.n_active].all():
            raise CheckpointError(f"{path}: its active particles are not stored first (an older layout); "
                                  "start the run again without --resume")
        solver._still_in_half()
        solver._count_still()
    t, step, dt_first, dt_min, inter, max_dev, active_steps, *lists = data["scalars"]
    solver._reach, solver._step_length = (float(lists[0]), float(lists[1])) if lists else (math.inf, 0.0)  # older: none
    solver.active_steps = int(active_steps)
    solver.t, solver.step, solver.dt_first, solver.dt_min = float(t), int(step), float(dt_first), float(dt_min)
    solver.interactions, solver.max_dev = int(inter), float(max_dev)
    settle = {k: float(v) for k, v in zip(SETTLE_KEYS, data["settle"]) if np.isfinite(v)}
    if np.isfinite(data["energy0"][0]):
        solver._energy0, solver._potential0 = float(data["energy0"][0]), float(data["energy0"][1])
    solver.worst = {k: float(v) for k, v in zip(WORST_KEYS, data["worst"]) if np.isfinite(v)}
    samples = []
    for i, ts in enumerate(data["sample_times"]):
        prefix = f"sample_{i}_"
        samples.append((float(ts), {k[len(prefix):]: v for k, v in data.items() if k.startswith(prefix)}))
    return solver, samples, [float(t) for t in data["frame_times"]], settle
