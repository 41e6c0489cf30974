"""Frames and checkpoints on disk.

Frames: `frames/frame_NNNN.npz` (x, y, u, v, rho, p, body, id: the particle's index in the initial lattice, and
with activity tracking `active`) at each output time, and, when asked, the same
particles as VTK (`frame_NNNN.vtu`, meshio) indexed by `frames.pvd` for ParaView. Checkpoints: one `.npz`
with the whole state and its SHA-256, written atomically; a checkpoint whose checksum disagrees is
refused, never resumed from.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, truncated or corrupt."""


def frame_path(folder: Path, index: int) -> Path:
    """The file of a run's frame number `index` in its frames folder."""
    return Path(folder) / f"frame_{index:04d}.npz"


def write_frame(folder: Path, index: int, t: float, fields: dict[str, np.ndarray], vtk: bool) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = frame_path(folder, index)
    np.savez(path, t=t, **fields)
    if vtk:
        import meshio
        pts = np.column_stack([fields["x"], fields["y"], np.zeros_like(fields["x"])])
        cells = [("vertex", np.arange(pts.shape[0]).reshape(-1, 1))]
        data = {k: np.asarray(v, dtype=float) for k, v in fields.items() if k not in ("x", "y")}
        data["velocity"] = np.column_stack([fields["u"], fields["v"], np.zeros_like(fields["u"])])
        meshio.write(folder / f"frame_{index:04d}.vtu", meshio.Mesh(pts, cells, point_data=data))
    return path


def write_pvd(folder: Path, times: list[float]) -> Path:
    """The ParaView time index of the VTK frames written so far."""
    rows = "\n".join(f'    <DataSet timestep="{t:.9g}" file="frame_{i:04d}.vtu"/>' for i, t in enumerate(times))
    path = folder / "frames.pvd"
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                    f"{rows}\n  </Collection>\n</VTKFile>\n")
    return path


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_checkpoint(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays and their SHA-256 into one .npz through a temporary file and an atomic rename, so that a
    crash mid-write leaves the previous checkpoint intact."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays, __sha256__=np.frombuffer(_digest(arrays).encode(), np.uint8))
    tmp.replace(path)


def load_checkpoint(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise CheckpointError(f"{path}: no checkpoint to resume from")
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # a truncated zip fails in several ways (BadZipFile, EOFError, ValueError, ...)
        raise CheckpointError(f"{path}: cannot be read ({type(exc).__name__}): the checkpoint is truncated or "
                              "corrupt and is not used") from None
    stored = arrays.pop("__sha256__", np.empty(0, np.uint8)).tobytes().decode(errors="replace")
    if stored != _digest(arrays):
        raise CheckpointError(f"{path}: checksum differs: the checkpoint is truncated or corrupt and is not used")
    return arrays
