"""A switched-off term is compiled out, and the result changes the way the term predicts.

Same collapse (Koshizuka & Oka column, 16 particles across, 0.15 s) with each term on and off:
- Shepard filter off: the density field is noisier (larger spread of rho_i about its kernel average);
- artificial viscosity off (alpha = 0): less kinetic energy is dissipated;
- tensile term off: more particle pairs come closer than dr/2 (clumping);
- delta-SPH density diffusion on (it is off by default): the density field is smoother.
"""
import numpy as np
import pytest

from sph.config import SPHSettings
from sph.geometry import Geometry
from sph.kernel import w_np
from sph.problem import Problem
from sph.scheme import Switches, make_rates
from sph.solver import Solver
from sph_helpers import pairs_brute_force

L = 0.146
GEO = Geometry(length=4 * L, height=4 * L, gate_x=L, h0=2 * L, h1=0.0)
T_END = 0.15


def _run(**settings):
    s = Solver(Problem(GEO, SPHSettings(dr=L / 16, vtk=False, **settings), T_END, (T_END,)))
    s.set_gate("none")
    while s.time.t < T_END:
        s.advance(T_END)
    st = s.state
    pairs = np.array(sorted(pairs_brute_force(st.x, st.y, 2 * s.h))).T
    i, j = pairs
    d = np.hypot(st.x[i] - st.x[j], st.y[i] - st.y[j])
    wij, m = w_np(d, s.h), s.consts.mass
    num, den = np.zeros(st.size), np.zeros(st.size)
    for a, b in ((i, j), (j, i)):
        np.add.at(num, a, m * wij)
        np.add.at(den, a, m / st.rho[b] * wij)
    return {"rho_noise": float(np.std(st.rho - num / den)), "close_pairs": int((d < 0.5 * s.dr).sum()),
            "kinetic": float(0.5 * m * (st.u**2 + st.v**2).sum()), "switches": s.switches}


@pytest.fixture(scope="module")
def base():
    return _run()


def test_switches_select_distinct_compiled_loops():
    assert make_rates(Switches(tensile=False)) is not make_rates(Switches())
    assert make_rates(Switches()) is make_rates(Switches())  # compiled once per process


def test_shepard_filter_smooths_density(base):
    off = _run(shepard_every=0)
    assert off["rho_noise"] > 1.5 * base["rho_noise"], (off, base)


def test_viscosity_dissipates_energy(base):
    off = _run(alpha=0.0)
    assert off["switches"].viscosity is False
    assert off["kinetic"] > base["kinetic"], (off, base)


def test_tensile_term_prevents_clumping(base):
    off = _run(tensile=False)
    assert off["switches"].tensile is False
    assert off["close_pairs"] > base["close_pairs"], (off, base)


def test_density_diffusion_smooths_density(base):
    on = _run(density_diffusion=0.1)
    assert on["switches"].density_diffusion and not base["switches"].density_diffusion
    assert on["rho_noise"] < 0.7 * base["rho_noise"], (on, base)


def test_a_fixed_time_step_compiles_out_the_viscous_step_limit():
    """With sph.dt fixed the largest |mu_ij| is not needed: the loop without it gives the same rates, bit for bit,
    and no mu (the limit's input) at all."""
    fixed = Solver(Problem(GEO, SPHSettings(dr=L / 16, vtk=False, dt=1e-4), T_END, (T_END,)))
    adaptive = Solver(Problem(GEO, SPHSettings(dr=L / 16, vtk=False), T_END, (T_END,)))
    assert (fixed.switches.time_step_limit, adaptive.switches.time_step_limit) == (False, True)
    fixed.set_gate("none")
    for _ in range(20):
        fixed.advance(T_END)
    st = fixed.state
    args = (st.x, st.y, st.u, st.v, st.rho, fixed.boundary(fixed.time.t))
    without = [a.copy() for a in fixed.rates(*args)]
    fixed.rates_fn = adaptive.rates_fn
    with_limit = fixed.rates(*args)
    for a, b in zip(without[:5], with_limit[:5]):
        assert np.array_equal(a, b)
    assert np.all(without[5] == 0.0) and with_limit[5].max() > 0.0
