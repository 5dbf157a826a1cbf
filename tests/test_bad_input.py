"""Bad input at every entry point: a clear error naming what and where, or a
result that works (with a warning where it may surprise).

Mesh-file read errors (missing, empty, unknown format, truncated, NaN, bad
face indices, garbage) are covered line by line in ``test_io.py``; this file
adds USD garbage, the topological oddities, curvenets, landmarks, rig files
and the command line.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import facerig
from facerig.cli import main as cli_main
from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError, FacerigError, FormatError, MeshError, RigError
from facerig.graph import Graph, Node, Port, register_node
from facerig.io import read_mesh, write_mesh
from facerig.laplacian import polygon_laplacian
from facerig.mesh import PolyMesh
from facerig.rig import Control, Rig

from tests.conftest import grid_mesh


def net_on(mesh: PolyMesh, positions=((0.2, 0.2, 0), (0.5, 0.6, 0), (0.8, 0.3, 0))) -> Curvenet:
    """An open curve through three positions, u = 0 at its start and 1 at its end."""
    net = Curvenet(mesh)
    ids = net.add_points(positions=positions)
    net.add_curve(ids, name="c")
    net.set_weight("u", ids[0], 0.0)
    net.set_weight("u", ids[-1], 1.0)
    return net


def solve_u(mesh: PolyMesh) -> facerig.Parametrization:
    return facerig.parametrize(mesh, net_on(mesh))


# -- meshes ---------------------------------------------------------------


@pytest.mark.parametrize("name, data", [
    ("a.usda", b'#usda 1.0\ndef Mesh "m" {\n  point3f[] points = [(0,0,0), (1,0\n'),
    ("b.usdc", bytes(range(256)) * 2),
])
def test_garbage_usd_names_file(tmp_path, name, data):
    (tmp_path / name).write_bytes(data)
    with pytest.raises(MeshError, match=f"{name}: not a readable USD file"):
        read_mesh(tmp_path / name)


def test_ply_face_naming_missing_point(tmp_path):
    (tmp_path / "f.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(MeshError, match=r"f\.ply: face 0 refers to point 7, but the mesh has 3 points"):
        read_mesh(tmp_path / "f.ply")


@pytest.mark.parametrize("points, counts, indices, message", [
    ([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2], "point 0 has a non-finite"),
    ([[0, 0, 0], [1, 0, np.inf], [0, 1, 0]], [3], [0, 1, 2], "point 1 has a non-finite"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3, 3], [0, 1, 2, 0, 2, 5], "face 1 refers to point 5"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, -1], "face 0 refers to point -1"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [2], [0, 1], "face 0 has 2 corners"),
    ([[0, 0, 0], [1, 0, 0]], [3], [0, 1, 2, 0], "sum to 3 but there are 4"),
    ([[0, 0], [1, 0], [0, 1]], [3], [0, 1, 2], r"shape \(N, 3\)"),
])
def test_polymesh_refuses_bad_arrays(points, counts, indices, message):
    with pytest.raises(MeshError, match=message):
        PolyMesh(points, counts, indices)


def test_with_points_refuses_nan():
    m = grid_mesh(3, 3)
    p = m.points.copy()
    p[7, 1] = np.nan
    with pytest.raises(MeshError, match="point 7"):
        m.with_points(p)


def test_degenerate_faces_warn_and_parametrization_stays_finite():
    m = grid_mesh(6, 6, "tri")
    p = m.points.copy()
    p[8] = p[9]  # two triangles collapse to zero area
    idx = m.face_indices.copy()
    idx[2] = idx[1]  # and one repeats a corner
    bad = PolyMesh(p, m.face_counts, idx)
    with pytest.warns(UserWarning, match="zero area"):
        result = solve_u(bad)
    assert np.isfinite(result["u"]).all()
    assert np.isfinite(result.binding.L.data).all()


def test_all_faces_degenerate_still_finite():
    m = grid_mesh(4, 4, "mixed")
    flat = PolyMesh(m.points * [1, 0, 0], m.face_counts, m.face_indices)
    with pytest.warns(UserWarning, match="zero area"):
        L = polygon_laplacian(flat)
    assert np.isfinite(L.data).all()


def test_duplicate_and_isolated_points_are_unreached_parts_held_at_fill():
    m = grid_mesh(6, 6)
    extra = np.vstack([m.points[:3], [[5.0, 5.0, 5.0]]])  # 3 coincident copies, 1 far away
    padded = PolyMesh(np.vstack([m.points, extra]), m.face_counts, m.face_indices)
    result = facerig.parametrize(padded, net_on(padded), fill=-7.0)
    plain = solve_u(m)
    assert result.unreached == [1, 2, 3, 4]
    assert (result["u"][m.n_points:] == -7.0).all()
    assert np.allclose(result["u"][:m.n_points], plain["u"], atol=1e-12)


def test_control_point_on_isolated_point_is_refused():
    m = PolyMesh(np.vstack([grid_mesh(3, 3).points, [[2, 2, 2]]]), grid_mesh(3, 3).face_counts,
                 grid_mesh(3, 3).face_indices)
    with pytest.raises(CurvenetError, match=f"vertex {m.n_points - 1} is on no face"):
        Curvenet(m).add_point(vertex=m.n_points - 1)


def _interior_edge(m: PolyMesh) -> tuple[int, int]:
    he = np.sort(m._half_edges, axis=1)
    e, count = np.unique(he, axis=0, return_counts=True)
    return tuple(e[count == 2][len(e[count == 2]) // 2])


def test_non_manifold_edge_warns_and_solves():
    m = grid_mesh(6, 6, "tri")
    a, b = _interior_edge(m)
    fin = PolyMesh(np.vstack([m.points, [[0.5, 0.5, 1.0]]]), np.append(m.face_counts, 3),
                   np.concatenate([m.face_indices, [a, b, m.n_points]]))
    assert fin.edge_defects()["non_manifold"].tolist() == [[min(a, b), max(a, b)]]
    with pytest.warns(UserWarning, match=f"1 mesh edge.* more than two faces.*{min(a, b)} and {max(a, b)}"):
        result = solve_u(fin)
    assert np.isfinite(result["u"]).all()


def test_flipped_face_warns_and_gives_the_same_maps():
    m = grid_mesh(6, 6, "tri")
    idx = m.face_indices.copy()
    idx[0:3] = idx[0:3][::-1]
    flipped = PolyMesh(m.points, m.face_counts, idx)
    assert len(flipped.edge_defects()["misoriented"]) == 2
    assert not len(m.edge_defects()["misoriented"])
    with pytest.warns(UserWarning, match="opposite orientation"):
        result = solve_u(flipped)
    # The Laplacian does not depend on orientation; only normals do.
    assert np.allclose(result["u"], solve_u(m)["u"], atol=1e-12)


def test_clean_mesh_gives_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        solve_u(grid_mesh(6, 6, "mixed"))


def test_many_parts_solve_only_where_curves_are():
    tile = grid_mesh(3, 3)
    k = 60
    m = PolyMesh(np.vstack([tile.points + [2.0 * i, 0, 0] for i in range(k)]),
                 np.tile(tile.face_counts, k),
                 np.concatenate([tile.face_indices + i * tile.n_points for i in range(k)]))
    assert m.n_components == k
    result = facerig.parametrize(m, net_on(m), fill=0.5)
    assert result.unreached == list(range(1, k))
    assert np.isfinite(result["u"]).all()
    assert (result["u"][tile.n_points:] == 0.5).all()


def _big_grid(n: int) -> PolyMesh:
    xs, ys = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    pts = np.stack([xs.ravel(), ys.ravel(), 0.05 * np.sin(7 * xs.ravel())], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    return PolyMesh(pts, np.full(n * n, 4), np.stack([a, a + 1, a + n + 2, a + n + 1], 1).ravel())


def test_one_million_points_construct_write_read(tmp_path):
    # The Laplacian and a parametrization at this size take ~45 s: they are
    # timed in benchmarks/load.py, not here.
    t0 = time.perf_counter()
    m = _big_grid(1000)
    assert m.n_points == 1_002_001
    write_mesh(tmp_path / "big.ply", m)
    back = read_mesh(tmp_path / "big.ply")
    assert back.n_points == m.n_points and np.array_equal(back.points, m.points)
    assert time.perf_counter() - t0 < 60


# -- curvenets ------------------------------------------------------------


@pytest.fixture
def saved_net(tmp_path):
    m = grid_mesh(6, 6)
    net = net_on(m)
    net.save(tmp_path / "n.json")
    return m, tmp_path / "n.json", json.loads((tmp_path / "n.json").read_text())


def _edit_net(path, data, fn):
    fn(data)
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(version=2), "field 'version' is 2, newer than this facerig reads"),
    (lambda d: d.update(format="other"), "field 'format' must be 'facerig.curvenet'"),
    (lambda d: d["points"][1].update(face=999), r"field 'points\[1\]\.face' must be a face index below 36"),
    (lambda d: d["points"][0].update(vertices=[0, 1, 40]), r"field 'points\[0\]\.vertices' must be 3 corners"),
    (lambda d: d["points"][2].update(weights=[0.5, 0.5, 0.5]), r"points\[2\]\.weights' must be non-negative and sum to 1"),
    (lambda d: d["curves"][0].update(points=[0, 1, 9]), r"curves\[0\]' curve 'c' refers to point 9"),
    (lambda d: d["curves"][0].update(points=[0]), r"curves\[0\]' curve 'c' has 1 point"),
    (lambda d: d["curves"][0].update(points=[0, 1, 1, 2]), "repeats point 1 consecutively"),
    (lambda d: d["maps"].update(u=[0.0, None]), r"maps\.u' must list one value"),
    (lambda d: d["maps"]["u"].__setitem__(1, "x"), r"maps\.u\[1\]' must be a finite number"),
    (lambda d: d.update(mesh={"n_points": 5, "n_faces": 36}), "field 'mesh' says"),
])
def test_curvenet_file_errors_name_field(saved_net, edit, message):
    m, path, data = saved_net
    _edit_net(path, data, edit)
    with pytest.raises(FormatError, match=f"n.json: .*{message}"):
        Curvenet.load(path, m)


def test_curvenet_nan_in_json_refused(saved_net):
    m, path, data = saved_net
    path.write_text(json.dumps(data).replace('"u": [0.0', '"u": [NaN'))
    with pytest.raises(FormatError, match=r"maps\.u\[0\]' must be a finite number"):
        Curvenet.load(path, m)


def test_curvenet_invalid_json_names_line(saved_net):
    m, path, _ = saved_net
    path.write_text('{"format": "facerig.curvenet",\n "version": 1,,}')
    with pytest.raises(FormatError, match="n.json: invalid JSON at line 2"):
        Curvenet.load(path, m)


def test_curvenet_missing_file(tmp_path):
    with pytest.raises(FormatError, match="nope.json: cannot read"):
        Curvenet.load(tmp_path / "nope.json", grid_mesh(2, 2))


def test_curve_needs_two_points_and_closed_three():
    net = Curvenet(grid_mesh(4, 4))
    a, b = net.add_points(vertices=[0, 7])
    with pytest.raises(CurvenetError, match="curve 'x' has 1 point.*needs at least 2"):
        net.add_curve([a], name="x")
    with pytest.raises(CurvenetError, match="closed curve needs at least 3"):
        net.add_curve([a, b], closed=True, name="y")


def test_zero_length_segment_names_curve_and_points():
    net = Curvenet(grid_mesh(4, 4))
    a, b, c = net.add_points(positions=[[0.1, 0.1, 0], [0.5, 0.5, 0], [0.5, 0.5, 0]])
    net.add_curve([a, b, c], name="lip")
    net.set_weight("u", a, 0.0)
    with pytest.raises(CurvenetError, match="curve 'lip': points 1 and 2 .*same place"):
        net.weights("u")


def test_map_without_value_on_a_part_names_its_curves():
    net = net_on(grid_mesh(6, 6))
    ids = net.add_points(positions=[[0.1, 0.8, 0], [0.4, 0.9, 0]])
    net.add_curve(ids, name="brow")
    with pytest.raises(CurvenetError, match=r"weight map 'u': .*points \[3, 4\] \(curves brow\) has no hand-set"):
        net.weights("u")


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_nan_weight_refused(value):
    net = net_on(grid_mesh(4, 4))
    with pytest.raises(CurvenetError, match="weight map 'u': point 1 given non-finite"):
        net.set_weight("u", 1, value)


def test_weight_on_missing_point_and_unknown_map():
    net = net_on(grid_mesh(4, 4))
    with pytest.raises(CurvenetError, match="point 3 does not exist; the net has 3"):
        net.set_weight("u", 3, 1.0)
    with pytest.raises(CurvenetError, match="no weight map named 'v'; maps: u"):
        net.weights("v")


def test_nan_control_point_position_refused():
    net = Curvenet(grid_mesh(4, 4))
    with pytest.raises(FacerigError, match="point 1 has a non-finite coordinate"):
        net.add_points(positions=[[0.1, 0.1, 0], [np.nan, 0, 0]])


# -- landmarks ------------------------------------------------------------


@pytest.fixture(scope="module")
def face():
    from rigs import default_face, default_landmarks
    m = default_face(2000)
    return m, default_landmarks(m)


def test_landmarks_missing(face):
    from rigs.face import build
    m, lm = face
    lm = {k: v for k, v in lm.items() if k not in ("chin", "nose_tip")}
    with pytest.raises(RigError, match="landmarks missing: chin, nose_tip"):
        build(m, lm)


def test_landmarks_far_from_surface(face):
    from rigs.face import landmark_vertices
    m, lm = face
    far = dict(lm, chin=(np.asarray(lm["chin"]) * 100).tolist())
    with pytest.raises(RigError, match="landmark 'chin' at .* from the mesh .*units"):
        landmark_vertices(m, far, names=list(lm))


def test_landmarks_duplicated(face):
    from rigs.face import landmark_vertices
    m, lm = face
    dup = dict(lm, lower_lip_center=lm["upper_lip_center"])
    with pytest.raises(RigError, match="'upper_lip_center' and 'lower_lip_center' fall on the same mesh point"):
        landmark_vertices(m, dup, names=["upper_lip_center", "lower_lip_center"])


def test_landmark_nan(face):
    from rigs.face import landmark_vertices
    m, lm = face
    with pytest.raises(RigError, match="landmark 'chin' must be three finite numbers"):
        landmark_vertices(m, dict(lm, chin=[0, np.nan, 0]), names=["chin"])


@pytest.mark.parametrize("value", [[0, np.nan, 0], "abc", [1, 2], None])
def test_build_refuses_malformed_landmark(face, value):
    from rigs.face import build
    m, lm = face
    with pytest.raises(RigError, match="landmark 'nose_tip' must be three finite numbers"):
        build(m, dict(lm, nose_tip=value))


@pytest.mark.parametrize("text, message", [
    ("{", "invalid JSON at line 1"),
    ('{"landmarks": [1, 2]}', "field 'landmarks' must be an object"),
])
def test_landmarks_file_errors(tmp_path, face, text, message):
    from rigs.face import build
    (tmp_path / "lm.json").write_text(text)
    with pytest.raises(FormatError, match=f"lm.json: {message}"):
        build(face[0], tmp_path / "lm.json")


# -- rig files ------------------------------------------------------------


@register_node
class _Scale(Node):
    """y = amount · x: the smallest node with an array (saved in the .npz) and a control."""

    type_name = "test_bad_input.Scale"
    inputs = {"x": Port("array"), "amount": Port("float", 1.0)}
    outputs = {"y": Port("array")}

    def compute(self, x, amount):
        return {"y": x * amount}


@pytest.fixture
def saved_rig(tmp_path):
    g = Graph()
    g.add(_Scale(), "s")
    g.set("s.x", np.arange(12.0).reshape(4, 3))
    rig = Rig(g, [Control("amount", 1.0, -2.0, 2.0)], {"amount": ["s.amount"]}, "s.y")
    path = tmp_path / "r.rig.json"
    rig.save(path)
    return path


def _edit(path, fn):
    doc = json.loads(path.read_text())
    fn(doc)
    path.write_text(json.dumps(doc))


def test_rig_round_trip_baseline(saved_rig):
    assert np.array_equal(Rig.load(saved_rig).pose(amount=2.0), 2 * np.arange(12.0).reshape(4, 3))


def test_rig_newer_version(saved_rig):
    _edit(saved_rig, lambda d: d.update(version=99))
    with pytest.raises(FormatError, match="r.rig.json: facerig.rig version 99 is newer"):
        Rig.load(saved_rig)


def test_rig_unknown_node_type_is_not_imported(saved_rig):
    # A node type names code; an unregistered one must be refused, never imported.
    _edit(saved_rig, lambda d: d["graph"]["nodes"][0].update(type="os.system"))
    with pytest.raises(FormatError, match="r.rig.json: .*unknown node type 'os.system'"):
        Rig.load(saved_rig)


def test_rig_missing_npz(saved_rig):
    (saved_rig.parent / (saved_rig.name + ".npz")).unlink()
    with pytest.raises(FormatError, match="r.rig.json: .*missing from the .npz sidecar"):
        Rig.load(saved_rig)


def _tamper(saved_rig, value) -> None:
    """Replace the rig's one saved array with ``value``, under the same key."""
    sidecar = saved_rig.parent / (saved_rig.name + ".npz")
    with np.load(sidecar) as z:
        (key,) = z.files
    np.savez(sidecar, **{key: value})


