"""Reports: the smoke campaign's report (sections, Table 1, figures that show the runs, provenance), refused
folders, not-applicable runs, and the accuracy-against-cost machinery on records with known errors."""
import math
import shutil

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from comparisons.campaign import load_campaign
from comparisons.execution import validate
from comparisons.check import checks
from comparisons.contract import RunRecord, code_version, read_run, write_run
from comparisons.report import write_report
from comparisons.results import load_results
from comparisons.runs import run_scene
from test_campaign import TINY, write_campaign

SECTIONS = ["## Table 1 of the study, measured here", "## Free surface", "## Front position",
            "## Accuracy against cost", "## What each solver simulated", "## Checks", "## Runs"]


@pytest.fixture(scope="module")
def smoke_report(smoke, tmp_path_factory):
    campaign, out, _ = smoke
    html = write_report(campaign, out, tmp_path_factory.mktemp("reports"))
    return campaign, out, html


def test_smoke_report_sections_table1_and_provenance(smoke_report):
    campaign, out, html = smoke_report
    md = (html.parent / "index.md").read_text()
    assert [s for s in SECTIONS if s not in md] == []
    assert "Folders not read" not in md
    t1 = pd.read_csv(html.parent / "table1.csv")
    [row] = t1.to_dict("records")
    assert (row["case"], row["physical_time_s"], row["study_sph_cpu_h"], row["study_vof_cpu_h"]) == \
        ("sec3_wet_bed_h1_4.5", 7.6, 4.96, 17.12)
    assert row["sph_dof"] == 5800 and row["vof_dof"] == 400 * 28 and row["sph_steps"] > 1000
    assert row["sph_cpu_s"] > 0 and row["vof_cpu_s"] > 0 and "coarse tier" in row["note"]
    # one spacing, off the study's grid: no cost law, so no number at the study's grid (none is assumed)
    assert math.isnan(row["sph_cpu_h_at_study_grid"]) and math.isnan(row["vof_cpu_h_low"])
    assert row["sph_extrapolation"] == "not extrapolated: 1 spacing of the case here, a cost law needs 3"
    # every caption names the scene file, the settings and the code version
    captions = [line for line in md.splitlines() if line.startswith("*") and "Scene " in line]
    assert len(captions) >= 8
    assert all("scenes/" in c and "code " + code_version() in c for c in captions)
    assert "sph: dr = 0.5" in md and "openfoam: cell = 0.5" in md
    # the front-speed table holds the same numbers as the results the checks read
    fs = pd.read_csv(html.parent / "front_speed.csv").set_index(["scene", "solver"])
    for r in load_results(campaign, out):
        if r.run.solver != "swe":
            assert fs.loc[(r.run.scene.name, r.run.solver), "front_speed_rel_error"] == \
                pytest.approx(r.errors.front_speed_rel_error, rel=1e-5)


def test_html_is_self_contained(smoke_report):
    _, _, html = smoke_report
    text = html.read_text()
    pngs = sorted(p.name for p in html.parent.glob("*.png"))
    assert len(pngs) == 6  # free surface and front for each scene, accuracy for each scene
    assert text.count("src='data:image/png;base64,") == len(pngs) and "src='http" not in text


def _share(png, rgb, tol=0.08):
    """Share of a PNG's pixels within tol of the colour rgb."""
    img = imread(png)[..., :3]
    return float(np.mean(np.all(np.abs(img - np.array(rgb)) < tol, axis=-1)))


def test_free_surface_figure_shows_particles_of_both_bodies_and_the_vof_line(smoke_report):
    """The wet-bed figure shows both bodies: SPH reservoir particles (tab:blue) and tail particles
    (tab:orange) in about the ratio of their areas (1000 and 450 m^2: 2.2), and the VOF line."""
    _, _, html = smoke_report
    png = html.parent / "surface_h0_20_sec3_wet_bed_h1_4.5.png"
    blue, orange = _share(png, (0.12, 0.47, 0.71)), _share(png, (1.0, 0.5, 0.05))
    assert 0.03 < blue < 0.3 and 0.01 < orange < 0.15 and 1.5 < blue / orange < 3.5
    assert _share(png, (0.0, 0.0, 0.0), 0.2) > 0.002  # the VOF line and the axes


def test_refused_folder_is_listed_and_never_read(smoke, tmp_path):
    """An edited entry is refused; an entry that is not there is a run not made yet, listed apart: both fail
    their checks, each saying which."""
    campaign, out, _ = smoke
    copy = tmp_path / "runs"
    shutil.copytree(out, copy)
    bad = copy / "smoke" / "h0_20" / "sec3_wet_bed_h1_4.5" / "openfoam" / "fronts.csv"
    bad.write_text(bad.read_text().replace("9", "8"))
    shutil.rmtree(copy / "smoke" / "h0_20" / "exp_koshizuka_oka" / "sph")
    html = write_report(campaign, copy, tmp_path / "reports")
    md = (html.parent / "index.md").read_text()
    assert "## Folders not read" in md and "h0_20/sec3_wet_bed_h1_4.5/openfoam`: " in md and "checksum" in md
    made, read = md.split("## Runs not made yet")[1].split("## Folders not read")
    assert "`h0_20/exp_koshizuka_oka/sph`" in made and "exp_koshizuka_oka" not in read.split("\n## ")[0]
    fs = pd.read_csv(html.parent / "front_speed.csv")
    assert not ((fs.scene == "sec3_wet_bed_h1_4.5") & (fs.solver == "openfoam")).any()
    failed = [c for c in checks(load_results(campaign, copy)) if not c.passed]
    assert {(c.scene, c.solver) for c in failed} == {("sec3_wet_bed_h1_4.5", "openfoam"), ("exp_koshizuka_oka", "sph")}
    assert all(("refused" in c.problem and "checksum" in c.problem) if c.solver == "openfoam" else
               c.problem.startswith("not run yet") for c in failed)


