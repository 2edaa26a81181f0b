# SPDX-License-Identifier: GPL-3.0-or-later
"""The rotate disk at a_1 and bend disks at intermediate axis points
(thesis 5.3.2).  A dial's radius is the disk size: a larger disk turns the
same mouse motion into a finer rotation.  Dragging a dial rotates (bends)
the patch live; an undo step is pushed once the dial rests."""
import bpy
import numpy as np

from . import patches

_pending = {"undo": None}


def _frame(obj, P, N, radius):
    """World matrix of a disk of ``radius`` at P facing N (object space)."""
    from mathutils import Matrix, Vector
    n = Vector(tuple(N)).normalized()
    t = n.orthogonal().normalized()
    b = n.cross(t)
    M = Matrix(((t.x * radius, b.x * radius, n.x * radius, P[0]),
                (t.y * radius, b.y * radius, n.y * radius, P[1]),
                (t.z * radius, b.z * radius, n.z * radius, P[2]),
                (0.0, 0.0, 0.0, 1.0)))
    return obj.matrix_world @ M


def _push_undo_later(label):
    def push():
        _pending["undo"] = None
        try:
            bpy.ops.ed.undo_push(message=label)
        except RuntimeError:
            pass
        return None
    if _pending["undo"] is None:
        _pending["undo"] = label
        bpy.app.timers.register(push, first_interval=0.4)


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
                and s is not None and s.show_disks)

    def _state(self, context):
        ob = context.active_object
        item = patches.item_at(ob, -1)
        p = patches.read(ob, item)
        st = p.axis_state()
        P = p.mesh.positions(st.faces, st.bary)
        N = p.mesh.normals(st.faces, st.bary)
        return ob, item, p, P, N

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
            ob = context.active_object
            from .patch_ops import edit
            try:
                edit(ob, -1, lambda p: p.rotate(delta * self._fine(context)))
                _push_undo_later("Rotate Patch")
            except Exception as e:       # shown in the status bar, never a traceback
                context.workspace.status_text_set(f"Rotate: {e}")
        self.rot.target_set_handler("offset", get=get, set=set_)
        self.bends = []

    def _fine(self, context):
        """Disk size -> rotation gearing: a larger disk gives a finer rotation."""
        return 1.0 / max(context.scene.contact_edit_ui.disk_size, 0.1)

    def refresh(self, context):
        try:
            ob, item, p, P, N = self._state(context)
        except Exception:          # a stale patch shows no disks (the panel says why)
            return
        size = context.scene.contact_edit_ui.disk_size
        h = p.mesh.mean_edge_length
        scale = max(8 * h, 0.004) * size
        self.rot.matrix_basis = _frame(ob, P[0], N[0], scale)
        self.rot.scale_basis = 1.0
        m = len(P)
        want = [] if m < 3 else sorted(set(np.linspace(1, m - 2, min(4, m - 2)).astype(int).tolist()))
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
            gz.matrix_basis = _frame(ob, P[k], N[k], 0.6 * scale)
            gz.scale_basis = 1.0

            def make(st=st):
                def get():
                    return st[0]

                def set_(value):
                    delta = value - st[0]
                    st[0] = value
                    from .patch_ops import edit
                    try:
                        edit(context.active_object, -1, lambda q: q.bend(st[1], delta * self._fine(context)))
                        _push_undo_later("Bend Patch")
                    except Exception as e:
                        context.workspace.status_text_set(f"Bend: {e}")
                return get, set_
            g, s = make()
            gz.target_set_handler("offset", get=g, set=s)


def register():
    if not bpy.app.background:
        bpy.utils.register_class(CONTACTEDIT_GGT_patch)


def unregister():
    if not bpy.app.background:
        bpy.utils.unregister_class(CONTACTEDIT_GGT_patch)
