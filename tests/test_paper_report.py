"""The study against here (comparisons.paper_report): the study's numbers file against the project's reference page,
verdicts on the committed stores and on synthetic runs with known answers, and the report section."""
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.campaign import load_campaign
from comparisons.contract import RunRecord, code_version
from comparisons.interface_report import STUDY_C
from comparisons.adapters.swe import solution
from comparisons.paper_report import (MEASURES, NOT_MEASURABLE, NOT_RUN_HERE, STUDY_FIGURE_SECTIONS, Ours,
                                       bore_oscillation, failure_rows, figure_index_rows, figures_named,
                                       named_in_source, numbers, study_rows, verdict)
from comparisons.report import STUDY_TABLE1, Document, cost_rows, write_report
from comparisons.scene import load_scene
from comparisons.results import RunResult, load_results

ROOT = Path(__file__).parents[1]
STORE = ROOT / "results"
STUDY = {"alpha": 0.02, "density_diffusion": 0.0, "walls": "lennard-jones"}


def test_numbers_parse_and_name_known_scenes_measures_and_tolerances():
    rows = numbers()
    assert rows.id.is_unique and len(rows) >= 40
    assert set(rows.section) == {3, 4, 5}
    assert set(rows.measure) <= set(MEASURES) | set(NOT_MEASURABLE)
    scenes = {p.stem for p in (ROOT / "scenes").glob("*.toml")}
    for row in rows.itertuples():
        assert set(row.case.split(";")) <= scenes, row.id
        kind, *args = row.tolerance.split()
        assert kind in {"rel", "abs", "factor", "range", "above", "below", "seen"}, row.id
        assert all(math.isfinite(float(a)) for a in args) and row.tolerance_why and row.study_text, row.id
        if kind in {"rel", "abs", "factor"}:
            assert math.isfinite(row.study_value), row.id


def test_every_row_of_table1_is_in_the_file_with_the_studys_numbers():
    """jian2015.md, Table 1: physical time, WCSPH and VOF CPU hours; the same as report.STUDY_TABLE1."""
    rows = numbers().set_index("id")
    table1 = {"sec3_dry_bed": ("dry", 7.40, 3.10, 11.30), "sec3_wet_bed_h1_1.0": ("wet1", 9.00, 4.08, 14.15),
              "sec3_wet_bed_h1_4.5": ("wet45", 7.60, 4.96, 17.12)}
    for case, (tag, time, sph, vof) in table1.items():
        for kind, value, unit in (("time", time, "s"), ("sph", sph, "h"), ("vof", vof, "h")):
            row = rows.loc[f"t1_{kind}_{tag}"]
            assert (row.case, row.study_value, row.unit) == (case, value, unit)
        assert STUDY_TABLE1[case] == (time, sph, vof)


def test_section5_numbers_match_the_case_c_table_of_interface_report():
    rows = numbers().set_index("id")
    for tag, h1, key in (("deficit_h1_2", 2.0, "deficit"), ("deficit_h1_5", 5.0, "deficit"),
                         ("deficit_h1_7", 7.0, "deficit"), ("u_eq_h1_3", 3.0, "u_equilibrium"),
                         ("u_eq_h1_6", 6.0, "u_equilibrium"), ("slope_above_h1_3", 3.0, "slope_above_deg"),
                         ("slope_below_h1_3", 3.0, "slope_below_deg")):
        assert rows.loc[f"s5_{tag}"].study_value == pytest.approx(STUDY_C[h1][key])


@pytest.mark.parametrize("name", ["interfaces", "interface_convergence", "demo", "paper"])
def test_every_row_gets_a_verdict_on_the_committed_store(name):
    """Every row has a verdict of the five kinds, none built on a missing number ('nan')."""
    results = load_results(load_campaign(name), STORE)
    rows = study_rows(results, code_version())
    assert len(rows) == len(numbers())
    starts = ("reproduced (", "differs (", "not measurable here (", "not run yet (", NOT_RUN_HERE)
    assert all(v.startswith(starts) for v in rows.verdict), rows.verdict.tolist()
    assert not rows.verdict.str.contains(r"\bnan\b").any(), rows.verdict.tolist()
    here = {r.run.scene.name for r in results}
    for row in rows.itertuples():
        if not set(row.case.split(";")) <= here:
            assert row.verdict == NOT_RUN_HERE
        if row.verdict.startswith(("reproduced", "differs")):
            assert row.runs and row.spacing_m and row.scheme  # says where ours comes from
        if row.verdict.startswith("not run yet"):
            assert f"`dambreak validate {name}`" in row.verdict


