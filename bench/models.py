# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact-model benchmarks: pack and reconstruct time of the AE, SPE and
Boundary models at 10k/50k/200k faces, SPE on a 100k-point cloud, and the
SPE candidate search by KD-tree against brute force (Eq. 4.1).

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
from core import bumpy_sphere, machine, patch_points, timed  # noqa: E402  (loads the extension)
from contact_edit_ext.contact_edit import (AEPatch, BoundaryPatch, PointCloud, SPEPatch,  # noqa: E402
                                           SurfaceMesh)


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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[10_000, 50_000, 200_000])
    ap.add_argument("--cloud", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--write", help="write the Markdown table to this file")
    args = ap.parse_args(argv)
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
            "\n\nSPE reconstruction search (Eq. 4.1), nearest logmap coordinates:\n\n" + stable)
    print(text)
    if args.write:
        from _report import write_block
        write_block(args.write, "bench/models.py",
                    f"## Contact models (`make bench`, bench/models.py)\n\nMachine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
