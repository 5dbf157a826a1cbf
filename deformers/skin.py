"""Linear blend skinning: skeletons, sparse weights, joint drivers, UsdSkel export.

Conventions
-----------
Transforms are 4x4 matrices in the **column-vector** convention: a point
``x`` maps to ``M @ [x, 1]``, the translation sits in the last *column* and
``A @ B`` applies ``B`` first. USD (``GfMatrix4d``) uses row vectors, with
the translation in the last *row*; the only place that matters is
:func:`write_usdskel`, which transposes on the way out.

A joint's *world* transform maps joint space to skeleton space (the space the
mesh's rest points live in); its *local* transform maps it to its parent's
space. Linear blend skinning moves a rest point ``x̆`` by

    x' = Σ_j w_ij M_j M̆_j⁻¹ x̆,

with ``M̆_j`` the rest (bind) world transform and ``M_j`` the posed one — the
same formula UsdSkel evaluates, so a stage written by :func:`write_usdskel`
skins to the points :class:`LinearBlendSkin` computes. Since the weights sum
to 1 it is evaluated as ``x̆ + Σ_j w_ij (M_j − M̆_j) M̆_j⁻¹ x̆``, which returns
the rest points exactly for the rest pose.

:class:`JawNode` and :class:`SkinNode` expose the jaw driver and the skin to
:mod:`facerig.graph`.

Example
-------
>>> import numpy as np
>>> sk = Skeleton(["root", "jaw"], [-1, 0], np.tile(np.eye(4), (2, 1, 1)))
>>> w = SkinWeights.from_dense([[1.0, 0.0], [0.25, 0.75]])
>>> lbs = LinearBlendSkin([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]], w, sk)
>>> np.allclose(lbs.deform(sk.rest_world()), lbs.points_rest)
True
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from facerig.errors import FormatError, RigError
from facerig.graph import Node, Port, loading, register_node
from facerig.io import atomic_path

#: Tolerance of the partition-of-unity check on weight rows.
UNITY_TOL = 1e-9


# ---------------------------------------------------------------------------
# transforms


def _as_transforms(m, n: int | None, what: str) -> np.ndarray:
    """Validate an array of affine 4x4 transforms (column-vector convention)."""
    m = np.asarray(m, dtype=np.float64)
    if m.ndim != 3 or m.shape[1:] != (4, 4) or (n is not None and m.shape[0] != n):
        want = f"({n}, 4, 4)" if n is not None else "(J, 4, 4)"
        raise RigError(f"{what} must have shape {want}, got {m.shape}")
    bad = ~np.isfinite(m).all(axis=(1, 2))
    if bad.any():
        raise RigError(f"{what}: transform {int(np.flatnonzero(bad)[0])} is not finite")
    off = np.abs(m[:, 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > 1e-12
    if off.any():
        j = int(np.flatnonzero(off)[0])
        raise RigError(
            f"{what}: transform {j} is not affine in the column-vector convention "
            f"(last row {m[j, 3].tolist()}, expected [0, 0, 0, 1]; "
            "a USD row-vector matrix must be transposed first)"
        )
    return m


def _unit(v, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise RigError(f"{what} must be a finite 3-vector, got {v.tolist()}")
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise RigError(f"{what} must be non-zero")
    return v / n


def translation(offset) -> np.ndarray:
    """The 4x4 transform translating by ``offset``.

    Parameters
    ----------
    offset : (3,) array_like of float

    Returns
    -------
    (4, 4) ndarray

    Example
    -------
    >>> translation([1.0, 2.0, 3.0])[:3, 3]
    array([1., 2., 3.])
    """
    m = np.eye(4)
    m[:3, 3] = np.asarray(offset, dtype=np.float64)
    return m


def rotation_about(axis, pivot, angle: float) -> np.ndarray:
    """The 4x4 rotation by ``angle`` about the line through ``pivot`` along ``axis``.

    Positive angles turn counter-clockwise looking down the axis (right-hand
    rule); the axis need not be unit length.

    Parameters
    ----------
    axis : (3,) array_like of float
        Direction of the rotation axis (non-zero).
    pivot : (3,) array_like of float
        A point on the axis; it stays fixed.
    angle : float
        Radians.

    Returns
    -------
    (4, 4) ndarray

    Example
    -------
    >>> r = rotation_about([0, 0, 1], [1, 0, 0], np.pi / 2)
    >>> np.round(r @ [2.0, 0.0, 0.0, 1.0], 12)
    array([1., 1., 0., 1.])
    """
    a = _unit(axis, "rotation axis")
    p = np.asarray(pivot, dtype=np.float64)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    r = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)  # Rodrigues
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = p - r @ p
    return m


def hinge(rest_world_of_joint, axis, pivot, angle: float) -> np.ndarray:
    """Pose a joint by rotating its rest world transform about a hinge.

    Parameters
    ----------
    rest_world_of_joint : (4, 4) array_like of float
        The joint's rest world transform.
    axis, pivot : (3,) array_like of float
        Hinge direction and a point on the hinge, in skeleton space.
    angle : float
        Radians, right-hand rule about ``axis``.

    Returns
    -------
    (4, 4) ndarray
        The posed world transform; points on the hinge line do not move.

    Example
    -------
    >>> m = hinge(np.eye(4), [1, 0, 0], [0, 0, 0], 0.0)
    >>> np.array_equal(m, np.eye(4))
    True
    """
    rest = _as_transforms(np.asarray(rest_world_of_joint)[None], 1, "rest_world_of_joint")[0]
    return rotation_about(axis, pivot, angle) @ rest


# ---------------------------------------------------------------------------
# skeleton


class Skeleton:
    """A joint hierarchy with rest transforms.

    Parameters
    ----------
    names : list of str
        Unique joint names (no ``/``; they become USD joint-path elements).
    parents : list of int
        Parent index of each joint, ``-1`` for a root; every parent comes
        before its children.
    rest_local : (J, 4, 4) array_like of float
        Rest transform of each joint relative to its parent (skeleton space
        for roots), column-vector convention.

    Raises
    ------
    RigError
        On duplicate or malformed names, a parent that does not precede its
        child, or malformed transforms.

    Example
    -------
    >>> sk = Skeleton(["root", "jaw"], [-1, 0], np.tile(np.eye(4), (2, 1, 1)))
    >>> sk.joint_paths()
    ['root', 'root/jaw']
    """

    def __init__(self, names: Sequence[str], parents: Sequence[int], rest_local):
        names = [str(n) for n in names]
        parents = np.asarray(parents, dtype=np.int64).reshape(-1)
        if len(names) == 0:
            raise RigError("a skeleton needs at least one joint")
        if len(parents) != len(names):
            raise RigError(f"{len(names)} joint names but {len(parents)} parents")
        seen: set[str] = set()
        for j, n in enumerate(names):
            if not n or "/" in n or n != n.strip():
                raise RigError(f"joint {j} has an invalid name {n!r}")
            if n in seen:
                raise RigError(f"joint name {n!r} appears twice (joint {j})")
            seen.add(n)
        for j, p in enumerate(parents):
            if not (p == -1 or 0 <= p < j):
                raise RigError(
                    f"joint {j} ({names[j]!r}) has parent {int(p)}: parents must be -1 "
                    "or an earlier joint"
                )
        self.names = names
        self.parents = parents
        self.rest_local = _as_transforms(rest_local, len(names), "rest_local")
        self._rest_world = self.world(self.rest_local)

    @classmethod
    def from_world(cls, names: Sequence[str], parents: Sequence[int], rest_world) -> Skeleton:
        """Build a skeleton from rest *world* transforms.

        Parameters
        ----------
        names, parents
            As for :class:`Skeleton`.
        rest_world : (J, 4, 4) array_like of float
            Rest transform of each joint in skeleton space.

        Returns
        -------
        Skeleton

        Example
        -------
        >>> w = np.tile(np.eye(4), (2, 1, 1)); w[1, :3, 3] = [0, 1, 0]
        >>> Skeleton.from_world(["a", "b"], [-1, 0], w).rest_local[1, :3, 3]
        array([0., 1., 0.])
        """
        rest_world = _as_transforms(rest_world, len(names), "rest_world")
        parents = np.asarray(parents, dtype=np.int64).reshape(-1)
        # Validate the hierarchy before local() relies on it.
        probe = cls(names, parents, np.tile(np.eye(4), (len(names), 1, 1)))
        return cls(names, parents, probe.local(rest_world))

    @property
    def n_joints(self) -> int:
        """Number of joints J."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (raises RigError if absent)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise RigError(f"no joint named {name!r}; joints are {self.names}") from None

    def joint_paths(self) -> list[str]:
        """UsdSkel joint paths, e.g. ``"root/jaw"``, in joint order."""
        paths: list[str] = []
        for n, p in zip(self.names, self.parents):
            paths.append(n if p < 0 else f"{paths[p]}/{n}")
        return paths

    def descendants(self, joint: int) -> np.ndarray:
        """Boolean mask (J,) of ``joint`` and every joint below it."""
        mask = np.zeros(self.n_joints, dtype=bool)
        mask[joint] = True
        for j in range(joint + 1, self.n_joints):  # parents precede children
            p = self.parents[j]
            mask[j] = p >= 0 and mask[p]
        return mask

    def rest_world(self) -> np.ndarray:
        """Rest world transforms (J, 4, 4) (a copy)."""
        return self._rest_world.copy()

    def world(self, local) -> np.ndarray:
        """Forward kinematics: world transforms from local ones.

        Parameters
        ----------
        local : (J, 4, 4) array_like of float

        Returns
        -------
        (J, 4, 4) ndarray
        """
        local = _as_transforms(local, self.n_joints, "local transforms")
        world = local.copy()
        for j, p in enumerate(self.parents):
            if p >= 0:
                world[j] = world[p] @ local[j]
        return world

    def local(self, world) -> np.ndarray:
        """Inverse kinematics of the hierarchy: local transforms from world ones.

        Parameters
        ----------
        world : (J, 4, 4) array_like of float

        Returns
        -------
        (J, 4, 4) ndarray
            ``local[j] = world[parent]⁻¹ @ world[j]`` (``world[j]`` for roots).
        """
        world = _as_transforms(world, self.n_joints, "world transforms")
        has_parent = self.parents >= 0
        local = world.copy()
        local[has_parent] = np.linalg.inv(world[self.parents[has_parent]]) @ world[has_parent]
        return local


