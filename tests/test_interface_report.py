"""The report's section-5 table (`comparisons.interface_report.channel_rows`) and its convergence table on runs
made of exact data.

The run: SWE's uniform state (h2 deep) of the h1 = 3 m channel carries a kinked interface through the contact
x0 + u2 t (20 deg from the horizontal below mid-depth, 32 deg above it, the study's case-C slopes) whose offsets
from the contact grow linearly until 20 s and then hold; particles 0.25 m apart sample it and go through the real
share field; the depth-averaged velocity is 10 % below u2. Every number of the row is then known.
"""
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.campaign import Run
from comparisons.contract import RunRecord
from comparisons.interface_report import (channel_rows, converged_bound, convergence_rows, convergence_summary,
                                          end_walls_change, field_rows, remaining_offset, with_fields)
from comparisons.results import RunResult
from comparisons.scene import load_scene
from comparisons.share import share_field, share_table
from swe.dambreak import DamBreak

SCENE = Path(__file__).parents[1] / "scenes" / "sec5_channel_h1_3.toml"
BELOW, ABOVE, GROWN = 20.0, 32.0, 20.0  # slopes (deg) and the time (s) the interface stops growing
DR = 0.25


def offset(y, mid, grow, above=ABOVE):
    cot = np.where(y < mid, 1 / math.tan(math.radians(BELOW)), 1 / math.tan(math.radians(above)))
    return grow * (y - mid) * cot


def exact_result(dr=DR, tier="exact", above=ABOVE):
    scene = load_scene(SCENE)
    swe = DamBreak(scene.h0, scene.h1, x0=scene.gate_x)
    mid = 0.5 * swe.h2
    frames = []
    for t in scene.times:
        c = float(swe.contact(t))
        X, Y = np.meshgrid(c - 40 + (np.arange(round(80 / dr)) + 0.5) * dr, (np.arange(round(swe.h2 / dr)) + 0.5) * dr)
        x, y = X.ravel(), Y.ravel()
        reservoir = (x < c + offset(y, mid, min(t / GROWN, 1.0), above)).astype(float)
        f = share_field(x, y, np.full(x.size, dr * dr), reservoir, scene.interface_smoothing, scene.length)
        frames.append(pd.DataFrame(share_table(t, f)))
    x = np.linspace(0.0, scene.length, 4001)
    velocity = pd.DataFrame({"t": scene.end_time, "x": x, "u": 0.9 * swe.u2})
    record = RunRecord(scene=scene.name, scene_file=str(SCENE), scene_digest="", solver="sph", status="ok",
                       notes={"resolution_m": dr})
    run = Run(campaign="exact", tier=tier, scene=scene, solver="sph", overrides={})
    tables = {"share": pd.concat(frames, ignore_index=True), "velocity": velocity}
    return RunResult(run=run, folder=Path("."), record=record, tables=tables), swe, scene


def test_channel_row_of_exact_data():
    result, swe, scene = exact_result()
    rows = channel_rows([result])
    assert len(rows) == 1
    row = rows.iloc[0]
    h2, bed = swe.h2, scene.interface_bed_height
    mid = 0.5 * h2
    assert row.velocity_deficit == pytest.approx(0.1, abs=1e-12)
    assert row.u2_swe_m_s == pytest.approx(swe.u2, rel=1e-12)
    assert row.slope_below_deg == pytest.approx(BELOW, abs=1.5)
    assert row.slope_above_deg == pytest.approx(ABOVE, abs=1.5)
    assert (row.study_slope_below_deg, row.study_slope_above_deg) == (20.0, 32.0)
    span = (h2 - mid) / math.tan(math.radians(ABOVE)) + (mid - bed) / math.tan(math.radians(BELOW))
    assert row.span_m == pytest.approx(span, abs=2 * DR)
    assert row.mixing_depth_m == pytest.approx(h2 - bed, abs=DR)
    # the span, growing as t / 20 s until 20 s, is within 10 % of its settled value from 18 s on; smoothed over
    # three outputs and interpolated between them, the history finds it within a quarter of an output interval
    assert row.equilibrium_time_s == pytest.approx(0.9 * GROWN, abs=0.25 * row.output_interval_s)
    assert row.interface_speed_m_s == pytest.approx(swe.u2, rel=0.01)  # the mid-depth point rides the contact
    # the volume-equivalent contact is the depth-mean of the interface: (h2 / 8) (cot 32 - cot 20) from x0 + u2 t
    mean_offset = h2 / 8 * (1 / math.tan(math.radians(ABOVE)) - 1 / math.tan(math.radians(BELOW)))
    assert row.contact_minus_swe_m == pytest.approx(mean_offset, abs=0.1)
    assert row.smoothing_m == pytest.approx(scene.interface_smoothing)


