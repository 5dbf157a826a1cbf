"""Tests for deformers.skin: weights, LBS, drivers and the UsdSkel round trip."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from deformers.skin import (
    JawDriver,
    JawNode,
    LinearBlendSkin,
    Skeleton,
    SkinNode,
    SkinWeights,
    hinge,
    rotation_about,
    skin,
    write_usdskel,
)
from facerig.errors import FormatError, RigError
from facerig.graph import Graph


def rigid(rng) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    m[:3, 3] = rng.normal(size=3)
    return m


@pytest.fixture
def face():
    """A 4-joint skeleton (head, jaw, two lips) with random rest transforms and weights."""
    rng = np.random.default_rng(7)
    names = ["head", "jaw", "lip_l", "lip_r"]
    parents = [-1, 0, 1, 0]
    sk = Skeleton(names, parents, np.stack([rigid(rng) for _ in names]))
    pts = rng.uniform(-1, 1, size=(300, 3))
    dense = rng.uniform(size=(300, 4)) * (rng.uniform(size=(300, 4)) < 0.6)
    dense[np.arange(300), rng.integers(0, 4, 300)] += 0.1  # every point has an influence
    return sk, pts, SkinWeights.from_dense(dense, normalize=True), rng


# ---------------------------------------------------------------------- weights


def test_weights_must_sum_to_one_and_error_names_point():
    dense = np.full((5, 2), 0.5)
    dense[3] = [0.5, 0.4]
    with pytest.raises(RigError, match="point 3 sum to 0.9"):
        SkinWeights.from_dense(dense)
    w = SkinWeights.from_dense(dense, normalize=True)
    np.testing.assert_allclose(w.matrix.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(w.matrix[3].toarray(), [[0.5 / 0.9, 0.4 / 0.9]])


def test_weights_within_tolerance_are_accepted_and_rescaled():
    w = SkinWeights.from_dense([[0.5, 0.5 + 5e-10]])
    assert abs(w.matrix.sum() - 1.0) < 1e-15


def test_zero_row_fails_even_when_normalizing():
    with pytest.raises(RigError, match="point 1 sum to 0"):
        SkinWeights.from_dense([[1.0, 0.0], [0.0, 0.0]], normalize=True)


def test_negative_and_nonfinite_weights_name_point_and_joint():
    with pytest.raises(RigError, match="point 1 on joint 0 is negative"):
        SkinWeights.from_dense([[1.0, 0.0], [-0.5, 1.5]])
    with pytest.raises(RigError, match="point 0 on joint 1 is not finite"):
        SkinWeights.from_dense([[1.0, np.nan]])


def test_influence_indices_out_of_range_name_point_and_joint():
    with pytest.raises(RigError, match="point 2 influence 1 names joint 5"):
        SkinWeights.from_influences([[0, 1], [1, 0], [0, 5]], np.full((3, 2), 0.5), 3)
    with pytest.raises(RigError, match="joint -1"):
        SkinWeights.from_influences([[-1]], [[1.0]], 3)


def test_influences_round_trip_and_duplicates_add():
    w = SkinWeights.from_influences([[2, 2], [0, 1]], [[0.25, 0.75], [0.5, 0.5]], 3)
    np.testing.assert_array_equal(w.matrix.toarray(), [[0, 0, 1], [0.5, 0.5, 0]])
    idx, wts = w.to_influences(k=3)
    again = SkinWeights.from_influences(idx, wts, 3)
    np.testing.assert_array_equal(again.matrix.toarray(), w.matrix.toarray())
    with pytest.raises(RigError, match="more than k=1"):
        w.to_influences(k=1)


# --------------------------------------------------------------------- skeleton


def test_skeleton_fk_and_local_are_inverse(face):
    sk, _, _, rng = face
    local = np.stack([rigid(rng) for _ in range(sk.n_joints)])
    world = sk.world(local)
    np.testing.assert_allclose(world[2], local[0] @ local[1] @ local[2], atol=1e-14)
    np.testing.assert_allclose(sk.local(world), local, atol=1e-13)
    again = Skeleton.from_world(sk.names, sk.parents, sk.rest_world())
    np.testing.assert_allclose(again.rest_local, sk.rest_local, atol=1e-13)
    assert sk.joint_paths() == ["head", "head/jaw", "head/jaw/lip_l", "head/lip_r"]


def test_skeleton_validation():
    eye = np.tile(np.eye(4), (2, 1, 1))
    with pytest.raises(RigError, match="joint 0 .*'a'.* parent 1"):
        Skeleton(["a", "b"], [1, -1], eye)
    with pytest.raises(RigError, match="'a' appears twice"):
        Skeleton(["a", "a"], [-1, 0], eye)
    row = eye.copy()
    row[1, 3, :3] = [1, 2, 3]  # a USD-style row-vector matrix
    with pytest.raises(RigError, match="transform 1 is not affine"):
        Skeleton(["a", "b"], [-1, 0], row)
    with pytest.raises(RigError, match="no joint named 'c'"):
        Skeleton(["a", "b"], [-1, 0], eye).index("c")


# ---------------------------------------------------------------------- skinning


def test_identity_pose_gives_rest_points(face):
    sk, pts, w, _ = face
    lbs = LinearBlendSkin(pts, w, sk)
    np.testing.assert_array_equal(lbs.deform(sk.rest_world()), pts)
    np.testing.assert_array_equal(skin(pts, w, sk.rest_world(), sk.rest_world()), pts)


def test_points_on_joints_at_rest_do_not_move(face):
    sk, pts, w, rng = face
    posed = sk.rest_world()
    posed[3] = rigid(rng) @ posed[3]  # only lip_r moves
    moved = LinearBlendSkin(pts, w, sk).deform(posed)
    still = w.matrix[:, 3].toarray().ravel() == 0
    assert 0 < still.sum() < len(pts)
    np.testing.assert_array_equal(moved[still], pts[still])


def test_rigid_motion_of_all_joints_moves_points_rigidly(face):
    sk, pts, w, rng = face
    lbs = LinearBlendSkin(pts, w, sk)
    for _ in range(5):
        g = rigid(rng)
        moved = lbs.deform(g @ sk.rest_world())
        expected = pts @ g[:3, :3].T + g[:3, 3]
        err = np.abs(moved - expected).max() / np.abs(expected).max()
        assert err < 1e-12


def test_single_joint_weighted_one_moves_points_rigidly(face):
    sk, pts, _, rng = face
    dense = np.zeros((len(pts), sk.n_joints))
    dense[:, 2] = 1.0
    w = SkinWeights.from_dense(dense)
    posed = np.stack([rigid(rng) for _ in range(sk.n_joints)])
    moved = LinearBlendSkin(pts, w, sk).deform(posed)
    d = posed[2] @ np.linalg.inv(sk.rest_world()[2])
    np.testing.assert_allclose(moved, pts @ d[:3, :3].T + d[:3, 3], atol=1e-12)
    # Rigid: pairwise distances are kept.
    np.testing.assert_allclose(
        np.linalg.norm(moved[1:] - moved[0], axis=1),
        np.linalg.norm(pts[1:] - pts[0], axis=1),
        atol=1e-12,
    )


def test_skin_matches_per_point_formula(face):
    sk, pts, w, rng = face
    posed = np.stack([rigid(rng) for _ in range(sk.n_joints)])
    dense = w.matrix.toarray()
    mats = posed @ np.linalg.inv(sk.rest_world())
    xh = np.c_[pts, np.ones(len(pts))]
    expected = np.einsum("ij,jrc,ic->ir", dense, mats[:, :3, :], xh)
    np.testing.assert_allclose(skin(pts, w, sk.rest_world(), posed), expected, atol=1e-13)


def test_mismatched_counts_are_reported(face):
    sk, pts, w, _ = face
    with pytest.raises(RigError, match="weights cover 300 points, the mesh has 299"):
        LinearBlendSkin(pts[:-1], w, sk)
    with pytest.raises(RigError, match=r"posed_world must have shape \(4, 4, 4\)"):
        LinearBlendSkin(pts, w, sk).deform(np.eye(4)[None])


# ----------------------------------------------------------------------- drivers


def test_hinge_keeps_axis_points_fixed():
    rng = np.random.default_rng(3)
    axis, pivot = rng.normal(size=3), rng.normal(size=3)
    rest = rigid(rng)
    posed = hinge(rest, axis, pivot, 0.7)
    sk = Skeleton(["j"], [-1], rest[None])
    on_axis = pivot + np.linspace(-2, 2, 9)[:, None] * axis
    w = SkinWeights.from_dense(np.ones((9, 1)))
    np.testing.assert_allclose(LinearBlendSkin(on_axis, w, sk).deform(posed[None]), on_axis, atol=1e-12)
    off = pivot + np.cross(axis, [1.0, 0, 0])
    moved = (rotation_about(axis, pivot, 0.7) @ np.r_[off, 1.0])[:3]
    assert np.linalg.norm(moved - off) > 0.1
    np.testing.assert_allclose(posed, rotation_about(axis, pivot, 0.7) @ rest, atol=1e-14)


def test_rotation_about_is_right_handed():
    r = rotation_about([0, 0, 2.0], [0, 0, 0], np.pi / 2)
    np.testing.assert_allclose(r @ [1.0, 0, 0, 1], [0, 1, 0, 1], atol=1e-15)


def jaw_rig():
    rest = np.tile(np.eye(4), (3, 1, 1))
    rest[1, :3, 3] = [0, -1, 0.5]  # jaw, local to head
    rest[2, :3, 3] = [0, 0, 1.0]  # chin, local to jaw
    sk = Skeleton(["head", "jaw", "chin"], [-1, 0, 1], rest)
    return sk, JawDriver(
        sk, "jaw", pivot=[0, 0, 0], hinge_axis=[1, 0, 0], up_axis=[0, 1, 0],
        forward_axis=[0, 0, 1], open_gain=0.5, side_gain=0.2, side_slide=0.1, forward_gain=0.3,
    )


def test_jaw_rest_controls_give_rest_pose():
    sk, jaw = jaw_rig()
    np.testing.assert_array_equal(jaw.transforms(0.0, 0.0, 0.0), sk.rest_world())


def test_jaw_open_drops_chin_and_keeps_head():
    sk, jaw = jaw_rig()
    w = jaw.transforms(open=1.0)
    np.testing.assert_array_equal(w[0], sk.rest_world()[0])
    chin_rest, chin = sk.rest_world()[2, :3, 3], w[2, :3, 3]
    assert chin[1] < chin_rest[1]
    np.testing.assert_allclose(np.linalg.norm(chin), np.linalg.norm(chin_rest), atol=1e-14)
    # The chin rides rigidly on the jaw: its local transform is unchanged.
    np.testing.assert_allclose(sk.local(w)[2], sk.rest_local[2], atol=1e-14)


def test_jaw_side_and_forward_channels():
    sk, jaw = jaw_rig()
    rest = sk.rest_world()
    fwd = jaw.transforms(forward=2.0)
    np.testing.assert_allclose(fwd[1:, :3, 3] - rest[1:, :3, 3], [[0, 0, 0.6]] * 2, atol=1e-15)
    side = jaw.transforms(side=1.0)
    expected = rotation_about([0, 1, 0], [0, 0, 0], 0.2) @ rest[2]
    expected[:3, 3] += [0.1, 0, 0]
    np.testing.assert_allclose(side[2], expected, atol=1e-15)


def test_jaw_driver_validation():
    sk, _ = jaw_rig()
    with pytest.raises(RigError, match="no joint named 'mandible'"):
        JawDriver(sk, "mandible", [0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], 0.5)
    with pytest.raises(RigError, match="parallel"):
        JawDriver(sk, "jaw", [0, 0, 0], [0, 1, 0], [0, 2, 0], [0, 0, 1], 0.5)


# ------------------------------------------------------------------------- nodes


def jaw_graph():
    sk, jaw = jaw_rig()
    pts, _, _ = grid_mesh(4)
    dense = np.zeros((len(pts), 3))
    dense[:, 0] = np.linspace(0, 1, len(pts))
    dense[:, 2] = 1 - dense[:, 0]
    lbs = LinearBlendSkin(pts, SkinWeights.from_dense(dense), sk)
    g = Graph()
    g.add(JawNode(jaw), "jaw")
    g.add(SkinNode(lbs), "skin")
    g.connect("jaw.transforms", "skin.transforms")
    return g, jaw, lbs


def test_nodes_pose_the_mesh_and_recompute_on_change():
    g, jaw, lbs = jaw_graph()
    np.testing.assert_array_equal(g.get("skin.points"), lbs.points_rest)
    g.set("jaw.open", 0.8)
    g.set("jaw.forward", 0.2)
    np.testing.assert_array_equal(g.get("skin.points"), lbs.deform(jaw.transforms(0.8, 0.0, 0.2)))
    g.reset_stats()
    g.get("skin.points")
    assert g.stats()["skin"]["computes"] == 0


def test_nodes_round_trip_through_json(tmp_path):
    g, _, _ = jaw_graph()
    g.set("jaw.open", 0.3)
    g.set("jaw.side", -0.5)
    g.save(tmp_path / "jaw.json")
    again = Graph.load(tmp_path / "jaw.json")
    assert again.nodes["jaw"].driver.side_slide == g.nodes["jaw"].driver.side_slide
    np.testing.assert_array_equal(again.get("skin.points"), g.get("skin.points"))


def test_malformed_node_data_is_a_format_error():
    g, _, _ = jaw_graph()
    arrays: dict = {}
    data = g.to_json(arrays)
    del data["nodes"][0]["data"]["pivot"]
    with pytest.raises(FormatError, match="JawNode.*pivot"):
        Graph.from_json(data, arrays)
    arrays = {}
    data = g.to_json(arrays)
    arrays["nodes/skin/weights_data"] = -arrays["nodes/skin/weights_data"]
    with pytest.raises(FormatError, match="SkinNode.*negative"):
        Graph.from_json(data, arrays)


# --------------------------------------------------------------------------- USD


def grid_mesh(n: int = 6):
    """An n×n quad grid in the XZ plane at y = -1, below the jaw's pivot."""
    x, z = np.meshgrid(np.linspace(-1, 1, n), np.linspace(0, 2, n))
    pts = np.c_[x.ravel(), np.full(n * n, -1.0), z.ravel()]
    q = np.arange(n * n).reshape(n, n)
    quads = np.stack([q[:-1, :-1], q[:-1, 1:], q[1:, 1:], q[1:, :-1]], axis=-1).reshape(-1, 4)
    return pts, np.full(len(quads), 4), quads.ravel()


