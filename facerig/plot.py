"""Pictures: weight maps, curvenets and poses rendered to PNG.

Meshes are drawn by :mod:`facerig.render` (a depth buffer, smooth shading
from point normals, a key and a fill light, ambient occlusion, antialiasing)
and laid out, titled and overlaid with curvenets by matplotlib (Agg), each
render shown pixel for pixel. Parts are coloured from the mesh's material
groups when it has them (skin, teeth, gums and tongue, sclera, iris, lashes;
ICT-FaceKit's transparent eye layers are left out), else the largest part
is skin and the others a neutral ivory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.colors import LinearSegmentedColormap
# Figures made directly, not through pyplot: drawing a PNG needs no GUI
# backend, and importing facerig leaves the user's backend alone.
from matplotlib.figure import Figure

from .mesh import PolyMesh
from .render import VIEWS, Camera, Image, ambient_occlusion, render, view_rotation  # noqa: F401

#: White → red, as the talk's Figure 2.
WHITE_RED = LinearSegmentedColormap.from_list("white_red", ["#ffffff", "#ff9a8a", "#d7261e", "#7f0000"])
SET_COLOR = "#22c55e"     # hand-set curvenet points (green)
AUTO_COLOR = "#06b6d4"    # auto-smoothed curvenet points (cyan)
CURVE_COLOR = "#7c3aed"   # the curvenet (purple)

SKIN = (0.86, 0.67, 0.56)
OTHER_PART = (0.88, 0.86, 0.80)
#: Material-group name fragments → (sRGB albedo, specular strength); first match wins.
MATERIALS = (
    (("teeth", "tooth"), (0.92, 0.89, 0.80), 0.35),
    (("gum", "tongue", "mouth"), (0.42, 0.12, 0.13), 0.25),
    (("sclera",), (0.93, 0.92, 0.89), 0.5),
    (("iris",), (0.32, 0.22, 0.14), 0.6),
    (("pupil",), (0.03, 0.03, 0.03), 0.6),
    (("brow",), (0.10, 0.08, 0.07), 0.0),
)
#: Material groups not drawn: ICT-FaceKit's see-through layers over the eyes, and lashes,
#: which are cards cut out by a texture (opaque, they are a black band round each eye).
HIDDEN_MATERIALS = ("lacrimal", "eyeblend", "occlusion", "cornea", "lash")


@dataclass(frozen=True)
class Look:
    """What to draw of a mesh and in which colours: its triangles (hidden groups left out),
    their source faces, sRGB albedo and specular strength per triangle, and which are
    skin (where weight maps are shown; teeth, eyes and the like keep their colours)."""

    triangles: np.ndarray
    tri_face: np.ndarray
    albedo: np.ndarray
    specular: np.ndarray
    skin: np.ndarray


def mesh_look(mesh: PolyMesh, mask=None) -> Look:
    """Colours per triangle from the mesh's material groups, or from parts where it has none.

    Parameters
    ----------
    mesh : PolyMesh
        Its ``surface.face_sets["material"]`` (OBJ ``usemtl``, USD
        ``materialBind`` subsets) names the groups; they follow any faces the
        rig removed.
    mask : (F,) bool, optional
        Faces to draw (all by default).

    Returns
    -------
    Look

    Examples
    --------
    >>> from facerig.surface import FaceLabels, Surface
    >>> groups = Surface(face_sets={"material": FaceLabels(("M_Face", "M_Teeth"), [0, 1])})
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [3, 3], [0, 1, 2, 0, 2, 3], surface=groups)
    >>> look = mesh_look(m)
    >>> look.albedo.round(2).tolist()
    [[0.86, 0.67, 0.56], [0.92, 0.89, 0.8]]
    """
    tri, tri_face = mesh.triangles
    keep = np.ones(len(tri), bool) if mask is None else np.asarray(mask, bool)[tri_face]
    labels = mesh.surface.face_sets.get("material")
    if labels is not None:
        # Faces in no group (index -1) take a last, unnamed group: skin.
        names = [n.lower() for n in labels.names] + [""]
        colour = np.tile(SKIN, (len(names), 1))
        spec = np.full(len(names), 0.12)
        hidden = np.zeros(len(names), bool)
        skin = np.ones(len(names), bool)
        for k, name in enumerate(names):
            hidden[k] = any(h in name for h in HIDDEN_MATERIALS)
            for keys, rgb, s in MATERIALS:
                if any(key in name for key in keys):
                    colour[k], spec[k], skin[k] = rgb, s, False
                    break
        fm = np.where(labels.index < 0, len(names) - 1, labels.index)
        face_colour, face_spec, face_skin = colour[fm], spec[fm], skin[fm]
        hide = hidden[fm]
        _open_eyes(mesh, fm, names, face_colour, hide)
        keep &= ~hide[tri_face]
    else:
        comp = mesh.face_components
        skin = np.argmax(np.bincount(comp)) if len(comp) else 0
        face_skin = comp == skin
        face_colour = np.where(face_skin[:, None], SKIN, OTHER_PART)
        face_spec = np.where(face_skin, 0.12, 0.3)
    tri, tri_face = tri[keep], tri_face[keep]
    return Look(tri, tri_face, face_colour[tri_face], face_spec[tri_face], face_skin[tri_face])


#: Half-angles (degrees, from the eyeball's centre) of the iris and the pupil.
IRIS_ANGLE, PUPIL_ANGLE = 24.0, 10.0


def _open_eyes(mesh, fm, names, face_colour, hide) -> None:
    """Without textures an eyeball's sclera hides its iris: cut the sclera open over the iris.

    Each sclera part's faces within :data:`IRIS_ANGLE` of ``+z`` (the
    project's facing direction) seen from the part's centre are hidden, and
    the iris groups' faces there coloured iris, within :data:`PUPIL_ANGLE` black.
    """
    sclera = [k for k, n in enumerate(names) if "sclera" in n]
    iris = [k for k, n in enumerate(names) if "iris" in n]
    if not sclera or not iris:
        return
    cen = mesh.face_centroids()
    comp = mesh.face_components
    eye_faces = np.isin(fm, sclera + iris)
    for part in np.unique(comp[np.isin(fm, sclera)]):
        mine = comp == part
        P = cen[mine]
        centre = (P.min(axis=0) + P.max(axis=0)) / 2
        # The iris part of this eye: iris faces whose centre lies within this eyeball's box.
        near = eye_faces & np.all(np.abs(cen - centre) <= (P.max(axis=0) - P.min(axis=0)) / 2 * 1.05, axis=1)
        d = cen - centre
        angle = np.degrees(np.arccos(np.clip(d[:, 2] / np.maximum(np.linalg.norm(d, axis=1), 1e-12), -1, 1)))
        hide |= mine & (angle < IRIS_ANGLE)
        in_iris = near & np.isin(fm, iris)
        hide |= in_iris & (angle >= IRIS_ANGLE)
        face_colour[in_iris & (angle < IRIS_ANGLE)] = MATERIALS[3][1]
        face_colour[in_iris & (angle < PUPIL_ANGLE)] = MATERIALS[4][1]


def frame_points(mesh: PolyMesh, frame=None, points=None) -> np.ndarray:
    """The points a camera frames: those of the ``frame`` faces (all by default)."""
    X = mesh.points if points is None else np.asarray(points)
    if frame is None:
        return X
    return X[np.unique(mesh.face_indices[np.repeat(np.asarray(frame, bool), mesh.face_counts)])]


_AO_CACHE: dict = {}


def _occlusion(points, triangles) -> np.ndarray:
    """Ambient occlusion of a pose; pictures of one pose (views, maps) share it."""
    import hashlib
    key = hashlib.blake2b(np.ascontiguousarray(points).tobytes()
                          + np.ascontiguousarray(triangles).tobytes(), digest_size=16).digest()
    if key not in _AO_CACHE:
        if len(_AO_CACHE) >= 8:
            _AO_CACHE.pop(next(iter(_AO_CACHE)))
        _AO_CACHE[key] = ambient_occlusion(points, triangles)
    return _AO_CACHE[key]


def render_mesh(mesh: PolyMesh, points=None, camera: Camera | None = None, view="front",
                width=400, height=400, look: Look | None = None, vertex_values=None,
                face_values=None, cmap=WHITE_RED, vmin=None, vmax=None, frame=None,
                occlusion=True, supersample=3, flat=False) -> Image:
    """Render a mesh (or a pose of it) to an :class:`~facerig.render.Image`.

    Parameters
    ----------
    mesh : PolyMesh
    points : (N, 3) array, optional
        A pose; the mesh's own points by default.
    camera : Camera, optional
        By default one from ``view`` framing the ``frame`` faces of the rest mesh.
    view : str or (azimuth, elevation)
    width, height : int
    look : Look, optional
        Triangles and colours (:func:`mesh_look`; parts coloured by default).
    vertex_values, face_values : array, optional
        Scalars coloured through ``cmap`` (over ``vmin``–``vmax``) on the look's skin
        triangles instead of its colours.
    frame : (F,) bool, optional
        Faces the default camera frames.
    occlusion : bool
        Ambient occlusion (darkens cavities such as the inside of the mouth).
    supersample : int
    flat : bool
        Brighter, flatter light, so map colours read true.

    Returns
    -------
    Image

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> render_mesh(m, width=20, height=20, occlusion=False).rgb.shape
    (20, 20, 3)
    """
    X = mesh.points if points is None else np.asarray(points, float)
    look = mesh_look(mesh) if look is None else look
    if camera is None:
        camera = Camera.fit(frame_points(mesh, frame), view, width, height, scene=X)
    ao = _occlusion(X, look.triangles) if occlusion else None
    kw = {}
    if vertex_values is not None or face_values is not None:
        vals = np.asarray(vertex_values if vertex_values is not None else face_values, float)
        lo = float(np.nanmin(vals)) if vmin is None else vmin
        hi = float(np.nanmax(vals)) if vmax is None else vmax
        rgb = cmap(np.clip((vals - lo) / max(hi - lo, 1e-300), 0, 1))[:, :3]
        # Values colour the skin; teeth, eyes and other parts keep the look's colours.
        corner = np.repeat(look.albedo[:, None, :], 3, axis=1)
        sk = look.skin
        corner[sk] = rgb[look.triangles[sk]] if vertex_values is not None else rgb[look.tri_face[sk], None, :]
        kw["corner_albedo"] = corner
        kw["specular"] = np.where(sk, 0.05, look.specular)
    else:
        kw["albedo"] = look.albedo
        kw["specular"] = look.specular
    if flat:
        from .render import Light
        kw["lights"] = (Light((-0.3, 0.4, 0.87), 0.55, 0.3), Light((0.5, 0.0, 0.87), 0.2, 0.0))
        kw["ambient"] = 0.45
    return render(X, look.triangles, camera, ao=ao, supersample=supersample, **kw)


def _show(ax, image: Image) -> None:
    ax.imshow(image.rgb, interpolation="nearest", extent=(0, image.camera.width, image.camera.height, 0))
    ax.set_xlim(0, image.camera.width)
    ax.set_ylim(image.camera.height, 0)
    ax.axis("off")


def draw_mesh(ax, mesh: PolyMesh, points=None, face_values=None, vertex_values=None,
              cmap=WHITE_RED, vmin=None, vmax=None, view="front", mask=None, frame=None,
              look=None, pixels=None, **kw) -> Image:
    """Render a mesh into a matplotlib axes, pixel for pixel.

    Parameters
    ----------
    ax : matplotlib Axes
    mesh : PolyMesh
    points : (N, 3) array, optional
        Positions to draw (a pose); the mesh's own by default.
    face_values, vertex_values : array, optional
        Scalars to colour by through ``cmap``, ``vmin``, ``vmax``.
    view : str or (azimuth, elevation)
    mask : (F,) bool, optional
        Faces to draw (all by default); also what is framed unless ``frame`` is given.
    frame : (F,) bool, optional
        Faces the camera frames.
    look : Look, optional
    pixels : (int, int), optional
        Render size; the axes' size in pixels by default.
    **kw
        Passed to :func:`render_mesh`.

    Returns
    -------
    Image
        The render with its camera, for overlays (:func:`draw_curvenet`).
    """
    if pixels is None:
        fig = ax.figure
        box = ax.get_position()
        w, h = fig.get_size_inches() * fig.dpi
        side = int(max(16, min(box.width * w, box.height * h)))
        pixels = (side, side)
    if look is None:
        look = mesh_look(mesh, mask=mask)
    img = render_mesh(mesh, points=points, view=view, width=pixels[0], height=pixels[1], look=look,
                      vertex_values=vertex_values, face_values=face_values, cmap=cmap, vmin=vmin,
                      vmax=vmax, frame=mask if frame is None else frame, **kw)
    _show(ax, img)
    return img


def _visible(image: Image, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions of 3-D points and whether each is in front of the rendered surface."""
    xy, d = image.camera.project(pts)
    # A curve on the surface is seen where its depth is the buffer's, up to a
    # tolerance of a few pixels' footprint.
    tol = 6.0 * np.maximum(d, 1e-12) / image.camera.focal
    return xy, d <= image.depth_at(xy) + tol