def test_rig_npz_with_object_array_refused(saved_rig):
    _tamper(saved_rig, np.array([{"evil": 1}, None], dtype=object))
    with pytest.raises(FormatError, match=r"r\.rig\.json\.npz: cannot read arrays: 'values/s\.x': dtype object is not plain numbers"):
        Rig.load(saved_rig)


def test_rig_npz_garbage(saved_rig):
    (saved_rig.parent / (saved_rig.name + ".npz")).write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(FormatError, match=r"r\.rig\.json\.npz: cannot read arrays"):
        Rig.load(saved_rig)


def test_rig_npz_array_of_wrong_type(saved_rig):
    _tamper(saved_rig, np.array(["a", "b"]))
    with pytest.raises(FormatError, match=r"r\.rig\.json\.npz: cannot read arrays: 'values/s\.x': dtype <U1"):
        Rig.load(saved_rig)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("controls"), "rig data lacks controls"),
    (lambda d: d["controls"][0].update(min=5.0), "min 5.0 > max 2.0"),
    (lambda d: d.update(output="nowhere.y"), "unknown node 'nowhere'"),
    (lambda d: d.update(format="facerig.graph"), "not a facerig.rig file"),
])
def test_rig_malformed_fields(saved_rig, edit, message):
    _edit(saved_rig, edit)
    with pytest.raises(FormatError, match=message):
        Rig.load(saved_rig)


