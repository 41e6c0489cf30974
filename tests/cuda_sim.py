"""The CUDA backend against the CPU backend on numba's CUDA simulator: run by tests/test_sph_cuda.py in a process of
its own with NUMBA_ENABLE_CUDASIM=1 (the simulator must be chosen before numba.cuda is first imported, and a
process that chose it cannot reach a real GPU), printing one JSON line of measured differences for the tests to
judge. The simulator runs every CUDA thread as a Python thread, so the cases are tiny: 60 to 80 particles, about
ten steps."""
from __future__ import annotations

import json
import os

import numpy as np

assert os.environ.get("NUMBA_ENABLE_CUDASIM") == "1", "run with NUMBA_ENABLE_CUDASIM=1"

from sph.config import SPHSettings  # noqa: E402
from sph.geometry import Geometry  # noqa: E402
from sph.neighbours import bin_particles  # noqa: E402
from sph.problem import Problem, RunFailed  # noqa: E402
from sph.simulate import make_solver  # noqa: E402

FIELDS = ("x", "y", "u", "v", "rho")
# name: (geometry, settings, gate lift speed (None: released at once), steps)
CASES = {
    "collapse": (Geometry(0.5, 0.4, 0.15, 0.3, 0.0), {"dr": 0.025, "shepard_every": 5}, None, 10),
    "wet bed, lifted gate": (Geometry(0.6, 0.4, 0.2, 0.2, 0.05),
                             {"dr": 0.025, "dt": 2e-4, "alpha": 0.1, "density_diffusion": 0.1, "tensile": False,
                              "xsph_eps": 0.0, "pairing_fix": False, "shepard_every": 3}, 2.0, 6),
}


def solver(geo, backend, overrides, lift):
    s = SPHSettings(vtk=False, backend=backend, **overrides)
    sol = make_solver(Problem(geo, s, 1.0, (1.0,), lift_speed=lift))
    sol.set_gate("lifting" if lift else "none")
    return sol


def by_id(sol) -> dict[str, np.ndarray]:
    if hasattr(sol, "pull"):
        sol.pull()
    st = sol.state
    o = np.argsort(st.id)
    return {k: getattr(st, k)[o].copy() for k in FIELDS}


def steps(sol, count):
    for _ in range(count):
        sol.advance(1.0)


def compare(a: dict, b: dict) -> dict[str, float]:
    """The largest difference of each field."""
    return {k: float(np.abs(a[k] - b[k]).max()) for k in FIELDS}


def case(name) -> dict:
    """Both backends over the same steps: their largest differences, step counts, times, pair counts and worst
    bounds; a CUDA run resumed from its own checkpoint halfway (bit-identical?) and a CPU run resumed from it."""
    geo, overrides, lift, n = CASES[name]
    runs = {}
    ckpt = None
    for backend in ("cpu", "cuda"):
        sol = solver(geo, backend, overrides, lift)
        sol.check_invariants()
        steps(sol, n // 2)
        if backend == "cuda":
            ckpt = {k: np.copy(v) for k, v in sol.checkpoint_arrays().items()}  # the host arrays change on
        steps(sol, n - n // 2)
        sol.check_invariants()
        runs[backend] = sol
    cpu, gpu = runs["cpu"], runs["cuda"]
    final = {b: by_id(s) for b, s in runs.items()}
    resumed = {}
    for backend in ("cuda", "cpu"):
        sol = solver(geo, backend, overrides, lift)
        sol.restore(ckpt)
        steps(sol, n - n // 2)
        resumed[backend] = by_id(sol)
    return {"particles": cpu.state.size, "dr": cpu.dr, "steps": [cpu.time.step, gpu.time.step],
            "t": [cpu.time.t, gpu.time.t], "interactions": [cpu.interactions, gpu.interactions],
            "worst": [cpu.guards.worst, gpu.guards.worst], "diff": compare(final["cpu"], final["cuda"]),
            "resumed_cuda_diff": compare(resumed["cuda"], final["cuda"]),
            "resumed_cpu_diff": compare(resumed["cpu"], final["cpu"])}


def cell_list() -> dict:
    """The device's cell list of particles at random against `sph.neighbours.bin_particles`, the reordering into
    that order, and the run failure for a particle outside the grid."""
    from numba import cuda

    sol = solver(Geometry(0.5, 0.4, 0.15, 0.3, 0.0), "cuda", {"dr": 0.025}, None)
    rng = np.random.default_rng(3)
    n, g = sol.state.size, sol.lists.grid
    x = rng.uniform(0.0, 0.5, n)
    y = rng.uniform(0.0, 0.4, n)
    cell, start, order = np.empty(n, np.int64), np.empty(g.ncells + 1, np.int64), np.empty(n, np.int64)
    bin_particles(x, y, g.x0, g.y0, 1.0 / g.size, g.ncx, g.ncy, cell, start, order)
    lists = sol.lists
    lists.bin(cuda.to_device(x), cuda.to_device(y), sol.red, sol.redi)
    out = {"start_equal": bool((lists.start.copy_to_host() == start).all()),
           "order_equal": bool((lists.order.copy_to_host() == order).all()),
           "cell_equal": bool((lists.cell.copy_to_host() == cell).all())}
    # the reordering: the particles in the CPU's cell order, and the order the identity after it
    sol.state.x[:], sol.state.y[:] = x, y
    sol.push()
    sol._reorder()
    before = {"x": x.copy(), "y": y.copy(), "id": sol.state.id.copy()}
    sol._host_fresh = False
    sol.pull()
    out["reordered"] = bool(all((getattr(sol.state, f) == before[f][order]).all() for f in before)
                            and (lists.order.copy_to_host() == np.arange(n)).all()
                            and (lists.cell.copy_to_host() == cell[order]).all())
    x[7] = -1.0
    try:
        lists.bin(cuda.to_device(x), cuda.to_device(y), sol.red, sol.redi)
        out["outside"] = ""
    except RunFailed as exc:
        out["outside"] = str(exc)
    return out


def guard() -> dict:
    """The message of a run whose density guard fails at the first step, on each backend."""
    out = {}
    for backend in ("cpu", "cuda"):
        sol = solver(Geometry(0.5, 0.4, 0.15, 0.3, 0.0), backend, {"dr": 0.025, "density_bound": 1e-5}, None)
        try:
            steps(sol, 1)
            out[backend] = ""
        except RunFailed as exc:
            out[backend] = str(exc)
    return out


if __name__ == "__main__":
    result = {"cells": cell_list(), "guard": guard(), **{name: case(name) for name in CASES}}
    print(json.dumps(result, default=float))
