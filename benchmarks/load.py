"""Load: 10,000 consecutive poses of the face rig in one process, and a
one-million-point mesh through read, Laplacian and a small parametrization.

Run ``python -m benchmarks.load`` (``--poses N``, ``--no-million``); writes
``benchmarks/results/load.md``. The poses draw every control uniformly in
its range (seeded), so every pose recomputes the rig's deformation; memory
should stay flat (peak RSS from ``resource.getrusage`` and current RSS from
``/proc/self/statm``, sampled every 1,000 poses) and the time per pose of
the last 1,000 should match the first 1,000.
"""

from __future__ import annotations

import argparse
import gc
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .timing import machine, peak_rss_mb, progress

RESULTS = Path(__file__).resolve().parent / "results"


def current_rss_mb() -> float:
    """This process's current resident set size in MB (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def random_values(controls, rng: np.random.Generator) -> dict[str, float]:
    """One value per control, uniform in its range."""
    return {name: float(rng.uniform(c.min, c.max)) for name, c in controls.items()}


def pose_load(n_poses: int = 10_000, points: int = 5000, seed: int = 0, every: int = 1000) -> dict:
    """Pose the face rig ``n_poses`` times with random controls.

    Returns
    -------
    dict
        ``seconds`` (per pose), ``rss`` (list of (pose, peak MB, current MB)),
        and the rig's size.
    """
    from rigs import default_face, default_landmarks
    from rigs.face import build

    mesh = default_face(points)
    rig = build(mesh, default_landmarks(mesh))
    rng = np.random.default_rng(seed)
    rig.pose(**random_values(rig.controls, rng))  # warm caches before measuring
    gc.collect()
    rss = [(0, peak_rss_mb(), current_rss_mb())]
    seconds = np.empty(n_poses)
    for i in range(n_poses):
        values = random_values(rig.controls, rng)
        t = time.perf_counter()
        rig.pose(**values)
        seconds[i] = time.perf_counter() - t
        if (i + 1) % every == 0:
            rss.append((i + 1, peak_rss_mb(), current_rss_mb()))
            progress(f"{i + 1} poses, {1e3 * seconds[i + 1 - every:i + 1].mean():.2f} ms/pose, "
                     f"RSS {rss[-1][2]:.0f} MB (peak {rss[-1][1]:.0f})")
    return {"seconds": seconds, "rss": rss, "n_points": rig.mesh.n_points,
            "n_controls": len(rig.controls)}


def million(n: int = 1000) -> dict[str, float]:
    """Seconds to build, write, read, take the Laplacian of and parametrize an n×n quad grid."""
    import facerig
    from facerig.curvenet import Curvenet
    from facerig.io import read_mesh, write_mesh
    from facerig.laplacian import polygon_laplacian
    from facerig.mesh import PolyMesh

    out = {}
    t = time.perf_counter()
    xs, ys = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    pts = np.stack([xs.ravel(), ys.ravel(), 0.05 * np.sin(7 * xs.ravel())], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    mesh = PolyMesh(pts, np.full(n * n, 4), np.stack([a, a + 1, a + n + 2, a + n + 1], 1).ravel())
    out["construct"] = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as d:
        for ext in (".ply", ".obj", ".off"):
            p = Path(d) / f"big{ext}"
            t = time.perf_counter()
            write_mesh(p, mesh)
            out[f"write {ext}"] = time.perf_counter() - t
            t = time.perf_counter()
            read_mesh(p)
            out[f"read {ext}"] = time.perf_counter() - t
            progress(f"1M {ext}: write {out[f'write {ext}']:.1f} s, read {out[f'read {ext}']:.1f} s")
    t = time.perf_counter()
    polygon_laplacian(mesh)
    out["Laplacian"] = time.perf_counter() - t
    net = Curvenet(mesh)
    ids = net.add_points(positions=[[0.3, 0.3, 0], [0.5, 0.7, 0], [0.7, 0.3, 0]])
    net.add_curve(ids, closed=True, name="loop")
    net.set_weight("u", ids[0], 0.0)
    net.set_weight("u", ids[1], 1.0)
    t = time.perf_counter()
    result = facerig.parametrize(mesh, net)
    out["parametrize (3-point loop, incl. Laplacian + factorization)"] = time.perf_counter() - t
    out["finite"] = float(np.isfinite(result["u"]).all())
    return out


def _block_median(seconds: np.ndarray, j: int, rss: list) -> str:
    # Row j of the RSS table closes the block of poses since row j - 1.
    if j == 0:
        return "(warm-up)"
    return f"{1e3 * np.median(seconds[rss[j - 1][0]:rss[j][0]]):.2f}"


def report(load: dict, big: dict | None) -> str:
    """The Markdown of ``benchmarks/results/load.md``."""
    s = load["seconds"]
    k = min(1000, len(s) // 2)
    first, last = s[:k], s[-k:]
    rss = load["rss"]
    m = machine()
    lines = [
        "# Load",
        "",
        f"Machine: {m['cpu_count']} cores, Python {m['python']}, numpy {m['versions']['numpy']}, scipy {m['versions']['scipy']}, {m['date']}. "
        "Produced by `python -m benchmarks.load`.",
        "",
        f"## {len(s):,} consecutive poses of the face rig",
        "",
        f"Built-in face, {load['n_points']:,} points; every one of the {load['n_controls']} controls "
        "drawn uniformly in its range for every pose (seed 0), in one process.",
        "",
        "| | first {0:,} poses | last {0:,} poses |".format(k),
        "|---|---|---|",
        f"| mean ms / pose | {1e3 * first.mean():.2f} | {1e3 * last.mean():.2f} |",
        f"| median ms / pose | {1e3 * np.median(first):.2f} | {1e3 * np.median(last):.2f} |",
        f"| 99th percentile ms | {1e3 * np.quantile(first, 0.99):.2f} | {1e3 * np.quantile(last, 0.99):.2f} |",
        "",
        f"Last / first mean: {last.mean() / first.mean():.3f}.",
        "",
        "The machine is shared: means and tails move with other work, so each "
        "block's median is the slowdown measure.",
        "",
        "| after pose | median ms / pose in the block | peak RSS (MB, getrusage) | current RSS (MB) |",
        "|---|---|---|---|",
        *[f"| {i:,} | {_block_median(s, j, rss):s} | {p:.1f} | {c:.1f} |" for j, (i, p, c) in enumerate(rss)],
        "",
        f"Peak RSS before {rss[0][1]:.1f} MB, after {rss[-1][1]:.1f} MB "
        f"(+{rss[-1][1] - rss[0][1]:.1f}); current RSS before {rss[0][2]:.1f}, after {rss[-1][2]:.1f}.",
    ]
    if big:
        lines += ["", "## One million points (1000 × 1000 quads, 1,002,001 points)", "",
                  "| step | seconds |", "|---|---|"]
        lines += [f"| {name} | {sec:.2f} |" for name, sec in big.items() if name != "finite"]
        lines += ["", f"The parametrization is finite everywhere: {bool(big['finite'])}."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--poses", type=int, default=10_000)
    p.add_argument("--no-million", action="store_true", help="skip the one-million-point case")
    args = p.parse_args(argv)
    load = pose_load(args.poses)
    big = None if args.no_million else million()
    RESULTS.mkdir(exist_ok=True)
    text = report(load, big)
    from facerig.io import atomic_write
    with atomic_write(RESULTS / "load.md", "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
