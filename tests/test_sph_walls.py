"""The wall-particle boundary (`sph.walls = "particles"`, sph/wall_particles.py, Adami, Hu & Adams 2012) against
still water and a dam break, and the SPH pressure probe against the hydrostatic pressure."""
import math
from pathlib import Path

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


def _back_wall_stack(walls: str, tmp_path) -> tuple[float, float, dict]:
    """Koshizuka & Oka's column at h0/10 through the harness: at its last figure time (0.272 s) the highest particle
    within 2 dr of the back wall and the run's own free surface 4 dr from it (profiles.csv), over dr; the run's
    stability record."""
    import pandas as pd

    from comparisons.adapters.base import RunOptions
    from comparisons.adapters.sph_particles import FIGURE_PARTICLES, read_figure_particles
    from comparisons.runs import run_scene
    from comparisons.scene import load_scene
    path = Path(__file__).resolve().parent.parent / "scenes" / "exp_koshizuka_oka.toml"
    dr = load_scene(path).h0 / 10
    scene = load_scene(path, {"sph": {"dr": dr, "walls": walls, "dt": 0.0}, "output": {"probes": [[0.0, 0.1]]}})
    record = run_scene(scene, "sph", tmp_path / walls, RunOptions(progress=False))
    assert record.status == "ok", record.reason
    folder = tmp_path / walls / scene.name / "sph"
    t, frame = max(read_figure_particles(folder / FIGURE_PARTICLES).items())
    profile = pd.read_csv(folder / "profiles.csv")
    profile = profile[np.isclose(profile.t, t)].sort_values("x")
    top = frame["y"][frame["x"] < 2 * dr].max()
    pressure = pd.read_csv(folder / "pressure.csv")
    assert len(pressure) == scene.front_samples and pressure.t.iloc[0] == 0.0
    at_rest = pressure.p.iloc[0] / (RHO0 * G * (scene.h0 - 0.1))  # the released lattice is hydrostatic
    return top / dr, np.interp(4 * dr, profile.x, profile.eta) / dr, {**record.notes["stability"], "p0": at_rest}


def test_wall_particles_remove_the_back_wall_stack_of_the_lennard_jones_walls(tmp_path):
    """The Lennard-Jones walls cut the kernel of the particles next to them, which then hold on to the back wall
    above the water (measured at t = 0.272 s, h0/10: 3 dr above the surface 4 dr away); with wall particles the
    particles at the wall stay within half a spacing of that surface (measured 0.15 dr), and no particle comes
    within 0.45 dr of a wall in either model (measured 0.47 dr). A probe on the back wall reads the hydrostatic
    pressure of the released column within 2 % (the wall-side half of its support is empty; each particle's
    pressure is carried to the probe's height)."""
    lj_top, lj_surface, lj = _back_wall_stack("lennard-jones", tmp_path)
    wp_top, wp_surface, wp = _back_wall_stack("particles", tmp_path)
    assert abs(wp_top - wp_surface) < 0.5
    assert lj_top - lj_surface > 5 * abs(wp_top - wp_surface)
    assert min(lj["min_wall_gap_over_dr"], wp["min_wall_gap_over_dr"]) > 0.45
    assert abs(lj["p0"] - 1) < 0.02 and abs(wp["p0"] - 1) < 0.02, (lj["p0"], wp["p0"])
