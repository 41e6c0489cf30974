"""Interface measurements on inputs with known answers, through the real field (comparisons.share) and the real
line tracing: straight, kinked and curved interfaces from particle lattices at three spacings (the sampling
noise of particles) and from VOF-like cells, their slopes, spans, contact and normalised slopes; a known
settling history; a known surface layer and plunging-front share; and SWE's own velocity field."""
import itertools
import math

import numpy as np
import pandas as pd
import pytest

from comparisons.interfaces import (behind_bore_velocity, contact_speed, equilibrium_time, equivalent_line,
                                    equivalent_shape, field_offset, interface_line, mean_equivalent_shape, mushroom, near_field,
                                    overhang, plunging_front, resample, shape, shape_of_line, share_at, shapes,
                                    shear_layer, surface_layer, tail_share_front, uniform_state_window)
from comparisons.share import cell_samples, share_field, share_table
from swe.dambreak import DamBreak

LENGTH, DEPTH, L = 60.0, 10.0, 0.5  # a channel 10 m deep, smoothed at 0.5 m (the section-5 scenes' L)
BED = 0.2


def lattice(dr, reservoir, length=LENGTH, depth=DEPTH, jitter=0.0, seed=0):
    """Particles of spacing dr filling [0, length] x [0, depth] (volume dr^2 each), optionally displaced by a
    uniform random `jitter` (in dr), as SPH leaves them; share 1 where reservoir(x, y)."""
    X, Y = np.meshgrid((np.arange(round(length / dr)) + 0.5) * dr, (np.arange(round(depth / dr)) + 0.5) * dr)
    x, y = X.ravel(), Y.ravel()
    if jitter:
        rng = np.random.default_rng(seed)
        x = x + rng.uniform(-jitter, jitter, x.size) * dr
        y = np.clip(y + rng.uniform(-jitter, jitter, y.size) * dr, 0.01 * dr, None)
    return x, y, np.full(x.size, dr * dr), reservoir(x, y).astype(float)


def measured(x, y, vol, share, t=0.0, length=LENGTH):
    f = share_field(x, y, vol, share, L, length)
    return share_at(pd.DataFrame(share_table(t, f)), t)


def straight(theta_deg, x0=30.0):
    """Reservoir behind x = x0 + (y - 5) / tan(theta): leaning downstream with height for theta < 90."""
    cot = 1.0 / math.tan(math.radians(theta_deg))
    return lambda x, y: x < x0 + (y - 0.5 * DEPTH) * cot


@pytest.mark.parametrize("dr, tol", [(0.5, 2.0), (0.25, 1.0), (0.125, 1.0)])
def test_straight_interface_at_three_spacings(dr, tol):
    """A 40 deg interface, particles jittered by 0.2 dr: the band slopes within 2 deg where dr = L (the particle
    noise a kernel of a few neighbours leaves) and 1 deg at dr <= L/2, the
    span (from the bed point to where the line meets the surface) within L of (depth - bed) / tan 40, and the
    volume-equivalent contact within dr/2 of the mid-depth position x0."""
    s = shape(0.0, measured(*lattice(dr, straight(40.0), jitter=0.2, seed=int(1 / dr))), BED)
    assert s is not None
    for slope in (s.slope_below_deg, s.slope_above_deg, s.slope_whole_deg):
        assert abs(slope - 40.0) < tol
    expected_span = (s.y_surface - s.y_bed) / math.tan(math.radians(40.0))
    assert abs(s.span - expected_span) < L
    assert abs(s.x_mid - (30.0 + (0.5 * (s.y_bed + s.y_surface) - 5.0) / math.tan(math.radians(40.0)))) < 0.25
    assert abs(s.contact_x - 30.0) < 0.5 * dr + 0.05
    assert abs(s.normalised_slope_deg - 45.0) < tol  # a straight line is 45 deg in its own normalisation


def test_spacing_changes_the_measurement_less_than_a_degree():
    """The field's smoothing is L whatever the spacing, so the measured slopes of one interface at dr = 0.5,
    0.25 and 0.125 m spread by under a degree (the convergence the report's table asks of a run)."""
    found = [shape(0.0, measured(*lattice(dr, straight(25.0), jitter=0.2, seed=3)), BED) for dr in (0.5, 0.25, 0.125)]
    for name in ("slope_below_deg", "slope_above_deg"):
        values = [getattr(s, name) for s in found]
        assert np.ptp(values) < 1.0, (name, values)


