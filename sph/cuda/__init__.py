"""The CUDA backend of the solver (`sph.backend = "cuda"`): the same scheme on one NVIDIA GPU through numba-cuda,
float64. Importing it imports numba.cuda, which a run on the CPU backend never does (`sph.simulate.make_solver`)."""
from sph.cuda.solver import CudaSolver

__all__ = ["CudaSolver"]
