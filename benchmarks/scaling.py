"""How parametrization, rig evaluation and memory scale with the number of points.

One size per process, so that the peak RSS (a process-wide high-water mark)
belongs to that size alone::

    python -m benchmarks.scaling --size 25000 --json
    python -m benchmarks.scaling --size ict --json

prints one JSON object: the parametrization (bind + factorize + 4-map solve)
next to its baselines — a naive ``scipy.sparse.linalg.spsolve`` per map on
the same matrix, and the floor (cholespy factorization + solve of the same
matrix and right-hand side) — the bind time broken down, and the face rig's
per-frame ``rig.pose`` next to the two bare triangular solves a frame needs.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections import defaultdict

import numpy as np
from scipy.sparse.linalg import spsolve

import facerig.binding as binding_module
import rigs.face
from facerig.binding import Binding
from facerig.solver import SparseCholesky

from .cases import load_case, template_net
from .timing import interleaved, peak_rss_mb, progress, timed

BIND_PIECES = ("rasterize", "AABB trees", "closest points", "Laplacian", "analyze", "factorize")


@contextlib.contextmanager
def bind_breakdown(acc: dict):
    """Time the pieces of :class:`facerig.binding.Binding` while inside.

    Wraps the names ``facerig.binding`` calls (``rasterize``,
    ``SurfaceLocator`` — its tree build and its queries apart —
    ``face_blocks``, ``laplacian_pattern`` and ``assemble_laplacian``,
    ``SymbolicCholesky`` — its analysis and its numeric factorizations apart —
    and the cholespy fallback ``SparseCholesky``) with timers that add their
    seconds to ``acc[piece]``; the library is untouched outside the ``with``
    block.
    """
    names = {"rasterize": "rasterize", "face_blocks": "Laplacian", "laplacian_pattern": "Laplacian",
             "assemble_laplacian": "Laplacian", "SparseCholesky": "factorize"}
    saved = {n: getattr(binding_module, n) for n in (*names, "SurfaceLocator", "SymbolicCholesky")}

    def timer(fn, piece):
        def wrapped(*a, **k):
            t, out = timed(lambda: fn(*a, **k))
            acc[piece] += t
            return out
        return wrapped

    class TimedLocator(saved["SurfaceLocator"]):
        def __init__(self, *a, **k):
            timer(super().__init__, "AABB trees")(*a, **k)

    class TimedSymbolic(saved["SymbolicCholesky"]):
        def __init__(self, *a, **k):
            timer(super().__init__, "analyze")(*a, **k)

        def factorize(self, values):
            return timer(super().factorize, "factorize")(values)

    # Queries are timed on the class itself: the binding also queries the
    # trees its curvenet already holds (built before the bind, not counted).
    locator_class = saved["SurfaceLocator"]
    project = locator_class.project
    try:
        for n, piece in names.items():
            setattr(binding_module, n, timer(saved[n], piece))
        binding_module.SurfaceLocator = TimedLocator
        binding_module.SymbolicCholesky = TimedSymbolic
        locator_class.project = lambda self, queries: timer(project, "closest points")(self, queries)
        yield acc
    finally:
        locator_class.project = project
        for n, fn in saved.items():
            setattr(binding_module, n, fn)


def parametrization(mesh, net, repeat: int) -> dict:
    """Bind + factorize + solve 4 maps, against the naive and floor baselines.

    Returns
    -------
    dict
        Median seconds: ``bind`` (its ``pieces`` and ``other``, the rest of
        the same runs), ``solve4`` (``binding.solve`` of ``S @ W``,
        ``W = net.weight_matrix()`` included), ``net_weights`` (that alone),
        ``library`` (the two together), ``floor`` (``SparseCholesky(A)`` +
        its solve), ``floor_solve`` (the solve alone), ``naive`` (``spsolve``
        per map); bind pieces; sizes.
    """
    b = Binding(mesh, net)
    W = net.weight_matrix()
    rhs = b.kappa * (b.B.T @ (b.S @ W))
    A = b.A
    factor = b.factor
    pieces = defaultdict(list)

    def bind():
        acc = defaultdict(float)
        with bind_breakdown(acc):
            total = timed(lambda: Binding(mesh, net))[0]
        for k in BIND_PIECES:
            pieces[k].append(acc[k])
        pieces["other"].append(total - sum(acc.values()))

    Acsc = A.tocsc()
    paths = {
        "bind": bind,
        "solve4": lambda: b.solve(b.S @ net.weight_matrix()),
        "net_weights": net.weight_matrix,
        "floor": lambda: SparseCholesky(A).solve(rhs),
        "floor_solve": lambda: factor.solve(rhs),
        "naive": lambda: [spsolve(Acsc, rhs[:, k]) for k in range(rhs.shape[1])],
    }
    out = interleaved(paths, repeat)
    out["library"] = out["bind"] + out["solve4"]
    out["rounds"] = repeat
    out["pieces"] = {k: float(np.median(v)) for k, v in pieces.items()}
    X = b.solve(b.S @ W)
    x0 = spsolve(Acsc, rhs[:, 0])
    out["naive_agrees"] = float(np.abs(X[:, 0] - x0).max())
    out.update(points=mesh.n_points, samples=b.raster.n_samples, control_points=net.n_points,
               maps=W.shape[1], curves=len(net.curves), parts=mesh.n_components, nnz=int(A.nnz),
               unreached=len(b.unreached))
    return out


def rig_frames(mesh, landmarks, frames: int) -> dict:
    """Build the face rig; time ``rig.pose`` per frame against the bare solves it needs.

    Each frame changes ``smile_l`` (the graph recomputes the poser, the
    Profile Mover and the output); the floor is ``binding.factor.solve`` on
    random (N, 9) and (N, 3) right-hand sides, run in the same rounds.

    Returns
    -------
    dict
        ``build`` seconds, median ``pose`` / ``solve9`` / ``solve3`` seconds,
        per-node ``stats`` over the timed frames.
    """
    t_build, rig = timed(lambda: rigs.face.build(mesh, landmarks))
    rig.pose()
    rng = np.random.default_rng(0)
    n = rig.mesh.n_points
    R9, R3 = rng.standard_normal((n, 9)), rng.standard_normal((n, 3))
    factor = rig.binding.factor
    values = iter(0.5 + 0.5 * np.sin(np.arange(frames + 1) * 0.7))
    next(values)
    rig.graph.reset_stats()
    out = interleaved({"pose": lambda: rig.pose(smile_l=float(next(values))),
                       "solve9": lambda: factor.solve(R9),
                       "solve3": lambda: factor.solve(R3)}, frames)
    out["build"] = t_build
    out["stats"] = rig.graph.stats()
    out["frames"] = frames
    return out


def measure(size: str) -> dict:
    """Everything for one size, in this process (see the module docstring)."""
    label, mesh, landmarks = load_case(size)
    n = mesh.n_points
    repeat = 5 if n < 50_000 else 3 if n < 200_000 else 2  # 400k: two rounds fit the budget
    progress(f"{label}: {n} points, template refit")
    opened, net = template_net(mesh, landmarks)
    progress(f"{label}: parametrization, {repeat} rounds")
    result = {"label": label, "size": size, "param": parametrization(opened, net, repeat)}
    progress(f"{label}: face rig")
    try:
        result["rig"] = rig_frames(mesh, landmarks, 60 if n < 200_000 else 10)
    except Exception as e:  # the rig's refusals are results too: report, don't hide
        result["rig_error"] = f"{type(e).__name__}: {e}"
        progress(f"{label}: rig failed: {result['rig_error']}")
    result["peak_rss_mb"] = peak_rss_mb()
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", required=True, help="target points of the built-in face, or 'ict'")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON object")
    args = ap.parse_args(argv)
    result = measure(args.size)
    print(json.dumps(result) if args.json else json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
