# SPDX-License-Identifier: GPL-3.0-or-later
"""Artist operators on contact patches (thesis 5.3.1-5.3.3, Fig. 5.1).

Every operator changes data with {'REGISTER', 'UNDO'}, reports a
ContactEditError as an ERROR (a RuntimeError in scripts) and leaves the
scene as it was, and runs through EXEC with explicit properties: object
names, patch indices (-1 = the active patch), world-space points, angles in
radians.  The interactive versions (paint strokes, drag, two-click transfer
and new axis) collect the same properties with ray casts and then execute.
"""
import json

import bpy
import numpy as np
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, StringProperty)

from ..contact_edit.errors import ContactEditError
from . import patches
from .bridge import transform
from .reporting import reports_errors
from .interaction import ClickState, DragState, StrokeState, ray_cast


class ContactEditStrokePoint(bpy.types.PropertyGroup):
    co: FloatVectorProperty(size=3, description="World-space point on the surface")


# ---------------------------------------------------------------- helpers
def get_object(context, name, what="mesh"):
    obj = bpy.data.objects.get(name) if name else context.active_object
    if name and obj is None:
        raise ContactEditError(f"No object named {name!r}")
    if obj is None or obj.type != "MESH":
        raise ContactEditError(f"Choose a {what} object")
    return obj


def surface_point(obj, co_world):
    """(face, bary) on ``obj``'s surface closest to a world-space point."""
    mesh = patches.surface(obj)
    f, b = mesh.closest_points([transform(np.linalg.inv(np.array(obj.matrix_world)), co_world)])
    return int(f[0]), b[0]


def _indices(obj, spec):
    """Patch indices from '' (active), 'all', or '0,2,3'."""
    n = len(obj.contact_edit.patches)
    if not n:
        raise ContactEditError(f"{obj.name} has no contact patches")
    if spec.strip() == "":
        return [obj.contact_edit.active_index]
    if spec.strip().lower() == "all":
        return list(range(n))
    try:
        out = [int(x) for x in spec.split(",") if x.strip()]
    except ValueError:
        raise ContactEditError(f"Patch indices must be numbers separated by commas, got {spec!r}") from None
    bad = [i for i in out if not 0 <= i < n]
    if bad:
        raise ContactEditError(f"{obj.name} has no patch {bad[0]} (it has {n})")
    return out


def group_of(obj, item):
    """Members (items, lead first) of the group holding ``item``, or [item]."""
    for g in obj.contact_edit.groups:
        ids = patches.group_members(g)
        if item.uid in ids:
            return [patches.find(obj, u)[1] for u in ids if patches.find(obj, u)[1] is not None]
    return [item]


def edit(obj, index, fn):
    """Apply ``fn(patch_or_group)`` to the patch at ``index`` (its whole group
    when grouped) and store the result; pairings survive (point order is
    kept)."""
    from ..contact_edit.group import PatchGroup
    item = patches.item_at(obj, index)
    mesh = patches.surface(obj)
    members = group_of(obj, item)
    core = [patches.read(obj, it, mesh) for it in members]
    if len(core) == 1:
        fn(core[0])
        out = core
    else:
        g = PatchGroup(core)
        fn(g)
        out = g.ungroup()
    for it, p in zip(members, out):
        patches.write(obj, it, p, pairs=patches.pair_indices(it))
    return out


def sample_stroke(mesh, stroke_local, radius, spacing, seed=0):
    """Surface points filling the band of ``radius`` around a stroke
    (object space), about one per spacing^2: (faces, bary)."""
    from scipy.spatial import cKDTree
    from ..contact_edit.polyline import length, resample
    S = np.asarray(stroke_local, float).reshape(-1, 3)
    if len(S) == 0:
        raise ContactEditError("The stroke is empty: drag over the mesh")
    # resample the stroke polyline by the spacing
    S = resample(S, max(1, int(length(S) / max(spacing, 1e-12)) + 1))
    C = mesh.positions(np.arange(mesh.n_faces), np.full((mesh.n_faces, 3), 1 / 3))
    tree = cKDTree(S)
    h = mesh.mean_edge_length
    near = np.flatnonzero(tree.query(C, distance_upper_bound=radius + h)[0] < np.inf)
    if not len(near):
        raise ContactEditError("The stroke does not touch the mesh")
    V, F = mesh.V, mesh.F
    area = 0.5 * np.linalg.norm(np.cross(V[F[near, 1]] - V[F[near, 0]], V[F[near, 2]] - V[F[near, 0]]), axis=1)
    rng = np.random.default_rng(seed)
    count = rng.poisson(area / max(spacing, 1e-12) ** 2) + (area > 0)
    faces = np.repeat(near, count)
    bary = rng.dirichlet([1, 1, 1], len(faces))
    P = mesh.positions(faces, bary)
    keep = tree.query(P)[0] <= radius
    if keep.sum() < 2:
        raise ContactEditError("The stroke painted fewer than two points: use a larger radius")
    return faces[keep], bary[keep]