# ---------------------------------------------------------------------------
# weights


class SkinWeights:
    """Sparse per-point joint weights, a partition of unity.

    Stored as a ``scipy.sparse.csr_matrix`` of shape (points, joints) with
    explicit zeros removed. Rows that sum to 1 within :data:`UNITY_TOL` are
    rescaled to sum to 1 to rounding, so a rigid motion of the whole skeleton
    moves the points exactly rigidly.

    Parameters
    ----------
    matrix : (N, J) sparse matrix or array_like
        Weights; any scipy sparse format or a dense array.
    normalize : bool, default False
        Divide every row by its sum instead of requiring it to be 1.

    Raises
    ------
    RigError
        If a weight is negative or not finite (naming the point and joint),
        or a row does not sum to 1 (naming the first such point); with
        ``normalize=True`` only rows summing to 0 fail.

    Example
    -------
    >>> w = SkinWeights.from_influences([[0, 1], [1, 0]], [[0.5, 0.5], [1.0, 0.0]], 2)
    >>> w.matrix.toarray()
    array([[0.5, 0.5],
           [0. , 1. ]])
    """

    def __init__(self, matrix, normalize: bool = False):
        if sp.issparse(matrix):
            m = sp.csr_matrix(matrix, dtype=np.float64, copy=True)
        else:
            dense = np.asarray(matrix, dtype=np.float64)
            if dense.ndim != 2:
                raise RigError(f"weights must have shape (N, J), got {dense.shape}")
            m = sp.csr_matrix(dense)
        m.sum_duplicates()
        if m.shape[0] == 0 or m.shape[1] == 0:
            raise RigError(f"weights must have at least one point and joint, got {m.shape}")
        rows = np.repeat(np.arange(m.shape[0]), np.diff(m.indptr))
        for bad, what in ((~np.isfinite(m.data), "is not finite"), (m.data < 0, "is negative")):
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise RigError(
                    f"weight of point {int(rows[k])} on joint {int(m.indices[k])} "
                    f"{what} ({float(m.data[k])!r})"
                )
        m.eliminate_zeros()
        sums = np.asarray(m.sum(axis=1)).ravel()
        bad = (sums <= 0) if normalize else (np.abs(sums - 1.0) > UNITY_TOL)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            why = (
                "cannot normalize: a point needs a positive weight"
                if normalize
                else f"not 1 within {UNITY_TOL:g} (pass normalize=True to rescale)"
            )
            raise RigError(
                f"weights of point {i} sum to {float(sums[i])!r}, {why}; "
                f"{int(bad.sum())} such point(s)"
            )
        m.data /= np.repeat(sums, np.diff(m.indptr))
        self.matrix: sp.csr_matrix = m

    @classmethod
    def from_influences(cls, indices, weights, n_joints: int, normalize: bool = False) -> SkinWeights:
        """Weights from fixed-size influence lists (UsdSkel layout).

        Parameters
        ----------
        indices : (N, k) array_like of int
            Joint index of each influence; repeated joints in a row add up.
        weights : (N, k) array_like of float
            Weight of each influence.
        n_joints : int
            Number of joints J.
        normalize : bool, default False
            As for :class:`SkinWeights`.

        Returns
        -------
        SkinWeights

        Raises
        ------
        RigError
            On mismatched shapes, an index out of ``[0, n_joints)`` (naming the
            point and joint index), or bad weights.
        """
        idx = np.asarray(indices)
        w = np.asarray(weights, dtype=np.float64)
        if idx.ndim != 2 or idx.shape != w.shape:
            raise RigError(
                f"indices and weights must both have shape (N, k), got {idx.shape} and {w.shape}"
            )
        if not np.issubdtype(idx.dtype, np.integer):
            raise RigError(f"joint indices must be integers, got dtype {idx.dtype}")
        if n_joints < 1:
            raise RigError(f"n_joints must be positive, got {n_joints}")
        out = (idx < 0) | (idx >= n_joints)
        if out.any():
            i, c = map(int, np.argwhere(out)[0])
            raise RigError(
                f"point {i} influence {c} names joint {int(idx[i, c])}, "
                f"out of range [0, {n_joints})"
            )
        n, k = idx.shape
        m = sp.csr_matrix(
            (w.ravel(), idx.ravel(), np.arange(0, n * k + 1, k)), shape=(n, n_joints)
        )
        return cls(m, normalize=normalize)

    @classmethod
    def from_dense(cls, dense, normalize: bool = False) -> SkinWeights:
        """Weights from a dense (N, J) array (see :class:`SkinWeights`)."""
        return cls(np.asarray(dense, dtype=np.float64), normalize=normalize)

    @property
    def n_points(self) -> int:
        """Number of points N."""
        return self.matrix.shape[0]

    @property
    def n_joints(self) -> int:
        """Number of joints J."""
        return self.matrix.shape[1]

    def to_influences(self, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Fixed-size influence lists, as UsdSkel stores them.

        Parameters
        ----------
        k : int, optional
            Influences per point; default the most any point has. Rows with
            fewer are padded with joint 0, weight 0.

        Returns
        -------
        indices : (N, k) ndarray of int32
        weights : (N, k) ndarray of float64
        """
        m = self.matrix
        counts = np.diff(m.indptr)
        kmax = int(counts.max())
        k = kmax if k is None else int(k)
        if k < kmax:
            raise RigError(f"point {int(np.argmax(counts))} has {kmax} influences, more than k={k}")
        rows = np.repeat(np.arange(self.n_points), counts)
        slot = np.arange(m.nnz) - m.indptr[rows]
        indices = np.zeros((self.n_points, k), dtype=np.int32)
        weights = np.zeros((self.n_points, k))
        indices[rows, slot] = m.indices
        weights[rows, slot] = m.data
        return indices, weights


# ---------------------------------------------------------------------------
# skinning


def _offset_stack(posed_world: np.ndarray, rest_world: np.ndarray, rest_inv: np.ndarray) -> np.ndarray:
    """Skinning matrices minus identity, (M_j − M̆_j) M̆_j⁻¹, as a (4J, 3) array.

    Blending offsets from the rest instead of M_j M̆_j⁻¹ itself makes a joint
    at rest contribute exactly zero, so the rest pose (and every point
    weighted only on joints at rest) comes back bit for bit.
    """
    d = ((posed_world - rest_world) @ rest_inv)[:, :3, :]  # (J, 3, 4)
    # Row 4j+c holds column c of joint j's 3x4 matrix, matching _bind's columns.
    return d.transpose(0, 2, 1).reshape(-1, 3)


def _bind(points_rest: np.ndarray, w: sp.csr_matrix) -> sp.csr_matrix:
    """The (N, 4J) matrix K with K[i, 4j+c] = w_ij x̆h_i[c], x̆h = [x̆, 1].

    LBS is linear in the skinning matrices, so x' = x̆ + K @ offsets: one
    sparse product per pose, everything rest-dependent folded into K.
    """
    counts = np.diff(w.indptr)
    rows = np.repeat(np.arange(w.shape[0]), counts)
    xh = np.concatenate([points_rest, np.ones((len(points_rest), 1))], axis=1)
    data = (w.data[:, None] * xh[rows]).ravel()
    cols = (4 * w.indices[:, None] + np.arange(4)).ravel()
    return sp.csr_matrix((data, cols, 4 * w.indptr), shape=(w.shape[0], 4 * w.shape[1]))


def _as_points(points, what: str = "points_rest") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise RigError(f"{what} must have shape (N, 3), got {p.shape}")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        raise RigError(f"{what}: point {int(np.flatnonzero(bad)[0])} is not finite")
    return p


def _check_counts(points: np.ndarray, weights: SkinWeights, n_joints: int) -> None:
    if weights.n_points != len(points):
        raise RigError(f"weights cover {weights.n_points} points, the mesh has {len(points)}")
    if weights.n_joints != n_joints:
        raise RigError(f"weights cover {weights.n_joints} joints, the skeleton has {n_joints}")


def skin(points_rest, weights: SkinWeights, rest_world, posed_world) -> np.ndarray:
    """Linear blend skinning, x' = Σ_j w_ij M_j M̆_j⁻¹ x̆.

    For repeated poses of the same mesh use :class:`LinearBlendSkin`, which
    does the rest-dependent work once.

    Parameters
    ----------
    points_rest : (N, 3) array_like of float
        Rest points, skeleton space.
    weights : SkinWeights
        (N, J) weights.
    rest_world, posed_world : (J, 4, 4) array_like of float
        Rest (bind) and posed world transforms, column-vector convention.

    Returns
    -------
    (N, 3) ndarray
        Skinned points.

    Example
    -------
    >>> w = SkinWeights.from_dense([[1.0]])
    >>> skin([[1.0, 0.0, 0.0]], w, np.eye(4)[None], translation([0, 1, 0])[None])
    array([[1., 1., 0.]])
    """
    p = _as_points(points_rest)
    rest = _as_transforms(rest_world, weights.n_joints, "rest_world")
    posed = _as_transforms(posed_world, weights.n_joints, "posed_world")
    _check_counts(p, weights, weights.n_joints)
    return p + _bind(p, weights.matrix) @ _offset_stack(posed, rest, np.linalg.inv(rest))


class LinearBlendSkin:
    """A mesh bound to a skeleton, ready to deform per pose.

    Parameters
    ----------
    points_rest : (N, 3) array_like of float
        Rest points, skeleton space.
    weights : SkinWeights
        (N, J) weights.
    skeleton : Skeleton
        Its rest world transforms are the bind transforms.

    Example
    -------
    >>> sk = Skeleton(["root"], [-1], np.eye(4)[None])
    >>> lbs = LinearBlendSkin([[0.0, 0.0, 0.0]], SkinWeights.from_dense([[1.0]]), sk)
    >>> lbs.deform(translation([0, 0, 1])[None])
    array([[0., 0., 1.]])
    """

    def __init__(self, points_rest, weights: SkinWeights, skeleton: Skeleton):
        self.points_rest = _as_points(points_rest)
        _check_counts(self.points_rest, weights, skeleton.n_joints)
        self.weights = weights
        self.skeleton = skeleton
        self._rest = skeleton.rest_world()
        self._rest_inv = np.linalg.inv(self._rest)
        self._k = _bind(self.points_rest, weights.matrix)

    def deform(self, posed_world) -> np.ndarray:
        """Skinned points (N, 3) for posed world transforms (J, 4, 4).

        The rest pose returns the rest points exactly.
        """
        posed = _as_transforms(posed_world, self.skeleton.n_joints, "posed_world")
        return self.points_rest + self._k @ _offset_stack(posed, self._rest, self._rest_inv)


# ---------------------------------------------------------------------------
# drivers


class JawDriver:
    """Poses a jaw joint (and everything below it) from three controls.

    The jaw rotates about a left–right hinge through ``pivot`` (near the
    temporomandibular joint), turns about the vertical axis through the same
    pivot, slides sideways along the hinge and translates along the face's
    forward axis. The posed jaw transform is

        D = T(forward_gain·forward·f) · T(side_slide·side·h)
            · R(u, pivot, side_gain·side) · R(h, pivot, open_gain·open)

    applied on the left of the rest world transforms of the jaw and its
    descendants (they move rigidly with it); other joints stay at rest.

    Parameters
    ----------
    skeleton : Skeleton
    joint : str
        Name of the jaw joint.
    pivot : (3,) array_like of float
        A point on the hinge, skeleton space.
    hinge_axis : (3,) array_like of float
        Hinge direction. Positive ``open`` turns by the right-hand rule about
        it, so for the chin to drop choose ``hinge_axis = up × forward``
        (e.g. +X for Y up, Z forward).
    up_axis, forward_axis : (3,) array_like of float
        The face's vertical and forward directions.
    open_gain : float
        Radians of hinge rotation per unit of ``open``.
    side_gain : float, default 0
        Radians about ``up_axis`` per unit of ``side``.
    side_slide : float, default 0
        Translation along the hinge axis per unit of ``side``.
    forward_gain : float, default 0
        Translation along ``forward_axis`` per unit of ``forward``.

    Example
    -------
    >>> sk = Skeleton(["head", "jaw"], [-1, 0], np.tile(np.eye(4), (2, 1, 1)))
    >>> jaw = JawDriver(sk, "jaw", [0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], 0.5)
    >>> np.array_equal(jaw.transforms(0.0, 0.0, 0.0), sk.rest_world())
    True
    """

    def __init__(
        self,
        skeleton: Skeleton,
        joint: str,
        pivot,
        hinge_axis,
        up_axis,
        forward_axis,
        open_gain: float,
        side_gain: float = 0.0,
        side_slide: float = 0.0,
        forward_gain: float = 0.0,
    ):
        self.skeleton = skeleton
        self.joint = skeleton.index(joint)
        self.pivot = np.asarray(pivot, dtype=np.float64)
        if self.pivot.shape != (3,) or not np.isfinite(self.pivot).all():
            raise RigError(f"jaw pivot must be a finite 3-vector, got {self.pivot.tolist()}")
        self.hinge_axis = _unit(hinge_axis, "jaw hinge axis")
        self.up_axis = _unit(up_axis, "jaw up axis")
        self.forward_axis = _unit(forward_axis, "jaw forward axis")
        if np.linalg.norm(np.cross(self.hinge_axis, self.up_axis)) < 1e-6:
            raise RigError(f"jaw {joint!r}: hinge axis and up axis are parallel")
        gains = np.array([open_gain, side_gain, side_slide, forward_gain], dtype=np.float64)
        if not np.isfinite(gains).all():
            raise RigError(f"jaw {joint!r}: gains must be finite, got {gains.tolist()}")
        self.open_gain, self.side_gain, self.side_slide, self.forward_gain = map(float, gains)
        self._moves = skeleton.descendants(self.joint)

    def jaw_transform(self, open: float = 0.0, side: float = 0.0, forward: float = 0.0) -> np.ndarray:
        """The (4, 4) skeleton-space motion D applied to the jaw (see class doc)."""
        d = rotation_about(self.hinge_axis, self.pivot, self.open_gain * open)
        d = rotation_about(self.up_axis, self.pivot, self.side_gain * side) @ d
        d[:3, 3] += (
            self.side_slide * side * self.hinge_axis
            + self.forward_gain * forward * self.forward_axis
        )
        return d

    def transforms(self, open: float = 0.0, side: float = 0.0, forward: float = 0.0) -> np.ndarray:
        """Posed world transforms (J, 4, 4) of the whole skeleton.

        Parameters
        ----------
        open, side, forward : float
            Control values; all zero gives the rest pose exactly.

        Returns
        -------
        (J, 4, 4) ndarray
        """
        # Zero controls give D = I exactly (sin 0 = 1 − cos 0 = 0), hence the exact rest.
        world = self.skeleton.rest_world()
        world[self._moves] = self.jaw_transform(open, side, forward) @ world[self._moves]
        return world


def held_jaw_weights(height, depth, components, held, edge_graph, band: float, front: float,
                     spread: float = 0.1) -> np.ndarray:
    """How much each held point (teeth, gums, tongue) follows the jaw: 0 skull, 1 jaw.

    Parts no curve reaches are moved by the jaw alone, and which bone a
    point follows is decided per point. A part lying on one side of the bite
    plane (a tooth, whose tip may reach just past it) moves rigidly with that
    side's bone. A part spanning both jaws (one mesh holding the upper gum,
    the palate and the tongue) is split along its own surface: its points
    within ``front`` of its front-most point and more than ``band`` above
    (below) the plane seed the skull (the jaw), every point goes with the
    seeds nearer to it over the part's edges, and the weight blends smoothly
    over ``band`` either side of the line where the two are equally near.
    Height alone would not do: a soft palate hangs below the bite plane at
    the back, yet belongs to the skull.

    Parameters
    ----------
    height : (N,) float
        Each point's signed height above the bite plane (e.g. the mouth
        frame's y, 0 on the lip seam).
    depth : (N,) float
        Each point's position along the face's forward axis.
    components : (N,) int
        The mesh part of each point.
    held : (N,) bool
        The points to weight; the others get 0.
    edge_graph : (N, N) sparse matrix
        Edge lengths of the mesh (``PolyMesh.edge_graph``).
    band : float
        Half the width of the blend, and of the undecided slab about the
        plane (mesh units, > 0).
    front : float
        How far behind its front a spanning part's seeds may lie (> 0).
    spread : float
        The fraction of a part's points that must lie beyond the band on
        each side for it to be split.

    Returns
    -------
    (N,) float in [0, 1]

    Example
    -------
    A vertical strip of points 0.1 apart, one part, crossing the plane:

    >>> import scipy.sparse as sp
    >>> h = np.linspace(-1.0, 1.0, 21)
    >>> G = sp.diags([np.full(20, 0.1)], [1], shape=(21, 21))
    >>> w = held_jaw_weights(h, np.zeros(21), np.zeros(21, int), np.ones(21, bool), G + G.T, 0.25, 1.0)
    >>> w[[0, 8, 10, 12, 20]].round(3).tolist()
    [1.0, 0.972, 0.5, 0.028, 0.0]
    """
    h = np.asarray(height, dtype=np.float64)
    z = np.asarray(depth, dtype=np.float64)
    comp = np.asarray(components, dtype=np.int64)
    held = np.asarray(held, dtype=bool)
    if not (h.shape == z.shape == comp.shape == held.shape) or h.ndim != 1:
        raise RigError(f"held_jaw_weights: height, depth, components and held must be (N,) alike, got "
                       f"{h.shape}, {z.shape}, {comp.shape}, {held.shape}")
    for what, v in (("height", h), ("depth", z)):
        bad = held & ~np.isfinite(v)
        if bad.any():
            raise RigError(f"held_jaw_weights: {what} of point {int(np.flatnonzero(bad)[0])} is not finite")
    if not (band > 0 and front > 0):
        raise RigError(f"held_jaw_weights: band and front must be positive, got {band!r}, {front!r}")
    from scipy.sparse.csgraph import dijkstra
    n = int(comp.max()) + 1 if len(comp) else 0
    count = lambda mask: np.bincount(comp, weights=(held & mask).astype(float), minlength=n)  # noqa: E731
    size = np.maximum(count(np.ones_like(held)), 1.0)
    split = (count(h < -band) > spread * size) & (count(h > band) > spread * size)
    w = (count(h < 0) > 0.5 * size)[comp].astype(float)
    G = sp.csr_matrix(edge_graph)
    for c in np.flatnonzero(split):
        ids = np.flatnonzero(held & (comp == c))
        sub = G[ids][:, ids]
        near = z[ids] > z[ids].max() - front
        up, lo = np.flatnonzero(near & (h[ids] > band)), np.flatnonzero(near & (h[ids] < -band))
        if len(up) == 0 or len(lo) == 0:
            # No clear upper and lower front: fall back to the side of the plane.
            t = np.clip(0.5 - 0.5 * h[ids] / band, 0.0, 1.0)
        else:
            d_up = dijkstra(sub, indices=up, min_only=True)
            d_lo = dijkstra(sub, indices=lo, min_only=True)
            # A piece of the part that neither seed set reaches keeps its side of the plane.
            lost = ~np.isfinite(d_up) & ~np.isfinite(d_lo)
            f = np.where(lost, -h[ids], 0.5 * (np.nan_to_num(d_up, posinf=1e300) - np.nan_to_num(d_lo, posinf=1e300)))
            t = np.clip(0.5 + 0.5 * f / band, 0.0, 1.0)
        w[ids] = t * t * (3.0 - 2.0 * t)
    return np.where(held, w, 0.0)


# ---------------------------------------------------------------------------
# graph nodes


def _skeleton_to_json(skeleton: Skeleton, arrays: dict[str, np.ndarray]) -> dict:
    arrays["rest_local"] = skeleton.rest_local
    return {"names": list(skeleton.names), "parents": [int(p) for p in skeleton.parents],
            "rest_local": {"$array": "rest_local"}}


def _skeleton_from_json(data: dict, arrays: Mapping[str, np.ndarray]) -> Skeleton:
    return Skeleton(data["names"], data["parents"], arrays[data["rest_local"]["$array"]])


@register_node
class JawNode(Node):
    """Graph node: jaw controls → posed world transforms of a skeleton.

    Inputs ``open``, ``side``, ``forward`` (float, default 0); output
    ``transforms`` ((J, 4, 4) world, see :meth:`JawDriver.transforms`).

    Parameters
    ----------
    driver : JawDriver
        The jaw; saved with its skeleton (the rest transforms go into the
        ``arrays`` sidecar).

    Example
    -------
    >>> sk = Skeleton(["head", "jaw"], [-1, 0], np.tile(np.eye(4), (2, 1, 1)))
    >>> node = JawNode(JawDriver(sk, "jaw", [0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], 0.5))
    >>> node.compute(open=0.0, side=0.0, forward=0.0)["transforms"].shape
    (2, 4, 4)
    """

    inputs = {"open": Port("float", 0.0), "side": Port("float", 0.0), "forward": Port("float", 0.0)}
    outputs = {"transforms": Port("transforms")}

    def __init__(self, driver: JawDriver):
        super().__init__()
        self.driver = driver

    def compute(self, open: float, side: float, forward: float) -> dict:
        """Posed world transforms for the three controls."""
        return {"transforms": self.driver.transforms(open, side, forward)}

    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        """The skeleton and the driver's joint, pivot, axes and gains."""
        d = self.driver
        return {
            "skeleton": _skeleton_to_json(d.skeleton, arrays),
            "joint": d.skeleton.names[d.joint],
            **{k: getattr(d, k).tolist() for k in ("pivot", "hinge_axis", "up_axis", "forward_axis")},
            **{k: getattr(d, k) for k in ("open_gain", "side_gain", "side_slide", "forward_gain")},
        }

    @classmethod
    def from_json(cls, data: dict, arrays: Mapping[str, np.ndarray], context=None) -> JawNode:
        """Rebuild from :meth:`to_json` (``context`` is unused)."""
        with loading(cls.type_name):
            skeleton = _skeleton_from_json(data["skeleton"], arrays)
            keys = ("joint", "pivot", "hinge_axis", "up_axis", "forward_axis",
                    "open_gain", "side_gain", "side_slide", "forward_gain")
            return cls(JawDriver(skeleton, **{k: data[k] for k in keys}))


