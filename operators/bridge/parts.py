# SPDX-License-Identifier: GPL-3.0-or-later
"""Rigid multi-part hands (meshes parented to bones, e.g. robot hands):
the voxel-union wrapper that carries the patches, and its rig."""
import numpy as np

from ...contact_edit.errors import ContactEditError
from .mesh import mesh_arrays, mesh_from_arrays, transform, world_arrays
from .rig import _check_armature, _kinematics, _rest_size, get_pose


def voxel_union(bpy, meshes, voxel_size, smooth=0):
    """Union of closed (V, F) parts by Blender's voxel remesh (OpenVDB),
    optionally smoothed, triangulated: a manifold (V, F) in the parts' frame."""
    if voxel_size <= 0:
        raise ContactEditError("The voxel size must be positive")
    Vs, Fs, off = [], [], 0
    for V, F in meshes:
        Vs.append(np.asarray(V, float))
        Fs.append(np.asarray(F, np.int64) + off)
        off += len(V)
    me = mesh_from_arrays(bpy, "_ce_tmp", np.vstack(Vs), np.vstack(Fs))
    ob = bpy.data.objects.new("_ce_tmp", me)
    bpy.context.scene.collection.objects.link(ob)
    try:
        m = ob.modifiers.new("remesh", "REMESH")
        m.mode, m.voxel_size, m.adaptivity = "VOXEL", voxel_size, 0.0
        if smooth:
            s = ob.modifiers.new("smooth", "SMOOTH")
            s.iterations, s.factor = smooth, 0.5
        ob.modifiers.new("tri", "TRIANGULATE")
        ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
        tmp = bpy.data.meshes.new_from_object(ev)
        V, F = mesh_arrays(tmp)
        bpy.data.meshes.remove(tmp)
    finally:
        bpy.data.objects.remove(ob)
        bpy.data.meshes.remove(me)
    if len(F) == 0:
        raise ContactEditError("The voxel size is too large for these parts: nothing was left")
    return V, F


def _kinematic_rig(arm_obj, size):
    """A Rig with the armature's kinematics and a one-vertex dummy skin."""
    skel, arm_world, _ = _kinematics(arm_obj, None, True, size)
    W = np.zeros((1, len(skel.names)))
    W[0, 0] = 1.0
    return skel, skel.rig(arm_world, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), W)


def rigid_parts(arm_obj):
    """Mesh children parented to bones: [(object, bone name)]."""
    out = [(c, c.parent_bone) for c in arm_obj.children
           if c.type == "MESH" and c.parent_type == "BONE" and c.parent_bone]
    if not out:
        raise ContactEditError(f"{arm_obj.name} has no mesh parts parented to its bones")
    return out


def _rest_parts(arm_obj, skel, rig):
    """Part meshes in world space at the rest pose (the current pose undone)."""
    from ...solvers.wrapper import Part
    K, _ = rig.skin_matrices(get_pose(arm_obj, rig))
    parts = []
    for ob, bone in rigid_parts(arm_obj):
        b = skel.names.index(bone)
        V, F = world_arrays(ob, evaluated=True)
        Kinv = np.linalg.inv(K[b])
        parts.append(Part(transform(Kinv, V), F, b))
    return parts


def make_wrapper(bpy, arm_obj, voxel_size, name=None, smooth=2):
    """A manifold wrapper around the armature's rigid parts, at the rest pose,
    skinned one-hot to the nearest part's bone (so it follows the pose in
    the viewport); returns the new mesh object (a child of the armature)."""
    _check_armature(arm_obj)
    size = float(np.linalg.norm(np.array(arm_obj.dimensions))) or 1.0
    skel, rig = _kinematic_rig(arm_obj, size)
    parts = _rest_parts(arm_obj, skel, rig)
    V, F = voxel_union(bpy, [(p.V, p.F) for p in parts], voxel_size, smooth)
    from ...solvers.wrapper import bind_to_parts
    bone, _, _, _ = bind_to_parts(V, parts)
    # the wrapper object sits at the armature's frame
    Ainv = np.linalg.inv(np.array(arm_obj.matrix_world))
    me = mesh_from_arrays(bpy, name or f"{arm_obj.name}_wrapper", transform(Ainv, V), F)
    ob = bpy.data.objects.new(me.name, me)
    for coll in arm_obj.users_collection:
        coll.objects.link(ob)
    ob.parent = arm_obj
    for b in np.unique(bone):
        g = ob.vertex_groups.new(name=skel.names[b])
        g.add(np.flatnonzero(bone == b).tolist(), 1.0, "REPLACE")
    mod = ob.modifiers.new("Armature", "ARMATURE")
    mod.object = arm_obj
    ob.display_type = "WIRE"
    ob.hide_render = True
    ob["contact_edit_wrapper"] = True
    return ob


def rig_from_rigid_parts(arm_obj, wrapper_obj):
    """RigidPartsRig of an armature with bone-parented rigid parts and the
    wrapper mesh that carries the patches (its undeformed data, world)."""
    from ...solvers.wrapper import RigidPartsRig
    _check_armature(arm_obj)
    if wrapper_obj is None or wrapper_obj.type != "MESH":
        raise ContactEditError("Choose the wrapper mesh of the rigid hand")
    skel, rig = _kinematic_rig(arm_obj, _rest_size(wrapper_obj))
    parts = _rest_parts(arm_obj, skel, rig)
    V, F = mesh_arrays(wrapper_obj.data)
    return RigidPartsRig(*skel.values(), np.array(arm_obj.matrix_world), transform(wrapper_obj.matrix_world, V), F, parts)
