"""Structural curvenet edits against a full rebind and against ``igl.harmonic``.

A structural edit changes the net's points or curves: here, inserting a point
into the longest curve, and adding a curve (four new points chained from an
existing one). On a bound net the binding follows the edit, reusing the
Laplacian, the AABB trees and the symbolic analysis of ``L + κBᵀB``; only
rasterization, closest points and the numeric factorization are redone.
Timed, interleaved round by round in one process (medians):

- ``edit``: the edit and the 4-map re-solve on the bound net
  (``binding.solve(binding.S @ net.weight_matrix())``);
- ``rebind``: ``Binding(mesh, net)`` from scratch and the same solve;
- ``igl.harmonic``: libigl's harmonic solve of the same 4 maps on the skin
  component alone, with hard constraints at the vertices nearest the same
  samples (the call alone: building its constraints is not timed).

Each edit is undone, untimed, after its round. The rebind column is also
the first-bind cost (bind + factorize + 4 maps) at that size. Run
``python -m benchmarks.structural --size ict|N`` (prints JSON), or
``--sizes ict,100000,400000`` to run each size in a fresh process and write
``benchmarks/results/structural.json`` and ``structural.md`` (a section of
BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import igl
import numpy as np

from facerig.binding import Binding
from facerig.solver import ORDERINGS, SymbolicCholesky, pardiso_available

from .cases import RESULTS, ROOT, load_case, template_net
from .timing import interleaved, machine, progress, timed


def _longest(net):
    return max(net.curves, key=lambda c: len(c.points))


def _component(net, pid: int) -> int:
    return int(net.mesh.components[net.bindings()[1][pid, 0]])


def edits(net) -> dict:
    """The structural edits: name → (do, undo), each a zero-argument callable."""
    c = _longest(net)
    k = len(c.points) // 2
    X = net.rest_positions
    comp = _component(net, c.points[k])
    mid = 0.5 * (X[c.points[k - 1]] + X[c.points[k]])
    state = {}

    def insert():
        state["pid"] = net.insert_point(c.name, k, position=mid, component=comp)

    def add_curve():
        # From the longest curve's middle point, a chain that bends a quarter of
        # the way toward the net's centre.
        a = X[c.points[k]]
        centre = X.mean(axis=0)
        pts = [a + t * (centre - a) * 0.5 + np.sin(np.pi * t) * 0.1 * (X[c.points[0]] - a)
               for t in (0.15, 0.3, 0.45, 0.6)]
        ids = net.add_points(positions=pts, component=comp)
        state["curve"] = net.add_curve([c.points[k], *ids], name="bench_added")
        state["ids"] = ids

    def unadd():
        net.remove_curve(state["curve"])
        for i in sorted(state["ids"], reverse=True):
            net.remove_point(i)

    return {"insert a point": (insert, lambda: net.remove_point(state["pid"])),
            "add a curve": (add_curve, unadd)}


def harmonic_problem(binding, net):
    """igl.harmonic's inputs for the net as it is: the skin component, constraints, values."""
    mesh = binding.mesh
    hit = binding.surface
    comps = mesh.components
    skin = np.bincount(comps[hit.vertices[:, 0]]).argmax()
    tri, tri_face = mesh.triangles
    F = tri[mesh.face_components[tri_face] == skin]
    keep = np.unique(F)
    new = np.full(mesh.n_points, -1)
    new[keep] = np.arange(len(keep))
    near = hit.vertices[np.arange(len(hit.face)), hit.weights.argmax(axis=1)]
    on = comps[near] == skin
    values = binding.S @ net.weight_matrix()
    b, inv = np.unique(new[near[on]], return_inverse=True)
    bc = np.zeros((len(b), values.shape[1]))
    np.add.at(bc, inv, values[on])
    bc /= np.bincount(inv)[:, None]
    return (np.ascontiguousarray(mesh.points[keep]), np.ascontiguousarray(new[F], dtype=np.int64),
            b.astype(np.int64), bc)


