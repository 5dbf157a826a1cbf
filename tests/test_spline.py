import numpy as np
import pytest

from facerig.errors import CurvenetError
from facerig.spline import CatmullRom

splines = pytest.importorskip("splines")


def _reference_times(grid, s, offset):
    seg = np.minimum(np.floor(s).astype(int), len(grid) - 2 - 2 * offset)
    u = s - seg
    return grid[seg + offset] + u * (grid[seg + offset + 1] - grid[seg + offset])


def test_open_curve_matches_splines_package():
    P = np.random.default_rng(0).normal(size=(7, 3))
    c = CatmullRom(P)
    # Reflected phantoms, then the same centripetal curve from an independent implementation.
    ext = np.vstack([2 * P[0] - P[1], P, 2 * P[-1] - P[-2]])
    ref = splines.CatmullRom(ext, alpha=0.5)
    s = np.linspace(0, c.n_segments, 301)
    t = _reference_times(np.asarray(ref.grid), s, 1)
    assert abs(ref.evaluate(t) - c.evaluate(P, s)).max() < 1e-12


def test_closed_curve_matches_splines_package():
    P = np.random.default_rng(1).normal(size=(6, 3))
    c = CatmullRom(P, closed=True)
    ref = splines.CatmullRom(P, alpha=0.5, endconditions="closed")
    s = np.linspace(0, c.n_segments, 241)[:-1]
    t = _reference_times(np.asarray(ref.grid), s, 0)
    assert abs(ref.evaluate(t) - c.evaluate(P, s)).max() < 1e-12


def test_stencil_is_affine_and_interpolates():
    P = np.random.default_rng(2).normal(size=(5, 3))
    for closed in (False, True):
        c = CatmullRom(P, closed=closed)
        idx, w = c.stencil(np.linspace(0, c.n_segments, 57))
        assert np.allclose(w.sum(axis=1), 1, atol=1e-14)
        assert idx.min() >= 0 and idx.max() < len(P)
        assert abs(c.evaluate(P, np.arange(len(P))) - P).max() < 1e-14


def test_knots_frozen_at_rest():
    P = np.random.default_rng(3).normal(size=(5, 3))
    c = CatmullRom(P)
    posed = P * 3.0 + 1.0
    s = np.linspace(0, 4, 33)
    # Same stencil ⇒ an affine map of the controls maps the curve the same way.
    assert abs(c.evaluate(posed, s) - (c.evaluate(P, s) * 3.0 + 1.0)).max() < 1e-12
    # ... and the curve is linear in its controls, which only frozen knots give
    # (centripetal knots recomputed from the pose would not be).
    D = np.random.default_rng(4).normal(size=(5, 3))
    assert abs(c.evaluate(P + D, s) - c.evaluate(P, s) - c.evaluate(D, s)).max() < 1e-12


def test_two_point_curve_is_a_segment():
    c = CatmullRom([[0, 0, 0], [2, 0, 0]])
    pts = c.evaluate(c.rest, np.linspace(0, 1, 5))
    assert abs(pts[:, 1:]).max() == 0
    assert np.all(np.diff(pts[:, 0]) > 0)


def test_arclength_resampling_is_even():
    th = np.linspace(0, np.pi, 6)
    c = CatmullRom(np.stack([np.cos(th), np.sin(th) * 3, 0 * th], 1))
    s = c.arclength_parameters(40, refine=64)
    # Chords of equal arcs differ with curvature; uniform-in-parameter spacing varies by ~30 %.
    d = np.linalg.norm(np.diff(c.evaluate(c.rest, s), axis=0), axis=1)
    assert d.std() / d.mean() < 5e-3
    u = np.linalg.norm(np.diff(c.evaluate(c.rest, np.linspace(0, 5, 40)), axis=0), axis=1)
    assert u.std() / u.mean() > 0.05


def test_degenerate_curves_refused():
    with pytest.raises(CurvenetError, match="'lip'.*zero-length segment between its points 1 and 2"):
        CatmullRom([[0, 0, 0], [1, 0, 0], [1, 0, 0]], name="lip")
    with pytest.raises(CurvenetError, match="at least 2"):
        CatmullRom([[0, 0, 0]], name="one")
