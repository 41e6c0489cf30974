"""Run a scene through interFoam (VOF, water + air) and reduce its written fields to the common outputs.

The case is written and run in `<folder>/case` (openfoam_cases). Fronts are taken at every written time
(about scene.front_samples of them), profiles, interface and velocity at the scene's output times, which
the case writes exactly. Walls and bed are slip (the study's frictionless bed).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from comparisons.extract import field_table, front_from_profile, interface_in_rows
from comparisons.scene import G, Scene
from openfoam_cases.case import CaseError, DamBreakCase
from openfoam_cases.reader import Results, depth, mean_velocity, water_volume
from openfoam_cases.runner import FoamNotFound, run_case


def make_case(scene: Scene) -> DamBreakCase:
    """The interFoam case of a scene (tracers only when the scene asks for the interface)."""
    return DamBreakCase(length=scene.length, height=scene.height, gate_x=scene.gate_x, h0=scene.h0, h1=scene.h1,
                        end_time=scene.end_time, output_times=scene.times, samples=scene.front_samples,
                        tracer=scene.wants("interface"), settings=scene.openfoam, g=G)


def run(scene: Scene, folder, ranks: int | None = None, progress: bool | None = None) -> tuple[dict, dict, dict]:
    """Return (tables, notes, counts); a failed run has notes["failed"] and no tables."""
    try:
        case = make_case(scene)
        progress = sys.stderr.isatty() if progress is None else progress
        result = run_case(case, Path(folder) / "case", ranks=ranks, progress=progress)
    except (CaseError, FoamNotFound) as exc:
        return {}, {"failed": str(exc)}, {"steps": 0, "dof": 0}
    notes = {
        "case": str(Path(folder) / "case"), "solver_version": f"OpenFOAM {result.build}", "cells": case.cells,
        "nx": case.nx, "ny": case.ny, "dx": case.dx, "dy": case.dy, "ranks": result.ranks,
        "walls": "slip (bed and both end walls)",
        "solver_wall_s": result.wall_s, "solver_cpu_s": result.cpu_s, "max_courant": result.max_courant,
        "max_interface_courant": result.max_interface_courant, "min_dt": result.min_dt,
        "alpha_min": result.alpha_min, "alpha_max": result.alpha_max,
    }
    # a run that failed before its first step has no dt, Courant or alpha bounds: None, not inf, in run.json
    notes = {k: v if not isinstance(v, float) or np.isfinite(v) else None for k, v in notes.items()}
    counts = {"steps": result.steps, "dof": case.cells}
    if result.status != "ok":
        notes["failed"] = result.reason
        return {}, notes, counts

    res = Results(Path(folder) / "case")
    g = res.grid
    v0 = scene.h0 * scene.gate_x + scene.h1 * (scene.length - scene.gate_x)
    fronts, volumes, body_errors = [], [], []
    for t in res.times:
        f = res.frame(t)
        eta = depth(f.alpha, g.dy)
        fronts.append(front_from_profile(g.x, eta, scene.h0, scene.h1))
        volumes.append(water_volume(f.alpha, g.dx, g.dy))
        if f.label is not None:
            c = np.nan_to_num(f.label)
            body_errors.append(abs(water_volume(f.alpha * c, g.dx, g.dy) / (scene.h0 * scene.gate_x) - 1))
    notes["writes"] = int(res.times.size)
    notes["volume_rel_error"] = float(np.max(np.abs(np.array(volumes) / v0 - 1)))
    if body_errors:
        notes["interface_method"] = "tracer"
        notes["reservoir_volume_rel_error"] = float(max(body_errors))
    tables = {"fronts": {"t": res.times, "x_front": np.array(fronts)}}

    frames = [res.frame(t) for t in scene.times]
    notes["output_time_error_s"] = float(max(abs(f.time - t) for f, t in zip(frames, scene.times)))
    tt = np.repeat(scene.times, g.x.size)
    xx = np.tile(g.x, len(scene.times))
    if scene.wants("profile"):
        tables["profiles"] = {"t": tt, "x": xx, "eta": np.concatenate([depth(f.alpha, g.dy) for f in frames])}
    if scene.wants("velocity"):
        tables["velocity"] = {"t": tt, "x": xx,
                              "u": np.concatenate([mean_velocity(f.alpha, f.u, g.dy) for f in frames])}
    if scene.wants("interface"):
        ti, yi, xi = [], [], []
        for t, f in zip(scene.times, frames):
            x_int = interface_in_rows(np.where(f.alpha > 0.5, f.label, np.nan), g.x)
            keep = np.isfinite(x_int)
            ti.append(np.full(keep.sum(), t))
            yi.append(g.y[keep])
            xi.append(x_int[keep])
        tables["interface"] = {"t": np.concatenate(ti), "y": np.concatenate(yi), "x_interface": np.concatenate(xi)}
    field = []
    for t, f in zip(scene.times, frames):
        if scene.is_field_time(t):  # cell centres; psi: the normalised label
            psi = f.label if f.label is not None else np.full_like(f.alpha, np.nan)
            field.append(field_table(t, g.x, g.y, f.alpha, psi, f.u, f.v))
    if field:
        tables["field"] = {c: np.concatenate([r[c] for r in field]) for c in field[0]}
    return tables, notes, counts
