"""interFoam (VOF, water + air) as the harness sees it: a scene as a generated case, and its written fields
reduced to the common outputs."""
from __future__ import annotations

import math
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from comparisons.adapters.base import Adapter, Bound, Estimate, RunNotes, RunOptions, RunOutput
from comparisons.adapters.parked import PARKED_ROWS, load_rows, save_rows
from comparisons.extract import field_table, front_from_profile, pressure_table
from openfoam_cases.config import MIN_CELLS_H0, FoamSettings

if TYPE_CHECKING:
    from comparisons.scene import Scene
    from openfoam_cases.case import DamBreakCase

BYTES_PER_CELL = 4000
SECONDS_PER_CELL_STEP = 5e-6  # interFoam with tracers, one core, measured roughly on the smoke cases
# The stability suite's bounds on a VOF run (reports/stability has the hard scenes' worst values).
VOLUME_TOLERANCE = 1e-5  # water volume conserved to this share
ALPHA_TOLERANCE = 5e-6  # alpha within [0, 1] to this
ALPHA_WHY = "MULES bounds alpha iteratively, to 1.4e-6 at worst on the hard scenes: a margin of 3.6"
COURANT_LIMIT = 2.0  # largest Courant number over maxCo
WRITTEN = "written"  # an output row's key for the time of the write it was read from


@dataclass
class FoamNotes(RunNotes):
    case: str = ""
    cells: int = 0
    nx: int = 0
    ny: int = 0
    dx: float = math.nan  # the cell size used, along x and y
    dy: float = math.nan
    ranks: int = 1
    resumed_at: list = field(default_factory=list)  # the simulated times it continued from (record: all segments)
    walls: str = "slip (bed and both end walls)"
    solver_wall_s: float = math.nan
    solver_cpu_s: float = math.nan
    max_courant: float | None = None
    max_interface_courant: float | None = None
    min_dt: float | None = None
    alpha_min: float | None = None
    alpha_max: float | None = None
    writes: int = 0
    volume_rel_error: float | None = None
    interface_method: str = ""
    reservoir_volume_rel_error: float | None = None
    output_time_error_s: float | None = None


def make_case(scene: Scene) -> DamBreakCase:
    """The interFoam case of a scene (tracers only when the scene asks for the interface)."""
    from openfoam_cases.case import DamBreakCase
    return DamBreakCase(length=scene.length, height=scene.height, gate_x=scene.gate_x, h0=scene.h0, h1=scene.h1,
                        end_time=scene.end_time, output_times=scene.times, samples=scene.front_samples,
                        tracer=scene.wants("interface"), settings=scene.settings["openfoam"], g=scene.g,
                        probes=scene.probes)


def _finite(v: float) -> float | None:
    """None for a bound a run that failed before its first step never measured (inf, NaN)."""
    return float(v) if np.isfinite(v) else None


