"""The wall-particle boundary (`sph.walls = "particles"`, sph/wall_particles.py, Adami, Hu & Adams 2012) against
still water and a dam break, and the SPH pressure probe against the hydrostatic pressure."""
import math

import numpy as np
import pytest

from comparisons.adapters.sph_particles import probe_pressure
from sph import wall_particles
from sph.config import SPHSettings, backend_refusals
from sph.geometry import Geometry
from sph.problem import RHO0, Problem
from sph.solver import Solver

G = 9.81
H, L, DR = 0.2, 0.4, 0.2 / 16  # the still-water tank of test_sph_physics, 16 layers


def test_the_lattices_fill_the_support_behind_every_wall_and_the_corners():
    """Every point of the fluid domain's boundary strip (within dr/2 of a wall) has wall particles all round it
    out to 2h: the layers behind the bed and both end walls reach 2h, the bed's reach past the end walls."""
    geo = Geometry(length=L, height=0.3, gate_x=L, h0=H, h1=0.0)
    h = 1.3 * DR
    wall = wall_particles.build(geo, DR, h)
    assert wall_particles.layers(DR, h) == 3
    for x, y in ((0.5 * DR, 0.5 * DR), (L - 0.5 * DR, 0.5 * DR), (0.2, 0.5 * DR), (0.5 * DR, 0.2)):
        outside = (wall.x < 0) | (wall.x > L) | (wall.y < 0)
        assert np.all(outside)
        # a full ring of wall particles: the count within 2h of the mirror point equals the lattice's full count
        d = np.hypot(wall.x - x, wall.y - y)
        lattice = np.arange(-5, 6) * DR
        X, Y = np.meshgrid(x + lattice - (x % DR) + 0.5 * DR, y + lattice - (y % DR) + 0.5 * DR)
        want = np.count_nonzero((np.hypot(X - x, Y - y) < 2 * h) & ((X < 0) | (X > L) | (Y < 0)))
        assert np.count_nonzero(d < 2 * h) == want
    assert np.unique(np.round(np.c_[wall.x, wall.y] / DR, 6), axis=0).shape[0] == wall.x.size  # no doubles


def _still(walls: str, delta: float) -> tuple[Solver, dict]:
    """The closed tank after 2 s of rest (3.5 sloshing periods), sampled 21 times over its last 0.57 s."""
    geo = Geometry(length=L, height=0.3, gate_x=L, h0=H, h1=0.0)
    s = Solver(Problem(geo, SPHSettings(dr=DR, vtk=False, walls=walls, density_diffusion=delta), end_time=2.0,
                       output_times=(2.0,)))
    s.set_gate("none")
    st, h = s.state, s.h
    out: dict = {"bed": [], "mid": [], "wall": [], "speed": [], "gap": []}
    px = np.linspace(0.1, 0.3, 9)
    for t_stop in np.linspace(1.43, 2.0, 21):
        while s.time.t < t_stop - 1e-12:
            s.advance(t_stop)
        p, surface = s.pressure(), st.y.max() + 0.5 * DR
        probes = probe_pressure(st.x, st.y, p, st.rho, s.consts.mass / st.rho, np.r_[px, px], np.r_[0 * px, 0 * px + 0.1],
                                h, G)
        out["bed"].append(probes[:9].mean() / (RHO0 * G * surface))
        out["mid"].append(probes[9:].mean() / (RHO0 * G * (surface - 0.1)))
        w = s.wall
        first = (w.y < 0) & (w.y > -DR) & (w.x > 0.1) & (w.x < 0.3)
        if first.any():
            out["wall"].append(w.p[first].mean() / (RHO0 * G * (surface + 0.5 * DR)))
        out["speed"].append(np.hypot(st.u, st.v).max() / math.sqrt(G * H))
        out["gap"].append(min(st.y.min(), st.x.min(), L - st.x.max()) / DR)
    return s, out


def test_wall_particles_hold_still_water_at_the_hydrostatic_bed_pressure():
    """Wall particles, delta-SPH 0.1: the bed pressure (the probe on the bed, and the first wall layer's own
    pressure) within 1 % of rho g H over the last 0.57 s of 2 s; mid-depth within 2 %: the cubic spline's gradient
    sums to 1.0105 over the square lattice at h = 1.3 dr (-sum_j x_j dW/dx), so the discrete hydrostatic balance
    holds a pressure gradient 1 % below rho g (measured: bed 0.8 % low, mid-depth 1.3 %). Speeds stay below
    2 % of sqrt(g H) (the Lennard-Jones test allows 10 %) and no particle comes closer to a wall than 0.45 dr:
    the lattice's first layer starts at dr/2 and its own weight compresses it by rho g H / (2 B) (measured
    0.46 dr)."""
    _, m = _still("particles", 0.1)
    assert abs(np.mean(m["bed"]) - 1) < 0.01, m["bed"]
    assert abs(np.mean(m["wall"]) - 1) < 0.01, m["wall"]
    assert abs(np.mean(m["mid"]) - 1) < 0.02, m["mid"]
    assert max(m["speed"]) < 0.02, m["speed"]
    assert min(m["gap"]) > 0.45, m["gap"]


def test_the_cuda_backend_refuses_wall_particles():
    refused = backend_refusals(SPHSettings(backend="cuda", walls="particles"))
    assert [key for key, _, _ in refused] == ["sph.walls"]
    with pytest.raises(ValueError, match="sph.walls = 'sticky' is not one of"):
        SPHSettings(walls="sticky")
