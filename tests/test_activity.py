"""Activity tracking (`sph.activity`, scene key `sph.activity`): the same answer while integrating only what moves.

The activation rules on a synthetic set, then the same scene through the harness with and without tracking, for a
section-3 wet bed (h0 = 10 m, h1 = 4.5 m, 0.5 m particles) and a section-5 channel (h1 = 3 m, 1 m particles, 500 m).
Compared at every output time: the front (wet-bed front: eta > h1 + 0.1 h0), the free surface and the interface
between the two waters. The particles that tracking leaves still must be still in the untracked run as well: there
the start-up noise of the hydrostatic lattice moves them there (measured: 0.36 dr on average, 2.3 dr at most, up to
0.08 sqrt(g h0)), but their column means of u stay below the activation speed and they do not flow away.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from comparisons.adapters.sph import problem
from comparisons.contract import read_run
from comparisons.runs import run_folder, run_scene
from comparisons.scene import load_scene
from comparisons.interfaces import shapes
from swe.dambreak import DamBreak
from sph.activity import ACTIVE, STILL, column_counts, dependence_bounds, spread_activity
from sph.geometry import build_particles

SCENES = Path(__file__).parent.parent / "scenes"
CASES = {
    "sec3_wet_bed": (SCENES / "sec3_wet_bed_h1_4.5.toml",
                     {"output": {"end_time": 6.6, "times": [2.4, 4.0, 6.6]}, "reference": {"window": [1.0, 6.6]},
                      "sph": {"dr": 0.5, "dt": 0.0}}),
    "sec5_channel": (SCENES / "sec5_channel_h1_3.toml",
                     {"tank": {"length": 500.0, "gate_x": 250.0},
                      "output": {"end_time": 12.0, "times": [4.0, 8.0, 12.0], "field_times": [],
                                 "figure_times": [12.0]},
                      "reference": {"window": [4.0, 12.0]},
                      "sph": {"dr": 1.0, "dt": 0.0, "alpha": 0.02, "density_diffusion": 0.0}}),
}
# The section-5 scenes stabilise the study's spacing with alpha = 0.1 and delta-SPH; here the study's scheme is kept,
# as in the section-3 case, so that both compare tracking on it. With delta-SPH (alpha = 0.02) at 1 m the tracked
# front was 2.07 dr from the untracked one, but 0.75 m (rms) from Stoker's where the untracked one was 4.20 m off.
# Measured (sec3 / sec5): front median difference 1.08 / 0.34 dr, its rms distance to Stoker 1.30 -> 1.95 / 2.20 ->
# 3.07 m; mean |d eta| up to 0.0117 / 0.0129 h0, while the mean distance of eta to Stoker falls by 14-27 % (the still
# water carries no start-up noise into the flow); the interface's contact differs by up to 0.93 / 1.1 dr and its
# mid-depth position by up to 0.86 / 2.1 dr.
FRONT_TOL = 2.0  # dr: median front difference, and the most the rms distance to Stoker may grow
ETA_TOL = 0.02  # h0: mean |d eta| at every output time
INTERFACE_TOL = 1.5  # dr: difference of the interface's volume-equivalent contact, at every output time
MID_DEPTH_TOL = 3.0  # dr: difference of its mid-depth position (one point of the line, so noisier)
STILL_MEAN, STILL_MAX = 0.5, 3.0  # dr: how far untracked particles stray where tracking left the water still


def test_dependence_bounds_follow_the_long_waves():
    lo, hi = dependence_bounds(2.0, 100.0, 10.0, 1.0, 9.81, 5.0)
    assert lo == pytest.approx(100.0 - 2.0 * math.sqrt(9.81 * 10.0) - 5.0)
    assert hi == pytest.approx(100.0 + 2.0 * math.sqrt(9.81 * 1.0) + 5.0)
    assert dependence_bounds(3.0, 100.0, 10.0, 0.0, 9.81, 5.0)[1] == pytest.approx(105.0)  # dry bed: nothing moves


def test_spread_activity_reaches_a_margin_beyond_the_moving_columns():
    # columns of width 1: [0, 1) ... [9, 10), two particles each (x = c + 0.25, c + 0.75); the solver's layout:
    # the active particles (columns 4-6) first, then the still ones
    x = np.repeat(np.arange(10.0), 2) + np.tile([0.25, 0.75], 10)
    x = np.concatenate([x[8:14], x[:8], x[14:]])
    u = np.zeros(20)
    u[0:2] = [2.0, 0.1]  # column 4: mean 1.05 > 1, moving water
    u[2:4] = [3.0, -3.0]  # column 5: noise, mean 0
    u[4] = 1.5  # column 6: mean 0.75 < 1
    active = np.full(20, STILL, np.uint8)
    active[:6] = ACTIVE
    still = column_counts(x[6:], 1.0, 10)
    assert still.tolist() == [2, 2, 2, 2, 0, 0, 0, 2, 2, 2]
    # the moving column 4 spans [4, 5): with the margin 1.5, [2.5, 6.5]; the bounds [8.6, 9.4] reach x = 9.25
    new, lo, hi = spread_activity(x, u, active, 6, still, 8.6, 9.4, 1.0, 1.5, 1.0)
    assert (lo, hi) == (2.5, 9.4) and new == 8  # one interval: x = 2.75 ... 9.25, less the six active ones
    assert sorted(x[active == ACTIVE].tolist()) == [c + f for c in range(2, 10) for f in (0.25, 0.75)][1:-1]
    assert still.tolist() == [2, 2, 1, 0, 0, 0, 0, 0, 0, 1]  # updated with the activated ones
    order = np.argsort(active == STILL, kind="stable")  # active first again, as the solver reorders them
    x, u, active = x[order], u[order] * 0.0, active[order]
    new, lo, hi = spread_activity(x, u, active, 14, still, 8.6, 9.4, 1.0, 1.5, 1.0)
    assert (new, lo, hi) == (0, 8.6, 9.4)  # once active, stays active


@pytest.fixture(scope="module", params=list(CASES))
def pair(request, tmp_path_factory):
    """The case run without and with activity tracking: (scene, tables without, tables with, record with, folder
    without, folder with)."""
    path, overrides = CASES[request.param]
    out = tmp_path_factory.mktemp(request.param)
    runs = []
    for tracking in (False, True):
        scene = load_scene(path, overrides={**overrides, "sph": {**overrides["sph"], "activity": tracking}})
        record = run_scene(scene, "sph", out / str(tracking))
        assert record.status == "ok", record.reason
        runs.append(read_run(run_folder(scene, "sph", out / str(tracking))))
    (_, ref), (meta, tracked) = runs
    return scene, ref, tracked, meta, run_folder(scene, "sph", out / "False"), run_folder(scene, "sph", out / "True")


def test_tracking_leaves_the_front_the_surface_and_the_interface_unchanged(pair):
    scene, ref, tracked, meta, *_ = pair
    dr, swe = scene.settings["sph"].dr, DamBreak(scene.h0, scene.h1, x0=scene.gate_x)
    fa, fb = ref["fronts"], tracked["fronts"]
    assert np.array_equal(fa.t, fb.t)
    late = fa.t.values >= scene.window[0]
    stoker = np.array([swe.front(t) for t in fa.t.values[late]])
    front_diff = np.median(np.abs(fa.x_front.values - fb.x_front.values))
    rms = [np.sqrt(np.mean((f.x_front.values[late] - stoker) ** 2)) for f in (fa, fb)]
    pa, pb = ref["profiles"], tracked["profiles"]
    assert np.array_equal(pa.x, pb.x)
    eta_diff, eta_err = [], []
    for t in scene.times:
        a, b = pa[pa.t == t], pb[pb.t == t]
        eta_diff.append(np.mean(np.abs(a.eta.values - b.eta.values)) / scene.h0)
        eta_err.append([np.mean(np.abs(p.eta.values - swe.depth(p.x.values, t))) for p in (a, b)])
    sa, sb = (shapes(t["share"], scene.interface_bed_height) for t in (ref, tracked))
    assert [s.t for s in sa] == [s.t for s in sb] == list(scene.times)
    mid_diff = [abs(a.x_mid - b.x_mid) / dr for a, b in zip(sa, sb)]
    contact_diff = [abs(a.contact_x - b.contact_x) / dr for a, b in zip(sa, sb)]
    eta_err = np.array(eta_err)
    print(f"{scene.name}: front median diff {front_diff / dr:.2f} dr, rms to Stoker {rms[0]:.2f} / {rms[1]:.2f} m; "
          f"eta mean diff {np.round(eta_diff, 4)} h0, to Stoker {np.round(eta_err[:, 0], 3)} / "
          f"{np.round(eta_err[:, 1], 3)} m; interface mid-depth diff {np.round(mid_diff, 2)} dr, contact diff {np.round(contact_diff, 2)} dr; activity "
          f"{meta.notes['activity']}")
    assert front_diff <= FRONT_TOL * dr
    assert rms[1] <= rms[0] + FRONT_TOL * dr
    assert max(eta_diff) <= ETA_TOL
    assert np.all(eta_err[:, 1] <= 1.05 * eta_err[:, 0])
    assert max(contact_diff) <= INTERFACE_TOL and max(mid_diff) <= MID_DEPTH_TOL
    share = meta.notes["activity"]["active_share_of_steps"]
    assert 0.0 < share < 0.9  # tracking saved at least a tenth of the particle-steps


def test_particles_left_still_are_still_without_tracking(pair):
    """The particles the tracked run never activated, looked up by id in the untracked run at the end: the lattice
    has rearranged there (start-up noise) but the water has not flowed."""
    scene, _, _, _, ref_folder, tracked_folder = pair
    dr = scene.settings["sph"].dr
    with np.load(sorted((tracked_folder / "frames").glob("frame_*.npz"))[-1]) as f:
        ids = f["id"][f["active"] == STILL]
    assert ids.size > 0
    start = build_particles(problem(scene).geometry, dr)
    with np.load(sorted((ref_folder / "frames").glob("frame_*.npz"))[-1]) as f:
        where = np.argsort(f["id"])[ids]
        moved = np.hypot(f["x"][where] - start.x[ids], f["y"][where] - start.y[ids]) / dr
        speed = np.hypot(f["u"][where], f["v"][where]) / math.sqrt(scene.g * scene.h0)
        column = (f["x"][where] // (2.2 * scene.settings["sph"].h_factor * dr)).astype(int)  # the solver's cell width
        u_mean = np.abs(np.bincount(column, f["u"][where]) / np.maximum(np.bincount(column), 1))
    u_mean /= math.sqrt(scene.g * scene.h0)
    print(f"{scene.name}: {ids.size} still particles; untracked: moved max {moved.max():.3f} dr, mean "
          f"{moved.mean():.3f} dr, speed max {speed.max():.4f} mean {speed.mean():.4f}, column-mean |u| max "
          f"{u_mean.max():.4f} sqrt(g h0)")
    assert moved.mean() <= STILL_MEAN and moved.max() <= STILL_MAX
    assert u_mean.max() <= scene.settings["sph"].activity_speed  # the threshold lies above the noise of a column
    with np.load(sorted((tracked_folder / "frames").glob("frame_*.npz"))[-1]) as f:
        where = np.argsort(f["id"])[ids]
        assert np.array_equal(f["x"][where], start.x[ids]) and np.array_equal(f["y"][where], start.y[ids])


def test_a_tracked_run_resumes_to_the_same_bits(tmp_path):
    """Stopped at t1 (its checkpoint holds the active set) and resumed to t2, a tracked run ends bit-identical to
    one run straight to t2."""
    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.simulate import Problem, simulate

    geo, settings = Geometry(200.0, 14.0, 100.0, 10.0, 4.5), SPHSettings(dr=0.5, vtk=False, activity=True)
    whole = Problem(geo, settings, 2.0, (1.0, 2.0))
    straight = simulate(whole, tmp_path / "straight")
    first = simulate(Problem(geo, settings, 1.0, (1.0,)), tmp_path / "cut")
    resumed = simulate(whole, tmp_path / "cut", resume=True)
    assert straight.status == first.status == resumed.status == "ok"
    assert 0.0 < first.activity["active_share_end"] < straight.activity["active_share_end"] < 1.0
    assert straight.activity == resumed.activity and straight.steps == resumed.steps
    with np.load(tmp_path / "straight" / "frames" / "frame_0001.npz") as a, \
            np.load(tmp_path / "cut" / "frames" / "frame_0001.npz") as b:
        for k in ("x", "y", "u", "v", "rho", "id", "active"):
            assert np.array_equal(a[k], b[k]), k


def test_sorting_only_the_active_particles_gives_the_same_bits_as_sorting_all():
    """A reordering sorts only the active particles and those activated since the last one
    (`NeighbourLists.reorder`); a
    run that sorts every particle at every reordering must end in the same state, bit for bit."""
    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.problem import Problem
    from sph.solver import Solver

    runs = []
    for incremental in (True, False):
        s = Solver(Problem(Geometry(200.0, 14.0, 100.0, 10.0, 4.5), SPHSettings(dr=0.5, vtk=False, activity=True),
                           1.5, (1.5,)))
        if not incremental:
            sort = s.lists.reorder

            def sort_all(sort=sort, lists=s.lists):
                lists.sorted_prefix = None
                sort()
            s.lists.reorder = sort_all
        s.set_gate("none")
        s.start_activity()
        n_start = s.state.n_active
        while s.time.t < 1.5:
            s.advance(1.5)
        assert n_start < s.state.n_active < s.state.size  # particles were activated along the way, some are still
        runs.append(s)
    a, b = runs
    assert a.time.step == b.time.step
    for k in ("x", "y", "u", "v", "rho", "id", "active"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k