# ---------------------------------------------------------------- sourcing contacts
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
        from ..contact_edit.ae import AEPatch
        obj = get_object(context, self.object)
        if obj.mode == "EDIT":
            obj.update_from_editmode()
        me = obj.data
        n = len(me.vertices)
        if self.source == "SELECTED":
            sel = np.empty(n, bool)
            me.vertices.foreach_get("select", sel)
        elif self.source == "VERTEX_GROUP":
            vg = obj.vertex_groups.get(self.group) if self.group else obj.vertex_groups.active
            if vg is None:
                raise ContactEditError(f"{obj.name} has no vertex group {self.group or '(active)'}")
            sel = np.zeros(n, bool)
            for v in me.vertices:
                for g in v.groups:
                    if g.group == vg.index and g.weight > self.threshold:
                        sel[v.index] = True
        else:
            name = self.attribute or (me.color_attributes.active_color.name
                                      if me.color_attributes.active_color else "")
            att = me.attributes.get(name)
            if att is None or att.domain != "POINT" or att.data_type not in {"FLOAT_COLOR", "BYTE_COLOR", "FLOAT"}:
                raise ContactEditError(f"{obj.name} has no point colour attribute {name!r} "
                                       "(paint one in Vertex Paint)")
            if att.data_type == "FLOAT":
                val = np.empty(n, np.float32)
                att.data.foreach_get("value", val)
            else:
                col = np.empty(4 * n, np.float32)
                att.data.foreach_get("color", col)
                val = col.reshape(-1, 4)[:, :3].mean(axis=1)
            sel = val > self.threshold
        if sel.sum() < 2:
            raise ContactEditError("Fewer than two vertices are selected for the patch")
        mesh = patches.surface(obj)
        f, b = mesh.vertex_points(np.flatnonzero(sel))
        patch = AEPatch.from_points(mesh, f, b, name=self.name)
        item = patches.new_item(obj, self.name)
        patches.write(obj, item, patch)
        self.report({"INFO"}, f"{item.name}: {patch.count} points, {patch.axis.count} axis points")
        return {"FINISHED"}


