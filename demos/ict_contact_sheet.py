"""Rig ICT-FaceKit's neutral head (shipped in the package) and make the README's pictures.

Usage::

    python demos/ict_contact_sheet.py [--out docs] [--closeup smile] [--palette] [--assets ../shared/assets]

Writes ``contact_sheet_ict.png`` (every library expression beside rest),
``sculpts_ict.png`` (where ICT's four artist sculpts are found under
``--assets``: rest, the library, then each sculpt beside the rig's ARKit
shape of the same name — its controls at 1, alone, as the sculpt is — at
the same view),
``maps_ict.png`` (the four maps with the curvenet, as the talk's Figure 2),
``closeup_ict.png`` (one expression beside rest, front and three-quarter
views) and the rig (``ict.rig.json`` + ``.npz``). ``--palette`` stores the
PNGs with 256 adaptive colours (about a third of the size; for docs/).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from facerig.io import atomic_path
from facerig.plot import mesh_look, plot_closeup, plot_maps, plot_poses
from rigs import ict_head
from rigs.face import build
from rigs.face.arkit import ARKIT

#: ICT-FaceKit's sculpts (same connectivity as its neutral), by ARKit name.
SCULPTS = ("jawOpen", "mouthSmile_L", "mouthFunnel", "mouthClose")


def to_palette(path: Path) -> None:
    """Rewrite a PNG with an adaptive 256-colour palette (Pillow, which matplotlib needs anyway), dithered so gradients do not band."""
    from PIL import Image
    rgb = Image.open(path).convert("RGB")
    palette = rgb.quantize(colors=256, method=Image.Quantize.FASTOCTREE)
    # Mapping onto the palette applies the dither (choosing the palette does not).
    img = rgb.quantize(palette=palette, dither=Image.Dither.FLOYDSTEINBERG)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG", optimize=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="ict-demo")
    p.add_argument("--closeup", default="smile", help="expression shown in close-up (default smile)")
    p.add_argument("--palette", action="store_true", help="256-colour PNGs (smaller files)")
    p.add_argument("--assets", default=str(Path(__file__).resolve().parents[2] / "shared" / "assets"),
                   help="folder holding ict_facekit/ with the sculpts (skipped if absent)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    head = ict_head()
    print(f"read {head.mesh.n_points} points, {head.mesh.n_components} parts", file=sys.stderr)
    rig = build(head.mesh, head.landmarks)
    print(f"rig built in {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    if args.closeup not in rig.expressions:
        p.error(f"unknown expression {args.closeup!r}; expressions: {', '.join(rig.expressions)}")
    poses = {name: np.array(rig.pose_expression(name)) for name in rig.expressions if name != "neutral"}
    from facerig.io import read_mesh
    sculpted = {}
    for name in SCULPTS:
        sculpt = Path(args.assets) / "ict_facekit" / f"{name}.obj"
        if sculpt.exists():
            sculpted[f"{name} (ICT sculpt)"] = read_mesh(sculpt).points
            sculpted[f"{name} (rig)"] = np.array(rig.pose(**ARKIT[name]))
    look = mesh_look(rig.mesh)
    crop = rig.face_region()
    written = [out / "contact_sheet_ict.png", out / "maps_ict.png", out / "closeup_ict.png"]
    plot_poses(rig.mesh, poses, written[0], crop=crop, look=look)
    if sculpted:
        # Each sculpt beside the rig's shape of its name is the comparison: one
        # rest panel leads the sheet instead of one beside every pose.
        written.append(out / "sculpts_ict.png")
        plot_poses(rig.mesh, {"rest": np.array(rig.mesh.points), **poses, **sculpted}, written[-1],
                   crop=crop, look=look, rest_beside=False, columns=7)
    plot_maps(rig.mesh, dict(rig.parametrization), written[1], curvenet=rig.curvenet, crop=crop, look=look)
    plot_closeup(rig.mesh, poses[args.closeup], written[2], frame=rig.mouth_region(), look=look, size=320)
    if args.palette:
        for path in written:
            to_palette(path)
    rig.save(out / "ict.rig.json")
    for path in written:
        print(f"  {path.name}: {path.stat().st_size / 1024:.0f} KB", file=sys.stderr)
    print(f"wrote {out.resolve()} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
