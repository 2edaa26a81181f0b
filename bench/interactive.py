# SPDX-License-Identifier: GPL-3.0-or-later
"""Interactive-editing benchmark: compute time per mouse-move event of drag,
rotate and bend on a ~50k-face hand with a 1000-point fingertip patch
(target <= 16 ms including the overlay update).

* core: the modal state machine's work per event (drag: translate a copy of
  the original + reconstruct; rotate / bend: one step + reconstruct), plus
  the overlay arrays (patch points and axis in world space);
* stored: what a disk event does through Blender (read the patch from the
  object, operate, write the bulk arrays back, overlay arrays), bpy module;
* posed: picking on the evaluated surface (read its positions, map a ray hit
  through face + barycentric to the rest mesh) and the overlay arrays of the
  stored patch on the evaluated surface (what each redraw computes).

Prints a Markdown table (median / 95th percentile ms over the events);
``--write FILE`` puts it into docs/benchmarks.md.
"""
import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "bench"))

TARGET_MS = 16.0


def build_hand(bpy, voxel):
    from assets.build import union_remesh
    from assets.hand import HandSpec, skin_parts
    spec = HandSpec(voxel_size=voxel)
    V, F = union_remesh(bpy, skin_parts(spec), voxel)
    return V, F


def stats(ts):
    ts = np.asarray(ts) * 1e3
    return float(np.median(ts)), float(np.percentile(ts, 95))


