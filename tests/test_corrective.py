"""Curvenet correctives: keyed net offsets in the posed net's local frames, blended by a control."""

import numpy as np
import pytest

from facerig.errors import RigError
from facerig.rig import moved_error
from rigs import default_face, default_landmarks
from rigs.face import build, load
from rigs.face.corrective import NetFrames, key_weights


@pytest.fixture(scope="module")
def face():
    mesh = default_face(2000)
    return build(mesh, default_landmarks(mesh), contact=False, untangle=False)


def _sculpt(rig):
    """A made-up 'sculpt': the rig's own smile with the lips pushed forward and up."""
    P = rig.pose(smile_l=1.0).copy()
    q = rig.frame.to_local(rig.mesh.points)
    bump = np.exp(-(q[:, 0] ** 2 + q[:, 1] ** 2) / rig.frame.half_width ** 2)
    return P + 0.2 * rig.frame.half_width * bump[:, None] * (rig.frame.z + 0.5 * rig.frame.y)


def test_ict_smile_corrective_puts_the_net_on_the_sculpt(ict_mesh):
    from deformers.profile_mover import ProfileMover
    from facerig.io import read_mesh
    from tests.conftest import asset
    rig = build(ict_mesh, asset("ict_facekit", "landmarks.json"))
    sculpt = read_mesh(asset("ict_facekit", "mouthSmile_L.obj")).points
    skin = rig.mesh.components == rig.mesh.components[rig.metadata["seam_upper"][0]]
    before = moved_error(rig.pose(smile_l=1.0), sculpt, rig.mesh.points, skin)
    rig.add_corrective("smile_l", sculpt, 1.0)
    posed = rig.pose(smile_l=1.0)
    target = rig.curvenet.points_on(sculpt)
    assert abs(rig.net_points() - target).max() <= 1e-12 * rig.frame.half_width
    # The surface is the Profile Mover's reconstruction of the sculpt from its net.
    used = rig.graph.nodes["mover"].mover
    reconstruction = ProfileMover(rig.mesh, rig.curvenet, binding=rig.binding, reach=used.reach,
                                  rotations=used.rotations, form=used.form).deform(target)
    mover = rig.graph.get("mover.points")
    assert abs(mover - reconstruction).max() <= 1e-9 * rig.frame.half_width
    e_mover = moved_error(reconstruction, sculpt, rig.mesh.points, skin)
    assert moved_error(mover, sculpt, rig.mesh.points, skin) == pytest.approx(e_mover, rel=1e-9)
    # The rig's output adds the gate (it holds the head beyond the anchor loop, where ICT's smile
    # still moves the cheek) and the clean-up nodes: within a tenth of the reconstruction's error,
    # and well below the bare control's.
    after = moved_error(posed, sculpt, rig.mesh.points, skin)
    assert after <= 1.1 * e_mover and after < 0.8 * before
    # At rest the corrective does nothing.
    assert abs(rig.pose() - rig.mesh.points).max() <= 1e-9 * rig.mesh.bounding_box_diagonal()


def test_blend_is_zero_at_default_and_linear_between_keys(face):
    sculpt = _sculpt(face)
    face.pose(smile_l=0.5)
    bare_half = np.array(face.net_points())
    face.add_corrective("smile_l", sculpt, 1.0)
    assert np.array_equal(face.pose(), face.mesh.points) or \
        abs(face.pose() - face.mesh.points).max() < 1e-12
    face.pose(smile_l=1.0)
    assert abs(face.net_points() - face.curvenet.points_on(sculpt)).max() < 1e-12
    face.pose(smile_l=0.5)
    half = face.net_points() - bare_half
    node = face.graph.nodes["corrective"]
    R = node.frames.rotations(bare_half)
    full = face.frame.half_width * np.einsum("pij,pj->pi", R, node.keys["smile_l"][0][1] @ node.axes)
    assert abs(half - 0.5 * full).max() < 1e-12
    # Another control leaves it alone; a second key replaces, not adds.
    face.pose(smile_r=1.0)
    assert np.array_equal(face.net_points(), face.graph.get("poser.control_points"))
    assert face.correctives == {"smile_l": [1.0]}
    face.add_corrective("smile_l", sculpt, 1.0)
    assert face.correctives == {"smile_l": [1.0]}


def test_key_weights_hold_beyond_and_interpolate_inbetweens():
    keys = np.array([-1.0, 0.5, 1.0])
    assert key_weights(0.0, keys, 0.0).tolist() == [0.0, 0.0, 0.0]
    assert key_weights(-0.5, keys, 0.0).tolist() == [0.5, 0.0, 0.0]
    assert key_weights(0.75, keys, 0.0).tolist() == [0.0, 0.5, 0.5]
    assert key_weights(2.0, keys, 0.0).tolist() == [0.0, 0.0, 1.0]


def test_frames_follow_a_rigid_motion_of_the_net(face):
    frames = NetFrames(face.curvenet.rest_positions)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    got = frames.rotations(face.curvenet.rest_positions @ R.T + [3.0, -1.0, 2.0])
    assert abs(got - R).max() < 1e-12
    assert abs(frames.rotations(face.curvenet.rest_positions) - np.eye(3)).max() < 1e-12


def test_correctives_saved_and_transferred(face, tmp_path):
    sculpt = _sculpt(face)
    face.add_corrective("smile_l", sculpt, 1.0)
    path = tmp_path / "c.rig.json"
    face.save(path)
    back = load(path)
    assert back.correctives == {"smile_l": [1.0]}
    for v in (0.3, 1.0):
        assert np.array_equal(back.pose(smile_l=v), face.pose(smile_l=v))
    # Offsets live in the posed net's frames: a turned, moved head carries them turned.
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    turned = face.transfer(face.mesh.points @ R.T + [1.0, 2.0, 0.0])
    assert turned.correctives == {"smile_l": [1.0]}
    turned.pose(smile_l=1.0)
    face.pose(smile_l=1.0)
    want = face.net_points() @ R.T + [1.0, 2.0, 0.0]
    assert abs(turned.net_points() - want).max() < 1e-6 * face.frame.half_width


def test_bad_corrective_input(face):
    with pytest.raises(RigError, match="smile_x"):
        face.add_corrective("smile_x", face.mesh.points)
    with pytest.raises(RigError, match="default"):
        face.add_corrective("smile_l", face.mesh.points, 0.0)
    with pytest.raises(RigError, match="outside"):
        face.add_corrective("smile_l", face.mesh.points, 2.0)
    with pytest.raises(RigError, match="sculpt"):
        face.add_corrective("smile_l", face.mesh.points[:-1])


def test_corrective_survives_a_structural_edit(face):
    sculpt = _sculpt(face)
    face.add_corrective("smile_l", sculpt, 1.0)
    face.pose(smile_l=1.0)
    before = np.array(face.net_points())
    spoke = face.curvenet.curve("spoke0").points
    with face.edit() as net:
        new = net.insert_point("spoke0", 1, position=net.rest_positions[spoke[:2]].mean(0))
    face.pose(smile_l=1.0)
    after = face.net_points()
    assert after.shape[0] == before.shape[0] + 1 and np.isfinite(after).all()
    assert new == len(before)
    # Every old point keeps its corrected pose, up to how its frame changed with a new neighbour.
    assert np.linalg.norm(np.delete(after, new, axis=0) - before, axis=1).max() < 0.05 * face.frame.half_width
