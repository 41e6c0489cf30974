"""The solver's parts: the one resolution rule, gravity from the problem, and a checkpoint through the parts'
own `checkpoint_arrays` / `restore`."""
import math

import numpy as np
import pytest

from sph.config import SPHSettings
from sph.geometry import Geometry
from sph.problem import RHO0, Problem, resolution
from sph.solver import Solver

GEO = Geometry(length=0.6, height=0.5, gate_x=0.2, h0=0.3, h1=0.06)


def test_the_spacing_default_is_h0_over_20_and_the_solver_uses_it():
    assert SPHSettings().spacing(0.3) == pytest.approx(0.015) and SPHSettings(dr=0.02).spacing(0.3) == 0.02
    s = Solver(Problem(GEO, SPHSettings(vtk=False, h_factor=1.2), 1.0, (1.0,)))
    res = resolution(s.problem)
    assert (res.dr, res.h, res.particle_mass) == (s.dr, s.h, s.consts.mass) == (0.015, 1.2 * 0.015, RHO0 * 0.015**2)


def test_every_part_takes_gravity_from_the_problem():
    s = Solver(Problem(GEO, SPHSettings(dr=0.03, vtk=False, activity=True), 1.0, (1.0,), g=3.7))
    assert s.consts.g == s.guards.g == s.activity.g == 3.7
    assert s.c0 == 20.0 * math.sqrt(3.7 * GEO.h0) and s.consts.lj_strength == 5.0 * 3.7 * GEO.h0


def test_a_solver_restored_from_its_parts_arrays_goes_on_bit_identical():
    """Advanced 30 steps, one solver's parts are read into a new one (`Solver.checkpoint_arrays` and `restore`, as
    `sph.record.Recorder` does through a file); both then take 50 more steps, across a Shepard filter."""
    def solver():
        s = Solver(Problem(GEO, SPHSettings(dr=0.02, vtk=False, activity=True), 1.0, (1.0,)))
        s.set_gate("none")
        return s

    a = solver()
    a.start_activity()
    for _ in range(30):
        a.advance(1.0)
    b = solver()
    b.restore({k: np.array(v, copy=True) for k, v in a.checkpoint_arrays().items()})
    for s in (a, b):
        for _ in range(50):
            s.advance(1.0)
    assert a.time.t == b.time.t and a.time.step == b.time.step and a.interactions == b.interactions
    for k in ("x", "y", "u", "v", "rho", "id", "active"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k
