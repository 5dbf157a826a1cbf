"""ARKit names: both spellings, the blend, and that every name drives real controls."""

import pytest

from facerig.errors import RigError
from rigs.face import CONTROLS
from rigs.face.arkit import ARKIT, ARKIT_SHAPES, arkit_controls, canonical_name


def test_live_link_and_arkit_spellings_agree():
    for shape in ARKIT_SHAPES:
        live = shape[0].upper() + shape[1:]
        live = live.replace("_L", "Left").replace("_R", "Right")
        assert canonical_name(live) == shape
        assert canonical_name(shape) == shape
        assert canonical_name(shape.upper()) == shape
    assert canonical_name("JawLeft") == "jawLeft" and canonical_name("MouthRight") == "mouthRight"
    assert canonical_name("EyeBlinkLeft") is None and canonical_name("HeadYaw") is None


def test_table_names_real_controls_in_range():
    by_name = {c.name: c for c in CONTROLS}
    for shape, values in ARKIT.items():
        assert shape in ARKIT_SHAPES
        for control, v in values.items():
            assert control in by_name, (shape, control)
            assert by_name[control].min <= v <= by_name[control].max


def test_blend_is_linear_and_clipped():
    got = arkit_controls({"jawLeft": 0.25, "jawRight": 0.75, "MouthSmileLeft": 0.5})
    assert got == pytest.approx({"jaw_side": -0.5, "smile_l": 0.5})
    got = arkit_controls({"jawOpen": 3.0}, ranges={"jaw_open": (0.0, 1.0)})
    assert got == {"jaw_open": 1.0}


def test_bad_weight_names_the_shape():
    with pytest.raises(RigError, match="JawOpen"):
        arkit_controls({"JawOpen": "wide"})
    with pytest.raises(RigError, match="not finite"):
        arkit_controls({"JawOpen": float("nan")})


def test_every_shape_has_controls():
    assert set(ARKIT) == set(ARKIT_SHAPES)
    for shape in ("mouthClose", "mouthDimple_L", "mouthRollLower", "mouthRollUpper", "mouthShrugLower",
                  "mouthShrugUpper", "mouthPress_L", "mouthPress_R"):
        assert ARKIT[shape] and "lip_press" not in ARKIT[shape], shape
    # _L is the character's left (+x), as ICT's mouthSmile_L.
    assert ARKIT["mouthSmile_L"] == {"smile_l": 1.0} and ARKIT["jawLeft"] == {"jaw_side": 1.0}


@pytest.fixture(scope="module")
def face():
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(2500)
    return build(mesh, default_landmarks(mesh))


def test_every_shape_is_a_named_expression_that_poses_the_mouth(face):
    import numpy as np
    from tests.conftest import self_intersecting_faces
    m = face.mesh
    assert set(face.arkit_expressions) == set(ARKIT_SHAPES)
    assert not set(face.arkit_expressions) & set(face.expressions)
    skin = m.face_components == m.components[face.metadata["seam_upper"][0]]
    rest = self_intersecting_faces(m, faces=skin)
    above = face.frame.to_local(m.points)[:, 1] > face.frame.nose
    bad = {}
    for shape in ARKIT_SHAPES:
        P = face.pose_expression(shape)
        d = np.linalg.norm(P - m.points, axis=1)
        assert np.isfinite(P).all() and d.max() > 0.05 * face.frame.half_width, shape
        assert d[above].max() < 0.01 * d.max(), shape
        new = self_intersecting_faces(m, P, faces=skin) & ~rest
        if new.any():
            bad[shape] = int(new.sum())
    assert not bad, f"new self-intersecting skin faces: {bad}"
    live = shape[0].upper() + shape[1:]
    assert np.array_equal(face.pose_expression(live), face.pose_expression(shape))
    with pytest.raises(RigError, match="ARKit shape"):
        face.pose_expression("mouthSmile")


def test_sides_mirror_and_blend(face):
    import numpy as np
    P = face.mesh.points
    from scipy.spatial import cKDTree
    d, partner = cKDTree(P).query(P * [-1.0, 1.0, 1.0])
    assert d.max() < 1e-9
    for left, right in (("mouthDimple_L", "mouthDimple_R"), ("mouthPress_L", "mouthPress_R"),
                        ("mouthSmile_L", "mouthSmile_R")):
        dl = face.pose_expression(left) - P
        dr = face.pose_expression(right) - P
        assert np.linalg.norm(dl[partner] * [-1, 1, 1] - dr, axis=1).max() <= 0.02 * np.linalg.norm(dl, axis=1).max()
        # The left shape moves the character's left (+x) side more.
        n = np.linalg.norm(dl, axis=1)
        assert n[P[:, 0] > 0].sum() > 1.5 * n[P[:, 0] < 0].sum(), left
    both = face.pose_arkit({"mouthPress_L": 1.0, "MouthPressRight": 1.0, "EyeBlinkLeft": 1.0})
    assert np.allclose(both, face.pose(lip_press=1.0), atol=1e-9 * face.mesh.bounding_box_diagonal())
