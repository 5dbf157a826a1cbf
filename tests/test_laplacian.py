import numpy as np
import pytest
import scipy.sparse as sp

from facerig.laplacian import polygon_laplacian
from facerig.mesh import PolyMesh
from tests.conftest import grid_mesh


def _curved(mesh):
    """Lift a planar grid onto a bumpy surface so faces are non-planar."""
    P = np.array(mesh.points)
    P[:, 2] = 0.3 * np.sin(3 * P[:, 0]) * np.cos(2 * P[:, 1])
    return mesh.with_points(P)


@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_symmetric_psd_zero_rows(kind):
    m = _curved(grid_mesh(10, 8, kind, jitter=0.3))
    L = polygon_laplacian(m)
    assert abs(L - L.T).max() == 0
    assert abs(L @ np.ones(m.n_points)).max() < 1e-12
    evals = np.linalg.eigvalsh(L.toarray())
    assert evals.min() > -1e-10 * evals.max()
    # One zero eigenvalue for one connected component.
    assert (evals < 1e-9 * evals.max()).sum() == 1


@pytest.mark.parametrize("kind", ["quad", "mixed"])
def test_linear_precision_on_planar_polygons(kind):
    m = grid_mesh(10, 8, kind, jitter=0.35)
    L = polygon_laplacian(m)
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=3)
    u = a * m.points[:, 0] + b * m.points[:, 1] + c
    interior = np.ones(m.n_points, dtype=bool)
    interior[np.concatenate(m.boundary_loops)] = False
    assert abs((L @ u)[interior]).max() < 1e-11


def test_equals_minus_cotmatrix_on_triangles():
    igl = pytest.importorskip("igl")
    m = _curved(grid_mesh(9, 7, "tri", jitter=0.3))
    tri = m.face_indices.reshape(-1, 3)
    C = igl.cotmatrix(np.array(m.points), tri)
    assert abs(polygon_laplacian(m) + C).max() < 1e-12


def test_equals_lagrange_polyddg_on_mixed_polygons():
    lagrange = pytest.importorskip("lagrange")
    m = _curved(grid_mesh(11, 9, "mixed", jitter=0.3))
    assert set(np.unique(m.face_counts)) == {3, 4, 6}
    lm = lagrange.SurfaceMesh()
    lm.add_vertices(np.array(m.points))
    lm.add_hybrid(np.array(m.face_counts, dtype=np.uint32), np.array(m.face_indices, dtype=np.uint32))
    R = lagrange.polyddg.DifferentialOperators(lm).laplacian(beta=1)
    L = polygon_laplacian(m)
    assert abs(L - R).max() < 1e-10 * max(1.0, abs(R).max())


def test_equals_lagrange_on_ict(ict_mesh):
    lagrange = pytest.importorskip("lagrange")
    lm = lagrange.SurfaceMesh()
    lm.add_vertices(np.array(ict_mesh.points))
    lm.add_hybrid(np.array(ict_mesh.face_counts, dtype=np.uint32),
                  np.array(ict_mesh.face_indices, dtype=np.uint32))
    R = lagrange.polyddg.DifferentialOperators(lm).laplacian(beta=1)
    assert abs(polygon_laplacian(ict_mesh) - R).max() < 1e-10 * abs(R).max()


def test_degenerate_face_stays_finite():
    # A quad whose corners are collinear has zero area.
    P = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [3, 0, 0]]
    m = PolyMesh(P, [4, 3], [0, 1, 2, 3, 1, 4, 5])
    with pytest.warns(UserWarning, match="zero area"):
        L = polygon_laplacian(m)
    assert np.isfinite(L.data).all()
    assert abs(L @ np.ones(6)).max() < 1e-12
    assert abs(L - L.T).max() == 0
    assert isinstance(L, sp.csr_matrix)


def _reference_laplacian(mesh):
    """The whole-array assembly the compiled one replaced: face_stiffness + COO sum."""
    from facerig.laplacian import face_stiffness
    offsets, counts = mesh.face_offsets, mesh.face_counts
    eps = 1e-12 * mesh.mean_edge_length() ** 2
    rows, cols, vals = [], [], []
    for n in np.unique(counts):
        faces = np.flatnonzero(counts == n)
        idx = mesh.face_indices[offsets[faces][:, None] + np.arange(n)]
        rows.append(np.repeat(idx, n, axis=1).ravel())
        cols.append(np.tile(idx, (1, n)).ravel())
        vals.append(face_stiffness(mesh.points[idx], 1.0, eps).ravel())
    L = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(mesh.n_points,) * 2).tocsr()
    return (L + L.T) * 0.5


@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_compiled_assembly_equals_the_whole_array_one(kind):
    m = _curved(grid_mesh(13, 11, kind, jitter=0.3))
    R = _reference_laplacian(m)
    assert abs(polygon_laplacian(m) - R).max() <= 1e-12 * abs(R).max()


def test_compiled_assembly_equals_the_whole_array_one_on_ict(ict_mesh):
    R = _reference_laplacian(ict_mesh)
    assert abs(polygon_laplacian(ict_mesh) - R).max() <= 1e-12 * abs(R).max()


def test_pattern_keeps_zero_weights_and_the_diagonal():
    # The right angle's opposite edge has cotangent weight exactly 0, and point 3 is
    # on no face: both keep their place in the pattern.
    m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], [3], [0, 1, 2])
    L = polygon_laplacian(m)
    assert L.nnz == 10 and L[1, 2] == 0 and L[3, 3] == 0
    assert np.diff(L.indptr).tolist() == [3, 3, 3, 1]
