"""The report's convergence-study sections (issue 23): what each solver's answer converges to, how fast, and
what accuracy costs, from every current run of a campaign that has a solver at three or more spacings of a scene.

- Convergence table: per scene, solver and quantity (front speed, front-position error, profile L1, and the
  section-5 interface quantities of `comparisons.interface_report.channel_rows`), the observed order and
  Richardson extrapolate of the three finest levels (Celik et al. 2008), Roache's grid convergence index, the
  convergence ratio with a verdict, and the least-squares order of the error over all levels.
- Decision table: the CPU seconds each solver needs for 10, 5 and 2 % error, read off its measured curve.
- Model error beside discretisation error, where a scene's front reference is an experiment.
- Cost laws: CPU seconds against spacing, fitted per scene, solver and activity tracking; the study's grid
  predicted from them.
- The section-5 arbiter: where our SPH disputes the study (DISPUTED), SPH and VOF at their finest spacings, each
  with its convergence verdict, and what the two together say the equations give.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy import stats

from comparisons import interface_report as ir
from comparisons.adapters import REGISTRY
from comparisons.metrics import observed_order
from comparisons.report import STUDY_GRID, STUDY_TABLE1, _calibrated, _flat, caption, error_rows
from comparisons.results import RunResult

# quantity -> (error_rows column of its value, column of its error against an external reference)
QUANTITIES = {
    "front_speed_m_s": ("speed_m_s", "front_speed_rel_error"),
    "front_position_error": ("front_position_error", "front_position_error"),
    "profile_l1": ("profile_l1", "profile_l1"),
}
ERRORS = {"front_speed_rel_error": "front speed", "front_position_error": "front position",
          "profile_l1": "profile L1 against SWE"}
TOLERANCES = (0.10, 0.05, 0.02)
SAFETY = 1.25  # Roache's factor of safety of the GCI for three or more grids
MIN_LEVELS = 3
ONE_SIGMA = stats.norm.cdf(1.0)  # the quantile that bounds a ~68 % two-sided interval


# The study's section-5 findings that our SPH does not reproduce (issue 23, item 6): scene, quantity of
# interface_report.channel_rows, the study's value (the slopes at h1 = 3 m of the traced line at the last output
# and of the mean interface over the settled flow).
DISPUTED = (*(("sec5_channel_h1_3", line + q, ir.STUDY_C[3.0][q]) for line in ("", "mean_")
              for q in ("slope_above_deg", "slope_below_deg")),
            ("sec5_channel_h1_7", "velocity_deficit", ir.STUDY_C[7.0]["deficit"]))


def _simulating(solver: str) -> bool:
    return not REGISTRY[solver].reference


# --- convergence of one quantity ------------------------------------------------------------------------------
OSCILLATING = "not asymptotic (oscillating)"


def richardson(h, f) -> dict:
    """Of the three finest levels (h1 < h2 < h3): observed order p and extrapolate f_ext
    (`metrics.observed_order`, Celik et al. 2008); Roache's grid convergence index of the finest level
    GCI = 1.25 |f1 - f2| / (r21^p - 1), r21 = h2/h1, in f's units (Roache 1994, J. Fluids Eng. 116, 405; the
    absolute form of Celik et al. 2008's GCI_fine); the convergence ratio R = e21/e32 = (f2 - f1)/(f3 - f2);
    and the verdict: asymptotic when 0 < R < 1 (monotone convergence) and p is finite, else not asymptotic
    (oscillating: R < 0; diverging: R >= 1; or no order); finest_change = |f1 - f2| / |f1|, what the last
    refinement moved the value by (an oscillation of 0.1 % is settled, one of 10 % is not); for an oscillating
    sequence its uncertainty u_osc = (max - min) / 2 of the three values (Stern et al. 2001, J. Fluids Eng. 123,
    793: oscillatory convergence), NaN otherwise."""
    (h1, f1), (h2, f2), (h3, f3) = sorted(zip(h, f))[:3]
    p, f_ext = observed_order([h1, h2, h3], [f1, f2, f3])
    e21, e32 = f2 - f1, f3 - f2
    ratio = e21 / e32 if e32 else math.nan
    gci = SAFETY * abs(e21) / ((h2 / h1) ** p - 1) if np.isfinite(p) else math.nan
    change = abs(e21) / abs(f1) if f1 else math.nan
    if not np.isfinite(p):  # also where two of the values are equal
        verdict = "not asymptotic (no observed order)"
    elif ratio < 0:
        verdict = OSCILLATING
    elif ratio >= 1:
        verdict = "not asymptotic (diverging)"
    else:
        verdict = "asymptotic"
    u_osc = 0.5 * (max(f1, f2, f3) - min(f1, f2, f3)) if verdict == OSCILLATING else math.nan
    return {"p": p, "f_ext": f_ext, "gci": gci, "R": ratio, "verdict": verdict, "finest_change": change,
            "u_osc": u_osc}


@dataclass(frozen=True)
class LogFit:
    """ln y = a + b ln x by least squares over n points: b's standard error, the residual standard deviation s
    (ln units, n - 2 degrees of freedom), and the mean and spread of ln x (for predictions)."""
    a: float
    b: float
    se_b: float
    s: float
    n: int
    x_mean: float
    sxx: float


def loglog_fit(x, y) -> LogFit | None:
    """Ordinary least squares of ln y on ln x over the points with x, y > 0 and finite:
    b = S_xy / S_xx, se(b) = s / sqrt(S_xx), s^2 = sum(residual^2) / (n - 2) (e.g. Montgomery & Runger,
    Applied Statistics and Probability for Engineers, ch. 11). None with fewer than three points at two or more
    distinct x."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    lx, ly = np.log(x[ok]), np.log(y[ok])
    if lx.size < MIN_LEVELS or np.ptp(lx) == 0:
        return None
    xm, sxx = lx.mean(), float(np.sum((lx - lx.mean()) ** 2))
    b = float(np.sum((lx - xm) * (ly - ly.mean())) / sxx)
    a = float(ly.mean() - b * xm)
    s = float(np.sqrt(np.sum((ly - a - b * lx) ** 2) / (lx.size - 2)))
    return LogFit(a, b, s / math.sqrt(sxx), s, int(lx.size), float(xm), sxx)


