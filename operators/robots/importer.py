# SPDX-License-Identifier: GPL-3.0-or-later
"""A robot hand (URDF / MJCF compiled by MuJoCo, ``solvers.robot``) as a
Blender armature with bone-parented rigid link meshes and the manifold
wrapper that carries the contact patches.

Conventions (what ``operators.bridge`` reads back): one bone per joint,
head at the joint anchor, bone X = the joint axis, the only unlocked
channel rotation X (hinge) or location X (slide), the joint range stored as
``pb['contact_edit_limits']``; the root bone carries location + rotation
(the floating base); bone angle = qpos - qpos0.  The armature stores
``contact_edit_robot`` (JSON: source file, joint -> bone/channel/sign/offset
map, couplings).  World = MuJoCo's world at qpos0, metres.
"""
import json
import time
from dataclasses import dataclass

import bpy
import numpy as np

from ...contact_edit.errors import ContactEditError
from ...solvers import robot as rb
from .. import bridge

ROBOT_KEY = "contact_edit_robot"


def _poly(coef, var):
    """A driver expression for sum c_i var^i (simple-expression syntax, so
    it runs without Python auto-execution)."""
    terms = []
    for i, c in enumerate(coef):
        if c == 0.0:
            continue
        terms.append(repr(float(c)) + "".join(f"*{var}" for _ in range(i)))
    return " + ".join(terms) or "0.0"


@dataclass(frozen=True)
class BoneDriver:
    """A Blender driver: ``driven`` joint's bone channel = sum polycoef[i]
    x^i with x the ``driver`` joint's bone channel."""
    driven: str
    driver: str
    polycoef: tuple


def coupling_plan(model, fit_loops=True):
    """How the Blender rig reproduces the model's couplings: (report
    entries, [BoneDriver]).  A joint-to-joint polynomial (URDF mimic, MJCF
    joint equality) is exact: a driver on the driven bone.  A closed loop
    (connect / weld, e.g. a four-bar linkage) is fitted: each free loop joint
    follows the loop's driver by a polynomial fitted to MuJoCo's solution
    of the loop (``solvers.robot.loop_relations``), an approximation whose
    error the entry states.  The rest is kept in the MuJoCo model only."""
    names = {j.name for j in model.joints}
    drivers, entries = [], []
    fits = rb.loop_relations(model) if fit_loops else []

    def entry(c, how, note, **extra):
        entries.append({"kind": c.kind, "name": c.name, "driven": c.driven, "driver": c.driver,
                        "polycoef": list(c.polycoef), "joints": list(c.joints), "in_blender": how,
                        "note": note, **extra})

    for c in model.couplings:
        mine = [f for f in fits if f.loop == c.name]
        if c.kind == "joint" and c.driver in names and c.driven in names:
            drivers.append(BoneDriver(c.driven, c.driver, c.polycoef))
            entry(c, "driver", f"joint {c.driven} follows {c.driver} exactly (a driver on its bone)")
        elif mine:
            drivers.extend(BoneDriver(f.joint, f.driver, f.polycoef) for f in mine)
            worst = max(mine, key=lambda f: f.max_error)
            entry(c, "fitted", f"the loop {c.driven}-{c.driver} is exact in MuJoCo only; in Blender "
                               f"{', '.join(f.joint for f in mine)} follow {mine[0].driver} by degree-"
                               f"{len(worst.polycoef) - 1} fits of MuJoCo's loop solution in free motion "
                               f"(max error {worst.max_error:.1e} on {worst.joint})",
                  fits=[{"joint": f.joint, "driver": f.driver, "polycoef": list(f.polycoef),
                         "max_error": f.max_error} for f in mine])
        elif c.kind in ("connect", "weld"):
            entry(c, "approximated", f"the loop closure {c.driven}-{c.driver} is enforced only in the MuJoCo "
                                     f"model; in Blender joints {', '.join(c.joints)} move independently")
        else:
            entry(c, "approximated", f"{c.kind} coupling {c.name} is enforced only in the MuJoCo model")
    return entries, drivers


def _parts(model, bones, body_bone, geoms):
    """{bone index: (V, F)} of the link meshes riding on each bone: the
    visual geoms (``geoms`` 'visual'), the colliding ones ('collision') or
    both ('all'); a bone without geoms of that kind takes the others.  Mesh
    geoms come first: primitives (boxes, capsules...) are used for a bone
    only when it has no mesh geom at all ('collision': no colliding mesh
    geom, so a link that collides by primitives gets those, as MuJoCo does)."""
    by_bone = {}
    for mh in model.meshes:
        b = 0 if mh.body < 0 else int(body_bone[mh.body])
        by_bone.setdefault(b, []).append(mh)
    out = {}
    for b, ms in by_bone.items():
        if geoms == "collision":
            ms = [m for m in ms if not m.visual] or ms
        ms = [m for m in ms if not m.primitive] or ms
        pick = ms if geoms == "all" else [m for m in ms if m.visual == (geoms == "visual")] or ms
        Vs, Fs, off = [], [], 0
        for m in pick:
            Vs.append(m.V)
            Fs.append(m.F + off)
            off += len(m.V)
        out[b] = (np.vstack(Vs), np.vstack(Fs))
    return out


