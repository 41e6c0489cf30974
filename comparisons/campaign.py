"""Campaigns: a set of scenes x solvers x resolution tiers, declared in a TOML file, run in parallel with a cache.

A campaign file (`scenes/campaigns/<name>.toml`; the file's stem is the campaign's name):

    about = "what the campaign is for"
    expected_runtime = "about 2 minutes on 2 cores"
    scenes = ["exp_koshizuka_oka.toml", "sec3_wet_bed_h1_4.5.toml"]   # relative to scenes/
    solvers = ["swe", "sph", "openfoam"]                                # default: all three

    [overrides."sec3_wet_bed_h1_4.5.toml"]   # optional: changes to one scene, in every tier
    output = { end_time = 4.0, times = [2.0, 3.0, 4.0] }

    [tiers.h0_20]            # a resolution tier; its name names the folder runs/<campaign>/<tier>/
    per_h0 = 20              # sph.dr = openfoam.cell = h0 / 20 in each scene (0 or absent: the scene's own)
    scenes = ["exp_koshizuka_oka.toml"]     # optional: the tier runs only these of the campaign's scenes
    solvers = ["swe", "sph"]                # optional: and only these of its solvers
    sph = { dt = 0.0 }       # any other scene keys, merged into every scene of the tier

A scene is loaded with its overrides merged in (scene file <- overrides.<file> <- tier tables <- per_h0), so
that they pass the scene loader's checks. A tier whose SPH spacing does not divide a water depth is refused:
the SPH lattice holds whole layers of particles, so it would simulate another depth than the scene's.

A run is one (tier, scene, solver) and writes the common output files to
`<out>/<campaign>/<tier>/<scene>/<solver>/`. A run whose folder holds an `ok` record with the same scene
digest (the scene with its overrides, less other solvers' tables) and the same code version is reused; every
other run is executed, in worker processes of a Dask cluster: a LocalCluster of `jobs` workers by default, or
the cluster of `scheduler` (whose workers must see the same `out` folder and have the project installed).
A worker takes the run folder's lock (`run_lock`) and, unless another campaign on the same `out` has just
finished the run, runs it; the run first writes a `failed` record ("did not finish"), which it replaces when it
ends, so that an interrupted run or a lost worker never leaves a half-written result that a report would read
as good.
"""
from __future__ import annotations

import contextlib
import os
import sys
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

from comparisons.adapters import REGISTRY, SOLVERS
from comparisons.adapters.base import RunOptions
from comparisons.contract import OutputError, RunRecord, code_version, read_run, write_run
from comparisons.effects import scene_effects
from comparisons.runs import run_folder, run_scene
from comparisons.scene import (FOLDER_NAME_RULE, REQUIRED, Collector, Key, Scene, SceneError, flat_keys,
                               is_folder_name, merge, read_scene_file, read_toml, scene_from_data)

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
CAMPAIGNS = SCENES / "campaigns"
EVENTS = "dambreak-run"  # Dask event topic: a worker says when it starts a run

CAMPAIGN_KEYS = {
    "about": Key(str, "", "-", "what the campaign is for"),
    "expected_runtime": Key(str, "", "-", "rough wall time of the whole campaign"),
    "scenes": Key(("list", str), REQUIRED, "-", "scene files, relative to scenes/"),
    "solvers": Key(("list", str), list(SOLVERS), "-", "solvers to run", {"choices": SOLVERS}),
}
TIER_KEYS = {
    "per_h0": Key(float, 0.0, "-", "sph.dr = openfoam.cell = h0 / per_h0; 0 = the scene's own", {"ge": 0.0}),
    "scenes": Key(("list", str), [], "-", "the campaign's scenes that this tier runs; [] = all"),
    "solvers": Key(("list", str), [], "-", "the campaign's solvers that this tier runs; [] = all",
                   {"choices": SOLVERS}),
}
GRID_SOLVERS = tuple(a for a in REGISTRY.values() if not a.reference)  # per_h0 sets their grid size


