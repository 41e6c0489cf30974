"""Parked runs: a stopped run's state kept in the results store, so that a run longer than a sitting resumes on
another machine (a fresh clone of the store) instead of starting again.

A runs folder lives on the machine that ran it; the store is committed. When a budgeted `validate` stops a run
that can resume (SPH from its checkpoint, VOF from its last complete write), or `dambreak park` is called after
a run was stopped by hand, the run folder is packed as `<store>/parked/<campaign>/<tier>/<scene>/<solver>.tar.xz`
beside `<solver>.json` (what made it: the stopped run's code version and scene digest; how far it got; its size and
checksum).
The solver's adapter writes the least of the folder that resumes to the same tables (`Adapter.park_state`: SPH its
checkpoint and the rows of the frames it counts; VOF its restart write and the rows of every earlier write). A
state over MAX_PARKED_BYTES is refused (said, and the runs folder kept as it is).

A worker about to run a run whose runs folder holds no stopped run unpacks its parked state there when that was
made by an accepted code version (`store.accepted_versions`) from the same scene; the resume then goes on as on
the machine that stopped it. The parked files are removed when the run's entry is stored: the entry supersedes
them. Parked states are not entries: reports never read
them, and `current_record` never sees them.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import tarfile
import time
from pathlib import Path

from comparisons.adapters import REGISTRY
from comparisons.campaign import Run
from comparisons.contract import read_run, sha256

PARKED = "parked"  # the store's folder of parked states
MAX_PARKED_BYTES = 45 << 20  # per run, below the 50 MB at which a git host starts to warn (100 MB: refused)


def parked_paths(run: Run, store: Path) -> tuple[Path, Path]:
    """(archive, description) of the run's parked state in `store`."""
    base = Path(store) / PARKED / run.campaign / run.tier / run.scene.name
    return base / f"{run.solver}.tar.xz", base / f"{run.solver}.json"


def parked_state(run: Run, store: Path, versions: frozenset[str] | None = None) -> dict | None:
    """The description of the run's parked state when one is there, intact (its archive's size matches) and,
    with `versions`, made by one of them from the run's scene; else None."""
    archive, meta = parked_paths(run, store)
    try:
        info = json.loads(meta.read_text())
        intact = archive.stat().st_size == info["bytes"]
    except (OSError, ValueError, KeyError):
        return None
    if not intact:
        return None
    if versions is not None and (info.get("code_version") not in versions
                                 or info.get("scene_digest") != run.scene.digest(run.solver)):
        return None
    return info


def park(run: Run, folder: Path, store: Path) -> str:
    """Pack the stopped, resumable run in its runs folder `folder` into the store (module docstring); return what
    was done, in words (why not, when it was not)."""
    from comparisons.execution import can_resume, run_lock
    adapter = REGISTRY[run.solver]
    if not folder.is_dir() or not can_resume(run, folder):
        return f"not parked: {folder} holds no stopped run of this scene that {adapter.label} can resume"
    archive, meta = parked_paths(run, store)
    staging = archive.parent / f".{run.solver}.parking-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    try:
        with run_lock(folder):
            done = adapter.done_share(run.scene, folder)
            state = staging / "state"
            staging.mkdir(parents=True)
            why = adapter.park_state(run.scene, folder, state)
            if why:
                return f"not parked: {why}"
            packed = staging / archive.name
            with tarfile.open(packed, "w:xz") as tar:
                for path in sorted(state.rglob("*")):
                    tar.add(path, arcname=str(path.relative_to(state)), recursive=False)
        size = packed.stat().st_size
        if size > MAX_PARKED_BYTES:
            return (f"not parked: its state takes {size / 2**20:.1f} MiB packed, more than the store's "
                    f"{MAX_PARKED_BYTES / 2**20:g} MiB per parked run; it stays in {folder} only")
        record, _ = read_run(folder)  # the stopped run's: the code and scene that made the state
        info = {"run": run.label, "solver": run.solver, "code_version": record.code_version,
                "scene_digest": record.scene_digest, "done_share": done, "bytes": size,
                "sha256": sha256(packed), "parked": time.strftime("%Y-%m-%d %H:%M:%S"),
                "from": str(folder)}
        os.replace(packed, archive)
        tmp = meta.with_name(meta.name + ".tmp")
        tmp.write_text(json.dumps(info, indent=1) + "\n")
        os.replace(tmp, meta)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        _prune(archive.parent, store)
    return f"parked at {done:.0%} done ({size / 2**20:.1f} MiB): {archive}"


def unpark(run: Run, folder: Path, store: Path, versions: frozenset[str]) -> bool:
    """Unpack the run's parked state into its runs folder `folder` (which holds no stopped run) when there is a
    current one (`parked_state`) whose checksum holds; return whether it did."""
    info = parked_state(run, store, versions)
    archive, _ = parked_paths(run, store)
    if info is None or sha256(archive) != info.get("sha256"):
        return False
    for item in folder.iterdir():  # what a run that never got going left (its record, an empty log)
        if item.name != ".lock":
            shutil.rmtree(item) if item.is_dir() else item.unlink()
    with tarfile.open(archive, "r:xz") as tar:
        tar.extractall(folder, filter="data")
    return True


def discard(run: Run, store: Path) -> None:
    """Remove the run's parked state (its entry is stored: the entry supersedes it)."""
    for path in parked_paths(run, store):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    _prune(parked_paths(run, store)[0].parent, store)


def _prune(folder: Path, store: Path) -> None:
    """Remove `folder` and the folders above it inside the store while they are empty."""
    with contextlib.suppress(OSError):
        while folder != Path(store) and folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()
            folder = folder.parent

