"""Settings of the generated interFoam (VOF, water + air) cases; the `[openfoam]` table of a scene file."""
from dataclasses import dataclass, field


def _f(default, unit, doc, **limits):
    return field(default=default, metadata={"unit": unit, "doc": doc, **limits})


@dataclass(frozen=True)
class FoamSettings:
    cell: float = _f(0.0, "m", "uniform square cell size; 0 = h0/20", ge=0.0)
    max_co: float = _f(0.5, "-", "maxCo of the adjustable time step", gt=0.0, le=5.0)
    max_alpha_co: float = _f(0.5, "-", "maxAlphaCo of the adjustable time step", gt=0.0, le=5.0)
    max_dt: float = _f(0.05, "s", "largest time step allowed", gt=0.0)
    ranks: int = _f(1, "-", "MPI ranks (decomposePar + mpirun); 1 = serial", ge=1)
    interface: str = _f("tracer", "-", "water-water interface method: 'tracer' (scalarTransport) or 'multiphase'",
                        choices=("tracer", "multiphase"))
