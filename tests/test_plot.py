"""The rasterizer (facerig.render) against analytic cases, and the picture functions (facerig.plot)."""

import math

import numpy as np
import pytest

from facerig.mesh import PolyMesh
from facerig.plot import (closeup_camera, mesh_look, plot_closeup, plot_map, plot_maps, plot_poses,
                          render_mesh)
from facerig.render import (Camera, Light, ambient_occlusion, linear_to_srgb, rasterize, render,
                            srgb_to_linear, vertex_normals)


def uv_sphere(rows=48, cols=96, radius=1.0, inward=False):
    """A closed triangulated sphere, outward-facing (or inward)."""
    th = np.linspace(0, np.pi, rows + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, cols, endpoint=False)
    T, PH = np.meshgrid(th, ph, indexing="ij")
    P = np.stack([np.sin(T) * np.cos(PH), np.cos(T), np.sin(T) * np.sin(PH)], -1).reshape(-1, 3)
    P = np.vstack([[0, 1, 0], P, [0, -1, 0]]) * radius
    idx = lambda r, c: 1 + r * cols + c % cols  # noqa: E731
    tris = [[0, idx(0, c + 1), idx(0, c)] for c in range(cols)]
    for r in range(rows - 2):
        for c in range(cols):
            tris += [[idx(r, c), idx(r, c + 1), idx(r + 1, c + 1)], [idx(r, c), idx(r + 1, c + 1), idx(r + 1, c)]]
    last = len(P) - 1
    tris += [[last, idx(rows - 2, c), idx(rows - 2, c + 1)] for c in range(cols)]
    T = np.array(tris)
    if inward:
        T = T[:, ::-1]
    return P, T


def test_sphere_outward_normals():
    P, T = uv_sphere(12, 24)
    N = vertex_normals(P, T)
    assert np.all(np.einsum("ij,ij->i", N, P) > 0.99)


@pytest.mark.parametrize("angle", [0.0, 40.0, 70.0])
def test_shaded_sphere_brightness_is_lambert_of_the_light_angle(angle):
    P, T = uv_sphere()
    # Nearly orthographic (a 1-degree lens), so a pixel's normal is (x, y, sqrt(1 - x² - y²)).
    cam = Camera.fit(P, "front", 81, 81, fov=1.0, margin=0.0)
    a = math.radians(angle)
    light = Light((math.sin(a), 0.0, math.cos(a)), 1.0, 0.0)
    img = render(P, T, cam, albedo=np.ones((len(T), 3)), specular=np.zeros(len(T)), lights=(light,),
                 ambient=0.0, supersample=1, background=(0, 0, 0))
    lum = srgb_to_linear(img.rgb[..., 0])
    centre, _ = cam.project([[0, 0, 0]])
    edge, _ = cam.project([[1, 0, 0]])
    r_px = edge[0, 0] - centre[0, 0]
    ys, xs = np.mgrid[0:81, 0:81]
    x = (xs + 0.5 - centre[0, 0]) / r_px
    y = -(ys + 0.5 - centre[0, 1]) / r_px
    inside = x ** 2 + y ** 2 < 0.85 ** 2
    n = np.stack([x, y, np.sqrt(np.clip(1 - x ** 2 - y ** 2, 0, 1))], -1)
    expected = np.clip(n @ np.array(light.direction), 0, None)
    assert np.abs(lum[inside] - expected[inside]).max() < 0.03
    # Brightness falls off with the angle to the light: brightest where the normal is the light.
    along = np.round(expected[inside], 1)
    means = [lum[inside][along == v].mean() for v in np.unique(along)]
    assert np.all(np.diff(means) > 0)


def test_smooth_shading_interpolates_normals_not_faces():
    # A coarse sphere: flat shading would give one value per triangle; smooth shading
    # varies inside each triangle and stays close to the analytic Lambert term.
    P, T = uv_sphere(8, 16)
    cam = Camera.fit(P, "front", 61, 61, fov=1.0, margin=0.0)
    img = render(P, T, cam, albedo=np.ones((len(T), 3)), specular=np.zeros(len(T)),
                 lights=(Light((0, 0, 1), 1.0, 0.0),), ambient=0.0, supersample=1, background=(0, 0, 0))
    tid, _, _ = rasterize(P, T, cam)
    lum = srgb_to_linear(img.rgb[..., 0])
    t = np.bincount(tid[tid >= 0]).argmax()
    assert np.ptp(lum[tid == t]) > 0.01


