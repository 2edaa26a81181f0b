# SPDX-License-Identifier: GPL-3.0-or-later
"""Interactive tools: plain state machines (tested without a window), the
screen-space ray cast that feeds them, and one helper for the multi-click
modal tools (new axis, transfer, apply preset).

Points are world space unless a method says otherwise; surface points are
(face, bary) on the object's *rest* mesh, picked on its posed surface.
"""
from dataclasses import dataclass

import numpy as np

from ..contact_edit.errors import ContactEditError


class StrokeState:
    """press -> move* -> release (or cancel); points closer than
    ``spacing`` to the last kept one are skipped.  A press without moves
    is a dab: one point."""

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
            self.press(co)
            return True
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
    """Drag a patch (an AEPatch, or a PatchGroup that moves as one) by its
    first axis point over the surface.

    Each ``move(face, bary)`` places a_1 under the mouse and keeps the patch's
    orientation *as the artist sees it*: a_1's direction, mapped to the posed
    surface (``posed``, a PosedSurface, or None for the rest mesh), is
    projected onto the tangent plane at the new point and mapped back to the
    rest mesh.  Along the mouse path that is parallel transport (projection
    is the surface's connection in the limit of short steps); across a gap —
    from one finger to the next — it keeps the patch's orientation relative
    to the finger instead of transporting it along a long geodesic through
    the palm.  Returns the preview (faces, bary) of every point; ``cancel``
    restores the original."""

    def __init__(self, core, posed=None):
        self.current = core
        self.posed = posed
        self._axis0 = core.axis
        self.moved = False

    def direction_at(self, face, bary=None):
        """a_1's direction re-expressed at rest-mesh ``face``, without its
        component along the smooth (vertex-interpolated) normal at ``bary``:
        a direction with a normal component would be projected differently
        into the two faces of an edge, so a point a hair off an edge would
        turn the patch noticeably on a coarse mesh."""
        ax = self.current.axis
        d = np.asarray(ax.start_dir, float)
        if self.posed is not None:
            d = self.posed.rest_direction(face, self.posed.pose_direction(ax.start_face, d))
        if bary is None:
            return d
        mesh = self.current.mesh
        n = mesh.normals(np.array([face]), np.asarray(bary, float)[None])[0]
        t = d - (d @ n) * n
        return t if np.linalg.norm(t) > 1e-6 * np.linalg.norm(d) else d

    def move(self, face, bary):
        face, bary = int(face), np.asarray(bary, float)
        try:
            self.current.place(face, bary, self.direction_at(face, bary))
        except ContactEditError:                   # the direction is along the normal there
            self.current.translate(face, bary)
        self.moved = True
        return self.current.reconstruct()

    def cancel(self):
        self.current.axis = self._axis0
        self.moved = False
        return self.current


class ClickState:
    """Collect ``n`` clicks on ``source`` (or, with ``other=True``, on any
    object but the source).  ``click(hit)`` returns (status, message) with
    status in 'miss' (nothing under the mouse), 'wrong' (the wrong object),
    'more' or 'done'; a message is what the status bar should say."""

    def __init__(self, n, source, other=False, what=None):
        self.n, self.source, self.other = int(n), source, bool(other)
        self.what = what or ("the object to transfer onto" if other else source)
        self.points = []
        self.target = None

    def click(self, hit):
        if hit is None:
            return "miss", f"Nothing under the mouse: click on {self.what}"
        name = hit.object.name
        if self.other and name == self.source:
            return "wrong", f"Click on {self.what}, not on {self.source}"
        if not self.other and name != self.source:
            return "wrong", f"Click on {self.source}"
        if self.other and self.target is not None and name != self.target:
            return "wrong", f"Click on {self.target} again for the direction"
        self.target = name
        self.points.append(tuple(float(x) for x in hit.world))
        if self.done:
            return "done", None
        return "more", None

    @property
    def done(self):
        return len(self.points) >= self.n


@dataclass
class Hit:
    """A ray hit: world point, the (original) object, and the evaluated
    polygon index + object-space location it was found at."""
    world: np.ndarray
    object: object
    polygon: int
    local: np.ndarray

    def surface_point(self, posed=None):
        """(face, bary) on the object's rest mesh (through the posed mesh)."""
        from .bridge.surfaces import PosedSurface
        posed = posed or PosedSurface(self.object)
        return posed.from_hit(self.polygon, self.local)


