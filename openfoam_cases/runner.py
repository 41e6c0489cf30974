"""Run a written dam-break case: blockMesh, cell centres, (decomposePar), interFoam per segment,
(reconstructPar), each with its log in the case folder; or continue a stopped one from its last complete written
time (`resume_problem`, `run_case(resume=True)`).

The solver's log is followed while it runs: "Time = " drives the progress bar and counts the steps;
"deltaT = ", "Courant Number ... max:" and "Min(alpha.water) = ... Max(alpha.water) = " are recorded. A run
is stopped and reported as failed when the solver exits with an error (the reason is taken from the log:
FOAM FATAL ERROR, floating point exception, a killed process), when the time step falls below the case's
floor, when the Courant number exceeds COURANT_BLOWUP times maxCo, when NaN appears, when the log stays
silent for `stall_s` seconds, or when the run passes `timeout_s`.

Every interFoam segment already restarts from the latest written time, so a run stopped from outside (a budget,
a lost machine) can continue from its last complete write: `progress.json` in the case folder holds the case's
digest, its ranks and, for each written time, the wall and CPU seconds the run had spent to reach it over all its
segments (read from the finished tools' rusage and the live solver's /proc entries when the time folder appears).
A resumed run discards what came after that time (later time folders, their probe output, the log's later steps,
kept in log.interFoam.discarded) and adds those seconds to its own: its cost is that of the work its result holds.
It may continue on other ranks than it stopped on: the kept writes are brought back into the case folder and the
restart write decomposed anew; `reconstructed_copy` makes a copy of a decomposed stopped run on one rank.
"""
from __future__ import annotations

import ctypes
import gzip
import hashlib
import json
import math
import os
import re
import resource
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from openfoam_cases.case import (TIME_PRECISION, TRACERS, DamBreakCase, write_case, write_control,
                                 write_decomposition)

INSTALL_HINT = ("install OpenFOAM (Debian 12 / Ubuntu: `sudo apt-get install openfoam`, which gives v1912, "
                "or `make openfoam`) or put the folder holding interFoam on PATH")
DEBIAN_PROJECT_DIR = "/usr/share/openfoam"  # where Debian's package keeps etc/controlDict
COURANT_BLOWUP = 20.0  # an adjustable step keeps Co near maxCo; 20 times over it is divergence, not a transient
POLL_S = 0.2

_BUILD = re.compile(r"^Build\s*:\s*(.+)")
_TIME = re.compile(r"^Time = (\S+)")
_DT = re.compile(r"^deltaT = (\S+)")
_CO = re.compile(r"^Courant Number mean: (\S+) max: (\S+)")
_ALPHA_CO = re.compile(r"^Interface Courant Number mean: (\S+) max: (\S+)")
_ALPHA = re.compile(r"Min\(alpha\.water\) = (\S+)\s+Max\(alpha\.water\) = (\S+)")
_NAN = re.compile(r"\bnan\b", re.I)
_MPI_SIGNAL = re.compile(r"exited on signal (\d+)")
_MPI_REPORT = re.compile(r"^\s*(?:mpirun|ORTE|MPI_ABORT|Primary job)\b", re.M)  # mpirun's lines: a rank failed
PROGRESS = "progress.json"  # in the case folder (module docstring)
WRITE_POLL_S = 0.5  # how often a running segment is looked at for new time folders
RESTART_FIELDS = ("alpha.water", "U", "p_rgh", "phi")  # what interFoam reads at a restart (and the tracers)
FILE_END = b"// ****"  # the closing comment OpenFOAM ends every field file with: a file without it is cut short


class FoamNotFound(RuntimeError):
    """OpenFOAM (an executable, or its etc folder) is not installed where the runner looks."""