def test_kinked_interface_slopes_below_and_above_mid_depth():
    """20 deg below mid-depth, 60 deg above (the study's kind of kink, exaggerated): each band recovers its own
    slope within 2 deg (the bands stop 10 % short of mid-depth's smoothed kink on one side only, so the
    tolerance covers the L-wide rounding)."""
    c20, c60 = 1 / math.tan(math.radians(20.0)), 1 / math.tan(math.radians(60.0))

    def reservoir(x, y):
        return x < 30.0 + np.where(y < 5.0, (y - 5.0) * c20, (y - 5.0) * c60)
    s = shape(0.0, measured(*lattice(0.25, reservoir)), BED)
    assert abs(s.slope_below_deg - 20.0) < 2.0 and abs(s.slope_above_deg - 60.0) < 3.0


def test_curved_interface_normalised_slope_is_a_fit_not_a_chord():
    """x = 10 + 0.04 y^3, an interface that flattens towards the surface: the definitions applied to the exact
    curve give a normalised overall slope of 40 deg (a chord would give 45) and a top that leans 7.3 m further
    than the whole line's fit across 80-95 % of the depth (milder above, as the study describes), and the field
    of particles 0.125 m apart, smoothed at L, gives the slope within 1 deg and the lean within L/2, so a
    normalised slope forced to 45 deg fails here."""
    def curve(y):
        return 10.0 + 0.04 * y ** 3
    y_exact = np.linspace(0.0, DEPTH, 4001)
    exact = shape_of_line(0.0, *resample(curve(y_exact), y_exact, 0.01), BED, L)
    assert abs(exact.normalised_slope_deg - 45.0) > 3.0 and exact.top_excess_m > 10 * L
    s = shape(0.0, measured(*lattice(0.125, lambda x, y: x < curve(y), length=80.0), length=80.0), BED)
    assert abs(s.normalised_slope_deg - exact.normalised_slope_deg) < 1.0
    assert abs(s.top_excess_m - exact.top_excess_m) < 0.5 * L
    assert abs(s.span - exact.span) < 0.5 * L


def test_top_lean_of_straight_and_kinked_interfaces():
    """A straight interface (25, 45, 70 deg) has no lean at its top: within L/4 at particle spacings of 0.25 and
    0.125 m and within L at 0.5 m = L (the sampling noise of three spacings; a run as coarse as L bends the top
    by its smoothing); an interface that stands upright (80 deg) above 70 % of the
    depth over a 30 deg one below reads steeper at its top, by more than L, on the sign the study's 'milder'
    would have the other way."""
    for theta, dr in itertools.product((25.0, 45.0, 70.0), (0.5, 0.25, 0.125)):
        s = shape(0.0, measured(*lattice(dr, straight(theta), jitter=0.2, seed=3)), BED)
        assert abs(s.top_excess_m) < (L if dr >= L else 0.25 * L), (theta, dr, s.top_excess_m)
    c30, c80, y_k = 1 / math.tan(math.radians(30.0)), 1 / math.tan(math.radians(80.0)), 7.0

    def reservoir(x, y):
        return x < 30.0 + np.where(y < y_k, (y - y_k) * c30, (y - y_k) * c80)
    s = shape(0.0, measured(*lattice(0.25, reservoir)), BED)
    assert s.top_excess_m < -L


def test_vof_cells_coarser_than_the_smoothing_measure_the_same_interface():
    """The same 40 deg interface as VOF cells of 2 m (wider than L/2, so split into sub-cells) and of 0.5 m:
    slopes within 4 and 1.5 deg of 40 and the contact within 0.3 m of x0 (cells are squares of the exact
    field's value at their centre, so the 2 m grid's staircase is what remains)."""
    for cell, tol in ((2.0, 4.0), (0.5, 1.5)):
        xc, yc = np.meshgrid((np.arange(round(LENGTH / cell)) + 0.5) * cell, (np.arange(round(DEPTH / cell)) + 0.5) * cell)
        share = straight(40.0)(xc, yc).astype(float)
        g = measured(*cell_samples(xc, yc, cell, cell, np.ones_like(xc), share, L))
        s = shape(0.0, g, BED)
        assert abs(s.slope_below_deg - 40.0) < tol and abs(s.slope_above_deg - 40.0) < tol, cell
        assert abs(s.contact_x - 30.0) < 0.3, cell


