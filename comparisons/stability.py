"""The stability suite: hard scenes (scenes/stability/) through every applicable solver, and a table of each
bound's worst value over the run; and the scenes that reproduce a failure of the study's scheme (REPRODUCTIONS).

Two layers. The SPH solver's guards stop a run that breaks down (no NaN, no particle outside the tank or
through the closed gate, the particle count, and the `sph.density_bound`, `energy_tolerance`, `clumping_bound`
and `dt_collapse` settings): such a run fails naming the bound. The suite's bounds, from each adapter (`bounds`),
judge a run that finished: each is set from physics or from the hard scenes' measured spread with a stated
margin (the `why` column), so that a run an order of magnitude worse than today's fails (SPH: energy rise,
closest pair, bulk density, time-step collapse; VOF: water volume, alpha within [0, 1], the Courant number).
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from comparisons.adapters import REGISTRY
from comparisons.build import build_label, build_of
from comparisons.runs import run_scene
from comparisons.scene import load_scene

SIMULATED = tuple(name for name, a in REGISTRY.items() if not a.reference)
SPH_WALLS = ("lennard-jones", "particles")  # the suite runs SPH with each wall model (sph.walls)
STABILITY_SCENES = Path(__file__).resolve().parent.parent / "scenes" / "stability"


def bounds_of(record) -> list[dict]:
    """One row per bound of a run record (bound, worst, limit, ok), from its solver's adapter, and whether the
    run finished."""
    adapter = REGISTRY[record.solver]
    out = [{"bound": b.name, "worst": b.worst, "limit": b.limit, "ok": b.ok and record.status == "ok", "why": b.why}
           for b in adapter.bounds(record.parameters, adapter.notes(record.notes))]
    out.append({"bound": "run finished", "worst": record.status, "limit": "ok", "ok": record.status == "ok",
                "why": "a guard stops a run that breaks down (its reason says which)"})
    return out


CI_SCENES = ("very_coarse", "terms_off", "tall_column", "gate_full_reservoir", "dry_bed_run_back")
# Hard scenes that reproduce a failure of the study's scheme at the study's resolution (issue 22: the failure is a
# result, and the suite keeps it): scene name -> the paper campaign's stored entry (under results/) whose run the
# scene repeats, its output schedule cut just after the failure (the study's SPH steps land on every output time,
# so the schedule up to the failure is the entry's). Only the study's SPH (Lennard-Jones walls) runs them; each one
# row (`reproduction_row`) holds while its run fails, and says whether word for word (the same particle, place,
# value, step and time): a change of the code or of the scheme that removes the failure fails it.
REPRODUCTIONS = {"stab_plunging_jet_h1_2_study_scheme": "paper/sec5_study/sec5_channel_h1_2/sph",
                 "stab_plunging_jet_h1_3_study_scheme": "paper/sec5_study/sec5_channel_h1_3/sph",
                 "stab_plunging_jet_h1_4_study_scheme": "paper/sec5_study/sec5_channel_h1_4/sph",
                 "stab_near_field_h1_0.015_study_scheme": "paper/sec4/sec4_mixing_h1_0.015/sph",
                 "stab_dry_bed_far_wall_study_scheme": "paper/study/sec3_dry_bed/sph",
                 "stab_wet_bed_jet_h1_1.0_study_scheme": "paper/sec3_study/sec3_wet_bed_h1_1.0/sph"}
RESULTS = Path(__file__).resolve().parent.parent / "results"


def _shown(value) -> str:
    """A worst value as 4 significant digits when it is a number (also after a round trip through CSV)."""
    try:
        return f"{float(value):.4g}"
    except (TypeError, ValueError):
        return str(value)


def write_table(table: pd.DataFrame, folder: Path) -> Path:
    """The stability table as CSV and Markdown under `folder` (reports/stability/). Rows of the suite's other
    scenes are kept from the table already there, so that rerunning one scene updates only its rows; rows of a
    scene the suite no longer holds (renamed or removed) are dropped."""
    folder.mkdir(parents=True, exist_ok=True)
    old = folder / "stability.csv"
    if old.exists():
        kept = pd.read_csv(old)
        others = {load_scene(p).name for p in STABILITY_SCENES.glob("*.toml")} - set(table.scene)
        table = pd.concat([kept[kept.scene.isin(others)], table], ignore_index=True)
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


def reproduction_row(scene_name: str, record, results: Path = RESULTS) -> dict:
    """The row of a scene in REPRODUCTIONS: ok while its run fails, as the stored entry it repeats did; "same
    failure" when word for word (the same particle, place, value, step and time), "failed otherwise" when not. Word
    for word cannot be required: the same code compiled for another CPU, by other libraries or from another state
    of Numba's cache parts in the last bits (comparisons/build.py, comparisons/equivalence.py), and a chaotic flow
    carries that to another particle and time (the 1 mm near field failed at 0.339 s by clumping in its entry and
    at 0.283 s by density when repeated)."""
    entry = results / REPRODUCTIONS[scene_name]
    stored = json.loads((entry / "run.json").read_text())
    exact = (record.status, record.reason) == ("failed", stored["reason"])
    worst = "same failure" if exact else ("failed otherwise" if record.status == "failed" else record.status)
    return {"scene": scene_name, "solver": "sph", "bound": "reproduces a failure", "worst": worst,
            "limit": f"failed as {entry.relative_to(results)}",
            "why": f"the study's scheme failed here in the paper campaign ({stored['reason']}; "
                   f"{build_label(build_of(stored.get('machine', {})))}): it must fail; word for word only where "
                   f"compiled alike",
            "ok": stored["status"] == "failed" and record.status == "failed", "reason": record.reason}


def variants(solver: str, walls: tuple[str, ...] = SPH_WALLS) -> list[tuple[str, dict]]:
    """The (name, scene overrides) a solver runs each hard scene with: SPH once per wall model ("sph" with the
    study's, "sph:particles" with wall particles), every other solver once as the scene has it."""
    if solver != "sph":
        return [(solver, {})]
    return [("sph" if w == "lennard-jones" else f"sph:{w}", {"sph": {"walls": w}}) for w in walls]


def run_suite(scene_paths, solvers: tuple[str, ...] = SIMULATED, out: Path = Path("runs/stability"),
              walls: tuple[str, ...] = SPH_WALLS) -> pd.DataFrame:
    """Run each scene with each of `solvers` (by default every simulating one: the registry's, less the
    analytical reference), SPH with each of the wall models `walls`, where it applies, and tabulate the bounds
    (not-applicable runs are listed with their reason)."""
    rows = []
    for path in scene_paths:
        for solver in solvers:
            for name, overrides in variants(solver, walls):
                scene = load_scene(path, overrides)
                if scene.name in REPRODUCTIONS and name != "sph":
                    continue
                record = run_scene(scene, solver, Path(out) / name)
                if scene.name in REPRODUCTIONS:
                    rows.append(reproduction_row(scene.name, record))
                    continue
                if record.status == "not-applicable":
                    rows.append({"scene": scene.name, "solver": name, "bound": "not-applicable",
                                 "worst": record.reason, "limit": "", "ok": True})
                    continue
                for row in bounds_of(record):
                    rows.append({"scene": scene.name, "solver": name, **row, "reason": record.reason})
    return pd.DataFrame(rows)