def foam_environment(env: dict | None = None) -> dict:
    """The environment the OpenFOAM tools run in: `env` (default os.environ) plus WM_PROJECT_DIR, which
    every v1912 tool needs to find etc/controlDict; Debian's package does not set it, so it defaults to
    /usr/share/openfoam when that holds etc/controlDict."""
    env = dict(os.environ if env is None else env)
    if not env.get("WM_PROJECT_DIR"):
        if not (Path(DEBIAN_PROJECT_DIR) / "etc" / "controlDict").is_file():
            raise FoamNotFound("WM_PROJECT_DIR is not set and " + DEBIAN_PROJECT_DIR + "/etc/controlDict is "
                               "missing: source OpenFOAM's etc/bashrc, or " + INSTALL_HINT)
        env["WM_PROJECT_DIR"] = DEBIAN_PROJECT_DIR
    return env


def find_tool(name: str, env: dict) -> str:
    """Full path of an OpenFOAM (or MPI) executable on env's PATH; FoamNotFound naming the PATH if absent."""
    path = env.get("PATH", "")
    found = shutil.which(name, path=path)
    if not found:
        raise FoamNotFound(f"{name} not found on PATH ({path or 'empty'}): {INSTALL_HINT}")
    return found


@dataclass
class FoamRun:
    """What a run did. status: 'ok' or 'failed' (then `reason` says why, from the log); build: the
    solver's "Build" line (OpenFOAM version and patch)."""
    status: str
    reason: str = ""
    cells: int = 0
    ranks: int = 1
    steps: int = 0
    sim_time: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    min_dt: float = math.inf
    max_courant: float = 0.0
    max_interface_courant: float = 0.0
    alpha_min: float = math.inf
    alpha_max: float = -math.inf
    build: str = ""
    logs: list[str] = field(default_factory=list)
    earlier_wall_s: float = 0.0  # of wall_s and cpu_s (totals over all segments): what earlier calls spent
    earlier_cpu_s: float = 0.0
    resumed_at: list[float] = field(default_factory=list)  # the simulated times it continued from


class _Failure(Exception):
    """A tool or the solver failed; the message is the reason for the run record."""


class _SolverLog:
    """Parse the solver's log lines as they arrive; raise _Failure on divergence."""

    def __init__(self, case: DamBreakCase, result: FoamRun, bar: tqdm):
        self.case, self.result, self.bar = case, result, bar
        self.co_limit = COURANT_BLOWUP * case.settings.max_co

    def __call__(self, line: str) -> None:
        r = self.result
        if _NAN.search(line):
            raise _Failure(f"NaN in the solver output at t = {r.sim_time:.6g} s: {line.strip()}")
        if m := _TIME.match(line):
            r.steps += 1
            r.sim_time = float(m.group(1))
            self.bar.update(min(r.sim_time, self.case.end_time) - self.bar.n)
        elif m := _DT.match(line):
            dt = float(m.group(1))
            r.min_dt = min(r.min_dt, dt)
            if self.case.fixed_dt is None and dt < self.case.dt_floor:
                raise _Failure(f"time step collapsed to {dt:.3g} s (floor {self.case.dt_floor:.3g} s) at "
                               f"t = {r.sim_time:.6g} s, max Courant {r.max_courant:.3g}: the run diverged")
        elif m := _CO.match(line):
            co = float(m.group(2))
            r.max_courant = max(r.max_courant, co)
            if co > self.co_limit:
                raise _Failure(f"Courant number {co:.3g} at t = {r.sim_time:.6g} s exceeds {COURANT_BLOWUP:g} x "
                               f"maxCo ({self.co_limit:.3g}): the run diverged")
        elif m := _ALPHA_CO.match(line):
            r.max_interface_courant = max(r.max_interface_courant, float(m.group(2)))
        elif m := _ALPHA.search(line):
            r.alpha_min = min(r.alpha_min, float(m.group(1)))
            r.alpha_max = max(r.alpha_max, float(m.group(2)))
        elif m := _BUILD.match(line):
            r.build = m.group(1).strip()


