# SPDX-License-Identifier: GPL-3.0-or-later
"""Bookkeeping of stored patches: groups, delete, duplicate, re-project."""
import bpy
from bpy.props import StringProperty

from ...contact_edit.errors import ContactEditError
from ..reporting import reports_errors
from ..store import patches
from .common import OnePatch, edit_object, get_object


class CONTACTEDIT_OT_group(bpy.types.Operator):
    """Group patches: they then move, rotate, bend and transfer as one (hierarchical composition)"""
    bl_idname = "contact_edit.group"
    bl_label = "Group Patches"
    bl_options = {"REGISTER", "UNDO"}
    object: StringProperty(name="Object")
    patches: StringProperty(name="Patches", default="all", description="'all' or indices '0,2' (first leads)")

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        idx = patches.indices(obj, self.patches)
        if len(idx) < 2:
            raise ContactEditError("Choose at least two patches to group")
        patches.add_group(obj, [obj.contact_edit.patches[i].uid for i in idx])
        return {"FINISHED"}


class CONTACTEDIT_OT_ungroup(OnePatch, bpy.types.Operator):
    """Dissolve the group of the active patch"""
    bl_idname = "contact_edit.ungroup"
    bl_label = "Ungroup"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        patches.remove_group_of(obj, patches.item_at(obj, self.index))
        return {"FINISHED"}


class CONTACTEDIT_OT_delete_patch(OnePatch, bpy.types.Operator):
    """Delete the patch (its partner loses the pairing)"""
    bl_idname = "contact_edit.delete_patch"
    bl_label = "Delete Patch"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        patches.item_at(obj, self.index)
        patches.remove(obj, self.index if self.index >= 0 else obj.contact_edit.active_index)
        return {"FINISHED"}


class CONTACTEDIT_OT_duplicate_patch(OnePatch, bpy.types.Operator):
    """Duplicate the patch (unpaired)"""
    bl_idname = "contact_edit.duplicate_patch"
    bl_label = "Duplicate Patch"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = edit_object(self, context, self.object)
        item = patches.item_at(obj, self.index)
        patches.add_patch(obj, patches.read(obj, item), item.name, color=tuple(item.color))
        return {"FINISHED"}


class CONTACTEDIT_OT_reproject(OnePatch, bpy.types.Operator):
    """Re-project patches onto the mesh after its topology changed (closest points); index -1: every patch that needs it"""
    bl_idname = "contact_edit.reproject"
    bl_label = "Re-project"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        mesh = patches.surface(obj)
        if self.index >= 0:
            items = [patches.item_at(obj, self.index)]
        else:
            items = [it for it in obj.contact_edit.patches if it.fingerprint != mesh.fingerprint]
        moved = {}
        done = patches.reproject(obj, items, moved)
        worst = f", max displacement {max(moved.values()):.2g} h" if moved else ""
        self.report({"INFO"}, f"{done} patch(es) re-projected onto {obj.name}{worst}")
        return {"FINISHED"}


_classes = (CONTACTEDIT_OT_group, CONTACTEDIT_OT_ungroup, CONTACTEDIT_OT_delete_patch,
            CONTACTEDIT_OT_duplicate_patch, CONTACTEDIT_OT_reproject)
register, unregister = bpy.utils.register_classes_factory(_classes)
