"""The Profile Mover: a posed curvenet carried to the surface (de Goes et al. 2022, §3–4).

Frames come from the net itself. Every curve sample gets a tangent ``t``
(finite differences of the posed samples), a length ``l``, a normal ``n`` and
a width ``w``:

- at an intersection (a point on three or more curve segments) the emanating
  branches are sorted counter-clockwise about the rest *surface* normal, once,
  at bind time; each corner between consecutive branches has the normal
  ``m = (t_i × t_{i+1}) / |…|``; a branch gets the mean of its two corner
  normals and the mean of its two widths ``w± = l_i + |c|(l_{i±1} − l_i)``,
  ``c`` the corner's cross product. A degenerate corner (nearly 180°, a
  T-junction; or nearly 0°, curves leaving together) is skipped for the
  nearest proper corner on that side; an intersection with no proper corner
  (all its curves on one line) is not used as one;
- between two intersections the branch normal is parallel-transported along
  the samples and the torsion left at the far end,
  ``θ = atan2((Ωn₁)·(n_k × t_k), (Ωn₁)·n_k)``, is spread by rest arc length;
  the width is interpolated linearly; a span with one intersection is
  transported from it without correction;
- a curve with no intersection (or a chain of them joined end to end) gets
  the best-fit rotation ``R`` (Kabsch) of its samples from rest to pose, then
  the smallest turn ``R t̆ → t`` of each tangent, times ``l / l̆``. The fit
  mixes in a little of the whole net's (``ISO_NET_WEIGHT``), which fixes the
  roll about a straight curve. The smallest turn ``t̆ → t`` alone is not
  equivariant: under a rotation Q of the whole net it gives Q only when Q's
  axis is perpendicular to ``t̆``, so a turned face rig deformed its head.

With ``B = [t, n×t, n]`` and ``S = diag(l, w, √(lw))`` each sample's
deformation gradient is ``F = (B S)(B̆ S̆)⁻¹`` — ``cross="width"``, the paper.
The default, ``cross="affine"``, keeps that frame for ``t`` and ``n`` but
maps the cross direction ``n̆ × t̆`` by each intersection corner's affine map
(its two branch vectors and its normal, from rest to pose), averaged over
the branch's two corners and interpolated along the curve in the posed frame
like the width: orthogonal frames cannot represent shear across a curve, and
on the ICT sculpts that is most of what the frames miss (see
``benchmarks/profile_mover.py``). Both keep the exact properties below.

Frames are smooth along a curve, so they are evaluated on a rasterization
of ``frame_density`` samples per mean edge (1 by default, a fifth of the
binding's) and interpolated linearly by arc length to the binding's samples:
on the ICT sculpts this moves the fidelity median from 0.096 to 0.098
(harmonic interpolation: 0.109) and cuts the frame work about fivefold.

A sample at an intersection belongs to the spans on either side and takes
the mean of their normals and cross images, so the result does not depend
on the direction a curve runs (mirror-symmetric input gives mirror-symmetric
output). Then, with the binding's one factorization of ``L + κBᵀB``:

1. ``F`` (9 numbers a sample) is interpolated over the mesh: by default as
   ``F − I`` (``rotations="matrix"``), or as the rotation vector of its polar
   rotation (relative to the net's robust best-fit similarity) and its
   symmetric stretch (``"log"``);
2. averaged per face and recomposed to ``F_f``; targets ``y_f = X̆_f F_fᵀ``;
3. positions minimise ``Σ_f (x_f − y_f)ᵀ L_f (x_f − y_f) + κ‖Bx − p‖²`` with
   ``p_i = q_i − F_i(q̆_i − p̆_i)``, the sample's rest offset from its
   closest surface point carried along.

Beyond a reach of the net (``reach``, in net radii) the result blends into a
far field: the net's best-fit similarity plus the harmonic interpolation of
the net's displacement from it (:mod:`deformers.mover_far_field`); without
it, the outer curves' gradients integrate into drift across the rest of
the mesh.

Both solves are written for the displacement from rest (``F − I``,
``x − X̆``): the same system, but the rest pose gives a zero right-hand side
and so returns the rest mesh to round-off, and held (unreached) components
take displacement 0. Translation is fixed only by the κ term; with the rest
offsets it returns rest for the rest pose, and a rotation, translation or
uniform scale of the whole net moves the reached mesh the same way. This is
the single-sided form: a curve is a soft handle. A hinge curve
(``add_curve(..., hinge=True)``, along mesh edges) gives each of its sides
its own gradients (:mod:`deformers.mover_hinge`: the interpolation of step 1
runs on the mesh cut open along it, with one more factorization), so the
surface folds along it without bowing; the paper's cut-cell form, which
splits faces, is not built.

Example
-------
>>> import numpy as np
>>> from facerig.mesh import PolyMesh
>>> from facerig.curvenet import Curvenet
>>> xs, ys = np.meshgrid(np.linspace(-1, 1, 9), np.linspace(-1, 1, 9))
>>> P = np.stack([xs.ravel(), ys.ravel(), 0 * xs.ravel()], 1)
>>> quads = [[j * 9 + i, j * 9 + i + 1, j * 9 + i + 10, j * 9 + i + 9] for j in range(8) for i in range(8)]
>>> m = PolyMesh(P, [4] * 64, np.ravel(quads))
>>> net = Curvenet(m)
>>> ids = net.add_points(positions=[[-0.5, 0, 0], [0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]])
>>> _ = net.add_curve(ids[:3]); _ = net.add_curve([ids[1], ids[3]])
>>> mover = ProfileMover(m, net)
>>> bool(np.abs(mover.deform(net.rest_positions) - m.points).max() < 1e-12)
True
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from facerig.binding import Binding
from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError
from facerig.graph import Node, Port, context_mesh, loading, register_node
from facerig.laplacian import assemble_laplacian, face_blocks
from facerig.mesh import PolyMesh, cross_rows
from facerig.raster import Raster, curve_splines, rasterize
from facerig.solver import SparseCholesky

from .frame_kernels import (branch_frames, compose_rotation_stretch, frame_gradients, net_frames,
                            rotation_stretch)
from .mover_far_field import FIT_ITERATIONS, blend_far_field, far_field_rhs, reach_weights, similarity_fit
from .mover_hinge import cut_along, hinge_paths

#: How a sample's cross direction ``n̆ × t̆`` is mapped: ``"width"`` is the
#: paper's orthogonal frame scaled by the width ratio ``w / w̆``; ``"affine"``
#: maps it by each intersection corner's affine map (its two branch vectors
#: and normal), keeping shear, and interpolates that image along the curve.
CROSS_MODES = ("affine", "width")

#: How gradients are interpolated over the mesh: ``"matrix"``, the nine
#: entries of ``F`` as they are; ``"log"``, the rotation vector (relative to
#: the net's best-fit similarity) and the symmetric stretch of each ``F``'s
#: polar decomposition, recomposed per face (an average of rotations is not
#: a rotation: interpolated as matrices, a turn shrinks what it turns).
ROTATION_MODES = ("matrix", "log")

#: The position solve: ``"mover"``, the Profile Mover's own (targets from the
#: frames, samples as soft constraints, the far field blended in beyond the
#: reach); ``"residual"``, harmonic displacement plus a gradient correction
#: from the frames (see ``ProfileMover._solve_residual``).
FORMS = ("mover", "residual")

#: A corner between consecutive branches wider than this is treated as flat
#: (a T-junction): its cross product is too short, or points into the surface.
FLAT_CORNER = np.deg2rad(170.0)
#: ... and one narrower than this as degenerate (curves leaving together).
SHARP_CORNER = np.deg2rad(10.0)
#: Default far-field reach, in net radii (the RMS distance of the net's
#: samples from their centroid): the Profile Mover's own result within the
#: first, the far field beyond the second (see ``ProfileMover``).
REACH = (0.3, 0.7)
#: How much of the whole net's best-fit rotation an isolated curve's fit
#: mixes in (relative to the curve's own spread): enough to fix the roll
#: about a straight curve, too little to bend a curved one's.
ISO_NET_WEIGHT = 1e-2
#: ... fading out as the group bends: gone once its second principal spread
#: is this fraction of its first.
ISO_STRAIGHT = 1e-2


# ---------------------------------------------------------------------------
# small vectorised helpers


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and norms of (…, 3) vectors (zero vectors give NaN)."""
    n = np.sqrt(np.einsum("...d,...d->...", v, v))
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n[..., None], n


