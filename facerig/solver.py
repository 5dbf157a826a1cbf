"""Sparse Cholesky factorizations, the symbolic analysis done once per sparsity pattern.

The parametrization and the Profile Mover solve ``(L + κBᵀB) X = R`` for many
right-hand sides with one matrix. Its sparsity pattern is the mesh's (every
pair of corners of a polygon, and the diagonal) whatever the curvenet is, so a
structural edit of the net changes only the matrix's values: the
fill-reducing ordering and the elimination tree (the *symbolic analysis*) are
computed once, and an edit redoes only the numeric factorization.

Two back ends:

- :class:`SparseCholesky` runs CHOLMOD through ``cholespy``, which analyses
  and factorizes in one call. Its solves are the fastest (2-4x PARDISO's for a
  Profile Mover frame on the ICT head), so a binding's first factorization,
  and every factor a pose solves on, is this one.
- :class:`SymbolicCholesky` runs Intel MKL's PARDISO (shipped as pip wheels,
  ``mkl`` via ``pypardiso``), whose phases separate analysis (11), numeric
  factorization (22) and solve (33): after a structural edit, a binding
  refactorizes the maps' system on its one analysis (where MKL loads).

Every numeric factorization, by either back end, is counted in
``SparseCholesky.factorizations``; the analyses of one pattern are counted on
its :class:`SymbolicCholesky` (``analyses``).
"""

from __future__ import annotations

import ctypes
import os

import numpy as np
import scipy.sparse as sp
from cholespy import CholeskySolverD, MatrixType

from .errors import FacerigError

#: PARDISO's fill-reducing orderings (iparm[1]): minimum degree, METIS nested dissection.
ORDERINGS = {"mindegree": 0, "metis": 2}


class SparseCholesky:
    """A sparse symmetric positive-definite matrix, factorized once (CHOLMOD via cholespy).

    Parameters
    ----------
    A : scipy.sparse matrix
        Symmetric positive definite, N×N.

    Attributes
    ----------
    factorizations : int
        Class-wide count of numeric factorizations performed (by this class
        and by :class:`SymbolicCholesky`), so callers and tests can check
        that an edit did not refactorize.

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
        b = _check_rhs(rhs, self.n)
        if b.ndim == 2 and b.shape[1] == 0:
            return b.copy()
        x = np.empty_like(b)
        self._solver.solve(b, x)
        return x


def _check_rhs(rhs, n: int) -> np.ndarray:
    b = np.ascontiguousarray(rhs, dtype=np.float64)
    if b.shape[0] != n or b.ndim not in (1, 2):
        raise FacerigError(f"right-hand side must have {n} rows, got shape {b.shape}")
    return b


# -- PARDISO ------------------------------------------------------------------

_MKL = None
_MKL_DOMAIN_PARDISO = 4
_MKL_THREADING_SEQUENTIAL = 1


def _aligned(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 copy of ``a`` starting on a 64-byte boundary."""
    a = np.asarray(a, dtype=np.float64)
    buf = np.empty(a.size + 8, dtype=np.float64)
    start = (-buf.ctypes.data % 64) // 8
    out = buf[start:start + a.size].reshape(a.shape)
    out[...] = a
    return out


def _mkl():
    """MKL's runtime library, set up for PARDISO (None if it does not load here)."""
    global _MKL
    if _MKL is None:
        try:
            lib = _load_mkl_rt()
            P, i32 = ctypes.POINTER, ctypes.c_int32
            lib.pardiso.argtypes = [P(ctypes.c_int64), P(i32), P(i32), P(i32), P(i32), P(i32),
                                    ctypes.c_void_p, P(i32), P(i32), P(i32), P(i32), P(i32), P(i32),
                                    ctypes.c_void_p, ctypes.c_void_p, P(i32)]
            lib.pardiso.restype = None
            # Bit-identical results from run to run: one thread, and every array
            # handed to PARDISO 64-byte aligned (``_aligned``), since MKL's
            # loops take alignment-dependent paths. MKL's own reproducibility
            # modes (MKL_CBWR_Set, AUTO or STRICT) made solves 4-15x slower
            # (measured on ICT), so they are not used.
            # One thread unless MKL_NUM_THREADS says otherwise: measured on a
            # shared two-core machine, two PARDISO threads were 2-4x slower than
            # one whenever other work held a core (threads spin on each other).
            threads = int(os.environ.get("MKL_NUM_THREADS", "1") or 1)
            if threads == 1:
                # MKL otherwise picks its threading layer from the runtimes already
                # loaded (pymeshlab brings libgomp and TBB), and PARDISO's results
                # then differ in the last bits with the import order.
                lib.MKL_Set_Threading_Layer(ctypes.c_int(_MKL_THREADING_SEQUENTIAL))
            lib.MKL_Domain_Set_Num_Threads(ctypes.c_int(threads), ctypes.c_int(_MKL_DOMAIN_PARDISO))
            _MKL = lib
        except Exception:  # no MKL wheel for this platform: the cholespy fallback is used
            _MKL = False
    return _MKL or None


