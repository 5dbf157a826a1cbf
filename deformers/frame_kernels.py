"""Compiled per-frame kernels of the Profile Mover (numba).

A frame of the Profile Mover walks every curve sample once: branch frames at
the intersections, parallel transport along each span, torsion spread to the
next intersection. Written as NumPy whole-array operations that is some 150
small array calls a frame, whose dispatch alone outweighed the arithmetic
(about 1 ms on the ICT face rig, a third of a frame beside its two solves);
compiled, the same loops take a few tens of microseconds. The index arrays
they walk are built once, at bind time, by ``deformers.profile_mover``.
"""

from __future__ import annotations

import numba
import numpy as np
from math import atan2, cos, sin, sqrt


@numba.njit(cache=True, error_model="numpy", inline="always")
def _perp(a0, a1, a2):
    """A unit vector perpendicular to unit (a0, a1, a2): crossed with its least-aligned axis."""
    x, y, z = abs(a0), abs(a1), abs(a2)
    if x <= y and x <= z:
        r0, r1, r2 = 0.0, -a2, a1          # e_x × a
    elif y <= z:
        r0, r1, r2 = a2, 0.0, -a0          # e_y × a
    else:
        r0, r1, r2 = -a1, a0, 0.0          # e_z × a
    n = sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    return r0 / n, r1 / n, r2 / n


@numba.njit(cache=True, error_model="numpy", inline="always")
def _turn(a0, a1, a2, b0, b1, b2, v0, v1, v2):
    """v turned by the smallest rotation taking unit a to unit b."""
    c = a0 * b0 + a1 * b1 + a2 * b2
    if c < -1.0 + 1e-12:
        # Opposite: a half turn about an axis perpendicular to a.
        x0, x1, x2 = _perp(a0, a1, a2)
        d = 2.0 * (x0 * v0 + x1 * v1 + x2 * v2)
        return d * x0 - v0, d * x1 - v1, d * x2 - v2
    w0, w1, w2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    k = (w0 * v0 + w1 * v1 + w2 * v2) / (1.0 + c)
    return (c * v0 + (w1 * v2 - w2 * v1) + w0 * k,
            c * v1 + (w2 * v0 - w0 * v2) + w1 * k,
            c * v2 + (w0 * v1 - w1 * v0) + w2 * k)


@numba.njit(cache=True, error_model="numpy")
def branch_frames(bv, nxt, left, right):
    """Frames of the branches leaving the net's intersections.

    Parameters
    ----------
    bv : (B, 3) array
        Branch vectors.
    nxt : (B,) int array
        The next branch counter-clockwise about the same intersection.
    left, right : (B,) int arrays
        The corners ``(j, nxt[j])`` whose normals a branch averages.

    Returns
    -------
    bt : (B, 3) unit tangents
    bl : (B,) lengths
    m : (B, 3) corner normals of corners ``(i, nxt[i])``
    cn : (B,) their cross-product norms
    bn : (B, 3) branch normals (mean of the two corner normals, made perpendicular)
    bw : (B,) the paper's widths ``l + |c|(l_± − l)`` averaged over both sides

    Examples
    --------
    Three branches in the plane z = 0, 120° apart: every normal is +z.

    >>> c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    >>> bv = np.array([[1.0, 0, 0], [c, s, 0], [c, -s, 0]])
    >>> nxt = np.array([1, 2, 0])
    >>> bn = branch_frames(bv, nxt, np.array([2, 0, 1]), np.arange(3))[4]
    >>> bn.round(12).tolist()
    [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]
    """
    nb = bv.shape[0]
    bt = np.empty((nb, 3))
    bl = np.empty(nb)
    for i in range(nb):
        l = sqrt(bv[i, 0] ** 2 + bv[i, 1] ** 2 + bv[i, 2] ** 2)
        bl[i] = l
        for c in range(3):
            bt[i, c] = bv[i, c] / l
    m = np.empty((nb, 3))
    cn = np.empty(nb)
    for i in range(nb):
        j = nxt[i]
        x0 = bt[i, 1] * bt[j, 2] - bt[i, 2] * bt[j, 1]
        x1 = bt[i, 2] * bt[j, 0] - bt[i, 0] * bt[j, 2]
        x2 = bt[i, 0] * bt[j, 1] - bt[i, 1] * bt[j, 0]
        l = sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        cn[i] = l
        m[i, 0], m[i, 1], m[i, 2] = x0 / l, x1 / l, x2 / l
    bn = np.empty((nb, 3))
    bw = np.empty(nb)
    for i in range(nb):
        lf, rt = left[i], right[i]
        u0, u1, u2 = m[lf, 0] + m[rt, 0], m[lf, 1] + m[rt, 1], m[lf, 2] + m[rt, 2]
        k = u0 * bt[i, 0] + u1 * bt[i, 1] + u2 * bt[i, 2]
        u0, u1, u2 = u0 - k * bt[i, 0], u1 - k * bt[i, 1], u2 - k * bt[i, 2]
        l = sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        bn[i, 0], bn[i, 1], bn[i, 2] = u0 / l, u1 / l, u2 / l
        # w± = l_i + |c|(l_± − l_i), l_± the far branch of the corner on each side.
        bw[i] = bl[i] + 0.5 * (cn[rt] * (bl[nxt[rt]] - bl[i]) + cn[lf] * (bl[lf] - bl[i]))
    return bt, bl, m, cn, bn, bw