def test_verdicts_of_values_inside_and_outside_their_tolerance():
    assert verdict("rel 0.1", 4.4, Ours("", {"a": 4.6})) == "reproduced (within ±10%)"
    assert verdict("rel 0.1", 4.4, Ours("", {"a": 5.0})) == "differs (by +13.6%)"
    assert verdict("abs 5", 20.0, Ours("", {"a": 18.0, "b": 27.5}), "s") == \
        "differs (by +7.5 s at b; 1 of 2 outside)"
    assert verdict("above 25", math.nan, Ours("", {"a": math.inf}), "s") == "reproduced (above 25 s)"
    assert verdict("abs 5", 20.0, Ours("", {"a": math.inf}), "s") == "differs (by never settling s)"
    assert verdict("range 90 120", math.nan, Ours("", {"a": 80.0}), "deg") == "differs (by -10 from 90 deg)"
    assert verdict("seen", math.nan, Ours("", {}, seen=False)) == "differs (not seen)"


def _result(tier: str, scene: str, solver: str, status: str = "ok", cpu_s: float = 1.0, reason: str = "",
            campaign: str = "paper", **parameters) -> RunResult:
    [run] = [r for r in load_campaign(campaign).runs if (r.tier, r.scene.name, r.solver) == (tier, scene, solver)]
    record = RunRecord(scene=scene, scene_file=str(run.scene.path), scene_digest=run.scene.digest(solver),
                       solver=solver, status=status, reason=reason, code_version="test", cpu_s=cpu_s, dof=1, steps=1,
                       parameters=parameters, machine={"calibration_s": 0.5})
    return RunResult(run, Path("unused"), record, {})


def test_the_campaign_cost_sums_every_sitting_of_each_stored_run_and_counts_the_longest_alone():
    """A VOF run of 3 h wall built over two sittings and two SPH runs of 1.5 h on 2 threads (one failed: it cost its
    time too) are 6 h of wall time and 9 core-hours: two sittings of 150 min on 2 cores, as the 3 h run alone
    needs; the SPH runs held both cores for 3 h: two sittings, not the one their wall hours over 2 cores would
    give. A run with no entry costs nothing here (status estimates it)."""
    vof = _result("study", "sec3_dry_bed", "openfoam", cpu_s=2.5 * 3600)
    vof.record.wall_s, vof.record.notes = 3 * 3600, {"resumed_at": [4.9]}
    sph = [_result("study", name, "sph", status=status, cpu_s=1800) for name, status in
           (("sec3_wet_bed_h1_1.0", "ok"), ("sec3_dry_bed", "failed"))]
    for r in sph:
        r.record.wall_s, r.record.machine["threads"] = 1.5 * 3600, 2
    [missing] = [r for r in load_campaign("paper").runs if r.label == "study/sec3_wet_bed_h1_4.5/openfoam"]
    rows = cost_rows([vof, *sph, RunResult(missing, Path("no such folder"), None, {})]).set_index("solver")
    assert rows.loc["all", ["runs", "failed", "over_sittings"]].tolist() == [3, 1, 1]
    assert rows.loc["all", "cpu_h"] == pytest.approx(3.5) and rows.loc["all", "wall_h"] == pytest.approx(6.0)
    assert rows.loc["sph", "wall_h"] == pytest.approx(3.0) and rows.loc["openfoam", "longest_wall_h"] == 3.0
    assert rows.loc["all", "sittings"] == "at least 2 sittings of 150 min on 2 cores"
    assert rows.loc["sph", "sittings"] == "at least 2 sittings of 150 min on 2 cores"
    assert rows.loc["openfoam", "sittings"] == "at least 2 sittings of 150 min on 2 cores"


@pytest.mark.parametrize("factor, expected", [(1.5, "reproduced (within a factor 3)"),
                                              (5.0, "differs (by a factor 5)")])
