"""The SPH building blocks against exact results and their NumPy references."""
import numpy as np
import pytest
from scipy.integrate import quad

from sph.config import SPHSettings
from sph.geometry import Geometry
from sph.kernel import dw_dr_np, w_np
from sph.neighbours import CellGrid, bin_particles, build_neighbour_list, empty_boxes, relative_reach, still_cells
from sph.problem import Problem
from sph.reference import rates_reference, shepard_reference
from sph.scheme import Switches, shepard_filter
from sph.solver import Solver
from sph_helpers import pairs_brute_force, pairs_cell_list


@pytest.mark.parametrize("h", [0.013, 1.0, 7.5])
def test_kernel_unit_integral_and_support(h):
    integral, _ = quad(lambda r: 2 * np.pi * r * w_np(r, h), 0, 2 * h, points=[h], epsabs=1e-13)
    assert integral == pytest.approx(1.0, abs=1e-10)
    assert w_np(2 * h, h) == 0 and w_np(2.0001 * h, h) == 0 and dw_dr_np(2.5 * h, h) == 0


def test_kernel_gradient_is_the_derivative():
    h = 0.37
    r = np.linspace(0.01, 1.99, 200) * h
    eps = 1e-7 * h
    fd = (w_np(r + eps, h) - w_np(r - eps, h)) / (2 * eps)
    np.testing.assert_allclose(dw_dr_np(r, h), fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())


@pytest.mark.parametrize("layout", ["random", "lattice"])
def test_cell_list_finds_exactly_the_brute_force_pairs(layout):
    rng = np.random.default_rng(3)
    if layout == "random":
        x, y = rng.uniform(0, 2.0, 1500), rng.uniform(0, 1.0, 1500)
    else:
        X, Y = np.meshgrid(np.arange(40) * 0.05 + 0.025, np.arange(20) * 0.05 + 0.025)
        x, y = X.ravel(), Y.ravel()
    radius = 0.13
    grid = CellGrid.covering(2.0, 1.0, radius)
    assert pairs_cell_list(x, y, radius, grid) == pairs_brute_force(x, y, radius)


