"""Running a campaign into the results store: what is current, what a missing run will cost, and budgeted runs.

`validate` runs every run whose store entry is missing or stale (another code version or scene digest), in
worker processes of a Dask cluster (a LocalCluster of `jobs` workers by default, or the cluster of
`scheduler`, whose workers must see the same folders and have the project installed). A run executes in its
runs folder (`<out>/<campaign>/<tier>/<scene>/<solver>/`: its checkpoints, frames and cases) and, the moment it
ends, its entry is stored (`comparisons.store`), by the worker. A worker holds the run folder's lock while it
runs: a second campaign on the same folders waits and then reuses the stored entry.

A run that another campaign of the store already made, current (the same solver, scene digest and code
version), is copied from that entry, not run again. With a budget, the runs are chosen (those that resume where
they stopped first, least left first; then shortest first, so that a cost model that runs low cannot let one long
run crowd out the short ones) so that, by the cost model (`CostModel`, fitted to the store's entries in calibrated
units), they fit the budget on the workers; a run that can resume (SPH, VOF) but cannot end within the budget is
still started on a worker with time left (`plan`), and the others are deferred to a later call. At the budget's
end whatever still runs is stopped (the local cluster's workers are closed): it leaves no entry, and an SPH or
VOF run continues from its checkpoint or last write when the same machine calls again, or, once its state is parked
in the store (`comparisons.parking`, done for each run the budget stopped), on any machine. An entry made by a code
version the store declares equivalent to the working tree's (`comparisons.equivalence`) counts as current.

A fallback tier's run (`campaign`: `fallback_for`) is run only once the run it stands in for has failed on its
own (`fallback_waits`); when that happens within a call, the fallback runs in the same call while the budget lasts.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import uuid
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from comparisons.adapters import REGISTRY, SOLVERS
from comparisons.adapters.base import RunOptions
from comparisons.campaign import Campaign, Run
from comparisons.contract import OutputError, RunRecord, code_version, read_run, record_digest, write_run
from comparisons.effects import scene_effects
from comparisons.parking import discard, park, parked_state, unpark
from comparisons.runs import ResumeError, run_scene
from comparisons.store import (RECORD, StoreError, accepted_versions, current_record, fallback_waits, headline,
                               put, stopped_by_machine)

EVENTS = "dambreak-run"  # Dask event topic: a worker says when it starts a run


class ClusterError(RuntimeError):
    """The Dask scheduler given with --scheduler cannot be reached."""


@dataclass
class ValidatedRun:
    """A campaign run after `validate`: its record (None when the budget deferred it), whether the store
    already held it (`cached`), and why its entry could not be stored ("" when it was)."""
    run: Run
    record: RunRecord | None
    cached: bool
    store_problem: str = ""
    estimate_s: float = math.nan  # the cost model's CPU seconds, for a deferred run
    waiting: str = ""  # why a fallback run was not run: not needed (the run it stands in for ran) or waiting for it
    spared: bool = False  # a fallback not needed: the runs it stands in for all ran


# --- the cost model -------------------------------------------------------------------------------------------
COST_EXPONENT = (0.0, 2.0)  # cost ~ work^e: bounds on e, store-wide or a scene's (more work never costs less, and
# no solver here needs more than quadratic: a neighbour search or a linear solve per step)
LAW_MIN_SPREAD = math.log(1.1)  # an exponent is fitted only over runs more than 10 % apart in work: closer, timing
# noise sets it (seen in CI: two tiny SPH runs nearly equal in work gave e = 131, and a prediction overflowed)
LAW_MIN_CPU_S = 300.0  # a scene's law speaks for others only with a stored run this long: below it, fixed costs
# (compilation, output) flatten it (measured: SPH dry-bed experiments of 10-120 s, e = 0.36-0.44; section 4 and 5
# runs of 900-2200 s, e = 0.81-1.01)
LAW_MIN_RUNS = 3  # a scene's own law needs this many of those runs: two fit any exponent exactly, and one run slowed
# by a busy machine then sets it (measured: the wet-bed VOF runs at h0/40 and h0/60 gave e = 1.46 where every scene
# with three or more gives 0.78-1.06, and predicted the study's 0.1 m run at 3.4 times the deep wet bed's)


def work_of(record: RunRecord) -> float:
    """A run's work: degrees of freedom x steps (profile samples for the analytical solution)."""
    return float(record.dof) * max(record.steps, 1)