class CONTACTEDIT_OT_paint(bpy.types.Operator):
    """Paint contact points with a stroke over the mesh (Shift: erase, Ctrl: add to the active patch)"""
    bl_idname = "contact_edit.paint"
    bl_label = "Paint Contact"
    bl_options = {"REGISTER", "UNDO"}

    object: StringProperty(name="Object")
    stroke: CollectionProperty(type=ContactEditStrokePoint, name="Stroke",
                               description="World-space stroke points on the surface")
    radius: FloatProperty(name="Radius", default=0.004, min=0.0, subtype="DISTANCE",
                          description="Half width of the painted band")
    spacing: FloatProperty(name="Spacing", default=0.0008, min=1e-6, subtype="DISTANCE",
                           description="Distance between painted points (dense on coarse meshes too)")
    mode: EnumProperty(name="Mode", items=[("NEW", "New", "A new patch"),
                                          ("ADD", "Add", "Add to the active patch"),
                                          ("ERASE", "Erase", "Remove from the active patch")], default="NEW")
    name: StringProperty(name="Name", default="Patch")

    _state = None

    @reports_errors
    def execute(self, context):
        from ..contact_edit.ae import AEPatch
        obj = get_object(context, self.object)
        mesh = patches.surface(obj)
        S = transform(np.linalg.inv(np.array(obj.matrix_world)),
                      np.array([p.co for p in self.stroke], float).reshape(-1, 3))
        if self.mode == "ERASE":
            item = patches.item_at(obj, -1)
            patch = patches.read(obj, item, mesh)
            f, b = patch.reconstruct()
            from scipy.spatial import cKDTree
            keep = cKDTree(S).query(mesh.positions(f, b))[0] > self.radius if len(S) else np.ones(len(f), bool)
            if keep.sum() < 2:
                raise ContactEditError("Erasing would leave fewer than two points: delete the patch instead")
            new = AEPatch.from_points(mesh, f[keep], b[keep], name=item.name)
            pairs = patches.pair_indices(item)[keep]
            patches.write(obj, item, new, pairs=pairs)
            self.report({"INFO"}, f"{item.name}: {int((~keep).sum())} points erased")
            return {"FINISHED"}
        f, b = sample_stroke(mesh, S, self.radius, self.spacing)
        if self.mode == "ADD" and len(obj.contact_edit.patches):
            item = patches.item_at(obj, -1)
            old = patches.read(obj, item, mesh)
            of, ob = old.reconstruct()
            pairs = np.concatenate([patches.pair_indices(item), np.full(len(f), -1)])
            f, b = np.concatenate([of, f]), np.vstack([ob, b])
            patch = AEPatch.from_points(mesh, f, b, name=item.name)
            patches.write(obj, item, patch, pairs=pairs)
        else:
            patch = AEPatch.from_points(mesh, f, b, name=self.name)
            item = patches.new_item(obj, self.name)
            patches.write(obj, item, patch)
        self.report({"INFO"}, f"{item.name}: {patch.count} points")
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.area is None or context.area.type != "VIEW_3D":
            return self.execute(context)
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            self.report({"ERROR"}, "Select the mesh to paint on")
            return {"CANCELLED"}
        self.object = obj.name
        self.mode = "ERASE" if event.shift else ("ADD" if event.ctrl else self.mode)
        self._state = StrokeState(spacing=self.spacing)
        hit = ray_cast(context, event, obj)
        if hit is not None:
            self._state.press(hit)
        context.window_manager.modal_handler_add(self)
        context.workspace.status_text_set("Paint: drag over the mesh · release to finish · Esc cancel")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        from . import draw
        if event.type in {"ESC", "RIGHTMOUSE"}:
            draw.set_stroke(None)
            context.workspace.status_text_set(None)
            return {"CANCELLED"}
        if event.type == "MOUSEMOVE":
            hit = ray_cast(context, event, bpy.data.objects[self.object])
            if hit is not None:
                (self._state.press if not self._state.active else self._state.move)(hit)
                draw.set_stroke(self._state.points)
                context.area.tag_redraw()
            return {"RUNNING_MODAL"}
        if event.type == "LEFTMOUSE" and event.value == "RELEASE":
            pts = self._state.release()
            draw.set_stroke(None)
            context.workspace.status_text_set(None)
            self.stroke.clear()
            for p in pts:
                self.stroke.add().co = p
            return self.execute(context)
        return {"RUNNING_MODAL"}


# ---------------------------------------------------------------- editing
class _OnePatch:
    """Mixin: the object and patch an operator works on."""
    object: StringProperty(name="Object", description="Mesh object (empty: the active object)")
    index: IntProperty(name="Patch", default=-1, description="Patch index (-1: the active patch)")


class CONTACTEDIT_OT_default_axis(_OnePatch, bpy.types.Operator):
    """Give the patch its default axis (between its two farthest points)"""
    bl_idname = "contact_edit.default_axis"
    bl_label = "Default Axis"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        from ..contact_edit.ae import AEPatch
        obj = get_object(context, self.object)
        item = patches.item_at(obj, self.index)
        p = patches.read(obj, item)
        new = AEPatch.from_points(p.mesh, *p.reconstruct(), name=item.name)
        patches.write(obj, item, new, pairs=patches.pair_indices(item))
        return {"FINISHED"}