def test_a_splash_above_the_grid_is_binned_in_its_top_row_and_keeps_its_pairs():
    """The tank is open above: particles flown higher than the grid (up to three times its height) are binned in
    its top row, none is lost, and the cell list still finds exactly the brute-force pairs; one beside or below
    the grid is left out (the caller's 'left the tank')."""
    rng = np.random.default_rng(4)
    x, y = rng.uniform(0, 2.0, 1500), np.concatenate([rng.uniform(0, 1.0, 1000), rng.uniform(1.0, 3.0, 500)])
    radius = 0.13
    grid = CellGrid.covering(2.0, 1.0, radius)
    cell, start, order = np.empty(x.size, np.int64), np.empty(grid.ncells + 1, np.int64), np.empty(x.size, np.int64)
    assert bin_particles(x, y, grid.x0, grid.y0, 1.0 / grid.size, grid.ncx, grid.ncy, cell, start, order) == x.size
    assert np.all(cell[y > grid.y0 + (grid.ncy - 1) * grid.size] // grid.ncx == grid.ncy - 2)
    assert pairs_cell_list(x, y, radius, grid) == pairs_brute_force(x, y, radius)
    for bad in ((-0.2, 0.5), (2.2, 0.5), (1.0, -0.2)):
        xb, yb = np.append(x, bad[0]), np.append(y, bad[1])
        cb, ob = np.empty(xb.size, np.int64), np.empty(xb.size, np.int64)
        assert bin_particles(xb, yb, grid.x0, grid.y0, 1.0 / grid.size, grid.ncx, grid.ncy, cb, start, ob) == x.size
        assert cb[-1] == -1


@pytest.mark.parametrize("lanes", [1, 4])
def test_verlet_lists_hold_exactly_the_pairs_within_the_radius_plus_far_padding(lanes):
    """Each list holds every particle within the radius once, and its padding (to a multiple of `lanes`) only
    particles beyond it, which the kernel gives zero weight."""
    rng = np.random.default_rng(5)
    n, radius = 1500, 0.13
    x, y = rng.uniform(0, 2.0, n), rng.uniform(0, 1.0, n)
    grid = CellGrid.covering(2.0, 1.0, radius)
    cell, start, order = np.empty(n, np.int64), np.empty(grid.ncells + 1, np.int64), np.empty(n, np.int64)
    bin_particles(x, y, grid.x0, grid.y0, 1.0 / grid.size, grid.ncx, grid.ncy, cell, start, order)
    nbr, count = np.empty((n, 64), np.uint32), np.empty(n, np.int64)
    need = build_neighbour_list(x, y, np.ones(n, np.uint8), order, cell, start, grid.ncx, radius, lanes, nbr, count)
    assert need <= nbr.shape[1]  # complete
    within, padding = set(), 0
    for i in range(n):
        js = nbr[i, :count[i]].astype(int)
        assert len(set(js.tolist())) == js.size and i not in js
        near = np.hypot(x[i] - x[js], y[i] - y[js]) < radius
        within |= {(min(i, j), max(i, j)) for j in js[near]}
        padding += int((~near).sum())
        assert np.all(near[:near.sum()])  # the padding comes after the pairs
    assert within == pairs_brute_force(x, y, radius)
    assert np.mean(count % lanes == 0) > 0.99
    assert padding == 0 if lanes == 1 else padding > 0.5 * n
    # a row one slot too narrow is reported as incomplete (the caller widens and rebuilds), one just wide enough
    # gives the same lists
    short = np.empty((n, need - 1), np.uint32)
    assert build_neighbour_list(x, y, np.ones(n, np.uint8), order, cell, start, grid.ncx, radius, lanes, short,
                                np.empty(n, np.int64)) > short.shape[1]
    fits, fit_count = np.empty((n, need), np.uint32), np.empty(n, np.int64)
    build_neighbour_list(x, y, np.ones(n, np.uint8), order, cell, start, grid.ncx, radius, lanes, fits, fit_count)
    assert np.array_equal(fit_count, count)
    assert all(np.array_equal(fits[i, :count[i]], nbr[i, :count[i]]) for i in range(n))


@pytest.mark.parametrize("flow", ["translation", "shear", "noise"])
def test_relative_reach_bounds_how_far_near_particles_moved_apart(flow):
    """relative_reach bounds |d_i - d_j| for every two particles within two cells (d: displacement since the
    list was built), still particles included (d = 0); while it is below the skin the list holds every pair
    closer than the support, also where the particles have moved further than the usual test allows (half
    the skin); it leaves its scratch boxes as it found them."""
    rng = np.random.default_rng(11)
    n, support, skin = 2000, 0.1, 0.02
    radius = support + skin
    x0, y0 = rng.uniform(0, 2.0, n), rng.uniform(0, 1.0, n)
    moving = x0 < 1.2  # the rest are still, and come after the moving ones
    order0 = np.argsort(~moving, kind="stable")
    x0, y0, n_moving = x0[order0].copy(), y0[order0].copy(), int(moving.sum())
    grid = CellGrid.covering(2.0, 1.0, radius)
    cell, start, order = np.empty(n, np.int64), np.empty(grid.ncells + 1, np.int64), np.empty(n, np.int64)
    bin_particles(x0, y0, grid.x0, grid.y0, 1.0 / grid.size, grid.ncx, grid.ncy, cell, start, order)
    nbr, count = np.empty((n, 128), np.uint32), np.empty(n, np.int64)
    assert build_neighbour_list(x0, y0, np.ones(n, np.uint8), order, cell, start, grid.ncx, radius, 1, nbr,
                                count) <= nbr.shape[1]
    listed = {(i, int(j)) for i in range(n) for j in nbr[i, :count[i]]}
    still = still_cells(cell, n_moving, grid.ncells)
    boxes = tuple(np.empty(grid.ncells) for _ in range(4))
    empty_boxes(still, *boxes)
    before = [b.copy() for b in boxes]
    window, runs = tuple(np.empty(grid.ncells) for _ in range(4)), np.empty(n, np.int64)
    for amplitude in (0.005, 0.02, 0.05, 0.2):
        dx, dy = np.zeros(n), np.zeros(n)
        m = slice(0, n_moving)
        ramp = np.clip(1.1 - x0[m], 0.0, 1.0)  # no motion next to the still water
        if flow == "translation":
            dx[m], dy[m] = amplitude * ramp, 0.5 * amplitude * ramp
        elif flow == "shear":
            dx[m] = amplitude * ramp * y0[m]
        else:
            dx[m], dy[m] = rng.uniform(-amplitude, amplitude, (2, n_moving))
        x, y = x0 + dx, y0 + dy
        moved = float(np.hypot(dx, dy).max())
        bound = relative_reach(x, y, x0, y0, cell, n_moving, still, grid.ncx, grid.ncy, grid.size, support, moved,
                               boxes, window, runs)
        assert all(np.array_equal(a, b) for a, b in zip(boxes, before))
        if 2 * moved >= 2 * grid.size - support:
            assert bound == np.inf
            continue
        cx, cy = cell % grid.ncx, cell // grid.ncx
        near = (np.abs(cx[:, None] - cx[None, :]) <= 2) & (np.abs(cy[:, None] - cy[None, :]) <= 2)
        rel = np.hypot(dx[:, None] - dx[None, :], dy[:, None] - dy[None, :])
        assert rel[near].max() <= bound + 1e-15
        if bound < skin:
            assert {(i, j) for i, j in pairs_brute_force(x, y, support) if i < n_moving} <= listed
        if amplitude == 0.02 and flow != "noise":
            assert 2 * moved > skin > bound  # the usual test would have rebuilt this list
        if amplitude == 0.02 and flow == "noise":
            assert np.isfinite(bound) and bound > skin  # incoherent motion of a skin: the list must be rebuilt


def _disturbed_solver(switches=None, **settings):
    geo = Geometry(length=0.6, height=0.5, gate_x=0.25, h0=0.2, h1=0.05)
    solver = Solver(Problem(geo, SPHSettings(dr=0.02, vtk=False, **settings), end_time=1.0, output_times=(1.0,)))
    rng = np.random.default_rng(7)
    st = solver.state
    n = st.size
    st.x = st.x + rng.uniform(-0.004, 0.004, n)
    st.y = np.abs(st.y + rng.uniform(-0.004, 0.004, n))
    st.u, st.v = rng.normal(0, 0.3, n), rng.normal(0, 0.3, n)
    st.rho = st.rho * (1 + rng.normal(0, 0.003, n))
    return solver


@pytest.mark.parametrize("tensile,alpha,xsph,delta", [(True, 0.02, 0.5, 0.0), (False, 0.0, 0.0, 0.0),
                                                       (True, 0.3, 0.0, 0.0), (True, 0.02, 0.5, 0.1)])
def test_numba_rates_match_the_numpy_reference(tensile, alpha, xsph, delta):
    s = _disturbed_solver(tensile=tensile, alpha=alpha, xsph_eps=xsph, pairing_fix=tensile, density_diffusion=delta)
    s.set_gate("none")
    st = s.state
    got = s.rates(st.x, st.y, st.u, st.v, st.rho, s.boundary(0.0))[:5]
    want = rates_reference(st.x, st.y, st.u, st.v, st.rho, s.boundary(0.0), s.consts, s.switches)
    assert s.switches == Switches(viscosity=alpha > 0, tensile=tensile, xsph=xsph > 0, pairing_fix=tensile,
                                  density_diffusion=delta > 0, time_step_limit=True)
    for g, r in zip(got, want):
        np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-9 * np.abs(r).max())


