"""The study's long channel (section 5) at CI size: h0 = 10 m, h1 = 3 m, 1 m particles and cells, the channel
shortened to 500 m and the run to 12 s, SPH and VOF through the real harness.

Checked against Stoker's solution, for both solvers, at every output time:
- bore position within BORE_TOL of its travel x_S - x0 (measured at 1 m: SPH and VOF within 3 %). Later than
  about 13 s the SPH front jumps ahead: at this spacing one particle is 0.1 h0, the wet-bed front threshold,
  and particles thrown ahead of the breaking bore reach it (16 % ahead at 15 s); VOF stays within 5 % to 20 s;
- the interface at mid-depth and its volume-equivalent contact (comparisons.interfaces) within CONTACT_TOL of the
  contact's travel u2 t;
- the depth-averaged velocity over the middle of the uniform state within U2_TOL of u2 at the end (measured
  at 20 s: SPH 2.5 % and VOF 1 % low).
"""
from pathlib import Path

import numpy as np
import pytest

from comparisons.contract import read_run
from comparisons.interfaces import behind_bore_velocity, shapes
from comparisons.runs import run_folder, run_scene
from comparisons.scene import load_scene
from swe.dambreak import DamBreak
from conftest import HAVE_FOAM, NO_FOAM

SCENE = Path(__file__).parent.parent / "scenes" / "sec5_channel_h1_3.toml"
OVERRIDES = {"tank": {"length": 500.0, "gate_x": 250.0},
             "output": {"end_time": 12.0, "times": [4.0, 8.0, 12.0], "field_times": [12.0], "figure_times": [12.0]},
             "reference": {"window": [4.0, 12.0]},
             "sph": {"dr": 1.0, "dt": 0.0, "alpha": 0.02, "density_diffusion": 0.0}, "openfoam": {"cell": 1.0}}
# The study's scheme (alpha = 0.02, no delta-SPH), which holds at 1 m; the scene's alpha = 0.1 and delta-SPH are for
# the study's spacing (0.2 m: bore 0.2 % from Stoker's over 10-50 s). With them at 1 m the SPH front was 10.3 % ahead
# at 8 s: the thrown-ahead particles described above, sooner.
BORE_TOL, CONTACT_TOL, U2_TOL = 0.10, 0.10, 0.05


@pytest.fixture(scope="module")
def channel(tmp_path_factory):
    scene = load_scene(SCENE, overrides=OVERRIDES)
    return scene, tmp_path_factory.mktemp("channel")


@pytest.mark.parametrize("solver", ["sph", pytest.param("openfoam", marks=[
    pytest.mark.openfoam, pytest.mark.skipif(not HAVE_FOAM, reason=NO_FOAM)])])
def test_long_channel_bore_and_interface_against_stoker(channel, solver):
    scene, out = channel
    record = run_scene(scene, solver, out)
    assert record.status == "ok", record.reason
    _, tables = read_run(run_folder(scene, solver, out))
    swe = DamBreak(scene.h0, scene.h1, x0=scene.gate_x)
    fronts = tables["fronts"]
    for t in scene.times:
        x = np.interp(t, fronts.t, fronts.x_front)
        assert abs(x - swe.front(t)) <= BORE_TOL * (swe.front(t) - scene.gate_x), (t, x, swe.front(t))
    found = {round(s.t, 6): s for s in shapes(tables["share"], scene.interface_bed_height)}
    for t in scene.times:
        s = found[round(t, 6)]
        for x in (s.x_mid, s.contact_x):
            assert abs(x - swe.contact(t)) <= CONTACT_TOL * swe.u2 * t, (t, x, swe.contact(t))
        assert s.y_surface >= 0.5 * swe.h2  # the line reaches the surface
    u = behind_bore_velocity(tables["velocity"], swe, scene.end_time)
    assert u == pytest.approx(swe.u2, rel=U2_TOL)
    field = tables["field"]
    assert np.all(field.phi >= 0.5) and np.all((field.psi >= -1e-9) & (field.psi <= 1 + 1e-9))
