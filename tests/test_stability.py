"""Hard scenes stay numerically stable: every bound holds over the whole run (scenes/stability/)."""
import json
import re
import shutil
from dataclasses import asdict
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from comparisons.runs import run_scene
from comparisons.scene import load_scene
from comparisons.stability import (CI_SCENES, REPRODUCTIONS, RESULTS, SPH_WALLS, STABILITY_SCENES, reproduction_row,
                                   run_suite, write_table)

SCENES = STABILITY_SCENES.parent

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


def _reproduction_file(name: str):
    [path] = [p for p in STABILITY_SCENES.glob("*.toml") if load_scene(p).name == name]
    return path


@pytest.mark.parametrize("name", sorted(REPRODUCTIONS))
def test_a_reproduction_repeats_the_steps_of_its_stored_failure(name):
    """A reproduction is its stored entry's run cut short: the same SPH settings, its front samples the entry's
    first ones bit for bit, its output times the entry's up to its end, its end the first sample after the entry's
    failure."""
    stored = json.loads((RESULTS / REPRODUCTIONS[name] / "run.json").read_text())
    assert stored["status"] == "failed"
    scene = load_scene(_reproduction_file(name))
    entry = load_scene(SCENES / Path(stored["scene_file"]).name)
    assert asdict(scene.settings["sph"]) == stored["parameters"]
    samples = np.linspace(0.0, scene.end_time, scene.front_samples)
    assert np.array_equal(samples, np.linspace(0.0, entry.end_time, entry.front_samples)[:scene.front_samples])
    assert scene.times == tuple(t for t in entry.times if t <= scene.end_time)
    failed_at = float(re.search(r"t = ([0-9.]+) s", stored["reason"]).group(1))
    assert float(f"{samples[-2]:.6g}") <= failed_at < scene.end_time  # the first sample after it; t has 6 digits


def test_a_reproduction_holds_while_its_run_fails_and_says_whether_word_for_word():
    """The stored reason gives "same failure"; one step later or another particle (as a run compiled otherwise
    fails) still holds the row, as "failed otherwise"; a run that ends ok fails it."""
    name = sorted(REPRODUCTIONS)[0]
    reason = json.loads((RESULTS / REPRODUCTIONS[name] / "run.json").read_text())["reason"]
    step = re.search(r"at step (\d+)", reason).group(1)
    row = reproduction_row(name, SimpleNamespace(status="failed", reason=reason))
    assert (row["worst"], row["ok"]) == ("same failure", True) and reason in row["why"]
    for other in (reason.replace(f"step {step}", f"step {int(step) + 1}"),
                  reason.replace("particle ", "particle 1", 1)):
        assert {k: reproduction_row(name, SimpleNamespace(status="failed", reason=other))[k]
                for k in ("worst", "ok")} == {"worst": "failed otherwise", "ok": True}
    assert not reproduction_row(name, SimpleNamespace(status="ok", reason=""))["ok"]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REPRODUCTIONS))
def test_the_failure_of_the_study_scheme_at_its_resolution_reproduces(tmp_path, name):
    """Each failure of the study's scheme that the paper campaign stored reproduces in its hard scene: the suite
    runs it once (the study's SPH only) and its one row holds because it fails (`reproduction_row`)."""
    table = run_suite([_reproduction_file(name)], out=tmp_path)
    [row] = table.itertuples()
    assert row.bound == "reproduces a failure" and row.worst in ("same failure", "failed otherwise")
    assert row.ok, row.reason


def test_the_table_keeps_the_rows_of_the_suites_other_scenes_and_drops_those_it_no_longer_holds(tmp_path):
    """Rerunning one scene replaces its rows, keeps the rows of the suite's other scenes and drops the rows of a
    scene no longer in scenes/stability/ (renamed or removed)."""
    row = {"solver": "sph", "bound": "run finished", "worst": "ok", "limit": "ok", "ok": True, "why": "", "reason": ""}
    kept, rerun = (load_scene(STABILITY_SCENES / f"{n}.toml").name for n in CI_SCENES[:2])
    write_table(pd.DataFrame([{**row, "scene": s} for s in (kept, rerun, "stab_renamed_away")]), tmp_path)
    write_table(pd.DataFrame([{**row, "scene": rerun, "worst": "failed", "ok": False}]), tmp_path)
    table = pd.read_csv(tmp_path / "stability.csv")
    assert sorted(table.scene) == sorted([kept, rerun])
    assert table.set_index("scene").loc[rerun, "worst"] == "failed"
