"""The report's section "The study against here" (issue 22): every number and qualitative observation of Jian et
al. (2015) (comparisons/data/jian2015_numbers.csv, one row each) beside ours, with the runs ours comes from and a
verdict that is never blank.

Ours comes only from stored results, through the measurements the report already makes: Table 1 from
`report.table1`, front and bore speeds from `report.error_rows`, the section-5 quantities from
`interface_report.channel_rows`, the section-4 observations from `interface_report.near_field_rows`. Each
row uses the finest current run of its scene (ok before failed at one spacing, the study's scheme first); a run
that failed there is the result ("fails with ..."). A row whose quantity has no measurement here says what one
would need (NOT_MEASURABLE).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from importlib.resources import files
from pathlib import Path

import numpy as np
import pandas as pd

from comparisons import interface_report as ir
from comparisons.adapters import REGISTRY
from comparisons.adapters.swe import solution
from comparisons.effects import not_applicable_reason
from comparisons.extract import front_from_profile
from comparisons.interfaces import Mushroom, Overhang, mushroom, overhang, share_at, uniform_state_window
from comparisons.report import DEFAULTS, _flat, caption, error_rows, table1
from comparisons.results import RunResult
from comparisons.stability import REPRODUCTIONS

NUMBERS = "jian2015_numbers.csv"
STUDY_PREFIXES = ("sec3_", "sec4_", "sec5_")  # the scenes of the study
# The study's SPH scheme (section 2) in our settings' names; it also steps with a fixed dt (sph.dt > 0).
STUDY_SCHEME = {"alpha": 0.02, "density_diffusion": 0.0, "walls": "lennard-jones"}
STUDYS = "study's scheme"
NOT_RUN_HERE = "not run in this campaign (the paper campaign runs it)"
# measure key -> what a measurement of it would need (none exists here)
NOT_MEASURABLE = {
    "front_vs_stansby_experiment": "needs the fronts measured by Stansby, Chegini & Barnes (1998), which "
                                   "comparisons/data does not hold, to set the frictionless front against",
}
# The surface near the bore (section 5): its standard deviation over NEAR_BORE_DEPTHS behind the run's own bore
# front (in uniform-state depths h2; the bore's face, within one h2, left out) against the same over the middle of
# SWE's uniform state farther behind, where the flow is quiet; seen when the first is OSCILLATING times the second.
NEAR_BORE_DEPTHS = (1.0, 6.0)
OSCILLATING = 2.0
# The waves leaving the impact zone (section 3): at each output time the two most prominent crests of the surface
# (prominence, scipy.signal.find_peaks: a crest's height above the higher of the troughs that separate it from
# higher ground), each of CREST_PROMINENCE (h0 - h1) or more.
CREST_PROMINENCE = 0.1
ONSET_UNTIL_S = 0.3  # the wave-onset figure's last time: the onset comes well before (section 4's runs end at 0.6 s)


def numbers() -> pd.DataFrame:
    """The study's numbers and observations, one row each (comparisons/data/jian2015_numbers.csv)."""
    path = files("comparisons") / "data" / NUMBERS
    return pd.read_csv(str(path), comment="#", dtype={"case": str, "solver": str, "unit": str}, keep_default_na=False,
                       na_values={"study_value": [""], "time_s": [""]})


# --- which run a value comes from -----------------------------------------------------------------------------
class NoValue(Exception):
    """A row without a value of ours; the message is its verdict ("not run yet (...)", "not measurable here
    (...)")."""


class RunFailed(Exception):
    """The run a row's value would come from failed: the failure is the result."""

    def __init__(self, run: RunResult):
        super().__init__(run.record.reason)
        self.run = run


def scheme_changes(r: RunResult) -> list[str]:
    """How an SPH run's scheme differs from the study's (STUDY_SCHEME, fixed dt), from its parameters."""
    params = {**DEFAULTS["sph"], **r.record.parameters}
    out = [f"{k} = {params[k]:g} (study {v:g})" if isinstance(v, float) else f"{k} = {params[k]} (study {v})"
           for k, v in STUDY_SCHEME.items()
           if (not math.isclose(params[k], v, abs_tol=1e-12) if isinstance(v, float) else params[k] != v)]
    return out + ([] if params["dt"] > 0 else ["adaptive dt (study fixed)"])


def scheme(r: RunResult) -> str:
    """"study's scheme", what differs from it (SPH), or the solver's label."""
    if r.run.solver != "sph":
        return REGISTRY[r.run.solver].label
    return ", ".join(scheme_changes(r)) or STUDYS


def where(r: RunResult) -> str:
    return f"{r.run.campaign}/{r.run.label} at {r.resolution:g} m"


