# SPDX-License-Identifier: GPL-3.0-or-later
"""Core benchmarks (issue: foundation): AE patch operations at 10k/50k/200k faces.

A 1000-point patch with a ~50-point axis on a bumpy sphere.  Prints a table of
median times (ms) and ratios to the budgets; ``--write FILE`` also writes it
as Markdown with the machine it ran on.  Not a test: nothing is asserted.
"""
import argparse
import pathlib
import platform
import statistics
import sys
import time

import numpy as np
from scipy.spatial import ConvexHull

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from extpath import load_extension  # noqa: E402

load_extension()
from contact_edit_ext.contact_edit import AEPatch, SurfaceMesh, tangent  # noqa: E402
from contact_edit_ext.contact_edit.ae import axis_through, default_axis_points, _patch_region  # noqa: E402

BUDGET_MS = {"axis retrace": 2, "full reconstruct": 30, "pack": 1000, "transfer": 50, "default axis": 200}


def bumpy_sphere(n_faces, seed=0):
    n = n_faces // 2 + 2
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5 ** 0.5) * i
    P = np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    P += np.random.default_rng(seed).normal(0, 0.2 / np.sqrt(n), P.shape)
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    F = ConvexHull(P).simplices
    nrm = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, P[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    r = 1 + 0.05 * np.sin(4 * P[:, 0]) * np.cos(3 * P[:, 1])
    return P * r[:, None], F


def patch_points(mesh, n=1000, axis_h=36.0, width_h=12.0, seed=1):
    """n surface points in a (axis_h x width_h) h ellipse around the north pole."""
    h = mesh.mean_edge_length
    rng = np.random.default_rng(seed)
    C = mesh.positions(np.arange(mesh.n_faces), np.full((mesh.n_faces, 3), 1 / 3))
    u = np.column_stack([C[:, 0] / (0.5 * axis_h * h), C[:, 1] / (0.5 * width_h * h)])
    near = np.flatnonzero(((u ** 2).sum(axis=1) < 1) & (C[:, 2] > 0))
    f = rng.choice(near, n)
    return f, rng.dirichlet([1, 1, 1], n)


def timed(fn, repeat=5):
    ts = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e3, out


def raw_traces(mesh, patch):
    """The same geodesics with bare potpourri3d calls (no end recovery)."""
    st = patch.axis_state()
    k = patch.point_axis
    f, b, d = tangent.rotate(mesh, st.faces[k], st.bary[k], st.dirs[k], patch.point_theta)
    tr = mesh.tracer.bound_tracer
    ax = patch.axis
    lengths = [float(ax.lengths.sum())]        # straight default axis: one run
    def run():
        tr.trace_geodesic_from_face(int(ax.start_face), ax.start_bary, ax.start_dir * lengths[0], 2 ** 62)
        for fi, bi, di, ri in zip(f.tolist(), b, d, patch.point_r.tolist()):
            if ri > 0:
                tr.trace_geodesic_from_face(fi, bi, di * ri, 2 ** 62)
    return run


def bench(n_faces):
    V, F = bumpy_sphere(n_faces)
    mesh = SurfaceMesh(V, F)
    mesh.tracer, mesh.aabb, mesh.face_frames, mesh.edge_graph   # build caches once (not timed)
    f, b = patch_points(mesh)
    rows = {}
    rows["pack"], patch = timed(lambda: AEPatch.from_points(mesh, f, b), repeat=3)
    def default_axis():
        local = _patch_region(mesh, f, b)
        i, j = default_axis_points(mesh, f, b, local)
        return axis_through(mesh, [(f[i], b[i]), (f[j], b[j])])
    rows["default axis"], _ = timed(default_axis, repeat=3)
    rows["axis retrace"], _ = timed(lambda: patch.copy().rotate(0.01).axis_state(), repeat=20)
    rows["full reconstruct"], _ = timed(patch.reconstruct, repeat=10)
    raw_ms, _ = timed(raw_traces(mesh, patch), repeat=10)
    tgt = SurfaceMesh(*bumpy_sphere(n_faces, seed=5))
    tgt.tracer, tgt.face_frames
    s = tgt.closest_points([[0, 0, 1.05]])
    t = tgt.closest_points([[0.1, 0, 1.0]])
    def transfer():
        q = patch.transfer(tgt, (s[0][0], s[1][0]), (t[0][0], t[1][0]))
        return q
    rows["transfer"], moved = timed(transfer, repeat=5)
    rf, rb = patch.reconstruct()
    err = np.linalg.norm(mesh.positions(rf, rb) - mesh.positions(f, b), axis=1) / mesh.mean_edge_length
    return mesh, patch, rows, raw_ms, err


def irregular_bumpy(n_faces, seed=3, amp=0.08, lobes=30):
    """A hard mesh: convex hull of random points on the sphere (irregular
    triangles of very different sizes and shapes), with Gaussian bumps."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n_faces // 2 + 2, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    F = ConvexHull(P).simplices
    nrm = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, P[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    C = rng.normal(size=(lobes, 3))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    hgt = rng.uniform(-amp, amp, lobes)
    r = 1 + (hgt * np.exp(-((P[:, None, :] - C[None]) ** 2).sum(axis=2) / 0.08)).sum(axis=1)
    return P * r[:, None], F


def bench_hard(n_faces=200_000):
    """Pack a 1000-point patch on an irregular bumpy mesh (ms, error)."""
    mesh = SurfaceMesh(*irregular_bumpy(n_faces))
    mesh.tracer, mesh.aabb, mesh.face_frames, mesh.edge_graph
    f, b = patch_points(mesh)
    ms, patch = timed(lambda: AEPatch.from_points(mesh, f, b), repeat=3)
    return mesh, ms, patch


def bench_spe_origin(n_faces=10_000):
    """SPE pack / reconstruct with the origin inside a face vs on a vertex."""
    from contact_edit_ext.contact_edit import SPEPatch
    mesh = SurfaceMesh(*bumpy_sphere(n_faces))
    mesh.tracer, mesh.aabb, mesh.face_frames
    f, b = patch_points(mesh, n=1000, axis_h=20, width_h=12)
    i = int(np.argmin(np.linalg.norm(mesh.positions(f, b) - [0, 0, 1.05], axis=1)))
    fo = int(f[i])
    vo, vb = mesh.vertex_points([mesh.F[fo, 0]])
    out = {}
    for name, origin in (("face origin", (fo, np.full(3, 1 / 3))), ("vertex origin", (int(vo[0]), vb[0]))):
        pack_ms, p = timed(lambda: SPEPatch.from_points(mesh, f, b, origin=origin), repeat=3)
        rec_ms, _ = timed(p.reconstruct, repeat=3)
        out[name] = (pack_ms, rec_ms)
    return out


def machine():
    import potpourri3d
    import scipy
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os
    return (f"{platform.system()} {platform.machine()}, {cpu}, {os.cpu_count()} cores; Python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
            f"potpourri3d {getattr(potpourri3d, '__version__', '1.4.0')}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[10_000, 50_000, 200_000])
    ap.add_argument("--write", help="write the Markdown table to this file")
    ap.add_argument("--hard-faces", type=int, default=200_000, help="faces of the irregular bumpy mesh")
    args = ap.parse_args(argv)
    results = []
    for n in args.sizes:
        mesh, patch, rows, raw, err = bench(n)
        results.append((mesh, patch, rows, raw, err))
        print(f"{mesh.n_faces} faces: {patch.count} points, {patch.axis.count} axis points, "
              f"reconstruct/raw tracing = {rows['full reconstruct'] / raw:.2f}x, "
              f"pack->reconstruct error median {np.median(err):.1e} h, max {err.max():.1e} h", flush=True)
    ops = list(BUDGET_MS)
    head = "| operation | budget (ms) | " + " | ".join(f"{r[0].n_faces // 1000}k faces: ms (ratio)" for r in results) + " |"
    sep = "|" + "---|" * (2 + len(results))
    lines = [head, sep]
    for op in ops:
        cells = [f"{r[2][op]:.2f} ({r[2][op] / BUDGET_MS[op]:.2f})" for r in results]
        lines.append(f"| {op} | {BUDGET_MS[op]} | " + " | ".join(cells) + " |")
    lines.append("| reconstruct / raw potpourri3d tracing (target <= 2x) | - | " +
                 " | ".join(f"{r[2]['full reconstruct'] / r[3]:.2f}x (raw {r[3]:.2f} ms)" for r in results) + " |")
    lines.append("| pack -> reconstruct error, median / max (h) | - | " +
                 " | ".join(f"{np.median(r[4]):.1e} / {r[4].max():.1e}" for r in results) + " |")
    lines.append("| patch points / axis points | - | " +
                 " | ".join(f"{r[1].count} / {r[1].axis.count}" for r in results) + " |")
    hard_mesh, hard_ms, hard_patch = bench_hard(args.hard_faces)
    lines.append(f"| pack on an irregular bumpy mesh ({hard_mesh.n_faces // 1000}k faces, budget 1000 ms) | 1000 | "
                 f"{hard_ms:.0f} ({hard_ms / 1000:.2f}); {int(hard_patch.missed.sum())} of {hard_patch.count} "
                 f"points missed, max pack error {hard_patch.pack_error.max():.1e} h |" + " |" * (len(results) - 1))
    spe = bench_spe_origin()
    (fp, fr), (vp, vr) = spe["face origin"], spe["vertex origin"]
    lines.append(f"| SPE pack: face origin / vertex origin (target <= 2x) | - | {fp:.0f} / {vp:.0f} ms "
                 f"({vp / fp:.2f}x) |" + " |" * (len(results) - 1))
    lines.append(f"| SPE reconstruct: face origin / vertex origin (target <= 2x) | - | {fr:.1f} / {vr:.1f} ms "
                 f"({vr / fr:.2f}x) |" + " |" * (len(results) - 1))
    table = "\n".join(lines)
    print(table)
    if args.write:
        sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
        from _report import write_block
        write_block(args.write, "bench/core.py", f"## Core (`make bench`, bench/core.py)\n\nMachine: {machine()}.\n"
                    f"Median wall time; ratio = time / budget (<= 1 meets the budget).\n\n{table}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