def cost_at(fit: LogFit, spacing: float) -> tuple[float, float, float]:
    """(prediction, low, high) of y at x = spacing: exp(a + b ln x) with the ~68 % prediction interval
    ln y +- t(0.84, n - 2) s sqrt(1 + 1/n + (ln x - mean ln x)^2 / S_xx) from the residual scatter (the OLS
    prediction interval, Montgomery & Runger ch. 11)."""
    lx = math.log(spacing)
    mid = fit.a + fit.b * lx
    half = stats.t.ppf(ONE_SIGMA, fit.n - 2) * fit.s * math.sqrt(1 + 1 / fit.n + (lx - fit.x_mean) ** 2 / fit.sxx)
    return math.exp(mid), math.exp(mid - half), math.exp(mid + half)


def _numbers(values, digits: int = 4) -> str:
    return ", ".join(f"{v:.{digits}g}" for v in values)


def convergence_table(levels: pd.DataFrame) -> pd.DataFrame:
    """Per (scene, solver, quantity) with values at MIN_LEVELS or more spacings: the levels (finest first) with
    their CPU seconds, `richardson` of the three finest, and the least-squares order of the error against the
    spacing over all levels with its standard error (`loglog_fit`; NaN for a quantity without an external
    reference). `levels` has columns scene, solver, quantity, spacing_m, value, error, cpu_s."""
    rows = []
    for (scene, solver, quantity), g in levels.groupby(["scene", "solver", "quantity"], sort=False):
        g = g[np.isfinite(g.value)].drop_duplicates("spacing_m").sort_values("spacing_m")
        if len(g) < MIN_LEVELS:
            continue
        slope = loglog_fit(g.spacing_m, g.error)
        rows.append({"scene": scene, "solver": solver, "quantity": quantity, "levels": len(g),
                     "spacings_m": _numbers(g.spacing_m), "values": _numbers(g.value), "cpu_s": _numbers(g.cpu_s, 3),
                     **richardson(g.spacing_m, g.value), "finest_m": g.spacing_m.iloc[0],
                     "finest_value": g.value.iloc[0], "error_order": slope.b if slope else math.nan,
                     "error_order_se": slope.se_b if slope else math.nan})
    return pd.DataFrame(rows)


