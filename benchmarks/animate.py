"""Animation export: ``facerig animate`` on the ICT head from a 10 s Live Link Face take.

The ICT face rig is built with its clean-up nodes (lip contact, untangle)
and saved; a 10 s take at 60 fps (601 frames: jaw, smile, funnel and pucker
curves overlapping, plus eye, brow and head columns the rig ignores) is
written as CSV. Then, in one process:

- the command itself, ``facerig animate RIG --arkit TAKE.csv --out T.usdc``
  (read the CSV, load the rig, pose every frame with its curvenet, write one
  ``.usdc``): end-to-end frames per second, wall clock and CPU time;
- the baseline: the same 601 control dicts through ``rig.pose`` alone, on the
  loaded rig (the cost the rig's own nodes set);
- the pieces: CSV read, ``bake`` (poses + curvenet), USD write;
- memory: peak RSS of two fresh processes writing the same take, the command
  (frames streamed into the file, :class:`facerig.usd.AnimationWriter`) and
  ``bake`` then ``write_animation`` (every frame held), each child's own
  ``VmHWM``.

The machine is shared, so CPU seconds (``time.process_time``) are given next
to wall seconds. Run ``python -m benchmarks.animate``; writes
``benchmarks/results/animate.md`` and prints it.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .timing import machine, peak_rss_mb, progress

RESULTS = Path(__file__).resolve().parent / "results"
SECONDS, RATE = 10.0, 60

SHAPES = ("EyeBlinkLeft EyeBlinkRight BrowInnerUp JawForward JawRight JawLeft JawOpen MouthClose MouthFunnel "
          "MouthPucker MouthRight MouthLeft MouthSmileLeft MouthSmileRight MouthFrownLeft MouthFrownRight "
          "MouthStretchLeft MouthStretchRight MouthPressLeft MouthPressRight MouthLowerDownLeft "
          "MouthLowerDownRight MouthUpperUpLeft MouthUpperUpRight CheekPuff HeadYaw HeadPitch HeadRoll").split()


def take_csv(path: Path) -> int:
    """Write the benchmark's take; returns its number of frames."""
    n = int(SECONDS * RATE) + 1
    t = np.arange(n) / RATE
    curves = {
        "JawOpen": 0.5 - 0.5 * np.cos(2 * np.pi * t / 2.5),
        "MouthSmileLeft": 0.5 - 0.5 * np.cos(2 * np.pi * t / 3.3),
        "MouthSmileRight": 0.5 - 0.5 * np.cos(2 * np.pi * t / 4.1),
        "MouthFunnel": 0.6 * np.clip(np.sin(2 * np.pi * t / 5.0), 0, 1),
        "MouthPucker": 0.6 * np.clip(-np.sin(2 * np.pi * t / 5.0), 0, 1),
        "EyeBlinkLeft": (np.sin(2 * np.pi * t / 1.7) > 0.95).astype(float),
        "HeadYaw": 0.2 * np.sin(t),
    }
    rows = ["Timecode,BlendShapeCount," + ",".join(SHAPES)]
    for k in range(n):
        sec = 12 * 3600 + k // RATE
        tc = f"{sec // 3600:02d}:{sec // 60 % 60:02d}:{sec % 60:02d}:{k % RATE:02d}.000"
        rows.append(tc + f",{len(SHAPES)}," + ",".join(
            f"{curves[s][k]:.5f}" if s in curves else "0" for s in SHAPES))
    path.write_text("\n".join(rows) + "\n")
    return n


def clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def since(t0: tuple[float, float]) -> tuple[float, float]:
    w, c = clock()
    return w - t0[0], c - t0[1]


def whole(rig_path: str, take_path: str, out: str) -> None:
    """The held-frames path, for the memory comparison: bake every frame, then write them."""
    from facerig.animation import bake, read_arkit_csv
    from facerig.usd import write_animation
    from rigs.face import load
    from rigs.face.arkit import ARKIT, arkit_controls, canonical_name
    rig = load(rig_path)
    take = read_arkit_csv(take_path, rename=lambda h: c if (c := canonical_name(h)) in ARKIT else None)
    ranges = {k: (c.min, c.max) for k, c in rig.controls.items()}
    points, nets = bake(rig, [arkit_controls(w, ranges=ranges) for w in take.sample()])
    write_animation(out, rig.mesh, points, primvars=dict(rig.parametrization), curves=nets, fps=take.rate)


_PEAK_WRAPPER = """
import atexit, runpy, sys
def report():
    hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')][0].split()[1]
    sys.__stdout__.write('peak-kB ' + hwm + chr(10))
atexit.register(report)
module, sys.argv = sys.argv[1], sys.argv[1:]
runpy.run_module(module, run_name='__main__', alter_sys=True)
"""


def child_peak_mb(module: str, args: list[str]) -> float:
    """Peak RSS (MB) of ``python -m module args`` in a fresh process.

    Read from the child's own ``VmHWM`` at exit: a child's ``ru_maxrss``
    starts at its parent's size (Linux carries the pre-exec high-water mark
    over), which here is the large benchmark process itself.
    """
    import subprocess
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", _PEAK_WRAPPER, module, *args], cwd=root, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    peak = [line for line in proc.stdout.splitlines() if line.startswith("peak-kB ")]
    if proc.returncode != 0 or not peak:
        raise RuntimeError(f"python -m {module} {' '.join(args)} exited with {proc.returncode}")
    return int(peak[-1].split()[1]) / 1024.0


