"""Measurements of the water-water interface (Jian et al. 2015, sections 4 and 5), all taken from one field: the
reservoir share psi at the scene's smoothing length L (`share.csv`, comparisons.share), the same for SPH and VOF.
The interface is the psi = 0.5 line of that field inside the water (phi >= 0.5), traced by marching squares
(scikit-image `measure.find_contours`, which interpolates linearly along grid edges and leaves out NaN points: the
field is on a uniform grid, so the lighter of the two libraries the design allows is enough; pyvista would only
pay for itself on a VOF mesh that is not uniform). Of the lines found, the interface is the longest.

Long channel (section 5, Figures 12-17), at each output time:
- mixing-zone depth d = y_surface - y_bed, from `interface.bed_height` above the bed (the study traced the
  interface from one particle size up) to the line's highest point, where it meets the free surface;
- slopes: the inclination from the horizontal, atan2(1, a), of the least-squares line x = a y + b through the
  line (resampled evenly along its length) between BANDS of the depth: 10-50 % (below mid-depth) and 50-90 %
  (above), leaving out the ends, where the smoothing bends it (90 deg = vertical, below 90 = leaning downstream
  with height); the whole-line slope is the fit over 10-90 %;
- bed point and surface point: where the lower fit reaches the bed height and the upper fit the surface. Within
  about 2L of the bed and of the surface the field's smoothing bends the traced line (at the bed its mirror
  image makes it meet the bed at right angles), by an amount set by L and not by the flow; continuing the
  bands' fits to the ends gives the points a sharp field would give for an interface straight in each band;
  span s = x_surface - x_bed;
- normalised interface ((x - x_bed) / s, (y - y_bed) / d); its overall slope is the same fit over the whole
  normalised line between 10 and 90 % (the ends left out as above), so that a curved or kinked interface can
  differ from the study's 45 deg (the chord is 45 deg by construction and is not used);
- the top's lean (the study: the normalised interface is "milder above 80 %" of the depth): over the top band
  NORMALISED_TOP, of height H = 0.15 d, the horizontal travel of the band's own fit a_top H less that of the
  whole-line fit a_whole H, a length, taken in the direction the line leans (the span's sign): > 0 the top leans
  further than the line below it would (milder, in the study's words), < 0 it stands steeper. Not the band's
  angle: the band is short (1.2 m of an 8 m zone at h1 = 7 m) and nearly upright, so an angle fitted to it turns
  on a travel below the field's smoothing length (the SPH h1 = 7 m top read 62 deg at 0.2 m and 75 deg at
  0.25 m from travels of 0.28 and 0.10 m, with L = 0.5 m, while every other slope of those runs agreed within
  5 deg); as a length it is judged as the field's lengths are, and a lean within L is one the field does not
  resolve;
- the equivalent interface, beside the traced line (a second definition of the same slopes, span and normalised
  slope, by the same band fits): in each row of the field from the bed height up, x_e(y) = x_lo + sum_x phi psi
  dx, the row's reservoir water laid out from the field's upstream edge x_lo (pure reservoir water), up to the
  first row where that point is not in the water. Where the psi = 0.5 line is sharp and single-valued in y the
  two coincide; where it folds (a tongue of one body over the other: a band fit through a folded line measures the
  fold, not a slope) x_e is single-valued by construction, the row's volume-equivalent position, as the contact
  is the column's;
- the mean interface: the equivalent interface averaged over the settled flow, the output times from MEAN_FROM of
  the run on (after the study's equilibrium, about 20 s of 50), in the frame of the contact: per row, the mean of
  x_e(y) - x_contact over those times, placed at the last time's contact; the same band fits give its slopes,
  span and normalised slope. The settled interface still moves and rolls up (at h1 = 3 m its shear layer winds
  into billows that change from one output to the next and with the spacing); a fit through one instant measures
  the billows, the mean over the settled times measures the shape they fluctuate about, as the mean profile of a
  turbulent mixing layer is what converges;
- the shear layer: the mean interface between 10 and 90 % of the depth fitted by least squares with the mean
  profile of a mixing layer, x = x_c + (S/2) tanh((y - y_c)/delta) (the hyperbolic-tangent layer of Michalke
  1964): the upper water stands S downstream of the lower (S < 0: upstream), across a layer of thickness 2 delta
  centred at y_c, whose slope at the centre is atan2(1, S / (2 delta)). The mean interface of a run is S-shaped (at
  h1 = 3 m, SPH: the water below about 0.6 of the depth 8 m behind the contact, above it 9 m ahead, the change
  across 1-2 m); band fits split at mid-depth measure where that steep middle falls against the split (SPH's mean
  slope below mid-depth moved 12 deg between 0.2 and 0.25 m while the middle rose 0.2 m), the fit follows the
  middle wherever it lies. None when the fitted centre sits on the band's edge (no layer within the band) or the
  fit does not converge; delta is held between L/4 and the depth (a thicker layer is a straight interface);
- contact: the volume-equivalent position x_lo + integral of sigma(x) dx over the mixing zone, with sigma the
  reservoir share of a column's water: the vertical line that leaves as much tail water upstream of it as
  reservoir water downstream. It is where SWE's contact discontinuity x0 + u2 t is, whatever the interface's
  shape, so it is checked against it;
- equilibrium time: the span history smoothed by a centred mean over SMOOTHING_OUTPUTS output times settles
  when it stays within EQUILIBRIUM_TOLERANCE of its mean over the last SETTLED_SHARE of the run; the time from
  which it stays so, where the smoothed span's distance from the settled one crosses the tolerance, linearly
  between the output time before and the first one within (NaN: not settled, the last stretch itself varies by
  more than the tolerance). Read off a history sampled at the output times, it is not known closer than one
  output interval (the report's convergence bound);
- interface speed: the least-squares dx_mid/dt of the mid-depth position after the equilibrium time (over the
  last half of the run when it has not settled); contact speed: the same of the contact over the scene's window;
- velocity deficit: 1 - U / u2, with U the mean depth-averaged velocity over the middle half of the SWE
  uniform state (between the fan's downstream edge and the bore), where SWE gives exactly u2;
- surface lag: over the same window, on the velocity field (field.csv), the mean over its columns of u at the
  column's highest wet point less the column's mean u: zero for the uniform column SWE assumes, negative where the
  surface water is held back (VOF's water and air share one velocity in the cells the free surface crosses, so
  the water there is dragged by the air it sets moving: at h1 = 3 m and 0.5 m cells its surface water lags the
  column by 0.6-0.8 m/s, and tail water drifts upstream along the surface relative to the contact, tens of metres
  in 50 s, a layer the interface's shape then shows).
Near field (section 4, Figures 5-7), at each snapshot, on the same field:
- plunging front: the leading edge of the reservoir water, the furthest downstream point of the largest
  connected region of it (wet, psi >= 0.5). Not the bore: on a deep tail layer the bore runs ahead of the
  reservoir water (at h1 = 0.058 m, 0.6 s: the bore at 0.99 m, the reservoir water's edge at 0.69 m), and the study
  places the layer of tail water carried onto the surface "upstream of the plunging front";
- inclination of the line from its lower end to its highest point, between 10 and 90 % of that rise (same fit):
  past its highest point the line runs back upstream under the tail water carried onto the reservoir water (the
  surface layer, measured apart), and a fit through that part measured the layer, not the front (a 60 deg front
  under a 6 mm layer read 149 deg; at 1.25 mm the 0.196 s front read 113 deg against 72 deg at 1.67 mm, once the
  finer run resolved the layer); as the long channel's shapes are cut at their highest point;
- tail share of the plunging front: the tail-water share of the water above h1 within h0 behind it;
- surface layer: the columns upstream of the plunging front whose top is tail water (psi < 0.5) lying on
  reservoir water; its length from the most upstream of them to the most downstream, its thickness the mean over
  them (from the surface down to the highest reservoir point). The layer's tip, not its longest unbroken run:
  where the layer thins to the field's resolution a column's top reads reservoir water, and the coarser the run
  the more such gaps (at 0.196 s the 1.25, 1.67 and 2.5 mm runs held one, two and three pieces; the longest read
  57.5, 35 and 25 mm, the tip 57.5, 55 and 52.5 mm upstream of the plunging front).
The field's own convergence (ours; the study has none): two runs' fields at one smoothing length L and time,
on their common columns, the second one moved by a whole number of grid points (the section-5 runs in the frame
of their contacts, where the shape is measured; the near field where it is): the field offset
    D = sum w |psi_a - psi_b| dA / l,  w = min(phi_a, phi_b, 1),  l = the length of a's interface line there,
the area where one field holds reservoir water and the other tail water, per metre of interface: for two sharp
interfaces, the mean distance between them normal to the line (a horizontal distance would blow up where the
interface lies nearly flat, as in the middle of section 5's S-shaped mean interfaces). It is taken on psi, which the
Shepard normalisation makes exactly 0 or 1 away from the interface, so that the bulk's sampling noise in phi does
not add up over the mixing zone's area, and where both fields hold water, so that a free surface a little higher
in one of them is no offset. Fields further apart than L were placed differently by the flow, and no definition
on them can be expected to hold still; fields within L can still hide a local change (it is an average over the
line), so a quantity that moves between them reads a part that moved more than the mean, or is over-sensitive:
the near-field inclination is also judged over the part it reads (the front face's points widened by L). The mean
interface's quantities are judged on the mean field: phi and phi psi averaged over the same output times, each
moved into its contact's frame by whole grid points (a point no time holds counts as no water).
Overturning (sections 3 and 4: a front that breaks, a plunging wave that forms), on the same field's water
(phi >= 0.5): the surface overhangs where, in one column, air lies below water of the main body (the largest
connected wet region, so that a detached splash does not count), by at least the smoothing length L (two grid
points: thinner air is below what the field resolves); the overhang is the column with the deepest such air, its x
and that depth. In a scene with a gate, the columns within L of the gate are left out: the gate's plate, while
in the water, is dry under the reservoir water that the smoothing spreads over it.
Mushroom jet (sections 3 and 4: "a mushroom-shaped jet forms where the plunging front meets the tail water"), on
the same field: the tail water (wet, psi < 0.5) of the largest connected tail body that has risen above the tail
depth h1 by more than 2L is the jet; a column of the jet is undercut where at least two grid points (L) below its
highest tail water are not tail water (air, or reservoir water that has run under it), and is a stem where it is
not. The jet is a mushroom when one stretch of risen columns holds a stem with at least two undercut columns (L)
on each side of it: a head that overhangs its stem upstream and downstream by the smoothing length or more (one
column is what the smoothing alone makes of a stem standing beside reservoir water). Reported: the stem's x and
the head's extent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from skimage.measure import find_contours

if TYPE_CHECKING:
    from comparisons.adapters.swe import Solution

BANDS = {"below": (0.1, 0.5), "above": (0.5, 0.9), "whole": (0.1, 0.9)}  # shares of the mixing-zone depth
NORMALISED_TOP = (0.8, 0.95)  # the study: "milder above 80 % of the depth"; the top 5 % left out as above
EQUILIBRIUM_TOLERANCE = 0.1  # of the settled span
SMOOTHING_OUTPUTS = 3  # output times in the centred mean of the span history
SETTLED_SHARE = 0.25  # of the run: the stretch the settled span is taken over
MEAN_FROM = 0.5  # of the run: the mean interface averages the output times from here on


def inclination_deg(y: np.ndarray, x: np.ndarray) -> float:
    """Angle from the horizontal (deg, 0-180) of the least-squares line x = a y + b; NaN under two points."""
    y, x = np.asarray(y, float), np.asarray(x, float)
    if y.size < 2 or np.ptp(y) == 0:
        return float("nan")
    a = np.polyfit(y, x, 1)[0]
    return math.degrees(math.atan2(1.0, a))


@dataclass(frozen=True)
class ShareGrid:
    """One time of share.csv back on its grid (rows = y); NaN where no point was stored."""
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    psi: np.ndarray

    @property
    def spacing(self) -> float:
        return float(self.x[1] - self.x[0]) if self.x.size > 1 else float(self.y[1] - self.y[0])

    @property
    def smoothing(self) -> float:
        """L: the grid's spacing is L/2 (comparisons.share)."""
        return 2.0 * self.spacing

    @property
    def wet(self) -> np.ndarray:
        return np.nan_to_num(self.phi) >= 0.5