@pytest.mark.parametrize("rig", ["jaw", "random"])
@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_usdskel_bake_matches_skin(tmp_path, ext, rig):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom, UsdSkel

    rng = np.random.default_rng(11)
    if rig == "jaw":
        sk, jaw = jaw_rig()
        poses = [jaw.transforms(), jaw.transforms(1.0, 0.5, 0.5), jaw.transforms(-0.4, -1.0, 1.0)]
        poses[2][0] = rigid(rng) @ poses[2][0]  # head moves too, jaw keeps its world pose
    else:  # rotated bind transforms, every joint posed arbitrarily
        sk = Skeleton(["a", "b", "c", "d"], [-1, 0, 1, 0], np.stack([rigid(rng) for _ in range(4)]))
        poses = [np.stack([rigid(rng) for _ in range(4)]) for _ in range(3)]
    pts, counts, indices = grid_mesh()
    j = sk.n_joints
    dense = rng.uniform(size=(len(pts), j)) * (rng.uniform(size=(len(pts), j)) < 0.7) + 1e-3
    w = SkinWeights.from_dense(dense, normalize=True)

    out = tmp_path / f"jaw{ext}"
    assert write_usdskel(out, pts, counts, indices, w, sk, poses) == out
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary left

    usd = pytest.importorskip("facerig.usd")
    assert usd.check_compliance(out) == []

    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 24
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    mesh_prim = stage.GetPrimAtPath("/Root/Mesh")
    binding = UsdSkel.BindingAPI(mesh_prim)
    assert binding.GetJointIndicesPrimvar().GetElementSize() == w.to_influences()[0].shape[1]
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Root/Skeleton"))
    assert list(skel.GetJointsAttr().Get()) == sk.joint_paths()
    assert UsdSkel.BakeSkinning(UsdSkel.Root(stage.GetPrimAtPath("/Root")))
    mesh = UsdGeom.Mesh(mesh_prim)
    for f, posed in enumerate(poses):
        baked = np.array(mesh.GetPointsAttr().Get(Usd.TimeCode(f)), dtype=np.float64)
        ours = skin(pts, w, sk.rest_world(), posed)
        assert np.abs(baked - ours).max() < 1e-5, f"frame {f}"


