"""Fit the face rig to ICT's sculpts: ``python -m benchmarks.fit``.

Builds the face rig on the ICT neutral and fits every control to each of
ICT's four sculpts (``jawOpen``, ``mouthSmile_L``, ``mouthFunnel``,
``mouthClose``) with :meth:`facerig.rig.Rig.fit`, over the skin. The score
is the rig's reach: the mean distance from the sculpt over the points the
sculpt moves (more than 5 % of its largest move), over the sculpt's mean
displacement there (1 = no better than rest). Also the fit's wall time, the
poses it evaluated, its time over one pose's (measured in the same process,
so the ratio holds on a loaded machine), and the values it found. Writes ``benchmarks/results/fit.md``.

Also the error of the rig's ARKit shape of the same name alone, at weight 1,
unfitted (how far one control reaches). The sculpts measure the rig; nothing
in the rig is fitted to them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from facerig.io import read_mesh
from facerig.rig import moved_error
from rigs.face import build
from rigs.face.arkit import ARKIT

from .cases import ICT, RESULTS
from .timing import machine, progress

SCULPTS = ("jawOpen", "mouthSmile_L", "mouthFunnel", "mouthClose")


def fit_rows(rig, sculpts=SCULPTS) -> list[dict]:
    """One row per sculpt: the fit's error, residual, time and values."""
    skin = rig.mesh.components == rig.mesh.components[rig.metadata["seam_upper"][0]]
    rows = []
    for name in sculpts:
        target = read_mesh(ICT / f"{name}.obj").points
        # The rig's own ARKit shape of that name at weight 1, unfitted: the control's reach.
        alone = moved_error(rig.pose(**ARKIT[name]), target, rig.mesh.points, skin)
        r = rig.fit(target, mask=skin)
        top = sorted(((v, k) for k, v in r.values.items() if abs(v) >= 0.05), key=lambda t: -abs(t[0]))
        rows.append({"name": name, "alone": alone, "error": r.error, "residual": r.residual, "rest": r.start_residual,
                     "seconds": r.seconds, "evaluations": r.evaluations,
                     "values": ", ".join(f"{k} {v:.2f}" for v, k in top[:6])})
        progress(f"{name}: error {r.error:.3f} in {r.seconds:.2f} s ({r.evaluations} poses)")
    return rows


def pose_seconds(rig, repeat: int = 15) -> float:
    """Median cost of one pose of the gated mover (what a fit's step evaluates), one control changed."""
    port = rig._fit_output()
    times = []
    for k in range(repeat):
        rig.pose(smile_l=0.2 + 0.5 * k / repeat)
        rig.graph.get(port)
        t = time.perf_counter()
        rig._apply({"smile_r": 0.1 + 0.5 * k / repeat})
        rig.graph.get(port)
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def table(rows: list[dict], pose: float) -> list[str]:
    out = ["| sculpt | ARKit shape alone | fit: error over moved points | RMS residual / rest (cm) | "
           "fit time (s) | poses | fit time / one pose | main values |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['name']} | {r['alone']:.3f} | {r['error']:.3f} | {r['residual']:.3f} / {r['rest']:.3f} | "
                   f"{r['seconds']:.2f} | {r['evaluations']} | {r['seconds'] / pose:.0f} | {r['values']} |")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.parse_args(argv)
    t0 = time.perf_counter()
    rig = build(read_mesh(ICT / "generic_neutral_mesh.obj"), ICT / "landmarks.json")
    progress(f"built the ICT rig in {time.perf_counter() - t0:.1f} s ({len(rig.controls)} controls)")
    rows = fit_rows(rig)
    pose = pose_seconds(rig)
    lines = [f"# Fit to ICT's sculpts ({len(rig.controls)} controls)", "", f"machine: {machine()}", "",
             f"one pose of the gated mover: {1e3 * pose:.1f} ms (median, same process)", "",
             *table(rows, pose), ""]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "fit.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
