"""Run the analytical shallow-water solution for a scene and write the common outputs."""
from __future__ import annotations

import numpy as np

from comparisons.effects import back_wall_time, front_arrival
from comparisons.extract import front_from_profile
from comparisons.scene import G, Scene
from swe import DamBreak


def solution(scene: Scene) -> DamBreak:
    return DamBreak(scene.h0, scene.h1, scene.gate_x, G)


def run(scene: Scene, folder) -> tuple[dict, dict]:
    """Return (tables, notes, counts). The solution has no walls: profiles are written only while it holds
    (before the rarefaction reaches the back wall and the front the far wall), fronts until the far wall."""
    sol = solution(scene)
    dx = scene.swe.dx or scene.length / 2000
    x = np.arange(0.0, scene.length + 0.5 * dx, dx)
    t_front_end = min(scene.end_time, front_arrival(scene))
    t_back = back_wall_time(scene)
    tf = np.linspace(0.0, t_front_end, scene.front_samples)
    # the common front definition applied to the exact profile (on a dry bed it trails Ritter's tip x0 + 2 c0 t)
    xf = [front_from_profile(x, sol.depth(x, t), scene.h0, scene.h1) for t in tf]
    tables = {"fronts": {"t": tf, "x_front": np.array(xf)}}
    valid = [t for t in scene.times if t <= min(t_back, t_front_end)]
    notes = {"h2": sol.h2, "u2": sol.u2, "shock_speed": sol.shock_speed,
             "valid_until_back_wall_s": t_back,
             "front_valid_until_s": t_front_end}
    if len(valid) < len(scene.times):
        notes["profiles_skipped"] = [t for t in scene.times if t not in valid]
    if valid:
        tt = np.repeat(valid, x.size)
        xx = np.tile(x, len(valid))
        h = np.concatenate([sol.depth(x, t) for t in valid])
        u = np.concatenate([sol.velocity(x, t) for t in valid])
        if scene.wants("profile"):
            tables["profiles"] = {"t": tt, "x": xx, "eta": h}
        if scene.wants("velocity"):
            tables["velocity"] = {"t": tt, "x": xx, "u": u}
    if scene.wants("interface"):
        ys = np.linspace(0.0, sol.h2, 11)
        ti = np.repeat(scene.times, ys.size)
        tables["interface"] = {"t": ti, "y": np.tile(ys, len(scene.times)), "x_interface": sol.contact(ti)}
    return tables, notes, {"steps": 0, "dof": int(x.size)}
