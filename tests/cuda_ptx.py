"""Compile every kernel of sph.cuda.kernels to PTX for sm_90 (the H100) without a GPU, as
tests/test_sph_cuda.py asks in a process of its own: only NVVM is needed (a CUDA toolkit, or the nvidia-nvvm and
nvidia-cuda-nvrtc wheels). Prints the names compiled, as one JSON line."""
import json
import types

import numba.cuda.dispatcher
from numba import cuda
from numba import types as nt

# a device function is compiled for the current device's compute capability, and there is no device here
numba.cuda.dispatcher.get_current_device = lambda: types.SimpleNamespace(compute_capability=(9, 0))

from sph.cuda import kernels as k  # noqa: E402
from sph.scheme import Constants, Switches  # noqa: E402

f8, i8, i1, F, I = nt.float64[::1], nt.int64[::1], nt.int8[::1], nt.float64, nt.int64
SIGNATURES = {
    "fill": (i8, I), "reset": (f8, i8, I),
    "bin_cells": (f8, f8, F, F, F, I, I, i8, i8, i8),
    "scan_cells": (i8, i8), "place": (i8, i8, i8, i8), "sort_cells": (i8, i8),
    "take": (i8, f8, f8, f8, f8, f8, i1, i8, i8, i8, f8, f8, f8, f8, f8, i1, i8, i8, i8),
    "predict": (f8,) * 10 + (F,) + (f8,) * 7 + (f8, i8),
    "correct": (f8,) * 10 + (F, f8, f8, F, F, F, i8, I, f8, i8),
    "judge": (f8,) * 5 + (F, F, F, i8, I, f8, i8),
    "displacement": (f8,) * 5 + (i8,),
    "shepard": (f8, f8, f8, i8, i8, i8, I, F, F, f8),
    "closest": (f8, f8, i8, i8, i8, I, i8, I, f8),
}
compiled = []
for name, signature in SIGNATURES.items():
    cuda.compile_ptx(getattr(k, name).py_func, signature, cc=(9, 0))
    compiled.append(name)
consts = numba.typeof(Constants(*([1.0] * len(Constants._fields))))
for switches in (Switches(), Switches(viscosity=False, tensile=False, xsph=False, pairing_fix=False,
                                      density_diffusion=True, time_step_limit=False)):
    rates = (f8,) * 5 + (i8, i8, i8, I, nt.float64[:, ::1], consts) + (f8,) * 5 + (i8, f8, i8)
    cuda.compile_ptx(k.make_rates(switches).py_func, rates, cc=(9, 0))
    compiled.append(f"rates {switches}")
print(json.dumps(compiled))
