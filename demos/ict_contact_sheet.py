"""Build the mouth / lip / jaw rig on the ICT-FaceKit head and render its expression library
beside ICT's four artist sculpts, at the same view.

Usage::

    python demos/ict_contact_sheet.py [--assets ../shared/assets] [--out ict-demo] [--sheet PNG]

Writes ``contact_sheet.png`` (every library expression, then each of ICT's
sculpts next to the rig's ARKit shape of the same name — the shape's
controls at 1, alone, as the sculpt is — all tinted by distance from rest on
one scale), ``maps.png`` (the four maps with the curvenet) and the rig
(``ict.rig.json`` + ``.npz``). ``--sheet`` also writes the contact sheet there
(e.g. ``docs/contact_sheet_ict.png``).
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
from rigs.face.arkit import ARKIT

SCULPTS = ("jawOpen", "mouthSmile_L", "mouthFunnel", "mouthClose")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--assets", default=str(Path(__file__).resolve().parents[2] / "shared" / "assets"))
    p.add_argument("--out", default="ict-demo")
    p.add_argument("--sheet", default=None, help="also write the contact sheet to this PNG")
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
    for name in SCULPTS:
        sculpt = folder / f"{name}.obj"
        if not sculpt.exists():
            continue
        poses[f"{name} (ICT sculpt)"] = read_mesh(sculpt).points
        poses[f"{name} (rig)"] = np.array(rig.pose(**ARKIT[name]))
        print(f"  posed {name} beside its sculpt", file=sys.stderr)
    crop = rig.face_region()
    sheet = out / "contact_sheet.png"
    plot_poses(rig.mesh, poses, sheet, crop=crop, columns=7, size=1.9)
    if args.sheet:
        # A 256-colour palette keeps the sheet small enough for the docs (a third the size).
        from PIL import Image

        from facerig.io import atomic_path
        Path(args.sheet).parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(args.sheet) as tmp, Image.open(sheet) as im:
            im.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(tmp, optimize=True)
    plot_maps(rig.mesh, dict(rig.parametrization), out / "maps.png", curvenet=rig.curvenet, crop=crop)
    rig.save(out / "ict.rig.json")
    print(f"wrote {out.resolve()} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
