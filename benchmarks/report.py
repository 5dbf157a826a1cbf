"""BENCHMARKS.md and the scaling plot, from the benchmarks' JSON results."""

from __future__ import annotations

from pathlib import Path

from .scaling import BIND_PIECES
from .timing import fit_exponent

# Timed paths of the plot and the exponent fits: label → seconds from a scaling result.
PATHS = {
    "bind + factorize + solve 4 maps (library)": lambda r: r["param"]["library"],
    "factorize + solve (floor, cholespy)": lambda r: r["param"]["floor"],
    "spsolve per map (naive)": lambda r: r["param"]["naive"],
    "solve 4 maps (binding.solve)": lambda r: r["param"]["solve4"],
    "bare 4-column solve": lambda r: r["param"]["floor_solve"],
    "rig.pose per frame": lambda r: r["rig"]["pose"],
    "bare solves (N,9) + (N,3)": lambda r: r["rig"]["solve9"] + r["rig"]["solve3"],
}


def _ms(t: float) -> str:
    return f"{1e3 * t:.1f}" if t < 1 else f"{1e3 * t:,.0f}"


def _table(header: list[str], rows: list[list], align: str | None = None) -> list[str]:
    align = align or "|".join(["---"] + ["---:"] * (len(header) - 1))
    return ["| " + " | ".join(header) + " |", f"|{align}|",
            *("| " + " | ".join(str(c) for c in row) + " |" for row in rows), ""]


def _series(results: list[dict], fn) -> tuple[list[int], list[float]]:
    pts = [(r["param"]["points"], fn(r)) for r in results if _has(r, fn)]
    return [p for p, _ in pts], [t for _, t in pts]


def _has(r: dict, fn) -> bool:
    try:
        fn(r)
        return True
    except KeyError:
        return False


def exponents(face: list[dict]) -> dict[str, float]:
    """Fitted k of time ∝ N^k for each path over the built-in face sizes (≥ 3 sizes)."""
    out = {}
    for label, fn in PATHS.items():
        n, t = _series(face, fn)
        if len(n) >= 3:
            out[label] = fit_exponent(n, t)
    return out