def test_table1_hours_measured_at_the_studys_grid(factor, expected):
    """The paper campaign's study tier runs the dry bed at 0.1 m for 7.4 s: its CPU hours are Table 1's own."""
    sph = _result("study", "sec3_dry_bed", "sph", cpu_s=3.10 * 3600 * factor, dt=0.0002, activity=False, **STUDY)
    rows = study_rows([sph], code_version()).set_index("id")
    row = rows.loc["t1_sph_dry"]
    assert row.verdict == expected and row.ours_value == pytest.approx(3.10 * factor)
    assert "measured at the study's grid" in row.ours
    assert row.scheme == "study's scheme" and row.spacing_m == "0.1" and "paper/study/sec3_dry_bed/sph" in row.runs
    assert rows.loc["t1_time_dry"].verdict == "reproduced (within ±0.01 s)"
    assert rows.loc["t1_vof_dry"].verdict.startswith("not run in this campaign (no openfoam run of sec3_dry_bed")
    assert rows.loc["t1_sph_wet1"].verdict == NOT_RUN_HERE


def test_table1_hours_off_the_studys_grid_without_a_cost_law_have_no_value():
    """One coarse run of the dry bed (the convergence campaign's 0.5 m): no cost law can be fitted to one spacing
    and none is assumed, so the row has no value of ours and says why."""
    sph = _result("h0_20", "sec3_dry_bed", "sph", cpu_s=100.0, campaign="convergence", dt=0.0, activity=False)
    row = study_rows([sph], code_version()).set_index("id").loc["t1_sph_dry"]
    assert row.verdict == ("not measurable here (convergence/h0_20/sec3_dry_bed/sph at 0.5 m: not extrapolated: "
                           "1 spacing of the case here, a cost law needs 3)")


def test_a_failed_run_is_the_result_and_a_changed_scheme_is_named():
    """Section 5 at h1 = 3 m: the study's scheme fails; alone, the failure is our value; beside an ok run with
    alpha 0.1 and delta-SPH (without a share field here) it is noted, and the changed scheme is listed."""
    reason = "density 746 kg/m3 at (1003.4, 1.2) m, t = 2.9 s"
    failed = _result("sec5_study", "sec5_channel_h1_3", "sph", "failed", reason=f"density bound: {reason}",
                     dt=0.0004, **STUDY)
    row = study_rows([failed], code_version()).set_index("id").loc["s5_u_eq_h1_3"]
    assert row.ours.startswith("fails with the study's scheme: density bound: " + reason)
    assert row.verdict == "differs (the run fails: density bound)" and row.scheme == "study's scheme"
    ok = _result("sec5", "sec5_channel_h1_3", "sph", dt=0.0004, alpha=0.1, density_diffusion=0.1)
    row = study_rows([failed, ok], code_version()).set_index("id").loc["s5_u_eq_h1_3"]
    assert row.verdict.startswith("not measurable here (paper/sec5/sec5_channel_h1_3/sph at 0.2 m has no share")
    assert row.scheme == "alpha = 0.1 (study 0.02), density_diffusion = 0.1 (study 0)"
    assert row.note.startswith("fails with the study's scheme: density bound") and "paper/sec5_study/" in row.note


def test_a_failed_run_whose_fallback_has_not_run_yet_leaves_the_row_not_run_yet():
    """The study's scheme fails at h1 = 3 m and the fallback tier's run (sec5) has no entry yet: the row waits for
    it ("not run yet", naming the failure and the run that stands in for it) instead of reading as a difference."""
    failed = _result("sec5_study", "sec5_channel_h1_3", "sph", "failed", reason="density bound: 739 kg/m3",
                     dt=0.0004, **STUDY)
    [run] = [r for r in load_campaign("paper").runs if r.label == "sec5/sec5_channel_h1_3/sph"]
    fallback = RunResult(run, Path("no such folder"), None, {}, "not run yet")
    row = study_rows([failed, fallback], code_version()).set_index("id").loc["s5_u_eq_h1_3"]
    assert row.verdict == ("not run yet (fails with the study's scheme: density bound: 739 kg/m3 (paper/sec5_study/"
                           "sec5_channel_h1_3/sph at 0.2 m); paper/sec5/sec5_channel_h1_3/sph stands in for it and "
                           "has no entry; `dambreak validate paper`)")
    assert row.runs == "paper/sec5_study/sec5_channel_h1_3/sph at 0.2 m"