@numba.njit(cache=True, error_model="numpy")
def net_frames(d, bv, nxt, left, right, rest_bl, rest_bw, affine,
               cv_ptr, cv_idx, cv_val, cm_ptr, cm_idx, cm_val,
               order, first, span, span_start, span_end, span_sign, frac, last_pos, rest_ref, rest_theta,
               g_ptr, g_idx, g_val, framed, cs_ptr, cs_idx, cs_val, ce_ptr, ce_idx, ce_val):
    """Per-sample tangents, lengths, framed normals and cross images of a posed net.

    The body of ``deformers.profile_mover._NetFrames.evaluate``; every index
    array is one of its bind-time attributes of the same name, sparse maps
    passed as CSR triples (``*_ptr``, ``*_idx``, ``*_val``).

    Parameters
    ----------
    d : (3, M) array
        Finite-difference tangent vectors of the frame samples.
    bv : (B, 3) array
        Branch vectors at the intersections.
    nxt, left, right : (B,) int arrays
        Counter-clockwise next branch; the corners each branch takes its
        normal from.
    rest_bl, rest_bw : (B,) arrays
        Rest branch lengths and widths.
    affine : bool
        Cross direction by the corners' affine maps (else by width ratios).
    cv_*, cm_* : CSR (B × B)
        The cross image as combinations of branch vectors and scaled corner normals.
    order, first, span, frac : (K,) arrays
        Transport positions (samples in span order), span starts, span of
        each position, arc fraction along its span.
    span_start, span_end, span_sign, last_pos : (S,) arrays
        Per span: start branch, end branch (−1: none), start direction,
        last position.
    rest_ref : (3, K) array
        Rest normals at the positions (zeros: use an axis).
    rest_theta : (S,) array
        Each span's end mismatch at rest: a pose's mismatch is taken within
        ±π of it, so the torsion spread along a span changes continuously.
    g_*, framed
        Positions → framed samples (CSR, F × K) and the framed samples.
    cs_*, ce_*
        Spans → framed samples (CSR, F × S): weights of the start and end cross images.

    Returns
    -------
    t : (3, M) unit tangents
    length : (M,) tangent lengths
    n : (3, F) unit normals of the framed samples
    cross : (3, F) cross images of the framed samples
    theta : (S,) per span, the end mismatch spread along it

    Examples
    --------
    Used through ``ProfileMover``; see :mod:`deformers.profile_mover`.
    """
    M = d.shape[1]
    t = np.empty((3, M))
    length = np.empty(M)
    for i in range(M):
        l = sqrt(d[0, i] ** 2 + d[1, i] ** 2 + d[2, i] ** 2)
        length[i] = l
        for c in range(3):
            t[c, i] = d[c, i] / l
    nb = bv.shape[0]
    F = len(framed)
    n = np.empty((3, F))
    cross = np.empty((3, F))
    S = len(span_start)
    theta = np.zeros(S)
    if nb == 0:
        return t, length, n, cross, theta
    bt, bl, m, cn, bn, bw = branch_frames(bv, nxt, left, right)
    coords = np.zeros((nb, 3))
    if affine:
        for i in range(nb):
            g0 = g1 = g2 = 0.0
            for k in range(cv_ptr[i], cv_ptr[i + 1]):
                j, w = cv_idx[k], cv_val[k] * bl[cv_idx[k]]
                g0 += w * bt[j, 0]
                g1 += w * bt[j, 1]
                g2 += w * bt[j, 2]
            for k in range(cm_ptr[i], cm_ptr[i + 1]):
                j = cm_idx[k]
                w = cm_val[k] * sqrt(bl[j] * bl[nxt[j]] / (rest_bl[j] * rest_bl[nxt[j]]))
                g0 += w * m[j, 0]
                g1 += w * m[j, 1]
                g2 += w * m[j, 2]
            x0 = bn[i, 1] * bt[i, 2] - bn[i, 2] * bt[i, 1]
            x1 = bn[i, 2] * bt[i, 0] - bn[i, 0] * bt[i, 2]
            x2 = bn[i, 0] * bt[i, 1] - bn[i, 1] * bt[i, 0]
            coords[i, 0] = g0 * bt[i, 0] + g1 * bt[i, 1] + g2 * bt[i, 2]
            coords[i, 1] = g0 * x0 + g1 * x1 + g2 * x2
            coords[i, 2] = g0 * bn[i, 0] + g1 * bn[i, 1] + g2 * bn[i, 2]
    else:
        for i in range(nb):
            coords[i, 1] = bw[i] / rest_bw[i]
    # Parallel transport along each span, measured against reference
    # perpendiculars (see _NetFrames.evaluate for why angles add up).
    K = len(order)
    ref = np.empty((3, K))
    side = np.empty((3, K))
    psi = np.empty(K)
    acc = 0.0
    for p in range(K):
        i = order[p]
        a0, a1, a2 = t[0, i], t[1, i], t[2, i]
        q0, q1, q2 = rest_ref[0, p], rest_ref[1, p], rest_ref[2, p]
        k = q0 * a0 + q1 * a1 + q2 * a2
        r0, r1, r2 = q0 - k * a0, q1 - k * a1, q2 - k * a2
        l = sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if l >= 0.25:
            r0, r1, r2 = r0 / l, r1 / l, r2 / l
        else:
            r0, r1, r2 = _perp(a0, a1, a2)
        s0, s1, s2 = a1 * r2 - a2 * r1, a2 * r0 - a0 * r2, a0 * r1 - a1 * r0
        ref[0, p], ref[1, p], ref[2, p] = r0, r1, r2
        side[0, p], side[1, p], side[2, p] = s0, s1, s2
        if first[p]:
            b = span_start[span[p]]
            sg = span_sign[span[p]]
            p0, p1, p2 = sg * bt[b, 0], sg * bt[b, 1], sg * bt[b, 2]
            v0, v1, v2 = bn[b, 0], bn[b, 1], bn[b, 2]
            acc = 0.0
        else:
            j = order[p - 1]
            p0, p1, p2 = t[0, j], t[1, j], t[2, j]
            v0, v1, v2 = ref[0, p - 1], ref[1, p - 1], ref[2, p - 1]
        c0, c1, c2 = _turn(p0, p1, p2, a0, a1, a2, v0, v1, v2)
        acc += atan2(c0 * s0 + c1 * s1 + c2 * s2, c0 * r0 + c1 * r1 + c2 * r2)
        psi[p] = acc
    for s in range(S):
        e = span_end[s]
        if e < 0:
            continue
        p = last_pos[s]
        i = order[p]
        cp, sp_ = cos(psi[p]), sin(psi[p])
        u0 = cp * ref[0, p] + sp_ * side[0, p]
        u1 = cp * ref[1, p] + sp_ * side[1, p]
        u2 = cp * ref[2, p] + sp_ * side[2, p]
        e0, e1, e2 = -bt[e, 0], -bt[e, 1], -bt[e, 2]
        w0, w1, w2 = _turn(t[0, i], t[1, i], t[2, i], e0, e1, e2, u0, u1, u2)
        n0, n1, n2 = bn[e, 0], bn[e, 1], bn[e, 2]
        x0, x1, x2 = n1 * e2 - n2 * e1, n2 * e0 - n0 * e2, n0 * e1 - n1 * e0
        raw = atan2(w0 * x0 + w1 * x1 + w2 * x2, w0 * n0 + w1 * n1 + w2 * n2)
        # An angle is known mod 2π, but its spread along the span is not: taken
        # as is, a mismatch near ±π (the branch normals at a span's two ends
        # can face opposite ways at rest) flips sign under a small pose and
        # turns the frames along the span by up to a full turn at once.
        step = raw - rest_theta[s]
        step -= 2.0 * np.pi * np.floor((step + np.pi) / (2.0 * np.pi))
        theta[s] = rest_theta[s] + step
    nk = np.empty((3, K))
    for p in range(K):
        phi = psi[p] + theta[span[p]] * frac[p]
        cp, sp_ = cos(phi), sin(phi)
        for c in range(3):
            nk[c, p] = cp * ref[c, p] + sp_ * side[c, p]
    # Cross coordinates in the curve's direction: a backward branch's frame has
    # t and n × t reversed, which flips the normal component.
    ca = np.empty((S, 3))
    cb = np.empty((S, 3))
    for s in range(S):
        b = span_start[s]
        ca[s, 0], ca[s, 1], ca[s, 2] = coords[b, 0], coords[b, 1], coords[b, 2] * span_sign[s]
        e = span_end[s]
        if e >= 0:
            cb[s, 0], cb[s, 1], cb[s, 2] = coords[e, 0], coords[e, 1], -coords[e, 2]
        else:
            cb[s, 0], cb[s, 1], cb[s, 2] = ca[s, 0], ca[s, 1], ca[s, 2]
    for f in range(F):
        n0 = n1 = n2 = 0.0
        for k in range(g_ptr[f], g_ptr[f + 1]):
            p, w = g_idx[k], g_val[k]
            n0 += w * nk[0, p]
            n1 += w * nk[1, p]
            n2 += w * nk[2, p]
        i = framed[f]
        k = n0 * t[0, i] + n1 * t[1, i] + n2 * t[2, i]
        n0, n1, n2 = n0 - k * t[0, i], n1 - k * t[1, i], n2 - k * t[2, i]
        l = sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n[0, f], n[1, f], n[2, f] = n0 / l, n1 / l, n2 / l
        x0 = x1 = x2 = 0.0
        for k in range(cs_ptr[f], cs_ptr[f + 1]):
            s, w = cs_idx[k], cs_val[k]
            x0 += w * ca[s, 0]
            x1 += w * ca[s, 1]
            x2 += w * ca[s, 2]
        for k in range(ce_ptr[f], ce_ptr[f + 1]):
            s, w = ce_idx[k], ce_val[k]
            x0 += w * cb[s, 0]
            x1 += w * cb[s, 1]
            x2 += w * cb[s, 2]
        cross[0, f], cross[1, f], cross[2, f] = x0, x1, x2
    return t, length, n, cross, theta


