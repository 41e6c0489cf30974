"""SPH particles -> fields on a grid: the kernel interpolation of the fluid fraction, the reservoir share and
the velocity, with the free surface and the depth-averaged velocity taken from them. It uses the
solver's own kernel (sph.kernel), so it sits with the adapters, the only path from the harness to a solver."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from comparisons.extract import field_table, front_from_profile
from comparisons.share import share_field, share_table, smoothing_used
from sph.kernel import w

if TYPE_CHECKING:
    from comparisons.scene import Scene


@dataclass(frozen=True)
class ParticleFields:
    """Kernel-interpolated fields on a regular grid (rows = y): fluid fraction phi, reservoir share psi and
    velocity (u, v); psi, u and v are NaN where phi < 0.5 (outside the water)."""
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray  # sum_j (m_j/rho_j) W(r - r_j), about 1 inside the water and 0 outside
    psi: np.ndarray  # share of phi carried by reservoir particles
    u: np.ndarray    # sum_j (m_j/rho_j) u_j W(r - r_j) / phi (Shepard-normalised)
    v: np.ndarray


@njit(cache=True)
def _scatter_fractions(px, py, pu, pv, vol, reservoir, h, x0, y0, dx, nx, ny, phi, res, mu, mv):
    reach = 2.0 * h
    for k in range(px.shape[0]):
        i_lo = max(int(np.ceil((px[k] - reach - x0) / dx)), 0)
        i_hi = min(int(np.floor((px[k] + reach - x0) / dx)), nx - 1)
        j_lo = max(int(np.ceil((py[k] - reach - y0) / dx)), 0)
        j_hi = min(int(np.floor((py[k] + reach - y0) / dx)), ny - 1)
        for j in range(j_lo, j_hi + 1):
            gy = y0 + j * dx - py[k]
            for i in range(i_lo, i_hi + 1):
                gx = x0 + i * dx - px[k]
                wk = vol[k] * w(np.sqrt(gx * gx + gy * gy), h)
                phi[j, i] += wk
                mu[j, i] += wk * pu[k]
                mv[j, i] += wk * pv[k]
                if reservoir[k]:
                    res[j, i] += wk


@njit(cache=True)
def probe_pressure(x, y, p, rho, vol, px, py, h, g):
    """Pressure at each probe (px, py): the Shepard-normalised kernel sum over the fluid particles within 2h, the
    usual SPH probe (DualSPHysics' MeasureTool, SPHinXsys' probes), with each particle's pressure carried to the
    probe's height along the hydrostatic gradient, as a wall particle takes its pressure (Adami et al. 2012, eq. 27):
        p(r) = sum_j (p_j + rho_j g (y_j - y)) V_j W(r - r_j) / sum_j V_j W(r - r_j),   V_j = m / rho_j.
    A probe on a wall has half its support outside the water: without the carried gradient it would read the
    pressure of the particles' mean height, about h above the wall (measured 7 % of rho g H low on the bed of a
    16-layer tank). NaN where no particle is within 2h (the probe is dry)."""
    out = np.full(px.shape[0], np.nan)
    reach2 = 4.0 * h * h
    for k in range(px.shape[0]):
        num = 0.0
        den = 0.0
        for j in range(x.shape[0]):
            dx = x[j] - px[k]
            dy = y[j] - py[k]
            r2 = dx * dx + dy * dy
            if r2 < reach2:
                wj = vol[j] * w(np.sqrt(r2), h)
                num += wj * (p[j] + rho[j] * g * dy)
                den += wj
        if den > 0.0:
            out[k] = num / den
    return out


def fraction_grid(x, y, rho, body, mass: float, h: float, length: float, top: float, spacing: float,
                  u=None, v=None) -> ParticleFields:
    """phi, psi, u and v on a grid of the given spacing over [0, length] x [0, top]. Particles are mirrored
    in the bed and both end walls (within 2h; the normal velocity flips), so that phi is about 1 at a wall
    instead of 1/2; an isolated droplet has phi < 0.5 and is not part of the surface. Without u, v the
    velocity is zero."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    u = np.zeros_like(x) if u is None else np.asarray(u, float)
    v = np.zeros_like(x) if v is None else np.asarray(v, float)
    vol = mass / np.asarray(rho, float)
    res = np.asarray(body) == 0
    reach = 2.0 * h
    mx, my, mu, mv, mvol, mr = [x], [y], [u], [v], [vol], [res]
    for sel, fx, fy, fu, fv in ((y < reach, x, -y, u, -v), (x < reach, -x, y, -u, v),
                                (x > length - reach, 2 * length - x, y, -u, v)):
        for lst, a in ((mx, fx), (my, fy), (mu, fu), (mv, fv), (mvol, vol), (mr, res)):
            lst.append(a[sel])
    px, py, pu, pv, pvol, pr = (np.concatenate(a) for a in (mx, my, mu, mv, mvol, mr))
    nx, ny = int(round(length / spacing)) + 1, int(np.ceil(top / spacing)) + 1
    phi, resf, mom_u, mom_v = (np.zeros((ny, nx)) for _ in range(4))
    _scatter_fractions(px, py, pu, pv, pvol, pr, h, 0.0, 0.0, spacing, nx, ny, phi, resf, mom_u, mom_v)
    wet = phi >= 0.5
    with np.errstate(invalid="ignore", divide="ignore"):
        psi, gu, gv = (np.where(wet, a / phi, np.nan) for a in (resf, mom_u, mom_v))
    return ParticleFields(np.arange(nx) * spacing, np.arange(ny) * spacing, phi, psi, gu, gv)


