# SPDX-License-Identifier: GPL-3.0-or-later
"""Sourcing contacts (thesis 5.3.1): paint a stroke on the surface the artist
sees (the posed mesh of a skinned hand), or take Blender's own selections."""
import bpy
import numpy as np
from bpy.props import CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..modal import StrokeState, interactive, ray_cast
from ..reporting import reports_errors
from ..store import patches
from .common import edit_object, get_object


MIN_LENGTH = 1e-5          # brush radius / spacing limits (world units)
MAX_RADIUS = 10.0
MAX_SPACING = 1.0


class ContactEditStrokePoint(bpy.types.PropertyGroup):
    co: FloatVectorProperty(size=3, description="World-space point on the surface")


def _selection(obj, source, group, attribute, threshold):
    """Boolean vertex mask of a Blender selection, vertex group or colours."""
    me = obj.data
    n = len(me.vertices)
    if source == "SELECTED":
        sel = np.empty(n, bool)
        me.vertices.foreach_get("select", sel)
        return sel
    if source == "VERTEX_GROUP":
        vg = obj.vertex_groups.get(group) if group else obj.vertex_groups.active
        if vg is None:
            raise ContactEditError(f"{obj.name} has no vertex group {group or '(active)'}")
        sel = np.zeros(n, bool)
        for v in me.vertices:
            for g in v.groups:
                if g.group == vg.index and g.weight > threshold:
                    sel[v.index] = True
        return sel
    name = attribute or (me.color_attributes.active_color.name if me.color_attributes.active_color else "")
    att = me.attributes.get(name)
    if att is None or att.domain != "POINT" or att.data_type not in {"FLOAT_COLOR", "BYTE_COLOR", "FLOAT"}:
        raise ContactEditError(f"{obj.name} has no point colour attribute {name!r} (paint one in Vertex Paint)")
    if att.data_type == "FLOAT":
        val = np.empty(n, np.float32)
        att.data.foreach_get("value", val)
    else:
        col = np.empty(4 * n, np.float32)
        att.data.foreach_get("color", col)
        val = col.reshape(-1, 4)[:, :3].mean(axis=1)
    return val > threshold


class CONTACTEDIT_OT_patch_from_selection(bpy.types.Operator):
    """Make a patch from the selected vertices, the active vertex group or a painted colour attribute"""
    bl_idname = "contact_edit.patch_from_selection"
    bl_label = "Patch from Selection"
    bl_options = {"REGISTER", "UNDO"}

    object: StringProperty(name="Object", description="Mesh object (empty: active)")
    source: EnumProperty(name="Source", items=[
        ("SELECTED", "Selected Vertices", "Vertices selected in Edit Mode"),
        ("VERTEX_GROUP", "Vertex Group", "Vertices of the active (or named) vertex group above the threshold"),
        ("ATTRIBUTE", "Color Attribute", "A FLOAT_COLOR point attribute painted with Vertex Paint")],
        default="SELECTED")
    group: StringProperty(name="Vertex Group", description="Empty: the active group")
    attribute: StringProperty(name="Attribute", description="Empty: the active color attribute")
    threshold: FloatProperty(name="Threshold", default=0.5, min=0.0, max=1.0)
    name: StringProperty(name="Name", default="Patch")

    @reports_errors
    def execute(self, context):
        from ...contact_edit.ae import AEPatch
        obj = get_object(context, self.object)
        if not self.name.strip():
            raise ContactEditError("name: give the patch a name")
        if obj.mode == "EDIT":
            obj.update_from_editmode()
        sel = _selection(obj, self.source, self.group, self.attribute, self.threshold)
        if sel.sum() < 2:
            raise ContactEditError("Fewer than two vertices are selected for the patch")
        mesh = patches.surface(obj)
        patch = AEPatch.from_points(mesh, *mesh.vertex_points(np.flatnonzero(sel)), name=self.name)
        item = patches.add_patch(obj, patch, self.name)
        self.report({"INFO"}, f"{item.name}: {patch.count} points, {patch.axis.count} axis points")
        return {"FINISHED"}


def paint_stroke(obj, stroke_world, radius, spacing, mode="NEW", name="Patch"):
    """Paint (NEW / ADD) or erase (ERASE) with a world-space stroke on the
    posed surface of ``obj``; ``radius`` and ``spacing`` in world units.
    Returns (item, message)."""
    from ...contact_edit.ae import AEPatch
    from ...contact_edit.sampling import near_stroke, sample_band
    from ..bridge.surfaces import PosedSurface
    posed = PosedSurface(obj)
    mesh = posed.rest
    S = np.asarray(stroke_world, float).reshape(-1, 3)     # sampled in world space: any object scale
    if mode == "ERASE":
        item = patches.item_at(obj, -1)
        f, b = patches.surface_points(obj, item)
        keep = ~near_stroke(posed.world(f, b), S, radius) if len(S) else np.ones(len(f), bool)
        if keep.all():
            return item, f"{item.name}: the stroke touched none of its points"
        if keep.sum() < 2:
            raise ContactEditError("Erasing would leave fewer than two points: delete the patch instead")
        patches.check_current(obj, item, mesh)
        new = AEPatch.from_points(mesh, f[keep], b[keep], name=item.name)
        patches.replace_points(obj, item, new, keep)
        return item, f"{item.name}: {int((~keep).sum())} points erased"
    f, b = sample_band(posed.world_vertices(), posed.F, S, radius, spacing)
    if mode == "ADD" and len(obj.contact_edit.patches):
        item = patches.item_at(obj, -1)
        patches.check_current(obj, item, mesh)
        of, ob = patches.surface_points(obj, item)
        pairs = np.concatenate([patches.pair_indices(item), np.full(len(f), -1)])
        patch = AEPatch.from_points(mesh, np.concatenate([of, f]), np.vstack([ob, b]), name=item.name)
        patches.write(obj, item, patch, pairs=pairs)
    else:
        patch = AEPatch.from_points(mesh, f, b, name=name)
        item = patches.add_patch(obj, patch, name)
    return item, f"{item.name}: {patch.count} points"