def draw_curvenet(ax, curvenet, image: Image, control_points=None, map_name=None, linewidth=1.2,
                  point_size=14.0) -> None:
    """Overlay a curvenet on a render: its curves and control points, hidden where behind the surface.

    With ``map_name``, hand-set points are green and auto-smoothed ones cyan
    (as the talk's Figure 2); otherwise all points are drawn in the curve colour.

    Parameters
    ----------
    ax : matplotlib Axes
    curvenet : Curvenet
    image : Image
        The render returned by :func:`draw_mesh`.
    control_points : (P, 3) array, optional
        Posed control points (rest by default).
    map_name : str, optional
    """
    from .raster import curve_splines
    C = curvenet.rest_positions if control_points is None else np.asarray(control_points)
    for c, spline in zip(curvenet.curves, curve_splines(curvenet)):
        s = np.linspace(0, spline.n_segments, 12 * spline.n_segments + 1)
        xy, vis = _visible(image, spline.evaluate(C[c.points], s))
        xy = np.where(vis[:, None], xy, np.nan)   # NaN breaks the line where it is hidden
        ax.plot(xy[:, 0], xy[:, 1], color=CURVE_COLOR, lw=linewidth, zorder=3)
    used = np.flatnonzero(curvenet.degrees() > 0)
    xy, vis = _visible(image, C[used])
    used, xy = used[vis], xy[vis]
    if map_name is None:
        ax.scatter(xy[:, 0], xy[:, 1], s=point_size, c=CURVE_COLOR, zorder=4, linewidths=0)
        return
    fixed = np.isin(used, list(curvenet.set_values(map_name)))
    ax.scatter(xy[~fixed, 0], xy[~fixed, 1], s=point_size, c=AUTO_COLOR, zorder=4,
               linewidths=0.3, edgecolors="k", label="auto-smooth")
    ax.scatter(xy[fixed, 0], xy[fixed, 1], s=point_size * 1.4, c=SET_COLOR, zorder=5,
               linewidths=0.3, edgecolors="k", label="hand-set")