def bone_roll(head, tail, x):
    """Blender's roll (radians) of a bone from ``head`` to ``tail`` whose X
    axis should be unit ``x`` (perpendicular to the bone).  Blender builds
    the bone matrix as R(y, roll) @ B(y) (``vec_roll_to_mat3``) in float32
    from the float32 head and tail; B is reproduced here with the same
    float32 operations, so the roll (solved in double) cancels B's rounding
    (which reaches 3e-6 rad for bones close to -Y, e.g. a thumb base).
    Setting ``EditBone.matrix`` instead leaves that error in the axis."""
    f = np.float32
    h, t = np.asarray(head, f), np.asarray(tail, f)
    d = t - h
    n = f(np.sqrt(f(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])))
    y = d * (f(1.0) / n)
    bx, by, bz = y
    theta = f(1.0) + by
    alt = bx * bx + bz * bz
    if theta > f(6.1e-3) or alt > f(2.5e-4) * f(2.5e-4):
        if theta <= f(6.1e-3):
            theta = alt * f(0.5) + alt * alt * f(0.125)
        b0 = np.array([f(1.0) - bx * bx / theta, -bx, -bx * bz / theta], f)
    else:
        b0 = np.array([-1.0, 0.0, 0.0], f)
    b0, y = b0.astype(float), y.astype(float)
    return float(np.arctan2(np.cross(b0, x) @ y, b0 @ x))


def _armature(context, name, bones):
    arm = bpy.data.objects.new(name, bpy.data.armatures.new(name))
    context.collection.objects.link(arm)
    arm.show_in_front = True
    prev_active = context.view_layer.objects.active
    context.view_layer.objects.active = arm
    try:
        try:
            bpy.ops.object.mode_set(mode="EDIT")
        except RuntimeError as e:
            raise ContactEditError(f"Cannot edit the new armature ({e}); make the active collection "
                                   "visible and try again") from None
        ebs = arm.data.edit_bones
        made = []
        for bone in bones:
            eb = ebs.new(bone.name)
            M = bone.matrix
            eb.head = M[:3, 3].tolist()
            eb.tail = (M[:3, 3] + bone.length * M[:3, 1]).tolist()
            eb.roll = bone_roll(eb.head, eb.tail, M[:3, 0])
            if bone.parent >= 0:
                eb.parent = made[bone.parent]
            made.append(eb)
        names = [eb.name for eb in made]
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        context.view_layer.objects.active = prev_active
    if names != [b.name for b in bones]:
        raise ContactEditError(f"Bone names were changed by Blender ({names[:3]}...); rename the links")
    return arm


def _channels(model, arm, bones, driven):
    size = rb._hand_size(model)
    for bone in bones:
        pb = arm.pose.bones[bone.name]
        pb.rotation_mode = "XYZ"
        if bone.joint < 0:                          # the floating base
            continue
        jt = model.joints[bone.joint]
        hinge = jt.kind == rb.HINGE
        free = jt.name not in driven
        pb.lock_rotation = (not (hinge and free), True, True)
        pb.lock_location = (not (not hinge and free), True, True)
        pb.lock_scale = (True, True, True)
        if hinge:
            lo, hi = rb.joint_bounds(model, bone.joint, size)
            pb["contact_edit_limits"] = [float(lo), float(hi), 0.0, 0.0, 0.0, 0.0]
        else:
            pb["contact_edit_slide_limits"] = list(map(float, rb.joint_bounds(model, bone.joint, size)))


def _drivers(arm, jmap, drivers):
    for bd in drivers:
        dst, src = jmap[bd.driven], jmap[bd.driver]
        pb = arm.pose.bones[dst["bone"]]
        fc = pb.driver_add(dst["channel"], dst["index"])
        drv = fc.driver
        drv.type = "SCRIPTED"
        var = drv.variables.new()
        var.name, var.type = "q", "SINGLE_PROP"
        var.targets[0].id = arm
        var.targets[0].data_path = f'pose.bones["{src["bone"]}"].{src["channel"]}[{src["index"]}]'
        # both are bone channels = qpos - qpos0 (sign +1 by construction), as MuJoCo's polycoef
        drv.expression = _poly(bd.polycoef, "q")
        for mod in list(fc.modifiers):
            fc.modifiers.remove(mod)
        # Blender 5 gives a driver F-curve without modifiers the keys (0, 0), (1, 1): a Bezier
        # mapping that bends the driver's value (a 1e-4 rad coupler read 0); no keys = the value itself
        while len(fc.keyframe_points):
            fc.keyframe_points.remove(fc.keyframe_points[0], fast=True)


