"""The report's interface sections (Jian et al. 2015, sections 4 and 5): measurements of `comparisons.interfaces`
on every run read ok, figures like the study's Figures 5-7 and 11-17, and the case-C table beside the study's
numbers. Only scenes whose name starts with sec4_ or sec5_ and that ask for the interface are drawn here.
"""
from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from comparisons.interfaces import (EQUILIBRIUM_TOLERANCE, NORMALISED_BREAK, behind_bore_velocity, equilibrium_time,
                                    grid_at, interface_speed, near_field, normalised_slopes, rows_at, shapes,
                                    uniform_state_window)
from comparisons.adapters import REGISTRY
from comparisons.adapters.swe import solution
from comparisons.results import RunResult

# Jian et al. (2015) case C (section 5): per h1 (m), the published numbers.
STUDY_C = {
    2.0: {"deficit": 0.0},
    3.0: {"u_equilibrium": 4.4, "slope_above_deg": 32.0, "slope_below_deg": 20.0},
    5.0: {"deficit": 0.033},
    6.0: {"u_equilibrium": 2.1},
    7.0: {"deficit": 0.25},
}
STUDY_EQUILIBRIUM_S = 20.0
SIMULATED = tuple(name for name, a in REGISTRY.items() if not a.reference)  # the solvers that mix the waters


def has_tables(r: RunResult, *tables: str) -> bool:
    return r.status == "ok" and all(t in r.tables for t in tables)


def near_field_rows(results: list[RunResult]) -> pd.DataFrame:
    """Section 4 at each field time: interface inclination, front, tail share of the front, surface layer."""
    rows = []
    for r in results:
        s = r.run.scene
        if not s.name.startswith("sec4_") or not has_tables(r, "interface", "field", "fronts"):
            continue
        f = r.tables["fronts"]
        for t in s.field_times:
            nf = near_field(t, r.tables["interface"], r.tables["field"], float(np.interp(t, f.t, f.x_front)),
                            s.h0, s.h1)
            rows.append({"scene": s.name, "tier": r.run.tier, "solver": r.run.solver, "h1_m": s.h1, "t_s": t,
                         "inclination_deg": nf.inclination_deg,
                         "lean": "downstream" if nf.inclination_deg < 90 else "upstream",
                         "front_x_m": nf.front_x, "tail_share_of_front": nf.tail_share_front,
                         "surface_layer_length_m": nf.layer_length, "surface_layer_thickness_m": nf.layer_thickness})
    return pd.DataFrame(rows)


def near_field_figure(scene, runs: dict[str, RunResult], rows: pd.DataFrame, frames: dict[float, dict]):
    """Particles coloured by body at each field time (SPH), or the VOF reservoir share; numbers under each."""
    times = scene.field_times
    solvers = [s for s in SIMULATED if s in runs and has_tables(runs[s], "field")]
    fig, axes = plt.subplots(len(times), len(solvers), figsize=(10 * len(solvers), 1.9 * len(times) + 0.6),
                             squeeze=False)
    x_hi = min(scene.length, float(rows.front_x_m.max()) + 0.1) if not rows.empty else scene.length
    for c, solver in enumerate(solvers):
        r = runs[solver]
        for ax, t in zip(axes[:, c], times):
            if solver == "sph" and round(t, 9) in frames:
                p = frames[round(t, 9)]
                for body, colour in ((0, "tab:blue"), (1, "tab:orange")):
                    sel = p["body"] == body
                    ax.scatter(p["x"][sel], p["y"][sel], s=0.5, c=colour, lw=0)
            else:
                g = grid_at(r.tables["field"], t)
                ax.pcolormesh(g.x, g.y, g.psi, cmap="coolwarm_r", vmin=0, vmax=1, shading="nearest")
            m = rows[(rows.solver == solver) & np.isclose(rows.t_s, t)]
            if not m.empty:
                m = m.iloc[0]
                ax.axvline(m.front_x_m, color="0.4", lw=0.6, ls=":")
                ax.set_title(f"{REGISTRY[solver].label} t = {t:g} s: interface {m.inclination_deg:.0f}° ({m.lean}), "
                             f"tail share of the front {m.tail_share_of_front:.2f}, surface layer "
                             f"{m.surface_layer_length_m * 100:.1f} cm long, "
                             f"{m.surface_layer_thickness_m * 1000:.1f} mm thick", fontsize=8, loc="left")
            ax.set_xlim(scene.gate_x - 0.15, x_hi)
            ax.set_ylim(0, 1.6 * scene.h0)
            ax.set_aspect("equal")
            ax.set_ylabel("y (m)")
        axes[-1, c].set_xlabel("x (m)")
    fig.suptitle(f"{scene.name}: reservoir water (blue) and tail water (orange)", fontsize=10)
    fig.tight_layout()
    return fig