def share_at(table: pd.DataFrame, t: float) -> ShareGrid | None:
    """The share field at output time t (None when the table holds no point then)."""
    d = table[np.isclose(table.t, t, rtol=0, atol=1e-9)]
    if len(d) < 4:
        return None
    dx = float(np.min(np.diff(np.unique(d.x)))) if d.x.nunique() > 1 else float(np.min(np.diff(np.unique(d.y))))
    i = np.rint((d.x.to_numpy() - d.x.min()) / dx).astype(int)
    j = np.rint(d.y.to_numpy() / dx).astype(int)
    phi, psi = np.full((j.max() + 1, i.max() + 1), np.nan), np.full((j.max() + 1, i.max() + 1), np.nan)
    phi[j, i], psi[j, i] = d.phi.to_numpy(), d.psi.to_numpy()
    return ShareGrid(float(d.x.min()) + dx * np.arange(i.max() + 1), dx * np.arange(j.max() + 1), phi, psi)


def field_offset(a: ShareGrid, b: ShareGrid, shift: float = 0.0,
                 box: tuple[float, float, float, float] | None = None) -> float:
    """The field offset D of `b`, moved downstream by `shift` (rounded to grid points), against `a` (module
    docstring), over the grid points and the part of a's line inside `box` = (x_lo, x_hi, y_lo, y_hi) when given
    (the part of the field a quantity reads); NaN when the two share no column, `a` has no interface line there or
    the spacings differ."""
    dx = a.spacing
    if not math.isclose(dx, b.spacing, rel_tol=1e-6):
        return float("nan")
    ia0, ib0 = int(round(a.x[0] / dx)), int(round(b.x[0] / dx)) + int(round(shift / dx))
    lo, hi = max(ia0, ib0), min(ia0 + a.x.size, ib0 + b.x.size)
    if hi <= lo:
        return float("nan")
    ny = max(a.y.size, b.y.size)

    def part(g: ShareGrid, i0: int) -> tuple[np.ndarray, np.ndarray]:
        phi, psi = np.zeros((ny, hi - lo)), np.zeros((ny, hi - lo))
        cols = slice(lo - i0, hi - i0)
        phi[: g.y.size] = np.where(np.isfinite(g.psi[:, cols]), np.nan_to_num(g.phi[:, cols]), 0.0)
        psi[: g.y.size] = np.nan_to_num(g.psi[:, cols])
        return phi, psi

    (phi_a, psi_a), (phi_b, psi_b) = part(a, ia0), part(b, ib0)
    w = np.clip(np.minimum(phi_a, phi_b), 0.0, 1.0)
    line = interface_line(a)
    if line is None:
        return float("nan")
    x, y = line
    inside = (x >= (lo - 0.5) * dx) & (x <= (hi - 0.5) * dx)
    if box is not None:
        x_lo, x_hi, y_lo, y_hi = box
        gx, gy = dx * np.arange(lo, hi), dx * np.arange(ny)
        w = w * (((gx >= x_lo) & (gx <= x_hi))[None, :] & ((gy >= y_lo) & (gy <= y_hi))[:, None])
        inside &= (x >= x_lo) & (x <= x_hi) & (y >= y_lo) & (y <= y_hi)
    length = float((np.hypot(np.diff(x), np.diff(y)) * (inside[:-1] & inside[1:])).sum())
    return float((w * np.abs(psi_a - psi_b)).sum() * dx * dx / length) if length > 0 else float("nan")


