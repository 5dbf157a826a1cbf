"""The face rig's clean-up nodes, before and after a change, in one run: ``python -m benchmarks.cleanup``.

"Before" is the lip-contact and untangle code of a git revision (``--before``,
by default the last one before the incremental untangle), loaded from
``git show`` into a scratch directory and swapped into the same rig as the
current nodes, built with the same settings; the mover and everything up to
the contact node are shared. Per size, a sweep of ``smile_l`` (one control
changed a frame, cached graph) alternates before and after frame by frame,
with the bare solves the Profile Mover needs between them; on the ICT head,
100 random poses (two to five controls at uniform random values, seed 0)
are timed the same way and both variants' outputs compared on the same
inputs. Writes ``benchmarks/results/cleanup.md``.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .cases import RESULTS, ROOT, load_case
from .timing import machine, progress, timed

#: The revision before the incremental untangle and the compiled ray casts.
BEFORE = "3649c46de421e37475c9805800411156d5d5922c"
NODES = ("poser", "mover", "out", "contact", "untangle")


def load_before(rev: str, scratch: Path) -> tuple:
    """The ``LipContact`` and ``Untangle`` classes of revision ``rev``.

    Their modules are written to ``scratch`` and imported under other names;
    the node classes' registration is left out (the current ones hold the
    names), which changes nothing the benchmark calls.
    """
    out = []
    for path, name in (("deformers/contact.py", "LipContact"), ("deformers/untangle.py", "Untangle")):
        got = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True, text=True)
        if got.returncode:
            raise SystemExit(f"benchmarks.cleanup: git show {rev}:{path} failed: {got.stderr.strip()}")
        src = got.stdout
        file = scratch / f"before_{Path(path).stem}.py"
        file.write_text(src.replace("@register_node\n", ""))
        spec = importlib.util.spec_from_file_location(file.stem, file)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[file.stem] = mod
        spec.loader.exec_module(mod)
        out.append(getattr(mod, name))
    return tuple(out)


class Variants:
    """One rig, its clean-up nodes switchable between the current code and ``before``."""

    def __init__(self, rig, before: tuple):
        self.rig = rig
        self.c_node, self.u_node = rig.graph.nodes["contact"], rig.graph.nodes["untangle"]
        c, u = self.c_node.contact, self.u_node.untangle
        LipContact, Untangle = before
        self.nodes = {"after": (c, u),
                      "before": (LipContact(c.mesh, c.flags, c.depth, c.margin, c.proximity, c.iterations, c.rings),
                                 Untangle(u.mesh, u.faces, u.rings, u.iterations, u.patience))}
        self.flip = 0

    def pose(self, which: str, values: dict) -> tuple[float, dict]:
        """Seconds of ``rig.pose(**values)`` with the ``which`` nodes, and per node seconds.

        The values are scaled by 1 − 1e-12 every other call, so the graph's
        cache never answers.
        """
        self.c_node.contact, self.u_node.untangle = self.nodes[which]
        self.flip ^= 1
        g = self.rig.graph
        g.reset_stats()
        cpu = time.process_time()
        t, _ = timed(lambda: self.rig.pose(**{k: v * (1 - 1e-12 * self.flip) for k, v in values.items()}))
        self.cpu = time.process_time() - cpu
        return t, {n: s["seconds"] for n, s in g.stats().items() if n in NODES}


def sweep(v: Variants, frames: int) -> dict:
    """``smile_l`` frames, before and after alternating, bare solves between."""
    rig = v.rig
    rng = np.random.default_rng(0)
    n = rig.mesh.n_points
    R9, R3, R12 = (rng.standard_normal((n, k)) for k in (9, 3, 12))
    factor = rig.binding.factor
    rig.pose()
    times = {k: [] for k in ("before", "after", "bare", "solve12", "before_cpu", "after_cpu")}
    nodes = {k: {m: [] for m in NODES} for k in ("before", "after")}
    for f in range(frames + 1):
        value = float(0.5 + 0.5 * np.sin(0.7 * (f + 1)))
        for which in ("before", "after"):
            t, per = v.pose(which, {"smile_l": value})
            if f:  # the first frame warms the caches
                times[which].append(t)
                times[f"{which}_cpu"].append(v.cpu)
                for m in NODES:
                    nodes[which][m].append(per.get(m, 0.0))
        t9, _ = timed(lambda: factor.solve(R9))
        t3, _ = timed(lambda: factor.solve(R3))
        t12, _ = timed(lambda: factor.solve(R12))
        if f:
            times["bare"].append(t9 + t3)
            times["solve12"].append(t12)
    out = {k: float(np.median(t)) for k, t in times.items()}
    out["nodes"] = {k: {m: float(np.median(t)) for m, t in d.items()} for k, d in nodes.items()}
    out["frames"] = frames
    return out


def random_poses(v: Variants, count: int, seed: int = 0) -> dict:
    """Random poses, before and after each; worst and median times, and how the outputs compare."""
    rig = v.rig
    rng = np.random.default_rng(seed)
    controls = list(rig.controls.values())
    times = {"before": [], "after": [], "before_cpu": [], "after_cpu": []}
    untangle_equal, contact_diff = 0, 0.0
    (c1, u1), (c0, u0) = v.nodes["after"], v.nodes["before"]
    for _ in range(count):
        pick = rng.choice(len(controls), size=rng.integers(2, 6), replace=False)
        values = {controls[i].name: float(rng.uniform(controls[i].min, controls[i].max)) for i in pick}
        for which in ("before", "after"):
            times[which].append(v.pose(which, values)[0])
            times[f"{which}_cpu"].append(v.cpu)
        P = rig.graph.get("out.points")
        contact_diff = max(contact_diff, float(np.abs(c1.apply(P) - c0.apply(P)).max()))
        Q = rig.graph.get("contact.points")
        untangle_equal += bool(np.array_equal(u1.apply(Q), u0.apply(Q)))
    return {"count": count, **{f"{k}_worst": float(np.max(t)) for k, t in times.items()},
            **{f"{k}_median": float(np.median(t)) for k, t in times.items()},
            "untangle_equal": untangle_equal, "contact_diff": contact_diff / rig.frame.half_width}


def measure(size: str, before: tuple, frames: int, poses: int) -> dict:
    """Build the rig at ``size``; the sweep, and on ICT the random poses."""
    from rigs.face import build
    label, mesh, landmarks = load_case(size)
    progress(f"cleanup: {label}, build")
    t_build, rig = timed(lambda: build(mesh, landmarks))
    v = Variants(rig, before)
    progress(f"cleanup: {label}, {frames} frames before and after")
    out = {"label": label, "points": rig.mesh.n_points, "build": t_build, "sweep": sweep(v, frames)}
    if poses:
        progress(f"cleanup: {label}, {poses} random poses before and after")
        out["random"] = random_poses(v, poses)
    return out


def report(rows: list[dict], rev: str) -> str:
    """The markdown section."""
    m = machine()
    ms = lambda s: f"{1e3 * s:,.1f}"  # noqa: E731
    lines = ["# Face rig performance: the clean-up nodes", "",
             f"Machine: `os.cpu_count()` = {m['cpu_count']}, Python {m['python']}, {m['date']}; a shared machine. "
             f"Before = lip contact and untangle at `{rev[:10]}`, after = this tree, swapped in turn into one rig "
             "(`python -m benchmarks.cleanup`). `rig.pose(smile_l=…)` per frame, before and after alternating "
             "frame by "
             "frame, medians; CPU = the process's CPU time over the same calls (less moved by other jobs than the wall "
             "time, since waiting for a core does not count); bare = the two triangular solves a Profile Mover frame "
             "needs (`binding.factor.solve` of (N, 9) then (N, 3)), solve ×12 = one (N, 12) solve, both timed between "
             "the frames.", "",
             "| mesh | points | frames | pose before (ms) | pose after (ms) | poses/s before | poses/s after | "
             "CPU before (ms) | CPU after (ms) | bare (ms) | after / bare | after / solve ×12 |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        s = r["sweep"]
        lines.append(f"| {r['label']} | {r['points']:,} | {s['frames']} | {ms(s['before'])} | {ms(s['after'])} | "
                     f"{1 / s['before']:.0f} | {1 / s['after']:.0f} | {ms(s['before_cpu'])} | {ms(s['after_cpu'])} | "
                     f"{ms(s['bare'])} | {s['after'] / s['bare']:.2f} | "
                     f"{s['after'] / s['solve12']:.2f} |")
    lines += ["", "Per node, ms per frame (medians over the same frames; `graph.stats()`):", "",
              "| mesh | " + " | ".join(f"{n} before | {n} after" for n in ("contact", "untangle"))
              + " | mover | rest |",
              "|---|" + "---:|" * 6]
    for r in rows:
        b, a = r["sweep"]["nodes"]["before"], r["sweep"]["nodes"]["after"]
        rest = sum(a[n] for n in ("poser", "out"))
        lines.append(f"| {r['label']} | {ms(b['contact'])} | {ms(a['contact'])} | {ms(b['untangle'])} | "
                     f"{ms(a['untangle'])} | {ms(a['mover'])} | {ms(rest)} |")
    rand = [r for r in rows if "random" in r]
    if rand:
        lines += ["", "Random poses (two to five controls at uniform random values, seed 0), each posed before and "
                  "after; the outputs compared on the same node inputs:", "",
                  "| mesh | poses | worst before (ms) | worst after (ms) | median before | median after | "
                  "worst CPU before | worst CPU after | untangle identical | "
                  "contact largest difference (half widths) |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rand:
            q = r["random"]
            lines.append(f"| {r['label']} | {q['count']} | {ms(q['before_worst'])} | {ms(q['after_worst'])} | "
                         f"{ms(q['before_median'])} | {ms(q['after_median'])} | {ms(q['before_cpu_worst'])} | "
                         f"{ms(q['after_cpu_worst'])} | {q['untangle_equal']} / {q['count']} | "
                         f"{q['contact_diff']:.1e} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--before", default=BEFORE, help="git revision of the 'before' nodes")
    p.add_argument("--sizes", default="ict,25000,100000", help="comma-separated: ict and/or built-in face sizes")
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--poses", type=int, default=100, help="random poses on the ICT head")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        before = load_before(args.before, Path(scratch))
        rows = []
        for size in args.sizes.split(","):
            big = size != "ict" and int(size) >= 200_000
            rows.append(measure(size, before, 5 if big else args.frames, args.poses if size == "ict" else 0))
    text = report(rows, args.before)
    RESULTS.mkdir(exist_ok=True)
    from facerig.io import atomic_write
    with atomic_write(RESULTS / "cleanup.md", "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
