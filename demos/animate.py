"""Animate a short sequence (rest → jaw open → smile → pucker → rest) and write it to USD.

Usage::

    python demos/animate.py [RIG.json] [--out sequence.usdc] [--fps 24]

Without a rig file, the rig is built on the built-in face. Key poses are
blended with smoothstep easing, one second apart.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from facerig.usd import write_animation

KEYS = [{}, {"jaw_open": 0.8}, {"smile_l": 1.0, "smile_r": 1.0, "jaw_open": 0.1},
        {"pucker": 1.0}, {}]


def sequence(rig, seconds_per_key: float = 1.0, fps: float = 24.0):
    """Control values per frame, easing between the key poses."""
    names = sorted({k for key in KEYS for k in key})
    keys = np.array([[key.get(n, rig.controls[n].default) for n in names] for key in KEYS])
    steps = int(round(seconds_per_key * fps))
    frames = []
    for a, b in zip(keys[:-1], keys[1:]):
        for i in range(steps):
            t = i / steps
            s = t * t * (3 - 2 * t)
            frames.append(dict(zip(names, (1 - s) * a + s * b)))
    frames.append(dict(zip(names, keys[-1])))
    return frames


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rig", nargs="?")
    p.add_argument("--out", default="sequence.usdc")
    p.add_argument("--fps", type=float, default=24.0)
    args = p.parse_args(argv)
    if args.rig:
        from rigs.face import load
        rig = load(args.rig)
    else:
        from rigs import default_face, default_landmarks
        from rigs.face import build
        mesh = default_face()
        rig = build(mesh, default_landmarks(mesh))
    frames, nets = [], []
    plan = sequence(rig, fps=args.fps)
    for i, values in enumerate(plan):
        frames.append(np.array(rig.pose(**values)))
        nets.append(rig.curve_polylines())
        if i % 24 == 0:
            print(f"frame {i + 1}/{len(plan)}", file=sys.stderr)
    write_animation(Path(args.out), rig.mesh, frames, primvars=dict(rig.parametrization),
                    curves=nets, fps=args.fps)
    print(f"wrote {len(frames)} frames to {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
