# SPDX-License-Identifier: GPL-3.0-or-later
"""Write the retargeting test data (thesis ch. 6): a source motion, its GRAB
files and two target hands.

Run with the bpy module (``python assets/retarget_scene.py --out out/retarget``)
or call :func:`build` (the tests' fixture).  It

1. opens ``assets/default_scene.blend`` and solves the default mug grasp as
   ``scripts/demo.py`` does (default contact set, wrist first, then all DOFs),
   then pushes it out of the mug (``motion.push_out``): it touches the mug
   without penetrating it;
2. generates the reach-grasp-lift-release motion on the retargeting spline's
   knots (``assets/motion.py``) over a table box under the mug, the hand
   reaching and releasing in a pre-shape 5 mm clear of the mug;
3. bakes it to a vertex-animated mesh ``CE_SourceHand`` (absolute shape keys,
   no skeleton; ``operators/retarget/importer.build_source_motion``), keys the
   mug, adds the table ``CE_Table`` and stores the contacts found by distance;
4. writes ``source_row.npz`` (GRAB's row-vector rotations) and
   ``source_column.npz`` (column vectors), ``mug.obj`` (the mug in its own
   frame, the contacts' vertex order) and ``hand_faces.ply`` (the hand's
   topology, rest vertices) into the output directory;
5. adds the target hands (``assets/targets.py``): ``CE_VariantRig``/``CE_Variant``
   at x = -0.25 m and the robot ``CE_RobotRig``/``CE_Robot_wrapper`` at
   x = +0.25 m; the generating rig ``CE_HandRig``/``CE_Hand`` stays at rest
   (the "same hand" target of the recovery test);
6. saves ``retarget_scene.blend`` and ``motion.npz`` (theta per frame, the
   spline's knots and control points, object matrices, the DOF names).

World space, metres; sequence frame i is scene frame 1 + i at 120 fps.
"""
import argparse
import json
import pathlib
import sys
import time
from dataclasses import dataclass, field

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENE = ROOT / "assets" / "default_scene.blend"
FRAME_START = 1
VARIANT_AT = (-0.25, 0.0, 0.0)
ROBOT_AT = (0.25, 0.0, 0.0)
FOOT = 1.0                         # metres: the mug's solid reaches this far under it (the table will be there)
CONTACT_THRESHOLD = 0.003          # metres: contacts by distance in the generated motion


@dataclass
class RetargetScene:
    """What :func:`build` made: the motion, the files and the object names."""
    motion: object                  # assets.motion.SourceMotion
    theta_grasp: np.ndarray
    object_contacts: list
    hand_contacts: list
    files: dict                     # name -> path
    objects: dict                   # role -> object name
    hand_faces: np.ndarray
    mug_vertices: np.ndarray        # the mug in its own frame (the contacts' vertex order)
    mug_faces: np.ndarray
    timings: dict = field(default_factory=dict)
    push: object = None             # assets.motion.PushOut: the grasp pushed out of the mug


def mug_solid(mug_vertices_world, mug_faces, mug_location):
    """The mug standing upright at ``mug_location`` (its axis along world Z)
    as a ``motion.Solid`` (world): its mesh, and its cup filled (a solid
    cylinder of the cup's radius, reaching ``FOOT`` under it) so a hand
    through the 5.5 mm wall is inside, not in the cavity, and the way out
    of the bottom rim is sideways (the table will stand there)."""
    from .motion import Cylinder, Solid
    from .objects import MUG
    V = np.asarray(mug_vertices_world, float)
    c = np.asarray(mug_location, float)
    top = V[np.linalg.norm(V[:, :2] - c[:2], axis=1) <= MUG["radius"] + 1e-4, 2].max()
    return Solid(V, mug_faces, fills=[Cylinder(c, MUG["radius"], V[:, 2].min() - FOOT, top)])


def solve_mug_grasp(rig, hand, mug, mug_location, density=0.3, solid=None):
    """theta of the default hand holding the mug (demo.py's staged SLSQP solve
    of the default contact set; ``density`` thins the painted pads), then
    pushed out of the mug (``motion.push_out`` on ``solid``, default
    :func:`mug_solid`): the solve's contact term pulls the palm ~5.6 mm into
    the wall; the pushed pose touches the mug (deepest skin vertex at most
    0 m in) without penetrating it.  Returns (theta, solve result,
    ``motion.PushOut``)."""
    from .contacts import default_mug_pairs
    from .motion import push_out
    from .refine_anchors import solve
    s2 = solve(rig, default_mug_pairs(hand, mug, mug_location, density=density), mug)
    out = push_out(rig, s2.theta, mug_solid(mug.V, mug.F, mug_location) if solid is None else solid)
    return out.theta, s2, out