def test_field_conserves_the_water_and_the_reservoir():
    """phi integrates to the water's area and phi psi to the reservoir's, inside the mixing zone (within 1 %),
    with the bed mirrored: sums over the grid times its cell area."""
    dr = 0.25
    x, y, vol, share = lattice(dr, straight(40.0))
    f = share_field(x, y, vol, share, L, LENGTH)
    cell = (f.x[1] - f.x[0]) ** 2
    inner = (f.x > f.x[0] + 2 * L) & (f.x < f.x[-1] - 2 * L)
    half = 0.5 * (f.x[1] - f.x[0])
    lo, hi = f.x[inner][0] - half, f.x[inner][-1] + half  # those columns' edges; particles on an edge count half
    sel = np.where((x > lo + 1e-9) & (x < hi - 1e-9), 1.0, np.where(np.isclose(x, lo) | np.isclose(x, hi), 0.5, 0.0))
    rows = np.where(np.arange(f.y.size) == 0, 0.5, 1.0)[:, None]  # the bed row holds half a cell
    water = (rows * f.phi)[:, inner].sum() * cell
    reservoir = (rows * f.phi * np.nan_to_num(f.psi))[:, inner].sum() * cell
    assert water == pytest.approx((sel * vol).sum(), rel=0.01)
    assert reservoir == pytest.approx((sel * vol * share).sum(), rel=0.01)


def test_one_body_has_no_mixing_zone():
    x, y, vol, _ = lattice(0.5, straight(40.0))
    assert share_field(x, y, vol, np.ones_like(x), L, LENGTH) is None


def test_equilibrium_time_of_a_known_settling():
    """Span 20 (1 - exp(-t / 4)) + noise of +-3 % at every other output: within 10 % of its settled value from
    t = 4 ln(10) = 9.2 s on; the smoothed history, sampled every 2.5 s and interpolated between outputs, finds
    it within 0.3 of an output interval (the centred mean delays it a little: 9.8 s without noise), the noise
    moving it by under a quarter of an interval. A span still growing linearly never settles."""
    t = np.arange(2.5, 50.01, 2.5)
    noise = np.where(np.arange(t.size) % 2 == 0, 1.03, 0.97)
    clean = equilibrium_time(t, 20.0 * (1 - np.exp(-t / 4.0)))
    noisy = equilibrium_time(t, 20.0 * (1 - np.exp(-t / 4.0)) * noise)
    for found in (clean, noisy):
        assert abs(found - 4.0 * math.log(10.0)) < 0.3 * 2.5
    assert abs(noisy - clean) < 0.25 * 2.5
    assert math.isnan(equilibrium_time(t, 2.0 * t))


def test_contact_speed_of_a_moving_interface():
    """A 40 deg interface moving at 3 m/s: the contact speed over the window is 3 m/s within 2 %."""
    frames = []
    for t in (2.0, 4.0, 6.0, 8.0):
        x, y, vol, share = lattice(0.25, straight(40.0, x0=20.0 + 3.0 * t))
        frames.append(pd.DataFrame(share_table(t, share_field(x, y, vol, share, L, LENGTH))))
    found = shapes(pd.concat(frames), BED)
    assert len(found) == 4
    assert contact_speed(found, (2.0, 8.0)) == pytest.approx(3.0, rel=0.02)


def test_behind_bore_velocity_of_the_exact_solution_is_u2():
    """SWE's own depth-averaged velocity over the uniform-state window is u2 exactly."""
    db = DamBreak(h0=10.0, h1=3.0, x0=1000.0)
    x = np.linspace(0.0, 2000.0, 4001)
    t = 50.0
    velocity = pd.DataFrame({"t": t, "x": x, "u": db.velocity(x, t)})
    lo, hi = uniform_state_window(db, t)
    assert db.rarefaction_tail(t) < lo < hi < db.front(t)
    assert behind_bore_velocity(velocity, db, t) == pytest.approx(db.u2, rel=1e-12)