def save_figure(fig, path) -> None:
    """Save a figure to PNG atomically."""
    from .io import atomic_path
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=fig.dpi, format="png")


def save_png(rgb, path) -> None:
    """Write an (H, W, 3) sRGB image in [0, 1] to PNG atomically."""
    from matplotlib.image import imsave

    from .io import atomic_path
    with atomic_path(path) as tmp:
        imsave(tmp, np.clip(rgb, 0, 1), format="png")


def _grid(rows, cols, w, h, title_px=20, dpi=100):
    """A figure of rows × cols panels of exactly w × h pixels, each under a title strip."""
    fig = Figure(figsize=(cols * w / dpi, rows * (h + title_px) / dpi), dpi=dpi)
    W, H = cols * w, rows * (h + title_px)
    axes = np.empty((rows, cols), object)
    for r in range(rows):
        for c in range(cols):
            axes[r, c] = fig.add_axes((c * w / W, 1 - ((r + 1) * (h + title_px)) / H, w / W, h / H))
            axes[r, c].axis("off")
    return fig, axes


def plot_map(mesh: PolyMesh, values, path, curvenet=None, map_name=None, title=None,
             view="front", vmin=None, vmax=None, size=480, crop=None, look=None) -> None:
    """Render one weight map on the mesh (white → red) with its curvenet, to PNG.

    Parameters
    ----------
    mesh : PolyMesh
    values : (N,) array
        The map on the mesh points.
    path : str or Path
        PNG to write.
    curvenet : Curvenet, optional
        Drawn on top, its points green (hand-set) or cyan (auto-smooth) for ``map_name``.
    map_name : str, optional
    title : str, optional
    view : str or (azimuth, elevation)
    vmin, vmax : float, optional
    size : int
        Picture size in pixels.
    crop : (F,) bool, optional
        Faces the picture frames (all by default).
    look : Look, optional
        Triangles drawn (:func:`mesh_look`).

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "u.png"
    >>> plot_map(m, [0, 1, 1, 0], p, size=40); p.stat().st_size > 0
    True
    """
    fig, axes = _grid(1, 1, size, size, title_px=20 if title else 0)
    ax = axes[0, 0]
    img = draw_mesh(ax, mesh, vertex_values=values, vmin=vmin, vmax=vmax, view=view, frame=crop,
                    look=look, pixels=(size, size), flat=True)
    if curvenet is not None:
        draw_curvenet(ax, curvenet, img, map_name=map_name)
    if title:
        _title(fig, ax, title, fontsize=11)
    save_figure(fig, path)


