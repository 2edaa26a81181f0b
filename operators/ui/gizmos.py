# SPDX-License-Identifier: GPL-3.0-or-later
"""The rotate disk at a_1 and bend disks at intermediate axis points
(thesis 5.3.2), on the posed surface the artist sees.  The disks are sized
to the patch (its radius around the axis, times the Disk Size setting; a
larger disk turns the same mouse motion into a finer rotation), grab only
on their ring, are laid out so that no two rings cross, and are hidden
while the Paint Contact tool is active so a stroke over a patch paints.
Dragging a dial runs Rotate (Bend) Patch live, as a script would; one undo
step is pushed once the dial rests."""
import bpy
import numpy as np

from ..store import patches
from .overlay import PAINT_TOOL, active_tool

_pending = {"undo": None}


def _frame(obj, P, N, radius):
    """World matrix of a disk of ``radius`` (world units) at P facing N
    (object space)."""
    from mathutils import Matrix, Vector
    n = Vector(tuple(N)).normalized()
    t = n.orthogonal().normalized()
    b = n.cross(t)
    W = obj.matrix_world
    p = W @ Vector(tuple(P))
    t, b, n = ((W.to_3x3() @ v).normalized() * radius for v in (t, b, n))
    return Matrix(((t.x, b.x, n.x, p.x), (t.y, b.y, n.y, p.y), (t.z, b.z, n.z, p.z), (0.0, 0.0, 0.0, 1.0)))


BEND_RATIO = 0.45          # bend disk radius / rotate disk radius
MAX_BENDS = 4


def disk_layout(centres, radius):
    """[(axis point k, radius)] of the rotate disk (k = 0, ``radius``) and up
    to MAX_BENDS bend disks at intermediate axis points, chosen along the
    axis so that no two rings cross or run closer than a quarter of a bend
    disk's radius (a press on a ring then grabs that disk only).
    ``centres``: (m, 3) axis points in the frame of ``radius``."""
    C = np.asarray(centres, float)
    m = len(C)
    out = [(0, float(radius))]
    if m < 3:
        return out
    rb = BEND_RATIO * float(radius)
    for k in np.unique(np.linspace(1, m - 2, min(4 * MAX_BENDS, m - 2)).round().astype(int)):
        ok = True
        for j, rj in out:
            d = float(np.linalg.norm(C[k] - C[j]))
            gap = d - (rb + rj) if d >= rb + rj else abs(rj - rb) - d
            if gap < 0.25 * rb:
                ok = False
                break
        if ok:
            out.append((int(k), rb))
        if len(out) > MAX_BENDS:
            break
    return out


def disk_radius(patch, disk_size, scale=1.0):
    """World radius of the rotate disk: the patch's radius around its axis
    (at least 2 edge lengths), times the Disk Size setting."""
    h = patch.mesh.mean_edge_length
    r = float(np.max(patch.point_r)) if patch.count else 0.0
    return max(r, 2 * h) * scale * disk_size


def _push_undo_later(label):
    """One undo step once the dial has rested for 0.4 s (each step restarts
    the wait)."""
    def push():
        from ..grasp import live
        live.end_dial()
        _pending["undo"] = None
        try:
            bpy.ops.ed.undo_push(message=label)
        except RuntimeError:
            pass
        return None
    old = _pending.get("timer")
    if old is not None and bpy.app.timers.is_registered(old):
        bpy.app.timers.unregister(old)
    _pending["undo"], _pending["timer"] = label, push
    bpy.app.timers.register(push, first_interval=0.4)


def _through_operator(context, label, op, **props):
    """A dial step runs the operator a script would (EXEC, without its own
    undo step: one undo step is pushed once the dial rests); a failure is
    shown in the status bar, never a traceback."""
    from ..grasp import live
    ob = context.active_object
    try:
        op("EXEC_DEFAULT", False, object=ob.name, index=-1, **props)
        live.after_dial_step(context, ob)
        _push_undo_later(label)
    except (RuntimeError, AttributeError) as e:
        context.workspace.status_text_set(f"{label}: {str(e).removeprefix('Error: ').strip()}")


class CONTACTEDIT_GGT_patch(bpy.types.GizmoGroup):
    bl_idname = "CONTACTEDIT_GGT_patch"
    bl_label = "ContactEdit Disks"
    bl_space_type = "VIEW_3D"
    bl_region_type = "WINDOW"
    bl_options = {"3D", "PERSISTENT"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        s = getattr(context.scene, "contact_edit_ui", None)
        return (ob is not None and ob.type == "MESH" and len(ob.contact_edit.patches) > 0
                and s is not None and s.show_disks and active_tool(context) != PAINT_TOOL)

    def _state(self, context):
        from ..bridge.surfaces import PosedSurface
        ob = context.active_object
        item = patches.item_at(ob, -1)
        p = patches.read(ob, item)
        st = p.axis_state()
        posed = PosedSurface(ob)
        return ob, item, p, posed.positions(st.faces, st.bary), posed.face_normals(st.faces), posed.scale

    def setup(self, context):
        self.rot = self.gizmos.new("GIZMO_GT_dial_3d")
        self.rot.use_draw_scale = False          # world-space disk: its size is the gearing
        self.rot.draw_options = {"ANGLE_VALUE"}
        self.rot.color = 0.95, 0.75, 0.2
        self.rot.color_highlight = 1.0, 0.9, 0.4
        self._angle = 0.0

        def get():
            return self._angle

        def set_(value):
            delta = value - self._angle
            self._angle = value
            _through_operator(context, "Rotate Patch", bpy.ops.contact_edit.rotate,
                              angle=delta * self._fine(context))
        self.rot.target_set_handler("offset", get=get, set=set_)
        self.bends = []

    def _fine(self, context):
        """Disk size -> rotation gearing: a larger disk gives a finer rotation."""
        return 1.0 / max(context.scene.contact_edit_ui.disk_size, 0.1)

    def refresh(self, context):
        try:
            ob, item, p, P, N, s = self._state(context)
        except Exception:          # a stale patch shows no disks (the panel says why)
            return
        scale = disk_radius(p, context.scene.contact_edit_ui.disk_size, s)
        self.rot.matrix_basis = _frame(ob, P[0], N[0], scale)
        self.rot.scale_basis = 1.0
        from ..bridge.mesh import transform
        layout = disk_layout(transform(ob.matrix_world, P), scale)[1:]      # world-sized rings
        want = [k for k, _ in layout]
        while len(self.bends) < len(want):
            gz = self.gizmos.new("GIZMO_GT_dial_3d")
            gz.use_draw_scale = False
            gz.color = 0.3, 0.7, 0.95
            gz.color_highlight = 0.5, 0.85, 1.0
            self.bends.append((gz, [0.0, 0]))
        for j, (gz, st) in enumerate(self.bends):
            if j >= len(want):
                gz.hide = True
                continue
            gz.hide = False
            k = want[j]
            st[1] = k
            gz.matrix_basis = _frame(ob, P[k], N[k], layout[j][1])
            gz.scale_basis = 1.0

            def make(st=st):
                def get():
                    return st[0]

                def set_(value):
                    delta = value - st[0]
                    st[0] = value
                    _through_operator(context, "Bend Patch", bpy.ops.contact_edit.bend, axis_point=st[1],
                                      angle=delta * self._fine(context))
                return get, set_
            g, s = make()
            gz.target_set_handler("offset", get=g, set=s)


def register():
    if not bpy.app.background:
        bpy.utils.register_class(CONTACTEDIT_GGT_patch)


def unregister():
    if not bpy.app.background:
        bpy.utils.unregister_class(CONTACTEDIT_GGT_patch)
