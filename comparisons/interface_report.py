"""The report's interface sections (Jian et al. 2015, sections 4 and 5): the measurements of
`comparisons.interfaces` on every run read ok, all from its reservoir-share field (share.csv), with the
psi = 0.5 lines of that field drawn in the figures (like the study's Figures 5-7 and 11-17), the case-C table
beside the study's numbers, and the measurement's own convergence across spacings. Only scenes whose name starts
with sec4_ or sec5_ and that ask for the interface are drawn here.
"""
from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from comparisons.interfaces import (BANDS, EQUILIBRIUM_TOLERANCE, MEAN_FROM, NORMALISED_TOP, behind_bore_velocity,
                                    contact_position, contact_speed, equilibrium_time, equivalent_line,
                                    equivalent_shape, field_offset, front_face, grid_at, interface_line,
                                    interface_speed, mean_field, near_field, share_at,
                                    shear_layer, smoothed, surface_lag, uniform_state_window)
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
# The largest change between the two finest spacings that leaves a quantity converged: 5 deg in a slope (less
# than the study's 12 deg between its slopes above and below mid-depth), 5 % in a length, speed or share.
CONVERGED_DEG = 5.0
CONVERGED_REL = 0.05
# Quantities whose converged value may be near zero, where a share of it bounds nothing: an absolute bound.
CONVERGED_ABS = {"velocity_deficit": (0.01, "a third of the study's smallest deficit, 3.3 % at h1 = 5 m"),
                 "surface_lag_m_s": (0.05, "about 1 % of u2 at h1 = 3 m: the surface water moves 2.5 m against the "
                                     "column in 50 s, five times the field's smoothing length")}
# Lengths measured on the field: a change below its smoothing length L is below what the field resolves, so their
# bound is CONVERGED_REL of the value or L, whichever is larger.
FIELD_LENGTHS = {"span_m", "equivalent_span_m", "mean_span_m", "mixing_depth_m", "top_excess_m", "mean_top_excess_m",
                 "surface_layer_length_m", "surface_layer_thickness_m", "shear_span_m", "shear_centre_m",
                 "shear_thickness_m"}


def has_tables(r: RunResult, *tables: str) -> bool:
    return r.status == "ok" and all(t in r.tables for t in tables)


def near_field_rows(results: list[RunResult]) -> pd.DataFrame:
    """Section 4 at each field time: interface inclination, the bore and the plunging front, the tail share of the
    plunging front, the surface layer."""
    rows = []
    for r in results:
        s = r.run.scene
        if not s.name.startswith("sec4_") or not has_tables(r, "share", "fronts"):
            continue
        f = r.tables["fronts"]
        for t in s.field_times:
            g = share_at(r.tables["share"], t)
            if g is None:
                continue
            nf = near_field(t, g, float(np.interp(t, f.t, f.x_front)), s.h0, s.h1)
            rows.append({"scene": s.name, "tier": r.run.tier, "solver": r.run.solver, "h1_m": s.h1, "t_s": t,
                         "spacing_m": r.resolution, "smoothing_m": g.smoothing,
                         "inclination_deg": nf.inclination_deg,
                         "lean": "downstream" if nf.inclination_deg < 90 else "upstream",
                         "front_x_m": nf.front_x, "plunging_front_x_m": nf.plunging_front_x,
                         "tail_share_of_front": nf.tail_share_front,
                         "surface_layer_length_m": nf.layer_length, "surface_layer_thickness_m": nf.layer_thickness})
    return pd.DataFrame(rows)


def _draw_line(ax, r: RunResult, t: float, **style) -> None:
    """The psi = 0.5 line of the run's share field at time t (the interface the numbers are taken from)."""
    g = share_at(r.tables["share"], t) if "share" in r.tables else None
    line = interface_line(g) if g is not None else None
    if line is not None:
        ax.plot(line[0], line[1], **style)