@numba.njit(cache=True, error_model="numpy")
def frame_gradients(t, length, n, cross, framed, iso, iso_rot, rest_t, rest_l, rest_frame):
    """``F − I`` per frame as (M, 9) rows, column ``3b + a`` holding entry ``(a, b)``.

    Framed samples: ``F = [s t, side, up] · [t̆, n̆ × t̆, n̆]ᵀ`` with ``s = l / l̆``,
    ``side`` the cross image in the posed frame and ``up = √|s w| n``.
    Samples of isolated curves: ``s`` times the best-fit rotation ``R`` of
    their curve, then the smallest turn ``R t̆ → t``.

    Parameters
    ----------
    t, length, n, cross
        As returned by :func:`net_frames`.
    framed, iso : int arrays
        Samples on curves with and without an intersection.
    iso_rot : (I, 3, 3) array
        The best-fit rotation of each isolated sample's curve.
    rest_t : (3, M) array
        Rest tangents.
    rest_l : (M,) array
        Rest tangent lengths.
    rest_frame : (3, 3, F) array
        Rest frame columns ``t̆, n̆ × t̆, n̆`` (column, xyz, framed sample).

    Returns
    -------
    (M, 9) array

    Examples
    --------
    An isolated sample stretched to twice its length, unturned:

    >>> t = np.array([[1.0], [0.0], [0.0]])
    >>> G = frame_gradients(t, np.array([2.0]), np.zeros((3, 0)), np.zeros((3, 0)), np.zeros(0, np.int64),
    ...                     np.array([0]), np.eye(3)[None], t, np.array([1.0]), np.zeros((3, 3, 0)))
    >>> G.reshape(3, 3).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    M = t.shape[1]
    G = np.empty((M, 9))
    col = np.empty((3, 3))
    for f in range(len(framed)):
        i = framed[f]
        s = length[i] / rest_l[i]
        t0, t1, t2 = t[0, i], t[1, i], t[2, i]
        n0, n1, n2 = n[0, f], n[1, f], n[2, f]
        c0, c1, c2 = cross[0, f], cross[1, f], cross[2, f]
        x0, x1, x2 = n1 * t2 - n2 * t1, n2 * t0 - n0 * t2, n0 * t1 - n1 * t0
        h = sqrt(abs(s * c1))
        col[0, 0], col[0, 1], col[0, 2] = s * t0, s * t1, s * t2
        col[1, 0] = c0 * t0 + c1 * x0 + c2 * n0
        col[1, 1] = c0 * t1 + c1 * x1 + c2 * n1
        col[1, 2] = c0 * t2 + c1 * x2 + c2 * n2
        col[2, 0], col[2, 1], col[2, 2] = h * n0, h * n1, h * n2
        for a in range(3):
            for b in range(3):
                G[i, 3 * b + a] = (col[0, a] * rest_frame[0, b, f] + col[1, a] * rest_frame[1, b, f]
                                   + col[2, a] * rest_frame[2, b, f]) - (1.0 if a == b else 0.0)
    for q in range(len(iso)):
        i = iso[q]
        s = length[i] / rest_l[i]
        R = iso_rot[q]
        u0 = R[0, 0] * rest_t[0, i] + R[0, 1] * rest_t[1, i] + R[0, 2] * rest_t[2, i]
        u1 = R[1, 0] * rest_t[0, i] + R[1, 1] * rest_t[1, i] + R[1, 2] * rest_t[2, i]
        u2 = R[2, 0] * rest_t[0, i] + R[2, 1] * rest_t[1, i] + R[2, 2] * rest_t[2, i]
        # Column b of turn(R t̆ → t) R is R's column b turned.
        for b in range(3):
            r = _turn(u0, u1, u2, t[0, i], t[1, i], t[2, i], R[0, b], R[1, b], R[2, b])
            for a in range(3):
                G[i, 3 * b + a] = s * r[a] - (1.0 if a == b else 0.0)
    return G


# ---------------------------------------------------------------------------
# rotation and stretch, interpolated apart


@numba.njit(cache=True, error_model="numpy", inline="always")
def _det9(m):
    return (m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
            + m[2] * (m[3] * m[7] - m[4] * m[6]))


@numba.njit(cache=True, error_model="numpy", inline="always")
def _mul9(a, b):
    """Product of two row-major 3×3 matrices held as 9-tuples."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[3] + a[5] * b[6], a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
            a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