GATE = TINY.replace("[output]", "[gate]\nlift_speed = 1.5\n[output]").replace('name = "tiny"', 'name = "gate"')


def test_not_applicable_runs_are_listed_with_their_reason(tmp_path):
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\n', scene=GATE)
    [outcome] = validate(load_campaign(path), tmp_path / "runs", progress=False)
    assert outcome.record.status == "not-applicable"
    html = write_report(load_campaign(path), tmp_path / "runs", tmp_path / "reports")
    md = (html.parent / "index.md").read_text()
    assert "`a/gate/swe` **not-applicable**: moving_gate: the analytical solution assumes an instantaneous " \
           "release" in md
    effects = pd.read_csv(html.parent / "effects.csv")
    assert effects.set_index("effect").loc["moving_gate", "SWE"].startswith("not-applicable")


def test_accuracy_against_cost_of_records_with_known_errors(tmp_path):
    """Three tiers (dr = h0/5, h0/10, h0/20) of synthetic SPH records whose front speed is
    U_swe (1 + 40 dr^2) and whose CPU grows as dr^-3, and a VOF record at h0/10 slower and less accurate than
    SPH at h0/20: the Richardson order is 2 with the SWE speed as extrapolate, and the VOF point is off the
    Pareto front."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph", "openfoam"]\n'
                          '[tiers.h0_5]\nper_h0 = 5\n[tiers.h0_10]\nper_h0 = 10\n[tiers.h0_20]\nper_h0 = 20\n')
    campaign = load_campaign(path)
    out = tmp_path / "runs"
    for run in campaign.runs:
        if run.solver == "swe":
            run_scene(run.scene, "swe", out / campaign.name / run.tier)
    for run in campaign.runs:
        if run.solver == "swe" or (run.solver == "openfoam" and run.tier != "h0_10"):
            continue
        _, swe = read_run(run.folder(out).parent / "swe")
        t, x = swe["fronts"].t.to_numpy(), swe["fronts"].x_front.to_numpy()
        dr = run.resolution()
        factor = 1 + 40 * dr ** 2 if run.solver == "sph" else 1.05
        cpu = 1e-3 * dr ** -3 * (1 if run.solver == "sph" else 3)
        record = RunRecord(scene=run.scene.name, scene_file=str(run.scene.path),
                           scene_digest=run.scene.digest(run.solver), solver=run.solver, status="ok", cpu_s=cpu,
                           dof=int(0.2 / dr) ** 2)
        write_run(run.folder(out), record, {"fronts": {"t": t, "x_front": 0.5 + factor * (x - 0.5)}})
    html = write_report(campaign, out, tmp_path / "reports")
    acc = pd.read_csv(html.parent / "accuracy.csv")
    sph = acc[acc.solver == "sph"].sort_values("resolution_m")
    u_swe = acc[acc.solver == "swe"].speed_m_s.iloc[0]
    assert sph.richardson_p.iloc[0] == pytest.approx(2.0, rel=1e-3)
    assert sph.richardson_speed_m_s.iloc[0] == pytest.approx(u_swe, rel=1e-3)
    np.testing.assert_allclose(sph.front_speed_rel_error, 40 * sph.resolution_m ** 2, rtol=1e-3)
    assert sph.pareto_front.all()
    assert not acc[acc.solver == "openfoam"].pareto_front.any()
    assert (html.parent / "accuracy_tiny.png").exists()


def test_sph_and_vof_free_surfaces_are_compared_at_the_same_spacing_across_tiers():
    """The paper's dry bed: SPH in tier sec3_walls, VOF in tier study, both at 0.1 m; VOF's surface 1 m high over
    400 m, SPH's 0.1 m higher over its first 100 m at t = 1 and 2 s: L1 = 0.1 x 100.25 / 400 at both times, on
    VOF's x (the trapezoid rule gives the step half a 0.5 m sample). An SPH run at another spacing (the convergence campaign's 0.5 m) has no partner, and the SWE
    columns are NaN without errors."""
    from pathlib import Path
    from comparisons.report import profile_pair_rows
    from comparisons.results import RunResult
    runs = {(r.tier, r.solver): r for r in load_campaign("paper").runs if r.scene.name == "sec3_dry_bed"}
    x = np.linspace(0.0, 400.0, 801)

    def result(run, bump: float) -> RunResult:
        record = RunRecord(scene=run.scene.name, scene_file=str(run.scene.path), solver=run.solver, status="ok",
                           scene_digest=run.scene.digest(run.solver), code_version="test")
        eta = np.where(x <= 100.0, 1.0 + bump, 1.0)
        profiles = pd.DataFrame({"t": np.repeat([1.0, 2.0], x.size), "x": np.tile(x, 2), "eta": np.tile(eta, 2)})
        return RunResult(run, Path("unused"), record, {"profiles": profiles})
    sph, vof = result(runs["sec3_walls", "sph"], 0.1), result(runs["study", "openfoam"], 0.0)
    coarser = next(r for r in load_campaign("convergence").runs
                   if r.scene.name == "sec3_dry_bed" and r.solver == "sph" and r.tier == "h0_20")
    rows = profile_pair_rows([sph, vof, result(coarser, 0.0)])
    assert list(rows.t_s) == [1.0, 2.0] and set(rows.sph_tier) == {"sec3_walls"} and set(rows.vof_tier) == {"study"}
    np.testing.assert_allclose(rows.sph_vs_vof_l1, 0.1 * 100.25 / 400.0, rtol=1e-12)  # + the step's half sample
    assert rows.sph_vs_swe_l1.isna().all() and rows.vof_vs_swe_l1.isna().all()
