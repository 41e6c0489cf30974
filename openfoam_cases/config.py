"""Settings of the generated interFoam (VOF, water + air) cases; the `[openfoam]` table of a scene file."""
from dataclasses import dataclass, field

MIN_CELLS_H0 = 4  # cells across the reservoir depth, the least that resolves the collapse at all


def _f(default, unit, doc, **limits):
    return field(default=default, metadata={"unit": unit, "doc": doc, **limits})


@dataclass(frozen=True)
class FoamSettings:
    cell: float = _f(0.0, "m", "uniform square cell size; 0 = h0/20", ge=0.0)
    max_co: float = _f(0.5, "-", "maxCo of the adjustable time step", gt=0.0, le=5.0)
    max_alpha_co: float = _f(0.5, "-", "maxAlphaCo of the adjustable time step", gt=0.0, le=5.0)
    max_dt: float = _f(0.05, "s", "largest time step allowed", gt=0.0)
    ranks: int = _f(1, "-", "MPI ranks (decomposePar + mpirun); 1 = serial", ge=1, le=4096)
    interface: str = _f("tracer", "-", "water-water interface method: 'tracer' (scalarTransport) or 'multiphase'",
                        choices=("tracer", "multiphase"))

    def cell_size(self, h0: float) -> float:
        """The requested cell size: cell, or h0 / 20 when it is 0."""
        return self.cell or h0 / 20