def test_surface_layer_and_front_share_of_a_known_field():
    """Reservoir water 0.15 m deep with a tail layer 6 mm thick on its surface over 0.2 m upstream of a
    front at x = 1.0 (section-4 scales, smoothed at 2 mm): the layer is found 0.2 m long (within 2 L) and
    6 mm thick (within 2 mm), and the tail share of the water above h1 within h0 behind the front is the layer's."""
    h0, h1, small = 0.15, 0.015, 0.002

    def reservoir(x, y):
        return ~((x > 0.8) & (x < 1.0) & (y > h0 - 0.006))
    x, y, vol, share = lattice(0.0005, reservoir, length=1.0, depth=h0)
    g = share_at(pd.DataFrame(share_table(0.0, share_field(x, y, vol, share, small, 1.5))), 0.0)
    length, thickness = surface_layer(g, 1.0)
    assert abs(length - 0.2) < 2 * small and abs(thickness - 0.006) < small
    share_front = tail_share_front(g, 1.0, h0, h1)
    assert share_front == pytest.approx(h0 * 0.006 / (h0 * (h0 - h1)), abs=0.005)  # the layer over the last h0
    nf = near_field(0.0, g, 1.0, h0, h1)  # the reservoir water reaches the front: the plunging front is there too
    assert abs(nf.plunging_front_x - 1.0) < small and math.isfinite(nf.inclination_deg)
    assert nf.layer_length == surface_layer(g, nf.plunging_front_x)[0] and abs(nf.layer_length - length) < small


def test_a_surface_layer_broken_where_it_thins_is_measured_from_its_tip():
    """The same 6 mm layer over 0.8-1.0 m with two 5 mm breaks (reservoir water up to the surface, as a thinning
    layer reads on a coarse field): the field shows the breaks (fewer layer columns than the layer spans), and the
    layer is still 0.2 m long from its tip (within 2 L) and 6 mm thick; its longest unbroken piece would be 0.07 m."""
    h0, small = 0.15, 0.002

    def reservoir(x, y):
        layer = (x > 0.8) & (x < 1.0) & ~((np.abs(x - 0.86) < 0.0025) | (np.abs(x - 0.93) < 0.0025))
        return ~(layer & (y > h0 - 0.006))
    x, y, vol, share = lattice(0.0005, reservoir, length=1.0, depth=h0)
    g = share_at(pd.DataFrame(share_table(0.0, share_field(x, y, vol, share, small, 1.5))), 0.0)
    top = np.array([w.size > 0 and g.psi[w[-1], c] < 0.5 for c, w in ((c, np.nonzero(g.wet[:, c])[0])
                                                                   for c in range(g.x.size))])
    assert top[(g.x > 0.8) & (g.x < 1.0)].sum() * g.spacing < 0.2 - 2 * 0.005 + small  # both breaks in the field
    assert not top[np.abs(g.x - 0.86) < 0.001].any() and not top[np.abs(g.x - 0.93) < 0.001].any()
    length, thickness = surface_layer(g, 1.0)
    assert abs(length - 0.2) < 2 * small and abs(thickness - 0.006) < small


def test_on_a_deep_tail_layer_the_near_field_is_measured_behind_the_plunging_front_not_the_bore():
    """Section-4 scales on a deep tail layer: water 0.12 m deep up to a bore at x = 1.0 m, h1 = 0.06 m beyond; the
    reservoir water full depth behind x = 0.7 m with a tail layer 6 mm thick on it over 0.5-0.7 m (smoothed at 2
    mm). The plunging front is found at 0.7 m (within L), not at the bore; the tail share of the water above h1
    within h0 behind it is the layer's (0.1), where a window behind the bore would hold only tail water (1), and
    the surface layer is 0.2 m long and 6 mm thick."""
    h0, h1, depth, small = 0.15, 0.06, 0.12, 0.002

    def reservoir(x, y):
        return (x < 0.7) & ~((x > 0.5) & (y > depth - 0.006))
    x, y, vol, share = lattice(0.0005, reservoir, length=1.2, depth=depth)
    water = (x < 1.0) | (y < h1)
    f = share_field(x[water], y[water], vol[water], share[water], small, 1.2)
    g = share_at(pd.DataFrame(share_table(0.0, f)), 0.0)
    assert abs(plunging_front(g) - 0.7) < small
    nf = near_field(0.0, g, 1.0, h0, h1)
    assert nf.front_x == 1.0 and nf.plunging_front_x == plunging_front(g)
    assert nf.tail_share_front == pytest.approx(0.006 / (depth - h1), abs=0.02)
    assert abs(nf.layer_length - 0.2) < 2 * small and abs(nf.layer_thickness - 0.006) < small