# ---------------------------------------------------------------------------
# frames from the net


class _NetFrames:
    """Index arrays and operators that turn control points into per-sample frames.

    Everything combinatorial (which samples lie between which intersections,
    the counter-clockwise order of branches, flat corners) is fixed here at
    bind time; :meth:`evaluate` is then a handful of vectorised array
    operations for any pose.
    """

    def __init__(self, net: Curvenet, raster: Raster, mesh: PolyMesh, cross: str = "affine"):
        self.cross = cross
        X = net.rest_positions
        M = raster.n_samples
        self.M = M
        self.curve = raster.curve
        samples = raster.samples
        scale = mesh.mean_edge_length()
        splines = curve_splines(net)
        kinds = net.point_kinds()

        # Sample tangents by finite differences along each curve: central
        # inside, one-sided at open ends, wrapped on closed curves.
        rows, cols, vals = [], [], []
        curve_arc = []                # (params, arcs) per curve for interpolation
        for k, (c, sl) in enumerate(zip(net.curves, raster.slices)):
            idx = np.arange(sl.start, sl.stop)
            m = len(idx)
            if c.closed:
                nxt, prv, h = np.roll(idx, -1), np.roll(idx, 1), np.full(m, 0.5)
            else:
                nxt = np.concatenate([idx[1:], idx[-1:]])
                prv = np.concatenate([idx[:1], idx[:-1]])
                h = np.where((idx == idx[0]) | (idx == idx[-1]), 1.0, 0.5)
            rows += [idx, idx]
            cols += [nxt, prv]
            vals += [h, -h]
            chord = np.linalg.norm(np.diff(samples[idx], axis=0), axis=1)
            arc = np.concatenate([[0.0], np.cumsum(chord)])
            par = raster.param[idx]
            if c.closed:
                total = arc[-1] + np.linalg.norm(samples[idx[0]] - samples[idx[-1]])
                par, arc = np.append(par, splines[k].n_segments), np.append(arc, total)
            curve_arc.append((par, arc))
        D = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(M, M))
        self.T_op = (D @ raster.S).tocsr()
        d = self.T_op @ X
        length = np.linalg.norm(d, axis=1)
        short = length <= 1e-9 * scale
        if short.any():
            k = int(raster.curve[np.flatnonzero(short)[0]])
            raise CurvenetError(
                f"curve '{net.curves[k].name}': its rest samples collapse (consecutive samples "
                "at the same place); move its control points apart")

        # An intersection whose branches all line up (curves meeting
        # tangentially, e.g. upper and lower lip seams at a mouth corner) has no
        # corner to take a normal from: it is treated as a regular point, and
        # the curves through it are framed from their other intersections.
        _, vids, bwts = net.bindings()
        normals = np.einsum("pk,pkd->pd", bwts, mesh.vertex_normals()[vids])
        while True:
            br_point, br_curve, br_param, br_dir, Br = self._branch_rows(net, kinds, splines, raster, curve_arc)
            nxt, prv, flat = self._sort_branches(net, Br @ X, br_point, br_curve, normals)
            dead = [int(p) for p in np.unique(br_point) if flat[br_point == p].all()]
            if not dead:
                break
            for p in dead:
                kinds[p] = "regular"
        nb = len(br_point)
        self.nb, self.Br, self.next = nb, Br, nxt
        # Each branch takes its frame from the nearest proper corner on either
        # side: its own two corners, unless one is degenerate (nearly 0° or
        # 180°: curves leaving together, a T-junction). Branches leaving
        # together thus share one frame, whatever order round-off puts them in.
        self.side = np.zeros((nb, 2), dtype=np.int64)
        for i in range(nb):
            k = prv[i]
            while flat[k]:
                k = prv[k]
            j = i
            while flat[j]:
                j = nxt[j]
            self.side[i] = k, j

        # Spans: runs of samples transported from one intersection branch
        # (and, if there is one, corrected to the next).
        pos_order, pos_span, span_start_br, span_end_br = [], [], [], []
        frac = []
        iso = []
        br_key = {(int(k), int(j), int(dr)): i for i, (k, j, dr) in
                  enumerate(zip(br_curve, br_param, br_dir))}
        span_count = 0
        # Spans include both ends, so a sample at an intersection belongs to
        # the spans on either side and takes the mean of their frames: the
        # result must not depend on the direction a curve is traversed.
        eps = 1e-9
        for k, (c, spline, sl) in enumerate(zip(net.curves, splines, raster.slices)):
            idx = np.arange(sl.start, sl.stop)
            s = raster.param[idx]
            par, arc = curve_arc[k]
            cuts = [j for j, p in enumerate(c.points) if kinds[p] == "intersection"]
            if not cuts:
                iso.append(idx)
                continue
            nseg = spline.n_segments
            spans = []       # (sample indices in transport order, start branch, end branch, fractions)
            if c.closed:
                for a, b in zip(cuts, cuts[1:] + [cuts[0] + nseg]):
                    su = np.where(s >= a - eps, s, s + nseg)
                    sel = (su >= a - eps) & (su <= b + eps)
                    o = np.argsort(su[sel], kind="stable")
                    pick, su_sel = idx[sel][o], su[sel][o]
                    arc_u = lambda t: np.interp(t % nseg, par, arc) + (t >= nseg) * arc[-1]  # noqa: E731
                    f = (arc_u(su_sel) - arc_u(np.float64(a))) / (arc_u(np.float64(b)) - arc_u(np.float64(a)))
                    spans.append((pick, br_key[(k, a, +1)], br_key[(k, b % nseg, -1)], f))
            else:
                last = len(c.points) - 1
                if cuts[0] > 0:
                    sel = s <= cuts[0] + eps
                    spans.append((idx[sel][::-1], br_key[(k, cuts[0], -1)], -1, np.zeros(sel.sum())))
                for a, b in zip(cuts[:-1], cuts[1:]):
                    sel = (s >= a - eps) & (s <= b + eps)
                    f = (np.interp(s[sel], par, arc) - np.interp(a, par, arc)) / (
                        np.interp(b, par, arc) - np.interp(a, par, arc))
                    spans.append((idx[sel], br_key[(k, a, +1)], br_key[(k, b, -1)], f))
                if cuts[-1] < last:
                    sel = s >= cuts[-1] - eps
                    spans.append((idx[sel], br_key[(k, cuts[-1], +1)], -1, np.zeros(sel.sum())))
            for pick, sb, eb, f in spans:
                if len(pick) == 0:
                    continue
                pos_order.append(pick)
                pos_span.append(np.full(len(pick), span_count))
                span_start_br.append(sb)
                span_end_br.append(eb)
                frac.append(f)
                span_count += 1
        self.iso = np.concatenate(iso) if iso else np.zeros(0, dtype=np.int64)
        self._set_iso_fit(net, raster)
        order = np.concatenate(pos_order) if pos_order else np.zeros(0, dtype=np.int64)
        span = np.concatenate(pos_span) if pos_span else np.zeros(0, dtype=np.int64)
        self.order = order
        self.span = span
        self.frac = np.clip(np.concatenate(frac), 0.0, 1.0) if frac else np.zeros(0)
        share = np.bincount(order, minlength=M)
        self.framed = np.flatnonzero(share)
        # Transport positions → framed samples (the mean where spans share one).
        rank = np.cumsum(share > 0) - 1
        self.gather = sp.csr_matrix((1.0 / share[order], (rank[order], np.arange(len(order)))),
                                    shape=(len(self.framed), len(order)))
        self.span_start = np.asarray(span_start_br, dtype=np.int64)
        self.span_end = np.asarray(span_end_br, dtype=np.int64)
        K = len(order)
        first = np.ones(K, dtype=bool)
        first[1:] = span[1:] != span[:-1]
        self.first = first
        # Each span's transport starts from its start branch (backward branches
        # point against the curve: sign −1) and ends at its last position.
        self.span_sign = (np.where(np.asarray(br_dir)[self.span_start] > 0, 1.0, -1.0) if K
                          else np.zeros(0))
        first_pos = np.flatnonzero(first)
        self.span_last = np.concatenate([first_pos[1:] - 1, [K - 1]]) if K else np.zeros(0, dtype=np.int64)
        # The cross image of each span runs linearly from its start branch's to
        # its end branch's: (1 − f) and f, gathered onto the samples.
        spans = len(self.span_start)
        self.cross_start = (self.gather @ sp.csr_matrix((1.0 - self.frac, (np.arange(K), span)),
                                                        shape=(K, spans))).tocsr()
        self.cross_end = (self.gather @ sp.csr_matrix((self.frac, (np.arange(K), span)),
                                                      shape=(K, spans))).tocsr()
        # Reference perpendiculars come from the rest normals; for the rest
        # frames themselves (zeros here) the kernel falls back to an axis.
        self.rest_ref = np.zeros((3, K))
        self.rest_theta = np.zeros(len(self.span_start))
        self.left, self.right = np.ascontiguousarray(self.side[:, 0]), np.ascontiguousarray(self.side[:, 1])
        self.rest_bl = self.rest_bw = np.zeros(nb)
        self.cross_from_v = self.cross_from_m = sp.csr_matrix((nb, nb))
        if nb:
            self._set_rest(X, flat)
        # One rest evaluation gives both references; a span's end mismatch does
        # not depend on the reference perpendiculars it is measured against.
        _, _, rest_n, _, self.rest_theta = self._kernel(X)
        self.rest_ref = np.ascontiguousarray(rest_n[:, rank[order]])
        bad = ~np.isfinite(rest_n).all(axis=0)
        if bad.any():
            k = int(raster.curve[self.framed[np.flatnonzero(bad)[0]]])
            raise CurvenetError(f"curve '{net.curves[k].name}': its intersections give it no normal at rest")

    def _set_iso_fit(self, net: Curvenet, raster: Raster) -> None:
        """Linear maps from control points to the cross-covariances a best-fit
        rotation of each group of isolated curves needs (see :meth:`iso_rotations`).

        A group is a set of isolated curves joined end to end. Its matrix is
        ``H = Σ ȳ_i x_iᵀ`` over its samples (``ȳ`` rest, centred; the posed
        centroid drops out because ``Σ ȳ_i = 0``), so ``H = Wᵀ C`` with
        ``W = Sᵀ Ȳ`` fixed at bind time. A straight curve fixes no roll about
        itself: ``ISO_NET_WEIGHT`` of the whole net's matrix (scaled to the
        group's size) is added, so the roll follows the net's, fading to none
        as the group bends (``ISO_STRAIGHT``).
        """
        iso_curves = sorted({int(k) for k in raster.curve[self.iso]})
        parent = {k: k for k in iso_curves}

        def root(k):
            while parent[k] != k:
                k = parent[k]
            return k
        owner: dict[int, int] = {}
        for k in iso_curves:
            for p in net.curves[k].points:
                if p in owner:
                    parent[root(k)] = root(owner[p])
                owner.setdefault(p, k)
        groups = sorted({root(k) for k in iso_curves})
        gid = {g: i for i, g in enumerate(groups)}
        self.iso_group = np.array([gid[root(int(k))] for k in raster.curve[self.iso]], dtype=np.int64)
        G, P = len(groups), net.n_points
        self.iso_fit = sp.csr_matrix((3 * G, P))
        self.iso_fitted = np.zeros(G, dtype=bool)
        if not G:
            return
        X = net.rest_positions

        def moment(rows):
            y = raster.samples[rows] - raster.samples[rows].mean(axis=0)
            W = raster.S[rows].T @ y                                  # (P, 3)
            lam = np.linalg.eigvalsh(y.T @ y)[::-1]
            return W, float((y * y).sum()), lam[1] / lam[0]
        W_net, tr_net, _ = moment(np.arange(raster.n_samples))
        blocks = []
        for g in range(G):
            W, tr, flat = moment(self.iso[self.iso_group == g])
            # Only a (nearly) straight group needs the net's roll; a bent one
            # has its own, which the net's must not bias.
            mix = ISO_NET_WEIGHT * max(0.0, 1.0 - flat / ISO_STRAIGHT)
            W = W + mix * (tr / tr_net) * W_net
            # All samples on one line (the whole net straight): no rotation
            # can be read off; the group keeps the smallest turn of each tangent.
            sv = np.linalg.svd(W.T @ X, compute_uv=False)
            self.iso_fitted[g] = sv[1] > 1e-9 * sv[0]
            blocks.append(sp.csr_matrix(W.T))
        self.iso_fit = sp.vstack(blocks).tocsr()

    def iso_rotations(self, C: np.ndarray) -> np.ndarray:
        """Best-fit rotation (Kabsch) from rest to ``C`` of each isolated sample's group.

        Returns
        -------
        (I, 3, 3) array
            One rotation per isolated sample (the identity where nothing can
            be fitted). Under a rotation Q of the whole net each becomes Q R:
            the smallest turn ``t̆ → t`` alone does not (it is ``Q`` only about
            axes perpendicular to ``t̆``).
        """
        n = len(self.iso)
        if not n:
            return np.zeros((0, 3, 3))
        H = (self.iso_fit @ C).reshape(-1, 3, 3)                       # rows: rest, columns: posed
        U, _, Vt = np.linalg.svd(H)
        V = Vt.transpose(0, 2, 1)
        d = np.sign(np.linalg.det(V @ U.transpose(0, 2, 1)))
        R = (V * np.stack([np.ones_like(d), np.ones_like(d), d], -1)[:, None, :]) @ U.transpose(0, 2, 1)
        R[~self.iso_fitted] = np.eye(3)
        return np.ascontiguousarray(R[self.iso_group])

    @staticmethod
    def _branch_rows(net, kinds, splines, raster, curve_arc):
        """Every curve leaving an intersection, as a stencil row (a point one
        sample spacing along the curve) minus the intersection."""
        br_point, br_curve, br_param, br_dir, rows = [], [], [], [], []
        for k, (c, spline, sl) in enumerate(zip(net.curves, splines, raster.slices)):
            n_pts = len(c.points)
            count = sl.stop - sl.start
            par, arc = curve_arc[k]
            spacing = arc[-1] / (count if c.closed else count - 1)
            for j, p in enumerate(c.points):
                if kinds[p] != "intersection":
                    continue
                for direction in (+1, -1):
                    if not c.closed and not 0 <= j + direction <= n_pts - 1:
                        continue
                    seg = j if direction > 0 else (j - 1) % spline.n_segments
                    seg_len = np.interp(seg + 1.0, par, arc) - np.interp(float(seg), par, arc)
                    delta = min(0.5, spacing / seg_len)
                    s = (j + direction * delta) % spline.n_segments if c.closed else j + direction * delta
                    sidx, sw = spline.stencil(np.array([s]))
                    row = np.zeros(net.n_points)
                    np.add.at(row, np.asarray(c.points)[sidx[0]], sw[0])
                    row[p] -= 1.0
                    rows.append(row)
                    br_point.append(p)
                    br_curve.append(k)
                    br_param.append(j)
                    br_dir.append(direction)
        Br = sp.csr_matrix(np.array(rows).reshape(len(rows), net.n_points))
        return (np.asarray(br_point, dtype=np.int64), np.asarray(br_curve, dtype=np.int64),
                br_param, br_dir, Br)

    @staticmethod
    def _sort_branches(net, v, br_point, br_curve, normals):
        """Counter-clockwise order of the branches about each intersection's rest
        surface normal: next and previous branch, and which corners
        ``(i, next[i])`` are degenerate (narrower than ``SHARP_CORNER`` or wider
        than ``FLAT_CORNER``)."""
        nb = len(br_point)
        nxt, prv = np.arange(nb), np.arange(nb)
        flat = np.zeros(nb, dtype=bool)
        for p in np.unique(br_point):
            ids = np.flatnonzero(br_point == p)
            names = sorted({net.curves[int(k)].name for k in br_curve[ids]})
            N, _ = _unit(normals[p])
            if not np.isfinite(N).all():
                raise CurvenetError(f"intersection point {p} (curves {', '.join(names)}) "
                                    "has no surface normal")
            e1, _ = _unit(np.cross(N, np.eye(3)[np.argmin(np.abs(N))]))
            e2 = np.cross(N, e1)
            vp = v[ids] - np.outer(v[ids] @ N, N)
            if (np.linalg.norm(vp, axis=1) <= 1e-6 * np.linalg.norm(v[ids], axis=1)).any():
                bad = net.curves[int(br_curve[ids][np.argmin(np.linalg.norm(vp, axis=1))])].name
                raise CurvenetError(f"curve '{bad}' leaves intersection point {p} along the "
                                    "surface normal; its direction on the surface is undefined")
            ang = np.arctan2(vp @ e2, vp @ e1)
            order = np.argsort(ang, kind="stable")
            ids, ang = ids[order], ang[order]
            gap = (np.roll(ang, -1) - ang) % (2 * np.pi)
            nxt[ids] = np.roll(ids, -1)
            prv[ids] = np.roll(ids, 1)
            flat[ids] = (gap > FLAT_CORNER) | (gap < SHARP_CORNER)
        return nxt, prv, flat

    def _set_rest(self, X: np.ndarray, flat: np.ndarray) -> None:
        """Rest branch data: widths, and each corner's rest frame (its two branch
        vectors and its normal) inverted, for the affine cross direction."""
        bt, bl, m, _, bn, bw = branch_frames(np.ascontiguousarray(self.Br @ X), self.next, self.left, self.right)
        self.rest_bl, self.rest_bw = bl, bw
        rest_cross = cross_rows(bn, bt)
        v = bt * bl[:, None]
        corner = np.stack([v, v[self.next], m], axis=-1)
        valid = ~flat
        inv = np.zeros((self.nb, 3, 3))
        inv[valid] = np.linalg.inv(corner[valid])
        # A branch's cross image averages the affine maps of its two side
        # corners j applied to its rest cross direction x:
        #     A_j x = v_j (a_j0·x) + v_next(j) (a_j1·x) + m_j s_j (a_j2·x),
        # a_jc the rows of corner j's inverse rest frame. The dot products are
        # fixed, so the image is two sparse combinations of v and m s a frame.
        pair_i, pair_j = np.repeat(np.arange(self.nb), 2), self.side.ravel()
        w = 0.5 * np.einsum("pcd,pd->pc", inv[pair_j], rest_cross[pair_i])
        shape = (self.nb, self.nb)
        self.cross_from_v = sp.csr_matrix((np.concatenate([w[:, 0], w[:, 1]]),
                                           (np.tile(pair_i, 2), np.concatenate([pair_j, self.next[pair_j]]))),
                                          shape=shape)
        self.cross_from_m = sp.csr_matrix((w[:, 2], (pair_i, pair_j)), shape=shape)

    def evaluate(self, C: np.ndarray):
        """Per-sample tangent, length, normal and cross-direction image for control points ``C``.

        The branch frames, the transport along every span and the torsion
        correction run in one compiled kernel (:func:`deformers.frame_kernels.net_frames`)
        over the index arrays fixed at bind time. Parallel transport is done
        without composing rotations: every transported normal is measured
        against a reference perpendicular r_k (any will do; angles are taken
        mod 2π: here the rest normal made perpendicular to the posed tangent).
        A step's minimal rotation R_k maps r_{k-1} to r_k turned by Δψ_k about
        t_k, and since R_k commutes with turning about the tangent, the
        transported normal is r_k turned by the running sum of Δψ along the span.

        Returns
        -------
        t : (3, M) unit tangents
        length : (M,) tangent lengths (finite differences)
        n : (3, F) unit normals of the framed samples (``framed``: those on
            curves with an intersection)
        cross : (3, F) image of the rest cross direction ``n̆ × t̆`` in the posed
            frame ``(t, n × t, n)`` at the framed samples; ``(0, 1, 0)`` at rest
        """
        return self._kernel(C)[:4]

    def _kernel(self, C: np.ndarray):
        d = np.ascontiguousarray((self.T_op @ C).T)
        bv = np.ascontiguousarray(self.Br @ C) if self.nb else np.zeros((0, 3))
        return net_frames(d, bv, self.next, self.left, self.right, self.rest_bl, self.rest_bw,
                          self.cross == "affine", *self._csr(self.cross_from_v), *self._csr(self.cross_from_m),
                          self.order, self.first, self.span, self.span_start, self.span_end, self.span_sign,
                          self.frac, self.span_last, self.rest_ref, self.rest_theta, *self._csr(self.gather),
                          self.framed, *self._csr(self.cross_start), *self._csr(self.cross_end))

    @staticmethod
    def _csr(A: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return A.indptr, A.indices, A.data


# ---------------------------------------------------------------------------
# the deformer


class ProfileMover:
    """Carry a posed curvenet to its surface (single-sided Profile Mover).

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh.
    curvenet : Curvenet
        A net on ``mesh``.
    kappa : float, optional
        Sample constraint stiffness (``100 × mean edge`` by default); ignored
        when ``binding`` is given, unless it contradicts it.
    density : float
        Rasterization density; as for ``kappa``.
    binding : Binding, optional
        A binding of ``curvenet`` to ``mesh`` to reuse (e.g. the
        parametrization's), so the matrix is factorized once for both.
    cross : {"affine", "width"}
        How the cross direction is mapped (see the module docstring).
    frame_density : float
        Frames per mean edge length along each curve (1 by default). Frames
        are smooth along a curve, so they are evaluated on a rasterization
        this dense and interpolated linearly by arc length to the binding's
        samples; at ``frame_density >= density`` every sample gets its own.
    reach : (float, float) or None
        The far field, ``(inner, outer)`` in net radii (the RMS distance of
        the net's samples from their centroid; default ``REACH``). Beyond its
        net the single-sided mover integrates the outer curves' gradients into
        drift; within ``inner`` of the nearest curve sample the result is the
        mover's, beyond ``outer`` it is the far field — the net's robust
        best-fit similarity T (:meth:`similarity`) plus the harmonic
        interpolation of the net's displacement from T — with a smoothstep
        between, where the position targets' ``F`` also fades into T's. The
        far field is exact for a similarity of the whole net and bounded for
        a local pose. ``None``: no far field (the mover everywhere).
    form : {"mover", "residual"}
        The position solve (``FORMS``). ``"residual"`` is harmonic
        displacement (relative to the net's fit) plus a gradient correction
        from the frames: on the ICT sculpts it wins the median on all three
        nets of ``benchmarks/profile_mover.py`` but loses more single sculpts
        to harmonic interpolation than ``"mover"`` (see ``BENCHMARKS.md``).
        ``reach`` fades its targets and its correction as for ``"mover"``.
    rotations : {"matrix", "log"}
        How ``F`` is interpolated over the mesh (``ROTATION_MODES``):
        ``"matrix"`` (default) the nine entries, which shrink where
        neighbouring curves turn apart (a 90° fold between two curves: the
        interpolated ``det F`` falls to 0.72); ``"log"`` each sample's
        rotation (as a rotation vector relative to the net's fit) and stretch
        apart, recomposed per face (``det F`` stays 1). ``"log"`` is the more
        faithful on the ICT sculpts (``BENCHMARKS.md``), but with the face
        rig's contact and untangle nodes as they are it leaves two crossing
        skin faces at the ICT mouth corners in the ``frown`` expression, so
        it is not the default yet.

    Attributes
    ----------
    binding : Binding
    unreached : list of int
        Mesh components no sample reaches; they stay at rest.

    Raises
    ------
    CurvenetError
        Degenerate nets, naming the curve or point: zero-length segments,
        collapsing samples, branches leaving an intersection in one direction
        or along the surface normal, a binding of another net.

    Examples
    --------
    See the module docstring.
    """

    def __init__(self, mesh: PolyMesh, curvenet: Curvenet, kappa: float | None = None,
                 density: float = 5.0, binding: Binding | None = None, cross: str = "affine",
                 frame_density: float = 1.0, reach: tuple[float, float] | None = REACH,
                 rotations: str = "matrix", form: str = "mover"):
        if cross not in CROSS_MODES:
            raise CurvenetError(f"cross must be one of {', '.join(CROSS_MODES)}, got {cross!r}")
        if not (np.isfinite(frame_density) and frame_density > 0):
            raise CurvenetError(f"frame_density must be a positive number, got {frame_density!r}")
        if form not in FORMS:
            raise CurvenetError(f"form must be one of {', '.join(FORMS)}, got {form!r}")
        if rotations not in ROTATION_MODES:
            raise CurvenetError(f"rotations must be one of {', '.join(ROTATION_MODES)}, got {rotations!r}")
        if reach is not None:
            try:
                r = tuple(float(v) for v in reach)
            except (TypeError, ValueError):
                r = ()
            if len(r) != 2 or not (np.isfinite(r).all() and 0.0 <= r[0] < r[1]):
                raise CurvenetError(f"reach must be None or two numbers 0 <= inner < outer, got {reach!r}")
            reach = r
        if binding is None:
            binding = Binding(mesh, curvenet, kappa=kappa, density=density)
        else:
            if not binding.matches(curvenet):
                raise CurvenetError("the binding was built for another curvenet (or an earlier "
                                    "version of this one); bind again")
            if binding.mesh.n_points != mesh.n_points:
                raise CurvenetError("the binding belongs to a mesh with a different number of points")
            if kappa is not None and not np.isclose(kappa, binding.kappa, rtol=1e-12, atol=0):
                raise CurvenetError(f"kappa={kappa} contradicts the binding's kappa={binding.kappa}")
        self.mesh = mesh
        self.curvenet = curvenet
        self.binding = binding
        self.kappa = binding.kappa
        self.density = binding.density
        self.cross = cross
        self.frame_density = float(frame_density)
        self.reach = reach
        self.rotations = rotations
        self.form = form
        self.unreached = list(binding.unreached)
        self.rest_points = np.array(mesh.points)
        self.rest_controls = curvenet.rest_positions
        fine = binding.raster
        coarse = fine if frame_density >= binding.density else rasterize(curvenet, frame_density)
        self._frames = _NetFrames(curvenet, coarse, mesh, cross)
        t, length, n, _ = self._frames.evaluate(self.rest_controls)
        self._rest_t, self._rest_l = t, length
        # Rest frame columns t̆, n̆ × t̆, n̆ as (column, xyz, sample), framed samples only.
        tf = t[:, self._frames.framed]
        self._rest_frame = np.ascontiguousarray(np.stack([tf, cross_rows(n.T, tf.T).T, n]))
        self._kBt = sp.csr_matrix(binding.kappa * binding.B.T)
        self._kBt_rest = self._kBt @ fine.samples
        # Each sample's rest offset from its closest surface point.
        self._offset = fine.samples - binding.B @ self.rest_points
        self._interp = sp.identity(fine.n_samples, format="csr") if coarse is fine else _arc_interpolation(curvenet, fine, coarse)
        self._frame_ops = self._sample_operators(self._interp)
        self._sample_ops = None
        self._face_mean, self._face_rhs = self._face_operators(binding.face_blocks)
        self._a1 = np.ascontiguousarray(binding.A @ np.ones(mesh.n_points))
        self._set_fit(coarse)
        self._hinge = self._set_hinge() if any(c.hinge for c in curvenet.curves) else None

    def _set_hinge(self) -> dict:
        """The gradient interpolation on the mesh cut open along the hinge curves
        (:mod:`deformers.mover_hinge`): its own factorization, right-hand side
        maps and face means; the hinges' own samples do not constrain it."""
        mesh, b = self.mesh, self.binding
        paths = hinge_paths(self.curvenet, mesh)
        cut, copies, _ = cut_along(mesh, [p for _, p, _ in paths], [c for _, _, c in paths])
        n2 = cut.n_points
        # Each sample's barycentric columns, moved to the copies its face uses.
        surf = b.surface
        offs = mesh.face_offsets
        cols = np.array(surf.vertices, dtype=np.int64)
        for r, f in enumerate(surf.face):
            orig = mesh.face_indices[offs[f]:offs[f + 1]]
            new = cut.face_indices[offs[f]:offs[f + 1]]
            if (orig != new).any():
                cols[r] = [new[np.flatnonzero(orig == v)[0]] for v in cols[r]]
        hinge_curves = [k for k, c in enumerate(self.curvenet.curves) if c.hinge]
        keep = ~np.isin(b.raster.curve, hinge_curves)
        rows = np.repeat(np.arange(len(cols)), cols.shape[1])
        w = np.where(keep[:, None], surf.weights, 0.0).ravel()
        B = sp.csr_matrix((w, (rows, cols.ravel())), shape=(len(cols), n2))
        B.eliminate_zeros()
        L = assemble_laplacian(face_blocks(cut), n2)
        comps = cut.components
        reached = np.zeros(comps.max() + 1, dtype=bool)
        reached[comps[B.indices]] = True
        held = ~reached[comps]
        A = (L + b.kappa * (B.T @ B)).tocsr()
        if held.any():
            k = sp.diags((~held).astype(float))
            A = (k @ A @ k + sp.diags(held.astype(float))).tocsr()
        kBt = sp.csr_matrix(b.kappa * B.T)
        corner = np.full(mesh.n_faces, -1)
        corner[self._live_faces] = np.arange(len(self._live_faces))
        slot = corner[mesh.corner_face]
        ok = slot >= 0
        mean = sp.csr_matrix((1.0 / mesh.face_counts[mesh.corner_face[ok]], (slot[ok], cut.face_indices[ok])),
                             shape=(len(self._live_faces), n2))
        return {"factor": SparseCholesky(A), "a1": np.ascontiguousarray(A @ np.ones(n2)), "kBt": kBt, "frame_rhs": (kBt @ self._interp).tocsr(),
                "sample_rhs": None, "mean": mean, "copies": copies}

    def _interpolate(self, H: np.ndarray, to_rhs, frames: bool) -> np.ndarray:
        """Per-face means of ``H`` (rows at the columns of ``to_rhs``) interpolated
        over the mesh: on the mesh cut along the hinges, if the net has any."""
        if self._hinge is None:
            return self._face_mean @ shifted_solve(self.binding.factor, to_rhs @ H, self._a1)
        hg = self._hinge
        if frames:
            rhs_map = hg["frame_rhs"]
        else:
            if hg["sample_rhs"] is None:
                hg["sample_rhs"] = hg["kBt"]
            rhs_map = hg["sample_rhs"]
        return hg["mean"] @ shifted_solve(hg["factor"], rhs_map @ H, hg["a1"])

    def _set_fit(self, coarse: Raster) -> None:
        """Bind-time data of the net's similarity fit and the far field's blend weights.

        Distances are to the nearest binding sample, in net radii (the RMS
        distance of the samples from their centroid), so the reach scales with
        the net. ``_beta`` (per point) blends the result into the far field,
        ``_alpha`` (per face) fades the position targets' ``F`` into the
        fit's gradient; held points keep weight 1 (they stay at rest). With
        no far field the fit is only needed by ``rotations="log"`` (the
        reference its rotations are taken from), with uniform weights.
        """
        b = self.binding
        self._fit_ok = False
        self._alpha = np.ones(self._face_mean.shape[0])
        if self.reach is None and self.rotations == "matrix" and self.form == "mover":
            self._fit_coarse = coarse  # the fit is then set up (uniform weights) only if asked for
            return
        samples = b.raster.samples
        radius = float(np.sqrt(((samples - samples.mean(axis=0)) ** 2).sum(axis=1).mean()))
        if not radius > 0:
            raise CurvenetError("the curvenet's samples all lie at one place: no reach can be measured")
        if self.reach is None:
            beta = np.ones(self.mesh.n_points)
        else:
            dist = cKDTree(samples).query(self.rest_points)[0] / radius
            beta = reach_weights(dist, *self.reach)
            beta[b.held] = 1.0
        self._beta = beta
        self._alpha = self._face_mean @ beta
        # The fit weighs each sample by its share of the far field: the
        # harmonic interpolation's weight of that sample, summed over the
        # far field's area (one adjoint solve, A z = area · (1 − β), w = κ B z).
        # The far field thus follows the part of the net that borders it, not
        # the mouth a pose moves.
        mesh = self.mesh
        area = np.zeros(mesh.n_points)
        np.add.at(area, mesh.face_indices,
                  np.repeat(np.linalg.norm(mesh.face_vector_areas(), axis=1) / mesh.face_counts,
                            mesh.face_counts))
        z = b.factor.solve(np.where(b.held, 0.0, area * (1.0 - beta) if self.reach else area))
        # Fitted on the frame samples (a fifth of the binding's by default),
        # each taking the shares of the binding samples interpolated from it.
        w = self._interp.T @ np.clip(b.kappa * (b.B @ z), 0.0, None)
        self._set_fit_samples(coarse, w if w.sum() > 0 else np.ones(len(w)))
        self._kBtS = (self._kBt @ b.S).tocsr()
        self._kBt_one = np.asarray(self._kBt.sum(axis=1)).ravel()

    def _set_fit_samples(self, coarse: Raster, weights: np.ndarray) -> None:
        self._fit_weights = np.ascontiguousarray(weights)
        self._fit_S = coarse.S
        self._fit_rest = np.ascontiguousarray(coarse.samples)
        # A net whose samples lie on one line has no rotation to fit.
        sv = np.linalg.svd(self._fit_rest - self._fit_rest.mean(axis=0), compute_uv=False)
        self._fit_ok = bool(sv[1] > 1e-9 * sv[0])

    def _face_operators(self, blocks) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """Face averaging (F' × N) and the right-hand side map (N × 3F') ``Σ_f L_f X̆_f F_fᵀ``.

        ``mean @ g`` gives each face's mean of the interpolated ``g``; its rows
        reshaped to (3F', 3) feed ``rhs``. The binding's own per-face blocks are
        used, so the position solve's matrix is exactly its ``L + κBᵀB``. Only
        faces of reached parts are kept (F' of them): held faces would only
        feed held rows, which must stay 0. Two products are cheaper than their
        (denser) composition.
        """
        mesh = self.mesh
        live = np.flatnonzero(~self.binding.held[mesh.face_indices[mesh.face_offsets[:-1]]])
        self._live_faces = live
        slot = np.full(mesh.n_faces, -1)
        slot[live] = np.arange(len(live))
        rows, cols, vals = [], [], []
        for faces, idx, Lf in blocks:
            keep = slot[faces] >= 0
            faces, idx, Lf = slot[faces[keep]], idx[keep], Lf[keep]
            n = idx.shape[1]
            K = Lf @ self.rest_points[idx]                                  # (F, n, 3)
            rows.append(np.repeat(idx, 3, axis=1).ravel())
            cols.append((3 * faces[:, None, None] + np.arange(3)).repeat(n, axis=1).ravel())
            vals.append(K.ravel())
        rhs = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                            shape=(mesh.n_points, 3 * len(live)))
        corner = slot[mesh.corner_face]
        keep = corner >= 0
        mean = sp.csr_matrix((1.0 / mesh.face_counts[mesh.corner_face[keep]],
                              (corner[keep], mesh.face_indices[keep])), shape=(len(live), mesh.n_points))
        return mean, rhs

    def _sample_operators(self, P: sp.csr_matrix) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """Right-hand side maps for gradients given at P's columns.

        ``κBᵀP`` maps them to the interpolation's right-hand side;
        ``[−κBᵀQ | κBᵀS]`` maps them, stacked on the control points, to the
        position solve's sample terms: the posed samples minus the carried
        rest offsets ``Σ_b (F − I)_ab (q̆ − p̆)_b``.
        """
        P = sp.csr_matrix(P)
        rows = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
        Q = sp.csr_matrix(((P.data[:, None] * self._offset[rows]).ravel(),
                           (np.repeat(rows, 3), (3 * P.indices[:, None] + np.arange(3)).ravel())),
                          shape=(P.shape[0], 3 * P.shape[1]))
        samples = sp.hstack([-Q, self.binding.S]).tocsr()
        return (self._kBt @ P).tocsr(), (self._kBt @ samples).tocsr()

    def gradients(self, control_points: np.ndarray) -> np.ndarray:
        """Per-sample deformation gradients ``F`` (M, 3, 3) for posed control points.

        Parameters
        ----------
        control_points : (P, 3) array

        Returns
        -------
        (M, 3, 3) array
            One per binding sample (interpolated from the frames).

        Examples
        --------
        >>> from facerig.mesh import PolyMesh
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
        >>> net = Curvenet(m)
        >>> _ = net.add_curve(net.add_points(vertices=[0, 2]))
        >>> F = ProfileMover(m, net).gradients(2.0 * net.rest_positions)
        >>> bool(np.allclose(F, 2.0 * np.eye(3)))
        True
        """
        C = self._check(control_points)
        G = self._interp @ self._gradient_offsets(C)
        return G.reshape(-1, 3, 3).transpose(0, 2, 1) + np.eye(3)

    def _gradient_offsets(self, C: np.ndarray) -> np.ndarray:
        """``F − I`` per frame as (K, 9) rows, column ``3b + a`` holding entry ``(a, b)``
        (exactly 0-ish at rest: same operations, same bits)."""
        fr = self._frames
        t, length, n, cross = fr.evaluate(C)
        Gt = frame_gradients(t, length, n, cross, fr.framed, fr.iso, fr.iso_rotations(C), self._rest_t,
                             self._rest_l, self._rest_frame)
        if not np.isfinite(Gt).all():
            bad = np.flatnonzero(~np.isfinite(Gt).all(axis=1))[0]
            c = self.curvenet.curves[int(fr.curve[bad])].name
            raise CurvenetError(f"curve '{c}' collapses in this pose (its samples meet, or its "
                                "branches at an intersection line up)")
        return Gt

    def _check(self, control_points) -> np.ndarray:
        C = np.asarray(control_points, dtype=np.float64)
        if C.shape != self.rest_controls.shape:
            raise CurvenetError(f"expected control points of shape {self.rest_controls.shape}, got {C.shape}")
        if not np.isfinite(C).all():
            raise CurvenetError("control points must be finite")
        return C

    def deform(self, control_points: np.ndarray) -> np.ndarray:
        """Mesh points for posed control points.

        Parameters
        ----------
        control_points : (P, 3) array_like
            The curvenet's control points, posed.

        Returns
        -------
        (N, 3) array
            Deformed points; unreached components stay at rest.

        Examples
        --------
        See the module docstring.
        """
        C = self._check(control_points)
        return self._solve(C, self._gradient_offsets(C), self._frame_ops)

    def deform_with(self, control_points: np.ndarray, gradients: np.ndarray) -> np.ndarray:
        """Mesh points for posed control points and given per-sample gradients.

        Steps 1–3 of :meth:`deform` with ``F`` supplied instead of read off
        the net (e.g. a sculpt's own gradients, to measure what the frames
        lose).

        Parameters
        ----------
        control_points : (P, 3) array_like
        gradients : (M, 3, 3) array_like
            One deformation gradient per binding sample.

        Returns
        -------
        (N, 3) array
        """
        C = self._check(control_points)
        F = np.asarray(gradients, dtype=np.float64)
        if F.shape != (self.binding.raster.n_samples, 3, 3):
            raise CurvenetError(f"expected ({self.binding.raster.n_samples}, 3, 3) gradients, got {F.shape}")
        if self._sample_ops is None:
            self._sample_ops = self._sample_operators(sp.identity(len(F), format="csr"))
        Gt = np.ascontiguousarray((F - np.eye(3)).transpose(0, 2, 1)).reshape(-1, 9)
        return self._solve(C, Gt, self._sample_ops)

    def _solve(self, C: np.ndarray, Gt: np.ndarray, ops) -> np.ndarray:
        """The two solves, for control points C and F − I (rows as from
        :meth:`_gradient_offsets`) at the columns of ``ops``.

        Every operator has zero rows on held points (no sample reaches them and
        their faces are left out), so they take displacement 0 from the
        binding's identity rows. Column ``3b + a`` holds ``F_ab``, so rows
        reshape straight into (3K, 3) blocks.
        """
        b = self.binding
        to_rhs, to_samples = ops
        if self.form == "residual":
            return self._solve_residual(C, Gt, to_rhs)
        A, c_rest, c_posed, gf = self._face_targets(C, Gt, to_rhs)
        rhs = self._face_rhs @ gf.reshape(-1, 3)
        rhs += to_samples @ np.concatenate([Gt.reshape(-1, 3), C])
        rhs -= self._kBt_rest
        if self.reach is None:
            x = shifted_solve(b.factor, rhs, self._a1)
            x += self.rest_points
            return x
        # The same solve interpolates the net's displacement from the fit
        # T(y) = A (y − c̆) + c: κBᵀ(S C − T(S C̆)).
        shift = c_posed - A @ c_rest
        sol = shifted_solve(b.factor, far_field_rhs(rhs, self._kBtS @ C, self._kBt_rest, self._kBt_one, A, shift),
                            self._a1)
        # The result blends into the far field T(X̆) + h (held points: β = 1).
        return blend_far_field(sol, self.rest_points, A, shift, self._beta)

    def _solve_residual(self, C: np.ndarray, Gt: np.ndarray, to_rhs) -> np.ndarray:
        """The residual form: harmonic displacement plus a gradient correction.

        ``u_h = T(X̆) − X̆ + h`` is the net's fit T plus the harmonic
        interpolation ``h`` of the displacement from it (the far field's);
        the correction ``c`` solves ``A c = Σ_f L_f X̆_f (F_f − I)ᵀ − L u_h``,
        which vanishes where the per-face targets are ``u_h``'s own gradients
        (on faces with linear precision), so the result is harmonic wherever
        the frames agree with it. Left free beyond the net, ``c`` still
        carries a translation out (0.28 on the strip of
        ``tests/test_mover_far_field.py``, against 7.1 for the mover without a
        far field), so it fades out there by the far field's ``β``. ``h``
        rides along the first solve (12 columns), ``c`` takes the second (3).
        """
        b = self.binding
        A, c_rest, c_posed = self.similarity(C)
        shift = c_posed - A @ c_rest
        H = rotation_stretch(Gt, A) if self.rotations == "log" else Gt
        far = far_field_rhs(self._kBt_rest, self._kBtS @ C, self._kBt_rest, self._kBt_one, A, shift)[:, 3:]
        if self._hinge is None:
            first = np.empty((len(self.rest_points), 12))
            first[:, :9] = to_rhs @ H
            first[:, 9:] = far
            sol = shifted_solve(b.factor, first, self._a1)
            gf, h = self._face_mean @ sol[:, :9], sol[:, 9:]
        else:
            gf = self._interpolate(H, to_rhs, to_rhs is self._frame_ops[0])
            h = shifted_solve(b.factor, np.ascontiguousarray(far), self._a1)
        if self.rotations == "log":
            gf = compose_rotation_stretch(gf, self._alpha, A)
        else:
            gf *= self._alpha[:, None]
            gf += np.outer(1.0 - self._alpha, (A - np.eye(3)).T.ravel())
        u = self.rest_points @ (A - np.eye(3)).T
        u += shift
        u += h
        u[b.held] = 0.0
        rhs = self._face_rhs @ gf.reshape(-1, 3)
        rhs -= b.L @ u
        rhs[b.held] = 0.0
        c = shifted_solve(b.factor, rhs, self._a1)
        if self.reach is not None:
            # Beyond the reach the result is the far field X̆ + u_h: the
            # correction, left free there, would carry a translation out.
            c *= self._beta[:, None]
        u += c
        u += self.rest_points
        return u

    def _face_targets(self, C, Gt, to_rhs):
        """The net's fit and the position solve's per-face ``F − I`` (F', 9)."""
        A, c_rest, c_posed = self.similarity(C)
        frames = to_rhs is self._frame_ops[0]
        if self.rotations == "log":
            # Rotation vectors and stretches relative to the fit, interpolated
            # apart and recomposed per face (faded to the fit's A away from the net).
            gf = compose_rotation_stretch(self._interpolate(rotation_stretch(Gt, A), to_rhs, frames),
                                          self._alpha, A)
        else:
            gf = self._interpolate(Gt, to_rhs, frames)
            if self.reach is not None:
                # Position targets fade from the frames' F to the fit's A away from the net.
                gf *= self._alpha[:, None]
                gf += np.outer(1.0 - self._alpha, (A - np.eye(3)).T.ravel())
        return A, c_rest, c_posed, gf

    def face_gradients(self, control_points: np.ndarray) -> np.ndarray:
        """The per-face deformation gradients the position solve aims at.

        Step 2 of :meth:`deform`: ``F`` interpolated over the mesh, averaged
        per face (as matrices, or as rotations and stretches), faded into the
        net's fit beyond the reach.

        Parameters
        ----------
        control_points : (P, 3) array

        Returns
        -------
        (n_faces, 3, 3) array
            The identity on faces of held (unreached) parts.

        Examples
        --------
        >>> from facerig.mesh import PolyMesh
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
        >>> net = Curvenet(m)
        >>> _ = net.add_curve(net.add_points(vertices=[0, 2]))
        >>> F = ProfileMover(m, net, reach=None).face_gradients(3.0 * net.rest_positions)
        >>> bool(np.allclose(F, 3.0 * np.eye(3)))
        True
        """
        C = self._check(control_points)
        gf = self._face_targets(C, self._gradient_offsets(C), self._frame_ops[0])[3]
        out = np.tile(np.eye(3), (self.mesh.n_faces, 1, 1))
        out[self._live_faces] += gf.reshape(-1, 3, 3).transpose(0, 2, 1)
        return out

    def similarity(self, control_points: np.ndarray):
        """The net's robust best-fit similarity from rest to ``control_points``.

        Fitted to the frame samples (:func:`deformers.mover_far_field.similarity_fit`),
        each weighted by its share of the far field; the far field follows it.
        A net on one line gives the identity.

        Parameters
        ----------
        control_points : (P, 3) array

        Returns
        -------
        A : (3, 3) array
            Scale times rotation.
        c_rest, c_posed : (3,) arrays
            Centroids: the fit maps ``y`` to ``A (y − c_rest) + c_posed``.
        """
        C = self._check(control_points)
        if not hasattr(self, "_fit_rest"):
            # No far field and matrix rotations: deform never fits, so fit here, samples alike.
            self._set_fit_samples(self._fit_coarse, np.ones(self._fit_coarse.n_samples))
        if not self._fit_ok:
            return np.eye(3), np.zeros(3), np.zeros(3)
        return similarity_fit(self._fit_rest, self._fit_S @ C, self._fit_weights, FIT_ITERATIONS)