def orderings(binding, repeat: int) -> dict:
    """Analysis and numeric factorization seconds of each fill-reducing ordering."""
    out = {}
    if not pardiso_available():
        return out
    structure = binding.symbolic.upper
    values = binding._values
    for name in ORDERINGS:
        t_an, s = timed(lambda: SymbolicCholesky(structure, name))
        t_f = min(timed(lambda: s.factorize(values))[0] for _ in range(repeat))
        out[name] = {"analyze": t_an, "factorize": t_f, "fill": s.fill}
    return out


def solve_costs(binding, repeat: int) -> dict:
    """Bare solves on the binding's factor against a cholespy factor of the same matrix.

    (N, 4) is the parametrization's solve, (N, 9) + (N, 3) the Profile
    Mover's per frame; interleaved, medians of seconds.
    """
    from facerig.solver import SparseCholesky
    rng = np.random.default_rng(0)
    n = binding.mesh.n_points
    R4, R9, R3 = (rng.standard_normal((n, k)) for k in (4, 9, 3))
    ours, ref = binding.factor, SparseCholesky(binding.A)
    paths = {"ours 4": lambda: ours.solve(R4), "cholespy 4": lambda: ref.solve(R4),
             "ours 9+3": lambda: (ours.solve(R9), ours.solve(R3)),
             "cholespy 9+3": lambda: (ref.solve(R9), ref.solve(R3))}
    return interleaved(paths, repeat)


def measure(size: str = "ict", repeat: int | None = None) -> dict:
    """Time the structural edits, a full rebind and igl.harmonic (module docstring)."""
    label, mesh, landmarks = load_case(size)
    progress(f"structural: {label}, template refit")
    opened, net = template_net(mesh, landmarks)
    n = opened.n_points
    repeat = repeat or (7 if n < 50_000 else 3 if n < 200_000 else 1)
    t_bind, binding = timed(lambda: Binding(opened, net))
    solve4 = lambda: binding.solve(binding.S @ net.weight_matrix())  # noqa: E731
    solve4()
    analyses = binding.symbolic.analyses if binding.symbolic is not None else None
    times = {}
    for name, (do, undo) in edits(net).items():
        progress(f"structural: {name}, {repeat} rounds")
        rows = {"edit": [], "rebind": [], "igl.harmonic": []}
        for _ in range(repeat):
            rows["edit"].append(timed(lambda: (do(), solve4()))[0])
            rows["rebind"].append(timed(lambda: Binding(opened, net).solve(
                binding.S @ net.weight_matrix()))[0])
            V, F, b, bc = harmonic_problem(binding, net)
            rows["igl.harmonic"].append(timed(lambda: igl.harmonic(V, F, b, bc, 1))[0])
            undo()
        times[name] = {k: float(np.median(v)) for k, v in rows.items()}
    solve4()
    out = {"label": label, "points": n, "samples": binding.raster.n_samples,
           "control_points": net.n_points, "curves": len(net.curves), "rounds": repeat,
           "first_bind": t_bind, "times": times,
           "backend": "pardiso" if binding.symbolic is not None else "cholespy",
           "ordering": binding.symbolic.ordering if binding.symbolic is not None else None,
           "analyses_before": analyses,
           "analyses_after": binding.symbolic.analyses if binding.symbolic is not None else None,
           "factorizations": binding.symbolic.factorizations if binding.symbolic is not None else None,
           "orderings": orderings(binding, 2 if n < 200_000 else 1),
           # cholespy's own factorization at 400k takes ~7 s: compared below that size.
           "solves": solve_costs(binding, 15) if n < 200_000 else {}}
    return out


GOALS = {"ict": 0.050, "400000": 3.0}


def _ms(t: float) -> str:
    return f"{1e3 * t:.1f}" if t < 1 else f"{1e3 * t:,.0f}"


