# SPDX-License-Identifier: GPL-3.0-or-later
"""The main job: the default hand grasps the mug (bpy module, headless).

1. load ``assets/default_scene.blend`` (built by ``assets/build.py`` when
   missing or with ``--rebuild``);
2. paint the default contact set on the hand (fingertip, middle-phalanx and
   palm pads; ``assets/contacts.py``) and pack each as an AE patch;
3. transfer each patch onto the mug at its default anchor (two "clicks":
   start point and direction), mirrored, with the dense pairing;
4. solve Eq. 5.1 with NLopt SLSQP from the rest pose: first the wrist only
   (fingers locked), then every DOF (a staged solve, thesis 5.4.4);
5. report contact distance, normal alignment, penetration and the
   Ferrari-Canny quality; save ``out/demo.blend`` (posed rig, the paired
   patches on hand and mug — editable with the artist tools — a keyframe), reload it and check the stored pairs and pose;
   render ``out/demo.png`` with Cycles; print the JSON report.
"""
import argparse
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENE = ROOT / "assets" / "default_scene.blend"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out")
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--rebuild", action="store_true", help="regenerate the default scene first")
    ap.add_argument("--samples", type=int, default=24)
    ap.add_argument("--method", default="LD_SLSQP")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "scripts"))
    from extpath import load_extension
    from render_util import add_mesh, dots, render, stage
    load_extension()
    import bpy
    from contact_edit_ext import register
    register()                        # the patch storage (PropertyGroups) and operators
    from contact_edit_ext.contact_edit.pairing import gather
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    from contact_edit_ext.solvers import grasp, quality
    from assets.contacts import default_mug_pairs

    report = {"errors": []}
    t = {}
    scene_file = SCENE
    if args.rebuild or not SCENE.exists():
        from assets import build
        scene_file = out / "default_scene.blend"
        build.main(["--out", str(scene_file)])
    t0 = time.perf_counter()
    bpy.ops.wm.open_mainfile(filepath=str(scene_file))
    arm, hand_obj, mug_obj = (bpy.data.objects[n] for n in ("CE_HandRig", "CE_Hand", "CE_Mug"))
    rig = bridge.rig_from_blender(arm, hand_obj)
    hand = bridge.surface_mesh(hand_obj)
    mug = bridge.surface_mesh(mug_obj)
    t["load_s"] = time.perf_counter() - t0

    # 2-3: paint, pack, transfer
    t0 = time.perf_counter()
    pairs = default_mug_pairs(hand, mug, mug_obj.location, errors=report["errors"])
    t["patches_transfer_s"] = time.perf_counter() - t0
    hf, hb, q, m, w = gather(pairs, mug)

    # 4: staged solve from the rest pose
    theta0 = rig.rest_theta.copy()
    root = rig.dof_index(["wrist"])
    fingers = np.setdiff1d(np.arange(rig.n_dofs), root)
    common = dict(weights={"distance": w, "prior": grasp.default_prior_weights(rig)},
                  method=args.method)
    stage1 = grasp.solve(rig, hf, hb, q, m, theta0=theta0, locked=fingers, **common)
    stage2 = grasp.solve(rig, hf, hb, q, m, theta0=stage1.theta, **common)
    theta = stage2.theta
    bridge.set_pose(arm, rig, theta)
    bpy.context.view_layer.update()
    Vb, Fb = bridge.world_arrays(hand_obj, evaluated=True)
    Vr, _ = rig.pose(theta)
    fk_err = float(np.abs(Vb - Vr).max())
    pen = quality.penetration(Vr, rig.faces, mug)
    fc = quality.grasp_quality(q, m)
    arm.keyframe_insert("location")        # object keyframe keeps the file's animation valid
    for pb in arm.pose.bones:
        pb.keyframe_insert("rotation_euler", frame=1)
        if not all(pb.lock_location):
            pb.keyframe_insert("location", frame=1)
    patches.store_pairs(hand_obj, mug_obj, pairs)
    arm["contact_edit_last_solution"] = list(map(float, theta))

    # pair points for the picture
    Ph, Nh = rig.points(theta, hf, hb)
    for nm, (P, N, color) in {"CE_PairsHand": (Ph, Nh, (1.0, 0.2, 0.1)),
                              "CE_PairsMug": (q, m, (0.1, 0.9, 0.3))}.items():
        add_mesh(bpy, nm, *dots(P, N, 0.0007), color, smooth=False)
    for ob in bpy.data.objects:
        if ob.type == "MESH" and ob.name.startswith("CE_") and ob.name not in (
                "CE_Hand", "CE_Mug", "CE_PairsHand", "CE_PairsMug"):
            ob.hide_render = True
    stage(bpy, np.array(mug_obj.location) + np.array([0.0, 0.0, 0.05]), (0.25, 0.05, 0.15))
    blend = (out / "demo.blend").resolve()
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    if not args.no_render:
        t0 = time.perf_counter()
        render(bpy, (out / "demo.png").resolve(), samples=args.samples)
        t["render_s"] = time.perf_counter() - t0

    # 5: reload and check what was stored
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    arm2, hand2 = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    _, pairs2 = patches.contact_pairs(hand2)
    hf2, hb2, q2, _, _ = gather(pairs2, bridge.surface_mesh(bpy.data.objects["CE_Mug"]))
    reload_err = float(np.abs(q2 - q).max()) if len(q2) == len(q) else float("inf")
    pose_err = float(np.abs(bridge.get_pose(arm2, rig) - theta).max())

    d = stage2.contact_distance
    size = rig.bounding_size()
    report.update({
        "hand": {"faces": hand.n_faces, "dofs": rig.n_dofs, "size_m": size},
        "mug_faces": mug.n_faces, "patches": len(pairs), "pairs": int(len(hf)),
        "solve": {"stage1_wrist": _brief(stage1), "stage2_all": _brief(stage2)},
        "contact_distance_m": d, "contact_distance_over_hand_size": d["mean"] / size,
        "normal_alignment": stage2.normal_alignment,
        "penetration": pen, "ferrari_canny": fc,
        "fk_parity_m": fk_err, "reload": {"pairs_max_error_m": reload_err, "pose_max_error": pose_err},
        "timings_s": {k: round(v, 4) for k, v in t.items()},
        "outputs": [str(blend)] + ([] if args.no_render else [str((out / "demo.png").resolve())]),
    })
    if fk_err > 1e-5:
        report["errors"].append(f"FK parity {fk_err:.2e} > 1e-5")
    if reload_err > 1e-6 or pose_err > 1e-5:          # r, theta are stored as float32
        report["errors"].append("stored pairs or pose changed on reload")
    print(json.dumps(report, indent=2))
    return 0 if not report["errors"] else 1


def _brief(r):
    return {"status": r.status, "evaluations": r.evaluations, "time_s": round(r.time, 4),
            "objective": {k: float(f"{v:.6g}") for k, v in r.objective.items()}}


if __name__ == "__main__":
    sys.exit(main())