@pytest.mark.parametrize("jet, splash, air", [(True, False, 1.5), (False, True, None), (False, False, None)])
def test_overhang_of_a_plunging_jet_and_not_of_a_splash(jet, splash, air):
    """Water 5 m deep with (or not) a jet from a wall of water at x = 18-20 m reaching out to x = 26 m at 6.5-8 m,
    over 1.5 m of air: found at x in 20-26 m with its air depth within L; a detached splash above the surface and a
    flat surface have none (each inside the mixing zone, which the share field covers)."""
    dr = 0.1
    X, Y = np.meshgrid((np.arange(600) + 0.5) * dr, (np.arange(90) + 0.5) * dr)
    water = Y < 5.0
    if jet:
        water |= ((X > 18.0) & (X < 20.0) & (Y < 8.0)) | ((X > 18.0) & (X < 26.0) & (Y > 6.5) & (Y < 8.0))
    if splash:
        water |= (X > 40.0) & (X < 42.0) & (Y > 6.5) & (Y < 8.0)
    x, y = X[water], Y[water]
    reservoir = y > 5.5 if jet or splash else x < 30.0  # the jet and the splash of reservoir water over tail water:
    # their columns hold both bodies, inside the mixing zone the share field covers
    found = overhang(measured(x, y, np.full(x.size, dr * dr), reservoir.astype(float)))
    if air is None:
        assert found is None
    else:
        assert 20.0 < found.x < 26.0 and abs(found.air_depth - air) <= L


def test_overhang_leaves_out_the_gate_columns():
    """Reservoir water 8 m deep behind x = 30 m and tail water 3 m deep, with the 1 m wide dry band that a lifted
    gate's plate leaves in the field from 2 m to 6.5 m under the water smoothed over it: without the gate's columns
    left out that band is an overhang at the gate with 4.5 m of air (within L); left out (x within L of the gate),
    there is none."""
    dr = 0.1
    X, Y = np.meshgrid((np.arange(600) + 0.5) * dr, (np.arange(90) + 0.5) * dr)
    water = ((X < 30.0) & (Y < 8.0)) | (Y < 3.0)
    water &= ~((X > 29.5) & (X < 30.5) & (Y > 2.0) & (Y < 6.5))
    x, y = X[water], Y[water]
    g = measured(x, y, np.full(x.size, dr * dr), (x < 30.0).astype(float))
    found = overhang(g)
    assert abs(found.x - 30.0) <= L and abs(found.air_depth - 4.5) <= L
    assert overhang(g, (30.0 - L, 30.0 + L)) is None


@pytest.mark.parametrize("dr", [0.1, 0.2])
@pytest.mark.parametrize("head, found", [((18.5, 21.8), True), ((20.0, 21.8), False), ((20.0, 21.0), False)])
def test_mushroom_jet_overhangs_its_stem_on_both_sides(dr, head, found):
    """Reservoir water 5 m deep behind x = 20 m against tail water 3 m deep, and a stem of tail water at x = 20-21 m
    rising to 7.5 m with a head at 6.5-7.5 m over `head`: a head out over the reservoir water (with air between)
    and over the tail water downstream is a mushroom, its stem at 20-21 m, its head's ends within L and its rise
    4.5 m within L; a head on the downstream side only (a plunging curl) or none (a bare column) is not."""
    X, Y = np.meshgrid((np.arange(round(40 / dr)) + 0.5) * dr, (np.arange(round(8 / dr)) + 0.5) * dr)
    reservoir = (X < 20.0) & (Y < 5.0)
    tail = ((X >= 20.0) & (Y < 3.0)) | ((X >= 20.0) & (X < 21.0) & (Y < 7.5)) | (
        (X >= head[0]) & (X < head[1]) & (Y >= 6.5) & (Y < 7.5))
    water = reservoir | tail
    x, y = X[water], Y[water]
    m = mushroom(measured(x, y, np.full(x.size, dr * dr), reservoir[water].astype(float), length=40.0), 3.0)
    if not found:
        assert m is None
    else:
        assert 20.0 <= m.stem_x <= 21.0 and abs(m.head_from_x - head[0]) <= L and abs(m.head_to_x - head[1]) <= L
        assert abs(m.rise - 4.5) <= L