class CampaignError(ValueError):
    """A campaign file that cannot be used; one line per problem, naming the file, the key and the value."""


class ClusterError(RuntimeError):
    """The Dask scheduler given with --scheduler cannot be reached."""


@dataclass(frozen=True)
class Run:
    """One (tier, scene, solver) of a campaign."""
    campaign: str
    tier: str
    scene: Scene
    solver: str
    overrides: dict  # what the tier changed in the scene file, as nested tables

    def folder(self, out: Path) -> Path:
        return run_folder(self.scene, self.solver, Path(out) / self.campaign / self.tier)

    @property
    def label(self) -> str:
        return f"{self.tier}/{self.scene.name}/{self.solver}"

    def resolution(self) -> float:
        """The run's grid size in m: particle spacing, cell size or SWE sampling interval."""
        return REGISTRY[self.solver].resolution(self.scene)

    def work(self) -> float:
        """Relative cost (the adapter's cost model); used to order the runs and to scale the time left from the
        runs already done."""
        return REGISTRY[self.solver].work(self.scene)


@dataclass(frozen=True)
class Campaign:
    path: Path
    name: str
    about: str
    expected_runtime: str
    solvers: tuple[str, ...]
    tiers: dict[str, dict]                # tier -> its table in the file
    scenes: dict[str, tuple[tuple[Scene, dict], ...]]  # tier -> (scene with overrides applied, overrides)

    @property
    def runs(self) -> list[Run]:
        return [Run(self.name, tier, scene, solver, overrides) for tier, scenes in self.scenes.items()
                for scene, overrides in scenes for solver in self.solvers
                if solver in (self.tiers[tier].get("solvers") or self.solvers)]


def campaign_path(name_or_path: str | os.PathLike) -> Path:
    """`smoke` -> scenes/campaigns/smoke.toml; an existing path is taken as it is."""
    path = Path(name_or_path)
    return path if path.suffix == ".toml" or path.exists() else CAMPAIGNS / f"{name_or_path}.toml"


def tier_overrides(tier: dict, scene_overrides: dict, h0: float | None) -> dict:
    """A scene's overrides in a tier: the campaign's overrides of that scene, then the tier's scene tables,
    then per_h0 as sph.dr and openfoam.cell (= h0 / per_h0)."""
    out = merge(scene_overrides, {k: v for k, v in tier.items() if k not in TIER_KEYS})
    n = tier.get("per_h0") or 0.0
    if n and h0:
        out = merge(out, {a.name: {a.resolution_key.split(".")[1]: h0 / n} for a in GRID_SOLVERS})
    return out


def _h0(data: dict) -> float | None:
    """water.h0 of a scene's tables before any check (None when it is not a positive number: the scene loader
    says why)."""
    water = data.get("water")
    h0 = water.get("h0") if isinstance(water, dict) else None
    return h0 if isinstance(h0, (int, float)) and not isinstance(h0, bool) and h0 > 0 else None


