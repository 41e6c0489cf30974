"""Hard scenes stay numerically stable: every bound holds over the whole run (scenes/stability/)."""
import shutil

import pytest

from comparisons.runs import run_scene
from comparisons.scene import load_scene
from comparisons.stability import CI_SCENES, REPRODUCTIONS, SPH_WALLS, STABILITY_SCENES, run_suite

CI_SPH = list(CI_SCENES)
CI_VOF = ["very_coarse", "tall_column"]
LONG = ["deep_wet_bed_0.7", "thin_wet_bed_0.05", "thin_wet_bed_0.01"]
HAS_FOAM = shutil.which("interFoam") is not None


def _assert_all_bounds_hold(table):
    bad = table[~table.ok]
    assert bad.empty, bad.to_string()


@pytest.mark.parametrize("walls", SPH_WALLS)
@pytest.mark.parametrize("name", CI_SPH)
def test_sph_hard_scene_within_bounds(tmp_path, name, walls):
    table = run_suite([STABILITY_SCENES / f"{name}.toml"], solvers=("sph",), out=tmp_path, walls=(walls,))
    assert len(table) == 5
    _assert_all_bounds_hold(table)


@pytest.mark.openfoam
@pytest.mark.skipif(not HAS_FOAM, reason="interFoam not found: apt-get install -y openfoam")
@pytest.mark.parametrize("name", CI_VOF)
def test_vof_hard_scene_within_bounds(tmp_path, name):
    table = run_suite([STABILITY_SCENES / f"{name}.toml"], solvers=("openfoam",), out=tmp_path)
    assert len(table) == 5
    _assert_all_bounds_hold(table)


def test_tensile_term_and_shepard_filter_earn_their_place(tmp_path):
    """With both off the collapse stays within its bounds but is rougher: more density spread and closer pairs
    than the same scene with the defaults."""
    off = run_scene(load_scene(STABILITY_SCENES / "terms_off.toml"), "sph", tmp_path / "off")
    text = (STABILITY_SCENES / "terms_off.toml").read_text()
    on_path = tmp_path / "on.toml"
    on_path.write_text(text.replace("tensile = false\nshepard_every = 0\n", ""))
    on = run_scene(load_scene(on_path), "sph", tmp_path / "on")
    assert off.status == on.status == "ok"
    w_off, w_on = off.notes["stability"], on.notes["stability"]
    assert w_off["max_density_deviation"] > w_on["max_density_deviation"]
    assert w_off["min_pair_over_dr"] < w_on["min_pair_over_dr"]


@pytest.mark.slow
@pytest.mark.parametrize("name", LONG)
def test_long_hard_scenes_within_bounds(tmp_path, name):
    solvers = ("sph", "openfoam") if HAS_FOAM else ("sph",)
    _assert_all_bounds_hold(run_suite([STABILITY_SCENES / f"{name}.toml"], solvers=solvers, out=tmp_path))


def test_a_run_degraded_on_purpose_fails_the_bounds_it_should(tmp_path):
    """The collapse with the tensile term, the Shepard filter, XSPH and the viscosity all off at a coarse
    spacing, the solver's clumping guard off so that it runs to the end. Judged by its own guard settings (the
    suite's old limits: energy rise 1 % of E_pot0, closest pair sph.clumping_bound = 0) it passed; the suite's
    bounds fail its energy rise and its clumped pairs, and pass its density and time step."""
    text = (STABILITY_SCENES / "terms_off.toml").read_text().replace("dr = 0.0073", "dr = 0.0146")
    path = tmp_path / "degraded.toml"
    path.write_text(text + "xsph_eps = 0.0\nalpha = 0.0\nclumping_bound = 0.0\n")
    table = run_suite([path], solvers=("sph",), out=tmp_path, walls=("lennard-jones",)).set_index("bound")
    assert table.loc["run finished", "ok"]
    worst = table.worst.astype(float, errors="ignore")
    assert float(worst["energy rise / E_pot0"]) < 0.01 and float(worst["closest pair / dr"]) > 0.0  # old limits
    assert not table.loc["energy rise / E_pot0", "ok"] and not table.loc["closest pair / dr", "ok"]
    assert table.loc["max |rho/rho0 - 1| (bulk)", "ok"] and table.loc["min dt / first dt", "ok"]


@pytest.mark.slow
def test_the_failure_of_the_study_scheme_at_its_resolution_reproduces(tmp_path):
    """Section 5 at h1 = 4 m with the study's scheme fails by density at 4.9 s, as the paper campaign's run did; the
    suite runs it once (the study's SPH only) and its one row holds because it fails."""
    table = run_suite([STABILITY_SCENES / "plunging_jet_study_scheme.toml"], out=tmp_path)
    [row] = table.itertuples()
    assert (row.bound, row.worst, row.ok) == ("reproduces a failure", "failed", True)
    assert REPRODUCTIONS[row.scene] in row.reason and "t = 4.89" in row.reason
