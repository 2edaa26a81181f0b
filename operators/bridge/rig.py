# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender armatures <-> the numpy rig (``solvers.rig.Rig``): the supported
rig features, bounds, skinning weights, and reading/writing poses.  Rigs
work in world space, scene units."""
import numpy as np

from ...contact_edit.errors import ContactEditError
from ...solvers.rig import AXES, Dof, Skeleton, with_couplings
from .mesh import mesh_arrays, transform

EULER = {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"}


def _check_supported(arm_obj, mesh_obj):
    _check_armature(arm_obj)
    check_skin(arm_obj, mesh_obj)


def check_skin(arm_obj, mesh_obj):
    """The skin must be deformed by one vertex-group Armature modifier of
    ``arm_obj`` and nothing else (what the numpy skinning reproduces)."""
    if mesh_obj is None or mesh_obj.type != "MESH":
        raise ContactEditError("Choose the skinned mesh of the rig")
    mods = [m for m in mesh_obj.modifiers if m.show_viewport]
    arms = [m for m in mods if m.type == "ARMATURE"]
    if not arms or arms[0].object is not arm_obj:
        raise ContactEditError(f"{mesh_obj.name} has no Armature modifier using {arm_obj.name}")
    a = arms[0]
    if a.use_deform_preserve_volume:
        raise ContactEditError(f"{mesh_obj.name}: dual quaternion skinning (Preserve Volume) is not "
                               "supported; turn it off on the Armature modifier")
    if not a.use_vertex_groups or a.use_bone_envelopes:
        raise ContactEditError(f"{mesh_obj.name}: only vertex-group skinning is supported "
                               "(turn off Bone Envelopes, turn on Vertex Groups)")
    others = [m.name for m in mods if m.type != "ARMATURE"]
    if others:
        raise ContactEditError(f"{mesh_obj.name}: modifier(s) {', '.join(others)} change the skin; "
                               "apply or disable them before solving")
    if len(arms) > 1:
        raise ContactEditError(f"{mesh_obj.name} has more than one Armature modifier")
    if mesh_obj.data.shape_keys is not None and len(mesh_obj.data.shape_keys.key_blocks) > 1:
        raise ContactEditError(f"{mesh_obj.name}: shape keys drive the skin; the solver supports "
                               "bone skinning only (apply or remove the shape keys)")
    if mesh_obj.parent is not None and mesh_obj.parent_type not in {"OBJECT", "ARMATURE"}:
        raise ContactEditError(f"{mesh_obj.name}: parent it to the armature object, not to a bone")


def _check_armature(arm_obj):
    if arm_obj is None or arm_obj.type != "ARMATURE":
        raise ContactEditError("Choose an armature object as the rig")
    for pb in arm_obj.pose.bones:
        bad = [c.type for c in pb.constraints if c.type != "LIMIT_ROTATION" and c.enabled]
        if bad:
            raise ContactEditError(f"Bone {pb.name}: constraint {bad[0]} is not supported "
                                   "(only Limit Rotation); mute it to solve")
        if pb.bone.inherit_scale != "FULL" or not pb.bone.use_inherit_rotation:
            raise ContactEditError(f"Bone {pb.name}: only full scale and rotation inheritance is supported")
        if pb.bone.use_relative_parent or getattr(pb.bone, "use_local_location", True) is False:
            raise ContactEditError(f"Bone {pb.name}: relative parenting / non-local location is not supported")


def _limits(pb):
    """Per-axis (lo, hi) from an enabled LOCAL Limit Rotation constraint or the
    add-on's stored per-bone bounds (``pb['contact_edit_limits']`` = 6 floats).
    An inverted (min > max) or non-finite limit is a ContactEditError naming
    the bone and the axis (Blender would silently freeze that rotation)."""
    lim = {}
    stored = pb.get("contact_edit_limits")
    if stored is not None:
        try:
            vals = [float(v) for v in stored]
        except (TypeError, ValueError):
            vals = []
        if len(vals) != 6:
            raise ContactEditError(f"Bone {pb.name}: contact_edit_limits must be 6 numbers "
                                   "(min X, max X, min Y, max Y, min Z, max Z)")
        for i, ax in enumerate(AXES):
            lim[i] = _limit(pb, ax, vals[2 * i], vals[2 * i + 1], "contact_edit_limits")
    for c in pb.constraints:
        if c.type == "LIMIT_ROTATION" and c.enabled and c.owner_space == "LOCAL":
            for i, ax in enumerate("xyz"):
                if getattr(c, f"use_limit_{ax}"):
                    lim[i] = _limit(pb, ax.upper(), getattr(c, f"min_{ax}"), getattr(c, f"max_{ax}"),
                                    f"Limit Rotation constraint '{c.name}'")
    return lim


def _limit(pb, axis, lo, hi, where):
    lo, hi = float(lo), float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ContactEditError(f"Bone {pb.name}, {axis} axis: the {where} limits must be finite")
    if lo > hi:
        raise ContactEditError(
            f"Bone {pb.name}, {axis} axis: the {where} is inverted (min {np.degrees(lo):.4g}° > max "
            f"{np.degrees(hi):.4g}°), which would freeze that rotation: swap min and max")
    return lo, hi


def _euler_channels(pb):
    """(order, rotation values) of a pose bone; quaternion and axis-angle
    bones are expressed as XYZ Euler angles (three rotation DOFs)."""
    if pb.rotation_mode in EULER:
        return pb.rotation_mode, np.array(pb.rotation_euler)
    if pb.rotation_mode == "QUATERNION":
        e = pb.rotation_quaternion.normalized().to_euler("XYZ")
    else:
        import mathutils
        aa = pb.rotation_axis_angle
        e = mathutils.Quaternion(mathutils.Vector(aa[1:]), aa[0]).to_euler("XYZ")
    return "XYZ", np.array(e)


def rig_from_blender(arm_obj, mesh_obj, root=None, root_location=True):
    """Numpy rig of an armature + skinned mesh (world space, rest skin).

    DOFs: every unlocked rotation axis of every pose bone (quaternion and
    axis-angle bones give three), plus the unlocked location of the root
    bone (``root``: a bone name; default the first parentless bone) when
    ``root_location``; ``root="object"`` makes the armature object's own
    unlocked location/rotation the root DOFs instead (the skin must be
    parented to it).  Bounds: Limit Rotation constraints (LOCAL space) or
    stored per-bone bounds; unbounded rotations get (-pi, pi) around their
    current value, locations +-2 rig sizes (skin bounding-box diagonal)
    around the current value.  ``rest_theta`` is Blender's rest pose (zero
    channels, clipped into the bounds); the current pose is
    :func:`get_pose`.  Bounds always contain the current pose.
    """
    _check_supported(arm_obj, mesh_obj)
    if root == "object" and mesh_obj.parent is not arm_obj:
        raise ContactEditError(f"To move {arm_obj.name} itself, parent {mesh_obj.name} to it")
    skel, arm_world, to_rest = _kinematics(arm_obj, root, root_location, _rest_size(mesh_obj))
    # skin
    me = mesh_obj.data
    V, F = mesh_arrays(me)
    X = transform(to_rest @ np.array(mesh_obj.matrix_world), V)
    from ...contact_edit.mesh import SurfaceMesh
    try:
        Nrm = SurfaceMesh(X, F).vertex_normals
    except ContactEditError as e:
        raise ContactEditError(f"{mesh_obj.name}: {e}") from None
    # the Armature modifier deforms the undeformed mesh data: X is the rest skin
    W = _weights(mesh_obj, skel.names, len(V))
    return skel.rig(arm_world, X, Nrm, W, faces=F)


OBJECT_ROOT = "__object__"       # the name of the armature object's own transform in a Rig


def _kinematics(arm_obj, root, root_location, size):
    """(Skeleton, arm_world, to_rest) of an armature, parents first.

    ``root="object"``: the armature object's own location/rotation become the
    root DOFs (a virtual bone ``OBJECT_ROOT`` above every bone); ``arm_world``
    is then the frame the object lives in, and ``to_rest`` maps current world
    positions of the armature's children to that rig's rest frame."""
    import bpy
    bpy.context.view_layer.update()          # fresh matrix_world after parenting/moves
    bones = list(arm_obj.data.bones)
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parent = [index[b.parent.name] if b.parent else -1 for b in bones]
    perm = sorted(range(len(bones)), key=lambda i: _depth(bones[i]))   # parents first
    inv = {old: new for new, old in enumerate(perm)}
    names = [names[i] for i in perm]
    parent = [inv[parent[i]] if parent[i] >= 0 else -1 for i in perm]
    rest = [np.array(bones[i].matrix_local) for i in perm]
    owners = [arm_obj.pose.bones[n] for n in names]
    M_arm = np.array(arm_obj.matrix_world)
    arm_world, to_rest = M_arm, np.eye(4)
    if root == "object":
        names = [OBJECT_ROOT] + names
        parent = [-1] + [p + 1 if p >= 0 else 0 for p in parent]
        rest = [np.eye(4)] + rest
        owners = [arm_obj] + owners
        arm_world = M_arm @ np.linalg.inv(np.array(arm_obj.matrix_basis))
        to_rest = arm_world @ np.linalg.inv(M_arm)
        root_i = 0
    elif root is None:
        root_i = [i for i, p in enumerate(parent) if p < 0][0]
    else:
        if root not in index:
            raise ContactEditError(f"The armature has no bone named {root!r}; use a bone or 'object'")
        root_i = inv[index[root]]
    eul_order, loc0, rot0, scale0, dofs, lo, hi, th = [], [], [], [], [], [], [], []
    for b, pb in enumerate(owners):
        o, rv = _euler_channels(pb)
        eul_order.append(o)
        loc0.append(np.array(pb.location))
        rot0.append(rv)
        scale0.append(np.array(pb.scale))
        if b == root_i and root_location:
            for a in range(3):
                if not pb.lock_location[a]:
                    dofs.append(Dof(b, "loc", a, f"{names[b]}.loc.{AXES[a]}"))
                    lo.append(min(loc0[-1][a], 0.0) - 2.0 * size)
                    hi.append(max(loc0[-1][a], 0.0) + 2.0 * size)
                    th.append(0.0)
        elif b != root_i:
            for a, (l, h) in _slide_limits(pb).items():          # prismatic joints: location DOFs
                if pb.lock_location[a]:
                    continue
                dofs.append(Dof(b, "loc", a, f"{names[b]}.loc.{AXES[a]}"))
                lo.append(min(l, loc0[-1][a]))
                hi.append(max(h, loc0[-1][a]))
                th.append(float(np.clip(0.0, lo[-1], hi[-1])))
        lim = _limits(pb) if b or root != "object" else {}
        four = pb.rotation_mode in {"QUATERNION", "AXIS_ANGLE"}
        for a in range(3):
            locked = (all(pb.lock_rotation) and (not four or pb.lock_rotation_w)) if four \
                else pb.lock_rotation[a]
            if locked:
                continue
            dofs.append(Dof(b, "rot", a, f"{names[b]}.rot.{AXES[a]}"))
            l, h = lim.get(a, (min(rv[a], 0.0) - np.pi, max(rv[a], 0.0) + np.pi))
            lo.append(min(l, rv[a]))
            hi.append(max(h, rv[a]))
            th.append(float(np.clip(0.0, lo[-1], hi[-1])))
    dofs, _ = with_couplings(dofs, names, _robot_couplings(arm_obj))
    skel = Skeleton(names, parent, np.array(rest), eul_order, loc0, rot0, scale0, dofs, lo, hi, th)
    return skel, arm_world, to_rest


def _slide_limits(pb):
    """{axis: (lo, hi)} of the add-on's stored location bounds of a non-root
    bone (``pb['contact_edit_slide_limits']``: (lo, hi) for X, a robot's
    prismatic joint, or 6 numbers for X, Y, Z; scene units): the unlocked
    ones become location DOFs.  None stored: no location DOFs."""
    stored = pb.get("contact_edit_slide_limits")
    if stored is None:
        return {}
    try:
        vals = [float(v) for v in stored]
    except (TypeError, ValueError):
        vals = []
    if len(vals) not in (2, 6):
        raise ContactEditError(f"Bone {pb.name}: contact_edit_slide_limits must be 2 numbers (min X, max X) "
                               "or 6 (min X, max X, min Y, max Y, min Z, max Z)")
    out = {}
    for a in range(len(vals) // 2):
        lo, hi = vals[2 * a], vals[2 * a + 1]
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
            raise ContactEditError(f"Bone {pb.name}, {AXES[a]} axis: the slide limits ({lo:g}, {hi:g}) must be "
                                   "finite with min <= max")
        out[a] = (lo, hi)
    return out


def _robot_couplings(arm_obj):
    """The coupled joints of an imported robot hand (``contact_edit_robot``:
    URDF mimic / joint equalities exactly, closed loops by their fits) as
    bone-channel couplings, so the rig moves a driven bone with its driver
    as the armature's drivers do; [] for other armatures."""
    import json

    from ...solvers.robot import channel_couplings
    raw = arm_obj.get("contact_edit_robot") if arm_obj is not None else None
    if not raw:
        return []
    try:
        info = json.loads(raw)
        return channel_couplings(info.get("joints", {}), info.get("couplings", []))
    except (ValueError, TypeError, KeyError, AttributeError):
        raise ContactEditError(f"{arm_obj.name}: the stored robot record (contact_edit_robot) is damaged; "
                               "import the hand again") from None