def plot(face: list[dict], ict: dict | None, path: Path) -> None:
    """Time against points, log-log, one line per path; the ICT head as stars."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for k, (label, fn) in enumerate(PATHS.items()):
        color = f"C{k}"
        n, t = _series(face, fn)
        ax.loglog(n, t, "o-", color=color, label=label)
        if ict is not None and _has(ict, fn):
            ax.loglog([ict["param"]["points"]], [fn(ict)], "*", color=color, markersize=13)
    ax.set_xlabel("mesh points (built-in face: dots; ICT head: stars)")
    ax.set_ylabel("seconds (median)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("facerig: time against points")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _nodes(rig: dict) -> list[tuple[str, float, float]]:
    """(node, ms per frame, share) of the nodes that computed, largest first."""
    stats = {n: s for n, s in rig["stats"].items() if s["computes"]}
    total = sum(s["seconds"] for s in stats.values())
    rows = [(n, s["seconds"] / rig["frames"], s["seconds"] / total) for n, s in stats.items()]
    return sorted(rows, key=lambda r: -r[1])


def headlines(results: list[dict], face: list[dict], edits: dict) -> list[str]:
    """The few numbers the issue asks for, with the goals they meet or miss."""
    out = []
    over = [f"{r['label']} {r['param']['library'] / r['param']['floor']:.2f}×" for r in results]
    out.append("Bind + factorize + solve 4 maps over the bare cholespy factorize + solve of the same "
               "matrix (the floor): " + ", ".join(over) + ".")
    naive = [f"{r['param']['naive'] / r['param']['floor']:.1f}×" for r in results]
    out.append("Naive `spsolve` per map over the floor: " + ", ".join(naive) + ".")
    ks = exponents(face)
    if ks:
        out.append("Scaling exponents (time ∝ N^k): " + ", ".join(
            f"{label} {k:.2f}" for label, k in ks.items()) + ".")
    if "error" not in edits:
        t = edits["times"]["weight edit, maps re-solved"]
        out.append(f"Weight edit on the {edits['label']} ({edits['points']:,} points): maps re-solved in "
                   f"{_ms(t)} ms (goal ≤ 10 ms: {'met' if t <= 0.010 else 'missed'}), "
                   f"{_ms(edits['times']['weight edit + pose'])} ms with the pose it triggers.")
    for r in results:
        if "rig" in r and r["size"] == "ict":
            g = r["rig"]
            ratio = g["pose"] / (g["solve9"] + g["solve3"])
            out.append(f"Face rig on the {r['label']}: {1 / g['pose']:.0f} poses/s (goal ≥ 30: "
                       f"{'met' if g['pose'] <= 1 / 30 else 'missed'}); a frame takes {ratio:.2f}× its two "
                       f"bare solves (goal ≤ 1.5: {'met' if ratio <= 1.5 else 'missed'}).")
    return ["## Headlines", "", *(f"- {line}" for line in out), ""]


def parametrization_section(results: list[dict], face: list[dict]) -> list[str]:
    """Parametrization against its baselines, the exponents, and the bind breakdown."""
    rows, pieces = [], []
    for r in results:
        p = r["param"]
        rows.append([r["label"], f"{p['points']:,}", f"{p['samples']:,}", p["rounds"], _ms(p["library"]),
                     _ms(p["floor"]), f"{p['library'] / p['floor']:.2f}", _ms(p["naive"]),
                     f"{p['naive'] / p['floor']:.1f}", _ms(p["solve4"]), _ms(p["net_weights"]),
                     _ms(p["floor_solve"]),
                     f"{p['solve4'] / p['floor_solve']:.2f}"])
        pieces.append([r["label"], *(_ms(p["pieces"][k]) for k in (*BIND_PIECES, "other")),
                       _ms(p["bind"])])
    lines = ["## Parametrization: bind + factorize + solve 4 maps", "",
             "Library = `Binding(mesh, net)` + `binding.solve(binding.S @ net.weight_matrix())`; "
             "floor = `SparseCholesky(binding.A).solve(rhs)` (cholespy, the same matrix and "
             "right-hand side); naive = `scipy.sparse.linalg.spsolve(binding.A, rhs[:, k])` per map, "
             "no reuse. Solve 4 maps = the `binding.solve(...)` line alone, including "
             "`net.weight_matrix()` (the auto-smooth solve on the net, shown separately); bare solve = "
             "`binding.factor.solve(rhs)`. All interleaved round by round in one process; medians; ms.", ""]
    lines += _table(["mesh", "points", "samples", "rounds", "library", "floor", "library / floor", "naive",
                     "naive / floor", "solve 4 maps", "of which net weights", "bare solve",
                     "solve / bare"], rows)
    ks = exponents(face)
    if ks:
        lines += ["Fitted scaling exponents k (time ∝ N^k, least squares on log-log over the built-in "
                  "face sizes):", ""]
        lines += _table(["path", "k"], [[label, f"{k:.2f}"] for label, k in ks.items()])
    lines += ["### Where bind time goes (ms)", "",
              "Timed inside `Binding(...)` by wrapping the functions it calls (AABB trees = "
              "`SurfaceLocator(...)` construction for groups of mesh parts the curvenet holds no tree "
              "for (a net rooted on one part lends the binding its own tree, so this is often 0); "
              "closest points = the queries); other = B from the closest points, components, "
              "`L + κBᵀB`, held rows (each a median over the runs, so the row need not add up exactly).", ""]
    lines += _table(["mesh", *BIND_PIECES, "other", "bind"], pieces)
    return lines


def rig_section(results: list[dict]) -> list[str]:
    """Per-frame ``rig.pose`` against the bare solves, and the ICT head's per-node times."""
    rows, failed = [], []
    for r in results:
        if "rig" not in r:
            failed.append(f"- {r['label']}: `rigs.face.build` raised {r.get('rig_error', 'not run')}")
            continue
        g = r["rig"]
        bare = g["solve9"] + g["solve3"]
        top = ", ".join(f"{n} {100 * s:.0f} %" for n, _, s in _nodes(g)[:3])
        rows.append([r["label"], f"{r['param']['points']:,}", f"{g['build']:.2f}", _ms(g["pose"]),
                     f"{1 / g['pose']:.0f}", _ms(bare), f"{g['pose'] / bare:.2f}", top])
    lines = ["## Face rig evaluation", "",
             "`rig.pose(smile_l=…)` per frame (one control changed, cached graph), against the two "
             "bare triangular solves the Profile Mover needs per frame (`binding.factor.solve` on "
             "random (N, 9) and (N, 3) right-hand sides), interleaved in one process; medians. "
             "Goals: ≥ 30 poses/s on the ICT head, pose / bare ≤ 1.5.", ""]
    lines += _table(["mesh", "points", "build (s)", "pose (ms)", "poses/s", "bare solves (ms)",
                     "pose / bare", "largest node shares"], rows)
    lines += failed + ([""] if failed else [])
    for r in results:
        if "rig" in r and r["size"] == "ict":
            lines += [f"Per node on the {r['label']} (`rig.graph.stats()` over {r['rig']['frames']} frames):", ""]
            lines += _table(["node", "ms per frame", "share"],
                            [[n, _ms(t), f"{100 * s:.1f} %"] for n, t, s in _nodes(r["rig"])])
    return lines


def memory_section(results: list[dict]) -> list[str]:
    """Peak RSS per size (one fresh process each)."""
    lines = ["## Memory", "",
             "Peak RSS (`ru_maxrss`) of a fresh `python -m benchmarks.scaling --size N --json` "
             "process: the parametrization benchmark and the rig build + poses at that size.", ""]
    return lines + _table(["mesh", "points", "peak RSS (MB)"],
                          [[r["label"], f"{r['param']['points']:,}", f"{r['peak_rss_mb']:.0f}"]
                           for r in results])


