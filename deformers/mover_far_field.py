"""The Profile Mover's far field: what the mesh does beyond the reach of its net.

Beyond its outermost curve the Profile Mover has no constraint: the
interpolated gradients keep the outer curves' rotation and stretch, and the
position solve integrates them into drift that grows with distance. Harmonic
interpolation of the net's displacement cannot drift that way (it is bounded
by the maximum principle), but it is not exact for a rotated net. The far
field here is harmonic interpolation *relative to the net's best-fit
similarity*: exact for a rigid motion or uniform scale of the whole net, and
close to plain harmonic interpolation for a local pose. Two pieces:

- :func:`similarity_fit`, a robust best-fit similarity of the net's samples
  (iteratively reweighted Umeyama with Cauchy weights): the part of the net a
  local pose moves (a smile's corner) weighs less than the part that stays,
  and under a similarity of the pose the fit moves the same way;
- :func:`reach_weights`, which fades from 1 within a reach of the net to 0
  beyond a second reach, both in net radii.

Example
-------
>>> import numpy as np
>>> Y = np.random.default_rng(0).normal(size=(50, 3))
>>> c, s = np.cos(0.4), np.sin(0.4)
>>> R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
>>> A, cr, cp = similarity_fit(Y, 2.0 * Y @ R.T + 1.0)
>>> bool(np.allclose(A, 2.0 * R))
True
"""

from __future__ import annotations

import numba
import numpy as np

#: Iterations of the reweighted fit: the weights settle within a few.
FIT_ITERATIONS = 4


@numba.njit(cache=True, error_model="numpy")
def _fit_kernel(Y, X, w0, iterations):
    n = Y.shape[0]
    w = w0.copy()
    A = np.eye(3)
    cr = np.zeros(3)
    cp = np.zeros(3)
    r = np.empty(n)
    total = 0.0
    for i in range(n):
        total += w0[i]
    for it in range(iterations):
        sw = 0.0
        cr[:] = 0.0
        cp[:] = 0.0
        for i in range(n):
            sw += w[i]
            for a in range(3):
                cr[a] += w[i] * Y[i, a]
                cp[a] += w[i] * X[i, a]
        cr /= sw
        cp /= sw
        H = np.zeros((3, 3))
        var = 0.0
        for i in range(n):
            y0, y1, y2 = Y[i, 0] - cr[0], Y[i, 1] - cr[1], Y[i, 2] - cr[2]
            x0, x1, x2 = X[i, 0] - cp[0], X[i, 1] - cp[1], X[i, 2] - cp[2]
            wi = w[i]
            var += wi * (y0 * y0 + y1 * y1 + y2 * y2)
            H[0, 0] += wi * y0 * x0
            H[0, 1] += wi * y0 * x1
            H[0, 2] += wi * y0 * x2
            H[1, 0] += wi * y1 * x0
            H[1, 1] += wi * y1 * x1
            H[1, 2] += wi * y1 * x2
            H[2, 0] += wi * y2 * x0
            H[2, 1] += wi * y2 * x1
            H[2, 2] += wi * y2 * x2
        U, S, Vt = np.linalg.svd(H)
        V = Vt.T.copy()
        dsign = 1.0 if np.linalg.det(V @ U.T) >= 0 else -1.0
        for a in range(3):
            V[a, 2] *= dsign
        A = ((S[0] + S[1] + dsign * S[2]) / var) * (V @ U.T)
        if it == iterations - 1:
            break
        for i in range(n):
            y0, y1, y2 = Y[i, 0] - cr[0], Y[i, 1] - cr[1], Y[i, 2] - cr[2]
            e0 = X[i, 0] - cp[0] - (A[0, 0] * y0 + A[0, 1] * y1 + A[0, 2] * y2)
            e1 = X[i, 1] - cp[1] - (A[1, 0] * y0 + A[1, 1] * y1 + A[1, 2] * y2)
            e2 = X[i, 2] - cp[2] - (A[2, 0] * y0 + A[2, 1] * y1 + A[2, 2] * y2)
            r[i] = e0 * e0 + e1 * e1 + e2 * e2            # squared: same order, same median
        # The prior-weighted median residual sets the scale, found by
        # bisection (scale-covariant, and cheaper than sorting).
        lo, hi = 0.0, r.max()
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            acc = 0.0
            for i in range(n):
                if r[i] <= mid:
                    acc += w0[i]
            if acc >= 0.5 * total:
                hi = mid
            else:
                lo = mid
        med = hi
        if not med > 0.0:
            break
        for i in range(n):
            w[i] = w0[i] / (1.0 + r[i] / med)
    return A, cr, cp


