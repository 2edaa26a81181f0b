# SPDX-License-Identifier: GPL-3.0-or-later
"""The "ContactEdit" tab in the 3D View sidebar."""
import bpy


def _core_status():
    """One line telling whether the core and its libraries import here."""
    try:
        from ..contact_edit import SurfaceMesh  # noqa: F401
        import potpourri3d  # noqa: F401
        import igl  # noqa: F401
        return "Geometry core ready", "CHECKMARK"
    except Exception as exc:  # shown to the artist, never raised in draw()
        return f"Core unavailable: {exc}", "ERROR"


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
        else:
            layout.label(text=f"Mesh: {obj.name}", icon="MESH_DATA")


_classes = (CONTACTEDIT_PT_main,)


def register():
    for c in _classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
