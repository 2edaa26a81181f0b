# SPDX-License-Identifier: GPL-3.0-or-later
"""A production rig as artists make it: Blender's human metarig, generated
by Rigify (bundled with Blender), with a skinned left-hand mesh (capsules
around the hand's deform bones, voxel-remeshed, parented with automatic
weights).  Used by the bpy-module tests and the real-Blender tests."""
import math


def build(voxel=0.003):
    """Build the scene in the current Blender file; returns (rig, hand) objects."""
    import addon_utils
    import bmesh
    import bpy
    from mathutils import Vector
    addon_utils.enable("rigify", default_set=True)
    bpy.ops.object.armature_human_metarig_add()
    bpy.ops.pose.rigify_generate()
    meta = bpy.data.objects["metarig"]
    rig = bpy.data.objects["rig"]
    meta.hide_set(True)
    names = [b.name for b in rig.data.bones if b.use_deform and b.name.endswith(".L")
             and b.name.startswith(("DEF-f_", "DEF-thumb", "DEF-palm", "DEF-hand"))]
    bm = bmesh.new()
    for n in names:
        b = rig.data.bones[n]
        h, t = rig.matrix_world @ b.head_local, rig.matrix_world @ b.tail_local
        r = 0.02 if n == "DEF-hand.L" else 0.012 if "palm" in n else 0.009
        cone = bmesh.ops.create_cone(bm, cap_ends=True, segments=12, radius1=r, radius2=0.9 * r,
                                     depth=(t - h).length * 1.1)
        q = Vector((0, 0, 1)).rotation_difference((t - h).normalized())
        for v in cone["verts"]:
            v.co = q @ v.co + (h + t) / 2
    me = bpy.data.meshes.new("RigifyHand")
    bm.to_mesh(me)
    bm.free()
    hand = bpy.data.objects.new("RigifyHand", me)
    bpy.context.collection.objects.link(hand)
    mod = hand.modifiers.new("Remesh", "REMESH")
    mod.mode, mod.voxel_size = "VOXEL", voxel
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = hand
    hand.select_set(True)
    bpy.ops.object.modifier_apply(modifier="Remesh")
    rig.select_set(True)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.parent_set(type="ARMATURE_AUTO")
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.update()
    return rig, hand


def curl(rig, amount=0.6):
    """Curl the left hand's FK finger controls by ``amount`` radians (X)."""
    for b in rig.pose.bones:
        if b.name.startswith(("f_index", "f_middle", "f_ring", "f_pinky")) and b.name.endswith(".L") \
                and b.name[-4:-2] in ("01", "02", "03") and "master" not in b.name:
            b.rotation_mode = "XYZ"
            b.rotation_euler[0] = amount
    return math.degrees(amount)


def forget_rigify():
    """Disable Rigify and drop the load_post handlers it leaves behind (Blender
    5.0's Rigify keeps its versioning handler after it is disabled, which then
    prints a traceback whenever a file with an armature is opened: noise in
    later tests' stderr)."""
    import addon_utils
    import bpy
    addon_utils.disable("rigify", default_set=True)
    for handlers in (bpy.app.handlers.load_post, bpy.app.handlers.load_pre):
        for h in list(handlers):
            if getattr(h, "__module__", "").startswith("rigify"):
                handlers.remove(h)
