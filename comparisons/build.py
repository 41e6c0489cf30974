"""The build a run's numbers came from, beside its code: the numeric libraries' versions and the CPU the Numba kernels
were compiled for.

Two runs of the same code and scene agree bit for bit only on one build. The fastmath kernels vectorise their sums
for the CPU that LLVM targets (NUMBA_CPU_NAME when set, else the host's), and NumPy and SciPy sit under every
extraction: a 1 mm near-field run's front parted in its ninth digit at 0.067 s between kernels built for znver3
and for znver4 (one build gives the same bits on one thread or two), and the chaotic flow carried that to another
failure (comparisons.stability.reproduction_row). pyproject.toml pins these versions so that a fresh install builds
the same; the CPU it cannot pin.
"""
from __future__ import annotations

BUILD_KEYS = ("numpy", "scipy", "numba", "llvmlite", "cpu_target")


def build() -> dict:
    """This process's build: the versions of BUILD_KEYS' libraries and the CPU target of the Numba kernels."""
    import llvmlite
    import numba
    import numpy
    import scipy
    from llvmlite import binding
    return {"numpy": numpy.__version__, "scipy": scipy.__version__, "numba": numba.__version__,
            "llvmlite": llvmlite.__version__, "cpu_target": numba.config.CPU_NAME or binding.get_host_cpu_name()}


def build_of(machine_record: dict) -> dict | None:
    """The build a stored machine record names; None for a record made before builds were recorded."""
    if not all(k in machine_record for k in BUILD_KEYS):
        return None
    return {k: machine_record[k] for k in BUILD_KEYS}


def build_label(b: dict | None) -> str:
    """A build in words ("not recorded" for None)."""
    if b is None:
        return "not recorded"
    return ", ".join(f"{k} {b[k]}" for k in BUILD_KEYS[:-1]) + f", {b['cpu_target']}"