def near_field_figure(scene, runs: dict[str, RunResult], rows: pd.DataFrame, frames: dict[float, dict]):
    """Particles coloured by body at each field time (SPH), or the VOF reservoir share; numbers under each."""
    times = scene.field_times
    solvers = [s for s in SIMULATED if s in runs and has_tables(runs[s], "share")]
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
                g = share_at(r.tables["share"], t)
                if g is not None:
                    ax.pcolormesh(g.x, g.y, np.where(g.wet, g.psi, np.nan), cmap="coolwarm_r", vmin=0, vmax=1,
                                  shading="nearest")
            _draw_line(ax, r, t, color="k", lw=0.8)
            m = rows[(rows.solver == solver) & np.isclose(rows.t_s, t)]
            if not m.empty:
                m = m.iloc[0]
                ax.axvline(m.front_x_m, color="0.4", lw=0.6, ls=":")
                ax.axvline(m.plunging_front_x_m, color="k", lw=0.6, ls="--")
                ax.set_title(f"{REGISTRY[solver].label} t = {t:g} s: interface {m.inclination_deg:.0f}° ({m.lean}), "
                             f"tail share of the plunging front {m.tail_share_of_front:.2f}, surface layer "
                             f"{m.surface_layer_length_m * 100:.1f} cm long, "
                             f"{m.surface_layer_thickness_m * 1000:.1f} mm thick", fontsize=8, loc="left")
            ax.set_xlim(scene.gate_x - 0.15, x_hi)
            ax.set_ylim(0, 1.6 * scene.h0)
            ax.set_aspect("equal")
            ax.set_ylabel("y (m)")
        axes[-1, c].set_xlabel("x (m)")
    fig.suptitle(f"{scene.name}: reservoir water (blue) and tail water (orange); black: the psi = 0.5 line of the "
                 "share field the numbers are measured on; dashed: the plunging front, dotted: the bore", fontsize=10)
    fig.tight_layout()
    return fig


def channel_rows(results: list[RunResult]) -> pd.DataFrame:
    """Section 5 per run: the case-C quantities (module docstring of comparisons.interfaces) and the study's."""
    rows = []
    for r in results:
        s = r.run.scene
        if not s.name.startswith("sec5_") or not has_tables(r, "share"):
            continue
        swe = solution(s)
        found = r.interface_shapes
        if len(found) < 2:
            continue
        t = np.array([f.t for f in found])
        t_eq = equilibrium_time(t, [f.span for f in found])
        last = found[-1]
        eq = equivalent_shape(last.t, share_at(r.tables["share"], last.t), s.interface_bed_height)
        mean = r.mean_interface
        layer = shear_layer(mean) if mean else None
        u = behind_bore_velocity(r.tables["velocity"], swe, s.end_time) if "velocity" in r.tables else math.nan
        study = STUDY_C.get(s.h1, {})
        rows.append({
            "scene": s.name, "tier": r.run.tier, "solver": r.run.solver, "h1_m": s.h1, "spacing_m": r.resolution,
            "smoothing_m": last.smoothing,
            "u2_swe_m_s": swe.u2, "u_behind_bore_m_s": u, "velocity_deficit": 1.0 - u / swe.u2,
            "study_deficit": study.get("deficit"),
            "surface_lag_m_s": surface_lag(r.tables["field"], swe, s.end_time) if "field" in r.tables else math.nan,
            "interface_speed_m_s": interface_speed(found, t_eq), "study_u_equilibrium_m_s": study.get("u_equilibrium"),
            "contact_speed_m_s": contact_speed(found, s.window),
            "slope_below_deg": last.slope_below_deg, "slope_above_deg": last.slope_above_deg,
            "study_slope_below_deg": study.get("slope_below_deg"),
            "study_slope_above_deg": study.get("slope_above_deg"),
            "equilibrium_time_s": t_eq, "study_equilibrium_time_s": STUDY_EQUILIBRIUM_S,
            "output_interval_s": float(np.median(np.diff(t))),
            "span_m": last.span, "mixing_depth_m": last.depth, "span_per_h1": last.span / s.h1,
            "normalised_slope_deg": last.normalised_slope_deg, "top_excess_m": last.top_excess_m,
            **{f"equivalent_{c}": getattr(eq, a) if eq else math.nan for c, a in EQUIVALENT.items()},
            **{f"mean_{c}": getattr(mean, a) if mean else math.nan for c, a in MEAN.items()},
            **{f"shear_{c}": getattr(layer, a) if layer else math.nan for c, a in SHEAR.items()},
            "contact_minus_swe_m": last.contact_x - float(swe.contact(last.t)),
            "contact_travel_m": swe.u2 * last.t, "t_s": last.t,
            "end_walls_change_m": end_walls_change(r.tables["profiles"], s) if "profiles" in r.tables else math.nan,
        })
    return pd.DataFrame(rows).sort_values(["solver", "h1_m", "spacing_m"], ignore_index=True) if rows else pd.DataFrame()