@pytest.mark.parametrize("dr", [0.5, 0.25, 0.125])
def test_equivalent_interface_of_a_straight_interface_is_the_traced_one(dr):
    """A 40 deg interface (particles jittered by 0.2 dr): the equivalent interface's band slopes within 2 deg of
    40 and of the traced line's, its span within L of the traced one's, its normalised slope 45 within 2 deg."""
    g = measured(*lattice(dr, straight(40.0), jitter=0.2, seed=int(1 / dr)))
    traced, eq = shape(0.0, g, BED), equivalent_shape(0.0, g, BED)
    for name in ("slope_below_deg", "slope_above_deg", "slope_whole_deg"):
        assert abs(getattr(eq, name) - 40.0) < 2.0 and abs(getattr(eq, name) - getattr(traced, name)) < 2.0
    assert abs(eq.span - traced.span) < L and abs(eq.normalised_slope_deg - 45.0) < 2.0


def test_equivalent_interface_of_a_folded_tongue_is_each_row_s_reservoir_length():
    """Reservoir water behind x = 30 m with a tongue of it 2 m thick (y = 6-8 m) out over the tail water to
    x = 40 m, its tip hanging down to y = 4 m over x = 38-40 m: the traced psi = 0.5 line folds (it runs back down
    the tip's inside); the equivalent interface stays single-valued at each row's reservoir length (within L): 30 m
    below the tip, 32 m beside it, 40 m in the tongue, 30 m above."""
    dr = 0.125
    g = measured(*lattice(dr, lambda x, y: (x < 30.0) | ((y > 6.0) & (y < 8.0) & (x < 40.0))
                          | ((y > 4.0) & (y < 8.0) & (x > 38.0) & (x < 40.0)), jitter=0.2))
    x_t, y_t = interface_line(g)
    assert np.any(np.diff(y_t) < -dr)  # the traced line folds back down
    x_e, y_e = equivalent_line(g, BED)
    assert np.all(np.diff(y_e) > 0) and y_e[-1] > DEPTH - 2 * L
    for y, expected in ((2.5, 30.0), (5.0, 32.0), (7.0, 40.0), (9.0, 30.0)):
        assert abs(np.interp(y, y_e, x_e) - expected) < L, (y, np.interp(y, y_e, x_e))


def billowed(t: float, amplitude: float = 1.5, wavelength: float = 4.0):
    """A 40 deg interface moving at 3 m/s with billows: x shifted by amplitude sin(2 pi y / wavelength + phase),
    the phase a quarter turn further at each second."""
    cot = 1.0 / math.tan(math.radians(40.0))
    return lambda x, y: x < 20.0 + 3.0 * t + (y - 0.5 * DEPTH) * cot + amplitude * np.sin(
        2 * math.pi * y / wavelength + 0.5 * math.pi * t)


def test_mean_interface_of_a_billowed_moving_interface_is_the_shape_it_fluctuates_about():
    """The billowed interface at t = 1-8 s: each instant's equivalent band slopes miss 40 deg by more than 5 deg
    (the billows), the mean interface over t >= 5 s (four phases a quarter turn apart, in the contact's frame while
    the interface moves 9 m) is within 2 deg of 40 in both bands and overall, and sits at the last contact."""
    frames = []
    for t in range(1, 9):
        x, y, vol, share = lattice(0.25, billowed(float(t)), jitter=0.2, seed=t)
        frames.append(pd.DataFrame(share_table(float(t), share_field(x, y, vol, share, L, LENGTH))))
    table = pd.concat(frames)
    instants = [equivalent_shape(t, share_at(table, t), BED) for t in (5.0, 6.0, 7.0, 8.0)]
    assert max(max(abs(s.slope_below_deg - 40.0), abs(s.slope_above_deg - 40.0)) for s in instants) > 5.0
    mean = mean_equivalent_shape(table, BED, 5.0)
    for slope in (mean.slope_below_deg, mean.slope_above_deg, mean.slope_whole_deg):
        assert abs(slope - 40.0) < 2.0
    assert mean.t == 8.0 and mean.contact_x == pytest.approx(44.0, abs=0.5)
    assert mean_equivalent_shape(table, BED, 8.0) is None  # one time: no mean


