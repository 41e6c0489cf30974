"""The analytical shallow-water solutions (Ritter, Stoker) as the harness sees them, and the reference
quantities the harness takes from them (the front's arrival at the far wall, Stoker's state behind the bore)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from comparisons.adapters.base import Adapter, Estimate, RunNotes, RunOptions, RunOutput
from comparisons.experiments import WATER_DENSITY
from comparisons.extract import front_from_profile, pressure_table
from swe.config import SWESettings
from swe.dambreak import DamBreak

if TYPE_CHECKING:
    from comparisons.scene import Scene


Solution = DamBreak  # the exact solution's type, as the harness names it
MAX_SAMPLES = 100_000
SECONDS_PER_SAMPLE = 1e-6  # one evaluation of the exact depth at one x, with the front search
BYTES_PER_SAMPLE = 200  # the profile and velocity tables, as arrays and as CSV text


def solution(scene: Scene) -> Solution:
    """The exact dam break of the scene's depths (no walls: valid until a wave reaches an end wall)."""
    return DamBreak(scene.h0, scene.h1, scene.gate_x, scene.g)


def front_arrival(scene: Scene) -> float:
    """Shallow-water time at which the front reaches the downstream wall: (L - x0) / S."""
    return (scene.length - scene.gate_x) / solution(scene).shock_speed


def back_wall_time(scene: Scene) -> float:
    """Time at which the rarefaction head (speed sqrt(g h0)) reaches the back wall: x0 / sqrt(g h0)."""
    return scene.gate_x / math.sqrt(scene.g * scene.h0)


@dataclass
class SWENotes(RunNotes):
    h2: float = math.nan  # Stoker's depth behind the bore (h0 on a dry bed: no bore)
    u2: float = math.nan  # and its velocity
    shock_speed: float = math.nan
    valid_until_back_wall_s: float = math.nan
    front_valid_until_s: float = math.nan
    profiles_skipped: list = field(default_factory=list)  # output times after a wave reached an end wall


class SWEAdapter(Adapter):
    name = "swe"
    label = "SWE"
    colour = "tab:red"
    line_style = "--"
    settings_class = SWESettings
    resolution_key = "swe.dx"
    code_package = "swe"
    notes_class = SWENotes
    unsupported = {"moving_gate": "the analytical solution assumes an instantaneous release"}
    reference = True

    def display_label(self, scene: Scene) -> str:
        return "SWE (Ritter)" if scene.h1 == 0 else "SWE (Stoker)"

    def resolution(self, scene: Scene) -> float:
        return self.settings(scene).sampling(scene.length)

    def setting_refusals(self, scene: Scene) -> list[tuple[str, Any, str]]:
        """At most MAX_SAMPLES samples along the tank (each output time writes a row per sample)."""
        samples = scene.length / self.resolution(scene)
        if samples > MAX_SAMPLES:
            return [("swe.dx", self.settings(scene).dx, f"gives {samples:.3g} samples along the tank; at most "
                     f"{MAX_SAMPLES} (swe.dx >= {scene.length / MAX_SAMPLES:.3g} m)")]
        return []

    def estimate(self, scene: Scene) -> Estimate:
        """Profile samples x (front samples + output times), at SECONDS_PER_SAMPLE; the tables in memory."""
        samples = scene.length / self.resolution(scene)
        evaluations = samples * (scene.front_samples + len(scene.times))
        return Estimate(evaluations * SECONDS_PER_SAMPLE, samples * len(scene.times) * BYTES_PER_SAMPLE, samples, 0,
                        f"{samples:.3g} samples x {scene.front_samples + len(scene.times)} times")

    def run(self, scene: Scene, folder: Path, options: RunOptions) -> RunOutput:
        """The solution has no walls: profiles and probe pressures are written only while it holds (before the
        rarefaction reaches the back wall and the front the far wall), fronts until the far wall. A probe's
        pressure is the hydrostatic one of the depth above it, rho g max(eta(x) - y, 0) (shallow water has no
        vertical acceleration)."""
        sol = solution(scene)
        dx = self.resolution(scene)
        x = np.arange(0.0, scene.length + 0.5 * dx, dx)
        t_front_end = min(scene.end_time, front_arrival(scene))
        t_back = back_wall_time(scene)
        tf = np.linspace(0.0, t_front_end, scene.front_samples)
        # the common front definition applied to the exact profile (on a dry bed it trails Ritter's tip x0 + 2 c0 t)
        xf = [front_from_profile(x, sol.depth(x, t), scene.h0, scene.h1) for t in tf]
        tables = {"fronts": {"t": tf, "x_front": np.array(xf)}}
        valid = [t for t in scene.times if t <= min(t_back, t_front_end)]
        notes = SWENotes(resolution_m=dx, h2=sol.h2, u2=sol.u2, shock_speed=sol.shock_speed,
                         valid_until_back_wall_s=t_back, front_valid_until_s=t_front_end,
                         profiles_skipped=[t for t in scene.times if t not in valid])
        if valid:
            tt = np.repeat(valid, x.size)
            xx = np.tile(x, len(valid))
            if scene.wants("profile"):
                tables["profiles"] = {"t": tt, "x": xx, "eta": np.concatenate([sol.depth(x, t) for t in valid])}
            if scene.wants("velocity"):
                tables["velocity"] = {"t": tt, "x": xx, "u": np.concatenate([sol.velocity(x, t) for t in valid])}
        held = tf[tf <= min(t_back, t_front_end)]
        if scene.probes and held.size:
            px, py = np.array(scene.probes).T
            p = [WATER_DENSITY * scene.g * np.maximum(sol.depth(px, t) - py, 0.0) for t in held]
            tables["pressure"] = pressure_table(held, scene.probes, np.array(p))
        return RunOutput(tables, notes, steps=0, dof=int(x.size))
