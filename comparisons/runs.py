"""Run one scene through one solver: not-applicable checks, timing, and the common output files."""
from __future__ import annotations

import contextlib
import resource
import time
import traceback
from dataclasses import asdict, replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from comparisons.adapters import REGISTRY, SOLVERS
from comparisons.adapters.base import RunOptions
from comparisons.contract import RunRecord, write_run
from comparisons.effects import not_applicable_reason, scene_effects
from comparisons.scene import Scene


class ResumeError(RuntimeError):
    """A run asked to resume that cannot (no checkpoint, a corrupt one, or one of another scene)."""


def _cpu_seconds() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


@contextlib.contextmanager
def compile_clock():
    """While open, count the CPU seconds that the calling thread spends inside Numba's outermost compile events
    ("numba:compile", cache loads included) in the yielded clock's `seconds`: the one-off cost of compiling a
    solver's kernels in a fresh process, which a run's cost leaves out (a few seconds: the whole cost of a small
    run, and paid only by the first run in a process of each set of SPH switches)."""
    from numba.core import event  # here: numba loads only for a run

    class Clock(event.Listener):
        def __init__(self):
            self.seconds, self._depth, self._start = 0.0, 0, 0.0

        def on_start(self, ev) -> None:
            if self._depth == 0:
                self._start = time.thread_time()
            self._depth += 1

        def on_end(self, ev) -> None:
            self._depth -= 1
            if self._depth == 0:
                self.seconds += time.thread_time() - self._start

    with event.install_listener("numba:compile", Clock()) as clock:
        yield clock


def run_folder(scene: Scene, solver: str, out: Path) -> Path:
    return Path(out) / scene.name / solver


def run_scene(scene: Scene, solver: str, out: Path = Path("runs"), options: RunOptions = RunOptions()) -> RunRecord:
    """Run `scene` with `solver` and write its folder; failures are recorded, never raised, but an interrupted
    run (Ctrl-C, SIGTERM) raises KeyboardInterrupt once its failed record is written."""
    if solver not in REGISTRY:
        raise ValueError(f"unknown solver {solver!r}; choose from {', '.join(SOLVERS)}")
    adapter = REGISTRY[solver]
    folder = run_folder(scene, solver, out)
    record = RunRecord(scene=scene.name, scene_file=str(scene.path), scene_digest=scene.digest(solver),
                       solver=solver, status="ok", parameters=asdict(adapter.settings(scene)),
                       effects=scene_effects(scene), solver_version=_package_version(adapter.code_package))
    reason = not_applicable_reason(scene, solver)
    if reason:
        record.status, record.reason = "not-applicable", reason
        write_run(folder, record, {})
        return record
    if options.resume and adapter.resumable and (why := adapter.cannot_resume(scene, folder)):
        raise ResumeError(f"{folder}: cannot resume: {why}; the folder is left as it was")
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    unfinished = replace(record, status="failed", notes={},
                         reason=f"did not finish: started at {started} and killed, or its machine was lost")
    write_run(folder, unfinished, {})  # stands until the run ends: a killed run is never read as a result
    from comparisons.machine import machine  # here: its reference kernel loads numba
    record.machine = machine()
    wall0, cpu0 = time.perf_counter(), _cpu_seconds()
    tables: dict = {}
    artifacts: tuple[str, ...] = ()
    earlier = (0.0, 0.0)
    interrupted = False
    try:
        with compile_clock() as compiling:
            output = adapter.run(scene, folder, options)
        tables, artifacts, earlier = output.tables, output.artifacts, (output.earlier_wall_s, output.earlier_cpu_s)
        record.solver_version = output.solver_version or record.solver_version
        record.notes = output.notes.as_dict()
        record.steps, record.dof = output.steps, output.dof
        if output.failed:
            record.status, record.reason = "failed", output.failed
    except KeyboardInterrupt:
        record.status, record.reason = "failed", "interrupted"
        tables, artifacts = {}, ()
        interrupted = True
    except Exception as exc:  # a solver crash is a result to report, not a crash of the harness
        record.status, record.reason = "failed", f"{type(exc).__name__}: {exc}"
        record.notes["traceback"] = traceback.format_exc()
        tables, artifacts = {}, ()
    record.wall_s = time.perf_counter() - wall0 + earlier[0]  # a resumed run: over all its segments
    record.cpu_s = _cpu_seconds() - cpu0 - compiling.seconds + earlier[1]  # this segment's compiling left out
    record.notes["compile_s"] = compiling.seconds
    write_run(folder, record, tables, artifacts)
    if interrupted or record.reason.startswith("interrupted"):  # recorded; now stop whoever called
        raise KeyboardInterrupt(f"{folder}: {record.reason}")
    return record


def _package_version(package: str) -> str:
    """The distribution's version for our own solvers (an adapter may name an external build instead)."""
    try:
        return f"{package} {version('dambreak-harness')}"
    except PackageNotFoundError:
        return package
