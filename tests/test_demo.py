"""`facerig demo` as the README runs it: ICT-FaceKit's head, shipped in the package.

One run (a subprocess, as a user would) is checked for its files, its USD
and, by pixel statistics, its pictures: the face fills them, an open mouth's
inside is darker than the lips, and a smile changes the picture at the mouth
corners.
"""

import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo_ict")
    r = subprocess.run([sys.executable, "-m", "facerig", "demo", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return out, r


@pytest.fixture(scope="module")
def rig(demo):
    from rigs.face import load
    return load(demo[0] / "face.rig.json")


def luminance(rgb):
    return rgb[..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def window(img, xy, r=3):
    x, y = int(round(xy[0])), int(round(xy[1]))
    return img[max(y - r, 0):y + r + 1, max(x - r, 0):x + r + 1]


def test_demo_rigs_the_shipped_ict_head(demo, rig):
    out, r = demo
    from rigs import ict_head
    head = ict_head()
    assert "ICT-FaceKit" in r.stderr and "[5/5]" in r.stderr
    assert rig.mesh.n_points == head.mesh.n_points == 26719
    assert np.array_equal(rig.mesh.face_indices, head.mesh.face_indices)
    for f in ["expressions.usda", "face.rig.json", "expressions.png", "maps.png", "closeup_smile.png",
              "closeup_ah.png"] + [f"{n}.obj" for n in rig.expressions] + [f"map_{m}.png" for m in
                                                                           ("u", "v", "radial", "depth")]:
        assert (out / f).stat().st_size > 1000, f


def test_demo_usd_passes_the_validators(demo, rig):
    from pxr import Usd, UsdGeom

    from facerig.usd import check_compliance
    out, _ = demo
    assert check_compliance(out / "expressions.usda") == []
    stage = Usd.Stage.Open(str(out / "expressions.usda"))
    mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh"))
    assert len(mesh.GetPointsAttr().GetTimeSamples()) == len(rig.expressions)
    assert len(mesh.GetPointsAttr().Get(1)) == 26719


def test_contact_sheet_is_filled_by_faces(demo):
    img = imread(demo[0] / "expressions.png")[..., :3]
    # Rows of rest + expression pairs; everything not title strip is mostly face.
    not_white = (img < 0.97).any(axis=-1)
    assert not_white.mean() > 0.6
    # Skin-coloured (red above blue) over most of it.
    skin = (img[..., 0] > img[..., 2] + 0.1)
    assert skin.mean() > 0.5


def closeup(demo, rig, name):
    from facerig.io import read_mesh
    from facerig.plot import closeup_camera
    img = imread(demo[0] / f"closeup_{name}.png")[..., :3]
    size = img.shape[1] // 2
    assert img.shape[0] == 2 * size           # rows: front, three-quarter; columns: rest, pose
    cam = closeup_camera(rig.mesh, rig.mouth_region(), "front", size, size)
    pose = read_mesh(demo[0] / f"{name}.obj").points
    return img, size, cam, pose


def test_closeup_mouth_inside_darker_than_lips(demo, rig):
    img, size, cam, ah = closeup(demo, rig, "ah")
    front = img[:size, size:]
    # The close-up is all face.
    assert (front < 0.97).any(axis=-1).mean() > 0.98
    lv = rig.metadata["landmark_vertices"]
    up, lo = ah[lv["upper_lip_center"]], ah[lv["lower_lip_center"]]
    top, bottom = ah[lv["upper_lip_top"]], ah[lv["lower_lip_bottom"]]
    xy, _ = cam.project(np.array([(up + lo) / 2, (up + top) / 2, (lo + bottom) / 2]))
    lum = luminance(front)
    inside = window(lum, xy[0]).mean()
    upper_lip, lower_lip = window(lum, xy[1]).mean(), window(lum, xy[2]).mean()
    assert inside < 0.5 * min(upper_lip, lower_lip), (inside, upper_lip, lower_lip)
    # The open mouth is dark where the rest mouth is lips.
    assert inside < 0.5 * window(luminance(img[:size, :size]), xy[0]).mean()


def test_closeup_smile_differs_from_rest_at_the_corners(demo, rig):
    img, size, cam, smile = closeup(demo, rig, "smile")
    rest, posed = img[:size, :size], img[:size, size:]
    lv = rig.metadata["landmark_vertices"]
    P = rig.mesh.points
    corners, _ = cam.project(P[[lv["mouth_corner_l"], lv["mouth_corner_r"]]])
    r = size // 20
    diff = np.abs(rest - posed).mean(axis=-1)
    for c in corners:
        assert window(diff, c, r).mean() > 0.04
    # The corners moved in the picture the way the rig moved them.
    moved, _ = cam.project(smile[[lv["mouth_corner_l"], lv["mouth_corner_r"]]])
    assert np.linalg.norm(moved - corners, axis=1).min() > 2.0
    # Far from the mouth (the top border, under the nose) it changes much less.
    assert diff[: size // 12].mean() < 0.5 * min(window(diff, c, r).mean() for c in corners)


def test_points_belong_to_the_builtin_face(tmp_path):
    out = tmp_path / "never"
    r = subprocess.run([sys.executable, "-m", "facerig", "demo", "--face", "ict", "--points", "900",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and not out.exists()
    assert r.stderr.strip().count("\n") == 0 and "--face builtin" in r.stderr and "Traceback" not in r.stderr


def test_ict_head_is_the_original_obj_with_its_groups():
    from rigs.ict import LICENSE, ict_head, ict_obj_bytes
    data = ict_obj_bytes()
    assert b"Permission is hereby granted" in data[:3000]
    assert "Permission is hereby granted" in LICENSE.read_text()
    head = ict_head()
    groups = head.mesh.surface.face_sets["material"]
    names, fm = groups.names, groups.index
    assert names[:3] == ("M_Face", "M_BackHead", "M_GumsTongue") and len(names) == 12
    assert len(fm) == head.mesh.n_faces and data.count(b"\nusemtl ") == 12 and (fm >= 0).all()
    # Teeth faces are where the teeth are: inside the mouth, behind the lips.
    teeth = np.repeat(fm == names.index("M_Teeth"), head.mesh.face_counts)
    y = head.mesh.points[head.mesh.face_indices[teeth], 1]
    assert -6.5 < y.min() and y.max() < 0.0
    assert set(head.landmarks) >= {"mouth_corner_l", "mouth_corner_r", "chin", "nose_tip"}


def test_shipped_head_matches_the_asset_byte_for_byte():
    from tests.conftest import asset

    from rigs.ict import LANDMARKS, ict_obj_bytes
    assert ict_obj_bytes() == asset("ict_facekit", "generic_neutral_mesh.obj").read_bytes()
    import json
    shipped = json.loads(LANDMARKS.read_text())["landmarks"]
    assert shipped == json.loads(asset("ict_facekit", "landmarks.json").read_text())["landmarks"]
