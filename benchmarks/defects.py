"""Face defects: creases, held mouth parts and mirror symmetry: ``python -m benchmarks.defects``.

On the four meshes (the built-in face at 5,000 points, ICT, the MakeHuman
head, MediaPipe): how many skin edges each pose creases
(:func:`facerig.quality.new_creases`: faces meeting at more than 60° in the
pose, under 30° at rest) at ``jaw_open`` 1 and over the expression library,
at the Profile Mover's output and at the rig's; on ICT, how many of the
mouth parts' points its own jawOpen sculpt leaves still move with the jaw
(more than 10 % of the chin's drop); and the largest mirror error of the
left / right control pairs (:func:`facerig.quality.mirror_error`). Writes
``benchmarks/results/defects.md``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from facerig.io import atomic_write

from .cases import ASSETS, RESULTS
from .timing import machine, progress

PAIRS = [("smile_l", "smile_r"), ("frown_l", "frown_r"), ("upper_lip_raise_l", "upper_lip_raise_r"),
         ("lower_lip_depress_l", "lower_lip_depress_r"), ("lip_stretch_l", "lip_stretch_r")]


def _makehuman_head():
    """The MakeHuman head: body faces with every vertex above y = 5.9, compacted (as the tests cut it)."""
    from facerig.io import read_mesh
    from facerig.mesh import PolyMesh
    body = read_mesh(ASSETS / "makehuman_base" / "base.obj")
    counts, idx = body.face_counts, body.face_indices
    face_of = np.repeat(np.arange(body.n_faces), counts)
    low = np.zeros(body.n_faces, dtype=bool)
    np.logical_or.at(low, face_of, (body.points[idx, 1] <= 5.9) | (idx > 13379))
    keep = ~low[face_of]
    used = np.unique(idx[keep])
    remap = np.full(body.n_points, -1)
    remap[used] = np.arange(len(used))
    return PolyMesh(body.points[used], counts[~low], remap[idx[keep]])


def rigs():
    """(name, rig) for the four meshes, the ones whose files are missing left out."""
    from facerig.io import read_mesh
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(5000)
    yield "built-in face (5k)", build(mesh, default_landmarks(mesh))
    cases = (("ICT head", "ict_facekit", lambda: read_mesh(ASSETS / "ict_facekit" / "generic_neutral_mesh.obj")),
             ("MakeHuman head", "makehuman_base", _makehuman_head),
             ("MediaPipe face", "mediapipe_canonical",
              lambda: read_mesh(ASSETS / "mediapipe_canonical" / "canonical_face_model.obj")))
    for name, folder, load in cases:
        if (ASSETS / folder / "landmarks.json").exists():
            yield name, build(load(), ASSETS / folder / "landmarks.json")


def creases(rig) -> dict:
    """New creases at jaw_open 1 and over the library, at the mover's output and the rig's."""
    from facerig.quality import new_creases
    m = rig.mesh
    skin = m.face_components == m.components[rig.metadata["seam_upper"][0]]
    count = lambda node: int(new_creases(m, rig.graph.get(node), skin).sum())  # noqa: E731
    rig.pose(jaw_open=1.0)
    out = {"jaw_mover": count("mover.points"), "jaw": int(new_creases(m, rig.pose(jaw_open=1.0), skin).sum()),
           "library_mover": 0, "library": 0, "worst": ("", 0)}
    for name in rig.expressions:
        P = rig.pose_expression(name)
        out["library_mover"] += count("mover.points")
        c = int(new_creases(m, P, skin).sum())
        out["library"] += c
        if c > out["worst"][1]:
            out["worst"] = (name, c)
    return out


def symmetry(rig) -> float:
    """The largest mirror error (% of the motion) over the left / right control pairs."""
    from facerig.quality import mirror_error, mirror_partner
    fr = rig.frame
    rest = fr.to_local(rig.mesh.points)
    partner = mirror_partner(rest, 1e-3 * fr.half_width)
    return 100.0 * max(mirror_error(rest, fr.to_local(rig.pose(**{l: 1.0})), fr.to_local(rig.pose(**{r: 1.0})),
                                    partner) for l, r in PAIRS)


def gums(rig) -> dict:
    """ICT's mouth parts against its jawOpen sculpt: points it leaves still that move, points it moves that lag."""
    from facerig.io import read_mesh
    sculpt = read_mesh(ASSETS / "ict_facekit" / "jawOpen.obj").points
    m, held, fr = rig.mesh, rig.binding.held, rig.frame
    loc = fr.to_local(m.points)
    mouth = held & (np.abs(loc[:, 0]) < 2 * fr.half_width) & (loc[:, 1] < 1.5 * fr.half_width)
    chin = rig.metadata["landmark_vertices"]["chin"]
    ds = np.linalg.norm(sculpt - m.points, axis=1)
    P = rig.pose(jaw_open=1.0)
    d = np.linalg.norm(P - m.points, axis=1)
    T = rig.graph.get("jaw.transforms")
    M = T[1] @ np.linalg.inv(T[0])
    rigid = np.linalg.norm(m.points @ M[:3, :3].T + M[:3, 3] - m.points, axis=1)
    still = mouth & (ds < 0.01 * ds[chin])
    moving = mouth & (ds > 0.5 * ds[chin])
    return {"mouth": int(mouth.sum()), "still": int(still.sum()),
            "still_moving": int((still & (d > 0.1 * d[chin])).sum()),
            "still_max": float(d[still].max() / d[chin]),
            "moving": int(moving.sum()), "moving_lagging": int((moving & (d < 0.99 * rigid)).sum())}