def levels_of(results: list[RunResult], version: str) -> pd.DataFrame:
    """Every current run read ok of a simulating solver, one row per quantity: the front quantities of
    `report.error_rows` (stale entries excluded there) and the interface quantities of
    `interface_report.channel_rows` (the convergence quantities of `interface_report.CONVERGENCE`)."""
    errs = error_rows(results, version)
    if errs.empty:
        return pd.DataFrame(columns=["scene", "solver", "tier", "quantity", "spacing_m", "value", "error", "cpu_s"])
    errs = errs[errs.solver.map(_simulating)]
    parts = [pd.DataFrame({"scene": errs.scene, "solver": errs.solver, "tier": errs.tier, "quantity": q,
                           "spacing_m": errs.resolution_m, "value": errs[value], "error": errs[error],
                           "cpu_s": errs.cpu_s}) for q, (value, error) in QUANTITIES.items()]
    channel = ir.channel_rows(results)
    if not channel.empty:
        cpu = {(r.run.scene.name, r.run.tier, r.run.solver): r.record.cpu_s for r in results if r.record}
        run_cpu = [cpu[k] for k in zip(channel.scene, channel.tier, channel.solver)]
        parts += [pd.DataFrame({"scene": channel.scene, "solver": channel.solver, "tier": channel.tier,
                                "quantity": q, "spacing_m": channel.spacing_m, "value": channel[q],
                                "error": math.nan, "cpu_s": run_cpu}) for q in ir.CONVERGENCE if q in channel]
    return pd.concat(parts, ignore_index=True)


def studied_scenes(levels: pd.DataFrame) -> list[str]:
    """The scenes with a simulating solver at MIN_LEVELS or more spacings, in campaign order."""
    counts = levels.groupby(["scene", "solver"], sort=False).spacing_m.nunique()
    return list(dict.fromkeys(scene for (scene, _), n in counts.items() if n >= MIN_LEVELS))


# --- what a tolerance costs -----------------------------------------------------------------------------------
def cpu_to_reach(cpu, error, tolerance: float) -> tuple[float, str]:
    """(CPU seconds, how) at which a solver's measured (cpu, error) curve, sorted by cost, first reaches the
    tolerance: "interpolated" linearly in ln cpu against ln error between the two bracketing runs; "at most" the
    cheapest run's CPU when that run already reaches it; (NaN, "not reached") when no run does (never
    extrapolated)."""
    c, e = np.asarray(cpu, float), np.asarray(error, float)
    ok = np.isfinite(c) & np.isfinite(e) & (c > 0) & (e > 0)
    order = np.argsort(c[ok], kind="stable")
    c, e = c[ok][order], e[ok][order]
    reached = np.nonzero(e <= tolerance)[0]
    if reached.size == 0:
        return math.nan, "not reached"
    i = int(reached[0])
    if i == 0:
        return float(c[0]), "at most"
    w = (math.log(tolerance) - math.log(e[i - 1])) / (math.log(e[i]) - math.log(e[i - 1]))
    return float(math.exp(math.log(c[i - 1]) + w * (math.log(c[i]) - math.log(c[i - 1])))), "interpolated"


def _reach_text(value: float, how: str) -> str:
    return {"interpolated": f"{value:.3g}", "at most": f"<= {value:.3g}"}.get(how, how)


def cheapest(reach: dict[str, tuple[float, str]]) -> str:
    """The solver that reaches a tolerance for the least CPU, by label. Undecided when another solver's cheapest
    run already reaches it: that solver's cost is only bounded from above."""
    got = {s: v for s, v in reach.items() if v[1] != "not reached"}
    if not got:
        return "none"
    best = min(got, key=lambda s: got[s][0])
    rivals = [REGISTRY[s].label for s, (_, how) in got.items() if s != best and how == "at most"]
    label = REGISTRY[best].label
    return f"{label} or {', '.join(rivals)} (below their measured range)" if rivals else label