@dataclass
class Store:
    """A campaign's results with the report's measurements on them, each made once."""
    results: list[RunResult]
    version: str
    picked: list[RunResult] = field(default_factory=list)  # the runs the row being measured comes from
    failures: list[RunResult] = field(default_factory=list)  # failed runs beside a chosen ok one

    @cached_property
    def errs(self) -> pd.DataFrame:
        return error_rows(self.results, self.version)

    @cached_property
    def channel(self) -> pd.DataFrame:
        return ir.channel_rows(self.results)

    @cached_property
    def near(self) -> pd.DataFrame:
        return ir.near_field_rows(self.results)

    @cached_property
    def table1(self) -> pd.DataFrame:
        return table1(self.results)

    def runs(self, case: str, solver: str) -> list[RunResult]:
        return [r for r in self.results if r.run.scene.name == case and r.run.solver == solver]

    def finest(self, case: str, solvers: list[str]) -> RunResult:
        """The finest current run (ok or failed) of the first solver with one: at one spacing ok before failed,
        the study's scheme first, kept in `picked`. RunFailed when it failed; failed runs as fine beside an ok one
        are kept in `failures`; NoValue ("not run yet") when no run is current, or when the finest failed and a
        run of the same spacing that stands in for it (a fallback tier's, needed now) has no entry yet."""
        missing = []
        for solver in solvers:
            mine = self.runs(case, solver)
            current = [r for r in mine if r.status in ("ok", "failed")]
            if current:
                best = min(current, key=lambda r: (round(r.resolution, 9), r.status != "ok",
                                                   r.run.solver == "sph" and bool(scheme_changes(r))))
                pending = [r for r in mine if r.status == "not-run" and math.isclose(r.resolution, best.resolution)]
                if best.status == "failed" and pending:
                    self.picked.append(best)
                    raise NoValue(f"not run yet ({_failure(best)}; {pending[0].run.campaign}/{pending[0].run.label} "
                                  f"stands in for it and has no entry; `dambreak validate {best.run.campaign}`)")
                if best.status == "failed":
                    raise RunFailed(best)
                self.picked.append(best)
                self.failures += [r for r in current if r.status == "failed" and r.resolution <= best.resolution]
                return best
            missing += mine
        if not missing:
            raise NoValue(f"not run in this campaign (no {' or '.join(solvers)} run of {case}; the paper campaign "
                          "runs it)")
        entries = ", ".join(f"{r.run.campaign}/{r.run.label} {r.status}" for r in missing)
        raise NoValue(f"not run yet (no current entry: {entries}; `dambreak validate {missing[0].run.campaign}`)")


def _one(table: pd.DataFrame, r: RunResult, what: str) -> pd.DataFrame:
    """The rows of a measurement table that belong to run r; NoValue when it has none."""
    if not table.empty:
        table = table[(table.scene == r.run.scene.name) & (table.tier == r.run.tier) & (table.solver == r.run.solver)]
    if table.empty:
        raise NoValue(f"not measurable here ({where(r)} has no {what})")
    return table


# --- the measurements -----------------------------------------------------------------------------------------
@dataclass
class Ours:
    """Our value of a row: the numbers the tolerance is checked on (per case), or whether it was seen."""
    text: str
    values: dict[str, float]
    seen: bool | None = None


def _fmt(v: float, unit: str = "") -> str:
    if math.isinf(v):
        return "not settled by the end"
    return f"{v:.3g}" + (f" {unit}" if unit and unit != "1" else "")


def _listed(values: dict[str, float], unit: str) -> str:
    if len(values) == 1:
        return _fmt(next(iter(values.values())), unit)
    return "; ".join(f"{case}: {_fmt(v, unit)}" for case, v in values.items())


def _per_case(store: Store, row, get, solvers: list[str] | None = None) -> Ours:
    """get(store, run) -> our number, for the finest run of each case."""
    values = {case: get(store, store.finest(case, solvers or row.solvers)) for case in row.cases}
    return Ours(_listed(values, row.unit), values)


def _table1_row(store: Store, r: RunResult):
    t1 = store.table1
    return t1[(t1.case == r.run.scene.name) & (t1.tier == r.run.tier)].iloc[0]


def _table1_hours(key: str):
    """CPU hours of report.table1 at the study's grid for the run's tier; NoValue where Table 1 has none (one
    spacing off the study's grid: no cost law)."""
    def get(store: Store, r: RunResult) -> float:
        row = _table1_row(store, r)
        if not math.isfinite(row[f"{key}_cpu_h_at_study_grid"]):
            raise NoValue(f"not measurable here ({where(r)}: {row[f'{key}_extrapolation']})")
        return float(row[f"{key}_cpu_h_at_study_grid"])
    return get


def _table1_how(store: Store, r: RunResult, key: str) -> str:
    row = _table1_row(store, r)
    how = row[f"{key}_extrapolation"]
    if how == "measured":
        return "measured at the study's grid"
    return (f"from {row[f'{key}_grid_m']:g} m and {row.physical_time_s:g} s by the cost law ({how}), "
            f"{row[f'{key}_cpu_h_low']:.3g}-{row[f'{key}_cpu_h_high']:.3g} h")


def table1_cpu(key: str, solver: str):
    def measure(store: Store, row) -> Ours:
        ours = _per_case(store, row, _table1_hours(key), [solver])
        ours.text += " (" + "; ".join(_table1_how(store, r, key) for r in store.picked) + ")"
        return ours
    return measure


def table1_time(store: Store, row) -> Ours:
    def get(store: Store, r: RunResult) -> float:
        return float(r.run.scene.end_time)
    return _per_case(store, row, get)


def _speed(store: Store, r: RunResult) -> pd.Series:
    e = _one(store.errs, r, "front speed").iloc[0]
    if e.reference != "SWE run" or not np.isfinite(e.speed_m_s) or not np.isfinite(e.reference_speed_m_s):
        raise NoValue(f"not measurable here ({where(r)} has no front speed against an SWE run)")
    return e


