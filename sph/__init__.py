"""A 2D weakly compressible SPH solver (Numba) implementing the method of Jian et al. (2015)."""
import os

import llvmlite.binding as _llvm

# Numba's OpenMP threads wait at the end of each parallel loop. Spinning for ever takes the cores from the threads
# still working on a shared machine, and sleeping at once costs a wake-up per loop on a quiet one; so they spin
# briefly, then sleep (measured in commit 1fc5087). Set either variable to override.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("GOMP_SPINCOUNT", "20000")

# LLVM peels the first pass of a loop whose body is below a size threshold. The pair loop with all terms is just
# above it and one without XSPH or the viscosity just below, so switching a term off added a scalar pair (as costly
# as a vector pass over four pairs) to every particle and made the loop slower than with every term (commit
# e86160b). With peeling off, every variant compiles to the same loop shape and a term that is off saves its share
# (`make bench`, sph_terms.json). The option is process-wide.
_llvm.set_option("sph", "-unroll-peel-max-count=0")

from sph.config import SPHSettings  # noqa: E402

__all__ = ["SPHSettings"]