def two_quads(za, zb):
    """Two unit quads side by side overlapping in x ∈ [0, 1]: A over [-1, 1], B over [0, 2]."""
    P = np.array([[-1, -1, za], [1, -1, za], [1, 1, za], [-1, 1, za],
                  [0, -1, zb], [2, -1, zb], [2, 1, zb], [0, 1, zb]], float)
    T = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    return P, T


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_depth_buffer_keeps_the_nearer_quad_whatever_the_drawing_order(order):
    P, T = two_quads(0.0, 0.5)            # B nearer the camera (+z)
    halves = [T[:2], T[2:]]
    T = np.vstack([halves[order[0]], halves[order[1]]])
    colour = np.zeros((4, 3))
    b_rows = slice(2, 4) if order == (0, 1) else slice(0, 2)
    colour[:] = (1, 0, 0)
    colour[b_rows] = (0, 0, 1)
    cam = Camera.fit(P, "front", 60, 30, fov=10.0, margin=0.05)
    img = render(P, T, cam, albedo=colour, lights=(Light((0, 0, 1), 1.0, 0.0),), ambient=0.0,
                 specular=np.zeros(4), supersample=2)
    xy, _ = cam.project([[-0.5, 0, 0], [0.5, 0, 0.5], [0.5, 0, 0.0], [1.5, 0, 0.5]])
    px = lambda k: img.rgb[int(xy[k, 1]), int(xy[k, 0])]  # noqa: E731
    assert px(0)[0] > 0.9 and px(0)[2] < 0.1          # A alone
    assert px(1)[2] > 0.9 and px(1)[0] < 0.1          # the overlap: B, nearer
    assert px(3)[2] > 0.9 and px(3)[0] < 0.1          # B alone


def test_depth_buffer_resolves_crossing_quads_per_pixel():
    # Two planes crossing at x = 0: z = x (A) and z = -x (B). A painter's sort by
    # triangle depth cannot get this right; a depth buffer gives A for x > 0, B for x < 0.
    P = np.array([[-1, -1, -1], [1, -1, 1], [1, 1, 1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, -1], [1, 1, -1], [-1, 1, 1]], float)
    T = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    cam = Camera.fit(P, "front", 40, 40, fov=10.0, margin=0.0)
    tid, _, depth = rasterize(P, T, cam)
    xy, d = cam.project(np.array([[x, 0.3, abs(x)] for x in (-0.6, -0.2, 0.2, 0.6)]))
    for (u, v), x, dd in zip(xy, (-0.6, -0.2, 0.2, 0.6), d):
        t = tid[int(v), int(u)]
        assert (t >= 2) == (x < 0)
        assert depth[int(v), int(u)] == pytest.approx(dd, rel=2e-2)


def test_perspective_correct_barycentrics_interpolate_world_positions():
    # A receding quad in a wide lens: interpolating x with screen-space weights would
    # be off; perspective-correct ones give the world point the pixel's ray hits.
    P = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, -4], [-1, 1, -4]], float)
    T = np.array([[0, 1, 2], [0, 2, 3]])
    cam = Camera.fit(P, "front", 64, 64, fov=60.0)
    tid, bary, _ = rasterize(P, T, cam)
    ys, xs = np.nonzero(tid >= 0)
    t = tid[ys, xs]
    b = bary[ys, xs]
    W = (1 - b[:, :1] - b[:, 1:2]) * P[T[t, 0]] + b[:, :1] * P[T[t, 1]] + b[:, 1:2] * P[T[t, 2]]
    back, _ = cam.project(W)
    assert np.abs(back - np.stack([xs + 0.5, ys + 0.5], 1)).max() < 1e-6


def test_supersampling_antialiases_edges():
    P = np.array([[-1, -1, 0], [1, -0.6, 0], [0.2, 1, 0]], float)
    cam = Camera.fit(P, "front", 32, 32, margin=0.1)
    sharp = render(P, [[0, 1, 2]], cam, supersample=1).coverage
    soft = render(P, [[0, 1, 2]], cam, supersample=4).coverage
    assert set(np.unique(sharp)) <= {0.0, 1.0}
    partial = (soft > 0) & (soft < 1)
    assert partial.sum() > 40
    assert abs(soft.sum() - sharp.sum()) < 0.05 * sharp.sum()