def swe_over_vof(store: Store, row) -> Ours:
    """U_SWE / U_VOF - 1: SWE's front speed over the window relative to VOF's (report.error_rows)."""
    def get(store: Store, r: RunResult) -> float:
        e = _speed(store, r)
        return float(e.reference_speed_m_s / e.speed_m_s - 1.0)
    return _per_case(store, row, get, ["openfoam"])


def sph_over_vof(store: Store, row) -> Ours:
    """U_SPH / U_VOF - 1 of the finest run of each solver (report.error_rows)."""
    values = {}
    for case in row.cases:
        sph, vof = store.finest(case, ["sph"]), store.finest(case, ["openfoam"])
        values[case] = float(_speed(store, sph).speed_m_s / _speed(store, vof).speed_m_s - 1.0)
    return Ours(_listed(values, row.unit), values)


def _bore(store: Store, r: RunResult) -> float:
    """U / U_SWE - 1: the bore speed over the scene's window relative to SWE's (report.error_rows)."""
    e = _speed(store, r)
    return float(e.speed_m_s / e.reference_speed_m_s - 1.0)


def bore_speed(store: Store, row) -> Ours:
    return _per_case(store, row, _bore)


def bore_lag_grows(store: Store, row) -> Ours:
    """Seen when the bore is slower than SWE's at every depth and more so at the deeper (cases by h1)."""
    ours = _per_case(store, row, _bore)
    v = list(ours.values.values())
    ours.seen = all(x < 0 for x in v) and all(np.diff(v) < 0)
    ours.text = "bore speed relative to SWE's: " + ours.text
    return ours


def _near(store: Store, r: RunResult, t: float) -> pd.DataFrame:
    rows = _one(store.near, r, "share field")
    if np.isfinite(t):
        rows = rows[np.isclose(rows.t_s, t)]
        if rows.empty:
            raise NoValue(f"not measurable here ({where(r)} has no share field at {t:g} s)")
    return rows


def near_column(column: str):
    """A near-field quantity (interface_report.near_field_rows) at the row's time."""
    def value(store: Store, r: RunResult, t: float) -> float:
        got = float(_near(store, r, t)[column].iloc[0])
        if not math.isfinite(got):
            raise NoValue(f"not measurable here ({where(r)}: its share field at {t:g} s gives no {column})")
        return got

    def measure(store: Store, row) -> Ours:
        return _per_case(store, row, lambda s, r: value(s, r, row.time_s))
    return measure


def surface_layer(store: Store, row) -> Ours:
    """Seen when at some snapshot the tail-water layer on the reservoir water has a length and a thickness."""
    texts, seen = [], True
    for case in row.cases:
        rows = _near(store, store.finest(case, row.solvers), row.time_s)
        got = rows[(rows.surface_layer_length_m > 0) & (rows.surface_layer_thickness_m > 0)]
        seen &= not got.empty
        texts.append(f"{case}: " + (f"seen at t = {', '.join(f'{t:g}' for t in got.t_s)} s, up to "
                                    f"{got.surface_layer_length_m.max() * 100:.3g} cm long and "
                                    f"{got.surface_layer_thickness_m.max() * 1000:.3g} mm thick" if not got.empty
                                    else f"no layer at t = {', '.join(f'{t:g}' for t in rows.t_s)} s"))
    return Ours("; ".join(texts), {}, seen)


def vof_over_sph_cpu(store: Store, row) -> Ours:
    """VOF CPU seconds over SPH's, the finest run of each; not measurable where VOF cannot run the case."""
    values = {}
    for case in row.cases:
        vof = store.runs(case, "openfoam")
        scene = next((r.run.scene for r in store.results if r.run.scene.name == case), None)
        if not vof and scene is not None and (why := not_applicable_reason(scene, "openfoam")):
            raise NoValue(f"not measurable here (VOF cannot run {case}: {why})")
        if not vof:
            raise NoValue(f"not measurable here (no VOF run of {case} in this campaign)")
        na = [r for r in vof if r.status == "not-applicable"]
        if na:
            raise NoValue(f"not measurable here (VOF is not-applicable to {case}: {na[0].record.reason})")
        sph, v = store.finest(case, ["sph"]), store.finest(case, ["openfoam"])
        values[case] = v.record.cpu_s / sph.record.cpu_s
    return Ours(_listed(values, row.unit), values)


def bore_oscillation(r: RunResult) -> tuple[float, float]:
    """(standard deviation of the surface over NEAR_BORE_DEPTHS behind the bore front, the same over the rest of
    the middle half of SWE's uniform state), both over the bore height h2 - h1, at the last output time."""
    s = r.run.scene
    swe = solution(s)
    if "profiles" not in r.tables:
        raise NoValue(f"not measurable here ({where(r)} has no profiles)")
    p = r.tables["profiles"]
    p = p[np.isclose(p.t, s.end_time, rtol=0, atol=1e-9)]
    x, eta = p.x.to_numpy(float), p.eta.to_numpy(float)
    x_bore, h2 = front_from_profile(x, eta, s.h0, s.h1), swe.h2
    near = (x >= x_bore - NEAR_BORE_DEPTHS[1] * h2) & (x <= x_bore - NEAR_BORE_DEPTHS[0] * h2)
    lo, hi = uniform_state_window(swe, s.end_time)
    quiet = (x >= lo) & (x <= min(hi, x_bore - NEAR_BORE_DEPTHS[1] * h2))
    if near.sum() < 3 or quiet.sum() < 3:
        raise NoValue(f"not measurable here ({where(r)}: too few profile points behind the bore)")
    return float(np.std(eta[near])) / (h2 - s.h1), float(np.std(eta[quiet])) / (h2 - s.h1)


