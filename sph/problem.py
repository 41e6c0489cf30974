"""What a run is asked to do, in the solver's own terms (no scene), and how a run fails."""
from __future__ import annotations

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


class RunFailed(RuntimeError):
    """A guard or a bound stopped the run; the message names the value, the particle and the step."""
