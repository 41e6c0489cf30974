"""Exact dam-break solutions: conservation laws, invariants and limits that a wrong formula breaks."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from swe import G, DamBreak, intermediate_depth

RATIOS = [1e-6, 1e-3, 0.01, 0.1, 0.25, 0.45, 0.7, 0.9, 0.999]


@pytest.mark.parametrize("r", RATIOS)
def test_rankine_hugoniot_at_the_bore(r):
    d = DamBreak(10.0, 10.0 * r)
    h1, h2, u2, S = d.h1, d.h2, d.u2, d.shock_speed
    mass = S * (h2 - h1) - h2 * u2
    momentum = S * h2 * u2 - (h2 * u2**2 + 0.5 * G * (h2**2 - h1**2))
    assert abs(mass) <= 1e-12 * S * h2
    assert abs(momentum) <= 1e-12 * (h2 * u2**2 + G * h2**2)


@pytest.mark.parametrize("r", RATIOS)
def test_riemann_invariant_across_the_fan(r):
    d = DamBreak(10.0, 10.0 * r, x0=3.0)
    t = 2.0
    x = np.linspace(float(d.rarefaction_head(t)), float(d.rarefaction_tail(t)), 101)
    h, u = d.state(x, t)
    invariant = u + 2 * np.sqrt(G * h)
    np.testing.assert_allclose(invariant, 2 * d.c0, rtol=1e-13)
    # inside the fan u - c equals (x - x0)/t (the fan's characteristics)
    np.testing.assert_allclose(u - np.sqrt(G * h), (x - 3.0) / t, atol=1e-12 * d.c0)


@pytest.mark.parametrize("r", RATIOS)
def test_intermediate_state_to_full_precision(r):
    h0 = 1.0
    h2 = intermediate_depth(h0, r * h0)
    assert r * h0 < h2 < h0
    S = math.sqrt(G * h2 * (h2 + r) / (2 * r))
    lhs = 2 * (math.sqrt(G * h0) - math.sqrt(G * h2))
    rhs = S * (1 - r / h2)
    assert abs(lhs - rhs) <= 4e-15 * max(lhs, 1e-300) + 1e-15


@pytest.mark.parametrize("r", [0.0, 1e-4, 0.2, 0.6, 0.95])
def test_volume_conserved_in_a_closed_window(r):
    d = DamBreak(2.0, 2.0 * r, x0=0.0)
    t = 1.5
    half = 1.01 * max(d.c0, d.shock_speed) * t  # both waves stay inside the window
    pts = sorted({float(d.rarefaction_head(t)), float(d.rarefaction_tail(t)), float(d.front(t))})
    vol, _ = quad(lambda x: d.depth(x, t), -half, half, points=pts, limit=200, epsabs=1e-12)
    assert vol == pytest.approx(half * (d.h0 + d.h1), rel=1e-9)


@pytest.mark.parametrize("r", [1e-6, 0.05, 0.5, 0.999])
def test_continuous_at_every_fan_edge(r):
    d = DamBreak(5.0, 5.0 * r, x0=1.0)
    t = 0.7
    for edge in (d.rarefaction_head(t), d.rarefaction_tail(t)):
        eps = 1e-9 * float(abs(edge) + 1)
        hl, ul = d.state(edge - eps, t)
        hr, ur = d.state(edge + eps, t)
        assert abs(hl - hr) < 1e-6 * d.h0 and abs(ul - ur) < 1e-6 * d.c0


def test_small_tail_water_approaches_ritter():
    ritter = DamBreak(1.0, 0.0)
    x = np.linspace(-1.5 * ritter.c0, 2.5 * ritter.c0, 4001)
    errors, speeds = [], []
    for r in (1e-3, 1e-6, 1e-9, 1e-12):
        stoker = DamBreak(1.0, r)
        errors.append(np.max(np.abs(stoker.depth(x, 1.0) - ritter.depth(x, 1.0))))
        speeds.append(stoker.shock_speed)
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 1e-5  # max |h_stoker - h_ritter| / h0 at h1/h0 = 1e-12
    assert all(a < b < 2 * ritter.c0 for a, b in zip(speeds, speeds[1:]))
    # Ritter: depth 4/9 h0 at the gate, front at 2 c0 t
    assert ritter.depth(0.0, 1.0) == pytest.approx(4 / 9, rel=1e-14)
    assert float(ritter.front(1.0)) == pytest.approx(2 * ritter.c0)


@settings(max_examples=60, deadline=None)
@given(r=st.floats(1e-6, 0.999), scale=st.floats(0.1, 10.0), xi=st.floats(-3.0, 3.0))
def test_self_similar_in_x_over_t(r, scale, xi):
    d = DamBreak(1.0, r)
    t1, t2 = 1.0, scale
    h_a, u_a = d.state(xi * d.c0 * t1, t1)
    h_b, u_b = d.state(xi * d.c0 * t2, t2)
    assert h_a == pytest.approx(h_b, rel=1e-12) and u_a == pytest.approx(u_b, rel=1e-12, abs=1e-12)


def test_contact_moves_with_u2_behind_the_bore():
    d = DamBreak(10.0, 3.0, x0=1000.0)
    t = 50.0
    assert d.rarefaction_tail(t) < d.contact(t) < d.front(t)
    assert float(d.velocity(d.contact(t), t)) == pytest.approx(d.u2)


def test_invalid_depths_refused():
    with pytest.raises(ValueError, match="h0 > h1"):
        DamBreak(1.0, 1.0)
    with pytest.raises(ValueError):
        intermediate_depth(1.0, 0.0)


PROBE_SCENE = """
name = "swe_probes"
source = "tests/test_swe.py"
[tank]
length = 4.0
height = 1.0
gate_x = 2.0
[water]
h0 = 0.5
[output]
end_time = 0.5
times = [0.5]
front_samples = 11
probes = [[0.0, 0.1], [2.0, 0.0], [2.0, 0.1]]
"""


def test_probe_pressure_is_hydrostatic_under_ritter_depths(tmp_path):
    """The SWE probes read rho g (eta - y): at the back wall, before the rarefaction arrives (x0 / sqrt(g h0) =
    0.9 s), eta = h0; at the gate Ritter's depth is 4/9 h0 at every t > 0."""
    from comparisons.adapters.base import RunOptions
    from comparisons.contract import read_run
    from comparisons.runs import run_scene
    from comparisons.scene import load_scene
    (tmp_path / "s.toml").write_text(PROBE_SCENE)
    scene = load_scene(tmp_path / "s.toml")
    assert run_scene(scene, "swe", tmp_path / "out", RunOptions(progress=False)).status == "ok"
    p = read_run(tmp_path / "out" / scene.name / "swe")[1]["pressure"]
    later = p[p.t > 0]
    rho_g = 1000.0 * 9.81
    assert np.allclose(later[later.probe == 0].p, rho_g * 0.4, rtol=1e-12)
    assert np.allclose(later[later.probe == 1].p, rho_g * 4 / 9 * 0.5, rtol=1e-9)
    assert np.allclose(later[later.probe == 2].p, rho_g * (4 / 9 * 0.5 - 0.1), rtol=1e-9)
