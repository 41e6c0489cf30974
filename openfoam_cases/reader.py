"""Read a run's written times back onto the structured (ny, nx) grid, and reduce them.

Reductions (per unit width, cells of size dx x dy, alpha = alpha.water):
- column depth          eta(x) = sum_j alpha_j dy;
- depth-averaged u      u(x) = sum_j alpha_j u_j dy / eta(x)  (0 in dry columns, eta < DRY * dy);
- water volume          V = sum alpha dx dy;
- reservoir label       c = s_res / (s_res + s_tail) from the two tracers (negative round-off dropped): the
                        share of a cell's water that started in the reservoir; the bodies are alpha c and
                        alpha (1 - c); the harness takes the interface from c with its common rule.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from foamlib import FoamCase as FoamlibCase

from openfoam_cases.case import TRACERS

DRY = 1e-6  # of a cell height: columns holding less water than this are dry


@dataclass(frozen=True)
class CellCentres:
    """Cell centres x (nx,), y (ny,), spacing, and each OpenFOAM cell's (row, column)."""
    x: np.ndarray
    y: np.ndarray
    dx: float
    dy: float
    row: np.ndarray
    col: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.y.size, self.x.size

    def to_grid(self, values) -> np.ndarray:
        """A cell field (uniform value or one value per cell) as an (ny, nx) array."""
        out = np.empty(self.shape)
        out[self.row, self.col] = values
        return out


@dataclass(frozen=True)
class Frame:
    """One written time on the grid: alpha (ny, nx), velocity components u, v, and the tracers."""
    time: float
    alpha: np.ndarray
    u: np.ndarray
    v: np.ndarray
    tracers: dict[str, np.ndarray]

    @property
    def label(self) -> np.ndarray | None:
        """c = s_res / (s_res + s_tail) of the tracers' non-negative parts (MULES leaves round-off below 0),
        NaN where neither tracer holds water; None without tracers."""
        if not self.tracers:
            return None
        res, tail = (np.clip(self.tracers[name], 0.0, None) for name in TRACERS)
        total = res + tail
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 1e-12, res / total, np.nan)


class CaseFields:
    """The written times of a case folder (after reconstructPar for parallel runs)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self._case = FoamlibCase(self.folder)
        self.grid = _grid(self.folder)
        self._dirs = {t.time: t for t in self._case}
        self.times = np.array(sorted(self._dirs))

    def nearest(self, t: float) -> float:
        """The written time closest to t."""
        return float(self.times[np.argmin(np.abs(self.times - t))])

    def frame(self, t: float) -> Frame:
        d = self._dirs[self.nearest(t)]
        g = self.grid
        U = np.asarray(d["U"].internal_field, float)
        U = np.broadcast_to(U, (g.row.size, 3)) if U.ndim == 1 else U
        tracers = {name: g.to_grid(d[name].internal_field) for name in TRACERS if name in d}
        return Frame(time=d.time, alpha=g.to_grid(d["alpha.water"].internal_field), u=g.to_grid(U[:, 0]),
                     v=g.to_grid(U[:, 1]), tracers=tracers)


def probe_history(folder: str | Path, field: str = "p") -> tuple[np.ndarray, np.ndarray]:
    """(t (nt,), values (nt, probes)) of the probes function object's `field`, over every segment of the run
    (postProcessing/probes/<start time>/<field>, one folder per restart; a restart's first rows repeat times the
    segment before wrote, and the later segment's values are kept)."""
    root = Path(folder) / "postProcessing" / "probes"
    starts = sorted((d for d in root.iterdir() if d.is_dir()), key=lambda d: float(d.name)) if root.is_dir() else []
    if not starts:
        raise FileNotFoundError(f"{root}: no probe output (the case has no probes, or it never ran)")
    t_all, v_all = [], []
    for d in starts:
        rows = np.atleast_2d(np.loadtxt(d / field, comments="#"))
        if rows.size == 0:
            continue
        if t_all:  # drop what this segment rewrote
            keep = np.concatenate(t_all) < rows[0, 0]
            t_all = [np.concatenate(t_all)[keep]]
            v_all = [np.concatenate(v_all)[keep]]
        t_all.append(rows[:, 0])
        v_all.append(rows[:, 1:])
    return np.concatenate(t_all), np.concatenate(v_all)


def _grid(folder: Path) -> CellCentres:
    """The structured grid from the cell centres in 0/C (written by postProcess -func writeCellCentres)."""
    zero = FoamlibCase(folder)[0]
    path = folder / "0" / "C"
    if "C" not in zero:
        raise FileNotFoundError(f"{path}: no cell centres (the runner writes them after blockMesh)")
    C = np.asarray(zero["C"].internal_field, float)
    x, dx, col = _axis(C[:, 0])
    y, dy, row = _axis(C[:, 1])
    filled = np.zeros((y.size, x.size), int)
    np.add.at(filled, (row, col), 1)
    if not (filled == 1).all() or np.abs(C[:, 0] - x[col]).max() > 1e-3 * dx or \
            np.abs(C[:, 1] - y[row]).max() > 1e-3 * dy:
        raise ValueError(f"{path}: the cell centres are not a uniform structured grid")
    return CellCentres(x=x, y=y, dx=float(dx), dy=float(dy), row=row, col=col)


def _axis(values: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Uniformly spaced centres along one axis, their spacing, and each value's index. Values closer than
    1e-6 of the extent are one centre (the written centres carry round-off in their last digits)."""
    v = np.sort(values)
    extent = v[-1] - v[0]
    starts = np.concatenate([[0], np.nonzero(np.diff(v) > 1e-6 * max(extent, 1e-300))[0] + 1])
    n = starts.size
    if n == 1:
        return v[:1], 2 * float(v[0]), np.zeros(values.size, int)
    d = extent / (n - 1)
    return v[0] + d * np.arange(n), float(d), np.rint((values - v[0]) / d).astype(int)


def depth(alpha: np.ndarray, dy: float) -> np.ndarray:
    """Column depth eta = sum_j alpha_j dy, per column (alpha is (ny, nx))."""
    return alpha.sum(axis=0) * dy


def mean_velocity(alpha: np.ndarray, u: np.ndarray, dy: float) -> np.ndarray:
    """Depth-averaged velocity sum_j alpha_j u_j dy / eta; 0 in dry columns."""
    eta = depth(alpha, dy)
    wet = eta > DRY * dy
    out = np.zeros_like(eta)
    out[wet] = (alpha * u).sum(axis=0)[wet] * dy / eta[wet]
    return out


def water_volume(alpha: np.ndarray, dx: float, dy: float) -> float:
    """Water volume per unit width, sum alpha dx dy (m^2)."""
    return float(alpha.sum() * dx * dy)
