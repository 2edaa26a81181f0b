# SPDX-License-Identifier: GPL-3.0-or-later
"""Editing patches (thesis 5.3.2): axis, drag, rotate, bend.  A grouped patch
edits its whole group.  Interactive versions pick on the posed surface."""
import bpy

from bpy.props import EnumProperty, FloatProperty, FloatVectorProperty, IntProperty

from ...contact_edit.errors import ContactEditError
from ..modal import ClickTool, DragState, interactive, ray_cast
from ..reporting import reports_errors
from ..store import patches
from .common import MAX_ANGLE, OnePatch, edit_object, surface_point, world_point


class CONTACTEDIT_OT_default_axis(OnePatch, bpy.types.Operator):
    """Give the patch its default axis (between its two farthest points)"""
    bl_idname = "contact_edit.default_axis"
    bl_label = "Default Axis"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        from ...contact_edit.ae import AEPatch
        obj = edit_object(self, context, self.object)
        item = patches.item_at(obj, self.index)
        p = patches.read(obj, item)
        new = AEPatch.from_points(p.mesh, *p.reconstruct(), name=item.name)
        patches.write(obj, item, new, pairs=patches.pair_indices(item))
        return {"FINISHED"}


class CONTACTEDIT_OT_new_axis(OnePatch, ClickTool, bpy.types.Operator):
    """Re-parameterize the patch on a new axis through two points (two clicks)"""
    bl_idname = "contact_edit.new_axis"
    bl_label = "New Axis"
    bl_options = {"REGISTER", "UNDO"}
    start: FloatVectorProperty(name="Start", size=3, description="World-space first axis point")
    end: FloatVectorProperty(name="End", size=3, description="World-space last axis point")
    click_fields = ("start", "end")
    click_hint = "New axis: click the first axis point, then the last"

    @reports_errors
    def execute(self, context):
        obj = edit_object(self, context, self.object)
        item = patches.item_at(obj, self.index)
        p = patches.read(obj, item)
        p.set_axis(surface_point(obj, world_point("start", self.start)),
                   surface_point(obj, world_point("end", self.end)))
        patches.write(obj, item, p, pairs=patches.pair_indices(item))
        return {"FINISHED"}


class CONTACTEDIT_OT_drag(OnePatch, bpy.types.Operator):
    """Drag the patch (its first axis point) over the surface; its group moves with it"""
    bl_idname = "contact_edit.drag"
    bl_label = "Drag Patch"
    bl_options = {"REGISTER", "UNDO"}
    location: FloatVectorProperty(name="Location", size=3, description="World-space destination of a_1")
    orientation: EnumProperty(name="Orientation", default="KEEP", items=[
        ("KEEP", "Keep", "Keep the patch's orientation as seen (relative to the finger it is on), also "
                         "across gaps between fingers"),
        ("TRANSPORT", "Transport", "Parallel-transport a_1's direction along the shortest geodesic")])

    @reports_errors
    def execute(self, context):
        from ..bridge.surfaces import PosedSurface
        obj = edit_object(self, context, self.object)
        state = getattr(self, "_state", None)
        members, core = patches.read_group(obj, patches.item_at(obj, self.index))
        if state is not None and state.moved:       # the interactive drag moved it along the mouse path
            core = state.current
        else:
            posed = PosedSurface(obj)
            f, b = surface_point(obj, world_point("location", self.location), posed)
            if self.orientation == "KEEP":
                DragState(core, posed).move(f, b)
            else:
                core.translate(f, b)
        patches.store_edited(obj, members, core)
        return {"FINISHED"}

    def invoke(self, context, event):
        from ..bridge.surfaces import PosedSurface
        self._state = None
        if not interactive(context):
            return self.execute(context)
        from ..store import snapshot
        self._before = snapshot.take()          # Esc puts back a re-projection done here
        try:
            obj = edit_object(self, context, "")
            members, core = patches.read_group(obj, patches.item_at(obj, self.index))
            posed = PosedSurface(obj)
        except ContactEditError as e:
            snapshot.restore(self._before)
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        from ..grasp import live
        self.object = obj.name
        self._interactive = True
        self._posed = posed
        self._state = DragState(core, posed)
        self._members = [(m.uid, len(m.points)) for m in members]
        self._live = live.start(context, obj, self._members)     # None unless Live Solve is on
        context.window_manager.modal_handler_add(self)
        context.workspace.status_text_set("Drag: move over the surface · click to confirm · Esc / right-click cancel")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        from ..ui import overlay
        obj = bpy.data.objects[self.object]
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self._state.cancel()
            if self._live is not None:
                self._live.cancel()
            overlay.set_preview(None)
            context.workspace.status_text_set(None)
            context.area.tag_redraw()
            self._restore()
            return {"CANCELLED"}
        if event.type == "MOUSEMOVE":
            hit = ray_cast(context, event, obj)
            if hit is not None:
                try:
                    f, b = self._state.move(*hit.surface_point(self._posed))
                except ContactEditError as e:     # the patch stays where it was; say why, keep dragging
                    context.workspace.status_text_set(f"Drag: {e}")
                    return {"RUNNING_MODAL"}
                overlay.set_preview(obj, f, b)
                self.location = hit.world
                if self._live is not None:
                    try:
                        self._live.update(self._members, f, b)
                    except ContactEditError as e:
                        context.workspace.status_text_set(f"Live solve: {e}")
                context.area.tag_redraw()
            return {"RUNNING_MODAL"}
        if event.type in {"LEFTMOUSE", "RET"} and event.value in {"PRESS", "RELEASE"}:
            overlay.set_preview(None)
            context.workspace.status_text_set(None)
            if not self._state.moved:
                self._restore()
                return {"CANCELLED"}
            return self.execute(context)
        return {"RUNNING_MODAL"}

    def _restore(self):
        from ..store import snapshot
        before = getattr(self, "_before", None)
        if before is not None:
            snapshot.restore(before)


class CONTACTEDIT_OT_rotate(OnePatch, bpy.types.Operator):
    """Rotate the patch about its first axis point (the rotate disk)"""
    bl_idname = "contact_edit.rotate"
    bl_label = "Rotate Patch"
    bl_options = {"REGISTER", "UNDO"}
    angle: FloatProperty(name="Angle", subtype="ANGLE", min=-MAX_ANGLE, max=MAX_ANGLE,
                         description="Counter-clockwise about the normal")

    @reports_errors
    def execute(self, context):
        obj = edit_object(self, context, self.object)
        patches.edit(obj, self.index, lambda p: p.rotate(self.angle))
        return {"FINISHED"}


class CONTACTEDIT_OT_bend(OnePatch, bpy.types.Operator):
    """Bend the patch: change the turning angle at an intermediate axis point (a bend disk)"""
    bl_idname = "contact_edit.bend"
    bl_label = "Bend Patch"
    bl_options = {"REGISTER", "UNDO"}
    axis_point: IntProperty(name="Axis Point", default=1, min=1, max=100000,
                            description="Intermediate axis point (1 .. m-2)")
    angle: FloatProperty(name="Angle", subtype="ANGLE", min=-MAX_ANGLE, max=MAX_ANGLE)

    @reports_errors
    def execute(self, context):
        obj = edit_object(self, context, self.object)
        patches.edit(obj, self.index, lambda p: p.bend(self.axis_point, self.angle))
        return {"FINISHED"}


_classes = (CONTACTEDIT_OT_default_axis, CONTACTEDIT_OT_new_axis, CONTACTEDIT_OT_drag, CONTACTEDIT_OT_rotate,
            CONTACTEDIT_OT_bend)
register, unregister = bpy.utils.register_classes_factory(_classes)