def end_walls_change(profiles: pd.DataFrame, scene) -> float:
    """The largest change of the free surface at the two end walls over the run (the profile's first and last
    sample against h0 and h1): zero while no wave has reached them, the check that a channel is long enough (a
    shortened one gives the long one's flow)."""
    out = 0.0
    for _, p in profiles.groupby("t"):
        p = p.sort_values("x")
        out = max(out, abs(float(p.eta.iloc[0]) - scene.h0), abs(float(p.eta.iloc[-1]) - scene.h1))
    return out


# The equivalent interface's quantities (interfaces.equivalent_line) in columns equivalent_<column> beside the
# traced line's: column -> Shape attribute.
EQUIVALENT = {"slope_below_deg": "slope_below_deg", "slope_above_deg": "slope_above_deg",
              "normalised_slope_deg": "normalised_slope_deg", "span_m": "span"}
# The quantities of the convergence table, by column; a column named *_deg is an angle (compared absolutely), the
# others are compared relatively. The equivalent and the mean interface's (interfaces.mean_equivalent_shape, in
# columns mean_<column>: the same, the whole-line slope and the top's lean) follow the traced line's.
CONVERGENCE = ("slope_below_deg", "slope_above_deg", "normalised_slope_deg", "top_excess_m", "span_m",
               "mixing_depth_m", "equilibrium_time_s", "interface_speed_m_s", "contact_speed_m_s", "velocity_deficit",
               "surface_lag_m_s",
               "inclination_deg", "tail_share_of_front", "surface_layer_length_m", "surface_layer_thickness_m")
MEAN = {**EQUIVALENT, "slope_whole_deg": "slope_whole_deg", "top_excess_m": "top_excess_m"}
# The mean interface's shear-layer fit (interfaces.shear_layer), in columns shear_<column>; its residual is shown,
# not checked for convergence.
SHEAR = {"span_m": "span", "centre_m": "centre_y", "thickness_m": "thickness", "slope_deg": "slope_deg",
         "rms_m": "rms"}
CONVERGENCE += (tuple(f"equivalent_{c}" for c in EQUIVALENT) + tuple(f"mean_{c}" for c in MEAN)
                + tuple(f"shear_{c}" for c in SHEAR if c != "rms_m"))


def converged_bound(quantity: str, value: float, smoothing: float = 0.0, interval: float = 0.0) -> float:
    """The largest change of a quantity about `value` that still counts as converged (or as agreeing): CONVERGED_DEG
    for an angle, CONVERGED_ABS for a quantity near zero, CONVERGED_REL of the value otherwise, at least the field's
    smoothing length for FIELD_LENGTHS and, for the equilibrium time, the output `interval` it is read at."""
    if quantity.endswith("_deg"):
        return CONVERGED_DEG
    if quantity in CONVERGED_ABS:
        return CONVERGED_ABS[quantity][0]
    floor = smoothing if quantity in FIELD_LENGTHS else interval if quantity == "equilibrium_time_s" else 0.0
    return max(CONVERGED_REL * abs(value), floor)