def load_campaign(name_or_path: str | os.PathLike, limits: bool = True) -> Campaign:
    """Read and check a campaign file and every scene of every tier for the solvers that run it (with `limits`,
    also each run's estimated memory and CPU time: `scene.scene_from_data`); raise CampaignError naming each
    problem."""
    path = campaign_path(name_or_path)
    col = Collector(path)
    if not is_folder_name(path.stem):
        raise CampaignError(f"{path}: the campaign's name {path.stem!r} (its file's stem) {FOLDER_NAME_RULE}")
    try:
        data = read_toml(path)
    except FileNotFoundError:
        known = ", ".join(sorted(p.stem for p in CAMPAIGNS.glob("*.toml")))
        raise CampaignError(f"{path}: no such campaign file (shipped campaigns: {known})") from None
    except (OSError, ValueError) as exc:
        raise CampaignError(f"{path}: {exc}") from None
    top = col.table(data, "", CAMPAIGN_KEYS, skip={"tiers", "overrides"})
    listed = top.get("scenes", [])
    if "scenes" in top and not listed:
        col.bad("scenes", [], "must name at least one scene file")
    for file in listed:
        if not (SCENES / file).is_file():
            col.bad("scenes", file, f"no such scene file {SCENES / file}")
    if "solvers" in top and not top["solvers"]:
        col.bad("solvers", [], "must name at least one of " + ", ".join(SOLVERS))
    overrides = col.sub(data, "overrides")
    for file, table in overrides.items():
        if file not in listed:
            col.bad(f"overrides.{file}", table, "must name one of the campaign's scenes: " + ", ".join(listed))
        elif not isinstance(table, dict):
            col.bad(f"overrides.{file}", table, f'must be a table [overrides."{file}"] of scene keys')
    tiers_raw = col.sub(data, "tiers")
    if "tiers" not in data or data["tiers"] == {}:
        col.bad("tiers", data.get("tiers", REQUIRED), "needs at least one table [tiers.<name>]")
    tiers: dict[str, dict] = {}
    for name, tier in tiers_raw.items():
        if not is_folder_name(name):
            col.bad(f"tiers.{name!r}", tier, f"the tier name {FOLDER_NAME_RULE}")
            continue
        if not isinstance(tier, dict):
            col.bad(f"tiers.{name}", tier, f"must be a table [tiers.{name}]")
            continue
        checked = col.table(tier, f"tiers.{name}", TIER_KEYS, skip={k for k in tier if k not in TIER_KEYS})
        for k, v in tier.items():
            if k not in TIER_KEYS and not isinstance(v, dict):
                col.bad(f"tiers.{name}.{k}", v, "must be per_h0, scenes, or a scene table such as "
                        f"tiers.{name}.sph = {{ dr = 0.01 }}")
        for solver in checked.get("solvers", []):
            if solver not in top.get("solvers", SOLVERS):
                col.bad(f"tiers.{name}.solvers", solver, "must be one of the campaign's solvers: "
                        + ", ".join(top.get("solvers", SOLVERS)))
        for file in checked.get("scenes", []):
            if file not in listed:
                col.bad(f"tiers.{name}.scenes", file, "must be one of the campaign's scenes: " + ", ".join(listed))
        if tier.get("per_h0") and any(a.resolution_key.split(".")[1] in tier.get(a.name, {}) for a in GRID_SOLVERS):
            keys = " and ".join(a.resolution_key for a in GRID_SOLVERS)
            col.bad(f"tiers.{name}.per_h0", tier["per_h0"], f"sets {keys}: give either per_h0 or those keys, not both")
        tiers[name] = tier
    if col.problems:
        raise CampaignError("\n".join(col.problems))

    solvers = tuple(dict.fromkeys(top["solvers"]))
    scenes: dict[str, tuple[tuple[Scene, dict], ...]] = {}
    files: dict[str, dict] = {}  # each scene file read once
    for tier_name, tier in tiers.items():
        loaded = []
        for file in tier.get("scenes") or listed:
            mine = overrides.get(file, {})
            try:
                if file not in files:
                    files[file] = read_scene_file(SCENES / file)
                data = files[file]
                changes = tier_overrides(tier, mine, _h0(merge(data, tier_overrides(tier, mine, None))))
                scene = scene_from_data(SCENES / file, data, changes, tuple(tier.get("solvers") or solvers), limits)
            except SceneError as exc:
                col.problems += [f"{path}: tier '{tier_name}': {line}" for line in str(exc).splitlines()]
                continue
            if scene.front_reference == "swe" and "swe" not in solvers:
                col.bad("solvers", top["solvers"], f"must include 'swe': {file} compares its fronts with the SWE "
                        "run (reference.front = 'swe')")
            loaded.append((scene, changes))
        names = [s.name for s, _ in loaded]
        for n in sorted({n for n in names if names.count(n) > 1}):
            col.bad("scenes", listed, f"two scene files have the name '{n}' (it names the run folder)")
        scenes[tier_name] = tuple(loaded)
    if col.problems:
        raise CampaignError("\n".join(dict.fromkeys(col.problems)))
    return Campaign(path=path, name=path.stem, about=top["about"], expected_runtime=top["expected_runtime"],
                    solvers=solvers, tiers=tiers, scenes=scenes)


