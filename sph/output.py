"""Frames and checkpoints on disk.

Frames: `frames/frame_NNNN.npz` (x, y, u, v, rho, p, body) at each output time, and, when asked, the same
particles as VTK (`frame_NNNN.vtu`, meshio) indexed by `frames.pvd` for ParaView. Checkpoints: one `.npz`
with the whole state, written atomically next to a `.sha256` file; a checkpoint whose checksum disagrees is
refused, never resumed from.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, truncated or corrupt."""


def write_frame(folder: Path, index: int, t: float, fields: dict[str, np.ndarray], vtk: bool) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"frame_{index:04d}.npz"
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


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_checkpoint(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays to `path` (.npz) and its checksum, each through a temporary file, so a crash mid-write
    leaves the previous checkpoint intact."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    digest = _digest(tmp)
    sha_tmp = path.with_name(path.name + ".sha256.tmp")
    sha_tmp.write_text(digest + "\n")
    tmp.replace(path)
    sha_tmp.replace(path.with_name(path.name + ".sha256"))


def load_checkpoint(path: Path) -> dict[str, np.ndarray]:
    sha = path.with_name(path.name + ".sha256")
    if not path.exists() or not sha.exists():
        raise CheckpointError(f"{path}: no checkpoint to resume from")
    if _digest(path) != sha.read_text().strip():
        raise CheckpointError(f"{path}: checksum differs from {sha.name}: the checkpoint is truncated or "
                              "corrupt and is not used")
    with np.load(path) as data:
        return {k: data[k] for k in data.files}
