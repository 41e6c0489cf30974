"""The WCSPH solver against still water, experiment, the Stoker solution, conservation laws and itself."""
import json
import math
import os
import signal
import subprocess
import sys
import time

import numba
import numpy as np
import pandas as pd
import pytest

from comparisons.contract import read_run
from comparisons.experiments import front_data
from comparisons.interfaces import shapes
from comparisons.runs import run_scene
from comparisons.scene import load_scene
from sph.config import SPHSettings
from sph.geometry import Geometry
from sph.problem import RHO0, Problem
from sph.solver import Solver
from sph.terms import GAMMA
from swe import DamBreak

G = 9.81

# Koshizuka & Oka (1996): column L = 0.146 m wide, 2L high, in a 4L tank; 20 particles across the column.
KO_SCENE = """
name = "ko"
source = "Koshizuka & Oka (1996), coarse"
[tank]
length = 0.584
height = 0.584
gate_x = 0.146
[water]
h0 = 0.292
[output]
end_time = 0.24
times = [0.12, 0.24]
quantities = ["profile", "front"]
front_samples = 41
[reference]
experiment = "koshizuka_oka_1996"
front = "experiment"
[sph]
dr = 0.0073
{extra}
"""

WET_SCENE = """
name = "wet"
source = "Stoker wet bed, h1/h0 = 0.25"
[tank]
length = 3.0
height = 0.4
gate_x = 1.0
[water]
h0 = 0.2
h1 = 0.05
[output]
end_time = 1.2
times = [0.6, 1.2]
quantities = ["profile", "front", "interface", "velocity"]
front_samples = 25
[sph]
dr = 0.0125
vtk = false
"""