def bore_oscillations(store: Store, row) -> Ours:
    """Seen when at every depth the surface near the bore varies OSCILLATING times as much as in the quiet
    uniform state behind it (`bore_oscillation`); SWE's surface is flat in both."""
    texts, seen, values = [], True, {}
    for case in row.cases:
        near, quiet = bore_oscillation(store.finest(case, row.solvers))
        seen &= near > 0 and near >= OSCILLATING * quiet
        values[case] = near
        texts.append(f"{case}: {near:.3g} near the bore, {quiet:.3g} behind it")
    return Ours("surface standard deviation over the bore height, " + "; ".join(texts), values, bool(seen))


def at_output_times(r: RunResult, measure) -> dict[float, object]:
    """Output time -> measure(share grid) where it finds something (not None), on the run's share field."""
    if "share" not in r.tables:
        raise NoValue(f"not measurable here ({where(r)} has no share field)")
    out = {}
    for t in r.run.scene.times:
        g = share_at(r.tables["share"], t)
        if g is not None and (found := measure(g)) is not None:
            out[float(t)] = found
    return out


def crest_pair(x: np.ndarray, eta: np.ndarray, least: float) -> tuple[float, float] | None:
    """x of the two most prominent crests of a surface profile (upstream one first), each at least `least`
    prominent; None with fewer than two."""
    from scipy.signal import find_peaks
    peaks, props = find_peaks(eta, prominence=least)
    if peaks.size < 2:
        return None
    two = np.sort(peaks[np.argsort(props["prominences"])[-2:]])
    return float(x[two[0]]), float(x[two[1]])


def opposite_waves(store: Store, row) -> Ours:
    """Seen when, over every output time with two crests (`crest_pair`), at least three, the upstream crest moves
    upstream and the downstream one downstream between each pair of times; ours: their least-squares speeds."""
    texts, seen, values = [], True, {}
    for case in row.cases:
        r = store.finest(case, row.solvers)
        s = r.run.scene
        if "profiles" not in r.tables:
            raise NoValue(f"not measurable here ({where(r)} has no profiles)")
        p, pairs = r.tables["profiles"], {}
        for t in s.times:
            d = p[np.isclose(p.t, t, rtol=0, atol=1e-9)].sort_values("x")
            if (pair := crest_pair(d.x.to_numpy(float), d.eta.to_numpy(float), CREST_PROMINENCE * (s.h0 - s.h1))):
                pairs[float(t)] = pair
        if len(pairs) < 3:
            raise NoValue(f"not measurable here ({where(r)}: two crests at {len(pairs)} output times, fewer than 3)")
        t, up, down = np.array(list(pairs)), *np.array(list(pairs.values())).T
        speeds = float(np.polyfit(t, up, 1)[0]), float(np.polyfit(t, down, 1)[0])
        seen &= bool(np.all(np.diff(up) < 0) and np.all(np.diff(down) > 0))
        values[case] = speeds[0]
        texts.append(f"{case}: crests at " + ", ".join(f"{a:.4g} and {b:.4g} m at {k:g} s" for k, (a, b) in pairs.items())
                     + f"; speeds {speeds[0]:+.2g} and {speeds[1]:+.2g} m/s")
    return Ours("; ".join(texts), values, seen)


def overhangs(r: RunResult) -> dict[float, Overhang]:
    """Output time -> where the surface overhangs air then (interfaces.overhang), the gate's columns left out."""
    s = r.run.scene
    return at_output_times(r, lambda g: overhang(g, (s.gate_x - g.smoothing, s.gate_x + g.smoothing)
                                                 if s.lift_speed else None))


def _overhang_text(found: dict) -> str:
    return "; ".join(f"{t:g} s at x = {o.x:.3g} m over {o.air_depth:.2g} m of air" for t, o in found.items()) \
        or "none"


def overturned_by(store: Store, row) -> Ours:
    """Seen when the surface overhangs air at some output time up to the row's time (the output times are the
    study's snapshots: they say 'by then', not when)."""
    texts, seen = [], True
    for case in row.cases:
        found = {t: o for t, o in overhangs(store.finest(case, row.solvers)).items() if t <= row.time_s + 1e-9}
        seen &= bool(found)
        texts.append(f"{case}: overhang at " + _overhang_text(found))
    return Ours("; ".join(texts), {}, seen)


def mushrooms(r: RunResult) -> dict[float, Mushroom]:
    """Output time -> the mushroom jet then (interfaces.mushroom)."""
    return at_output_times(r, lambda g: mushroom(g, r.run.scene.h1))


def mushroom_jet(store: Store, row) -> Ours:
    """Seen when at some output time the tail water's jet overhangs its stem on both sides, in every case (the
    field covers the mixing zone and 4L beyond it, comparisons.share: a head outside it is not seen)."""
    texts, seen = [], True
    for case in row.cases:
        found = mushrooms(store.finest(case, row.solvers))
        seen &= bool(found)
        texts.append(f"{case}: " + ("; ".join(f"{t:g} s, stem at x = {m.stem_x:.3g} m, head over {m.head_from_x:.3g}"
                                              f"-{m.head_to_x:.3g} m, {m.rise:.2g} m above the tail water"
                                              for t, m in found.items()) or "no mushroom at the output times"))
    return Ours("; ".join(texts), {}, seen)


