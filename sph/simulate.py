"""The run loop: initial state, optional settling, release, steps to every output and sample time, frames,
samples, checkpoints and resume. The step itself is `sph.solver.Solver.advance`."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from numba import config as numba_config, set_num_threads

from sph.problem import RHO0, Problem, Resolution, RunFailed, fingerprint, resolution
from sph.problem import stops as problem_stops
from sph.output import CheckpointError
from sph.record import Recorder
from sph.solver import Solver

__all__ = ["RHO0", "CheckpointError", "Problem", "Resolution", "RunFailed", "SimulationResult", "Solver",
           "check_resume", "make_solver", "resolution", "simulate"]


@dataclass
class SimulationResult:
    """What `simulate` returns: the outcome, the resolution it used, its time steps and measurements."""
    status: str  # "ok" or "failed"
    reason: str
    t: float
    steps: int
    particles: int
    dt_first: float
    dt_min: float
    dt_mode: str
    c0: float
    dr: float  # the resolution used (`sph.problem.Resolution`): particle spacing, m
    h: float  # smoothing length, m
    particle_mass: float  # kg per m of span: rho0 dr^2
    samples: list = field(default_factory=list)  # (t, dict of arrays) from the sampler
    frames: list = field(default_factory=list)
    settle: dict = field(default_factory=dict)
    max_density_deviation: float = 0.0
    worst: dict = field(default_factory=dict)  # worst value of each stability bound over the output steps
    interactions: int = 0  # pairs within 2h, summed over particles and force evaluations
    represented: dict = field(default_factory=dict)
    wall_s: float = 0.0  # of this segment (the whole run, unless it was resumed)
    earlier_wall_s: float = 0.0  # of a resumed run's earlier segments, up to the checkpoint it resumed from
    earlier_cpu_s: float = 0.0  # their CPU seconds
    segments: int = 1  # 1, plus one per resume
    resumed_at: list = field(default_factory=list)  # the simulated times at which it resumed
    activity: dict = field(default_factory=dict)  # with activity tracking: the active share at the end and of all steps


def simulate(problem: Problem, folder: Path, sampler: Callable[[float, dict], dict] | None = None,
             resume: bool = False, progress: bool = False) -> SimulationResult:
    """Run `problem`, writing frames and checkpoints under `folder`; never raises for a failed run."""
    s = problem.settings
    if s.threads:
        set_num_threads(min(s.threads, numba_config.NUMBA_NUM_THREADS))
    solver = make_solver(problem)
    record = Recorder(folder, s.vtk, fingerprint(problem), problem_stops(problem))
    if resume:
        record.restore(solver)
    else:
        if s.settle:
            record.settle = solver.settle()
        solver.start_activity()
    solver.set_gate("lifting" if problem.lift_speed is not None else "none")
    try:
        status, reason = "ok", ""
        _run(solver, record, sampler, resume, progress)
    except RunFailed as exc:
        status, reason = "failed", str(exc)
    except KeyboardInterrupt:
        status, reason = "failed", f"interrupted at t = {solver.time.t:.6g} s (resume with --resume)"
    if status == "ok":  # an interrupted or failed run keeps its last periodic checkpoint
        record.save(solver)
    clock, res = solver.time, solver.resolution
    return SimulationResult(
        status=status, reason=reason, t=clock.t, steps=clock.step, particles=solver.state.size,
        dt_first=clock.dt_first, dt_min=clock.dt_min if math.isfinite(clock.dt_min) else clock.dt_first,
        dt_mode="fixed" if s.dt > 0 else "adaptive", c0=solver.c0, dr=res.dr, h=res.h,
        particle_mass=res.particle_mass, samples=record.samples, frames=record.frame_paths(), settle=record.settle,
        max_density_deviation=solver.guards.max_dev, worst=dict(solver.guards.worst),
        interactions=solver.interactions, represented=solver.represented,
        wall_s=time.perf_counter() - record.clock.wall0, earlier_wall_s=record.earlier.wall_s,
        earlier_cpu_s=record.earlier.cpu_s, segments=record.earlier.count + 1, resumed_at=record.earlier.resumed_at,
        activity=solver.activity.summary(clock.step))


def make_solver(problem: Problem) -> Solver:
    """The solver of the problem's backend (`sph.backend`); numba.cuda is imported only for 'cuda'."""
    if problem.settings.backend == "cuda":
        from sph.cuda import CudaSolver
        return CudaSolver(problem)
    return Solver(problem)


def check_resume(problem: Problem, folder: Path) -> str:
    """Why the run of `problem` in `folder` cannot be resumed ("" when its checkpoint is intact and was made
    for this problem)."""
    try:
        Recorder(folder, problem.settings.vtk, fingerprint(problem), problem_stops(problem)).read_checkpoint()
    except CheckpointError as exc:
        return str(exc)
    return ""


def _run(solver: Solver, record: Recorder, sampler: Callable[[float, dict], dict] | None, resume: bool,
         progress: bool):
    """Step through every output and sample time to the end, with the invariants checked, samples taken and
    frames written at each, and a checkpoint every checkpoint_every_s of wall time."""
    problem, clock, st = solver.problem, solver.time, solver.state
    s = problem.settings
    stops = problem_stops(problem)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=problem.end_time, initial=clock.t, unit="s(sim)", bar_format=(
            "{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}, {postfix}]"))
    last_ckpt = time.perf_counter()
    stop_index = sum(1 for t in stops if t <= clock.t)
    try:
        if clock.t == 0.0 and not resume:
            solver.check_invariants()  # the released state: the energy reference
            if 0.0 in problem.sample_times and sampler:
                record.samples.append((0.0, sampler(0.0, {**st.arrays(), "p": solver.pressure()})))
        for t_stop in stops[stop_index:]:
            while clock.t < t_stop:
                # checkpoints only here, where every stop before t has been handled and t < t_stop
                if s.checkpoint_every_s and time.perf_counter() - last_ckpt > s.checkpoint_every_s:
                    record.save(solver)
                    last_ckpt = time.perf_counter()
                dt = solver.advance(t_stop)
                if bar is not None:
                    bar.update(dt)
                    active = f", active {st.n_active / st.size:.0%}" if solver.activity.on else ""
                    bar.set_postfix_str(f"step {clock.step}, dt {dt:.2e} s{active}")
            solver.check_invariants()
            state = st.arrays()
            if t_stop in problem.sample_times and sampler:
                record.samples.append((t_stop, sampler(t_stop, {**state, "p": solver.pressure()})))
            if t_stop in problem.output_times:
                extra = {"active": st.active} if solver.activity.on else {}
                record.frame(t_stop, {**state, "p": solver.pressure(), **extra})
    finally:
        if bar is not None:
            bar.close()
