"""The CUDA backend's solver: the CPU solver's run, with the particles and the step on the device.

`CudaSolver` is a `sph.solver.Solver` whose state lives on the GPU between outputs: the step (`advance`), the
Shepard filter and the cell list (`DeviceLists`) run there, and the host copy of the particles is refreshed only
where the host reads it (the invariants at output and sample steps, frames, pressure, checkpoints, a failed
guard's message). Everything else is the CPU solver's own: the time step rule, the guards' bounds and messages,
the recorder's frames, samples and checkpoints (the same file: a checkpoint of either backend resumes on either).

The step is the CPU's, step for step; the list upkeep is the CPU's with one difference: a list is judged stale by
twice the largest displacement since it was built (Verlet 1967) and the carried bound, not by the CPU's
cell-by-cell refinement (`sph.neighbours.relative_reach`), so the device reorders its particles at other steps.
The sums of a particle's pairs run in another order (the CPU's vectorized loop sums four lanes), so the two
backends agree to rounding, not bit for bit (tests/test_sph_cuda.py states by how much).
"""
from __future__ import annotations

import math

import numpy as np
from numba import cuda

from sph.config import backend_refusals
from sph.cuda import kernels as k
from sph.lists import SKIN
from sph.neighbours import CellGrid
from sph.problem import RHO0, Problem, RunFailed
from sph.solver import Solver
from sph.terms import wall_frames

FIELDS = ("x", "y", "u", "v", "rho", "body", "id", "nnb")  # the particle arrays the device holds


class DeviceLists:
    """The cell list on the device: each particle's cell (cell), the cell starts (start) and the particles in cell
    order (order) as they were binned at the positions origin(), with what is known of the motion since, as
    `sph.lists.NeighbourLists` keeps it: `moved` (the largest displacement; None: not known), `reach` (a bound on
    the relative displacement of neighbours) and `step_length`. Cells are of side (2 + SKIN) h, so the three
    cell ranges around a particle hold every pair within 2h while the bound stays below the skin."""

    def __init__(self, grid: CellGrid, n: int, h: float):
        self.grid, self.h = grid, h
        self.cell = cuda.device_array(n, np.int64)
        self.spare_cell = cuda.device_array(n, np.int64)  # for the reordering
        self.start = cuda.device_array(grid.ncells + 1, np.int64)
        self.order = cuda.device_array(n, np.int64)
        self._count = cuda.device_array(grid.ncells, np.int64)
        self._taken = cuda.device_array(grid.ncells, np.int64)
        self._x0 = cuda.device_array(n)
        self._y0 = cuda.device_array(n)
        self.built = False
        self.moved: float | None = None
        self.reach = math.inf
        self.step_length = 0.0

    def build(self, x, y, red, redi):
        """The list at (x, y): `bin`, with (x, y) as its origin."""
        self.bin(x, y, red, redi)
        self.set_origin(x, y)

    def bin(self, x, y, red, redi):
        """Sort the particles at (x, y) into the cells (`sph.cuda.kernels.bin_cells` ... `sort_cells`); fails the
        run naming the first particle outside the grid, as `NeighbourLists.bin` does."""
        g, n = self.grid, x.shape[0]
        k.fill[k.blocks(g.ncells), k.BLOCK](self._count, 0)
        k.fill[k.blocks(g.ncells), k.BLOCK](self._taken, 0)
        k.reset[1, k.BLOCK](red, redi, n)
        k.bin_cells[k.blocks(n), k.BLOCK](x, y, g.x0, g.y0, 1.0 / g.size, g.ncx, g.ncy, self.cell, self._count, redi)
        out = int(redi[k.I_OUT])
        if out < n:
            raise RunFailed(f"particle {out} left the tank at ({float(x[out]):.4g}, {float(y[out]):.4g}) m")
        k.scan_cells[1, k.SCAN](self._count, self.start)
        k.place[k.blocks(n), k.BLOCK](self.cell, self.start, self._taken, self.order)
        k.sort_cells[k.blocks(g.ncells), k.BLOCK](self.start, self.order)

    def set_origin(self, x, y):
        self._x0.copy_to_device(x)
        self._y0.copy_to_device(y)
        self.built = True

    def origin(self):
        return self._x0, self._y0

    def bound(self, moved: float | None, reach: float, spare: float = 0.0) -> float:
        """A bound on how far two particles that may be neighbours have moved relative to each other since the
        list was built, at least `spare` below the skin, or inf when there is none and the list must be rebuilt:
        min(2 moved, reach) (`moved` None: measured first by the caller, `CudaSolver._moved`)."""
        if not self.built or moved is None:
            return math.inf
        bound = min(2.0 * moved, reach)
        return bound if bound < SKIN * self.h - spare else math.inf

    def checkpoint_arrays(self) -> dict:
        """Where the list was built and its bound, under the keys of `NeighbourLists.checkpoint_arrays`."""
        where = {"list_x": self._x0.copy_to_host(), "list_y": self._y0.copy_to_host()} if self.built else {}
        return {**where, "reach": self.reach, "step_length": self.step_length}