def convergence_rows(channel: pd.DataFrame, near: pd.DataFrame) -> pd.DataFrame:
    """Every quantity of every scene, solver (and snapshot time) measured at two or more spacings on fields of
    the same smoothing length as the finest run's (a run coarser than the scene's L is smoothed at its own
    spacing: another field, left out): its values from the finest spacing down, their spread, the change between
    the two finest and whether that change is within CONVERGED_DEG (angles), CONVERGED_ABS (quantities near zero)
    or CONVERGED_REL (the rest) of the finest value, at least the smoothing length for FIELD_LENGTHS and the
    output interval for the equilibrium time (`converged_bound`)."""
    rows = []
    for table, keys in ((channel, ["scene", "solver"]), (near, ["scene", "solver", "t_s"])):
        if table.empty:
            continue
        for key, group in table.groupby(keys):
            group = group.sort_values("spacing_m")
            group = group[np.isclose(group.smoothing_m, group.smoothing_m.iloc[0])]
            if group.spacing_m.nunique() < 2:
                continue
            for quantity in CONVERGENCE:
                if quantity not in group:
                    continue
                v = group[quantity].to_numpy(float)
                change = abs(v[1] - v[0])
                interval = float(group.output_interval_s.max()) if "output_interval_s" in group else 0.0
                bound = converged_bound(quantity, v[0], float(group.smoothing_m.iloc[0]), interval)
                verdict = ("converged" if change <= bound else "not converged") if np.isfinite(change) else "no value"
                rows.append({**dict(zip(keys, key if isinstance(key, tuple) else (key,))), "quantity": quantity,
                             "spacings_m": ", ".join(f"{d:g}" for d in group.spacing_m),
                             "smoothing_m": ", ".join(f"{d:g}" for d in group.smoothing_m),
                             "values": ", ".join(f"{x:.4g}" for x in v), "spread": float(np.ptp(v)),
                             "finest_two_change": change, "bound": bound, "verdict": verdict})
    return pd.DataFrame(rows)


def field_rows(results: list[RunResult]) -> pd.DataFrame:
    """The fields' own convergence (comparisons.interfaces.field_offset): per scene, solver and field, the offset
    of each run's field from the next finer run's, finest pair first, over the runs at the finest run's smoothing
    length; 'field converged' when what the finest pair's offset leaves at the finest spacing (`remaining_offset`,
    first order) is within that length L (the field resolves no less).
    The fields: the near field's at each snapshot time, where they lie; section 5's at its last output time, in the
    contacts' frame ('instant'), and its mean field over the mean interface's output times ('mean'). For the near
    field also the finest pair's offset over the front face alone (`front_face`'s points widened by L: the part the
    inclination reads)."""
    runs: dict[tuple[str, str], list[RunResult]] = {}
    for r in results:
        name = r.run.scene.name
        if r.run.solver in SIMULATED and name.startswith(("sec4_", "sec5_")) and has_tables(r, "share"):
            runs.setdefault((name, r.run.solver), []).append(r)
    rows = []
    for (name, solver), group in sorted(runs.items()):
        group = sorted(group, key=lambda r: r.resolution)
        if name.startswith("sec4_"):
            fields = [("instant", t, lambda r, t=t: share_at(r.tables["share"], t))
                      for t in group[0].run.scene.field_times]
        else:
            t_last = float(group[0].tables["share"].t.max())
            fields = [("instant", t_last, lambda r: share_at(r.tables["share"], t_last)),
                      ("mean", math.nan, lambda r: mean_field(r.tables["share"], MEAN_FROM * t_last))]
        for kind, t, field in fields:
            grids = [(r.resolution, g) for r in group if (g := field(r)) is not None]
            grids = [(d, g) for d, g in grids if math.isclose(g.smoothing, grids[0][1].smoothing, rel_tol=1e-6)]
            if len(grids) < 2:
                continue
            contacts = kind == "instant" and name.startswith("sec5_")
            offsets = [field_offset(fine, coarse, (contact_position(fine) - contact_position(coarse)) * contacts)
                       for (_, fine), (_, coarse) in zip(grids, grids[1:])]
            L = grids[0][1].smoothing
            face = front_face(grids[0][1]) if name.startswith("sec4_") else None
            front = math.nan if face is None or face[0].size == 0 else field_offset(
                grids[0][1], grids[1][1], 0.0, (face[0].min() - L, face[0].max() + L, face[1].min() - L,
                                                face[1].max() + L))
            left, front_left = (remaining_offset(o, grids[0][0], grids[1][0]) for o in (offsets[0], front))
            rows.append({"scene": name, "solver": solver, "field_of": kind, "t_s": t,
                         "spacings_m": ", ".join(f"{d:g}" for d, _ in grids), "smoothing_m": L,
                         "offsets_m": ", ".join(f"{o:.3g}" for o in offsets), "finest_offset_m": offsets[0],
                         "remaining_offset_m": left, "field": _field_verdict(left, L), "front_offset_m": front,
                         "front_remaining_m": front_left, "front": _field_verdict(front_left, L)})
    return pd.DataFrame(rows)


