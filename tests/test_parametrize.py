import numpy as np
import pytest

from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError
from facerig.parametrize import parametrize
from facerig.solver import SparseCholesky
from tests.conftest import grid_mesh


def _loop_net(mesh, centre, radius, count=12):
    net = Curvenet(mesh)
    th = np.linspace(0, 2 * np.pi, count + 1)[:-1]
    P = np.stack([centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th), 0 * th], 1)
    ids = net.add_points(positions=P)
    net.add_curve(ids, closed=True, name="loop")
    return net, ids


@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_linear_map_reproduced_inside_planar_patch(kind):
    # The patch is the whole planar mesh, its curvenet the rim: the linear map is
    # then the exact minimiser up to the soft constraints at the rim.
    m = grid_mesh(30, 30, kind, jitter=0.3)
    m = m.with_points(m.points * 10.0)
    net = Curvenet(m)
    ids = net.add_points(vertices=m.boundary_loops[0][::2])
    net.add_curve(ids, closed=True, name="rim")
    X = net.rest_positions
    lin = lambda p: 0.7 * p[..., 0] - 1.3 * p[..., 1] + 0.2  # noqa: E731
    for i in ids:
        net.set_weight("lin", i, lin(X[i]))
    x = parametrize(m, net)["lin"]
    P = m.points
    inside = (P[:, :2].min(axis=1) > 1.0) & (P[:, :2].max(axis=1) < 9.0)
    assert abs(x - lin(P))[inside].max() < 1e-3 * np.ptp(lin(P))


def test_maps_together_equal_maps_alone():
    m = grid_mesh(20, 20, "quad", jitter=0.2)
    net, ids = _loop_net(m, (0.5, 0.5), 0.3)
    rng = np.random.default_rng(0)
    for name in ("a", "b", "c"):
        for i in ids[::3]:
            net.set_weight(name, i, rng.uniform())
    together = parametrize(m, net)
    for name in ("a", "b", "c"):
        alone = parametrize(m, net, maps=[name], binding=together.binding)
        assert abs(alone[name] - together[name]).max() < 1e-13


def test_weight_edit_reuses_the_factorization():
    m = grid_mesh(20, 20)
    net, ids = _loop_net(m, (0.5, 0.5), 0.3)
    net.set_weight("u", ids[0], 1.0)
    net.set_weight("u", ids[6], 0.0)
    first = parametrize(m, net)
    before = SparseCholesky.factorizations
    net.set_weight("u", ids[3], 0.25)
    again = parametrize(m, net, binding=first.binding)
    assert SparseCholesky.factorizations == before
    assert not np.allclose(again["u"], first["u"])
    fresh = parametrize(m, net)
    assert SparseCholesky.factorizations == before + 1
    assert abs(fresh["u"] - again["u"]).max() < 1e-12


def test_binding_follows_a_structural_edit():
    m = grid_mesh(10, 10)
    net, ids = _loop_net(m, (0.5, 0.5), 0.3)
    net.set_weight("u", ids[0], 1.0)
    p = parametrize(m, net)
    net.insert_point("loop", 1, position=[0.8, 0.6, 0])
    edited = parametrize(m, net, binding=p.binding)
    assert edited.binding is p.binding and p.binding.revision == 1
    assert abs(edited["u"] - parametrize(m, net)["u"]).max() < 1e-10
    other, _ = _loop_net(m, (0.4, 0.5), 0.2)
    with pytest.raises(CurvenetError, match="another curvenet"):
        parametrize(m, other, binding=p.binding)


def test_unreached_component_gets_fill_and_is_reported():
    a = grid_mesh(10, 10)
    b = grid_mesh(4, 4)
    from facerig.mesh import PolyMesh
    m = PolyMesh(np.vstack([a.points, b.points + [3, 0, 0]]),
                 np.concatenate([a.face_counts, b.face_counts]),
                 np.concatenate([a.face_indices, b.face_indices + a.n_points]))
    net, ids = _loop_net(m, (0.5, 0.5), 0.3)
    net.set_weight("u", ids[0], 1.0)
    p = parametrize(m, net, fill=-7.0)
    assert p.unreached == [1]
    assert (p["u"][a.n_points:] == -7.0).all()
    assert np.isfinite(p["u"]).all()
    assert abs(p["u"][: a.n_points] - 1.0).max() < 1e-9


def test_residuals_are_small_on_consistent_data():
    m = grid_mesh(30, 30)
    net, ids = _loop_net(m, (0.5, 0.5), 0.3)
    for i in ids:
        net.set_weight("c", i, 2.0)
    p = parametrize(m, net)
    assert p.residuals["c"].shape == (p.binding.raster.n_samples,)
    assert p.residuals["c"].max() < 1e-9
    assert np.allclose(p["c"][~p.binding.held], 2.0)
    # Inconsistent data: the residuals are |B x − S w|, and not small.
    net.set_weight("c", ids[0], 0.0)
    q = parametrize(m, net)
    Sw = q.binding.S @ net.weight_matrix(["c"])[:, 0]
    np.testing.assert_allclose(q.residuals["c"], abs(q.binding.B @ q["c"] - Sw), atol=1e-15)
    assert q.residuals["c"].max() > 1e-6


def test_face_maps_stay_near_their_range_on_ict(ict_mesh, ict_landmarks):
    """Measured bounds, not the ideal [min w, max w]: soft barycentric constraints
    make a map overshoot where it has a gradient across a curve (the outer vertex
    of a triangle the curve crosses compensates the inner one), by about
    gradient × edge / 2 — here, radial past its anchor loop."""
    from rigs.face import find_lip_seam, open_mouth, refit_template
    seam = find_lip_seam(ict_mesh, ict_landmarks)
    mesh, _ = open_mouth(ict_mesh, seam)
    net, _ = refit_template(mesh, ict_landmarks, seam)
    p = parametrize(mesh, net)
    W = net.weight_matrix()
    Sw = p.binding.S @ W
    reached = ~p.binding.held
    # Against the sample values Sw, and against the control values w (the
    # Catmull-Rom stencil itself overshoots w: v drops from 1 to ½ toward the corners).
    # Measured: u 0.0014 / 0.0042, v 0.015 / 0.035, radial 0.085, depth 0.0016.
    bound_sw = {"u": 0.005, "v": 0.02, "depth": 0.005, "radial": 0.1}
    bound_w = {"u": 0.005, "v": 0.05, "depth": 0.005, "radial": 0.1}
    for k, name in enumerate(net.map_names):
        x = p[name][reached]
        for vals, bound in ((Sw[:, k], bound_sw), (W[:, k], bound_w)):
            lo, hi = vals.min(), vals.max()
            over = max(lo - x.min(), x.max() - hi, 0.0) / (hi - lo)
            assert over < bound[name], (name, over)
    assert len(p.unreached) > 40 and (p["u"][p.binding.held] == 0).all()
