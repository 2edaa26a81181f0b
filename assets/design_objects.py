# SPDX-License-Identifier: GPL-3.0-or-later
"""The design study's task objects (thesis 8.1, Fig. 8.2: a bowl, a box, a
lemon and a wine glass) and their object-side contact maps.

Geometry (no bpy; trimesh lathe profiles, unioned and made uniform by
Blender's voxel remesh in :func:`build_task`): metres, each object's origin
at the centre of its base (it stands on z = 0), sized for the default hand:

* ``CE_Bowl`` — a round bowl, 11 cm across the rim, 6.5 cm deep, 6 mm wall;
* ``CE_Box`` — the default scene's box (6 x 4.5 x 10 cm, rounded edges);
* ``CE_Lemon`` — a 7.4 x 5.4 cm lemon lying along X, pointed at both ends;
* ``CE_WineGlass`` — foot, 4.5 mm stem and a 4.5 mm-walled bowl, 17 cm tall.

Contact maps: each object carries a set of paired patches — the default
contact set (``assets/contacts.py``) painted on the *reference* hand (the
default hand) and transferred, mirrored, onto the object at
:data:`TASK_ANCHORS` (the anchors' form is that of ``OBJECT_ANCHORS``):
power wraps for the bowl, box and glass (palm, five tips, four middle
phalanges), a four-fingertip precision grip for the lemon.  The box reuses
the default box's refined anchors; the others were designed as the
default wraps mapped onto each object (:func:`designed_anchors`) and refined
by ``python assets/design_objects.py --refine`` (each round moves every
anchor to where the solved default hand put it; the table below is its
output).  :func:`store_contacts` stores the pairs on the reference hand and
the object (the artist tools' paired patches: editable afterwards).
"""
import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]

PLACEMENT = {"CE_Bowl": (-0.27, 0.10, -0.16), "CE_Box": (-0.09, 0.10, -0.16),
             "CE_Lemon": (0.09, 0.10, -0.16), "CE_WineGlass": (0.27, 0.10, -0.22)}
COLORS = {"CE_Bowl": (0.85, 0.83, 0.76), "CE_Box": (0.75, 0.6, 0.3), "CE_Lemon": (0.93, 0.80, 0.18),
          "CE_WineGlass": (0.62, 0.75, 0.80)}
VOXEL = {"CE_Bowl": 0.0026, "CE_Box": 0.0022, "CE_Lemon": 0.0018, "CE_WineGlass": 0.002}
BOWL = dict(rim_radius=0.055, bottom_radius=0.030, depth=0.065, wall=0.006)
LEMON = dict(half_length=0.037, radius=0.027, point=0.62)
GLASS = dict(foot_radius=0.034, foot=0.005, stem_radius=0.0045, stem_top=0.085, bowl_radius=0.040,
             rim_radius=0.033, height=0.17, wall=0.0045)


def _revolve(profile, sections=96):
    import trimesh
    return trimesh.creation.revolve(np.asarray(profile, float), sections=sections)


def bowl():
    """A round bowl: a closed (r, z) profile through the axis, lathed."""
    b = BOWL
    t = np.linspace(0.0, 1.0, 40)
    r_out = b["bottom_radius"] + (b["rim_radius"] - b["bottom_radius"]) * np.sin(0.5 * np.pi * t) ** 0.8
    z_out = b["depth"] * t
    inner = np.column_stack([r_out - b["wall"], z_out + b["wall"]])[::-1]
    inner = inner[inner[:, 1] <= b["depth"]]
    profile = np.vstack([[0.0, 0.0], np.column_stack([r_out, z_out]), [b["rim_radius"] - b["wall"], b["depth"]],
                         inner, [0.0, b["wall"]]])
    return [_revolve(profile)]


def box():
    from .objects import box as default_box
    return default_box()[0]


def lemon():
    """A lemon: a pointed spheroid lathed about Z, laid along X."""
    import trimesh
    c = LEMON
    z = c["half_length"] * np.cos(np.linspace(0.0, np.pi, 64))
    r = c["radius"] * np.clip(1.0 - (z / c["half_length"]) ** 2, 0.0, None) ** c["point"]
    m = _revolve(np.column_stack([r, z])[::-1])
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    m.apply_translation((0.0, 0.0, c["radius"]))
    return [m]


def wine_glass():
    """A wine glass: foot, stem and an open bowl with a ``wall`` thick wall."""
    g = GLASS
    t = np.linspace(0.0, 1.0, 40)
    z0, z1 = g["stem_top"], g["height"]
    zb = z0 + (z1 - z0) * t
    # the bowl's outer radius: from the stem up to its widest at 40 %, then in toward the rim
    widest = 0.4
    rise = np.sin(0.5 * np.pi * np.clip(t / widest, 0, 1)) ** 0.7
    fall = np.clip((t - widest) / (1 - widest), 0, 1) ** 1.6
    rb = np.where(t < widest, g["stem_radius"] + (g["bowl_radius"] - g["stem_radius"]) * rise,
                  g["bowl_radius"] - (g["bowl_radius"] - g["rim_radius"]) * fall)
    outer = np.column_stack([rb, zb])
    inner = np.column_stack([rb - g["wall"], zb])[::-1]
    inner = inner[(inner[:, 0] > 0.004) & (inner[:, 1] > z0 + 0.012)]
    profile = np.vstack([[0.0, 0.0], [g["foot_radius"], 0.0], [g["foot_radius"], 0.002],
                         [g["foot_radius"] - 0.004, g["foot"]], [g["stem_radius"] + 0.004, g["foot"] + 0.002],
                         [g["stem_radius"], g["foot"] + 0.008], outer, [g["rim_radius"] - g["wall"], z1],
                         inner, [0.0, inner[-1, 1] - 0.003]])
    return [_revolve(profile)]


