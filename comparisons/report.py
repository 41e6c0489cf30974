"""Reports: a campaign's results as `reports/<campaign>/index.md` and a self-contained `index.html` (figures
embedded), with PNG figures (matplotlib) and CSV tables (pandas) beside them.

Sections: the study's Table 1 measured here; the study against here (comparisons.paper_report); free-surface
snapshots (SPH particles by water body, the VOF surface, the SWE profile, the experimental front); front position
against time with the front-speed errors; accuracy against CPU time with the observed orders (Richardson) and the
Pareto front; what each solver simulated; the CI checks; every run with its settings. Every figure and table names
the scene file, the solver settings and the code version that made it. Only folders that `results.load_results`
accepts are read; the others are listed with the reason.
"""
from __future__ import annotations

import base64
import dataclasses
import html
import json
import re
import time
from pathlib import Path

import matplotlib
import matplotlib.collections
import matplotlib.ticker
import numpy as np
import pandas as pd

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from comparisons.campaign import ROOT, Campaign, overrides_text  # noqa: E402
from comparisons.check import checks  # noqa: E402
from comparisons.contract import code_version  # noqa: E402
from comparisons.adapters import REGISTRY, SOLVERS  # noqa: E402
from comparisons.adapters.sph import SPHNotes  # noqa: E402
from comparisons.effects import EFFECTS, scene_effects  # noqa: E402
from comparisons.experiments import EXPERIMENTS, front_data  # noqa: E402
from comparisons.metrics import observed_order, pareto, profile_l1  # noqa: E402
from comparisons.results import RunResult, fallbacks_not_run, load_results  # noqa: E402
from comparisons.scene import Scene  # noqa: E402

# Jian et al. (2015) Table 1: physical time (s), CPU hours of WCSPH and of VOF, and the study's grid (m).
STUDY_TABLE1 = {
    "sec3_dry_bed": (7.40, 3.10, 11.30),
    "sec3_wet_bed_h1_1.0": (9.00, 4.08, 14.15),
    "sec3_wet_bed_h1_4.5": (7.60, 4.96, 17.12),
}
STUDY_GRID = 0.1
DATE_LINE = "Written "  # the report's one line that changes from one regeneration to the next
DEFAULTS = {name: {f.name: f.default for f in dataclasses.fields(a.settings_class)} for name, a in REGISTRY.items()}


# --- provenance -----------------------------------------------------------------------------------------------
def rel(path) -> str:
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def solver_label(solver: str, scene: Scene) -> str:
    return REGISTRY[solver].display_label(scene)


def settings_text(r: RunResult) -> str:
    """A run's solver settings that differ from the defaults (every setting is in runs.csv)."""
    params = r.record.parameters if r.record else dataclasses.asdict(REGISTRY[r.run.solver].settings(r.run.scene))
    diff = [f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in params.items()
            if DEFAULTS[r.run.solver].get(k) != v]
    return f"{r.run.solver}: " + (", ".join(diff) or "defaults")


def caption(results: list[RunResult], version: str, settings: bool = True, full: bool = False) -> str:
    """Scene files, tiers with their overrides, solver settings and code version of a group of runs. A group of
    several scenes names its tiers only, unless `full`: their overrides and settings differ per scene and are in
    the runs table (one line of every tier's overrides under each figure reads as noise, not provenance)."""
    files = ", ".join(sorted({rel(r.run.scene.path) for r in results}))
    if not full and len({r.run.scene.path for r in results}) > 1:
        tiers = ", ".join(sorted({r.run.tier for r in results}))
        return f"Scene {files}; tiers {tiers} (each run's overrides and settings: the runs table); code {version}."
    tiers = "; ".join(sorted({f"tier {r.run.tier} ({overrides_text(r.run)})" for r in results}))
    solvers = " | ".join(dict.fromkeys(settings_text(r) for r in results))
    return f"Scene {files}; {tiers}; " + (f"settings {solvers}; " if settings else "") + f"code {version}."


# --- the document ---------------------------------------------------------------------------------------------
def _cell(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return "–" if not np.isfinite(v) else f"{v:.4g}"
    return str(v)


def _inline_html(text: str) -> str:
    text = html.escape(text)
    text = re.sub(r"`([^`]+)`", r"<code>\1</code>", text)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", text)


class Document:
    """Headings, paragraphs, bullet lists, tables (also written as CSV) and figures (also written as PNG),
    rendered both as Markdown and as one self-contained HTML file."""

    def __init__(self, folder: Path, title: str):
        self.folder, self.title, self.blocks = folder, title, []

    def heading(self, text: str, level: int = 2):
        self.blocks.append(("h", level, text))

    def text(self, text: str):
        self.blocks.append(("p", text))

    def bullets(self, items: list[str]):
        if items:
            self.blocks.append(("ul", items))

    def table(self, df: pd.DataFrame, name: str, caption: str, show: list[str] | None = None):
        df.to_csv(self.folder / f"{name}.csv", index=False, float_format="%.6g")
        self.blocks.append(("table", df[show] if show else df, name, caption))

    def figure(self, fig, name: str, caption: str, footer: str):
        fig.text(0.005, 0.0, footer, fontsize=6, color="0.3", ha="left", va="top", wrap=True)
        fig.savefig(self.folder / f"{name}.png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        self.blocks.append(("figure", name, caption))

    def move_back(self, start: int, to: int):
        """Move the blocks added since `start` to position `to`: a section written last but read early (an index
        of the figures drawn after it)."""
        moved = self.blocks[start:]
        del self.blocks[start:]
        self.blocks[to:to] = moved

    def markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            if b[0] == "h":
                out += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                out += [b[1], ""]
            elif b[0] == "ul":
                out += [f"- {i}" for i in b[1]] + [""]
            elif b[0] == "table":
                df = b[1]
                out.append("| " + " | ".join(map(str, df.columns)) + " |")
                out.append("|" + "---|" * len(df.columns))
                out += ["| " + " | ".join(_cell(v).replace("|", "\\|") for v in row) + " |"
                        for row in df.itertuples(index=False)]
                out += ["", f"*{b[3]}* ([{b[2]}.csv]({b[2]}.csv))", ""]
            else:
                out += [f"![{b[1]}]({b[1]}.png)", "", f"*{b[2]}*", ""]
        return "\n".join(out)

    def html(self) -> str:
        body = [f"<h1>{html.escape(self.title)}</h1>"]
        for b in self.blocks:
            if b[0] == "h":
                body.append(f"<h{b[1]}>{html.escape(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                body.append(f"<p>{_inline_html(b[1])}</p>")
            elif b[0] == "ul":
                body.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b[1]) + "</ul>")
            elif b[0] == "table":
                df = b[1]
                head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
                rows = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(v))}</td>" for v in row) + "</tr>"
                               for row in df.itertuples(index=False))
                body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"
                            f"<p class='cap'>{_inline_html(b[3])} ({b[2]}.csv)</p>")
            else:
                data = base64.b64encode((self.folder / f"{b[1]}.png").read_bytes()).decode()
                body.append(f"<figure><img alt='{b[1]}' src='data:image/png;base64,{data}'>"
                            f"<figcaption>{_inline_html(b[2])}</figcaption></figure>")
        style = ("body{font-family:sans-serif;max-width:1150px;margin:auto;padding:1em;color:#222}"
                 "table{border-collapse:collapse;font-size:12px;margin:.5em 0}td,th{border:1px solid #bbb;"
                 "padding:2px 6px;text-align:right}th{background:#eee}img{max-width:100%}"
                 ".cap,figcaption{font-size:12px;color:#444}code{background:#f3f3f3}")
        return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(self.title)}</title>"
                f"<style>{style}</style></head><body>{''.join(body)}</body></html>\n")


