# SPDX-License-Identifier: GPL-3.0-or-later
"""The Animation sub-panel of the Grasp panel: the active patch's keyable
channels (hover one and press I to key it; the Graph Editor edits the
curves), the frame range and the Solve Frame Range button, and the running
job's progress."""
import json

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, PointerProperty

from ..retarget.job import PROGRESS
from ..retarget.panel import draw_progress
from .ops import MODE_ITEMS, WARM_ITERATIONS


class ContactEditAnimSettings(bpy.types.PropertyGroup):
    frame_start: IntProperty(name="Start", default=1, description="First frame to solve")
    frame_end: IntProperty(name="End", default=60, description="Last frame to solve")
    frame_step: IntProperty(name="Step", default=1, min=1, max=10000, description="Solve every n-th frame")
    mode: EnumProperty(name="Mode", default="EVERY_FRAME", items=MODE_ITEMS)
    warm_start: BoolProperty(name="Warm Start", default=True,
                             description="Start each frame from the previous frame's solution")
    warm_iterations: IntProperty(name="Warm Iterations", default=WARM_ITERATIONS, min=0, max=1000,
                                 description="Levenberg-Marquardt iterations per warm-started frame (0: a full "
                                             "solve with the Grasp panel's solver)")


def bend_points(item):
    """How many bend channels the patch has (its axis' m - 2 intermediate points, at most 32)."""
    try:
        m = len(json.loads(item.axis_json).get("lengths", ())) + 1
    except (ValueError, AttributeError):
        return 0
    return max(0, min(32, m - 2))


class CONTACTEDIT_PT_animation(bpy.types.Panel):
    bl_idname = "CONTACTEDIT_PT_animation"
    bl_label = "Animation"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ContactEdit"
    bl_parent_id = "CONTACTEDIT_PT_grasp"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        ob = context.active_object
        data = getattr(ob, "contact_edit", None) if ob is not None else None
        col = layout.column()
        col.use_property_split = True
        if data is not None and 0 <= data.active_index < len(data.patches):
            item = data.patches[data.active_index]
            col.label(text=f"{item.name} (hover, I: key)", icon="KEYFRAME")
            col.prop(item, "anim_offset")
            col.prop(item, "anim_rotation")
            n = bend_points(item)
            if n:
                sub = col.column(align=True, heading="Bend")
                for k in range(n):
                    sub.prop(item, "anim_bend", index=k, text=f"Point {k + 1}")
            col.prop(item, "anim_radial_scale")
            col.prop(item, "anim_axial_scale")
            col.prop(item, "anim_weight")
        else:
            col.label(text="Select a patch to key its channels")
        s = context.scene.contact_edit_anim
        box = layout.box()
        c = box.column()
        c.use_property_split = True
        c.use_property_decorate = False
        row = c.row(align=True)
        row.prop(s, "frame_start")
        row.prop(s, "frame_end")
        c.prop(s, "frame_step")
        c.prop(s, "mode")
        c.prop(s, "warm_start")
        sub = c.row()
        sub.active = s.warm_start
        sub.prop(s, "warm_iterations")
        if PROGRESS["running"] and "solve_frame_range" in PROGRESS["operator"].lower():
            draw_progress(box)
        else:
            box.operator("contact_edit.solve_frame_range", icon="RENDER_ANIMATION").use_panel_settings = True


_classes = (ContactEditAnimSettings, CONTACTEDIT_PT_animation)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(_classes)


def register():
    _register_classes()
    bpy.types.Scene.contact_edit_anim = PointerProperty(type=ContactEditAnimSettings)


def unregister():
    del bpy.types.Scene.contact_edit_anim
    _unregister_classes()