TASKS = {"CE_Bowl": bowl, "CE_Box": box, "CE_Lemon": lemon, "CE_WineGlass": wine_glass}

# design of the wraps: (radius for the azimuth scale, height map (centre, scale, offset)), as refine_anchors.WRAPS
WRAPS = {"CE_Bowl": (0.050, (0.0525, 0.55, 0.036)),
         "CE_WineGlass": (0.040, (0.0525, 0.55, 0.125))}
# the lemon's precision grip from above (fingers pointing down): the thumb tip on its -Y side,
# the index, middle and ring tips on its +Y side, spread along its length (X); (start xyz, toward
# xyz) offsets from its origin (m), snapped to the surface
LEMON_PINCH = {
    "thumb tip": ((-0.004, -0.027, 0.036), (-0.004, -0.027, 0.026)),
    "index tip": ((-0.016, 0.026, 0.036), (-0.016, 0.026, 0.026)),
    "middle tip": ((0.004, 0.027, 0.036), (0.004, 0.027, 0.026)),
    "ring tip": ((0.022, 0.024, 0.036), (0.022, 0.024, 0.026)),
}

# task -> {patch: anchor} (OBJECT_ANCHORS form); the box is the default box: its anchors are
# assets/contacts.OBJECT_ANCHORS' (no refinement rounds, nothing committed here)
# BEGIN TASK_ANCHORS (written by assets/design_objects.py --refine --write)
TASK_ANCHORS = {
    "CE_Bowl": {
        "palm": (177.9, 0.0156, 22.3, 0.0098),
        "thumb tip": (111.5, 0.0583, -3.1, -0.0070),
        "index tip": (298.4, 0.0665, 7.8, -0.0012),
        "middle tip": (308.2, 0.0437, 7.9, -0.0016),
        "ring tip": (307.1, 0.0227, 8.9, -0.0013),
        "little tip": (293.3, 0.0037, 10.4, -0.0010),
        "index middle": (272.0, 0.0691, 8.5, -0.0010),
        "middle middle": (281.7, 0.0485, 7.9, -0.0015),
        "ring middle": (279.8, 0.0272, 7.5, -0.0014),
        "little middle": (265.0, 0.0070, 9.6, -0.0012),
    },
    "CE_Lemon": {
        "thumb tip": ((-0.0003, -0.0265, 0.0321), (-0.0057, -0.0244, 0.0255)),
        "index tip": ((-0.0168, 0.0201, 0.0360), (-0.0163, 0.0226, 0.0290)),
        "middle tip": ((0.0021, 0.0252, 0.0349), (0.0035, 0.0252, 0.0274)),
        "ring tip": ((0.0231, 0.0188, 0.0356), (0.0244, 0.0194, 0.0285)),
    },
    "CE_WineGlass": {
        "palm": (181.5, 0.1120, 27.5, 0.0081),
        "thumb tip": (90.1, 0.1384, -6.6, -0.0067),
        "index tip": (324.1, 0.1509, 11.1, -0.0017),
        "middle tip": (334.1, 0.1314, 10.6, -0.0012),
        "ring tip": (324.8, 0.1133, 10.2, -0.0014),
        "little tip": (303.5, 0.0966, 11.5, -0.0004),
        "index middle": (291.9, 0.1555, 10.1, -0.0016),
        "middle middle": (299.6, 0.1359, 10.2, -0.0014),
        "ring middle": (293.2, 0.1179, 9.3, -0.0014),
        "little middle": (273.5, 0.0994, 10.4, -0.0012),
    },
}
# END TASK_ANCHORS


def designed_anchors(name):
    """The designed (unrefined) anchors of task ``name``."""
    from .contacts import MUG_ANCHORS, OBJECT_ANCHORS
    if name == "CE_Box":
        return dict(OBJECT_ANCHORS["CE_Box"])
    if name == "CE_Lemon":
        return dict(LEMON_PINCH)
    radius, (c, k, off) = WRAPS[name]
    scale = 0.041 / radius
    out = {}
    for patch, (az, h, daz, dh) in MUG_ANCHORS.items():
        out[patch] = (184.0 + (az - 184.0) * scale, off + k * (h - c), daz * scale, k * dh)
    return out


def anchors(name):
    """The committed anchors of task ``name`` (the design when none are committed)."""
    if TASK_ANCHORS is not None and name in TASK_ANCHORS:
        return dict(TASK_ANCHORS[name])
    return designed_anchors(name)


