"""Generated OpenFOAM interFoam (VOF, water + air) dam-break cases: write, run, read back."""
from openfoam_cases.case import CaseError, DamBreakCase, write_case
from openfoam_cases.config import FoamSettings
from openfoam_cases.reader import Frame, Grid, Results, depth, mean_velocity, water_volume
from openfoam_cases.runner import FoamNotFound, RunResult, find_tool, foam_environment, run_case

__all__ = ["CaseError", "DamBreakCase", "FoamNotFound", "FoamSettings", "Frame", "Grid", "Results", "RunResult",
           "depth", "find_tool", "foam_environment", "mean_velocity", "run_case", "water_volume",
           "write_case"]