@register_node
class SkinNode(Node):
    """Graph node: posed world transforms → skinned points.

    Input ``transforms`` ((J, 4, 4) world, required); output ``points``
    ((N, 3), see :meth:`LinearBlendSkin.deform`).

    Parameters
    ----------
    skin : LinearBlendSkin
        The bound mesh; saved whole (rest points, CSR weights, skeleton) in
        the ``arrays`` sidecar.

    Example
    -------
    >>> sk = Skeleton(["root"], [-1], np.eye(4)[None])
    >>> node = SkinNode(LinearBlendSkin([[1.0, 0, 0]], SkinWeights.from_dense([[1.0]]), sk))
    >>> node.compute(transforms=translation([0, 1, 0])[None])["points"]
    array([[1., 1., 0.]])
    """

    inputs = {"transforms": Port("transforms")}
    outputs = {"points": Port("points")}

    def __init__(self, skin: LinearBlendSkin):
        super().__init__()
        self.skin = skin

    def compute(self, transforms: np.ndarray) -> dict:
        """Skinned points for the posed transforms."""
        return {"points": self.skin.deform(transforms)}

    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        """Rest points, weights (CSR arrays) and skeleton."""
        w = self.skin.weights.matrix
        arrays.update(points_rest=self.skin.points_rest, weights_data=w.data,
                      weights_indices=w.indices, weights_indptr=w.indptr)
        return {
            "skeleton": _skeleton_to_json(self.skin.skeleton, arrays),
            "points_rest": {"$array": "points_rest"},
            "weights": {"shape": list(w.shape), "data": {"$array": "weights_data"},
                        "indices": {"$array": "weights_indices"},
                        "indptr": {"$array": "weights_indptr"}},
        }

    @classmethod
    def from_json(cls, data: dict, arrays: Mapping[str, np.ndarray], context=None) -> SkinNode:
        """Rebuild from :meth:`to_json` (``context`` is unused)."""
        with loading(cls.type_name):
            skeleton = _skeleton_from_json(data["skeleton"], arrays)
            wd = data["weights"]
            csr = (arrays[wd[k]["$array"]] for k in ("data", "indices", "indptr"))
            try:
                matrix = sp.csr_matrix(tuple(csr), shape=tuple(wd["shape"]))
            except ValueError as e:
                raise FormatError(f"node type {cls.type_name}: invalid saved weights: {e}") from e
            weights = SkinWeights(matrix)
            points = arrays[data["points_rest"]["$array"]]
            return cls(LinearBlendSkin(points, weights, skeleton))