def decision_table(errs: pd.DataFrame, scenes: list[str]) -> pd.DataFrame:
    """Per scene, error quantity and tolerance: each simulating solver's CPU seconds to reach it
    (`cpu_to_reach` on its runs) and the cheapest solver."""
    rows = []
    errs = errs[errs.solver.map(_simulating)]
    solvers = list(dict.fromkeys(errs.solver))
    for scene in scenes:
        mine = errs[errs.scene == scene]
        for quantity, what in ERRORS.items():
            if not np.isfinite(mine[quantity]).any():
                continue
            for tol in TOLERANCES:
                reach = {s: cpu_to_reach(g.cpu_s, g[quantity], tol) for s, g in mine.groupby("solver")}
                rows.append({"scene": scene, "error": what, "tolerance": f"{tol:.0%}",
                             **{f"{REGISTRY[s].label} CPU s": _reach_text(*reach[s]) if s in reach else "no run"
                                for s in solvers},
                             "cheapest": cheapest(reach)})
    return pd.DataFrame(rows)


# --- model error against discretisation error -----------------------------------------------------------------
def model_error_table(conv: pd.DataFrame, errs: pd.DataFrame, experiment_scenes: set[str]) -> pd.DataFrame:
    """For scenes whose front reference is an experiment: the converged front speed's and front-position error's
    offset from the experiment (model error) beside the finest run's discretisation error |f_finest - f_ext| and
    the GCI, relative (the speed over the experiment's speed U_exp; the position error is relative already).
    Where the levels oscillate, the finest run's error is the model error and the oscillation's u_osc bounds the
    discretisation error (`richardson`). Where they are otherwise not asymptotic there is no trustworthy f_ext:
    the finest run's error is given, with the model and discretisation errors together."""
    rows = []
    for c in conv[conv.scene.isin(experiment_scenes) & conv.quantity.isin(["front_speed_m_s",
                                                                           "front_position_error"])].itertuples():
        mine = errs[(errs.scene == c.scene) & (errs.solver == c.solver)]
        finest = mine[mine.resolution_m == c.finest_m].iloc[0]
        speed = c.quantity == "front_speed_m_s"
        scale = abs(finest.reference_speed_m_s) if speed else 1.0
        finest_error = finest.front_speed_rel_error if speed else finest.front_position_error
        if c.verdict == "asymptotic":
            model = abs(c.f_ext - finest.reference_speed_m_s) / scale if speed else c.f_ext
            discretisation, gci = abs(c.finest_value - c.f_ext) / scale, c.gci / scale
            larger = "model" if abs(model) > max(discretisation, gci) else "discretisation"
        elif c.verdict == OSCILLATING:
            model, discretisation, gci = finest_error, c.u_osc / scale, math.nan
            larger = ("model" if abs(model) > discretisation else "discretisation") + " (oscillating: u_osc)"
        else:
            model = discretisation = gci = math.nan
            larger = f"unknown: {c.verdict}; the finest run's error holds both"
        rows.append({"scene": c.scene, "solver": c.solver, "quantity": "front speed" if speed else "front position",
                     "finest_m": c.finest_m, "finest_error": finest_error, "extrapolated": c.f_ext,
                     "experiment_speed_m_s": finest.reference_speed_m_s if speed else math.nan, "model_error": model,
                     "discretisation_error": discretisation, "gci_rel": gci, "larger": larger})
    return pd.DataFrame(rows)


# --- cost laws ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CostLaw:
    """CPU seconds ~ spacing^b of one scene, solver and SPH activity tracking, fitted to its runs, in CPU seconds
    and in calibrated units (CPU seconds over the machine's calibration time, comparisons.machine)."""
    scene: str
    solver: str
    activity: str
    points: pd.DataFrame  # spacing_m, cpu_s, calibrated
    cpu: LogFit
    calibrated: LogFit | None


def cost_key(r: RunResult) -> tuple[str, str, str]:
    """(scene, solver, activity tracking: "on"/"off" for SPH, "" otherwise): the runs one cost law fits."""
    activity = ("on" if r.record.parameters.get("activity") else "off") if r.run.solver == "sph" else ""
    return r.run.scene.name, r.run.solver, activity


