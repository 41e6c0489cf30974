"""Declaring that new solver code gives the old results: `dambreak equivalent SOLVER`.

An entry is current when the code version that made it (a hash of every module its run executes) is the working
tree's. A change that leaves the results as they were (a refactor, a helper shared by three loops) still changes
the hash, and would send every stored run of that solver back to be run again: hours of a long campaign. Here the
evidence decides instead of the hash: the evidence campaign's runs of the solver (`scenes/campaigns/equivalence.toml`,
small runs over the solver's code paths) are run again with the working tree's code and their tables and figure
data compared, checksum by checksum, with the entries the store holds of them. When every one is identical and
all were made by one older version, the store records in its `equivalences.json` that the new version is the same
as the old one; from then on an entry of the old version, in any campaign, is current (`store.accepted_versions`).
One table that differs in one bit declares nothing. The evidence covers the paths its scenes take: a change to a
path none of them takes (say, a backend they do not use) must not be declared this way.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from pathlib import Path

from comparisons.campaign import load_campaign
from comparisons.contract import OutputError, RunRecord, code_version, read_run
from comparisons.effects import not_applicable_reason
from comparisons.store import EQUIVALENCES, accepted_versions, equivalences

EVIDENCE = "equivalence"


class EquivalenceError(RuntimeError):
    """The evidence cannot be compared: no stored entry of a run, or entries of several code versions."""


def _stored_evidence(runs, store: Path, evidence: str) -> dict[str, RunRecord]:
    """The store's `ok` entry of each evidence run, made from the campaign's scene."""
    old = {}
    for run in runs:
        try:
            record, _ = read_run(run.folder(store))
        except OutputError as exc:
            raise EquivalenceError(f"{run.label}: no stored entry to compare with ({exc}); run `dambreak validate "
                                   f"{evidence}` with the old code first") from None
        if record.status != "ok" or record.scene_digest != run.scene.digest(run.solver):
            raise EquivalenceError(f"{run.label}: the stored entry is {record.status} or from another version of "
                                   f"the scene; run `dambreak validate {evidence}` with the old code first")
        old[run.label] = record
    return old


def declare(solver: str, store: Path, out: Path, evidence: str = EVIDENCE, jobs: int = 1,
            progress: bool = True) -> tuple[bool, list[str]]:
    """Run the evidence campaign's `solver` runs afresh into `<out>/<campaign name>-rerun/` and compare them with
    the store's entries (module docstring); record the equivalence when every one is identical. Return (the
    working tree's version is now accepted for those entries, one line per run). VOF evidence is rerun on the
    MPI ranks it was made with (`jobs` set so that each worker has that many cores)."""
    from comparisons.execution import validate, worker_count
    campaign = load_campaign(evidence)
    campaign = replace(campaign, solvers=tuple(s for s in campaign.solvers if s == solver))
    runs = [r for r in campaign.runs if not_applicable_reason(r.scene, r.solver) is None]  # the runs that run
    if not runs:
        raise EquivalenceError(f"{campaign.path} has no {solver} run")
    store, now = Path(store), code_version(solver)
    old = _stored_evidence(runs, store, evidence)
    before = {r.code_version for r in old.values()}
    if before <= accepted_versions(store, solver, now):
        return True, [f"{label}: made by {r.code_version}, already current" for label, r in old.items()]
    if len(before) > 1:
        raise EquivalenceError(f"the stored {evidence} entries of {solver} were made by several code versions "
                               f"({', '.join(sorted(before))}): run `dambreak validate {evidence}` with one")
    ranks = {r.notes.get("ranks") for r in old.values()} - {None}
    if len(ranks) == 1:  # VOF: rerun on the evidence's MPI ranks (another decomposition changes the last digits)
        jobs = max(1, worker_count() // ranks.pop())
    scratch = Path(out) / f"{campaign.name}-rerun"
    outcomes = validate(campaign, out=scratch, store=scratch / "store", jobs=jobs, progress=progress, fresh=True)
    lines, same = [], True
    for o in (o for o in outcomes if o.run.label in old):  # a not-applicable run has no tables to compare
        theirs = old[o.run.label]
        try:  # the stored entry, as the old one is (its large tables compressed), not the run folder
            mine, _ = read_run(o.run.folder(scratch / "store"))
            why = "" if mine.status == "ok" else mine.reason
        except OutputError as exc:
            why = o.store_problem or str(exc)
        if why:
            lines.append(f"{o.run.label}: the new code's run failed or was not stored ({why})")
            same = False
            continue
        differ = sorted(n for n in {**mine.files, **theirs.files} if mine.files.get(n) != theirs.files.get(n))
        differ += sorted(n for n in {**mine.artifacts, **theirs.artifacts}
                         if mine.artifacts.get(n) != theirs.artifacts.get(n))
        same &= not differ
        lines.append(f"{o.run.label}: " + (f"differs in {', '.join(differ)}" if differ else "identical"))
    if same:
        _record(store, {"solver": solver, "version": now, "same_as": before.pop(), "evidence": evidence,
                        "runs": sorted(old), "stored": time.strftime("%Y-%m-%d"),
                        "cpu": outcomes[0].record.machine.get("cpu", "")})
    return same, lines


def _record(store: Path, entry: dict) -> None:
    """Append one declaration to the store's equivalences.json (written beside it and renamed into place)."""
    path = store / EQUIVALENCES
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps([*equivalences(store), entry], indent=2) + "\n")
    tmp.replace(path)
