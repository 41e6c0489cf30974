"""A 2D weakly compressible SPH solver (Numba) implementing the method of Jian et al. (2015)."""
from sph.config import SPHSettings

__all__ = ["SPHSettings"]
