# SPDX-License-Identifier: GPL-3.0-or-later
"""Patch data in the .blend: PropertyGroups on each object.

``obj.contact_edit.patches`` is a collection of patches; each keeps its AE
axis as a small JSON string, the mesh fingerprint, and per contact point
(bulk arrays through foreach_get/set, float32) the axis index, r, theta,
the reconstructed surface point (rest-mesh face + barycentric, so overlays
and picking work on the posed mesh), the object-space rest position at the
last write (for re-projection after a topology change) and the index of the
paired point on the partner patch (-1 = unpaired).  Only
``operators/store/patches.py`` writes these.  Groups
are lists of member patch ids.  Everything survives save/reload, undo and
appending the object into another file; no Python references to Blender
data are kept.
"""
import bpy
from bpy.props import (BoolProperty, CollectionProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

PALETTE = [(0.95, 0.25, 0.2), (0.2, 0.6, 0.95), (0.3, 0.85, 0.35), (0.95, 0.75, 0.2),
           (0.75, 0.35, 0.9), (0.2, 0.85, 0.85), (0.95, 0.5, 0.7), (0.6, 0.6, 0.6)]


class ContactEditPoint(bpy.types.PropertyGroup):
    axis_index: IntProperty()
    r: FloatProperty()
    theta: FloatProperty()
    co: FloatVectorProperty(size=3)
    face: IntProperty(default=-1, description="Rest-mesh triangle of the point (-1: not stored yet)")
    bary: FloatVectorProperty(size=3, description="Barycentric coordinates in that triangle")
    pair_index: IntProperty(default=-1)
    missed: BoolProperty(default=False, description="The pack could not embed this point")
    pack_error: FloatProperty(default=0.0, description="Reconstruction error of the pack (in h)")


class ContactEditPatch(bpy.types.PropertyGroup):
    uid: IntProperty(description="Stable id of the patch on its object")
    model: StringProperty(default="AE")
    axis_json: StringProperty(description="The patch axis (JSON)")
    fingerprint: StringProperty(description="Topology of the mesh the patch was made on")
    axis_co: StringProperty(description="Object-space rest positions of the axis points (JSON)")
    points: CollectionProperty(type=ContactEditPoint)
    color: FloatVectorProperty(name="Color", subtype="COLOR", size=3, min=0.0, max=1.0,
                               default=(0.95, 0.25, 0.2))
    visible: BoolProperty(name="Visible", default=True)
    paired_object: PointerProperty(name="Paired With", type=bpy.types.Object)
    paired_uid: IntProperty(default=-1)
    # keyable channels (thesis 5.4.4), applied to the stored base state above at each frame by
    # operators/animation (contact_edit.keyframes.evaluate); the base itself never changes
    anim_offset: FloatVectorProperty(name="Offset", size=2, subtype="XYZ", unit="LENGTH",
                                     default=(0.0, 0.0), options={"ANIMATABLE"},
                                     description="Move the patch over the surface: (u, v) along the start "
                                                 "point's direction and to its left (scene units)")
    anim_rotation: FloatProperty(name="Rotation", subtype="ANGLE", default=0.0, options={"ANIMATABLE"},
                                 description="Rotate the patch about its start point (CCW about the normal)")
    anim_bend: FloatVectorProperty(name="Bend", size=32, subtype="NONE", unit="ROTATION", default=(0.0,) * 32,
                                   options={"ANIMATABLE"},
                                   description="Bend angle at each intermediate axis point (index k-1 = "
                                               "axis point k)")
    anim_radial_scale: FloatProperty(name="Radial Scale", default=1.0, min=0.01, max=100.0,
                                     soft_min=0.1, soft_max=10.0, options={"ANIMATABLE"},
                                     description="Scale the patch's width (every point's distance to the axis)")
    anim_axial_scale: FloatProperty(name="Axial Scale", default=1.0, min=0.01, max=100.0,
                                    soft_min=0.1, soft_max=10.0, options={"ANIMATABLE"},
                                    description="Scale the patch's length (every axis segment)")
    anim_weight: FloatProperty(name="Weight", default=1.0, min=0.0, max=1.0, subtype="FACTOR",
                               options={"ANIMATABLE"},
                               description="Activity of the contact: 0 = released (the solver leaves "
                                           "its pairs out), 1 = full weight")


class ContactEditGroup(bpy.types.PropertyGroup):
    members: StringProperty(description="Comma-separated patch ids, the first one leads")


class ContactEditObjectData(bpy.types.PropertyGroup):
    patches: CollectionProperty(type=ContactEditPatch)
    active_index: IntProperty(name="Active Patch", default=0)
    groups: CollectionProperty(type=ContactEditGroup)
    next_uid: IntProperty(default=1)


_classes = (ContactEditPoint, ContactEditPatch, ContactEditGroup, ContactEditObjectData)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(_classes)


def register():
    _register_classes()
    bpy.types.Object.contact_edit = PointerProperty(type=ContactEditObjectData)


def unregister():
    del bpy.types.Object.contact_edit
    _unregister_classes()