class CONTACTEDIT_OT_paint(bpy.types.Operator):
    """Paint contact points with a stroke over the mesh (Shift: erase, Ctrl: add to the active patch)"""
    bl_idname = "contact_edit.paint"
    bl_label = "Paint Contact"
    bl_options = {"REGISTER", "UNDO"}

    object: StringProperty(name="Object")
    stroke: CollectionProperty(type=ContactEditStrokePoint, name="Stroke",
                               description="World-space stroke points on the surface (one point: a dab)")
    radius: FloatProperty(name="Radius", default=0.004, min=MIN_LENGTH, max=MAX_RADIUS, subtype="DISTANCE",
                          description="Half width of the painted band (the tool's Brush Radius when "
                                      "painting in the viewport)")
    spacing: FloatProperty(name="Spacing", default=0.0008, min=MIN_LENGTH, max=MAX_SPACING, subtype="DISTANCE",
                           description="Distance between painted points (the tool's Spacing when painting "
                                       "in the viewport)")
    mode: EnumProperty(name="Mode", items=[("NEW", "New", "A new patch"),
                                          ("ADD", "Add", "Add to the active patch"),
                                          ("ERASE", "Erase", "Remove from the active patch")], default="NEW")
    name: StringProperty(name="Name", default="Patch")

    @reports_errors
    def execute(self, context):
        obj = edit_object(self, context, self.object)       # radius/spacing: reporting.check_properties
        S = np.array([p.co for p in self.stroke], float).reshape(-1, 3)
        if not np.isfinite(S).all() or (np.abs(S) >= 3e38).any():
            raise ContactEditError("stroke: every stroke point must be finite (world space)")
        _item, message = paint_stroke(obj, S, self.radius, self.spacing, self.mode, self.name)
        self.report({"INFO"}, message)
        return {"FINISHED"}

    def invoke(self, context, event):
        ui = context.scene.contact_edit_ui                  # the tool header's brush, unless a
        if not self.properties.is_property_set("radius"):    # caller set the stroke's own
            self.radius = ui.brush_radius
        if not self.properties.is_property_set("spacing"):
            self.spacing = ui.brush_spacing
        self.radius = min(max(self.radius, MIN_LENGTH), MAX_RADIUS)
        self.spacing = min(max(self.spacing, MIN_LENGTH), MAX_SPACING)
        if not interactive(context):
            return self.execute(context)
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            self.report({"WARNING"}, "Select the mesh to paint on")
            return {"CANCELLED"}
        self.object = obj.name
        self._interactive = True
        self.mode = "ERASE" if event.shift else ("ADD" if event.ctrl else self.mode)
        self._state = StrokeState(spacing=min(self.spacing, 0.25 * self.radius))
        hit = ray_cast(context, event, obj)
        if hit is not None:
            self._state.press(hit.world)
        context.window_manager.modal_handler_add(self)
        context.workspace.status_text_set("Paint: drag over the mesh · release to finish · Esc cancel")
        return {"RUNNING_MODAL"}

    def _end(self, context):
        from ..ui import overlay
        overlay.set_stroke(None)
        context.workspace.status_text_set(None)
        context.area.tag_redraw()

    def modal(self, context, event):
        from ..ui import overlay
        if event.type in {"ESC", "RIGHTMOUSE"}:
            self._end(context)
            return {"CANCELLED"}
        if event.type == "MOUSEMOVE":
            hit = ray_cast(context, event, bpy.data.objects[self.object])
            if hit is not None and self._state.move(hit.world):
                overlay.set_stroke(self._state.points)
                context.area.tag_redraw()
            return {"RUNNING_MODAL"}
        if event.type == "LEFTMOUSE" and event.value == "RELEASE":
            pts = self._state.release()
            self._end(context)
            if not pts:
                self.report({"WARNING"}, f"Nothing painted: start the stroke on {self.object}")
                return {"CANCELLED"}
            self.stroke.clear()
            for p in pts:
                self.stroke.add().co = p
            return self.execute(context)
        return {"RUNNING_MODAL"}


_classes = (ContactEditStrokePoint, CONTACTEDIT_OT_patch_from_selection, CONTACTEDIT_OT_paint)
register, unregister = bpy.utils.register_classes_factory(_classes)