# -- face rig files and the command line -----------------------------------


@pytest.fixture(scope="module")
def face_rig_file(tmp_path_factory, face):
    from rigs.face import build
    path = tmp_path_factory.mktemp("rig") / "face.rig.json"
    build(*face).save(path)
    return path


def test_face_rig_tampered_npz_refused(face_rig_file, tmp_path):
    import shutil
    from rigs.face import load
    path = tmp_path / "face.rig.json"
    shutil.copy(face_rig_file, path)
    with np.load(str(face_rig_file) + ".npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays[next(iter(arrays))] = np.array([object()], dtype=object)
    np.savez(str(path) + ".npz", **arrays)
    with pytest.raises(FormatError, match=r"face\.rig\.json\.npz: cannot read arrays"):
        load(path)


def test_face_rig_newer_version(face_rig_file, tmp_path):
    from rigs.face import load
    path = tmp_path / "face.rig.json"
    doc = json.loads(face_rig_file.read_text())
    doc["version"] = 99
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="version 99 is newer"):
        load(path)


def cli(capsys, *args) -> tuple[int, str]:
    code = cli_main(list(args))
    return code, capsys.readouterr().err


def test_cli_missing_rig_file(capsys, tmp_path):
    code, err = cli(capsys, "pose", str(tmp_path / "gone.rig.json"), "--out", str(tmp_path / "x.obj"))
    assert code == 1 and "gone.rig.json" in err and err.count("\n") == 1


