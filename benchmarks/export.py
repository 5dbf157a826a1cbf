"""USD export of an animation on the ICT head, against ``np.save`` of the same frames.

120 frames on the opened ICT mesh (the mesh the face rig poses) are written
with ``facerig.usd.write_animation`` to ``.usdc`` — with the four maps as
primvars and the posed curvenet as curves, and frames alone — next to
``np.save`` of the same (T, N, 3) float64 array, interleaved in one process.
The frames are a jaw-like drop weighted by the ``radial`` map (the writers'
cost depends only on the sizes, and this keeps the export benchmark
independent of the rig's build).

Run ``python -m benchmarks.export``; prints JSON.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from facerig.binding import Binding
from facerig.usd import write_animation

from .cases import load_case, template_net
from .timing import interleaved, progress

FRAMES = 120


def animation(mesh, net, binding, maps: dict, count: int = FRAMES):
    """Points and curvenet polylines for ``count`` frames of a jaw-like drop.

    Each point moves down by ``amplitude × clip(1 − radial / 2, 0, 1)``, the
    curvenet's control points by the same rule on their own weights.
    """
    drop = np.array([0.0, -1.0, 0.0]) * mesh.mean_edge_length() * 5
    on_mesh = np.clip(1 - maps["radial"] / 2, 0, 1)[:, None] * drop
    on_net = np.clip(1 - net.weights("radial") / 2, 0, 1)[:, None] * drop
    frames, curves = [], []
    for a in 0.5 * (1 - np.cos(np.linspace(0.0, 2.0 * np.pi, count, endpoint=False))):
        frames.append(mesh.points + a * on_mesh)
        samples = binding.S @ (net.rest_positions + a * on_net)
        curves.append([samples[s] for s in binding.raster.slices])
    return np.stack(frames), curves


def measure(repeat: int = 3) -> dict:
    """Time the writers (see the module docstring); sizes in MB."""
    label, mesh, landmarks = load_case("ict")
    progress(f"export: parametrizing the {label}, {FRAMES} frames")
    opened, net = template_net(mesh, landmarks)
    binding = Binding(opened, net)
    X = binding.solve(binding.S @ net.weight_matrix())
    maps = {m: X[:, k] for k, m in enumerate(net.map_names)}
    frames, curves = animation(opened, net, binding, maps)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        paths = {
            "usdc (frames + maps + curves)": (tmp / "full.usdc", lambda p: write_animation(
                p, opened, frames, primvars=maps, curves=curves)),
            "usdc (frames only)": (tmp / "frames.usdc", lambda p: write_animation(p, opened, frames)),
            "np.save (frames)": (tmp / "frames.npy", lambda p: np.save(p, frames)),
        }
        progress(f"export: {repeat} rounds of {len(paths)} writers")
        times = interleaved({k: (lambda p=p, w=w: w(p)) for k, (p, w) in paths.items()}, repeat)
        sizes = {k: p.stat().st_size / 2 ** 20 for k, (p, _) in paths.items()}
    base = times["np.save (frames)"]
    return {"label": label, "points": opened.n_points, "frames": FRAMES, "times": times,
            "ratio": {k: t / base for k, t in times.items()}, "mb": sizes}


def main(argv=None) -> int:
    print(json.dumps(measure(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