def plot_maps(mesh: PolyMesh, maps: dict, path, curvenet=None, view="front", crop=None,
              size=300, look=None) -> None:
    """The talk's Figure 2: for each map, the curvenet's weights (top) and the surface map (bottom).

    Parameters
    ----------
    mesh : PolyMesh
    maps : dict of str → (N,) array
    path : str or Path
        PNG to write.
    curvenet : Curvenet, optional
        Its samples coloured by weight on the top row, hand-set points green, auto-smoothed cyan.
    view : str or (azimuth, elevation)
    crop : (F,) bool, optional
        Faces the pictures frame (e.g. the face region).
    size : int
        Pixels per panel.
    look : Look, optional
        Triangles and colours of the top row's mesh.
    """
    from .raster import curve_splines
    names = list(maps)
    rows = 2 if curvenet is not None else 1
    fig, axes = _grid(rows, len(names), size, size)
    look = look or mesh_look(mesh)
    base = None
    if curvenet is not None:
        base = render_mesh(mesh, view=view, width=size, height=size, frame=crop, look=look, flat=True)
    for k, name in enumerate(names):
        vals = np.asarray(maps[name])
        lo, hi = float(vals.min()), float(vals.max())
        if curvenet is not None:
            ax = axes[0, k]
            _show(ax, base)
            w = curvenet.weights(name)
            C = curvenet.rest_positions
            for c, spline in zip(curvenet.curves, curve_splines(curvenet)):
                s = np.linspace(0, spline.n_segments, 8 * spline.n_segments + 1)
                xy, vis = _visible(base, spline.evaluate(C[c.points], s))
                idx, wts = spline.stencil(s)
                vals_c = (wts * w[c.points][idx]).sum(axis=1)
                ax.scatter(xy[vis, 0], xy[vis, 1], c=vals_c[vis], cmap=WHITE_RED, vmin=lo, vmax=hi,
                           s=5, zorder=3, linewidths=0)
            used = np.flatnonzero(curvenet.degrees() > 0)
            xy, vis = _visible(base, C[used])
            used, xy = used[vis], xy[vis]
            fixed = np.isin(used, list(curvenet.set_values(name)))
            ax.scatter(xy[~fixed, 0], xy[~fixed, 1], s=16, c=AUTO_COLOR, zorder=4,
                       linewidths=0.3, edgecolors="k")
            ax.scatter(xy[fixed, 0], xy[fixed, 1], s=22, c=SET_COLOR, zorder=5,
                       linewidths=0.3, edgecolors="k")
            _title(fig, axes[0, k], f"{name}: curvenet")
        ax = axes[rows - 1, k]
        draw_mesh(ax, mesh, vertex_values=vals, vmin=lo, vmax=hi, view=view, frame=crop, look=look,
                  pixels=(size, size), flat=True)
        _title(fig, ax, f"{name} [{lo:.2f}, {hi:.2f}]")
    save_figure(fig, path)