# --- figures --------------------------------------------------------------------------------------------------
def _sph_frames(r: RunResult) -> dict[float, dict]:
    """SPH particles of a run by output time (its figure and field times): x, y, body (0 reservoir, 1 tail)."""
    from comparisons.adapters.sph_particles import FIGURE_PARTICLES, read_figure_particles
    path = r.folder / FIGURE_PARTICLES
    return read_figure_particles(path) if FIGURE_PARTICLES in r.record.artifacts else {}


def _at(table: pd.DataFrame, t: float) -> pd.DataFrame:
    return table[np.isclose(table.t, t, rtol=0, atol=1e-9)].sort_values(table.columns[1])


def surface_figure(scene: Scene, runs: dict[str, RunResult]):
    """Free surface at each output time: SPH particles by water body, the VOF surface, the SWE profile and
    the experimental front position (a marker on the bed)."""
    times = scene.figure_times
    fig, axes = plt.subplots(len(times), 1, figsize=(10, 1.9 * len(times) + 0.4), sharex=True, squeeze=False)
    sph = runs.get("sph")
    frames = _sph_frames(sph) if sph and sph.status == "ok" else {}
    exp = front_data(scene.experiment, scene.gate_x, scene.g) if scene.front_experiment else None
    top = min(scene.height, 1.5 * scene.h0)
    for ax, t in zip(axes[:, 0], times):
        frame = frames.get(round(t, 9))
        if frame is not None:
            dr = sph.resolution  # the spacing the solver used
            bbox = ax.get_window_extent().transformed(fig.dpi_scale_trans.inverted())
            # the particle spacing in points, geometric mean of the two axes' scales (they differ: 200 m x 14 m)
            points = dr * np.sqrt(bbox.width * 72 / scene.length * bbox.height * 72 / top)
            for body, colour, label in ((0, "tab:blue", "SPH reservoir water"), (1, "tab:orange", "SPH tail water")):
                sel = frame["body"] == body
                if sel.any():
                    ax.scatter(frame["x"][sel], frame["y"][sel], s=max(points, 0.5) ** 2, c=colour, lw=0,
                               label=label)
        for solver, style, label in (("openfoam", "-", "VOF surface (water depth, the α = 0.5 line)"),
                                     ("swe", "--", solver_label("swe", scene))):
            r = runs.get(solver)
            if r and r.status == "ok" and "profiles" in r.tables:
                p = _at(r.tables["profiles"], t)
                if not p.empty:
                    ax.plot(p.x, p.eta, style, color=REGISTRY[solver].colour, lw=1.2, label=label)
        if exp is not None and exp[0][0] <= t <= exp[0][-1]:
            ax.plot(np.interp(t, *exp), 0.0, "^", color="tab:green", ms=8, clip_on=False,
                    label=f"experimental front ({EXPERIMENTS[scene.experiment].citation.split(',')[0]})")
        ax.set_ylim(0, top)
        ax.set_xlim(0, scene.length)
        ax.set_ylabel("y (m)")
        ax.set_title(f"t = {t:g} s", fontsize=9, loc="left")
    axes[-1, 0].set_xlabel("x (m)")
    handles = {}
    for ax in axes[:, 0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    legend = fig.legend(handles.values(), handles.keys(), loc="upper center", ncol=3, fontsize=8,
                        bbox_to_anchor=(0.5, 1.0 + 0.25 / fig.get_figheight()))
    for h in legend.legend_handles:  # particle markers of a readable size in the legend
        if isinstance(h, matplotlib.collections.PathCollection):
            h.set_sizes([20])
    fig.suptitle(f"{scene.name}: free surface", y=1.0 + 0.6 / fig.get_figheight())
    fig.tight_layout()
    return fig


def front_figure(scene: Scene, runs: dict[str, RunResult]):
    """Front position against time for every solver, the SWE reference and the experiment, with the window."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for solver in SOLVERS:
        r = runs.get(solver)
        if r and r.status == "ok" and "fronts" in r.tables:
            f = r.tables["fronts"]
            ax.plot(f.t, f.x_front, REGISTRY[solver].line_style, color=REGISTRY[solver].colour,
                    label=solver_label(solver, scene))
    if scene.front_experiment:
        t, x = front_data(scene.experiment, scene.gate_x, scene.g)
        ax.plot(t, x, "^", color="tab:green", label=EXPERIMENTS[scene.experiment].citation)
    if scene.window:
        ax.axvspan(*scene.window, color="0.9", label="front-speed window")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("front position x (m)")
    ax.set_title(f"{scene.name}: front (reference: {scene.front_reference})", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def accuracy_figure(scene: Scene, rows: pd.DataFrame):
    """Front-speed and front-position errors and profile L1 against CPU seconds, log-log, per solver, with the
    Pareto front."""
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    for ax, metric, flag, label in ((axes[0], "front_speed_rel_error", "pareto_speed", "front-speed relative error"),
                                    (axes[1], "front_position_error", "pareto_front", "front-position error"),
                                    (axes[2], "profile_l1", "pareto_profile", "profile L1 error against SWE")):
        d = rows[np.isfinite(rows[metric]) & (rows[metric] > 0) & (rows.cpu_s > 0)]
        for solver, g in d.groupby("solver", sort=False):
            g = g.sort_values("cpu_s")
            order = g.richardson_p.iloc[0]
            extra = f" (Richardson p = {order:.2f})" if np.isfinite(order) else ""
            ax.plot(g.cpu_s, g[metric], "o-", color=REGISTRY[solver].colour, label=REGISTRY[solver].label + extra)
            for _, row in g.iterrows():
                ax.annotate(row.tier, (row.cpu_s, row[metric]), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        front = d[d[flag]].sort_values("cpu_s")
        if len(front):
            ax.step(front.cpu_s, front[metric], where="post", color="0.5", lw=3, alpha=0.4, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        if not d.empty:
            _decade_limits(ax.set_xlim, d.cpu_s)
            _decade_limits(ax.set_ylim, d[metric])
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("CPU time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
        if d.empty:
            ax.text(0.5, 0.5, "no runs with this error", transform=ax.transAxes, ha="center")
        else:
            ax.legend(fontsize=8)
    fig.suptitle(f"{scene.name}: accuracy against cost (front reference: {scene.front_reference})", fontsize=10)
    fig.tight_layout()
    return fig


def _decade_limits(setter, values):
    """Log-axis limits around the values spanning at least one decade, so that the axis has labelled ticks."""
    lo, hi = float(np.min(values)) / 1.5, float(np.max(values)) * 1.5
    if hi / lo < 10:
        mid = np.sqrt(lo * hi)
        lo, hi = mid / np.sqrt(10), mid * np.sqrt(10)
    setter(lo, hi)


# --- tables ---------------------------------------------------------------------------------------------------
def _group(results: list[RunResult]) -> dict[tuple[str, str], dict[str, RunResult]]:
    """(tier, scene name) -> solver -> result, in campaign order."""
    out: dict = {}
    for r in results:
        out.setdefault((r.run.tier, r.run.scene.name), {})[r.run.solver] = r
    return out


def _ok(r: RunResult | None) -> bool:
    return r is not None and r.status == "ok"


def profile_pair_rows(results: list[RunResult]) -> pd.DataFrame:
    """Per scene, each SPH run ok beside the VOF run ok of the same spacing (any tiers: a fallback tier's SPH run
    beside the study tier's VOF), at every output time both wrote: the L1 difference of their free surfaces,
    ∫|η_SPH − η_VOF| dx / ∫η_VOF dx on VOF's x (metrics.profile_l1 with VOF as the reference), beside each one's L1
    against SWE at that time where the SWE solution holds (NaN where it does not)."""
    def usable(r: RunResult) -> bool:
        return _ok(r) and "profiles" in r.tables  # a stale result's status is "stale", not ok
    rows = []
    for sph in (r for r in results if r.run.solver == "sph" and usable(r)):
        vof = next((r for r in results if r.run.solver == "openfoam" and usable(r)
                    and r.run.scene.name == sph.run.scene.name and np.isclose(r.resolution, sph.resolution)), None)
        if vof is None:
            continue
        swe = {s: (r.errors.profile_l1_by_time if r.errors else {}) for s, r in (("sph", sph), ("openfoam", vof))}
        for t, l1 in profile_l1(sph.tables["profiles"], vof.tables["profiles"]).items():
            rows.append({"scene": sph.run.scene.name, "spacing_m": sph.resolution, "sph_tier": sph.run.tier,
                         "vof_tier": vof.run.tier, "t_s": t, "sph_vs_vof_l1": l1,
                         "sph_vs_swe_l1": swe["sph"].get(t, np.nan), "vof_vs_swe_l1": swe["openfoam"].get(t, np.nan)})
    return pd.DataFrame(rows)


UNKNOWN_CPU = "unknown CPU"  # a record without its machine's CPU model


def machine_text(record, solver: str) -> str:
    """Where a run ran, from its record: the CPU model and the MPI ranks (VOF) or Numba threads it used."""
    n = record.notes.get("ranks", 1) if solver == "openfoam" else record.machine.get("threads", 1)
    unit = "rank" if solver == "openfoam" else "thread"
    return f"{record.machine.get('cpu', UNKNOWN_CPU)}, {n} {unit}{'s' if n != 1 else ''}"


def table1(results: list[RunResult]) -> pd.DataFrame:
    """Table 1 of the study, measured: each section-3 case's physical time, CPU and wall seconds, steps and
    particles/cells per solver, and the CPU hours the study's resolution takes here, next to the study's hours:
    measured where the run is at the study's grid for the study's time, else from the case's cost law fitted to
    its runs where the campaign ran it at three or more spacings (`convergence_report.study_grid_hours`: the
    prediction and its ~68 % interval), else none (a law assumed would be a number without measured points; the
    convergence campaign fits one per case)."""
    from comparisons.convergence_report import MIN_LEVELS, cost_key, cost_laws, study_grid_hours
    laws = cost_laws(results)
    spacings: dict[tuple[str, str], set[float]] = {}
    for r in results:
        if _ok(r):
            spacings.setdefault((r.run.scene.name, r.run.solver), set()).add(round(r.resolution, 9))
    rows = []
    for (tier, name), runs in _group(results).items():
        if name not in STUDY_TABLE1:
            continue
        phys, sph_h, vof_h = STUDY_TABLE1[name]
        scene = next(iter(runs.values())).run.scene
        row = {"case": name, "tier": tier, "scene_file": rel(scene.path), "physical_time_s": scene.end_time,
               "study_physical_time_s": phys}
        notes = []
        for solver, key in (("sph", "sph"), ("openfoam", "vof"), ("swe", "swe")):
            r = runs.get(solver)
            ok = _ok(r)
            row[f"{key}_grid_m"] = r.resolution if r else np.nan
            row[f"{key}_dof"] = r.record.dof if ok else np.nan
            row[f"{key}_steps"] = r.record.steps if ok else np.nan
            row[f"{key}_cpu_s"] = r.record.cpu_s if ok else np.nan
            row[f"{key}_wall_s"] = r.record.wall_s if ok else np.nan
            row[f"{key}_machine"] = machine_text(r.record, solver) if ok else ""
            if r and not ok:
                notes.append(f"{REGISTRY[solver].label} {r.status}")
            if not REGISTRY[solver].reference:
                law = laws.get(cost_key(r)) if ok else None
                at_study = ok and abs(r.resolution - STUDY_GRID) <= 1e-3 * STUDY_GRID and \
                    abs(scene.end_time - phys) < 1e-9
                if at_study:
                    hours = (r.record.cpu_s / 3600,) * 3
                    how = "measured"
                elif law:
                    hours = study_grid_hours(law, scene)
                    how = f"fitted d^{law.cpu.b:.2f} ({law.cpu.n} runs)"
                else:
                    hours = (np.nan,) * 3
                    n = len(spacings.get((name, solver), ()))
                    how = (f"not extrapolated: {n} spacing{'s' if n != 1 else ''} of the case here, a cost law "
                           f"needs {MIN_LEVELS}" if ok else "")
                row[f"{key}_cpu_h_at_study_grid"], row[f"{key}_cpu_h_low"], row[f"{key}_cpu_h_high"] = hours
                row[f"{key}_extrapolation"] = how
        row["study_sph_cpu_h"], row["study_vof_cpu_h"] = sph_h, vof_h
        row["vof_over_sph_cpu"] = row["vof_cpu_s"] / row["sph_cpu_s"]
        row["study_vof_over_sph"] = vof_h / sph_h
        if row["sph_grid_m"] > STUDY_GRID * 1.001 or row["vof_grid_m"] > STUDY_GRID * 1.001:
            notes.append(f"coarse tier: SPH dr = {row['sph_grid_m']:.3g} m, VOF cell = {row['vof_grid_m']:.3g} m "
                         f"(the study: {STUDY_GRID} m)")
        if abs(scene.end_time - phys) > 1e-9:
            notes.append(f"shortened to {scene.end_time:g} s (the study: {phys:g} s)")
        row["note"] = "; ".join(notes)
        rows.append(row)
    return pd.DataFrame(rows)


def error_rows(results: list[RunResult], version: str) -> pd.DataFrame:
    """One row per run with errors: front speed, front position, profile L1, cost, the Pareto flags (per
    scene, across solvers and tiers; the reference solver itself excluded) and the Richardson order of the
    front speed from the solver's three finest tiers of the scene."""
    rows = []
    for r in results:
        if r.errors is None or r.stale:
            continue
        e, scene = r.errors, r.run.scene
        is_front_ref = r.run.solver == "swe" and scene.front_reference == "swe"
        bounds = scene.checks.get(r.run.solver, {})
        rows.append({
            "scene": scene.name, "tier": r.run.tier, "solver": r.run.solver, "reference": e.reference,
            "window_s": "whole run" if not scene.window else f"{scene.window[0]:g}-{scene.window[1]:g}",
            "speed_m_s": e.speed, "reference_speed_m_s": e.speed_ref,
            "front_speed_rel_error": np.nan if is_front_ref else e.front_speed_rel_error,
            "threshold": bounds.get("front_speed_rel_error", np.nan),
            "front_position_error": np.nan if is_front_ref else e.front_position_error,
            "profile_l1": np.nan if REGISTRY[r.run.solver].reference else e.profile_l1,
            "resolution_m": r.resolution, "dof": r.record.dof, "steps": r.record.steps,
            "cpu_s": r.record.cpu_s, "wall_s": r.record.wall_s,
            "scene_file": rel(scene.path), "settings": settings_text(r), "code_version": r.record.code_version,
        })
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    df["pareto_speed"] = False
    df["pareto_front"] = False
    df["pareto_profile"] = False
    df["richardson_p"] = np.nan
    df["richardson_speed_m_s"] = np.nan
    for name, g in df.groupby("scene"):
        df.loc[g.index, "pareto_speed"] = pareto(g.cpu_s, g.front_speed_rel_error)
        df.loc[g.index, "pareto_front"] = pareto(g.cpu_s, g.front_position_error)
        df.loc[g.index, "pareto_profile"] = pareto(g.cpu_s, g.profile_l1)
        for solver, s in g.groupby("solver"):
            s = s[np.isfinite(s.speed_m_s)].drop_duplicates("resolution_m").nsmallest(3, "resolution_m")
            if len(s) == 3 and not REGISTRY[solver].reference:
                p, ext = observed_order(list(s.resolution_m), list(s.speed_m_s))
                df.loc[g.index[g.solver == solver], ["richardson_p", "richardson_speed_m_s"]] = p, ext
    return df


def effects_table(campaign: Campaign, results: list[RunResult]) -> pd.DataFrame:
    """For each scene, each effect it calls for and how each solver of the campaign represented it: in all
    its runs, in those that are ok (the others failed or were refused), or not at all (not-applicable)."""
    runs: dict[str, dict[str, list[RunResult]]] = {}
    for r in results:
        runs.setdefault(r.run.scene.name, {}).setdefault(r.run.solver, []).append(r)
    rows = []
    for name, by_solver in runs.items():
        scene = next(iter(by_solver.values()))[0].run.scene
        for effect in scene_effects(scene):
            row = {"scene": name, "effect": effect, "meaning": EFFECTS[effect]}
            for solver, mine in by_solver.items():
                why = REGISTRY[solver].unsupported.get(effect)
                bad = sum(not _ok(r) for r in mine)
                row[REGISTRY[solver].label] = (f"not-applicable: {why}" if why else "represented" if not bad else
                                      f"represented in {len(mine) - bad} of {len(mine)} runs (the others failed "
                                      "or were not read)")
            rows.append(row)
    return pd.DataFrame(rows, columns=["scene", "effect", "meaning", *(REGISTRY[s].label for s in campaign.solvers)])


def _active_share(r: RunResult) -> float:
    """The share of particle-steps an SPH run with activity tracking computed (NaN for any other run)."""
    notes = r.notes
    return notes.activity.get("active_share_of_steps", np.nan) if isinstance(notes, SPHNotes) else np.nan


def _calibrated(record) -> float:
    """CPU seconds over the machine's calibration (comparisons.machine): cost comparable across machines."""
    cal = record.machine.get("calibration_s")
    return record.cpu_s / cal if cal else np.nan


def history_table(results: list[RunResult]) -> pd.DataFrame:
    """For each entry with a history (comparisons.store), its current result and its earlier ones by other code
    versions, newest first: cost in seconds and calibrated units, and the errors its checks bound."""
    from comparisons.store import headline, read_history
    rows = []
    for r in results:
        earlier = read_history(r.folder)
        if r.record is None or not earlier:
            continue
        for i, h in enumerate([headline(r.record, r.errors), *earlier]):
            rows.append({"scene": r.run.scene.name, "tier": r.run.tier, "solver": r.run.solver,
                         "result": "current" if i == 0 and not r.stale else "earlier" if i else "stale",
                         **{k: h.get(k) for k in ("code_version", "stored", "cpu", "cpu_s", "calibrated_cost",
                                                  "front_speed_rel_error", "front_position_error",
                                                  "profile_l1")}})
    return pd.DataFrame(rows)


def runs_table(results: list[RunResult], version: str) -> pd.DataFrame:
    return pd.DataFrame([{
        "tier": r.run.tier, "scene": r.run.scene.name, "solver": r.run.solver, "status": r.status,
        "reason": _why(r),
        "wall_s": r.record.wall_s if r.record else np.nan, "cpu_s": r.record.cpu_s if r.record else np.nan,
        "compile_s": r.record.notes.get("compile_s", np.nan) if r.record else np.nan,
        "steps": r.record.steps if r.record else np.nan, "dof": r.record.dof if r.record else np.nan,
        "active_share": _active_share(r),
        "machine": r.record.machine.get("cpu", "") if r.record else "",
        "calibrated_cost": _calibrated(r.record) if r.record else np.nan,
        "folder": rel(r.folder), "scene_file": rel(r.run.scene.path), "settings": settings_text(r),
        "parameters": json.dumps(r.record.parameters if r.record else
                                 dataclasses.asdict(REGISTRY[r.run.solver].settings(r.run.scene))),
        "code_version": r.record.code_version if r.record else version,
    } for r in results])


def cost_rows(results: list[RunResult]) -> pd.DataFrame:
    """What the campaign's stored runs cost, per solver and in all, from their records: runs with an entry (a
    failed run is a result and cost its time too), CPU and wall hours summed over every sitting a run was built
    over (`resumed_at` in its notes), the longest run, the runs built over more than one sitting, and the
    machines; `sittings` is how many budgeted calls of SITTING_MIN the wall hours are on 2 cores, each run holding
    the cores it used (its record's threads or MPI ranks; `execution.sittings_text`)."""
    from comparisons.execution import SITTING_MIN, sittings_text
    made = [r for r in results if r.record is not None and not r.stale and r.status in ("ok", "failed")]
    rows = []
    for solver in [*sorted({r.run.solver for r in made}), "all"]:
        mine = [r for r in made if solver in ("all", r.run.solver)]
        if not mine or (solver == "all" and len({r.run.solver for r in made}) < 2):
            continue
        wall = [r.record.wall_s for r in mine]
        rows.append({
            "solver": solver, "runs": len(mine), "failed": sum(r.status == "failed" for r in mine),
            "cpu_h": sum(r.record.cpu_s for r in mine) / 3600, "wall_h": sum(wall) / 3600,
            "longest_wall_h": max(wall) / 3600,
            "longest": max(mine, key=lambda r: r.record.wall_s).run.label,
            "over_sittings": sum(bool(r.record.notes.get("resumed_at")) for r in mine),
            "machines": "; ".join(sorted({r.record.machine.get("cpu", UNKNOWN_CPU) for r in mine})),
            "sittings": sittings_text(wall, 2, SITTING_MIN, held=[r.record.machine.get("threads", 1) for r in mine])})
    return pd.DataFrame(rows)


# --- the report -----------------------------------------------------------------------------------------------
def _figure_per_scene(doc, read, unread, version, make_figure, prefix: str, what: str, snapshots: bool = False) -> None:
    """One figure per (tier, scene) group that has runs read ok, then the list of groups that had none; a
    figure of `snapshots` names the study's figure its scene reproduces (`paper_report.named_in_source`)."""
    from comparisons.paper_report import named_in_source
    for (tier, name), runs in read.items():
        scene = next(iter(runs.values())).run.scene
        cap = caption(list(runs.values()), version)
        named = named_in_source(scene.source) if snapshots else ""
        doc.figure(make_figure(scene, runs), f"{prefix}_{tier}_{name}", f"{name}, {tier}: {what}{named}. {cap}", cap)
    doc.bullets(unread)


def write_report(campaign: Campaign, store: str | Path = "results", reports: str | Path = "reports") -> Path:
    """Write reports/<campaign>/index.md and index.html (with PNG figures and CSV tables) from the campaign's
    entries in `store` (or a runs folder: the same layout) alone; return index.html. Written twice from the same
    store, the report differs only in its date line (`DATE_LINE`)."""
    version = code_version()
    out = Path(store)
    results = load_results(campaign, out)
    folder = Path(reports) / campaign.name
    folder.mkdir(parents=True, exist_ok=True)
    for stale in [*folder.glob("*.png"), *folder.glob("*.csv"), *folder.glob("index.*")]:
        stale.unlink()
    doc = Document(folder, f"Campaign {campaign.name}")
    by_status = pd.Series([r.status for r in results]).value_counts().to_dict()
    all_checks = checks(results)
    failed_checks = [c for c in all_checks if not c.passed]
    doc.text(f"{campaign.about}. Campaign file `{rel(campaign.path)}`; entries under `{rel(out)}/{campaign.name}/`; "
             f"code version `{version}`. Regenerate with `dambreak validate {campaign.name}` and "
             f"`dambreak report {campaign.name}`.")
    doc.text(DATE_LINE + time.strftime("%Y-%m-%d %H:%M:%S"))
    doc.bullets([f"runs: {len(results)} (" + ", ".join(f"{v} {k}" for k, v in by_status.items()) + ")",
                 f"checks: {len(all_checks)} declared, {len(failed_checks)} failed"])
    spared = fallbacks_not_run(campaign, out)
    if spared:
        doc.heading("Fallback runs not run")
        doc.text("Runs of a fallback tier (`fallback_for` in the campaign file: the smallest change that runs, "
                 "where the scheme of the tier it stands in for fails), left out because that tier's run did not "
                 "fail on its own:")
        doc.bullets([f"`{label}`: {why}" for label, why in spared.items()])
    not_run = [r.run.label for r in results if r.status == "not-run"]
    if not_run:
        doc.heading("Runs not made yet")
        doc.text(f"These runs have no entry (`dambreak status {campaign.name}` gives their cost; `dambreak validate "
                 f"{campaign.name}` makes them); their rows read '–' or 'not run':")
        doc.bullets([f"`{label}`" for label in not_run])
    refused = [r for r in results if r.status == "refused"]
    if refused:
        doc.heading("Folders not read")
        doc.text("These entries were refused (unfinished, edited or corrupt) and are left out of every "
                 "figure and table:")
        doc.bullets([f"`{r.run.label}`: {r.problem}" for r in refused])
    stale = [r for r in results if r.stale]
    if stale:
        doc.heading("Stale entries")
        doc.text("These entries were made by other solver code than the working tree's, or from another version "
                 "of the scene; they are left out of every figure and table (`dambreak validate` reruns them):")
        doc.bullets([f"`{r.run.label}`: {r.stale}" for r in stale])

    cost = cost_rows(results)
    if not cost.empty:
        doc.heading("What the campaign cost")
        doc.text("The CPU and wall hours of every current stored run, summed from the records over all the sittings "
                 "each was built over (`over_sittings`: runs resumed from a checkpoint or a parked state at least "
                 "once), on the machines named; `sittings` is the least number of budgeted calls these wall hours "
                 "fill on 2 cores, each run holding the cores it used, its threads or MPI ranks (the runs of a "
                 "sitting shared their machine with "
                 "tests and other runs, so their wall time is an upper bound). Runs not made yet are not counted: "
                 f"`dambreak status {campaign.name}` estimates them.")
        doc.table(cost, "cost", "Measured cost of the stored runs (comparisons.report.cost_rows); each run's "
                  f"record: the runs table; code {version}.")

    doc.heading("Table 1 of the study, measured here")
    t1 = table1(results)
    if t1.empty:
        doc.text("No section-3 case of the study (sec3_*.toml) is in this campaign.")
    else:
        doc.text("CPU time of each solver on the study's section-3 cases, with the machine each run had "
                 "(`*_machine`: CPU model, Numba threads or MPI ranks). The study's Table 1 gives CPU hours at "
                 "its resolution (SPH dr = 0.1 m, VOF cells 0.1 m); a coarse tier is marked in the last column, "
                 "and `*_cpu_h_at_study_grid` is the CPU time at the study's grid for the study's physical time: "
                 "measured where the run is there, else from the case's cost law fitted to its runs where the "
                 "campaign has three or more spacings of it (section 'Cost laws measured'; `*_cpu_h_low` and "
                 "`*_cpu_h_high`: its ~68 % prediction interval), else not extrapolated (no law is assumed); "
                 "`*_extrapolation` says which.")
        doc.table(t1, "table1", caption(_flat(results, t1.case), version) + " Study: Jian et al. (2015), Table 1.",
                  show=["case", "tier", "physical_time_s", "sph_grid_m", "sph_dof", "sph_steps", "sph_cpu_s",
                        "sph_machine", "vof_grid_m", "vof_dof", "vof_steps", "vof_cpu_s", "vof_machine", "swe_cpu_s",
                        "sph_cpu_h_at_study_grid",
                        "sph_cpu_h_low", "sph_cpu_h_high", "vof_cpu_h_at_study_grid", "vof_cpu_h_low",
                        "vof_cpu_h_high", "sph_extrapolation", "vof_extrapolation", "study_sph_cpu_h",
                        "study_vof_cpu_h", "vof_over_sph_cpu", "study_vof_over_sph", "note"])

    from comparisons.paper_report import failures_section, figure_index, paper_section
    paper_section(doc, results, version)
    failures_section(doc, results, Path(reports) / "stability" / "stability.csv")
    index_at = len(doc.blocks)

    groups = _group(results)
    read = {k: runs for k, runs in groups.items() if any(_ok(r) for r in runs.values())}
    unread = [f"{name}, {tier}: no figure, no run of it was read ok" for (tier, name) in groups if (tier, name)
              not in read]
    doc.heading("Free surface")
    doc.text("SPH particles coloured by the water body they started in, the VOF surface (water depth Σα·dy of "
             "each column, which is the α = 0.5 line where the surface is single-valued), the shallow-water "
             "profile (drawn only while the solution holds: before a wave reaches an end wall) and, where the "
             "scene has an experiment, the measured front position as a marker on the bed.")
    _figure_per_scene(doc, read, unread, version, surface_figure, "surface", "free surface", snapshots=True)
    pairs = profile_pair_rows(results)
    if not pairs.empty:
        doc.text("The two free surfaces against each other at every output time both wrote: ∫|η_SPH − η_VOF| dx / "
                 "∫η_VOF dx on VOF's columns, beside each one's L1 against SWE at that time (– where the SWE "
                 "solution no longer holds). Where SPH and VOF agree more closely with each other than with SWE, "
                 "what they share (the vertical accelerations right after release, the breaking front) is what "
                 "shallow-water theory leaves out.")
        doc.table(pairs, "profile_sph_vof", "SPH against VOF, free surface. "
                  + caption(_flat([r for runs in read.values() for r in runs.values()], pairs.scene), version))

    doc.heading("Front position")
    doc.text("Front: the most downstream x where the surface is above h1 + 0.02 h0 (dry bed) or h1 + 0.1 h0 "
             "(wet bed), the same definition for every solver (comparisons.extract). Front speed: the "
             "least-squares slope of x_front(t) over the scene's window, compared with the scene's reference.")
    _figure_per_scene(doc, read, unread, version, front_figure, "front", "front position")
    errs = error_rows(results, version)
    if errs.empty:
        doc.text("No run has a front to compare.")
    else:
        doc.table(errs, "front_speed", "Front-speed errors |U − U_ref| / U_ref against each scene's reference; "
                  "threshold: the scene's [checks] bound. " + caption(_flat(results, errs.scene), version),
                  show=["scene", "tier", "solver", "reference", "window_s", "speed_m_s", "reference_speed_m_s",
                        "front_speed_rel_error", "threshold"])

        doc.heading("Accuracy against cost")
        doc.text("For each scene, each solver's error against CPU seconds across the campaign's tiers: the "
                 "front-speed relative error, the front-position error (RMS of x_front − x_ref over the window, "
                 "over the reference front's travel) and the profile L1 error (∫|η − η_SWE| dx / ∫η_SWE dx, mean "
                 "over the output times where the SWE solution holds; right after release this is the "
                 "non-hydrostatic difference from shallow-water theory, not only numerical error). The grey steps "
                 "are the Pareto front across solvers: no other run is both cheaper and more accurate. Richardson "
                 "p: the observed order of the front speed from the solver's three finest tiers (Celik et al. "
                 "2008), with the extrapolated speed; it needs three resolutions.")
        for name, rows in errs.groupby("scene", sort=False):
            scene = next(r.run.scene for r in results if r.run.scene.name == name)
            subset = [r for r in results if r.run.scene.name == name]
            cap = caption(subset, version)
            doc.figure(accuracy_figure(scene, rows), f"accuracy_{name}", f"{name}: accuracy against cost. {cap}",
                       cap)
        doc.table(errs, "accuracy", "Errors and cost of every run; pareto_*: on the Pareto front of its scene. "
                  + caption(_flat(results, errs.scene), version),
                  show=["scene", "tier", "solver", "resolution_m", "dof", "steps", "cpu_s", "front_speed_rel_error",
                        "front_position_error", "profile_l1", "pareto_speed", "pareto_front", "pareto_profile",
                        "richardson_p", "richardson_speed_m_s"])

    from comparisons.convergence_report import convergence_sections
    convergence_sections(doc, results, version)
    _interface_sections(doc, results, read, version)
    _wall_sections(doc, results, version)

    doc.heading("What each solver simulated")
    doc.text("The effects each scene calls for (comparisons.effects) and which solver represents which; a solver "
             "that cannot represent an effect is recorded as not-applicable with the reason, never run.")
    doc.table(effects_table(campaign, results), "effects", caption(results, version, settings=False))
    others = [r for r in results if r.status != "ok"]
    doc.bullets([f"`{r.run.label}` **{r.status}**: {_why(r)}" for r in others])

    doc.heading("Checks")
    doc.text(f"The bounds declared in each scene's [checks] tables, as `dambreak check {campaign.name}` "
             "evaluates them (it exits non-zero when one fails).")
    if all_checks:
        doc.table(pd.DataFrame([{**dataclasses.asdict(c), "passed": c.passed} for c in all_checks]), "checks",
                  caption(results, version, settings=False), show=["scene", "tier", "solver", "quantity", "value",
                                                                      "threshold", "passed", "problem", "earlier",
                                                                      "why"])
    else:
        doc.text("No scene of this campaign declares a check.")

    _stability_section(doc, Path(reports) / "stability" / "stability.csv")
    _speed_section(doc, Path(reports) / "bench")

    history = history_table(results)
    if not history.empty:
        doc.heading("History")
        doc.text("How each entry's accuracy and cost moved across solver code versions: its current result and "
                 "the earlier ones the store kept (newest first). Cost in CPU seconds and in calibrated units "
                 "(CPU seconds over the time of a fixed reference kernel on the same machine, "
                 "comparisons.machine), which compares machines of different speed.")
        doc.table(history, "history", "Earlier results of each entry (comparisons.store).")

    doc.heading("Runs")
    doc.table(runs_table(results, version), "runs", "Every run of the campaign; runs.csv also lists every "
              "solver setting (parameters). cpu_s leaves out Numba's compiling of the kernels, compile_s (once "
              "per process; '–': recorded before it was measured, and then in cpu_s). active_share: the share of "
              "the particle-steps an SPH run with activity tracking computed (sph.activity). "
              + caption(results, version, full=True),
              show=["tier", "scene", "solver", "status", "wall_s", "cpu_s", "compile_s", "calibrated_cost", "steps",
                    "dof", "active_share", "machine", "code_version", "settings", "reason"])
    start = len(doc.blocks)
    figure_index(doc, results)
    doc.move_back(start, index_at)
    (folder / "index.md").write_text(doc.markdown())
    (folder / "index.html").write_text(doc.html())
    return (folder / "index.html").resolve()


def _stability_section(doc: Document, table: Path) -> None:
    """The stability suite's table (`dambreak stability` writes it; it is not part of the campaign)."""
    doc.heading("Stability suite")
    if not table.exists():
        doc.text("Not run yet: `dambreak stability` runs the CI-sized hard scenes of scenes/stability/, "
                 "`dambreak stability --all` every one; each writes reports/stability/stability.csv.")
        return
    rows = pd.read_csv(table)
    failed = int((~rows.ok.astype(bool)).sum())
    doc.text(f"The worst value of each bound over each hard scene's run (scenes/stability/), from `{rel(table)}` "
             f"as `dambreak stability` last wrote it; "
             f"{len(rows)} bounds, {failed} failed. SPH bounds are checked at every output step and a run that "
             "breaks one fails naming it; VOF bounds come from the log and the fields.")
    doc.table(rows, "stability", "Stability bounds (comparisons.stability).",
              show=[c for c in ("scene", "solver", "bound", "worst", "limit", "ok") if c in rows.columns])


def _speed_section(doc: Document, folder: Path) -> None:
    """What the SPH solver's time goes into, from the tables `make bench` writes (`sph.bench`; not part of the
    campaign): speed per case and thread count, activity tracking with and without, the profile of a step."""
    doc.heading("SPH speed (make bench)")
    tables = {name: folder / f"sph{suffix}.json" for name, suffix in (
        ("speed", ""), ("activity", "_activity"), ("profile", "_profile"), ("terms", "_terms"),
        ("precision", "_precision"))}
    if not tables["speed"].exists():
        doc.text("Not run yet: `make bench` writes reports/bench/sph*.json.")
        return
    read = {k: pd.read_json(p) for k, p in tables.items() if p.exists()}
    doc.text(f"From `{rel(folder)}` as `make bench` last wrote it. The classic collapse (a 1 m x 2 m "
             "column in a 4 m x 3 m tank, 0.1 s) at three spacings and a million-particle memory case.")
    doc.table(read["speed"], "bench_speed", "SPH speed per case and thread count (sph.bench).",
              show=["case", "threads", "particles", "steps", "wall_s", "particle_steps_per_s", "interactions_per_s",
                    "peak_bytes_per_particle"])
    if "activity" in read:
        doc.text("Activity tracking (`sph.activity`): the same problem with and without, in one run of the bench. "
                 "The share is of the particle-steps an untracked run computes; tests/test_activity.py shows that the "
                 "front, the free surface and the interface stay within its bounds.")
        doc.table(read["activity"], "bench_activity", "Activity tracking, with and without (sph.bench).",
                  show=[c for c in ("case", "activity", "threads", "particles", "steps", "wall_s",
                                    "active_share_of_steps", "wall_ratio_to_untracked") if c in read["activity"]])
    if "profile" in read:
        doc.text("Where the time goes: a collapse run and the tracked section-5 channel, each on one thread, their "
                 "wall time split over the kernels of a step, with how often each runs. What was tried to make the "
                 "step faster, with its measurements, is in docs/architecture.md.")
        doc.table(read["profile"], "bench_profile", "Profile of a step (sph.bench).",
                  show=[c for c in ("case", "part", "wall_s", "share", "calls_per_step") if c in read["profile"]])
    if "precision" in read:
        doc.text("Precision: the pair terms in float64 and in float32, timed interleaved on one collapse state on "
                 "one thread, with the solver's own loop beside them (ratio_to_float64); max_force_difference is "
                 "float32's change of the forces, as a share of the largest.")
        doc.table(read["precision"], "bench_precision", "float32 against float64 pair terms (sph.bench).",
                  show=[c for c in ("loop", "particles", "rates_ns_per_particle", "ratio_to_float64",
                                    "max_force_difference") if c in read["precision"]])
    if "terms" in read:
        doc.table(read["terms"], "bench_terms", "Each switchable term off, the kernels timed on one state, per "
                  "particle-step, one thread, all variants interleaved in one process (sph.bench): a term that is off "
                  "costs nothing, and its ratio is its share of the step.",
                  show=[c for c in ("terms", "ns_per_particle_step", "ratio_to_all_terms") if c in read["terms"]])


def _wall_sections(doc: Document, results: list[RunResult], version: str) -> None:
    """The two SPH wall models side by side, where the campaign runs both, and the wall pressure against an
    experiment, where a scene has one (comparisons.walls_report)."""
    from comparisons import walls_report as wr
    from comparisons.metrics import IMPACT_LEVEL, PRESSURE_FILTER
    sph = wr.sph_rows(results, _sph_frames)
    if not sph.empty and (sph.groupby("scene").walls.nunique() > 1).any():  # a scene run with both models
        doc.heading("SPH walls: Lennard-Jones segments and wall particles")
        doc.text("The study's walls are repulsive Lennard-Jones segments: a particle next to one has a kernel cut "
                 "by the wall, too little density and too little pressure. The second model (sph.walls = "
                 "'particles', sph/wall_particles.py) fills the outside of the bed and end walls with fixed "
                 "particles whose pressure is extrapolated from the water (Adami, Hu & Adams 2012), so the kernel "
                 "is whole; the segments stay as a backstop at reach dr/2. Stack: the highest particle within "
                 f"{wr.STACK_REACH:g} dr of the back wall minus the run's own free surface {wr.SURFACE_AT:g} dr from "
                 "the wall, over h0, at the figure times (max and last). front_data_error_T1_3: the mean of "
                 "|x_front − x_data| / x_data over the experiment's front points with T = t √(2g/a) in [1, 3] "
                 "(both models release the column instantly onto a frictionless bed, so the part of this error "
                 "that is the model's and not the walls' is what VOF shows beside it). "
                 "min_wall_gap_dr: the closest any particle "
                 "came to the bed or an end wall at the output and sample steps. us_per_particle_step: CPU "
                 "microseconds per particle and step of the whole run, on the machine named.")
        doc.figure(wr.stack_figure(results, _sph_frames), "walls_stack", "The back-wall stack over time. "
                   + caption([r for r in results if r.run.solver == "sph"], version),
                   caption([r for r in results if r.run.solver == "sph"], version))
        doc.table(sph, "walls", "Both wall models on every SPH run. " + caption(_flat(results, sph.scene), version),
                  show=["scene", "tier", "walls", "dr_m", "stack_excess_max_h0", "stack_excess_last_h0",
                        "min_wall_gap_dr", "energy_rise", "front_speed_rel_error", "front_data_error_T1_3",
                        "vof_front_data_error_T1_3", "us_per_particle_step", "machine"])
    pressure = wr.pressure_rows(results)
    if pressure.empty:
        return
    doc.heading("Wall pressure")
    doc.text("The first probe of each scene with a pressure experiment, P / (ρ g H) against T = t √(g/H), H = h0. "
             f"Simulated histories are filtered by a centred running mean over {PRESSURE_FILTER:g} √(H/g): the "
             "weakly compressible SPH pressure carries acoustic waves of period about 2H/c0 = 0.1 √(H/g) and the "
             "sampling noise of the few particles by a wall, which the incompressible experiment has not; the "
             "thin lines in the figure are the raw histories. Impact: the first time the filtered pressure reaches "
             f"{IMPACT_LEVEL:g} ρ g H (above the experiment's ±0.16 before the water arrives); first peak: the "
             "largest filtered pressure within 1 √(H/g) after it; post-impact mean: over the scene's pressure "
             "window. SPH probes: Shepard kernel sum over the water within 2h, each particle's pressure carried "
             "to the probe's height hydrostatically; VOF: OpenFOAM's probes (cell-point); SWE: the hydrostatic "
             "pressure of its depth while its solution holds.")
    for name in pressure.scene.unique():
        runs = [r for r in results if r.run.scene.name == name and r.status == "ok" and "pressure" in r.tables]
        scene = runs[0].run.scene
        cap = caption(runs, version)
        doc.figure(wr.pressure_figure(scene, [r for r in runs if r.run.solver != "swe"]), f"pressure_{name}",
                   f"{name}: far-wall pressure against the experiment. {cap}", cap)
    doc.table(pressure, "pressure", "Impact time, first peak and post-impact mean of every run and the experiment. "
              + caption(_flat(results, pressure.scene), version),
              show=["scene", "tier", "run", "spacing_m", "impact_T", "first_peak", "post_impact_mean",
                    "impact_time_rel_error", "pressure_mean_rel_error"])


def _interface_sections(doc: Document, results: list[RunResult], read: dict, version: str) -> None:
    """Sections 4 and 5 of the study: near-field mixing and the long channel (comparisons.interface_report)."""
    from comparisons import interface_report as ir
    from comparisons.interfaces import BANDS, MEAN_FROM, NORMALISED_TOP, SETTLED_SHARE, SMOOTHING_OUTPUTS
    from comparisons.paper_report import named_in_source
    near, channel = ir.near_field_rows(results), ir.channel_rows(results)
    if not near.empty or not channel.empty:
        doc.heading("How the interface is measured")
        doc.text("Every interface number below comes from one field per run and output time: the reservoir share "
                 "psi of the water, interpolated from SPH particles (Shepard-normalised kernel sum) or VOF cells "
                 "(the normalised tracer, cells split where they are coarser than the field) with the same "
                 "Wendland kernel of the scene's smoothing length L, a physical length kept for every spacing "
                 "(comparisons.share; a run coarser than L is smoothed at its own spacing, column smoothing_m). "
                 "The interface is the psi = 0.5 line of that field inside the water, traced by marching squares "
                 "(scikit-image), and the figures draw that line. Definitions and their reasons are in "
                 "comparisons/interfaces.py and docs/architecture.md.")
    if not near.empty:
        doc.heading("Near-field mixing (the study's section 4)")
        doc.text("At each snapshot: the inclination from the horizontal of the interface line, from its lower "
                 f"end to its highest point, between {BANDS['whole'][0]:.0%} and {BANDS['whole'][1]:.0%} of that "
                 "rise (90° = vertical; past its highest point the line runs back under the tail-water layer), the "
                 "tail-water share of the water above h1 within h0 behind the plunging front (the leading edge of "
                 "the reservoir water, which on a deep tail layer the bore runs ahead of), and the thin layer of "
                 "tail water carried onto the surface of the reservoir water upstream of the plunging front (the "
                 "longest run of columns whose top is tail water over reservoir water: its length and mean "
                 "thickness). The study "
                 "(Figures 5-7) describes a mushroom jet, a thin tail-water layer on the surface upstream of the "
                 "plunging front, and by 0.6 s an interface that leans slightly upstream near the surface.")
        for (tier, name), runs in read.items():
            rows = near[(near.scene == name) & (near.tier == tier)]
            if rows.empty:
                continue
            scene = next(iter(runs.values())).run.scene
            frames = _sph_frames(runs["sph"]) if "sph" in runs and _ok(runs["sph"]) else {}
            cap = caption(list(runs.values()), version)
            doc.figure(ir.near_field_figure(scene, runs, rows, frames), f"near_field_{tier}_{name}",
                       f"{name}, {tier}: reservoir and tail water at the study's snapshot times"
                       f"{named_in_source(scene.source)}. {cap}", cap)
        doc.table(near, "near_field", "Section-4 measurements. " + caption(_flat(results, near.scene), version))
    if not channel.empty:
        doc.heading("Long channel, later stage (the study's section 5)")
        doc.text(f"Slopes: least-squares inclination of the interface line between {BANDS['below'][0]:.0%} and "
                 f"{BANDS['below'][1]:.0%} (below) and {BANDS['above'][0]:.0%} and {BANDS['above'][1]:.0%} "
                 "(above) of the mixing-zone depth, at the last output time; bed and surface points: those fits "
                 "continued to the bed height (the study's one particle above the bed) and to the surface; "
                 "span = x_surface − x_bed; normalised slope: the fit over the normalised line (a chord would be "
                 "45° by construction); the top's lean (top_excess_m): over "
                 f"{NORMALISED_TOP[0]:.0%}-{NORMALISED_TOP[1]:.0%} of the depth, how much further the band's own "
                 "fit travels horizontally than the whole line's fit does (> 0: milder above, as the study says; a "
                 "length, judged against L like the span); equilibrium: the time from which the span, smoothed over "
                 f"{SMOOTHING_OUTPUTS} output times, stays within {ir.EQUILIBRIUM_TOLERANCE:.0%} of its mean over "
                 f"the last {SETTLED_SHARE:.0%} of the run (interpolated between output times, and known to one "
                 "output interval); interface speed: the mid-depth position's speed from "
                 "then on (over the last half when it has not settled); contact: the volume-equivalent position "
                 "(as much tail water upstream of it as reservoir water downstream), against Stoker's x0 + u2 t; "
                 "velocity deficit: 1 − U/u2 with U the mean depth-averaged velocity over the middle half of "
                 "Stoker's uniform state at the end; surface lag: over the same stretch, the water's velocity at "
                 "each column's highest wet point less the column's mean (0 for the uniform column of SWE; VOF's "
                 "water and air share one velocity where the surface crosses a cell, and the air it sets moving "
                 "holds the surface water back). Mean interface (columns mean_*): per row of the field, the "
                 "row's reservoir water laid out from the zone's upstream edge, averaged over the output times from "
                 f"{MEAN_FROM:.0%} of the run on in the contact's frame; its shear-layer fit (columns shear_*): "
                 "x = x_c + (S/2) tanh((y − y_c)/δ) over 10-90 % of the depth, the mean profile of a mixing layer: "
                 "S the upper water's lead over the lower, centre height y_c, thickness 2δ, the slope at the centre "
                 "atan(2δ/S), and the fit's residual. The study's columns are its published numbers (Jian et al. "
                 "2015, section 5, case C); its equilibrium time is about 20 s for every h1.")
        for (tier, name), runs in read.items():
            if name.startswith("sec5_") and any(ir.has_tables(r, "share") for r in runs.values()):
                scene = next(iter(runs.values())).run.scene
                cap = caption(list(runs.values()), version)
                doc.figure(ir.interface_history_figure(scene, runs), f"interface_history_{tier}_{name}",
                           f"{name}, {tier}: the interface over time (the study's Figures 12 and 14). {cap}", cap)
        subset = _flat(results, channel.scene)
        cap = caption(subset, version)
        doc.figure(ir.final_interfaces_figure(subset), "interfaces_final", "Final interfaces of every h1 and their "
                   "normalised shapes (the study's Figures 15 and 17), the finest run of each; dotted: the equivalent "
                   f"interface of the same field. {cap}", cap)
        fig = ir.mean_interfaces_figure(subset)
        if fig is not None:
            doc.figure(fig, "mean_interfaces", "The mean interface of every run in the contact's frame, every "
                       "spacing in one panel, dashed: its shear-layer fit; lines that lie on one another are a "
                       f"shape that has converged. {cap}", cap)
        for fig, name, what in ((ir.velocity_depth_figure(subset), "velocity_over_depth", "Horizontal velocity "
                                 "over the depth in the middle of the uniform state at the last field time, "
                                 "against Stoker's u2 (the study's Figure 11)"),
                                (ir.mixing_velocity_figure(subset), "mixing_zone_velocity", "Velocity around the "
                                 "interface at the first field time, reservoir share shaded, the psi = 0.5 line "
                                 "in black (the study's Figure 16)")):
            if fig is not None:
                doc.figure(fig, name, f"{what}. {cap}", cap)
        doc.table(channel, "case_c", "The study's case C beside ours. " + cap,
                  show=["scene", "tier", "solver", "spacing_m", "smoothing_m", "u2_swe_m_s", "u_behind_bore_m_s",
                        "velocity_deficit", "study_deficit", "surface_lag_m_s", "interface_speed_m_s",
                        "study_u_equilibrium_m_s",
                        "contact_speed_m_s", "slope_below_deg", "study_slope_below_deg", "slope_above_deg",
                        "study_slope_above_deg", "equilibrium_time_s", "study_equilibrium_time_s", "span_m",
                        "span_per_h1", "normalised_slope_deg", "top_excess_m",
                        *[f"equivalent_{c}" for c in ir.EQUIVALENT], *[f"mean_{c}" for c in ir.MEAN],
                        *[f"shear_{c}" for c in ir.SHEAR],
                        "contact_minus_swe_m", "contact_travel_m",
                        "end_walls_change_m"])
    fields = ir.field_rows(results)
    conv = ir.with_fields(ir.convergence_rows(channel, near), fields)
    if not conv.empty:
        doc.heading("The interface measurements' own convergence")
        doc.text("Each quantity at every spacing a scene was run at, finest first: the spread, the change between "
                 f"the two finest spacings, and the verdict: converged when that change is within "
                 f"{ir.CONVERGED_DEG:g}° for an angle, "
                 + "".join(f"{b:g} for {q} ({why}), " for q, (b, why) in ir.CONVERGED_ABS.items())
                 + f"{ir.CONVERGED_REL:.0%} of the finest value otherwise, and at least the field's smoothing "
                 "length L for a length on the field (" + ", ".join(sorted(ir.FIELD_LENGTHS)) + "): the field does "
                 "not resolve less. Only runs measured at the finest run's "
                 "smoothing length count: a run coarser than the scene's L is smoothed at its own spacing, another "
                 "field. The equivalent_ quantities are those of the equivalent interface (each row's reservoir water "
                 "laid out from the upstream edge: single-valued where the psi = 0.5 line folds), the mean_ ones "
                 f"those of the mean interface (the equivalent interface averaged, in the contact's frame, over the "
                 f"output times of the last {1 - MEAN_FROM:.0%} of the run: the shape the settled interface's "
                 "billows fluctuate about), the shear_ ones those of the mean interface's shear-layer fit (span, "
                 "centre height, thickness and centre slope of x = x_c + (S/2) tanh((y − y_c)/δ): they follow the "
                 "steep middle of an S-shaped mean interface wherever it lies, where band fits split at mid-depth "
                 "measure where it falls against the split), the others of the traced line; where they part, the "
                 "traced line folds or the instant's billows differ from the mean.")
        doc.table(conv, "interface_convergence", "Spread of every interface quantity across spacings. "
                  + caption(_flat(results, conv.scene), version))
    if not fields.empty:
        doc.heading("The fields' own convergence")
        doc.text("Whether a quantity that moves with the spacing is the definition's fault or the flow's: the offset "
                 "of each run's share field from the next finer run's at the same smoothing length L, the area "
                 "where one holds reservoir water and the other tail water per metre of the finer field's "
                 "interface line (for two sharp interfaces, their mean distance normal to the line; "
                 "comparisons.interfaces.field_offset), finest pair first: at the near field's snapshot times where "
                 "the fields lie; in section 5 at the last output time in the frame of each run's contact (where "
                 "its shape is measured; field_of 'instant') and on the mean field (phi and phi psi averaged over "
                 "the mean interface's output times in the contacts' frame; 'mean', which judges the mean_ and "
                 "shear_ quantities). "
                 "remaining_offset_m is what that offset leaves at the finest spacing for a field that moves in "
                 "proportion to the spacing (Richardson, first order: offset x fine / (coarse - fine); a pair of "
                 "ratio 2 counts its offset once, one of ratio 1.25 four times, since a small step moves even a "
                 "field that does not converge little). "
                 "Field not converged: that remaining offset passes L, and no definition on the field can be "
                 "expected to hold still under further refinement. Field converged: within L on average, so a "
                 "quantity that still moves either reads a part of the field that moved "
                 "more than the mean (an average over the whole line hides a local change: a front whose top moves "
                 "a few L against its foot beside a long surface layer that does not move) or is over-sensitive to "
                 "the field. For the near field, front_offset_m is the offset over the front face alone (the points "
                 "the inclination is fitted to, widened by L), which the inclination's rows of the convergence "
                 "table carry. The convergence table above carries each row's field_offset_m and field verdict.")
        doc.table(fields, "field_convergence", "Offsets between the share fields of successive spacings. "
                  + caption(_flat(results, fields.scene), version))
        summary = ir.convergence_summary(conv)
        if not summary.empty:
            doc.text("What converges, per scene and solver (and snapshot time): the quantities of the convergence "
                     "table that converged, and those that did not, on a converged field (a definition that reads "
                     "the field too finely, or a part of it that moved more than the mean) or on a field that moved "
                     "(the flow's).")
            doc.table(summary, "convergence_summary", "What converges. "
                      + caption(_flat(results, summary.scene), version))
    from comparisons.convergence_report import arbiter_section
    arbiter_section(doc, channel, results, version)


def _why(r: RunResult) -> str:
    """Why a run is not a current ok result: refused, stale (with both code versions) or its record's reason."""
    if r.record is None:
        return r.problem
    return r.stale or r.record.reason


def _flat(results: list[RunResult], names) -> list[RunResult]:
    names = set(names)
    return [r for r in results if r.run.scene.name in names]
