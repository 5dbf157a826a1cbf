"""Profile Mover far field: no drift beyond the net, exact for similarities, a documented parameter."""

import numpy as np
import pytest

from deformers.mover_far_field import reach_weights, similarity_fit
from deformers.profile_mover import REACH, ProfileMover, ProfileMoverNode
from facerig.errors import CurvenetError
from facerig.graph import Graph
from facerig.mesh import PolyMesh
from tests.test_profile_mover import random_similarity, spider_net


def bump(x, y):
    return 0.15 * np.cos(2.0 * x)


def strip(nx=16, ny=64, y1=7.0):
    """A long bumpy strip x in [-1, 1], y in [-1, y1]: a net near one end, far field beyond."""
    xs, ys = np.meshgrid(np.linspace(-1, 1, nx + 1), np.linspace(-1, y1, ny + 1))
    P = np.stack([xs.ravel(), ys.ravel(), bump(xs.ravel(), ys.ravel())], 1)
    v = lambda i, j: j * (nx + 1) + i  # noqa: E731
    f = [[v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1)] for j in range(ny) for i in range(nx)]
    return PolyMesh(P, [4] * len(f), np.ravel(f))


@pytest.fixture(scope="module")
def twisted():
    """The inner loop (and the spokes' inner ends) turned about z and lifted; the outer loop still."""
    mesh = strip()
    net = spider_net(mesh, surface=bump)
    X = net.rest_positions
    inner = np.linalg.norm(X[:, :2], axis=1) < 0.45
    c, s = np.cos(0.35), np.sin(0.35)
    C = X.copy()
    C[inner, :2] = X[inner, :2] @ np.array([[c, -s], [s, c]]).T
    C[inner, 2] += 0.1
    return mesh, net, C


def test_a_local_pose_does_not_drift_beyond_the_net(twisted):
    mesh, net, C = twisted
    far = mesh.points[:, 1] > 3.0
    moved = {}
    for reach in (None, REACH):
        mover = ProfileMover(mesh, net, reach=reach)
        moved[reach] = np.linalg.norm(mover.deform(C) - mesh.points, axis=1)[far].max()
    sample_move = np.linalg.norm(mover.binding.S @ (C - net.rest_positions), axis=1).max()
    # Without a far field the strip swings by more than the pose moves anything;
    # with it, the far end moves less than the net does.
    assert moved[None] > 5 * sample_move
    assert moved[REACH] < 0.5 * sample_move


def test_far_field_keeps_rest_and_similarity_exact(twisted):
    mesh, net, _ = twisted
    mover = ProfileMover(mesh, net)
    d = mesh.bounding_box_diagonal()
    assert np.abs(mover.deform(net.rest_positions) - mesh.points).max() <= 1e-12 * d
    A, t = random_similarity(seed=7, scale=0.6)
    assert np.abs(mover.deform(net.rest_positions @ A.T + t) - (mesh.points @ A.T + t)).max() <= 1e-9 * d


def test_similarity_is_fitted_with_or_without_a_far_field(twisted):
    mesh, net, _ = twisted
    A, t = random_similarity(seed=5, scale=1.3)
    posed = net.rest_positions @ A.T + t
    for reach in (REACH, None):
        F, c_rest, c_posed = ProfileMover(mesh, net, reach=reach).similarity(posed)
        assert np.abs(F - A).max() < 1e-9, reach
        assert np.abs(c_posed - (c_rest @ A.T + t)).max() < 1e-9, reach


def test_a_reach_beyond_the_mesh_is_the_mover_alone(twisted):
    mesh, net, C = twisted
    # (As matrices: log rotations are taken relative to the fit, whose
    # weights come from the far field.)
    plain = ProfileMover(mesh, net, reach=None, rotations="matrix").deform(C)
    wide = ProfileMover(mesh, net, reach=(1e6, 2e6), rotations="matrix").deform(C)
    assert np.abs(wide - plain).max() <= 1e-10 * mesh.bounding_box_diagonal()


def test_similarity_fit_is_exact_and_ignores_a_moved_minority():
    rng = np.random.default_rng(4)
    Y = rng.normal(size=(200, 3))
    A, t = random_similarity(seed=2, scale=1.4)
    got, cr, cp = similarity_fit(Y, Y @ A.T + t)
    assert np.abs(got - A).max() < 1e-12
    assert np.abs(((Y - cr) @ got.T + cp) - (Y @ A.T + t)).max() < 1e-12
    X = Y.copy()
    X[:60] += rng.normal(size=(60, 3))                                   # 30 % moved
    near, _, _ = similarity_fit(Y, X)
    plain, _, _ = similarity_fit(Y, X, iterations=1)
    assert np.abs(near - np.eye(3)).max() < 0.3 * np.abs(plain - np.eye(3)).max()
    # Weights: a fit to the still points alone.
    w = np.r_[np.zeros(60), np.ones(140)]
    only, _, _ = similarity_fit(Y, X, w, iterations=1)
    assert np.abs(only - np.eye(3)).max() < 1e-12


def test_reach_weights_fade_smoothly():
    d = np.linspace(0, 2, 201)
    w = reach_weights(d, 0.5, 1.5)
    assert (w[d <= 0.5] == 1).all() and (w[d >= 1.5] == 0).all()
    assert (np.diff(w) <= 0).all() and abs(w[100] - 0.5) < 1e-12


@pytest.mark.parametrize("bad", [(0.7, 0.3), (-1, 1), (0.3,), "near", (0.1, np.inf)])
def test_bad_reach_is_refused(twisted, bad):
    mesh, net, _ = twisted
    with pytest.raises(CurvenetError, match="reach"):
        ProfileMover(mesh, net, reach=bad)


def test_node_keeps_the_reach_and_old_files_load_without_far_field(twisted, tmp_path):
    mesh, net, C = twisted
    g = Graph()
    g.add(ProfileMoverNode(ProfileMover(mesh, net, reach=(0.2, 0.6))), "mover")
    data = g.nodes["mover"].to_json({})
    back = ProfileMoverNode.from_json(data, {}, {"mesh": mesh}).mover
    assert back.reach == (0.2, 0.6)
    old = {k: v for k, v in data.items() if k != "reach"}
    assert ProfileMoverNode.from_json(old, {}, {"mesh": mesh}).mover.reach is None


def test_residual_form_does_not_drift_and_keeps_similarity_exact(twisted):
    mesh, net, C = twisted
    mover = ProfileMover(mesh, net, form="residual")
    far = mesh.points[:, 1] > 3.0
    sample_move = np.linalg.norm(mover.binding.S @ (C - net.rest_positions), axis=1).max()
    assert np.linalg.norm(mover.deform(C) - mesh.points, axis=1)[far].max() < 0.5 * sample_move
    d = mesh.bounding_box_diagonal()
    assert np.abs(mover.deform(net.rest_positions) - mesh.points).max() <= 1e-12 * d
    A, t = random_similarity(seed=8, scale=1.2)
    assert np.abs(mover.deform(net.rest_positions @ A.T + t) - (mesh.points @ A.T + t)).max() <= 1e-9 * d
    data = ProfileMoverNode(mover).to_json({})
    assert ProfileMoverNode.from_json(data, {}, {"mesh": mesh}).mover.form == "residual"
    with pytest.raises(CurvenetError, match="form"):
        ProfileMover(mesh, net, form="cut-cell")