def test_a_failure_row_gives_the_guards_time_place_and_cause_and_its_reproduction():
    """A failed SPH entry becomes one row: t, step, x, y and the cause read off the guard's message, the hard scene
    that reproduces it with that scene's last result, and the fallback beside it; an ok run gives no row."""
    reason = ("particle 12 at (1031.84, 4.1) m: density 749.983 kg/m3 is beyond rho0 (1 +/- 0.25) at step 11378, "
              "t = 4.54945 s")
    failed = _result("sec5_study", "sec5_channel_h1_2", "sph", "failed", reason=reason, dt=0.0004, **STUDY)
    fallback = _result("sec5", "sec5_channel_h1_2", "sph", dt=0.0004, alpha=0.1, density_diffusion=0.1)
    stability = pd.DataFrame([{"scene": "stab_plunging_jet_h1_2_study_scheme", "bound": "reproduces a failure",
                               "worst": "ok", "ok": False}])
    [row] = failure_rows([failed, fallback], stability).itertuples()
    assert (row.t_s, row.step, row.x_m, row.y_m, row.place_m) == (4.54945, 11378, 1031.84, 4.1, "(1031.84, 4.1)")
    assert row.cause == "density beyond the bound" and row.scheme == "study's scheme" and row.spacing_m == 0.2
    assert (row.reproduction, row.reproduced) == ("stab_plunging_jet_h1_2_study_scheme", "not reproduced (ok)")
    assert row.beside == "sec5: ok"
    for worst, shown in (("same failure", "reproduced word for word"),
                         ("failed otherwise", "reproduced, not word for word (density at 4.2 s)")):
        stability = stability.assign(worst=worst, ok=True, reason="density at 4.2 s")
        assert failure_rows([failed], stability).reproduced.iloc[0] == shown
    clump = _result("sec4", "sec4_mixing_h1_0.015", "sph", "failed", dt=1e-5, **STUDY, reason=(
        "particles clump: particle 2376 at (0.7806, 0.0008345) m has a neighbour 0.00678 dr away (bound 0.01 dr) "
        "at step 33992, t = 0.339394 s"))
    [row] = failure_rows([clump], None).itertuples()
    assert (row.cause, row.x_m, row.y_m, row.t_s) == ("particles clump", 0.7806, 0.0008345, 0.339394)
    assert row.reproduced == "not run yet (`dambreak stability`)" and row.beside == "none"


def test_report_writes_the_section_and_its_csv(tmp_path):
    index = write_report(load_campaign("interfaces"), STORE, tmp_path)
    md = (index.parent / "index.md").read_text()
    assert "## The study against here" in md
    table = pd.read_csv(index.parent / "study_against_here.csv")
    assert list(table.id) == list(numbers().id) and table.verdict.notna().all()


def test_the_report_indexes_its_snapshot_figures_by_the_studys_figures_before_drawing_them(tmp_path):
    """The dry and shallow wet beds through SWE alone (instant): their free-surface figures name the study's
    Figures 1 and 2, the index lists those two files (written) ahead of the figures, and names Figure 3 and the
    sections 4-5 figures as standing for nothing here."""
    from comparisons.execution import validate
    from test_campaign import write_campaign
    path = write_campaign(tmp_path, 'scenes = ["sec3_dry_bed.toml", "sec3_wet_bed_h1_1.0.toml"]\n'
                          'solvers = ["swe"]\n[tiers.a]\n')
    validate(load_campaign(path), tmp_path / "runs", tmp_path / "store", progress=False)
    index = write_report(load_campaign(path), tmp_path / "store", tmp_path / "reports")
    md = (index.parent / "index.md").read_text()
    assert md.index("## The study's figures, figure by figure") < md.index("## Free surface")
    figures = pd.read_csv(index.parent / "study_figures.csv")
    assert list(figures.study) == ["Figure 1", "Figure 2"]
    assert list(figures.ours) == ["surface_a_sec3_dry_bed.png", "surface_a_sec3_wet_bed_h1_1.0.png"]
    assert all((index.parent / f).exists() and f"({f})" in md for f in figures.ours)
    assert f"no figure here names: {', '.join(map(str, range(3, 18)))}." in md


def test_captions_name_the_studys_figures_as_numbers_ranges_and_lists():
    assert figures_named("a (the study's Figures 12 and 14). Scene x") == ("Figures 12 and 14", [12, 14])
    assert figures_named("b (the study's Figures 5-7). Scene x") == ("Figures 5-7", [5, 6, 7])
    assert figures_named("c (the study's Figure 1). Scene scenes/sec3_dry_bed.toml") == ("Figure 1", [1])
    assert figures_named("d: free surface. Scene x (Figure 2)") == ("", [])
    assert named_in_source("Martin & Moyce (1952), Phil. Trans. R. Soc. A 244, Fig. 3: column") == ""