def _log_reason(log: Path, rc: int, tool: str, sim_time: float | None, since: int = 0,
                mpi: bool = False) -> str:
    """Why a tool ended with exit status rc (negative: killed by that signal), from what this call wrote to its log
    (from byte `since`). Under mpirun (`mpi`), status 1 with nothing from mpirun is mpirun itself stopped by a
    signal (it passes it on to the ranks and reports nothing); a rank that fails on its own makes mpirun say so."""
    text = log.read_bytes()[since:].decode(errors="replace") if log.exists() else ""
    at = f" at t = {sim_time:.6g} s" if sim_time is not None else ""
    noticed = _MPI_SIGNAL.search(text)
    signum = -rc if rc < 0 else int(noticed.group(1)) if noticed else None
    if signum == signal.SIGFPE or "sigFpe::sigHandler" in text:
        return f"{tool}: floating point exception{at} (the solution diverged); see {log}"
    fatal = re.search(r"--> FOAM FATAL (?:IO )?ERROR:?\s*\n(.*?)(?:\n\s*\n|\Z)", text, re.S)
    if fatal:
        message = " ".join(fatal.group(1).split())
        return f"{tool}: FOAM FATAL ERROR{at}: {message}; see {log}"
    if signum:
        try:
            name = signal.Signals(signum).name
        except ValueError:
            name = f"signal {signum}"
        return f"{tool} was killed by {name}{at}; see {log}"
    if mpi and rc == 1 and not _MPI_REPORT.search(text):
        return f"{tool} was killed by a signal to mpirun{at} (status 1, nothing from mpirun in the log); see {log}"
    return f"{tool} exited with status {rc}{at}; see {log}"


def _die_with_parent() -> None:
    """In the tool's process, before it starts: ask Linux for SIGTERM when the process that started it dies
    (prctl PR_SET_PDEATHSIG), so that a killed run or campaign leaves no solver running (mpirun passes SIGTERM on
    to its ranks). A tool runs in a session of its own, which keeps a terminal's Ctrl-C away from it: that is
    handled by `_stop`."""
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG


def _stop(proc: subprocess.Popen) -> None:
    """End the process group started for one tool (mpirun and its ranks included)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=5)
            return
        except subprocess.TimeoutExpired:
            continue


def _execute(args: list[str], folder: Path, log: Path, env: dict, *, stall_s: float, deadline: float,
             on_line=None, sim_time=None, on_poll=None) -> None:
    """Run one tool with its output appended to `log`, following the log (and calling on_poll(process) at each
    look); raise _Failure on error."""
    tool = log.name.removeprefix("log.")
    with open(log, "ab") as out:
        start = out.tell()
        proc = subprocess.Popen(args, cwd=folder, env=env, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=_die_with_parent)
    pending, offset, last_output = "", start, time.monotonic()
    try:
        with open(log, "r", errors="replace") as follow:
            follow.seek(offset)
            while True:
                rc = proc.poll()
                chunk = follow.read()
                if chunk:
                    last_output = time.monotonic()
                    pending += chunk
                    *lines, pending = pending.split("\n")
                    if on_line:
                        for line in lines:
                            on_line(line)
                if on_poll:
                    on_poll(proc)
                if rc is not None:
                    break
                now = time.monotonic()
                if now - last_output > stall_s:
                    raise _Failure(f"{tool} wrote nothing for {stall_s:g} s (hung); see {log}")
                if now > deadline:
                    raise _Failure(f"{tool} passed the run's time limit; see {log}")
                time.sleep(POLL_S)
    except BaseException:
        _stop(proc)
        raise
    if pending and on_line:
        on_line(pending)
    if rc != 0:
        raise _Failure(_log_reason(log, rc, tool, sim_time() if sim_time else None, start,
                                   Path(args[0]).name == "mpirun"))


def case_digest(case: DamBreakCase) -> str:
    """SHA-256 of the case's parameters (its settings and ranks included): a folder written for another case is
    never continued."""
    return hashlib.sha256(repr(case).encode()).hexdigest()


def _group_cpu_s(pgid: int) -> float:
    """CPU seconds of the live processes of a process group (a tool and, under mpirun, its ranks), with those of
    their children that have ended, from /proc."""
    tick, total = os.sysconf("SC_CLK_TCK"), 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue  # ended while being read
        if int(fields[2]) == pgid:  # fields from the state on: pgrp is the 3rd, utime..cstime the 12th-15th
            total += sum(int(v) for v in fields[11:15])
    return total / tick


def _roots(folder: Path, ranks: int) -> list[Path]:
    """The folders holding the written times: the case's, or each rank's processor folder."""
    return [folder / f"processor{k}" for k in range(ranks)] if ranks > 1 else [folder]


def _time_folders(root: Path) -> dict[str, float]:
    """Name -> time of the numeric folders in `root` (0 included)."""
    out = {}
    for d in root.iterdir() if root.is_dir() else ():
        try:
            out[d.name] = float(d.name)
        except ValueError:
            continue
    return out


def restart_precision(name: str) -> int:
    """The timePrecision that names the time folder `name` (its significant digits; at least the case's
    TIME_PRECISION). interFoam widens timePrecision as it runs when two time names would collide, and its own
    search for a restart folder's digits stops where two renderings agree (2.46153846153846 reads the same at 17
    and 18 digits), so a restart from such a folder must be told them."""
    return max(TIME_PRECISION, len(name.split("e")[0].replace(".", "").lstrip("-0")))


def _field_complete(path: Path) -> bool:
    """A written field file (compressed or not) that ends with OpenFOAM's closing comment."""
    for candidate in (path, path.with_name(path.name + ".gz")):
        try:
            with (gzip.open if candidate.suffix == ".gz" else open)(candidate, "rb") as f:
                data = f.read()
        except (OSError, EOFError):
            continue
        return FILE_END in data[-200:]
    return False


