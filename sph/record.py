"""What a run leaves on disk as it goes: frames at the output times, samples, and checkpoints to resume from.

A checkpoint holds each part's `checkpoint_arrays()` and is read back through each part's `restore(data)`; the
parts' scalars are stored together as one array (`SCALARS`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from sph.output import CheckpointError, load_checkpoint, save_checkpoint, write_frame, write_pvd

CHECKPOINT = "checkpoint.npz"
SCALARS = ("t", "step", "dt_first", "dt_min", "interactions", "max_dev", "active_steps", "reach", "step_length")
SETTLE_KEYS = ("settle_time_s", "settle_steps", "residual_rms_speed", "residual_over_sqrt_gh0")


class Checkpointed(Protocol):
    def checkpoint_arrays(self) -> dict: ...

    def restore(self, data: dict): ...


class Recorder:
    """The frames (frames/frame_NNNN.npz, and VTK when `vtk`), the samples (t, dict of arrays) and the settling
    summary of a run in `folder`, and its checkpoint there."""

    def __init__(self, folder: Path, vtk: bool):
        self.folder, self.vtk = Path(folder), vtk
        self.frames_dir = self.folder / "frames"
        self.samples: list = []
        self.frame_times: list[float] = []
        self.settle: dict = {}

    def frame(self, t: float, fields: dict[str, np.ndarray]):
        write_frame(self.frames_dir, len(self.frame_times), t, fields, self.vtk)
        self.frame_times.append(t)
        if self.vtk:
            write_pvd(self.frames_dir, self.frame_times)

    def frame_paths(self) -> list[str]:
        return [str(self.frames_dir / f"frame_{i:04d}.npz") for i in range(len(self.frame_times))]

    def save(self, solver: Checkpointed):
        """Write the checkpoint: the solver's arrays and this record's."""
        arrays = {**solver.checkpoint_arrays(), **self._arrays()}
        arrays["scalars"] = np.array([arrays.pop(k) for k in SCALARS], dtype=float)
        save_checkpoint(self.folder / CHECKPOINT, arrays)

    def restore(self, solver: Checkpointed):
        """Read the checkpoint back into the solver and this record (`CheckpointError` when it does not fit)."""
        path = self.folder / CHECKPOINT
        data: dict = load_checkpoint(path)
        data.update(zip(SCALARS, data.pop("scalars")))  # an older one has no list bound (the last two)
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

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = {"frame_times": np.array(self.frame_times, dtype=float),
                  "settle": np.array([self.settle.get(k, np.nan) for k in SETTLE_KEYS]),
                  "sample_times": np.array([t for t, _ in self.samples], dtype=float)}
        for i, (_, data) in enumerate(self.samples):
            for k, v in data.items():
                arrays[f"sample_{i}_{k}"] = np.asarray(v)
        return arrays