def eta_from_fraction(grid: ParticleFields) -> np.ndarray:
    """Free surface per column: the highest y where phi crosses 0.5 (linear between grid points); 0 if dry."""
    phi, y = grid.phi, grid.y
    wet = phi >= 0.5
    eta = np.zeros(phi.shape[1])
    has = wet.any(axis=0)
    top = phi.shape[0] - 1 - np.argmax(wet[::-1], axis=0)  # highest wet row of each column
    cols = np.nonzero(has)[0]
    for c in cols:
        j = top[c]
        if j + 1 < phi.shape[0]:
            a, b = phi[j, c], phi[j + 1, c]
            eta[c] = y[j] + (a - 0.5) / (a - b) * (y[j + 1] - y[j])
        else:
            eta[c] = y[j]
    return eta


def depth_averaged_velocity(x, u, columns: np.ndarray) -> np.ndarray:
    """Mean horizontal velocity of the (equal-mass) particles in each column bin centred on `columns`; with a
    uniform particle density this is the depth average. NaN for an empty column."""
    dx = columns[1] - columns[0]
    idx = np.floor((np.asarray(x) - columns[0]) / dx + 0.5).astype(int)
    ok = (idx >= 0) & (idx < columns.size)
    s = np.bincount(idx[ok], weights=np.asarray(u)[ok], minlength=columns.size)
    n = np.bincount(idx[ok], minlength=columns.size)
    with np.errstate(invalid="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


class Reducer:
    """Particles -> free surface, front and depth-averaged velocity on a grid of spacing dr/2, and the reservoir
    share at the scene's smoothing length (comparisons.share)."""

    def __init__(self, scene: Scene, dr: float, h: float, mass: float):
        self.scene, self.dr, self.h, self.mass = scene, dr, h, mass

    def grid(self, state):
        top = min(float(np.max(state["y"])) + 2 * self.h + self.dr, 2 * self.scene.height)
        return fraction_grid(state["x"], state["y"], state["rho"], state["body"], self.mass, self.h,
                             self.scene.length, top, 0.5 * self.dr, state.get("u"), state.get("v"))

    def front(self, t, state) -> dict:
        """The sampler of the run (every front sample): the front, and the pressure at each probe."""
        g = self.grid(state)
        out = {"x_front": np.array(front_from_profile(g.x, eta_from_fraction(g), self.scene.h0, self.scene.h1))}
        if self.scene.probes:
            px, py = np.array(self.scene.probes).T
            out["p"] = probe_pressure(state["x"], state["y"], state["p"], state["rho"], self.mass / state["rho"], px,
                                      py, self.h, self.scene.g)
        return out

    def frame_row(self, path: str) -> dict:
        """The contract rows of one particle frame: its time t, and profiles, share (as the scene asks), velocity
        (as it asks) and, at a field time, field (on a grid of spacing dr)."""
        scene, dr = self.scene, self.dr
        with np.load(path) as f:
            state = {k: f[k] for k in ("x", "y", "u", "v", "rho", "body")}
            t = float(f["t"])
        g = self.grid(state)
        row = {"t": t, "profiles": {"t": np.full(g.x.size, t), "x": g.x, "eta": eta_from_fraction(g)}}
        if scene.wants("velocity"):
            cols = np.arange(0.5 * dr, scene.length, dr)
            row["velocity"] = {"t": np.full(cols.size, t), "x": cols,
                               "u": depth_averaged_velocity(state["x"], state["u"], cols)}
        if scene.wants("interface"):  # the reservoir share at the scene's smoothing length (comparisons.share)
            share = share_field(state["x"], state["y"], self.mass / state["rho"], (state["body"] == 0) * 1.0,
                                smoothing_used(scene.interface_smoothing, dr), scene.length)
            row["share"] = share_table(t, share)
        if scene.is_field_time(t):
            psi = g.psi if scene.wants("interface") else np.full_like(g.psi, np.nan)
            row["field"] = field_table(t, g.x[::2], g.y[::2], *(a[::2, ::2] for a in (g.phi, psi, g.u, g.v)))
        return row

    def frame_tables(self, rows: list[dict]) -> dict[str, dict[str, np.ndarray]]:
        """profiles (as the scene asks), velocity, share and field tables from the frames' rows (`frame_row`),
        in output-time order."""
        tables = {}
        for name in ("profiles", "velocity", "share", "field"):
            parts = [r[name] for r in rows if name in r]
            if parts and (name != "profiles" or self.scene.wants("profile")):
                tables[name] = {c: np.concatenate([r[c] for r in parts]) for c in parts[0]}
        return tables


FIGURE_PARTICLES = "particles.npz"
QUANTUM = 65535  # positions are stored as uint16 steps of the tank length and of twice its height


def figure_particles(path: str, times: tuple[float, ...], length: float, height: float) -> dict | None:
    """The particles the report draws of one frame when its time is one of `times` (else None): its time t, and x,
    y quantised to uint16 over [0, length] x [0, 2 height] (finer than 1e-4 of the tank) with body, as one table."""
    with np.load(path) as f:
        t = float(f["t"])
        if not any(abs(t - s) <= 1e-9 for s in times):
            return None
        return {"t": t, "particles": {
            "x": np.round(np.clip(f["x"] / length, 0.0, 1.0) * QUANTUM).astype(np.uint16),
            "y": np.round(np.clip(f["y"] / (2.0 * height), 0.0, 1.0) * QUANTUM).astype(np.uint16),
            "body": f["body"].astype(np.uint8)}}


def write_figure_particles(path: Path, figures: list[dict], length: float, height: float) -> Path:
    """The figure data of a stored run, without its frames: the frames' `figure_particles`, compressed."""
    arrays: dict[str, np.ndarray] = {"extent": np.array([length, 2.0 * height])}
    for i, fig in enumerate(figures):
        arrays.update({f"{k}_{i}": v for k, v in fig["particles"].items()})
    arrays["t"] = np.array([fig["t"] for fig in figures])
    np.savez_compressed(path, **arrays)
    return path


def read_figure_particles(path: Path) -> dict[float, dict[str, np.ndarray]]:
    """`write_figure_particles`'s file back: output time -> x, y (m) and body."""
    with np.load(path) as f:
        length, top = f["extent"]
        return {round(float(t), 9): {"x": f[f"x_{i}"] * (length / QUANTUM), "y": f[f"y_{i}"] * (top / QUANTUM),
                                     "body": f[f"body_{i}"]} for i, t in enumerate(f["t"])}
