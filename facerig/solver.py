"""Sparse Cholesky factorization, done once and reused.

The parametrization and the Profile Mover solve ``(L + κBᵀB) X = R`` for many
right-hand sides with one matrix. ``cholespy`` bundles CHOLMOD in a pip wheel
and gives the fastest repeated solves available from PyPI alone, so it is the
one solver used here.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from cholespy import CholeskySolverD, MatrixType

from .errors import FacerigError


class SparseCholesky:
    """A sparse symmetric positive-definite matrix, factorized once.

    Parameters
    ----------
    A : scipy.sparse matrix
        Symmetric positive definite, N×N.

    Attributes
    ----------
    factorizations : int
        Class-wide count of factorizations performed, so callers and tests
        can check that an edit did not refactorize.

    Examples
    --------
    >>> A = sp.diags([2.0, 3.0]).tocsr()
    >>> SparseCholesky(A).solve(np.array([2.0, 3.0])).round(12).tolist()
    [1.0, 1.0]
    """

    factorizations = 0

    def __init__(self, A: sp.spmatrix):
        A = sp.csr_matrix(A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise FacerigError(f"matrix must be square, got {A.shape}")
        if not np.isfinite(A.data).all():
            raise FacerigError("matrix has non-finite entries")
        A.sort_indices()
        self.n = n
        self._solver = CholeskySolverD(
            n, A.indptr.astype(np.int32), A.indices.astype(np.int32),
            np.ascontiguousarray(A.data, dtype=np.float64), MatrixType.CSR)
        SparseCholesky.factorizations += 1

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A X = rhs`` for one (N,) or many (N, k) right-hand sides.

        Parameters
        ----------
        rhs : (N,) or (N, k) array

        Returns
        -------
        ndarray of the shape of ``rhs``
        """
        b = np.ascontiguousarray(rhs, dtype=np.float64)
        if b.shape[0] != self.n or b.ndim not in (1, 2):
            raise FacerigError(f"right-hand side must have {self.n} rows, got shape {b.shape}")
        if b.ndim == 2 and b.shape[1] == 0:
            return b.copy()
        x = np.empty_like(b)
        self._solver.solve(b, x)
        return x
