"""Measurements of the water-water interface (Jian et al. 2015, sections 4 and 5) from any solver's common
outputs: `interface.csv` (x of the reservoir/tail boundary at each height, see `extract.interface_in_rows`)
and `field.csv` (water fraction phi, reservoir share psi and velocity on a grid).

Long channel (section 5, Figures 12-17), at each output time:
- bed point: the interface at its lowest height (the extraction starts one resolution above the bed);
  surface point: at its highest height; span s = x_surface - x_bed; mixing-zone depth d = y_surface - y_bed;
- slopes: the inclination from the horizontal, atan2(1, a), of the least-squares line x = a y + b through
  the rows below and above mid-depth (90 deg = vertical, below 90 = leaning downstream with height);
- normalised interface: ((x - x_bed) / s, (y - y_bed) / d). Its chord is 45 deg by construction; what it
  shows is the shape, for instance a milder slope above 80 % of the depth;
- equilibrium time: the first output time from which the span stays within EQUILIBRIUM_TOLERANCE of its
  last value, provided that it then stays so for at least SETTLED_SHARE of the run (else: not settled);
- interface speed: the least-squares slope of the mid-depth interface position over the equilibrium times;
- velocity deficit: 1 - U / u2, with U the mean depth-averaged velocity over the middle half of the SWE
  uniform state (between the fan's downstream edge and the bore), where SWE gives exactly u2.
Near field (section 4, Figures 5-7), at each field time:
- inclination of the whole interface line (same definition);
- tail share of the plunging front: the tail-water share of the water above h1 within h0 behind the front;
- surface layer: the longest run of columns upstream of the front whose top is tail water lying on
  reservoir water, its length and its mean thickness (the tail water from the surface down to the
  first reservoir point).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from comparisons.adapters.swe import Solution

EQUILIBRIUM_TOLERANCE = 0.1  # of the last span
SETTLED_SHARE = 0.25  # of the last output time
NORMALISED_BREAK = 0.8  # the study: "milder above 80 % of the depth"


def inclination_deg(y: np.ndarray, x: np.ndarray) -> float:
    """Angle from the horizontal (deg, 0-180) of the least-squares line x = a y + b; NaN under two points."""
    y, x = np.asarray(y, float), np.asarray(x, float)
    if y.size < 2 or np.ptp(y) == 0:
        return float("nan")
    a = np.polyfit(y, x, 1)[0]
    return math.degrees(math.atan2(1.0, a))


@dataclass(frozen=True)
class Shape:
    """The interface at one time (section 5 definitions, module docstring)."""
    t: float
    x_bed: float
    y_bed: float
    x_surface: float
    y_surface: float
    x_mid: float  # at mid-depth
    slope_below_deg: float
    slope_above_deg: float

    @property
    def span(self) -> float:
        return self.x_surface - self.x_bed

    @property
    def depth(self) -> float:
        return self.y_surface - self.y_bed

    def normalised(self, y, x) -> tuple[np.ndarray, np.ndarray]:
        """((x - x_bed) / span, (y - y_bed) / depth)."""
        return ((np.asarray(x, float) - self.x_bed) / self.span, (np.asarray(y, float) - self.y_bed) / self.depth)


def rows_at(interface: pd.DataFrame, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(y, x) of the interface rows at time t with a finite x, sorted by height."""
    d = interface[np.isclose(interface.t, t, rtol=0, atol=1e-9)]
    d = d[np.isfinite(d.x_interface)].sort_values("y")
    return d.y.to_numpy(), d.x_interface.to_numpy()


def shape(t: float, y: np.ndarray, x: np.ndarray) -> Shape | None:
    """The interface's bed and surface points, mid-depth position and slopes; None under three rows."""
    if y.size < 3:
        return None
    mid = 0.5 * (y[0] + y[-1])
    below, above = y <= mid, y >= mid
    return Shape(t=float(t), x_bed=float(x[0]), y_bed=float(y[0]), x_surface=float(x[-1]), y_surface=float(y[-1]),
                 x_mid=float(np.interp(mid, y, x)), slope_below_deg=inclination_deg(y[below], x[below]),
                 slope_above_deg=inclination_deg(y[above], x[above]))


def shapes(interface: pd.DataFrame) -> list[Shape]:
    """The interface's shape at every time of an interface table (times with under three rows left out)."""
    out = []
    for t in np.unique(interface.t):
        s = shape(t, *rows_at(interface, t))
        if s is not None:
            out.append(s)
    return out


def equilibrium_time(times, spans, tolerance: float = EQUILIBRIUM_TOLERANCE) -> float:
    """First time from which |span / last span - 1| <= tolerance holds to the end, if that stretch lasts at
    least SETTLED_SHARE of the last time; NaN otherwise (still changing at the end of the run)."""
    times, spans = np.asarray(times, float), np.asarray(spans, float)
    settled = np.abs(spans / spans[-1] - 1.0) <= tolerance
    k = settled.size
    while k > 0 and settled[k - 1]:
        k -= 1
    if k == settled.size or times[-1] - times[k] < SETTLED_SHARE * times[-1]:
        return float("nan")
    return float(times[k])