def test_each_study_scene_names_figures_of_its_own_section_and_section_3_one_figure_per_case():
    """The scenes' sources name the study's figures their snapshots reproduce: sec3's three cases Figures 1, 2, 3
    (one each), sec4 and sec5 figures inside their sections' ranges (jian2015.md: 4-7, 8-17)."""
    named = {}
    for path in sorted((ROOT / "scenes").glob("sec[345]_*.toml")):
        scene = load_scene(path)
        _, numbers_ = figures_named(named_in_source(scene.source))
        assert numbers_ and set(numbers_) <= set(STUDY_FIGURE_SECTIONS[int(scene.name[3])]), scene.name
        named[scene.name] = numbers_
    assert sorted(n for name, ns in named.items() if name.startswith("sec3_") for n in ns) == [1, 2, 3]


def test_the_figure_index_groups_our_figures_by_the_studys_and_names_those_no_figure_stands_for(tmp_path):
    doc = Document(tmp_path, "t")
    doc.heading("early")
    at = len(doc.blocks)
    doc.heading("figures")
    doc.blocks += [("figure", "surface_study_sec3_dry_bed", "sec3_dry_bed, study: free surface (the study's Figure 1)"
                    ". Scene x"),
                   ("figure", "surface_sec3_study_sec3_dry_bed", "sec3_dry_bed, sec3_study: free surface (the study's "
                    "Figure 1). Scene x"),
                   ("figure", "front_study_sec3_dry_bed", "sec3_dry_bed, study: front position. Scene x"),
                   ("figure", "interfaces_final", "Final interfaces (the study's Figures 15 and 17), the finest")]
    rows, unnamed = figure_index_rows(doc.blocks)
    assert list(rows.study) == ["Figure 1", "Figures 15 and 17"] and list(rows.section) == [3, 5]
    assert list(rows.figures_here) == [2, 1] and rows.shows_here[0] == "free surface"
    assert unnamed == [n for n in range(2, 18) if n not in (15, 17)]
    start = len(doc.blocks)
    doc.heading("index")
    doc.move_back(start, at)
    assert [b[2] for b in doc.blocks if b[0] == "h"] == ["early", "index", "figures"]


@pytest.mark.parametrize("amplitude, seen", [(0.0, False), (0.1, True)])
def test_oscillations_near_the_bore_are_seen_only_where_the_surface_oscillates(amplitude, seen):
    """Section 5's six depths with SWE's exact surface at 50 s, plus (or not) a wave of `amplitude` bore heights
    over the six depths h2 behind the bore: its standard deviation there is amplitude / sqrt(2) of the bore
    height (a whole number of wavelengths), against none in the quiet uniform state behind."""
    results = []
    for h1 in ("2", "3", "4", "5", "6", "7"):
        r = _result("sec5", f"sec5_channel_h1_{h1}", "sph", dt=0.0004, alpha=0.1, density_diffusion=0.1)
        s, swe = r.run.scene, solution(r.run.scene)
        x = np.arange(0.0, s.length, 0.05)
        eta = swe.depth(x, s.end_time)
        x_bore, h2 = float(swe.front(s.end_time)), swe.h2
        behind = (x > x_bore - 6 * h2) & (x < x_bore)
        eta[behind] += amplitude * (h2 - s.h1) * np.sin(2 * np.pi * (x_bore - x[behind]) / h2)
        r.tables["profiles"] = pd.DataFrame({"t": s.end_time, "x": x, "eta": eta})
        near, quiet = bore_oscillation(r)
        assert near == pytest.approx(amplitude / np.sqrt(2), abs=0.003) and quiet < 1e-9
        results.append(r)
    row = study_rows(results, code_version()).set_index("id").loc["s5_oscillations"]
    assert row.verdict == ("reproduced (seen)" if seen else "differs (not seen)")