class OpenFOAMAdapter(Adapter):
    name = "openfoam"
    label = "VOF"
    colour = "black"
    settings_class = FoamSettings
    resolution_key = "openfoam.cell"
    code_package = "openfoam_cases"
    notes_class = FoamNotes
    unsupported = {"moving_gate": "the generated case has no moving gate (no overset or moving mesh yet)"}
    resumable = True  # from the last complete written time, on any ranks

    def resolution(self, scene: Scene) -> float:
        return self.settings(scene).cell_size(scene.h0)

    def estimate(self, scene: Scene) -> Estimate:
        """Cells x steps at SECONDS_PER_CELL_STEP; steps = end_time / dt with dt = min(max_dt, maxCo cell /
        (2 sqrt(g h0))), the adjustable step at Ritter's front speed (the fastest water)."""
        s, cell = self.settings(scene), self.resolution(scene)
        cells = scene.length * scene.height / cell ** 2
        steps = scene.end_time / min(s.max_dt, s.max_co * cell / (2.0 * math.sqrt(scene.g * scene.h0)))
        return Estimate(cells * steps * SECONDS_PER_CELL_STEP, cells * BYTES_PER_CELL, cells, steps,
                        f"{cells:.3g} cells x {steps:.3g} steps")

    def setting_refusals(self, scene: Scene) -> list[tuple[str, Any, str]]:
        """At least MIN_CELLS_H0 cells across the reservoir depth."""
        out = []
        if scene.h0 / self.resolution(scene) < MIN_CELLS_H0:
            out.append(("openfoam.cell", self.settings(scene).cell, f"must give at least {MIN_CELLS_H0} cells "
                        f"across water.h0 ({scene.h0})"))
        return out

    def bounds(self, parameters: dict[str, Any], notes: RunNotes) -> list[Bound]:
        assert isinstance(notes, FoamNotes)
        return [Bound("volume error", notes.volume_rel_error, VOLUME_TOLERANCE, "max",
                      "the hard scenes lose at most 2.5e-6 of the water: a margin of 4"),
                Bound("alpha below 0", -(notes.alpha_min or 0.0), ALPHA_TOLERANCE, "max", ALPHA_WHY),
                Bound("alpha above 1", (notes.alpha_max or 1.0) - 1.0, ALPHA_TOLERANCE, "max", ALPHA_WHY),
                Bound("max Courant / maxCo", (notes.max_courant or 0.0) / parameters["max_co"], COURANT_LIMIT,
                      "max", "the adjustable step overshoots maxCo by 1.35 at worst; at twice maxCo the step no "
                      "longer follows the flow")]

    def run(self, scene: Scene, folder: Path, options: RunOptions) -> RunOutput:
        """The case is written and run in `<folder>/case`. Fronts are taken at every written time (about
        scene.front_samples of them), profiles, interface and velocity at the scene's output times, which the
        case writes exactly. Walls and bed are slip (the study's frictionless bed). With options.resume, a
        stopped run continues from its last complete written time, on options.ranks (openfoam_cases.runner)."""
        from openfoam_cases.case import CaseError
        from openfoam_cases.runner import FoamNotFound, run_case
        try:
            case = make_case(scene)
            progress = sys.stderr.isatty() if options.progress is None else options.progress
            ranks = options.ranks or None  # a resumed case on other ranks is decomposed anew (the runner)
            result = run_case(case, Path(folder) / "case", ranks=ranks, progress=progress, resume=options.resume)
        except (CaseError, FoamNotFound) as exc:
            return RunOutput({}, FoamNotes(), steps=0, dof=0, failed=str(exc))
        notes = FoamNotes(
            resolution_m=case.dx, case=str(Path(folder) / "case"), cells=case.cells, nx=case.nx, ny=case.ny,
            dx=case.dx, dy=case.dy, ranks=result.ranks, resumed_at=result.resumed_at, solver_wall_s=result.wall_s,
            solver_cpu_s=result.cpu_s,
            max_courant=_finite(result.max_courant), max_interface_courant=_finite(result.max_interface_courant),
            min_dt=_finite(result.min_dt), alpha_min=_finite(result.alpha_min), alpha_max=_finite(result.alpha_max))
        version = f"OpenFOAM {result.build}"
        earlier = {"earlier_wall_s": result.earlier_wall_s, "earlier_cpu_s": result.earlier_cpu_s}
        if result.status != "ok":
            return RunOutput({}, notes, steps=result.steps, dof=case.cells, failed=result.reason,
                             solver_version=version, **earlier)
        tables = self._tables(scene, Path(folder) / "case", notes)
        return RunOutput(tables, notes, steps=result.steps, dof=case.cells, solver_version=version, **earlier)

    def done_share(self, scene: Scene, folder: Path) -> float:
        """The last complete written time a resume would continue from, over the end time."""
        from openfoam_cases.case import CaseError
        from openfoam_cases.runner import resume_point
        try:
            t = resume_point(make_case(scene), Path(folder) / "case")
        except CaseError:
            return 0.0
        return 0.0 if t is None else min(1.0, t / scene.end_time)

    def cannot_resume(self, scene: Scene, folder: Path) -> str:
        from openfoam_cases.case import CaseError
        from openfoam_cases.runner import resume_problem
        try:
            return resume_problem(make_case(scene), Path(folder) / "case")
        except CaseError as exc:
            return str(exc)

    def park_state(self, scene: Scene, folder: Path, into: Path) -> str:
        """Write into the new folder `into` the least of the stopped run in `folder` that resumes to the same
        tables: its record and log, the case as openfoam_cases.runner.resume_copy leaves it (the time 0 and the
        restart write in full, no other write) and, in PARKED_ROWS (comparisons.adapters.parked), the write rows
        and output rows of every write up to the restart (with those of an earlier parking), which `_tables`
        reads in place of the writes left out. A run decomposed over several ranks is parked as the same run on
        one rank (openfoam_cases.runner.reconstructed_copy, made in `into` and removed), which resumes on any.
        Returns "" when written, else why not."""
        from openfoam_cases.case import CaseError
        from openfoam_cases.reader import CaseFields
        from openfoam_cases.runner import FoamNotFound, reconstructed_copy, resume_copy, resume_ranks
        case_folder = Path(folder) / "case"
        source = case_folder if (resume_ranks(case_folder) or 1) == 1 else Path(into) / "reconstructed"
        try:
            if source != case_folder:
                reconstructed_copy(make_case(scene), case_folder, source)
            restart = float(resume_copy(make_case(scene), source, Path(into) / "case"))
            res = CaseFields(source)
            writes, outputs = parked_rows(case_folder)
            rows = {f"write {t!r}": dict(zip(("x_front", "volume", "body_error"), r))
                    for t, r in write_rows(scene, res, writes, restart).items()}
            rows.update({f"output {t!r}": r for t, r in output_rows(scene, res, outputs, restart).items()})
        except (CaseError, FoamNotFound, ValueError, OSError) as exc:
            return str(exc)
        finally:
            if source != case_folder:
                shutil.rmtree(source, ignore_errors=True)
        for item in Path(folder).iterdir():
            if item.is_file() and item.name != ".lock":
                shutil.copy2(item, Path(into) / item.name)
        save_rows(Path(into) / "case" / PARKED_ROWS, rows)
        return ""

    def _tables(self, scene: Scene, case_folder: Path, notes: FoamNotes) -> dict[str, dict[str, np.ndarray]]:
        """The contract tables from the written fields (a parked run's rows of the writes it left out, where
        they are: `park_state`); fills the notes' volume and output-time errors."""
        from openfoam_cases.reader import CaseFields
        res = CaseFields(case_folder)
        v0 = scene.h0 * scene.gate_x + scene.h1 * (scene.length - scene.gate_x)
        parked_writes, parked_outputs = parked_rows(case_folder)
        rows = write_rows(scene, res, parked_writes)
        times = np.array(sorted(rows))
        fronts, volumes, body_errors = (np.array([rows[t][k] for t in times]) for k in range(3))
        body_errors = body_errors[~np.isnan(body_errors)]
        notes.writes = int(times.size)
        notes.volume_rel_error = float(np.max(np.abs(volumes / v0 - 1)))
        if body_errors.size:
            notes.interface_method = "tracer"
            notes.reservoir_volume_rel_error = float(max(body_errors))
        tables = {"fronts": {"t": times, "x_front": fronts}}
        outputs = output_rows(scene, res, parked_outputs)
        notes.output_time_error_s = float(max(abs(outputs[t][WRITTEN] - t) for t in scene.times))
        for name in ("profiles", "velocity", "share", "field"):
            parts = [outputs[t][name] for t in scene.times if name in outputs[t]]
            if parts:
                tables[name] = {c: np.concatenate([r[c] for r in parts]) for c in parts[0]}
        if scene.probes:
            tables["pressure"] = probe_table(scene, case_folder)
        return tables


