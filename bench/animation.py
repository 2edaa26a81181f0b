# SPDX-License-Identifier: GPL-3.0-or-later
"""Frame-range solve benchmark (issue 14): the default hand on the mug with
five paired patches (palm, thumb / index / middle / ring tips), the mug-side
index-tip patch keyed to slide 10 mm and turn 0.3 rad and the thumb-tip
patch to slide 5 mm sideways over 60 frames (linear keys), solved by
``contact_edit.solve_frame_range`` through EXEC.

Rows: cold starts (every frame from the rest pose, SLSQP converged), warm
starts (every frame from the previous solution, SLSQP converged), warm
starts with the operator's default (3 Levenberg-Marquardt iterations per
warm frame), and KEYED_FRAMES (two solves, the rig's curves interpolate).
Per row: solve time per frame (median, mean; frame 1 excluded for warm
rows, it starts from rest either way), evaluations (SLSQP) or iterations
(LM) per frame, wall time per frame (evaluating the contacts, frame
change, keying), contact distance, the largest per-frame joint jump, and
the largest joint difference to the cold-start solution of the same frame.
Target (issue 14): warm <= 30 ms per frame on the default hand.
``--write FILE`` puts the table into docs/benchmarks.md.
"""
import argparse
import json
import os
import pathlib
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "bench"))

NAMES = ("palm", "thumb tip", "index tip", "middle tip", "ring tip")
FRAMES = (1, 60)


def key_linear(item, prop, frames_values):
    """Key ``item.prop`` at each (frame, value), linear interpolation."""
    for f, v in frames_values:
        setattr(item, prop, v)
        item.keyframe_insert(prop, frame=f)
    ob = item.id_data
    from contact_edit_ext.operators.animation.remap import object_fcurves
    path = item.path_from_id(prop)
    for fc in object_fcurves(ob):
        if fc.data_path == path:
            for k in fc.keyframe_points:
                k.interpolation = "LINEAR"


def setup():
    """The default scene with the five default pairs and the keyed mug patches."""
    from extpath import load_extension
    ext = load_extension()
    import bpy
    ext.register()
    from assets.contacts import default_mug_pairs
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    hand, mug_obj = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug_obj), mug_obj.location,
                              names=NAMES)
    patches.store_pairs(hand, mug_obj, pairs)
    _, index = patches.find(mug_obj, next(it.uid for it in mug_obj.contact_edit.patches if it.name == "index tip"))
    _, thumb = patches.find(mug_obj, next(it.uid for it in mug_obj.contact_edit.patches if it.name == "thumb tip"))
    a, b = FRAMES
    key_linear(index, "anim_offset", [(a, (0.0, 0.0)), (b, (0.01, 0.0))])
    key_linear(index, "anim_rotation", [(a, 0.0), (b, 0.3)])
    key_linear(thumb, "anim_offset", [(a, (0.0, 0.0)), (b, (0.0, 0.005))])
    return bpy


def run(bpy, **kw):
    """One frame-range solve from a clean rig (no action, rest pose); the report."""
    arm = bpy.data.objects["CE_HandRig"]
    arm.animation_data_clear()
    for pb in arm.pose.bones:
        pb.location = (0, 0, 0)
        pb.rotation_euler = (0, 0, 0)
    with tempfile.TemporaryDirectory() as d:
        path = str(pathlib.Path(d) / "rep.json")
        r = bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand", frame_start=FRAMES[0],
                                                   frame_end=FRAMES[1], prior="REST", report_path=path, **kw)
        assert r == {"FINISHED"}, r
        return json.load(open(path))


def row(name, rep, ref=None):
    per = rep["per_frame"]
    solved = [r for r in per if r["contact_distance"] is not None]
    later = solved[1:] if rep["warm_start"] and len(solved) > 1 else solved
    t = np.array([r["time_s"] for r in later]) * 1000
    cpu = np.array([r["cpu_s"] for r in later]) * 1000
    ev = np.array([r["iterations"] for r in later])
    wall = 1000 * rep["total_s"] / len(per)
    dev = "-"
    if ref is not None:
        th = {r["frame"]: np.array(r["theta"]) for r in ref["per_frame"]}
        dev = f"{max(np.abs(np.array(r['theta']) - th[r['frame']]).max() for r in per):.4f}"
    d = np.array([r["contact_distance"]["mean"] for r in solved]) * 1000
    return (f"| {name} | {len(solved)} | {np.median(t):.1f} | {t.mean():.1f} | {np.median(cpu):.1f} | {ev.mean():.0f} "
            f"| {wall:.1f} | "
            f"{d.mean():.3f} | {rep['max_joint_jump']:.4f} | {dev} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", help="write the Markdown table to this file")
    args = ap.parse_args(argv)
    bpy = setup()
    cold = run(bpy, warm_start=False)
    full = run(bpy, warm_start=True, warm_iterations=0)
    warm = run(bpy, warm_start=True)
    keyed = run(bpy, warm_start=True, mode="KEYED_FRAMES")
    n_pairs = cold["per_frame"][0]["pairs"]
    lines = [f"Default hand (26 DOF), {len(NAMES)} paired patches, {n_pairs} pairs on the mug; frames "
             f"{FRAMES[0]}-{FRAMES[1]}; the mug's index-tip patch slides 10 mm and turns 0.3 rad, the thumb-tip "
             "patch slides 5 mm (linear keys); LD_SLSQP (frame 1 and converged rows), Table 5.1 weights; "
             "prior = the previous frame's solution (frame 1: rest).  Solve times exclude frame 1 for warm "
             "rows (wall clock, and the process' CPU time, which a loaded machine inflates less); wall / "
             "frame = the whole operator per frame (evaluating the contacts, frame change, keys).  "
             "Target: warm <= 30 ms per frame.",
             f"Load average when measured: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores.", "",
             "| start | frames solved | solve median (ms) | solve mean (ms) | solve CPU median (ms) "
             "| evaluations or LM iterations / frame | wall / frame (ms) | mean contact distance (mm) "
             "| largest joint jump (rad) | largest difference to cold (rad) |",
             "|---|---|---|---|---|---|---|---|---|---|",
             row("cold (rest), SLSQP converged", cold), row("warm (previous), SLSQP converged", full, cold),
             row(f"warm, {warm['warm_iterations']} LM iterations (default)", warm, cold),
             row("warm, keyed frames only", keyed)]
    text = "\n".join(lines)
    print(text)
    if args.write:
        from _report import write_block
        from core import machine
        write_block(args.write, "bench/animation.py", "## Frame-range solve (`make bench`, bench/animation.py)\n\n"
                    f"Machine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
