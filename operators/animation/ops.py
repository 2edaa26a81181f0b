# SPDX-License-Identifier: GPL-3.0-or-later
"""The Solve Frame Range operator: EXEC for scripts, modal in a window
(operators/retarget/job.py: progress bar, Esc puts the rig's pose, its
action and its keys back).  The work is in ``solve_range``."""
import json

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty

from ...solvers import jsonable
from ..grasp import solve as gs
from ..grasp.ops import REPORT_PATH
from ..grasp.settings import solver_props
from ..retarget.job import JobOperator
from . import solve_range
from .keys import ActionKeys

REPORT = "contact_edit_range_report"      # the last range solve's summary (JSON) on the armature
WARM_ITERATIONS = 3                       # LM iterations per warm-started frame (bench/animation.py)
MODE_ITEMS = [
    ("EVERY_FRAME", "Every Frame", "Solve every frame of the range (every step-th)"),
    ("KEYED_FRAMES", "Keyed Frames", "Solve only where a contact channel or the object has a key; the rig's "
                                     "curves interpolate in joint space between them (faster)"),
]


def _solver_props():
    props = solver_props()
    props.pop("insert_keyframe")               # every solved frame is keyed
    return props


class CONTACTEDIT_OT_solve_frame_range(JobOperator, bpy.types.Operator):
    """Pose the rig at every frame from the animated contacts (each frame from the previous solution) and key it"""
    bl_idname = "contact_edit.solve_frame_range"
    bl_label = "Solve Frame Range"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {
        "armature": StringProperty(name="Armature", description="Rig armature (empty: panel setting)"),
        "hand": StringProperty(name="Skin", description="Skinned mesh with the contact pairs (empty: panel)"),
        "frame_start": IntProperty(name="Start", default=1, options={"SKIP_SAVE"},
                                   description="First frame (not set: the scene's start)"),
        "frame_end": IntProperty(name="End", default=250, options={"SKIP_SAVE"},
                                 description="Last frame (not set: the scene's end)"),
        "frame_step": IntProperty(name="Step", default=1, min=1, max=10000,
                                  description="Solve every n-th frame (the last frame is always solved)"),
        "mode": EnumProperty(name="Mode", default="EVERY_FRAME", items=MODE_ITEMS),
        "warm_start": BoolProperty(name="Warm Start", default=True,
                                   description="Start each frame from the previous frame's solution (off: "
                                               "from the rest pose; the prior is the previous solution "
                                               "either way)"),
        "warm_iterations": IntProperty(name="Warm Iterations", default=WARM_ITERATIONS, min=0, max=1000,
                                       description="Warm-started frames run this many Levenberg-Marquardt "
                                                   "iterations from the previous solution (0: a full solve "
                                                   "with the chosen solver, as Solve Grasp)"),
        **_solver_props(),
        "root": StringProperty(name="Root", description="Bone that carries the root location ('' = first root "
                                                         "bone), or 'object'"),
        "locked_bones": StringProperty(name="Locked Bones", description="Comma-separated bones kept as they are"),
        "use_panel_settings": BoolProperty(name="Use Panel Settings", default=False, options={"SKIP_SAVE"},
                                           description="Take solver, weights and the first prior from the Grasp "
                                                       "panel, the range from the Animation panel"),
        "report_path": REPORT_PATH,
    }

    def steps(self, context):
        self._keys = None
        if self.use_panel_settings:
            a = context.scene.contact_edit_anim
            self.frame_start, self.frame_end, self.frame_step = a.frame_start, a.frame_end, a.frame_step
            self.mode, self.warm_start, self.warm_iterations = a.mode, a.warm_start, a.warm_iterations
        plan = solve_range.plan_of(context, self)        # everything that can be refused, before any change
        self._keys = ActionKeys.take(plan.arm)
        frame = (context.scene.frame_current, context.scene.frame_subframe)
        rep = yield from solve_range.run(context, plan, self.stop)
        gs.write_report(self.report_path, rep)           # a report that cannot be written undoes the keys
        plan.arm[REPORT] = json.dumps({k: v for k, v in rep.items() if k != "per_frame"},
                                      default=jsonable.default)
        context.scene.frame_set(frame[0], subframe=frame[1])
        self.report({"INFO"}, f"Solved {rep['solved_frames']} frames, {1000 * rep['time_per_frame_s']:.1f} ms per "
                              f"frame; contact distance mean {rep['contact_distance_mean'] or 0.0:.4g}; largest "
                              f"joint jump {rep['max_joint_jump']:.4g} rad")

    def restore(self, context):
        keys = getattr(self, "_keys", None)
        ob = bpy.data.objects.get(keys.obj_name) if keys is not None else None
        if ob is not None:
            keys.restore(ob)


_classes = (CONTACTEDIT_OT_solve_frame_range,)
register, unregister = bpy.utils.register_classes_factory(_classes)
