"""End-to-end tests of the mouth / lip / jaw rig on the built-in face and ICT."""

import numpy as np
import pytest

from facerig.errors import RigError
from facerig.solver import SparseCholesky
from facerig.remap import RemapSpline
from rigs import default_face, default_landmarks
from rigs.face import EXPRESSIONS, build, find_lip_seam, load
from rigs.face.rig import NET_REMAPS


@pytest.fixture(scope="module")
def face(default_rig):
    return default_rig


def _above_nose(rig):
    return rig.frame.to_local(rig.mesh.points)[:, 1] > rig.frame.nose


@pytest.mark.parametrize("which", ["face", "ict_rig"])
def test_rest_controls_give_rest_mesh(which, request):
    rig = request.getfixturevalue(which)
    assert abs(rig.pose() - rig.mesh.points).max() <= 1e-9 * rig.mesh.bounding_box_diagonal()


@pytest.mark.parametrize("which", ["face", "ict_rig"])
def test_mouth_and_jaw_controls_leave_the_upper_head(which, request):
    rig = request.getfixturevalue(which)
    up = _above_nose(rig)
    for name in ("jaw_open", "smile_l", "pucker", "funnel", "jaw_side", "lip_press"):
        d = np.linalg.norm(rig.pose(**{name: rig.controls[name].max}) - rig.mesh.points, axis=1)
        assert d.max() > 0, name
        assert d[up].max() < 0.01 * d.max(), name


@pytest.mark.parametrize("which", ["face", "ict_rig"])
def test_jaw_open_keeps_lower_seam_below_upper(which, request):
    rig = request.getfixturevalue(which)
    P = rig.pose(jaw_open=1.0)
    up = np.asarray(rig.metadata["seam_upper"])[1:-1]
    lo = np.asarray(rig.metadata["seam_lower"])[1:-1]
    fr = rig.frame
    qu, ql = fr.to_local(P[up]), fr.to_local(P[lo])
    # At every left–right position inside the mouth, the lower lip is below the upper.
    xs = np.linspace(-0.8, 0.8, 17) * fr.half_width
    yu = np.interp(xs, *zip(*sorted(zip(qu[:, 0], qu[:, 1]))))
    yl = np.interp(xs, *zip(*sorted(zip(ql[:, 0], ql[:, 1]))))
    assert (yl < yu).all()
    assert (yu - yl).min() > 0.1 * fr.half_width


def test_smile_mirror_symmetry(face):
    P = face.mesh.points
    mirror = np.array([-1.0, 1.0, 1.0])
    from scipy.spatial import cKDTree
    d, partner = cKDTree(P).query(P * mirror)
    assert d.max() < 1e-9
    dl = face.pose(smile_l=1.0) - P
    dr = face.pose(smile_r=1.0) - P
    err = np.linalg.norm(dl[partner] * mirror - dr, axis=1).max()
    assert err <= 0.01 * np.linalg.norm(dl, axis=1).max()


MIRRORED = [({"smile_l": 1.0}, {"smile_r": 1.0}), ({"frown_l": 1.0}, {"frown_r": 1.0}),
            ({"upper_lip_raise_l": 1.0}, {"upper_lip_raise_r": 1.0}),
            ({"lower_lip_depress_l": 1.0}, {"lower_lip_depress_r": 1.0}),
            ({"lip_stretch_l": 1.0}, {"lip_stretch_r": 1.0}),
            ({"jaw_side": 1.0, "jaw_open": 0.2}, {"jaw_side": -1.0, "jaw_open": 0.2}),
            ({"mouth_side": 1.0}, {"mouth_side": -1.0})]