def test_shepard_filter_matches_reference():
    s = _disturbed_solver()
    st = s.state
    s.lists.build(st.x, st.y)
    out = np.empty(st.size)
    shepard_filter(st.x, st.y, st.rho, st.active, s.lists.nbr, s.lists.count, s.wall, s.h, s.consts.mass, out)
    np.testing.assert_allclose(out, shepard_reference(st.x, st.y, st.rho, s.h, s.consts.mass), rtol=1e-12)


def test_every_force_evaluation_of_a_run_sees_every_pair_within_the_support():
    """A tracked wet-bed dam break: at every force evaluation each active particle's Verlet list holds every
    particle within 2h (found by brute force), also where the list has outlived the usual test (a particle
    moved half the skin; under that test there would be none), which it does for a share of the evaluations."""
    from sph.lists import SKIN, max_displacement
    geo = Geometry(length=2.0, height=0.4, gate_x=0.3, h0=0.2, h1=0.05)
    s = Solver(Problem(geo, SPHSettings(dr=0.01, vtk=False, activity=True), end_time=1.0, output_times=(1.0,)))
    s.set_gate("none")
    s.start_activity()
    rates, checked, beyond = s.rates_fn, [0], [0]

    def verified(x, y, *rest):
        na = s.state.n_active
        d2 = (x[:na, None] - x[None, :]) ** 2 + (y[:na, None] - y[None, :]) ** 2
        np.fill_diagonal(d2[:, :na], np.inf)
        for i in range(na):
            assert set(np.flatnonzero(d2[i] < (2 * s.h) ** 2)) <= set(s.lists.nbr[i, :s.lists.count[i]].tolist()), i
        checked[0] += 1
        beyond[0] += 2 * max_displacement(x, y, *s.lists.built_at) >= SKIN * s.h
        return rates(x, y, *rest)
    s.rates_fn = verified
    while s.time.step < 300:
        s.advance(1.0)
    assert s.state.n_active < s.state.size  # still particles were neighbours throughout
    assert checked[0] == 600 and beyond[0] >= 20