def _depth(bone):
    d = 0
    while bone.parent:
        bone, d = bone.parent, d + 1
    return d


def _rest_size(mesh_obj):
    bb = np.array([list(c) for c in mesh_obj.bound_box])
    s = np.array(mesh_obj.matrix_world.to_scale())
    return float(np.linalg.norm((bb.max(axis=0) - bb.min(axis=0)) * s))


def _weights(mesh_obj, names, n):
    """Dense (V, B) vertex-group weights of deforming bones (one Python pass
    over the vertices' group memberships; cached by the callers)."""
    deform = {b.name for b in mesh_obj.find_armature().data.bones if b.use_deform} \
        if mesh_obj.find_armature() else set(names)
    col = {g.index: names.index(g.name) for g in mesh_obj.vertex_groups
           if g.name in names and g.name in deform}
    W = np.zeros((n, len(names)))
    for v in mesh_obj.data.vertices:
        for g in v.groups:
            j = col.get(g.group)
            if j is not None:
                W[v.index, j] = g.weight
    return W


def _owner(arm_obj, name):
    return arm_obj if name == OBJECT_ROOT else arm_obj.pose.bones[name]


def set_pose(arm_obj, rig, theta):
    """Write theta to the pose bones (locations, Euler angles; quaternion and
    axis-angle bones converted from their XYZ Euler DOFs)."""
    loc, rot, _ = rig.channels(rig.check_theta(theta))
    for b, name in enumerate(rig.names):
        write_channels(_owner(arm_obj, name), loc[b], rot[b])


