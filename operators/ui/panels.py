# SPDX-License-Identifier: GPL-3.0-or-later
"""The "ContactEdit" sidebar tab: the patch list, the active patch, the
tools' settings and buttons, and the Grasp sub-panel.  Every label fits the
sidebar's default width (tests/bpy_module/test_ui.py measures them)."""
import bpy
from bpy.props import BoolProperty, FloatProperty, PointerProperty

from ..store import patches


def _core_status():
    """One line telling whether the core and its libraries import here."""
    try:
        from ...contact_edit import SurfaceMesh  # noqa: F401
        import potpourri3d  # noqa: F401
        import igl  # noqa: F401
        return "Geometry core ready", "CHECKMARK"
    except Exception as exc:  # shown to the artist, never raised in draw()
        return f"Core unavailable: {exc}", "ERROR"


class ContactEditUISettings(bpy.types.PropertyGroup):
    disk_size: FloatProperty(name="Disk Size", default=1.0, min=0.2, max=10.0,
                             description="Size of the rotate/bend disks relative to the patch: a larger "
                                         "disk rotates finer")
    show_disks: BoolProperty(name="Disks", default=True, description="Show rotate and bend disks")
    brush_radius: FloatProperty(name="Radius", default=0.004, min=1e-5, max=10.0, soft_max=0.05, subtype="DISTANCE",
                                description="Paint Contact brush: half width of the painted band")
    brush_spacing: FloatProperty(name="Spacing", default=0.0008, min=1e-5, max=1.0, soft_max=0.01,
                                 subtype="DISTANCE",
                                 description="Paint Contact brush: distance between painted points")
    mirror: BoolProperty(name="Mirror", default=True, description="Mirror transferred patches (hand <-> object)")


class CONTACTEDIT_UL_patches(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, "color", text="", emboss=True)
        row.prop(item, "name", text="", emboss=False)
        if item.paired_object is not None:
            row.label(text="", icon="LINKED")
        row.prop(item, "visible", text="", emboss=False, icon="HIDE_OFF" if item.visible else "HIDE_ON")


def brush_settings(layout, ui):
    col = layout.column(align=True)
    col.use_property_split = True
    col.use_property_decorate = False
    col.prop(ui, "brush_radius")
    col.prop(ui, "brush_spacing")


def patch_quality(item):
    """[(text, icon)] the active patch's box shows about its pack: how many
    stored points could not be embedded (they are drawn in the overlay's
    warning colour)."""
    n = int(patches.missed(item).sum()) if len(item.points) else 0
    if not n:
        return []
    return [(f"{n} point{'s' if n != 1 else ''} could not be embedded", "ERROR")]


