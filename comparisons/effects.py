"""Effects: what a scene calls for, derived from its keys, and which solver can represent which.

A solver is run only on scenes whose effects it represents (each adapter lists those it cannot, with the
reason); otherwise its run is recorded as `not-applicable` with the reason (never faked). Solvers switch on
only the effects listed here.
"""
from __future__ import annotations

from comparisons.adapters import REGISTRY
from comparisons.adapters.swe import back_wall_time, front_arrival
from comparisons.scene import Scene

EFFECTS = {
    "wet_bed": "tail water downstream of the gate (h1 > 0)",
    "moving_gate": "the gate is lifted at a finite speed",
    "two_bodies": "reservoir and tail water tracked as two bodies (the interface is asked for)",
    "far_wall_impact": "the front reaches the downstream wall before the end time",
    "back_wall_reflection": "the rarefaction reaches the back wall before the end time",
}


def scene_effects(scene: Scene) -> list[str]:
    """The effects `scene` calls for, in the order of EFFECTS."""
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
    unsupported = REGISTRY[solver].unsupported
    reasons = [f"{e}: {unsupported[e]}" for e in scene_effects(scene) if e in unsupported]
    return "; ".join(reasons) or None
