"""Shared fixtures: the real meshes of ../shared/assets (skipped when absent)."""

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

# usd-core bundles an older TBB; lagrange (a test reference) needs the newer one it
# ships, so it must be loaded before anything imports pxr.
if importlib.util.find_spec("lagrange") is not None:
    import lagrange  # noqa: F401

from facerig.mesh import PolyMesh  # noqa: E402


def assets_dir() -> Path:
    """Where the shared test meshes live (``FACERIG_ASSETS`` overrides)."""
    env = os.environ.get("FACERIG_ASSETS")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "assets"


def asset(*parts) -> Path:
    """Path of an asset file, skipping the test when it is not there."""
    p = assets_dir().joinpath(*parts)
    if not p.exists():
        pytest.skip(f"asset {p} not available")
    return p


def _read(*parts) -> PolyMesh:
    from facerig.io import read_mesh
    return read_mesh(asset(*parts))


@pytest.fixture(scope="session")
def ict_mesh() -> PolyMesh:
    return _read("ict_facekit", "generic_neutral_mesh.obj")


@pytest.fixture(scope="session")
def ict_landmarks() -> dict:
    return json.loads(asset("ict_facekit", "landmarks.json").read_text())["landmarks"]


@pytest.fixture(scope="session")
def mediapipe_mesh() -> PolyMesh:
    return _read("mediapipe_canonical", "canonical_face_model.obj")


@pytest.fixture(scope="session")
def makehuman_head() -> PolyMesh:
    """The MakeHuman head: body faces with every vertex above y = 5.9, compacted."""
    body = _read("makehuman_base", "base.obj")
    counts, idx = body.face_counts, body.face_indices
    face_of = np.repeat(np.arange(body.n_faces), counts)
    low = np.zeros(body.n_faces, dtype=bool)
    np.logical_or.at(low, face_of, (body.points[idx, 1] <= 5.9) | (idx > 13379))
    keep_c = ~low[face_of]
    used = np.unique(idx[keep_c])
    remap = np.full(body.n_points, -1)
    remap[used] = np.arange(len(used))
    return PolyMesh(body.points[used], counts[~low], remap[idx[keep_c]])


def grid_mesh(nx: int = 12, ny: int = 10, kind: str = "quad", jitter: float = 0.0,
              seed: int = 0) -> PolyMesh:
    """A planar grid in z = 0 over [0, 1]², as quads, triangles or mixed polygons.

    ``kind="mixed"`` merges some quad pairs into hexagons and splits others
    into triangles, so the mesh has triangles, quads and hexagons.
    """
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.linspace(0, 1, nx + 1), np.linspace(0, 1, ny + 1), indexing="xy")
    P = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1)
    interior = (P[:, 0] > 0) & (P[:, 0] < 1) & (P[:, 1] > 0) & (P[:, 1] < 1)
    P[interior, :2] += jitter / nx * rng.uniform(-1, 1, (interior.sum(), 2))
    vid = lambda i, j: j * (nx + 1) + i  # noqa: E731
    faces = []
    for j in range(ny):
        i = 0
        while i < nx:
            a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            if kind == "tri" or (kind == "mixed" and (i + j) % 3 == 0):
                faces += [[a, b, c], [a, c, d]]
            elif kind == "mixed" and (i + j) % 3 == 1 and i + 1 < nx:
                e, f = vid(i + 2, j), vid(i + 2, j + 1)
                faces.append([a, b, e, f, c, d])
                i += 1
            else:
                faces.append([a, b, c, d])
            i += 1
    return PolyMesh(P, [len(f) for f in faces], np.concatenate(faces))


def self_intersecting_faces(mesh: PolyMesh, points=None, faces=None) -> np.ndarray:
    """Polygons of ``mesh`` (at ``points``) that intersect another, per pymeshlab.

    With ``faces`` (a boolean mask), only those polygons are tested, against each
    other: the skin against itself, not the lips against the teeth.
    """
    import pymeshlab
    tri, tri_face = mesh.triangles
    if faces is not None:
        keep = np.asarray(faces)[tri_face]
        tri, tri_face = tri[keep], tri_face[keep]
    P = np.array(mesh.points if points is None else points)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=P, face_matrix=tri.astype(np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    hit = np.zeros(mesh.n_faces, dtype=bool)
    hit[tri_face[ms.current_mesh().face_selection_array()]] = True
    return hit


# Face rigs on the four meshes, built once per session (each build factorizes).

@pytest.fixture(scope="session")
def default_rig():
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(3000)
    return build(mesh, default_landmarks(mesh))


@pytest.fixture(scope="session")
def ict_rig(ict_mesh):
    from rigs.face import build
    return build(ict_mesh, asset("ict_facekit", "landmarks.json"))


@pytest.fixture(scope="session")
def mediapipe_rig(mediapipe_mesh):
    from rigs.face import build
    return build(mediapipe_mesh, asset("mediapipe_canonical", "landmarks.json"))


@pytest.fixture(scope="session")
def makehuman_rig(makehuman_head):
    from rigs.face import build
    return build(makehuman_head, asset("makehuman_base", "landmarks.json"))
