"""The output contract: the files every solver writes for a run, and how they are read back.

Under `<out>/<scene name>/<solver>/`:
- `run.json`   scene, solver, version, parameters, status (ok / failed / not-applicable), reason, wall and CPU
               seconds, steps, degrees of freedom, effects, and a SHA-256 of every data file;
- `fronts.csv`     t, x_front                (tank coordinates, m)
- `profiles.csv`   t, x, eta                 (free-surface height above the bed at the output times)
- `share.csv`      t, x, y, phi, psi         (when the scene asks for the interface, at every output time: water
                                              fraction and reservoir share over the mixing zone at the scene's
                                              interface smoothing length, comparisons.share; SPH and VOF)
- `velocity.csv`   t, x, u                   (depth-averaged, when the scene asks for velocity)
- `field.csv`      t, x, y, phi, psi, u, v   (at the scene's field times, wet grid points only: water fraction,
                                              reservoir share of the water (NaN without tracking), velocity)
- `pressure.csv`   t, probe, x, y, p         (when the scene has output.probes, at every front sample: the
                                              pressure (Pa, gauge) at each probe, numbered from 0 in the scene's
                                              order; SPH kernel sum, VOF cell value, SWE hydrostatic)
`run.json` is written last, so a folder without it (or whose checksums disagree) is never read as a result.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from typing import TYPE_CHECKING

import numpy as np

from comparisons.adapters import REGISTRY

if TYPE_CHECKING:
    import pandas as pd

STATUSES = ("ok", "failed", "not-applicable")
COLUMNS = {
    "fronts": ("t", "x_front"),
    "profiles": ("t", "x", "eta"),
    "share": ("t", "x", "y", "phi", "psi"),
    "velocity": ("t", "x", "u"),
    "field": ("t", "x", "y", "phi", "psi", "u", "v"),
    "pressure": ("t", "probe", "x", "y", "p"),
}


class OutputError(RuntimeError):
    """An output folder that must not be read as data (missing, corrupt, or from another code version)."""


ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("comparisons", *(a.code_package for a in REGISTRY.values()))  # the project's code


def code_version(solver: str | None = None) -> str:
    """Package version plus a content hash of the code a run of `solver` executes (`code_files`), as it is in
    the working tree. A change to any of those files, committed or not, gives another version; a change
    anywhere else (the report, a metric, a benchmark or another backend that the run does not import, another
    solver) keeps it. Without a solver: the hash of all the project's code."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        v = version("dambreak-harness")
    except PackageNotFoundError:
        v = "0+unknown"
    files = code_files(solver) if solver else sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
    content = hashlib.sha256()
    for path in files:
        content.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes())
    return f"{v}+{solver or 'code'}-{content.hexdigest()[:12]}"


def code_files(solver: str) -> list[Path]:
    """The project's modules a run of `solver` executes: the import closure (every import statement, in
    functions too, and the packages' __init__ files) of `comparisons.runs` and the solver's adapter, less the
    other solvers' adapters (the registry imports them all; a run uses its own)."""
    mine = f"comparisons.adapters.{solver}"
    others = tuple(f"comparisons.adapters.{s}" for s in REGISTRY if s != solver)
    todo, seen = ["comparisons.runs", mine], set()
    while todo:
        name = todo.pop()
        path = _module_file(name)
        if name in seen or path is None or (name.startswith(others) and not name.startswith(mine)):
            continue
        seen.add(name)
        parts = name.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]  # the packages' __init__
        todo += _imports(path, name)
    return sorted({p for p in map(_module_file, seen) if p is not None})


def _module_file(name: str) -> Path | None:
    """The file of a project module (a package's __init__.py), or None for any other module."""
    if name.split(".")[0] not in PACKAGES:
        return None
    base = ROOT.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imports(path: Path, name: str) -> list[str]:
    """The modules a file imports (for `from a import b`, both a and a.b: b may be a submodule)."""
    import ast
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            out += [base] + [f"{base}.{a.name}" for a in node.names]
    return out


@dataclass
class RunRecord:
    scene: str
    scene_file: str
    scene_digest: str
    solver: str
    status: str
    reason: str = ""
    solver_version: str = ""
    code_version: str = ""  # empty: the current code version of `solver` (set on creation)
    parameters: dict = field(default_factory=dict)
    effects: list = field(default_factory=list)
    wall_s: float = 0.0
    cpu_s: float = 0.0  # over all segments, less Numba's compiling in the last (notes.compile_s, comparisons.runs)
    machine: dict = field(default_factory=dict)  # CPU model, cores, threads, calibration_s (comparisons.machine)
    steps: int = 0
    dof: int = 0
    notes: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)  # contract CSV name -> SHA-256
    artifacts: dict = field(default_factory=dict)  # solver file the report reads (a frame) -> SHA-256
    digest: str = ""  # SHA-256 of the rest of the record (`record_digest`): an edited run.json is refused

    def __post_init__(self):
        if not self.code_version:
            self.code_version = code_version(self.solver if self.solver in REGISTRY else None)
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def table_name(file: str) -> str:
    """fronts.csv or fronts.csv.gz -> fronts."""
    return file.removesuffix(".gz").removesuffix(".csv")


