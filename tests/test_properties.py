"""Property-based tests over random curvenets on random bumpy, jittered grids.

Each example draws a grid (16-26 cells a side; quads, triangles or mixed
polygons, jittered, with a random sum of bumps), one closed loop of 4-10
points and up to two open curves of random control points, kept more than
three mesh edges apart, and random hand-set values in [-1, 2] (at least one
per curve, so every part of the net has one). The properties:

* the solve never returns NaN or inf;
* every map stays within the range of its hand-set values, up to
  ``OVERSHOOT`` of that range: the soft sample constraints and the
  Catmull-Rom overshoot between control points make an exact bound
  impossible. Measured over 1,500 examples (3,000 maps): worst 0.236 of
  the range, 99th percentile 0.15; the Catmull-Rom samples alone overshoot
  by up to 0.17 there. Curves crossing or nearly touching with other
  values, or loops of three points, go far beyond (up to 1.7 of the
  range: the mesh cannot draw the jump), so the generator keeps curves apart;
* the Profile Mover's rest pose is the identity: ``deform(rest_positions)``
  gives the mesh's points to 1e-9 of the bounding-box diagonal.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

import facerig
from facerig.curvenet import Curvenet
from facerig.mesh import PolyMesh
from facerig.raster import rasterize

from tests.conftest import grid_mesh

#: Largest overshoot allowed, as a fraction of the hand-set values' range.
OVERSHOOT = 0.30

SETTINGS = settings(max_examples=50, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def bumpy_grid(draw) -> tuple[PolyMesh, object]:
    """A jittered grid with a random sum of Gaussian bumps, and its height function."""
    nx = draw(st.integers(16, 26))
    ny = draw(st.integers(16, 26))
    kind = draw(st.sampled_from(["quad", "tri", "mixed"]))
    seed = draw(st.integers(0, 2**16))
    mesh = grid_mesh(nx, ny, kind, jitter=draw(st.floats(0.0, 0.4)), seed=seed)
    rng = np.random.default_rng(seed)
    bumps = [(rng.uniform(0.2, 0.8, 2), rng.uniform(0.1, 0.4), rng.uniform(-0.3, 0.3))
             for _ in range(draw(st.integers(0, 3)))]

    def height(xy: np.ndarray) -> np.ndarray:
        return sum((h * np.exp(-np.sum((xy - c) ** 2, axis=1) / r**2) for c, r, h in bumps),
                   np.zeros(len(xy)))

    p = mesh.points.copy()
    p[:, 2] = height(p[:, :2])
    return mesh.with_points(p), height


@st.composite
def net_on(draw, mesh: PolyMesh, height) -> Curvenet:
    """A loop and 0-2 open curves on ``mesh``, values on a random subset of points."""
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    net = Curvenet(mesh)
    centre = rng.uniform(0.35, 0.65, 2)
    radius = rng.uniform(0.15, 0.3, 2)
    k = draw(st.integers(4, 10))
    t = np.sort(rng.uniform(0, 2 * np.pi, k)) if draw(st.booleans()) else np.linspace(0, 2 * np.pi, k + 1)[:-1]
    # Keep loop points apart: coincident points are refused, not a property.
    assume(np.min(np.diff(np.append(t, t[0] + 2 * np.pi))) > 0.3)
    xy = centre + radius * np.stack([np.cos(t), np.sin(t)], 1)
    curves = [net.add_points(positions=np.c_[xy, height(xy)])]
    net.add_curve(curves[0], closed=True, name="loop")
    for j in range(draw(st.integers(0, 2))):
        m = draw(st.integers(2, 6))
        start, step = rng.uniform(0.05, 0.95, 2), rng.uniform(0.08, 0.15) * rng.choice([-1, 1], 2)
        pts = np.clip(start + step * np.arange(m)[:, None] + rng.normal(0, 0.01, (m, 2)), 0.01, 0.99)
        assume(np.min(np.linalg.norm(np.diff(pts, axis=0), axis=1)) > 0.06)
        curves.append(net.add_points(positions=np.c_[pts, height(pts)]))
        net.add_curve(curves[-1], name=f"open{j}")
    for name in ("u", "v"):
        for ids in curves:
            chosen = [i for i in ids if rng.random() < 0.4] or [ids[rng.integers(len(ids))]]
            for i in chosen:
                net.set_weight(name, i, float(rng.uniform(-1, 2)))
    return net


@st.composite
def case(draw):
    mesh, height = draw(bumpy_grid())
    net = draw(net_on(mesh, height))
    # Curves crossing or passing within a few edges of each other with other
    # values ask the mesh for a jump it cannot draw: the solve then averages
    # and overshoots by up to the whole range. Keep them apart.
    assume(curve_separation(net) > 3 * mesh.mean_edge_length())
    return mesh, net


def curve_separation(net: Curvenet) -> float:
    """Smallest distance between samples of two different curves (inf for one curve)."""
    r = rasterize(net)
    parts = [r.samples[r.curve == k] for k in range(len(net.curves))]
    return min((float(cKDTree(b).query(a)[0].min()) for i, a in enumerate(parts) for b in parts[i + 1:]),
               default=np.inf)


def overshoot(net: Curvenet, values: np.ndarray, name: str) -> float:
    """How far ``values`` leave the hand-set range, as a fraction of it."""
    set_vals = np.array(list(net.set_values(name).values()))
    lo, hi = set_vals.min(), set_vals.max()
    span = max(hi - lo, 1e-3)
    return float(max(values.max() - hi, lo - values.min(), 0.0) / span)


@SETTINGS
@given(case())
def test_maps_finite_and_within_set_range(data):
    mesh, net = data
    result = facerig.parametrize(mesh, net)
    for name in net.map_names:
        assert np.isfinite(result[name]).all()
        assert overshoot(net, result[name], name) <= OVERSHOOT
        # The net's own auto-smoothed values interpolate and cannot overshoot.
        assert overshoot(net, net.weights(name), name) <= 1e-9


@SETTINGS
@given(case())
def test_profile_mover_rest_pose_is_identity(data):
    from deformers.profile_mover import ProfileMover
    mesh, net = data
    posed = ProfileMover(mesh, net).deform(net.rest_positions)
    assert np.isfinite(posed).all()
    assert np.abs(posed - mesh.points).max() <= 1e-9 * mesh.bounding_box_diagonal()


def test_overshoot_measure_sees_values_outside_range():
    # The property above must be able to fail: a map leaving its range by
    # 20 % of it is measured as 0.2.
    net = Curvenet(grid_mesh(3, 3))
    a, b = net.add_points(vertices=[0, 15])
    net.add_curve([a, b])
    net.set_weight("u", a, 0.0)
    net.set_weight("u", b, 1.0)
    assert np.isclose(overshoot(net, np.array([-0.2, 0.5, 1.0]), "u"), 0.2)