def _title(fig, ax, text, fontsize=10) -> None:
    """Text centred in the strip above an axes made by :func:`_grid`."""
    box = ax.get_position()
    H = fig.get_size_inches()[1] * fig.dpi
    fig.text((box.x0 + box.x1) / 2, box.y1 + 10 / H, text, ha="center", va="center", fontsize=fontsize)


def plot_poses(mesh: PolyMesh, poses: dict, path, view="front", columns=None, crop=None,
               size=200, color_by_displacement=False, rest_beside=True, look=None) -> None:
    """A contact sheet of posed meshes, titled by name, each beside the rest pose.

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh (its connectivity and rest positions).
    poses : dict of str → (N, 3) array
    path : str or Path
        PNG to write.
    view : str or (azimuth, elevation)
    columns : int, optional
        Poses per row (rest-and-pose pairs when ``rest_beside``).
    crop : (F,) bool, optional
        Faces the pictures frame (the same camera for every panel).
    size : int
        Pixels per panel.
    color_by_displacement : bool
        Tint each pose by distance from rest (white → red, shared scale) instead of its colours.
    rest_beside : bool
        Put the rest pose left of each pose.
    look : Look, optional
        Triangles and colours (:func:`mesh_look`).
    """
    look = look or mesh_look(mesh)
    names = list(poses)
    cols = columns or min(len(names), 3 if rest_beside else 5)
    rows = int(np.ceil(len(names) / cols))
    per = 2 if rest_beside else 1
    fig, axes = _grid(rows, cols * per, size, size)
    camera = Camera.fit(frame_points(mesh, crop), view, size, size, scene=mesh.points)
    disp = {n: np.linalg.norm(np.asarray(p) - mesh.points, axis=1) for n, p in poses.items()}
    hi = max([float(d.max()) for d in disp.values()] + [1e-12])
    rest = render_mesh(mesh, camera=camera, look=look) if rest_beside else None
    for k, name in enumerate(names):
        r, c = divmod(k, cols)
        kw = dict(vertex_values=disp[name], vmin=0.0, vmax=hi) if color_by_displacement else {}
        img = render_mesh(mesh, points=poses[name], camera=camera, look=look, **kw)
        ax = axes[r, c * per + per - 1]
        _show(ax, img)
        if rest_beside:
            _show(axes[r, c * per], rest)
            _title(fig, axes[r, c * per], "rest", fontsize=8)
        _title(fig, ax, name, fontsize=10)
    save_figure(fig, path)