@pytest.fixture(scope="module")
def ict_mirrored_rig(ict_mesh):
    # ICT made exactly symmetric (its points are mirrored to 0.03 cm): a
    # gum-and-tongue point 0.03 cm off its mirror image shifts the jaw split
    # of that part by up to 0.08, the rest of the rig does not see it.
    from facerig.quality import mirror_partner
    from tests.conftest import asset
    m = ict_mesh
    P = np.asarray(m.points)
    sym = P.copy()
    for c in range(m.n_components):
        # Each part is its own mirror image, or the mirror of another (the eyes).
        ids = np.flatnonzero(m.components == c)
        own = mirror_partner(P[ids], 0.05)
        src = ids[own] if (own >= 0).all() else mirror_partner(P, 0.05)[ids]
        assert (src >= 0).all()
        left = P[ids, 0] < 0
        sym[ids[left]] = P[src[left]] * [-1.0, 1.0, 1.0]
    sym[np.abs(sym[:, 0]) < 1e-6, 0] = 0.0
    return build(m.with_points(sym), asset("ict_facekit", "landmarks.json"))


@pytest.mark.parametrize("which", ["face", "ict_rig", "ict_mirrored_rig", "mediapipe_rig", "makehuman_rig"])
def test_left_controls_mirror_right_ones(which, request):
    # A mirror-symmetric mesh (ICT's to 0.03 cm) with mirrored landmarks: the
    # refit net, its samples and so the rig are mirror symmetric. Before, the
    # bag's points were rooted off the plane, the loops' samples started at the
    # right corner, neighbouring points merged in creation order, and spokes
    # down the middle bound each sample to one side: smile_l mirrored missed
    # smile_r by 2.1 % of the motion on ICT.
    from facerig.quality import mirror_error, mirror_partner
    rig = request.getfixturevalue(which)
    fr = rig.frame
    rest = fr.to_local(rig.mesh.points)
    partner = mirror_partner(rest, 1e-3 * fr.half_width)
    assert (partner >= 0).mean() > 0.99
    for left, right in MIRRORED:
        if which == "ict_rig" and "jaw_side" in left:
            continue        # the jaw's split of ICT's gums sees its 0.03 cm asymmetry
        err = mirror_error(rest, fr.to_local(rig.pose(**left)), fr.to_local(rig.pose(**right)), partner)
        assert err <= 1e-3, (left, err)


def test_expression_library(face):
    assert len(face.expressions) >= 12
    for name in ("neutral", "smile", "frown", "ah", "oo", "ee", "funnel", "sneer", "snarl",
                 "surprise", "jaw_left", "jaw_right", "lip_press"):
        assert name in face.expressions
        P = face.pose_expression(name)
        assert np.isfinite(P).all()
        moved = np.linalg.norm(P - face.mesh.points, axis=1).max()
        assert (moved < 1e-12) == (name == "neutral"), (name, moved)
    assert EXPRESSIONS["ah"]["jaw_open"] == 1.0


def test_cached_pose_and_one_control_recompute(face):
    face.pose(smile_l=0.5)
    face.graph.reset_stats()
    face.pose(smile_l=0.5)
    assert sum(s["computes"] for s in face.graph.stats().values()) == 0
    face.pose(smile_l=0.7)
    ran = {n for n, s in face.graph.stats().items() if s["computes"]}
    assert ran == {"poser", "mover", "out", "contact", "untangle"}


def test_weight_and_remap_edits_do_not_refactorize(face):
    before = SparseCholesky.factorizations
    base = face.pose(jaw_open=1.0)
    pid = face.curvenet.curve("spoke0").points[1]
    original = face.curvenet.set_values("radial").get(pid)
    face.graph.reset_stats()
    face.set_net_weight("radial", pid, 0.9)
    edited = face.pose(jaw_open=1.0)
    assert face.graph.stats()["parametrize"]["computes"] == 1
    face.set_net_weight("radial", pid, original)
    assert np.array_equal(face.pose(jaw_open=1.0), base)
    face.graph.reset_stats()
    face.set_remap("jaw_weight", RemapSpline([(0.3, 1.0, "smooth"), (0.7, 0.0, "smooth")]))
    remapped = face.pose(jaw_open=1.0)
    stats = face.graph.stats()
    assert stats["parametrize"]["computes"] == 0 and stats["net_maps"]["computes"] == 0
    assert stats["jaw_weight"]["computes"] == 1
    assert not np.allclose(remapped, base) and not np.allclose(edited, base)
    assert SparseCholesky.factorizations == before
    face.set_remap("jaw_weight", RemapSpline(NET_REMAPS["jaw_weight"][1]))
    assert np.array_equal(face.pose(jaw_open=1.0), base)