def _written_in_full(folder: Path, fields: tuple[str, ...]) -> bool:
    """A written time folder holding uniform/time and each of `fields`, with every field file in it (those and
    any other: interFoam also reads back alphaPhi0.water, MULES's flux, when it is there) ending with its closing
    comment. A killed run's last write can be cut short in any of its files: a truncated alphaPhi0.water stopped
    a restart at 0.61 s ("Bad token - could not get scalar value")."""
    written = {p.name.removesuffix(".gz") for p in folder.iterdir() if p.is_file()} if folder.is_dir() else set()
    return (any((folder / "uniform" / t).is_file() for t in ("time", "time.gz"))
            and all(_field_complete(folder / f) for f in set(fields) | written))


def last_complete_time(case: DamBreakCase, folder: Path, ranks: int, among=None) -> str | None:
    """The latest written time after 0 (of `among`, when given) that every root holds in full
    (`_written_in_full`: the restart fields and every other field written there). Looked at from the latest back,
    so that a long run's earlier writes are not read."""
    fields = RESTART_FIELDS + (TRACERS if case.tracer else ())
    roots = _roots(folder, ranks)
    common = set(_time_folders(roots[0]))
    for root in roots[1:]:
        common &= set(_time_folders(root))
    for name in sorted((n for n in common if float(n) > 0 and (among is None or n in among)), key=float,
                       reverse=True):
        if all(_written_in_full(root / name, fields) for root in roots):
            return name
    return None


def _read_progress(folder: Path) -> dict | None:
    try:
        return json.loads((folder / PROGRESS).read_text())
    except (OSError, ValueError):
        return None


def on_ranks(case: DamBreakCase, ranks: int) -> DamBreakCase:
    """The same case decomposed for `ranks`."""
    return case if ranks == case.settings.ranks else replace(case, settings=replace(case.settings, ranks=ranks))


def restart_time(case: DamBreakCase, folder: str | os.PathLike) -> tuple[str, dict] | str:
    """(the latest complete written time that progress.json has the cost of, the progress) to continue the run of
    `case` in `folder` from, on any number of ranks (the folder's progress says those it was decomposed for), or
    why it cannot."""
    folder = Path(folder).resolve()
    progress = _read_progress(folder)
    if progress is None:
        return f"{folder / PROGRESS} is missing or unreadable (the run never started its solver)"
    ranks = progress.get("ranks")
    if not (isinstance(ranks, int) and ranks >= 1) or progress.get("case") != case_digest(on_ranks(case, ranks)):
        return "the case in the folder was written for other parameters"
    latest = last_complete_time(case, folder, ranks, progress.get("writes", {}))
    if latest is None:
        return "no written time is complete (the solver was stopped before its first write)"
    return latest, progress