def mean_field(table: pd.DataFrame, t_from: float) -> ShareGrid | None:
    """The mean field over the share table's output times from t_from on, x measured from each time's contact
    (module docstring); None under two times."""
    grids = [g for t in np.unique(table.t[table.t >= t_from - 1e-9]) if (g := share_at(table, t)) is not None]
    if len(grids) < 2:
        return None
    dx = grids[0].spacing
    starts = [int(round((g.x[0] - contact_position(g)) / dx)) for g in grids]
    lo, nx = min(starts), max(i0 + g.x.size for i0, g in zip(starts, grids)) - min(starts)
    ny = max(g.y.size for g in grids)
    phi, res = np.zeros((ny, nx)), np.zeros((ny, nx))
    for i0, g in zip(starts, grids):
        p = np.nan_to_num(g.phi)
        phi[: g.y.size, i0 - lo: i0 - lo + g.x.size] += p
        res[: g.y.size, i0 - lo: i0 - lo + g.x.size] += p * np.nan_to_num(g.psi)
    with np.errstate(invalid="ignore", divide="ignore"):
        psi = np.where(phi > 0, res / phi, np.nan)
    return ShareGrid(dx * (lo + np.arange(nx)), dx * np.arange(ny), phi / len(grids), psi)


def interface_line(g: ShareGrid) -> tuple[np.ndarray, np.ndarray] | None:
    """(x, y) of the psi = 0.5 line inside the water, the longest one, from its lower end; None when none."""
    psi = np.where(g.wet, g.psi, np.nan)
    best, best_len = None, 0.0
    for c in find_contours(psi, 0.5):
        x, y = g.x[0] + c[:, 1] * g.spacing, g.y[0] + c[:, 0] * g.spacing
        length = float(np.hypot(np.diff(x), np.diff(y)).sum())
        if length > best_len:
            best, best_len = (x, y), length
    if best is None or best_len == 0.0:
        return None
    x, y = best
    return (x, y) if y[0] <= y[-1] else (x[::-1], y[::-1])