def test_save_load_identical_poses(face, tmp_path):
    path = tmp_path / "face.rig.json"
    face.save(path)
    back = load(path)
    for name in ("smile", "ah", "funnel"):
        assert np.array_equal(back.pose_expression(name), face.pose_expression(name))


def test_rig_saved_before_a_remap_existed_still_poses(face, tmp_path):
    # Files from before the corner_reach remap lack its node: it comes back with its default.
    import json
    path = tmp_path / "face.rig.json"
    face.save(path)
    data = json.loads(path.read_text())
    g = data["graph"]
    g["nodes"] = [n for n in g["nodes"] if n["name"] != "corner_reach"]
    g["connections"] = [c for c in g["connections"] if "corner_reach" not in c[0] + c[1]]
    path.write_text(json.dumps(data))
    back = load(path)
    assert "corner_reach" in back.graph.nodes
    assert np.array_equal(back.pose_expression("smile"), face.pose_expression("smile"))


def test_transfer_keeps_weights(face):
    P = face.mesh.points + [0.5, -0.25, 1.0]
    moved = face.transfer(P)
    assert moved.curvenet.to_json()["maps"] == face.curvenet.to_json()["maps"]
    assert abs(moved.pose() - P).max() < 1e-9
    d0 = face.pose(jaw_open=1.0) + [0.5, -0.25, 1.0]
    # Not to round-off: a few mouth-bag samples sit off the surface, where their
    # closest points nearly tie between two walls and rounding picks one.
    assert abs(moved.pose(jaw_open=1.0) - d0).max() < 1e-5 * face.mesh.bounding_box_diagonal()


def test_transfer_is_rotation_invariant(face):
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    P = face.mesh.points @ R.T + [0.5, 0.0, 0.0]
    moved = face.transfer(P)
    assert moved.curvenet.to_json()["maps"] == face.curvenet.to_json()["maps"]
    assert abs(moved.pose() - P).max() < 1e-9
    # A rigid motion of the face gives the same pose, moved the same way. (Not a
    # scale: κ = 100 × mean edge is not scale-invariant.)
    d0 = face.pose(jaw_open=1.0) @ R.T + [0.5, 0, 0]
    assert abs(moved.pose(jaw_open=1.0) - d0).max() < 1e-5 * face.mesh.bounding_box_diagonal()


def test_unknown_control_and_range(face):
    with pytest.raises(RigError, match="jaw_open"):
        face.pose(jaw_opn=1.0)
    with pytest.raises(RigError, match="range|outside"):
        face.pose(jaw_open=3.0)


def test_face_without_mouth_is_refused(face):
    lm = default_landmarks(face.mesh)
    lm.pop("lower_lip_center")
    with pytest.raises(RigError, match="lower_lip_center"):
        build(face.mesh, lm)
    far = default_landmarks(face.mesh)
    far["mouth_corner_l"] = [100.0, 0.0, 0.0]
    with pytest.raises(RigError, match="mouth_corner_l"):
        build(face.mesh, far)


def test_ict_unreached_parts_held_and_teeth_follow_jaw(ict_rig):
    rig = ict_rig
    assert len(rig.binding.unreached) > 0
    P = rig.pose(jaw_open=1.0)
    held = rig.binding.held
    d = np.linalg.norm(P - rig.mesh.points, axis=1)
    moved_parts = {int(c) for c in np.unique(rig.mesh.components[held & (d > 1e-9)])}
    still_parts = {int(c) for c in np.unique(rig.mesh.components[held & (d == 0)])}
    assert moved_parts and still_parts
    # The lower teeth go the jaw's way (down with the chin), as one rigid body.
    moving = held & (d > 1e-9)
    chin = rig.metadata["landmark_vertices"]["chin"]
    dt = (P[moving] - rig.mesh.points[moving]).mean(axis=0)
    dc = P[chin] - rig.mesh.points[chin]
    assert dt @ dc > 0.9 * np.linalg.norm(dt) * np.linalg.norm(dc)
    from scipy.spatial.distance import pdist
    idx = np.flatnonzero(moving)[::50]
    assert np.allclose(pdist(P[idx]), pdist(rig.mesh.points[idx]), atol=1e-9 * rig.mesh.bounding_box_diagonal())