def test_ambient_occlusion_open_outside_dark_inside():
    # Analytically 1 on a sphere's outside and 0 on its inside; the depth maps'
    # tolerance near the silhouette leaves a little light inside, less with resolution.
    P, T = uv_sphere(16, 32)
    outside = ambient_occlusion(P, T, directions=32, resolution=64, smooth=0)
    assert outside.min() > 0.97
    coarse = ambient_occlusion(P, T[:, ::-1], directions=48, resolution=64, smooth=0)
    fine = ambient_occlusion(P, T[:, ::-1], directions=48, resolution=128, smooth=0)
    assert fine.mean() < 0.1 and fine.max() < 0.2
    assert fine.mean() < coarse.mean()


def test_ambient_occlusion_smoothing_takes_out_speckle_not_level():
    P, T = uv_sphere(24, 48)
    raw = ambient_occlusion(P, T[:, ::-1], directions=24, resolution=64, smooth=0)
    smooth = ambient_occlusion(P, T[:, ::-1], directions=24, resolution=64, smooth=3)
    assert smooth.std() < 0.8 * raw.std()
    assert abs(smooth.mean() - raw.mean()) < 0.02
    assert np.allclose(ambient_occlusion(P, T, directions=24, resolution=64, smooth=3), 1.0, atol=0.03)


def test_ambient_occlusion_darkens_a_pit():
    # A solid block with a deep narrow square well in its top: the well's bottom sees
    # only a small cone of sky (cosine-weighted, about (width / depth)² ≈ 0.04 of it).
    s, h, d = 0.2, 2.0, 3.0
    P = np.array([[-2, 0, -2], [2, 0, -2], [2, 0, 2], [-2, 0, 2],                  # top corners
                  [-s, 0, -s], [s, 0, -s], [s, 0, s], [-s, 0, s],                  # well mouth
                  [-s, -h, -s], [s, -h, -s], [s, -h, s], [-s, -h, s],              # well bottom
                  [-2, -d, -2], [2, -d, -2], [2, -d, 2], [-2, -d, 2]], float)      # block bottom
    T = np.array([[0, 5, 4], [0, 1, 5], [1, 6, 5], [1, 2, 6], [2, 7, 6], [2, 3, 7], [3, 4, 7], [3, 0, 4],
                  [4, 8, 9], [4, 9, 5], [5, 9, 10], [5, 10, 6], [6, 10, 11], [6, 11, 7], [7, 11, 8], [7, 8, 4],
                  [8, 9, 10], [8, 10, 11],
                  [0, 12, 13], [0, 13, 1], [1, 13, 14], [1, 14, 2], [2, 14, 15], [2, 15, 3], [3, 15, 12],
                  [3, 12, 0], [12, 14, 13], [12, 15, 14]])
    N = np.zeros_like(P)
    N[:12] = (0, 1, 0)        # the top and the well's bottom face up
    N[12:] = (0, -1, 0)
    ao = ambient_occlusion(P, T, normals=N, directions=96, resolution=128, smooth=0)
    assert ao[:4].min() > 0.95
    assert ao[8:12].max() < 0.15


def test_srgb_round_trip():
    x = np.linspace(0, 1, 11)
    assert np.allclose(linear_to_srgb(srgb_to_linear(x)), x)


# -- facerig.plot ---------------------------------------------------------------


def small_head():
    from rigs import default_face
    return default_face(800)


def test_mesh_look_colours_material_groups_and_hides_see_through_layers():
    from facerig.surface import FaceLabels, Surface
    groups = Surface(face_sets={"material": FaceLabels(("M_Teeth", "M_LacrimalFluid"), [0, 1])})
    m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [3, 3], [0, 1, 2, 0, 2, 3], surface=groups)
    look = mesh_look(m)
    assert look.tri_face.tolist() == [0]
    assert look.albedo[0].tolist() == [0.92, 0.89, 0.80]
    # No groups: the largest part is skin, the others another colour.
    two = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 0, 0], [6, 0, 0], [6, 1, 0]],
                   [4, 3], [0, 1, 2, 3, 4, 5, 6])
    look = mesh_look(two)
    skin = look.albedo[look.tri_face == 0][0]
    other = look.albedo[look.tri_face == 1][0]
    assert not np.allclose(skin, other)
    assert look.skin[look.tri_face == 0].all() and not look.skin[look.tri_face == 1].any()