@dataclass
class CostModel:
    """Per solver, calibrated cost = c (work)^b, fitted by least squares in log-log over the store's `ok`
    entries of that solver (b = 1 with one entry or entries closer than LAW_MIN_SPREAD in work; `COST_EXPONENT`
    bounds b); a solver without entries falls back on its adapter's
    estimate. `calibration_s` is this machine's, to turn calibrated units into CPU seconds here.

    The fit predicts from the adapter's work estimate (particles or cells x steps before the run), which misses
    what the run decides as it goes (the adaptive step, activity tracking, a settling phase), and its exponent
    mixes scenes of every size (measured: SPH 0.39 store-wide, 0.89 within section 5, whose runs it put at a third
    of their cost). `scaled` corrects each (scene, solver) of a campaign by the stored runs of that scene and
    solver in any campaign of the store (the run's own earlier entry, stale or not, where there is one): cost =
    fit x r, r = measured / fit of the stored run nearest in estimated work, carried to the run's work along the
    scene's own cost law (cost ~ work^e fitted over its stored runs of LAW_MIN_CPU_S or longer: below that, fixed
    costs flatten the law, and extrapolated it put VOF's finer runs at 0.3-0.5 of their cost; with fewer than
    LAW_MIN_RUNS such runs, the median e of the solver's scenes that have them, or failing those the median of the
    laws fitted over all of each scene's runs, two or more; `COST_EXPONENT` bounds e)."""
    fits: dict[str, tuple[float, float, int]]  # solver -> (c, b, entries)
    calibration_s: float
    scale: dict[str, tuple[float, str]] = field(default_factory=dict)  # run label -> (factor, the run it is from)

    @classmethod
    def fitted(cls, store: Path, calibration_s: float) -> CostModel:
        points: dict[str, list[tuple[float, float]]] = {}
        seen = set()  # a run copied into another campaign's entry (the same record) counts once
        for path in Path(store).rglob("run.json"):
            record = _stored_record(path)
            cost = _calibrated_cost(record)
            if cost and work_of(record) > 0 and record.digest not in seen:
                seen.add(record.digest)
                points.setdefault(record.solver, []).append((work_of(record), cost))
        fits = {}
        for solver, pts in points.items():
            w, c = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            b = float(np.polyfit(w, c, 1)[0]) if np.ptp(w) > LAW_MIN_SPREAD else 1.0
            b = min(max(b, COST_EXPONENT[0]), COST_EXPONENT[1])
            fits[solver] = (float(np.exp(np.mean(c - b * w))), b, len(pts))
        return cls(fits, calibration_s)

    def scaled(self, campaign: Campaign, store: Path) -> CostModel:
        """This model with each of the campaign's runs scaled by its nearest measured sibling (class docstring),
        found among the stored runs of every campaign in the store whose file still loads."""
        measured: dict[tuple[str, str], list[tuple[float, float, str]]] = {}
        costly: dict[tuple[str, str], list[tuple[float, float, str]]] = {}  # those of LAW_MIN_CPU_S or more
        seen = set()  # a run copied into another campaign's entry counts once
        for run in _stored_campaign_runs(campaign, store):
            record = _stored_record(run.folder(store) / "run.json")
            cost = _calibrated_cost(record)
            if cost and run.solver in self.fits and record.digest not in seen:
                seen.add(record.digest)
                work, key = self._estimated_work(run), (run.scene.name, run.solver)
                ratio = cost * self.calibration_s / self._fit_seconds(run.solver, work)
                point = (math.log(work), math.log(ratio), run.label)
                measured.setdefault(key, []).append(point)
                if record.cpu_s >= LAW_MIN_CPU_S:
                    costly.setdefault(key, []).append(point)
        laws = {key: e for key, near in measured.items() if (e := self._scene_exponent(key[1], near)) is not None}
        own = {key: e for key, near in costly.items()
               if len(near) >= LAW_MIN_RUNS and (e := self._scene_exponent(key[1], near)) is not None}
        typical = {}
        for solver in self.fits:
            exponents = [e for key, e in own.items() if key[1] == solver] or [
                e for key, e in laws.items() if key[1] == solver]
            if exponents:
                typical[solver] = float(np.median(exponents))
        scale = {}
        for run in campaign.runs:
            key = (run.scene.name, run.solver)
            if key in measured:
                scale[run.label] = self._scene_factor(run.solver, math.log(self._estimated_work(run)), measured[key],
                                                      own.get(key), typical.get(run.solver))
        return replace(self, scale=scale)

    def _scene_exponent(self, solver: str, near: list[tuple[float, float, str]]) -> float | None:
        """The exponent e of a scene's cost ~ work^e, fitted over its stored runs (log work, log ratio, label),
        or None with fewer than two runs more than 10 % apart in work."""
        lw, lr = np.array([m[0] for m in near]), np.array([m[1] for m in near])
        if np.ptp(lw) <= LAW_MIN_SPREAD:
            return None
        slope = float(np.polyfit(lw, lr, 1)[0])
        return min(max(self.fits[solver][1] + slope, COST_EXPONENT[0]), COST_EXPONENT[1])

    def _scene_factor(self, solver: str, lw: float, near: list[tuple[float, float, str]], own: float | None,
                      typical: float | None) -> tuple[float, str]:
        """measured / fit at log work `lw` from a scene's stored runs (log work, log ratio, label): the nearest
        run's, carried along the scene's own cost law (`own`, `_scene_exponent`), or without one along the median law
        of the solver's scenes that have theirs (`typical`)."""
        lw0, lr0, label = min(near, key=lambda m: abs(m[0] - lw))
        exponent, whose = own, "the scene's"
        if exponent is None:
            exponent, whose = typical, "the median scene's"
        if exponent is None or abs(lw - lw0) < 1e-9:
            return math.exp(lr0), label
        b = self.fits[solver][1]
        return math.exp(lr0 + (exponent - b) * (lw - lw0)), f"{label} ({whose} exponent {exponent:.2f})"

    def _estimated_work(self, run: Run) -> float:
        est = REGISTRY[run.solver].estimate(run.scene)
        return max(est.dof * max(est.steps, 1), 1.0)

    def _fit_seconds(self, solver: str, work: float) -> float:
        c, b, _ = self.fits[solver]
        return c * work ** b * self.calibration_s

    def cpu_seconds(self, run: Run) -> float:
        """The run's expected CPU seconds on this machine."""
        if run.solver not in self.fits:
            return REGISTRY[run.solver].estimate(run.scene).cpu_s
        return self._fit_seconds(run.solver, self._estimated_work(run)) * self.scale.get(run.label, (1.0, ""))[0]

    def basis(self, solver: str) -> str:
        fit = self.fits.get(solver)
        if not fit:
            return "the adapter's estimate (no stored run)"
        scaled = sum(label.endswith(f"/{solver}") for label in self.scale)
        return f"fitted to {fit[2]} stored runs" + (f", {scaled} runs scaled by a stored run of their scene"
                                                    if scaled else "")


