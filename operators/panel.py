# SPDX-License-Identifier: GPL-3.0-or-later
"""The "ContactEdit" sidebar tab: patch list, active patch, buttons; UI settings."""
import bpy
from bpy.props import BoolProperty, FloatProperty, PointerProperty


def _core_status():
    """One line telling whether the core and its libraries import here."""
    try:
        from ..contact_edit import SurfaceMesh  # noqa: F401
        import potpourri3d  # noqa: F401
        import igl  # noqa: F401
        return "Geometry core ready", "CHECKMARK"
    except Exception as exc:  # shown to the artist, never raised in draw()
        return f"Core unavailable: {exc}", "ERROR"


class ContactEditUISettings(bpy.types.PropertyGroup):
    disk_size: FloatProperty(name="Disk Size", default=1.0, min=0.2, max=10.0,
                             description="Size of the rotate/bend disks: a larger disk rotates finer")
    show_disks: BoolProperty(name="Disks", default=True, description="Show rotate and bend disks")
    brush_radius: FloatProperty(name="Brush Radius", default=0.004, min=0.0, subtype="DISTANCE")
    brush_spacing: FloatProperty(name="Spacing", default=0.0008, min=1e-6, subtype="DISTANCE")
    mirror: BoolProperty(name="Mirror", default=True, description="Mirror transferred patches (hand <-> object)")


class CONTACTEDIT_UL_patches(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, "color", text="", emboss=True)
        row.prop(item, "name", text="", emboss=False)
        if item.paired_object is not None:
            row.label(text="", icon="LINKED")
        row.prop(item, "visible", text="", emboss=False, icon="HIDE_OFF" if item.visible else "HIDE_ON")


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
            layout.label(text="Select a mesh to paint contacts on", icon="INFO")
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
        box = layout.box()
        box.label(text="Make Patches")
        ui = context.scene.contact_edit_ui
        r = box.row(align=True)
        r.prop(ui, "brush_radius")
        r.prop(ui, "brush_spacing")
        r = box.row(align=True)
        r.operator("contact_edit.patch_from_selection", text="Selection").source = "SELECTED"
        r.operator("contact_edit.patch_from_selection", text="Group").source = "VERTEX_GROUP"
        r.operator("contact_edit.patch_from_selection", text="Colors").source = "ATTRIBUTE"
        box = layout.box()
        box.label(text="Edit")
        r = box.row(align=True)
        r.operator("contact_edit.drag", icon="VIEW_PAN")
        r.operator("contact_edit.new_axis", icon="CURVE_PATH")
        r.operator("contact_edit.default_axis", text="Default Axis")
        r = box.row(align=True)
        r.prop(ui, "show_disks", toggle=True, icon="GIZMO")
        r.prop(ui, "disk_size")
        box = layout.box()
        box.label(text="Transfer")
        r = box.row(align=True)
        r.prop(ui, "mirror")
        op = r.operator("contact_edit.transfer", icon="EXPORT")
        op.mirror = ui.mirror
        box.operator("contact_edit.break_pairing", icon="UNLINKED")
        box = layout.box()
        box.label(text="Library")
        r = box.row(align=True)
        r.operator("contact_edit.save_preset", icon="FILE_TICK")
        r.operator("contact_edit.apply_preset", icon="IMPORT")

    def _active(self, layout, obj, item):
        from . import patches
        box = layout.box()
        box.label(text=f"{item.name}: {len(item.points)} points", icon="MESH_DATA")
        try:
            stale = item.fingerprint != patches.surface(obj).fingerprint
        except Exception as e:                 # never raise in draw()
            box.label(text=str(e), icon="ERROR")
            return
        if stale:
            box.label(text="The mesh topology changed", icon="ERROR")
            box.operator("contact_edit.reproject", icon="SNAP_ON").index = obj.contact_edit.active_index
        if item.paired_object is not None:
            box.label(text=f"Paired with {item.paired_object.name}", icon="LINKED")


_classes = (ContactEditUISettings, CONTACTEDIT_UL_patches, CONTACTEDIT_PT_main)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(_classes)


def register():
    _register_classes()
    bpy.types.Scene.contact_edit_ui = PointerProperty(type=ContactEditUISettings)


def unregister():
    del bpy.types.Scene.contact_edit_ui
    _unregister_classes()