class CudaSolver(Solver):
    """One run on the GPU (`sph.backend = "cuda"`): the CPU solver's parts, with the particles and the step on the
    device (module docstring)."""

    def __init__(self, problem: Problem):
        refused = backend_refusals(problem.settings)
        if refused:
            raise ValueError("; ".join(f"{key} = {value}: {why}" for key, value, why in refused))
        if not cuda.is_available():
            raise RuntimeError("sph.backend = 'cuda' needs an NVIDIA GPU with its driver (none is available here: "
                               "use sph.backend = 'cpu', or NUMBA_ENABLE_CUDASIM=1 for numba's slow simulator)")
        self.red = cuda.device_array(8)  # the reductions' slots (`sph.cuda.kernels`), before the pair count is set
        self.redi = cuda.to_device(np.zeros(4, np.int64))
        self._red_host = cuda.pinned_array(8)  # page-locked: read three times a step
        self._redi_host = cuda.pinned_array(4, np.int64)
        super().__init__(problem)
        st, n = self.state, self.state.size
        self.rates_kernel = k.make_rates(self.switches)
        self.d = {name: cuda.to_device(getattr(st, name)) for name in FIELDS}
        self._spare = {name: cuda.device_array_like(a) for name, a in self.d.items()}  # for the reordering
        self.half = tuple(cuda.device_array(n) for _ in range(5))
        self.buf = {name: cuda.device_array(n) for name in ("ax", "ay", "drho", "xu", "xv")}
        self._best = cuda.device_array(n)
        self._walls = np.empty((0, 4))
        self._frames = cuda.to_device(np.zeros((0, 9)))
        self.lists = DeviceLists(self.lists.grid, n, self.h)  # the host list is not used
        self._host_fresh = True  # the host copy of the particles is the device's

    # --- host and device copies -----------------------------------------------------------------------------
    def pull(self):
        """The device's particles into the host state (where the host reads them)."""
        if not self._host_fresh:
            for name in FIELDS:
                self.d[name].copy_to_host(getattr(self.state, name))
            self._host_fresh = True

    def push(self):
        """The host state onto the device (after a restore)."""
        for name in FIELDS:
            self.d[name].copy_to_device(getattr(self.state, name))
        self._host_fresh = True

    @property
    def interactions(self) -> int:
        """Pairs within 2h, summed over particles and force evaluations (counted on the device)."""
        return self._pairs0 + int(self.redi.copy_to_host()[k.I_PAIRS])

    @interactions.setter
    def interactions(self, value: int):
        self._pairs0 = value
        k.fill[1, k.BLOCK](self.redi, 0)

    # --- the parts of a step --------------------------------------------------------------------------------
    def _reduced(self) -> tuple[np.ndarray, np.ndarray]:
        """The reductions' slots, read back (the arrays are reused: read them before the next call)."""
        return self.red.copy_to_host(self._red_host), self.redi.copy_to_host(self._redi_host)

    def _reset(self):
        k.reset[1, k.BLOCK](self.red, self.redi, self.state.size)

    def _wall_frames(self, walls: np.ndarray):
        """The walls as `sph.terms.wall_frames` on the device, copied again only when they moved (a lifted gate)."""
        if not np.array_equal(walls, self._walls):
            self._walls = walls.copy()
            self._frames = cuda.to_device(wall_frames(walls, self.consts.lj_r0))
        return self._frames

    def _rates(self, x, y, u, v, rho, walls):
        """The rates kernel at a state, into the buffers, with max |a|^2 and max |mu_ij| into their slots."""
        lists, b, n = self.lists, self.buf, self.state.size
        self.rates_kernel[k.blocks(n), k.BLOCK](x, y, u, v, rho, lists.cell, lists.start, lists.order,
                                                lists.grid.ncx, self._wall_frames(walls), self.consts, b["ax"],
                                                b["ay"], b["drho"], b["xu"], b["xv"], self.d["nnb"], self.red,
                                                self.redi)

    def _reorder(self):
        """Bin the particles and reorder them into cell order on the device (`NeighbourLists.reorder`); the list
        is then built where they are."""
        d, spare, lists, n = self.d, self._spare, self.lists, self.state.size
        lists.bin(d["x"], d["y"], self.red, self.redi)
        k.take[k.blocks(n), k.BLOCK](lists.order, *(d[f] for f in FIELDS), lists.cell, *(spare[f] for f in FIELDS),
                                     lists.spare_cell)
        self.d, self._spare = spare, d
        lists.cell, lists.spare_cell = lists.spare_cell, lists.cell
        lists.set_origin(spare["x"], spare["y"])
        lists.moved, lists.reach = 0.0, 0.0

    def _moved(self) -> float:
        """The largest displacement since the list was built (the list's `moved`, measured where not known)."""
        lists = self.lists
        if lists.moved is None and lists.built:
            self._reset()
            k.displacement[k.blocks(self.state.size), k.BLOCK](self.d["x"], self.d["y"], *lists.origin(), self.red,
                                                                     self.redi)
            lists.moved = math.sqrt(self._reduced()[0][k.F_MOVED])
        return lists.moved

    def _judge(self, first: int, dev: float):
        """The guards' judgement (`Guards.judge`) of a device verdict: first bad particle (n: none) and deviation."""
        n = self.state.size
        if first < n:
            self.pull()
        self.guards.judge(first if first < n else -1, dev)

    # --- the step -------------------------------------------------------------------------------------------
    def advance(self, t_stop: float) -> float:
        """One predictor-corrector step on the device, as `Solver.advance`: a list that would not last through
        the step reorders the particles first, one stale at the half step is rebuilt in place."""
        lists, clock, d, n = self.lists, self.time, self.d, self.state.size
        reach = lists.bound(self._moved(), lists.reach, 2.0 * lists.step_length)
        if reach == math.inf:
            self._reorder()
            d, reach = self.d, 0.0
        self._host_fresh = False
        self._reset()  # the slots of every phase of the step
        self._rates(d["x"], d["y"], d["u"], d["v"], d["rho"], self.boundary(clock.t))
        red, _ = self._reduced()
        dt_raw = clock.limited(float(red[k.F_A2]), float(red[k.F_MU]))
        lands = dt_raw >= t_stop - clock.t
        dt = t_stop - clock.t if lands else dt_raw
        hd = 0.5 * dt
        b, half = self.buf, self.half
        k.predict[k.blocks(n), k.BLOCK](d["x"], d["y"], d["u"], d["v"], d["rho"], b["xu"], b["xv"], b["ax"], b["ay"],
                                        b["drho"], hd, *half, *lists.origin(), self.red, self.redi)
        red, _ = self._reduced()
        moved, step_h = math.sqrt(red[k.F_HMOVED]), math.sqrt(red[k.F_HSTEP])
        reach_h = lists.bound(moved, reach + 2.0 * step_h)
        if reach_h == math.inf:  # rebuilt in place at the half step: the old list's bound no longer applies
            lists.build(half[0], half[1], self.red, self.redi)  # (the slots reset)
            reach, reach_h = math.inf, 0.0
        self._rates(*half, self.boundary(clock.t + hd))
        k.correct[k.blocks(n), k.BLOCK](d["x"], d["y"], d["u"], d["v"], d["rho"], b["xu"], b["xv"], b["ax"], b["ay"],
                                        b["drho"], hd, *lists.origin(), RHO0, self.problem.settings.density_bound,
                                        self.problem.geometry.length, d["nnb"], self.guards.bulk, self.red, self.redi)
        red, redi = self._reduced()
        step = math.sqrt(red[k.F_STEP])
        lists.moved = math.sqrt(red[k.F_MOVED])
        lists.reach = min(reach + 2.0 * step, reach_h + 2.0 * (step_h + step))
        lists.step_length = step
        first, dev = int(redi[k.I_FIRST]), float(red[k.F_DEV])
        clock.step += 1
        self.activity.active_steps += n
        every = self.problem.settings.shepard_every
        if every and clock.step % every == 0:
            first, dev = self._shepard()
        clock.t = t_stop if lands else clock.t + dt
        self._judge(first, dev)
        return dt

    def _shepard(self) -> tuple[int, float]:
        """The Shepard filter on the device (`sph.cuda.kernels.shepard`) and the guards' verdict on it (first bad
        particle, n for none, and the largest bulk deviation)."""
        lists, n = self.lists, self.state.size
        lists.reach = lists.bound(lists.moved, lists.reach)
        if lists.reach == math.inf:
            self._reorder()
        d, out = self.d, self.buf["drho"]  # free until the next evaluation
        k.shepard[k.blocks(n), k.BLOCK](d["x"], d["y"], d["rho"], lists.cell, lists.start, lists.order,
                                        lists.grid.ncx, self.h, self.consts.mass, out)
        d["rho"], self.buf["drho"] = out, d["rho"]
        self._reset()
        k.judge[k.blocks(n), k.BLOCK](d["x"], d["y"], d["u"], d["v"], d["rho"], RHO0,
                                      self.problem.settings.density_bound, self.problem.geometry.length, d["nnb"],
                                      self.guards.bulk, self.red, self.redi)
        red, redi = self._reduced()
        return int(redi[k.I_FIRST]), float(red[k.F_DEV])

    def check_invariants(self):
        """The guards' bounds at an output or sample step (`Guards.check_invariants`) on the host copy, with the
        closest bulk pair found on the device (`sph.cuda.kernels.closest`)."""
        lists, clock, d, n = self.lists, self.time, self.d, self.state.size
        self.pull()
        if not lists.built:  # as `Solver.check_invariants`: built where the particles are, not reordered
            lists.build(d["x"], d["y"], self.red, self.redi)
            lists.moved = 0.0
        k.closest[k.blocks(n), k.BLOCK](d["x"], d["y"], lists.cell, lists.start, lists.order, lists.grid.ncx,
                                        d["nnb"], self.guards.bulk, self._best)
        best = self._best.copy_to_host()
        i = int(np.argmin(best))
        self.guards.check_invariants(self.boundary(clock.t), (math.sqrt(best[i]), i), self.gate_mode, clock.dt_min,
                                     clock.dt_first)

    def pressure(self) -> np.ndarray:
        self.pull()
        return super().pressure()

    # --- checkpoints ----------------------------------------------------------------------------------------
    def checkpoint_arrays(self) -> dict:
        self.pull()
        return super().checkpoint_arrays()

    def restore(self, data: dict):
        """A checkpoint of either backend (`Solver.restore`): the particles onto the device, and the list binned
        where it was built, so that the run goes on as it would have."""
        self.state.restore(data, False)
        self.push()
        if "list_x" in data:
            lists = self.lists
            lists.build(cuda.to_device(data["list_x"]), cuda.to_device(data["list_y"]), self.red, self.redi)
            lists.moved = None
        self.lists.reach = float(data.get("reach", math.inf))
        self.lists.step_length = float(data.get("step_length", 0.0))
        for part in (self.time, self.guards, self.activity):
            part.restore(data)
        self.interactions = int(data["interactions"])
