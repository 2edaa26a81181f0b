# SPDX-License-Identifier: GPL-3.0-or-later
"""The "MuJoCo Preview" sub-panel of the ContactEdit sidebar tab: contact
and model settings, hold-test timings, the build / hold test / bake / live /
export buttons, and the last hold test's verdict per phase."""
import bpy

from .live import STATUS
from .settings import last_verdicts, settings

ICONS = {"held": "CHECKMARK", "slipped": "ERROR", "dropped": "CANCEL"}


def _mujoco_status():
    try:
        import mujoco
        return f"MuJoCo {mujoco.__version__}", "CHECKMARK"
    except Exception as exc:             # shown to the artist, never raised in draw()
        return f"MuJoCo unavailable: {exc}", "ERROR"


class CONTACTEDIT_PT_sim(bpy.types.Panel):
    bl_idname = "CONTACTEDIT_PT_sim"
    bl_label = "MuJoCo Preview"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ContactEdit"
    bl_parent_id = "CONTACTEDIT_PT_main"

    def draw(self, context):
        s = settings(context)
        layout = self.layout
        text, icon = _mujoco_status()
        layout.label(text=text, icon=icon)
        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        sub = col.column(heading="Contact", align=True)
        sub.prop(s, "friction")
        sub.prop(s, "torsional")
        sub.prop(s, "rolling")
        col.prop(s, "condim")
        col.prop(s, "cone")
        col.prop(s, "timestep")
        col.prop(s, "density")
        col.prop(s, "decompose")
        sub = col.row()
        sub.active = s.decompose != "OFF"
        sub.prop(s, "decompose_threshold")
        col.prop(s, "table")
        row = col.row(heading="Ground")
        row.prop(s, "use_ground", text="")
        sub = row.row()
        sub.active = s.use_ground
        sub.prop(s, "ground_height", text="")
        box = layout.box()
        box.label(text="Hold Test")
        c = box.column(align=True)
        c.use_property_split = True
        c.use_property_decorate = False
        for name in ("close_time", "settle_time", "lift_time", "lift_height", "disturb_time", "squeeze"):
            c.prop(s, name)
        c.prop(s, "disturb")
        row = box.row(align=True)
        row.operator("contact_edit.sim_build", text="Check", icon="CHECKMARK")
        row.operator("contact_edit.sim_hold_test", text="Hold Test", icon="PLAY")
        phases, held = last_verdicts(s)
        if phases:
            res = box.column(align=True)
            res.label(text="Held" if held else "Not held", icon="CHECKMARK" if held else "ERROR")
            for name, verdict in phases:
                res.label(text=f"{name}: {verdict}", icon=ICONS.get(verdict, "DOT"))
        box = layout.box()
        c = box.column()
        c.use_property_split = True
        c.use_property_decorate = False
        c.prop(s, "bake_mode")
        c.prop(s, "duration")
        row = box.row(align=True)
        row.operator("contact_edit.sim_bake", text="Bake", icon="REC")
        row.operator("contact_edit.sim_live", text="Live", icon="TIME")
        if STATUS["running"]:
            box.label(text=f"Live: {STATUS['sim_time']:.2f} s", icon="TIME")
        layout.operator("contact_edit.sim_export", text="Export MJCF", icon="EXPORT")
        _draw_track(layout, s)


TRACK_FIELDS = ("samples", "horizon", "replan_ms", "slowdown", "seed", "variant")


def _draw_track(layout, s):
    """Track Motion (ContactMPC): its settings, the button (passing them),
    the progress of a running job and the last result."""
    from ..retarget.job import PROGRESS
    box = layout.box()
    box.label(text="Track Motion (ContactMPC)")
    c = box.column(align=True)
    c.use_property_split = True
    c.use_property_decorate = False
    for name in TRACK_FIELDS:
        c.prop(s, f"track_{name}")
    op = box.operator("contact_edit.sim_track_motion", text="Track Motion", icon="PLAY")
    for name in TRACK_FIELDS:
        setattr(op, name, getattr(s, f"track_{name}"))
    if PROGRESS["running"] and PROGRESS["operator"] == "contact_edit.sim_track_motion":
        box.progress(factor=PROGRESS["fraction"], type="BAR", text=f"{PROGRESS['label']}  (Esc: cancel)")
    elif s.track_last_report:
        box.label(text=s.track_last_report, icon="INFO")


_classes = (CONTACTEDIT_PT_sim,)
register, unregister = bpy.utils.register_classes_factory(_classes)
