"""Tests for facerig.io: atomic writes, mesh reading and writing."""

import os
import stat
from pathlib import Path

import numpy as np
import pymeshlab
import pytest

from facerig import io
from facerig.errors import FacerigError, MeshError
from facerig.mesh import PolyMesh
from tests.conftest import asset


@pytest.fixture
def mixed() -> PolyMesh:
    """Two quads, a triangle and a pentagon, plus an unused point and a duplicate position."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0.1], [2, 1, 0],
                    [0.5, 2, 0], [3, 0, 0], [3.5, 0.5, 0], [3, 1, 0],
                    [9, 9, 9],          # used by no face
                    [1, 1, 0.1]],       # same position as point 4
                   dtype=float) * 1.1 + np.array([0.1234567890123, -2.0, 1e-7])
    counts = [4, 4, 3, 5]
    indices = [0, 1, 4, 3, 1, 2, 5, 4, 3, 4, 6, 2, 7, 8, 9, 5]
    return PolyMesh(pts, counts, indices)


def same_faces_up_to_rotation(a: PolyMesh, b: PolyMesh) -> bool:
    """Same faces in the same order, each possibly starting at another corner."""
    if not np.array_equal(a.face_counts, b.face_counts):
        return False
    for f in range(a.n_faces):
        fa = a.face_indices[a.face_offsets[f]:a.face_offsets[f + 1]]
        fb = b.face_indices[b.face_offsets[f]:b.face_offsets[f + 1]]
        if not any(np.array_equal(np.roll(fa, k), fb) for k in range(len(fa))):
            return False
    return True


def listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


# -- atomic_write / atomic_path ----------------------------------------------


def test_atomic_write_replaces_on_success(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with io.atomic_write(target) as f:
        f.write(b"new")
        assert target.read_bytes() == b"old"  # not visible until the block ends
    assert target.read_bytes() == b"new"
    assert listing(tmp_path) == ["a.bin"]


def test_atomic_write_text_mode(tmp_path):
    with io.atomic_write(tmp_path / "a.txt", "w") as f:
        f.write("héllo\n")
    assert (tmp_path / "a.txt").read_text(encoding="utf-8") == "héllo\n"


def test_atomic_write_failure_keeps_old_file(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="boom"):
        with io.atomic_write(target) as f:
            f.write(b"partial")
            raise RuntimeError("boom")
    assert target.read_bytes() == b"old"
    assert listing(tmp_path) == ["a.bin"]


def test_atomic_write_failure_without_old_file(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with io.atomic_write(tmp_path / "a.bin") as f:
            f.write(b"partial")
            raise KeyboardInterrupt
    assert listing(tmp_path) == []


def test_atomic_write_rejects_other_modes(tmp_path):
    with pytest.raises(ValueError, match="mode"):
        with io.atomic_write(tmp_path / "a", "ab"):
            pass


def test_atomic_write_permissions(tmp_path):
    new = tmp_path / "new.bin"
    with io.atomic_write(new) as f:
        f.write(b"x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~mask
    old = tmp_path / "old.bin"
    old.write_bytes(b"x")
    os.chmod(old, 0o640)
    with io.atomic_write(old) as f:
        f.write(b"y")
    assert stat.S_IMODE(old.stat().st_mode) == 0o640


def test_atomic_path_keeps_extension_and_renames(tmp_path):
    target = tmp_path / "m.usda"
    with io.atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".usda" and not tmp.exists()
        tmp.write_text("data")
    assert target.read_text() == "data"
    assert listing(tmp_path) == ["m.usda"]
    with io.atomic_path(target, suffix=".obj") as tmp:
        assert tmp.suffix == ".obj"
        tmp.write_text("more")
    assert target.read_text() == "more"


def test_atomic_path_failure_removes_temp(tmp_path):
    target = tmp_path / "m.ply"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with io.atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert listing(tmp_path) == ["m.ply"]


def test_atomic_path_nothing_written(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing was written"):
        with io.atomic_path(tmp_path / "m.obj"):
            pass
    assert listing(tmp_path) == []


# -- round trips -------------------------------------------------------------


@pytest.mark.parametrize("ext", [".obj", ".off"])
def test_text_round_trip_exact(tmp_path, mixed, ext):
    path = tmp_path / f"m{ext}"
    io.write_mesh(path, mixed)
    back = io.read_mesh(path)
    assert np.array_equal(back.points, mixed.points)  # %.17g is exact
    assert np.array_equal(back.face_counts, mixed.face_counts)
    assert np.array_equal(back.face_indices, mixed.face_indices)


def test_ply_round_trip(tmp_path, mixed):
    path = tmp_path / "m.ply"
    io.write_mesh(path, mixed)
    assert path.read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")
    back = io.read_mesh(path)
    assert np.array_equal(back.points, mixed.points)
    # pymeshlab starts some polygons at another corner; the cycle is the same.
    assert same_faces_up_to_rotation(back, mixed)


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd"])
def test_usd_round_trip(tmp_path, mixed, ext):
    path = tmp_path / f"m{ext}"
    io.write_mesh(path, mixed)
    back = io.read_mesh(path)
    np.testing.assert_allclose(back.points, mixed.points, rtol=1e-6, atol=1e-6)  # float32
    assert np.array_equal(back.face_counts, mixed.face_counts)
    assert np.array_equal(back.face_indices, mixed.face_indices)


@pytest.mark.parametrize("ext", [".obj", ".ply"])
def test_pymeshlab_reads_our_files_with_same_polygons(tmp_path, mixed, ext):
    path = tmp_path / f"m{ext}"
    io.write_mesh(path, mixed)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    m = ms.current_mesh()
    polys = m.polygonal_face_list()
    got = PolyMesh(m.vertex_matrix(), [len(p) for p in polys], np.concatenate(polys).astype(np.int64))
    assert got.n_points == mixed.n_points
    assert same_faces_up_to_rotation(got, mixed)


def test_pymeshlab_reads_our_off_with_same_polygons(tmp_path, mixed):
    # Quads and triangles only: pymeshlab's own OFF loader scrambles polygons
    # of five or more corners (why facerig parses OFF itself).
    quads_tris = PolyMesh(mixed.points, mixed.face_counts[:3], mixed.face_indices[:11])
    path = tmp_path / "m.off"
    io.write_mesh(path, quads_tris)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    polys = ms.current_mesh().polygonal_face_list()
    got = PolyMesh(ms.current_mesh().vertex_matrix(), [len(p) for p in polys],
                   np.concatenate(polys).astype(np.int64))
    assert same_faces_up_to_rotation(got, quads_tris)


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off", ".usdc"])
def test_write_points_override(tmp_path, mixed, ext):
    moved = mixed.points * 2 + 1
    path = tmp_path / f"m{ext}"
    io.write_mesh(path, mixed, points=moved)
    np.testing.assert_allclose(io.read_mesh(path).points, moved, rtol=1e-6)


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off", ".usda"])
def test_write_points_bad_shape(tmp_path, mixed, ext):
    path = tmp_path / f"m{ext}"
    with pytest.raises(MeshError, match=rf"m\{ext}: expected points of shape \(12, 3\)"):
        io.write_mesh(path, mixed, points=np.zeros((5, 3)))
    assert listing(tmp_path) == []


def test_write_unknown_extension(tmp_path, mixed):
    with pytest.raises(MeshError, match=r"unknown mesh format '\.stl'.*\.obj"):
        io.write_mesh(tmp_path / "m.stl", mixed)


def test_large_ngon_in_ply(tmp_path):
    # More than 255 corners needs an int list count. The file is valid PLY;
    # pymeshlab misreads it (it keeps the count modulo 256), facerig's own
    # reader does not.
    n = 300
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    m = PolyMesh(np.c_[np.cos(t), np.sin(t), np.zeros(n)], [n], np.arange(n))
    path = tmp_path / "big.ply"
    io.write_mesh(path, m)
    assert b"property list int int vertex_indices" in path.read_bytes()[:400]
    back = io.read_mesh(path)
    assert back.face_counts.tolist() == [n] and back.face_indices.tolist() == list(range(n))


def test_ascii_ply_with_polygons(tmp_path):
    text = ("ply\nformat ascii 1.0\ncomment hand-written\nelement vertex 6\nproperty float x\n"
            "property float y\nproperty float z\nelement face 2\n"
            "property list uchar int vertex_indices\nend_header\n"
            "0 0 0\n1 0 0\n2 0 0\n2 1 0\n1 1 0\n0 1 0\n4 0 1 4 5\n5 1 2 3 4 1\n")
    # The second face repeats a corner: pymeshlab drops a triangle of it (and
    # its polygonal_face_list() would churn for a minute, then fail); it is
    # kept as written.
    p = tmp_path / "m.ply"
    p.write_text(text)
    m = io.read_mesh(p)
    assert m.face_counts.tolist() == [4, 5] and m.face_indices.tolist() == [0, 1, 4, 5, 1, 2, 3, 4, 1]
    p.write_text(text.replace("5 1 2 3 4 1", "4 1 2 3 4"))
    m = io.read_mesh(p)
    assert m.face_counts.tolist() == [4, 4]
    assert sorted(m.face_indices[4:].tolist()) == [1, 2, 3, 4]


def test_binary_ply_size_mismatch(tmp_path, mixed):
    path = tmp_path / "m.ply"
    io.write_mesh(path, mixed)
    path.write_bytes(path.read_bytes() + b"\x00\x01")
    with pytest.raises(MeshError, match="file size does not match"):
        io.read_mesh(path)


# -- atomicity of write_mesh -------------------------------------------------


@pytest.mark.parametrize("ext", [".obj", ".usdc"])
def test_write_nan_points_keeps_previous_file(tmp_path, mixed, ext):
    path = tmp_path / f"m{ext}"
    io.write_mesh(path, mixed)
    before = path.read_bytes()
    bad = mixed.points.copy()
    bad[7, 1] = np.nan
    with pytest.raises(MeshError, match="point 7"):
        io.write_mesh(path, mixed, points=bad)
    assert path.read_bytes() == before
    assert listing(tmp_path) == [path.name]


# -- read errors -------------------------------------------------------------


def test_read_missing_file(tmp_path):
    with pytest.raises(MeshError, match="no such file") as e:
        io.read_mesh(tmp_path / "nope.obj")
    assert "nope.obj" in str(e.value)


def test_read_unknown_extension(tmp_path):
    p = tmp_path / "m.stl"
    p.write_text("solid")
    with pytest.raises(MeshError, match=r"unknown mesh format.*\.obj, \.ply, \.off, \.usda"):
        io.read_mesh(p)


def test_read_directory(tmp_path):
    d = tmp_path / "d.obj"
    d.mkdir()
    with pytest.raises(MeshError, match="not a file"):
        io.read_mesh(d)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads everything")
def test_read_unreadable(tmp_path):
    p = tmp_path / "m.obj"
    p.write_text("v 0 0 0\n")
    os.chmod(p, 0)
    with pytest.raises(MeshError, match="not readable"):
        io.read_mesh(p)


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off", ".usda", ".usdc"])
def test_read_empty_file(tmp_path, ext):
    p = tmp_path / f"empty{ext}"
    p.write_bytes(b"")
    with pytest.raises(MeshError, match="empty") as e:
        io.read_mesh(p)
    assert str(p) in str(e.value)


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, message", [
    ("# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n\nf 1 2 9\n", r"m\.obj, line 7: face refers to a point"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 0 1 2\n", "line 4"),
    ("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", r"line 3: non-finite coordinate"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 zz\nf 1 2 3\n", r"line 3: unreadable coordinates"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nv 1 1", r"line 5: a vertex needs 3 coordinates"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nf 1 2", r"line 5: a face needs at least 3 corners"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 x\n", r"line 4: unreadable face indices"),
], ids=["index_out_of_range", "index_zero", "nan_coordinate", "garbled_coordinate", "truncated_vertex",
        "truncated_face", "garbled_face"])
def test_obj_errors_name_the_line(tmp_path, text, message):
    p = write(tmp_path, "m.obj", text)
    with pytest.raises(MeshError, match=message):
        io.read_mesh(p)


def test_obj_garbage_file(tmp_path):
    p = tmp_path / "m.obj"
    p.write_bytes(b"\x00\x01\x02garbage\xff\n")
    with pytest.raises(MeshError, match="no vertex"):
        io.read_mesh(p)


def test_obj_corner_forms_and_negative_indices(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
            "f 1/1/1 2/1/1 3/1/1 4/1/1\nv 2 0 0\nf -4 -1 -3\nf 2//1 5//1 3//1\n")
    m = io.read_mesh(write(tmp_path, "m.obj", text))
    assert m.face_counts.tolist() == [4, 3, 3]
    assert m.face_indices.tolist() == [0, 1, 2, 3, 1, 4, 2, 1, 4, 2]


def test_obj_extra_vertex_columns(tmp_path):
    # Vertex colours after the coordinates are ignored.
    text = "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nf 1 2 3\n"
    m = io.read_mesh(write(tmp_path, "m.obj", text))
    assert m.points.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0]]


def test_obj_keeps_unused_and_duplicate_points(tmp_path):
    text = "v 0 0 0\nv 5 5 5\nv 1 0 0\nv 1 1 0\nv 1 1 0\nf 1 3 4\n"
    m = io.read_mesh(write(tmp_path, "m.obj", text))
    assert m.n_points == 5
    assert m.points[1].tolist() == [5, 5, 5]
    assert m.face_indices.tolist() == [0, 2, 3]


def test_off_errors(tmp_path):
    with pytest.raises(MeshError, match=r"t\.off: truncated"):
        io.read_mesh(write(tmp_path, "t.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n"))
    with pytest.raises(MeshError, match="not an OFF file"):
        io.read_mesh(write(tmp_path, "n.off", "PLY\n4 1 0\n"))
    with pytest.raises(MeshError, match=r"line 6: face refers to a point"):
        io.read_mesh(write(tmp_path, "o.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n1 1 0\n3 0 1 3\n"))
    with pytest.raises(MeshError, match=r"line 3: non-finite"):
        io.read_mesh(write(tmp_path, "nan.off", "OFF\n3 1 0\nnan 0 0\n1 0 0\n1 1 0\n3 0 1 2\n"))


def test_off_comments_and_counts_on_magic_line(tmp_path):
    text = "OFF 4 1 0\n# a comment\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3  # quad\n"
    m = io.read_mesh(write(tmp_path, "m.off", text))
    assert m.face_indices.tolist() == [0, 1, 2, 3]


def test_ply_truncated(tmp_path, mixed):
    path = tmp_path / "m.ply"
    io.write_mesh(path, mixed)
    data = path.read_bytes()
    cut = tmp_path / "cut.ply"
    cut.write_bytes(data[:-30])
    with pytest.raises(MeshError, match="cut.ply"):
        io.read_mesh(cut)


def test_ply_not_ply(tmp_path):
    with pytest.raises(MeshError, match="not a PLY file"):
        io.read_mesh(write(tmp_path, "m.ply", "hello\n"))


def test_ply_nan_point_is_not_dropped_silently(tmp_path):
    # pymeshlab drops points with a NaN coordinate; facerig names it.
    text = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
            "0 0 0\nnan 0 0\n1 1 0\n3 0 1 2\n")
    with pytest.raises(MeshError, match=r"m\.ply: point 1 has a non-finite coordinate"):
        io.read_mesh(write(tmp_path, "m.ply", text))


def test_errors_are_value_errors(tmp_path):
    with pytest.raises(ValueError):
        io.read_mesh(tmp_path / "nope.obj")
    assert issubclass(MeshError, FacerigError)


# -- real assets -------------------------------------------------------------


def test_read_ict_facekit():
    m = io.read_mesh(asset("ict_facekit", "generic_neutral_mesh.obj"))
    assert (m.n_points, m.n_faces) == (26719, 26384)
    assert m.n_components == 56
    assert set(np.unique(m.face_counts).tolist()) == {3, 4}


def test_read_mediapipe_canonical():
    m = io.read_mesh(asset("mediapipe_canonical", "canonical_face_model.obj"))
    assert (m.n_points, m.n_faces) == (468, 898)
    assert (m.face_counts == 3).all()


def test_read_makehuman_base():
    m = io.read_mesh(asset("makehuman_base", "base.obj"))
    assert (m.n_points, m.n_faces) == (19158, 18486)
    assert (m.face_counts == 4).all()


def test_obj_vertex_order_matches_file():
    path = asset("ict_facekit", "generic_neutral_mesh.obj")
    m = io.read_mesh(path)
    first = [ln for ln in path.read_text().splitlines() if ln.startswith("v ")][:3]
    assert np.array_equal(m.points[:3], np.array([ln.split()[1:4] for ln in first], dtype=float))


def test_obj_scan_agrees_with_pymeshlab_on_assets():
    # pymeshlab as the reference reader: it keeps unused and coincident points
    # in the file's order, so the points must match one for one.
    import pymeshlab
    for parts in (("ict_facekit", "generic_neutral_mesh.obj"), ("makehuman_base", "base.obj"),
                  ("mediapipe_canonical", "canonical_face_model.obj")):
        path = asset(*parts)
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(str(path))
        ref = ms.current_mesh()
        m = io.read_mesh(path)
        assert m.n_points == ref.vertex_number(), path
        np.testing.assert_allclose(m.points, ref.vertex_matrix(), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off", ".usdc"])
def test_asset_round_trip(tmp_path, ext):
    m = io.read_mesh(asset("ict_facekit", "generic_neutral_mesh.obj"))
    path = tmp_path / f"ict{ext}"
    io.write_mesh(path, m)
    back = io.read_mesh(path)
    np.testing.assert_allclose(back.points, m.points, rtol=1e-6, atol=1e-5)
    assert np.array_equal(back.face_counts, m.face_counts)
    assert back.n_components == m.n_components
    assert np.array_equal(back.face_indices, m.face_indices)


def test_obj_indented_lines_and_bom_are_read(tmp_path):
    text = ("\ufeff# indented, as some exporters write\n  v 0 0 0\n\tv 1 0 0\n v 1 1 0\nv 0 1 0\n"
            "  f 1 2 3\n\tf 1 3 4\n")
    (tmp_path / "i.obj").write_text(text, encoding="utf-8")
    m = io.read_mesh(tmp_path / "i.obj")
    assert m.n_points == 4 and m.n_faces == 2
    assert m.face_indices.tolist() == [0, 1, 2, 0, 2, 3]
    assert m.points.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]


def test_obj_indented_bad_line_is_named(tmp_path):
    (tmp_path / "b.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n   f 1 2 9\n")
    with pytest.raises(MeshError, match=r"b\.obj, line 4: face refers to a point that does not exist"):
        io.read_mesh(tmp_path / "b.obj")
    (tmp_path / "c.obj").write_bytes(b"\xef\xbb\xbfv 0 0 zz\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"c\.obj, line 1: unreadable coordinates in 'v 0 0 zz'"):
        io.read_mesh(tmp_path / "c.obj")


def test_ply_faces_facerig_writes_read_back_as_written(tmp_path):
    # A face repeating a corner, a collinear face, a quad and a 300-gon: facerig writes
    # them all, and reads every one back unchanged (pymeshlab dropped the first two).
    n = 300
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.c_[3 + np.cos(t), np.sin(t), np.zeros(n)]
    pts = np.vstack([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], ring])
    counts = [4, 3, 4, n]
    idx = [0, 1, 2, 2, 0, 1, 4, 0, 1, 2, 3] + list(range(5, 5 + n))
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = PolyMesh(pts, counts, idx)
    io.write_mesh(tmp_path / "d.ply", m)
    back = io.read_mesh(tmp_path / "d.ply")
    assert back.face_counts.tolist() == counts and back.face_indices.tolist() == idx
    assert np.array_equal(back.points, m.points)


def test_ply_big_endian_and_extra_properties(tmp_path):
    head = ("ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
            "property float z\nproperty uchar red\nelement face 2\nproperty list uchar uint vertex_indices\n"
            "element extra 1\nproperty short w\nend_header\n").encode()
    v = np.array([(0, 0, 0, 9), (1, 0, 0, 9), (1, 1, 0, 9), (0, 1, 0, 9)],
                 dtype=[("x", ">f4"), ("y", ">f4"), ("z", ">f4"), ("r", "u1")]).tobytes()
    f = bytes([3]) + np.array([0, 1, 2], ">u4").tobytes() + bytes([3]) + np.array([0, 2, 3], ">u4").tobytes()
    (tmp_path / "b.ply").write_bytes(head + v + f + np.array([7], ">i2").tobytes())
    m = io.read_mesh(tmp_path / "b.ply")
    assert m.points.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert m.face_indices.tolist() == [0, 1, 2, 0, 2, 3]
    (tmp_path / "t.ply").write_bytes(head + v + f)
    with pytest.raises(MeshError, match=r"t\.ply: truncated"):
        io.read_mesh(tmp_path / "t.ply")


def test_ply_reader_agrees_with_pymeshlab_on_an_asset(tmp_path):
    src = io.read_mesh(asset("ict_facekit", "generic_neutral_mesh.obj"))
    io.write_mesh(tmp_path / "ict.ply", src)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(tmp_path / "ict.ply"))
    ref = ms.current_mesh()
    m = io.read_mesh(tmp_path / "ict.ply")
    assert m.n_points == ref.vertex_number()
    np.testing.assert_array_equal(m.points, ref.vertex_matrix())
    assert sorted(map(len, ref.polygonal_face_list())) == sorted(m.face_counts.tolist())
