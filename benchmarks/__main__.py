"""Run every benchmark and (re)write BENCHMARKS.md: ``python -m benchmarks [--quick]``.

Scaling sizes run one per fresh subprocess (``python -m benchmarks.scaling
--size N --json``) so each peak RSS is its own; the edit and export
benchmarks run in this process; the Profile Mover and load benchmarks, owned
elsewhere, run through their own entry points and their result files are
included. Progress goes to stderr. Budget: under 10 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import json
import runpy
import subprocess
import sys
import time

from . import edits, export, report
from .cases import RESULTS, ROOT, SIZES
from .timing import machine, progress

# Benchmarks owned by others: module, arguments for its main(), result file.
OTHERS = (("benchmarks.profile_mover", [], "profile_mover.md"),
          ("benchmarks.intersect", [], "intersect.md"),
          ("benchmarks.load", [], "load.md"),
          ("benchmarks.view", [], "view.md"),
          ("benchmarks.batch", [], "batch.md"),
          ("benchmarks.structural", ["--sizes", "ict,100000,400000"], "structural.md"),
          ("benchmarks.defects", [], "defects.md"))
BUDGET = 600.0


def run_size(size: str) -> dict:
    """One scaling size in a fresh subprocess; its JSON result."""
    proc = subprocess.run([sys.executable, "-m", "benchmarks.scaling", "--size", size, "--json"],
                          cwd=ROOT, stdout=subprocess.PIPE, text=True, check=True)
    return json.loads(proc.stdout)


def run_other(module: str, argv: list[str]) -> None:
    """Run another engineer's benchmark: its ``main(argv)``, else the module as a script."""
    with contextlib.redirect_stdout(sys.stderr):
        mod = importlib.import_module(module)
        if callable(getattr(mod, "main", None)):
            mod.main(argv)
        else:
            saved, sys.argv = sys.argv, [module, *argv]
            try:
                runpy.run_module(module, run_name="__main__")
            finally:
                sys.argv = saved


def guarded(name: str, fn, notes: list[str]) -> dict:
    """``fn()``, or ``{"error": ...}`` (also noted) if it raises."""
    try:
        return fn()
    except Exception as e:  # a failed benchmark is reported, the others still run
        msg = f"{type(e).__name__}: {e}"
        notes.append(f"{name} failed: {msg}")
        progress(f"{name} failed: {msg}")
        return {"error": msg}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the two smallest sizes and the ICT head only")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    RESULTS.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    results = []
    for size in [str(s) for s in (SIZES[:2] if args.quick else SIZES)] + ["ict"]:
        progress(f"scaling --size {size} ({time.perf_counter() - start:.0f} s so far)")
        try:
            results.append(run_size(size))
        except subprocess.CalledProcessError as e:
            notes.append(f"scaling --size {size} failed (exit {e.returncode}); see stderr")
    (RESULTS / "scaling.json").write_text(json.dumps(results, indent=1))
    progress("edits on the ICT head")
    edit = guarded("edits on the ICT head", edits.measure, notes)
    if "error" in edit:
        progress("edits on the built-in face (25k) instead")
        edit = guarded("edits on the built-in face (25k)", lambda: edits.measure("25000"), notes)
    (RESULTS / "edits.json").write_text(json.dumps(edit, indent=1))
    progress("export on the ICT head")
    exp = guarded("export", export.measure, notes)
    (RESULTS / "export.json").write_text(json.dumps(exp, indent=1))
    others = []
    for module, other_argv, result in OTHERS:
        if importlib.util.find_spec(module) is None:
            notes.append(f"`{module}` does not exist yet")
            continue
        progress(f"{module} {' '.join(other_argv)} ({time.perf_counter() - start:.0f} s so far)")
        if "error" not in guarded(module, lambda: run_other(module, other_argv) or {}, notes):
            others.append((RESULTS / result).read_text())
    report.write(ROOT / "BENCHMARKS.md", machine(), results, edit, exp, others,
                 RESULTS / "scaling.png", notes)
    total = time.perf_counter() - start
    progress(f"wrote BENCHMARKS.md in {total:.0f} s" + (f" (over the {BUDGET:.0f} s budget)" if total > BUDGET else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