def _skin_creases(rig, P):
    from facerig.quality import new_creases
    m = rig.mesh
    return int(new_creases(m, P, m.face_components == m.components[rig.metadata["seam_upper"][0]]).sum())


# Skin edges whose faces meet at > 60° in the pose but < 30° at rest. Before
# the gate cut at the anchor only, the jaw weight blended over all of v, the
# seam's v left the corners flat, the bag's roof went with the upper lip and
# the anchor became an open arc on faces cut off at the chin, jaw_open 1 made
# 38 / 10 / 3 / 28 of them (built-in, ICT, MakeHuman, MediaPipe) and the
# library 40 / 58 / 11 / 107. ICT keeps 4 at jaw_open 1, where the inside of
# each mouth corner (behind the seam, which no curve reaches) folds, and over
# its library the funnel's lips rolling out crease its sharp lip borders (20)
# and the contact and untangle nodes add about 16 where they push or relax.
CREASE_LIMITS = {"face": (2, 40), "ict_rig": (4, 80), "mediapipe_rig": (2, 40), "makehuman_rig": (2, 40)}


@pytest.mark.parametrize("which", list(CREASE_LIMITS))
def test_jaw_and_library_make_few_new_creases(which, request):
    rig = request.getfixturevalue(which)
    at_jaw, library = CREASE_LIMITS[which]
    assert _skin_creases(rig, rig.pose(jaw_open=1.0)) <= at_jaw
    counts = {e: _skin_creases(rig, rig.pose_expression(e)) for e in rig.expressions}
    assert sum(counts.values()) <= library, counts


@pytest.mark.parametrize("which", ["face", "ict_rig"])
def test_mouth_interior_is_the_skin_behind_the_seam(which, request):
    from rigs.face import LipSeam, mouth_interior
    rig = request.getfixturevalue(which)
    m, fr = rig.mesh, rig.frame
    inside = mouth_interior(m, LipSeam(np.asarray(rig.metadata["seam_upper"]), np.asarray(rig.metadata["seam_lower"])))
    cen = fr.to_local(np.add.reduceat(m.points[m.face_indices], m.face_offsets[:-1]) / m.face_counts[:, None])
    a = fr.half_width
    assert inside.sum() > 100
    # Behind the lips' front, within the mouth's width, between nose and chin.
    lv = rig.metadata["landmark_vertices"]
    front = fr.to_local(m.points[[lv["upper_lip_top"], lv["lower_lip_bottom"]]])[:, 2].max()
    assert (cen[inside, 2] < front).all() and (np.abs(cen[inside, 0]) < 2.0 * a).all()
    assert (cen[inside, 1] < fr.nose).all() and (cen[inside, 1] > -fr.chin - a).all()


def test_built_in_teeth_follow_skull_and_jaw(face):
    # The built-in face's teeth are parts of their own no curve reaches: the
    # upper row stays with the skull, the lower goes rigidly with the jaw.
    m, held = face.mesh, face.binding.held
    rows = np.unique(m.components[held])
    assert len(rows) == 2
    P = face.pose(jaw_open=1.0)
    T = face.graph.get("jaw.transforms")
    M = T[1] @ np.linalg.inv(T[0])
    y = face.frame.to_local(m.points)[:, 1]
    for c in rows:
        ids = m.components == c
        if y[ids].mean() > 0:
            assert np.array_equal(P[ids], m.points[ids])
        else:
            assert np.allclose(P[ids], m.points[ids] @ M[:3, :3].T + M[:3, 3], atol=1e-12)


