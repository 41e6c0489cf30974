"""The results store: one entry per campaign run, `<store>/<campaign>/<tier>/<scene>/<solver>/`, tracked in git.

An entry holds what the reports need and nothing more: the run record (run.json: scene digest, the solver's code
version, the machine and its calibration, wall and CPU seconds, steps, degrees of freedom, checksums), the
contract tables (gzip-compressed above COMPRESS_ABOVE bytes) and the compact figure data a solver writes (SPH:
particles at the figure times, quantised), never checkpoints, frames, VTK or cases; at most MAX_ENTRY_BYTES. It
is read with `contract.read_run`, as a run folder is. (A stopped run's state to resume from is kept apart, under
`<store>/parked/`, until its entry is stored: `comparisons.parking`.) `history.json` keeps the headline numbers of the entry's
earlier results made by other code versions.

An entry is written into a temporary folder beside its place and renamed into it, so that a crash, a kill or a
full disk leaves the old entry or the new one, never half of one.
"""
from __future__ import annotations

import gzip
import json
import os
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from comparisons.contract import OutputError, RunRecord, read_run, record_digest, sha256

if TYPE_CHECKING:
    from comparisons.campaign import Campaign

MAX_ENTRY_BYTES = 8 << 20  # a section-5 SPH run at the study's 0.2 m takes 4.4 MiB (h1 = 3 m: the profiles of
# the 2000 m channel 1.6 MiB, the particles 1.1 MiB); a section-4 one at 1.25 mm about 3.2 MiB
COMPRESS_ABOVE = 256 << 10
HISTORY = "history.json"
HISTORY_LENGTH = 20  # earlier results kept per entry
RECORD = "run.json"
EQUIVALENCES = "equivalences.json"  # at the store's root
# the reasons of failed records written when a run was stopped from outside (comparisons.runs, comparisons.execution,
# sph.simulate, openfoam_cases.runner)
MACHINE_STOPS = ("did not finish", "interrupted", "was killed by", "failed in the cluster")


class StoreError(RuntimeError):
    """An entry the store refuses (too large) or cannot write."""


def entry_size(folder: Path) -> int:
    return sum(p.stat().st_size for p in Path(folder).iterdir() if p.is_file())


