# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene's grasp settings (the Grasp panel) and the enum items the
operators share; defaults come from ``solvers.defaults``."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

from ...solvers.defaults import CONTACTS, GRASP

MAX_WEIGHT = 1e6           # objective weights
MAX_DISTANCE = 100.0       # contacts-from-pose distances (scene units)

METHOD_ITEMS = [
    ("LD_SLSQP", "SLSQP", "NLopt SLSQP with the analytic gradient (default, fastest)"),
    ("LM", "Levenberg-Marq.", "Levenberg-Marquardt: least squares on the residuals (mujoco.minimize), "
                              "analytic Jacobian"),
    ("LD_LBFGS", "L-BFGS", "NLopt L-BFGS with the analytic gradient"),
    ("LD_MMA", "MMA", "NLopt MMA with the analytic gradient"),
    ("LN_BOBYQA", "BOBYQA", "NLopt BOBYQA, derivative-free (slow)"),
]
PRIOR_ITEMS = [
    ("AUTO", "Auto", "Rest pose on the first solve, then the last solution or your edited pose"),
    ("REST", "Rest Pose", "Always the rest pose"),
    ("CURRENT", "Current Pose", "The pose the rig has now"),
]


def _is_armature(self, obj):
    return obj.type == "ARMATURE"


def _is_mesh(self, obj):
    return obj.type == "MESH"


def solver_props():
    """The solver properties shared by the panel settings and Solve Grasp
    (annotations dict: name -> property)."""
    return {
        "method": EnumProperty(name="Solver", items=METHOD_ITEMS, default=GRASP.method),
        "max_iter": IntProperty(name="Max Iterations", default=GRASP.max_iter, min=1, max=100000,
                                description="Objective evaluations (NLopt) or iterations (LM)"),
        "weight_distance": FloatProperty(name="Distance", default=GRASP.weight_distance, min=0.0, max=MAX_WEIGHT,
                                         description="lambda_d: weight of squared contact distances "
                                                     "(per length unit squared)"),
        "weight_normal": FloatProperty(name="Normal", default=GRASP.weight_normal, min=0.0, max=MAX_WEIGHT,
                                       description="lambda_n: weight of normal anti-alignment"),
        "weight_prior": FloatProperty(name="Prior", default=GRASP.weight_prior, min=0.0, max=MAX_WEIGHT,
                                      description="lambda_p: weight of the pose prior (per rad^2)"),
        "length_unit": FloatProperty(name="Length Unit", default=GRASP.length_unit, min=1e-6, max=1e3,
                                     precision=4,
                                     description="Scene units per distance unit of the objective "
                                                 "(0.01 = centimetres in a metre scene, as Table 5.1)"),
        "prior": EnumProperty(name="Prior", items=PRIOR_ITEMS, default=GRASP.prior),
        "insert_keyframe": BoolProperty(name="Insert Keyframe", default=False,
                                        description="Key the solved pose at the current frame"),
    }


def contact_props():
    """Contacts from Pose properties (panel settings and operator)."""
    return {
        "distance": FloatProperty(name="Distance", default=CONTACTS.distance, min=0.0, max=MAX_DISTANCE,
                                  subtype="DISTANCE",
                                  description="Hand regions this close to the object are paired"),
        "cutoff": FloatProperty(name="Cutoff", default=CONTACTS.cutoff, min=1e-6, max=MAX_DISTANCE,
                                subtype="DISTANCE",
                                description="Drop pairs farther apart than this"),
    }


class ContactEditGraspSettings(bpy.types.PropertyGroup):
    __annotations__ = {
        "rig": PointerProperty(name="Rig", type=bpy.types.Object, poll=_is_armature,
                               description="Armature of the hand (or body) to pose"),
        "hand": PointerProperty(name="Skin", type=bpy.types.Object, poll=_is_mesh,
                                description="Skinned mesh of the rig that carries the contact patches"),
        "target": PointerProperty(name="Object", type=bpy.types.Object, poll=_is_mesh,
                                  description="Object for Contacts from Pose, and the object Solve Grasp poses against "
                                              "when the skin is paired with several"),
        "live_solve": BoolProperty(name="Live Solve", default=False,
                                   description="Re-solve the hand at every step while a paired patch is "
                                               "dragged, rotated or bent (Esc puts the pose back)"),
        **solver_props(), **contact_props()}


def settings(context):
    return context.scene.contact_edit_grasp


def register():
    bpy.utils.register_class(ContactEditGraspSettings)
    bpy.types.Scene.contact_edit_grasp = PointerProperty(type=ContactEditGraspSettings)


def unregister():
    del bpy.types.Scene.contact_edit_grasp
    bpy.utils.unregister_class(ContactEditGraspSettings)
