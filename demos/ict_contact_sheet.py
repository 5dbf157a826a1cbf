"""Build the mouth / lip / jaw rig on the ICT-FaceKit head and render its expression library.

Usage::

    python demos/ict_contact_sheet.py [--assets ../shared/assets] [--out ict-demo]

Writes ``contact_sheet.png`` (every library expression, tinted by distance
from rest), ``maps.png`` (the four maps with the curvenet) and the rig
(``ict.rig.json`` + ``.npz``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from facerig import read_mesh
from facerig.plot import plot_maps, plot_poses
from rigs.face import build


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--assets", default=str(Path(__file__).resolve().parents[2] / "shared" / "assets"))
    p.add_argument("--out", default="ict-demo")
    args = p.parse_args(argv)
    folder = Path(args.assets) / "ict_facekit"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    mesh = read_mesh(folder / "generic_neutral_mesh.obj")
    print(f"read {mesh.n_points} points, {mesh.n_components} parts", file=sys.stderr)
    rig = build(mesh, folder / "landmarks.json")
    print(f"rig built in {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    poses = {}
    for name in rig.expressions:
        poses[name] = np.array(rig.pose_expression(name))
        print(f"  posed {name}", file=sys.stderr)
    crop = rig.face_region()
    plot_poses(rig.mesh, poses, out / "contact_sheet.png", crop=crop, columns=5)
    plot_maps(rig.mesh, dict(rig.parametrization), out / "maps.png", curvenet=rig.curvenet, crop=crop)
    rig.save(out / "ict.rig.json")
    print(f"wrote {out.resolve()} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
