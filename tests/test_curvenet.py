import json

import numpy as np
import pytest

from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError, FormatError
from facerig.raster import rasterize
from tests.conftest import grid_mesh


def _net():
    m = grid_mesh(10, 10)
    net = Curvenet(m)
    a = net.add_points(positions=[[0.1, 0.5, 0.3], [0.5, 0.5, -0.2], [0.9, 0.5, 0]])
    b = net.add_points(positions=[[0.5, 0.1, 0], [0.5, 0.9, 0]])
    net.add_curve(a, name="h")
    net.add_curve([b[0], a[1], b[1]], name="v")
    return net, a, b


def test_points_rooted_on_surface():
    net, a, b = _net()
    X = net.rest_positions
    assert abs(X[:, 2]).max() < 1e-15
    assert np.allclose(X[a[0]], [0.1, 0.5, 0.0])
    f, v, w = net.bindings()
    assert np.allclose(w.sum(axis=1), 1) and (w >= 0).all()
    i = net.add_point(vertex=7)
    assert np.array_equal(net.rest_positions[i], net.mesh.points[7])


def test_points_on_follows_the_mesh():
    net, _, _ = _net()
    rng = np.random.default_rng(0)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    moved = net.mesh.points @ R.T * 2.0 + [1, 2, 3]
    assert abs(net.points_on(moved) - (net.rest_positions @ R.T * 2.0 + [1, 2, 3])).max() < 1e-12


def test_classification():
    net, a, b = _net()
    kinds = net.point_kinds()
    assert kinds[a[1]] == "intersection"
    assert kinds[a[0]] == kinds[a[2]] == kinds[b[0]] == kinds[b[1]] == "anchor"
    assert net.junctions().tolist() == [a[1]]
    free = net.add_point(vertex=0)
    assert net.point_kinds()[free] == "free"


def test_auto_smooth_is_net_harmonic():
    net, a, b = _net()
    net.set_weight("u", a[0], 0.0)
    net.set_weight("u", a[2], 1.0)
    net.set_weight("u", b[0], 0.5)
    net.set_weight("u", b[1], 0.5)
    w = net.weights("u")
    X = net.rest_positions
    # The centre joins four segments of nearly equal length: 1/length-weighted mean.
    nb = [a[0], a[2], b[0], b[1]]
    wt = 1 / np.linalg.norm(X[nb] - X[a[1]], axis=1)
    assert w[a[1]] == pytest.approx((wt * w[nb]).sum() / wt.sum(), abs=1e-12)


def test_component_without_value_is_named():
    net, a, b = _net()
    c = net.add_points(positions=[[0.1, 0.1, 0], [0.3, 0.1, 0]])
    net.add_curve(c, name="lonely")
    net.set_weight("u", a[0], 1.0)
    with pytest.raises(CurvenetError, match=r"'u'.*lonely.*no hand-set value"):
        net.weights("u")


def test_insert_point_and_new_curve_keep_weights():
    net, a, b = _net()
    for i, p in enumerate(a + b):
        net.set_weight("u", p, float(i))
    net.set_auto_smooth("u", a[1])
    before = net.set_values("u")
    pid = net.insert_point("h", 1, position=[0.3, 0.5, 0])
    assert net.curve("h").points == [a[0], pid, a[1], a[2]]
    extra = net.add_points(positions=[[0.9, 0.9, 0]])
    net.add_curve([b[1], extra[0]], name="extra")
    assert net.set_values("u") == before
    w = net.weights("u")
    assert all(w[k] == v for k, v in before.items())
    assert w[a[0]] <= w[pid] <= w[a[1]] or w[a[1]] <= w[pid] <= w[a[0]]


def test_bad_curves_refused():
    net, a, b = _net()
    with pytest.raises(CurvenetError, match="at least 2"):
        net.add_curve([a[0]], name="short")
    with pytest.raises(CurvenetError, match="refers to point 99"):
        net.add_curve([a[0], 99], name="ghost")
    with pytest.raises(CurvenetError, match="already exists"):
        net.add_curve(a, name="h")
    with pytest.raises(CurvenetError, match="non-finite"):
        net.set_weight("u", a[0], float("nan"))


def test_save_load_round_trip(tmp_path):
    net, a, b = _net()
    net.set_weight("u", a[0], 0.25)
    net.set_weight("v", b[0], -1.0)
    path = tmp_path / "net.json"
    net.save(path)
    back = Curvenet.load(path, net.mesh)
    assert back.to_json() == net.to_json()
    assert np.array_equal(back.rest_positions, net.rest_positions)
    assert np.array_equal(back.weights("u"), net.weights("u"))


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.update(version=99), "version"),
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d["points"][1].update(face=10_000), r"points\[1\].face"),
    (lambda d: d["points"][0].update(weights=[0.5, 0.2, 0.1]), r"points\[0\].weights"),
    (lambda d: d["curves"][0].update(points=[0, 42]), r"curves\[0\]"),
    (lambda d: d["maps"]["u"].__setitem__(0, "x"), r"maps.u\[0\]"),
])
def test_load_names_the_bad_field(tmp_path, edit, field):
    net, a, b = _net()
    net.set_weight("u", a[0], 0.25)
    data = net.to_json()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(FormatError, match=field):
        Curvenet.load(path, net.mesh)


def test_invalid_json_names_the_line(tmp_path):
    net, _, _ = _net()
    path = tmp_path / "broken.json"
    path.write_text('{\n "format": "facerig.curvenet",\n oops\n}')
    with pytest.raises(FormatError, match="line 3"):
        Curvenet.load(path, net.mesh)


def test_rasterization_density_rule():
    net, a, b = _net()
    r = rasterize(net, density=5.0)
    me = net.mesh.mean_edge_length()
    # Curve "h" is 0.8 long on a mesh of edge 0.1: ceil(5 × 8) segments, 41 samples.
    h = r.slices[0]
    assert h.stop - h.start == int(np.ceil(5 * 0.8 / me)) + 1
    assert r.S.shape == (r.n_samples, net.n_points)
    assert (np.diff(r.S.indptr) <= 4).all()
    assert np.allclose(np.asarray(r.S.sum(axis=1)).ravel(), 1)
    d = np.linalg.norm(np.diff(r.samples[h], axis=0), axis=1)
    assert d.std() < 1e-3 * d.mean()