def _part_objects(context, arm, bones, parts, max_faces, decimated):
    from mathutils import Matrix
    made = []
    context.view_layer.update()
    for b, (V, F) in sorted(parts.items()):
        name = f"{arm.name}.{bones[b].name}"
        V2, F2 = rb.cluster_decimate(V, F, max_faces)
        if len(F2) < len(F):
            decimated[bones[b].name] = [int(len(F)), int(len(F2))]
        me = bridge.mesh_from_arrays(bpy, name, V2, F2, smooth=False)
        ob = bpy.data.objects.new(name, me)
        made.append(ob)
        for coll in arm.users_collection:
            coll.objects.link(ob)
        ob.parent = arm
        ob.parent_type = "BONE"
        ob.parent_bone = bones[b].name
        context.view_layer.update()
        ob.matrix_world = Matrix.Identity(4)            # the link stays where MuJoCo put it
    context.view_layer.update()
    return made


def import_robot_hand(context, filepath, name="", wrapper_voxel=0.003, geoms="visual", wrapper=True,
                      max_link_faces=10000, fit_loops=True):
    """Import a URDF/MJCF hand; returns the report dict.  Link meshes with
    more than ``max_link_faces`` triangles are decimated for Blender (the
    MuJoCo model keeps the file's links; 0 = keep all).  On any failure
    every datablock made so far is removed (the scene stays as it was)."""
    t0 = time.perf_counter()
    model = rb.load_robot(bpy.path.abspath(filepath))
    t_load = time.perf_counter() - t0
    bones, body_bone = rb.robot_bones(model)
    jmap = rb.joint_map(model, bones)
    couplings, drivers = coupling_plan(model, fit_loops)
    driven = {bd.driven for bd in drivers}
    if context.mode != "OBJECT":
        raise ContactEditError("Switch to Object Mode to import a robot hand")
    before = {k: set(getattr(bpy.data, k)) for k in ("objects", "meshes", "armatures")}
    try:
        t1 = time.perf_counter()
        arm = _armature(context, name or model.name, bones)
        _channels(model, arm, bones, driven)
        _drivers(arm, jmap, drivers)
        parts = _parts(model, bones, body_bone, geoms)
        decimated = {}
        objs = _part_objects(context, arm, bones, parts, max_link_faces, decimated)
        t_build = time.perf_counter() - t1
        arm[ROBOT_KEY] = json.dumps({"source": model.path, "model": model.name, "root": bones[0].name,
                                     "joints": jmap, "couplings": couplings, "geoms": geoms})
        wrap, t_wrap = None, 0.0
        if wrapper:
            t2 = time.perf_counter()
            wrap = bridge.make_wrapper(bpy, arm, wrapper_voxel, name=f"{arm.name}_wrapper")
            t_wrap = time.perf_counter() - t2
    except BaseException:
        _remove_new(before)
        raise
    context.view_layer.objects.active = arm
    pieces = len(np.unique(bridge.surface_mesh(wrap).components)) if wrap else 0
    slides = [j.name for j in model.joints if j.kind == rb.SLIDE]
    unsolved = _unsolved(arm, model, jmap, driven)
    return {"armature": arm.name, "wrapper": wrap.name if wrap else None, "source": model.path,
            "model": model.name, "root": bones[0].name, "bones": len(bones),
            "joints": len(model.joints), "hinges": len(model.joints) - len(slides), "slides": slides,
            "dofs": 6 + len(model.joints) - len(driven), "parts": [o.name for o in objs],
            "geoms": geoms, "part_faces": int(sum(len(o.data.polygons) for o in objs)), "decimated": decimated,
            "wrapper_faces": len(wrap.data.polygons) if wrap else 0, "wrapper_pieces": pieces,
            "couplings": couplings,
            "approximated": [c["note"] for c in couplings if c["in_blender"] != "driver"],
            "unsolved_joints": unsolved,
            "timings": {"load_s": t_load, "build_s": t_build, "wrapper_s": t_wrap,
                        "total_s": time.perf_counter() - t0}}


def _unsolved(arm, model, jmap, driven):
    """Free joints that the grasp solver's rig (read back from the armature
    by ``operators.bridge``) has no DOF for, e.g. slides on non-root bones
    while the bridge reads location DOFs on the root only."""
    from ..bridge.parts import _kinematic_rig
    skel, _ = _kinematic_rig(arm, 1.0)
    have = {d.name for d in skel.dofs}
    kind = {"rotation_euler": "rot", "location": "loc"}
    return [j.name for j in model.joints if j.name not in driven
            and f"{jmap[j.name]['bone']}.{kind[jmap[j.name]['channel']]}.X" not in have]


def _remove_new(before):
    for kind in ("objects", "meshes", "armatures"):
        coll = getattr(bpy.data, kind)
        for idb in [x for x in coll if x not in before[kind]]:
            coll.remove(idb)


def robot_info(arm):
    """The stored import record of an armature (dict) or None."""
    raw = arm.get(ROBOT_KEY) if arm is not None else None
    return json.loads(raw) if raw else None


def remove_import(rep):
    """Remove what :func:`import_robot_hand` made (its report names them)."""
    names = [rep.get("wrapper")] + list(rep.get("parts", [])) + [rep.get("armature")]
    for n in names:
        ob = bpy.data.objects.get(n) if n else None
        if ob is None:
            continue
        data = ob.data
        bpy.data.objects.remove(ob)
        if data is not None and data.users == 0:
            (bpy.data.armatures if isinstance(data, bpy.types.Armature) else bpy.data.meshes).remove(data)