def cost_laws(results: list[RunResult]) -> dict[tuple[str, str, str], CostLaw]:
    """ln(CPU s) = a + b ln(spacing) fitted per `cost_key` over the current runs read ok with MIN_LEVELS or more
    spacings. Per scene, not per family of scenes scaled to one: a family fit would have to assume how the cost
    grows with the domain and the simulated time (the law being measured), and activity tracking makes the
    integrated area change with time and scene."""
    points: dict = {}
    for r in results:
        if r.status == "ok" and _simulating(r.run.solver) and r.record.cpu_s > 0:
            points.setdefault(cost_key(r), []).append({"spacing_m": r.resolution, "cpu_s": r.record.cpu_s,
                                                       "calibrated": _calibrated(r.record)})
    laws = {}
    for key, rows in points.items():
        df = pd.DataFrame(rows).sort_values("spacing_m", ignore_index=True)
        fit = loglog_fit(df.spacing_m, df.cpu_s)
        if fit is not None and df.spacing_m.nunique() >= MIN_LEVELS:
            laws[key] = CostLaw(*key, df, fit, loglog_fit(df.spacing_m, df.calibrated))
    return laws


def study_grid_hours(law: CostLaw, scene) -> tuple[float, float, float]:
    """CPU hours (prediction, low, high; `cost_at`) of the law at the study's grid (report.STUDY_GRID) for the
    study's physical time of the case (report.STUDY_TABLE1), cost taken proportional to the simulated time."""
    factor = STUDY_TABLE1[scene.name][0] / scene.end_time / 3600
    return tuple(v * factor for v in cost_at(law.cpu, STUDY_GRID))


def _pm(fit: LogFit | None) -> str:
    return f"{fit.b:.2f} ± {fit.se_b:.2f}" if fit else "–"


def cost_table(laws: dict[tuple[str, str, str], CostLaw]) -> pd.DataFrame:
    """One row per cost law: runs, spacings, b with its standard error in CPU seconds and calibrated units, and
    the residual scatter as a factor exp(s)."""
    return pd.DataFrame([{
        "scene": law.scene, "solver": law.solver, "activity": law.activity, "runs": law.cpu.n,
        "spacings_m": _numbers(law.points.spacing_m), "b_cpu": law.cpu.b, "b_cpu_se": law.cpu.se_b,
        "b_calibrated": law.calibrated.b if law.calibrated else math.nan,
        "b_calibrated_se": law.calibrated.se_b if law.calibrated else math.nan,
        "b (CPU s)": _pm(law.cpu), "b (calibrated)": _pm(law.calibrated), "scatter_factor": math.exp(law.cpu.s),
    } for law in laws.values()])


def study_grid_table(laws: dict[tuple[str, str, str], CostLaw], scenes: dict) -> pd.DataFrame:
    """Each section-3 case's CPU hours at the study's grid per solver from its cost law (`study_grid_hours`),
    beside the study's Table 1 hours."""
    rows = []
    for (name, solver, activity), law in laws.items():
        if name not in STUDY_TABLE1:
            continue
        hours, lo, hi = study_grid_hours(law, scenes[name])
        _, sph_h, vof_h = STUDY_TABLE1[name]
        study = sph_h if solver == "sph" else vof_h if solver == "openfoam" else math.nan
        rows.append({"case": name, "solver": solver, "activity": activity, "runs": law.cpu.n,
                     "spacings_m": _numbers(law.points.spacing_m), "b (CPU s)": _pm(law.cpu),
                     "cpu_h_at_study_grid": hours, "cpu_h_low": lo, "cpu_h_high": hi, "study_cpu_h": study,
                     "ratio_to_study": hours / study})
    return pd.DataFrame(rows)