def shifted_solve(factor: SparseCholesky, rhs: np.ndarray, a1: np.ndarray) -> np.ndarray:
    """``A⁻¹ rhs`` as ``A⁻¹(rhs + A𝟙) − 𝟙``, ``a1 = A𝟙``, column by column.

    The same solution, but a right-hand side that is zero on most rows (the
    mover's: nonzero only next to the curves) drives the triangular solves
    through subnormal numbers, which the CPU handles in microcode: on the
    ICT head such a 9-column solve took 4.1 ms against 2.2 ms for a full one.
    Shifted, every intermediate stays of order one; the solution loses
    nothing beyond an ulp of 1 (2e-16).

    Parameters
    ----------
    factor : SparseCholesky
    rhs : (N, k) array
    a1 : (N,) array
        ``A @ ones``.

    Returns
    -------
    (N, k) array

    Examples
    --------
    >>> A = sp.csr_matrix(np.array([[2.0, -1.0], [-1.0, 2.0]]))
    >>> shifted_solve(SparseCholesky(A), np.array([[1.0], [1.0]]), A @ np.ones(2)).round(12).tolist()
    [[1.0], [1.0]]
    """
    b = rhs + a1[:, None]
    x = factor.solve(b)
    x -= 1.0
    return x


def _arc_interpolation(net: Curvenet, fine: Raster, coarse: Raster) -> sp.csr_matrix:
    """(M_fine × M_coarse) linear interpolation by arc length along each curve.

    Both rasters space their samples evenly by arc length, so a sample's
    nominal arc fraction (``i / (m − 1)`` open, ``i / m`` closed) places it;
    the map is symmetric under reversing a curve, as the rasters are.
    """
    rows, cols, vals = [], [], []
    for c, fs, cs in zip(net.curves, fine.slices, coarse.slices):
        m, mc, closed = fs.stop - fs.start, cs.stop - cs.start, c.closed
        i = np.arange(m)
        # Open curves have a sample at both ends; closed ones wrap.
        x = i * (mc / m) if closed else i * ((mc - 1) / (m - 1))
        j0 = np.minimum(np.floor(x).astype(np.int64), mc - 1 if closed else mc - 2)
        w = x - j0
        j1 = (j0 + 1) % mc if closed else j0 + 1
        rows += [fs.start + i, fs.start + i]
        cols += [cs.start + j0, cs.start + j1]
        vals += [1.0 - w, w]
    P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(fine.n_samples, coarse.n_samples))
    P.eliminate_zeros()
    return P