class CONTACTEDIT_OT_new_axis(_OnePatch, bpy.types.Operator):
    """Re-parameterize the patch on a new axis through two points (two clicks)"""
    bl_idname = "contact_edit.new_axis"
    bl_label = "New Axis"
    bl_options = {"REGISTER", "UNDO"}
    start: FloatVectorProperty(name="Start", size=3, description="World-space first axis point")
    end: FloatVectorProperty(name="End", size=3, description="World-space last axis point")

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        item = patches.item_at(obj, self.index)
        p = patches.read(obj, item)
        p.set_axis(surface_point(obj, self.start), surface_point(obj, self.end))
        patches.write(obj, item, p, pairs=patches.pair_indices(item))
        return {"FINISHED"}

    def invoke(self, context, event):
        return _two_clicks(self, context, event, "start", "end", "New axis: click the first axis point, then the last")

    def modal(self, context, event):
        return _two_clicks_modal(self, context, event)


class CONTACTEDIT_OT_drag(_OnePatch, bpy.types.Operator):
    """Drag the patch (its first axis point) over the surface"""
    bl_idname = "contact_edit.drag"
    bl_label = "Drag Patch"
    bl_options = {"REGISTER", "UNDO"}
    location: FloatVectorProperty(name="Location", size=3, description="World-space destination of a_1")

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        state = getattr(self, "_state", None)
        if state is not None and state.moved and not group_of(obj, patches.item_at(obj, self.index))[1:]:
            # the interactive drag already moved the patch along the mouse path
            item = patches.item_at(obj, self.index)
            patches.write(obj, item, state.current, pairs=patches.pair_indices(item))
            return {"FINISHED"}
        dst = surface_point(obj, self.location)
        edit(obj, self.index, lambda p: p.translate(*dst))
        return {"FINISHED"}

    def invoke(self, context, event):
        self._state = None
        if bpy.app.background or context.area is None or context.area.type != "VIEW_3D":
            return self.execute(context)
        obj = context.active_object
        try:
            item = patches.item_at(get_object(context, ""), self.index)
            mesh = patches.surface(obj)
            start = patches.read(obj, item, mesh)
        except ContactEditError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.object = obj.name
        self._state = DragState(start)
        context.window_manager.modal_handler_add(self)
        context.workspace.status_text_set("Drag: move over the surface · click to confirm · Esc / right-click cancel")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        from . import draw
        obj = bpy.data.objects[self.object]
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self._state.cancel()
            draw.set_preview(None)
            context.workspace.status_text_set(None)
            context.area.tag_redraw()
            return {"CANCELLED"}
        if event.type == "MOUSEMOVE":
            hit = ray_cast(context, event, obj)
            if hit is not None:
                preview = self._state.move(transform(np.linalg.inv(np.array(obj.matrix_world)), hit))
                draw.set_preview(obj, preview)
                self.location = hit
                context.area.tag_redraw()
            return {"RUNNING_MODAL"}
        if event.type in {"LEFTMOUSE", "RET"} and event.value in {"PRESS", "RELEASE"}:
            draw.set_preview(None)
            context.workspace.status_text_set(None)
            if not self._state.moved:
                return {"CANCELLED"}
            return self.execute(context)
        return {"RUNNING_MODAL"}


class CONTACTEDIT_OT_rotate(_OnePatch, bpy.types.Operator):
    """Rotate the patch about its first axis point (the rotate disk)"""
    bl_idname = "contact_edit.rotate"
    bl_label = "Rotate Patch"
    bl_options = {"REGISTER", "UNDO"}
    angle: FloatProperty(name="Angle", subtype="ANGLE", description="Counter-clockwise about the normal")

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        edit(obj, self.index, lambda p: p.rotate(self.angle))
        return {"FINISHED"}


class CONTACTEDIT_OT_bend(_OnePatch, bpy.types.Operator):
    """Bend the patch: change the turning angle at an intermediate axis point (a bend disk)"""
    bl_idname = "contact_edit.bend"
    bl_label = "Bend Patch"
    bl_options = {"REGISTER", "UNDO"}
    axis_point: IntProperty(name="Axis Point", default=1, min=1,
                            description="Intermediate axis point (1 .. m-2)")
    angle: FloatProperty(name="Angle", subtype="ANGLE")

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        edit(obj, self.index, lambda p: p.bend(self.axis_point, self.angle))
        return {"FINISHED"}