@numba.njit(cache=True, error_model="numpy", inline="always")
def _tmul9(a, b):
    """aᵀ b for row-major 9-tuples."""
    return _mul9((a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]), b)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _polar(m):
    """Rotation of a 3×3 ``m`` (row-major 9-tuple) with positive determinant,
    by the scaled Newton iteration ``X ← (γX + (γX)⁻ᵀ) / 2`` (Higham 1986)."""
    x = m
    for _ in range(40):
        d = _det9(x)
        g = abs(d) ** (-1.0 / 3.0)
        h = 0.5 / (g * d)
        # (γX)⁻ᵀ = cof(X) / (γ det X)
        cof = (x[4] * x[8] - x[5] * x[7], x[5] * x[6] - x[3] * x[8], x[3] * x[7] - x[4] * x[6],
               x[2] * x[7] - x[1] * x[8], x[0] * x[8] - x[2] * x[6], x[1] * x[6] - x[0] * x[7],
               x[1] * x[5] - x[2] * x[4], x[2] * x[3] - x[0] * x[5], x[0] * x[4] - x[1] * x[3])
        y = (0.5 * g * x[0] + h * cof[0], 0.5 * g * x[1] + h * cof[1], 0.5 * g * x[2] + h * cof[2],
             0.5 * g * x[3] + h * cof[3], 0.5 * g * x[4] + h * cof[4], 0.5 * g * x[5] + h * cof[5],
             0.5 * g * x[6] + h * cof[6], 0.5 * g * x[7] + h * cof[7], 0.5 * g * x[8] + h * cof[8])
        diff = 0.0
        for k in range(9):
            diff = max(diff, abs(y[k] - x[k]))
        x = y
        if diff < 1e-15:
            break
    return x


