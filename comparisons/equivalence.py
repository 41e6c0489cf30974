"""Declaring that new solver code gives the old results: `dambreak equivalent SOLVER`.

An entry is current when the code version that made it (a hash of every module its run executes) is the working
tree's. A change that leaves the results as they were (a refactor, a helper shared by three loops) still changes
the hash, and would send every stored run of that solver back to be run again: hours of a long campaign. Here the
evidence decides instead of the hash: the evidence campaign's runs of the solver (`scenes/campaigns/equivalence.toml`,
small runs over the solver's code paths, stored by one older version) are run with the old code and again with the
working tree's, and their tables and figure data compared, checksum by checksum. When every one is identical, the
store records in its `equivalences.json` that the new version is the same as the old one; from then on an entry
of the old version, in any campaign, is current (`store.accepted_versions`).
One table that differs in one bit declares nothing. The evidence covers the paths its scenes take: a change to a
path none of them takes (say, a backend they do not use) must not be declared this way.

Bit for bit holds only where both sides were compiled alike: on one build (comparisons/build.py: the numeric
libraries and the CPU the kernels are compiled for) and from one state of Numba's cache: a kernel compiled in the
process gives other last bits than the same kernel loaded from the cache (the deep wet bed's evidence: its profiles
parted in the ninth digit, measured 2026-12-21), so which runs compiled first decides them. The stored evidence
is therefore not compared with (on 2026-12-21 the SPH evidence stored on 2026-12-18 differed in four of six runs
with unchanged code): the committed code (HEAD, or the commit `--baseline` names, exported with `git archive` into
the runs folder), once its code version is shown to be one the store accepts as the stored evidence's, is run here
first, and then the working tree's; each side starts from its own empty Numba cache and runs the same runs in the
same order.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

from comparisons.build import build, build_label
from comparisons.campaign import load_campaign
from comparisons.contract import ROOT, OutputError, RunRecord, code_version, read_run
from comparisons.effects import not_applicable_reason
from comparisons.store import EQUIVALENCES, accepted_versions, equivalences

EVIDENCE = "equivalence"
NUMBA_CACHE = "numba-cache"  # each side's own, empty at its start (module docstring)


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
            progress: bool = True, baseline_code: Path | None = None,
            baseline_revision: str = "HEAD") -> tuple[bool, list[str]]:
    """Run the evidence campaign's `solver` runs afresh into `<out>/<campaign name>-rerun/` and compare them with
    a baseline of the old code run here first (module docstring; `baseline_code`: a tree of it, by default the
    commit `baseline_revision`'s exported); record the equivalence when every one is identical. Return (the
    working tree's version is now accepted for those entries, one line per run). VOF evidence is rerun on the MPI
    ranks it was made with (`jobs` set so that each worker has that many cores)."""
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
    baseline, same_as = _baseline(campaign, runs, solver, Path(out), jobs, baseline_code, baseline_revision,
                                  accepted_versions(store, solver, before.pop()))
    here = build()
    lines = [f"compared with the old code ({same_as}) run here first, each from an empty Numba cache "
             f"({build_label(here)})"]
    scratch = Path(out) / f"{campaign.name}-rerun"
    with _empty_numba_cache(scratch / NUMBA_CACHE):
        outcomes = validate(campaign, out=scratch, store=scratch / "store", jobs=jobs, progress=progress, fresh=True)
    same = True
    for o in (o for o in outcomes if o.run.label in baseline):  # a not-applicable run has no tables to compare
        theirs = baseline[o.run.label]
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
        _record(store, {"solver": solver, "version": now, "same_as": same_as, "evidence": evidence,
                        "runs": sorted(baseline), "stored": time.strftime("%Y-%m-%d"),
                        "cpu": outcomes[0].record.machine.get("cpu", ""), "build": here})
    return same, lines


@contextmanager
def _empty_numba_cache(folder: Path):
    """NUMBA_CACHE_DIR set to `folder`, emptied first, for the processes started inside (the validate workers)."""
    shutil.rmtree(folder, ignore_errors=True)
    before = os.environ.get("NUMBA_CACHE_DIR")
    os.environ["NUMBA_CACHE_DIR"] = str(folder.resolve())
    try:
        yield
    finally:
        if before is None:
            del os.environ["NUMBA_CACHE_DIR"]
        else:
            os.environ["NUMBA_CACHE_DIR"] = before


def export_revision(revision: str, folder: Path) -> Path:
    """The tree of this repository's commit `revision` exported into `folder`, emptied first (an older export may
    hold files the commit no longer has)."""
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision], capture_output=True)
    if archive.returncode != 0:
        raise EquivalenceError(f"cannot export {revision!r} of {ROOT} as the old code: "
                               f"{archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    return folder


def _baseline(campaign, runs, solver: str, out: Path, jobs: int, code: Path | None, revision: str,
              accepted: frozenset[str]) -> tuple[dict[str, RunRecord], str]:
    """The evidence `runs` of the old code, made on this build into `<out>/<campaign name>-baseline/` by a
    `dambreak validate` in that code's tree (`code`, or commit `revision`'s exported there), and its code
    version, which must be one of `accepted` (the stored evidence's and those declared the same)."""
    folder = out / f"{campaign.name}-baseline"
    if code is None:
        code = export_revision(revision, folder / "code")
    shutil.rmtree(folder / NUMBA_CACHE, ignore_errors=True)
    env = {**os.environ, "PYTHONPATH": str(Path(code).resolve()),
           "NUMBA_CACHE_DIR": str((folder / NUMBA_CACHE).resolve())}

    def in_old_code(*args: str, **kwargs) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, *args], cwd=code, env=env, text=True, **kwargs)

    asked = in_old_code("-c", f"from comparisons.contract import code_version; print(code_version({solver!r}))",
                        capture_output=True)
    version = asked.stdout.strip() or asked.stderr.strip()
    if version not in accepted:
        raise EquivalenceError(f"the old code in {code} is version {version}, which the store does not hold as "
                               f"the stored evidence's ({', '.join(sorted(accepted))}): commit only what the "
                               f"store's entries were made with before changing the code, then declare")
    made = in_old_code("-m", "comparisons.cli", "validate", str(campaign.path), "--solver", solver, "--fresh",
                       "--store", str((folder / "store").resolve()), "--out", str((folder / "runs").resolve()),
                       "--jobs", str(jobs))  # its progress shows as it goes
    if made.returncode != 0:
        raise EquivalenceError(f"the old code's evidence runs failed (exit {made.returncode}: {' '.join(made.args)})")
    baseline = {}
    for run in runs:
        try:
            record, _ = read_run(run.folder(folder / "store"))
        except OutputError as exc:
            raise EquivalenceError(f"{run.label}: the old code's run here was not stored ({exc})") from None
        if record.status != "ok" or record.scene_digest != run.scene.digest(run.solver):
            raise EquivalenceError(f"{run.label}: the old code's run here is {record.status} or read another "
                                   f"version of the scene (commit the scene first)")
        baseline[run.label] = record
    return baseline, version


def _record(store: Path, entry: dict) -> None:
    """Append one declaration to the store's equivalences.json (written beside it and renamed into place)."""
    path = store / EQUIVALENCES
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps([*equivalences(store), entry], indent=2) + "\n")
    tmp.replace(path)
