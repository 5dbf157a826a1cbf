"""Self-intersection tests and the untangle node: ``python -m benchmarks.intersect``.

``facerig.intersect.triangle_pairs`` against pymeshlab's
``compute_selection_by_self_intersections_per_face`` (VCG's grid and
triangle test, the test suite's reference) on the same posed skins, the two
interleaved in one process; then what the face rig's untangle node costs per
pose on the ICT head, against the pose without it. Writes
``benchmarks/results/intersect.md``.
"""

from __future__ import annotations

import argparse

import numpy as np

from .cases import ICT, RESULTS
from .timing import interleaved, machine, progress


def _folded_face(points: int):
    """The built-in face posed with a corner pull and the jaw, and its skin triangles."""
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(points)
    rig = build(mesh, default_landmarks(mesh), contact=False, untangle=False)
    skin = rig.mesh.face_components == rig.mesh.components[rig.metadata["seam_upper"][0]]
    tri, tri_face = rig.mesh.triangles
    return rig.pose(jaw_open=1.0, smile_l=1.0, funnel=1.0), tri[skin[tri_face]]


def _pymeshlab(P, T):
    import pymeshlab
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=P, face_matrix=T.astype(np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    return ms.current_mesh().face_selection_array()


def detection(sizes=(5_000, 25_000, 100_000), repeat: int = 7) -> list[dict]:
    """Whole-skin detection, ours against pymeshlab's, at several mesh sizes."""
    from facerig.intersect import triangle_pairs
    rows = []
    for n in sizes:
        progress(f"intersect: built-in face {n}")
        P, T = _folded_face(n)
        ours = np.zeros(len(T), dtype=bool)
        ours[triangle_pairs(P, T).ravel()] = True
        same = bool(np.array_equal(ours, _pymeshlab(P, T)))
        t = interleaved({"ours": lambda: triangle_pairs(P, T), "pymeshlab": lambda: _pymeshlab(P, T)}, repeat)
        rows.append({"label": f"built-in face ({n // 1000}k)", "triangles": len(T), "crossing": int(ours.sum()),
                     "same": same, **t})
    return rows


def rig_cost(repeat: int = 15) -> dict:
    """The ICT face rig's untangle node per pose: cost where nothing crosses and where a fold is fixed."""
    from facerig.io import read_mesh
    from rigs.face import build
    progress("intersect: ICT face rig")
    rig = build(read_mesh(ICT / "generic_neutral_mesh.obj"), str(ICT / "landmarks.json"))
    u = rig.graph.nodes["untangle"].untangle
    out = {}
    for name in ("frown", "smile", "lip_press"):
        rig.pose_expression(name)
        P = rig.graph.get("contact.points")
        values = rig.expressions[name]
        flip = [0]

        def pose():
            # Two nearly equal poses in turn, so the graph's cache never answers.
            flip[0] ^= 1
            return rig.pose(**{k: v * (1 - 1e-9 * flip[0]) for k, v in values.items()})

        t = interleaved({"untangle": lambda: u.apply(P), "pose": pose}, repeat)
        fixed = u.apply(P)
        out[name] = {**t, "crossing": int(u.crossing(P).sum()), "left": int(u.crossing(fixed).sum()),
                     "moved": float(np.linalg.norm(fixed - P, axis=1).max() / rig.frame.half_width)}
    return out


def random_poses(rig, count: int, seed: int = 0) -> dict:
    """Random poses (two to five controls at random values): how many have new crossings, before and after untangle."""
    m = rig.mesh
    skin = m.face_components == m.components[rig.metadata["seam_upper"][0]]
    tri, tri_face = m.triangles
    T, T_face = tri[skin[tri_face]], tri_face[skin[tri_face]]

    def crossing_faces(P):
        hit = np.zeros(m.n_faces, dtype=bool)
        hit[T_face[_pymeshlab(P, T)]] = True
        return hit

    rest = crossing_faces(m.points)
    rng = np.random.default_rng(seed)
    controls = list(rig.controls.values())
    before = after = worst = 0
    for _ in range(count):
        pick = rng.choice(len(controls), size=rng.integers(2, 6), replace=False)
        P = rig.pose(**{controls[i].name: float(rng.uniform(controls[i].min, controls[i].max)) for i in pick})
        n0 = (crossing_faces(rig.graph.get("contact.points")) & ~rest).sum()
        n1 = (crossing_faces(P) & ~rest).sum()
        before, after, worst = before + (n0 > 0), after + (n1 > 0), max(worst, int(n1))
    return {"count": count, "before": int(before), "after": int(after), "worst": worst}


def robustness(count: int) -> dict:
    """:func:`random_poses` on the built-in face and the ICT head."""
    from facerig.io import read_mesh
    from rigs import default_face, default_landmarks
    from rigs.face import build
    progress(f"intersect: {count} random poses on the built-in face and ICT")
    face = default_face(5000)
    return {"built-in face (5k)": random_poses(build(face, default_landmarks(face)), count),
            "ICT head": random_poses(build(read_mesh(ICT / "generic_neutral_mesh.obj"), str(ICT / "landmarks.json")),
                                     count)}


def report(rows: list[dict], rig: dict, rand: dict) -> str:
    """The markdown section."""
    m = machine()
    lines = ["# Self-intersection tests", "",
             f"Machine: `os.cpu_count()` = {m['cpu_count']}. `triangle_pairs` (numba grid broad phase) against pymeshlab's "
             "self-intersection selection on the same skin triangles, interleaved; medians. The built-in "
             "face is posed with jaw_open, smile_l and funnel at 1 without contact or untangle, so it folds.", "",
             "| mesh | triangles | crossing | same faces as pymeshlab | ours (ms) | pymeshlab (ms) | pymeshlab / ours |",
             "|---|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['triangles']:,} | {r['crossing']} | {'yes' if r['same'] else 'NO'} | "
                     f"{1e3 * r['ours']:.1f} | {1e3 * r['pymeshlab']:.1f} | {r['pymeshlab'] / r['ours']:.1f}× |")
    lines += ["", "## The untangle node on the ICT face rig", "",
              "Per pose, after the lip-contact node: the untangle node alone (one whole test of the moved "
              "skin, and rounds of smoothing and re-testing where something crosses) against the whole pose "
              "it ends; medians.", "",
              "| expression | faces crossing before | after | largest move (mouth half widths) | untangle (ms) | "
              "whole pose (ms) | share |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for name, r in rig.items():
        lines.append(f"| {name} | {r['crossing']} | {r['left']} | {r['moved']:.3f} | {1e3 * r['untangle']:.1f} | "
                     f"{1e3 * r['pose']:.1f} | {100 * r['untangle'] / r['pose']:.0f} % |")
    lines += ["", "### Random poses", "",
              "Two to five controls at uniform random values in their ranges (seed 0). New self-intersecting "
              "skin faces per pymeshlab, after the contact node and after the untangle node.", "",
              "| mesh | poses | with new crossings after contact | after untangle | most faces left |",
              "|---|---:|---:|---:|---:|"]
    for label, r in rand.items():
        lines.append(f"| {label} | {r['count']} | {r['before']} | {r['after']} | {r['worst']} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smaller meshes, fewer repeats")
    args = p.parse_args(argv)
    rows = detection((2_000, 5_000) if args.quick else (5_000, 25_000, 100_000), 3 if args.quick else 7)
    text = report(rows, rig_cost(5 if args.quick else 15), robustness(20 if args.quick else 100))
    RESULTS.mkdir(exist_ok=True)
    from facerig.io import atomic_write
    with atomic_write(RESULTS / "intersect.md", "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
