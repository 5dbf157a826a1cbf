"""Pictures: weight maps, curvenets and poses rendered to PNG (matplotlib, Agg).

A small orthographic painter's-algorithm renderer: faces are projected,
back faces culled, the rest sorted far to near and drawn as 2-D polygons
with Lambert shading and a depth cue (further back is darker, so the inside
of an open mouth reads as such). It needs nothing beyond matplotlib and is fast enough
for meshes of a few hundred thousand faces.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.colors import LinearSegmentedColormap
# Figures made directly, not through pyplot: drawing a PNG needs no GUI
# backend, and importing facerig leaves the user's backend alone.
from matplotlib.figure import Figure

from .mesh import PolyMesh

#: White → red, as the talk's Figure 2.
WHITE_RED = LinearSegmentedColormap.from_list("white_red", ["#ffffff", "#ff9a8a", "#d7261e", "#7f0000"])
SET_COLOR = "#22c55e"     # hand-set curvenet points (green)
AUTO_COLOR = "#06b6d4"    # auto-smoothed curvenet points (cyan)
CURVE_COLOR = "#7c3aed"   # the curvenet (purple)

VIEWS = {"front": (0.0, 0.0), "three_quarter": (35.0, 10.0), "side": (90.0, 0.0),
         "below": (0.0, -30.0)}


def view_rotation(view="front") -> np.ndarray:
    """3×3 rotation taking world coordinates (+y up, face toward +z) to the camera's.

    ``view`` is a name from :data:`VIEWS` or ``(azimuth, elevation)`` in degrees;
    the camera looks down −z of its own frame.
    """
    az, el = VIEWS[view] if isinstance(view, str) else view
    a, e = math.radians(az), math.radians(el)
    Ry = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(e), -math.sin(e)], [0, math.sin(e), math.cos(e)]])
    return Rx.T @ Ry


def draw_mesh(ax, mesh: PolyMesh, points=None, face_values=None, vertex_values=None,
              cmap=WHITE_RED, vmin=None, vmax=None, view="front", base_color=(0.85, 0.82, 0.78),
              mask=None):
    """Draw a shaded mesh into a matplotlib axes.

    Parameters
    ----------
    ax : matplotlib Axes
    mesh : PolyMesh
    points : (N, 3) array, optional
        Positions to draw (a pose); the mesh's own by default.
    face_values, vertex_values : array, optional
        Scalars to colour by (vertex values are averaged per face).
    cmap, vmin, vmax
        Colour mapping of the values.
    view : str or (azimuth, elevation)
    base_color : RGB
        Colour where no values are given.
    mask : (F,) bool, optional
        Faces to draw (all by default).

    Returns
    -------
    R : (3, 3) array
        The view rotation, so overlays can be projected the same way.
    """
    X = mesh.points if points is None else np.asarray(points)
    R = view_rotation(view)
    Y = X @ R.T
    tri, tri_face = mesh.triangles
    if mask is not None:
        keep = np.asarray(mask)[tri_face]
        tri, tri_face = tri[keep], tri_face[keep]
    P = Y[tri]
    n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    nn = np.linalg.norm(n, axis=1)
    front = n[:, 2] > 0
    tri, tri_face, P, n, nn = tri[front], tri_face[front], P[front], n[front], nn[front]
    shade = 0.35 + 0.65 * np.clip(n[:, 2] / np.maximum(nn, 1e-300), 0, 1)
    light = np.array([-0.4, 0.5, 0.77])
    shade = 0.8 * shade + 0.2 * np.clip((n @ light) / np.maximum(nn, 1e-300), 0, 1)
    if vertex_values is not None:
        vals = np.asarray(vertex_values)[tri].mean(axis=1)
    elif face_values is not None:
        vals = np.asarray(face_values)[tri_face]
    else:
        vals = None
    if vals is not None:
        lo = np.nanmin(vals) if vmin is None else vmin
        hi = np.nanmax(vals) if vmax is None else vmax
        rgb = cmap(np.clip((vals - lo) / max(hi - lo, 1e-300), 0, 1))[:, :3]
    else:
        rgb = np.tile(base_color, (len(tri), 1))
    # A depth cue: what lies further back (the inside of an open mouth) is darker.
    z = P[:, :, 2].mean(axis=1)
    zr = max(float(np.ptp(z)), 1e-300) if len(z) else 1.0
    shade *= 0.45 + 0.55 * (z - (z.min() if len(z) else 0.0)) / zr
    rgb = rgb * shade[:, None]
    order = np.argsort(z)
    pc = PolyCollection(P[order][:, :, :2], facecolors=rgb[order], edgecolors="none",
                        antialiased=False)
    ax.add_collection(pc)
    drawn = Y[np.unique(tri)]
    lo, hi = drawn.min(axis=0), drawn.max(axis=0)
    pad = 0.03 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.axis("off")
    return R


def draw_curvenet(ax, curvenet, R, control_points=None, map_name=None, linewidth=1.2,
                  point_size=14.0):
    """Overlay a curvenet: its curves and its control points.

    With ``map_name``, hand-set points are green and auto-smoothed ones cyan
    (as the talk's Figure 2); otherwise all points are drawn in the curve colour.

    Parameters
    ----------
    ax : matplotlib Axes
    curvenet : Curvenet
    R : (3, 3) array
        The view rotation returned by :func:`draw_mesh`.
    control_points : (P, 3) array, optional
        Posed control points (rest by default).
    map_name : str, optional
    """
    from .raster import curve_splines
    C = curvenet.rest_positions if control_points is None else np.asarray(control_points)
    lift = np.array([0.0, 0.0, 1e-3])
    for c, spline in zip(curvenet.curves, curve_splines(curvenet)):
        s = np.linspace(0, spline.n_segments, 12 * spline.n_segments + 1)
        pts = spline.evaluate(C[c.points], s) @ R.T + lift
        ax.plot(pts[:, 0], pts[:, 1], color=CURVE_COLOR, lw=linewidth, zorder=3)
    used = np.flatnonzero(curvenet.degrees() > 0)
    Y = C[used] @ R.T
    if map_name is None:
        ax.scatter(Y[:, 0], Y[:, 1], s=point_size, c=CURVE_COLOR, zorder=4, linewidths=0)
        return
    fixed = np.isin(used, list(curvenet.set_values(map_name)))
    ax.scatter(Y[~fixed, 0], Y[~fixed, 1], s=point_size, c=AUTO_COLOR, zorder=4,
               linewidths=0.3, edgecolors="k", label="auto-smooth")
    ax.scatter(Y[fixed, 0], Y[fixed, 1], s=point_size * 1.4, c=SET_COLOR, zorder=5,
               linewidths=0.3, edgecolors="k", label="hand-set")


def save_figure(fig, path) -> None:
    """Save a figure to PNG atomically."""
    from .io import atomic_path
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=fig.dpi, format="png")


def plot_map(mesh: PolyMesh, values, path, curvenet=None, map_name=None, title=None,
             view="front", vmin=None, vmax=None, size=5.0, crop=None) -> None:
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
    size : float
        Figure size in inches.
    crop : (F,) bool, optional
        Faces to draw (all by default).

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "u.png"
    >>> plot_map(m, [0, 1, 1, 0], p); p.stat().st_size > 0
    True
    """
    fig = Figure(figsize=(size, size), dpi=120)
    ax = fig.subplots()
    R = draw_mesh(ax, mesh, vertex_values=values, vmin=vmin, vmax=vmax, view=view, mask=crop)
    if curvenet is not None:
        draw_curvenet(ax, curvenet, R, map_name=map_name)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    save_figure(fig, path)


def plot_maps(mesh: PolyMesh, maps: dict, path, curvenet=None, view="front", crop=None,
              size=3.6) -> None:
    """The talk's Figure 2: for each map, the curvenet's weights (top) and the surface map (bottom).

    Parameters
    ----------
    mesh : PolyMesh
    maps : dict of str → (N,) array
    path : str or Path
        PNG to write.
    curvenet : Curvenet, optional
        Its points coloured by weight on the top row, hand-set ones outlined.
    view : str or (azimuth, elevation)
    crop : (F,) bool, optional
        Faces to draw (e.g. the face region only).
    size : float
        Inches per panel.
    """
    names = list(maps)
    rows = 2 if curvenet is not None else 1
    fig = Figure(figsize=(size * len(names), size * rows), dpi=110)
    axes = fig.subplots(rows, len(names), squeeze=False)
    for k, name in enumerate(names):
        vals = np.asarray(maps[name])
        lo, hi = float(vals.min()), float(vals.max())
        if curvenet is not None:
            ax = axes[0, k]
            R = draw_mesh(ax, mesh, view=view, mask=crop)
            from .raster import curve_splines
            w = curvenet.weights(name)
            C = curvenet.rest_positions
            for c, spline in zip(curvenet.curves, curve_splines(curvenet)):
                s = np.linspace(0, spline.n_segments, 8 * spline.n_segments + 1)
                pts = spline.evaluate(C[c.points], s) @ R.T
                idx, wts = spline.stencil(s)
                vals_c = (wts * w[c.points][idx]).sum(axis=1)
                ax.scatter(pts[:, 0], pts[:, 1], c=vals_c, cmap=WHITE_RED, vmin=lo, vmax=hi,
                           s=4, zorder=3, linewidths=0)
            used = np.flatnonzero(curvenet.degrees() > 0)
            Y = C[used] @ R.T
            fixed = np.isin(used, list(curvenet.set_values(name)))
            ax.scatter(Y[~fixed, 0], Y[~fixed, 1], s=16, c=AUTO_COLOR, zorder=4,
                       linewidths=0.3, edgecolors="k")
            ax.scatter(Y[fixed, 0], Y[fixed, 1], s=22, c=SET_COLOR, zorder=5,
                       linewidths=0.3, edgecolors="k")
            ax.set_title(f"{name}: curvenet")
        ax = axes[rows - 1, k]
        draw_mesh(ax, mesh, vertex_values=vals, vmin=lo, vmax=hi, view=view, mask=crop)
        ax.set_title(f"{name} [{lo:.2f}, {hi:.2f}]")
    fig.tight_layout()
    save_figure(fig, path)


def plot_poses(mesh: PolyMesh, poses: dict, path, view="front", columns=None, crop=None,
               size=2.6, color_by_displacement=True) -> None:
    """A contact sheet of posed meshes, one panel each, titled by name.

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh (its connectivity and rest positions).
    poses : dict of str → (N, 3) array
    path : str or Path
        PNG to write.
    view : str or (azimuth, elevation)
    columns : int, optional
    crop : (F,) bool, optional
        Faces to draw.
    size : float
        Inches per panel.
    color_by_displacement : bool
        Tint each panel by distance from rest (white → red, shared scale).
    """
    names = list(poses)
    cols = columns or min(len(names), 5)
    rows = int(np.ceil(len(names) / cols))
    fig = Figure(figsize=(size * cols, size * rows), dpi=110)
    axes = fig.subplots(rows, cols, squeeze=False)
    disp = {n: np.linalg.norm(np.asarray(p) - mesh.points, axis=1) for n, p in poses.items()}
    hi = max([float(d.max()) for d in disp.values()] + [1e-12])
    for ax in axes.ravel():
        ax.axis("off")
    for k, name in enumerate(names):
        ax = axes.ravel()[k]
        draw_mesh(ax, mesh, points=poses[name], view=view, mask=crop,
                  vertex_values=disp[name] if color_by_displacement else None, vmin=0, vmax=hi)
        ax.set_title(name, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