def jet_share(t: float, jet: bool, scale: float) -> pd.DataFrame:
    """A share table at time t on a grid of 0.25 scale (the field's L/2 for L = 0.5 scale): water 5 scale deep of
    tail water, with (or not) a jet of reservoir water 1.5 scale above the surface reaching out from a wall of
    water (tests/test_interfaces.py draws the same at 1 m); air points are not stored."""
    X, Y = np.meshgrid(np.arange(240) * 0.25 * scale, np.arange(36) * 0.25 * scale)
    water = Y < 5.0 * scale
    if jet:
        water |= ((X >= 18 * scale) & (X < 20 * scale) & (Y < 8 * scale)) | (
            (X >= 18 * scale) & (X < 26 * scale) & (Y >= 6.5 * scale) & (Y < 8 * scale))
    return pd.DataFrame({"t": t, "x": X[water], "y": Y[water], "phi": 1.0, "psi": (Y[water] > 5.5 * scale) * 1.0})


@pytest.mark.parametrize("jet_at, expected", [((4.0,), "reproduced (seen)"), ((), "differs (not seen)"),
                                              ((9.0,), "differs (not seen)")])
def test_the_front_has_broken_by_6_6_s_when_its_surface_overhangs_by_then(jet_at, expected):
    r = _result("study", "sec3_wet_bed_h1_1.0", "sph", dt=0.0002, **STUDY)
    r.tables["share"] = pd.concat([jet_share(t, t in jet_at, 1.0) for t in r.run.scene.times])
    row = study_rows([r], code_version()).set_index("id").loc["s3_breaking"]
    assert row.verdict == expected
    assert ("4 s at x = " in row.ours) == (4.0 in jet_at)


@pytest.mark.parametrize("speeds, expected", [((-2.0, 9.0), "reproduced (seen)"), ((1.0, 9.0), "differs (not seen)"),
                                              ((None, 9.0), "not measurable here (")])
def test_two_waves_part_in_opposite_directions_on_the_deep_wet_bed(speeds, expected):
    """A 7 m surface with two humps 1.5 m high leaving x = 110 m at the given speeds (None: no second hump) and a
    ripple of 0.1 m, below the crests' prominence (0.1 (h0 - h1) = 0.55 m): parting humps are the study's two
    waves, their speeds recovered; humps that both go downstream are not; one hump is no pair to follow."""
    r = _result("study", "sec3_wet_bed_h1_4.5", "sph", dt=0.0002, **STUDY)
    x = np.arange(0.0, 200.0, 0.05)
    frames = []
    for t in r.run.scene.times:
        eta = 7.0 + 0.1 * np.sin(x) + sum(1.5 * np.exp(-((x - 110.0 - u * t) / 2.0) ** 2) for u in speeds if u)
        frames.append(pd.DataFrame({"t": t, "x": x, "eta": eta}))
    r.tables["profiles"] = pd.concat(frames)
    row = study_rows([r], code_version()).set_index("id").loc["s3_two_waves"]
    assert row.verdict.startswith(expected), row.verdict
    if speeds[0] is not None:
        assert row.ours_value == pytest.approx(speeds[0], abs=0.1)


def test_sph_against_vof_cost_in_section_4_is_not_measurable_where_vof_cannot_lift_a_gate():
    """The study ran VOF with the gate of section 4; our generated cases have no moving gate: the row says so
    instead of lacking a run."""
    runs = [_result("sec4", f"sec4_mixing_h1_{h1}", "sph", dt=0.00001, **STUDY)
            for h1 in ("0.015", "0.030", "0.058", "0.070")]
    row = study_rows(runs, code_version()).set_index("id").loc["s4_sph_cheaper"]
    assert row.verdict.startswith("not measurable here (VOF cannot run sec4_mixing_h1_0.015: moving_gate: ")


def mushroom_share(t: float, on: bool, scale: float) -> pd.DataFrame:
    """A share table at time t on a grid of 0.25 scale (the field's L/2 for L = 0.5 scale): reservoir water 5 scale
    deep behind x = 20 scale, tail water 3 scale deep ahead of it, a stem of tail water at 20-21 scale rising to 7.5
    scale with (or without) a head at 6.5-7.5 scale from 18.5 to 21.8 scale (tests/test_interfaces.py draws it at
    1 m through the real field)."""
    X, Y = np.meshgrid(np.arange(240) * 0.25 * scale, np.arange(36) * 0.25 * scale)
    reservoir = (X < 20 * scale) & (Y < 5 * scale)
    tail = ((X >= 20 * scale) & (Y < 3 * scale)) | ((X >= 20 * scale) & (X < 21 * scale) & (Y < 7.5 * scale))
    if on:
        tail |= (X >= 18.5 * scale) & (X < 21.8 * scale) & (Y >= 6.5 * scale) & (Y < 7.5 * scale)
    water = reservoir | tail
    return pd.DataFrame({"t": t, "x": X[water], "y": Y[water], "phi": 1.0, "psi": reservoir[water] * 1.0})


