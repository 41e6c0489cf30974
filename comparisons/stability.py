"""The stability suite: hard scenes (scenes/stability/) through every applicable solver, and a table of each
bound's worst value over the run.

SPH bounds (checked by the solver at every output step, a run that breaks one fails naming it): no NaN, no
particle outside the tank or through the closed gate, bulk density within `density_bound` of rho0, particle
count exact, total energy not rising by more than `energy_tolerance` of the initial potential energy, no pair
closer than `clumping_bound` dr, the time step above `dt_collapse` of its first value.
VOF bounds (from the run's log and fields): water volume conserved to VOF_VOLUME_TOLERANCE, alpha within
[0, 1] to VOF_ALPHA_TOLERANCE, the Courant number below the runner's divergence limit, the solver finishing.
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from comparisons.runs import run_scene
from comparisons.scene import load_scene

STABILITY_SCENES = Path(__file__).resolve().parent.parent / "scenes" / "stability"
VOF_VOLUME_TOLERANCE = 1e-3
VOF_ALPHA_TOLERANCE = 1e-5  # MULES bounds alpha iteratively: 1.0e-6 measured on the tall column


def bounds_of(record) -> list[dict]:
    """One row per bound: (bound, worst, limit, ok) from a run record."""
    n = record.notes
    rows = []
    if record.solver == "sph":
        s, w = record.parameters, n.get("stability", {})
        rows += [
            ("energy rise / E_pot0", w.get("energy_rise"), s["energy_tolerance"], "max"),
            ("closest pair / dr", w.get("min_pair_over_dr"), s["clumping_bound"], "min"),
            ("max |rho/rho0 - 1| (bulk)", w.get("max_density_deviation"), s["density_bound"], "max"),
            ("min dt / first dt", w.get("min_dt_over_first"), s["dt_collapse"], "min"),
        ]
    elif record.solver == "openfoam":
        rows += [
            ("volume error", n.get("volume_rel_error"), VOF_VOLUME_TOLERANCE, "max"),
            ("alpha below 0", -(n.get("alpha_min") or 0.0), VOF_ALPHA_TOLERANCE, "max"),
            ("alpha above 1", (n.get("alpha_max") or 1.0) - 1.0, VOF_ALPHA_TOLERANCE, "max"),
            ("max Courant / maxCo", (n.get("max_courant") or 0.0) / record.parameters["max_co"], 20.0, "max"),
        ]
    out = []
    for bound, worst, limit, kind in rows:
        ok = worst is not None and (worst <= limit if kind == "max" else worst >= limit)
        out.append({"bound": bound, "worst": worst, "limit": limit, "ok": bool(ok) and record.status == "ok"})
    out.append({"bound": "run finished", "worst": record.status, "limit": "ok", "ok": record.status == "ok"})
    return out


CI_SCENES = ("very_coarse", "terms_off", "tall_column", "gate_full_reservoir", "dry_bed_run_back")


def _shown(value) -> str:
    """A worst value as 4 significant digits when it is a number (also after a round trip through CSV)."""
    try:
        return f"{float(value):.4g}"
    except (TypeError, ValueError):
        return str(value)


def write_table(table: pd.DataFrame, folder: Path) -> Path:
    """The stability table as CSV and Markdown under `folder` (reports/stability/). Rows of scenes not in
    `table` are kept from the table already there, so that rerunning one scene updates only its rows."""
    folder.mkdir(parents=True, exist_ok=True)
    old = folder / "stability.csv"
    if old.exists():
        kept = pd.read_csv(old)
        table = pd.concat([kept[~kept.scene.isin(set(table.scene))], table], ignore_index=True)
        table = table.sort_values(["scene", "solver"], kind="stable", ignore_index=True)
    table.to_csv(old, index=False)
    shown = table.assign(ok=table.ok.map({True: "pass", False: "FAIL"}))
    lines = ["# Stability suite", "", "Worst value of each bound over the run (scenes/stability/; SPH bounds are "
             "checked at every output step, VOF bounds from the log and fields).", "",
             "| scene | solver | bound | worst | limit | result |", "|---|---|---|---|---|---|"]
    for r in shown.itertuples():
        worst = _shown(r.worst)
        lines.append(f"| {r.scene} | {r.solver} | {r.bound} | {worst} | {r.limit} | {r.ok} |")
    path = folder / "index.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_suite(scene_paths, solvers=("sph", "openfoam"), out: Path = Path("runs/stability")) -> pd.DataFrame:
    """Run each scene with each solver that applies and tabulate the bounds (not-applicable runs are listed
    with their reason)."""
    rows = []
    for path in scene_paths:
        scene = load_scene(path)
        for solver in solvers:
            record = run_scene(scene, solver, Path(out))
            if record.status == "not-applicable":
                rows.append({"scene": scene.name, "solver": solver, "bound": "not-applicable",
                             "worst": record.reason, "limit": "", "ok": True})
                continue
            for row in bounds_of(record):
                rows.append({"scene": scene.name, "solver": solver, **row,
                             "reason": record.reason})
    return pd.DataFrame(rows)