def test_ict_mouth_parts_follow_the_bone_on_their_side(ict_rig):
    # ICT's gums, palate and tongue are one part: the upper gum and the palate
    # stay with the skull, the lower gum and the tongue go with the jaw, as in
    # ICT's own jawOpen sculpt.
    from facerig.io import read_mesh
    from tests.conftest import asset
    rig = ict_rig
    sculpt = read_mesh(asset("ict_facekit", "jawOpen.obj")).points
    m, held = rig.mesh, rig.binding.held
    loc = rig.frame.to_local(m.points)
    mouth = held & (np.abs(loc[:, 0]) < 2 * rig.frame.half_width) & (loc[:, 1] < 1.5 * rig.frame.half_width)
    chin = rig.metadata["landmark_vertices"]["chin"]
    ds = np.linalg.norm(sculpt - m.points, axis=1)
    P = rig.pose(jaw_open=1.0)
    d = np.linalg.norm(P - m.points, axis=1)
    still = mouth & (ds < 0.01 * ds[chin])
    moving = mouth & (ds > 0.5 * ds[chin])
    assert still.sum() > 1000 and moving.sum() > 1000
    # Before the per-point split 1,287 of these moved with the jaw.
    assert (d[still] > 0.1 * d[chin]).sum() < 0.06 * still.sum()
    # Those the sculpt moves go all the way with the jaw.
    T = rig.graph.get("jaw.transforms")
    M = T[1] @ np.linalg.inv(T[0])
    rigid = np.linalg.norm(m.points @ M[:3, :3].T + M[:3, 3] - m.points, axis=1)
    assert (d[moving] < 0.99 * rigid[moving]).sum() == 0
    spanning = np.unique(m.components[still])
    assert len(set(spanning) & set(np.unique(m.components[moving]))) >= 1


def test_seam_found_on_real_meshes(ict_mesh, mediapipe_mesh, makehuman_head):
    import json
    from tests.conftest import asset
    for mesh, folder in ((ict_mesh, "ict_facekit"), (mediapipe_mesh, "mediapipe_canonical"),
                         (makehuman_head, "makehuman_base")):
        lm = json.loads(asset(folder, "landmarks.json").read_text())["landmarks"]
        seam = find_lip_seam(mesh, lm)
        assert seam.upper[0] == seam.lower[0] and seam.upper[-1] == seam.lower[-1]
        assert not set(seam.upper[1:-1]) & set(seam.lower[1:-1])


@pytest.mark.parametrize("which", ["mediapipe_rig", "makehuman_rig"])
def test_rig_builds_unchanged_on_other_faces(which, request):
    rig = request.getfixturevalue(which)
    assert abs(rig.pose() - rig.mesh.points).max() <= 1e-9 * rig.mesh.bounding_box_diagonal()
    up = _above_nose(rig)
    for name in ("smile", "ah", "oo", "jaw_left"):
        d = np.linalg.norm(rig.pose_expression(name) - rig.mesh.points, axis=1)
        assert np.isfinite(d).all() and d.max() > 0
        assert d[up].max() < 0.01 * d.max(), name


def test_mediapipe_mouth_is_cut_open(mediapipe_rig, mediapipe_mesh):
    rig = mediapipe_rig
    removed = rig.metadata["removed_faces"]
    assert len(removed) > 0 and rig.mesh.n_faces == mediapipe_mesh.n_faces - len(removed)
    # The slit is open: one boundary loop runs through both lip centres.
    lv = rig.metadata["landmark_vertices"]
    assert all(not {lv["upper_lip_center"], lv["lower_lip_center"]} & set(loop.tolist())
               for loop in mediapipe_mesh.boundary_loops)
    assert any({lv["upper_lip_center"], lv["lower_lip_center"]} <= set(loop.tolist())
               for loop in rig.mesh.boundary_loops)


