"""Profile Mover benchmarks: fidelity against ICT sculpts, and per-frame cost.

Fidelity, on three nets on the ICT neutral (the face rig's own net; a sparse
mouth net; a dense one: lip seam as the mesh's own edge loop through the
landmarks, lip borders, loops, an outer anchor loop, spokes): each of four
sculpted expressions poses the net (``curvenet.points_on(sculpt)``), and the
Profile Mover's surface is compared with the sculpt over the face points the
sculpt moves (more than 5 % of its largest displacement), relative to the
sculpt's mean displacement there — next to harmonic interpolation of the
displacements on the same net and factor, the mover with its far field or
its log rotations off, and the residual form. Two strip studies: the far
field's drift, and a fold between two curves (rotations).

Timing: per-frame ``deform`` next to the two bare triangular solves it needs
on the same factor (9 and 3 right-hand sides), medians of repeated runs in one process, on
the ICT head and the procedural default face at three sizes.

Run ``python -m benchmarks.profile_mover [--quick]``; writes
``benchmarks/results/profile_mover.md`` and ``profile_mover_ict.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from deformers.profile_mover import REACH, ProfileMover
from facerig.binding import Binding
from facerig.curvenet import Curvenet
from facerig.io import read_mesh
from facerig.mesh import PolyMesh
from facerig.plot import draw_curvenet, draw_mesh
from facerig.solver import SparseCholesky

ROOT = Path(__file__).resolve().parents[1]
ASSETS = Path(os.environ.get("FACERIG_ASSETS", ROOT.parent / "shared" / "assets"))
ICT = ASSETS / "ict_facekit"
RESULTS = Path(__file__).resolve().parent / "results"
EXPRESSIONS = ("jawOpen", "mouthSmile_L", "mouthFunnel", "mouthClose")


# ---------------------------------------------------------------------------
# building nets


def front_project(mesh: PolyMesh, xy: np.ndarray, faces_mask: np.ndarray | None = None) -> np.ndarray:
    """Points of the mesh seen from the front (+z) at the given (x, y): the
    front-most triangle containing each (x, y) in projection.

    Parameters
    ----------
    mesh : PolyMesh
    xy : (K, 2) array
    faces_mask : (F,) bool, optional
        Polygons allowed (e.g. one component).

    Returns
    -------
    (K, 3) array (NaN where nothing is hit)
    """
    tri, face = mesh.triangles
    if faces_mask is not None:
        tri = tri[faces_mask[face]]
    P = mesh.points
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    out = np.full((len(xy), 3), np.nan)
    lo = np.minimum(np.minimum(a, b), c)[:, :2]
    hi = np.maximum(np.maximum(a, b), c)[:, :2]
    for k, q in enumerate(np.asarray(xy, dtype=float)):
        cand = np.flatnonzero((lo <= q).all(1) & (hi >= q).all(1))
        if not len(cand):
            continue
        A, B, C = a[cand, :2], b[cand, :2], c[cand, :2]
        den = (B[:, 1] - C[:, 1]) * (A[:, 0] - C[:, 0]) + (C[:, 0] - B[:, 0]) * (A[:, 1] - C[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            l1 = ((B[:, 1] - C[:, 1]) * (q[0] - C[:, 0]) + (C[:, 0] - B[:, 0]) * (q[1] - C[:, 1])) / den
            l2 = ((C[:, 1] - A[:, 1]) * (q[0] - C[:, 0]) + (A[:, 0] - C[:, 0]) * (q[1] - C[:, 1])) / den
        l3 = 1 - l1 - l2
        inside = (l1 >= -1e-12) & (l2 >= -1e-12) & (l3 >= -1e-12) & np.isfinite(l1)
        if not inside.any():
            continue
        z = l1 * a[cand, 2] + l2 * b[cand, 2] + l3 * c[cand, 2]
        z[~inside] = -np.inf
        j = int(np.argmax(z))
        out[k] = l1[j] * a[cand[j]] + l2[j] * b[cand[j]] + l3[j] * c[cand[j]]
    return out


def around_project(mesh: PolyMesh, psi: np.ndarray, y: np.ndarray, axis_z: float,
                   faces_mask: np.ndarray | None = None) -> np.ndarray:
    """Points of the mesh seen from outside along horizontal rays leaving the
    vertical axis ``x = 0, z = axis_z`` at angle ``psi`` (0 = straight ahead, +x positive).

    Returns
    -------
    (K, 3) array (NaN where nothing is hit)
    """
    out = np.full((len(psi), 3), np.nan)
    P = mesh.points - [0.0, 0.0, axis_z]
    for k, (a, h) in enumerate(zip(psi, y)):
        c, s = np.cos(a), np.sin(a)
        rot = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])         # turns direction psi to +z
        hit = front_project(mesh.with_points(P @ rot.T), np.array([[0.0, h]]), faces_mask)[0]
        out[k] = hit @ rot + [0.0, 0.0, axis_z]
    return out


def adjacency(mesh: PolyMesh):
    """Point neighbours, faces of each point, and each face's point set (for edge walks)."""
    nbr: dict[int, set] = {}
    for u, v in mesh.edges.tolist():
        nbr.setdefault(u, set()).add(v)
        nbr.setdefault(v, set()).add(u)
    faces_of: dict[int, list] = {}
    for f, v in zip(mesh.corner_face.tolist(), mesh.face_indices.tolist()):
        faces_of.setdefault(v, []).append(f)
    offs = mesh.face_offsets
    verts = [set(mesh.face_indices[offs[f]:offs[f + 1]].tolist()) for f in range(mesh.n_faces)]
    return nbr, faces_of, verts


