# SPDX-License-Identifier: GPL-3.0-or-later
"""Write ``assets/default_scene.blend``: the default rigged hand and objects.

Run with the bpy module (``make assets`` or ``python assets/build.py``).
Holds the armature ``CE_HandRig`` with its skinned mesh ``CE_Hand``
(Armature modifier, normalized vertex groups, Limit Rotation constraints)
and the objects CE_Box, CE_Sphere, CE_Cylinder, CE_Mug, CE_Scissors,
CE_Rock.  Everything is generated: ``assets/hand.py``, ``assets/objects.py``.
The saved 3D Views of every workspace look at the hand and the mug from
below the palm, at a distance that fills the view, with a 1 mm near clip
(``frame_views``; tests/bpy_module/test_ui.py checks the framing).
"""
import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from assets.hand import HandSpec, skeleton, skin_parts, skin_weights   # noqa: E402
from assets.objects import OBJECTS                                      # noqa: E402

# where each object stands in the default scene (metres); the hand rests at
# the origin, palm down, fingers along +Y
PLACEMENT = {"CE_Mug": (0.0, 0.10, -0.16), "CE_Box": (0.16, 0.10, -0.16),
             "CE_Sphere": (-0.16, 0.10, -0.16), "CE_Cylinder": (0.30, 0.10, -0.16),
             "CE_Scissors": (-0.30, 0.10, -0.16), "CE_Rock": (0.0, 0.28, -0.16)}
# the saved 3D views (every VIEW_3D of every workspace): the hand and the mug
# filling the view, seen from below the palm in a 3/4 view from the thumb side
# and the wrist (direction from the target toward the eye, world Z up)
VIEW_TARGETS = ("CE_Hand", "CE_Mug")
VIEW_FROM = (-0.45, -0.75, -0.55)
VIEW_FILL = 0.85           # the targets span this much of the view's limiting dimension
VIEW_CLIP = (0.001, 100.0)  # metres: a 20 cm hand seen from 30 cm
VIEW_SENSOR = 72.0         # mm: Blender's viewport frames lens / (36 mm * 2) (CAMERA_PARAM_ZOOM_INIT_PERSP)
COLORS = {"CE_Hand": (0.80, 0.58, 0.47), "CE_Mug": (0.25, 0.42, 0.72), "CE_Box": (0.75, 0.6, 0.3),
          "CE_Sphere": (0.6, 0.25, 0.25), "CE_Cylinder": (0.4, 0.6, 0.4),
          "CE_Scissors": (0.2, 0.2, 0.25), "CE_Rock": (0.5, 0.48, 0.45)}


def union_remesh(bpy, parts, voxel, smooth=3):
    """Union of closed trimesh parts by Blender's voxel remesh (see bridge)."""
    from contact_edit_ext.operators.bridge import voxel_union
    return voxel_union(bpy, [(np.asarray(p.vertices), np.asarray(p.faces)) for p in parts], voxel, smooth)


def checked(core, name, V, F):
    """Validate with the core (watertight, manifold, oriented) and weld."""
    mesh = core.SurfaceMesh(V, F)
    if (mesh.opp < 0).any():
        raise RuntimeError(f"{name} has boundary edges")
    return mesh


def material(bpy, name, color):
    mat = bpy.data.materials.new(name + "_mat")
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.55
    mat.diffuse_color = (*color, 1.0)
    return mat


def armature_from_bones(bpy, name, bones, collection=None):
    """A new armature object ``name`` (linked to ``collection``, default the
    scene's) with one bone per dict of ``bones`` (name, parent, head, tail,
    z (the roll axis), connect), in rest pose; back in Object Mode."""
    arm_data = bpy.data.armatures.new(name)
    arm = bpy.data.objects.new(name, arm_data)
    (collection or bpy.context.scene.collection).objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    eb = {}
    for b in bones:
        e = arm_data.edit_bones.new(b["name"])
        e.head, e.tail = b["head"].tolist(), b["tail"].tolist()
        e.align_roll(b["z"].tolist())
        if b["parent"]:
            e.parent = eb[b["parent"]]
            e.use_connect = b["connect"]
        eb[b["name"]] = e
    bpy.ops.object.mode_set(mode="OBJECT")
    return arm


def build_armature(bpy, spec, name="CE_HandRig"):
    bones = skeleton(spec)
    arm = armature_from_bones(bpy, name, bones)
    for b in bones:
        pb = arm.pose.bones[b["name"]]
        pb.rotation_mode = "XYZ"
        pb.lock_rotation = [ax not in b["limits"] for ax in "XYZ"]
        pb.lock_location = [not b["root"]] * 3
        pb.lock_scale = [True] * 3
        if b["root"]:
            continue
        c = pb.constraints.new("LIMIT_ROTATION")
        c.owner_space = "LOCAL"
        for ax in "XYZ":
            if ax in b["limits"]:
                lo, hi = b["limits"][ax]
                setattr(c, f"use_limit_{ax.lower()}", True)
                setattr(c, f"min_{ax.lower()}", float(lo))
                setattr(c, f"max_{ax.lower()}", float(hi))
    return arm