def test_equilibrium_time_is_judged_to_one_output_interval():
    """A time read off outputs 2.5 s apart is known to 2.5 s: two runs settling at 10.4 and 8.9 s agree; at
    100 s the 5 % bound (5 s) is the larger."""
    assert converged_bound("equilibrium_time_s", 10.4, 0.5, 2.5) == 2.5 >= abs(10.4 - 8.9)
    assert converged_bound("equilibrium_time_s", 100.0, 0.5, 2.5) == pytest.approx(5.0)
    assert converged_bound("top_excess_m", -0.3, 0.5) == 0.5  # a lean is a length on the field: L


def test_convergence_table_of_exact_data_at_two_spacings():
    """The same exact interface sampled at 0.25 and 0.125 m: every slope changes by under CONVERGED_DEG and
    every length by under 5 %, so each is converged; a run whose slopes are shifted by 6 deg is not."""
    fine, _, _ = exact_result(0.125, "fine")
    coarse, _, _ = exact_result(0.25, "coarse")
    rows = channel_rows([fine, coarse])
    table = convergence_rows(rows, pd.DataFrame())
    for q in ("slope_below_deg", "slope_above_deg", "span_m", "interface_speed_m_s", "velocity_deficit"):
        assert table[table.quantity == q].verdict.iloc[0] == "converged", q
    rows.loc[rows.spacing_m == 0.25, "slope_above_deg"] += 6.0
    shifted = convergence_rows(rows, pd.DataFrame())
    assert shifted[shifted.quantity == "slope_above_deg"].verdict.iloc[0] == "not converged"
    # a deficit near zero is bounded absolutely: 0.2 % against 0.1 % agrees (a relative bound would say not);
    # 0.1 % against 1.2 % does not
    for coarse_deficit, verdict in ((0.002, "converged"), (0.012, "not converged")):
        rows.loc[rows.spacing_m == 0.125, "velocity_deficit"] = 0.001
        rows.loc[rows.spacing_m == 0.25, "velocity_deficit"] = coarse_deficit
        row = convergence_rows(rows, pd.DataFrame()).set_index("quantity").loc["velocity_deficit"]
        assert row.verdict == verdict and row.bound == pytest.approx(0.01), coarse_deficit
    # a span of 3.5 m is bounded by the field's L = 0.5 m, not 5 % of it (0.18 m): 0.4 m agrees, 0.6 m does not
    for coarse_span, verdict in ((3.1, "converged"), (2.9, "not converged")):
        rows.loc[rows.spacing_m == 0.125, "span_m"] = 3.5
        rows.loc[rows.spacing_m == 0.25, "span_m"] = coarse_span
        row = convergence_rows(rows, pd.DataFrame()).set_index("quantity").loc["span_m"]
        assert row.verdict == verdict and row.bound == pytest.approx(0.5), coarse_span