# ---------------------------------------------------------------- transfer
class CONTACTEDIT_OT_transfer(bpy.types.Operator):
    """Transfer patches onto another object with two clicks (start point, direction): paired, mirrored"""
    bl_idname = "contact_edit.transfer"
    bl_label = "Transfer Patches"
    bl_options = {"REGISTER", "UNDO"}
    object: StringProperty(name="Source", description="Object with the patches (empty: active)")
    patches: StringProperty(name="Patches", default="",
                             description="'' = the active patch (its group), 'all', or indices '0,2'")
    target: StringProperty(name="Target", description="Object to transfer onto")
    start: FloatVectorProperty(name="Start", size=3, description="World-space first click on the target")
    toward: FloatVectorProperty(name="Toward", size=3, description="World-space second click (direction)")
    mirror: BoolProperty(name="Mirror", default=True, description="Hand <-> object transfers mirror the patch")
    radial_scale: FloatProperty(name="Radial Scale", default=1.0, min=0.05, soft_min=0.5, soft_max=2.0)
    axis_scale: FloatProperty(name="Axis Scale", default=1.0, min=0.05, soft_min=0.5, soft_max=2.0)

    @reports_errors
    def execute(self, context):
        from ..contact_edit.group import transfer_all
        src = get_object(context, self.object)
        tgt = get_object(context, self.target, "target")
        if tgt == src:
            raise ContactEditError("Choose another object as the transfer target")
        idx = _indices(src, self.patches)
        items = []
        for i in idx:
            for it in group_of(src, src.contact_edit.patches[i]):
                if it not in items:
                    items.append(it)
        mesh, tmesh = patches.surface(src), patches.surface(tgt)
        core = [patches.read(src, it, mesh) for it in items]
        s, t = surface_point(tgt, self.start), surface_point(tgt, self.toward)
        moved = transfer_all(core, tmesh, s, t, mirror=self.mirror, radial_scale=self.radial_scale,
                             axis_scale=self.axis_scale)
        for it, m in zip(items, moved):
            if it.paired_object is not None:
                patches.unpair(src, it)
            new = patches.new_item(tgt, it.name)
            ok = m.pairing[0]
            mine = np.full(m.count, -1, np.int64)
            mine[ok] = ok
            patches.write(tgt, new, m, pairs=mine)
            theirs = np.full(len(it.points), -1, np.int64)
            theirs[ok] = ok
            it.points.foreach_set("pair_index", theirs.astype(np.int32))
            new.color = it.color
            new.paired_object, new.paired_uid = src, it.uid
            it.paired_object, it.paired_uid = tgt, new.uid
        if len(items) > 1:
            g = tgt.contact_edit.groups.add()
            g.members = ",".join(str(it.uid) for it in tgt.contact_edit.patches[-len(items):])
        lost = sum(int(m.hit_boundary.sum()) for m in moved)
        self.report({"INFO"} if not lost else {"WARNING"},
                    f"{len(items)} patch(es) transferred onto {tgt.name}"
                    + (f"; {lost} points fell off the target's boundary" if lost else ""))
        return {"FINISHED"}

    def invoke(self, context, event):
        return _two_clicks(self, context, event, "start", "toward",
                           "Transfer: click the start point on the target, then the direction", target=True)

    def modal(self, context, event):
        return _two_clicks_modal(self, context, event)


class CONTACTEDIT_OT_break_pairing(_OnePatch, bpy.types.Operator):
    """Remove the pairing between the patch and its partner"""
    bl_idname = "contact_edit.break_pairing"
    bl_label = "Break Pairing"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        item = patches.item_at(obj, self.index)
        if item.paired_object is None:
            raise ContactEditError(f"{item.name} is not paired")
        patches.unpair(obj, item)
        return {"FINISHED"}


# ---------------------------------------------------------------- groups and bookkeeping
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
        idx = _indices(obj, self.patches)
        if len(idx) < 2:
            raise ContactEditError("Choose at least two patches to group")
        uids = [obj.contact_edit.patches[i].uid for i in idx]
        for g in obj.contact_edit.groups:
            if set(patches.group_members(g)) & set(uids):
                raise ContactEditError("A patch is already in a group: ungroup it first")
        g = obj.contact_edit.groups.add()
        g.name = f"Group {len(obj.contact_edit.groups)}"
        g.members = ",".join(map(str, uids))
        return {"FINISHED"}