def measure() -> dict:
    rows = []
    for name, rig in rigs():
        progress(f"defects: {name}")
        row = {"mesh": name, **creases(rig), "symmetry": symmetry(rig)}
        if name == "ICT head":
            row["gums"] = gums(rig)
        rows.append(row)
    return {"rows": rows}


#: The same measures before this work: at commit 3649c46, and at main 2226583
#: (which had new expressions and a new smile), as (label, file).
BEFORE = (("commit 3649c46", RESULTS / "defects_before.json"),
          ("main 2226583, with its new expressions", RESULTS / "defects_before_main.json"))


def markdown(res: dict, before: list | None = None) -> str:
    lines = ["## Face defects", "",
             f"Machine: `os.cpu_count()` = {machine()['cpu_count']}. New creases = skin edges whose two "
             "faces meet at more than 60° in the pose but under 30° at rest (`facerig.quality.new_creases`), "
             "at the Profile Mover's output and at the rig's (after gate, lip contact and untangle). "
             "Mirror error = the largest "
             "`facerig.quality.mirror_error` of smile, frown, upper-lip raise, lower-lip depress and "
             "lip stretch, left against right, in % of the motion.", "",
             "| mesh | jaw_open 1: mover | jaw_open 1: rig | library: mover | library: rig | worst expression "
             "| mirror error (%) |",
             "|---|---:|---:|---:|---:|---|---:|"]
    row = lambda r: (f"| {r['mesh']} | {r['jaw_mover']} | {r['jaw']} | {r['library_mover']} | "  # noqa: E731
                     f"{r['library']} | {r['worst'][0]} ({r['worst'][1]}) | {r['symmetry']:.3f} |")
    lines += [row(r) for r in res["rows"]]
    first = []
    for label, data, path in before or []:
        lines += ["", f"Before ({label}; the same measures, `benchmarks/results/{path}`):", "", lines[4], lines[5]]
        lines += [row(r) for r in data["rows"]]
        first = first or data["rows"]
    for label, rows in (("", res["rows"]), ("Before: ", first)):
        g = next((r["gums"] for r in rows if r.get("gums")), None)
        if g:
            lines += ["", label + "ICT's mouth parts (teeth, gums, palate, tongue: "
                      f"{g['mouth']:,} held points) at "
                      f"jaw_open 1 against its jawOpen sculpt: of the {g['still']:,} the sculpt leaves still, "
                      f"{g['still_moving']:,} move more than 10 % of the chin's drop (at most "
                      f"{100 * g['still_max']:.0f} %); of the {g['moving']:,} it moves, {g['moving_lagging']:,} "
                      "follow the jaw by less than 99 %."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    res = measure()
    with atomic_write(RESULTS / "defects.json", "w") as f:
        json.dump(res, f, indent=1)
    before = [(label, json.loads(f.read_text()), f.name) for label, f in BEFORE if f.exists()]
    text = markdown(res, before)
    with atomic_write(RESULTS / "defects.md", "w") as f:
        f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
