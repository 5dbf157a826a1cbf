"""A binding follows its net's structural edits, reusing the mesh's analysis."""

import numpy as np
import pytest
import scipy.sparse as sp

from facerig.binding import Binding
from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError, FacerigError
from facerig.mesh import PolyMesh
from facerig.solver import SparseCholesky, SymbolicCholesky, pardiso_available
from tests.conftest import grid_mesh


def _two_parts():
    """A bumpy mixed grid and, beside it, a small grid no first curve reaches."""
    a = grid_mesh(16, 14, "mixed", jitter=0.3)
    P = np.array(a.points)
    P[:, 2] = 0.2 * np.sin(3 * P[:, 0]) * np.cos(2 * P[:, 1])
    b = grid_mesh(4, 4)
    Q = np.array(b.points) * 0.3 + [1.5, 0.2, 0.0]
    return PolyMesh(np.vstack([P, Q]), np.concatenate([a.face_counts, b.face_counts]),
                    np.concatenate([a.face_indices, b.face_indices + a.n_points]))


def _net(mesh):
    net = Curvenet(mesh)
    th = np.linspace(0, 2 * np.pi, 11)[:-1]
    ids = net.add_points(positions=np.stack([0.5 + 0.3 * np.cos(th), 0.5 + 0.3 * np.sin(th),
                                             0 * th], 1), component=0)
    net.add_curve(ids, closed=True, name="loop")
    spoke = net.add_points(positions=[[0.5, 0.5, 0.0], [0.5, 0.65, 0.0]], component=0)
    net.add_curve([*spoke, ids[2]], name="spoke")
    net.set_weight("u", ids[0], 1.0)
    net.set_weight("u", spoke[0], 0.0)
    net.set_weight("v", ids[5], 2.0)
    net.set_weight("v", spoke[0], -1.0)
    return net


def _maps(binding, net):
    return binding.solve(binding.S @ net.weight_matrix())


def _weights_by_place(net):
    X = net.rest_positions
    return {(m, tuple(X[i].round(9))): v for m in net.map_names for i, v in net.set_values(m).items()}


def _one_go(mesh, net):
    """The same points, curves and weights, built from scratch."""
    fresh = Curvenet.from_json(net.to_json(), mesh)
    return _maps(Binding(mesh, fresh), fresh)


@pytest.fixture
def counted():
    """A bound net, and the symbolic analysis whose runs it counts (its own, not class-wide)."""
    if not pardiso_available():
        pytest.skip("MKL's PARDISO is not available: no separate symbolic analysis")
    mesh = _two_parts()
    net = _net(mesh)
    binding = Binding(mesh, net)
    return mesh, net, binding, binding.symbolic


def _edits(mesh, net):
    """Structural edits, each a callable on the net."""
    def add_curve():
        ids = net.add_points(positions=[[1.55, 0.25, 0.0], [1.7, 0.4, 0.0], [1.8, 0.3, 0.0]],
                             component=1)
        net.add_curve(ids, name="far")
        net.set_weight("u", ids[0], 0.5)
        net.set_weight("v", ids[0], 0.5)

    return {
        "insert_point": lambda: net.insert_point("loop", 3, position=[0.83, 0.55, 0.0]),
        "move_point": lambda: net.move_point(net.curve("spoke").points[1], position=[0.45, 0.7, 0.0]),
        "add_curve (reaches a held part)": add_curve,
        "add_point (on no curve)": lambda: net.add_point(position=[0.1, 0.1, 0.0]),
        "remove_point": lambda: net.remove_point(net.curve("loop").points[4]),
        "remove_curve": lambda: net.remove_curve("far"),
    }


def test_edited_net_equals_net_built_in_one_go(counted):
    mesh, net, binding, symbolic = counted
    before = _maps(binding, net)
    assert binding.unreached == [1]
    for name, edit in _edits(mesh, net).items():
        kept = _weights_by_place(net)
        edit()
        got = _maps(binding, net)
        ref = _one_go(mesh, net)
        assert np.abs(got - ref).max() <= 1e-10 * max(1.0, np.abs(ref).max()), name
        # Every hand-set weight stays on its point (points are renumbered by a removal).
        assert kept.items() <= _weights_by_place(net).items(), name
        if name == "add_curve (reaches a held part)":
            assert binding.unreached == [] and not binding.held.any()
    assert not np.allclose(got[: len(before)], before)
    assert binding.unreached == [1] and binding.held[-25:].all()


def test_symbolic_analysis_runs_once_for_every_edit(counted):
    mesh, net, binding, symbolic = counted
    # The first factorization is cholespy's (faster solves for posing); edits refactorize on PARDISO.
    assert (symbolic.analyses, symbolic.factorizations) == (1, 0)
    edits = _edits(mesh, net)
    for edit in edits.values():
        edit()
        binding.solve(binding.S @ net.weight_matrix())
    assert symbolic.analyses == 1
    assert symbolic.factorizations == len(edits)
    assert binding.revision == len(edits) and binding.symbolic is symbolic
    # A weight edit refactorizes nothing.
    net.set_weight("u", 0, 0.25)
    binding.solve(binding.S @ net.weight_matrix())
    assert symbolic.factorizations == len(edits)


def test_system_keeps_the_laplacian_pattern(counted):
    mesh, net, binding, _ = counted
    L = binding.L
    structure = lambda M: (M.indptr.tolist(), M.indices.tolist())  # noqa: E731
    first = binding.A
    assert binding.held.any()
    net.insert_point("loop", 1, position=[0.78, 0.62, 0.0])
    _edits(mesh, net)["add_curve (reaches a held part)"]()
    second = binding.A
    assert structure(first) == structure(second) == structure(L)
    # The values are L + κBᵀB off the held rows, the identity on them.
    B = binding.B
    ref = (L + binding.kappa * (B.T @ B)).toarray()
    assert not binding.held.any()
    assert np.abs(binding.A.toarray() - ref).max() < 1e-12 * np.abs(ref).max()