def put(source: Path, entry: Path, headline: dict | None = None) -> RunRecord:
    """Store the finished run folder `source` (read and verified) as `entry`: its record, its tables (large
    ones compressed) and its artifacts, and the entry's history with `headline` (the numbers of the result
    it replaces, when that was made by another code version) added. Raise StoreError when the entry would pass
    MAX_ENTRY_BYTES; the old entry then stays."""
    record, _ = read_run(source)
    entry = Path(entry)
    entry.parent.mkdir(parents=True, exist_ok=True)
    tmp = entry.with_name(f".{entry.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        files = {}
        for name in record.files:
            data = (source / name).read_bytes()
            if len(data) > COMPRESS_ABOVE and not name.endswith(".gz"):
                data, name = gzip.compress(data, mtime=0), name + ".gz"
            (tmp / name).write_bytes(data)
            files[name] = sha256(tmp / name)
        for name in record.artifacts:
            shutil.copyfile(source / name, tmp / Path(name).name)
        record.files = files
        record.artifacts = {Path(n).name: sha256(tmp / Path(n).name) for n in record.artifacts}
        record.digest = record_digest(record)
        (tmp / RECORD).write_text(json.dumps(asdict(record), indent=2, default=float) + "\n")
        history = read_history(entry)
        if headline:
            history = [headline, *history][:HISTORY_LENGTH]
        if history:
            (tmp / HISTORY).write_text(json.dumps(history, indent=2, default=float) + "\n")
        size = entry_size(tmp)
        if size > MAX_ENTRY_BYTES:
            raise StoreError(f"{entry}: the entry would take {size / 2**20:.2f} MiB; the store takes at most "
                             f"{MAX_ENTRY_BYTES / 2**20:g} MiB per run (tables and figure data): write fewer "
                             "output times or front samples, or a coarser field grid")
        _swap(tmp, entry)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return record


def _swap(new: Path, entry: Path):
    """Replace `entry` by the folder `new` with renames only."""
    old = entry.with_name(f".{entry.name}.old-{os.getpid()}")
    if entry.exists():
        entry.rename(old)
    new.rename(entry)
    shutil.rmtree(old, ignore_errors=True)


def read_history(entry: Path) -> list[dict]:
    """The headline numbers of an entry's earlier results, newest first ([] when none)."""
    path = Path(entry) / HISTORY
    try:
        history = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return []
    return history if isinstance(history, list) else []


def headline(record: RunRecord, errors, stored: str = "") -> dict:
    """What history keeps of a result: its code version, when and where it was made, its cost (seconds and
    calibrated units: CPU seconds over the machine's calibration) and its errors (None where there are none)."""
    cal = record.machine.get("calibration_s")

    def number(v):
        return None if v is None or v != v else float(v)
    return {"code_version": record.code_version, "stored": stored, "status": record.status,
            "cpu": record.machine.get("cpu", ""), "wall_s": record.wall_s, "cpu_s": record.cpu_s,
            "calibrated_cost": record.cpu_s / cal if cal else None,
            "front_speed_rel_error": number(getattr(errors, "front_speed_rel_error", None)),
            "front_position_error": number(getattr(errors, "front_position_error", None)),
            "profile_l1": number(getattr(errors, "profile_l1", None)),
            "contact_position_rel_error": number(getattr(errors, "contact_position_rel_error", None)),
            **{k: number(getattr(errors, k, None)) for k in ("contact_speed_rel_error", "impact_time_rel_error",
                                                              "pressure_mean_rel_error")}}


def stopped_by_machine(record: RunRecord) -> bool:
    """Whether a failed run was stopped from outside (interrupted, killed, its worker or machine lost) rather than
    failing on its own (a stability guard, a solver's error): only the first kind is run again."""
    return record.status == "failed" and any(mark in record.reason for mark in MACHINE_STOPS)


def current_record(entry: Path, versions: frozenset[str], digest: str) -> RunRecord | None:
    """The entry's record when it is intact, was made by one of `versions` (`accepted_versions`) from the scene
    of `digest` and was not stopped by the machine, else None. A run that failed on its own is a result of its
    code and scene (the study's scheme losing stability is one) and is kept until either changes."""
    try:
        record, _ = read_run(entry)
    except OutputError:
        return None
    current = record.code_version in versions and record.scene_digest == digest
    return record if current and not stopped_by_machine(record) else None


def fallback_waits(campaign: Campaign, store: Path, versions: dict[str, frozenset[str]]
                   ) -> dict[str, tuple[bool, str]]:
    """Each fallback run without a current entry that is not needed now, by label: (spared: its primaries all ran,
    why). It is needed once one of its primaries (`Campaign.primaries`) is stored, current, as failed on its own (a
    stability guard: a result, kept); one with a current entry is a result like any other run. A campaign narrowed
    to some tiers, scenes or solvers (`validate --tier`) keeps the whole campaign's `primaries`: those of fallbacks
    it no longer holds are passed over, those of its own may lie outside it."""
    out = {}
    runs = {r.label: r for r in campaign.runs}
    for label, primaries in campaign.primaries.items():
        if label not in runs:
            continue
        run = runs[label]
        if current_record(run.folder(store), versions[run.solver], run.scene.digest(run.solver)) is not None:
            continue
        records = [current_record(p.folder(store), versions[p.solver], p.scene.digest(p.solver)) for p in primaries]
        if any(r is not None and r.status == "failed" for r in records):
            continue
        names = ", ".join(p.label for p in primaries) or "no run"
        spared = bool(records) and all(r is not None for r in records)
        out[label] = (spared, f"not needed: {names} ran" if spared else f"a fallback: runs only if {names} fails "
                      "on its own")
    return out


# --- equivalent code versions ---------------------------------------------------------------------------------
def equivalences(store: Path) -> list[dict]:
    """The store's declared equivalences (`comparisons.equivalence`), oldest first: each says that `version` of
    `solver` reproduced the entries of `same_as` bit for bit on the evidence campaign."""
    path = Path(store) / EQUIVALENCES
    if not path.exists():
        return []
    try:
        data = json.loads(path.read_text())
    except ValueError as exc:
        raise StoreError(f"{path}: not valid JSON ({exc})") from None
    return data


def accepted_versions(store: Path, solver: str, current: str) -> frozenset[str]:
    """`current` and every code version of `solver` declared equivalent to it, directly or through a chain of
    declarations either way (the same results are an equivalence: two versions each declared the same as a third
    are the same as each other): an entry made by any of them is current."""
    same = {}
    for e in equivalences(store):
        if e["solver"] == solver:
            same.setdefault(e["version"], set()).add(e["same_as"])
            same.setdefault(e["same_as"], set()).add(e["version"])
    out, todo = {current}, [current]
    while todo:
        for older in same.get(todo.pop(), ()):
            if older not in out:
                out.add(older)
                todo.append(older)
    return frozenset(out)