def wave_onset(store: Store, row) -> Ours:
    """The first output time with an overhang at each depth (cases by h1); seen when no deeper layer's comes
    sooner and the deepest's comes later than the shallowest's. Not measurable when two depths already overhang at
    the first output time (the onset came before it) or one never does."""
    first, t0 = {}, math.inf
    for case in row.cases:
        r = store.finest(case, row.solvers)
        found = overhangs(r)
        if not found:
            raise NoValue(f"not measurable here ({where(r)}: the surface never overhangs at the output times)")
        first[case], t0 = min(found), min(t0, *r.run.scene.times)
    if sum(abs(t - t0) < 1e-9 for t in first.values()) > 1:
        raise NoValue(f"not measurable here (the surface overhangs at the first output time, {t0:g} s, at several "
                      f"depths: {_listed(first, 's')})")
    t = list(first.values())
    return Ours("first overhang at " + _listed(first, "s"), first, bool(np.all(np.diff(t) >= 0) and t[-1] > t[0]))


def _channel(store: Store, r: RunResult, column: str) -> float:
    v = float(_one(store.channel, r, "share field").iloc[0][column])
    if column == "equilibrium_time_s" and math.isnan(v):
        return math.inf  # still changing at the end of the run (interfaces.equilibrium_time)
    if not np.isfinite(v):
        raise NoValue(f"not measurable here ({where(r)} gives no {column})")
    return v


def channel_column(column: str):
    """A case-C quantity (interface_report.channel_rows) of the finest run of each case."""
    def measure(store: Store, row) -> Ours:
        return _per_case(store, row, lambda s, r: _channel(s, r, column))
    return measure


def span_decreases(store: Store, row) -> Ours:
    """Seen when each deeper layer (cases by h1) has a shorter span (of the mean interface over the settled flow)."""
    ours = channel_column("mean_span_m")(store, row)
    ours.seen = bool(np.all(np.diff(list(ours.values.values())) < 0))
    return ours


def settles_faster(store: Store, row) -> Ours:
    """Seen when no deeper layer (cases by h1) settles later and the deepest settles sooner than the shallowest."""
    ours = channel_column("equilibrium_time_s")(store, row)
    t = list(ours.values.values())
    ours.seen = bool(np.all(np.diff(t) <= 0) and t[-1] < t[0])
    return ours


def normalised_spread(store: Store, row) -> Ours:
    """max - min of the mean interface's normalised slope over the cases."""
    ours = channel_column("mean_normalised_slope_deg")(store, row)
    spread = float(np.ptp(list(ours.values.values())))
    return Ours(f"spread {spread:.3g} deg of " + ours.text, {"spread": spread})


def top_milder(store: Store, row) -> Ours:
    """Seen when the mean interface's top leans further than its whole line by more than the field's smoothing
    length L at every depth (interfaces: the top's lean); not seen where it stands steeper by more than L at
    some depth; not measurable where it is within L somewhere and steeper nowhere (below what the field
    resolves)."""
    lean = channel_column("mean_top_excess_m")(store, row)
    smoothing = _per_case(store, row, lambda s, r: _channel(s, r, "smoothing_m")).values
    steeper = [c for c, v in lean.values.items() if v < -smoothing[c]]
    within = [c for c, v in lean.values.items() if abs(v) <= smoothing[c]]
    text = "the top's lean past the whole line " + lean.text + " (L " + _listed(smoothing, "m") + ")"
    if within and not steeper:
        raise NoValue(f"not measurable here ({text}: within L at {', '.join(within)})")
    return Ours(text, lean.values, not steeper)


def bed_height(store: Store, row) -> Ours:
    return _per_case(store, row, lambda s, r: float(r.run.scene.interface_bed_height))


MEASURES = {
    "table1_physical_time_s": table1_time,
    "table1_sph_cpu_h": table1_cpu("sph", "sph"),
    "table1_vof_cpu_h": table1_cpu("vof", "openfoam"),
    "swe_over_vof_front_speed": swe_over_vof,
    "sph_over_vof_front_speed": sph_over_vof,
    "bore_speed_vs_swe": bore_speed,
    "bore_lag_grows": bore_lag_grows,
    "surface_layer": surface_layer,
    "inclination_deg": near_column("inclination_deg"),
    "tail_share_of_front": near_column("tail_share_of_front"),
    "vof_over_sph_cpu": vof_over_sph_cpu,
    **{c: channel_column(c) for c in ("velocity_deficit", "interface_speed_m_s", "mean_slope_above_deg",
                                      "mean_slope_below_deg", "equilibrium_time_s", "mean_normalised_slope_deg")},
    "span_decreases": span_decreases,
    "settles_faster": settles_faster,
    "normalised_slope_spread_deg": normalised_spread,
    "top_milder": top_milder,
    "interface_bed_height_m": bed_height,
    "bore_oscillations": bore_oscillations,
    "overturned_by": overturned_by,
    "wave_onset": wave_onset,
    "jet_shape": mushroom_jet,
    "wave_directions": opposite_waves,
}