def write_channels(pb, loc, rot):
    """Location and rotation (XYZ Euler for quaternion / axis-angle
    channels) of one pose bone (or object)."""
    import mathutils
    pb.location = loc
    if pb.rotation_mode in EULER:
        pb.rotation_euler = rot
    else:
        q = mathutils.Euler(rot, "XYZ").to_quaternion()
        if pb.rotation_mode == "QUATERNION":
            pb.rotation_quaternion = q
        else:
            ax, ang = q.to_axis_angle()
            pb.rotation_axis_angle = (ang, *ax)


def get_pose(arm_obj, rig):
    """Current theta of the pose bones (the inverse of :func:`set_pose`)."""
    out = np.empty(rig.n_dofs)
    for k, d in enumerate(rig.dofs):
        pb = _owner(arm_obj, rig.names[d.bone])
        if d.kind == "loc":
            out[k] = pb.location[d.axis]
        else:
            out[k] = _euler_channels(pb)[1][d.axis]
    return out


def key_pose(arm_obj, rig, frame):
    """Keyframe the rotation (and root location) channels the rig solves."""
    bones = {rig.names[d.bone] for d in rig.dofs}
    for name in bones:
        pb = _owner(arm_obj, name)
        path = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
            pb.rotation_mode, "rotation_euler")
        pb.keyframe_insert(path, frame=frame)
        if any(rig.dofs[k].kind == "loc" for k in rig.dof_index([name])):
            pb.keyframe_insert("location", frame=frame)
