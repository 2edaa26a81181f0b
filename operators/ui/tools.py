# SPDX-License-Identifier: GPL-3.0-or-later
"""Toolbar tools: Paint Contact (its header shows the brush Radius and
Spacing the stroke uses; a circle of that radius follows the mouse) and
Transfer Contacts."""
import bpy


class CONTACTEDIT_TOOL_paint(bpy.types.WorkSpaceTool):
    bl_space_type = "VIEW_3D"
    bl_context_mode = "OBJECT"
    bl_idname = "contact_edit.paint_tool"
    bl_label = "Paint Contact"
    bl_description = "Drag on the mesh to paint contact points, click for a dab (Shift: erase, Ctrl: add)"
    bl_icon = "brush.paint_vertex.replace"
    bl_keymap = (
        ("contact_edit.paint", {"type": "LEFTMOUSE", "value": "PRESS"}, {"properties": [("mode", "NEW")]}),
        ("contact_edit.paint", {"type": "LEFTMOUSE", "value": "PRESS", "ctrl": True},
         {"properties": [("mode", "ADD")]}),
        ("contact_edit.paint", {"type": "LEFTMOUSE", "value": "PRESS", "shift": True},
         {"properties": [("mode", "ERASE")]}),
    )

    def draw_settings(context, layout, tool):
        ui = context.scene.contact_edit_ui
        layout.prop(ui, "brush_radius")
        layout.prop(ui, "brush_spacing")


class CONTACTEDIT_TOOL_transfer(bpy.types.WorkSpaceTool):
    bl_space_type = "VIEW_3D"
    bl_context_mode = "OBJECT"
    bl_idname = "contact_edit.transfer_tool"
    bl_label = "Transfer Contacts"
    bl_description = "Click twice on the target: start point, then direction"
    bl_icon = "ops.generic.cursor"
    bl_keymap = (("contact_edit.transfer", {"type": "LEFTMOUSE", "value": "PRESS"}, None),)


_tools = (CONTACTEDIT_TOOL_paint, CONTACTEDIT_TOOL_transfer)


def register():
    if not bpy.app.background:
        bpy.utils.register_tool(_tools[0], separator=True, group=True)
        bpy.utils.register_tool(_tools[1], after={_tools[0].bl_idname})


def unregister():
    if not bpy.app.background:
        for t in reversed(_tools):
            bpy.utils.unregister_tool(t)