# --- verdicts -------------------------------------------------------------------------------------------------
def _deviation(kind: str, args: list[float], study: float, v: float) -> tuple[bool, str, str]:
    """(within, 'within ...' text, 'by ...' text) of one value against the row's tolerance."""
    if kind == "rel":
        d = (v - study) / abs(study)
        return abs(d) <= args[0], f"within ±{args[0]:.0%}", f"{d:+.1%}"
    if kind == "abs":
        d = v - study
        return abs(d) <= args[0], f"within ±{args[0]:g}", f"{d:+.3g}"
    if kind == "factor":
        f = v / study
        return max(f, 1 / f) <= args[0], f"within a factor {args[0]:g}", f"a factor {f:.3g}"
    if kind == "range":
        lo, hi = args
        edge = lo if v < lo else hi
        return lo <= v <= hi, f"within {lo:g}-{hi:g}", f"{v - edge:+.3g} from {edge:g}"
    if kind == "above":
        return v > args[0], f"above {args[0]:g}", f"{v - args[0]:+.3g} from {args[0]:g}"
    if kind == "below":
        return v < args[0], f"below {args[0]:g}", f"{v - args[0]:+.3g} from {args[0]:g}"
    raise ValueError(f"unknown tolerance {kind!r}")


def verdict(tolerance: str, study: float, ours: Ours, unit: str = "") -> str:
    """"reproduced (within X)" when every value of ours is within the tolerance (or, for 'seen', it was seen),
    else "differs (by Y)" with the farthest value outside."""
    kind, *args = tolerance.split()
    if kind == "seen":
        return "reproduced (seen)" if ours.seen else "differs (not seen)"
    unit = f" {unit}" if unit and unit != "1" and kind in ("abs", "range", "above", "below") else ""
    checked = {case: _deviation(kind, [float(a) for a in args], study, v) for case, v in ours.values.items()}
    outside = {case: c for case, c in checked.items() if not c[0]}
    if not outside:
        return f"reproduced ({next(iter(checked.values()))[1]}{unit})"
    case, (_, _, by) = next(iter(outside.items()))
    if math.isinf(ours.values[case]):
        by = "never settling"
    at = f" at {case}" if len(ours.values) > 1 else ""
    return f"differs (by {by}{unit}{at}; {len(outside)} of {len(checked)} outside)" if len(checked) > 1 \
        else f"differs (by {by}{unit})"


# --- the table ------------------------------------------------------------------------------------------------
def _failure(r: RunResult) -> str:
    how = scheme(r)
    return f"fails with {'the ' + how if how == STUDYS else how}: {r.record.reason} ({where(r)})"


def study_rows(results: list[RunResult], version: str) -> pd.DataFrame:
    """One row per row of the study's numbers: ours, the runs it comes from (where, spacing, scheme), the
    verdict and a note of runs that failed beside the one used."""
    store = Store(results, version)
    here = {r.run.scene.name for r in results}
    out = []
    for row in numbers().itertuples(index=False):
        row = _Row(row)
        ours, text, note = math.nan, "–", ""
        store.picked, store.failures = [], []
        if not set(row.cases) <= here:
            verdict_text = NOT_RUN_HERE
        elif row.measure in NOT_MEASURABLE:
            verdict_text = f"not measurable here ({NOT_MEASURABLE[row.measure]})"
        else:
            try:
                got = MEASURES[row.measure](store, row)
                text = got.text
                ours = next(iter(got.values.values())) if len(got.values) == 1 else math.nan
                verdict_text = verdict(row.tolerance, row.study_value, got, row.unit)
            except NoValue as exc:
                verdict_text = str(exc)
            except RunFailed as exc:
                store.picked, text = [exc.run], _failure(exc.run)
                verdict_text = f"differs (the run fails: {exc.run.record.reason.split(':')[0]})"
            used = {id(r) for r in store.picked}
            note = "; ".join(_failure(r) for r in {id(r): r for r in store.failures}.values() if id(r) not in used)
        runs = list({id(r): r for r in store.picked}.values())
        out.append({
            "id": row.id, "section": row.section, "quantity": row.quantity, "case": row.case,
            "study": row.study_text, "study_value": row.study_value, "unit": row.unit, "ours": text,
            "ours_value": ours, "runs": "; ".join(where(r) for r in runs),
            "spacing_m": ", ".join(dict.fromkeys(f"{r.resolution:g}" for r in runs)),
            "scheme": "; ".join(dict.fromkeys(scheme(r) for r in runs)), "verdict": verdict_text,
            "tolerance": row.tolerance, "tolerance_why": row.tolerance_why, "measure": row.measure, "note": note,
        })
    return pd.DataFrame(out)


class _Row:
    """A row of the study's numbers with its cases and solvers as lists."""

    def __init__(self, row):
        self.__dict__.update(row._asdict())
        self.cases = row.case.split(";")
        self.solvers = row.solver.split()