def test_usdskel_rejects_bad_extension_and_leaves_nothing(tmp_path):
    sk, jaw = jaw_rig()
    pts, counts, indices = grid_mesh(3)
    w = SkinWeights.from_dense(np.tile([1.0, 0.0, 0.0], (len(pts), 1)))
    with pytest.raises(RigError, match="must end in .usda"):
        write_usdskel(tmp_path / "a.obj", pts, counts, indices, w, sk, [jaw.transforms()])
    with pytest.raises(RigError, match=r"posed_world_per_frame\[1\]"):
        write_usdskel(tmp_path / "a.usda", pts, counts, indices, w, sk,
                      [jaw.transforms(), np.eye(4)[None]])
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# held parts: which bone each point of a part no curve reaches follows


def _strip(n=21):
    from deformers.skin import held_jaw_weights
    import scipy.sparse as sp
    h = np.linspace(-1.0, 1.0, n)
    G = sp.diags([np.full(n - 1, 2.0 / (n - 1))], [1], shape=(n, n))
    return held_jaw_weights, h, (G + G.T).tocsr()


def test_held_part_spanning_the_bite_plane_is_split_smoothly():
    held_jaw_weights, h, G = _strip()
    w = held_jaw_weights(h, np.zeros(21), np.zeros(21, int), np.ones(21, bool), G, 0.25, 1.0)
    assert w[h < -0.3].min() == 1.0 and w[h > 0.3].max() == 0.0
    assert (np.diff(w) <= 0).all() and w[10] == pytest.approx(0.5)
    # A blend, not a cut: no step is more than a third of the way.
    assert np.abs(np.diff(w)).max() < 0.35


