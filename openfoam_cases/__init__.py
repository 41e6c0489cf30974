"""Generated OpenFOAM interFoam (VOF, water + air) dam-break cases: write, run, read back."""
from openfoam_cases.config import FoamSettings

__all__ = ["FoamSettings"]
