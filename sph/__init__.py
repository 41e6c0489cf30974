"""A 2D weakly compressible SPH solver (Numba) implementing the method of Jian et al. (2015)."""
import os

# Numba's OpenMP threads wait at the end of each parallel loop; by default they spin, which on a shared machine takes
# the cores from the threads still working. Measured on 2 shared cores (load 6-8), dr = 0.03 collapse, 2 threads:
# 29-52 s spinning, 2.8 s sleeping (`export OMP_WAIT_POLICY=ACTIVE` restores spinning).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from sph.config import SPHSettings  # noqa: E402

__all__ = ["SPHSettings"]