def test_held_part_on_one_side_moves_rigidly():
    held_jaw_weights, h, G = _strip()
    # A lower tooth whose tip reaches just above the plane, an upper one just below.
    comp = np.zeros(21, int)
    lower = (h < 0.1)
    comp[~lower] = 1
    G = G.multiply(comp[:, None] == comp[None, :]).tocsr()
    hh = np.where(lower, h - 0.9, h + 0.9)
    hh[9], hh[12] = 0.05, -0.05
    w = held_jaw_weights(hh, np.zeros(21), comp, np.ones(21, bool), G, 0.25, 1.0)
    assert (w[comp == 0] == 1.0).all() and (w[comp == 1] == 0.0).all()
    # Points not held get 0.
    w = held_jaw_weights(hh, np.zeros(21), comp, np.arange(21) > 3, G, 0.25, 1.0)
    assert (w[:4] == 0).all()


def test_held_part_split_follows_its_surface_not_its_height():
    # A palate: from the upper front down behind the tongue, one part with a
    # tongue that starts at the lower front. The palate's back hangs below the
    # bite plane but is reached over the surface from the upper front.
    import scipy.sparse as sp
    from deformers.skin import held_jaw_weights
    k = 15
    palate_h = np.concatenate([np.full(k, 0.5), np.linspace(0.5, -0.8, k)])
    palate_z = np.concatenate([np.linspace(0, -2, k), np.full(k, -2.1)])
    tongue_h = np.full(2 * k, -0.5)
    tongue_z = np.linspace(0, -1.8, 2 * k)
    h, z = np.concatenate([palate_h, tongue_h]), np.concatenate([palate_z, tongue_z])
    n = 4 * k
    rows = np.r_[np.arange(2 * k - 1), np.arange(2 * k, n - 1), [n - 1]]
    cols = np.r_[np.arange(1, 2 * k), np.arange(2 * k + 1, n), [2 * k - 1]]  # joined at the back
    P = np.stack([np.zeros(n), h, z], 1)
    length = np.linalg.norm(P[rows] - P[cols], axis=1)
    length[-1] = 2.0                               # down the throat and back up
    G = sp.coo_matrix((length, (rows, cols)), shape=(n, n))
    w = held_jaw_weights(h, z, np.zeros(n, int), np.ones(n, bool), (G + G.T).tocsr(), 0.1, 0.5)
    assert (w[:2 * k] == 0.0).all() and (h[:2 * k] < -0.5).any()   # the palate, its low back included
    assert (w[2 * k:] == 1.0).all()                                  # the tongue
    with pytest.raises(RigError, match="band"):
        held_jaw_weights(h, z, np.zeros(n, int), np.ones(n, bool), (G + G.T).tocsr(), 0.0, 0.5)
