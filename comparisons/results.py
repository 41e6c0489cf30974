"""A campaign's results as the report and the checks read them: every run's record, verified, with its errors.

An entry of the store (or a run folder: the same layout) is read through `contract.read_run`, which refuses one
that is missing, unfinished, edited or corrupt. An entry made by other code than the working tree's or from
another version of the scene is read but marked stale (with both versions) and is never counted as a current
result: the report lists it apart and a check on it fails.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from comparisons.adapters import REGISTRY, SOLVERS
from comparisons.adapters.base import RunNotes
from comparisons.campaign import Campaign, Run
from comparisons.contract import OutputError, RunRecord, code_version, read_run
from comparisons.store import accepted_versions, fallback_waits
from comparisons.adapters.swe import solution
from comparisons.interfaces import MEAN_FROM, contact_errors, mean_equivalent_shape, shapes
from comparisons.metrics import (front_position_error, front_speed_error, pressure_errors, profile_l1,
                                 reference_front)


@dataclass
class Errors:
    """A run's errors against the scene's references (NaN where a reference or a table is missing)."""
    reference: str                 # what the front is compared with
    speed: float                   # fitted front speed over the window, m/s
    speed_ref: float
    front_speed_rel_error: float
    front_position_error: float
    profile_l1: float              # mean over the output times shared with the SWE profiles
    profile_l1_by_time: dict = field(default_factory=dict)
    contact_position_rel_error: float = float("nan")  # against SWE's x0 + u2 t (comparisons.interfaces)
    contact_speed_rel_error: float = float("nan")
    impact_time_rel_error: float = float("nan")  # the first probe against the pressure experiment
    pressure_mean_rel_error: float = float("nan")


@dataclass
class RunResult:
    """A campaign run as the report and the checks read it: its verified record and tables, with its errors."""
    run: Run
    folder: Path
    record: RunRecord | None       # None when the folder was refused or is not there
    tables: dict[str, pd.DataFrame]
    problem: str = ""              # why the folder was refused, or that the run has no entry yet
    errors: Errors | None = None
    stale: str = ""                # why the entry is not current ("" when it is)

    @property
    def status(self) -> str:
        """ok, failed or not-applicable for a current entry; stale; not-run (no entry) or refused (unreadable)."""
        if self.record is None:
            return "refused" if self.folder.exists() else "not-run"
        return "stale" if self.stale else self.record.status

    @property
    def notes(self) -> RunNotes:
        """The record's notes as its solver's typed notes (empty ones when the folder was refused)."""
        adapter = REGISTRY[self.run.solver]
        return adapter.notes(self.record.notes if self.record else {})

    @cached_property
    def interface_shapes(self) -> list:
        """The interface's shape at each output time (comparisons.interfaces.shapes), measured once per result:
        the errors, the report's table and its figures all read it; [] without a share table."""
        if "share" not in self.tables:
            return []
        return shapes(self.tables["share"], self.run.scene.interface_bed_height)

    @cached_property
    def mean_interface(self):
        """The mean interface over the output times from MEAN_FROM of the last one with an interface on
        (comparisons.interfaces.mean_equivalent_shape), measured once per result for the case-C table and the
        mean-interfaces figure; None under two interface times."""
        found = self.interface_shapes
        if len(found) < 2:
            return None
        return mean_equivalent_shape(self.tables["share"], self.run.scene.interface_bed_height, MEAN_FROM * found[-1].t)

    @property
    def resolution(self) -> float:
        """The grid size (m) the solver reported using; the scene's, as the adapter reads it, for a run that
        reported none (refused, not-applicable, or failed before it started)."""
        return self.notes.resolution_m or self.run.resolution()


def read_result(run: Run, root: Path, version: str, accepted: frozenset[str] = frozenset()) -> RunResult:
    """The run's entry under `root` (a store or a runs folder), read and verified; stale when it was made by
    another code version than `version` and the `accepted` ones (those the store declares equivalent to it:
    store.accepted_versions) or from another version of the scene."""
    folder = run.folder(root)
    if not folder.exists():
        return RunResult(run, folder, None, {}, f"not run yet: no entry {folder}")
    try:
        record, tables = read_run(folder)
    except OutputError as exc:
        return RunResult(run, folder, None, {}, str(exc))
    stale = ""
    if record.code_version != version and record.code_version not in accepted:
        stale = f"made by code {record.code_version}; the code is now {version}"
    elif record.scene_digest != run.scene.digest(run.solver):
        stale = (f"made from another version of the scene or its settings (digest {record.scene_digest}, the "
                 f"campaign's is {run.scene.digest(run.solver)})")
    return RunResult(run, folder, record, tables, stale=stale)


def errors(result: RunResult, swe: RunResult | None) -> Errors | None:
    """Front-speed, front-position and profile errors of an `ok` run with fronts (None otherwise)."""
    scene = result.run.scene
    if result.record is None or result.record.status != "ok" or "fronts" not in result.tables:
        return None
    swe_ok = swe is not None and swe.record is not None and swe.record.status == "ok"
    swe_tables = swe.tables if swe_ok and swe is not None else None
    ref = reference_front(scene, swe_tables)
    label = f"experiment {scene.experiment}" if scene.front_reference == "experiment" else "SWE run"
    f = result.tables["fronts"]
    if ref is None:
        u = speed_ref = rel = pos = float("nan")
    else:
        u, speed_ref, rel = front_speed_error(f.t, f.x_front, *ref, scene.window)
        pos = front_position_error(f.t, f.x_front, *ref, scene.window, scene.gate_x)
    by_time = {}
    if swe_tables and "profiles" in swe_tables and "profiles" in result.tables:
        by_time = profile_l1(result.tables["profiles"], swe_tables["profiles"])
    l1 = float(np.mean(list(by_time.values()))) if by_time else float("nan")
    contact = (float("nan"), float("nan"))
    if "share" in result.tables:
        contact = contact_errors(result.interface_shapes, solution(scene), scene.window)
    impact = (float("nan"), float("nan"))
    if "pressure" in result.tables:
        impact = pressure_errors(scene, result.tables["pressure"])
    return Errors(label, u, speed_ref, rel, pos, l1, by_time, *contact, *impact)


def fallbacks_not_run(campaign: Campaign, root: str | Path) -> dict[str, str]:
    """The fallback runs without a current entry in `root` that are not needed (store.fallback_waits), by label,
    with why: as for `validate` and `status`, they are no part of the campaign's outcome until the run they stand
    in for fails on its own."""
    accepted = {solver: accepted_versions(Path(root), solver, code_version(solver)) for solver in SOLVERS}
    return {label: why for label, (_, why) in fallback_waits(campaign, Path(root), accepted).items()}


def load_results(campaign: Campaign, root: str | Path) -> list[RunResult]:
    """Every run of the campaign in `root` (the store, or a runs folder) but the fallbacks not run
    (`fallbacks_not_run`), read back and verified, marked stale where its code version or scene digest is not
    the working tree's, with its errors against the scene's references."""
    versions = {solver: code_version(solver) for solver in {run.solver for run in campaign.runs}}
    accepted = {solver: accepted_versions(Path(root), solver, v) for solver, v in versions.items()}
    spared = fallbacks_not_run(campaign, root)
    results = [read_result(run, Path(root), versions[run.solver], accepted[run.solver]) for run in campaign.runs
               if run.label not in spared]
    swe = {(r.run.tier, r.run.scene.name): r for r in results if r.run.solver == "swe"}
    for r in results:
        r.errors = errors(r, swe.get((r.run.tier, r.run.scene.name)))
    return results
