"""Effects: what a scene calls for, derived from its keys, and which solver can represent which.

A solver is run only on scenes whose effects it represents; otherwise its run is recorded as
`not-applicable` with the reason (never faked). Solvers switch on only the effects listed here.
"""
from __future__ import annotations

import math

from comparisons.scene import G, Scene

EFFECTS = {
    "wet_bed": "tail water downstream of the gate (h1 > 0)",
    "moving_gate": "the gate is lifted at a finite speed",
    "two_bodies": "reservoir and tail water tracked as two bodies (the interface is asked for)",
    "far_wall_impact": "the front reaches the downstream wall before the end time",
    "back_wall_reflection": "the rarefaction reaches the back wall before the end time",
}

# What each solver cannot represent, with the reason.
UNSUPPORTED = {
    "swe": {
        "moving_gate": "the analytical solution assumes an instantaneous release",
    },
    "sph": {},
    "openfoam": {
        "moving_gate": "the generated case has no moving gate (no overset or moving mesh yet)",
    },
}


def front_arrival(scene: Scene) -> float:
    """Shallow-water time at which the front reaches the downstream wall."""
    from swe import DamBreak
    return (scene.length - scene.gate_x) / DamBreak(scene.h0, scene.h1, scene.gate_x, G).shock_speed


def back_wall_time(scene: Scene) -> float:
    """Time at which the rarefaction head (speed sqrt(g h0)) reaches the back wall."""
    return scene.gate_x / math.sqrt(G * scene.h0)


def scene_effects(scene: Scene) -> list[str]:
    effects = []
    if scene.wet_bed:
        effects.append("wet_bed")
    if scene.lift_speed is not None:
        effects.append("moving_gate")
    if scene.wants("interface"):
        effects.append("two_bodies")
    if front_arrival(scene) < scene.end_time:
        effects.append("far_wall_impact")
    if back_wall_time(scene) < scene.end_time:
        effects.append("back_wall_reflection")
    return effects


def not_applicable_reason(scene: Scene, solver: str) -> str | None:
    """Why `solver` cannot run `scene`, or None when it can."""
    reasons = [f"{e}: {UNSUPPORTED[solver][e]}" for e in scene_effects(scene) if e in UNSUPPORTED[solver]]
    return "; ".join(reasons) or None