def markdown(results: list[dict]) -> str:
    """The BENCHMARKS.md section for results of several sizes."""
    m = machine()
    lines = ["## Structural curvenet edits", "",
             "Inserting a point into the longest curve, and adding a curve of four new points "
             "chained from it, on a bound net (the binding follows the edit: rasterize and project "
             "the changed curves, numeric refactorization on the analysed pattern, solve 4 maps), "
             "against a full rebind (`Binding(mesh, net)` + the same solve: every piece from "
             "scratch) and against libigl's `igl.harmonic` of the same 4 maps on the skin "
             "component, hard constraints at the vertices nearest the same samples (the call "
             "alone). Interleaved in one process per size; medians; ms. Goals: a structural edit "
             "on ICT ≤ 50 ms and faster than igl.harmonic; at 400k ≤ 3 s; bind + factorize + "
             f"4 maps at 400k ≤ 4 s. {m['cpu_count']} cores, shared; `python -m "
             "benchmarks.structural --sizes ict,100000,400000`.", "",
             "| mesh | points | samples | rounds | edit | ours | full rebind | igl.harmonic "
             "| rebind / ours | igl / ours |",
             "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|"]
    for r in results:
        for name, t in r["times"].items():
            lines.append(f"| {r['label']} | {r['points']:,} | {r['samples']:,} | {r['rounds']} | "
                         f"{name} | {_ms(t['edit'])} | {_ms(t['rebind'])} | {_ms(t['igl.harmonic'])} | "
                         f"{t['rebind'] / t['edit']:.1f}× | {t['igl.harmonic'] / t['edit']:.2f}× |")
    lines += ["", "Symbolic analyses per binding over all its edits, and the fill-reducing "
              "orderings (PARDISO, one thread; analysis once per mesh, numeric factorization per "
              "edit; ms):", "",
              "| mesh | backend | analyses / factorizations | min-degree analyse | min-degree factorize | min-degree fill "
              "| METIS analyse | METIS factorize | METIS fill |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        o = r.get("orderings", {})
        cells = [f"{_ms(o[k]['analyze'])} | {_ms(o[k]['factorize'])} | {o[k]['fill']:,}"
                 if k in o else "— | — | —" for k in ("mindegree", "metis")]
        lines.append(f"| {r['label']} | {r['backend']} ({r['ordering']}) | "
                     f"{r['analyses_after']} / {r['factorizations']} | {cells[0]} | {cells[1]} |")
    lines += ["", "Bare solves on the binding's factor (PARDISO, one column per call) against a "
              "cholespy factor of the same matrix, interleaved; ms. (N, 4) is the parametrization's "
              "solve, (N, 9) + (N, 3) the Profile Mover's per frame.", "",
              "| mesh | ours (N, 4) | cholespy (N, 4) | ours (N, 9) + (N, 3) | cholespy (N, 9) + (N, 3) |",
              "|---|---:|---:|---:|---:|"]
    for r in results:
        t = r.get("solves") or {}
        if t:
            lines.append(f"| {r['label']} | {_ms(t['ours 4'])} | {_ms(t['cholespy 4'])} | "
                         f"{_ms(t['ours 9+3'])} | {_ms(t['cholespy 9+3'])} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="ict", help="'ict' (default) or points of the built-in face")
    ap.add_argument("--sizes", help="comma-separated sizes, each in a fresh process; writes the results")
    args = ap.parse_args(argv)
    if not args.sizes:
        print(json.dumps(measure(args.size), indent=1))
        return 0
    results = []
    for size in args.sizes.split(","):
        proc = subprocess.run([sys.executable, "-m", "benchmarks.structural", "--size", size],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True, check=True)
        results.append(json.loads(proc.stdout))
    from facerig.io import atomic_write
    with atomic_write(RESULTS / "structural.json", "w") as f:
        f.write(json.dumps(results, indent=1))
    text = markdown(results)
    with atomic_write(RESULTS / "structural.md", "w") as f:
        f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