def edits_section(edits: dict) -> list[str]:
    """Interactive edits against a full rebuild."""
    if "error" in edits:
        return ["## Interactive edits", "", f"Not measured: {edits['error']}", ""]
    rows = []
    for k, t in edits["times"].items():
        nodes = edits["nodes"].get(k, {})
        where = ", ".join(f"{n} {_ms(s)}" for n, s in sorted(nodes.items(), key=lambda x: -x[1])[:3])
        rows.append([k, _ms(t), f"{100 * edits['fraction'][k]:.2f} %", where or "—"])
    return [f"## Interactive edits on the {edits['label']}", "",
            f"{edits['points']:,} points (mouth opened). Wall time per edit (median of interleaved "
            f"rounds) and as a fraction of a full rebuild (`rigs.face.build`, {edits['rebuild']:.2f} s). "
            f"Factorizations during the edits: {edits['factorizations_during_edits']}. "
            "Goal: a weight edit re-solves in ≤ 10 ms ('maps re-solved': the edit and the pull of "
            "`parametrize`, i.e. the net's auto-smooth (`net_maps`) and the 4-map solve).", "",
            *_table(["edit", "ms", "of a rebuild", "main nodes (ms per edit, medians of the same calls)"], rows)]


def export_section(export: dict) -> list[str]:
    """USD export against ``np.save``."""
    if "error" in export:
        return ["## Export", "", f"Not measured: {export['error']}", ""]
    rows = [[k, _ms(t), f"{export['ratio'][k]:.1f}", f"{export['mb'][k]:.1f}"]
            for k, t in export["times"].items()]
    return ["## Export", "",
            f"{export['frames']} frames on the {export['label']} ({export['points']:,} points), "
            "`facerig.usd.write_animation` to `.usdc` against `np.save` of the same (T, N, 3) "
            "float64 frames, interleaved; medians.", "",
            *_table(["writer", "ms", "× np.save", "MB"], rows)]


def write(path: Path, machine: dict, results: list[dict], edits: dict, export: dict,
          others: list[str], plot_path: Path, notes: list[str]) -> None:
    """Write BENCHMARKS.md.

    Parameters
    ----------
    path : Path
    machine : dict
        From :func:`benchmarks.timing.machine`.
    results : list of dict
        :func:`benchmarks.scaling.measure` per size (built-in face sizes, then the ICT head).
    edits, export : dict
        From :mod:`benchmarks.edits` and :mod:`benchmarks.export` (or ``{"error": ...}``).
    others : list of str
        Markdown of the other benchmarks' result files (included a heading level down).
    plot_path : Path
        The scaling plot, linked relative to ``path``.
    notes : list of str
        Anything left out (sizes skipped for the time budget, benchmarks that failed).
    """
    face = [r for r in results if r["size"] != "ict"]
    ict = next((r for r in results if r["size"] == "ict"), None)
    plot(face, ict, plot_path)
    v = ", ".join(f"{k} {x}" for k, x in machine["versions"].items())
    lines = ["# Benchmarks", "",
             f"Machine: `os.cpu_count()` = {machine['cpu_count']}, Python {machine['python']}; {v}. "
             f"Measured {machine['date']} by `python -m benchmarks`, on a shared machine (other jobs "
             "ran): every comparison is a ratio against a baseline run in the same process, "
             "interleaved, medians of repeats.", ""]
    lines += headlines(results, face, edits)
    if ict is not None:
        p = ict["param"]
        lines += [f"## Parametrization on the ICT head ({p['points']:,} points, {p['parts']} parts)", "",
                  f"The face template refit on the neutral, mouth opened ({p['control_points']} control "
                  f"points, {p['curves']} curves, {p['samples']:,} samples at density 5); "
                  f"{p['unreached']} unreached components held at the fill value.", ""]
        rows = [["bind (rasterize, closest points, L, L + κBᵀB) + factorize (cholespy)", _ms(p["bind"])],
                ["solve all 4 maps (u, v, radial, depth) in one call", _ms(p["solve4"])]]
        if edits.get("label") == ict["label"]:
            rows.append(["re-solve after a weight edit (no refactorization), up to the maps",
                         _ms(edits["times"]["weight edit, maps re-solved"])])
        lines += _table(["step", "ms"], rows, "---|---:")
    lines += parametrization_section(results, face)
    lines += ["![time against points](benchmarks/results/scaling.png)", ""]
    lines += rig_section(results) + edits_section(edits) + memory_section(results)
    lines += export_section(export)
    if notes:
        lines += ["## Left out", "", *(f"- {n}" for n in notes), ""]
    for text in others:
        # One heading level down, and image links relative to the repo root.
        body = [("#" + l if l.startswith("#") else l).replace("](", "](benchmarks/results/")
                if "](" in l and "://" not in l or l.startswith("#") else l
                for l in text.strip().splitlines()]
        lines += [*body, ""]
    path.write_text("\n".join(lines).rstrip() + "\n")