def test_outside_the_pattern_is_refused():
    if not pardiso_available():
        pytest.skip("MKL's PARDISO is not available")
    s = SymbolicCholesky(sp.csr_matrix(np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]])))
    with pytest.raises(FacerigError, match=r"entry \(0, 2\) lies outside"):
        s.slots([0], [2])
    with pytest.raises(FacerigError, match="lacks diagonal entry 1"):
        SymbolicCholesky(sp.csr_matrix(np.array([[1.0, 0.0], [0.0, 0.0]])))


def test_replaced_factor_refuses_to_solve():
    if not pardiso_available():
        pytest.skip("MKL's PARDISO is not available")
    A = sp.csr_matrix(np.array([[4.0, 1.0], [1.0, 3.0]]))
    s = SymbolicCholesky(A, ordering="mindegree")
    old = s.factorize(s.values(A))
    new = s.factorize(2 * s.values(A))
    np.testing.assert_allclose(A @ new.solve(np.array([2.0, 4.0])), [1.0, 2.0], atol=1e-14)
    with pytest.raises(FacerigError, match="replaced"):
        old.solve(np.ones(2))
    with pytest.raises(FacerigError, match="not positive definite|zero pivot|failed"):
        s.factorize(s.values(sp.csr_matrix(np.array([[1.0, 2.0], [2.0, 1.0]]))))


def test_cholespy_fallback_gives_the_same_maps(monkeypatch):
    mesh = _two_parts()
    net = _net(mesh)
    with_pardiso = _maps(Binding(mesh, net), net)
    monkeypatch.setenv("FACERIG_SOLVER", "cholespy")
    b = Binding(mesh, net)
    assert b.symbolic is None
    np.testing.assert_allclose(_maps(b, net), with_pardiso, atol=1e-10)
    net.insert_point("loop", 2, position=[0.8, 0.6, 0.0])
    np.testing.assert_allclose(_maps(b, net), _one_go(mesh, net), atol=1e-10)


def test_removing_a_point_a_curve_needs_is_refused():
    mesh = _two_parts()
    net = _net(mesh)
    with pytest.raises(CurvenetError, match="curve 'spoke'"):
        for _ in range(2):
            net.remove_point(net.curve("spoke").points[0])
    assert len(net.curve("spoke").points) == 2


def _add_cheek_curve(net, frame):
    """A new open curve from the end of spoke0, out along the mouth's x axis, on the skin."""
    start = net.curve("spoke0").points[-1]
    X = net.rest_positions
    comp = int(net.mesh.components[net.bindings()[1][start, 0]])
    step = 0.25 * frame.half_width * np.asarray(frame.x)
    ids = net.add_points(positions=[X[start] + k * step for k in (1, 2, 3)], component=comp)
    return net.add_curve([start, *ids], name="cheek")


def test_face_rig_edit_adds_a_curve_and_poses_as_built_in_one_go():
    from rigs import default_face, default_landmarks
    from rigs.face import build
    from rigs.face.rig import assemble

    mesh = default_face(3000)
    built = build(mesh, default_landmarks(mesh))
    plain = lambda net: assemble(built.mesh, net, built.frame, dict(built.metadata),  # noqa: E731
                                 kappa=built.binding.kappa, density=built.binding.density,
                                 contact=False, untangle=False)
    rig = plain(Curvenet.from_json(built.curvenet.to_json(), built.mesh))
    before = rig.pose(smile_l=1.0, jaw_open=0.5)
    factorized = SparseCholesky.factorizations
    with rig.edit() as net:
        _add_cheek_curve(net, rig.frame)
    edited = rig.pose(smile_l=1.0, jaw_open=0.5)
    # One factorization serves the edited rig's maps and its mover's frames.
    assert SparseCholesky.factorizations == factorized + 1
    once = plain(Curvenet.from_json(rig.curvenet.to_json(), rig.mesh)).pose(smile_l=1.0, jaw_open=0.5)
    scale = np.abs(once - rig.mesh.points).max()
    assert np.abs(edited - once).max() <= 1e-10 * max(scale, 1.0)
    assert np.abs(edited - before).max() > 1e-6 * scale
    assert rig.binding.revision == 1
    assert "cheek" in [c.name for c in rig.graph.nodes["mover"].mover.curvenet.curves]


def test_solves_are_bit_identical_whatever_the_alignment():
    # MKL's loops take alignment-dependent paths; the solver hands it aligned
    # copies, so a solve does not depend on where numpy put the arrays.
    if not pardiso_available():
        pytest.skip("MKL's PARDISO is not available")
    mesh = _two_parts()
    binding = Binding(mesh, _net(mesh))
    rhs = np.random.default_rng(3).standard_normal((mesh.n_points, 3))
    s = binding.symbolic
    values = s.values(binding.A)
    out = []
    for shift in range(4):
        v = np.zeros(len(values) + shift)[shift:]
        v[:] = values
        r = np.zeros(rhs.size + shift)[shift:].reshape(rhs.shape)
        r[:] = rhs
        out.append(s.factorize(v).solve(r))
    assert all(np.array_equal(out[0], x) for x in out[1:])
    np.testing.assert_allclose(binding.A @ out[0], rhs, atol=1e-9)
