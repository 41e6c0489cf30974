"""Errors of a run against its reference, observed orders of convergence, and the Pareto front of error and cost.

References: the front of a scene is compared with `scene.front_reference` ("swe": the SWE run's fronts.csv,
which uses the same front definition as every solver; "experiment": `experiments.front_data`), the free
surface with the SWE run's profiles (the only profiles a reference gives; they are the shallow-water answer,
so right after the release, where vertical accelerations matter, the profile error is a model difference
rather than a numerical one).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from comparisons.experiments import WATER_DENSITY, front_data, pressure_data
from comparisons.extract import front_speed
from comparisons.scene import Scene


def reference_front(scene: Scene, swe_tables: dict | None) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, x_front) of the scene's front reference, or None when the SWE run it names is missing."""
    if scene.front_reference == "experiment":
        return front_data(scene.experiment, scene.gate_x, scene.g)
    if not swe_tables or "fronts" not in swe_tables:
        return None
    f = swe_tables["fronts"]
    return f.t.to_numpy(), f.x_front.to_numpy()


def front_speed_error(t, x, t_ref, x_ref, window=()) -> tuple[float, float, float]:
    """(U, U_ref, |U - U_ref| / |U_ref|), U the least-squares front speed over the window (extract.front_speed)."""
    u, u_ref = front_speed(t, x, window), front_speed(t_ref, x_ref, window)
    return u, u_ref, abs(u - u_ref) / abs(u_ref)


def front_position_error(t, x, t_ref, x_ref, window, x0: float) -> float:
    """RMS of x_front(t) - x_ref(t) over the run's samples inside the window and the reference's time range
    (x_ref interpolated linearly), divided by the reference front's travel x_ref(t_last) - x0."""
    t, x, t_ref, x_ref = (np.asarray(a, float) for a in (t, x, t_ref, x_ref))
    ok = np.isfinite(x_ref)
    t_ref, x_ref = t_ref[ok], x_ref[ok]
    lo, hi = (window if window else (t_ref[0], t_ref[-1]))
    keep = np.isfinite(x) & (t >= max(lo, t_ref[0])) & (t <= min(hi, t_ref[-1]))
    if keep.sum() < 1:
        return float("nan")
    ref = np.interp(t[keep], t_ref, x_ref)
    travel = float(np.interp(t[keep][-1], t_ref, x_ref)) - x0
    return float(np.sqrt(np.mean((x[keep] - ref) ** 2)) / abs(travel))


def profile_l1(profiles: pd.DataFrame, reference: pd.DataFrame) -> dict[float, float]:
    """At each output time in both tables: integral |eta - eta_ref| dx / integral eta_ref dx, on the
    reference's x (eta interpolated linearly)."""
    out = {}
    for t, ref in reference.groupby("t"):
        mine = profiles[np.isclose(profiles.t, t, rtol=0, atol=1e-9)]
        if mine.empty:
            continue
        mine = mine.sort_values("x")
        xr, er = ref.x.to_numpy(), ref.eta.to_numpy()
        eta = np.interp(xr, mine.x.to_numpy(), mine.eta.to_numpy())
        out[float(t)] = float(np.trapezoid(np.abs(eta - er), xr) / np.trapezoid(er, xr))
    return out


def observed_order(h: list[float], f: list[float]) -> tuple[float, float]:
    """Observed order p and Richardson extrapolate f_ext of a quantity f at three grid sizes h (any order),
    by the iteration of Celik et al. (2008, J. Fluids Eng. 130, 078001) for a non-constant refinement ratio:
    p = |ln|e32/e21| + q(p)| / ln r21, q(p) = ln((r21^p - s)/(r32^p - s)), s = sign(e32/e21), with
    h1 < h2 < h3, e21 = f2 - f1, e32 = f3 - f2, r21 = h2/h1, r32 = h3/h2; f_ext = (r21^p f1 - f2)/(r21^p - 1).
    NaN when two of the values are equal, the ratio does not converge or p = 0 (equal steps of opposite sign)."""
    (h1, f1), (h2, f2), (h3, f3) = sorted(zip(h, f))
    e21, e32 = f2 - f1, f3 - f2
    if e21 == 0 or e32 == 0 or h1 == h2 or h2 == h3:
        return float("nan"), float("nan")
    r21, r32 = h2 / h1, h3 / h2
    s = math.copysign(1.0, e32 / e21)
    p = abs(math.log(abs(e32 / e21))) / math.log(r21)
    for _ in range(100):
        try:
            q = math.log((r21 ** p - s) / (r32 ** p - s))
        except (ValueError, ZeroDivisionError, OverflowError):
            return float("nan"), float("nan")
        new = abs(math.log(abs(e32 / e21)) + q) / math.log(r21)
        if abs(new - p) < 1e-10:
            break
        p = new
    else:
        return float("nan"), float("nan")
    if r21 ** p == 1.0:  # p = 0: an oscillation of equal steps (grid-quantised values) has no order
        return float("nan"), float("nan")
    return p, (r21 ** p * f1 - f2) / (r21 ** p - 1)