def interface_speed(found: list[Shape], t_from: float) -> float:
    """Least-squares dx_mid/dt over the shapes at t >= t_from; NaN under two of them."""
    t = np.array([s.t for s in found if s.t >= t_from - 1e-9])
    x = np.array([s.x_mid for s in found if s.t >= t_from - 1e-9])
    return float(np.polyfit(t, x, 1)[0]) if t.size >= 2 else float("nan")


def normalised_slopes(s: Shape, y, x, split: float = NORMALISED_BREAK) -> tuple[float, float]:
    """Inclination (deg) of the normalised interface below and above `split` of the depth."""
    xi, zeta = s.normalised(y, x)
    return inclination_deg(zeta[zeta <= split], xi[zeta <= split]), inclination_deg(zeta[zeta >= split],
                                                                                     xi[zeta >= split])


def uniform_state_window(swe: Solution, t: float) -> tuple[float, float]:
    """The middle half of SWE's uniform state (h2, u2) at time t: between the fan's edge and the bore."""
    lo, hi = float(swe.rarefaction_tail(t)), float(swe.front(t))
    return lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)


def behind_bore_velocity(velocity: pd.DataFrame, swe: Solution, t: float) -> float:
    """Mean depth-averaged velocity over `uniform_state_window` at time t (NaN when no column is there)."""
    d = velocity[np.isclose(velocity.t, t, rtol=0, atol=1e-9)]
    lo, hi = uniform_state_window(swe, t)
    u = d.u[(d.x >= lo) & (d.x <= hi)].to_numpy()
    u = u[np.isfinite(u)]
    return float(u.mean()) if u.size else float("nan")


# --- near field (section 4) -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """One time of field.csv back on its grid (rows = y); NaN at dry points."""
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    psi: np.ndarray
    u: np.ndarray
    v: np.ndarray


def grid_at(field: pd.DataFrame, t: float) -> Grid:
    d = field[np.isclose(field.t, t, rtol=0, atol=1e-9)]
    xs, ys = np.unique(d.x), np.unique(d.y)
    i, j = np.searchsorted(xs, d.x), np.searchsorted(ys, d.y)
    arrays = {}
    for name in ("phi", "psi", "u", "v"):
        a = np.full((ys.size, xs.size), np.nan)
        a[j, i] = d[name].to_numpy()
        arrays[name] = a
    return Grid(xs, ys, **arrays)


@dataclass(frozen=True)
class NearField:
    """Section-4 measurements at one time (module docstring)."""
    t: float
    inclination_deg: float
    front_x: float
    tail_share_front: float
    layer_length: float
    layer_thickness: float


def surface_layer(g: Grid, x_max: float) -> tuple[float, float]:
    """Longest run of columns with x < x_max whose top wet point is tail water (psi < 0.5) over reservoir
    water: (its length, its mean tail thickness); (0, 0) when there is none."""
    dx = g.x[1] - g.x[0] if g.x.size > 1 else 0.0
    dy = g.y[1] - g.y[0] if g.y.size > 1 else 0.0
    thickness = np.zeros(g.x.size)
    for c in np.nonzero(g.x < x_max)[0]:
        wet = np.nonzero(np.isfinite(g.psi[:, c]))[0]
        if wet.size == 0 or g.psi[wet[-1], c] >= 0.5:
            continue
        res = wet[g.psi[wet, c] >= 0.5]
        if res.size:
            thickness[c] = (wet[-1] - res[-1]) * dy
    best, best_sum, run, run_sum = 0, 0.0, 0, 0.0
    for th in thickness:
        run, run_sum = (run + 1, run_sum + th) if th > 0 else (0, 0.0)
        if run > best:
            best, best_sum = run, run_sum
    return best * dx, (best_sum / best if best else 0.0)


def tail_share_front(g: Grid, x_front: float, h0: float, h1: float) -> float:
    """Tail-water share of the water above h1 within h0 behind the front."""
    cols = (g.x >= x_front - h0) & (g.x <= x_front)
    rows = g.y > h1
    phi, psi = g.phi[np.ix_(rows, cols)], g.psi[np.ix_(rows, cols)]
    ok = np.isfinite(phi) & np.isfinite(psi)
    total = phi[ok].sum()
    return float((phi[ok] * (1.0 - psi[ok])).sum() / total) if total > 0 else float("nan")


def near_field(t: float, interface: pd.DataFrame, field: pd.DataFrame, x_front: float, h0: float,
               h1: float) -> NearField:
    y, x = rows_at(interface, t)
    g = grid_at(field, t)
    length, thickness = surface_layer(g, x_front)
    return NearField(t=float(t), inclination_deg=inclination_deg(y, x), front_x=float(x_front),
                     tail_share_front=tail_share_front(g, x_front, h0, h1), layer_length=length,
                     layer_thickness=thickness)