def resume_ranks(folder: str | os.PathLike) -> int | None:
    """The ranks the stopped run in `folder` was decomposed for (None without its progress.json)."""
    progress = _read_progress(Path(folder).resolve())
    return progress.get("ranks") if progress else None


def resume_problem(case: DamBreakCase, folder: str | os.PathLike) -> str:
    """Why the stopped run of `case` in `folder` cannot be continued ("" when it can)."""
    found = restart_time(case, folder)
    return found if isinstance(found, str) else ""


def resume_point(case: DamBreakCase, folder: str | os.PathLike) -> float | None:
    """The simulated time the stopped run of `case` in `folder` would continue from (None when it cannot)."""
    found = restart_time(case, folder)
    return None if isinstance(found, str) else float(found[0])


def resume_copy(case: DamBreakCase, folder: str | os.PathLike, into: str | os.PathLike) -> str:
    """Copy the stopped run of `case` in `folder` into the new folder `into` as the least a resume needs: every
    file and folder that is not a written time (dictionaries, mesh, progress.json, logs, probe output), the time
    0 and the restart write (`restart_time`); no other write. Returns the restart write's name; raises ValueError
    with the reason when the run cannot be resumed."""
    folder, into = Path(folder).resolve(), Path(into)
    found = restart_time(case, folder)
    if isinstance(found, str):
        raise ValueError(f"{folder}: cannot resume: {found}")
    restart, progress = found
    into.mkdir(parents=True)
    for root in {folder, *_roots(folder, progress["ranks"])}:
        target = into / root.relative_to(folder)
        target.mkdir(exist_ok=True)
        times = _time_folders(root)
        for item in root.iterdir():
            if item.name.startswith("processor") and item.is_dir():
                continue  # a rank's folder: its own root
            if item.name not in times or item.name in ("0", restart):
                (shutil.copytree if item.is_dir() else shutil.copy2)(item, target / item.name)
    return restart


def reconstructed_copy(case: DamBreakCase, folder: str | os.PathLike, into: str | os.PathLike,
                       env: dict | None = None) -> str:
    """Copy the stopped run of `case` in `folder`, decomposed over several ranks, into the new folder `into` as the
    same run on one rank: every file and folder that is not a written time or a rank's folder, the time 0, and
    every write up to the restart one brought back from the ranks (reconstructPar, its log in `into`), with a
    progress.json of one rank. A resume then continues it on any ranks. Returns the restart write's name; raises
    ValueError with the reason when the run cannot be resumed or reconstructPar fails."""
    folder, into = Path(folder).resolve(), Path(into).resolve()
    found = restart_time(case, folder)
    if isinstance(found, str):
        raise ValueError(f"{folder}: cannot resume: {found}")
    restart, progress = found
    env = foam_environment(env)
    into.mkdir(parents=True)
    times = _time_folders(folder)
    for item in folder.iterdir():
        if item.name.startswith("processor") and item.is_dir():
            (into / item.name).symlink_to(item, target_is_directory=True)  # read by reconstructPar, then unlinked
        elif item.name not in times or item.name == "0":
            (shutil.copytree if item.is_dir() else shutil.copy2)(item, into / item.name)
    try:
        _execute([find_tool("reconstructPar", env), "-noZero", "-time", f":{restart}"], into,
                 into / "log.reconstructPar", env, stall_s=600.0, deadline=math.inf)
    except _Failure as failure:
        raise ValueError(f"{folder}: cannot bring the writes back from the ranks: {failure}") from None
    finally:
        for link in into.glob("processor*"):
            link.unlink()
    kept = {n: v for n, v in progress["writes"].items() if float(n) <= float(restart)}
    _save_progress(into, {**progress, "case": case_digest(on_ranks(case, 1)), "ranks": 1, "writes": kept})
    return restart


