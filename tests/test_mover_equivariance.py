"""Profile Mover: a rotated (or scaled, moved) net moves the mesh rigidly, on any net.

The nets here have what the spider nets of test_profile_mover.py lack:
isolated curves (no intersection: their frames cannot come from corners) and
the face rig's own net, which has one where the face has a mouth bag (ICT,
the default face).
"""

import numpy as np
import pytest

from deformers.profile_mover import ProfileMover
from facerig.curvenet import Curvenet
from rigs import default_face, default_landmarks
from rigs.face import build
from tests.test_profile_mover import height, mirror_grid, random_similarity, spider_net


def turn_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rigid_error(mover, A, t):
    """Largest distance from the mesh the net's similarity (A, t) should give,
    over the reached points, in bounding-box diagonals."""
    mesh = mover.mesh
    out = mover.deform(mover.rest_controls @ A.T + t)
    reached = ~mover.binding.held
    want = mover.rest_points @ A.T + t
    return np.abs(out[reached] - want[reached]).max() / mesh.bounding_box_diagonal()


def similarities(centre):
    """0.4 rad about y through the centre (the issue's), and a general similarity."""
    A, t = random_similarity(seed=11, scale=1.3)
    R = turn_y(0.4)
    return [(R, centre - R @ centre), (A, t)]


@pytest.fixture(scope="module", params=["default_face", "ict", "mediapipe", "makehuman"])
def rig_mover(request):
    from tests.conftest import asset
    if request.param == "default_face":
        mesh = default_face(3000)
        rig = build(mesh, default_landmarks(mesh), contact=False, untangle=False)
    else:
        folder, fixture = {"ict": ("ict_facekit", "ict_mesh"),
                           "mediapipe": ("mediapipe_canonical", "mediapipe_mesh"),
                           "makehuman": ("makehuman_base", "makehuman_head")}[request.param]
        rig = build(request.getfixturevalue(fixture), asset(folder, "landmarks.json"),
                    contact=False, untangle=False)
    return rig.graph.nodes["mover"].mover


def test_face_rig_net_turned_with_the_head_moves_it_rigidly(rig_mover):
    centre = rig_mover.rest_points.mean(axis=0)
    for A, t in similarities(centre):
        assert rigid_error(rig_mover, A, t) <= 1e-9


def _grid_with(curves):
    mesh, _ = mirror_grid(k=8, ny=12)
    net = spider_net(mesh, radii=(0.2, 0.4))
    for pts in curves:
        P = np.asarray(pts, dtype=float)
        ids = net.add_points(positions=np.c_[P, height(P[:, 0], P[:, 1]) + 0.01])
        net.add_curve(ids)
    return mesh, net


def test_isolated_open_curves_turn_with_the_net():
    """A bent isolated curve (its own fit fixes the rotation) and a straight one
    (the roll about it comes from the rest of the net)."""
    mesh, net = _grid_with([[[-0.8, 0.55], [-0.5, 0.75], [-0.2, 0.6]],             # bent brow
                            [[0.3, -0.8], [0.55, -0.8], [0.8, -0.8]]])              # straight
    mover = ProfileMover(mesh, net)
    assert len(mover._frames.iso) > 0 and len(mover._frames.framed) > 0
    d = np.array([1.0, 0.0, 0.0])                                                   # the straight curve's axis
    K = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
    about_line = np.eye(3) + np.sin(0.7) * K + (1 - np.cos(0.7)) * K @ K
    for A, t in similarities(np.zeros(3)) + [(about_line, np.zeros(3))]:
        assert rigid_error(mover, A, t) <= 1e-9
    assert np.abs(mover.deform(net.rest_positions) - mesh.points).max() <= 1e-12 * mesh.bounding_box_diagonal()


def test_a_lone_isolated_curve_turns_the_mesh():
    mesh, _ = mirror_grid(k=8, ny=12)
    net = Curvenet(mesh)
    x = np.array([-0.6, -0.2, 0.2, 0.6])
    ids = net.add_points(positions=np.c_[x, 0.3 * x * x, height(x, 0.3 * x * x) + 0.01])
    net.add_curve(ids, name="brow")
    mover = ProfileMover(mesh, net)
    assert len(mover._frames.iso) == mover._frames.M
    for A, t in similarities(np.zeros(3)):
        assert rigid_error(mover, A, t) <= 1e-9


def test_a_net_of_one_closed_loop_turns_the_mesh():
    mesh, _ = mirror_grid(k=8, ny=12)
    net = Curvenet(mesh)
    a = np.linspace(0, 2 * np.pi, 10, endpoint=False)
    x, y = 0.5 * np.cos(a), 0.4 * np.sin(a)
    net.add_curve(net.add_points(positions=np.c_[x, y, height(x, y) + 0.01]), closed=True, name="loop")
    mover = ProfileMover(mesh, net)
    assert len(mover._frames.iso) == mover._frames.M
    for A, t in similarities(np.zeros(3)):
        assert rigid_error(mover, A, t) <= 1e-9
    assert np.abs(mover.deform(net.rest_positions) - mesh.points).max() <= 1e-12 * mesh.bounding_box_diagonal()