def channel_rows(results: list[RunResult]) -> pd.DataFrame:
    """Section 5 per run: the case-C quantities (module docstring of comparisons.interfaces) and the study's."""
    rows = []
    for r in results:
        s = r.run.scene
        if not s.name.startswith("sec5_") or not has_tables(r, "interface"):
            continue
        swe = solution(s)
        found = shapes(r.tables["interface"])
        if not found:
            continue
        t = np.array([f.t for f in found])
        t_eq = equilibrium_time(t, [f.span for f in found])
        last = found[-1]
        lower, upper = normalised_slopes(last, *rows_at(r.tables["interface"], last.t))
        u = behind_bore_velocity(r.tables["velocity"], swe, s.end_time) if "velocity" in r.tables else math.nan
        study = STUDY_C.get(s.h1, {})
        rows.append({
            "scene": s.name, "tier": r.run.tier, "solver": r.run.solver, "h1_m": s.h1, "u2_swe_m_s": swe.u2,
            "u_behind_bore_m_s": u, "velocity_deficit": 1.0 - u / swe.u2, "study_deficit": study.get("deficit"),
            "interface_speed_m_s": interface_speed(found, t_eq if np.isfinite(t_eq) else t[len(t) // 2]),
            "study_u_equilibrium_m_s": study.get("u_equilibrium"),
            "slope_below_deg": last.slope_below_deg, "slope_above_deg": last.slope_above_deg,
            "study_slope_below_deg": study.get("slope_below_deg"),
            "study_slope_above_deg": study.get("slope_above_deg"),
            "equilibrium_time_s": t_eq, "study_equilibrium_time_s": STUDY_EQUILIBRIUM_S,
            "span_m": last.span, "mixing_depth_m": last.depth,
            "normalised_slope_below_0.8_deg": lower, "normalised_slope_above_0.8_deg": upper,
            "interface_minus_contact_m": last.x_mid - float(swe.contact(last.t)),
            "contact_travel_m": swe.u2 * last.t, "t_s": last.t,
        })
    return pd.DataFrame(rows).sort_values(["solver", "h1_m"], ignore_index=True) if rows else pd.DataFrame()


def _channel_runs(results: list[RunResult]) -> dict[str, list[RunResult]]:
    out: dict[str, list[RunResult]] = {}
    for r in sorted(results, key=lambda r: r.run.scene.h1):
        if r.run.scene.name.startswith("sec5_") and r.run.solver in SIMULATED and has_tables(r, "interface"):
            out.setdefault(r.run.solver, []).append(r)
    return out


def interface_history_figure(scene, runs: dict[str, RunResult]):
    """The interface at every output time relative to SWE's contact x0 + u2 t, and its span over time with
    the equilibrium time (Figures 12 and 14)."""
    swe = solution(scene)
    solvers = [s for s in SIMULATED if s in runs and has_tables(runs[s], "interface")]
    fig, axes = plt.subplots(len(solvers), 2, figsize=(11, 3.2 * len(solvers)), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for (ax, ax_s), solver in zip(axes, solvers):
        table = runs[solver].tables["interface"]
        found = shapes(table)
        for f in found:
            y, x = rows_at(table, f.t)
            ax.plot(x - float(swe.contact(f.t)), y, color=cmap(f.t / scene.end_time), lw=1)
        ax.axvline(0.0, color="tab:red", ls="--", lw=0.8, label="SWE contact x0 + u2 t")
        ax.set_xlabel("x − (x0 + u2 t) (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{REGISTRY[solver].label}: interface every output time (colour: t from 0 to "
                     f"{scene.end_time:g} s)", fontsize=9, loc="left")
        ax.legend(fontsize=7)
        t = np.array([f.t for f in found])
        span = np.array([f.span for f in found])
        t_eq = equilibrium_time(t, span)
        ax_s.plot(t, span, "o-", ms=3, color="tab:blue", label="span x_surface − x_bed")
        ax_s.plot(t, [f.depth for f in found], "s-", ms=3, color="0.4", label="mixing-zone depth")
        if np.isfinite(t_eq):
            ax_s.axvline(t_eq, color="tab:green", ls=":", label=f"equilibrium ({t_eq:g} s; span within "
                         f"{EQUILIBRIUM_TOLERANCE:.0%} of its last value)")
        ax_s.axvline(STUDY_EQUILIBRIUM_S, color="0.6", ls="--", lw=0.8, label="study: about 20 s")
        ax_s.set_xlabel("t (s)")
        ax_s.set_ylabel("m")
        ax_s.legend(fontsize=7)
    fig.suptitle(f"{scene.name}: the interface over time", fontsize=10)
    fig.tight_layout()
    return fig


def final_interfaces_figure(results: list[RunResult]):
    """Final interfaces of every h1 from their bed points (Figure 15) and normalised by span and mixing-zone
    depth (Figure 17), one row per solver."""
    by_solver = _channel_runs(results)
    fig, axes = plt.subplots(len(by_solver), 2, figsize=(11, 3.6 * len(by_solver)), squeeze=False)
    cmap = plt.get_cmap("plasma")
    for (ax, ax_n), (solver, runs) in zip(axes, by_solver.items()):
        for r in runs:
            table = r.tables["interface"]
            last = shapes(table)[-1]
            y, x = rows_at(table, last.t)
            colour = cmap(r.run.scene.h1 / r.run.scene.h0)
            ax.plot(x - last.x_bed, y, color=colour, label=f"h1 = {r.run.scene.h1:g} m")
            ax_n.plot(*last.normalised(y, x), color=colour, label=f"h1 = {r.run.scene.h1:g} m")
        ax_n.plot([0, 1], [0, 1], color="0.5", ls="--", lw=0.8, label="45° (the study's overall slope)")
        ax_n.axhline(NORMALISED_BREAK, color="0.8", lw=0.6)
        ax.set_xlabel("x − x_bed (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{REGISTRY[solver].label}: interfaces at the last output time", fontsize=9, loc="left")
        ax_n.set_xlabel("(x − x_bed) / span")
        ax_n.set_ylabel("(y − y_bed) / mixing-zone depth")
        ax_n.set_title(f"{REGISTRY[solver].label}: normalised", fontsize=9, loc="left")
        ax.legend(fontsize=7)
        ax_n.legend(fontsize=7)
    fig.tight_layout()
    return fig


def velocity_depth_figure(results: list[RunResult]):
    """Horizontal velocity over the depth at the last field time, in the middle of SWE's uniform state, with
    its depth average and Stoker's u2 (Figure 11), one panel per h1."""
    runs = [r for rs in _channel_runs(results).values() for r in rs if "field" in r.tables]
    depths = sorted({r.run.scene.h1 for r in runs})
    if not depths:
        return None
    fig, axes = plt.subplots(1, len(depths), figsize=(2.6 * len(depths) + 0.5, 3.6), squeeze=False, sharey=True)
    for ax, h1 in zip(axes[0], depths):
        for r in (r for r in runs if r.run.scene.h1 == h1):
            s = r.run.scene
            swe = solution(s)
            t = s.field_times[-1]
            g = grid_at(r.tables["field"], t)
            x_s = float(np.mean(uniform_state_window(swe, t)))
            col = int(np.argmin(np.abs(g.x - x_s)))
            u = g.u[:, col]
            wet = np.isfinite(u)
            ax.plot(u[wet], g.y[wet], REGISTRY[r.run.solver].line_style, color=REGISTRY[r.run.solver].colour,
                    label=f"{REGISTRY[r.run.solver].label} (mean {np.mean(u[wet]):.2f})")
            ax.axvline(swe.u2, color="tab:red", ls=":", lw=1)
        ax.set_title(f"h1 = {h1:g} m, t = {t:g} s, x = {x_s:.0f} m", fontsize=8)
        ax.set_xlabel("u (m/s); red: Stoker u2")
        ax.legend(fontsize=6)
    axes[0, 0].set_ylabel("y (m)")
    fig.tight_layout()
    return fig


def mixing_velocity_figure(results: list[RunResult]):
    """Velocity vectors around the interface at the first field time (Figure 16), reservoir share shaded."""
    runs = [r for rs in _channel_runs(results).values() for r in rs if "field" in r.tables]
    if not runs:
        return None
    fig, axes = plt.subplots(len(runs), 1, figsize=(10, 1.9 * len(runs) + 0.4), squeeze=False)
    for ax, r in zip(axes[:, 0], runs):
        s = r.run.scene
        t = s.field_times[0]
        swe = solution(s)
        x_c = float(swe.contact(t))
        g = grid_at(r.tables["field"], t)
        cols = (g.x > x_c - 40) & (g.x < x_c + 40)
        ax.pcolormesh(g.x[cols], g.y, g.psi[:, cols], cmap="coolwarm_r", vmin=0, vmax=1, shading="nearest")
        X, Y = np.meshgrid(g.x[cols], g.y)
        step = max(1, int(np.ceil(cols.sum() / 40)))
        ax.quiver(X[:, ::step], Y[:, ::step], g.u[:, cols][:, ::step], g.v[:, cols][:, ::step], scale=150, width=0.002)
        ax.axvline(x_c, color="tab:red", ls="--", lw=0.8)
        ax.set_title(f"{REGISTRY[r.run.solver].label}, h1 = {s.h1:g} m, t = {t:g} s (red: SWE contact)", fontsize=8,
                     loc="left")
        ax.set_ylim(0, s.h0)
        ax.set_ylabel("y (m)")
    axes[-1, 0].set_xlabel("x (m)")
    fig.tight_layout()
    return fig
