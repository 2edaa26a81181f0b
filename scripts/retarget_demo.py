# SPDX-License-Identifier: GPL-3.0-or-later
"""A small, annotated retargeting scene for the Retarget panel (bpy module).

Builds ``assets/retarget_scene.build`` with few frames (default 36 on 18
control points, the motion generator's least: the vertex-animated source
hand ``CE_SourceHand`` lifting the mug over the table, no skeleton),
annotates the generating hand ``CE_Hand`` from its bones (palm and finger
charts, tip and knuckle markers) plus a dense ``markers`` vertex group,
copies them onto the source by topology, fills the Retarget panel (source,
object, table, target ``CE_HandRig``/``CE_Hand``, charts and markers paired
by name, ``n_control``, one process, 3 refinement rounds, 100 pairs per
frame: Retarget takes ~15 s in a window) and saves ``retarget_demo.blend``.
Open it in Blender 5.x (files saved by the bpy 5.0 module do not open in
4.x) and press Retarget in the panel (tests/blender/gui_retarget.py does).

    .venv/bin/python scripts/retarget_demo.py --out out/retarget_demo [--frames 36] [--range 5 28]

``--range`` sets the panel's frame range (scene frames; default the whole
motion).  Prints a JSON summary (file, objects, charts, markers, timings).
World space, metres; sequence frame i is scene frame 1 + i at 24 fps (the
motion lasts 1.5 s; at the test scene's 120 fps its 36 frames would be a
0.3 s grab whose true accelerations exceed the refinement threshold).
"""
import argparse
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
DENSE_WEIGHT = 1000.0        # the dense identity markers define the pose (tests/bpy_module/test_retarget_blender.py)


def annotate(sc, dense=True):
    """Charts and markers on the same-hand target and the source, the panel
    filled in; returns the settings."""
    import bpy
    from contact_edit_ext.operators.retarget import annotations as ann
    from contact_edit_ext.operators.retarget.annotate_ops import pair_by_name
    ob = bpy.data.objects
    hand, arm, src = ob[sc.objects["same_hand"]], ob[sc.objects["same_rig"]], ob[sc.objects["source"]]
    fingers = ann.annotate_from_bones(hand, arm)         # '<finger> axis' patches, 'tip/knuckle <finger>' groups
    groups = [f"{k} {f}" for f in fingers for k in ("tip", "knuckle")]
    if dense:
        ann.bone_markers(hand, arm, per_bone=8)          # vertex group 'markers'
        groups.insert(0, "markers")
    ann.copy_by_topology(hand, src, groups=groups)       # the same points on the vertex-animated source
    s = bpy.context.scene.contact_edit_retarget
    s.source, s.object, s.table = src, ob[sc.objects["object"]], ob[sc.objects["table"]]
    s.target_rig, s.target_hand = arm, hand
    pair_by_name(s)
    if dense:
        m = s.markers.add()
        m.source_patch = m.target_patch = "markers"
        m.weight = DENSE_WEIGHT
    return s


def build(out, n_frames=36, n_control=18, dense=True, rounds=3, max_pairs=100, frame_range=None, fps=24.0):
    """Build, annotate and save; returns the summary dict.  ``rounds``
    (refinement) and ``max_pairs`` (contact pairs per frame) are kept small
    so Retarget runs in seconds (the panel's defaults: 20 and 300)."""
    import bpy
    from assets import retarget_scene
    out = pathlib.Path(out)
    t0 = time.perf_counter()
    sc = retarget_scene.build(out, n_frames=n_frames, n_control=n_control, fps=fps, save=False)
    t_build = time.perf_counter() - t0
    s = annotate(sc, dense)
    s.n_control = n_control
    s.workers = 1
    s.rounds, s.max_pairs = rounds, max_pairs
    if frame_range is not None:
        s.frame_start, s.frame_end = (int(f) for f in frame_range)
    s.measure_every = max(1, n_frames // 4)
    scene = bpy.context.scene
    scene.frame_set(scene.frame_start)
    path = (out / "retarget_demo.blend").resolve()
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return {"blend": str(path), "objects": sc.objects, "frames": int(n_frames), "n_control": int(n_control),
            "rounds": int(rounds), "max_pairs": int(max_pairs),
            "scene_frames": [scene.frame_start, scene.frame_end], "fps": scene.render.fps,
            "panel_frames": [s.frame_start, s.frame_end],
            "charts": [[c.source_patch, c.target_patch] for c in s.charts],
            "markers": [[m.source_patch, m.target_patch, m.weight] for m in s.markers],
            "timings_s": {"build": round(t_build, 2), "total": round(time.perf_counter() - t0, 2)}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "retarget_demo"))
    ap.add_argument("--frames", type=int, default=36)
    ap.add_argument("--control", type=int, default=18)
    ap.add_argument("--fps", type=float, default=24.0)
    ap.add_argument("--range", type=int, nargs=2, default=None, metavar=("START", "END"),
                    help="the panel's frame range (scene frames)")
    ap.add_argument("--no-dense", action="store_true", help="only the tip and knuckle markers")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "scripts"))
    from extpath import load_extension
    load_extension()
    from contact_edit_ext import register
    register()
    print(json.dumps(build(args.out, args.frames, args.control, dense=not args.no_dense,
                           frame_range=args.range, fps=args.fps), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