def test_cli_bad_landmarks_file(capsys, tmp_path, face):
    write_mesh(tmp_path / "f.ply", face[0])
    (tmp_path / "lm.json").write_text('{"landmarks": ')
    code, err = cli(capsys, "build", str(tmp_path / "f.ply"), "--landmarks", str(tmp_path / "lm.json"),
                    "--out", str(tmp_path / "r.rig.json"))
    assert code == 1 and "lm.json: invalid JSON at line 1" in err
    assert not (tmp_path / "r.rig.json").exists()


def test_cli_unknown_output_extension_fails_before_posing(capsys, tmp_path, face_rig_file):
    code, err = cli(capsys, "pose", str(face_rig_file), "--out", str(tmp_path / "x.stl"))
    assert code == 1 and "x.stl: unknown mesh format '.stl'" in err and ".usda" in err
    assert not list(tmp_path.iterdir())
    # Checked before the rig is even read: a missing rig is not reported.
    code, err = cli(capsys, "pose", str(tmp_path / "gone.rig.json"), "--out", str(tmp_path / "x.stl"))
    assert code == 1 and "unknown mesh format '.stl'" in err and "gone" not in err


def test_cli_out_of_range_and_malformed_set(capsys, tmp_path, face_rig_file):
    code, err = cli(capsys, "pose", str(face_rig_file), "--set", "jaw_open=7", "--out", str(tmp_path / "x.obj"))
    assert code == 1 and "control 'jaw_open': value 7.0 outside" in err
    code, err = cli(capsys, "pose", str(face_rig_file), "--set", "jaw_open", "--out", str(tmp_path / "x.obj"))
    assert code == 1 and "--set expects name=value, got 'jaw_open'" in err
    code, err = cli(capsys, "pose", str(face_rig_file), "--set", "jaw_open=wide", "--out", str(tmp_path / "x.obj"))
    assert code == 1 and "'wide' is not a number" in err
    code, err = cli(capsys, "pose", str(face_rig_file), "--set", "jaw_open=nan", "--out", str(tmp_path / "x.obj"))
    assert code == 1 and "jaw_open" in err and "number" in err
    assert not list(tmp_path.iterdir())