def cost_figure(laws: dict[tuple[str, str, str], CostLaw]):
    """CPU seconds against spacing, log-log, one panel per solver: the measured runs of each law and its fitted
    line over the measured spacings, continued (dotted) to the study's grid for a section-3 case."""
    solvers = list(dict.fromkeys(law.solver for law in laws.values()))
    fig, axes = plt.subplots(1, len(solvers), figsize=(5.5 * len(solvers), 4.4), squeeze=False)
    colours = plt.get_cmap("tab10")
    names = list(dict.fromkeys(law.scene for law in laws.values()))
    for ax, solver in zip(axes[0], solvers):
        for law in (law for law in laws.values() if law.solver == solver):
            colour = colours(names.index(law.scene) % 10)
            d = law.points.spacing_m
            label = law.scene + (f", activity {law.activity}" if law.activity else "") + f": b = {_pm(law.cpu)}"
            ax.plot(d, law.points.cpu_s, "s" if law.activity == "on" else "o", color=colour, label=label)
            x = np.geomspace(d.min(), d.max(), 20)
            ax.plot(x, np.exp(law.cpu.a + law.cpu.b * np.log(x)), "-", color=colour, lw=1)
            if law.scene in STUDY_TABLE1 and d.min() > STUDY_GRID:
                x = np.geomspace(STUDY_GRID, d.min(), 10)
                ax.plot(x, np.exp(law.cpu.a + law.cpu.b * np.log(x)), ":", color=colour, lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.invert_xaxis()
        ax.set_xlabel("spacing (m), finer to the right")
        ax.set_ylabel("CPU time (s)")
        ax.set_title(f"{REGISTRY[solver].label}: cost law per scene", fontsize=9, loc="left")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6)
    fig.tight_layout()
    return fig


# --- the sections ---------------------------------------------------------------------------------------------
def _agree(quantity: str, a: float, b: float) -> bool:
    """Within the interface convergence table's bound for the quantity about b (interface_report)."""
    return abs(a - b) <= ir.converged_bound(quantity, b)


def _answer(quantity: str, study: float, finest: dict[str, tuple[float, str]]) -> str:
    """What the simulating solvers' finest values (each with its convergence verdict) say about the study's."""
    missing = [REGISTRY[s].label for s in ir.SIMULATED if s not in finest]
    open_ = {}
    for s, (_, verdict) in finest.items():
        if verdict != "converged":
            open_.setdefault(verdict, []).append(REGISTRY[s].label)
    if missing or open_:
        return "not decided: " + "; ".join(
            ([f"no {', '.join(missing)} run"] if missing else [])
            + [f"{', '.join(names)} {'at one spacing' if v == 'one spacing' else v}" for v, names in open_.items()])
    values = {REGISTRY[s].label: finest[s][0] for s in ir.SIMULATED}
    names = " and ".join(values)
    if not all(_agree(quantity, a, b) for a in values.values() for b in values.values()):
        lo, hi = min(values.values()), max(values.values())
        between = lo - ir.converged_bound(quantity, lo) <= study <= hi + ir.converged_bound(quantity, hi)
        return (f"the converged models disagree ({', '.join(f'{k} {v:.3g}' for k, v in values.items())}): the "
                "equations they solve differ here, not their resolution; the study's "
                f"{study:g} {'lies between them' if between else 'is given by neither'}")
    mean = float(np.mean(list(values.values())))
    study_text = "reproduced" if _agree(quantity, study, mean) else f"off by {study - mean:+.3g}"
    return f"the equations give {mean:.3g} ({names} converged and agree); the study's {study:g}: {study_text}"


def arbiter_table(channel: pd.DataFrame) -> pd.DataFrame:
    """Per disputed finding (DISPUTED): SPH's and VOF's values at their finest spacings with their convergence
    verdicts (interface_report.convergence_rows), and what the two together say (`_answer`)."""
    if channel.empty:
        return pd.DataFrame()
    conv = ir.convergence_rows(channel, pd.DataFrame())
    rows = []
    for scene, quantity, study in DISPUTED:
        here = channel[channel.scene == scene]
        if here.empty or quantity not in here:
            continue
        row, finest = {"scene": scene, "quantity": quantity, "study": study}, {}
        for solver in ir.SIMULATED:
            mine = here[here.solver == solver].sort_values("spacing_m")
            if mine.empty:
                row[REGISTRY[solver].label] = "not run"
                continue
            value, spacing = float(mine[quantity].iloc[0]), float(mine.spacing_m.iloc[0])
            c = conv[(conv.scene == scene) & (conv.solver == solver) & (conv.quantity == quantity)] \
                if not conv.empty else conv
            verdict = c.verdict.iloc[0] if not c.empty else "one spacing"
            row[REGISTRY[solver].label] = f"{value:.3g} at {spacing:g} m ({verdict})"
            finest[solver] = (value, verdict)
        row["answer"] = _answer(quantity, study, finest)
        if "surface_lag_m_s" in here:
            lags = {REGISTRY[solver].label: float(g.sort_values("spacing_m").surface_lag_m_s.iloc[0])
                    for solver, g in here.groupby("solver")}
            row["surface_lag_at_finest"] = ", ".join(f"{k} {v:+.2g} m/s" for k, v in lags.items() if np.isfinite(v))
        rows.append(row)
    return pd.DataFrame(rows)


