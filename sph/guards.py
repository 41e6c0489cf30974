"""The guards: per-particle verdicts after every step, and the bounds checked at every output and sample step
(energy, clumping, particle count, the sides of a closed gate). A broken guard fails the run (`RunFailed`)
naming the value, the particle and the step."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import njit, prange

from sph.config import SPHSettings
from sph.problem import RHO0, Problem, RunFailed
from sph.scheme import Constants
from sph.state import State
from sph.terms import GAMMA, wall_frames, wall_offset

WORST_KEYS = ("energy_rise", "min_pair_over_dr", "max_density_deviation", "min_dt_over_first", "min_wall_gap_over_dr")


@njit(inline="always", cache=True)
def _verdict(x, y, u, v, rho, rho0, bound, length, bulk):
    """The guards on one particle: kind 0 good, 1 not finite, 2 outside the tank, 3 density beyond the bound
    (checked only for a particle in the bulk: a splash particle with a truncated kernel has no material density
    to check); and its |rho/rho0 - 1| (0 outside the bulk or when not finite). The CUDA backend compiles it for the
    device too (hence math.isfinite: numba-cuda has no np.isfinite)."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(u) and math.isfinite(v) and math.isfinite(rho)):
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


class Guards:
    """The guards of one run on its particles `state`, with the worst value of each bound (`worst`), the largest
    bulk density deviation (`max_dev`) and the energy reference. `where()` names the step in messages; `bulk` is
    the neighbour count from which a particle is in the bulk."""

    def __init__(self, problem: Problem, state: State, consts: Constants, dr: float, bulk: int,
                 where: Callable[[], str]):
        self.settings: SPHSettings = problem.settings
        self.geometry, self.g = problem.geometry, problem.g
        self.state, self.consts, self.dr, self.bulk, self.where = state, consts, dr, bulk, where
        self.worst: dict = {}
        self.max_dev = 0.0
        self._energy0: float | None = None
        self._potential0 = np.nan

    def args(self) -> tuple:
        """The guards' bounds and neighbour counts, as `_first_bad` and `sph.integrate._correct` take them."""
        st = self.state
        return RHO0, self.settings.density_bound, self.geometry.length, st.nnb[:st.n_active], self.bulk

    def first_bad(self) -> tuple[int, float]:
        st = self.state
        return _first_bad(*st.own(st.x, st.y, st.u, st.v, st.rho), *self.args())

    def judge(self, i: int, dev: float):
        """Fail the run naming the particle, the value and the step, where the guards found particle i bad (i >= 0);
        else record the largest bulk density deviation dev."""
        st, s = self.state, self.settings
        if i >= 0:
            kind, _ = _verdict(st.x[i], st.y[i], st.u[i], st.v[i], st.rho[i], RHO0, s.density_bound,
                               self.geometry.length, st.nnb[i] >= self.bulk)
            where = self.where()
            if kind == 1:
                raise RunFailed(f"particle {i} has a non-finite value {where}")
            if kind == 2:
                raise RunFailed(f"particle {i} left the tank at ({st.x[i]:.4g}, {st.y[i]:.4g}) m {where}")
            raise RunFailed(f"particle {i} at ({st.x[i]:.6g}, {st.y[i]:.4g}) m: density {st.rho[i]:.6g} kg/m3 is "
                            f"beyond rho0 (1 +/- {s.density_bound}) {where}")
        self.max_dev = max(self.max_dev, dev)

    def energy(self, walls: np.ndarray) -> float:
        """Kinetic + gravitational + Tait elastic + wall spring energy, sum m (|v|^2/2 + g y + e(rho) + phi),
        with e(rho) = integral of P/rho^2 d rho from rho0 and phi the Lennard-Jones potential of each wall."""
        st, c = self.state, self.consts
        b, rho, m = c.b, st.rho, c.mass
        elastic = b * (rho ** (GAMMA - 1) / ((GAMMA - 1) * RHO0**GAMMA) + 1 / rho - GAMMA / ((GAMMA - 1) * RHO0))
        springs = wall_potential(st.x, st.y, walls, c.lj_r0, c.lj_strength)
        return float(m * ((0.5 * (st.u**2 + st.v**2) + self.g * st.y + elastic).sum() + springs))

    def check_invariants(self, walls: np.ndarray, closest: tuple[float, int], gate_mode: str, dt_min: float,
                         dt_first: float):
        """The bounds checked at every output and sample step (and the closest approach of a particle to the bed or an
        end wall, recorded): particle count, energy not rising by more than
        energy_tolerance of the initial potential energy (recorded, not enforced, while a lifted gate does work
        on the water), no pair in the bulk closer than clumping_bound * dr (`closest`: the smallest distance and
        its particle, as `min_pair_distance` gives them), and (while the gate is closed) no particle on the wrong
        side of it. Worst values are kept in self.worst."""
        st, s = self.state, self.settings
        where = self.where()
        if self._energy0 is None:
            self._energy0 = self.energy(walls)
            self._potential0 = float(self.consts.mass * self.g * st.y.sum())
        rise = (self.energy(walls) - self._energy0) / self._potential0
        gap, i = closest
        gap /= self.dr
        w = self.worst
        w["energy_rise"] = max(w.get("energy_rise", -np.inf), rise)
        w["min_pair_over_dr"] = min(w.get("min_pair_over_dr", np.inf), gap)
        w["max_density_deviation"] = self.max_dev
        w["min_dt_over_first"] = dt_min / dt_first if dt_first else 1.0
        wall_gap = min(float(st.x.min()), self.geometry.length - float(st.x.max()), float(st.y.min())) / self.dr
        w["min_wall_gap_over_dr"] = min(w.get("min_wall_gap_over_dr", np.inf), wall_gap)
        if st.x.size != st.body.size:
            raise RunFailed(f"particle count changed to {st.x.size} {where}")
        if rise > s.energy_tolerance and gate_mode != "lifting":  # a lifted gate does work on the water
            raise RunFailed(f"total energy rose by {rise:.3g} of the initial potential energy (bound "
                            f"{s.energy_tolerance}) {where}")
        if gap < s.clumping_bound:
            raise RunFailed(f"particles clump: particle {i} at ({st.x[i]:.4g}, {st.y[i]:.4g}) m has a "
                            f"neighbour {gap:.3g} dr away (bound {s.clumping_bound} dr) {where}")
        if gate_mode == "closed":
            self.check_gate_sides()

    def check_gate_sides(self):
        """While the gate is closed, reservoir water stays upstream of it and tail water downstream."""
        st = self.state
        wrong = np.nonzero((st.body == 0) == (st.x > self.geometry.gate_x))[0]
        if wrong.size:
            i = wrong[0]
            raise RunFailed(f"particle {i} passed through the closed gate to x = {st.x[i]:.4g} m {self.where()}")

    def checkpoint_arrays(self) -> dict:
        return {"max_dev": self.max_dev,
                "energy0": np.array([np.nan if self._energy0 is None else self._energy0, self._potential0]),
                "worst": np.array([self.worst.get(k, np.nan) for k in WORST_KEYS])}

    def restore(self, data: dict):
        self.max_dev = float(data["max_dev"])
        if np.isfinite(data["energy0"][0]):
            self._energy0, self._potential0 = float(data["energy0"][0]), float(data["energy0"][1])
        self.worst = {k: float(v) for k, v in zip(WORST_KEYS, data["worst"]) if np.isfinite(v)}
