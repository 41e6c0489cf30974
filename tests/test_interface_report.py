"""The report's section-5 table (`comparisons.interface_report.channel_rows`) on a run made of exact data.

The run: the SWE contact of the h1 = 3 m channel carries a kinked interface (20 deg from the horizontal below
mid-depth, 32 deg above it, the study's case-C slopes) whose offsets from the contact grow linearly until 20 s
and then hold, and the depth-averaged velocity is 10 % below u2. Every number of the row is then known.
"""
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.campaign import Run
from comparisons.contract import RunRecord
from comparisons.interface_report import channel_rows
from comparisons.results import RunResult
from comparisons.scene import load_scene
from swe.dambreak import DamBreak

SCENE = Path(__file__).parents[1] / "scenes" / "sec5_channel_h1_3.toml"
BELOW, ABOVE, GROWN = 20.0, 32.0, 20.0  # slopes (deg) and the time (s) the interface stops growing


def exact_result():
    scene = load_scene(SCENE)
    swe = DamBreak(scene.h0, scene.h1, x0=scene.gate_x)
    times = np.arange(2.5, scene.end_time + 1e-9, 2.5)
    ys = np.linspace(0.1, 0.9 * swe.h2, 13)  # an odd count: one row at mid-depth, in both halves
    mid = 0.5 * (ys[0] + ys[-1])
    rows = []
    for t in times:
        grow = min(t / GROWN, 1.0)
        for y in ys:
            angle = math.radians(BELOW if y <= mid else ABOVE)
            rows.append({"t": t, "y": y, "x_interface": float(swe.contact(t)) + grow * (y - mid) / math.tan(angle)})
    x = np.linspace(0.0, scene.length, 4001)
    velocity = pd.DataFrame({"t": scene.end_time, "x": x, "u": 0.9 * swe.u2})
    record = RunRecord(scene=scene.name, scene_file=str(SCENE), scene_digest="", solver="sph", status="ok")
    run = Run(campaign="exact", tier="exact", scene=scene, solver="sph", overrides={})
    tables = {"interface": pd.DataFrame(rows), "velocity": velocity}
    span = (ys[-1] - mid) / math.tan(math.radians(ABOVE)) + (mid - ys[0]) / math.tan(math.radians(BELOW))
    return RunResult(run=run, folder=Path("."), record=record, tables=tables), swe, span, ys[-1] - ys[0]


def test_channel_row_of_exact_data():
    result, swe, span, depth = exact_result()
    rows = channel_rows([result])
    assert len(rows) == 1
    row = rows.iloc[0]
    assert row.velocity_deficit == pytest.approx(0.1, abs=1e-12)
    assert row.u2_swe_m_s == pytest.approx(swe.u2, rel=1e-12)
    assert row.slope_below_deg == pytest.approx(BELOW, abs=1e-9)
    assert row.slope_above_deg == pytest.approx(ABOVE, abs=1e-9)
    assert (row.study_slope_below_deg, row.study_slope_above_deg) == (20.0, 32.0)
    assert row.span_m == pytest.approx(span, rel=1e-9) and row.mixing_depth_m == pytest.approx(depth, rel=1e-12)
    # the span is within 10 % of its last value from 18 s on: the first output time then is 20 s
    assert row.equilibrium_time_s == pytest.approx(20.0)
    assert row.interface_speed_m_s == pytest.approx(swe.u2, rel=1e-9)  # the mid-depth point rides the contact
    assert row.interface_minus_contact_m == pytest.approx(0.0, abs=1e-9)


def test_runs_without_an_interface_give_no_row():
    result, *_ = exact_result()
    del result.tables["interface"]
    assert channel_rows([result]).empty
