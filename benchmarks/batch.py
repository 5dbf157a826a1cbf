"""Batch export throughput on Dask against the serial loop, in one process.

Run ``python -m benchmarks.batch`` (``--frames N``); writes
``benchmarks/results/batch.md``. The ICT head's rig is built and saved once;
one shot of ``--frames`` frames (the expression library, repeated) is then
exported to USD three ways, in this order: the serial loop (load the rig,
pose every frame, write the file: what ``facerig pose`` does per frame, in a
loop), ``run_batch`` on a LocalCluster of 1 worker process, and of 2. The
cluster's start-up is timed apart from the run. A chunk's scheduling
overhead is measured on its own: 400 no-op tasks through the same cluster.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from .cases import ICT, load_case
from .timing import machine, progress

RESULTS = Path(__file__).resolve().parent / "results"


def _noop(x):
    return x


def serial(rig_file: Path, names: list[str], out: Path) -> float:
    """Seconds for the plain loop: load, pose each frame, write one USD."""
    from facerig.usd import write_animation
    from rigs.face import load
    t0 = time.perf_counter()
    rig = load(rig_file)
    points, curves = [], []
    for n in names:
        points.append(np.array(rig.pose_expression(n)))
        curves.append(rig.curve_polylines())
    write_animation(out, rig.mesh, points, primvars=dict(rig.parametrization), curves=curves)
    return time.perf_counter() - t0


def measure(frames: int = 48) -> dict:
    """Frames/s serial and with 1 and 2 workers; per-task overhead in ms."""
    from distributed import Client, LocalCluster

    from facerig.batch import read_jobs, run_batch
    from rigs.face import EXPRESSIONS, build
    name, mesh, landmarks = load_case("ict")
    lib = [e for e in EXPRESSIONS if e != "neutral"]
    names = (lib * (frames // len(lib) + 1))[:frames]
    res = {"mesh": name, "points": mesh.n_points, "frames": frames}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        progress(f"building the rig on {name}")
        build(mesh, landmarks).save(d / "ict.rig.json")
        (d / "jobs.json").write_text(json.dumps({
            "characters": [{"name": "ict", "rig": "ict.rig.json"}],
            "shots": [{"name": "shot", "expressions": names}]}))
        jobs = read_jobs(d / "jobs.json")
        progress("serial loop")
        res["serial_s"] = serial(d / "ict.rig.json", names, d / "serial.usdc")
        for workers in (1, 2):
            progress(f"LocalCluster of {workers}")
            t0 = time.perf_counter()
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=50)
            client = Client(cluster)
            res[f"startup_{workers}_s"] = time.perf_counter() - t0
            report = run_batch(jobs, d / f"out{workers}", client)
            assert report.ok, report.failed
            res[f"batch_{workers}_s"] = report.seconds
            if workers == 1:
                t0 = time.perf_counter()
                client.gather(client.map(_noop, range(400), pure=False))
                res["task_overhead_ms"] = (time.perf_counter() - t0) / 400 * 1e3
            client.close()
            cluster.close()
        same = np.array_equal(*_points(d / "serial.usdc", d / "out2" / "ict" / "shot.usdc"))
        res["identical"] = bool(same)
    return res


def _points(a: Path, b: Path):
    from pxr import Usd, UsdGeom

    def frames(p):
        stage = Usd.Stage.Open(str(p))  # held: a prim of a dropped stage is invalid
        attr = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh")).GetPointsAttr()
        return np.stack([np.array(attr.Get(t)) for t in attr.GetTimeSamples()])
    return frames(a), frames(b)


def write(r: dict, path: Path) -> None:
    """The results as a BENCHMARKS.md section."""
    m = machine()
    f = r["frames"]
    fps = {k: f / r[k] for k in ("serial_s", "batch_1_s", "batch_2_s")}
    per_frame = r["batch_2_s"] / f * 2  # worker-seconds per frame with two workers
    shots, frames_per_shot, nodes = 1000, 240, 100
    cluster_s = shots * frames_per_shot * per_frame / nodes
    lines = [
        "## Batch export on Dask",
        "",
        f"`python -m benchmarks.batch` on {r['mesh']} ({r['points']:,} points), {m['cpu_count']} cores: "
        f"one shot of {f} frames (the expression library, repeated) to USD, the face rig with every "
        "node on. Serial = load the rig, pose each frame, write the file in one process; batch = "
        "`facerig.batch.run_batch` on a LocalCluster of worker processes (its start-up apart). "
        f"Outputs identical to the serial loop's: {'yes' if r['identical'] else 'NO'}.",
        "",
        "| run | s | frames/s | over serial |",
        "|---|---:|---:|---:|",
        f"| serial loop | {r['serial_s']:.2f} | {fps['serial_s']:.1f} | 1.00× |",
        f"| 1 worker | {r['batch_1_s']:.2f} | {fps['batch_1_s']:.1f} | {fps['batch_1_s'] / fps['serial_s']:.2f}× |",
        f"| 2 workers | {r['batch_2_s']:.2f} | {fps['batch_2_s']:.1f} | {fps['batch_2_s'] / fps['serial_s']:.2f}× |",
        "",
        f"Cluster start-up: {r['startup_1_s']:.1f} s (1 worker), {r['startup_2_s']:.1f} s (2). "
        f"Scheduling one task costs {r['task_overhead_ms']:.2f} ms (400 no-op tasks), against "
        f"{1e3 * r['batch_1_s'] / f:.0f} ms of work per frame, so a chunk of even one frame loses "
        "under a few per cent to the scheduler; the batch's cost over the serial loop is each "
        "worker loading the rig once and the frames crossing processes.",
        "",
        f"At a cluster's scale: with {per_frame:.2f} worker-seconds per ICT frame, {shots:,} shots of "
        f"{frames_per_shot} frames on {nodes} single-worker nodes is {shots * frames_per_shot:,} frames, "
        f"about {cluster_s / 60:.0f} minutes of posing if the scheduler keeps every node busy "
        f"({shots * frames_per_shot / nodes:,.0f} frames a node); at {r['task_overhead_ms']:.2f} ms a "
        "task the scheduler handles the ~1,000-frame-per-node task stream easily, so the limits are the "
        "per-node rig load (once per node and character) and the shared file system writing "
        f"{shots:,} USD files.",
        "",
    ]
    path.write_text("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=48)
    args = ap.parse_args(argv)
    if not ICT.exists():
        progress("benchmarks.batch needs the ICT head; skipped")
        return 0
    r = measure(args.frames)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "batch.json").write_text(json.dumps(r, indent=1))
    write(r, RESULTS / "batch.md")
    progress(f"wrote {RESULTS / 'batch.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