# ---------------------------------------------------------------------------
# USD export


def _to_usd_matrices(m: np.ndarray):
    """Column-vector (K, 4, 4) → ``VtMatrix4dArray`` (row vectors: transpose)."""
    from pxr import Vt

    return Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(np.transpose(m, (0, 2, 1))))


def write_usdskel(
    path,
    points_rest,
    face_counts,
    face_indices,
    weights: SkinWeights,
    skeleton: Skeleton,
    posed_world_per_frame: Sequence[np.ndarray],
    fps: float = 24,
    meters_per_unit: float = 0.01,
) -> Path:
    """Write a skinned mesh and its animation as a UsdSkel stage.

    Layout: ``/Root`` (``SkelRoot``) holds ``Skeleton`` (joint paths such as
    ``"root/jaw"``, ``bindTransforms`` = rest world, ``restTransforms`` = rest
    local), ``Animation`` (``SkelAnimation``: per-joint *local* translations,
    rotations and scales time-sampled at frames 0, 1, …, bound through
    ``skel:animationSource``) and ``Mesh`` (rest points; ``UsdSkel.BindingAPI``
    with ``primvars:skel:jointIndices``/``jointWeights`` of element size k,
    identity ``skel:geomBindTransform``, ``skel:skeleton``). Stage ``upAxis``
    is Y. Matrices are transposed to USD's row-vector convention; rotations
    are stored as ``quatf`` and points as ``float3``, as UsdSkel requires.

    The file is written to a temporary file beside ``path`` (same extension)
    and moved into place only once complete.

    Parameters
    ----------
    path : str or Path
        Output ``.usda``, ``.usdc`` or ``.usd`` file.
    points_rest : (N, 3) array_like of float
    face_counts, face_indices : array_like of int
        Mesh faces in USD layout.
    weights : SkinWeights
    skeleton : Skeleton
    posed_world_per_frame : list of (J, 4, 4) array_like
        Posed world transforms per frame.
    fps : float, default 24
        ``timeCodesPerSecond`` and ``framesPerSecond``.
    meters_per_unit : float, default 0.01
        The stage's ``metersPerUnit`` (0.01: the points are in centimetres).

    Returns
    -------
    Path
        ``path``.

    Example
    -------
    >>> sk = Skeleton(["root"], [-1], np.eye(4)[None])
    >>> tri = [[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]
    >>> w = SkinWeights.from_dense(np.ones((3, 1)))
    >>> write_usdskel("tri.usda", tri, [3], [0, 1, 2], w, sk, [sk.rest_world()])  # doctest: +SKIP
    PosixPath('tri.usda')
    """
    from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

    path = Path(path)
    if path.suffix not in (".usda", ".usdc", ".usd"):
        raise RigError(f"{path}: USD output must end in .usda, .usdc or .usd")
    p = _as_points(points_rest)
    _check_counts(p, weights, skeleton.n_joints)
    counts = np.asarray(face_counts, dtype=np.int32)
    corners = np.asarray(face_indices, dtype=np.int32)
    if counts.ndim != 1 or corners.ndim != 1 or int(counts.sum()) != len(corners):
        raise RigError(
            f"face_counts sum to {int(counts.sum())} but there are {len(corners)} face_indices"
        )
    if len(corners) and (corners.min() < 0 or corners.max() >= len(p)):
        raise RigError(f"face_indices name points outside [0, {len(p)})")
    if len(posed_world_per_frame) == 0:
        raise RigError("posed_world_per_frame is empty: nothing to animate")
    frames = [
        _as_transforms(m, skeleton.n_joints, f"posed_world_per_frame[{f}]")
        for f, m in enumerate(posed_world_per_frame)
    ]

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(len(frames) - 1)

    root = UsdSkel.Root.Define(stage, "/Root")
    stage.SetDefaultPrim(root.GetPrim())

    skel = UsdSkel.Skeleton.Define(stage, "/Root/Skeleton")
    joints = Vt.TokenArray(skeleton.joint_paths())
    skel.CreateJointsAttr(joints)
    skel.CreateBindTransformsAttr(_to_usd_matrices(skeleton.rest_world()))
    skel.CreateRestTransformsAttr(_to_usd_matrices(skeleton.rest_local))

    anim = UsdSkel.Animation.Define(stage, "/Root/Animation")
    anim.CreateJointsAttr(joints)
    t_attr = anim.CreateTranslationsAttr()
    r_attr = anim.CreateRotationsAttr()
    s_attr = anim.CreateScalesAttr()
    for f, world in enumerate(frames):
        t, r, s = UsdSkel.DecomposeTransforms(_to_usd_matrices(skeleton.local(world)))
        t_attr.Set(t, Usd.TimeCode(f))
        r_attr.Set(r, Usd.TimeCode(f))
        s_attr.Set(s, Usd.TimeCode(f))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
        [anim.GetPath()]
    )

    mesh = UsdGeom.Mesh.Define(stage, "/Root/Mesh")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(corners))
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*p.min(axis=0)), Gf.Vec3f(*p.max(axis=0))]))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    idx, wts = weights.to_influences()
    k = idx.shape[1]
    binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(idx.ravel()))
    binding.CreateJointWeightsPrimvar(False, k).Set(
        Vt.FloatArray.FromNumpy(wts.ravel().astype(np.float32))
    )
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])

    with atomic_path(path) as tmp:
        if not stage.GetRootLayer().Export(str(tmp)):
            raise RigError(f"{path}: USD could not write the stage")
    return path
