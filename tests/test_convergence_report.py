"""The convergence study's report sections (comparisons.convergence_report) on inputs with known answers: the
Richardson extrapolate and GCI of a second-order quantity, the verdicts of oscillating and diverging sequences,
the CPU a tolerance costs on a power-law curve, a cost law recovered from noisy data and used by Table 1, and the
sections written from the committed demo store."""
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.campaign import load_campaign
from comparisons.contract import RunRecord, code_version
from comparisons.convergence_report import (arbiter_table, convergence_sections, convergence_table, cost_at,
                                            cost_laws, cpu_to_reach, decision_table, loglog_fit, richardson,
                                            study_grid_table)
from comparisons.metrics import observed_order
from comparisons.report import Document, table1, write_report
from comparisons.results import RunResult, load_results

STORE = Path(__file__).parents[1] / "results"


@pytest.mark.parametrize("h", [[0.1, 0.2, 0.4], [0.1, 0.15, 0.3], [0.4, 0.1, 0.2, 0.8]])
def test_second_order_quantity_extrapolates_to_its_limit_within_its_gci(h):
    """f = 1 + 0.3 h^2: p = 2, f_ext = 1, and the GCI (1.25 |f1 - f2| / (r21^2 - 1) = 1.25 |f1 - 1| for an exact
    second-order sequence) bounds the finest value's error; a fourth, coarser level is not used."""
    f = [1 + 0.3 * x ** 2 for x in h]
    out = richardson(h, f)
    f1 = 1 + 0.3 * min(h) ** 2
    assert out["p"] == pytest.approx(2.0, abs=1e-6)
    assert out["f_ext"] == pytest.approx(1.0, abs=1e-9)
    assert out["gci"] >= abs(f1 - 1) and out["gci"] == pytest.approx(1.25 * abs(f1 - 1), rel=1e-6)
    h1, h2, h3 = sorted(h)[:3]
    assert out["R"] == pytest.approx((h2 ** 2 - h1 ** 2) / (h3 ** 2 - h2 ** 2), rel=1e-12)
    assert out["verdict"] == "asymptotic"


@pytest.mark.parametrize("f, verdict", [([1.0, 1.1, 0.95], "not asymptotic (oscillating)"),
                                        ([1.0, 1.2, 1.3], "not asymptotic (diverging)"),
                                        ([1.0, 1.0, 1.2], "not asymptotic (no observed order)")])
def test_sequences_that_do_not_converge_monotonically_are_not_asymptotic(f, verdict):
    out = richardson([0.1, 0.2, 0.4], f)
    assert out["verdict"] == verdict
    assert out["finest_change"] == pytest.approx(abs(f[1] - f[0]) / f[0])  # what the last refinement moved
    if verdict.endswith("(diverging)"):
        assert out["R"] == pytest.approx(2.0)
    # an oscillation's uncertainty is half the range of the three values (Stern et al. 2001), and only its
    if verdict.endswith("(oscillating)"):
        assert out["u_osc"] == pytest.approx(0.075)
    else:
        assert math.isnan(out["u_osc"])


def test_convergence_table_orders_and_skips_quantities_with_two_levels():
    """Front-position error 0.05 + 2 h^1.5 (its limit: the model error 0.05) at four spacings, an interface
    slope without an external reference at three, and a speed at two: the table has the first two, the
    extrapolate of the three finest, and for the error its least-squares slope over all four levels of
    ln(error) against ln(h) (not 1.5: the model error flattens it) with a standard error."""
    h = np.array([0.05, 0.1, 0.2, 0.4])
    err = 0.05 + 2 * h ** 1.5
    levels = pd.concat([
        pd.DataFrame({"scene": "s", "solver": "sph", "quantity": "front_position_error", "spacing_m": h,
                      "value": err, "error": err, "cpu_s": 1 / h ** 3}),
        pd.DataFrame({"scene": "s", "solver": "sph", "quantity": "slope_below_deg", "spacing_m": h[:3],
                      "value": 20 + 5 * h[:3], "error": np.nan, "cpu_s": 1 / h[:3] ** 3}),
        pd.DataFrame({"scene": "s", "solver": "sph", "quantity": "front_speed_m_s", "spacing_m": h[:2],
                      "value": [1.0, 1.1], "error": [0.1, 0.2], "cpu_s": 1 / h[:2] ** 3}),
    ], ignore_index=True)
    conv = convergence_table(levels).set_index("quantity")
    assert list(conv.index) == ["front_position_error", "slope_below_deg"]
    pos = conv.loc["front_position_error"]
    assert pos.spacings_m == "0.05, 0.1, 0.2, 0.4" and pos.levels == 4
    assert pos.p == pytest.approx(1.5, abs=1e-6) and pos.f_ext == pytest.approx(0.05, abs=1e-9)
    fit = loglog_fit(h, err)
    assert pos.error_order == pytest.approx(fit.b) and 0.5 < pos.error_order < 1.5 and pos.error_order_se > 0
    slope = conv.loc["slope_below_deg"]
    assert slope.p == pytest.approx(1.0, abs=1e-6) and slope.f_ext == pytest.approx(20.0, abs=1e-9)
    assert math.isnan(slope.error_order)