@pytest.mark.parametrize("which", ["face", "ict_rig", "mediapipe_rig", "makehuman_rig"])
def test_no_new_self_intersections_in_the_skin(which, request):
    from tests.conftest import self_intersecting_faces
    rig = request.getfixturevalue(which)
    m = rig.mesh
    skin = m.face_components == m.components[rig.metadata["seam_upper"][0]]
    rest = self_intersecting_faces(m, faces=skin)
    bad = {}
    for name in rig.expressions:
        new = self_intersecting_faces(m, rig.pose_expression(name), faces=skin) & ~rest
        if new.any():
            bad[name] = int(new.sum())
    assert not bad, f"new self-intersecting skin faces: {bad}"


@pytest.mark.parametrize("which", ["face", "ict_rig"])
def test_poses_are_continuous_in_the_controls(which, request):
    # A twentieth of a control's range moves no point far: the Profile Mover's
    # torsion is taken relative to rest, so a span whose end mismatch sits
    # near ±π at rest does not flip (on ICT it jumped 0.26 half widths at once).
    rig = request.getfixturevalue(which)
    for name in ("smile_l", "jaw_side", "pucker"):
        c = rig.controls[name]
        steps = []
        prev = None
        for v in np.linspace(c.min, c.max, 21):
            rig.pose(**{name: float(v)})
            P = rig.graph.get("out.points").copy()
            if prev is not None:
                steps.append(np.linalg.norm(P - prev, axis=1).max())
            prev = P
        assert max(steps) < 2.5 * np.median(steps), (name, max(steps) / rig.frame.half_width)


def test_closed_skin_is_not_a_mouth():
    # A plain bumpy sheet with landmarks drawn on it has no mouth to rig.
    from tests.conftest import grid_mesh
    m = grid_mesh(40, 40, "quad")
    P = np.array(m.points) * [10.0, 10.0, 0.0] - [5.0, 5.0, 0.0]
    P[:, 2] = 2.0 - 0.05 * (P[:, 0] ** 2 + P[:, 1] ** 2)
    m = m.with_points(P)
    near = lambda x, y: P[np.argmin(np.hypot(P[:, 0] - x, P[:, 1] - y))].tolist()  # noqa: E731
    lm = {"mouth_corner_l": near(2, 0), "mouth_corner_r": near(-2, 0),
          "upper_lip_center": near(0, 0.5), "lower_lip_center": near(0, -0.5),
          "upper_lip_top": near(0, 1.2), "lower_lip_bottom": near(0, -1.2),
          "nose_tip": near(0, 3.0), "chin": near(0, -3.0)}
    with pytest.raises(RigError, match="no mouth opening"):
        build(m, lm)


def test_load_factorizes_once(face, tmp_path):
    path = tmp_path / "once.rig.json"
    face.save(path)
    before = SparseCholesky.factorizations
    back = load(path)
    assert SparseCholesky.factorizations == before + 1
    assert back.graph.nodes["mover"].mover.binding is back.binding


def test_rig_without_contact_ends_at_the_gated_mover(face):
    mesh = default_face(3000)
    bare = build(mesh, default_landmarks(mesh), contact=False, untangle=False)
    assert not {"contact", "untangle"} & set(bare.graph.nodes) and bare.output == "out.points"
    assert abs(bare.pose() - bare.mesh.points).max() <= 1e-9 * bare.mesh.bounding_box_diagonal()
    # The same graph up to the contact node: equal where contact does nothing,
    # different where it pushes lips apart.
    assert np.array_equal(bare.pose_expression("smile"), face.pose_expression("smile"))
    assert not np.array_equal(bare.pose(mouth_close=1.0), face.pose(mouth_close=1.0))
    assert not {"contact", "untangle"} & set(bare.transfer(bare.mesh.points + 1.0).graph.nodes)
    # Either can go alone; the untangle node then reads the gated mover.
    solo = build(mesh, default_landmarks(mesh), contact=False)
    assert "contact" not in solo.graph.nodes and ("out.points", "untangle.posed") in solo.graph.connections