def _discard_after(folder: Path, ranks: int, latest: str) -> None:
    """Remove what a stopped run wrote after the written time `latest`: later time folders, the probe output of
    segments that started there or later, and the log's later steps (moved to log.interFoam.discarded)."""
    t_latest = float(latest)
    for root in _roots(folder, ranks):
        for name, t in _time_folders(root).items():
            if t > t_latest:
                shutil.rmtree(root / name)
    probes = folder / "postProcessing" / "probes"
    for name, t in _time_folders(probes).items():
        if t >= t_latest:
            shutil.rmtree(probes / name)
    log = folder / "log.interFoam"
    lines = log.read_text(errors="replace").splitlines(keepends=True) if log.exists() else []
    cut, step_start = len(lines), None
    for k, line in enumerate(lines):
        if line.startswith("Courant Number mean"):
            step_start = k  # a step's lines begin with its Courant number, then deltaT, then "Time = "
        elif (m := _TIME.match(line)) and float(m.group(1)) > t_latest * (1 + 1e-12):
            cut = step_start if step_start is not None else k
            break
    if cut < len(lines):
        with open(folder / "log.interFoam.discarded", "a") as out:
            out.writelines(lines[cut:])
        log.write_text("".join(lines[:cut]))


def _save_progress(folder: Path, progress: dict) -> None:
    tmp = folder / (PROGRESS + ".tmp")
    tmp.write_text(json.dumps(progress, indent=1))
    os.replace(tmp, folder / PROGRESS)