def test_cpu_to_reach_a_tolerance_on_a_power_law_curve():
    """cpu = 100 err^-2 is a straight line in log-log, so the interpolation is exact: 40000 s at 5 %."""
    err = np.array([0.03, 0.2, 0.08])  # in no particular order
    cpu = 100 * err ** -2.0
    value, how = cpu_to_reach(cpu, err, 0.05)
    assert how == "interpolated" and value == pytest.approx(40000.0, rel=1e-12)
    assert cpu_to_reach(cpu, err, 0.10) == (pytest.approx(10000.0, rel=1e-12), "interpolated")
    assert cpu_to_reach(cpu, err, 0.25) == (pytest.approx(2500.0), "at most")
    value, how = cpu_to_reach(cpu, err, 0.02)
    assert how == "not reached" and math.isnan(value)
    # a curve that dips below the tolerance and comes back: its cheapest crossing
    value, how = cpu_to_reach([1.0, 10.0, 100.0], [0.2, 0.04, 0.06], 0.05)
    assert how == "interpolated" and value == pytest.approx(10 ** (math.log(4) / math.log(5)), rel=1e-12)


def test_decision_table_names_the_cheapest_solver_and_says_when_it_is_undecided():
    sph_err, vof_err = np.array([0.2, 0.08, 0.03]), np.array([0.04, 0.03])
    errs = pd.DataFrame({"scene": "s", "solver": ["sph"] * 3 + ["openfoam"] * 2 + ["swe"],
                         "cpu_s": [*(100 * sph_err ** -2), 5e4, 1e5, 0.01],
                         "front_speed_rel_error": [*sph_err, *vof_err, 0.0],
                         "front_position_error": np.nan, "profile_l1": np.nan})
    table = decision_table(errs, ["s"]).set_index("tolerance")
    assert set(table.error) == {"front speed"} and "SWE CPU s" not in table
    assert table.loc["10%", "SPH CPU s"] == "1e+04" and table.loc["10%", "VOF CPU s"] == "<= 5e+04"
    assert table.loc["10%", "cheapest"] == "SPH or VOF (below their measured range)"
    assert table.loc["2%", "SPH CPU s"] == "not reached" and table.loc["2%", "VOF CPU s"] == "not reached"
    assert table.loc["2%", "cheapest"] == "none"
    assert table.loc["5%", "cheapest"] == "SPH or VOF (below their measured range)"


def test_cost_law_recovers_its_exponent_within_its_stated_uncertainty():
    """cpu = 3 d^-3 with 10 % multiplicative noise at eight spacings: b = -3 within two standard errors (of
    about 0.04), and the ~68 % interval at the study's 0.1 m holds the law's 3000 s; exact data give it exactly."""
    d = np.geomspace(0.5, 0.05, 8)
    noisy = 3 * d ** -3 * np.exp(np.random.default_rng(7).normal(0, 0.1, d.size))
    fit = loglog_fit(d, noisy)
    assert fit.n == 8 and 0.01 < fit.se_b < 0.08 and abs(fit.b + 3) < 2 * fit.se_b
    mid, lo, hi = cost_at(fit, 0.1)
    assert lo < 3000 < hi and lo < mid < hi
    exact = loglog_fit(d, 3 * d ** -3)
    assert exact.b == pytest.approx(-3, abs=1e-12) and exact.se_b == pytest.approx(0, abs=1e-9)
    assert cost_at(exact, 0.1) == pytest.approx((3000.0, 3000.0, 3000.0), rel=1e-9)
    assert loglog_fit(d[:2], noisy[:2]) is None


def _result(run, cpu_s: float) -> RunResult:
    record = RunRecord(scene=run.scene.name, scene_file=str(run.scene.path), scene_digest=run.scene.digest(run.solver),
                       solver=run.solver, status="ok", code_version="test", cpu_s=cpu_s, dof=1, steps=1,
                       parameters={"activity": False} if run.solver == "sph" else {},
                       machine={"calibration_s": 0.5, "cpu": "Test CPU", "threads": 2},
                       notes={"ranks": 4} if run.solver == "openfoam" else {})
    return RunResult(run, Path("unused"), record, {})