def build_hand(bpy, core, spec=None, name="CE_Hand", arm_name="CE_HandRig", color=None):
    """The rigged hand of ``spec``: (armature, skinned mesh object, its SurfaceMesh)."""
    from contact_edit_ext.operators.bridge import mesh_from_arrays
    spec = spec or HandSpec()
    arm = build_armature(bpy, spec, name=arm_name)
    V, F = union_remesh(bpy, skin_parts(spec), spec.voxel_size)
    mesh = checked(core, name, V, F)
    W, names = skin_weights(mesh.V, spec)
    me = mesh_from_arrays(bpy, name, mesh.V, mesh.F)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    for j, bn in enumerate(names):
        vg = ob.vertex_groups.new(name=bn)
        idx = np.flatnonzero(W[:, j] > 0)
        # group vertices by (quantized) weight: few add() calls
        q = np.round(W[idx, j], 6)
        for w in np.unique(q):
            vg.add(idx[q == w].tolist(), float(w), "REPLACE")
    ob.parent = arm
    mod = ob.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    mod.use_vertex_groups, mod.use_deform_preserve_volume = True, False
    me.materials.append(material(bpy, name, COLORS[name] if color is None else color))
    return arm, ob, mesh


def build_object(bpy, core, name):
    from contact_edit_ext.operators.bridge import mesh_from_arrays
    parts, voxel = OBJECTS[name]()
    if voxel is None:
        V, F = np.asarray(parts[0].vertices), np.asarray(parts[0].faces)
    else:
        V, F = union_remesh(bpy, parts, voxel, smooth=1)
    mesh = checked(core, name, V, F)
    me = mesh_from_arrays(bpy, name, mesh.V, mesh.F)
    me.materials.append(material(bpy, name, COLORS[name]))
    ob = bpy.data.objects.new(name, me)
    ob.location = PLACEMENT[name]
    bpy.context.scene.collection.objects.link(ob)
    return ob, mesh


def build_scene(bpy, core, spec=None):
    """Build the default scene into the current (empty) file; returns a dict
    of the objects' face counts and genus (for the report)."""
    info = {}
    arm, hand, hm = build_hand(bpy, core, spec)
    info["CE_Hand"] = dict(faces=hm.n_faces, genus=_genus(hm), bones=len(arm.data.bones))
    for name in OBJECTS:
        _, m = build_object(bpy, core, name)
        info[name] = dict(faces=m.n_faces, genus=_genus(m))
    return info


def view_focal(lens, width, height):
    """(fx, fy): a 3D View's perspective scale in normalized device
    coordinates; the sensor spans the longer side of the region (AUTO fit)."""
    f = 2.0 * lens / VIEW_SENSOR
    return (f, f * width / height) if width >= height else (f * height / width, f)


def frame_views(bpy, targets=VIEW_TARGETS, direction=VIEW_FROM, fill=VIEW_FILL, clip=VIEW_CLIP):
    """Point every VIEW_3D space of every screen at ``targets``: a
    perspective view from ``direction`` (world Z up) at the distance where
    the targets' vertices span ``fill`` of the area's limiting dimension,
    centred on them.  Returns the number of views set."""
    from mathutils import Vector
    P = []
    for n in targets:
        obj = bpy.data.objects[n]
        V = np.empty(3 * len(obj.data.vertices))
        obj.data.vertices.foreach_get("co", V)
        M = np.array(obj.matrix_world)
        P.append(V.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3])
    P = np.vstack(P)
    rot = Vector(direction).normalized().to_track_quat("Z", "Y")
    R = np.array(rot.to_matrix())                   # columns: the view's x, y and z (toward the eye)
    n = 0
    for screen in bpy.data.screens:
        for area in screen.areas:
            for space in area.spaces:
                if space.type != "VIEW_3D":
                    continue
                fx, fy = view_focal(space.lens, max(area.width, 1), max(area.height, 1))
                centre = (P.min(axis=0) + P.max(axis=0)) / 2
                for _ in range(4):                  # centre the projected extent
                    Q = (P - centre) @ R
                    dist = float(np.max(Q[:, 2] + np.maximum(fx * np.abs(Q[:, 0]), fy * np.abs(Q[:, 1])) / fill))
                    depth = dist - Q[:, 2]
                    x, y = fx * Q[:, 0] / depth, fy * Q[:, 1] / depth
                    centre = centre + R @ [(x.max() + x.min()) / 2 * dist / fx, (y.max() + y.min()) / 2 * dist / fy, 0]
                Q = (P - centre) @ R
                dist = float(np.max(Q[:, 2] + np.maximum(fx * np.abs(Q[:, 0]), fy * np.abs(Q[:, 1])) / fill))
                r3d = space.region_3d
                r3d.view_perspective = "PERSP"
                r3d.view_location = centre.tolist()
                r3d.view_rotation = rot
                r3d.view_distance = dist
                space.clip_start, space.clip_end = clip
                n += 1
    return n


def _genus(mesh):
    E = mesh.n_faces * 3 // 2
    chi = len(mesh.V) - E + mesh.n_faces
    return int((2 - chi) // 2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "assets" / "default_scene.blend"))
    args = ap.parse_args(argv)
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext import contact_edit as core
    t0 = time.perf_counter()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    info = build_scene(bpy, core)
    info["views"] = frame_views(bpy)
    bpy.ops.wm.save_as_mainfile(filepath=str(pathlib.Path(args.out).resolve()), compress=True)
    for k, v in info.items():
        print(f"{k:12s} {v}")
    print(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