@pytest.mark.parametrize("at, expected", [((0.327,), "reproduced (seen)"), ((), "differs (not seen)")])
def test_the_mushroom_jet_is_seen_where_the_tail_water_head_overhangs_its_stem_on_both_sides(at, expected):
    """Section 4's shallow layer (h1 = 0.015 m = 3 scale, L = 2.5 mm): a head over the stem at one snapshot is the
    study's mushroom jet, named with its time and stem; a bare stem at every snapshot is not."""
    r = _result("sec4", "sec4_mixing_h1_0.015", "sph", dt=0.00001, **STUDY)
    r.tables["share"] = pd.concat([mushroom_share(t, t in at, 0.005) for t in r.run.scene.times])
    row = study_rows([r], code_version()).set_index("id").loc["s4_mushroom"]
    assert row.verdict == expected
    assert ("0.327 s, stem at x = 0.1 m, head over 0.0925-0.109 m" in row.ours) == bool(at), row.ours


def onset_share(t: float, h1: float, onset: float) -> pd.DataFrame:
    """A share table at time t on section 4's field grid (1.25 mm, L = 2.5 mm): a reservoir 0.15 m deep behind the
    gate at x = 0.38 m and tail water h1 deep; until 0.05 s the lifted gate's plate, a dry band 4 mm wide at the gate
    from 0.03 to 0.12 m under the reservoir water; from `onset` on, a jet 10 mm thick reaching from a wall of water
    past the gate out to 0.45 m over 10 mm of air above the tail water."""
    X, Y = np.meshgrid(np.arange(480) * 0.00125, np.arange(160) * 0.00125)
    water = ((X < 0.38) & (Y < 0.15)) | (Y < h1)
    if t <= 0.05 + 1e-9:
        water &= ~((np.abs(X - 0.38) < 0.002) & (Y > 0.03) & (Y < 0.12))
    if t >= onset - 1e-9:
        water |= ((X >= 0.38) & (X < 0.40) & (Y < h1 + 0.02)) | ((X >= 0.38) & (X < 0.45) & (Y >= h1 + 0.01)
                                                                   & (Y < h1 + 0.02))
    return pd.DataFrame({"t": t, "x": X[water], "y": Y[water], "phi": 1.0, "psi": (X[water] < 0.38) * 1.0})


@pytest.mark.parametrize("onsets, expected", [((0.06, 0.08, 0.09), "reproduced (seen)"),
                                              ((0.09, 0.08, 0.09), "differs (not seen)"),
                                              ((0.04, 0.04, 0.09), "not measurable here (the surface overhangs at "
                                                                   "the first output time, 0.04 s")])
def test_the_wave_s_onset_is_the_first_overhang_past_the_gate(onsets, expected):
    """Section 4's three 2 mm depths, each with the gate's plate reading as air under the reservoir water at the first
    output times (every depth would overhang at 0.04 s, and the onset be unmeasurable, were the gate's columns
    counted) and a jet past the gate from its own onset: later for a deeper layer is the study's finding, seen;
    sooner for a deeper layer is not; two depths overhanging at the first output time leave the onset unknown.
    Each depth's onset is its jet's."""
    results = []
    for h1, onset in zip(("0.030", "0.058", "0.070"), onsets):
        r = _result("sec4", f"sec4_mixing_h1_{h1}", "sph", dt=2e-05, **STUDY)
        r.tables["share"] = pd.concat([onset_share(t, float(h1), onset) for t in r.run.scene.times])
        results.append(r)
    row = study_rows(results, code_version()).set_index("id").loc["s4_wave_later"]
    assert row.verdict.startswith(expected), row.verdict
    if not expected.startswith("not measurable"):
        assert row.ours == "first overhang at " + "; ".join(
            f"sec4_mixing_h1_{h1}: {onset:g} s" for h1, onset in zip(("0.030", "0.058", "0.070"), onsets))