def test_fields_of_one_interface_at_two_spacings_converge_and_of_another_shape_do_not():
    """The exact interface at 0.25 and 0.125 m: the two fields lie within L/5 of each other at the last output
    time and in the mean field (sampling noise), so the field is converged and every convergence row says so; a
    coarse run whose interface stands vertical above mid-depth instead of rising at 32 deg lies more than L away
    (by hand: the contacts' frames shift its lower half by (h2/8) cot 32 = 1.2 m, and the area between the lines,
    about 8 m^2, over the fine line's 14 m gives 0.55 m): not converged."""
    fine, _, scene = exact_result(0.125, "fine")
    L = scene.interface_smoothing
    for coarse, verdict in ((exact_result(0.25, "coarse")[0], "field converged"),
                            (exact_result(0.25, "steep", above=90.0)[0], "field not converged")):
        fields = field_rows([fine, coarse])
        assert list(fields.field_of) == ["instant", "mean"] and fields.t_s.iloc[0] == scene.end_time
        for row in fields.itertuples():
            assert (row.spacings_m, row.smoothing_m, row.field) == ("0.125, 0.25", L, verdict)
            assert row.remaining_offset_m == pytest.approx(row.finest_offset_m)  # a pair of ratio 2 counts once
            if verdict == "field converged":
                assert row.finest_offset_m < 0.2 * L
            else:
                assert row.finest_offset_m > L and row.finest_offset_m == pytest.approx(0.55, abs=0.2 * L)
        table = with_fields(convergence_rows(channel_rows([fine, coarse]), pd.DataFrame()), fields)
        assert set(table.field) == {verdict}
        mean = table.quantity.str.startswith(("mean_", "shear_"))
        assert np.allclose(table.field_offset_m[mean], fields.finest_offset_m.iloc[1])
        assert np.allclose(table.field_offset_m[~mean], fields.finest_offset_m.iloc[0])
        [summary] = convergence_summary(table).itertuples()
        moved = ", ".join(table.quantity[table.verdict == "not converged"]) or "–"
        assert summary.quantities == len(table) and summary.converged == (table.verdict == "converged").sum()
        assert (summary.not_converged_on_a_converged_field, summary.not_converged_on_a_field_that_moved) == (
            (moved, "–") if verdict == "field converged" else ("–", moved))
        if verdict == "field not converged":  # the steeper upper half moves the slope above mid-depth
            assert "slope_above_deg" in moved.split(", ")


def test_a_small_refinement_step_counts_its_offset_as_the_larger_move_it_leaves():
    """Richardson's first-order estimate: a field moving C h lies C (h_c - h_f) from its coarser neighbour and C h_f
    from the converged field; a 1.25 step between 0.5 and 0.4 m that moved 0.2 m leaves 0.8 m (over L = 0.5 m:
    not converged, though the pair lies within L), a halving leaves its own offset."""
    assert remaining_offset(0.2, 0.4, 0.5) == pytest.approx(0.8)
    assert remaining_offset(0.3, 0.5, 1.0) == pytest.approx(0.3)
    C = 0.7  # a field whose position moves as C h, sampled at 2, 1, 0.5, 0.4: every pair leaves C h_f
    for fine, coarse in ((1.0, 2.0), (0.5, 1.0), (0.4, 0.5)):
        assert remaining_offset(C * (coarse - fine), fine, coarse) == pytest.approx(C * fine)


def test_runs_without_an_interface_give_no_row():
    result, _, _ = exact_result()
    result.tables.pop("share")
    assert channel_rows([result]).empty


def test_a_run_smoothed_at_its_own_coarser_spacing_is_left_out_of_the_convergence():
    """A 1 m SPH run is smoothed at 1 m, the finer ones at the scene's 0.5 m: another field, not another level."""
    rows = pd.DataFrame({"scene": "sec5_channel_h1_3", "tier": ["a", "b", "c"], "solver": "sph",
                         "spacing_m": [1.0, 0.5, 0.25], "smoothing_m": [1.0, 0.5, 0.5],
                         "slope_below_deg": [7.0, 19.0, 21.0]})
    [row] = convergence_rows(rows, pd.DataFrame()).itertuples()
    assert (row.spacings_m, row.values, row.verdict) == ("0.25, 0.5", "21, 19", "converged")
    assert convergence_rows(rows[rows.spacing_m > 0.3], pd.DataFrame()).empty


def test_end_walls_change_is_the_largest_surface_change_at_either_wall():
    """A channel with h0 = 10 m and h1 = 3 m: undisturbed walls give 0; a wave that raises the downstream wall's
    surface by 0.2 m at the second time and lowers the upstream one by 0.05 m gives 0.2."""
    from types import SimpleNamespace
    x = np.linspace(0.5, 1099.5, 1100)
    calm = np.where(x < 550.0, 10.0, 3.0)
    scene = SimpleNamespace(h0=10.0, h1=3.0)
    profiles = pd.DataFrame({"t": np.repeat([10.0, 50.0], x.size), "x": np.tile(x, 2),
                             "eta": np.concatenate([calm, calm])})
    assert end_walls_change(profiles, scene) == 0.0
    hit = calm.copy()
    hit[0], hit[-1] = 9.95, 3.2
    profiles["eta"] = np.concatenate([calm, hit])
    assert end_walls_change(profiles, scene) == pytest.approx(0.2)