def _stored_campaign_runs(campaign: Campaign, store: Path) -> list[Run]:
    """The runs of `campaign` and of every other campaign that has a folder in the store and a campaign file that
    loads (a campaign file that no longer loads only leaves its runs out of the cost model)."""
    from comparisons.campaign import CampaignError, load_campaign
    runs = list(campaign.runs)
    for folder in sorted(p for p in Path(store).glob("*") if p.is_dir() and p.name != campaign.name):
        with contextlib.suppress(CampaignError):
            runs += load_campaign(folder.name, limits=False).runs
    return runs


def _calibrated_cost(record: RunRecord | None) -> float:
    """A finished run's CPU seconds in calibrated units, or 0 (no record, not `ok`, no calibration)."""
    cal = record.machine.get("calibration_s") if record else None
    return record.cpu_s / cal if record and record.status == "ok" and cal and record.cpu_s > 0 else 0.0


def _current_entries(store: Path, versions: dict[str, frozenset[str]]) -> dict[tuple[str, str], Path]:
    """Every `ok` entry of the store made by the working tree's code, by (solver, scene digest): a run that another
    campaign already made (the same scene with the same overrides) is copied from it instead of run again."""
    out = {}
    for path in sorted(Path(store).rglob(RECORD)):
        record = _stored_record(path)
        if record and record.status == "ok" and record.code_version in versions.get(record.solver, ()):
            out.setdefault((record.solver, record.scene_digest), path.parent)
    return out