def _scene(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return load_scene(path)


@pytest.fixture(scope="module")
def ko_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ko")
    scene = _scene(out, KO_SCENE.format(extra=""))
    record = run_scene(scene, "sph", out)
    assert record.status == "ok", record.reason
    return scene, out / "ko" / "sph", record


def test_dry_bed_collapse_against_koshizuka_oka(ko_run):
    """Front against the experiment before it reaches the far wall. Tolerance 20 %: the bed is frictionless
    and the release instantaneous, so the front runs ahead of the experiment (the study, section 3, reports
    the same), yet it must stay behind the Ritter front 2 sqrt(g h0) t, the inviscid upper bound."""
    scene, folder, _ = ko_run
    _, tables = read_run(folder)
    f = tables["fronts"]
    t_exp, x_exp = front_data("koshizuka_oka_1996", scene.gate_x, scene.g)
    keep = (t_exp > 0) & (t_exp <= f.t.max())
    assert keep.sum() >= 7
    x_sph = np.interp(t_exp[keep], f.t, f.x_front)
    rel = (x_sph - x_exp[keep]) / x_exp[keep]
    assert np.abs(rel).max() < 0.20, rel
    ritter = scene.gate_x + 2 * math.sqrt(G * scene.h0) * f.t
    assert (f.x_front <= ritter + 0.5 * scene.settings["sph"].dr).all()
    # the late front speed lies between the experiment's and Ritter's
    late = t_exp[keep] > 0.1
    v_exp = np.polyfit(t_exp[keep][late], x_exp[keep][late], 1)[0]
    v_sph = np.polyfit(f.t[f.t > 0.1], f.x_front[f.t > 0.1], 1)[0]
    assert v_exp < v_sph < 2 * math.sqrt(G * scene.h0)


def test_mass_count_and_energy(ko_run):
    """Particle count and mass exact; total energy (kinetic + gravity + Tait elastic) never above its start
    by more than 0.5 % of the potential energy released (the wall springs' energy is left out, so the sum may
    only fall)."""
    scene, folder, record = ko_run
    frames = sorted((folder / "frames").glob("frame_*.npz"))
    assert len(frames) == 2
    n0 = record.notes["particles"]
    dr = scene.settings["sph"].dr
    m = RHO0 * dr * dr
    c0 = record.notes["c0"]
    b = c0**2 * RHO0 / GAMMA

    def energy(x, y, u, v, rho):
        elastic = b * (rho ** (GAMMA - 1) / ((GAMMA - 1) * RHO0**GAMMA) + 1 / rho - GAMMA / ((GAMMA - 1) * RHO0))
        return m * (0.5 * (u**2 + v**2) + G * y + elastic).sum()

    geo = Geometry(scene.length, scene.height, scene.gate_x, scene.h0, scene.h1)
    s0 = Solver(Problem(geo, scene.settings["sph"], scene.end_time, scene.times)).state
    e0 = energy(s0.x, s0.y, s0.u, s0.v, s0.rho)
    released = m * G * (s0.y.sum() - 0.25 * scene.h0 * s0.x.size)  # pe of the column minus a spread layer
    for path in frames:
        with np.load(path) as f:
            assert f["x"].size == n0 and (f["body"] == 0).all()
            e = energy(f["x"], f["y"], f["u"], f["v"], f["rho"])
            assert e <= e0 + 0.005 * released
            assert (f["x"] > 0).all() and (f["x"] < scene.length).all() and (f["y"] > 0).all()
            # c0 = 20 sqrt(g h0) keeps the density within about 1 %: 99 % of particles within 2 %
            assert np.percentile(np.abs(f["rho"] / RHO0 - 1), 99) < 0.02


def test_vtk_frames_with_time_index(ko_run):
    import meshio
    _, folder, record = ko_run
    pvd = (folder / "frames" / "frames.pvd").read_text()
    assert pvd.count("<DataSet") == 2 and 'timestep="0.24"' in pvd
    mesh = meshio.read(folder / "frames" / "frame_0001.vtu")
    with np.load(folder / "frames" / "frame_0001.npz") as f:
        np.testing.assert_array_equal(mesh.points[:, 0], f["x"])
        np.testing.assert_allclose(mesh.point_data["rho"], f["rho"])


def test_wet_bed_against_stoker(tmp_path):
    """Bore position and the depth h2 behind it, once the initial jet has settled (t = 1.2 s, 8.4 sqrt(h0/g)).
    SWE ignores vertical accelerations and the bore's finite width; the study finds SPH bores lagging SWE.
    Tolerances: bore travel within 8 %, h2 within 10 %, u2 within 15 %. The interface leans (the study reports
    20-32 degree slopes) where SWE has a vertical contact x0 + u2 t, so its mid-depth position and its
    volume-equivalent contact (comparisons.interfaces) are compared with the contact, within 5 dr (the bore's own
    lag at this resolution is about 5 dr)."""
    scene = _scene(tmp_path, WET_SCENE)
    record = run_scene(scene, "sph", tmp_path)
    assert record.status == "ok", record.reason
    _, tables = read_run(tmp_path / "wet" / "sph")
    sol = DamBreak(scene.h0, scene.h1, scene.gate_x)
    f = tables["fronts"]
    t_end = scene.end_time
    x_sph = float(f.x_front[f.t == t_end].iloc[0])
    travel = float(sol.front(t_end)) - scene.gate_x
    assert abs(x_sph - float(sol.front(t_end))) < 0.08 * travel
    p = tables["profiles"]
    p = p[p.t == t_end]
    tail, bore = float(sol.rarefaction_tail(t_end)), float(sol.front(t_end))
    plateau = (p.x > tail + 0.1 * (bore - tail)) & (p.x < bore - 0.2 * (bore - tail))
    assert p.eta[plateau].mean() == pytest.approx(sol.h2, rel=0.10)
    last = shapes(tables["share"], scene.interface_bed_height)[-1]
    assert last.t == t_end
    for x in (last.x_mid, last.contact_x):
        assert abs(x - float(sol.contact(t_end))) < 5 * scene.settings["sph"].dr
    v = tables["velocity"]
    v = v[(v.t == t_end) & (v.x > tail + 0.1 * (bore - tail)) & (v.x < bore - 0.2 * (bore - tail))]
    assert v.u.mean() == pytest.approx(sol.u2, rel=0.15)


@pytest.mark.parametrize("delta", [0.0, 0.1])
def test_still_water_stays_still(delta):
    """Closed tank, 3.5 sloshing periods (T = 2L / sqrt(gH)). Bed pressure from the hydrostatic fit of the
    interior (away from the Lennard-Jones layer) within 2 % of rho g H on average over the last period; speeds
    below 10 % of sqrt(gH); the free surface flat within dr/2; no particle through a wall. With the delta-SPH
    density diffusion the bed pressure must hold within 1 %: its hydrostatic correction keeps the density
    stratified (measured 0.2 % off; without the correction the diffusion drains the stratification and the bed
    pressure is 1.4 % low)."""
    H, L, dr = 0.2, 0.4, 0.2 / 16
    geo = Geometry(length=L, height=0.3, gate_x=L, h0=H, h1=0.0)
    s = Solver(Problem(geo, SPHSettings(dr=dr, vtk=False, density_diffusion=delta), end_time=2.0,
                       output_times=(2.0,)))
    s.set_gate("none")
    st, h = s.state, s.h
    period = 2 * L / math.sqrt(G * H)
    t_end = 3.5 * period
    fits, speeds = [], []
    for t_stop in np.linspace(2.5 * period, t_end, 6):
        while s.time.t < t_stop - 1e-12:
            s.advance(t_stop)
        inner = (st.y > 2 * h) & (st.y < H - 2 * h) & (st.x > 2 * h) & (st.x < L - 2 * h)
        slope, p_bed = np.polyfit(st.y[inner], s.pressure()[inner], 1)
        surface = st.y.max() + 0.5 * dr
        fits.append(p_bed / (RHO0 * G * surface))
        speeds.append(np.hypot(st.u, st.v).max() / math.sqrt(G * H))
        top = st.y[st.y > H - dr]
        assert top.max() - top.min() < 0.5 * dr
        assert (st.x > 0).all() and (st.x < L).all() and (st.y > 0).all()
    assert abs(np.mean(fits) - 1) < (0.01 if delta else 0.02), fits
    assert max(speeds) < 0.10, speeds


def _short_run(threads):
    numba.set_num_threads(threads)
    geo = Geometry(length=0.6, height=0.5, gate_x=0.2, h0=0.3, h1=0.06)
    s = Solver(Problem(geo, SPHSettings(dr=0.01, vtk=False), end_time=1.0, output_times=(1.0,)))
    s.set_gate("none")
    for _ in range(60):  # crosses a Shepard step
        s.advance(1.0)
    return s


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_bit_identical_for_one_and_two_threads():
    one, two = _short_run(1), _short_run(2)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for k in ("x", "y", "u", "v", "rho"):
        assert np.array_equal(getattr(one.state, k), getattr(two.state, k)), k
    assert one.time.t == two.time.t


def test_killed_run_resumes_to_the_same_bits(tmp_path):
    """SIGKILL a run after a checkpoint, resume it, and compare with an uninterrupted run: bit-identical."""
    text = KO_SCENE.format(extra="vtk = false\ncheckpoint_every_s = 1e-9").replace("end_time = 0.24", "end_time = 0.1") \
        .replace("times = [0.12, 0.24]", "times = [0.05, 0.1]")
    path = tmp_path / "ko.toml"
    path.write_text(text)
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    cmd = [sys.executable, "-m", "comparisons.cli", "run", str(path), "--solver", "sph"]
    subprocess.run(cmd + ["--out", str(tmp_path / "full")], check=True, env=env, capture_output=True)
    proc = subprocess.Popen(cmd + ["--out", str(tmp_path / "cut")], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ckpt = tmp_path / "cut" / "ko" / "sph" / "checkpoint.npz"
    deadline = time.time() + 120
    while not (tmp_path / "cut" / "ko" / "sph" / "frames" / "frame_0000.npz").exists() and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ckpt.exists()
    killed = json.loads((tmp_path / "cut" / "ko" / "sph" / "run.json").read_text())
    assert killed["status"] == "failed" and "did not finish" in killed["reason"] and killed["files"] == {}
    with np.load(ckpt) as c:
        t_cut = float(c["scalars"][0])
    assert 0 < t_cut < 0.1
    subprocess.run(cmd + ["--out", str(tmp_path / "cut"), "--resume"], check=True, env=env, capture_output=True)
    for name in ("frame_0000.npz", "frame_0001.npz"):
        with np.load(tmp_path / "full/ko/sph/frames" / name) as a, np.load(tmp_path / "cut/ko/sph/frames" / name) as b:
            for k in ("x", "y", "u", "v", "rho"):
                assert np.array_equal(a[k], b[k]), (name, k)
    fa = pd.read_csv(tmp_path / "full/ko/sph/fronts.csv")
    fb = pd.read_csv(tmp_path / "cut/ko/sph/fronts.csv")
    assert fa.equals(fb)


def test_corrupt_checkpoint_is_refused(tmp_path):
    from sph.output import CheckpointError, load_checkpoint, save_checkpoint
    path = tmp_path / "c.npz"
    save_checkpoint(path, {"a": np.arange(1000.0)})
    assert np.array_equal(load_checkpoint(path)["a"], np.arange(1000.0))
    good = path.read_bytes()
    path.write_bytes(good[:-100])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(path)
    save_checkpoint(path, {"a": np.arange(1000.0)})
    raw = bytearray(path.read_bytes())
    at = raw.index(np.arange(1000.0)[500:501].tobytes())  # flip one stored value
    raw[at] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(path)


def test_guards_name_the_bound_the_particle_and_the_step(tmp_path):
    """A density band tighter than the flow needs fails the run with the value, the particle and the step; a
    particle put outside the tank fails the guard naming it."""
    scene = _scene(tmp_path, KO_SCENE.format(extra="density_bound = 0.002\nvtk = false"))
    record = run_scene(scene, "sph", tmp_path)
    assert record.status == "failed"
    assert "density" in record.reason and "beyond rho0 (1 +/- 0.002)" in record.reason and "step" in record.reason
    assert record.notes["t_reached"] < scene.end_time
    from sph.problem import RunFailed
    s = Solver(Problem(Geometry(1.0, 1.0, 0.5, 0.5, 0.0), SPHSettings(dr=0.05), 1.0, (1.0,)))
    s.state.y[7] = -0.01
    with pytest.raises(RunFailed, match="particle 7 left the tank"):
        s.guards.judge(*s.guards.first_bad())


def test_the_parallel_guard_reports_the_first_bad_particle_and_the_largest_deviation():
    """Several particles break guards at once: the lowest index is reported (and its own kind named), whichever
    thread found it; with none broken, the largest bulk density deviation is returned. The corrector, which runs
    the same checks in its pass, agrees."""
    from sph.guards import _first_bad
    from sph.integrate import _correct
    from sph.problem import RHO0, RunFailed
    rng = np.random.default_rng(3)
    n = 20000
    x, y = rng.uniform(0.1, 0.9, n), rng.uniform(0.1, 0.9, n)
    u, v = np.zeros(n), np.zeros(n)
    rho = RHO0 * (1.0 + rng.uniform(-0.01, 0.01, n))
    nnb = np.full(n, 20)
    nnb[:100] = 3  # a splash: its density is not checked
    rho[50] = 2.0 * RHO0
    args = (RHO0, 0.05, 1.0, nnb, 10)
    i, dev = _first_bad(x, y, u, v, rho, *args)
    assert i == -1 and dev == pytest.approx(np.abs(rho[100:] / RHO0 - 1.0).max())
    rho[15000] = 1.2 * RHO0
    u[12000] = np.nan
    x[17000] = 1.5
    assert _first_bad(x, y, u, v, rho, *args)[0] == 12000
    zero = np.zeros(n)
    assert _correct(x, y, u, v, rho, zero, zero, zero, zero, zero, 1e-3, x.copy(), y.copy(), *args)[2] == 12000
    s = Solver(Problem(Geometry(1.0, 1.0, 0.5, 0.5, 0.0), SPHSettings(dr=0.05, density_bound=0.05), 1.0, (1.0,)))
    st, guards = s.state, s.guards
    st.x, st.y, st.u, st.v, st.rho, st.nnb, st.n_active, guards.bulk = x, y, u, v, rho, nnb, n, 10
    with pytest.raises(RunFailed, match="particle 12000 has a non-finite value"):
        guards.judge(*guards.first_bad())
    u[12000] = 0.0
    with pytest.raises(RunFailed, match=rf"particle 15000 at \({x[15000]:.6g}, {y[15000]:.4g}\) m: density 1200 kg/m3 is beyond"):
        guards.judge(*guards.first_bad())
    rho[15000] = RHO0
    with pytest.raises(RunFailed, match="particle 17000 left the tank"):
        guards.judge(*guards.first_bad())