def run_case(case: DamBreakCase, folder: str | os.PathLike, *, ranks: int | None = None, env: dict | None = None,
             progress: bool = True, stall_s: float = 600.0, timeout_s: float | None = None,
             resume: bool = False) -> FoamRun:
    """Write `case` into `folder` and run it to case.end_time (serial, or `ranks` MPI ranks; default the
    case's settings.ranks); with `resume`, continue the stopped run in `folder` from its last complete written
    time instead (ValueError, with `resume_problem`'s reason, when it cannot), on the ranks it was decomposed for
    unless `ranks` is given: on other ranks its writes are first brought back into the case folder
    (reconstructPar) and the restart write decomposed anew (decomposePar -time), the later ones follow as on any
    run. Raises FoamNotFound before anything runs when a tool is missing; every other failure is returned as
    status 'failed' with the reason. CPU seconds are those of the child processes; wall and CPU seconds are over
    all the run's calls."""
    folder = Path(folder).resolve()  # the tools run inside the folder with -case <folder>
    decomposed = resume_ranks(folder) if resume else None  # the ranks the stopped run ran on
    ranks = (decomposed or case.settings.ranks) if ranks is None else ranks
    if not (isinstance(ranks, int) and ranks >= 1):
        raise ValueError(f"ranks = {ranks!r}: must be an integer >= 1")
    env = foam_environment(env)
    tools = ["interFoam", "blockMesh", "postProcess"] + (["decomposePar", "reconstructPar", "mpirun"]
                                                         if max(ranks, decomposed or 1) > 1 else [])
    exe = {name: find_tool(name, env) for name in tools}
    case = on_ranks(case, ranks)
    result = FoamRun(status="ok", cells=case.cells, ranks=ranks)
    latest = 0.0
    if resume:
        found = restart_time(case, folder)
        if isinstance(found, str):
            raise ValueError(f"{folder}: cannot resume: {found}")
        name, state = found
        latest = float(name)
        result.earlier_wall_s, result.earlier_cpu_s = state["writes"][name]
        result.resumed_at = [*state.get("resumed_at", []), latest]
        _discard_after(folder, decomposed, name)
        state["writes"] = {n: v for n, v in state["writes"].items() if float(n) <= latest}
    else:
        write_case(case, folder)
        state = {"case": case_digest(case), "ranks": ranks, "writes": {}}
    state["resumed_at"] = result.resumed_at
    _save_progress(folder, state)

    deadline = math.inf if timeout_s is None else time.monotonic() + timeout_s
    wall0 = time.perf_counter()
    kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    bar = tqdm(total=case.end_time, initial=latest, unit="s", desc=f"interFoam {folder.name}", disable=not progress,
               bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated [{elapsed}<{remaining}]")

    def spent(live: subprocess.Popen | None = None) -> tuple[float, float]:
        """(wall, CPU) seconds of the run so far, earlier calls included."""
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (kids.ru_utime - kids0.ru_utime) + (kids.ru_stime - kids0.ru_stime)
        if live is not None and live.poll() is None:
            cpu += _group_cpu_s(live.pid)
        return result.earlier_wall_s + time.perf_counter() - wall0, result.earlier_cpu_s + cpu

    last_look = [0.0]

    def note_writes(proc: subprocess.Popen | None = None, force: bool = False) -> None:
        """Give each newly written time the run's seconds so far (progress.json)."""
        if not force and time.monotonic() - last_look[0] < WRITE_POLL_S:
            return
        last_look[0] = time.monotonic()
        new = [n for n, t in _time_folders(_roots(folder, ranks)[0]).items() if t > 0 and n not in state["writes"]]
        if new:
            cost = spent(proc)
            state["writes"].update({n: cost for n in new})
            _save_progress(folder, state)

    def step(args, log_name, **kw):
        log = folder / log_name
        if str(log) not in result.logs:
            result.logs.append(str(log))
        _execute(args, folder, log, env, stall_s=stall_s, deadline=deadline, **kw)

    try:
        parse = _SolverLog(case, result, bar)
        if resume:  # the kept log's steps and bounds
            with tqdm(disable=True) as quiet:
                kept = _SolverLog(case, result, quiet)
                for line in (folder / "log.interFoam").read_text(errors="replace").splitlines():
                    kept(line)
        else:
            step([exe["blockMesh"]], "log.blockMesh")
            step([exe["postProcess"], "-func", "writeCellCentres", "-time", "0"], "log.writeCellCentres")
        if resume and decomposed != ranks:  # progress.json says at each stage where the writes lie
            if decomposed > 1:  # every kept write back into the case folder, as at a run's end
                step([exe["reconstructPar"]], "log.reconstructPar")
                state.update(case=case_digest(on_ranks(case, 1)), ranks=1)
                _save_progress(folder, state)
                for proc_dir in folder.glob("processor*"):
                    shutil.rmtree(proc_dir)
            write_decomposition(case, folder)
            if ranks > 1:
                step([exe["decomposePar"], "-force", "-time", name], "log.decomposePar")
                state.update(case=case_digest(case), ranks=ranks)
                _save_progress(folder, state)
        if ranks > 1:
            if not resume:
                step([exe["decomposePar"], "-force"], "log.decomposePar")
            mpi = [exe["mpirun"], "-np", str(ranks)]
            if os.geteuid() == 0:
                mpi.append("--allow-run-as-root")
            if ranks > (os.cpu_count() or 1):
                mpi.append("--oversubscribe")
            solver = mpi + [exe["interFoam"], "-parallel"]
        else:
            solver = [exe["interFoam"]]
        for start, end, interval in case.segments():
            if end <= latest * (1 + 1e-12):
                continue  # written before the run stopped
            restart = max(_time_folders(_roots(folder, ranks)[0]).items(), key=lambda item: item[1])[0]
            write_control(case, folder, max(start, latest), end, interval, restart_precision(restart))
            step(solver + ["-case", str(folder)], "log.interFoam", on_line=parse,
                 sim_time=lambda: result.sim_time, on_poll=note_writes)
            note_writes(force=True)
            if abs(result.sim_time - end) > 1e-6 * end:
                raise _Failure(f"interFoam stopped at t = {result.sim_time:.6g} s, before {end:.6g} s; "
                               f"see {folder / 'log.interFoam'}")
        if ranks > 1:
            step([exe["reconstructPar"]], "log.reconstructPar")
            for proc_dir in folder.glob("processor*"):
                shutil.rmtree(proc_dir)
    except _Failure as failure:
        result.status, result.reason = "failed", str(failure)
    finally:
        bar.close()
        result.wall_s, result.cpu_s = spent()
    return result
