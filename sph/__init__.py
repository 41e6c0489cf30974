"""A 2D weakly compressible SPH solver (Numba) implementing the method of Jian et al. (2015)."""
import os

# Numba's OpenMP threads wait at the end of each parallel loop. Spinning for ever takes the cores from the threads
# still working on a shared machine (2 shared cores at load 6-8, dr = 0.03 collapse, 2 threads: 29-52 s spinning,
# 2.8 s sleeping); sleeping at once costs a wake-up per loop on a quiet one (dr = 0.015, 2 quiet threads: 4.4 s
# sleeping, 3.2 s spinning). So they spin briefly, then sleep: 20000 spins gave 3.1 s there. Set either variable
# to override.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("GOMP_SPINCOUNT", "20000")

from sph.config import SPHSettings  # noqa: E402

__all__ = ["SPHSettings"]