def _stored_record(path: Path) -> RunRecord | None:
    """A stored run.json, checked against its own digest (its tables are not read), or None."""
    try:
        record = RunRecord(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        return None
    return record if record.digest == record_digest(record) else None


# --- status ---------------------------------------------------------------------------------------------------
@dataclass
class EntryStatus:
    run: Run
    state: str  # current, stale, missing, failed (stopped by the machine), failed-result (kept), not-applicable,
    # fallback (waits for the run it stands in for), not-needed (that run did not fail)
    detail: str
    estimate_s: float  # expected CPU seconds of the run it needs (0 when current; a fallback's if it is needed)


def left_share(run: Run, out: Path | None, store: Path | None = None) -> float:
    """The share of a run still to do: 1, less what a run stopped from outside in the runs folder `out` has done
    and a resume keeps (Adapter.done_share, an estimate: the resume itself checks the checkpoint in full) or,
    without one there, what its current parked state in `store` had done (comparisons.parking)."""
    folder = None if out is None else run.folder(out)
    if folder and _stopped(folder):
        return 1.0 - REGISTRY[run.solver].done_share(run.scene, folder)
    info = None if store is None else parked_state(run, store, accepted_versions(store, run.solver,
                                                                                   code_version(run.solver)))
    return 1.0 - info["done_share"] if info else 1.0


def status(campaign: Campaign, store: Path, model: CostModel, runs: Path | None = None) -> list[EntryStatus]:
    """Every run's entry in the store: current, stale (by which code version or scene digest), missing or
    failed (with its reason), and the cost model's CPU seconds of each run that is needed (less what a stopped
    run in the runs folder `runs` has done, which a resume keeps)."""
    now = {s: code_version(s) for s in SOLVERS}
    versions = {s: accepted_versions(store, s, now[s]) for s in SOLVERS}
    twins = _current_entries(store, versions)
    waits = fallback_waits(campaign, store, versions)
    out = []
    for run in campaign.runs:
        entry = run.folder(store)
        twin = twins.get((run.solver, run.scene.digest(run.solver)))
        if run.label in waits:
            spared, why = waits[run.label]
            out.append(EntryStatus(run, "not-needed" if spared else "fallback", why,
                                   0.0 if spared or twin else model.cpu_seconds(run) * left_share(run, runs, store)))
            continue
        left = 1.0 if twin else left_share(run, runs, store)
        need = 0.0 if twin else model.cpu_seconds(run) * left
        copy = f"; validate copies it from {twin.relative_to(store)}" if twin else ""
        if left < 1.0:
            parked = runs is None or not _stopped(run.folder(runs))
            copy += f"; resumes from {1 - left:.0%} done" + (" (parked in the store)" if parked else "")
        try:
            record, _ = read_run(entry)
        except OutputError as exc:
            detail = "" if not (entry / "run.json").exists() else str(exc)
            out.append(EntryStatus(run, "missing", (detail + copy).lstrip("; "), need))
            continue
        if record.code_version not in versions[run.solver]:
            out.append(EntryStatus(run, "stale", f"code {record.code_version}, now {now[run.solver]}{copy}", need))
        elif record.scene_digest != run.scene.digest(run.solver):
            out.append(EntryStatus(run, "stale", f"scene digest {record.scene_digest}, now "
                                   f"{run.scene.digest(run.solver)}{copy}", need))
        elif stopped_by_machine(record):
            out.append(EntryStatus(run, "failed", record.reason + copy, need))
        elif record.status == "failed":  # failed on its own: a result, kept
            out.append(EntryStatus(run, "failed-result", record.reason, 0.0))
        else:
            out.append(EntryStatus(run, record.status if record.status != "ok" else "current", "", 0.0))
    return out


# --- execution ------------------------------------------------------------------------------------------------
def _finished(folder: Path) -> bool:
    """Whether a run folder holds a run that ended `ok` (its record and tables intact)."""
    try:
        return read_run(folder)[0].status == "ok"
    except OutputError:
        return False


def _unfinished(run: Run, why: str) -> RunRecord:
    """The `failed` record of a run that could not be run (written to its runs folder)."""
    return RunRecord(scene=run.scene.name, scene_file=str(run.scene.path), scene_digest=run.scene.digest(run.solver),
                     solver=run.solver, status="failed", reason=why, effects=scene_effects(run.scene),
                     parameters=asdict(REGISTRY[run.solver].settings(run.scene)))


def _stopped(folder: Path) -> bool:
    """Whether the runs folder holds a run stopped from outside (store.stopped_by_machine: interrupted, killed,
    its worker lost)."""
    try:
        record, _ = read_run(folder)
    except OutputError:
        return False
    return stopped_by_machine(record)


def can_resume(run: Run, folder: Path) -> bool:
    """Whether the runs folder holds a run of this scene stopped from outside that its solver can continue.
    ResumeError when it holds a state its solver could continue but no record that can be read (run.json edited,
    corrupt or removed): a fresh start, or the parked state unpacked over it, would overwrite that state."""
    adapter = REGISTRY[run.solver]
    if not adapter.resumable or not folder.is_dir():
        return False
    try:
        record, _ = read_run(folder)
    except OutputError as exc:
        if adapter.cannot_resume(run.scene, folder):
            return False
        raise ResumeError(f"{exc}; yet {folder} holds a state {adapter.label} could continue from, which a fresh "
                          "start would overwrite: restore its run.json, or move the folder away to start afresh; "
                          "the folder is left as it was") from None
    return stopped_by_machine(record) and not adapter.cannot_resume(run.scene, folder)


def store_run(run: Run, folder: Path, entry: Path) -> str:
    """Store the finished run folder as the run's entry, with the headline of the entry it replaces when that was
    made by other code; return why it could not be stored ("" when it was)."""
    from comparisons.results import errors, read_result
    previous = None
    old = read_result(run, entry.parents[3], "")  # any version: only its numbers are kept
    if old.record is not None and old.record.status == "ok":
        if old.record.code_version != code_version(run.solver):
            swe = read_result(Run(run.campaign, run.tier, run.scene, "swe", run.overrides), entry.parents[3], "")
            previous = headline(old.record, errors(old, swe), time.strftime("%Y-%m-%d"))
    try:
        put(folder, entry, previous)
    except (StoreError, OutputError, OSError) as exc:
        return str(exc)
    discard(run, entry.parents[3])  # the entry supersedes a parked state of the run
    return ""


CODE_CHANGED = ("not run: the {solver} code changed since this validate call began ({then} -> {now}); its workers "
                "hold the modules they imported then, and a run started now would record code it did not run: call "
                "validate again")


def execute(run: Run, out: Path, store: Path, threads: int, event_key: str, reuse: bool = True,
            version: str = "") -> tuple[RunRecord | None, bool, str]:
    """Worker side: one run, unless the store already holds it (another campaign may have just run it), through
    runs.run_scene with `threads` Numba threads or, for VOF, MPI ranks (0 = the worker's own threads, the
    scene's ranks), its console output in `<folder>/log.txt` (so that progress bars of parallel runs do not mix),
    an interrupted SPH run continued from its checkpoint; then its entry stored. A run folder that already holds
    the run, finished ok by accepted code from this scene (its storing failed), is stored without running. Returns
    (record, reused, why it was not stored); (None, False, CODE_CHANGED) without touching the folder when the
    solver's code is no longer `version`, the one the call began with. Tells the client when it starts (a Dask
    event carrying `event_key`), for the progress display."""
    import numba
    from distributed import get_worker
    with contextlib.suppress(ValueError):  # not in a Dask worker (direct call)
        get_worker().log_event(EVENTS, {"key": event_key, "state": "started", "time": time.time()})
    now = code_version(run.solver)
    if version and now != version:
        return None, False, CODE_CHANGED.format(solver=run.solver, then=version, now=now)
    threads = run_threads(run, threads)
    if threads:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    folder, entry = run.folder(out), run.folder(store)
    folder.mkdir(parents=True, exist_ok=True)
    with run_lock(folder):
        versions = accepted_versions(store, run.solver, now)
        digest = run.scene.digest(run.solver)
        done = current_record(entry, versions, digest) if reuse else None
        if done:
            return done, True, ""
        finished = current_record(folder, versions, digest) if reuse else None
        if finished and finished.status == "ok":  # ran to its end, but its storing failed: store it now
            return finished, False, _stored(run, folder, entry)
        if reuse and not _stopped(folder):  # stopped on another machine: its state parked in the store
            unpark(run, folder, store, versions)
        options = RunOptions(progress=False, resume=can_resume(run, folder), ranks=threads)  # VOF: MPI ranks
        with open(folder / "log.txt", "a" if options.resume else "w") as log, contextlib.redirect_stdout(log), \
                contextlib.redirect_stderr(log):
            record = run_scene(run.scene, run.solver, Path(out) / run.campaign / run.tier, options)
        return record, False, _stored(run, folder, entry)


SITTING_MIN = 150.0  # minutes: one budgeted call, a session's working span on these machines


def sittings_text(seconds: list[float], cores: int, sitting_min: float, per_run: int = 1,
                  held: list[int] | None = None) -> str:
    """How many budgeted calls of `sitting_min` runs of these `seconds` each (expected CPU seconds, or measured wall
    seconds with `held`, the cores each run held: its threads or ranks, 1 to `cores`) need at least: the work
    (seconds times the cores held, default one) spread over the cores, and no fewer than the longest run takes on
    the `per_run` cores each run gets (cores // jobs: Numba threads or MPI ranks; a run resumes across calls)."""
    sitting_s = sitting_min * 60
    work = sum(s * min(max(h, 1), cores) for s, h in zip(seconds, held or [1] * len(seconds)))
    n = max(math.ceil(work / (cores * sitting_s)), math.ceil(max(seconds) / (per_run * sitting_s)), 1)
    return (f"at least {n} sitting{'s' if n > 1 else ''} of {sitting_min:g} min on {cores} core{'s' if cores > 1 else ''}"
            + (f", {per_run} per run" if per_run > 1 else ""))


BUDGET_STOP = "stopped at the end of the budget"  # a run's outcome then; an SPH or VOF one is parked
SERIAL_BELOW_PARTICLES = 10_000  # an SPH run with fewer particles runs on one Numba thread


def run_threads(run: Run, threads: int) -> int:
    """The Numba threads (VOF: MPI ranks) a run gets of its worker's `threads` (0: the worker's own): one for an
    SPH run of fewer than SERIAL_BELOW_PARTICLES particles. Its serial parts (wall-particle pressures, the
    Python step loop) and the threads' waits then weigh as much as the pair loop they share: a second thread
    nearly doubles its CPU time for a few per cent of wall time (measured on the h0/80 Martin & Moyce run), and
    waits on a busy machine inflate it severalfold, which would put noise into the cost laws."""
    if run.solver == "sph" and REGISTRY["sph"].estimate(run.scene).dof < SERIAL_BELOW_PARTICLES:
        return 1
    return threads


def _stored(run: Run, folder: Path, entry: Path) -> str:
    """`store_run`, with any error said instead of raised: the finished run folder stays as it is, for a later
    call to store (an error here must never cost the run)."""
    try:
        return store_run(run, folder, entry)
    except Exception as exc:  # noqa: BLE001 - whatever it is, the run's own folder is kept
        return f"not stored ({type(exc).__name__}: {exc}); the run folder {folder} is kept: validate stores it"


@contextlib.contextmanager
def run_lock(folder: Path):
    """An exclusive lock on a run folder (flock on `<folder>/.lock`), held while its run executes: a second
    campaign on the same folders waits for it and then reuses its entry. The kernel releases the lock when the
    process dies, so a killed run leaves none behind."""
    import fcntl
    with open(folder / ".lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def worker_count() -> int:
    """The cores this process may use: the default number of parallel runs."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def worker_threads(jobs: int) -> int:
    """Numba threads per worker so that `jobs` parallel runs share the machine's cores: max(1, cores // jobs)."""
    return max(1, worker_count() // jobs)


@contextlib.contextmanager
def dask_client(jobs: int, scheduler: str | None):
    """A Client of the cluster at `scheduler`, or of a LocalCluster of `jobs` single-threaded worker processes
    whose environment fixes NUMBA_NUM_THREADS (Numba reads it at import). Runs are not retried on another
    worker: a run that kills its worker is reported as failed."""
    import dask
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from None
        with client:
            yield client
        return
    threads = str(worker_threads(jobs))
    env = {"NUMBA_NUM_THREADS": threads, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None, env=env)
        client = Client(cluster)
        try:
            yield client
        finally:  # workers still running a run (a budget's end) are killed; their closing may time out
            with contextlib.suppress(TimeoutError, OSError):
                client.close()
            with contextlib.suppress(TimeoutError, OSError):
                cluster.close()


MIN_SEGMENT_S = 600.0  # the least a worker's time left must be to start a run that cannot end in the budget


def plan(runs: list[Run], seconds: dict[str, float], workers: int, budget_s: float | None,
         resumed: frozenset[str] = frozenset(), segments: bool = True) -> list[Run]:
    """The runs to start, in order: the analytical ones first (the references of every other run, seconds),
    then the runs that continue where they stopped (`resumed`, by label), least left first, so that a sitting
    stores them before anything else, then, without a budget, the longest first (the last to start are the
    shortest: the workers end together). With a budget, the shortest first, and only those that by `seconds`
    (expected wall seconds per run label) end within it when each starts on the first free worker: the most runs
    a sitting can store, and a run whose estimate is low delays only the longer ones (a longest-first choice let
    one underestimated run use up a sitting that would have held every short one). Then, on each worker left with
    at least MIN_SEGMENT_S, the longest run that does not fit and can resume (SPH, VOF): it runs to the budget's
    end and continues where it stopped in a later call, so that a run longer than any sitting is built up over
    sittings. Without `segments` only runs that end within the budget are started (a machine's last sitting: the
    runs folder that a stopped run would resume from does not outlive the machine)."""
    sign = -1.0 if budget_s is None else 1.0
    order = sorted(runs, key=lambda r: (not REGISTRY[r.solver].reference, r.label not in resumed,
                                        seconds[r.label] if r.label in resumed else sign * seconds[r.label]))
    if budget_s is None:
        return order
    free = [0.0] * max(workers, 1)
    chosen, too_long = [], []
    for run in order:
        i = int(np.argmin(free))
        if free[i] + seconds[run.label] <= budget_s:
            free[i] += seconds[run.label]
            chosen.append(run)
        elif segments and REGISTRY[run.solver].resumable:
            too_long.append(run)
    for run in sorted(too_long, key=lambda r: (r.label not in resumed, -seconds[r.label])):  # the longest first
        i = int(np.argmin(free))
        if budget_s - free[i] >= MIN_SEGMENT_S:
            free[i] = budget_s
            chosen.append(run)
    return chosen


class Progress:
    """Campaign display: runs done, running, failed, and the time left (the remaining runs' expected wall
    seconds over the workers)."""

    def __init__(self, keys: dict[str, Run], workers: int, show: bool, expected: dict[str, float]):
        from tqdm import tqdm
        self.keys, self.workers, self.expected = keys, max(workers, 1), expected
        self.started: dict[str, float] = {}
        self.done: dict[str, RunRecord | None] = {}
        self.lines = show and not sys.stderr.isatty()  # a log, not a terminal: one line per finished run
        self.bar = tqdm(total=len(keys), unit="run", desc="campaign", disable=not show or self.lines,
                        bar_format="{desc}: {n}/{total} done |{bar}| {elapsed} {postfix}")
        self.show()

    def start(self, key: str, when: float):
        self.started.setdefault(key, when)
        self.show()

    def finish(self, key: str, record: RunRecord | None, why: str = ""):
        """A run ended with `record`, or was not run (None, and `why`)."""
        self.done[key] = record
        self.bar.update(1)
        self.show()
        if self.lines:
            said = f"{record.status} ({record.wall_s:.1f} s){' ' + record.reason if record.reason else ''}" \
                if record else why
            print(f"[{len(self.done)}/{len(self.keys)}] {self.keys[key].label}: {said}; {self.summary()}",
                  file=sys.stderr, flush=True)

    def time_left(self) -> float:
        now = time.time()
        left = sum(max(self.expected[self.keys[k].label] - (now - self.started.get(k, now)), 0.0)
                   for k in self.keys if k not in self.done)
        return left / self.workers

    def summary(self) -> str:
        running = len(set(self.started) - set(self.done))
        failed = sum(r is not None and r.status == "failed" for r in self.done.values())
        eta = time.strftime("%H:%M:%S", time.gmtime(self.time_left()))
        return f"running {running}, failed {failed}, time left ~{eta}"

    def show(self):
        self.bar.set_postfix_str(self.summary())

    def close(self):
        self.bar.close()


def validate(campaign: Campaign, out: str | os.PathLike = "runs", store: str | os.PathLike | None = None,
             jobs: int = 1, scheduler: str | None = None, progress: bool = True,
             budget_s: float | None = None, fresh: bool = False, segments: bool = True) -> list[ValidatedRun]:
    """Run every run of the campaign whose store entry is missing or stale (all of them with `fresh`), storing
    each as it ends, within `budget_s` seconds of wall time when given (module docstring); then, with what is
    left of the budget, the fallback runs that a run of this call made needed by failing on its own; without
    `segments`, no run that the budget cannot see to its end is started (`plan`). Return each
    run's outcome. `store` defaults to `<out>/store`. (`out` is made absolute: openfoam_cases.runner passes the
    case folder to interFoam from inside that folder.)"""
    started = time.monotonic()
    out = Path(out).resolve()
    store = Path(store).resolve() if store is not None else out / "store"
    versions = {solver: accepted_versions(store, solver, code_version(solver)) for solver in SOLVERS}
    outcomes: dict[str, ValidatedRun] = {}
    waits = fallback_waits(campaign, store, versions)
    _run_round(campaign, _to_run(campaign.runs, waits, store, versions, fresh, outcomes), out, store, jobs,
               scheduler, progress, budget_s, fresh, outcomes, segments)
    now = fallback_waits(campaign, store, versions)
    for label, (spared, why) in now.items():  # what this call's runs decided
        if label in outcomes and outcomes[label].waiting:
            outcomes[label].waiting, outcomes[label].spared = why, spared
    needed = [r for r in campaign.runs if r.label in set(waits) - set(now)]
    left = None if budget_s is None else budget_s - (time.monotonic() - started)
    if needed and (left is None or left >= MIN_SEGMENT_S):
        _run_round(campaign, _to_run(needed, {}, store, versions, fresh, outcomes), out, store, jobs, scheduler,
                   progress, left, fresh, outcomes, segments)
    for run in (r for r in needed if outcomes[r.label].waiting):
        outcomes[run.label] = ValidatedRun(run, None, False, "needed now (the run it stands in for failed on its "
                                           "own), deferred to a later call: the budget is spent")
    for o in outcomes.values():  # the cluster is closed: the stopped runs' folders are still
        if o.store_problem == BUDGET_STOP:
            o.store_problem += "; " + park(o.run, o.run.folder(out), store)
    return [outcomes[r.label] for r in campaign.runs if r.label in outcomes]


def _to_run(runs: list[Run], waits: dict[str, tuple[bool, str]], store: Path, versions: dict[str, frozenset[str]],
            fresh: bool, outcomes: dict[str, ValidatedRun]) -> list[Run]:
    """The runs that need running; the outcome of each other one goes into `outcomes`: current in the store
    (copied there first from another campaign's entry of the same scene, solver and code when there is one), or
    a fallback not needed (`waits`)."""
    todo = []
    twins = None if fresh else _current_entries(store, versions)
    for run in runs:
        entry, digest = run.folder(store), run.scene.digest(run.solver)
        if run.label in waits:  # a fallback not needed is neither run nor copied
            outcomes[run.label] = ValidatedRun(run, None, False, waiting=waits[run.label][1],
                                               spared=waits[run.label][0])
            continue
        record = None if fresh else current_record(entry, versions[run.solver], digest)
        twin = None if fresh or record else twins.get((run.solver, digest))
        if twin:  # the same scene run by the same code for another campaign: stored here too, not run again
            problem = store_run(run, twin, entry)
            record = None if problem else current_record(entry, versions[run.solver], digest)
        if record:
            outcomes[run.label] = ValidatedRun(run, record, True)
        else:
            todo.append(run)
    return todo


def _run_round(campaign: Campaign, todo: list[Run], out: Path, store: Path, jobs: int, scheduler: str | None,
               progress: bool, budget_s: float | None, fresh: bool, outcomes: dict[str, ValidatedRun],
               segments: bool = True):
    """Run `todo` on a Dask cluster within `budget_s` (`plan`, with or without `segments`), each outcome into
    `outcomes`."""
    from comparisons.machine import calibration_seconds
    if not todo:
        return
    started = time.monotonic()
    for run in todo:  # before any run starts: ResumeError for a state whose record is refused (can_resume)
        can_resume(run, run.folder(out))
    model = CostModel.fitted(store, calibration_seconds()).scaled(campaign, store)
    threads = worker_threads(jobs)
    left = {r.label: left_share(r, out, store) for r in todo}
    own = {r.label: run_threads(r, threads) for r in todo}
    seconds = {r.label: model.cpu_seconds(r) * left[r.label] / own[r.label] for r in todo}
    with dask_client(jobs, scheduler) as client:
        workers = sum(client.nthreads().values()) or jobs
        chosen = plan(todo, seconds, workers, budget_s, frozenset(k for k, v in left.items() if v < 1.0), segments)
        for run in todo:
            if run not in chosen:
                outcomes[run.label] = ValidatedRun(run, None, False, estimate_s=seconds[run.label] * own[run.label])
        keys = {f"{EVENTS}-{r.label}-{uuid.uuid4().hex[:8]}": r for r in chosen}
        bar = Progress(keys, workers, progress, seconds)
        client.subscribe_topic(EVENTS, lambda event: bar.start(event[1]["key"], event[1]["time"]))
        began = {solver: code_version(solver) for solver in {r.solver for r in chosen}}
        futures = {client.submit(execute, run, out, store, 0 if scheduler else threads, key, not fresh,
                                 began[run.solver], key=key, pure=False): key for key, run in keys.items()}
        deadline = None if budget_s is None else started + budget_s
        try:
            _collect(futures, keys, out, outcomes, bar, deadline)
        finally:
            bar.close()
            client.cancel(list(futures))


def _collect(futures: dict, keys: dict[str, Run], out: Path, outcomes: dict, bar: Progress, deadline: float | None):
    """Each run's outcome as it ends, until all have or the deadline passes (the rest are then deferred)."""
    from distributed import wait
    pending = set(futures)
    while pending:
        timeout = None if deadline is None else max(deadline - time.monotonic(), 0.0)
        try:
            done, pending = wait(pending, timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:  # distributed.wait raises at its timeout instead of returning nothing done
            done = set()
        for future in done:
            key, run = futures[future], keys[futures[future]]
            try:
                record, reused, problem = future.result()
            except Exception as exc:  # the worker died or the task could not run: say so in the folder
                record, reused, problem = _unfinished(run, f"failed in the cluster: {type(exc).__name__}: {exc}"), \
                    False, "not stored: the run did not end"
                if not _finished(run.folder(out)):  # a run that ended keeps its record and tables
                    write_run(run.folder(out), record, {})
            outcomes[run.label] = ValidatedRun(run, record, reused, problem)
            bar.finish(key, record, problem)
        if not done and deadline is not None and time.monotonic() >= deadline:
            for future in pending:  # stopped by the budget: no entry; an SPH or VOF run resumes where it stopped
                run = keys[futures[future]]
                outcomes[run.label] = ValidatedRun(run, None, False, BUDGET_STOP)
            return