@numba.njit(cache=True, error_model="numpy", inline="always")
def _log_rotation(R):
    """The rotation vector ω (|ω| ≤ π) of a rotation R (row-major 9-tuple)."""
    v0 = 0.5 * (R[7] - R[5])
    v1 = 0.5 * (R[2] - R[6])
    v2 = 0.5 * (R[3] - R[1])
    s = sqrt(v0 * v0 + v1 * v1 + v2 * v2)           # sin θ
    c = 0.5 * (R[0] + R[4] + R[8] - 1.0)             # cos θ
    th = atan2(s, c)
    if c > -0.9:
        k = 1.0 + th * th / 6.0 if s < 1e-8 else th / s
        return v0 * k, v1 * k, v2 * k
    # Near a half turn sin θ is small: the axis comes from R's symmetric part,
    # R + Rᵀ = 2 cos θ I + 2 (1 − cos θ) a aᵀ, its sign from the skew part.
    j = 0
    if R[4] > R[0]:
        j = 1
    if R[8] > R[4 * j]:
        j = 2
    a0 = 0.5 * (R[j] + R[3 * j]) - (c if j == 0 else 0.0)
    a1 = 0.5 * (R[3 + j] + R[3 * j + 1]) - (c if j == 1 else 0.0)
    a2 = 0.5 * (R[6 + j] + R[3 * j + 2]) - (c if j == 2 else 0.0)
    n = sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a0, a1, a2 = a0 / n, a1 / n, a2 / n
    if a0 * v0 + a1 * v1 + a2 * v2 < 0:
        a0, a1, a2 = -a0, -a1, -a2
    return th * a0, th * a1, th * a2


