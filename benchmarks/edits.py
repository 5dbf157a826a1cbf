"""Interactive edits on the ICT head, each against a full rebuild of the rig.

A curvenet weight edit (re-solves the maps on the existing factor: timed up
to the maps, and through the pose it triggers), a remap-spline key edit, a
control change, and the bare parametrization re-solve (``binding.solve`` of
4 columns), as median wall times of interleaved rounds in one process, each
also as a fraction of ``rigs.face.build``; and per edit, the seconds of each
node that recomputed (``rig.graph.stats()``).

Run ``python -m benchmarks.edits [--size ict|N]``; prints JSON. Structural
edits of the net (a point inserted, a curve added) against a full rebind and
``igl.harmonic`` are in :mod:`benchmarks.structural`.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections import defaultdict

import numpy as np

import rigs.face
from facerig.solver import SparseCholesky

from .cases import load_case
from .timing import interleaved, progress, timed

WEIGHT_MAP = "radial"
REMAP = "lip_reach"


def edit_paths(rig) -> dict:
    """The edits to time, each a zero-argument callable that alternates between two values.

    The weight edit nudges the first hand-set ``radial`` point at the mouth's
    extent (value 1) by ±0.05, once pulling only the maps (``net_maps`` +
    ``parametrize``: the re-solve) and once the whole pose; the remap edit
    moves key 0 of ``lip_reach``; the control change flips ``smile_l``.
    """
    net = rig.curvenet
    point, value = next((p, v) for p, v in sorted(net.set_values(WEIGHT_MAP).items()) if v == 1.0)
    base = rig.remap(REMAP)
    key_value = base.keys[0][1]
    B = rig.binding
    Sw = B.S @ net.weight_matrix()
    flip = {k: itertools.cycle((1, 0)) for k in ("resolve", "weight", "remap", "control")}
    return {
        "weight edit, maps re-solved": lambda: (
            rig.set_net_weight(WEIGHT_MAP, point, value - 0.05 * next(flip["resolve"])),
            rig.graph.get(f"parametrize.{WEIGHT_MAP}")),
        "weight edit + pose": lambda: (
            rig.set_net_weight(WEIGHT_MAP, point, value - 0.05 * next(flip["weight"])), rig.pose()),
        "remap key + pose": lambda: (
            rig.set_remap(REMAP, base.with_key(0, value=key_value - 0.05 * next(flip["remap"]))),
            rig.pose()),
        "control (smile_l) + pose": lambda: rig.pose(smile_l=0.5 * next(flip["control"])),
        "bare parametrization re-solve (binding.solve, 4 maps)": lambda: B.solve(Sw),
    }


def rounds(rig, paths: dict, repeat: int) -> tuple[dict, dict]:
    """Run the edits in interleaved rounds; medians of wall time and of each node's time.

    The graph's stats are reset before every call, so each call's per-node
    seconds (``rig.graph.stats()``) belong to that call alone.

    Returns
    -------
    times : dict of edit to median seconds
    nodes : dict of edit to {node: median seconds}, nodes that recomputed
    """
    wall = {k: [] for k in paths}
    per_node = {k: defaultdict(list) for k in paths}
    for _ in range(repeat):
        for name, fn in paths.items():
            rig.graph.reset_stats()
            wall[name].append(timed(fn)[0])
            for n, s in rig.graph.stats().items():
                if s["computes"]:
                    per_node[name][n].append(s["seconds"])
    times = {k: float(np.median(v)) for k, v in wall.items()}
    nodes = {k: {n: float(np.median(v)) for n, v in d.items()} for k, d in per_node.items()}
    return times, nodes


def measure(size: str = "ict", repeat: int = 21) -> dict:
    """Time the edits and the rebuild (see the module docstring).

    Parameters
    ----------
    size : str
        ``"ict"`` (the ICT head) or a point count of the built-in face.
    repeat : int
        Interleaved rounds of the edits.
    """
    label, mesh, landmarks = load_case(size)
    progress(f"edits: building the rig on the {label}")
    _, rig = timed(lambda: rigs.face.build(mesh, landmarks))
    rig.pose()
    paths = edit_paths(rig)
    factorizations = SparseCholesky.factorizations
    progress(f"edits: {repeat} rounds of {len(paths)} edits")
    times, nodes = rounds(rig, paths, repeat)
    refactorized = SparseCholesky.factorizations - factorizations
    progress("edits: full rebuilds")
    rebuild = interleaved({"rebuild": lambda: rigs.face.build(mesh, landmarks)}, 3)["rebuild"]
    return {"label": label, "points": rig.mesh.n_points, "times": times, "rebuild": rebuild,
            "fraction": {k: t / rebuild for k, t in times.items()}, "nodes": nodes,
            "factorizations_during_edits": refactorized}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="ict", help="'ict' (default) or points of the built-in face")
    print(json.dumps(measure(ap.parse_args(argv).size), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
