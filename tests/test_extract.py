"""Extraction and error metrics on synthetic inputs with known answers: a known surface, a known front, a
known particle set with a known free surface, known errors and a known order."""
import numpy as np
import pandas as pd
import pytest

from comparisons.adapters.sph_particles import depth_averaged_velocity, eta_from_fraction, fraction_grid
from comparisons.extract import front_from_profile, front_speed
from comparisons.metrics import front_position_error, front_speed_error, observed_order, pareto, profile_l1

RHO = 1000.0


def test_front_of_a_known_dry_surface():
    """eta = h0 (1 - x/4) on a dry bed crosses 0.02 h0 at x = 4 (1 - 0.02) = 3.92, linear so exactly."""
    x = np.linspace(0.0, 8.0, 81)
    eta = np.clip(2.0 * (1 - x / 4), 0.0, None)
    assert front_from_profile(x, eta, h0=2.0, h1=0.0) == pytest.approx(3.92, abs=1e-12)
    assert np.isnan(front_from_profile(x, np.zeros_like(x), h0=2.0, h1=0.0))


def test_front_of_a_known_bore():
    """A bore from h2 = 0.6 down to h1 = 0.3 over 5 < x < 5.5, h0 = 1: the level h1 + 0.1 h0 = 0.4 is crossed
    at x = 5 + 0.5 (0.6 - 0.4) / 0.3; the 0.02 h0 noise of the still tail water is not a front."""
    x = np.linspace(0.0, 10.0, 201)
    eta = 0.3 + 0.3 * np.clip((5.5 - x) / 0.5, 0.0, 1.0) + 0.02 * np.sin(7 * x) * (x > 6)
    assert front_from_profile(x, eta, h0=1.0, h1=0.3) == pytest.approx(5 + 0.5 * 0.2 / 0.3, abs=1e-9)


def test_front_speed_over_the_window_only():
    """x_front = 3 t until t = 1, then 3 + 5 (t - 1): 5 m/s over [1, 2], between 3 and 5 over the whole run."""
    t = np.linspace(0.0, 2.0, 41)
    x = np.where(t < 1, 3 * t, 3 + 5 * (t - 1))
    assert front_speed(t, x, (1.0, 2.0)) == pytest.approx(5.0, rel=1e-12)
    assert 3.0 < front_speed(t, x) < 5.0
    u, u_ref, rel = front_speed_error(t, 1.1 * x, t, x, (1.0, 2.0))
    assert (u, u_ref, rel) == pytest.approx((5.5, 5.0, 0.1), rel=1e-12)


def lattice(dr, length, top_of):
    """Particles at cell centres (i + 1/2) dr of [0, length] below the surface top_of(x)."""
    xs = (np.arange(round(length / dr)) + 0.5) * dr
    X, Y = np.meshgrid(xs, (np.arange(round(1.0 / dr)) + 0.5) * dr)
    keep = Y < top_of(X)
    return X[keep], Y[keep]


def grid_of(x, y, body, dr, length=1.0):
    return fraction_grid(x, y, np.full(x.size, RHO), body, RHO * dr * dr, 1.3 * dr, length, 0.8, 0.5 * dr)


def test_free_surface_of_a_known_particle_set():
    """A lattice 0.5 m deep for x < 0.5 and 0.2 m deep beyond: the fluid fraction's 0.5 level is the top of
    the lattice (last centre + dr/2) in every column, walls included (the particles are mirrored there)."""
    dr = 0.02
    x, y = lattice(dr, 1.0, lambda X: np.where(X < 0.5, 0.5, 0.2))
    g = grid_of(x, y, np.zeros(x.size, int), dr)
    eta = eta_from_fraction(g)
    left, right = g.x < 0.5 - 2 * dr, g.x > 0.5 + 2 * dr
    np.testing.assert_allclose(eta[left], 0.5, atol=0.05 * dr)
    np.testing.assert_allclose(eta[right], 0.2, atol=0.05 * dr)
    assert eta_from_fraction(grid_of(x[:0], y[:0], np.zeros(0, int), dr)).max() == 0.0  # no water, no surface


def test_depth_averaged_velocity_of_known_columns():
    x = np.array([0.05, 0.05, 0.15, 0.15, 0.15, 0.35])
    u = np.array([1.0, 3.0, 2.0, 2.0, 5.0, -1.0])
    np.testing.assert_allclose(depth_averaged_velocity(x, u, np.array([0.05, 0.15, 0.25, 0.35])),
                               [2.0, 3.0, np.nan, -1.0])


def test_profile_l1_and_front_position_error_of_known_offsets():
    x = np.linspace(0.0, 10.0, 101)
    ref = pd.DataFrame({"t": np.repeat([1.0, 2.0], x.size), "x": np.tile(x, 2),
                        "eta": np.tile(1.0 + np.exp(-x), 2)})
    mine = ref.assign(eta=lambda d: d.eta * np.where(d.t == 1.0, 1.1, 0.95))
    assert profile_l1(mine, ref) == pytest.approx({1.0: 0.1, 2.0: 0.05}, rel=1e-9)
    # a front 0.5 m ahead of a reference that travels 2 m/s from x0 = 1 over the window [1, 3]
    t = np.linspace(0.0, 4.0, 81)
    assert front_position_error(t, 1 + 2 * t + 0.5, t, 1 + 2 * t, (1.0, 3.0), 1.0) == pytest.approx(0.5 / 6)


def test_observed_order_recovers_a_known_order_and_limit():
    """f(h) = 2 + 0.3 h^1.5 at a non-constant refinement ratio: p = 1.5 and the extrapolate f(0) = 2."""
    h = [0.1, 0.15, 0.3]
    p, f0 = observed_order(h, [2 + 0.3 * v ** 1.5 for v in h])
    assert p == pytest.approx(1.5, rel=1e-6) and f0 == pytest.approx(2.0, rel=1e-6)
    assert np.isnan(observed_order(h, [1.0, 1.0, 2.0])[0])
    assert np.isnan(observed_order([0.2, 0.25, 0.5], [5.3, 5.55, 5.3])[0])  # equal steps, opposite signs: p = 0


def test_pareto_front_of_known_points():
    cost = [1, 2, 3, 4, 2, np.nan]
    err = [0.5, 0.3, 0.35, 0.1, 0.3, 0.01]
    assert pareto(cost, err).tolist() == [True, True, False, True, True, False]