class CONTACTEDIT_OT_ungroup(_OnePatch, bpy.types.Operator):
    """Dissolve the group of the active patch"""
    bl_idname = "contact_edit.ungroup"
    bl_label = "Ungroup"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        item = patches.item_at(obj, self.index)
        for gi, g in enumerate(obj.contact_edit.groups):
            if item.uid in patches.group_members(g):
                obj.contact_edit.groups.remove(gi)
                return {"FINISHED"}
        raise ContactEditError(f"{item.name} is not in a group")


class CONTACTEDIT_OT_delete_patch(_OnePatch, bpy.types.Operator):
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


class CONTACTEDIT_OT_duplicate_patch(_OnePatch, bpy.types.Operator):
    """Duplicate the patch (unpaired)"""
    bl_idname = "contact_edit.duplicate_patch"
    bl_label = "Duplicate Patch"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        item = patches.item_at(obj, self.index)
        p = patches.read(obj, item)
        color = tuple(item.color)
        new = patches.new_item(obj, item.name)
        patches.write(obj, new, p)
        new.color = color
        return {"FINISHED"}


class CONTACTEDIT_OT_reproject(_OnePatch, bpy.types.Operator):
    """Re-project patches onto the mesh after its topology changed (closest points); index -1: every patch that needs it"""
    bl_idname = "contact_edit.reproject"
    bl_label = "Re-project"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        from ..contact_edit.ae import AEPatch
        obj = get_object(context, self.object)
        mesh = patches.surface(obj)
        items = [patches.item_at(obj, self.index)] if self.index >= 0 else list(obj.contact_edit.patches)
        done = 0
        for item in items:
            if item.fingerprint == mesh.fingerprint and self.index < 0:
                continue
            f, b = mesh.closest_points(patches.positions(item))
            patches.write(obj, item, AEPatch.from_points(mesh, f, b, name=item.name),
                          pairs=patches.pair_indices(item))
            done += 1
        self.report({"INFO"}, f"{done} patch(es) re-projected onto {obj.name}")
        return {"FINISHED"}


# ---------------------------------------------------------------- presets
def preset_dir():
    """Folder of the preset library (the extension's user directory)."""
    import os
    pkg = __package__.rsplit(".", 1)[0]
    try:
        return bpy.utils.extension_path_user(pkg, path="presets", create=True)
    except (ValueError, AttributeError, RuntimeError):
        return bpy.utils.user_resource("CONFIG", path=os.path.join("contact_edit", "presets"), create=True)


def _preset_path(name):
    import os
    safe = "".join(c if c.isalnum() or c in "-_ " else "_" for c in name).strip()
    if not safe:
        raise ContactEditError("Give the preset a name")
    return os.path.join(preset_dir(), safe + ".json")


class CONTACTEDIT_OT_save_preset(bpy.types.Operator):
    """Save patches as a named preset in the library"""
    bl_idname = "contact_edit.save_preset"
    bl_label = "Save Preset"
    bl_options = {"REGISTER"}
    object: StringProperty(name="Object")
    patches: StringProperty(name="Patches", default="all")
    name: StringProperty(name="Name", default="Preset")

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        items = [obj.contact_edit.patches[i] for i in _indices(obj, self.patches)]
        data = {"name": self.name, "object": obj.name, "patches": [
            dict(patches.read(obj, it).to_dict(), color=list(it.color)) for it in items]}
        path = _preset_path(self.name)
        with open(path, "w") as f:
            json.dump(data, f)
        self.report({"INFO"}, f"Saved {len(items)} patch(es) as '{self.name}'")
        return {"FINISHED"}