def test_cli_errors_have_no_traceback_in_a_subprocess(tmp_path):
    (tmp_path / "bad.rig.json").write_text('{"format": "facerig.rig", "version": 7}')
    r = subprocess.run([sys.executable, "-m", "facerig", "info", str(tmp_path / "bad.rig.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert r.stderr.startswith("facerig: error: ") and "version 7 is newer" in r.stderr
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1


def test_errors_are_facerig_errors_and_value_errors():
    for cls in (MeshError, CurvenetError, FormatError, RigError):
        assert issubclass(cls, FacerigError) and issubclass(cls, ValueError)


# -- load -----------------------------------------------------------------


def test_300_random_poses_keep_memory_flat(face):
    # The 10,000-pose run with timings is benchmarks/load.py; this keeps its
    # memory bound: after warm-up, posing must not accumulate arrays.
    from benchmarks.load import current_rss_mb, random_values
    from rigs.face import build
    rig = build(*face)
    rng = np.random.default_rng(1)
    for _ in range(30):
        rig.pose(**random_values(rig.controls, rng))
    before = current_rss_mb()
    last = None
    for _ in range(300):
        points = rig.pose(**random_values(rig.controls, rng))
        assert np.isfinite(points).all()
        assert last is None or not np.array_equal(points, last)
        last = points
    # 300 leaked copies of the posed points alone would be ~14 MB.
    assert current_rss_mb() - before < 3.0


def test_swapped_mouth_corners_are_named(face):
    from rigs.face import build
    m, lm = face
    swapped = dict(lm, mouth_corner_l=lm["mouth_corner_r"], mouth_corner_r=lm["mouth_corner_l"])
    with pytest.raises(RigError, match="mouth corners look swapped.*exchange mouth_corner_l and mouth_corner_r"):
        build(m, swapped)


def test_swapped_corners_on_ict(ict_mesh, ict_landmarks):
    from rigs.face import build
    lm = dict(ict_landmarks, mouth_corner_l=ict_landmarks["mouth_corner_r"],
              mouth_corner_r=ict_landmarks["mouth_corner_l"])
    with pytest.raises(RigError, match="mouth corners look swapped"):
        build(ict_mesh, lm)


def test_a_face_turned_around_is_not_taken_for_swapped_corners(face):
    # Rotating the head (here half a turn about y: it looks down -z) keeps left and right.
    from rigs.face import build
    m, lm = face
    R = np.diag([-1.0, 1.0, -1.0])
    rig = build(m.with_points(m.points @ R.T), {k: (np.asarray(v) @ R.T).tolist() for k, v in lm.items()},
                contact=False, untangle=False)
    assert np.abs(rig.pose(jaw_open=1.0) - rig.mesh.points).max() > 0
