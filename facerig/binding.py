"""The binding of a curvenet to its mesh: samples, S, B, L, κ and one factorization.

Both the parametrization and the Profile Mover solve
``(L + κBᵀB) X = κBᵀ R`` for right-hand sides R given at the samples; the
binding builds that matrix once and factorizes it once.

Mesh components that no sample reaches would make the matrix singular. Their
rows and columns are replaced by the identity, so they take whatever *fill*
value the caller gives (0 for weights, the rest position for deformation):
held explicitly, never regularised into an invented answer.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp

from .closest import SurfaceLocator, SurfacePoints
from .curvenet import Curvenet
from .errors import CurvenetError
from .laplacian import assemble_laplacian, face_blocks
from .mesh import PolyMesh
from .raster import Raster, rasterize
from .solver import SparseCholesky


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
        The one factorization of ``L + κBᵀB`` (identity on held points).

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
                 density: float = 5.0):
        if curvenet.mesh is not mesh and curvenet.mesh.n_points != mesh.n_points:
            raise CurvenetError("the curvenet belongs to a mesh with a different number of points")
        self.mesh = mesh
        self.curvenet = curvenet
        _warn_defects(mesh)
        self.structure_version = curvenet.structure_version
        self.density = float(density)
        self.kappa = float(100.0 * mesh.mean_edge_length() if kappa is None else kappa)
        # Bounded: at 1e-300 the matrix is singular in floating point.
        if not (np.isfinite(self.kappa) and 1e-9 <= self.kappa <= 1e15):
            raise CurvenetError(f"kappa must be a number in [1e-09, 1e+15], got {kappa!r}")
        self.raster: Raster = rasterize(curvenet, density)
        hit = self._project(mesh, curvenet)
        self.surface = hit
        self.B = hit.matrix(mesh.n_points)
        self.face_blocks = face_blocks(mesh)
        self.L = assemble_laplacian(self.face_blocks, mesh.n_points)
        comps = mesh.components
        reached = np.zeros(mesh.n_components, dtype=bool)
        reached[comps[hit.vertices.ravel()]] = True
        self.unreached = np.flatnonzero(~reached).tolist()
        self.held = ~reached[comps]
        A = (self.L + self.kappa * (self.B.T @ self.B)).tocsr()
        if self.held.any():
            keep = sp.diags((~self.held).astype(float))
            A = (keep @ A @ keep + sp.diags(self.held.astype(float))).tocsr()
        self.A = A
        self.factor = SparseCholesky(A)

    def _project(self, mesh: PolyMesh, curvenet: Curvenet) -> SurfacePoints:
        """Closest points of the samples, each on the parts its curve is rooted on.

        A curve on the skin must not bind to teeth or an eyeball that happen
        to lie closer to some of its samples.
        """
        comps = mesh.components
        _, vids, _ = curvenet.bindings()
        samples = self.raster.samples
        groups: dict[tuple, list[int]] = {}
        for k, c in enumerate(curvenet.curves):
            groups.setdefault(tuple(np.unique(comps[vids[c.points, 0]]).tolist()), []).append(k)
        face_comp = mesh.face_components
        parts = []
        for key, curves in groups.items():
            rows = np.flatnonzero(np.isin(self.raster.curve, curves))
            # The net already holds a tree over one part of its own mesh: reuse it.
            loc = (curvenet.component_locator(key[0]) if len(key) == 1 and curvenet.mesh is mesh
                   else SurfaceLocator(mesh, np.isin(face_comp, key)))
            parts.append((rows, loc.project(samples[rows])))
        order = np.concatenate([r for r, _ in parts])
        inv = np.empty_like(order)
        inv[order] = np.arange(len(order))
        cat = lambda f: np.concatenate([getattr(h, f) for _, h in parts])[inv]  # noqa: E731
        return SurfacePoints(cat("face"), cat("vertices"), cat("weights"), cat("positions"),
                             cat("distance"))

    @property
    def S(self) -> sp.csr_matrix:
        """The stencil matrix (samples × control points)."""
        return self.raster.S

    def matches(self, curvenet: Curvenet) -> bool:
        """Whether this binding was built for ``curvenet`` as its points and curves are now."""
        return curvenet is self.curvenet and curvenet.structure_version == self.structure_version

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
        return self.factor.solve(rhs)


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
