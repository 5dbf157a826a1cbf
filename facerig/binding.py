"""The binding of a curvenet to its mesh: samples, S, B, L, κ and one factorization.

Both the parametrization and the Profile Mover solve
``(L + κBᵀB) X = κBᵀ R`` for right-hand sides R given at the samples; the
binding builds that matrix once and factorizes it once.

Mesh components that no sample reaches would make the matrix singular. Their
rows and columns are replaced by the identity, so they take whatever *fill*
value the caller gives (0 for weights, the rest position for deformation):
held explicitly, never regularised into an invented answer.

A binding follows its net: after a structural edit (a point added, inserted,
moved or removed, a curve added), the next use re-rasterizes, re-projects and
refactorizes numerically, reusing what the net does not change: the
Laplacian and its face blocks, the AABB trees, and the symbolic analysis of
``L + κBᵀB`` (its pattern is L's, whatever the net: a sample's row of B
couples corners of one face, which L already couples; held rows keep their
entries as explicit zeros).
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp

from .closest import SurfaceLocator, SurfacePoints
from .curvenet import Curvenet
from .errors import CurvenetError
from .laplacian import assemble_laplacian, face_blocks, laplacian_pattern
from .mesh import PolyMesh
from .raster import Raster, curve_key, rasterize
from .solver import SparseCholesky, SymbolicCholesky, pardiso_available


_FIELDS = ("face", "vertices", "weights", "positions", "distance")
_PAIRS = np.array([(a, b) for a in range(3) for b in range(3)]).T   # corner pairs of a sample


class Binding:
    """A curvenet bound to a mesh, ready to solve.

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh.
    curvenet : Curvenet
        A net on that mesh.
    kappa : float, optional
        Stiffness of the sample constraints; ``100 × mean edge length`` by default.
    density : float
        Rasterization density (samples per mean edge length).
    ordering : {"metis", "mindegree"}
        Fill-reducing ordering of the symbolic analysis.

    Attributes
    ----------
    raster : Raster
        Samples and the stencil S.
    B : (M, N) csr_matrix
        Barycentrics of each sample's closest surface point.
    face_blocks : list
        The per-face stiffness blocks L is the sum of (see
        :func:`facerig.laplacian.face_blocks`); the Profile Mover reuses them.
    L : (N, N) csr_matrix
        The polygonal Laplacian.
    kappa : float
    unreached : list of int
        Mesh components that no sample reaches.
    held : (N,) bool
        Points of unreached components (they take the fill value).
    factor : SparseCholesky
        The numeric factorization of ``L + κBᵀB`` (identity on held points),
        cholespy's: its solves are the fastest (a pose makes a dozen).
    symbolic : SymbolicCholesky or None
        The one symbolic analysis of the pattern (PARDISO), made at the first
        structural edit; each edit then refactorizes numerically on it and
        the maps re-solve on that factor. None where MKL's PARDISO is
        unavailable: cholespy then analyses on every factorization.
    revision : int
        Bumped each time the binding follows a structural edit of its net;
        objects built from an earlier revision (a Profile Mover) are stale.

    Examples
    --------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> net = Curvenet(m); ids = [net.add_point(vertex=i) for i in (0, 2)]
    >>> _ = net.add_curve(ids)
    >>> b = Binding(m, net)
    >>> b.solve(np.ones((b.raster.n_samples, 1))).round(9).ravel().tolist()
    [1.0, 1.0, 1.0, 1.0]
    """

    def __init__(self, mesh: PolyMesh, curvenet: Curvenet, kappa: float | None = None,
                 density: float = 5.0, ordering: str = "mindegree"):
        if curvenet.mesh is not mesh and curvenet.mesh.n_points != mesh.n_points:
            raise CurvenetError("the curvenet belongs to a mesh with a different number of points")
        self.mesh = mesh
        self.curvenet = curvenet
        _warn_defects(mesh)
        self.density = float(density)
        self.kappa = float(100.0 * mesh.mean_edge_length() if kappa is None else kappa)
        # Bounded: at 1e-300 the matrix is singular in floating point.
        if not (np.isfinite(self.kappa) and 1e-9 <= self.kappa <= 1e15):
            raise CurvenetError(f"kappa must be a number in [1e-09, 1e+15], got {kappa!r}")
        if not curvenet.curves:
            raise CurvenetError("the curvenet has no curves to rasterize")
        n = mesh.n_points
        # Once per mesh: the Laplacian, its pattern, and that pattern's symbolic analysis.
        self.face_blocks = face_blocks(mesh)
        pattern = laplacian_pattern(self.face_blocks, n)
        self.L = assemble_laplacian(self.face_blocks, n, pattern)
        U = sp.triu(self.L, format="csr")
        U.sort_indices()
        self._upper_rows = np.repeat(np.arange(n), np.diff(U.indptr))
        self._upper_cols = U.indices.astype(np.int64)
        self._L_upper = U.data
        self._upper = U
        self._ordering = ordering
        self._symbolic: SymbolicCholesky | None = None
        self._use_pardiso = pardiso_available()
        self._locators: dict[tuple, SurfaceLocator] = {}
        self._samples: dict = {}        # per-curve rasterization, reused across edits
        self._projections: dict = {}    # per-curve closest points, reused across edits
        self.revision = 0
        self._bind(edit=False)

    @staticmethod
    def _structure(U: sp.csr_matrix) -> sp.csr_matrix:
        # The pattern as stored entries, explicit zeros included (a value of 0 keeps its place).
        return sp.csr_matrix((np.ones(U.nnz), U.indices, U.indptr), shape=U.shape)

    @property
    def symbolic(self) -> SymbolicCholesky | None:
        """The one symbolic analysis of L's pattern (PARDISO), made on first need; None without MKL."""
        if self._symbolic is None and self._use_pardiso:
            self._symbolic = SymbolicCholesky(self._structure(self._upper), self._ordering)
            # The system's values are laid out in U's order: the analysis must see the same.
            assert np.array_equal(self._symbolic.upper.indices, self._upper.indices)
        return self._symbolic

    def _bind(self, edit: bool = True) -> None:
        """Everything that depends on the net's points and curves: S, B, held, the factor."""
        mesh, net = self.mesh, self.curvenet
        version = net.structure_version
        raster = rasterize(net, self.density, self._samples)
        hit = self._project(mesh, net, raster)
        comps = mesh.components
        reached = np.zeros(mesh.n_components, dtype=bool)
        reached[comps[hit.vertices.ravel()]] = True
        held = ~reached[comps]
        self._raster, self._surface, self._B = raster, hit, hit.matrix(mesh.n_points)
        self._unreached = np.flatnonzero(~reached).tolist()
        self._held = held
        values = self._system_values(hit, held)
        self._values = values
        self._A = self._full(values)
        # One factorization per bind, made where it is first needed. A pose solves on it a dozen
        # times (the Profile Mover's frames), and cholespy's solves are 2-4x faster than
        # PARDISO's, so the first bind and anything that posing needs take cholespy's (`factor`).
        # After a structural edit the maps alone (`solve`) refactorize numerically on PARDISO's
        # one analysis; a face rig's mover asks for `factor` first, and then that serves both.
        self._pardiso_factor = None
        self._factor = None if edit and self._use_pardiso else SparseCholesky(self._A)
        # Last: a bind that failed is tried again on next use.
        self.structure_version = version

    def _system_values(self, hit: SurfacePoints, held: np.ndarray) -> np.ndarray:
        """The upper triangle of ``L + κBᵀB`` (identity on held points), on L's pattern."""
        v, w = hit.vertices, hit.weights
        a, b = _PAIRS
        rows, cols = v[:, a].ravel(), v[:, b].ravel()
        ww = (w[:, a] * w[:, b]).ravel()
        keep = rows <= cols
        if self._symbolic is not None:
            slots = self._symbolic.slots(rows[keep], cols[keep])
        else:
            slots = _slots(self._upper, rows[keep], cols[keep])
        values = self._L_upper + self.kappa * np.bincount(slots, weights=ww[keep],
                                                          minlength=len(self._L_upper))
        if held.any():
            r, c = self._upper_rows, self._upper_cols
            values[held[r] | held[c]] = 0.0
            values[held[r] & (r == c)] = 1.0
        return values

    def _full(self, values: np.ndarray) -> sp.csr_matrix:
        # Built from entries, not by adding matrices: sums drop explicit zeros,
        # and the matrix must keep L's whole pattern.
        r, c = self._upper_rows, self._upper_cols
        off = r != c
        A = sp.csr_matrix((np.concatenate([values, values[off]]),
                           (np.concatenate([r, c[off]]), np.concatenate([c, r[off]]))),
                          shape=self._upper.shape)
        A.sort_indices()
        return A

    def _sync(self) -> None:
        if self.curvenet.structure_version != self.structure_version:
            if not self.curvenet.curves:
                raise CurvenetError("the curvenet has no curves left to bind")
            self._bind()
            self.revision += 1

    def update(self) -> "Binding":
        """Follow the net's structural edits now (they are otherwise followed on next use).

        Returns
        -------
        Binding
            ``self``, rebound if the net's points or curves changed.

        Examples
        --------
        >>> from facerig.mesh import PolyMesh
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
        >>> net = Curvenet(m); _ = net.add_curve(net.add_points(vertices=[0, 2]))
        >>> b = Binding(m, net); _ = net.add_curve(net.add_points(vertices=[1, 3]))
        >>> b.update().revision, b.raster.slices[1].start > 0
        (1, True)
        """
        self._sync()
        return self

    raster = property(lambda self: (self._sync(), self._raster)[1],
                      doc="Samples and the stencil S (:class:`facerig.raster.Raster`).")
    surface = property(lambda self: (self._sync(), self._surface)[1],
                       doc="The samples' closest surface points (:class:`SurfacePoints`).")
    B = property(lambda self: (self._sync(), self._B)[1],
                 doc="(M, N) barycentrics of each sample's closest surface point.")
    unreached = property(lambda self: (self._sync(), self._unreached)[1],
                         doc="Mesh components that no sample reaches.")
    held = property(lambda self: (self._sync(), self._held)[1],
                    doc="(N,) bool: points of unreached components.")
    @property
    def factor(self) -> SparseCholesky:
        """The numeric factorization of the system (cholespy), for repeated solves."""
        self._sync()
        if self._factor is None:
            self._factor = SparseCholesky(self._A)
        return self._factor

    @property
    def A(self) -> sp.csr_matrix:
        """The system matrix ``L + κBᵀB`` (identity on held points), both triangles."""
        self._sync()
        return self._A

    def _project(self, mesh: PolyMesh, curvenet: Curvenet, raster: Raster) -> SurfacePoints:
        """Closest points of the samples, each on the parts its curve is rooted on.

        A curve on the skin must not bind to teeth or an eyeball that happen
        to lie closer to some of its samples. Curves an edit left as they
        were keep their projections from the last bind.
        """
        comps = mesh.components
        _, vids, _ = curvenet.bindings()
        X = curvenet.rest_positions
        samples = raster.samples
        face_comp = mesh.face_components
        pieces, todo, keys = {}, {}, []
        for k, c in enumerate(curvenet.curves):
            part = tuple(np.unique(comps[vids[c.points, 0]]).tolist())
            keys.append((curve_key(curvenet, k, X), part))
            if keys[k] in self._projections:
                pieces[k] = self._projections[keys[k]]
            else:
                todo.setdefault(part, []).append(k)
        for part, curves in todo.items():
            rows = np.concatenate([np.arange(raster.slices[k].start, raster.slices[k].stop)
                                   for k in curves])
            if len(part) == 1 and curvenet.mesh is mesh:
                # The net already holds a tree over one part of its own mesh: reuse it.
                loc = curvenet.component_locator(part[0])
            else:
                if part not in self._locators:
                    self._locators[part] = SurfaceLocator(mesh, np.isin(face_comp, part))
                loc = self._locators[part]
            hit = loc.project(samples[rows])
            at = 0
            for k in curves:
                n = raster.slices[k].stop - raster.slices[k].start
                pieces[k] = tuple(getattr(hit, f)[at:at + n] for f in _FIELDS)
                at += n
        self._projections = {keys[k]: pieces[k] for k in pieces}
        return SurfacePoints(*(np.concatenate([pieces[k][i] for k in range(len(pieces))])
                               for i in range(len(_FIELDS))))

    @property
    def S(self) -> sp.csr_matrix:
        """The stencil matrix (samples × control points)."""
        return self.raster.S

    def matches(self, curvenet: Curvenet) -> bool:
        """Whether this binding is of ``curvenet`` (it follows that net's edits)."""
        return curvenet is self.curvenet

    def solve(self, sample_values: np.ndarray, fill=0.0) -> np.ndarray:
        """Spread values given at the samples over the mesh.

        Solves ``(L + κBᵀB) X = κBᵀ R`` with held points set to ``fill``.

        Parameters
        ----------
        sample_values : (M,) or (M, k) array
            One column per quantity.
        fill : float or (N,) / (N, k) array
            Values for points of unreached components (only those rows are read).

        Returns
        -------
        (N,) or (N, k) array
        """
        R = np.asarray(sample_values, dtype=np.float64)
        if R.shape[0] != self.raster.n_samples:
            raise CurvenetError(
                f"expected values at {self.raster.n_samples} samples, got shape {R.shape}")
        rhs = self.kappa * (self.B.T @ R)
        return self.solve_rhs(rhs, fill)

    def solve_rhs(self, rhs: np.ndarray, fill=0.0) -> np.ndarray:
        """Solve with a right-hand side already on the mesh points (held rows set to fill)."""
        rhs = np.array(rhs, dtype=np.float64)
        if self.held.any():
            f = np.asarray(fill, dtype=np.float64)
            rhs[self.held] = f[self.held] if f.ndim and f.shape[0] == self.mesh.n_points else f
        if self._factor is not None or self.symbolic is None:
            return self.factor.solve(rhs)
        if self._pardiso_factor is None:
            self._pardiso_factor = self.symbolic.factorize(self._values)
        return self._pardiso_factor.solve(rhs)