def remaining_offset(offset: float, fine: float, coarse: float) -> float:
    """How far the field at the finer spacing `fine` may still lie from the converged one, from the offset
    between it and the field at `coarse`: for a field that moves as C h (first order, Richardson), the pair's
    offset is C (coarse - fine) and what is left at `fine` is C fine = offset fine / (coarse - fine). A pair half
    as fine counts its offset once; one of ratio 1.25 four times (its small step moves the field little whether
    or not it converges)."""
    return offset * fine / (coarse - fine)


def _field_verdict(offset: float, L: float) -> str:
    return "–" if not np.isfinite(offset) else "field converged" if offset <= L else "field not converged"


def with_fields(conv: pd.DataFrame, fields: pd.DataFrame) -> pd.DataFrame:
    """The convergence table with each row's field offset and verdict beside it (field_rows): the near field's
    at the row's time (over the front face for the inclination); section 5's mean field for the mean and
    shear-layer quantities, its last output time's for the others."""
    if conv.empty or fields.empty:
        return conv
    near = fields.scene.str.startswith("sec4_")
    by_time = {(r.scene, r.solver, r.t_s): r for r in fields[near].itertuples()}
    by_kind = {(r.scene, r.solver, r.field_of): r for r in fields[~near].itertuples()}
    found = [by_time.get((c.scene, c.solver, c.t_s)) if c.scene.startswith("sec4_") else
             by_kind.get((c.scene, c.solver, "mean" if c.quantity.startswith(("mean_", "shear_")) else "instant"))
             for c in conv.itertuples()]
    front = [c.quantity == "inclination_deg" and f is not None for c, f in zip(conv.itertuples(), found)]
    pairs = list(zip(found, front))
    return conv.assign(field_offset_m=[(f.front_offset_m if on else f.finest_offset_m) if f else math.nan
                                       for f, on in pairs],
                       field_remaining_m=[(f.front_remaining_m if on else f.remaining_offset_m) if f else math.nan
                                          for f, on in pairs],
                       field=[(f.front if on else f.field) if f else "–" for f, on in pairs])


def convergence_summary(conv: pd.DataFrame) -> pd.DataFrame:
    """Per scene, solver (and the near field's time) of the convergence table with field verdicts (`with_fields`):
    how many quantities converged, and the ones that did not, split by their field's verdict: on a converged field
    a definition to fix or a part that moved more than the mean, on one that did not the flow's."""
    if conv.empty or "field" not in conv:
        return pd.DataFrame()
    rows = []
    conv = conv if "t_s" in conv else conv.assign(t_s=math.nan)
    for key, g in conv.groupby(["scene", "solver", "t_s"], dropna=False, sort=False):
        moved = g[g.verdict == "not converged"]
        on = moved.field == "field converged"
        rows.append({"scene": key[0], "solver": key[1], "t_s": key[2], "quantities": len(g),
                     "converged": int((g.verdict == "converged").sum()),
                     "not_converged_on_a_converged_field": ", ".join(moved.quantity[on]) or "–",
                     "not_converged_on_a_field_that_moved": ", ".join(moved.quantity[~on]) or "–"})
    return pd.DataFrame(rows)


