# SPDX-License-Identifier: GPL-3.0-or-later
"""The Retarget panel (N-panel, ContactEdit tab): the source motion and the
target, the charts and markers (patches named on each hand), the options,
and one button per step plus Run; while a step runs in the window, its
progress bar (``job.PROGRESS``) with Esc to cancel."""

import bpy

from .job import PROGRESS
from .settings import settings


class CONTACTEDIT_UL_charts(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        r = layout.row(align=True)
        r.prop(item, "source_patch", text="", emboss=False, icon="CURVE_PATH")
        r.prop(item, "target_patch", text="", icon="FORWARD" if item.target_patch else "X")


class CONTACTEDIT_UL_markers(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        r = layout.row(align=True)
        r.prop(item, "source_patch", text="", emboss=False, icon="EMPTY_SINGLE_ARROW")
        r.prop(item, "target_patch", text="")
        r.prop(item, "mode", text="")


class CONTACTEDIT_OT_retarget_list_edit(bpy.types.Operator):
    """Add or remove a chart or marker pair"""
    bl_idname = "contact_edit.retarget_list_edit"
    bl_label = "Edit Annotation List"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}
    __annotations__ = {
        "which": bpy.props.EnumProperty(items=[("CHARTS", "Charts", ""), ("MARKERS", "Markers", "")]),
        "action": bpy.props.EnumProperty(items=[("ADD", "Add", ""), ("REMOVE", "Remove", "")]),
    }

    def execute(self, context):
        s = settings(context)
        coll = s.charts if self.which == "CHARTS" else s.markers
        attr = "active_chart" if self.which == "CHARTS" else "active_marker"
        if self.action == "ADD":
            coll.add()
            setattr(s, attr, len(coll) - 1)
        elif 0 <= getattr(s, attr) < len(coll):
            coll.remove(getattr(s, attr))
            setattr(s, attr, max(0, getattr(s, attr) - 1))
        return {"FINISHED"}


def draw_progress(layout):
    """The running job's step and progress bar (Blender 4.0+ ``layout.progress``)."""
    p = PROGRESS
    text = f"{p['label']} {p['done']}/{p['total']}"
    box = layout.box()
    if hasattr(box, "progress"):
        box.progress(factor=p["fraction"], type="BAR", text=text)
    else:                                           # pragma: no cover - Blender < 4.0
        box.label(text=f"{text} ({100 * p['fraction']:.0f} %)")
    box.label(text="Esc: cancel (the scene is put back)", icon="CANCEL")


def _options(layout, s):
    """The pipeline options and weights, in a section closed by default
    (``layout.panel``, Blender 4.1+) so the panel stays short."""
    if hasattr(layout, "panel"):
        header, body = layout.panel("CONTACTEDIT_retarget_options", default_closed=True)
        header.label(text="Options")
    else:                                           # pragma: no cover - Blender < 4.1
        body = layout.box()
        body.label(text="Options")
    if body is None:
        return
    col = body.column(align=True)
    col.prop(s, "contact_mode")
    col.prop(s, "contact_threshold" if s.contact_mode == "DISTANCE" else "pair_cutoff")
    for p in ("max_pairs", "reference_frame", "contact_loss", "n_control", "acc_threshold", "rounds",
              "correct_iterations", "workers", "measure_every"):
        col.prop(s, p)
    col = body.column(align=True)
    col.label(text="Weights")
    for w in ("marker", "distance", "normal", "table", "object", "prior"):
        col.prop(s, f"weight_{w}")
    body.prop(s, "result_path")


def _step(layout, idname, text, icon="NONE"):
    op = layout.operator(idname, text=text, icon=icon)
    op.use_panel_settings = True
    return op


def _annotation_list(layout, s, label, coll, active):
    """A box with the list ``coll`` of the settings and its add/remove
    buttons; returns the box."""
    box = layout.box()
    box.label(text=label)
    row = box.row()
    row.template_list(f"CONTACTEDIT_UL_{coll}", "", s, coll, s, active, rows=3)
    c = row.column(align=True)
    for a in ("ADD", "REMOVE"):
        op = c.operator("contact_edit.retarget_list_edit", text="", icon=a)
        op.which, op.action = coll.upper(), a
    return box


class CONTACTEDIT_PT_retarget(bpy.types.Panel):
    bl_idname = "CONTACTEDIT_PT_retarget"
    bl_label = "Retarget"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ContactEdit"
    bl_parent_id = "CONTACTEDIT_PT_main"

    def draw(self, context):
        s = settings(context)
        layout = self.layout
        layout.operator("contact_edit.retarget_import_grab", text="Import GRAB…", icon="IMPORT")
        col = layout.column(align=True)
        for p in ("source", "object", "table", "substitute", "target_rig", "target_hand"):
            col.prop(s, p)
        r = layout.row(align=True)
        r.prop(s, "frame_start")
        r.prop(s, "frame_end")
        box = _annotation_list(layout, s, "Charts (source axis → target axis)", "charts", "active_chart")
        if 0 <= s.active_chart < len(s.charts):
            ch = s.charts[s.active_chart]
            r = box.row(align=True)
            r.prop(ch, "radial_scale")
            r.prop(ch, "axis_scale")
            r = box.row(align=True)
            r.prop(ch, "anchor", expand=True)
            r.prop(ch, "radius")
        r = box.row(align=True)
        r.prop(s, "chart_radius")
        r.prop(s, "chart_scales", text="")
        box = _annotation_list(layout, s, "Markers (source → target)", "markers", "active_marker")
        box.operator("contact_edit.retarget_annotate", icon="BONE_DATA")
        r = box.row(align=True)
        r.operator("contact_edit.retarget_preset_save", text="Save", icon="FILE_TICK")
        r.operator("contact_edit.retarget_preset_apply", text="Apply", icon="IMPORT")
        _options(layout, s)
        col = layout.column(align=True)
        r = col.row(align=True)
        _step(r, "contact_edit.retarget_extract_contacts", "Contacts")
        _step(r, "contact_edit.retarget_transfer", "Transfer")
        r = col.row(align=True)
        _step(r, "contact_edit.retarget_solve", "Solve")
        _step(r, "contact_edit.retarget_refine", "Refine")
        _step(r, "contact_edit.retarget_fit", "Fit")
        r = col.row(align=True)
        _step(r, "contact_edit.retarget_bake", "Bake")
        _step(r, "contact_edit.retarget_metrics", "Measure")
        if PROGRESS["running"] and "retarget" in PROGRESS["operator"].lower():
            draw_progress(layout)
        else:
            _step(layout, "contact_edit.retarget_run", "Retarget", icon="PLAY")
        if s.last_report:
            layout.label(text=s.last_report, icon="INFO")


classes = (CONTACTEDIT_UL_charts, CONTACTEDIT_UL_markers, CONTACTEDIT_OT_retarget_list_edit,
           CONTACTEDIT_PT_retarget)


register, unregister = bpy.utils.register_classes_factory(classes)
