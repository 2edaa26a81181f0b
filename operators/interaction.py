# SPDX-License-Identifier: GPL-3.0-or-later
"""Interactive state machines (plain Python, tested without a window) and
the screen-space ray cast the modal operators feed them with.

``StrokeState`` resamples a paint stroke in 3D by a step, ``DragState``
moves a copy of a patch and can restore it, ``ClickState`` collects N
clicks.  Points are world space unless a method says otherwise.
"""
import numpy as np


class StrokeState:
    """press -> move* -> release (or cancel); points closer than
    ``spacing`` to the last kept one are skipped."""

    def __init__(self, spacing):
        self.spacing = float(spacing)
        self.points = []
        self.active = False
        self.cancelled = False

    def press(self, co):
        self.points = [np.asarray(co, float)]
        self.active = True

    def move(self, co):
        if not self.active:
            return False
        co = np.asarray(co, float)
        if np.linalg.norm(co - self.points[-1]) >= self.spacing:
            self.points.append(co)
            return True
        return False

    def release(self):
        self.active = False
        return list(self.points)

    def cancel(self):
        self.active = False
        self.cancelled = True
        self.points = []


class DragState:
    """Drag a patch: ``move(local point)`` parallel-transports the patch from
    where it is to the point under the mouse — a translation along the mouse
    path (thesis 4.1.1), each step short and cheap — and returns the preview
    positions (object space); ``cancel`` restores the original."""

    def __init__(self, patch):
        self.original = patch.copy()
        self.current = patch.copy()
        self.moved = False

    def move(self, local_point):
        mesh = self.original.mesh
        f, b = mesh.closest_points([local_point])
        p = self.current.copy()
        p.translate(int(f[0]), b[0])
        self.current = p
        self.moved = True
        return mesh.positions(*p.reconstruct())

    def cancel(self):
        self.current = self.original.copy()
        self.moved = False
        return self.current


class ClickState:
    """Collect ``n`` clicks (start point, direction...)."""

    def __init__(self, n):
        self.n = int(n)
        self.points = []

    def click(self, co):
        if len(self.points) < self.n:
            self.points.append(tuple(float(x) for x in co))
        return self.done

    @property
    def done(self):
        return len(self.points) >= self.n


def ray_cast(context, event, obj=None, with_object=False):
    """World-space hit of the mouse ray on ``obj`` (evaluated, so posed and
    deformed meshes are hit where they are drawn), or on any visible mesh
    when ``obj`` is None.  Returns the point (or (point, object))."""
    from bpy_extras import view3d_utils
    region, rv3d = context.region, context.region_data
    xy = (event.mouse_region_x, event.mouse_region_y)
    origin = view3d_utils.region_2d_to_origin_3d(region, rv3d, xy)
    direction = view3d_utils.region_2d_to_vector_3d(region, rv3d, xy)
    dg = context.evaluated_depsgraph_get()
    if obj is None:
        hit, loc, _n, _i, ob, _m = context.scene.ray_cast(dg, origin, direction)
        if not hit:
            return (None, None) if with_object else None
        return (np.array(loc), ob.original) if with_object else np.array(loc)
    M = obj.matrix_world
    Mi = M.inverted()
    ev = obj.evaluated_get(dg)
    o = Mi @ origin
    d = (Mi.to_3x3() @ direction).normalized()
    hit, loc, _n, _i = ev.ray_cast(o, d)
    if not hit:
        return (None, None) if with_object else None
    w = np.array(M @ loc)
    return (w, obj) if with_object else w