def closeup_camera(mesh: PolyMesh, frame, view, width, height, margin=0.0) -> Camera:
    """The camera of :func:`plot_closeup`: ``view`` framing the rest positions of ``frame`` faces."""
    return Camera.fit(frame_points(mesh, frame), view, width, height, margin=margin, scene=mesh.points)


def plot_closeup(mesh: PolyMesh, points, path, frame=None, views=("front", "three_quarter"),
                 size=360, look=None) -> None:
    """One pose in close-up: a row per view, rest on the left, the pose on the right.

    The PNG is the renders themselves, ``size`` × ``size`` pixels each, with no
    titles or borders (so pixel positions follow from :func:`closeup_camera`).

    Parameters
    ----------
    mesh : PolyMesh
    points : (N, 3) array
        The pose.
    path : str or Path
    frame : (F,) bool, optional
        Faces framed (the mouth, say); all by default.
    views : sequence of str or (azimuth, elevation)
    size : int
    look : Look, optional
    """
    look = look or mesh_look(mesh)
    rows = []
    for view in views:
        cam = closeup_camera(mesh, frame, view, size, size)
        rows.append(np.concatenate([render_mesh(mesh, camera=cam, look=look).rgb,
                                    render_mesh(mesh, points=points, camera=cam, look=look).rgb], axis=1))
    save_png(np.concatenate(rows, axis=0), path)