def test_map_values_colour_the_skin_and_leave_other_parts_alone():
    from facerig.plot import OTHER_PART
    # A big square (skin) and a small one beside it (another part), flat and facing the camera.
    P = np.array([[0, 0, 0], [4, 0, 0], [4, 4, 0], [0, 4, 0], [5, 0, 0], [6, 0, 0], [6, 1, 0], [5, 1, 0.0]])
    m = PolyMesh(P, [4, 4], [0, 1, 2, 3, 4, 5, 6, 7])
    cam = Camera.fit(P, "front", 60, 60, fov=2.0, margin=0.0)
    img = render_mesh(m, camera=cam, vertex_values=np.ones(8), vmin=0, vmax=1, occlusion=False, supersample=1)
    xy, _ = cam.project([[2, 2, 0], [5.5, 0.5, 0]])
    skin_px = img.rgb[int(xy[0, 1]), int(xy[0, 0])]
    other_px = img.rgb[int(xy[1, 1]), int(xy[1, 0])]
    assert skin_px[0] > 2 * skin_px[1]                     # the map's top colour: red
    hue = np.asarray(OTHER_PART) / max(OTHER_PART)
    assert np.allclose(other_px / other_px.max(), hue, atol=0.03)   # the part's own colour, shaded


def test_render_mesh_fills_the_frame_and_is_deterministic():
    m = small_head()
    a = render_mesh(m, width=48, height=48)
    b = render_mesh(m, width=48, height=48)
    assert np.array_equal(a.rgb, b.rgb)
    assert a.coverage.mean() > 0.3
    # The framed points all land inside the image.
    xy, _ = a.camera.project(m.points)
    assert xy.min() >= -1e-6 and xy.max() <= 48 + 1e-6


def test_plot_functions_write_pngs(tmp_path):
    from matplotlib.image import imread
    m = small_head()
    moved = np.where(m.points[:, 1:2] < 0, m.points * [1.4, 1.0, 1.2], m.points)
    plot_poses(m, {"down": moved, "same": m.points}, tmp_path / "sheet.png", size=40, columns=2)
    sheet = imread(tmp_path / "sheet.png")
    assert sheet.shape[:2] == (60, 160)   # one row of two rest + pose pairs, each under a title strip
    plot_closeup(m, moved, tmp_path / "close.png", size=32)
    close = imread(tmp_path / "close.png")
    assert close.shape[:2] == (64, 64)
    # Rest (left) and pose (right) differ; each view row differs from the other.
    assert np.abs(close[:32, :32] - close[:32, 32:]).mean() > 0.01
    assert np.abs(close[:32, :32] - close[32:, :32]).mean() > 0.01
    plot_map(m, m.points[:, 0], tmp_path / "map.png", size=40)
    single = imread(tmp_path / "map.png")[..., :3]
    # White (low) to red (high) across the head: the reddest pixels are on its +x side.
    red = (single[..., 0] > 0.6) & (single[..., 1] < 0.3)
    assert red.any() and np.flatnonzero(red.any(axis=0)).mean() > single.shape[1] / 2
    plot_maps(m, {"x": m.points[:, 0], "y": m.points[:, 1]}, tmp_path / "maps.png", size=40)
    assert imread(tmp_path / "maps.png").shape[:2] == (60, 80)


def test_closeup_camera_frames_the_given_faces():
    m = small_head()
    low = np.zeros(m.n_faces, bool)
    cen = np.add.reduceat(m.points[m.face_indices], m.face_offsets[:-1]) / m.face_counts[:, None]
    low[(cen[:, 1] < 0) & (cen[:, 2] > 0)] = True
    cam = closeup_camera(m, low, "front", 50, 50)
    pts = m.points[np.unique(m.face_indices[np.repeat(low, m.face_counts)])]
    xy, _ = cam.project(pts)
    assert xy.min() > -1e-6 and xy.max() < 50 + 1e-6
    # Tight: the framed points reach two opposite borders.
    span = xy.max(axis=0) - xy.min(axis=0)
    assert span.max() > 49
