"""Rig files edited by hand or by an attacker: every case is a one-line FormatError
naming the file (and the field), quickly, never a traceback, a hang or exhausted memory."""

from __future__ import annotations

import io
import json
import os
import shutil
import time
import zipfile

import numpy as np
import pytest

from facerig.cli import main as cli_main
from facerig.errors import FormatError, RigError


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(1500)
    path = tmp_path_factory.mktemp("rig") / "face.rig.json"
    build(mesh, default_landmarks(mesh)).save(path)
    return path


def copy_rig(rig_file, tmp_path, edit=None, name="face.rig.json"):
    """A copy of the rig whose JSON ``edit(doc)`` changed (edit may return a new doc)."""
    path = tmp_path / name
    shutil.copy(str(rig_file) + ".npz", str(path) + ".npz")
    doc = json.loads(rig_file.read_text())
    if edit is not None:
        doc = edit(doc) or doc
    path.write_text(json.dumps(doc))
    return path


def node(doc, name):
    return next(n for n in doc["graph"]["nodes"] if n["name"] == name)


def edit_npz(path, changes):
    """Rewrite the sidecar with arrays replaced or added: name -> array, or raw .npy bytes."""
    sidecar = str(path) + ".npz"
    with np.load(sidecar) as z:
        arrays = {k: z[k] for k in z.files}
    with zipfile.ZipFile(sidecar, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in {**arrays, **changes}.items():
            if isinstance(v, bytes):
                z.writestr(k + ".npy", v)
            else:
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(v), allow_pickle=False)
                z.writestr(k + ".npy", buf.getvalue())


