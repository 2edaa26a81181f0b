# SPDX-License-Identifier: GPL-3.0-or-later
"""Render the docs pictures of the three contact models (bpy module, headless
Cycles): ``docs/images/model_boundary.png``, ``model_spe.png``, ``model_ae.png``.

* Boundary: a sloppily painted cap with holes on a sphere -> its boundary
  loop (red), root (yellow) and hole-free reconstruction (green); beside it
  the same patch translated and grown 1.4x (non-isometric).
* SPE: a patch packed on a point cloud (grey dots, patch blue, origin black)
  and transferred onto a triangle mesh of the same shape (right).
* AE vs SPE: the tentacle strip of Fig. 4.10 transferred onto a thicker
  cylinder: AE (green) stays on the strip, SPE (red) folds over.
"""
import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "tests" / "unit"))


def reset(bpy):
    bpy.ops.wm.read_factory_settings(use_empty=True)


def boundary_picture(bpy, core, out, samples):
    from render_util import add_mesh, dots, render, stage
    from surfaces import icosphere
    reset(bpy)
    V, F = icosphere(5)
    mesh = core.SurfaceMesh(V, F)
    rng = np.random.default_rng(2)
    ang = np.arccos(np.clip(V @ [0, 0, 1.0], -1, 1))
    mask = (ang < 0.45 + 0.05 * np.sin(5 * np.arctan2(V[:, 1], V[:, 0]))) & (rng.random(len(V)) > 0.04)
    bp = core.BoundaryPatch.fit(mesh, mask, step=2)
    moved = bp.copy().translate(*[x[0] for x in mesh.closest_points([[np.sin(1.1), 0, np.cos(1.1)]])])
    moved.scale(1.4)
    add_mesh(bpy, "sphere", V, F, (0.75, 0.75, 0.78))
    n = mesh.vertex_normals
    for name, p in (("a", bp), ("b", moved)):
        reg = p.region_vertices()
        add_mesh(bpy, f"region_{name}", *dots(V[reg], n[reg], 0.012), (0.15, 0.75, 0.3), smooth=False)
        bpos = mesh.positions(p.faces, p.bary)
        add_mesh(bpy, f"boundary_{name}", *dots(bpos, mesh.normals(p.faces, p.bary), 0.02), (0.9, 0.1, 0.1),
                 smooth=False)
        rpos = mesh.positions([p.root[0]], p.root[1][None])
        add_mesh(bpy, f"root_{name}", *dots(rpos, mesh.normals([p.root[0]], p.root[1][None]), 0.045),
                 (1.0, 0.85, 0.1), smooth=False)
    stage(bpy, (0.45, 0, 0.55), (1.6, -2.6, 1.9), lens=50)
    render(bpy, out / "model_boundary.png", samples)


def spe_picture(bpy, core, out, samples):
    from render_util import add_mesh, dots, render, stage
    from surfaces import icosphere
    reset(bpy)
    n = 6000
    i = np.arange(n) + 0.5
    phi, th = np.arccos(1 - 2 * i / n), np.pi * (1 + 5 ** 0.5) * i
    P = np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    cloud = core.PointCloud(P)
    t = np.arctan2(P[:, 1], P[:, 0])
    idx = np.flatnonzero((np.linalg.norm(P - [0, 0, 1], axis=1) < 0.55) & (np.abs(np.sin(2 * t)) > 0.3))
    sp = core.SPEPatch.from_points(cloud, idx)
    V, F = icosphere(4)
    mesh = core.SurfaceMesh(V, F)
    shift = np.array([2.5, 0, 0])
    st = mesh.closest_points([P[sp.origin]])
    tw = mesh.closest_points([P[sp.toward]])
    moved = sp.transfer(mesh, (st[0][0], st[1][0]), (tw[0][0], tw[1][0]), mirror=False)
    add_mesh(bpy, "cloud", *dots(P, P, 0.012), (0.6, 0.6, 0.62), smooth=False)
    add_mesh(bpy, "patch", *dots(P[idx], P[idx], 0.022), (0.15, 0.35, 0.9), smooth=False)
    add_mesh(bpy, "origin", *dots(P[[sp.origin]], P[[sp.origin]], 0.06), (0.02, 0.02, 0.02), smooth=False)
    add_mesh(bpy, "mesh", V + shift, F, (0.75, 0.75, 0.78))
    f, b = moved.reconstruct()
    Q = mesh.positions(f, b) + shift
    add_mesh(bpy, "patch_mesh", *dots(Q, mesh.normals(f, b), 0.022), (0.15, 0.35, 0.9), smooth=False)
    o = mesh.positions([moved.origin[0]], moved.origin[1][None]) + shift
    add_mesh(bpy, "origin_mesh", *dots(o, o - shift, 0.06), (0.02, 0.02, 0.02), smooth=False)
    stage(bpy, (1.25, 0, 0.4), (0.0, -4.6, 3.2), lens=45)
    render(bpy, out / "model_spe.png", samples)


def ae_picture(bpy, core, out, samples):
    from render_util import add_mesh, dots, render, stage
    from surfaces import tentacle_case
    reset(bpy)
    c = tentacle_case()
    src, tgt, (f, b), axis, start, toward = (c[k] for k in ("src", "tgt", "points", "axis", "start", "toward"))
    ae = core.AEPatch.from_points(src, f, b, axis=axis).transfer(tgt, start, toward, mirror=False)
    sp = core.SPEPatch.from_points(src, f, b, origin=axis[0], toward=axis[1]).transfer(tgt, start, toward,
                                                                                       mirror=False)
    shift = np.array([1.8, 0, 0])
    for name, patch, off, color in (("ae", ae, -shift / 2, (0.15, 0.75, 0.3)), ("spe", sp, shift / 2, (0.9, 0.15, 0.1))):
        add_mesh(bpy, f"cyl_{name}", tgt.V + off, tgt.F, (0.75, 0.75, 0.78))
        pf, pb = patch.reconstruct()
        Q = tgt.positions(pf, pb)
        add_mesh(bpy, f"pts_{name}", *dots(Q + off, tgt.normals(pf, pb), 0.02), color, smooth=False)
    stage(bpy, (0, 0, 0.1), (0.4, -5.5, 1.6), lens=45)
    render(bpy, out / "model_ae.png", samples)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "images"))
    ap.add_argument("--samples", type=int, default=16)
    args = ap.parse_args(argv)
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext import contact_edit as core
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for fn in (boundary_picture, spe_picture, ae_picture):
        fn(bpy, core, out, args.samples)
        print("rendered", fn.__name__, flush=True)


if __name__ == "__main__":
    main()