def record_digest(record: RunRecord) -> str:
    """SHA-256 of the record's JSON with its `digest` left empty."""
    content = {**asdict(record), "digest": ""}
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=float).encode()).hexdigest()


# The type of each field of run.json, as read back: a record of another shape is refused, never half-read.
FIELD_TYPES: dict[str, type | tuple[type, ...]] = {
    "scene": str, "scene_file": str, "scene_digest": str, "solver": str, "status": str, "reason": str,
    "solver_version": str, "code_version": str, "parameters": dict, "effects": list, "wall_s": (int, float),
    "cpu_s": (int, float), "machine": dict, "steps": int, "dof": int, "notes": dict, "files": dict,
    "artifacts": dict, "digest": str}


def _record_from_json(data) -> RunRecord:
    """A RunRecord from run.json's content; ValueError naming the first field of the wrong type."""
    if not isinstance(data, dict):
        raise ValueError(f"not a JSON object but {type(data).__name__}")
    unknown = set(data) - set(FIELD_TYPES)
    if unknown:
        raise ValueError(f"unknown fields {sorted(unknown)}")
    for name, kind in FIELD_TYPES.items():
        if name in data and (not isinstance(data[name], kind) or isinstance(data[name], bool)):
            raise ValueError(f"field {name!r} = {data[name]!r} is not {getattr(kind, '__name__', 'a number')}")
    for name in ("files", "artifacts"):
        for k, v in data.get(name, {}).items():
            if not (isinstance(v, str) and len(v) == 64) or Path(k).is_absolute() or ".." in Path(k).parts:
                raise ValueError(f"{name} entry {k!r}: {v!r} is not a file in the folder with its SHA-256")
    unknown_tables = {k for k in data.get("files", {}) if table_name(k) not in COLUMNS}
    if unknown_tables:
        raise ValueError(f"files lists {sorted(unknown_tables)}, which are not contract tables")
    return RunRecord(**data)


def write_table(folder: Path, name: str, columns: dict[str, np.ndarray]) -> Path:
    """Write one contract CSV; the columns must be exactly the contract's for `name`."""
    if tuple(columns) != COLUMNS[name]:
        raise ValueError(f"{name}.csv needs columns {COLUMNS[name]}, got {tuple(columns)}")
    import pandas as pd  # here: importing pandas takes 0.3 s, which commands that run nothing need not pay
    path = folder / f"{name}.csv"
    pd.DataFrame(columns).to_csv(path, index=False, float_format="%.9g")
    return path


def write_run(folder: Path, record: RunRecord, tables: dict[str, dict[str, np.ndarray]],
              artifacts: tuple[str, ...] = ()) -> Path:
    """Write the data files, then run.json with their checksums and those of the solver's `artifacts` (paths
    relative to the folder), and the record's own digest (last, so that it marks a complete run)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "run.json").unlink(missing_ok=True)
    for stale in COLUMNS:
        if stale not in tables:
            (folder / f"{stale}.csv").unlink(missing_ok=True)
    record.files = {}
    for name, cols in tables.items():
        path = write_table(folder, name, cols)
        record.files[path.name] = sha256(path)
    record.artifacts = {name: sha256(folder / name) for name in artifacts}
    record.digest = record_digest(record)
    tmp = folder / "run.json.tmp"
    tmp.write_text(json.dumps(asdict(record), indent=2, default=float) + "\n")
    tmp.replace(folder / "run.json")
    return folder / "run.json"


def read_run(folder: Path, expect_version: str | None = None) -> tuple[RunRecord, dict[str, pd.DataFrame]]:
    """Read a run folder back, verifying each file's checksum (and the code version when given)."""
    import pandas as pd
    folder = Path(folder)
    path = folder / "run.json"
    if not path.exists():
        raise OutputError(f"{folder}: no run.json (the run did not finish)")
    try:
        record = _record_from_json(json.loads(path.read_text()))
    except (json.JSONDecodeError, UnicodeDecodeError, TypeError, ValueError, RecursionError) as exc:
        raise OutputError(f"{path}: not a valid run record ({exc})") from None
    if record.digest != record_digest(record):
        raise OutputError(f"{path}: its content differs from its digest (edited or corrupt)")
    if expect_version is not None and record.code_version != expect_version:
        raise OutputError(f"{folder}: written by code version {record.code_version}, not {expect_version}")
    tables = {}
    for name, digest in record.files.items():
        file = folder / name
        if not file.exists():
            raise OutputError(f"{file}: listed in run.json but missing")
        if sha256(file) != digest:
            raise OutputError(f"{file}: checksum differs from run.json (corrupt or edited)")
        tables[table_name(name)] = pd.read_csv(file)  # a stored table may be gzip-compressed (name.csv.gz)
    for name, digest in record.artifacts.items():
        file = folder / name
        if not file.is_file() or sha256(file) != digest:
            raise OutputError(f"{file}: missing, or its checksum differs from run.json (corrupt, edited or from "
                              "another run)")
    return record, tables