def test_table1_uses_the_fitted_law_where_a_case_has_three_spacings():
    """The convergence campaign's section-3 dry bed: SPH at three spacings with cpu = 2 d^-2.5 (a law, not d^-3),
    VOF at two. Table 1 predicts SPH at 0.1 m from the law, 2 x 0.1^-2.5 s, for every tier's row, and nothing
    for VOF (two spacings: no law is assumed); the law in calibrated units has the same exponent. Each row names
    the machine of its runs: the CPU and the Numba threads or MPI ranks of its record."""
    runs = [r for r in load_campaign("convergence").runs if r.scene.name == "sec3_dry_bed"
            and ((r.solver == "sph" and r.tier in ("h0_20", "h0_40", "h0_60")) or
                 (r.solver == "openfoam" and r.tier in ("h0_20", "h0_40")))]
    results = [_result(r, 2 * r.resolution() ** -2.5) for r in runs]
    [law] = cost_laws(results).values()
    assert (law.scene, law.solver, law.activity, law.cpu.n) == ("sec3_dry_bed", "sph", "off", 3)
    assert law.cpu.b == pytest.approx(-2.5, abs=1e-12) and law.calibrated.b == pytest.approx(-2.5, abs=1e-12)
    t1 = table1(results).set_index("tier")
    expected = 2 * 0.1 ** -2.5 / 3600  # the scene's end time is the study's 7.4 s
    sph = t1.loc[["h0_20", "h0_40", "h0_60"]]
    for column in ("sph_cpu_h_at_study_grid", "sph_cpu_h_low", "sph_cpu_h_high"):  # no scatter: a zero interval
        np.testing.assert_allclose(sph[column], expected, rtol=1e-9)
    assert set(sph.sph_extrapolation) == {"fitted d^-2.50 (3 runs)"}
    for tier in ("h0_20", "h0_40"):
        assert (t1.loc[tier, "sph_machine"], t1.loc[tier, "vof_machine"]) == ("Test CPU, 2 threads", "Test CPU, 4 ranks")
        assert np.isnan(t1.loc[tier, "vof_cpu_h_at_study_grid"])
        assert t1.loc[tier, "vof_extrapolation"] == "not extrapolated: 2 spacings of the case here, a cost law needs 3"
    [row] = study_grid_table(cost_laws(results), {"sec3_dry_bed": runs[0].scene}).to_dict("records")
    assert (row["solver"], row["runs"], row["study_cpu_h"]) == ("sph", 3, 3.10)
    assert (row["cpu_h_low"], row["cpu_h_at_study_grid"], row["cpu_h_high"]) == pytest.approx((expected,) * 3)
    assert row["ratio_to_study"] == pytest.approx(expected / 3.10)


@pytest.fixture(scope="module")
def demo_report(tmp_path_factory):
    """The demo campaign's report from the committed store, written into a scratch folder."""
    campaign = load_campaign("demo")
    html = write_report(campaign, STORE, tmp_path_factory.mktemp("reports"))
    return campaign, html.parent