def resample(x: np.ndarray, y: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points evenly spaced along a polyline (so that a fit weighs its length, not its vertex density)."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    at = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / step)) + 1))
    return np.interp(at, s, x), np.interp(at, s, y)


def crossing(x: np.ndarray, y: np.ndarray, level: float) -> float:
    """x where a polyline first reaches height `level` from its start (linear between vertices); NaN if never."""
    above = np.nonzero(y >= level)[0]
    if above.size == 0:
        return float("nan")
    k = int(above[0])
    if k == 0:
        return float(x[0])
    f = (level - y[k - 1]) / (y[k] - y[k - 1])
    return float(x[k - 1] + f * (x[k] - x[k - 1]))


def band_slope(x: np.ndarray, y: np.ndarray, y_bed: float, depth: float, band: tuple[float, float]) -> float:
    """Inclination (deg) of the fit x = a y + b over the points between two shares of the depth."""
    sel = in_band(y, y_bed, depth, band)
    return inclination_deg(y[sel], x[sel])


def in_band(y: np.ndarray, y_bed: float, depth: float, band: tuple[float, float]) -> np.ndarray:
    """The points between two shares of the depth above y_bed."""
    return (y >= y_bed + band[0] * depth) & (y <= y_bed + band[1] * depth)


def contact_position(g: ShareGrid) -> float:
    """Volume-equivalent contact: x_lo + sum over columns of sigma dx, sigma = sum_y w phi psi / sum_y w phi the
    column's reservoir share (w = 1/2 on the bed row, which holds half a cell; phi weighs the surface rows)."""
    w = np.nan_to_num(g.phi) * np.where(np.arange(g.y.size) == 0, 0.5, 1.0)[:, None]
    water = w.sum(axis=0)
    reservoir = (w * np.nan_to_num(g.psi)).sum(axis=0)
    sigma = np.where(water > 0, reservoir / np.where(water > 0, water, 1.0), 0.0)
    return float(g.x[0] - 0.5 * g.spacing + sigma.sum() * g.spacing)


@dataclass(frozen=True)
class Shape:
    """The interface at one time (module docstring)."""
    t: float
    x_bed: float
    y_bed: float
    x_surface: float
    y_surface: float
    x_mid: float
    slope_below_deg: float
    slope_above_deg: float
    slope_whole_deg: float
    normalised_slope_deg: float
    top_excess_m: float
    contact_x: float
    smoothing: float  # L of the field it was measured on
    line_x: np.ndarray
    line_y: np.ndarray

    @property
    def span(self) -> float:
        return self.x_surface - self.x_bed

    @property
    def depth(self) -> float:
        return self.y_surface - self.y_bed

    def normalised(self) -> tuple[np.ndarray, np.ndarray]:
        """((x - x_bed) / span, (y - y_bed) / depth) of the line."""
        return (self.line_x - self.x_bed) / self.span, (self.line_y - self.y_bed) / self.depth


def line_fit(x: np.ndarray, y: np.ndarray, lo: float, hi: float) -> tuple[float, float] | None:
    """(a, b) of the least-squares x = a y + b through the points with lo <= y <= hi; None under two."""
    sel = (y >= lo) & (y <= hi)
    if sel.sum() < 2 or np.ptp(y[sel]) == 0:
        return None
    a, b = np.polyfit(y[sel], x[sel], 1)
    return float(a), float(b)


def shape(t: float, g: ShareGrid, bed_height: float) -> Shape | None:
    """The interface's points, slopes and contact at one time; None without a line that rises from the bed
    height by more than twice the smoothing length."""
    line = interface_line(g)
    if line is None:
        return None
    x, y = resample(*line, 0.25 * g.spacing)
    return shape_of_line(t, x, y, bed_height, g.smoothing, contact_position(g))


def up_to_highest(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A line from its lower end up to its highest point (where it meets the surface); what follows is left out."""
    top = int(np.argmax(y))
    return x[: top + 1], y[: top + 1]


def shape_of_line(t: float, x: np.ndarray, y: np.ndarray, bed_height: float, smoothing: float,
                  contact_x: float = math.nan) -> Shape | None:
    """The module docstring's definitions applied to a line (x, y) from its lower end, evenly sampled."""
    x, y = up_to_highest(x, y)
    y_bed, y_surface = bed_height, float(y[-1])
    depth = y_surface - y_bed
    if depth <= 2.0 * smoothing:
        return None
    fits = {name: line_fit(x, y, y_bed + lo * depth, y_bed + hi * depth) for name, (lo, hi) in BANDS.items()}
    if fits["below"] is None or fits["above"] is None:
        return None
    slopes = {name: math.degrees(math.atan2(1.0, f[0])) if f else math.nan for name, f in fits.items()}
    x_bed = fits["below"][0] * y_bed + fits["below"][1]
    x_surface = fits["above"][0] * y_surface + fits["above"][1]
    span = x_surface - x_bed
    norm_all = float("nan")
    if abs(span) > smoothing:
        xi, zeta = (x - x_bed) / span, (y - y_bed) / depth
        for_fit = (zeta >= BANDS["whole"][0]) & (zeta <= BANDS["whole"][1])
        norm_all = inclination_deg(zeta[for_fit], xi[for_fit])
    top = line_fit(x, y, y_bed + NORMALISED_TOP[0] * depth, y_bed + NORMALISED_TOP[1] * depth)
    band_height = (NORMALISED_TOP[1] - NORMALISED_TOP[0]) * depth
    top_excess = ((top[0] - fits["whole"][0]) * math.copysign(band_height, span) if top and fits["whole"]
                  else float("nan"))
    return Shape(t=float(t), x_bed=x_bed, y_bed=y_bed, x_surface=x_surface, y_surface=y_surface,
                 x_mid=crossing(x, y, y_bed + 0.5 * depth), slope_below_deg=slopes["below"],
                 slope_above_deg=slopes["above"], slope_whole_deg=slopes["whole"], normalised_slope_deg=norm_all,
                 top_excess_m=top_excess, contact_x=contact_x, smoothing=smoothing, line_x=x,
                 line_y=y)


def equivalent_line(g: ShareGrid, bed_height: float) -> tuple[np.ndarray, np.ndarray]:
    """(x_e, y) of the equivalent interface (module docstring): per row from the bed height up, x_lo + sum phi
    psi dx (phi clipped to [0, 1]), until the first row where (x_e, y) is not in the water."""
    water = np.clip(np.nan_to_num(g.phi), 0.0, 1.0) * np.nan_to_num(g.psi)
    x_e = g.x[0] - 0.5 * g.spacing + water.sum(axis=1) * g.spacing
    rows = np.nonzero(g.y >= bed_height)[0]
    cols = np.clip(np.rint((x_e - g.x[0]) / g.spacing).astype(int), 0, g.x.size - 1)
    dry = np.nonzero(~g.wet[rows, cols[rows]])[0]
    rows = rows[: dry[0]] if dry.size else rows
    return x_e[rows], g.y[rows]


def equivalent_shape(t: float, g: ShareGrid, bed_height: float) -> Shape | None:
    """The module docstring's definitions applied to the equivalent interface at one time."""
    return shape_of_line(t, *equivalent_line(g, bed_height), bed_height, g.smoothing, contact_position(g))


def mean_equivalent_shape(table: pd.DataFrame, bed_height: float, t_from: float) -> Shape | None:
    """The mean interface (module docstring) over the share table's output times from t_from on: per row, the
    mean of x_e - x_contact over the rows that every time's equivalent line reaches; None under two times."""
    lines = []  # (t, x_e - contact, y, contact, smoothing) per output time
    for t in np.unique(table.t[table.t >= t_from - 1e-9]):
        g = share_at(table, t)
        if g is not None:
            x_e, y = equivalent_line(g, bed_height)
            contact = contact_position(g)
            lines.append((t, x_e - contact, y, contact, g.smoothing))
    rows = min((line[2].size for line in lines), default=0)
    if len(lines) < 2 or rows < 2:
        return None
    t, _, y, contact, smoothing = lines[-1]
    offset = np.mean([line[1][:rows] for line in lines], axis=0)
    return shape_of_line(t, contact + offset, y[:rows], bed_height, smoothing, contact)


@dataclass(frozen=True)
class ShearLayer:
    """The mean interface as a shear layer (module docstring): x = x_c + (S/2) tanh((y - y_c)/delta)."""
    span: float  # S (m): the upper water's position downstream of the lower's
    centre_x: float  # x_c (m)
    centre_y: float  # y_c (m)
    thickness: float  # 2 delta (m)
    slope_deg: float  # inclination at the centre, atan2(1, S / (2 delta)): 90 = vertical, below 90 leaning downstream
    rms: float  # m: the fit's residual

    def x(self, y: np.ndarray) -> np.ndarray:
        """The fitted interface's x at heights y."""
        return _tanh_layer(np.asarray(y, float), self.centre_x, self.span, self.centre_y, 0.5 * self.thickness)


def _tanh_layer(y, x_c, span, y_c, delta):
    return x_c + 0.5 * span * np.tanh((y - y_c) / delta)


def shear_layer(s: Shape) -> ShearLayer | None:
    """The shear-layer fit of an interface line (module docstring), over BANDS["whole"] of its depth."""
    from scipy.optimize import curve_fit
    lo, hi = (s.y_bed + share * s.depth for share in BANDS["whole"])
    sel = (s.line_y >= lo) & (s.line_y <= hi)
    y, x = s.line_y[sel], s.line_x[sel]
    if y.size < 5:
        return None
    guess = [float(np.median(x)), float(x[-1] - x[0]), 0.5 * (lo + hi), 0.25 * s.depth]
    bounds = ([-np.inf, -np.inf, lo, 0.25 * s.smoothing], [np.inf, np.inf, hi, s.depth])
    try:
        (x_c, span, y_c, delta), _ = curve_fit(_tanh_layer, y, x, p0=guess, bounds=bounds, maxfev=20000)
    except (RuntimeError, ValueError):
        return None
    if min(y_c - lo, hi - y_c) < 0.01 * s.depth:
        return None
    rms = float(np.sqrt(np.mean((x - _tanh_layer(y, x_c, span, y_c, delta)) ** 2)))
    return ShearLayer(span=float(span), centre_x=float(x_c), centre_y=float(y_c), thickness=2.0 * float(delta),
                      slope_deg=math.degrees(math.atan2(1.0, span / (2.0 * delta))), rms=rms)


def shapes(table: pd.DataFrame, bed_height: float) -> list[Shape]:
    """The interface's shape at every time of a share table (times without an interface left out)."""
    out = []
    for t in np.unique(table.t):
        g = share_at(table, t)
        s = shape(t, g, bed_height) if g is not None else None
        if s is not None:
            out.append(s)
    return out


def smoothed(values, outputs: int = SMOOTHING_OUTPUTS) -> np.ndarray:
    """Centred running mean over `outputs` values (fewer at the ends)."""
    v = np.asarray(values, float)
    half = outputs // 2
    return np.array([v[max(0, k - half): k + half + 1].mean() for k in range(v.size)])


def equilibrium_time(times, spans, tolerance: float = EQUILIBRIUM_TOLERANCE) -> float:
    """The time from which the smoothed span stays within `tolerance` of its mean over the last SETTLED_SHARE of
    the run: where its distance |s / s_settled - 1| falls to the tolerance, linearly between the last output
    time outside and the first inside; NaN when that last stretch itself varies by more (still changing at the
    end of the run)."""
    times, s = np.asarray(times, float), smoothed(spans)
    last = times >= times[-1] * (1.0 - SETTLED_SHARE) - 1e-9
    distance = np.abs(s / float(s[last].mean()) - 1.0)
    near = distance <= tolerance
    if not near[last].all():
        return float("nan")
    k = near.size
    while k > 0 and near[k - 1]:
        k -= 1
    if k == 0:
        return float(times[0])
    share = (distance[k - 1] - tolerance) / (distance[k - 1] - distance[k])
    return float(times[k - 1] + share * (times[k] - times[k - 1]))


def fitted_speed(times, positions) -> float:
    """Least-squares dx/dt; NaN under two points."""
    t, x = np.asarray(times, float), np.asarray(positions, float)
    ok = np.isfinite(t) & np.isfinite(x)
    return float(np.polyfit(t[ok], x[ok], 1)[0]) if ok.sum() >= 2 else float("nan")


def interface_speed(found: list[Shape], t_equilibrium: float) -> float:
    """dx_mid/dt after the equilibrium time, or over the last half of the run when it has not settled."""
    t_from = t_equilibrium if math.isfinite(t_equilibrium) else 0.5 * found[-1].t
    late = [s for s in found if s.t >= t_from - 1e-9]
    return fitted_speed([s.t for s in late], [s.x_mid for s in late])


def contact_speed(found: list[Shape], window: tuple[float, ...]) -> float:
    """d contact_x / dt over the window (all times when the window is empty)."""
    lo, hi = window if window else (-math.inf, math.inf)
    inside = [s for s in found if lo - 1e-9 <= s.t <= hi + 1e-9]
    return fitted_speed([s.t for s in inside], [s.contact_x for s in inside])


def contact_errors(found: list[Shape], swe: Solution, window: tuple[float, ...]) -> tuple[float, float]:
    """Against SWE's contact x0 + u2 t: the largest |x_contact - x_swe| / (u2 t) over the output times in the
    window, and the contact speed's |U / u2 - 1|; NaN without two shapes there."""
    lo, hi = window if window else (-math.inf, math.inf)
    inside = [s for s in found if lo - 1e-9 <= s.t <= hi + 1e-9 and s.t > 0]
    if len(inside) < 2:
        return float("nan"), float("nan")
    position = max(abs(s.contact_x - float(swe.contact(s.t))) / (swe.u2 * s.t) for s in inside)
    return position, abs(contact_speed(inside, ()) / swe.u2 - 1.0)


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


# --- the velocity field (field.csv) -------------------------------------------------------------------------------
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


def surface_lag(field: pd.DataFrame, swe: Solution, t: float) -> float:
    """The surface lag (module docstring) at time t on field.csv; NaN when no wet column lies in the window."""
    g = grid_at(field, t)
    lo, hi = uniform_state_window(swe, t)
    lags = []
    for c in np.nonzero((g.x >= lo) & (g.x <= hi))[0]:
        wet = np.nonzero((np.nan_to_num(g.phi[:, c]) >= 0.5) & np.isfinite(g.u[:, c]))[0]
        if wet.size >= 2:
            lags.append(g.u[wet[-1], c] - g.u[wet, c].mean())
    return float(np.mean(lags)) if lags else float("nan")


# --- near field (section 4) -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NearField:
    """Section-4 measurements at one time (module docstring)."""
    t: float
    inclination_deg: float
    front_x: float  # the bore's (the run's front)
    plunging_front_x: float
    tail_share_front: float
    layer_length: float
    layer_thickness: float


def surface_layer(g: ShareGrid, x_max: float) -> tuple[float, float]:
    """The surface layer upstream of x_max (module docstring): (its length from its most upstream column to its
    most downstream, the mean tail thickness over its columns); (0, 0) when no column has one."""
    wet_grid, columns, thickness = g.wet, [], []
    for c in np.nonzero(g.x < x_max)[0]:
        wet = np.nonzero(wet_grid[:, c])[0]
        if wet.size == 0 or g.psi[wet[-1], c] >= 0.5:
            continue
        res = wet[g.psi[wet, c] >= 0.5]
        if res.size:
            columns.append(c)
            thickness.append((wet[-1] - res[-1]) * g.spacing)
    if not columns:
        return 0.0, 0.0
    return (columns[-1] - columns[0] + 1) * g.spacing, float(np.mean(thickness))


def plunging_front(g: ShareGrid) -> float:
    """x of the reservoir water's leading edge (module docstring); NaN where the field holds none."""
    region = _largest_region(g.wet & (np.nan_to_num(g.psi) >= 0.5))
    return float("nan") if region is None else float(g.x[np.nonzero(region.any(axis=0))[0][-1]])


def tail_share_front(g: ShareGrid, x_front: float, h0: float, h1: float) -> float:
    """Tail-water share of the water above h1 within h0 behind x_front (the plunging front)."""
    cols = (g.x >= x_front - h0) & (g.x <= x_front)
    rows = g.y > h1
    phi, psi = g.phi[np.ix_(rows, cols)], g.psi[np.ix_(rows, cols)]
    ok = g.wet[np.ix_(rows, cols)] & np.isfinite(psi)
    total = phi[ok].sum()
    return float((phi[ok] * (1.0 - psi[ok])).sum() / total) if total > 0 else float("nan")


def front_face(g: ShareGrid) -> tuple[np.ndarray, np.ndarray] | None:
    """The points of the line that the near-field inclination is fitted to (module docstring): from its lower end
    to its highest point, between BANDS["whole"] of that rise; None without a line."""
    line = interface_line(g)
    if line is None:
        return None
    x, y = up_to_highest(*resample(*line, 0.25 * g.spacing))
    sel = in_band(y, float(y.min()), float(np.ptp(y)), BANDS["whole"])
    return x[sel], y[sel]


def near_field(t: float, g: ShareGrid, x_front: float, h0: float, h1: float) -> NearField:
    """The near-field measurements at time t (module docstring); x_front is the bore's, kept beside them. Without
    reservoir water in the field (plunging front NaN) there is no surface layer and no tail share (NaN)."""
    face = front_face(g)
    incl = inclination_deg(face[1], face[0]) if face is not None else float("nan")
    plunging = plunging_front(g)  # NaN selects no column in either measurement below
    length, thickness = surface_layer(g, plunging)
    return NearField(t=float(t), inclination_deg=incl, front_x=float(x_front), plunging_front_x=plunging,
                     tail_share_front=tail_share_front(g, plunging, h0, h1), layer_length=length,
                     layer_thickness=thickness)


# --- overturning (sections 3 and 4) -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Overhang:
    """Where the surface overhangs air (module docstring): the column and the depth of air under its water."""
    x: float
    air_depth: float


def overhang(g: ShareGrid, skip: tuple[float, float] | None = None) -> Overhang | None:
    """The deepest air under main-body water in one column of the field, leaving out the columns with x in `skip`
    (a gate's: its plate reads as air under the reservoir water beside it); None where no column has any."""
    wet = g.wet
    main = _largest_region(wet)
    if main is None:
        return None
    best = None
    for c in range(g.x.size):
        rows = np.nonzero(main[:, c])[0]
        if rows.size == 0 or (skip and skip[0] <= g.x[c] <= skip[1]):
            continue
        air = int((~wet[: rows[-1], c]).sum())  # dry points below the column's highest main-body water
        if air >= 2 and (best is None or air > best[1]):  # 2 grid points: the smoothing length
            best = (c, air)
    return None if best is None else Overhang(float(g.x[best[0]]), best[1] * g.spacing)


# --- the mushroom jet (sections 3 and 4) ------------------------------------------------------------------------
@dataclass(frozen=True)
class Mushroom:
    """A tail-water jet whose head overhangs its stem on both sides (module docstring)."""
    stem_x: float
    head_from_x: float
    head_to_x: float
    rise: float  # m above the tail depth


def mushroom(g: ShareGrid, h1: float) -> Mushroom | None:
    """The mushroom jet of the field (module docstring); None where the risen tail water has no stem with two
    undercut columns or more on each side in one stretch of risen columns."""
    tail = g.wet & (np.nan_to_num(g.psi, nan=1.0) < 0.5)
    body = _largest_region(tail)
    if body is None:
        return None
    has = body.any(axis=0)
    top = np.where(has, g.y.size - 1 - np.argmax(body[::-1], axis=0), -1)  # highest tail-water row per column
    risen = has & (g.y[np.maximum(top, 0)] > h1 + 2.0 * g.smoothing)
    gap = np.array([int((~tail[: top[c], c]).sum()) if risen[c] else 0 for c in range(g.x.size)])
    undercut = risen & (gap >= 2)
    stem = risen & ~undercut
    best = None
    for start, stop in _runs(risen):
        cols = np.arange(start, stop)
        for s_col in cols[stem[start:stop]]:
            if undercut[start:s_col].sum() >= 2 and undercut[s_col + 1: stop].sum() >= 2:
                rise = float(g.y[top[start:stop]].max() - h1)
                if best is None or rise > best.rise:
                    best = Mushroom(float(g.x[s_col]), float(g.x[start]), float(g.x[stop - 1]), rise)
                break
    return best


def _largest_region(mask: np.ndarray) -> np.ndarray | None:
    """The largest connected region of a 2-D mask (scipy.ndimage.label), as a mask; None where the mask is empty."""
    from scipy.ndimage import label
    labels, n = label(mask)
    return None if n == 0 else labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each stretch of True in a 1-D mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]))