def paper_section(doc, results: list[RunResult], version: str) -> None:
    """The section "The study against here", where the campaign has a scene of the study."""
    if not any(r.run.scene.name.startswith(STUDY_PREFIXES) for r in results):
        return
    rows = study_rows(results, version)
    doc.heading("The study against here")
    doc.text("Every number and qualitative observation of Jian et al. (2015) (comparisons/data/"
             f"{NUMBERS}, transcribed from the paper) beside ours, from this campaign's stored runs: the finest "
             "current run of each scene, its spacing and its scheme (the study's: alpha = 0.02, no density "
             "diffusion, fixed dt, Lennard-Jones walls; else what differs). Verdict: reproduced within the row's "
             "tolerance (tolerance_why in the CSV says why that tolerance), differs by how much, fails (a run that "
             "failed is a result), not measurable here (and what would be needed), or not run yet. Table 1's "
             "hours are the study's own machine's; ours are measured at the study's grid where the campaign ran "
             "it, else extrapolated as in Table 1 above.")
    scenes = {c for case in rows.case for c in case.split(";")}
    doc.table(rows, "study_against_here", "The study against here. " + caption(_flat(results, scenes), version),
              show=["id", "case", "study", "study_value", "unit", "ours", "runs", "scheme", "verdict", "note"])
    onset = next((_Row(r) for r in numbers().itertuples(index=False) if r.measure == "wave_onset"), None)
    drawn = onset and wave_onset_figure(Store(results, version), onset)
    if drawn:
        fig, used = drawn
        cap = caption(used, version)
        doc.figure(fig, "wave_onset", f"Row {onset.id}: the depth of air under the surface where it overhangs past "
                   "the gate (interfaces.overhang) at each output time, per tail-water depth; a ring marks the "
                   f"first overhang, the wave's onset. {cap}", cap)


def wave_onset_figure(store: Store, row):
    """The depth of air under the overhang past the gate against time for each case of the wave-onset row, the
    first overhang ringed; with the runs drawn, or None where no case has a run with a share field."""
    import matplotlib.pyplot as plt
    drawn = []
    for case in row.cases:
        try:
            r = store.finest(case, row.solvers)
            drawn.append((r, overhangs(r)))
        except (NoValue, RunFailed):
            continue
    if not drawn:
        return None
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for r, found in drawn:
        times = [t for t in r.run.scene.times if t <= ONSET_UNTIL_S]
        depth = [found[t].air_depth * 1000 if t in found else 0.0 for t in times]
        line, = ax.plot(times, depth, marker=".", label=f"h1 = {r.run.scene.h1:g} m ({where(r)})")
        if found:
            first = min(found)
            ax.plot(first, found[first].air_depth * 1000, "o", mfc="none", ms=11, color=line.get_color())
    ax.set_xlabel("t (s)")
    ax.set_ylabel("air under the overhang (mm)")
    ax.set_title("The wave's onset: the first output time whose surface overhangs air past the gate", fontsize=10,
                 loc="left")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig, [r for r, _ in drawn]


# --- where the study's scheme fails (issue 22, item 4) ---------------------------------------------------------
CAUSES = (("density", "density beyond the bound"), ("clump", "particles clump"), ("left the tank", "left the tank"),
          ("non-finite", "a non-finite value"), ("closed gate", "through the closed gate"))
_PLACE = re.compile(r"at \(([-+0-9.e]+), ([-+0-9.e]+)\) m")
_WHEN = re.compile(r"at step (\d+), t = ([-+0-9.e]+) s")


def failure_rows(results: list[RunResult], stability: pd.DataFrame | None) -> pd.DataFrame:
    """One row per current failed SPH entry: its scheme, the time, place (x, y) and cause its guard named, the
    hard scene of the stability suite that reproduces it (`stability.REPRODUCTIONS`) with that scene's last
    result, and the runs of the same case and spacing beside it (the fallbacks that stand in for it)."""
    by_entry = {entry: scene for scene, entry in REPRODUCTIONS.items()}
    out = []
    for r in results:
        if r.run.solver != "sph" or r.status != "failed":
            continue
        reason = r.record.reason
        place, when = _PLACE.search(reason), _WHEN.search(reason)
        scene = by_entry.get(f"{r.run.campaign}/{r.run.label}", "")
        beside = [f"{o.run.tier}: {o.status}" for o in results if o is not r and o.run.solver == "sph"
                  and o.run.scene.name == r.run.scene.name and math.isclose(o.resolution, r.resolution)]
        out.append({
            "case": r.run.scene.name, "tier": r.run.tier, "spacing_m": r.resolution, "scheme": scheme(r),
            "t_s": float(when.group(2)) if when else math.nan, "step": int(when.group(1)) if when else -1,
            "x_m": float(place.group(1)) if place else math.nan, "y_m": float(place.group(2)) if place else math.nan,
            "place_m": f"({place.group(1)}, {place.group(2)})" if place else "not named (an older message)",
            "cause": next((c for key, c in CAUSES if key in reason), reason.split(":")[0]),
            "end_time_s": r.run.scene.end_time, "reproduction": scene or "none",
            "reproduced": _reproduced(scene, stability),
            "beside": "; ".join(beside) or "none", "reason": reason})
    return pd.DataFrame(out)


def _reproduced(scene: str, stability: pd.DataFrame | None) -> str:
    """The stability suite's last result for the reproduction `scene` ("–" when the failure has none): word for word,
    or not, with the reproduction's own failure (`stability.reproduction_row`)."""
    if not scene:
        return "–"
    rows = pd.DataFrame() if stability is None else stability[(stability.scene == scene)
                                                              & (stability.bound == "reproduces a failure")]
    if rows.empty:
        return "not run yet (`dambreak stability`)"
    row = rows.iloc[0]
    if not bool(row.ok):
        return f"not reproduced ({row.worst})"
    return f"reproduced, not word for word ({row.reason})" if row.worst == "failed otherwise" else \
        "reproduced word for word"