def layered(span: float, centre: float, delta: float, x0: float = 30.0):
    """Reservoir behind x = x0 + (span / 2) tanh((y - centre) / delta): a shear layer of known span, centre and
    thickness 2 delta."""
    return lambda x, y: x < x0 + 0.5 * span * np.tanh((y - centre) / delta)


@pytest.mark.parametrize("dr", [0.5, 0.25, 0.125])
def test_shear_layer_fit_recovers_a_known_layer_where_band_fits_follow_its_middle(dr):
    """An S-shaped interface, the upper water 8 m ahead of the lower across 2 m (delta = 1) centred at mid-depth (5 m),
    particles jittered by 0.2 dr at three spacings, the mean over two times: the fit gives the span within 5 %, the
    centre and thickness within L, the centre slope within 4 deg of atan(2/8) = 14 deg (the field's smoothing at L
    thickens the layer a little), at every spacing. The band fits split at mid-depth do not measure it: moving the
    layer's centre up by 0.3 m moves the slopes below and above mid-depth by more than 5 deg each, the fit's centre
    slope by under 2 deg."""
    def measure(centre):
        frames = []
        for t in (0.0, 1.0):
            x, y, vol, share = lattice(dr, layered(8.0, centre, 1.0), jitter=0.2, seed=int(t))
            frames.append(pd.DataFrame(share_table(t, share_field(x, y, vol, share, L, LENGTH))))
        mean = mean_equivalent_shape(pd.concat(frames), BED, 0.0)
        return mean, shear_layer(mean)
    mean, fit = measure(5.0)
    assert fit.span == pytest.approx(8.0, rel=0.05)
    assert abs(fit.centre_y - 5.0) < L and abs(fit.thickness - 2.0) < L
    assert abs(fit.slope_deg - math.degrees(math.atan2(2.0, 8.0))) < 4.0
    moved, moved_fit = measure(5.3)
    assert min(abs(moved.slope_below_deg - mean.slope_below_deg),
               abs(moved.slope_above_deg - mean.slope_above_deg)) > 5.0
    assert abs(moved_fit.slope_deg - fit.slope_deg) < 2.0


def test_a_straight_interface_is_no_shear_layer_thinner_than_its_depth():
    """A straight 40 deg interface: the fitted layer is as thick as the fit allows (delta at its bound, the depth:
    twice the mixing zone), and its centre slope is the line's within 1.5 deg."""
    x, y, vol, share = lattice(0.25, straight(40.0), jitter=0.2)
    table = pd.concat([pd.DataFrame(share_table(t, share_field(x, y, vol, share, L, LENGTH))) for t in (0.0, 1.0)])
    mean = mean_equivalent_shape(table, BED, 0.0)
    fit = shear_layer(mean)
    assert fit.thickness == pytest.approx(2.0 * mean.depth) and abs(fit.slope_deg - 40.0) < 1.5


def test_surface_lag_of_a_column_whose_top_water_is_held_back():
    """SWE's uniform state at h1 = 3 m, t = 50 s on a 0.5 m field, the water (phi = 1) up to h2 at u2 except its
    top row, 0.6 m/s slower, and air above it (phi = 0, its velocity ignored): the lag is the top row's speed less
    the column's mean, -0.6 (1 - 1/n) for n wet rows; a uniform column has none; outside the uniform state's
    middle half the columns do not count."""
    from comparisons.interfaces import surface_lag
    db = DamBreak(h0=10.0, h1=3.0, x0=1000.0)
    t = 50.0
    lo, hi = db.rarefaction_tail(t), db.front(t)
    x = np.arange(lo, hi, 0.5)
    y = np.arange(0.25, db.h2 + 2.0, 0.5)
    X, Y = np.meshgrid(x, y)
    wet = Y < db.h2
    n = int(wet[:, 0].sum())
    u = np.where(wet, db.u2, 9.0)  # the air's velocity, which the lag must not see
    u[n - 1, :] -= 0.6
    inside = (X > lo + 0.25 * (hi - lo)) & (X < hi - 0.25 * (hi - lo))
    u[(n - 1, slice(None))] = np.where(inside[n - 1], u[n - 1], db.u2 + 5.0)  # outside the window: not counted
    field = pd.DataFrame({"t": t, "x": X.ravel(), "y": Y.ravel(), "phi": wet.ravel().astype(float), "psi": 1.0,
                          "u": u.ravel(), "v": 0.0})
    assert surface_lag(field, db, t) == pytest.approx(-0.6 * (1 - 1 / n), rel=1e-9)
    uniform = field.assign(u=np.where(field.phi > 0, db.u2, 9.0))
    assert surface_lag(uniform, db, t) == pytest.approx(0.0, abs=1e-12)