def write_rows(scene: Scene, res, rows: dict[float, tuple[float, float, float]], upto: float = math.inf
               ) -> dict[float, tuple[float, float, float]]:
    """`rows` with (front, water volume, reservoir volume error or NaN without tracers) added for each written
    time up to `upto` of the case fields `res` (openfoam_cases.reader.CaseFields) that it lacks: the front from
    the column depths (extract.front_from_profile), V = sum alpha dx dy, and |V_res / (h0 gate_x) - 1| with V_res
    the reservoir water alpha c."""
    from openfoam_cases.reader import depth, water_volume
    g, out = res.grid, dict(rows)
    for t in res.times:
        if float(t) in out or t > upto:
            continue
        f = res.frame(t)
        body = math.nan
        if f.label is not None:
            c = np.nan_to_num(f.label)
            body = abs(water_volume(f.alpha * c, g.dx, g.dy) / (scene.h0 * scene.gate_x) - 1)
        out[float(t)] = (front_from_profile(g.x, depth(f.alpha, g.dy), scene.h0, scene.h1),
                         water_volume(f.alpha, g.dx, g.dy), body)
    return out


def output_rows(scene: Scene, res, rows: dict[float, dict], upto: float = math.inf) -> dict[float, dict]:
    """`rows` with the contract rows of each output time up to `upto` that it lacks, from the write nearest to it
    in the case fields `res`: the time of that write (WRITTEN), and as the scene asks profiles (column depth),
    velocity (depth-averaged u), share (the reservoir share at the scene's smoothing length, comparisons.share)
    and, at the field times, field (cell centres; psi the normalised label)."""
    from comparisons.share import cell_samples, share_field, share_table  # numba: loaded when a run needs it
    from openfoam_cases.reader import depth, mean_velocity
    g, out = res.grid, dict(rows)
    for t in scene.times:
        if t in out or t > upto:
            continue
        f = res.frame(t)
        row = {WRITTEN: f.time}
        if scene.wants("profile"):
            row["profiles"] = {"t": np.full(g.x.size, t), "x": g.x, "eta": depth(f.alpha, g.dy)}
        if scene.wants("velocity"):
            row["velocity"] = {"t": np.full(g.x.size, t), "x": g.x, "u": mean_velocity(f.alpha, f.u, g.dy)}
        if scene.wants("interface"):
            xc, yc = np.meshgrid(g.x, g.y)
            samples = cell_samples(xc, yc, g.dx, g.dy, f.alpha, f.label, scene.interface_smoothing)
            row["share"] = share_table(t, share_field(*samples, scene.interface_smoothing, scene.length))
        if scene.is_field_time(t):
            psi = f.label if f.label is not None else np.full_like(f.alpha, np.nan)
            row["field"] = field_table(t, g.x, g.y, f.alpha, psi, f.u, f.v)
        out[t] = row
    return out


