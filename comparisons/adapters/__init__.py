"""The registry: the one list of solvers the harness knows, each an `Adapter` (comparisons.adapters.base).

Adding a solver means one new module here with its adapter class and one line below.
"""
from __future__ import annotations

from comparisons.adapters.base import Adapter
from comparisons.adapters.openfoam import OpenFOAMAdapter
from comparisons.adapters.sph import SPHAdapter
from comparisons.adapters.swe import SWEAdapter

REGISTRY: dict[str, Adapter] = {adapter.name: adapter for adapter in (SWEAdapter(), SPHAdapter(), OpenFOAMAdapter())}
SOLVERS: tuple[str, ...] = tuple(REGISTRY)
