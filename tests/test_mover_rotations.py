"""Profile Mover rotations: interpolated as rotation vectors and stretches, they do not shrink."""

import numpy as np
import pytest

from benchmarks.profile_mover import flat_strip, fold, fold_net
from deformers.frame_kernels import compose_rotation_stretch, rotation_stretch
from deformers.profile_mover import ProfileMover
from tests.test_profile_mover import random_similarity


@pytest.fixture(scope="module")
def folded():
    """Two bowed curves across a strip, the far one turned 90° by a fold between them."""
    mesh = flat_strip()
    net = fold_net(mesh)
    return mesh, net, fold(net.rest_positions)


def test_a_fold_between_two_curves_does_not_shrink_the_gradients(folded):
    mesh, net, C = folded
    cen = np.add.reduceat(mesh.points[mesh.face_indices], mesh.face_offsets[:-1]) / 4
    between = (cen[:, 0] > 0.5) & (cen[:, 0] < 3.5)
    det = {}
    area = {}
    a0 = np.linalg.norm(mesh.face_vector_areas(), axis=1)
    for mode in ("matrix", "log"):
        mover = ProfileMover(mesh, net, rotations=mode, reach=None)
        det[mode] = np.linalg.det(mover.face_gradients(C)[between])
        area[mode] = np.linalg.norm(mesh.with_points(mover.deform(C)).face_vector_areas(), axis=1)[between] / a0[between]
    # Averaged as matrices, I and a quarter turn give a matrix of determinant 1/2.
    assert det["matrix"].min() < 0.75
    assert np.abs(det["log"] - 1).max() < 1e-9
    assert area["log"].min() > area["matrix"].min() + 0.03


def test_rotation_stretch_round_trip_and_half_turns():
    rng = np.random.default_rng(0)
    F = np.eye(3) + 0.4 * rng.normal(size=(200, 3, 3))
    F = F[np.linalg.det(F) > 0.05]
    # Rotations near a half turn, where the log map's axis comes from R's symmetric part.
    axes = rng.normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    th = np.pi - 10.0 ** rng.uniform(-9, -1, 20)
    K = np.cross(np.eye(3)[None], axes[:, None, :])
    R = np.eye(3) + np.sin(th)[:, None, None] * K + (1 - np.cos(th))[:, None, None] * K @ K
    F = np.concatenate([F, R @ np.diag([1.2, 0.9, 1.0])])
    G = np.ascontiguousarray((F - np.eye(3)).transpose(0, 2, 1)).reshape(-1, 9)
    A, _ = random_similarity(seed=1, scale=1.3)
    H = rotation_stretch(G, A)
    assert np.abs(compose_rotation_stretch(H, np.ones(len(H)), A) - G).max() < 1e-9
    assert (np.linalg.norm(H[:, :3], axis=1) <= np.pi + 1e-12).all()
    # Zero relative to the fit: F = A gives rows of zeros.
    Ga = np.ascontiguousarray((A - np.eye(3)).T).reshape(1, 9)
    assert np.abs(rotation_stretch(Ga, A)).max() < 1e-12
    # Fading to 0 gives the fit's A.
    assert np.abs(compose_rotation_stretch(H, np.zeros(len(H)), A) - Ga).max() < 1e-12


def test_log_rotations_keep_rest_and_similarity_exact(folded):
    mesh, net, _ = folded
    mover = ProfileMover(mesh, net, rotations="log")
    d = mesh.bounding_box_diagonal()
    assert np.abs(mover.deform(net.rest_positions) - mesh.points).max() <= 1e-12 * d
    A, t = random_similarity(seed=9, scale=1.1)
    assert np.abs(mover.deform(net.rest_positions @ A.T + t) - (mesh.points @ A.T + t)).max() <= 1e-9 * d
