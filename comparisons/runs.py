"""Run one scene through one solver: not-applicable checks, timing, and the common output files."""
from __future__ import annotations

import importlib
import resource
import time
import traceback
from dataclasses import asdict
from pathlib import Path

from comparisons.contract import RunRecord, write_run
from comparisons.effects import not_applicable_reason, scene_effects
from comparisons.scene import SOLVERS, Scene

SOLVER_PACKAGES = {"swe": "swe", "sph": "sph", "openfoam": "openfoam_cases"}


def _cpu_seconds() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run_folder(scene: Scene, solver: str, out: Path) -> Path:
    return Path(out) / scene.name / solver


def run_scene(scene: Scene, solver: str, out: Path = Path("runs"), **options) -> RunRecord:
    """Run `scene` with `solver` and write its folder; failures are recorded, never raised."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose from {', '.join(SOLVERS)}")
    folder = run_folder(scene, solver, out)
    settings = getattr(scene, solver)
    record = RunRecord(scene=scene.name, scene_file=str(scene.path), scene_digest=scene.digest(solver),
                       solver=solver, status="ok", parameters=asdict(settings), effects=scene_effects(scene),
                       solver_version=_package_version(solver))
    reason = not_applicable_reason(scene, solver)
    if reason:
        record.status, record.reason = "not-applicable", reason
        write_run(folder, record, {})
        return record
    adapter = importlib.import_module(f"comparisons.adapters.{solver}")
    wall0, cpu0 = time.perf_counter(), _cpu_seconds()
    tables = {}
    try:
        tables, notes, counts = adapter.run(scene, folder, **options)
        record.solver_version = notes.pop("solver_version", record.solver_version)
        record.notes.update(notes)
        record.steps, record.dof = counts["steps"], counts["dof"]
        if notes.get("failed"):
            record.status, record.reason = "failed", notes["failed"]
    except KeyboardInterrupt:
        record.status, record.reason = "failed", "interrupted"
        tables = {}
    except Exception as exc:  # a solver crash is a result to report, not a crash of the harness
        record.status, record.reason = "failed", f"{type(exc).__name__}: {exc}"
        record.notes["traceback"] = traceback.format_exc()
        tables = {}
    record.wall_s = time.perf_counter() - wall0
    record.cpu_s = _cpu_seconds() - cpu0
    write_run(folder, record, tables)
    return record


def _package_version(solver: str) -> str:
    """The distribution's version for our own solvers; an adapter may name an external build instead
    (notes["solver_version"], e.g. the OpenFOAM build)."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return f"{SOLVER_PACKAGES[solver]} {version('dambreak-harness')}"
    except PackageNotFoundError:
        return SOLVER_PACKAGES[solver]