def measure() -> dict:
    from facerig import cli
    from facerig.animation import bake, read_arkit_csv
    from facerig.usd import write_animation
    from rigs.face import build, load
    from rigs.face.arkit import ARKIT, arkit_controls, canonical_name

    from .cases import load_case
    label, mesh, landmarks = load_case("ict")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        progress(f"animate: building the face rig on the {label} (clean-up nodes on)")
        rig = build(mesh, landmarks)
        rig.save(tmp / "ict.rig.json")
        n = take_csv(tmp / "take.csv")
        progress(f"animate: the command on a {SECONDS:g} s take at {RATE} fps ({n} frames)")
        t0 = clock()
        with contextlib.redirect_stderr(io.StringIO()):
            status = cli.main(["animate", str(tmp / "ict.rig.json"), "--arkit", str(tmp / "take.csv"),
                               "--out", str(tmp / "take.usdc")])
        command = since(t0)
        assert status == 0
        size = (tmp / "take.usdc").stat().st_size / 2 ** 20

        progress("animate: the pieces and the pose-only baseline")
        t0 = clock()
        take = read_arkit_csv(tmp / "take.csv", rename=lambda h: c if (c := canonical_name(h)) in ARKIT else None)
        read = since(t0)
        rig = load(tmp / "ict.rig.json")
        ranges = {k: (c.min, c.max) for k, c in rig.controls.items()}
        frames = [arkit_controls(w, ranges=ranges) for w in take.sample()]
        rig.pose(**frames[0])  # warm the caches, as the command's first frame does
        t0 = clock()
        for f in frames:
            rig.pose(**f)
        baseline = since(t0)
        t0 = clock()
        points, nets = bake(rig, frames)
        baked = since(t0)
        t0 = clock()
        write_animation(tmp / "again.usdc", rig.mesh, points, primvars=dict(rig.parametrization), curves=nets,
                        fps=take.rate)
        written = since(t0)
        del points, nets
        progress("animate: peak memory of the streamed command and of the held frames, one process each")
        rig_file, take_file = str(tmp / "ict.rig.json"), str(tmp / "take.csv")
        peaks = {"streamed": child_peak_mb("facerig", ["animate", rig_file, "--arkit", take_file,
                                                       "--out", str(tmp / "s.usdc")]),
                 "held": child_peak_mb("benchmarks.animate", ["--whole", rig_file, take_file, str(tmp / "h.usdc")])}
    return {"label": label, "points": rig.mesh.n_points, "frames": n, "command": command, "read": read,
            "load": os.getloadavg()[0],
            "baseline": baseline, "bake": baked, "write": written, "mb": size, "rss": peak_rss_mb(),
            "nodes": [k for k in ("contact", "untangle") if k in rig.graph.nodes], "peaks": peaks}


def markdown(r: dict) -> str:
    from facerig.usd import AnimationWriter
    n = r["frames"]
    fps = lambda s: n / s  # noqa: E731
    m = machine()
    rows = [
        ("`facerig animate` end to end (read, load rig, pose, curvenet, write streamed)", r["command"]),
        ("baseline: `rig.pose` alone, same frames", r["baseline"]),
        ("`facerig.animation.bake` (pose + curvenet per frame)", r["bake"]),
        ("CSV read (`read_arkit_csv`)", r["read"]),
        ("USD write (`write_animation`, .usdc, maps + curvenet + st + subsets)", r["write"]),
    ]
    lines = [
        "## Animation export",
        "",
        f"Machine: {m['cpu_count']} cores (shared), Python {m['python']}, usd-core {m['versions']['usd-core']}, "
        f"{m['date']}. "
        "Produced by `python -m benchmarks.animate`.",
        "",
        f"{r['label']} ({r['points']:,} points), face rig with clean-up nodes ({', '.join(r['nodes'])}); "
        f"a {SECONDS:g} s Live Link Face take at {RATE} fps ({n} frames, {len(SHAPES)} columns). "
        "Wall seconds move with the other work on the machine; CPU seconds less so.",
        "",
        "| step | wall s | CPU s | frames/s (wall) | frames/s (CPU) | × baseline (wall) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for k, (name, (w, c)) in enumerate(rows):
        # Rates only for the steps that pose every frame.
        rate = (f"{fps(w):.1f} | {fps(c):.1f}") if k < 3 else "– | –"
        lines.append(f"| {name} | {w:.2f} | {c:.2f} | {rate} | {w / r['baseline'][0]:.2f} |")
    cpu = r["command"][1]
    pk = r["peaks"]
    lines += ["", f"Output {r['mb']:.1f} MB; load average {r['load']:.1f} at the end of the run.", "",
              f"Peak RSS writing the take, one fresh process each: `facerig animate` (frames streamed into the "
              f"file) {pk['streamed']:.0f} MB, `bake` then `write_animation` (every frame held) "
              f"{pk['held']:.0f} MB ({pk['held'] / pk['streamed']:.2f} ×); the streamed process holds at most the "
              f"{AnimationWriter.SAVE_EVERY} frames between two saves of the file, the other all of them.", "",
              f"Per frame the rig's own nodes are the cost: in CPU time `bake` (posing plus the curvenet) is "
              f"{r['bake'][1] / r['baseline'][1]:.2f} × `rig.pose` alone, reading the take "
              f"{r['read'][1] / r['baseline'][1]:.3f} × and writing the USD {r['write'][1] / r['baseline'][1]:.2f} ×. "
              f"The command runs at {n / cpu:.0f} frames/s of CPU time ({n / cpu / 20:.1f} × the 20 frames/s "
              "asked for). CPU seconds count every thread, so on an idle machine the wall-clock rate should be about "
              "that; here it is lower by the share of the two cores the run got.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--whole"]:
        whole(*argv[1:4])
        return 0
    r = measure()
    text = markdown(r)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "animate.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
