# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene's retargeting settings (the Retarget panel): the source motion,
the target rig, the annotations (charts = pairs of axial curves, markers =
pairs of point sets; both are patches drawn with the artist tools, named
here) and the pipeline options.  Saved with the .blend."""
import bpy
from bpy.props import (CollectionProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

from ...solvers.retarget.problem import DEFAULT_WEIGHTS as W
from ...solvers.retarget.refine import CORRECT_ITER
from ..grasp.settings import _is_armature, _is_mesh   # the pointer polls, one definition

MAX_WEIGHT = 1e6

CONTACT_ITEMS = [
    ("GIVEN", "Given", "Contacts stored on the object per frame (imported, e.g. from GRAB): paired with "
                       "the source hand by rays along the object normals"),
    ("DISTANCE", "Distance", "Source hand vertices closer to the object than the threshold"),
]
MARKER_ITEMS = [
    ("AREA", "Area", "Point i of the source patch with point i of the target patch (a transferred patch)"),
    ("POINT", "Point", "The first axis point of each patch: one marker"),
    ("MANY_TO_ONE", "Many to One", "Every target point on the source patch's first axis point"),
]


class ContactEditRetargetChart(bpy.types.PropertyGroup):
    """One chart of the atlas: the axis of a source patch and of a target
    patch (empty target: this chart's contacts are dropped)."""
    __annotations__ = {
        "source_patch": StringProperty(name="Source Patch", description="Patch on the source hand whose axis "
                                                                         "is this chart's axial curve"),
        "target_patch": StringProperty(name="Target Patch", description="Patch on the target hand with the "
                                                                         "corresponding axis (empty: drop "
                                                                         "these contacts)"),
        "radial_scale": FloatProperty(name="Radial Scale", default=1.0, min=0.01, max=100.0, soft_min=0.5,
                                      soft_max=2.0, description="lambda_s: scales every contact's distance "
                                                                "from its axis point on the target"),
        "axis_scale": FloatProperty(name="Axis Scale", default=1.0, min=0.01, max=100.0, soft_min=0.5,
                                    soft_max=2.0, description="lambda_a: scales the axis segments on the target "
                                                              "(longer or shorter fingers)"),
        "anchor": EnumProperty(
            name="Anchor", default="BASE",
            items=[("BASE", "Base", "Contacts keep their fraction of the axis (lambda_a scales the target axis)"),
                   ("TIP", "Tip", "Contacts keep their distance from the axis's end, the fingertip (lambda_a "
                                  "scales that distance): long fingers grasp with their tips")],
            description="Where the contacts are measured from along the target axis"),
        "radius": FloatProperty(name="Radius", default=0.0, min=0.0, max=10.0, subtype="DISTANCE",
                                description="Contacts farther than this from their axis point are dropped "
                                            "(0: the Chart Radius)"),
    }


class ContactEditRetargetMarker(bpy.types.PropertyGroup):
    __annotations__ = {
        "source_patch": StringProperty(name="Source Patch"),
        "target_patch": StringProperty(name="Target Patch"),
        "mode": EnumProperty(name="Mode", items=MARKER_ITEMS, default="AREA"),
        "weight": FloatProperty(name="Weight", default=1.0, min=0.0, max=MAX_WEIGHT),
    }


def pipeline_props():
    """The options shared by the panel and the pipeline operators."""
    return {
        "contact_mode": EnumProperty(name="Contacts", items=CONTACT_ITEMS, default="GIVEN"),
        "contact_threshold": FloatProperty(name="Threshold", default=0.004, min=1e-6, max=1.0, subtype="DISTANCE",
                                           description="Distance mode: hand vertices this close are in contact"),
        "pair_cutoff": FloatProperty(name="Cutoff", default=0.015, min=1e-6, max=1.0, subtype="DISTANCE",
                                     description="Pairs farther apart than this are dropped"),
        "max_pairs": IntProperty(name="Pairs per Frame", default=300, min=0, max=10 ** 7,
                                 description="Contact pairs kept per frame, spread over the hand (0: all)"),
        "measure_every": IntProperty(name="Measure Every", default=1, min=1, max=100000,
                                     description="Intersections are measured on every n-th frame"),
        "chart_radius": FloatProperty(name="Chart Radius", default=0.02, min=1e-5, max=10.0, subtype="DISTANCE",
                                      description="Contacts farther than this from their axis point are dropped"),
        "chart_scales": EnumProperty(
            name="Chart Scales", default="EXPLICIT",
            items=[("EXPLICIT", "Explicit", "Each chart's Radial and Axis Scale as they are"),
                   ("AUTO", "Automatic", "From the paired axes' lengths and girths (isometric, shrunk where the "
                                         "target is smaller); each chart's scales multiply them")],
            description="Where the charts' radial and axial scales come from"),
        "reference_frame": IntProperty(name="Reference Frame", default=-1, min=-1, max=1048574,
                                       description="Frame whose source shape the atlas is built on "
                                                   "(-1: the mesh data itself)"),
        "workers": IntProperty(name="Processes", default=1, min=1, max=64,
                               description="Frames solved in parallel processes (pass 2)"),
        "acc_threshold": FloatProperty(name="Acceleration", default=500.0, min=1e-3, max=1e9,
                                       description="Refinement threshold: fps x second difference per DOF, "
                                                   "in deg/s (rotations) or cm/s (locations)"),
        "rounds": IntProperty(name="Rounds", default=20, min=0, max=1000,
                              description="Refinement rounds at most"),
        "n_control": IntProperty(name="Control Points", default=80, min=4, max=100000,
                                 description="Control points of the B-spline per DOF"),
        "contact_loss": EnumProperty(name="Contact Loss", default="L1", items=(
            ("L1", "L1", "Contact distances minimised unsquared (reweighted least squares): what the contact "
                         "distance metric averages; a few unreachable pairs do not drag the hand"),
            ("L2", "L2", "Squared contact distances, thesis Eq. 6.3 as written")),
            description="How the per-frame solve weighs the contact distances"),
        "correct_iterations": IntProperty(name="Curve Correction", default=CORRECT_ITER, min=0, max=1000,
                                          description="Iterations solving the fitted curve's control points "
                                                      "against the contacts of every frame (0 = bake the "
                                                      "plain fit)"),
        "weight_marker": FloatProperty(name="Markers", default=W["marker"], min=0.0, max=MAX_WEIGHT,
                                       description="lambda_m: squared marker distances (per cm^2)"),
        "weight_distance": FloatProperty(name="Contact Distance", default=W["distance"], min=0.0, max=MAX_WEIGHT,
                                         description="lambda_cd: squared contact distances (per cm^2)"),
        "weight_normal": FloatProperty(name="Contact Normal", default=W["normal"], min=0.0, max=MAX_WEIGHT,
                                       description="lambda_cn: normal anti-alignment"),
        "weight_table": FloatProperty(name="Table", default=W["table"], min=0.0, max=MAX_WEIGHT,
                                      description="lambda_t: squared depth inside the table (per cm^2)"),
        "weight_object": FloatProperty(name="Object", default=W["object"], min=0.0, max=MAX_WEIGHT,
                                       description="lambda_o: squared depth of target vertices inside the object "
                                                   "(per cm^2; not in the thesis, 0 = off: keeps the hand out of "
                                                   "the object at the cost of contact distance)"),
        "weight_prior": FloatProperty(name="Prior", default=W["prior"], min=0.0, max=MAX_WEIGHT,
                                      description="lambda_j: the fingers' deviation from the frame's prior "
                                                  "(per rad^2)"),
    }


class ContactEditRetargetSettings(bpy.types.PropertyGroup):
    __annotations__ = {
        "source": PointerProperty(name="Source Hand", type=bpy.types.Object, poll=_is_mesh,
                                  description="Mesh whose vertices move per frame (rigged, shape keys, cache)"),
        "object": PointerProperty(name="Object", type=bpy.types.Object, poll=_is_mesh,
                                  description="The animated object the hand manipulates"),
        "table": PointerProperty(name="Table", type=bpy.types.Object, poll=_is_mesh,
                                 description="A box the hand must not enter (optional)"),
        "substitute": PointerProperty(name="Substitute", type=bpy.types.Object, poll=_is_mesh,
                                      description="Retarget onto this object instead (placed where the original "
                                                  "is at the first frame; contacts traced onto it, thesis 6.3.1)"),
        "target_rig": PointerProperty(name="Target Rig", type=bpy.types.Object, poll=_is_armature),
        "target_hand": PointerProperty(name="Target Skin", type=bpy.types.Object, poll=_is_mesh,
                                       description="The target rig's skin (or its manifold wrapper)"),
        "frame_start": IntProperty(name="Start", default=-1, min=-1, description="-1: the scene's start"),
        "frame_end": IntProperty(name="End", default=-1, min=-1, description="-1: the scene's end"),
        "charts": CollectionProperty(type=ContactEditRetargetChart),
        "active_chart": IntProperty(default=0),
        "markers": CollectionProperty(type=ContactEditRetargetMarker),
        "active_marker": IntProperty(default=0),
        "result_path": StringProperty(name="Result", subtype="FILE_PATH", default="",
                                      description="Where the result (.npz: spline, per-frame contacts) is saved "
                                                  "('' = in memory only)"),
        "last_report": StringProperty(default="", options={"HIDDEN"}),
        **pipeline_props(),
    }


def settings(context):
    return context.scene.contact_edit_retarget


classes = (ContactEditRetargetChart, ContactEditRetargetMarker, ContactEditRetargetSettings)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.contact_edit_retarget = PointerProperty(type=ContactEditRetargetSettings)


def unregister():
    del bpy.types.Scene.contact_edit_retarget
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
