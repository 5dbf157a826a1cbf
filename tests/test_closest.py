import numpy as np

from facerig.closest import SurfaceLocator
from facerig.mesh import PolyMesh
from tests.conftest import grid_mesh


def _dense_samples(mesh, k=24):
    """Points spread over every fan triangle, for a brute-force reference distance."""
    tri, _ = mesh.triangles
    u, v = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    keep = u + v <= 1
    bary = np.stack([1 - u[keep] - v[keep], u[keep], v[keep]], 1)
    return np.einsum("sk,tkd->tsd", bary, mesh.points[tri]).reshape(-1, 3)


def test_closest_points_on_a_bumpy_polygon_mesh():
    m = grid_mesh(8, 8, "mixed", jitter=0.3)
    P = np.array(m.points)
    P[:, 2] = 0.2 * np.sin(4 * P[:, 0]) * np.cos(3 * P[:, 1])
    m = m.with_points(P)
    q = np.random.default_rng(0).uniform([-0.2, -0.2, -0.5], [1.2, 1.2, 0.5], (200, 3))
    hit = SurfaceLocator(m).project(q)
    # On the surface: the barycentric combination reproduces the point.
    assert abs(hit.matrix(m.n_points) @ m.points - hit.positions).max() < 1e-12
    assert np.allclose(np.linalg.norm(q - hit.positions, axis=1), hit.distance)
    # No dense surface sample is closer than the returned point.
    S = _dense_samples(m)
    brute = np.sqrt(((q[:, None, :] - S[None]) ** 2).sum(-1)).min(axis=1)
    assert (hit.distance <= brute + 1e-12).all()
    assert (brute - hit.distance).max() < 0.02
    # Weights live on the corners of the polygon reported.
    for f, vids in zip(hit.face, hit.vertices):
        corners = m.face_indices[m.face_offsets[f]:m.face_offsets[f + 1]]
        assert set(vids) <= set(corners)


def test_query_on_vertex_and_off_mesh():
    m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    hit = SurfaceLocator(m).project([[1, 1, 0], [3, 0.5, 0], [0.5, 0.5, -2]])
    assert np.allclose(hit.positions, [[1, 1, 0], [1, 0.5, 0], [0.5, 0.5, 0]])
    assert np.allclose(hit.distance, [0, 2, 2])
    assert np.allclose(hit.weights.sum(axis=1), 1)