@numba.njit(cache=True, error_model="numpy")
def far_field_rhs(rhs, kBtSC, kBt_rest, kBt_one, A, shift):
    """The position solve's (N, 6) right-hand side ``[rhs | κBᵀ(S C − T(S C̆))]``.

    ``T(y) = A y + shift``; ``κBᵀ S C``, ``κBᵀ S C̆`` and ``κBᵀ 1`` come in
    precomputed, so one compiled pass builds both halves.

    Parameters
    ----------
    rhs, kBtSC, kBt_rest : (N, 3) arrays
    kBt_one : (N,) array
    A : (3, 3) array
    shift : (3,) array

    Returns
    -------
    (N, 6) array

    Examples
    --------
    >>> one = np.ones((1, 3))
    >>> far_field_rhs(0 * one, 2 * one, one, np.ones(1), np.eye(3), np.zeros(3)).tolist()
    [[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]]
    """
    n = rhs.shape[0]
    out = np.empty((n, 6))
    for i in range(n):
        r0, r1, r2 = kBt_rest[i, 0], kBt_rest[i, 1], kBt_rest[i, 2]
        k = kBt_one[i]
        for a in range(3):
            out[i, a] = rhs[i, a]
            out[i, 3 + a] = kBtSC[i, a] - (A[a, 0] * r0 + A[a, 1] * r1 + A[a, 2] * r2 + k * shift[a])
    return out


@numba.njit(cache=True, error_model="numpy")
def blend_far_field(sol, rest, A, shift, beta):
    """Mesh points ``X̆ + u + (1 − β)(T(X̆) + h − X̆ − u)`` from one (N, 6) solve ``[u | h]``.

    ``u`` is the mover's displacement, ``h`` the harmonic interpolation of
    the net's displacement from the fit ``T(y) = A y + shift``. One pass in
    compiled code: as NumPy on the solve's strided halves it cost as much
    as a solve.

    Parameters
    ----------
    sol : (N, 6) array
    rest : (N, 3) array
    A : (3, 3) array
    shift : (3,) array
    beta : (N,) array
        1: the mover's result, 0: the far field.

    Returns
    -------
    (N, 3) array

    Examples
    --------
    >>> sol = np.zeros((1, 6)); sol[0, :3] = 1.0
    >>> blend_far_field(sol, np.zeros((1, 3)), np.eye(3), np.zeros(3), np.array([0.25])).tolist()
    [[0.25, 0.25, 0.25]]
    """
    n = rest.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        x0, x1, x2 = rest[i, 0], rest[i, 1], rest[i, 2]
        for a in range(3):
            m = x0 + sol[i, a] if a == 0 else (x1 + sol[i, a] if a == 1 else x2 + sol[i, a])
            f = A[a, 0] * x0 + A[a, 1] * x1 + A[a, 2] * x2 + shift[a] + sol[i, 3 + a]
            out[i, a] = m + (1.0 - beta[i]) * (f - m)
    return out


def similarity_fit(rest: np.ndarray, posed: np.ndarray, weights: np.ndarray | None = None,
                   iterations: int = FIT_ITERATIONS):
    """Robust best-fit similarity ``x ≈ A (y − c̆) + c`` from rest to posed points.

    Umeyama's closed form (rotation by SVD with the reflection removed,
    uniform scale) reweighted ``iterations`` times by Cauchy weights
    ``1 / (1 + (r / median r)²)`` of the residuals (the median weighted by
    the prior weights). The weights depend only on
    residual ratios, so under a similarity of the posed points the fit moves
    the same way; an exact similarity is fitted exactly.

    Parameters
    ----------
    rest, posed : (K, 3) arrays
        Corresponding points; the rest points must not all lie on one line.
    weights : (K,) array, optional
        Non-negative prior weights (uniform by default); the Cauchy weights multiply them.
    iterations : int
        Fits in all; 1 is the weighted Umeyama fit alone.

    Returns
    -------
    A : (3, 3) array
        Scale times rotation.
    c_rest, c_posed : (3,) arrays
        The weighted centroids.

    Examples
    --------
    See the module docstring.
    """
    Y = np.ascontiguousarray(rest, dtype=np.float64)
    X = np.ascontiguousarray(posed, dtype=np.float64)
    w = np.ones(len(Y)) if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    return _fit_kernel(Y, X, w, int(iterations))


def reach_weights(distance: np.ndarray, inner: float, outer: float) -> np.ndarray:
    """1 within ``inner``, 0 beyond ``outer``, a smoothstep between.

    Parameters
    ----------
    distance : array
        Distances, in the units of ``inner`` and ``outer``.
    inner, outer : float
        ``0 <= inner < outer``.

    Returns
    -------
    array of the shape of ``distance``

    Examples
    --------
    >>> reach_weights(np.array([0.0, 0.5, 1.0, 2.0]), 0.0, 1.0).tolist()
    [1.0, 0.5, 0.0, 0.0]
    """
    t = np.clip((np.asarray(distance, dtype=np.float64) - inner) / (outer - inner), 0.0, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)
