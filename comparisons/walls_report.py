"""The report's wall sections (issue 21): the two SPH wall models side by side, and the wall pressure against
Buchner (2002).

Per SPH run read ok: its wall model (`sph.walls`), the back-wall stack (the highest particle within 2 dr of the
back wall against the run's own free surface 4 dr from it, at each figure time), the closest approach of a
particle to a wall over the run, the energy it gained, its front error and its cost per particle-step. Per run
with probes (every solver): the impact time, the first peak and the post-impact mean of the first probe's
filtered pressure (`comparisons.metrics.filtered_pressure`), beside the experiment's.
"""
from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from comparisons.adapters import REGISTRY
from comparisons.experiments import EXPERIMENTS, WATER_DENSITY, front_data, pressure_data
from comparisons.metrics import IMPACT_LEVEL, filtered_pressure, impact_time, window_mean
from comparisons.results import RunResult

STACK_REACH = 2.0  # dr: particles this close to the back wall belong to the stack
SURFACE_AT = 4.0   # dr from the back wall: where the run's free surface is read, "a few centimetres" away
PEAK_SPAN = 1.0    # sqrt(H/g) after the impact: where the first peak is sought
DATA_T = (1.0, 3.0)  # T = t sqrt(2 g / a): the span of the dry-bed front data the models are compared over


def front_data_error(r: RunResult) -> float:
    """Mean of |x_run - x_data| / x_data over the experiment's front points with T in DATA_T (x from the back
    wall, x_run interpolated at the data's times); NaN without front data."""
    s = r.run.scene
    if not s.front_experiment or "fronts" not in r.tables:
        return float("nan")
    t, x = front_data(s.experiment, s.gate_x, s.g)
    T = t * math.sqrt(EXPERIMENTS[s.experiment].time_factor * s.g / s.gate_x)
    sel = (T >= DATA_T[0]) & (T <= DATA_T[1]) & (t <= r.tables["fronts"].t.max())
    if not sel.any():
        return float("nan")
    f = r.tables["fronts"].sort_values("t")
    return float(np.mean(np.abs(np.interp(t[sel], f.t, f.x_front) / x[sel] - 1)))


def wall_model(r: RunResult) -> str:
    """The SPH run's wall model (its recorded sph.walls; runs recorded before the key had Lennard-Jones walls)."""
    return r.record.parameters.get("walls", "lennard-jones") if r.record else ""


def label(r: RunResult) -> str:
    """A run's name in the wall figures: the solver, and for SPH its wall model."""
    return f"SPH, {wall_model(r)} walls" if r.run.solver == "sph" else REGISTRY[r.run.solver].label


def back_wall_stack(r: RunResult, frames: dict[float, dict]) -> list[dict]:
    """At each figure time of an SPH run: the highest particle within STACK_REACH dr of the back wall and the
    run's own surface SURFACE_AT dr from it (profiles.csv), both in m."""
    dr = r.resolution
    out = []
    profiles = r.tables.get("profiles")
    for t, f in sorted(frames.items()):
        near = f["x"] < STACK_REACH * dr
        if not near.any() or profiles is None:
            continue
        p = profiles[np.isclose(profiles.t, t, rtol=0, atol=1e-9)].sort_values("x")
        if p.empty:
            continue
        out.append({"t_s": t, "stack_top_m": float(f["y"][near].max()),
                    "surface_m": float(np.interp(SURFACE_AT * dr, p.x, p.eta))})
    return out


def sph_rows(results: list[RunResult], frames_of) -> pd.DataFrame:
    """One row per SPH run read ok: wall model, back-wall stack (largest excess over the figure times, and at the
    last), closest approach to a wall, energy rise, front errors (and the VOF run's of the same spacing), cost per
    particle-step."""
    rows = []
    def key(r):  # scene and H / spacing (a VOF mesh fits the tank with cells near the asked size)
        return r.run.scene.name, round(r.run.scene.h0 / r.resolution)
    vof = {key(r): r for r in results if r.run.solver == "openfoam" and r.status == "ok"}
    for r in results:
        if r.run.solver != "sph" or r.status != "ok":
            continue
        beside, record = vof.get(key(r)), r.record
        assert record is not None  # read ok
        stack = back_wall_stack(r, frames_of(r))
        excess = [(s["stack_top_m"] - s["surface_m"]) / r.run.scene.h0 for s in stack]
        stability = getattr(r.notes, "stability", {})
        e = r.errors
        rows.append({
            "scene": r.run.scene.name, "tier": r.run.tier, "walls": wall_model(r), "dr_m": r.resolution,
            "stack_excess_max_h0": max(excess) if excess else np.nan,
            "stack_excess_last_h0": excess[-1] if excess else np.nan,
            "stack_top_last_m": stack[-1]["stack_top_m"] if stack else np.nan,
            "surface_last_m": stack[-1]["surface_m"] if stack else np.nan,
            "min_wall_gap_dr": stability.get("min_wall_gap_over_dr", np.nan),
            "energy_rise": stability.get("energy_rise", np.nan),
            "front_speed_rel_error": e.front_speed_rel_error if e else np.nan,
            "front_position_error": e.front_position_error if e else np.nan,
            "front_data_error_T1_3": front_data_error(r),
            "vof_front_data_error_T1_3": front_data_error(beside) if beside else np.nan,
            "us_per_particle_step": 1e6 * record.cpu_s / (record.steps * record.dof)
            if record.steps and record.dof else np.nan,
            "cpu_s": record.cpu_s, "machine": record.machine.get("cpu", ""),
        })
    return pd.DataFrame(rows)