@numba.njit(cache=True, error_model="numpy", inline="always")
def _exp_rotation(w0, w1, w2):
    """exp([ω]×) as a row-major 9-tuple, by Rodrigues' formula (series below 1e-6 rad)."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    th = sqrt(th2)
    if th < 1e-6:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        a, b = sin(th) / th, (1.0 - cos(th)) / th2
    return (1.0 - b * (w1 * w1 + w2 * w2), b * w0 * w1 - a * w2, b * w0 * w2 + a * w1,
            b * w0 * w1 + a * w2, 1.0 - b * (w0 * w0 + w2 * w2), b * w1 * w2 - a * w0,
            b * w0 * w2 - a * w1, b * w1 * w2 + a * w0, 1.0 - b * (w0 * w0 + w1 * w1))


@numba.njit(cache=True, error_model="numpy", inline="always")
def _scaled_rotation(A):
    """A = a R_A: the scale a and R_A as a row-major 9-tuple."""
    a = np.linalg.det(A) ** (1.0 / 3.0)
    return a, (A[0, 0] / a, A[0, 1] / a, A[0, 2] / a, A[1, 0] / a, A[1, 1] / a, A[1, 2] / a,
               A[2, 0] / a, A[2, 1] / a, A[2, 2] / a)


@numba.njit(cache=True, error_model="numpy")
def rotation_stretch(G, A):
    """Each ``F = I + G`` split into a rotation and a stretch, relative to ``A``.

    ``F = R S`` (polar decomposition), ``A = a R_A`` (a uniform scale times a
    rotation: the net's best-fit similarity); each row becomes the rotation
    vector of ``R_Aᵀ R`` and the six entries of ``S − a I`` (xx, xy, xz, yy,
    yz, zz). Relative to ``A`` both are unchanged by a similarity of the
    whole net, and both are zero where ``F = A``. An ``F`` with a
    non-positive determinant (an inverted frame) has no rotation to take:
    it keeps ``R = R_A`` and the symmetric part of ``R_Aᵀ F``.

    Parameters
    ----------
    G : (K, 9) array
        ``F − I``, column ``3b + a`` holding entry ``(a, b)``.
    A : (3, 3) array

    Returns
    -------
    (K, 9) array

    Examples
    --------
    A quarter turn about z, relative to the identity:

    >>> G = (np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]) - np.eye(3)).T.reshape(1, 9)
    >>> rotation_stretch(G, np.eye(3)).round(12)[0, :3].tolist()
    [0.0, 0.0, 1.570796326795]
    """
    a, RA = _scaled_rotation(A)
    K = G.shape[0]
    out = np.empty((K, 9))
    for k in range(K):
        g = G[k]
        # Row-major F from the column-major rows.
        F = (g[0] + 1.0, g[3], g[6], g[1], g[4] + 1.0, g[7], g[2], g[5], g[8] + 1.0)
        if _det9(F) > 0:
            R = _polar(F)
            S = _tmul9(R, F)
            w0, w1, w2 = _log_rotation(_tmul9(RA, R))
        else:
            S = _tmul9(RA, F)
            w0 = w1 = w2 = 0.0
        out[k, 0], out[k, 1], out[k, 2] = w0, w1, w2
        out[k, 3], out[k, 4], out[k, 5] = S[0] - a, 0.5 * (S[1] + S[3]), 0.5 * (S[2] + S[6])
        out[k, 6], out[k, 7], out[k, 8] = S[4] - a, 0.5 * (S[5] + S[7]), S[8] - a
    return out


@numba.njit(cache=True, error_model="numpy")
def compose_rotation_stretch(H, alpha, A):
    """``F − I`` per row from interpolated rotation vectors and stretches
    (rows as from :func:`rotation_stretch`), each faded by ``alpha`` towards ``A``:
    ``F = R_A exp(α ω) (a I + α (S − a I))``.

    Parameters
    ----------
    H : (F, 9) array
    alpha : (F,) array
    A : (3, 3) array

    Returns
    -------
    (F, 9) array
        ``F − I``, column ``3b + a`` holding entry ``(a, b)``.

    Examples
    --------
    >>> H = np.array([[0.0, 0.0, np.pi / 2, 0, 0, 0, 0, 0, 0]])
    >>> G = compose_rotation_stretch(H, np.ones(1), np.eye(3))
    >>> (G.reshape(3, 3).T + np.eye(3)).round(12).tolist()
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    a, RA = _scaled_rotation(A)
    n = H.shape[0]
    out = np.empty((n, 9))
    for f in range(n):
        t = alpha[f]
        h = H[f]
        E = _exp_rotation(t * h[0], t * h[1], t * h[2])
        s01, s02, s12 = t * h[4], t * h[5], t * h[7]
        S = (a + t * h[3], s01, s02, s01, a + t * h[6], s12, s02, s12, a + t * h[8])
        F = _mul9(RA, _mul9(E, S))
        for r in range(3):
            for c in range(3):
                out[f, 3 * c + r] = F[3 * r + c] - (1.0 if r == c else 0.0)
    return out
