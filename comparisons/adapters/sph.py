"""Our WCSPH solver (sph) as the harness sees it: a scene as an `sph.simulate.Problem`, and its particles
reduced to the common outputs on a grid of spacing dr/2 (comparisons.adapters.sph_particles)."""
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
from comparisons.extract import pressure_table
from sph.config import SPHSettings, backend_refusals

if TYPE_CHECKING:
    from comparisons.scene import Scene
    from sph.simulate import Problem

BYTES_PER_PARTICLE = 2000  # generous: state, predictor copies, cell list, frames
SECONDS_PER_PARTICLE_STEP = 4e-7  # one core, above what make bench measures (sph.json, 1 thread)
SECONDS_PER_STEP = 1e-3  # the fixed cost of a step (Python, list upkeep, guards), which dominates small runs


@dataclass
class SPHNotes(RunNotes):
    dr: float = math.nan  # particle spacing, smoothing length and particle mass (kg per m) the solver used
    h: float = math.nan
    particle_mass: float = math.nan
    particles: int = 0
    c0: float = math.nan
    dt_mode: str = ""
    dt_first: float = math.nan
    dt_min: float = math.nan
    max_density_deviation: float = math.nan
    stability: dict = field(default_factory=dict)  # worst value of each solver bound over the run
    settle: dict = field(default_factory=dict)
    interactions: int = 0
    represented: dict = field(default_factory=dict)  # the depths the lattice holds
    t_reached: float = 0.0
    frames: list = field(default_factory=list)  # particle frames, relative to the run folder
    activity: dict = field(default_factory=dict)  # with activity tracking: the active shares
    segments: int = 1  # 1, plus one per resume (the record's wall and CPU seconds are over all of them)
    resumed_at: list = field(default_factory=list)  # the simulated times at which it resumed


# The stability suite's bounds on an SPH run's worst values (`SPHNotes.stability`): bound name, limit, kind and why.
STABILITY = {
    "energy_rise": ("energy rise / E_pot0", 2e-4, "max", "the scheme only dissipates, so a rise is the time "
                    "integration's error; the hard scenes reach 4.5e-5 at most (reports/stability): a margin of 4"),
    "min_pair_over_dr": ("closest pair / dr", 0.01, "min", "two bulk particles a hundredth of a spacing apart "
                         "have clumped (the pairing instability); the gate scene reaches 0.015"),
    "max_density_deviation": ("max |rho/rho0 - 1| (bulk)", 0.12, "max", "weak compressibility: c0 = 20 sqrt(g "
                              "h0) keeps the flow's density within about 1 %, a wall impact's pulse within 10 %; the "
                              "tall column reaches 8.9 %"),
    "min_dt_over_first": ("min dt / first dt", 0.25, "min", "the adaptive step falls when accelerations blow up; "
                          "the hard scenes keep at least 0.54 of the first step: a margin of 2"),
}
# With wall particles (sph.walls = "particles") the extrapolated walls are not derived from a potential and do work
# on the water (sph/wall_particles.py), so the energy bound is the solver's own guard (sph.energy_tolerance).
WALL_PARTICLE_STABILITY = {
    "energy_rise": (1e-2, "the extrapolated walls do work on the water: the CI hard scenes gain up to 5e-4 of their "
                          "potential energy with the default scheme and 5.9e-3 with the tensile term and Shepard "
                          "filter off; bounded only by the solver's guard (sph.energy_tolerance, 1 %)"),
}
MIN_STEP = 1e-3  # a fixed step below this share of h / c0 gains no accuracy (the error is the space discretisation's)
DEPTH_TOL = 1e-6  # relative: a depth is a whole number of spacings when h/dr is this close to an integer


def unrepresented_depths(h0: float, h1: float, dr: float) -> list[str]:
    """Why the SPH lattice of spacing dr cannot hold water.h0 or water.h1 as whole layers of particles."""
    out = []
    for key, h in (("water.h0", h0), ("water.h1", h1)):
        n = h / dr
        if h > 0 and abs(n - round(n)) > DEPTH_TOL * max(n, 1.0):
            out.append(f"{key} = {h} is {n:.4g} spacings of sph.dr = {dr:.6g} (the lattice would hold "
                       f"{max(round(n), 1) * dr:.6g} m)")
    return out


def problem(scene: Scene) -> Problem:
    """The solver's problem of a scene: geometry, settings, output and front-sample times, gate, g."""
    from sph.geometry import Geometry
    from sph.simulate import Problem
    tf = tuple(float(t) for t in np.linspace(0.0, scene.end_time, scene.front_samples))
    return Problem(geometry=Geometry(scene.length, scene.height, scene.gate_x, scene.h0, scene.h1),
                   settings=scene.settings["sph"], end_time=scene.end_time, output_times=scene.times,
                   sample_times=tf,
                   lift_speed=scene.lift_speed, g=scene.g)