def failures_section(doc, results: list[RunResult], stability_csv: Path) -> None:
    """The section "Where the study's scheme fails": the failure rows, where the campaign has a scene of the
    study and a failed SPH run."""
    if not any(r.run.scene.name.startswith(STUDY_PREFIXES) for r in results):
        return
    stability = pd.read_csv(stability_csv) if stability_csv.exists() else None
    rows = failure_rows(results, stability)
    if rows.empty:
        return
    doc.heading("Where the study's scheme fails")
    doc.text("Every SPH run of this campaign that a stability guard stopped (a result: the run is stored as failed, "
             "not rerun): when (t, step), where (x, y in m, as the guard printed them: the particle it named) and "
             "why, and the hard scene of the stability suite that repeats the run up to its failure "
             "(scenes/stability/, `dambreak stability NAME`: its row holds only while the run fails with this "
             "reason word for word). `beside` lists the runs of the same case and spacing with another scheme: the "
             "fallback tiers that stand in for it.")
    doc.table(rows, "failures", "Failed SPH runs of the campaign (comparisons.paper_report.failure_rows); the "
              "reason is the guard's message (sph.guards).", show=["case", "tier", "spacing_m", "scheme", "t_s",
                                                                  "end_time_s", "place_m", "cause",
                                                                  "reproduction", "reproduced", "beside"])


STUDY_SOURCE = "Jian et al. (2015)"  # how a scene's source names the study
# The study's figures by section (../shared/reference/jian2015.md): 1-3 section 3, 4-7 section 4, 8-17 section 5.
STUDY_FIGURE_SECTIONS = {3: range(1, 4), 4: range(4, 8), 5: range(8, 18)}
_FIGURE_LIST = r"\d+(?:\s*[-–]\s*\d+)?(?:(?:,\s*|\s+and\s+)\d+(?:\s*[-–]\s*\d+)?)*"


def named_in_source(source: str) -> str:
    """' (the study's Figure N)' for a scene whose source is a figure of the study, else ''."""
    found = re.search(rf"Figures? {_FIGURE_LIST}", source) if source.startswith(STUDY_SOURCE) else None
    return f" (the study's {found.group(0)})" if found else ""


def figures_named(caption: str) -> tuple[str, list[int]]:
    """The study's figures a caption names ('the study's Figures 12 and 14', ranges 'Figures 5-7'): the words and
    the figure numbers, or ('', [])."""
    found = re.search(rf"the study's (Figures? ({_FIGURE_LIST}))", caption)
    if not found:
        return "", []
    numbers = []
    for first, last in re.findall(r"(\d+)(?:\s*[-–]\s*(\d+))?", found.group(2)):
        numbers += range(int(first), int(last or first) + 1)
    return found.group(1), numbers


def figure_index_rows(blocks: list[tuple]) -> tuple[pd.DataFrame, list[int]]:
    """One row per set of the study's figures that the report's figures name (in their captions): the study's
    figures, their section, ours and what ours show; and the study's figures that no figure of ours names."""
    groups: dict[str, dict] = {}
    for kind, *rest in blocks:
        if kind != "figure":
            continue
        name, text = rest
        words, numbers = figures_named(text)
        if not numbers:
            continue
        shows = re.sub(r"^[\w.]+, [\w.]+: ", "", text.split(" (the study's")[0])
        group = groups.setdefault(words, {"first": numbers[0], "study": words, "numbers": numbers, "shows": [],
                                          "ours": []})
        group["ours"].append(f"{name}.png")
        if shows not in group["shows"]:
            group["shows"].append(shows)
    rows = pd.DataFrame([{"study": g["study"],
                          "section": next(s for s, r in STUDY_FIGURE_SECTIONS.items() if g["first"] in r),
                          "shows_here": "; ".join(g["shows"]), "figures_here": len(g["ours"]),
                          "ours": ", ".join(g["ours"])}
                         for g in sorted(groups.values(), key=lambda g: (g["first"], len(g["numbers"])))])
    named = {n for g in groups.values() for n in g["numbers"]}
    unnamed = [n for r in STUDY_FIGURE_SECTIONS.values() for n in r if n not in named]
    return rows, unnamed


def figure_index(doc, results: list[RunResult]) -> None:
    """The section "The study's figures, figure by figure", where the campaign has a scene of the study: from the
    captions of the figures the report drew (call it after them; `Document.move_back` places it early)."""
    if not any(r.run.scene.name.startswith(STUDY_PREFIXES) for r in results):
        return
    rows, unnamed = figure_index_rows(doc.blocks)
    doc.heading("The study's figures, figure by figure")
    doc.text("For checking this reproduction against the study's own figures: each figure of Jian et al. (2015) "
             "that a figure of this report stands for (its caption names it), with what ours show. The free-surface "
             "and near-field snapshots name the figure their scene reproduces (the scene's source). "
             + (f"Figures of the study that no figure here names: {', '.join(map(str, unnamed))}."
                if unnamed else "Every figure of the study is named by one here."))
    if not rows.empty:
        doc.table(rows, "study_figures", "The study's figures and this report's (comparisons.paper_report."
                  "figure_index_rows, from the figure captions).")
