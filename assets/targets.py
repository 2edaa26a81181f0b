# SPDX-License-Identifier: GPL-3.0-or-later
"""Target hands of the retargeting test data (thesis 6.3), built in the scene.

* :func:`proportion_variant` — the default procedural hand (``assets/hand.py``)
  with three fingers and a thumb (no little finger), fingers 1.2x longer and
  1.15x thicker on a narrower palm: an armature ``CE_VariantRig`` (Limit
  Rotation bounds like the default hand) and its skinned, voxel-remeshed skin
  ``CE_Variant``.
* :func:`robot_hand` — a procedural 16-DOF rigid four-finger hand in the
  manner of the Allegro hand: a palm box on the root bone ``palm`` (free
  location + rotation: 6 root DOFs) and, per finger, a base link that
  abducts (bone Z) and three links that flex (bone X), boxes and capsules
  parented to their bones (``CE_RobotRig``, parts ``CE_Robot.<bone>``).
  Joint bounds are the add-on's stored per-bone bounds
  (``pose_bone['contact_edit_limits']``, 6 floats, radians); the manifold
  wrapper ``CE_Robot_wrapper`` (``bridge.make_wrapper``) carries the contacts.

Hand frame as the default hand: wrist at the origin (plus ``location``),
fingers along +Y, palm facing -Z, thumb on -X; metres.
"""
from dataclasses import replace

import numpy as np

from .hand import FingerSpec, HandSpec

DEG = np.pi / 180.0
VARIANT_COLOR = (0.55, 0.62, 0.80)
ROBOT_COLOR = (0.30, 0.31, 0.34)

# Allegro-like joint bounds (radians): abduction, then the three flexions
FINGER_LIMITS = ((-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618))
THUMB_LIMITS = ((-0.10, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719))
# robot finger: name -> (base, direction, link lengths (abduction link + 3 phalanges), capsule radius)
ROBOT_FINGERS = {
    "index": ((-0.026, 0.098, 0.0), (0.0, 1.0, 0.0), (0.012, 0.045, 0.035, 0.030), 0.0095),
    "middle": ((0.0, 0.098, 0.0), (0.0, 1.0, 0.0), (0.012, 0.047, 0.036, 0.030), 0.0095),
    "ring": ((0.026, 0.098, 0.0), (0.0, 1.0, 0.0), (0.012, 0.045, 0.035, 0.030), 0.0095),
    "thumb": ((-0.036, 0.030, -0.012), (-0.55, 0.78, -0.30), (0.012, 0.040, 0.035, 0.032), 0.0100),
}
THUMB_PALM_SIDE = (0.72, 0.15, -0.68)
PALM_BOX = ((0.080, 0.095, 0.024), (0.0, 0.050, 0.0))      # extents, centre


def variant_spec(length=1.2, thickness=1.15, palm=0.82):
    """The proportion variant's HandSpec: index, middle and ring fingers
    and the thumb of the default hand, phalanges ``length`` x longer and
    ``thickness`` x thicker, the palm ``palm`` x as wide."""
    base = HandSpec()
    keep = [f for f in base.fingers if f.name != "little"]
    xs = np.array([-0.0225, 0.0, 0.0225])            # knuckles spread over the narrower palm

    def scaled(f, x=None):
        b = f.base if x is None else (float(x), f.base[1], f.base[2])
        return FingerSpec(f.name, b, f.direction, tuple(length * np.array(f.lengths)),
                          thickness * f.radius, f.palm_side)

    fingers = [scaled(f, x) for f, x in zip(keep, xs)]
    fingers = [replace(f, direction=d) for f, d in zip(fingers, [(-0.08, 1.0, 0.0), (0.0, 1.0, 0.0), (0.08, 1.0, 0.0)])]
    return HandSpec(fingers=fingers, thumb=scaled(base.thumb), palm_half_width=palm * base.palm_half_width,
                    palm_thickness=base.palm_thickness, wrist_half_width=palm * base.wrist_half_width,
                    voxel_size=base.voxel_size, taper=base.taper)


def _link(bpy, ob, collection=None):
    (collection or bpy.context.scene.collection).objects.link(ob)
    return ob


