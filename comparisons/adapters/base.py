"""What the harness knows about a solver, in one class per solver: `Adapter`, and what its run returns.

An adapter is the only path from the harness to a solver package. It names the solver (name, label, colour),
holds its settings class (the scene's `[<name>]` table), its code package (whose content versions its runs),
the effects it cannot represent (with the reason), the grid size it uses for a scene, a cost model, the
stability bounds of its run records, and `run(scene, folder, options) -> RunOutput`. The adapters are listed
once, in `comparisons.adapters.REGISTRY`.
"""
from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:
    from comparisons.scene import Scene

Table = dict[str, np.ndarray]


@dataclass
class RunNotes:
    """What a run reports beyond its tables; each adapter extends it with its solver's fields. Written to
    run.json as `notes` and read back with `Adapter.notes`."""
    resolution_m: float = 0.0  # the grid size the solver used: particle spacing, cell size or sampling interval

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: non-finite floats become None."""
        return {k: None if isinstance(v, float) and not math.isfinite(v) else v
                for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        """The notes of a run record (keys of another version of the notes are ignored)."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


@dataclass
class RunOutput:
    """What an adapter's run returns: the contract tables, the notes, the work done and whether it failed."""
    tables: dict[str, Table]
    notes: RunNotes
    steps: int
    dof: int  # degrees of freedom: particles, cells or profile samples
    failed: str = ""  # why the run failed; "" when it ran to the end
    solver_version: str = ""  # an external build (the OpenFOAM version); "" = the package's version
    artifacts: tuple[str, ...] = ()  # solver files (relative to the run folder) that reports read: checksummed
    earlier_wall_s: float = 0.0  # a resumed run: the wall and CPU seconds of its earlier segments
    earlier_cpu_s: float = 0.0


@dataclass(frozen=True)
class Bound:
    """One stability bound of a run: its worst value over the run against its limit."""
    name: str
    worst: float | None
    limit: float
    kind: str  # "max": worst <= limit passes; "min": worst >= limit passes
    why: str = ""  # where the limit comes from

    @property
    def ok(self) -> bool:
        if self.worst is None:
            return False
        return self.worst <= self.limit if self.kind == "max" else self.worst >= self.limit


MAX_CPU_HOURS = 48.0  # a run estimated beyond this is refused before anything runs (unless --no-limits)
OVERRIDE = " (--no-limits runs it anyway)"


@dataclass(frozen=True)
class Estimate:
    """A run's cost, roughly: CPU seconds and peak bytes from its degrees of freedom and steps."""
    cpu_s: float
    bytes: float
    dof: float
    steps: float
    what: str


@dataclass(frozen=True)
class RunOptions:
    """Command-line options of a run; each adapter takes those it understands."""
    resume: bool = False  # continue a stopped run: SPH from its last checkpoint, VOF from its last write
    ranks: int = 0  # openfoam: MPI ranks (0 = the scene's)
    progress: bool | None = None  # a progress bar (None: when stderr is a terminal)


class Adapter(ABC):
    """One solver as the harness sees it (see the module docstring)."""
    name: ClassVar[str]
    label: ClassVar[str]  # short name in tables and legends
    colour: ClassVar[str]  # matplotlib colour in figures
    line_style: ClassVar[str] = "-"  # matplotlib line style of its curves
    settings_class: ClassVar[type]  # the scene table [<name>]
    code_package: ClassVar[str]  # the solver's package, whose code versions its runs
    notes_class: ClassVar[type[RunNotes]] = RunNotes
    unsupported: ClassVar[dict[str, str]] = {}  # effect -> why the solver cannot represent it
    reference: ClassVar[bool] = False  # an analytical reference rather than a simulation
    resumable: ClassVar[bool] = False  # can continue a run from its checkpoint (RunOptions.resume)
    resolution_key: ClassVar[str]  # the scene key that sets the grid size

    def settings(self, scene: Scene) -> Any:
        """The scene's [<name>] table, as the solver's settings."""
        return scene.settings[self.name]

    def display_label(self, scene: Scene) -> str:
        """The solver's name in a figure of `scene`."""
        return self.label

    @abstractmethod
    def resolution(self, scene: Scene) -> float:
        """The grid size (m) a run of `scene` uses, from the scene's settings."""

    @abstractmethod
    def estimate(self, scene: Scene) -> Estimate:
        """The CPU time and memory a run of `scene` needs, roughly (an upper bound where it can be)."""

    def setting_refusals(self, scene: Scene) -> list[tuple[str, Any, str]]:
        """(key, value, what is allowed) for each setting of `scene` this solver cannot run; none by default."""
        return []

    def refusals(self, scene: Scene, memory: int, limits: bool = True) -> list[tuple[str, Any, str]]:
        """`setting_refusals`, and when there are none and `limits` holds, a run whose estimate is beyond
        `memory` bytes or MAX_CPU_HOURS."""
        own = self.setting_refusals(scene)
        if own or not limits:
            return own
        try:
            need = self.estimate(scene)
        except (OverflowError, ZeroDivisionError):
            need = Estimate(math.inf, math.inf, math.inf, math.inf, "beyond any machine")
        key = self.resolution_key
        value = getattr(self.settings(scene), key.split(".")[1])
        where = f"{self.label} at {self.resolution(scene):.3g} m"
        out = []
        if need.bytes > memory:
            out.append((key, value, f"needs about {need.bytes / 2**30:.1f} GiB ({where}); this machine has "
                        f"{memory / 2**30:.1f} GiB{OVERRIDE}"))
        if need.cpu_s > MAX_CPU_HOURS * 3600:
            out.append((key, value, f"needs about {need.cpu_s / 3600:.3g} CPU hours ({where} for output.end_time = "
                        f"{scene.end_time:g} s: {need.what}); the limit is {MAX_CPU_HOURS:g} h{OVERRIDE}"))
        return out

    def bounds(self, parameters: dict[str, Any], notes: RunNotes) -> list[Bound]:
        """The stability bounds of a run record; none by default."""
        return []

    def cannot_resume(self, scene: Scene, folder: Path) -> str:
        """Why a run of `scene` in `folder` cannot be resumed ("" when it can; only for a `resumable` solver)."""
        return "" if self.resumable else f"the {self.label} solver cannot resume a run"

    def done_share(self, scene: Scene, folder: Path) -> float:
        """The share of `scene`'s simulated time that the stopped run in `folder` has done and a resume keeps (0
        when none; an estimate for the cost of what is left, the resume itself checks more)."""
        return 0.0

    def park_state(self, scene: Scene, folder: Path, into: Path) -> str:
        """Write into the new folder `into` the least of the stopped run in `folder` that resumes to the same
        tables, for the results store to keep (comparisons.parking); "" when written, else why not."""
        return f"the {self.label} solver does not park a run"

    def notes(self, record_notes: dict[str, Any]) -> RunNotes:
        """A run record's notes as this solver's typed notes."""
        return self.notes_class.from_dict(record_notes)

    @abstractmethod
    def run(self, scene: Scene, folder: Path, options: RunOptions) -> RunOutput:
        """Run `scene`, writing the solver's own files under `folder`; a failed run returns `failed`."""

