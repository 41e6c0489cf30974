"""What a run leaves on disk as it goes: frames at the output times, samples, and checkpoints to resume from.

A checkpoint holds each part's `checkpoint_arrays()` and is read back through each part's `restore(data)`; the
parts' scalars are stored together as one array (`SCALARS`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from sph.output import CheckpointError, frame_path, load_checkpoint, save_checkpoint, write_frame, write_pvd

CHECKPOINT = "checkpoint.npz"
SCALARS = ("t", "step", "dt_first", "dt_min", "interactions", "max_dev", "active_steps", "reach", "step_length")
SETTLE_KEYS = ("settle_time_s", "settle_steps", "residual_rms_speed", "residual_over_sqrt_gh0")


@dataclass
class Segments:
    """The segments of a run (one per start or resume): how many, their wall and CPU seconds up to their last
    checkpoint, and the simulated times at which the later ones resumed; for the current segment, its start."""
    count: int = 0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    resumed_at: list = field(default_factory=list)
    wall0: float = 0.0
    cpu0: float = 0.0


class Checkpointed(Protocol):
    def checkpoint_arrays(self) -> dict: ...

    def restore(self, data: dict): ...


class Recorder:
    """The frames (frames/frame_NNNN.npz, and VTK when `vtk`), the samples (t, dict of arrays) and the settling
    summary of a run in `folder`, and its checkpoint there, which carries the problem's `fingerprint` and the
    `stops` it lands on (`sph.problem`) so that it resumes only into the run it was made for."""

    def __init__(self, folder: Path, vtk: bool, fingerprint: str, stops: list[float]):
        self.folder, self.vtk, self.fingerprint, self.stops = Path(folder), vtk, fingerprint, stops
        self.frames_dir = self.folder / "frames"
        self.samples: list = []
        self.frame_times: list[float] = []
        self.settle: dict = {}
        self.earlier = Segments()  # the run's segments before this one (a resumed run)
        self.clock = Segments(count=1, wall0=time.perf_counter(), cpu0=time.process_time())

    def frame(self, t: float, fields: dict[str, np.ndarray]):
        write_frame(self.frames_dir, len(self.frame_times), t, fields, self.vtk)
        self.frame_times.append(t)
        if self.vtk:
            write_pvd(self.frames_dir, self.frame_times)

    def frame_paths(self) -> list[str]:
        return [str(frame_path(self.frames_dir, i)) for i in range(len(self.frame_times))]

    def save(self, solver: Checkpointed):
        """Write the checkpoint: the solver's arrays and this record's, the problem's fingerprint, and the wall
        and CPU seconds spent so far (over every segment)."""
        arrays = {**solver.checkpoint_arrays(), **self._arrays()}
        arrays["fingerprint"] = np.frombuffer(self.fingerprint.encode(), np.uint8)
        arrays["elapsed"] = np.array([*self.total(), self.earlier.count + 1], dtype=float)
        arrays["resumed_at"] = np.array(self.earlier.resumed_at, dtype=float)
        arrays["stops"] = np.array(self.stops, dtype=float)
        arrays["scalars"] = np.array([arrays.pop(k) for k in SCALARS], dtype=float)
        save_checkpoint(self.folder / CHECKPOINT, arrays)

    def restore(self, solver: Checkpointed):
        """Read the checkpoint back into the solver and this record (`CheckpointError` when it does not fit)."""
        path = self.folder / CHECKPOINT
        data: dict = self.read_checkpoint()
        data.update(zip(SCALARS, data.pop("scalars")))  # an older one has no list bound (the last two)
        wall, cpu, count = (float(v) for v in data["elapsed"])
        self.earlier = Segments(int(count), wall, cpu, [*map(float, data["resumed_at"]), float(data["t"])])
        try:
            solver.restore(data)
        except CheckpointError as exc:
            raise CheckpointError(f"{path}: {exc}") from None
        self.settle = {k: float(v) for k, v in zip(SETTLE_KEYS, data["settle"]) if np.isfinite(v)}
        self.samples = []
        for i, ts in enumerate(data["sample_times"]):
            prefix = f"sample_{i}_"
            self.samples.append((float(ts), {k[len(prefix):]: v for k, v in data.items() if k.startswith(prefix)}))
        self.frame_times = [float(t) for t in data["frame_times"]]

    def read_checkpoint(self) -> dict[str, np.ndarray]:
        """The checkpoint's arrays, when it is intact and was made for this problem (`CheckpointError` saying why
        not otherwise: missing, truncated, corrupt, from an older solver, or from another problem)."""
        path = self.folder / CHECKPOINT
        data = load_checkpoint(path)
        if "fingerprint" not in data:
            raise CheckpointError(f"{path}: made by an older solver (no problem fingerprint); start the run again")
        if data["fingerprint"].tobytes().decode(errors="replace") != self.fingerprint:
            raise CheckpointError(f"{path}: made for another problem (other geometry, settings, gate or gravity "
                                  "than this run's); start the run again without resuming")
        t = float(data["scalars"][0])
        passed = [x for x in data["stops"] if x <= t]
        if passed != [x for x in self.stops if x <= t]:
            raise CheckpointError(f"{path}: its output and sample times up to t = {t:.6g} s differ from this run's; "
                                  "start the run again without resuming")
        return data

    def total(self) -> tuple[float, float]:
        """Wall and CPU seconds of the whole run so far: the earlier segments' and this one's."""
        return (self.earlier.wall_s + time.perf_counter() - self.clock.wall0,
                self.earlier.cpu_s + time.process_time() - self.clock.cpu0)

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = {"frame_times": np.array(self.frame_times, dtype=float),
                  "settle": np.array([self.settle.get(k, np.nan) for k in SETTLE_KEYS]),
                  "sample_times": np.array([t for t, _ in self.samples], dtype=float)}
        for i, (_, data) in enumerate(self.samples):
            for k, v in data.items():
                arrays[f"sample_{i}_{k}"] = np.asarray(v)
        return arrays