def write_files(out, motion, mug_V, mug_F, hand_rest_V, hand_F, object_contacts, hand_contacts):
    """The GRAB npz in both conventions, the mug OBJ, the hand topology PLY."""
    import trimesh
    from contact_edit_ext.solvers.retarget import grab
    files = {}
    for conv in grab.CONVENTIONS:
        p = out / f"source_{conv}.npz"
        grab.write_grab(p, motion.vertices, motion.object_matrices, object_contacts,
                        table_matrices=motion.table_matrices, table_half_extents=motion.table.half_extents,
                        hand_contacts=hand_contacts, convention=conv)
        files[f"npz_{conv}"] = p
    files["mug_obj"] = out / "mug.obj"
    trimesh.Trimesh(mug_V, mug_F, process=False).export(files["mug_obj"], digits=10)
    files["hand_faces_ply"] = out / "hand_faces.ply"
    trimesh.Trimesh(hand_rest_V, hand_F, process=False).export(files["hand_faces_ply"])
    files["motion"] = out / "motion.npz"
    np.savez(files["motion"], theta=motion.theta, knots=motion.spline.knots, control=motion.spline.control,
             object_matrices=motion.object_matrices, attached=np.array(motion.attached),
             dof_names=np.array(motion.dof_names), fps=motion.fps, frame_start=FRAME_START)
    return files


def build(out, n_frames=96, n_control=24, fps=120.0, targets=True, save=True, scene=SCENE):
    """Build the retargeting scene in the current bpy session and write the
    files into ``out``; returns a :class:`RetargetScene`."""
    import bpy
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.retarget.importer import build_source_motion
    from . import motion as gen
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t = {}
    t0 = time.perf_counter()
    bpy.ops.wm.open_mainfile(filepath=str(scene))
    arm, hand_obj, mug_obj = (bpy.data.objects[n] for n in ("CE_HandRig", "CE_Hand", "CE_Mug"))
    for ob in list(bpy.data.objects):                 # only the hand and the mug take part
        if ob.type == "MESH" and ob.name.startswith("CE_") and ob.name not in ("CE_Hand", "CE_Mug"):
            bpy.data.objects.remove(ob)
    rig = bridge.rig_from_blender(arm, hand_obj)
    hand = bridge.surface_mesh(hand_obj)
    mug = bridge.surface_mesh(mug_obj)
    mug_V, mug_F = bridge.mesh_arrays(mug_obj.data)
    t["load_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    solid = mug_solid(mug.V, mug.F, mug_obj.location)
    theta_grasp, _, pushed = solve_mug_grasp(rig, hand, mug, mug_obj.location, solid=solid)
    t["grasp_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    M0 = np.array(mug_obj.matrix_world)
    table = gen.table_under(mug.V, rig.skin(theta_grasp)[0])
    motion = gen.reach_grasp_lift(rig, theta_grasp, M0, table=table, fps=fps, n_frames=n_frames,
                                  n_control=n_control, object_center=mug.V.mean(axis=0), solid=solid)
    obj_c, hand_c = gen.contacts_by_distance(motion, mug_V, mug_F, CONTACT_THRESHOLD)
    t["motion_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    objs = build_source_motion(bpy.context, motion, rig.faces, mug_obj, object_contacts=obj_c,
                               hand_contacts=hand_c, frame_start=FRAME_START)
    t["bake_s"] = time.perf_counter() - t0
    files = write_files(out, motion, mug_V, mug_F, rig.X, rig.faces, obj_c, hand_c)
    names = {"source": objs["hand"].name, "object": mug_obj.name, "table": objs["table"].name,
             "same_rig": arm.name, "same_hand": hand_obj.name}
    if targets:
        from . import targets as tg
        t0 = time.perf_counter()
        va, vm = tg.proportion_variant(bpy, location=VARIANT_AT)
        ra, rw = tg.robot_hand(bpy, location=ROBOT_AT)
        names.update(variant_rig=va.name, variant_hand=vm.name, robot_rig=ra.name, robot_hand=rw.name)
        t["targets_s"] = time.perf_counter() - t0
    bpy.context.scene["contact_edit_retarget_test"] = json.dumps(names)
    if save:
        t0 = time.perf_counter()
        files["blend"] = (out / "retarget_scene.blend").resolve()
        bpy.ops.wm.save_as_mainfile(filepath=str(files["blend"]))
        t["save_s"] = time.perf_counter() - t0
    return RetargetScene(motion=motion, theta_grasp=theta_grasp, object_contacts=obj_c, hand_contacts=hand_c,
                         files=files, objects=names, hand_faces=rig.faces, mug_vertices=mug_V, mug_faces=mug_F,
                         timings=t, push=pushed)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "retarget"))
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--control", type=int, default=24)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "scripts"))
    from extpath import load_extension
    load_extension()
    from contact_edit_ext import register
    register()
    from assets.retarget_scene import build as run
    t0 = time.perf_counter()
    sc = run(args.out, n_frames=args.frames, n_control=args.control)
    m = sc.motion
    print(json.dumps({"files": {k: str(v) for k, v in sc.files.items()}, "objects": sc.objects,
                      "frames": m.n_frames, "dofs": m.theta.shape[1], "hand_vertices": m.vertices.shape[1],
                      "attached_frames": list(m.attached),
                      "contact_frames": int(sum(len(c) > 0 for c in sc.object_contacts)),
                      "object_contacts": int(sum(len(c) for c in sc.object_contacts)),
                      "timings_s": {k: round(v, 3) for k, v in sc.timings.items()},
                      "total_s": round(time.perf_counter() - t0, 2)}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