def build_task(bpy, core, name, location=None, collection=None):
    """Build task object ``name`` into the current file: (object, its world SurfaceMesh)."""
    from contact_edit_ext.operators.bridge import mesh_from_arrays
    from . import build
    parts = TASKS[name]()
    V, F = build.union_remesh(bpy, parts, VOXEL[name], smooth=1)
    mesh = build.checked(core, name, V, F)
    me = mesh_from_arrays(bpy, name, mesh.V, mesh.F)
    me.materials.append(build.material(bpy, name, COLORS[name]))
    ob = bpy.data.objects.new(name, me)
    ob.location = PLACEMENT[name] if location is None else location
    (collection or bpy.context.scene.collection).objects.link(ob)
    bpy.context.view_layer.update()
    return ob, core.SurfaceMesh(mesh.V + np.asarray(ob.location), mesh.F)


def task_pairs(hand_mesh, obj_mesh, name, location, table=None, errors=None):
    """The task's ContactPairs: the default contact set on ``hand_mesh`` (the
    reference hand's rest skin) transferred onto ``obj_mesh`` (world) at
    ``table`` (default :func:`anchors`)."""
    from .contacts import default_object_pairs
    return default_object_pairs(hand_mesh, obj_mesh, name, location, anchors=anchors(name) if table is None else table,
                                errors=errors)


def store_contacts(hand_obj, obj, pairs):
    """Store the task's pairs on the reference hand and the object (paired
    patches), replacing the hand's earlier pairs with this object."""
    from contact_edit_ext.operators.store import patches
    patches.store_pairs(hand_obj, obj, pairs, replace=True)


CANDIDATE_COLLECTION = "Design Candidates"


def build_study(bpy, candidates=None, tasks=None, errors=None):
    """The design study's scene in the current (empty) file: the reference
    (default) hand ``CE_HandRig`` / ``CE_Hand`` at the origin, the variant
    ``candidates`` (names from ``design_hands.CANDIDATES`` other than
    'default'; default all) in the collection :data:`CANDIDATE_COLLECTION`,
    and the ``tasks`` (default all of :data:`TASKS`) with their contact maps
    stored.  Returns {task: number of pairs}."""
    from contact_edit_ext import contact_edit as core
    from contact_edit_ext.operators import bridge
    from . import build, design_hands
    candidates = [c for c in (design_hands.CANDIDATES if candidates is None else candidates) if c != "default"]
    tasks = list(TASKS) if tasks is None else list(tasks)
    _, hand_obj, _ = build.build_hand(bpy, core)
    coll = bpy.data.collections.new(CANDIDATE_COLLECTION)
    bpy.context.scene.collection.children.link(coll)
    for c in candidates:
        design_hands.build_candidate(bpy, c, collection=coll)
    hand = bridge.surface_mesh(hand_obj)
    out = {}
    for name in tasks:
        ob, mesh = build_task(bpy, core, name)
        pairs = task_pairs(hand, mesh, name, tuple(ob.location), errors=errors)
        store_contacts(hand_obj, ob, pairs)
        out[name] = int(sum(len(p.pairing[0]) for p in pairs))
    return out


ROUNDS = {"CE_Bowl": 5, "CE_Box": 0, "CE_Lemon": 2, "CE_WineGlass": 2}
"""Refinement rounds per task (--refine without --rounds)."""


def _refine(names, rounds, write):
    """Refine the designed anchors with the default hand (bpy module)."""
    import re
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "scripts"))
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext import contact_edit as core
    from contact_edit_ext.operators import bridge
    from assets import refine_anchors
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from assets import build
    arm, hand_obj, hand = build.build_hand(bpy, core)
    rig = bridge.rig_from_blender(arm, hand_obj)
    out = {k: dict(v) for k, v in (TASK_ANCHORS or {}).items()}      # the other tasks' committed anchors stay
    for name in names:
        n = ROUNDS[name] if rounds is None else rounds
        if n == 0:                          # the designed anchors stand (the box: the default box's)
            out.pop(name, None)
            continue
        _, mesh = build_task(bpy, core, name)
        out[name], _ = refine_anchors.refine(rig, hand, mesh, name, PLACEMENT[name], designed_anchors(name), n)
    src = refine_anchors.table(out).replace("OBJECT_ANCHORS", "TASK_ANCHORS")
    print(src)
    if write:
        path = ROOT / "assets" / "design_objects.py"
        text = path.read_text()
        pat = re.compile(r"(# BEGIN TASK_ANCHORS[^\n]*\n).*?(\n# END TASK_ANCHORS)", re.S)
        path.write_text(pat.sub(lambda m: m.group(1) + src + m.group(2), text))


def main(argv=None):
    ap = argparse.ArgumentParser(description="Refine the design study's task anchors")
    ap.add_argument("--refine", action="store_true")
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--objects", nargs="*", default=list(TASKS))
    ap.add_argument("--write", action="store_true")
    a = ap.parse_args(argv)
    if a.refine:
        _refine(a.objects, a.rounds, a.write)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    from assets.design_objects import main as _main       # the package's module (relative imports)
    sys.exit(_main())