def parked_rows(case_folder: Path) -> tuple[dict[float, tuple[float, float, float]], dict[float, dict]]:
    """The write rows (`write_rows`) and output rows (`output_rows`) a parked run kept of the writes it left out
    (comparisons.adapters.parked; {} and {} when none)."""
    rows = load_rows(Path(case_folder) / PARKED_ROWS)
    writes = {float(k.split()[1]): (float(r["x_front"]), float(r["volume"]), float(r["body_error"]))
              for k, r in rows.items() if k.startswith("write ")}
    outputs = {float(k.split()[1]): r for k, r in rows.items() if k.startswith("output ")}
    return writes, outputs


def probe_table(scene: Scene, case_folder: Path) -> dict[str, np.ndarray]:
    """The pressure table at the scene's front samples: OpenFOAM's p at every step (openfoam_cases.reader.
    probe_history, the value of the cell holding the probe) interpolated linearly in time, as gauge pressure
    against the open top: p + rho_air g H (interFoam's p is 0 at the top less the air column's weight there,
    -rho_air g H, since p_rgh = p + rho g y is held at 0 by the atmosphere's totalPressure)."""
    from openfoam_cases.case import AIR
    from openfoam_cases.reader import probe_history
    t, p = probe_history(case_folder, "p")
    samples = np.linspace(0.0, scene.end_time, scene.front_samples)
    gauge = p + AIR["rho"] * scene.g * scene.height
    return pressure_table(samples, scene.probes, np.column_stack([np.interp(samples, t, gauge[:, k])
                                                                   for k in range(len(scene.probes))]))