def test_demo_report_has_the_convergence_sections_from_the_stored_runs(demo_report):
    """VOF ran the Koshizuka & Oka column at three spacings (the demo's SPH entries may be stale, and are then
    left out): its convergence rows hold the stored speeds, their Richardson order as the accuracy table's, the
    model-error row the experiment's offset, and the cost law the three runs' CPU seconds."""
    campaign, folder = demo_report
    md = (folder / "index.md").read_text()
    for heading in ("## Convergence", "## What a tolerance costs", "## Model error beside discretisation error",
                    "## Cost laws measured"):
        assert heading in md
    assert md.index("## Accuracy against cost") < md.index("## Convergence") < md.index("## What each solver")
    assert (folder / "cost_laws.png").exists()
    vof = sorted((r for r in load_results(campaign, STORE) if r.run.solver == "openfoam" and r.status == "ok"
                  and r.run.scene.name == "exp_koshizuka_oka"), key=lambda r: r.resolution)
    h, u = [r.resolution for r in vof], [r.errors.speed for r in vof]
    p, u_ext = observed_order(h, u)
    conv = pd.read_csv(folder / "convergence.csv")
    row = conv[(conv.solver == "openfoam") & (conv.quantity == "front_speed_m_s")].iloc[0]
    assert row.p == pytest.approx(p, rel=1e-5) and row.f_ext == pytest.approx(u_ext, rel=1e-5)
    assert row["values"] == ", ".join(f"{x:.4g}" for x in u)
    acc = pd.read_csv(folder / "accuracy.csv")
    assert acc[acc.solver == "openfoam"].richardson_p.iloc[0] == pytest.approx(row.p, rel=1e-5)
    model = pd.read_csv(folder / "model_error.csv")
    speed = model[(model.solver == "openfoam") & (model.quantity == "front speed")].iloc[0]
    u_exp = vof[0].errors.speed_ref
    if row.verdict == "asymptotic":
        assert speed.model_error == pytest.approx(abs(u_ext - u_exp) / u_exp, rel=1e-5)
        assert speed.discretisation_error == pytest.approx(abs(u[0] - u_ext) / u_exp, rel=1e-5)
    position = model[(model.solver == "openfoam") & (model.quantity == "front position")].iloc[0]
    verdict = conv[(conv.solver == "openfoam") & (conv.quantity == "front_position_error")].verdict.iloc[0]
    assert position.finest_error == pytest.approx(vof[0].errors.front_position_error, rel=1e-5)
    assert position.larger.startswith("unknown") == (verdict not in ("asymptotic", "not asymptotic (oscillating)"))
    if verdict == "not asymptotic (oscillating)":  # the finest error is the model's, u_osc bounds the rest
        u_osc = conv[(conv.solver == "openfoam") & (conv.quantity == "front_position_error")].u_osc.iloc[0]
        assert position.model_error == pytest.approx(position.finest_error)
        assert position.discretisation_error == pytest.approx(u_osc)
        assert position.larger.split()[0] == ("model" if abs(position.finest_error) > u_osc else "discretisation")
    laws = pd.read_csv(folder / "cost_laws.csv").set_index(["scene", "solver"])
    fit = loglog_fit(h, [r.record.cpu_s for r in vof])
    assert laws.loc[("exp_koshizuka_oka", "openfoam"), "b_cpu"] == pytest.approx(fit.b, rel=1e-5)
    assert laws.loc[("exp_koshizuka_oka", "openfoam"), "runs"] == 3
    for name in ("tolerance_cost", "convergence", "model_error"):
        assert not pd.read_csv(folder / f"{name}.csv").empty


def test_no_convergence_sections_without_three_spacings(tmp_path):
    """The demo's h0_20 tier alone has every scene at one spacing: the sections add nothing."""
    results = [r for r in load_results(load_campaign("demo"), STORE) if r.run.tier == "h0_20"]
    doc = Document(tmp_path, "t")
    convergence_sections(doc, results, code_version())
    assert doc.blocks == [] and not list(tmp_path.iterdir())


def _channel(values: dict[str, tuple[float, float]]) -> pd.DataFrame:
    """Section-5 channel rows of h1 = 3 m: per solver its slope above mid-depth at 0.5 and 0.25 m spacing."""
    rows = []
    for solver, (coarse, fine) in values.items():
        for spacing, v in ((0.5, coarse), (0.25, fine)):
            if v is None:
                continue
            rows.append({"scene": "sec5_channel_h1_3", "tier": f"t{spacing}", "solver": solver, "spacing_m": spacing,
                         "smoothing_m": 0.5, "slope_above_deg": v})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("values, answer", [
    ({"sph": (14.0, 15.0), "openfoam": (18.0, 17.0)}, "the equations give 16 (SPH and VOF converged and agree); "
                                                      "the study's 32: off by +16"),
    ({"sph": (30.0, 31.0), "openfoam": (34.0, 33.0)}, "the equations give 32 (SPH and VOF converged and agree); "
                                                      "the study's 32: reproduced"),
    ({"sph": (14.0, 15.0), "openfoam": (160.0, 168.0)}, "not decided: VOF not converged"),
    ({"sph": (14.0, 15.0), "openfoam": (100.0, 101.0)}, "the converged models disagree (SPH 15, VOF 101): the "
     "equations they solve differ here, not their resolution; the study's 32 lies between them"),
    ({"sph": (14.0, 15.0), "openfoam": (20.0, 21.0)}, "the converged models disagree (SPH 15, VOF 21): the "
     "equations they solve differ here, not their resolution; the study's 32 is given by neither"),
    ({"sph": (14.0, 15.0)}, "not decided: no VOF run"),
    ({"sph": (14.0, 15.0), "openfoam": (None, 168.0)}, "not decided: VOF at one spacing"),
])
def test_the_arbiter_says_what_converged_sph_and_vof_give_against_the_study(values, answer):
    table = arbiter_table(_channel(values)).set_index("quantity")
    assert table.loc["slope_above_deg"].answer.startswith(answer)
    assert table.loc["slope_above_deg"].SPH == f"{values['sph'][1]:.3g} at 0.25 m (converged)"