def _channel_runs(results: list[RunResult]) -> dict[str, list[RunResult]]:
    """Per simulating solver, its finest run of each section-5 scene with a share field, by h1."""
    finest: dict[tuple[str, str], RunResult] = {}
    for r in results:
        if r.run.scene.name.startswith("sec5_") and r.run.solver in SIMULATED and has_tables(r, "share"):
            key = (r.run.solver, r.run.scene.name)
            if key not in finest or r.resolution < finest[key].resolution:
                finest[key] = r
    out: dict[str, list[RunResult]] = {}
    for (solver, _), r in sorted(finest.items(), key=lambda kv: kv[1].run.scene.h1):
        out.setdefault(solver, []).append(r)
    return out


def interface_history_figure(scene, runs: dict[str, RunResult]):
    """The interface (psi = 0.5 line) at every output time relative to SWE's contact x0 + u2 t, and its span
    over time, raw and smoothed, with the equilibrium time (Figures 12 and 14)."""
    swe = solution(scene)
    solvers = [s for s in SIMULATED if s in runs and has_tables(runs[s], "share")]
    fig, axes = plt.subplots(len(solvers), 2, figsize=(11, 3.2 * len(solvers)), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for (ax, ax_s), solver in zip(axes, solvers):
        found = runs[solver].interface_shapes
        for f in found:
            ax.plot(f.line_x - float(swe.contact(f.t)), f.line_y, color=cmap(f.t / scene.end_time), lw=1)
        ax.axvline(0.0, color="tab:red", ls="--", lw=0.8, label="SWE contact x0 + u2 t")
        ax.set_xlabel("x − (x0 + u2 t) (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{REGISTRY[solver].label}: interface every output time (colour: t from 0 to "
                     f"{scene.end_time:g} s)", fontsize=9, loc="left")
        ax.legend(fontsize=7)
        if not found:
            continue
        t = np.array([f.t for f in found])
        span = np.array([f.span for f in found])
        t_eq = equilibrium_time(t, span)
        ax_s.plot(t, span, "o", ms=3, color="tab:blue", label="span x_surface − x_bed")
        ax_s.plot(t, smoothed(span), "-", color="tab:blue", lw=1, label="smoothed")
        ax_s.plot(t, [f.depth for f in found], "s-", ms=3, color="0.4", label="mixing-zone depth")
        if np.isfinite(t_eq):
            ax_s.axvline(t_eq, color="tab:green", ls=":", label=f"equilibrium ({t_eq:g} s; smoothed span within "
                         f"{EQUILIBRIUM_TOLERANCE:.0%} of its settled value)")
        ax_s.axvline(STUDY_EQUILIBRIUM_S, color="0.6", ls="--", lw=0.8, label="study: about 20 s")
        ax_s.set_xlabel("t (s)")
        ax_s.set_ylabel("m")
        ax_s.legend(fontsize=7)
    fig.suptitle(f"{scene.name}: the interface over time", fontsize=10)
    fig.tight_layout()
    return fig


def mean_interfaces_figure(results: list[RunResult]):
    """The mean interface (interfaces.mean_equivalent_shape) of every section-5 run in the contact's frame, one panel
    per scene and solver, every spacing in one panel with its shear-layer fit dashed: where the spacings' lines lie
    on one another, the shape has converged; None without such a run."""
    panels: dict[tuple[str, str], list[tuple[RunResult, object, object]]] = {}
    for r in results:
        s = r.run.scene
        if not s.name.startswith("sec5_") or r.run.solver not in SIMULATED or not has_tables(r, "share"):
            continue
        if r.mean_interface is not None:
            panels.setdefault((s.name, r.run.solver), []).append((r, r.mean_interface, shear_layer(r.mean_interface)))
    if not panels:
        return None
    scenes = sorted({k[0] for k in panels})
    solvers = [s for s in SIMULATED if any(k[1] == s for k in panels)]
    fig, axes = plt.subplots(len(scenes), len(solvers), figsize=(5.5 * len(solvers), 3.6 * len(scenes)),
                             squeeze=False)
    cmap = plt.get_cmap("viridis")
    for (name, solver), found in panels.items():
        ax = axes[scenes.index(name), solvers.index(solver)]
        found.sort(key=lambda f: f[0].resolution)
        for i, (r, mean, layer) in enumerate(found):
            colour = cmap(i / max(len(found) - 1, 1))
            label = f"{r.resolution:g} m"
            if layer is not None:
                label += f": S = {layer.span:.3g} m, centre {layer.centre_y:.3g} m, {layer.slope_deg:.3g}°"
            ax.plot(mean.line_x - mean.contact_x, mean.line_y, color=colour, lw=1.2, label=label)
            if layer is not None:
                lo, hi = (mean.y_bed + share * mean.depth for share in BANDS["whole"])
                y = mean.line_y[(mean.line_y >= lo) & (mean.line_y <= hi)]
                ax.plot(layer.x(y) - mean.contact_x, y, color=colour, lw=0.8, ls="--")
        ax.axvline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel("x − contact (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{name}, {REGISTRY[solver].label}: the mean interface (from {MEAN_FROM:.0%} of the run on)",
                     fontsize=9, loc="left")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


NORMALISED_X = (-1.5, 2.5)  # spans shown in the normalised panel: the study's curve runs over 0-1; a folded
# line of a mixing interface reaches tens of spans (the metre panel beside it shows it whole)


def final_interfaces_figure(results: list[RunResult]):
    """Final interfaces of every h1 from their bed points (Figure 15) and normalised by span and mixing-zone
    depth (Figure 17), one row per solver, the finest run of each scene; dotted: the equivalent interface of the
    same field, normalised by the same span and depth."""
    by_solver = _channel_runs(results)
    fig, axes = plt.subplots(len(by_solver), 2, figsize=(11, 3.6 * len(by_solver)), squeeze=False)
    cmap = plt.get_cmap("plasma")
    for (ax, ax_n), (solver, runs) in zip(axes, by_solver.items()):
        for r in runs:
            found = r.interface_shapes
            if not found:
                continue
            last = found[-1]
            colour = cmap(r.run.scene.h1 / r.run.scene.h0)
            label = f"h1 = {r.run.scene.h1:g} m ({r.run.tier})"
            ax.plot(last.line_x - last.x_bed, last.line_y, color=colour, label=label)
            x_e, y_e = equivalent_line(share_at(r.tables["share"], last.t), r.run.scene.interface_bed_height)
            ax.plot(x_e - last.x_bed, y_e, color=colour, ls=":", lw=1.0)
            ax_n.plot(*last.normalised(), color=colour, label=label)
            ax_n.plot((x_e - last.x_bed) / last.span, (y_e - last.y_bed) / last.depth, color=colour, ls=":", lw=1.0)
        ax_n.plot([0, 1], [0, 1], color="0.5", ls="--", lw=0.8, label="45° (the study's overall slope)")
        ax_n.set_xlim(*NORMALISED_X)
        ax_n.axhspan(*NORMALISED_TOP, color="0.92", lw=0)
        ax.set_xlabel("x − x_bed (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{REGISTRY[solver].label}: interfaces at the last output time", fontsize=9, loc="left")
        ax_n.set_xlabel("(x − x_bed) / span")
        ax_n.set_ylabel("(y − y_bed) / mixing-zone depth")
        ax_n.set_title(f"{REGISTRY[solver].label}: normalised, {NORMALISED_X[0]:g} to {NORMALISED_X[1]:g} spans "
                       "shown (grey: the band of the top's lean)", fontsize=9, loc="left")
        ax.legend(fontsize=6)
        ax_n.legend(fontsize=6)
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
        _draw_line(ax, r, t, color="k", lw=0.8)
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
