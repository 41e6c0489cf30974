"""What a run is asked to do, in the solver's own terms (no scene), and how a run fails."""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

from sph.config import SPHSettings
from sph.geometry import Geometry

RHO0 = 1000.0
G = 9.81  # the default gravity, for standalone use: a run takes `Problem.g`


@dataclass(frozen=True)
class Problem:
    """Everything the solver needs to know, in the solver's own terms (no scene)."""
    geometry: Geometry
    settings: SPHSettings
    end_time: float
    output_times: tuple[float, ...]
    sample_times: tuple[float, ...] = ()
    lift_speed: float | None = None  # None: instantaneous release
    g: float = G


@dataclass(frozen=True)
class Resolution:
    """The resolution a run uses: the particle spacing dr (`SPHSettings.spacing`), the smoothing length
    h = h_factor dr and the particle mass rho0 dr^2 (kg per m of span)."""
    dr: float
    h: float
    particle_mass: float


def resolution(problem: Problem) -> Resolution:
    """The resolution the solver uses for `problem` (the one place it is derived)."""
    s = problem.settings
    dr = s.spacing(problem.geometry.h0)
    return Resolution(dr=dr, h=s.h_factor * dr, particle_mass=RHO0 * dr**2)


# Settings that change how a run is carried out but not its answer (the backends agree to rounding): a run may
# resume with others.
NOT_IN_FINGERPRINT = ("threads", "checkpoint_every_s", "vtk", "backend")


def fingerprint(problem: Problem) -> str:
    """SHA-256 of the geometry, settings (less NOT_IN_FINGERPRINT), gate and gravity of `problem`: a checkpoint
    carries it and resumes only into the same problem. The times are left out, so that a run can be extended
    to a later end; `stops` says which of them a checkpoint must agree on."""
    content = dataclasses.asdict(problem)
    for key in ("end_time", "output_times", "sample_times"):
        content.pop(key)
    for key in NOT_IN_FINGERPRINT:
        content["settings"].pop(key)
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=repr).encode()).hexdigest()


def stops(problem: Problem) -> list[float]:
    """The times a run lands on exactly: every output and sample time and the end."""
    return sorted(set(problem.output_times) | set(problem.sample_times) | {problem.end_time})


class RunFailed(RuntimeError):
    """A guard or a bound stopped the run; the message names the value, the particle and the step."""
