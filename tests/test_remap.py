"""Tests of facerig.remap: every basis against hand-computed values."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PchipInterpolator

from facerig.errors import FormatError, RigError
from facerig.graph import Graph
from facerig.remap import BASES, RemapNode, RemapSpline


def two_keys(basis, v0=0.0, v1=1.0):
    return RemapSpline([(0.0, v0, basis), (1.0, v1, "linear")])


def test_constant_holds_key_value():
    s = RemapSpline([(0.0, 0.2, "constant"), (0.5, 0.7, "constant"), (1.0, 1.0, "linear")])
    np.testing.assert_array_equal(s(np.array([0.0, 0.25, 0.4999, 0.5, 0.9, 1.0])), [0.2, 0.2, 0.2, 0.7, 0.7, 1.0])


def test_linear_midpoint():
    assert two_keys("linear", 2.0, 4.0)(0.5) == 3.0
    assert two_keys("linear", 2.0, 4.0)(0.25) == 2.5


@pytest.mark.parametrize("t", [0.25, 0.5, 0.9])
def test_smooth_is_smoothstep(t):
    assert two_keys("smooth", 1.0, 3.0)(t) == pytest.approx(1.0 + 2.0 * (3 * t**2 - 2 * t**3), abs=1e-15)


def test_catmull_rom_hand_computed():
    # Keys (0,0), (0.5,1), (1,0): tangents 2 (one-sided), 0 (chord), -2 (one-sided).
    s = RemapSpline([(0.0, 0.0, "catmull_rom"), (0.5, 1.0, "catmull_rom"), (1.0, 0.0, "linear")])
    # Hermite at t=1/2 of [0, 0.5]: h01*1 + h10*h*m0 = 1/2 + 1/8 * 0.5 * 2
    assert s(0.25) == pytest.approx(0.625)
    assert s(0.75) == pytest.approx(0.625)


def test_catmull_rom_interpolates_keys():
    rng = np.random.default_rng(1)
    p = np.sort(rng.uniform(0, 1, 7))
    v = rng.normal(size=7)
    s = RemapSpline([(a, b, "catmull_rom") for a, b in zip(p, v)])
    np.testing.assert_allclose(s(p), v, atol=1e-12)


@pytest.mark.parametrize("v", [[0.0, 0.1, 0.9, 1.0, 1.0], [0.0, 1.0, 0.2, 0.5, -1.0], [1.0, 0.0, 0.0, 2.0, 2.5]])
def test_monotone_cubic_matches_pchip(v):
    p = [0.0, 0.3, 0.5, 0.6, 1.0]
    s = RemapSpline([(a, b, "monotone_cubic") for a, b in zip(p, v)])
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(s(x), PchipInterpolator(p, v)(x), atol=1e-14)
    two = RemapSpline([(0.0, 1.0, "monotone_cubic"), (2.0, 0.0, "linear")])
    np.testing.assert_allclose(two(x), PchipInterpolator([0, 2], [1, 0])(x), atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 1000), st.floats(0, 5)), min_size=2, max_size=8, unique_by=lambda k: k[0]))
def test_monotone_cubic_never_overshoots(pairs):
    p = np.sort([a for a, _ in pairs]) / 100.0
    v = np.cumsum([b for _, b in pairs])           # monotone non-decreasing values
    s = RemapSpline([(a, b, "monotone_cubic") for a, b in zip(p, v)])
    y = s(np.linspace(p[0] - 1, p[-1] + 1, 400))
    assert np.all(np.diff(y) >= -1e-9)
    assert y.min() >= v[0] - 1e-9 and y.max() <= v[-1] + 1e-9


@pytest.mark.parametrize("basis", BASES)
def test_ends_are_held(basis):
    s = RemapSpline([(0.2, 0.3, basis), (0.5, 0.9, basis), (0.8, 0.6, basis)])
    np.testing.assert_array_equal(s(np.array([-5.0, 0.0, 0.2])), [0.3, 0.3, 0.3])
    np.testing.assert_array_equal(s(np.array([0.8, 1.0, 7.0])), [0.6, 0.6, 0.6])


def test_single_key_is_constant_and_nan_propagates():
    s = RemapSpline([(0.5, 0.25, "smooth")])
    np.testing.assert_array_equal(s(np.array([0.0, 1.0])), [0.25, 0.25])
    assert np.isnan(s(np.nan))


def test_vectorised_over_shapes():
    s = RemapSpline([(0.0, 0.0, "smooth"), (0.5, 1.0, "catmull_rom"), (1.0, 0.5, "linear")])
    x = np.random.default_rng(2).uniform(-0.2, 1.2, (40, 3))
    y = s(x)
    assert y.shape == (40, 3)
    np.testing.assert_array_equal(y.ravel(), s(x.ravel()))
    np.testing.assert_array_equal(y[3], [float(s(xi)) for xi in x[3]])


def test_mixed_bases_and_jump():
    s = RemapSpline([(1.0, 1.0, "linear"), (0.0, 0.0, "constant"), (0.5, 0.0, "linear"), (0.5, 2.0, "linear")])
    assert [k[0] for k in s.keys] == [0.0, 0.5, 0.5, 1.0]           # sorted, stable
    np.testing.assert_allclose(s(np.array([0.25, 0.4999, 0.5, 0.75])), [0.0, 0.0, 2.0, 1.5])


def test_validation():
    with pytest.raises(RigError, match="at least one key"):
        RemapSpline([])
    with pytest.raises(RigError, match="unknown basis 'cubic'; valid: constant, linear, catmull_rom"):
        RemapSpline([(0, 0, "cubic")])
    with pytest.raises(RigError, match="key 1: value must be a finite number"):
        RemapSpline([(0, 0, "linear"), (1, float("nan"), "linear")])
    with pytest.raises(RigError, match="key 0: position must be a finite number"):
        RemapSpline([(float("inf"), 0, "linear")])
    with pytest.raises(RigError, match=r"must be \(position, value, basis\)"):
        RemapSpline([(0, 0)])


def test_json_round_trip_and_with_key():
    s = RemapSpline([(0.0, 0.1, "smooth"), (0.3, 0.7, "monotone_cubic"), (1.0, 1.0, "constant")])
    t = RemapSpline.from_json(s.to_json())
    assert t == s and hash(t) == hash(s)
    x = np.linspace(0, 1, 33)
    np.testing.assert_array_equal(t(x), s(x))
    u = s.with_key(1, value=0.2)
    assert u.keys[1] == (0.3, 0.2, "monotone_cubic") and s.keys[1][1] == 0.7
    assert s.with_key(0, position=2.0).keys[-1] == (2.0, 0.1, "smooth")
    with pytest.raises(RigError, match="out of range"):
        s.with_key(5, value=1.0)
    with pytest.raises(FormatError, match="needs a 'keys' list"):
        RemapSpline.from_json({"knots": []})


def test_remap_node_in_graph(tmp_path):
    g = Graph()
    g.add(RemapNode(), "remap")
    g.set("remap.x", np.array([[0.0, 0.5, 1.0]]))
    np.testing.assert_array_equal(g.get("remap.y"), [[0.0, 0.5, 1.0]])   # identity default
    g.set("remap.spline", two_keys("linear", 0.0, 2.0))
    np.testing.assert_array_equal(g.get("remap.y"), [[0.0, 1.0, 2.0]])
    g.save(tmp_path / "g.json")
    h = Graph.load(tmp_path / "g.json")
    assert h.get("remap.spline") == g.get("remap.spline")
    np.testing.assert_array_equal(h.get("remap.y"), g.get("remap.y"))