class CONTACTEDIT_PT_main(bpy.types.Panel):
    bl_idname = "CONTACTEDIT_PT_main"
    bl_label = "ContactEdit"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ContactEdit"

    def draw(self, context):
        layout = self.layout
        text, icon = _core_status()
        layout.label(text=text, icon=icon)
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            layout.label(text="Select a mesh", icon="INFO")
            return
        data = obj.contact_edit
        row = layout.row()
        row.template_list("CONTACTEDIT_UL_patches", "", data, "patches", data, "active_index", rows=4)
        col = row.column(align=True)
        col.operator("contact_edit.duplicate_patch", text="", icon="DUPLICATE")
        col.operator("contact_edit.delete_patch", text="", icon="X")
        col.separator()
        col.operator("contact_edit.group", text="", icon="GROUP").patches = "all"
        col.operator("contact_edit.ungroup", text="", icon="UNLINKED")
        if 0 <= data.active_index < len(data.patches):
            self._active(layout, obj, data.patches[data.active_index])
        ui = context.scene.contact_edit_ui
        box = layout.box()
        box.label(text="Paint")
        brush_settings(box, ui)
        r = box.row(align=True)
        r.operator("contact_edit.patch_from_selection", text="Selection").source = "SELECTED"
        r.operator("contact_edit.patch_from_selection", text="Group").source = "VERTEX_GROUP"
        r.operator("contact_edit.patch_from_selection", text="Colors").source = "ATTRIBUTE"
        box = layout.box()
        box.label(text="Edit")
        r = box.row(align=True)
        r.operator("contact_edit.drag", text="Drag", icon="VIEW_PAN")
        r.operator("contact_edit.new_axis", text="Axis", icon="CURVE_PATH")
        box.operator("contact_edit.default_axis", text="Default Axis")
        r = box.row(align=True)
        r.prop(ui, "show_disks", toggle=True, icon="GIZMO")
        r.prop(ui, "disk_size", text="Size")
        box = layout.box()
        box.label(text="Transfer")
        r = box.row(align=True)
        r.prop(ui, "mirror")
        r.operator("contact_edit.transfer", text="Transfer", icon="EXPORT").mirror = ui.mirror
        box.operator("contact_edit.break_pairing", text="Unpair", icon="UNLINKED")
        box = layout.box()
        box.label(text="Library")
        r = box.row(align=True)
        r.operator("contact_edit.save_preset", text="Save", icon="FILE_TICK")
        r.operator("contact_edit.apply_preset", text="Apply", icon="IMPORT")

    def _active(self, layout, obj, item):
        box = layout.box()
        box.label(text=f"{item.name}: {len(item.points)} points", icon="MESH_DATA")
        for text, icon in patch_quality(item):
            box.label(text=text, icon=icon)
        try:
            stale = item.fingerprint != patches.surface(obj).fingerprint
        except Exception as e:                 # never raise in draw()
            box.label(text=str(e), icon="ERROR")
            return
        from ..bridge.surfaces import blocking_modifiers
        deform, changes = blocking_modifiers(obj)
        if deform:                             # the tools refuse to work at rest on a posed mesh
            box.label(text="Pose hidden by", icon="ERROR")
            box.label(text=", ".join(changes))
        if stale:
            box.label(text="Mesh changed", icon="ERROR")
            box.operator("contact_edit.reproject", icon="SNAP_ON").index = obj.contact_edit.active_index
        if item.paired_object is not None:
            box.label(text=f"Paired: {item.paired_object.name}", icon="LINKED")


class CONTACTEDIT_PT_grasp(bpy.types.Panel):
    bl_idname = "CONTACTEDIT_PT_grasp"
    bl_label = "Grasp"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ContactEdit"
    bl_parent_id = "CONTACTEDIT_PT_main"

    def draw(self, context):
        s = context.scene.contact_edit_grasp
        col = self.layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop(s, "rig")
        col.prop(s, "hand")
        if patches.has_pairs(s.hand):
            n = sum(it.paired_object is not None for it in s.hand.contact_edit.patches)
            col.label(text=f"{n} paired patches", icon="LINKED")
        col.prop(s, "method")
        col.prop(s, "max_iter", text="Iterations")
        sub = col.column(heading="Weights", align=True)
        sub.prop(s, "weight_distance")
        sub.prop(s, "weight_normal")
        sub.prop(s, "weight_prior")
        col.prop(s, "length_unit", text="Unit")
        col.prop(s, "prior")
        col.prop(s, "insert_keyframe", text="Keyframe")
        col.prop(s, "live_solve")
        row = self.layout.row(align=True)
        row.operator("contact_edit.solve_grasp", icon="PLAY").use_panel_settings = True
        row.operator("contact_edit.reset_prior", text="", icon="LOOP_BACK")
        box = self.layout.box()
        box.label(text="Contacts from Pose")
        c = box.column()
        c.use_property_split = True
        c.use_property_decorate = False
        c.prop(s, "target")
        c.prop(s, "distance")
        c.prop(s, "cutoff")
        box.operator("contact_edit.contacts_from_pose", text="From Pose", icon="SNAP_FACE").use_panel_settings = True
        self.layout.operator("contact_edit.make_wrapper", icon="MOD_REMESH")


_classes = (ContactEditUISettings, CONTACTEDIT_UL_patches, CONTACTEDIT_PT_main, CONTACTEDIT_PT_grasp)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(_classes)


def register():
    _register_classes()
    bpy.types.Scene.contact_edit_ui = PointerProperty(type=ContactEditUISettings)


def unregister():
    del bpy.types.Scene.contact_edit_ui
    _unregister_classes()