def view_under_mouse(area, event):
    """(region, its RegionView3D, mouse position in it) of the 3D View's main
    region under the mouse, or None when the mouse is elsewhere (e.g. over
    the sidebar the tool was started from: the invoking region is then not
    the one to cast rays in)."""
    if area is None:
        return None
    under = [r for r in area.regions if r.width > 1 and r.height > 1 and
             r.x <= event.mouse_x < r.x + r.width and r.y <= event.mouse_y < r.y + r.height]
    if any(r.type != "WINDOW" for r in under):      # the sidebar, toolbar and headers overlap it
        return None
    for r in under:
        return r, r.data, (event.mouse_x - r.x, event.mouse_y - r.y)
    return None


def mouse_ray(region, rv3d, xy):
    """World (origin, direction) of the view ray through region pixel ``xy``."""
    from bpy_extras import view3d_utils
    return (view3d_utils.region_2d_to_origin_3d(region, rv3d, xy),
            view3d_utils.region_2d_to_vector_3d(region, rv3d, xy))


def cast_on_object(obj, depsgraph, origin, direction):
    """A world ray on the evaluated ``obj``: (world point, world normal,
    evaluated polygon, object-space point) of the hit, or None."""
    M = obj.matrix_world
    Mi = M.inverted()
    hit, loc, nrm, index = obj.evaluated_get(depsgraph).ray_cast(Mi @ origin,
                                                                 (Mi.to_3x3() @ direction).normalized())
    if not hit:
        return None
    return (np.array(M @ loc), np.array((Mi.to_3x3().transposed() @ nrm).normalized()), int(index),
            np.array(loc))


def ray_cast(context, event, obj=None):
    """The Hit of the mouse ray on ``obj`` (evaluated, so posed and deformed
    meshes are hit where they are drawn), or on any visible mesh when
    ``obj`` is None; None when the ray hits nothing or the mouse is not over
    the 3D View's main region."""
    view = view_under_mouse(context.area, event)
    if view is None or view[1] is None:
        return None
    origin, direction = mouse_ray(*view)
    dg = context.evaluated_depsgraph_get()
    if obj is None:
        hit, loc, _n, index, ob, M = context.scene.ray_cast(dg, origin, direction)
        if not hit or ob is None or ob.type != "MESH":
            return None
        return Hit(np.array(loc), ob.original, int(index), np.array(M.inverted() @ loc))
    hit = cast_on_object(obj, dg, origin, direction)
    if hit is None:
        return None
    world, _normal, index, local = hit
    return Hit(world, obj, index, local)


def interactive(context):
    """True where modal tools can run (a window with a 3D View under the
    mouse); batch jobs and background runs execute directly."""
    import bpy
    return not bpy.app.background and context.area is not None and context.area.type == "VIEW_3D"


class ClickTool:
    """Mixin for operators placed by N clicks in the viewport: the subclass
    sets ``click_fields`` (world-point properties filled in click order),
    ``click_hint`` and ``click_other`` (True: the clicks go on another object
    than the source, which becomes ``self.target``).  Missed clicks say why in
    the status bar and keep the tool running; Esc / right-click cancel."""
    click_fields = ("start", "end")
    click_hint = ""
    click_other = False

    def invoke(self, context, event):
        if not interactive(context):
            return self.execute(context)
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            self.report({"WARNING"}, "Select the mesh with the patches first")
            return {"CANCELLED"}
        self.object = obj.name
        self._interactive = True                 # errors go to the status bar, not a popup
        self._clicks = ClickState(len(self.click_fields), obj.name, other=self.click_other)
        context.window_manager.modal_handler_add(self)
        context.workspace.status_text_set(self.click_hint + " · Esc cancel")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        import bpy
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            context.workspace.status_text_set(None)
            return {"CANCELLED"}
        if event.type == "LEFTMOUSE" and event.value == "PRESS":
            src = bpy.data.objects.get(self.object)
            status, message = self._clicks.click(ray_cast(context, event, None if self.click_other else src))
            if message:
                self.report({"WARNING"}, message)
                context.workspace.status_text_set(f"{message} · {self.click_hint} · Esc cancel")
            if status != "done":
                return {"RUNNING_MODAL"}
            for field, p in zip(self.click_fields, self._clicks.points):
                setattr(self, field, p)
            if self.click_other:
                self.target = self._clicks.target
            context.workspace.status_text_set(None)
            return self.execute(context)
        if event.type in {"MIDDLEMOUSE", "WHEELUPMOUSE", "WHEELDOWNMOUSE", "MOUSEMOVE", "TRACKPADPAN",
                          "TRACKPADZOOM"}:
            return {"PASS_THROUGH"}
        return {"RUNNING_MODAL"}