# --- the cache ------------------------------------------------------------------------------------------------
def cached(run: Run, out: Path, version: str) -> RunRecord | None:
    """The run's record when its folder holds a complete `ok` result of the same scene digest and code version."""
    try:
        record, _ = read_run(run.folder(out), expect_version=version)
    except OutputError:
        return None
    ok = record.status == "ok" and record.scene_digest == run.scene.digest(run.solver)
    return record if ok else None


def _previous_wall(run: Run, out: Path) -> float | None:
    """Wall seconds of the `ok` run that the folder held before (any version or setting), for the time left."""
    try:
        record, _ = read_run(run.folder(out))
    except OutputError:
        return None
    return record.wall_s if record.status == "ok" else None


def _unfinished(run: Run, why: str) -> RunRecord:
    """The `failed` record that stands in a run's folder until the run replaces it."""
    return RunRecord(scene=run.scene.name, scene_file=str(run.scene.path), scene_digest=run.scene.digest(run.solver),
                     solver=run.solver, status="failed", reason=why, effects=scene_effects(run.scene),
                     parameters=asdict(REGISTRY[run.solver].settings(run.scene)))


# --- execution ------------------------------------------------------------------------------------------------
def execute(run: Run, out: Path, threads: int, event_key: str) -> RunRecord:
    """Worker side: one run through runs.run_scene, with `threads` Numba threads (0 = the worker's own), its
    console output in `<folder>/log.txt` (so that progress bars of parallel runs do not mix). Tells the client
    when it starts (a Dask event carrying `event_key`), for the progress display."""
    import numba
    from distributed import get_worker
    with contextlib.suppress(ValueError):  # not in a Dask worker (direct call)
        get_worker().log_event(EVENTS, {"key": event_key, "state": "started", "time": time.time()})
    if threads:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    folder = run.folder(out)
    folder.mkdir(parents=True, exist_ok=True)
    with run_lock(folder):
        done = cached(run, out, code_version(run.solver))  # another campaign on this folder may have run it
        if done:
            return done
        with open(folder / "log.txt", "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            return run_scene(run.scene, run.solver, Path(out) / run.campaign / run.tier, RunOptions(progress=False))


@contextlib.contextmanager
def run_lock(folder: Path):
    """An exclusive lock on a run folder (flock on `<folder>/.lock`), held while its run executes: a second
    campaign on the same --out waits for it and then reuses its result. The kernel releases the lock when the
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
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                         env=env) as cluster, Client(cluster) as client:
        yield client


@dataclass
class ValidatedRun:
    """A campaign run after `validate`: its record, and whether it was reused from the cache."""
    run: Run
    record: RunRecord
    cached: bool


class Progress:
    """Campaign display: runs done, running, failed, and the time left: the remaining runs' wall seconds
    (each run's previous wall time when its folder had one, else its work scaled by the seconds per unit of
    work of the same solver's runs done) over the number of workers."""

    def __init__(self, keys: dict[str, Run], workers: int, show: bool, previous: dict[str, float]):
        from tqdm import tqdm
        self.keys, self.workers, self.previous = keys, max(workers, 1), previous
        self.started: dict[str, float] = {}
        self.done: dict[str, RunRecord] = {}
        self.lines = show and not sys.stderr.isatty()  # a log, not a terminal: one line per finished run
        self.bar = tqdm(total=len(keys), unit="run", desc="campaign", disable=not show or self.lines,
                        bar_format="{desc}: {n}/{total} done |{bar}| {elapsed} {postfix}")
        self.show()

    def start(self, key: str, when: float):
        self.started.setdefault(key, when)
        self.show()

    def finish(self, key: str, record: RunRecord):
        self.done[key] = record
        self.bar.update(1)
        self.show()
        if self.lines:
            print(f"[{len(self.done)}/{len(self.keys)}] {self.keys[key].label}: {record.status} "
                  f"({record.wall_s:.1f} s){' ' + record.reason if record.reason else ''}; {self.summary()}",
                  file=sys.stderr, flush=True)

    def time_left(self) -> float | None:
        done = [(r, self.done[k]) for k, r in self.keys.items() if k in self.done]
        rate = {}
        for solver in SOLVERS:
            pairs = [(r.work(), rec.wall_s) for r, rec in done if r.solver == solver and rec.status == "ok"]
            if pairs:
                rate[solver] = sum(w for _, w in pairs) / max(sum(w for w, _ in pairs), 1e-30)
        left = 0.0
        now = time.time()
        for k, r in self.keys.items():
            if k in self.done:
                continue
            if k in self.previous:
                est = self.previous[k]
            elif r.solver in rate:
                est = r.work() * rate[r.solver]
            else:
                return None  # no earlier wall time and no finished run of this solver to scale from
            left += max(est - (now - self.started[k]), 0.0) if k in self.started else est
        return left / self.workers

    def summary(self) -> str:
        running = len(set(self.started) - set(self.done))
        failed = sum(r.status == "failed" for r in self.done.values())
        left = self.time_left()
        eta = "?" if left is None else time.strftime("%H:%M:%S", time.gmtime(left))
        return f"running {running}, failed {failed}, time left ~{eta}"

    def show(self):
        self.bar.set_postfix_str(self.summary())

    def close(self):
        self.bar.close()


def validate(campaign: Campaign, out: str | os.PathLike = "runs", jobs: int = 1, scheduler: str | None = None,
             progress: bool = True) -> list[ValidatedRun]:
    """Run every run of the campaign that its cache cannot supply; return each run's outcome. (`out` is made
    absolute: openfoam_cases.runner passes the case folder to interFoam from inside that folder.)"""
    out = Path(out).resolve()
    versions = {solver: code_version(solver) for solver in SOLVERS}
    outcomes: dict[str, ValidatedRun] = {}
    todo = []
    for run in campaign.runs:
        record = cached(run, out, versions[run.solver])
        if record:
            outcomes[run.label] = ValidatedRun(run, record, True)
        else:
            todo.append(run)
    if not todo:
        return [outcomes[r.label] for r in campaign.runs]
    # the analytical runs first (seconds; the references of every other run, so that an interrupted campaign
    # can still be reported), then the longest first, so that the last runs to finish are short
    todo.sort(key=lambda r: (r.solver != "swe", -r.work()))
    with dask_client(jobs, scheduler) as client:
        workers = sum(client.nthreads().values()) or jobs
        threads = 0 if scheduler else worker_threads(jobs)
        keys = {f"{EVENTS}-{r.label}-{uuid.uuid4().hex[:8]}": r for r in todo}
        bar = Progress(keys, workers, progress, {k: w for k, r in keys.items() if (w := _previous_wall(r, out))})
        client.subscribe_topic(EVENTS, lambda event: bar.start(event[1]["key"], event[1]["time"]))
        from distributed import as_completed
        futures = {client.submit(execute, run, out, threads, key, key=key, pure=False): key
                   for key, run in keys.items()}
        try:
            for future in as_completed(futures):
                key, run = futures[future], keys[futures[future]]
                try:
                    record = future.result()
                except Exception as exc:  # the worker died or the task could not run: say so in the folder
                    record = _unfinished(run, f"failed in the cluster: {type(exc).__name__}: {exc}")
                    write_run(run.folder(out), record, {})
                outcomes[run.label] = ValidatedRun(run, record, False)
                bar.finish(key, record)
        finally:
            bar.close()
    return [outcomes[r.label] for r in campaign.runs]


def overrides_text(run: Run) -> str:
    """The tier's overrides of a run's scene as `key = value`, for captions."""
    return ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v!r}"
                     for k, v in flat_keys(run.overrides).items()) or "none"
