"""Interactive edits on the ICT head, each against a full rebuild of the rig.

A curvenet weight edit (re-solves the maps on the existing factor, then
poses), a remap-spline key edit, a control change, and the bare
parametrization re-solve (``binding.solve`` of 4 columns), as median wall
times in one process, each also as a fraction of ``rigs.face.build``.

Run ``python -m benchmarks.edits``; prints JSON.
"""

from __future__ import annotations

import itertools
import json
import sys

import rigs.face
from facerig.solver import SparseCholesky

from .cases import load_case
from .timing import interleaved, progress, timed

WEIGHT_MAP = "radial"
REMAP = "lip_reach"


def edit_paths(rig) -> dict:
    """The edits to time, each a zero-argument callable that alternates between two values.

    The weight edit nudges the first hand-set ``radial`` point at the mouth's
    extent (value 1) by ±0.05; the remap edit moves key 0 of ``lip_reach``;
    the control change flips ``smile_l``.
    """
    net = rig.curvenet
    point, value = next((p, v) for p, v in sorted(net.set_values(WEIGHT_MAP).items()) if v == 1.0)
    base = rig.remap(REMAP)
    key_value = base.keys[0][1]
    B = rig.binding
    Sw = B.S @ net.weight_matrix()
    flip = {k: itertools.cycle((1, 0)) for k in ("weight", "remap", "control")}
    return {
        "weight edit + pose": lambda: (
            rig.set_net_weight(WEIGHT_MAP, point, value - 0.05 * next(flip["weight"])), rig.pose()),
        "remap key + pose": lambda: (
            rig.set_remap(REMAP, base.with_key(0, value=key_value - 0.05 * next(flip["remap"]))),
            rig.pose()),
        "control (smile_l) + pose": lambda: rig.pose(smile_l=0.5 * next(flip["control"])),
        "parametrization re-solve (4 maps)": lambda: B.solve(Sw),
    }


def node_shares(rig, paths: dict, count: int = 6) -> dict:
    """Per edit, seconds per edit of each node that recomputed (``graph.stats()``)."""
    out = {}
    for name, fn in paths.items():
        rig.graph.reset_stats()
        for _ in range(count):
            fn()
        out[name] = {n: s["seconds"] / count for n, s in rig.graph.stats().items() if s["computes"]}
    return out


def measure(repeat: int = 15) -> dict:
    """Time the edits and the rebuild on the ICT head (see the module docstring)."""
    label, mesh, landmarks = load_case("ict")
    progress(f"edits: building the rig on the {label}")
    _, rig = timed(lambda: rigs.face.build(mesh, landmarks))
    rig.pose()
    paths = edit_paths(rig)
    factorizations = SparseCholesky.factorizations
    progress(f"edits: {repeat} rounds of {len(paths)} edits")
    times = interleaved(paths, repeat)
    refactorized = SparseCholesky.factorizations - factorizations
    nodes = node_shares(rig, paths)
    progress("edits: full rebuilds")
    rebuild = interleaved({"rebuild": lambda: rigs.face.build(mesh, landmarks)}, 3)["rebuild"]
    return {"label": label, "points": rig.mesh.n_points, "times": times, "rebuild": rebuild,
            "fraction": {k: t / rebuild for k, t in times.items()}, "nodes": nodes,
            "factorizations_during_edits": refactorized}


def main(argv=None) -> int:
    print(json.dumps(measure(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
