"""Fit the face rig to ICT's sculpts: ``python -m benchmarks.fit``.

Builds the face rig on the ICT neutral and fits every control to each of
ICT's four sculpts (``jawOpen``, ``mouthSmile_L``, ``mouthFunnel``,
``mouthClose``) with :meth:`facerig.rig.Rig.fit`, over the skin. The score
is the rig's reach: the mean distance from the sculpt over the points the
sculpt moves (more than 5 % of its largest move), over the sculpt's mean
displacement there (1 = no better than rest). Also the fit's wall time, the
poses it evaluated, and the values it found. Writes ``benchmarks/results/fit.md``.

The sculpts measure the rig; nothing in the rig is fitted to them.
"""

from __future__ import annotations

import argparse
import time

from facerig.io import read_mesh
from rigs.face import build

from .cases import ICT, RESULTS
from .timing import machine, progress

SCULPTS = ("jawOpen", "mouthSmile_L", "mouthFunnel", "mouthClose")


def fit_rows(rig, sculpts=SCULPTS) -> list[dict]:
    """One row per sculpt: the fit's error, residual, time and values."""
    skin = rig.mesh.components == rig.mesh.components[rig.metadata["seam_upper"][0]]
    rows = []
    for name in sculpts:
        target = read_mesh(ICT / f"{name}.obj").points
        r = rig.fit(target, mask=skin)
        top = sorted(((v, k) for k, v in r.values.items() if abs(v) >= 0.05), key=lambda t: -abs(t[0]))
        rows.append({"name": name, "error": r.error, "residual": r.residual, "rest": r.start_residual,
                     "seconds": r.seconds, "evaluations": r.evaluations,
                     "values": ", ".join(f"{k} {v:.2f}" for v, k in top[:6])})
        progress(f"{name}: error {r.error:.3f} in {r.seconds:.2f} s ({r.evaluations} poses)")
    return rows


def table(rows: list[dict]) -> list[str]:
    out = ["| sculpt | error over moved points | RMS residual / rest (cm) | fit time (s) | poses | main values |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['name']} | {r['error']:.3f} | {r['residual']:.3f} / {r['rest']:.3f} | "
                   f"{r['seconds']:.2f} | {r['evaluations']} | {r['values']} |")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.parse_args(argv)
    t0 = time.perf_counter()
    rig = build(read_mesh(ICT / "generic_neutral_mesh.obj"), ICT / "landmarks.json")
    progress(f"built the ICT rig in {time.perf_counter() - t0:.1f} s ({len(rig.controls)} controls)")
    lines = [f"# Fit to ICT's sculpts ({len(rig.controls)} controls)", "", f"machine: {machine()}", "",
             *table(fit_rows(rig)), ""]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "fit.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