def pressure_numbers(t, p, scene) -> dict:
    """Impact time, first peak and post-impact mean of a pressure history, in the experiment's units
    (T = t sqrt(g/H), P / (rho g H), H = h0)."""
    unit_t, unit_p = math.sqrt(scene.h0 / scene.g), WATER_DENSITY * scene.g * scene.h0
    t, p = np.asarray(t, float), np.asarray(p, float)
    t_hit = impact_time(t, p, IMPACT_LEVEL * unit_p)
    span = (t >= t_hit) & (t <= t_hit + PEAK_SPAN * unit_t) if math.isfinite(t_hit) else np.zeros(t.size, bool)
    return {"impact_T": t_hit / unit_t, "first_peak": float(np.nanmax(p[span])) / unit_p if span.any() else np.nan,
            "post_impact_mean": window_mean(t, p, scene.pressure_window) / unit_p}


def pressure_rows(results: list[RunResult]) -> pd.DataFrame:
    """One row per run with a pressure table on a scene with a pressure experiment, and one per such scene for
    the experiment itself; simulated histories filtered as the checks filter them."""
    rows, seen = [], set()
    for r in results:
        s = r.run.scene
        if r.status != "ok" or "pressure" not in r.tables or not s.pressure_window:
            continue
        if s.name not in seen:
            seen.add(s.name)
            rows.append({"scene": s.name, "tier": "", "run": f"experiment ({s.experiment})", "spacing_m": np.nan,
                         **pressure_numbers(*pressure_data(s.experiment, s.h0, s.g), s)})
        first = r.tables["pressure"][r.tables["pressure"].probe == 0].sort_values("t")
        e = r.errors
        rows.append({"scene": s.name, "tier": r.run.tier, "run": label(r), "spacing_m": r.resolution,
                     **pressure_numbers(first.t, filtered_pressure(first.t, first.p, s.h0, s.g), s),
                     "impact_time_rel_error": e.impact_time_rel_error if e else np.nan,
                     "pressure_mean_rel_error": e.pressure_mean_rel_error if e else np.nan})
    return pd.DataFrame(rows)


def pressure_figure(scene, runs: list[RunResult]):
    """P / (rho g H) on the first probe against T = t sqrt(g/H): the experiment's points, and each run's history
    raw (thin) and filtered (thick), one panel per spacing (as H / spacing, rounded: a VOF mesh fits the tank
    with cells near the asked size)."""
    per_h = sorted({round(scene.h0 / r.resolution) for r in runs}, reverse=True)
    fig, axes = plt.subplots(len(per_h), 1, figsize=(9, 3.2 * len(per_h)), squeeze=False, sharex=True)
    unit_t, unit_p = math.sqrt(scene.h0 / scene.g), WATER_DENSITY * scene.g * scene.h0
    t_exp, p_exp = pressure_data(scene.experiment, scene.h0, scene.g)
    colours = {"lennard-jones": "tab:blue", "particles": "tab:purple"}
    for ax, n in zip(axes[:, 0], per_h):
        ax.plot(t_exp / unit_t, p_exp / unit_p, "^", color="tab:green", ms=4, label="experiment (Buchner 2002)")
        for r in (r for r in runs if round(scene.h0 / r.resolution) == n):
            first = r.tables["pressure"][r.tables["pressure"].probe == 0].sort_values("t")
            colour = colours.get(wall_model(r), "tab:blue") if r.run.solver == "sph" else REGISTRY[r.run.solver].colour
            ax.plot(first.t / unit_t, first.p / unit_p, "-", color=colour, lw=0.4, alpha=0.5)
            ax.plot(first.t / unit_t, filtered_pressure(first.t, first.p, scene.h0, scene.g) / unit_p, "-",
                    color=colour, lw=1.6, label=label(r))
        ax.axvspan(*(np.array(scene.pressure_window) / unit_t), color="0.92", label="post-impact window")
        ax.axhline(IMPACT_LEVEL, color="0.6", lw=0.6, ls=":")
        ax.set_ylim(-0.5, 1.6)
        ax.set_ylabel("P / (ρ g H)")
        ax.set_title(f"spacing H/{n} ({scene.h0 / n:.3g} m)", fontsize=9, loc="left")
        ax.legend(fontsize=7, ncol=3, loc="upper left")
    axes[-1, 0].set_xlabel("T = t √(g/H)")
    fig.suptitle(f"{scene.name}: pressure on the far wall at {scene.probes[0][1] / scene.h0:.2g} H")
    fig.tight_layout()
    return fig


def stack_figure(results: list[RunResult], frames_of):
    """The back-wall stack over time: highest particle within 2 dr of the back wall minus the surface 4 dr from
    it, over h0, per scene, spacing and wall model."""
    sph = [r for r in results if r.run.solver == "sph" and r.status == "ok"]
    scenes = sorted({r.run.scene.name for r in sph})
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.4), squeeze=False)
    for ax, name in zip(axes[0], scenes):
        for r in (r for r in sph if r.run.scene.name == name):
            stack = back_wall_stack(r, frames_of(r))
            if not stack:
                continue
            style = "-" if wall_model(r) == "particles" else "--"
            ax.plot([s["t_s"] for s in stack], [(s["stack_top_m"] - s["surface_m"]) / r.run.scene.h0 for s in stack],
                    style, marker="o", ms=3, label=f"{wall_model(r)}, dr = {r.resolution:.3g} m")
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("(stack top − surface) / h0")
    fig.tight_layout()
    return fig