class CONTACTEDIT_OT_apply_preset(bpy.types.Operator):
    """Add a preset's patches to a mesh: as saved on the same mesh, or transferred with two clicks"""
    bl_idname = "contact_edit.apply_preset"
    bl_label = "Apply Preset"
    bl_options = {"REGISTER", "UNDO"}
    object: StringProperty(name="Object", description="Mesh to receive the patches (empty: active)")
    name: StringProperty(name="Preset")
    use_clicks: BoolProperty(name="Transfer", default=False,
                             description="Place on another mesh with start/toward (else: same mesh)")
    start: FloatVectorProperty(name="Start", size=3)
    toward: FloatVectorProperty(name="Toward", size=3)
    mirror: BoolProperty(name="Mirror", default=False, description="Hand -> hand presets are not mirrored")

    @reports_errors
    def execute(self, context):
        import os
        from ..contact_edit.ae import AEPatch
        from ..contact_edit.group import transfer_all
        obj = get_object(context, self.object)
        path = _preset_path(self.name)
        if not os.path.exists(path):
            raise ContactEditError(f"No preset named {self.name!r} in {preset_dir()}")
        with open(path) as f:
            data = json.load(f)
        mesh = patches.surface(obj)
        dicts = data["patches"]
        if not self.use_clicks:
            if any(d["mesh"] != mesh.fingerprint for d in dicts):
                raise ContactEditError(f"Preset '{self.name}' was saved on another mesh: place it with "
                                       "two transfer clicks (Transfer)")
            core = [AEPatch.from_dict(d, mesh) for d in dicts]
        else:
            src_obj = bpy.data.objects.get(data.get("object", ""))
            if src_obj is None:
                raise ContactEditError(f"The preset's source mesh {data.get('object')!r} is not in this file")
            smesh = patches.surface(src_obj)
            core = [AEPatch.from_dict(d, smesh) for d in dicts]
            core = transfer_all(core, mesh, surface_point(obj, self.start), surface_point(obj, self.toward),
                                mirror=self.mirror)
        for d, p in zip(dicts, core):
            it = patches.new_item(obj, d.get("name", "Patch"))
            patches.write(obj, it, p)
            if "color" in d:
                it.color = d["color"]
        self.report({"INFO"}, f"Applied {len(core)} patch(es) from '{self.name}'")
        return {"FINISHED"}


# ---------------------------------------------------------------- two-click helper
def _two_clicks(op, context, event, first, second, hint, target=False):
    if bpy.app.background or context.area is None or context.area.type != "VIEW_3D":
        return op.execute(context)
    obj = context.active_object
    if obj is None or obj.type != "MESH":
        op.report({"ERROR"}, "Select the mesh with the patches first")
        return {"CANCELLED"}
    op.object = obj.name
    op._clicks = ClickState(2)
    op._fields = (first, second)
    op._target = target
    context.window_manager.modal_handler_add(op)
    context.workspace.status_text_set(hint + " · Esc cancel")
    return {"RUNNING_MODAL"}


def _two_clicks_modal(op, context, event):
    if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
        context.workspace.status_text_set(None)
        return {"CANCELLED"}
    if event.type == "LEFTMOUSE" and event.value == "PRESS":
        objs = None if op._target else bpy.data.objects.get(op.object)
        hit, ob = ray_cast(context, event, objs, with_object=True)
        if hit is None:
            return {"RUNNING_MODAL"}
        if op._target:
            if ob is None or ob.name == op.object:
                return {"RUNNING_MODAL"}
            op.target = ob.name
        op._clicks.click(hit)
        if op._clicks.done:
            a, b = op._clicks.points
            setattr(op, op._fields[0], a)
            setattr(op, op._fields[1], b)
            context.workspace.status_text_set(None)
            return op.execute(context)
        return {"RUNNING_MODAL"}
    return {"PASS_THROUGH"} if event.type in {"MIDDLEMOUSE", "WHEELUPMOUSE", "WHEELDOWNMOUSE"} else {"RUNNING_MODAL"}


_classes = (ContactEditStrokePoint, CONTACTEDIT_OT_patch_from_selection, CONTACTEDIT_OT_paint,
            CONTACTEDIT_OT_default_axis, CONTACTEDIT_OT_new_axis, CONTACTEDIT_OT_drag, CONTACTEDIT_OT_rotate,
            CONTACTEDIT_OT_bend, CONTACTEDIT_OT_transfer, CONTACTEDIT_OT_break_pairing, CONTACTEDIT_OT_group,
            CONTACTEDIT_OT_ungroup, CONTACTEDIT_OT_delete_patch, CONTACTEDIT_OT_duplicate_patch,
            CONTACTEDIT_OT_reproject, CONTACTEDIT_OT_save_preset, CONTACTEDIT_OT_apply_preset)
register, unregister = bpy.utils.register_classes_factory(_classes)
