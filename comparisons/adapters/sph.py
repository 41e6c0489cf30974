"""Run the WCSPH solver for a scene and reduce its particles to the common outputs."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from comparisons.extract import (depth_averaged_velocity, eta_from_fraction, field_table, fraction_grid,
                                 front_from_profile, interface_from_fraction)
from comparisons.scene import G, Scene
from sph.geometry import Geometry
from sph.simulate import RHO0, Problem, simulate


def problem(scene: Scene) -> Problem:
    tf = tuple(float(t) for t in np.linspace(0.0, scene.end_time, scene.front_samples))
    return Problem(geometry=Geometry(scene.length, scene.height, scene.gate_x, scene.h0, scene.h1),
                   settings=scene.sph, end_time=scene.end_time, output_times=scene.times, sample_times=tf,
                   lift_speed=scene.lift_speed, g=G)


class Reducer:
    """Particles -> free surface, front, interface and depth-averaged velocity, on a grid of spacing dr/2."""

    def __init__(self, scene: Scene, dr: float, h: float):
        self.scene, self.dr, self.h = scene, dr, h
        self.mass = RHO0 * dr * dr

    def grid(self, state):
        top = min(float(np.max(state["y"])) + 2 * self.h + self.dr, 2 * self.scene.height)
        return fraction_grid(state["x"], state["y"], state["rho"], state["body"], self.mass, self.h,
                             self.scene.length, top, 0.5 * self.dr, state.get("u"), state.get("v"))

    def front(self, t, state) -> dict:
        g = self.grid(state)
        return {"x_front": np.array(front_from_profile(g.x, eta_from_fraction(g), self.scene.h0, self.scene.h1))}


def run(scene: Scene, folder: Path, resume: bool = False) -> tuple[dict, dict, dict]:
    prob = problem(scene)
    dr = scene.sph.dr or scene.h0 / 20
    red = Reducer(scene, dr, scene.sph.h_factor * dr)
    result = simulate(prob, folder, sampler=red.front, resume=resume, progress=sys.stderr.isatty())
    notes = {"particles": result.particles, "c0": result.c0,
             "dt_mode": result.dt_mode, "dt_first": result.dt_first, "dt_min": result.dt_min,
             "max_density_deviation": result.max_density_deviation, "stability": result.worst,
             "settle": result.settle,
             "interactions": result.interactions, "represented": result.represented, "t_reached": result.t,
             "frames": [str(Path(f).relative_to(folder)) for f in result.frames]}
    if result.activity:
        notes["activity"] = result.activity
    if result.status != "ok":
        notes["failed"] = result.reason
    tables = {}
    if result.samples:
        tables["fronts"] = {"t": np.array([t for t, _ in result.samples]),
                            "x_front": np.array([float(d["x_front"]) for _, d in result.samples])}
    profiles, interface, velocity, field = [], [], [], []
    for path in result.frames:
        with np.load(path) as f:
            state = {k: f[k] for k in ("x", "y", "u", "v", "rho", "body")}
            t = float(f["t"])
        g = red.grid(state)
        eta = eta_from_fraction(g)
        profiles.append((np.full(g.x.size, t), g.x, eta))
        if scene.wants("interface"):
            heights = np.arange(dr, max(float(eta.max()), dr) + 1e-9, dr)  # from one particle size above the bed
            interface.append((np.full(heights.size, t), heights, interface_from_fraction(g, heights)))
        if scene.wants("velocity"):
            cols = np.arange(0.5 * dr, scene.length, dr)
            velocity.append((np.full(cols.size, t), cols, depth_averaged_velocity(state["x"], state["u"], cols)))
        if scene.is_field_time(t):  # on a grid of spacing dr
            psi = g.psi if scene.wants("interface") else np.full_like(g.psi, np.nan)
            field.append(field_table(t, g.x[::2], g.y[::2], *(a[::2, ::2] for a in (g.phi, psi, g.u, g.v))))
    for name, rows, cols in (("profiles", profiles, ("t", "x", "eta")), ("interface", interface,
                             ("t", "y", "x_interface")), ("velocity", velocity, ("t", "x", "u"))):
        if rows and (name != "profiles" or scene.wants("profile")):
            tables[name] = {c: np.concatenate([r[i] for r in rows]) for i, c in enumerate(cols)}
    if field:
        tables["field"] = {c: np.concatenate([r[c] for r in field]) for c in field[0]}
    return tables, notes, {"steps": result.steps, "dof": result.particles}