def arbiter_section(doc, channel: pd.DataFrame, results: list[RunResult], version: str) -> None:
    """The section-5 arbiter (`arbiter_table`), where the campaign has a disputed scene."""
    arbiter = arbiter_table(channel)
    if arbiter.empty:
        return
    doc.heading("Where our SPH and the study disagree: SPH against VOF")
    doc.text("The study's section-5 findings our SPH does not reproduce, with each solver's value at its finest "
             "spacing and whether it converged there (the interface convergence table). Where both converged and "
             "agree, their common value is what the equations give, and the study's number is set against it; "
             "where they converge apart, the two models (weakly compressible SPH, VOF with air) differ, not "
             "their resolution. Beside each, the surface lag of each solver's finest run (the top water's speed "
             "less its column's, case-C table): where VOF's surface water lags, the air that VOF's interface "
             "cells drag along holds the upper interface back, and tail water drifts upstream along the surface.")
    doc.table(arbiter, "arbiter", "The section-5 arbiter. " + caption(_flat(results, arbiter.scene), version))


def convergence_sections(doc, results: list[RunResult], version: str) -> None:
    """The convergence study's sections, after "Accuracy against cost"; nothing when no scene of the campaign has
    a simulating solver at MIN_LEVELS or more spacings."""
    levels = levels_of(results, version)
    scenes = studied_scenes(levels)
    if not scenes:
        return
    subset = _flat(results, scenes)
    cap = caption(subset, version)
    conv = convergence_table(levels[levels.scene.isin(scenes)])
    doc.heading("Convergence")
    doc.text("Per scene, solver and quantity measured at three or more spacings (finest first). From the three "
             "finest: the observed order p and the Richardson extrapolate f_ext (Celik et al. 2008, for a "
             "non-constant refinement ratio), the grid convergence index GCI = 1.25 |f1 − f2| / (r21^p − 1) of "
             "the finest value, in the quantity's units (Roache 1994), and the convergence ratio "
             "R = (f2 − f1)/(f3 − f2). Asymptotic: 0 < R < 1 and a finite p, the condition for f_ext and the GCI "
             "to mean anything (it does not prove the levels are in the asymptotic range); R < 0 is oscillating, "
             "R ≥ 1 diverging; finest_change = |f1 − f2|/|f1|, what the last refinement moved the value by "
             "(an oscillation of a few tenths of a per cent is settled whatever its sign); u_osc = half the range "
             "of the three finest values of an oscillating sequence, its uncertainty (Stern et al. 2001, "
             "J. Fluids Eng. 123, 793). error_order: the "
             "least-squares slope of ln(error) against ln(spacing) over all "
             "levels with its standard error, for the quantities with an external reference (the front speed's "
             "relative error against the scene's reference, the front-position error, the profile L1 against "
             "SWE); against an experiment or SWE the error tends to the model's own error, not to zero, so a slope "
             "near 0 at fine spacings says that the model error dominates. The interface quantities are those of "
             "the long-channel (section-5) table below.")
    doc.table(conv, "convergence", "Convergence of every quantity measured at three or more spacings. " + cap,
              show=["scene", "solver", "quantity", "spacings_m", "values", "cpu_s", "p", "f_ext", "gci", "R",
                    "verdict", "finest_change", "u_osc", "error_order", "error_order_se"])

    errs = error_rows(subset, version)
    decision = decision_table(errs, scenes)
    doc.heading("What a tolerance costs")
    doc.text("The CPU seconds each solver needs for a front-speed error, front-position error or profile L1 of "
             + ", ".join(f"{t:.0%}" for t in TOLERANCES) + ", read off its measured runs sorted by cost: "
             "interpolated linearly in ln(CPU) against ln(error) between the two runs that bracket the tolerance; "
             "'<= c' where its cheapest run (c CPU seconds) already reaches it; 'not reached' where none does "
             "(never extrapolated). Where a solver's cheapest run is already below the tolerance, the cheapest "
             "solver is undecided below that cost. The accuracy figures above draw the same curves. CPU seconds "
             "are of the machines in the runs table.")
    if not decision.empty:
        doc.table(decision, "tolerance_cost", "CPU seconds to reach each tolerance. " + cap)

    experiment = {s for s in scenes if next(r for r in subset if r.run.scene.name == s).run.scene.front_experiment}
    model = model_error_table(conv, errs, experiment)
    if not model.empty:
        doc.heading("Model error beside discretisation error")
        doc.text("For the scenes whose front is compared with an experiment: the extrapolated (converged) front "
                 "speed's offset from the experiment's speed over it, and the extrapolated front-position error — "
                 "what a finer run cannot remove — beside the finest run's distance from the extrapolate "
                 "|f_finest − f_ext| and its GCI, what a finer run can remove (all relative). larger: which "
                 "dominates. Where the three finest levels oscillate, the finest run's error is the model error "
                 "and half their range bounds the discretisation error (u_osc, Stern et al. 2001's estimate for "
                 "oscillatory convergence; the convergence table's u_osc column); where they are otherwise not "
                 "asymptotic there is no extrapolate to trust, and the finest run's error (finest_error) holds "
                 "both.")
        doc.table(model, "model_error", "Model and discretisation errors of the front. " + cap)

    laws = cost_laws(results)
    if not laws:
        return
    doc.heading("Cost laws measured")
    doc.text("CPU seconds against spacing, ln(CPU) = a + b ln(spacing) by least squares over the runs of each "
             "scene, solver and (SPH) activity tracking with three or more spacings, with b's standard error; "
             "also in calibrated units (CPU seconds over the machine's reference-kernel time), which is what to "
             "trust when the runs were made on machines of different speed. Per scene rather than per family of "
             "scenes scaled to one: scaling by domain and simulated time would assume the law being measured, "
             "and activity tracking makes the integrated area change with time. A fixed step gives b near −3 "
             "(particles or cells ~ d^−2, steps ~ d^−1); scatter_factor: the residuals' spread as a factor on "
             "the CPU time. The CPU seconds leave out Numba's compiling (compile_s in the runs table; entries "
             "without it include a few seconds of it, which weigh only in runs of seconds). Small SPH runs "
             "(under 10 000 particles) run on one thread: on two, their CPU time nearly doubles and waits on a "
             "busy machine stretched it severalfold (history.json of such entries keeps those earlier costs).")
    laws_cap = caption(_flat(results, {law.scene for law in laws.values()}), version)
    doc.figure(cost_figure(laws), "cost_laws", "Measured CPU seconds and the fitted cost laws; dotted: continued "
               "to the study's 0.1 m for the section-3 cases. Points of different machines are mixed in CPU "
               "seconds; the table gives the calibrated slope too. " + laws_cap, laws_cap)
    doc.table(cost_table(laws), "cost_laws", "Cost laws per scene, solver and activity tracking. " + laws_cap,
              show=["scene", "solver", "activity", "runs", "spacings_m", "b (CPU s)", "b (calibrated)",
                    "scatter_factor"])
    scene_of = {r.run.scene.name: r.run.scene for r in results}
    study = study_grid_table(laws, scene_of)
    if not study.empty:
        doc.text(f"The section-3 cases at the study's grid ({STUDY_GRID:g} m) from their cost laws, for the "
                 "study's physical time (cost taken proportional to the simulated time), with the ~68 % "
                 "prediction interval of the fit's residual scatter, beside the study's Table 1 hours (its own "
                 "machine). Table 1 above uses these laws where they exist.")
        doc.table(study, "study_grid_cost", "CPU hours at the study's grid from the fitted cost laws. "
                  + caption(_flat(results, study.case), version))
