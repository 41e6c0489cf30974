"""Interface measurements on synthetic inputs with known answers: known interface lines (slope, span,
curvature) from particles through the real extraction, the normalisation of a known curve, a known settling
history, a known surface layer and plunging-front share, and SWE's own velocity field."""
import math

import numpy as np
import pandas as pd
import pytest

from comparisons.adapters.sph_particles import fraction_grid, interface_from_fraction
from comparisons.extract import field_table
from comparisons.interfaces import (behind_bore_velocity, equilibrium_time, grid_at, inclination_deg,
                                    interface_speed, near_field, normalised_slopes, shape, shapes, surface_layer,
                                    uniform_state_window)
from swe.dambreak import DamBreak

RHO = 1000.0


def particles(dr, length, depth, reservoir):
    """A lattice of spacing dr, `depth` deep over [0, length]; body 0 where reservoir(x, y)."""
    X, Y = np.meshgrid((np.arange(round(length / dr)) + 0.5) * dr, (np.arange(round(depth / dr)) + 0.5) * dr)
    x, y = X.ravel(), Y.ravel()
    return x, y, np.where(reservoir(x, y), 0, 1)


def extracted(dr, length, depth, reservoir):
    x, y, body = particles(dr, length, depth, reservoir)
    g = fraction_grid(x, y, np.full(x.size, RHO), body, RHO * dr * dr, 1.3 * dr, length, depth + 3 * dr, 0.5 * dr)
    heights = np.arange(dr, depth - dr + 1e-9, dr)
    return heights, interface_from_fraction(g, heights)


def test_straight_interface_slope_and_span():
    """Reservoir water behind x = 1 + y / tan 30 deg, 0.5 m deep: both halves incline at 30 deg and the span
    from the bed point to the surface point is their height difference / tan 30 deg, through the particle
    extraction, to a few tenths of a degree and a fraction of dr."""
    dr, theta = 0.01, math.radians(30.0)
    y, x = extracted(dr, 3.0, 0.5, lambda x, y: x < 1.0 + y / math.tan(theta))
    s = shape(0.0, y, x)
    assert s.slope_below_deg == pytest.approx(30.0, abs=0.3)
    assert s.slope_above_deg == pytest.approx(30.0, abs=0.3)
    assert s.span == pytest.approx((s.y_surface - s.y_bed) / math.tan(theta), abs=0.5 * dr)
    assert s.x_bed == pytest.approx(1.0 + s.y_bed / math.tan(theta), abs=0.3 * dr)


def test_kinked_interface_slopes_above_and_below_mid_depth():
    """An interface that inclines at 20 deg below y = 0.25 and 32 deg above (the study's h1 = 3 m values):
    the two least-squares slopes split at mid-depth recover each."""
    dr = 0.01
    a_lo, a_hi = 1 / math.tan(math.radians(20)), 1 / math.tan(math.radians(32))
    line = lambda y: 1.0 + np.where(y < 0.25, a_lo * y, a_lo * 0.25 + a_hi * (y - 0.25))  # noqa: E731
    y, x = extracted(dr, 3.0, 0.5, lambda x, y: x < line(y))
    np.testing.assert_allclose(x, line(y), atol=0.75 * dr)  # the lattice steps, worst at the kink
    s = shape(0.0, y, x)
    assert s.slope_below_deg == pytest.approx(20.0, abs=0.5)
    assert s.slope_above_deg == pytest.approx(32.0, abs=0.5)


def test_curved_interface_normalised():
    """A curved interface x = x_b + k y^2: the normalised curve runs from (0, 0) to (1, 1) (chord 45 deg), and
    below/above 0.8 of the depth its slopes are those of the chords of xi = zeta^2 there: atan(0.8 / 0.64)
    and atan(0.2 / 0.36) for zeta measured from the bed point."""
    y = np.linspace(0.0, 1.0, 201)
    x = 2.0 + 3.0 * y**2
    s = shape(0.0, y, x)
    xi, zeta = s.normalised(y, x)
    assert (xi[0], zeta[0], xi[-1], zeta[-1]) == pytest.approx((0.0, 0.0, 1.0, 1.0), abs=1e-12)
    assert inclination_deg(np.array([0.0, 1.0]), np.array([0.0, 1.0])) == pytest.approx(45.0, abs=1e-12)
    lower, upper = normalised_slopes(s, y, x)
    # least-squares lines of a parabola: compare with the same fit done directly
    lo, hi = zeta <= 0.8, zeta >= 0.8
    assert lower == pytest.approx(math.degrees(math.atan2(1, np.polyfit(zeta[lo], xi[lo], 1)[0])), abs=1e-9)
    assert upper < lower  # the parabola is flatter (milder) near the top
    assert upper == pytest.approx(math.degrees(math.atan2(0.2, 0.36)), abs=1.0)


