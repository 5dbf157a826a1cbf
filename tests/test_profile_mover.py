"""Profile Mover: exact properties (rest, similarity transforms, mirror symmetry) and the node."""

import numpy as np
import pytest

from deformers.profile_mover import ProfileMover, ProfileMoverNode
from facerig.binding import Binding
from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError, FormatError
from facerig.graph import Graph
from facerig.mesh import PolyMesh
from facerig.solver import SparseCholesky


def height(x, y):
    """A bump field even in x, so the surface is mirror-symmetric about x = 0."""
    return 0.15 * np.cos(2.0 * x) * np.cos(1.5 * y) + 0.05 * y * y


def mirror_grid(k=12, ny=20, kind="quad", extra_component=False):
    """A bumpy grid over [-1, 1]² whose faces (and fan triangulation) mirror exactly in x.

    Returns the mesh and the point permutation σ with ``points[σ] = mirror(points)``.
    """
    nx = 2 * k
    xs, ys = np.meshgrid(np.linspace(-1, 1, nx + 1), np.linspace(-1, 1, ny + 1), indexing="xy")
    P = np.stack([xs.ravel(), ys.ravel(), height(xs.ravel(), ys.ravel())], 1)
    P[:, 0] = np.where(np.abs(P[:, 0]) < 1e-15, 0.0, P[:, 0])
    vid = lambda i, j: j * (nx + 1) + i  # noqa: E731
    sig = lambda v: (v // (nx + 1)) * (nx + 1) + nx - v % (nx + 1)  # noqa: E731
    faces = []
    for j in range(ny):
        for i in range(k, nx):
            a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            if kind == "quad":
                faces += [[a, b, c, d], [sig(a), sig(d), sig(c), sig(b)]]
            else:
                faces += [[a, b, c], [a, c, d], [sig(a), sig(c), sig(b)], [sig(a), sig(d), sig(c)]]
    sigma = sig(np.arange(len(P)))
    if extra_component:
        # A small disjoint quad far from the net: no sample reaches it.
        n0 = len(P)
        P = np.vstack([P, [[-0.2, 0, 3], [0.2, 0, 3], [0.2, 0.4, 3], [-0.2, 0.4, 3]]])
        faces.append([n0, n0 + 1, n0 + 2, n0 + 3])
        sigma = np.concatenate([sigma, [n0 + 1, n0, n0 + 3, n0 + 2]])
    counts = [len(f) for f in faces]
    return PolyMesh(P, counts, np.concatenate(faces)), sigma


def spider_net(mesh, radii=(0.3, 0.6), per_loop=16, spokes=8, surface=height):
    """Loops about the origin joined by spokes, mirror-symmetric in x.

    Loops start on the mirror plane (angle -90°), so the mirror of a loop is
    the same loop traversed backwards from the same point.
    """
    net = Curvenet(mesh)
    ang = np.deg2rad(-90 + 360.0 / per_loop * np.arange(per_loop))
    loops = []
    for r in radii:
        x, y = r * np.cos(ang), r * np.sin(ang)
        ids = net.add_points(positions=np.stack([x, y, surface(x, y) + 0.01], 1))
        net.add_curve(ids, closed=True, name=f"loop{r:g}")
        loops.append(ids)
    step = per_loop // spokes
    for s in range(spokes):
        chain = [loop[s * step] for loop in loops]
        a = ang[s * step]
        r = 0.5 * (radii[0] + radii[1])
        mid = net.add_point(position=[r * np.cos(a), r * np.sin(a), surface(r * np.cos(a), r * np.sin(a))])
        net.add_curve([chain[0], mid, chain[1]], name=f"spoke{s}")
    return net


def smooth_pose(X):
    """A smooth, nonlinear displacement whose x part is odd in x (mirror-symmetric pose)."""
    x, y, z = X.T
    return X + np.stack([0.1 * x * y + 0.05 * x ** 3, 0.08 * x * x - 0.04 * y, 0.1 * np.cos(x) * y], 1)


def random_similarity(seed=3, scale=1.7):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    return scale * q, rng.normal(size=3)


@pytest.fixture(scope="module", params=[("quad", "affine", "matrix", "mover"), ("tri", "affine", "matrix", "mover"),
                                        ("quad", "width", "matrix", "mover"), ("quad", "affine", "log", "mover"),
                                        ("tri", "affine", "log", "residual")],
                ids=lambda p: "-".join(p))
def grid(request):
    kind, cross, rotations, form = request.param
    mesh, sigma = mirror_grid(kind=kind, extra_component=True)
    net = spider_net(mesh)
    return mesh, sigma, net, ProfileMover(mesh, net, cross=cross, rotations=rotations, form=form)


def test_rest_in_rest_out(grid):
    mesh, _, net, mover = grid
    out = mover.deform(net.rest_positions)
    assert np.abs(out - mesh.points).max() <= 1e-9 * mesh.bounding_box_diagonal()


def test_similarity_of_the_net_moves_the_mesh_the_same_way(grid):
    mesh, _, net, mover = grid
    A, t = random_similarity()
    out = mover.deform(net.rest_positions @ A.T + t)
    held = mover.binding.held
    assert mover.unreached and held.sum() == 4
    want = mesh.points @ A.T + t
    assert np.abs(out[~held] - want[~held]).max() <= 1e-6 * mesh.bounding_box_diagonal()
    assert np.array_equal(out[held], mesh.points[held])        # held at rest, exactly


def test_mirror_symmetric_pose_gives_mirror_symmetric_mesh(grid):
    mesh, sigma, net, mover = grid
    out = mover.deform(smooth_pose(net.rest_positions))
    mirrored = out[sigma] * [-1, 1, 1]
    moved = np.abs(out - mesh.points).max()
    assert moved > 1e-2 * mesh.bounding_box_diagonal()
    assert np.abs(mirrored - out).max() <= 1e-6 * mesh.bounding_box_diagonal()


def test_pose_is_followed_near_the_net(grid):
    """The net's own points end up close to where the pose puts them."""
    mesh, _, net, mover = grid
    C = smooth_pose(net.rest_positions)
    out = mover.deform(C)
    b = mover.binding
    err = np.linalg.norm(b.B @ out - (b.S @ C - mover._offset), axis=1)
    assert err.max() < 0.05 * np.linalg.norm(b.S @ C - b.raster.samples, axis=1).max()


def test_gradients_are_rotations_for_a_rotated_net(grid):
    _, _, net, mover = grid
    A, t = random_similarity(scale=1.0)
    F = mover.gradients(net.rest_positions @ A.T + t)
    assert np.abs(F - A).max() < 1e-9
    assert np.abs(mover.gradients(net.rest_positions) - np.eye(3)).max() < 1e-12


def test_deform_with_the_nets_own_gradients_is_deform(grid):
    mesh, _, net, mover = grid
    C = smooth_pose(net.rest_positions)
    if mover.rotations == "log":
        # Rotations are taken from the frames before they are interpolated to
        # the binding's samples: the same only when every sample is a frame.
        mover = ProfileMover(mesh, net, binding=mover.binding, rotations="log", frame_density=mover.density,
                             form=mover.form)
    assert np.abs(mover.deform_with(C, mover.gradients(C)) - mover.deform(C)).max() < 1e-12


def test_isolated_curve_translates_and_scales_exactly():
    mesh, _ = mirror_grid(k=8, ny=12)
    net = Curvenet(mesh)
    ids = net.add_points(positions=[[-0.5, -0.2, 0.3], [0, 0.1, 0.3], [0.5, -0.2, 0.3]])
    net.add_curve(ids, name="brow")
    mover = ProfileMover(mesh, net)
    assert len(mover._frames.iso) == mover._frames.M
    C = net.rest_positions
    d = mesh.bounding_box_diagonal()
    assert np.abs(mover.deform(C) - mesh.points).max() <= 1e-9 * d
    assert np.abs(mover.deform(2 * C + [1, 2, 3]) - (2 * mesh.points + [1, 2, 3])).max() <= 1e-6 * d


def test_curves_leaving_an_intersection_together_are_framed_from_elsewhere():
    """Upper and lower "lip seams" leave their corner almost tangentially (and a
    spoke leaves it the other way): the corner gives no normal, so it is not
    used, and the curves are framed from their crossings with the verticals."""
    mesh, _ = mirror_grid(k=10, ny=16)
    net = Curvenet(mesh)
    on = lambda x, y: [x, y, height(x, y) + 0.01]  # noqa: E731
    a, u, b, d = net.add_points(positions=[on(-0.5, 0), on(0, 0.035), on(0.5, 0), on(0, -0.035)])
    net.add_curve([a, u, b], name="seam_upper")
    net.add_curve([a, d, b], name="seam_lower")
    net.add_curve([net.add_point(position=on(0, -0.4)), d, u, net.add_point(position=on(0, 0.4))], name="vertical")
    m, far = net.add_points(positions=[on(-0.7, 0), on(-0.9, 0)])
    net.add_curve([a, m, far], name="spoke")
    net.add_curve([net.add_point(position=on(-0.7, -0.3)), m, net.add_point(position=on(-0.7, 0.3))], name="cross")
    mover = ProfileMover(mesh, net)
    assert mover._frames.nb == 12 and len(mover._frames.iso) == 0      # u, d, m: 4 branches each; a unused
    diag = mesh.bounding_box_diagonal()
    assert np.abs(mover.deform(net.rest_positions) - mesh.points).max() <= 1e-9 * diag
    A, t = random_similarity(seed=7)
    assert np.abs(mover.deform(net.rest_positions @ A.T + t) - (mesh.points @ A.T + t)).max() <= 1e-6 * diag


def test_reuses_a_given_binding_without_refactorizing():
    mesh, _ = mirror_grid(k=6, ny=10)
    net = spider_net(mesh)
    b = Binding(mesh, net)
    before = SparseCholesky.factorizations
    mover = ProfileMover(mesh, net, binding=b)
    assert SparseCholesky.factorizations == before and mover.binding is b
    other = spider_net(mesh, radii=(0.25, 0.55))
    with pytest.raises(CurvenetError, match="another curvenet"):
        ProfileMover(mesh, other, binding=b)


def test_degenerate_nets_are_refused_naming_the_curve():
    mesh, _ = mirror_grid(k=6, ny=10)
    net = Curvenet(mesh)
    a, b, c = net.add_points(positions=[[0, 0, 0.2], [0.2, 0.2, 0.2], [0.2, 0.2, 0.2]])
    net.add_curve([a, b, c], name="lip_seam")
    with pytest.raises(CurvenetError, match="lip_seam"):
        ProfileMover(mesh, net)
    mover = ProfileMover(mesh, spider_net(mesh))
    with pytest.raises(CurvenetError, match="shape"):
        mover.deform(np.zeros((3, 3)))
    C = mover.rest_controls.copy()
    C[:] = C[0]                                               # everything collapses to a point
    with pytest.raises(CurvenetError, match="collapses"):
        mover.deform(C)
    with pytest.raises(CurvenetError, match="cross"):
        ProfileMover(mesh, spider_net(mesh), cross="shear")


def test_frames_on_a_coarser_raster_follow_the_per_sample_frames():
    mesh, _ = mirror_grid(kind="quad")
    net = spider_net(mesh)
    b = Binding(mesh, net)
    every = ProfileMover(mesh, net, binding=b, frame_density=b.density)
    coarse = ProfileMover(mesh, net, binding=b)
    assert every._frames.M == b.raster.n_samples
    assert coarse._frames.M < 0.3 * b.raster.n_samples
    C = smooth_pose(net.rest_positions)
    d = np.linalg.norm(every.deform(C) - mesh.points, axis=1).max()
    diff = np.linalg.norm(coarse.deform(C) - every.deform(C), axis=1).max()
    assert 0 < diff < 0.05 * d
    with pytest.raises(CurvenetError, match="frame_density"):
        ProfileMover(mesh, net, binding=b, frame_density=0.0)


def test_node_round_trip(tmp_path):
    mesh, _ = mirror_grid(k=6, ny=10)
    net = spider_net(mesh)
    node = ProfileMoverNode(ProfileMover(mesh, net, kappa=3.0, cross="width", frame_density=2.0))
    g = Graph()
    g.add(node, "mover")
    C = smooth_pose(net.rest_positions)
    g.set("mover.control_points", C)
    want = g.get("mover.points")
    path = tmp_path / "pm.json"
    g.save(path)
    g2 = Graph.load(path, context={"mesh": mesh})
    g2.set("mover.control_points", C)
    assert np.abs(g2.get("mover.points") - want).max() < 1e-12
    loaded = g2.nodes["mover"].mover
    assert loaded.kappa == 3.0 and loaded.cross == "width" and loaded.frame_density == 2.0
    with pytest.raises(FormatError, match="mesh"):
        Graph.load(path)


# -- the ICT head -------------------------------------------------------------


@pytest.fixture(scope="module")
def ict(ict_mesh, ict_landmarks):
    """A mouth net on the ICT head: two loops and six spokes, projected onto the face."""
    lm = {k: np.asarray(v) for k, v in ict_landmarks.items()}
    centre = 0.5 * (lm["upper_lip_top"] + lm["lower_lip_bottom"])
    half = 0.5 * np.linalg.norm(lm["mouth_corner_l"] - lm["mouth_corner_r"])
    net = Curvenet(ict_mesh)
    ang = np.deg2rad(-90 + 30.0 * np.arange(12))
    loops = []
    for r in (1.5, 2.3):
        ring = centre + np.stack([r * half * np.cos(ang), r * half * 0.8 * np.sin(ang), 3 + 0 * ang], 1)
        ids = net.add_points(positions=ring)
        net.add_curve(ids, closed=True)
        loops.append(ids)
    for s in range(0, 12, 2):
        net.add_curve([loops[0][s], loops[1][s]])
    return ict_mesh, net, ProfileMover(ict_mesh, net)


def test_ict_rest_and_similarity(ict):
    mesh, net, mover = ict
    d = mesh.bounding_box_diagonal()
    assert np.abs(mover.deform(net.rest_positions) - mesh.points).max() <= 1e-9 * d
    A, t = random_similarity(seed=5, scale=0.8)
    out = mover.deform(net.rest_positions @ A.T + t)
    held = mover.binding.held
    assert held.any() and len(mover.unreached) > 10              # eyes, teeth, gums...
    assert np.abs(out[~held] - (mesh.points @ A.T + t)[~held]).max() <= 1e-6 * d
    assert np.array_equal(out[held], mesh.points[held])


# -- the compiled frame kernel against a NumPy reference -----------------------


def _unit_cols(v):
    n = np.sqrt((v * v).sum(axis=0))
    return v / n, n


def _cross_cols(a, b):
    return np.cross(a.T, b.T).T


def _turn_cols(a, b, v):
    """Columns v turned by the smallest rotations a → b (no opposite vectors here)."""
    w = _cross_cols(a, b)
    c = (a * b).sum(axis=0)
    return c * v + _cross_cols(w, v) + w * ((w * v).sum(axis=0) / (1 + c))


def reference_frames(fr, C):
    """_NetFrames.evaluate written as whole-array NumPy (the formulation it replaced)."""
    t, length = _unit_cols((fr.T_op @ C).T)
    bv = fr.Br @ C
    bl = np.linalg.norm(bv, axis=1)
    bt = bv / bl[:, None]
    c = np.cross(bt, bt[fr.next])
    cn = np.linalg.norm(c, axis=1)
    m = c / cn[:, None]
    u = m[fr.left] + m[fr.right]
    u -= (u * bt).sum(axis=1)[:, None] * bt
    bn = u / np.linalg.norm(u, axis=1)[:, None]
    if fr.cross == "affine":
        scale = np.sqrt(bl * bl[fr.next] / (fr.rest_bl * fr.rest_bl[fr.next]))
        img = fr.cross_from_v @ (bt * bl[:, None]) + fr.cross_from_m @ (m * scale[:, None])
        coords = np.stack([(img * bt).sum(1), (img * np.cross(bn, bt)).sum(1), (img * bn).sum(1)], 1)
    else:
        bw = bl + 0.5 * (cn[fr.right] * (bl[fr.next[fr.right]] - bl) + cn[fr.left] * (bl[fr.left] - bl))
        coords = np.zeros((fr.nb, 3))
        coords[:, 1] = bw / fr.rest_bw
    tk = t[:, fr.order]
    ref, _ = _unit_cols(fr.rest_ref - (fr.rest_ref * tk).sum(axis=0) * tk)
    side = _cross_cols(tk, ref)
    first = np.flatnonzero(fr.first)
    prev_t = np.roll(tk, 1, axis=1)
    prev_t[:, first] = fr.span_sign * bt[fr.span_start].T
    prev_v = np.roll(ref, 1, axis=1)
    prev_v[:, first] = bn[fr.span_start].T
    carried = _turn_cols(prev_t, tk, prev_v)
    dpsi = np.arctan2((carried * side).sum(axis=0), (carried * ref).sum(axis=0))
    psi = np.concatenate([np.cumsum(part) for part in np.split(dpsi, first[1:])])
    theta = np.zeros(len(fr.span_start))
    for s in np.flatnonzero(fr.span_end >= 0):
        p = fr.span_last[s]
        ul = np.cos(psi[p]) * ref[:, p] + np.sin(psi[p]) * side[:, p]
        te = -bt[fr.span_end[s]]
        ue = _turn_cols(tk[:, p:p + 1], te[:, None], ul[:, None])[:, 0]
        nb = bn[fr.span_end[s]]
        step = np.arctan2(ue @ np.cross(nb, te), ue @ nb) - fr.rest_theta[s]
        theta[s] = fr.rest_theta[s] + (step + np.pi) % (2 * np.pi) - np.pi
    phi = psi + theta[fr.span] * fr.frac
    nk = np.cos(phi) * ref + np.sin(phi) * side
    ca = coords[fr.span_start] * np.stack([np.ones_like(fr.span_sign), np.ones_like(fr.span_sign), fr.span_sign], 1)
    cb = np.where((fr.span_end >= 0)[:, None], coords[fr.span_end] * [1.0, 1.0, -1.0], ca)
    n = (fr.gather @ nk.T).T
    tf = t[:, fr.framed]
    n -= (n * tf).sum(axis=0) * tf
    return t, length, _unit_cols(n)[0], (fr.cross_start @ ca + fr.cross_end @ cb).T


def test_frame_kernel_matches_numpy_reference(grid):
    _, _, net, mover = grid
    fr = mover._frames
    C = smooth_pose(net.rest_positions)
    for got, want in zip(fr.evaluate(C), reference_frames(fr, C)):
        assert got.shape == want.shape
        assert np.abs(got - want).max() < 1e-12