def edge_loop(mesh: PolyMesh, start: int, toward: int, limit: int | None = None, adj=None) -> np.ndarray:
    """The quad edge loop leaving ``start`` along the edge to its neighbour ``toward``
    (at most its first ``limit`` points, if given: then it stops early at an irregular point).
    ``adj`` is :func:`adjacency` of the mesh, to reuse across calls."""
    nbr, faces_of, verts = adjacency(mesh) if adj is None else adj
    loop = [start]
    u, w = start, toward
    while w != start and (limit is None or len(loop) < limit):
        loop.append(w)
        beside = set().union(*(verts[f] for f in faces_of[w] if u in verts[f]))
        nxt = [x for x in nbr[w] if x not in beside]
        if len(nxt) != 1 or len(loop) > mesh.n_points:
            if limit is not None:
                break                                # a walk stops at an irregular point
            raise RuntimeError(f"edge loop from {start} breaks at point {w}")
        u, w = w, nxt[0]
    return np.array(loop)


def ict_mouth_net(mesh: PolyMesh, landmarks: dict, per_loop: int = 24, spoke_every: int = 2,
                  bag_depth: int = 12, anchor=(95.0, 5.6, 9.5, 0.5, 1.5),
                  far_loops=(0.25, 0.5, 0.75), loops=("lip_border", "loop_inner", "loop_outer")) -> Curvenet:
    """The mouth net on the ICT neutral.

    ICT welds the lips to the mouth socket, so the lip seam is not a boundary
    loop of this mesh; it is the quad edge loop through the landmarks' mouth
    corners and lip centres (checked). The lip border and two loops are
    placed in polar coordinates about the mouth centre in the front view and
    projected onto the front of the face; a farther loop and the anchor loop
    wrap round the head (rays from a vertical axis); a mouth bag loop sits
    ``bag_depth`` quad rings into the socket. Spokes run from the bag to the
    anchor through every loop, following the mesh across the lip.

    Parameters
    ----------
    mesh : PolyMesh
        The ICT neutral.
    landmarks : dict
        The parsed ``landmarks.json`` (``landmarks`` and ``vertex_ids``).
    per_loop : int
        Control points per loop.
    spoke_every : int
        A spoke at every this many loop points.
    bag_depth : int
        Rings into the mouth socket for the bag loop (0: none).
    anchor : (float, float, float, float, float)
        The anchor loop: half-angle about the head (degrees), reach above and
        below the mouth centre (cm), superellipse exponent, extra lift beside
        the eyes (cm).
    far_loops : sequence of float
        Loops between the outer mouth loop and the anchor, as fractions of
        the way out.
    loops : sequence of str
        Which of the mouth loops to build (``lip_border``, ``loop_inner``,
        ``loop_outer``), inside out.

    Returns
    -------
    Curvenet
    """
    ids = landmarks["vertex_ids"]
    lm = {k: np.asarray(v) for k, v in landmarks["landmarks"].items()}
    corner_l, upper = ids["mouth_corner_l"], ids["upper_lip_center"]
    first = min((v for v in mesh.edges[(mesh.edges == upper).any(1)].ravel() if v != upper),
                key=lambda v: np.linalg.norm(mesh.points[v] - mesh.points[corner_l]))
    adj = adjacency(mesh)
    seam = edge_loop(mesh, upper, int(first), adj=adj)
    need = [ids[k] for k in ("mouth_corner_l", "mouth_corner_r", "upper_lip_center", "lower_lip_center")]
    if not set(need) <= set(seam.tolist()):
        raise RuntimeError("the edge loop through the upper lip centre misses a mouth landmark")
    centre = 0.5 * (lm["mouth_corner_l"] + lm["mouth_corner_r"])[:2]
    sxy = mesh.points[seam, :2] - centre
    s_ang = np.arctan2(sxy[:, 1], sxy[:, 0])
    s_rad = np.linalg.norm(sxy, axis=1)
    phi = 2 * np.pi * np.arange(per_loop) / per_loop           # 0 = character's left corner, CCW (front view)
    diff = np.abs(np.angle(np.exp(1j * (s_ang[None] - phi[:, None]))))
    seam_pts = seam[np.argmin(diff, axis=1)]
    order = np.argsort(s_ang)
    r_seam = np.interp(phi, s_ang[order], s_rad[order], period=2 * np.pi)
    up = np.sin(phi) > 0
    top = np.linalg.norm(lm["upper_lip_top"][:2] - centre) - np.interp(np.pi / 2, s_ang[order], s_rad[order], period=2 * np.pi)
    bottom = np.linalg.norm(lm["lower_lip_bottom"][:2] - centre) - np.interp(-np.pi / 2, s_ang[order], s_rad[order], period=2 * np.pi)
    c2, s2 = np.cos(phi) ** 2, np.sin(phi) ** 2
    r_border = r_seam + 0.3 * c2 + np.where(up, top, bottom) * s2
    half = 0.5 * np.linalg.norm(lm["mouth_corner_l"] - lm["mouth_corner_r"])   # ≈ 2.3 cm on ICT
    radii = {
        "lip_border": r_border,
        "loop_inner": r_border + half * (0.45 * c2 + np.where(up, 0.25, 0.45) * s2),
        "loop_outer": r_border + half * (1.0 * c2 + np.where(up, 0.5, 0.95) * s2),
    }
    loops = {k: radii[k] for k in loops}
    comp = mesh.components
    face_ok = mesh.face_components == comp[upper]
    net = Curvenet(mesh)
    rings = []
    # Spokes follow the mesh across the lip and into the mouth socket: from
    # each seam point, straight quad walks into the socket (bag_depth rings:
    # the mouth bag, which ICT welds to the face, so without it the socket
    # only gets averaged gradients) and out over the lip towards the border.
    # Straight chords there would cut through the lip or snap to the teeth.
    seam_set = set(seam.tolist())
    border_xy = centre + r_border[:, None] * np.stack([np.cos(phi), np.sin(phi)], 1)
    border_pts = front_project(mesh, border_xy, face_ok)
    inner_walk, outer_mid = [], []
    for k, v in enumerate(seam_pts.tolist()):
        nb = [int(x) for x in mesh.edges[(mesh.edges == v).any(1)].ravel() if x != v and x not in seam_set]
        out_nb = min(nb, key=lambda x: np.linalg.norm(mesh.points[x] - border_pts[k]))
        in_nb = max(nb, key=lambda x: np.linalg.norm(mesh.points[x] - border_pts[k]))
        if bag_depth:
            inner_walk.append(edge_loop(mesh, v, in_nb, limit=bag_depth + 1, adj=adj))
        path = edge_loop(mesh, v, out_nb, limit=30, adj=adj)
        d = np.linalg.norm(mesh.points[path] - border_pts[k], axis=1)
        stop = int(np.argmax(np.diff(d) > 0)) if (np.diff(d) > 0).any() else len(d) - 1
        outer_mid.append(int(path[max(1, stop // 2)]))
    if bag_depth:
        bag_ids = net.add_points(vertices=[w[-1] for w in inner_walk])
        net.add_curve(bag_ids, closed=True, name="mouth_bag")
        rings.append(bag_ids)
    seam_ids = net.add_points(vertices=seam_pts)
    net.add_curve(seam_ids, closed=True, name="lip_seam")
    rings.append(seam_ids)
    for name, r in loops.items():
        xy = centre + r[:, None] * np.stack([np.cos(phi), np.sin(phi)], 1)
        P = border_pts if name == "lip_border" else front_project(mesh, xy, face_ok)
        if np.isnan(P).any():
            raise RuntimeError(f"loop {name} leaves the face in the front view")
        pid = net.add_points(positions=P)
        net.add_curve(pid, closed=True, name=name)
        rings.append(pid)
    # The anchor loop sits in skin the mouth leaves still: under the eyes, in
    # front of the ears, down the neck. It wraps round the head, so it is
    # placed by rays from a vertical axis rather than in the front view,
    # squared off (superellipse) to reach behind the jaw and down the neck,
    # lifted above the cheekbones beside the eyes; loops in between keep
    # the gaps the gradients are interpolated across small.
    axis_z = 1.0
    last = net.rest_positions[rings[-1]]
    psi_in = np.arctan2(last[:, 0], last[:, 2] - axis_z)
    box = anchor[3]                    # superellipse exponent: < 1 squares the loop off
    cs, sn = np.cos(phi), np.sin(phi)
    psi_out = np.deg2rad(anchor[0]) * np.sign(cs) * np.abs(cs) ** box
    lift = anchor[4] * np.clip((np.abs(np.rad2deg(psi_out)) - 30.0) / 25.0, 0.0, 1.0)   # above the cheekbones
    y_out = centre[1] + np.where(up, anchor[1] + lift, anchor[2]) * np.sign(sn) * np.abs(sn) ** box
    far = {f"loop_far{k}": (psi_in + f * (psi_out - psi_in), last[:, 1] + f * (y_out - last[:, 1]))
           for k, f in enumerate(far_loops)}
    for name, (psi, yy) in {**far, "anchor": (psi_out, y_out)}.items():
        P = around_project(mesh, psi, yy, axis_z, face_ok)
        if np.isnan(P).any():
            raise RuntimeError(f"loop {name} misses the head")
        pid = net.add_points(positions=P)
        net.add_curve(pid, closed=True, name=name)
        rings.append(pid)
    lip = 2 if bag_depth else 1                       # rings[lip - 1] is the seam
    for s in range(0, per_loop, spoke_every):
        inside = []
        if bag_depth:
            inside = net.add_points(vertices=[inner_walk[s][len(inner_walk[s]) // 2]])
        mid = net.add_points(vertices=[outer_mid[s]])
        chain = rings[:1] if bag_depth else []
        pts = [r[s] for r in chain] + inside + [rings[lip - 1][s]] + mid + [r[s] for r in rings[lip:]]
        net.add_curve(pts, name=f"spoke{s // spoke_every}")
    return net


def sparse_mouth_net(mesh: PolyMesh, landmarks: dict) -> Curvenet:
    """A sparse mouth net on the ICT neutral: the lip seam, two loops (the
    lip border and the outer mouth loop), the anchor loop and eight spokes;
    no mouth bag, no loops between the mouth and the anchor.

    Parameters
    ----------
    mesh : PolyMesh
        The ICT neutral.
    landmarks : dict
        The parsed ``landmarks.json``.

    Returns
    -------
    Curvenet
    """
    return ict_mouth_net(mesh, landmarks, per_loop=16, spoke_every=2, bag_depth=0, far_loops=(),
                         loops=("lip_border", "loop_outer"))


def polar_net(mesh: PolyMesh, centre_xy, radii, per_loop: int = 24, spokes: int = 8) -> Curvenet:
    """A generic front-projected net: closed loops about a centre joined by spokes (timing)."""
    phi = 2 * np.pi * np.arange(per_loop) / per_loop
    net = Curvenet(mesh)
    rings = []
    for k, r in enumerate(radii):
        P = front_project(mesh, np.asarray(centre_xy) + r * np.stack([np.cos(phi), np.sin(phi)], 1))
        ids = net.add_points(positions=P)
        net.add_curve(ids, closed=True, name=f"loop{k}")
        rings.append(ids)
    for s in range(0, per_loop, per_loop // spokes):
        net.add_curve([ring[s] for ring in rings], name=f"spoke{s}")
    return net


# ---------------------------------------------------------------------------
# fidelity


def sculpt_gradients(mesh: PolyMesh, posed: np.ndarray) -> np.ndarray:
    """(F, 3, 3) per-face deformation gradients of a sculpt: each face's first
    two edges and its unit normal, scaled by √(area ratio), mapped from rest."""
    o, fi = mesh.face_offsets[:-1], mesh.face_indices

    def frame(X):
        e1, e2 = X[fi[o + 1]] - X[fi[o]], X[fi[o + 2]] - X[fi[o]]
        n = np.cross(e1, e2)
        return e1, e2, n

    e1, e2, n = frame(posed)
    r1, r2, rn = frame(mesh.points)
    a, ra = np.linalg.norm(n, axis=1), np.linalg.norm(rn, axis=1)
    n = n / a[:, None] * np.sqrt(a / ra)[:, None]
    return np.stack([e1, e2, n], -1) @ np.linalg.inv(np.stack([r1, r2, rn / ra[:, None]], -1))


#: The methods of the fidelity tables: label → function (mover, binding, posed, sculpt) → points.
def _methods(mesh: PolyMesh, net: Curvenet, binding: Binding, oracle: bool):
    movers = {
        "mover": ProfileMover(mesh, net, binding=binding),
        "no far field": ProfileMover(mesh, net, binding=binding, reach=None),
        "log rotations": ProfileMover(mesh, net, binding=binding, rotations="log"),
        "neither (before)": ProfileMover(mesh, net, binding=binding, reach=None, rotations="matrix"),
        "residual": ProfileMover(mesh, net, binding=binding, form="residual", rotations="log"),
    }
    rest_c = net.rest_positions
    out = {"harmonic": lambda posed, sculpt: mesh.points + binding.solve(binding.S @ (posed - rest_c))}
    for k, m in movers.items():
        out[k] = (lambda m: lambda posed, sculpt: m.deform(posed))(m)
    if oracle:
        m = movers["mover"]
        out["oracle F"] = lambda posed, sculpt: m.deform_with(
            posed, sculpt_gradients(mesh, sculpt)[binding.surface.face])
    return out


def fidelity(mesh: PolyMesh, net: Curvenet, with_oracle: bool = False):
    """Errors of the Profile Mover (default, and with its far field or log
    rotations off), the residual form, harmonic interpolation and
    (optionally) the solves fed the sculpt's own gradients, per sculpt."""
    binding = Binding(mesh, net)
    methods = _methods(mesh, net, binding, with_oracle)
    face = mesh.components == mesh.components[net.bindings()[1][0, 0]]
    rows, shapes = [], {}
    for name in EXPRESSIONS:
        sculpt = read_mesh(ICT / f"{name}.obj").points
        posed = net.points_on(sculpt)
        disp = np.linalg.norm(sculpt - mesh.points, axis=1)
        moved = face & (disp > 0.05 * disp[face].max())
        scale = disp[moved].mean()
        row = {"name": name, "moved": int(moved.sum()), "scale": scale}
        got = {}
        for key, fn in methods.items():
            x = got[key] = fn(posed, sculpt)
            e = np.linalg.norm(x - sculpt, axis=1) / scale
            row[key] = (e[moved].mean(), np.percentile(e[moved], 95))
            # what moves that should not: the still face points
            row[key + "_still"] = np.linalg.norm(x - mesh.points, axis=1)[face & ~moved].mean() / scale
        rows.append(row)
        shapes[name] = (sculpt, got["harmonic"], got["mover"], moved, scale)
    return binding, rows, shapes


def picture(mesh: PolyMesh, net: Curvenet, shapes: dict, path: Path) -> None:
    """Front views: neutral (with the net), sculpt, harmonic and Profile Mover, coloured by error."""
    import matplotlib.pyplot as plt

    P = mesh.points
    cen = np.add.reduceat(P[mesh.face_indices], mesh.face_offsets[:-1]) / mesh.face_counts[:, None]
    face = mesh.face_components == mesh.components[net.bindings()[1][0, 0]]
    crop = face & (cen[:, 2] > 4.0) & (cen[:, 1] > -11) & (cen[:, 1] < 5) & (np.abs(cen[:, 0]) < 9.5)
    cmap = plt.get_cmap("inferno")
    names = list(shapes)
    fig, axes = plt.subplots(len(names), 4, figsize=(12, 3.2 * len(names)), dpi=50, squeeze=False)
    fig.subplots_adjust(left=0.0, right=0.9, bottom=0.0, top=0.97, wspace=0.0, hspace=0.08)
    for row, name in zip(axes, names):
        sculpt, harm, pm, moved, scale = shapes[name]
        disp = np.linalg.norm(sculpt - P, axis=1) / scale
        e_h = np.linalg.norm(harm - sculpt, axis=1) / scale
        e_p = np.linalg.norm(pm - sculpt, axis=1) / scale
        R = draw_mesh(row[0], mesh, mask=crop)
        if name == names[0]:
            draw_curvenet(row[0], net, R, linewidth=0.8, point_size=4.0)
        row[0].set_title("neutral + net" if name == names[0] else "neutral", fontsize=9)
        for ax, X, err, vmax, title in (
                (row[1], sculpt, disp, 3.0, f"{name}: sculpt (|d| / mean |d|)"),
                (row[2], harm, e_h, 1.0, f"harmonic, error {e_h[moved].mean():.3f}"),
                (row[3], pm, e_p, 1.0, f"Profile Mover, error {e_p[moved].mean():.3f}")):
            draw_mesh(ax, mesh, points=X, vertex_values=err, vmin=0.0, vmax=vmax, cmap=cmap, mask=crop)
            ax.set_title(title, fontsize=9)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
    fig.colorbar(sm, cax=fig.add_axes([0.91, 0.3, 0.015, 0.4]),
                 label="error / sculpt's mean displacement (sculpt column: |d| ÷ 3)")
    fig.savefig(path)
    plt.close(fig)


def loss_picture(mesh: PolyMesh, shapes: dict, names, path: Path, title: str = "") -> None:
    """Where the Profile Mover is worse than harmonic interpolation (red) and
    where it is better (blue): the mouth from the front, from the
    character's left, and its inside from the midline, coloured by the
    difference of the two errors, for the sculpts ``names``."""
    import matplotlib.pyplot as plt

    P = mesh.points
    cen = np.add.reduceat(P[mesh.face_indices], mesh.face_offsets[:-1]) / mesh.face_counts[:, None]
    face = mesh.face_components == mesh.components[shapes[names[0]][3].nonzero()[0][0]]
    box = face & (cen[:, 1] > -8) & (cen[:, 1] < 0)
    views = (("front", "front", box & (cen[:, 2] > 7.0) & (np.abs(cen[:, 0]) < 5.5)),
             ("left side", "side", box & (cen[:, 0] > 0.0) & (cen[:, 2] > 4)),
             ("inside: left half from the midline", (-90.0, 0.0), box & (cen[:, 0] > 0.05) & (cen[:, 2] > 4)))
    cmap = plt.get_cmap("RdBu_r")
    fig, axes = plt.subplots(len(names), 3, figsize=(13, 4.2 * len(names)), dpi=45, squeeze=False)
    fig.subplots_adjust(left=0.0, right=0.88, bottom=0.0, top=0.95, wspace=0.0, hspace=0.12)
    if title:
        fig.suptitle(title, fontsize=12)
    for row, name in zip(axes, names):
        sculpt, harm, pm, moved, scale = shapes[name]
        diff = (np.linalg.norm(pm - sculpt, axis=1) - np.linalg.norm(harm - sculpt, axis=1)) / scale
        for ax, (label, view, keep) in zip(row, views):
            draw_mesh(ax, mesh, points=sculpt, vertex_values=diff, vmin=-0.3, vmax=0.3, cmap=cmap,
                      view=view, mask=keep)
            ax.set_title(f"{name}, {label}", fontsize=10)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(-0.3, 0.3))
    fig.colorbar(sm, cax=fig.add_axes([0.9, 0.25, 0.02, 0.5]),
                 label="(mover − harmonic) error / mean |d|\nred: mover worse, blue: harmonic worse")
    fig.savefig(path)
    plt.close(fig)


# ---------------------------------------------------------------------------
# the far field and the rotations, on strips


def flat_strip(nx: int = 80, ny: int = 16, length: float = 4.0, width: float = 1.0) -> PolyMesh:
    """A flat quad strip, ``x ∈ [0, length]``, ``y ∈ [−width/2, width/2]``, ``z = 0``."""
    xs, ys = np.meshgrid(np.linspace(0, length, nx + 1), np.linspace(-width / 2, width / 2, ny + 1))
    P = np.stack([xs.ravel(), ys.ravel(), 0 * xs.ravel()], 1)
    v = lambda i, j: j * (nx + 1) + i  # noqa: E731
    f = [[v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1)] for j in range(ny) for i in range(nx)]
    return PolyMesh(P, [4] * len(f), np.ravel(f))


def fold(P: np.ndarray, start: float = 1.0, arc: float = 2.0, angle: float = np.pi / 2) -> np.ndarray:
    """An isometric bend of the plane z = 0 about y: flat up to ``start``, a
    circular arc of length ``arc`` turning by ``angle``, flat again."""
    x, y, z = np.asarray(P, dtype=float).T
    r = arc / angle
    th = np.clip(x - start, 0, arc) / r
    out = np.stack([start + r * np.sin(th) - z * np.sin(th) + np.minimum(x - start, 0), y,
                    r * (1 - np.cos(th)) + z * np.cos(th)], 1)
    beyond = np.maximum(x - start - arc, 0)
    out[:, 0] += beyond * np.cos(angle)
    out[:, 2] += beyond * np.sin(angle)
    return out


def fold_net(mesh: PolyMesh) -> Curvenet:
    """Two bowed curves across :func:`flat_strip`, at x ≈ 0.5 and x ≈ 3.5."""
    net = Curvenet(mesh)
    ys = np.linspace(-0.4, 0.4, 5)
    for k, x0 in enumerate((0.5, 3.5)):
        net.add_curve(net.add_points(positions=np.c_[x0 + 0.6 * ys ** 2 - 0.05, ys, 0 * ys]), name=f"rung{k}")
    return net


def fold_study() -> list[str]:
    """The two curves of :func:`fold_net`, the far one turned by a fold between
    them: the interpolated gradients' determinant between the curves and the
    result's face areas, as matrices and as rotations."""
    mesh = flat_strip()
    net = fold_net(mesh)
    cen = np.add.reduceat(mesh.points[mesh.face_indices], mesh.face_offsets[:-1]) / 4
    between = (cen[:, 0] > 0.5) & (cen[:, 0] < 3.5)
    a0 = np.linalg.norm(mesh.face_vector_areas(), axis=1)[between]
    lines = ["| fold | F interpolated as | det F min / mean | face area ratio min / mean | largest error |",
             "|---:|---|---:|---:|---:|"]
    for deg in (45, 90):
        C = fold(net.rest_positions, angle=np.deg2rad(deg))
        want = fold(mesh.points, angle=np.deg2rad(deg))
        for mode in ("matrix", "log"):
            mover = ProfileMover(mesh, net, rotations=mode, reach=None)
            d = np.linalg.det(mover.face_gradients(C)[between])
            out = mover.deform(C)
            ar = np.linalg.norm(mesh.with_points(out).face_vector_areas(), axis=1)[between] / a0
            lines.append(f"| {deg}° | {mode} | {d.min():.3f} / {d.mean():.3f} | {ar.min():.3f} / {ar.mean():.3f} "
                         f"| {np.linalg.norm(out - want, axis=1).max():.3f} |")
    return lines + [""]


def drift_study() -> list[str]:
    """A long strip with a spider net near one end whose inner loop turns: how far the far end moves."""
    from tests.test_mover_far_field import spider_net, strip, bump
    mesh = strip()
    net = spider_net(mesh, surface=bump)
    X = net.rest_positions
    inner = np.linalg.norm(X[:, :2], axis=1) < 0.45
    c, s = np.cos(0.35), np.sin(0.35)
    C = X.copy()
    C[inner, :2] = X[inner, :2] @ np.array([[c, -s], [s, c]]).T
    C[inner, 2] += 0.1
    far = mesh.points[:, 1] > 3.0
    lines = ["| far field | far end's largest move | net samples' largest move |", "|---|---:|---:|"]
    for reach in (None, REACH):
        mover = ProfileMover(mesh, net, reach=reach)
        moved = np.linalg.norm(mover.deform(C) - mesh.points, axis=1)[far].max()
        lines.append(f"| {'none' if reach is None else f'reach = {reach}'} | {moved:.3f} | "
                     f"{np.linalg.norm(mover.binding.S @ (C - X), axis=1).max():.3f} |")
    return lines + [""]


def hinge_study() -> list[str]:
    """The paper's Fig. 11 test (``tests/test_mover_hinge.py``): a strip with a
    curve across it at x = 2, the curve beyond it turned 90° about it."""
    from tests.test_mover_hinge import fold_errors
    lines = ["| curve at x = 2 | form | far side: largest move | near side: largest distance from the turn |",
             "|---|---|---:|---:|"]
    for hinge in (False, True):
        for form in ("mover", "residual"):
            far, near = fold_errors(hinge, form)
            lines.append(f"| {'hinge' if hinge else 'single-sided'} | {form} | {far:.2e} | {near:.2e} |")
    return lines + [""]


# ---------------------------------------------------------------------------
# timing


def frame_breakdown(mover: ProfileMover, C: np.ndarray, repeat: int) -> dict[str, float]:
    """Median ms of each step of ``deform``, timed in place in the order a frame runs them.

    Re-traces ``ProfileMover._solve`` step by step (private attributes: this
    is a measurement of its internals; the mover's far field on, either
    rotation mode); the bare solves run between rounds, as in
    :func:`timing_row`, so caches are alike.
    """
    from deformers.frame_kernels import compose_rotation_stretch, rotation_stretch
    from deformers.mover_far_field import blend_far_field, far_field_rhs
    from deformers.profile_mover import shifted_solve
    b = mover.binding
    to_rhs, to_samples = mover._frame_ops
    n = b.mesh.n_points
    rhs9, rhs6 = np.zeros((n, 9)), np.zeros((n, 6))
    steps = ("frames and F", "fit", "rotations split", "κBᵀP", "solve (N, 9)", "face means + compose",
             "face products", "sample terms", "far-field terms", "solve (N, 6)", "blend")
    rows = []
    log = mover.rotations == "log"
    for _ in range(3 * repeat):
        b.factor.solve(rhs9)
        b.factor.solve(rhs6)
        t = [time.perf_counter()]
        Gt = mover._gradient_offsets(C)
        t.append(time.perf_counter())
        A, c_rest, c_posed = mover.similarity(C)
        t.append(time.perf_counter())
        H = rotation_stretch(Gt, A) if log else Gt
        t.append(time.perf_counter())
        r = to_rhs @ H
        t.append(time.perf_counter())
        g = shifted_solve(b.factor, r, mover._a1)
        t.append(time.perf_counter())
        if log:
            gf = compose_rotation_stretch(mover._face_mean @ g, mover._alpha, A)
        else:
            gf = mover._face_mean @ g
            gf *= mover._alpha[:, None]
            gf += np.outer(1.0 - mover._alpha, (A - np.eye(3)).T.ravel())
        t.append(time.perf_counter())
        rhs = mover._face_rhs @ gf.reshape(-1, 3)
        t.append(time.perf_counter())
        rhs += to_samples @ np.concatenate([Gt.reshape(-1, 3), C])
        rhs -= mover._kBt_rest
        t.append(time.perf_counter())
        shift = c_posed - A @ c_rest
        full = far_field_rhs(rhs, mover._kBtS @ C, mover._kBt_rest, mover._kBt_one, A, shift)
        t.append(time.perf_counter())
        sol = shifted_solve(b.factor, full, mover._a1)
        t.append(time.perf_counter())
        blend_far_field(sol, mover.rest_points, A, shift, mover._beta)
        t.append(time.perf_counter())
        rows.append(np.diff(t))
    return dict(zip(steps, 1e3 * np.median(rows, axis=0)))


def timing_row(label: str, mesh: PolyMesh, net: Curvenet, repeat: int, pose=None) -> dict:
    t0 = time.perf_counter()
    binding = Binding(mesh, net)
    t_bind = time.perf_counter() - t0
    t0 = time.perf_counter()
    SparseCholesky(binding.A)
    t_factor = time.perf_counter() - t0
    t0 = time.perf_counter()
    mover = ProfileMover(mesh, net, binding=binding)
    t_pre = time.perf_counter() - t0
    plain = ProfileMover(mesh, net, binding=binding, reach=None, rotations="matrix")
    C = net.rest_positions if pose is None else pose
    if pose is None:
        rng = np.random.default_rng(0)
        C = C + 0.05 * mesh.mean_edge_length() * rng.normal(size=C.shape)
    rhs = np.random.default_rng(1).normal(size=(mesh.n_points, 15))
    rhs9, rhs3, rhs6 = (np.ascontiguousarray(rhs[:, a:b]) for a, b in ((0, 9), (9, 12), (9, 15)))
    # Alternate them, call by call, so drifts in machine load hit all alike.
    t_pair, t_pair6, t_deform, t_plain = [], [], [], []
    mover.deform(C)
    plain.deform(C)
    for _ in range(3 * repeat):
        t0 = time.perf_counter()
        binding.factor.solve(rhs9)
        binding.factor.solve(rhs3)
        t1 = time.perf_counter()
        binding.factor.solve(rhs9)
        binding.factor.solve(rhs6)
        t2 = time.perf_counter()
        mover.deform(C)
        t3 = time.perf_counter()
        plain.deform(C)
        t4 = time.perf_counter()
        t_pair.append(t1 - t0)
        t_pair6.append(t2 - t1)
        t_deform.append(t3 - t2)
        t_plain.append(t4 - t3)
    tp, tp6, td, tpl = (float(np.median(v)) for v in (t_pair, t_pair6, t_deform, t_plain))
    return {"label": label, "points": mesh.n_points, "samples": binding.raster.n_samples,
            "frames": mover._frames.M, "bind": t_bind, "factor": t_factor, "pre": t_pre,
            "solve9_3": tp, "solve9_6": tp6, "deform": td, "plain": tpl, "ratio": td / tp, "ratio6": td / tp6,
            "steps": frame_breakdown(mover, C, repeat)}


def _fmt(r, k):
    return f"{r[k][0]:.3f} / {r[k][1]:.3f}"


def net_table(label: str, mesh: PolyMesh, net: Curvenet, picture_name: str, with_oracle: bool = False,
              front_picture: str | None = None) -> tuple[list[str], dict]:
    """The fidelity table of one net, its medians and its loss picture."""
    binding, rows, shapes = fidelity(mesh, net, with_oracle)
    kinds = net.point_kinds()
    keys = ["harmonic", "mover", "log rotations", "no far field", "neither (before)", "residual"]
    keys += ["oracle F"] if with_oracle else []
    lines = [f"### {label}", "",
             f"{net.n_points} control points ({kinds.count('intersection')} intersections), "
             f"{len(net.curves)} curves ({', '.join(c.name for c in net.curves[:12])}"
             f"{', …' if len(net.curves) > 12 else ''}), {binding.raster.n_samples} samples.", "",
             "| sculpt | moved pts | mean disp (cm) | " + " | ".join(f"{k} mean / p95" for k in keys)
             + " | still: harmonic / mover |",
             "|---|---:|---:|" + "---:|" * len(keys) + "---:|"]
    for r in rows:
        lines.append(f"| {r['name']} | {r['moved']} | {r['scale']:.3f} | " + " | ".join(_fmt(r, k) for k in keys)
                     + f" | {r['harmonic_still']:.3f} / {r['mover_still']:.3f} |")
    med = {k: float(np.median([r[k][0] for r in rows])) for k in keys}
    p95 = {k: float(np.median([r[k][1] for r in rows])) for k in keys}
    lines.append("| **median** | | | " + " | ".join(f"**{med[k]:.3f}** / {p95[k]:.3f}" for k in keys) + " | |")
    wins = [r["name"] for r in rows if r["mover"][0] < r["harmonic"][0]]
    lines += ["", f"The mover beats harmonic on {len(wins)} of {len(rows)} sculpts"
              + (f" ({', '.join(wins)})" if wins else "") + f" and {'wins' if med['mover'] < med['harmonic'] else 'loses'}"
              f" the median ({med['mover']:.3f} against {med['harmonic']:.3f}).", ""]
    loss_picture(mesh, shapes, list(shapes), RESULTS / picture_name, title=label)
    lines += [f"![{label}: where each loses]({picture_name})", ""]
    if front_picture:
        picture(mesh, net, shapes, RESULTS / front_picture)
        lines += [f"![{label}: errors from the front]({front_picture})", ""]
    return lines, {"median": med, "rows": rows}


LOSSES = """Reading the tables (numbers above; red in the pictures: the mover worse,
blue: harmonic worse):

- **Far field.** Without it (column 'no far field') the single-sided mover
  integrates the outer curves' gradients beyond the net: on the face rig's own
  net mouthSmile_L moves the side of the head and the error is 0.50. The far
  field (`reach`, in net radii) blends the result into the net's robust
  best-fit similarity plus harmonic interpolation of the displacement from it.
  It costs jawOpen on the face rig's net: that net's anchor loop moves with
  the jaw, and the far field follows it.
- **Rotations.** Interpolated as rotation vectors and stretches ('log
  rotations' against 'mover') the jaw and lip turns do not shrink: mouthClose,
  the sculpt with the most lip roll, gains most on every net, and the median
  improves on all three. It is not the default: with the face rig's contact
  and untangle nodes as they are, `frown` then leaves two crossing skin faces
  at ICT's mouth corners (`tests/test_face_rig.py`).
- **Residual form** (`form="residual"`, here with log rotations: harmonic
  displacement relative to the net's fit plus a gradient correction, which
  vanishes where the frames agree with the harmonic gradients). Against log
  rotations in the mover's own form it wins the median on all three nets,
  by 0.002–0.014, and mouthClose everywhere; it loses mouthFunnel on the face
  rig's net to harmonic. An option, not the default.
- **Where the mover still loses**: inside the mouth and on the lips of
  mouthClose on every net (the lips press and roll: shear across the lip
  seam that single-sided frames cannot hold), and the cheek of mouthSmile_L
  on the sparse net, whose one loop between the lips and the anchor leaves a
  wide gap the frames are interpolated across. Hinge curves (below) are not
  used by these nets: the face rig cuts the mouth open along its lip seam, so
  the seam is already two boundary curves, and ICT's lip borders are not
  edge loops the template follows.
"""


def fidelity_section(mesh: PolyMesh, landmarks: dict, quick: bool = False) -> tuple[list[str], dict]:
    """Run the fidelity study on the ICT sculpts on three nets; write pictures; return Markdown lines."""
    from rigs.face import build
    rig = build(mesh, ICT / "landmarks.json", contact=False, untangle=False)
    nets = (("The face rig's own net (`rigs.face.build(...).curvenet`)", rig.mesh, rig.curvenet,
             "profile_mover_rig_loss.png", False, "profile_mover_ict.png"),
            ("Sparse net (`sparse_mouth_net`: lip seam, lip border, one loop, anchor, 8 spokes)", mesh,
             sparse_mouth_net(mesh, landmarks), "profile_mover_sparse_loss.png", False, None),
            ("Dense net (`ict_mouth_net`: seam, mouth bag, 3 loops, 3 far loops, anchor, 12 spokes)", mesh,
             ict_mouth_net(mesh, landmarks), "profile_mover_dense_loss.png", not quick, None))
    lines = [
        "## Fidelity on the ICT-FaceKit sculpts", "",
        "Each sculpt poses the net (`net.points_on(sculpt)`). Error = |reconstruction − sculpt| over the "
        "face points the sculpt moves (> 5 % of its largest displacement), divided by the sculpt's mean "
        "displacement there; mean / p95 per sculpt, and the median over the four sculpts of each. "
        "harmonic = `binding.solve(S @ (posed − rest))` added to rest, same net and factor. mover = "
        "`ProfileMover(mesh, net)` with its defaults (far field `reach=(0.3, 0.7)`, "
        "`rotations=\"matrix\"`); 'log rotations' = `rotations=\"log\"`; 'no far field' = `reach=None`; "
        "'neither (before)' = no far field, matrix rotations: the mover before this round; residual = `form=\"residual\", rotations=\"log\"` (harmonic "
        "displacement plus a gradient correction from the frames); oracle F = the same solves fed the "
        "sculpt's own gradients at the samples (`deform_with`). 'still' = mean motion of the face points "
        "the sculpt leaves (≤ 5 %), same units.", ""]
    summary = {}
    for label, m, net, pic, oracle, front in nets:
        part, summary[label] = net_table(label, m, net, pic, oracle, front)
        lines += part
        print("\n".join(part[-8:]), flush=True)
    lines += [LOSSES, "", "## The far field on a strip", "",
              "A long strip (`tests/test_mover_far_field.py`: x ∈ [−1, 1], y ∈ [−1, 7]) with a spider net "
              "near one end; the pose turns the inner loop 0.35 rad and lifts it, the outer loop stays:", ""]
    lines += drift_study()
    lines += ["## Rotations: a fold between two curves", "",
              "`fold_net`: two bowed curves across a flat strip (x ∈ [0, 4]); the pose folds the strip "
              "between them (`fold`, an isometry), so the far curve turns rigidly. Between the curves: the "
              "determinant of the interpolated per-face gradients (`face_gradients`) and the result's face "
              "areas over rest; largest distance from the folded strip. No far field.", ""]
    lines += fold_study()
    lines += ["## Hinge curves: a fold along a curve", "",
              "`tests/test_mover_hinge.py`: a flat strip x ∈ [0, 4] with three curves across it, at x = 1 and "
              "x = 3 (bowed) and x = 2 (straight, on mesh vertices); the pose turns the x = 3 curve 90° about "
              "the x = 2 line. The far side (x < 2) should stay flat and still, the near side turn rigidly. "
              "No far field.", ""]
    lines += hinge_study()
    return lines, summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, no oracle, skip the 200k mesh")
    ap.add_argument("--timing-only", action="store_true",
                    help="skip the fidelity study; rewrite only the timing table")
    args = ap.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    repeat = 5 if args.quick else 15
    lines = ["# Profile Mover", "",
             f"Machine: `os.cpu_count()` = {os.cpu_count()}, Python {sys.version.split()[0]}, "
             f"numpy {np.__version__}. Written by `python -m benchmarks.profile_mover`.", ""]

    timing = []
    if (ICT / "generic_neutral_mesh.obj").exists():
        mesh = read_mesh(ICT / "generic_neutral_mesh.obj")
        landmarks = json.loads((ICT / "landmarks.json").read_text())
        net = ict_mouth_net(mesh, landmarks)
        if args.timing_only:
            old = (RESULTS / "profile_mover.md").read_text().split("## Per-frame cost")[0]
            lines = old.rstrip("\n").split("\n") + [""]
        else:
            lines += fidelity_section(mesh, landmarks, quick=args.quick)[0]
        smile = read_mesh(ICT / "mouthSmile_L.obj").points
        timing.append(timing_row("ICT head, dense net (mouthSmile_L pose)", mesh, net, repeat,
                                 net.points_on(smile)))
        # The face rig's own net on the same head (mouth opened along its seam).
        from rigs.face import build
        rig = build(mesh, ICT / "landmarks.json", contact=False)
        rig_net = rig.curvenet
        timing.append(timing_row("ICT head, face rig net (mouthSmile_L pose)", rig.mesh, rig_net, repeat,
                                 rig_net.points_on(smile)))

    try:
        from rigs.default_face import default_face
        sizes = (5000, 50000) if args.quick else (5000, 50000, 200000)
        for n in sizes:
            m = default_face(n)
            net = polar_net(m, (0.0, -2.0), (2.0, 3.5, 5.0))
            timing.append(timing_row(f"default_face({n})", m, net, repeat))
            print(timing[-1])
    except ImportError:
        pass
    lines += ["## Per-frame cost", "",
              "`deform` = one frame with the defaults (frames from the net, the net's fit, "
              "a 9-column solve for F, a 6-column solve for the positions and the far "
              "field's harmonic part, the blend); `solves 9+3` = the two bare triangular solves the "
              "mover without a far field needs, `solves 9+6` = the two a frame with one does, on the same "
              "factor (`binding.factor.solve` of an (N, 9) and then an (N, 3) or (N, 6) right-hand side); "
              "ratio = deform / solves (goal ≤ 1.5). 'plain' = `reach=None, rotations=\"matrix\"` "
              f"(the mover's math before this round, with this round's solves). Medians of {3 * repeat} runs of each, alternating call by "
              "call. Bind = `Binding(...)` (raster, closest points, Laplacian, factorization); factor = "
              "refactorizing its matrix alone; precompute = `ProfileMover(..., binding=...)` (one more "
              "solve, for the fit's weights); frames = frame samples (`frame_density` = 1 per mean edge).", "",
              "| mesh | points | samples | frames | bind (s) | factor (s) | precompute (s) "
              "| solves 9+3 (ms) | solves 9+6 (ms) | deform (ms) | ratio to 9+3 | ratio to 9+6 | plain (ms) |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in timing:
        lines.append(f"| {r['label']} | {r['points']} | {r['samples']} | {r['frames']} | {r['bind']:.3f} | "
                     f"{r['factor']:.3f} | {r['pre']:.3f} | {1e3 * r['solve9_3']:.2f} | {1e3 * r['solve9_6']:.2f} | "
                     f"{1e3 * r['deform']:.2f} | {r['ratio']:.2f} | {r['ratio6']:.2f} | {1e3 * r['plain']:.2f} |")
    steps = list(timing[0]["steps"]) if timing else []
    lines += ["", "Where a frame's time goes (ms, medians; each step timed in place in the order "
              "`deform` runs them, bare solves between rounds as above): frames and F = the frames "
              "from the net and F − I per frame; fit = the net's robust similarity; rotations split = "
              "polar decomposition and log map per frame (`rotations=\"log\"` only; 0 here); κBᵀP = the interpolation's right-hand side; "
              "face means + compose = per-face means (and their fade into the fit); face products = the "
              "position right-hand side `Σ_f L_f X̆_f (F_f − I)ᵀ`; sample terms = the posed samples and "
              "carried offsets; far-field terms = the harmonic part's right-hand side; blend = into the "
              "far field.", "",
              "| mesh | " + " | ".join(steps) + " | all but the solves |",
              "|---|" + "---:|" * (len(steps) + 1)]
    for r in timing:
        st = r["steps"]
        rest = sum(v for k, v in st.items() if not k.startswith("solve"))
        lines.append(f"| {r['label']} | " + " | ".join(f"{st[k]:.2f}" for k in steps) + f" | {rest:.2f} |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "profile_mover.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