def _reducer(scene: Scene, prob: Problem):
    """The harness's reductions of the particles of `prob` (comparisons.adapters.sph_particles.Reducer)."""
    from comparisons.adapters.sph_particles import Reducer
    from sph.simulate import resolution
    used = resolution(prob)
    return Reducer(scene, used.dr, used.h, used.particle_mass)


class SPHAdapter(Adapter):
    name = "sph"
    label = "SPH"
    colour = "tab:blue"
    settings_class = SPHSettings
    resolution_key = "sph.dr"
    code_package = "sph"
    notes_class = SPHNotes
    resumable = True

    def resolution(self, scene: Scene) -> float:
        return self.settings(scene).spacing(scene.h0)

    def _area(self, scene: Scene) -> float:
        return scene.h0 * scene.gate_x + scene.h1 * (scene.length - scene.gate_x)

    def estimate(self, scene: Scene) -> Estimate:
        """Steps x (particles x SECONDS_PER_PARTICLE_STEP + SECONDS_PER_STEP), every particle active (an upper
        bound with activity tracking); steps = end_time / dt, dt the fixed one or cfl h / c0 (the adaptive step's
        acoustic limit)."""
        s = self.settings(scene)
        dr = self.resolution(scene)
        particles = self._area(scene) / dr ** 2
        dt = s.dt or s.cfl * self._acoustic_step(scene)
        steps = (scene.end_time + self._settle_time(scene)) / dt
        cpu = steps * (particles * SECONDS_PER_PARTICLE_STEP + SECONDS_PER_STEP)
        return Estimate(cpu, particles * BYTES_PER_PARTICLE, particles, steps,
                        f"{particles:.3g} particles x {steps:.3g} steps")

    def _acoustic_step(self, scene: Scene) -> float:
        """h / c0: the acoustic limit of the step, c0 = c0_factor sqrt(g h0)."""
        s = self.settings(scene)
        return s.h_factor * self.resolution(scene) / (s.c0_factor * math.sqrt(scene.g * scene.h0))

    def _settle_time(self, scene: Scene) -> float:
        """The longest settling phase (sph.simulate: settle_max_time, or 3 h0 / sqrt(g h0)); 0 without one."""
        s = self.settings(scene)
        return (s.settle_max_time or 3.0 * math.sqrt(scene.h0 / scene.g)) if s.settle else 0.0

    def setting_refusals(self, scene: Scene) -> list[tuple[str, Any, str]]:
        """At least 4 particles across h0, at least one particle column in the reservoir
        and in the tail water, depths that are whole numbers of layers (the lattice holds whole layers, so
        it would simulate another depth), and only what the chosen sph.backend runs."""
        dr, value = self.resolution(scene), self.settings(scene).dr
        out = []
        if dr > scene.h0 / 4:
            out.append(("sph.dr", value, f"must give at least 4 particles across water.h0 ({scene.h0})"))
        if dr > scene.gate_x or dr > scene.length - scene.gate_x:
            out.append(("sph.dr", value, f"must fit a particle column between the back wall and the gate "
                        f"(tank.gate_x = {scene.gate_x}) and between the gate and the far wall"))
        out += [("sph.dr", value, why) for why in unrepresented_depths(scene.h0, scene.h1, dr)]
        out += backend_refusals(self.settings(scene))
        dt, limit = self.settings(scene).dt, self._acoustic_step(scene)
        if dt and not MIN_STEP * limit <= dt <= limit:
            out.append(("sph.dt", dt, f"must lie between {MIN_STEP:g} x and 1 x the acoustic limit h / c0 = "
                        f"{limit:.3g} s: above it the scheme is unstable, below it a step only costs time"))
        return out

    def bounds(self, parameters: dict[str, Any], notes: RunNotes) -> list[Bound]:
        """The stability suite's bounds (`STABILITY`, with `WALL_PARTICLE_STABILITY` for wall particles), tighter
        than the solver's own guards, which stop a run."""
        assert isinstance(notes, SPHNotes)
        w = notes.stability
        particles = parameters.get("walls") == "particles"
        out = []
        for key, (name, limit, kind, why) in STABILITY.items():
            if particles and key in WALL_PARTICLE_STABILITY:
                limit, why = WALL_PARTICLE_STABILITY[key]
            out.append(Bound(name, w.get(key), limit, kind, why))
        return out

    def run(self, scene: Scene, folder: Path, options: RunOptions) -> RunOutput:
        # numba: loaded only when a run needs it
        from comparisons.adapters.sph_particles import FIGURE_PARTICLES, figure_particles, write_figure_particles
        from sph.simulate import simulate
        prob = problem(scene)
        red = _reducer(scene, prob)
        progress = sys.stderr.isatty() if options.progress is None else options.progress
        result = simulate(prob, folder, sampler=red.front, resume=options.resume, progress=progress)
        notes = SPHNotes(resolution_m=result.dr, dr=result.dr, h=result.h, particle_mass=result.particle_mass,
                         particles=result.particles, c0=result.c0, dt_mode=result.dt_mode,
                         dt_first=result.dt_first, dt_min=result.dt_min,
                         max_density_deviation=result.max_density_deviation, stability=result.worst,
                         settle=result.settle, interactions=result.interactions, represented=result.represented,
                         t_reached=result.t, frames=[str(Path(f).relative_to(folder)) for f in result.frames],
                         activity=result.activity, segments=result.segments, resumed_at=result.resumed_at)
        tables = {}
        if result.samples:
            tables["fronts"] = {"t": np.array([t for t, _ in result.samples]),
                                "x_front": np.array([float(d["x_front"]) for _, d in result.samples])}
        if result.samples and scene.probes:
            tables["pressure"] = pressure_table(tables["fronts"]["t"], scene.probes,
                                                np.array([d["p"] for _, d in result.samples]))
        parked = load_rows(Path(folder) / PARKED_ROWS)  # the frames a parked run left out (`park_state`)
        rows, figures = [], []
        for i, path in enumerate(result.frames):
            if f"frame {i}" in parked:
                rows.append(parked[f"frame {i}"])
                figures.append(parked.get(f"figure {i}"))
            else:
                rows.append(red.frame_row(path))
                figures.append(figure_particles(path, scene.figure_times + scene.field_times, scene.length,
                                                scene.height))
        tables.update(red.frame_tables(rows))
        write_figure_particles(folder / FIGURE_PARTICLES, [f for f in figures if f is not None], scene.length,
                               scene.height)
        failed = result.reason if result.status != "ok" else ""
        return RunOutput(tables, notes, steps=result.steps, dof=result.particles, failed=failed,
                         artifacts=(FIGURE_PARTICLES,), earlier_wall_s=result.earlier_wall_s,
                         earlier_cpu_s=result.earlier_cpu_s)

    def park_state(self, scene: Scene, folder: Path, into: Path) -> str:
        """Write into the new folder `into` the least of the stopped run in `folder` that resumes to the same
        tables: its checkpoint, record and log, and in PARKED_ROWS (comparisons.adapters.parked) the rows
        (Reducer.frame_row) and figure particles of every frame the checkpoint counts (with those of an earlier
        parking), which `run` reads in place of the frames, none of which is kept. Returns "" when written,
        else why not."""
        from comparisons.adapters.sph_particles import figure_particles
        from sph.output import frame_path
        from sph.record import CHECKPOINT
        folder = Path(folder)
        why = self.cannot_resume(scene, folder)
        if why:
            return why
        with np.load(folder / CHECKPOINT) as data:
            count = len(data["frame_times"])
        rows = load_rows(folder / PARKED_ROWS)
        red = _reducer(scene, problem(scene))
        for i in range(count):
            path = frame_path(folder / "frames", i)
            if f"frame {i}" not in rows:
                if not path.is_file():
                    return f"{path}: missing (the checkpoint counts {count} frames)"
                rows[f"frame {i}"] = red.frame_row(str(path))
                figure = figure_particles(str(path), scene.figure_times + scene.field_times, scene.length,
                                          scene.height)
                if figure is not None:
                    rows[f"figure {i}"] = figure
        Path(into).mkdir(parents=True)
        for item in folder.iterdir():
            if item.is_file() and item.name != ".lock":
                shutil.copy2(item, Path(into) / item.name)
        save_rows(Path(into) / PARKED_ROWS, rows)
        return ""

    def cannot_resume(self, scene: Scene, folder: Path) -> str:
        from sph.simulate import check_resume
        return check_resume(problem(scene), folder)

    def done_share(self, scene: Scene, folder: Path) -> float:
        """The checkpoint's simulated time over the end time (its scalars only: the particles are not read)."""
        from sph.record import CHECKPOINT
        try:
            with np.load(Path(folder) / CHECKPOINT) as data:
                return min(1.0, float(data["scalars"][0]) / scene.end_time)
        except (OSError, ValueError, KeyError, IndexError):
            return 0.0