def _load_mkl_rt():
    # The mkl wheel puts mkl_rt in the environment's lib/; look there first
    # (pypardiso's own search runs ldconfig and globs the whole tree: ~1 s).
    import glob
    import sys
    for path in sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len):
        try:
            return ctypes.CDLL(path)
        except OSError:
            pass
    from pypardiso.pardiso_wrapper import PyPardisoSolver
    return PyPardisoSolver().libmkl


def pardiso_available() -> bool:
    """Whether MKL's PARDISO is used here (else a binding falls back to cholespy).

    ``FACERIG_SOLVER=cholespy`` in the environment chooses cholespy anyway.
    """
    return _mkl() is not None and os.environ.get("FACERIG_SOLVER", "") != "cholespy"


class SymbolicCholesky:
    """The symbolic analysis of one sparsity pattern, and numeric factorizations on it.

    Parameters
    ----------
    pattern : scipy.sparse matrix
        Symmetric N×N; its stored entries (explicit zeros included) are the
        pattern. Every diagonal entry must be stored.
    ordering : {"metis", "mindegree"}
        Fill-reducing ordering (METIS nested dissection or minimum degree).

    Attributes
    ----------
    n : int
    upper : (N, N) csr_matrix
        The upper triangle of the pattern; :meth:`factorize` takes values in
        its ``data`` order (see :meth:`slots`).
    analyses : int
        How many times the symbolic analysis ran (1, at construction).
    factorizations : int
        Numeric factorizations on this pattern.
    fill : int
        Nonzeros of the Cholesky factor.

    Examples
    --------
    >>> A = sp.csr_matrix([[4.0, 1.0], [1.0, 3.0]])
    >>> s = SymbolicCholesky(A)
    >>> f = s.factorize(s.values(A))
    >>> (A @ f.solve(np.array([1.0, 2.0]))).round(12).tolist()
    [1.0, 2.0]
    >>> s.analyses, s.factorizations
    (1, 1)
    """

    def __init__(self, pattern: sp.spmatrix, ordering: str = "metis"):
        lib = _mkl()
        if lib is None:
            raise FacerigError("MKL's PARDISO is not available here (install pypardiso)")
        if ordering not in ORDERINGS:
            raise FacerigError(f"ordering must be one of {sorted(ORDERINGS)}, got {ordering!r}")
        P = sp.csr_matrix(pattern)
        n = P.shape[0]
        if P.shape != (n, n):
            raise FacerigError(f"matrix must be square, got {P.shape}")
        # Most callers pass the upper triangle already (sorted, no duplicates): keep it as is.
        U = P if _is_sorted_upper(P) else sp.triu(P, format="csr")
        U.sum_duplicates()
        U.sort_indices()
        rows = np.repeat(np.arange(n), np.diff(U.indptr))
        diag = np.zeros(n, dtype=bool)
        diag[rows[U.indices == rows]] = True
        if not diag.all():
            raise FacerigError(f"the pattern lacks diagonal entry {int(np.flatnonzero(~diag)[0])}")
        self.n = n
        self.upper = U
        self._keys = rows.astype(np.int64) * n + U.indices
        self._ia = U.indptr.astype(np.int32)
        self._ja = U.indices.astype(np.int32)
        self._a = _aligned(np.ones(U.nnz))
        self._lib = lib
        self._pt = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        ip = self._iparm
        ip[0] = 1                    # iparm given (not PARDISO's defaults)
        ip[1] = ORDERINGS[ordering]
        ip[9] = 13                   # pivot perturbation 1e-13 (unused by SPD factorizations)
        ip[17] = -1                  # report the factor's nonzeros
        ip[34] = 1                   # zero-based indices
        self._perm = np.zeros(n, dtype=np.int32)
        self.ordering = ordering
        self.analyses = 0
        self.factorizations = 0
        self._current = None
        self._call(11)
        self.analyses += 1
        self.fill = int(ip[17])

    def slots(self, rows, cols) -> np.ndarray:
        """Positions in ``upper.data`` of entries (rows, cols), either triangle.

        Raises
        ------
        FacerigError
            If an entry lies outside the pattern (naming it).
        """
        r, c = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
        lo, hi = np.minimum(r, c), np.maximum(r, c)
        key = lo * self.n + hi
        s = np.searchsorted(self._keys, key)
        bad = (s >= len(self._keys)) | (self._keys[np.minimum(s, len(self._keys) - 1)] != key)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise FacerigError(f"entry ({int(r[k])}, {int(c[k])}) lies outside the analysed pattern")
        return s

    def values(self, A: sp.spmatrix) -> np.ndarray:
        """The upper-triangle values of a matrix of this pattern, in ``upper.data`` order."""
        U = sp.triu(sp.csr_matrix(A), format="coo")
        out = np.zeros(self.upper.nnz)
        np.add.at(out, self.slots(U.row, U.col), U.data)
        return out

    def factorize(self, values: np.ndarray) -> "PardisoFactor":
        """Numeric factorization for new values on the analysed pattern.

        Parameters
        ----------
        values : (nnz,) array
            The upper triangle's values in ``upper.data`` order.

        Returns
        -------
        PardisoFactor
            Valid until the next :meth:`factorize` of this analysis (PARDISO
            keeps one numeric factor per analysis); solving with an older one
            raises.

        Raises
        ------
        FacerigError
            If the values are not finite or the matrix is not positive definite.
        """
        a = np.ascontiguousarray(values, dtype=np.float64)
        if a.shape != (self.upper.nnz,):
            raise FacerigError(f"expected {self.upper.nnz} values, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise FacerigError("matrix has non-finite entries")
        self._a = _aligned(a)
        try:
            self._call(22)
        except FacerigError as e:
            self._current = None
            raise FacerigError(f"numeric factorization failed: {e}") from None
        self.factorizations += 1
        SparseCholesky.factorizations += 1
        self._current = PardisoFactor(self, self.factorizations)
        return self._current

    def _call(self, phase: int, b=None, x=None, nrhs: int = 1) -> None:
        P, i32 = ctypes.POINTER, ctypes.c_int32
        err = i32(0)
        self._lib.pardiso(
            self._pt.ctypes.data_as(P(ctypes.c_int64)), ctypes.byref(i32(1)), ctypes.byref(i32(1)),
            ctypes.byref(i32(2)), ctypes.byref(i32(phase)), ctypes.byref(i32(self.n)),
            self._a.ctypes.data, self._ia.ctypes.data_as(P(i32)), self._ja.ctypes.data_as(P(i32)),
            self._perm.ctypes.data_as(P(i32)), ctypes.byref(i32(nrhs)),
            self._iparm.ctypes.data_as(P(i32)), ctypes.byref(i32(0)),
            None if b is None else b.ctypes.data, None if x is None else x.ctypes.data,
            ctypes.byref(err))
        if err.value:
            why = {-4: "zero pivot", -2: "not enough memory", -3: "reordering problem"}
            raise FacerigError(f"PARDISO phase {phase} error {err.value} "
                               f"({why.get(err.value, 'see the MKL PARDISO documentation')})")

    def __del__(self):
        try:
            if self._pt.any():
                self._call(-1)
        except Exception:
            pass


def _is_sorted_upper(P: sp.csr_matrix) -> bool:
    rows = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
    return bool(P.has_canonical_format and (P.indices >= rows).all())


class PardisoFactor:
    """One numeric factorization of a :class:`SymbolicCholesky` pattern; solves with it."""

    def __init__(self, symbolic: SymbolicCholesky, number: int):
        self.symbolic = symbolic
        self.number = number
        self.n = symbolic.n

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A X = rhs`` for one (N,) or many (N, k) right-hand sides.

        Parameters
        ----------
        rhs : (N,) or (N, k) array

        Returns
        -------
        ndarray of the shape of ``rhs``
        """
        s = self.symbolic
        if s._current is not self:
            raise FacerigError("this factorization was replaced by a later one of the same analysis")
        b = _check_rhs(rhs, self.n)
        if b.ndim == 2 and b.shape[1] == 0:
            return b.copy()
        B = b.reshape(self.n, -1)
        X = np.empty_like(B)
        # One right-hand side per call, through aligned buffers (see _mkl):
        # measured on the ICT head, PARDISO's multi-column solve took 4x the
        # time of solving the columns in turn.
        col, out = _aligned(np.zeros(self.n)), _aligned(np.zeros(self.n))
        for j in range(B.shape[1]):
            col[:] = B[:, j]
            s._call(33, col, out, 1)
            X[:, j] = out
        return X.reshape(b.shape)