def _slots(U: sp.csr_matrix, rows, cols) -> np.ndarray:
    """Positions in ``U.data`` (sorted CSR, upper triangle) of entries (rows ≤ cols)."""
    n = U.shape[0]
    keys = np.repeat(np.arange(n, dtype=np.int64), np.diff(U.indptr)) * n + U.indices
    key = np.asarray(rows, dtype=np.int64) * n + cols
    s = np.searchsorted(keys, key)
    bad = (s >= len(keys)) | (keys[np.minimum(s, len(keys) - 1)] != key)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise CurvenetError(f"entry ({int(rows[k])}, {int(cols[k])}) of BᵀB lies outside L's pattern")
    return s


def _warn_defects(mesh: PolyMesh) -> None:
    # The solve still works on such meshes (the Laplacian ignores
    # orientation), but normals, and so the Profile Mover's frames, flip
    # across these edges: say so rather than let the pose surprise.
    defects = mesh.edge_defects()
    for kind, what in (("non_manifold", "are shared by more than two faces"),
                       ("misoriented", "join faces of opposite orientation (flipped faces)")):
        e = defects[kind]
        if len(e):
            warnings.warn(f"{len(e)} mesh edge(s) {what}, e.g. between points "
                          f"{e[0, 0]} and {e[0, 1]}; normals there are unreliable",
                          stacklevel=3)
