# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact-model benchmarks: pack and reconstruct time of the AE, SPE and
Boundary models at 10k/50k/200k faces, SPE on a 100k-point cloud, the
SPE candidate search by KD-tree against brute force (Eq. 4.1), and the
pack-success / miss-rate table on the corpus of hard meshes (tests/corpus).

The same 1000-point patch (bench/core.py's ellipse on a bumpy sphere) is
packed by each model.  Prints a Markdown table (median ms); ``--write FILE``
puts it into docs/benchmarks.md.  Nothing is asserted.
"""
import argparse
import pathlib
import sys
import time

import numpy as np
from scipy.spatial import cKDTree

ROOT = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT.parent / "tests"))
from core import bumpy_sphere, machine, patch_points, timed  # noqa: E402  (loads the extension)
from contact_edit_ext.contact_edit import (AEPatch, BoundaryPatch, ContactEditError, PointCloud,  # noqa: E402
                                           SPEPatch, SurfaceMesh)


def fresh_mesh(V, F):
    return SurfaceMesh(V, F)         # no warm caches carried between models


def mesh_rows(n_faces, repeat):
    V, F = bumpy_sphere(n_faces)
    f, b = patch_points(SurfaceMesh(V, F))
    rows = {}
    for name, cls, kw in (("AE", AEPatch, {}), ("SPE", SPEPatch, {}), ("Boundary", BoundaryPatch, {})):
        mesh = fresh_mesh(V, F)
        t0 = time.perf_counter()
        p = cls.from_points(mesh, f, b, **kw)        # first pack: builds the mesh's caches
        cold = (time.perf_counter() - t0) * 1e3
        pack, _ = timed(lambda: cls.from_points(mesh, f, b, **kw), repeat)
        rec, out = timed(lambda: p.reconstruct(), repeat)
        n_out = len(out[0]) if isinstance(out, tuple) else len(out)
        rows[name] = (cold, pack, rec, n_out)
    return len(F), rows


def cloud_rows(n_points, repeat):
    i = np.arange(n_points) + 0.5
    phi, th = np.arccos(1 - 2 * i / n_points), np.pi * (1 + 5 ** 0.5) * i
    P = np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    cloud = PointCloud(P)
    h = cloud.spacing
    idx = np.flatnonzero((P[:, 0] / (18 * h)) ** 2 + (P[:, 1] / (6 * h)) ** 2 < 1)
    idx = idx[P[idx, 2] > 0][:1000]
    t0 = time.perf_counter()
    p = SPEPatch.from_points(cloud, idx)
    cold = (time.perf_counter() - t0) * 1e3
    pack, _ = timed(lambda: SPEPatch.from_points(cloud, idx), repeat)
    rec, out = timed(lambda: p.reconstruct(), repeat)
    return cloud, p, (cold, pack, rec, len(out))


def search_rows(n_candidates, n_queries, repeat):
    rng = np.random.default_rng(0)
    C = rng.uniform(-1, 1, (n_candidates, 2))
    q = rng.uniform(-1, 1, (n_queries, 2))
    kd, j1 = timed(lambda: cKDTree(C).query(q)[1], repeat)

    def brute():
        out = np.empty(len(q), np.int64)
        for s in range(0, len(q), 256):         # chunks keep the (q x C) block in memory
            d = ((q[s:s + 256, None, :] - C[None]) ** 2).sum(-1)
            out[s:s + 256] = np.argmin(d, axis=1)
        return out
    bf, j2 = timed(brute, max(1, repeat // 2))
    assert np.array_equal(j1, j2)
    return kd, bf


def _reason(msg):
    """A refusal message without its numbers (to count refusals by cause)."""
    import re
    return re.sub(r"[-+]?\d[\d.e+-]*", "#", str(msg))[:90]


def quality_rows(n_patches, meshes=None):
    """Pack-success / miss-rate on the corpus: per mesh and model, seeded
    painted patches (tests/fuzz/inputs.patch_points: one island along the
    edge graph before a 0.2 h jitter) packed and reconstructed.  AE: error =
    distance of each reconstructed point from where it was painted, in h; flagged = ``missed``.  SPE reconstructs mesh
    vertices: a point is "beyond" when its vertex is farther than its own
    nearest vertex + half its face's longest edge (tests/fuzz/checks.py
    spe_tolerance); flagged = ``foldover``.  Boundary: "beyond"
    = vertices of the painted area (faces with three painted vertices, pieces over 10 % of
    its area: tests/fuzz/checks.py painted_core) left outside the area.  Returns rows of
    (mesh, faces, model, attempted, ok, refusals {reason: count},
    % flagged, % beyond 0.05 h unflagged, max error h or None)."""
    from corpus import defects, geometry
    from fuzz import checks, inputs
    corpus = dict(geometry.ALL)
    if defects.HANDS.exists():
        corpus["allegro_wrapper"] = lambda: defects.real_hand_wrapper("allegro", cells=45)[:2]
    rows = []
    for name, make in corpus.items():
        if meshes and name not in meshes:
            continue
        mesh = SurfaceMesh(*make())
        h = mesh.mean_edge_length
        pts = [inputs.patch_points(mesh, s, connected=True) for s in range(n_patches)]
        for model, cls in (("AE", AEPatch), ("SPE", SPEPatch), ("Boundary", BoundaryPatch)):
            ok, refusals, n_pts, n_flag, n_beyond, worst = 0, {}, 0, 0, 0, 0.0
            for f, b in pts:
                try:
                    p = cls.from_points(mesh, f, b)
                    rf, rb = p.reconstruct()
                except ContactEditError as e:
                    refusals[_reason(e)] = refusals.get(_reason(e), 0) + 1
                    continue
                ok += 1
                if model == "Boundary":
                    painted = np.zeros(mesh.n_vertices, bool)
                    painted[mesh.nearest_vertices(f, b)] = True
                    want = checks.painted_core(mesh, painted)
                    out = ~np.isin(want, p.region_vertices())
                    n_pts += len(want)
                    n_beyond += int(out.sum())
                    continue
                flag = checks.flagged(p, len(f))
                e = np.linalg.norm(mesh.positions(rf, rb) - mesh.positions(f, b), axis=1) / h
                if model == "AE":
                    beyond = e > checks.TOL_H
                else:
                    beyond = e > checks.spe_tolerance(mesh, f, b) / h
                n_pts += len(f)
                n_flag += int(flag.sum())
                n_beyond += int((beyond & ~flag).sum())
                worst = max(worst, float(e[~flag].max(initial=0.0)))
            pct = lambda k: 100.0 * k / max(1, n_pts)
            rows.append((name, mesh.n_faces, model, len(pts), ok, refusals, pct(n_flag), pct(n_beyond),
                         None if model == "Boundary" else worst))
            print(f"{name} {model}: {ok}/{len(pts)} packed, {pct(n_flag):.2f} % flagged, "
                  f"{pct(n_beyond):.2f} % beyond unflagged", flush=True)
    return rows


def quality_table(rows):
    lines = ["| mesh | faces | model | packs | succeeded | refused (reason: count) | points flagged | "
             "beyond 0.05 h unflagged | max error (h) |", "|---|---|---|---|---|---|---|---|---|"]
    for name, nf, model, n, ok, ref, flag, beyond, worst in rows:
        why = "; ".join(f"{k}: {v}" for k, v in sorted(ref.items(), key=lambda kv: -kv[1])) or "-"
        lines.append(f"| {name} | {nf} | {model} | {n} | {ok} | {n - ok} ({why}) | "
                     f"{'-' if model == 'Boundary' else f'{flag:.2f} %'} | {beyond:.2f} % | "
                     f"{'-' if worst is None else f'{worst:.3g}'} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[10_000, 50_000, 200_000])
    ap.add_argument("--cloud", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--write", help="write the Markdown table to this file")
    ap.add_argument("--patches", type=int, default=20, help="patches per corpus mesh (quality table)")
    ap.add_argument("--quality-only", action="store_true", help="only the pack-success / miss-rate table")
    args = ap.parse_args(argv)
    qtable = quality_table(quality_rows(args.patches))
    qtext = (f"Pack success and miss rate on the corpus of hard meshes (tests/corpus: coarse irregular "
             f"bumpy blob, genus-4 plate, voxel wrapper of a multi-part hand, and a real robot hand's "
             f"wrapper when ../shared is present), {args.patches} seeded painted patches (40-160 points) "
             f"per mesh (the vertices nearest a random point along the edge graph, jittered by 0.2 h: "
             f"one island, unless the jitter crosses a narrow gap); AE/SPE \"beyond\" excludes flagged "
             f"points (`missed`, `foldover`); for SPE, which reconstructs vertices, it means farther "
             f"than the point's nearest vertex + half its face's longest edge; Boundary "
             f"\"beyond\" = vertices of the painted area (faces with three painted vertices, pieces of "
             f"more than 10 % of its area) left outside the area.\n\n" + qtable)
    if args.quality_only:
        print(qtext)
        return 0
    results = []
    for n in args.sizes:
        nf, rows = mesh_rows(n, args.repeat)
        results.append((nf, rows))
        print(f"{nf} faces: " + ", ".join(f"{k} pack {v[1]:.0f} ms / reconstruct {v[2]:.1f} ms"
                                          for k, v in rows.items()), flush=True)
    cloud, cp, crow = cloud_rows(args.cloud, args.repeat)
    lines = ["| model | surface | first pack (ms) | pack (ms) | reconstruct (ms) | points out |",
             "|---|---|---|---|---|---|"]
    for nf, rows in results:
        for name, (cold, pack, rec, n_out) in rows.items():
            lines.append(f"| {name} | {nf // 1000}k faces | {cold:.0f} | {pack:.0f} | {rec:.1f} | {n_out} |")
    lines.append(f"| SPE | {cloud.n_points // 1000}k-point cloud | {crow[0]:.0f} | {crow[1]:.0f} | "
                 f"{crow[2]:.1f} | {crow[3]} |")
    table = "\n".join(lines)
    srows = ["| candidates | queries | KD-tree (ms) | brute force (ms) | speed-up |", "|---|---|---|---|---|"]
    for nc in (10_000, 100_000):
        kd, bf = search_rows(nc, 1000, args.repeat)
        srows.append(f"| {nc} | 1000 | {kd:.2f} | {bf:.1f} | {bf / kd:.0f}x |")
    stable = "\n".join(srows)
    text = (f"1000-point patch (bench/core.py's ellipse on a bumpy sphere); median of {args.repeat} runs. "
            "\"First pack\" includes building the mesh's caches (AABB, tracer, local solvers); the "
            "Boundary model's output is every vertex of the area.\n\n" + table +
            "\n\nSPE reconstruction search (Eq. 4.1), nearest logmap coordinates:\n\n" + stable +
            "\n\n" + qtext)
    print(text)
    if args.write:
        from _report import write_block
        write_block(args.write, "bench/models.py",
                    f"## Contact models (`make bench`, bench/models.py)\n\nMachine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