def test_near_field_inclination_is_of_the_front_face_not_the_layer_behind_it():
    """A plunging front leaning downstream at 60 deg (section-4 scales, smoothed at 2 mm) whose nose is the highest
    point of the water, with a tail layer 6 mm thick carried back over the reservoir water's surface, which falls
    upstream from the nose: the psi = 0.5 line climbs the face, then runs back upstream under the layer. The
    inclination is the face's, 60 deg within 2 deg (a fit over the whole line read 149 deg: the layer)."""
    cot = 1.0 / math.tan(math.radians(60.0))

    def surface(x):
        return np.where(x >= 0.52, 0.10, np.where(x >= 0.32, 0.10 - 0.15 * (0.52 - x), 0.07))

    def reservoir(x, y):
        return (x < 0.5 + y * cot) & ~((x > 0.34) & (y > surface(x) - 0.006))
    x, y, vol, share = lattice(0.0005, reservoir, length=1.0, depth=0.10)
    water = np.where(x < 0.5 + y * cot, y < surface(x), np.where(x < 0.62, y < 0.10, y < 0.03))
    g = share_at(pd.DataFrame(share_table(0.0, share_field(x[water], y[water], vol[water], share[water], 0.002,
                                                           1.0))), 0.0)
    line_x, line_y = interface_line(g)
    assert line_x[-1] < 0.4  # the traced line does run back under the layer
    assert abs(near_field(0.0, g, 0.9, 0.15, 0.03).inclination_deg - 60.0) < 2.0


def test_field_offset_is_the_distance_between_two_interfaces_and_zero_in_their_contacts_frame():
    """Two jittered lattices of one 40 deg interface at dr = 0.25 and 0.125 m lie within 0.1 L of each other
    (their sampling noise); the same interface 1.5 m further downstream lies 1.5 sin 40 deg away (the area between
    them per metre of interface: their normal distance), and as close as the noise once moved back by the
    difference of the two contacts."""
    coarse = measured(*lattice(0.25, straight(40.0), jitter=0.2, seed=1))
    fine = measured(*lattice(0.125, straight(40.0), jitter=0.2, seed=2))
    moved = measured(*lattice(0.25, straight(40.0, x0=31.5), jitter=0.2, seed=3))
    assert field_offset(fine, coarse) < 0.1 * L
    assert field_offset(fine, moved) == pytest.approx(1.5 * math.sin(math.radians(40.0)), abs=0.1 * L)
    assert field_offset(fine, moved, shift=-1.5) < 0.1 * L
    assert field_offset(fine, moved, shift=-50.0) != field_offset(fine, moved, shift=-50.0)  # no common column


def test_field_offset_over_a_box_sees_only_the_part_inside_it():
    """A vertical interface against one that leans downstream above mid-depth only: over the lower half the two
    lie within the sampling noise; over the upper half they lie apart (by the mean normal distance there); over
    the whole depth in between."""
    vertical = measured(*lattice(0.25, straight(90.0), jitter=0.2, seed=4))
    kinked = measured(*lattice(0.25, lambda x, y: x < 30.0 + np.maximum(y - 5.0, 0.0) / math.tan(math.radians(45.0)),
                               jitter=0.2, seed=5))
    lower = field_offset(vertical, kinked, box=(0.0, LENGTH, 0.0, 4.5))
    upper = field_offset(vertical, kinked, box=(0.0, LENGTH, 5.5, DEPTH))
    whole = field_offset(vertical, kinked)
    assert lower < 0.15 * L and upper > 4 * L and lower < whole < upper