def proportion_variant(bpy, spec=None, location=(0.0, 0.0, 0.0), names=("CE_VariantRig", "CE_Variant")):
    """Build the proportion variant: (armature, skinned mesh) objects."""
    from contact_edit_ext import contact_edit as core
    from . import build
    spec = spec or variant_spec()
    arm, ob, _ = build.build_hand(bpy, core, spec, name=names[1], arm_name=names[0], color=VARIANT_COLOR)
    arm.location = location
    bpy.context.view_layer.update()
    return arm, ob


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def robot_skeleton():
    """Bones as dicts (name, parent, head, tail, z roll axis, axis 'Z'/'X'
    of the one free rotation, limits (lo, hi), connect), the root first."""
    bones = [dict(name="palm", parent=None, head=np.zeros(3), tail=np.array([0.0, 0.05, 0.0]),
                  z=np.array([0.0, 0.0, -1.0]), axis=None, limits=None, connect=False)]
    for name, (base, direction, lengths, _) in ROBOT_FINGERS.items():
        d = _unit(direction)
        z = _unit(THUMB_PALM_SIDE) if name == "thumb" else np.array([0.0, 0.0, -1.0])
        z = _unit(z - d * (z @ d))
        lims = THUMB_LIMITS if name == "thumb" else FINGER_LIMITS
        p, parent = np.asarray(base, float), "palm"
        for s, (length, lim) in enumerate(zip(lengths, lims)):
            bn = f"{name}.{s + 1:02d}"
            tail = p + d * length
            bones.append(dict(name=bn, parent=parent, head=p.copy(), tail=tail, z=z, axis="Z" if s == 0 else "X",
                              limits=lim, connect=s > 0))
            parent, p = bn, tail
    return bones


def robot_parts():
    """{bone: trimesh part} at the rest pose (hand frame): the palm box, a
    box per base (abduction) link, a capsule per phalanx (overlapping at the
    joints so the wrapper is one piece)."""
    import trimesh
    parts = {}
    ext, centre = PALM_BOX
    palm = trimesh.creation.box(extents=ext)
    palm.apply_translation(centre)
    parts["palm"] = palm
    radius = {n: r for n, (_, _, _, r) in ROBOT_FINGERS.items()}
    for b in robot_skeleton()[1:]:
        h, t = b["head"], b["tail"]
        y = _unit(t - h)
        z = b["z"]
        x = np.cross(y, z)
        L = float(np.linalg.norm(t - h))
        r = radius[b["name"].split(".")[0]]
        if b["axis"] == "Z":
            m = trimesh.creation.box(extents=(2.3 * r, L + 0.004, 2.1 * r))
        else:
            m = trimesh.creation.capsule(height=L, radius=r * (0.96 ** (int(b["name"][-2:]) - 2)), count=[16, 16])
            m.apply_translation((0.0, 0.0, -0.5 * m.bounds[:, 2].sum()))     # centred on its axis (Z)
            m.apply_transform(np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]))
        R = np.eye(4)
        R[:3, :3] = np.column_stack([x, y, z])
        R[:3, 3] = 0.5 * (h + t)
        m.apply_transform(R)
        parts[b["name"]] = m
    return parts


def robot_hand(bpy, location=(0.0, 0.0, 0.0), name="CE_Robot", voxel_size=0.0025):
    """Build the rigid robot hand: (armature, wrapper) objects; the parts
    are the armature's bone-parented children."""
    import mathutils
    from contact_edit_ext.operators.bridge import make_wrapper, mesh_from_arrays
    from . import build
    bones = robot_skeleton()
    arm = build.armature_from_bones(bpy, f"{name}Rig", bones)
    for b in bones:
        pb = arm.pose.bones[b["name"]]
        pb.rotation_mode = "XYZ"
        pb.lock_scale = [True] * 3
        if b["axis"] is None:                         # the root: free location and rotation
            pb.lock_location = [False] * 3
            pb.lock_rotation = [False] * 3
            pb["contact_edit_limits"] = [-np.pi, np.pi] * 3
            continue
        pb.lock_location = [True] * 3
        pb.lock_rotation = [ax != b["axis"] for ax in "XYZ"]
        lim = [0.0] * 6
        i = "XYZ".index(b["axis"])
        lim[2 * i], lim[2 * i + 1] = b["limits"]
        pb["contact_edit_limits"] = lim
    mat = build.material(bpy, name, ROBOT_COLOR)
    for bone, part in robot_parts().items():
        me = mesh_from_arrays(bpy, f"{name}.{bone}", np.asarray(part.vertices), np.asarray(part.faces), smooth=False)
        me.materials.append(mat)
        ob = _link(bpy, bpy.data.objects.new(f"{name}.{bone}", me))
        ob.parent = arm
        ob.parent_type = "BONE"
        ob.parent_bone = bone
        bpy.context.view_layer.update()
        ob.matrix_world = mathutils.Matrix.Identity(4)      # vertices are in the hand frame at rest
    arm.location = location
    bpy.context.view_layer.update()
    wrapper = make_wrapper(bpy, arm, voxel_size, name=f"{name}_wrapper")
    bpy.context.view_layer.update()
    return arm, wrapper