def npy_header_only(shape, dtype="<f8") -> bytes:
    """An .npy that declares `shape` but holds no data."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def refused(path, match, seconds=20.0):
    from rigs.face import load
    t0 = time.perf_counter()
    with pytest.raises(FormatError, match=match) as e:
        load(path)
    assert time.perf_counter() - t0 < seconds
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    return str(e.value)


# -- item 2: parameters bounded, arrays checked before reading ---------------


def test_face_rig_density_huge_is_refused_quickly(rig_file, tmp_path):
    p = copy_rig(rig_file, tmp_path, lambda d: d["face_rig"].update(density=1e6))
    refused(p, r"density must be a number in \(0, 1000")


def test_mover_density_huge_is_refused_quickly(rig_file, tmp_path):
    p = copy_rig(rig_file, tmp_path, lambda d: node(d, "mover")["data"].update(density=1e5))
    refused(p, "ProfileMoverNode.*density must be")


@pytest.mark.parametrize("field, value", [("rings", 10**9), ("iterations", 10**9), ("patience", 10**12)])
def test_untangle_counts_huge_are_refused(rig_file, tmp_path, field, value):
    p = copy_rig(rig_file, tmp_path, lambda d: node(d, "untangle")["data"].update({field: value}))
    refused(p, f"UntangleNode.*{field} must be an integer from 1 to")


@pytest.mark.parametrize("field, value", [("rings", 10**9), ("iterations", 10**9)])
def test_contact_counts_huge_are_refused(rig_file, tmp_path, field, value):
    p = copy_rig(rig_file, tmp_path, lambda d: node(d, "contact")["data"].update({field: value}))
    refused(p, f"LipContactNode.*{field} must be an integer from")


def test_unused_huge_array_is_never_read(rig_file, tmp_path):
    from rigs.face import load
    p = copy_rig(rig_file, tmp_path)
    # 6 GiB of zeros, deflated to a few MB, stands in here as a header declaring 8 TB.
    edit_npz(p, {"junk": npy_header_only((10**12,))})
    rig = load(p)
    assert np.abs(rig.pose(jaw_open=1.0) - rig.mesh.points).max() > 0


def test_used_array_declaring_huge_shape_is_refused_before_reading(rig_file, tmp_path):
    p = copy_rig(rig_file, tmp_path)
    edit_npz(p, {"nodes/out/held_jaw": npy_header_only((10**12,))})
    refused(p, r"held_jaw'.*declares shape \(1000000000000,\).*more than")


def test_array_whose_data_disagrees_with_its_header_is_refused(rig_file, tmp_path):
    p = copy_rig(rig_file, tmp_path)
    edit_npz(p, {"nodes/out/held_jaw": npy_header_only((5,)) + b"\0" * 8})
    refused(p, r"held_jaw'.*declares shape \(5,\) but holds 8 bytes")


def test_structured_dtype_is_refused(rig_file, tmp_path):
    p = copy_rig(rig_file, tmp_path)
    with np.load(str(p) + ".npz") as z:
        n = len(z["rest_points"])
    edit_npz(p, {"rest_points": np.zeros(n, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])})
    refused(p, r"'rest_points'.*not plain numbers")


@pytest.mark.parametrize("target", ["/dev/zero", "fifo", "dir"])
def test_cli_refuses_what_is_not_a_regular_file(capsys, tmp_path, target):
    if target == "fifo":
        target = str(tmp_path / "pipe.rig.json")
        os.mkfifo(target)
    elif target == "dir":
        target = str(tmp_path)
    for cmd in (["pose", target, "--out", str(tmp_path / "x.obj")], ["info", target]):
        assert cli_main(cmd) == 1
        err = capsys.readouterr().err
        assert err.startswith("facerig: error: ") and "not a regular file" in err and err.count("\n") == 1


def test_files_larger_than_the_limit_are_refused_before_reading(rig_file, tmp_path, monkeypatch):
    import facerig.io
    p = copy_rig(rig_file, tmp_path)
    monkeypatch.setattr(facerig.io, "MAX_JSON_BYTES", 1000)
    refused(p, "bytes, more than the 1000 bytes facerig reads")


# -- item 3: malformed fields are FormatErrors, not tracebacks ----------------


def _set(path, value):
    def edit(d):
        *keys, last = path
        for k in keys:
            d = (next(n for n in d if n["name"] == k[1:]) if isinstance(k, str) and k.startswith("@")
                 else d[k])
        d[last] = value
    return edit


@pytest.mark.parametrize("edit, match", [
    (_set(["face_rig"], None), "face_rig"),
    (_set(["face_rig", "kappa"], "abc"), "kappa"),
    (_set(["face_rig", "kappa"], "92.1"), "kappa"),
    (_set(["face_rig", "density"], None), "density"),
    (_set(["face_rig", "kappa"], 10**400), "kappa"),
    (_set(["face_rig", "curvenet"], None), "curvenet"),
    (_set(["metadata"], [1, 2]), "metadata"),
    (_set(["metadata"], None), "metadata"),
    (_set(["controls"], None), "controls"),
    (_set(["controls", 0, "max"], "1"), "max"),
    (_set(["controls", 0, "max"], 10**400), "max"),
    (_set(["expressions"], [1]), "expressions"),
    (_set(["expressions", "smile", "smile_l"], "1"), "smile_l"),
    (_set(["control_inputs"], None), "control_inputs"),
    (_set(["graph"], None), "graph"),
    (_set(["graph", "nodes", 0, "data"], None), "net_maps"),
    (_set(["face_rig", "frame", "extra"], 1.0), "frame.*extra"),
    (lambda d: d["face_rig"]["frame"].pop("chin") and None, "frame.*chin"),
    (_set(["face_rig", "frame", "half_width"], "2"), "half_width"),
    (_set(["face_rig", "frame", "x"], [1, 0]), r"frame.*'x'"),
    (_set(["graph", "nodes", "@poser", "data", "frame", "nose"], None), "MouthPoser.*nose"),
    (_set(["graph", "nodes", "@untangle", "data", "rings"], None), "rings"),
    (_set(["graph", "nodes", "@untangle", "data", "rings"], "2"), "rings"),
    (_set(["graph", "nodes", "@contact", "data", "depth"], "0.5"), "depth"),
    (_set(["graph", "nodes", "@mover", "data", "kappa"], [1]), "ProfileMoverNode"),
    (_set(["graph", "nodes", "@jaw", "data", "open_gain"], None), "JawNode"),
    (_set(["graph", "nodes", "@jaw", "data", "pivot"], [0, 0]), "JawNode"),
    (_set(["version"], None), "version"),
    (_set(["face_rig", "kappa"], 1e-300), r"kappa must be a number in \[1e-09"),
    (_set(["graph", "nodes", "@mover", "data", "kappa"], 1e-300), "ProfileMoverNode.*kappa"),
    (_set(["metadata", "landmark_vertices", "chin"], 10**9), "landmark_vertices.chin"),
    (_set(["metadata", "seam_upper"], [10**9, 0]), "metadata.seam_upper"),
    (_set(["graph", "nodes", "@mover", "data", "cross"], 5), "cross must be one of"),
], ids=lambda x: x if isinstance(x, str) else "")
def test_malformed_fields_are_format_errors(rig_file, tmp_path, edit, match):
    refused(copy_rig(rig_file, tmp_path, edit), match)


def test_version_of_5000_digits(rig_file, tmp_path):
    p = copy_rig(rig_file, tmp_path)
    p.write_text(p.read_text().replace('"version": 1', '"version": ' + "9" * 5000, 1))
    refused(p, "invalid JSON")


def test_deep_json_rig_and_landmarks(rig_file, tmp_path, capsys):
    from rigs.face import read_landmarks
    deep = "[" * 200_000 + "]" * 200_000
    p = tmp_path / "deep.rig.json"
    p.write_text(deep)
    refused(p, "nested too deeply")
    lm = tmp_path / "lm.json"
    lm.write_text('{"landmarks": ' + deep + "}")
    with pytest.raises(FormatError, match="lm.json: invalid JSON .nested too deeply"):
        read_landmarks(lm)


@pytest.mark.parametrize("key, value, match", [
    ("nodes/out/held_jaw", np.zeros(7), r"held_jaw.*shape"),
    ("nodes/out/held_jaw", np.zeros((3, 3)), r"held_jaw.*shape"),
    ("nodes/poser/rest", np.zeros((4, 3)), r"MouthPoser.*rest"),
    ("nodes/poser/rest_world", np.zeros((2, 4)), r"MouthPoser.*rest_world"),
    ("nodes/untangle/faces", np.zeros(3, np.uint8), r"UntangleNode.*faces"),
    ("nodes/contact/flags", np.zeros(3, np.int64), r"LipContactNode.*flags"),
    ("rest_points", np.zeros((5, 2)), r"rest_points|shape"),
    ("mesh_face_indices", np.zeros((5, 2), np.int64), r"face"),
    ("nodes/jaw/rest_local", np.zeros(3), r"JawNode"),
])
def test_arrays_of_the_wrong_shape_are_format_errors(rig_file, tmp_path, key, value, match):
    p = copy_rig(rig_file, tmp_path)
    edit_npz(p, {key: value})
    refused(p, match)


def test_missing_array_is_a_format_error(rig_file, tmp_path):
    p = copy_rig(rig_file, tmp_path)
    with np.load(str(p) + ".npz") as z:
        arrays = {k: z[k] for k in z.files if k != "nodes/out/held_jaw"}
    np.savez(str(p) + ".npz", **arrays)
    refused(p, "held_jaw")


def test_overflowing_control_value_through_the_api(rig_file):
    from rigs.face import load
    rig = load(rig_file)
    for v in (10**400, -(10**400)):
        with pytest.raises(RigError, match="jaw_open"):
            rig.pose(jaw_open=v)
        with pytest.raises(RigError, match="jaw_open"):
            rig.set("jaw_open", v)
    assert np.abs(rig.pose() - rig.mesh.points).max() <= 1e-9 * rig.mesh.bounding_box_diagonal()