def pareto(cost, error) -> np.ndarray:
    """True for each point that no other point beats: none has cost <= and error <= with one of them <."""
    c, e = np.asarray(cost, float), np.asarray(error, float)
    ok = np.isfinite(c) & np.isfinite(e)
    out = np.zeros(c.size, bool)
    for i in np.nonzero(ok)[0]:
        better = ok & (c <= c[i]) & (e <= e[i]) & ((c < c[i]) | (e < e[i]))
        out[i] = not better.any()
    return out


PRESSURE_FILTER = 0.1  # sqrt(H/g): the running mean of a simulated pressure history (`filtered_pressure`)
IMPACT_LEVEL = 0.25  # rho g H: the level whose first crossing is the impact (above the experiment's +-0.16 noise)


def filtered_pressure(t, p, height: float, g: float) -> np.ndarray:
    """Centred running mean of p over PRESSURE_FILTER sqrt(H/g). A weakly compressible solver's pressure carries
    acoustic waves of period about 2 H / c0 = 0.1 sqrt(H/g) at c0 = 20 sqrt(g H), which an incompressible
    experiment has not, and an SPH probe the sampling noise of its particles; the mean over one such period keeps
    the impact's rise (it moves a crossing by at most half the window) and drops them. Uniform samples assumed."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    if t.size < 3:
        return p
    n = max(1, int(round(PRESSURE_FILTER * math.sqrt(height / g) / (t[1] - t[0]))))
    if n <= 1:
        return p
    valid = np.isfinite(p)
    kernel = np.ones(n)
    num = np.convolve(np.where(valid, p, 0.0), kernel, mode="same")
    den = np.convolve(valid.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def impact_time(t, p, level: float) -> float:
    """First time p reaches `level` (linear between samples); NaN when it never does."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    above = np.nonzero(p >= level)[0]
    if above.size == 0:
        return float("nan")
    i = above[0]
    if i == 0 or not np.isfinite(p[i - 1]):  # from the first sample, or the first one the probe is wet
        return float(t[i])
    return float(t[i - 1] + (level - p[i - 1]) * (t[i] - t[i - 1]) / (p[i] - p[i - 1]))


def window_mean(t, p, window) -> float:
    """Time-weighted mean of p over the window [t0, t1] (trapezoids on the samples inside it)."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    sel = (t >= window[0]) & (t <= window[1]) & np.isfinite(p)
    if sel.sum() < 2:
        return float("nan")
    ts, ps = t[sel], p[sel]
    return float(np.sum(0.5 * (ps[1:] + ps[:-1]) * np.diff(ts)) / (ts[-1] - ts[0]))


def pressure_errors(scene: Scene, pressure: pd.DataFrame) -> tuple[float, float]:
    """(impact-time relative error, post-impact mean relative error) of the first probe's filtered pressure
    against the scene's pressure experiment; NaN where the scene has none or the run never reaches the level."""
    if not scene.pressure_window:
        return float("nan"), float("nan")
    t_exp, p_exp = pressure_data(scene.experiment, scene.h0, scene.g)
    level = IMPACT_LEVEL * WATER_DENSITY * scene.g * scene.h0
    first = pressure[pressure.probe == 0].sort_values("t")
    p = filtered_pressure(first.t, first.p, scene.h0, scene.g)
    t_ref, t_run = impact_time(t_exp, p_exp, level), impact_time(first.t, p, level)
    m_ref, m_run = window_mean(t_exp, p_exp, scene.pressure_window), window_mean(first.t, p, scene.pressure_window)
    return abs(t_run - t_ref) / t_ref, abs(m_run - m_ref) / abs(m_ref)