def live_drag(bpy, events):
    """Per-event time of a drag of the mug's index-tip patch with Live Solve
    on (the drag state's move, the pair update and the re-solve, the pose
    written to the armature) on the default scene after its first solve."""
    from contact_edit_ext.contact_edit.geodesics import trace
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.grasp import live
    from contact_edit_ext.operators.grasp.settings import settings
    from contact_edit_ext.operators.modal import DragState
    from contact_edit_ext.operators.store import patches
    from assets.contacts import default_mug_pairs
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    patches.store_pairs(hand, mug, default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug),
                                                     mug.location))
    bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand")
    s = settings(bpy.context)
    s.rig, s.hand, s.live_solve = bpy.data.objects["CE_HandRig"], hand, True
    i = next(k for k, it in enumerate(mug.contact_edit.patches) if "index" in it.name)
    item = mug.contact_edit.patches[i]
    members, core = patches.read_group(mug, item)
    counts = [(m.uid, len(m.points)) for m in members]
    sess = live.start(bpy.context, mug, counts)
    ax = core.axis
    L = 0.001 * np.arange(1, events + 1)
    res = trace(core.mesh, np.repeat(ax.start_face, events), np.repeat(ax.start_bary[None], events, axis=0),
                np.repeat(ax.start_dir[None], events, axis=0), L)
    state = DragState(core, None)
    total, solve = [], []
    for f, b in zip(res.faces, res.bary):
        t0 = time.perf_counter()
        pf, pb = state.move(f, b)
        sess.update(counts, pf, pb)
        total.append(time.perf_counter() - t0)
        solve.append(sess.stats()["time_s"])
    return stats(total), stats(solve)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voxel", type=float, default=0.00148, help="hand remesh voxel (m): ~50k faces")
    ap.add_argument("--events", type=int, default=40)
    ap.add_argument("--write")
    args = ap.parse_args(argv)
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext import contact_edit as core
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    from contact_edit_ext.operators.modal import DragState
    from assets.hand import skeleton
    bpy.ops.wm.read_factory_settings(use_empty=True)
    V, F = build_hand(bpy, args.voxel)
    mesh = core.SurfaceMesh(V, F)
    # 1000 points on the index fingertip pad
    b = [x for x in skeleton() if x["name"] == "index.03"][0]
    c = b["head"] + 0.5 * (b["tail"] - b["head"]) + 0.02 * b["z"]
    fc, bc = mesh.closest_points([c])
    C = mesh.positions(np.arange(mesh.n_faces), np.full((mesh.n_faces, 3), 1 / 3))
    near = np.flatnonzero(np.linalg.norm(C - mesh.positions(fc, bc)[0], axis=1) < 0.008)
    rng = np.random.default_rng(0)
    f = rng.choice(near, 1000)
    bb = rng.dirichlet([1, 1, 1], 1000)
    patch = core.AEPatch.from_points(mesh, f, bb)
    M = np.eye(4)

    def overlay(p):
        P = mesh.positions(*p.reconstruct())
        A = mesh.positions(*p.axis_points())
        return P @ M[:3, :3].T + M[:3, 3], A @ M[:3, :3].T + M[:3, 3]

    rows = {}
    # drag: the mouse moves 1 mm per event along the finger
    along = (b["tail"] - b["head"]) / np.linalg.norm(b["tail"] - b["head"])
    a1 = mesh.positions(*patch.axis_points())[0]
    state = DragState(patch)
    ts = []
    for i in range(args.events):
        target = a1 - along * 0.001 * (i + 1)
        t0 = time.perf_counter()
        fh, bh = mesh.closest_points(target[None])          # the pick (a ray hit in the viewport)
        P = mesh.positions(*state.move(fh[0], bh[0]))
        _ = P @ M[:3, :3].T + M[:3, 3]
        ts.append(time.perf_counter() - t0)
    rows["drag (orientation kept along the mouse path, 1 mm per event)"] = stats(ts)
    for name, op in (("rotate (disk step 0.02 rad)", lambda p: p.rotate(0.02)),
                     ("bend (disk step 0.02 rad)", lambda p: p.bend(max(1, p.axis.count // 2), 0.02))):
        p = patch.copy()
        ts = []
        for _ in range(args.events):
            t0 = time.perf_counter()
            op(p)
            overlay(p)
            ts.append(time.perf_counter() - t0)
        rows[name] = stats(ts)
    # through Blender's stored data (what a disk event does)
    obj = bpy.data.objects.new("hand", bridge.mesh_from_arrays(bpy, "hand", V, F))
    bpy.context.scene.collection.objects.link(obj)
    from contact_edit_ext import register
    register()
    from contact_edit_ext.operators.store.patches import edit
    item = patches.new_item(obj, "tip")
    patches.write(obj, item, core.AEPatch.from_points(patches.surface(obj), f, bb))
    ts = []
    for _ in range(args.events):
        t0 = time.perf_counter()
        edit(obj, -1, lambda p: p.rotate(0.02))
        patches.positions(item)
        ts.append(time.perf_counter() - t0)
    rows["rotate through stored data (read, rotate, write, overlay)"] = stats(ts)
    from contact_edit_ext.operators.bridge.surfaces import PosedSurface
    from contact_edit_ext.operators.ui.overlay import overlay_geometry
    hit_f, hit_b = f[:1], bb[:1]
    hit = mesh.positions(hit_f, hit_b)[0]
    ts = []
    for _ in range(args.events):
        t0 = time.perf_counter()
        PosedSurface(obj).from_hit(int(hit_f[0]), hit)
        ts.append(time.perf_counter() - t0)
    rows["pick on the posed surface (evaluated positions + ray hit -> face, bary)"] = stats(ts)
    bpy.context.view_layer.objects.active = obj
    ts = []
    for _ in range(args.events):
        t0 = time.perf_counter()
        overlay_geometry(bpy.context)
        ts.append(time.perf_counter() - t0)
    rows["overlay arrays on the posed surface (one redraw)"] = stats(ts)
    rows["drag + live solve (default hand, mug index-tip patch, 1 mm per event; event total)"], solve_only = \
        live_drag(bpy, args.events)
    rows["  of which the live re-solve (LM, 400-pair subset)"] = solve_only
    lines = ["| event | median (ms) | 95th percentile (ms) | ratio to 16 ms |", "|---|---|---|---|"]
    for k, (med, p95) in rows.items():
        lines.append(f"| {k} | {med:.1f} | {p95:.1f} | {med / TARGET_MS:.2f} |")
    text = (f"Hand of {mesh.n_faces} faces, {patch.count}-point fingertip patch with {patch.axis.count} "
            f"axis points; {args.events} events each.\n\n" + "\n".join(lines))
    print(text)
    if args.write:
        from _report import write_block
        from core import machine
        write_block(args.write, "bench/interactive.py", "## Interactive editing (`make bench`, "
                    f"bench/interactive.py)\n\nMachine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