def test_equilibrium_time_of_a_known_settling():
    """span(t) = 40 (1 - exp(-t / 5)) sampled every 2.5 s to 50 s: within 10 % of its last value from the
    first t with exp(-t/5) <= 0.1 (1 - exp(-10)) + exp(-10), i.e. t >= 11.5 s, so the first sample is 12.5 s;
    a span still growing at the end is not settled (NaN); the interface speed is the translation speed."""
    t = np.arange(2.5, 50.01, 2.5)
    spans = 40 * (1 - np.exp(-t / 5))
    assert equilibrium_time(t, spans) == pytest.approx(12.5)
    assert math.isnan(equilibrium_time(t, t))
    rows = [(tk, hk, 100 + 4.4 * tk + 0.1 * hk) for tk in t for hk in np.linspace(0.2, 5.0, 25)]
    found = shapes(pd.DataFrame(rows, columns=["t", "y", "x_interface"]))
    assert interface_speed(found, 12.5) == pytest.approx(4.4, rel=1e-9)


def test_behind_bore_velocity_of_the_exact_solution_is_u2():
    """On SWE's own velocity the mean over the middle half of the uniform state is u2 exactly (no deficit);
    the window lies strictly between the fan and the bore."""
    swe = DamBreak(10.0, 3.0, x0=1000.0)
    x = np.arange(0.5, 2000.0, 1.0)
    vel = pd.DataFrame({"t": 50.0, "x": x, "u": swe.velocity(x, 50.0)})
    lo, hi = uniform_state_window(swe, 50.0)
    assert swe.rarefaction_tail(50.0) < lo < hi < swe.front(50.0)
    assert behind_bore_velocity(vel, swe, 50.0) == pytest.approx(swe.u2, rel=1e-12)
    assert behind_bore_velocity(vel.assign(u=0.9 * vel.u), swe, 50.0) == pytest.approx(0.9 * swe.u2, rel=1e-12)


def synthetic_field(dx=0.01):
    """Water 0.1 m deep on [0, 2]; reservoir water except (a) a tail layer 3 cells thick on the surface over
    0.5 <= x < 0.8, (b) the tail water x >= 1.2 below y = 0.03 (h1) and above it up to the front at 1.5.
    Returns the field.csv table at t = 0.3 and the grid's layer and share by construction."""
    xs = np.arange(0, 2.0 + 1e-9, dx)
    ys = np.arange(0, 0.1 - 1e-9, dx)
    Y, X = np.meshgrid(ys, xs, indexing="ij")
    phi = np.where((X <= 1.5) | (Y < 0.03), 1.0, 0.0)
    psi = np.ones_like(X)
    psi[(X >= 0.5) & (X < 0.8 - 1e-9) & (Y >= ys[-3] - 1e-9)] = 0.0
    psi[X >= 1.2] = 0.0
    psi[(X >= 1.2) & (X <= 1.5) & (Y > 0.03) & (Y < 0.06)] = 0.5  # half mixed
    psi = np.where(phi >= 0.5, psi, np.nan)
    return pd.DataFrame(field_table(0.3, xs, ys, phi, psi, np.zeros_like(X), np.zeros_like(X)))


def test_surface_layer_and_front_share_of_a_known_field():
    """The tail layer is 0.3 m long (30 columns) and 3 cells = 0.03 m thick; the tail share of the water
    above h1 within h0 = 0.15 behind the front: the columns 1.35-1.5 hold only x >= 1.2 water, whose cells
    at 0.04-0.05 are half tail and 0.06-0.09 fully tail: (2 * 0.5 + 4) / 6 rows."""
    field = synthetic_field()
    g = grid_at(field, 0.3)
    length, thickness = surface_layer(g, x_max=1.2)
    assert length == pytest.approx(0.3, abs=1e-9)
    assert thickness == pytest.approx(0.03, abs=1e-9)
    interface = pd.DataFrame({"t": 0.3, "y": [0.01, 0.02, 0.03], "x_interface": [1.195, 1.195, 1.195]})
    nf = near_field(0.3, interface, field, x_front=1.5, h0=0.15, h1=0.03)
    assert nf.tail_share_front == pytest.approx((2 * 0.5 + 4) / 6, abs=1e-9)
    assert nf.inclination_deg == pytest.approx(90.0, abs=1e-9)  # a vertical interface line
    assert (nf.layer_length, nf.layer_thickness) == pytest.approx((length, thickness))