# ---------------------------------------------------------------------------
# graph node


@register_node
class ProfileMoverNode(Node):
    """Graph node: posed control points → deformed mesh points.

    Input ``control_points`` ((P, 3), required); output ``points`` ((N, 3)).
    Saved as the curvenet's JSON with ``kappa`` and ``density``; the mesh
    comes from the load context (``{"mesh": PolyMesh}`` or the mesh itself)
    and the binding is rebuilt on load.

    Parameters
    ----------
    mover : ProfileMover

    Example
    -------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> net = Curvenet(m)
    >>> _ = net.add_curve(net.add_points(vertices=[0, 2]))
    >>> node = ProfileMoverNode(ProfileMover(m, net))
    >>> node.compute(control_points=net.rest_positions)["points"].shape
    (4, 3)
    """

    inputs = {"control_points": Port("points")}
    outputs = {"points": Port("points")}

    def __init__(self, mover: ProfileMover):
        super().__init__()
        self.mover = mover

    def compute(self, control_points: np.ndarray) -> dict:
        """The deformed points for the posed control points."""
        return {"points": self.mover.deform(control_points)}

    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        """The curvenet (its own JSON format), kappa, density, cross mode and frame density."""
        m = self.mover
        return {"curvenet": m.curvenet.to_json(), "kappa": m.kappa, "density": m.density, "cross": m.cross,
                "frame_density": m.frame_density, "reach": None if m.reach is None else list(m.reach),
                "rotations": m.rotations, "form": m.form}

    @classmethod
    def from_json(cls, data: dict, arrays: Mapping[str, np.ndarray], context: Any = None) -> ProfileMoverNode:
        """Rebuild from :meth:`to_json`, binding again on the context's mesh.

        A context that also holds a ``binding`` of the same net (as a face rig's
        does, for its parametrization) is reused, so loading factorizes once.
        """
        mesh = context_mesh(context, cls.type_name)
        with loading(cls.type_name):
            kappa, density = float(data["kappa"]), float(data["density"])
            cross = str(data.get("cross", "affine"))
            # Files from before frame_density framed every sample.
            frame_density = float(data.get("frame_density", density))
            # Files from before the far field had none.
            reach = data.get("reach")
            reach = None if reach is None else tuple(float(v) for v in reach)
            rotations = str(data.get("rotations", "matrix"))
            form = str(data.get("form", "mover"))
            shared = context.get("binding") if isinstance(context, Mapping) else None
            if (isinstance(shared, Binding) and shared.mesh is mesh and shared.kappa == kappa
                    and shared.density == density and shared.curvenet.to_json() == data["curvenet"]):
                return cls(ProfileMover(mesh, shared.curvenet, binding=shared, cross=cross,
                                        frame_density=frame_density, reach=reach, rotations=rotations, form=form))
            net = Curvenet.from_json(data["curvenet"], mesh, source=f"node type {cls.type_name} curvenet")
            return cls(ProfileMover(mesh, net, kappa=kappa, density=density, cross=cross,
                                    frame_density=frame_density, reach=reach, rotations=rotations, form=form))
