# SPDX-License-Identifier: GPL-3.0-or-later
"""Viewport overlays, drawn on the surface the artist sees (the posed,
evaluated mesh of a skinned hand): patch points per colour, axis polylines
with the a_1 handle, pair lines, the live stroke and drag previews, and the
Paint Contact brush circle.  GPU objects are created lazily and never in
background mode (``gpu`` raises there)."""
import bpy
import numpy as np

from ..animation.channels import drawn
from ..store import patches

PAINT_TOOL = "contact_edit.paint_tool"
MISSED_COLOR = (1.0, 0.55, 0.0, 1.0)     # points the pack could not embed (the panel counts them)
_handles = {}
_shaders = {}
_axis_cache = {}
_stroke = None
_preview = None


def set_stroke(points):
    global _stroke
    _stroke = None if points is None else np.asarray(points, float).reshape(-1, 3)


def set_preview(obj, faces=None, bary=None):
    """The drag preview: rest-mesh surface points of ``obj`` (None clears)."""
    global _preview
    _preview = None if obj is None else (obj.name, np.asarray(faces, np.int64), np.asarray(bary, float))


def clear_cache():
    _axis_cache.clear()


def _shader(name):
    if name not in _shaders:
        import gpu
        _shaders[name] = gpu.shader.from_builtin(name)
    return _shaders[name]


def axis_surface_points(obj, item):
    """(faces, bary) of the walked axis (cached per axis state); empty for a
    stale patch (the panel says why)."""
    key = (obj.name, item.uid, item.axis_json, item.fingerprint)
    hit = _axis_cache.get(key)
    if hit is None:
        try:
            hit = patches.read(obj, item).axis_points()
        except Exception:                      # never raise while drawing
            hit = (np.zeros(0, np.int64), np.zeros((0, 3)))
        if len(_axis_cache) > 256:
            _axis_cache.clear()
        _axis_cache[key] = hit
    return hit


def active_tool(context):
    try:
        tool = context.workspace.tools.from_space_view3d_mode(context.mode, create=False)
    except (AttributeError, TypeError, RuntimeError):
        return ""
    return tool.idname if tool is not None else ""


def overlay_geometry(context):
    """What the overlay draws, as plain arrays (testable without a GPU):
    [(kind, world points (n,3), rgba)] with kind in points/lines/strip/handle/
    missed (the points a pack could not embed, drawn larger in MISSED_COLOR)."""
    from ..bridge.surfaces import PosedSurface
    out, posed = [], {}

    def surf(ob):
        if ob.name not in posed:
            posed[ob.name] = PosedSurface(ob)
        return posed[ob.name]

    for obj in context.visible_objects:
        if obj.type != "MESH" or not len(obj.contact_edit.patches):
            continue
        data = obj.contact_edit
        try:
            S = surf(obj)
        except Exception:                      # a mesh the core refuses draws nothing
            continue
        for i, item in enumerate(data.patches):
            if not item.visible or not len(item.points):
                continue
            col = (*item.color, 1.0)
            d = drawn(obj, item)                 # an animated patch: its state at this frame
            P = S.world(*(d[:2] if d else patches.surface_points(obj, item)))
            out.append(("points", P, col))
            flagged = patches.missed(item)
            if flagged.any():
                out.append(("missed", P[flagged], MISSED_COLOR))
            A = S.world(*(d[2:] if d else axis_surface_points(obj, item)))
            if len(A):
                active = i == data.active_index and obj == context.active_object
                out.append(("strip", A, (1, 1, 1, 1) if active else (*item.color, 0.8)))
                out.append(("handle", A[:1], (1.0, 0.9, 0.1, 1.0)))
            other = item.paired_object
            if other is not None and obj.name < other.name:       # each pair drawn once
                _, oit = patches.find(other, item.paired_uid)
                if oit is not None and len(oit.points):
                    pi = patches.pair_indices(item)
                    ok = np.flatnonzero(pi >= 0)[::max(1, len(pi) // 60)]
                    od = drawn(other, oit)
                    Q = surf(other).world(*(od[:2] if od else patches.surface_points(other, oit)))
                    if len(ok) and pi[ok].max() < len(Q):
                        seg = np.empty((2 * len(ok), 3))
                        seg[0::2], seg[1::2] = P[ok], Q[pi[ok]]
                        out.append(("lines", seg, (*item.color, 0.5)))
    if _stroke is not None and len(_stroke):
        out.append(("points", _stroke, (1, 1, 1, 1)))
    if _preview is not None and _preview[0] in bpy.data.objects:
        ob = bpy.data.objects[_preview[0]]
        out.append(("points", surf(ob).world(_preview[1], _preview[2]), (1, 1, 1, 0.9)))
    return out


def brush_circle(context, region, rv3d, xy, n=48):
    """Region-pixel polyline of the Paint Contact brush under the mouse: a
    circle of the brush radius (world units) in the surface's tangent plane
    at the hit point; None when the mouse is not over the active mesh."""
    from bpy_extras import view3d_utils
    from ..modal import cast_on_object, mouse_ray
    obj = context.active_object
    if obj is None or obj.type != "MESH":
        return None
    hit = cast_on_object(obj, context.evaluated_depsgraph_get(), *mouse_ray(region, rv3d, xy))
    if hit is None:
        return None
    c, nz = hit[0], hit[1]
    t = np.cross(nz, [1.0, 0, 0] if abs(nz[0]) < 0.9 else [0, 1.0, 0])
    t /= np.linalg.norm(t)
    u = np.cross(nz, t)
    r = context.scene.contact_edit_ui.brush_radius
    ang = np.linspace(0, 2 * np.pi, n + 1)
    ring = c + r * (np.cos(ang)[:, None] * t + np.sin(ang)[:, None] * u)
    pts = [view3d_utils.location_3d_to_region_2d(region, rv3d, tuple(p)) for p in ring]
    if any(p is None for p in pts):
        return None
    return np.array([tuple(p) for p in pts], float)


def _draw():
    import gpu
    from gpu_extras.batch import batch_for_shader
    ctx = bpy.context
    try:
        geo = overlay_geometry(ctx)
    except Exception:
        return
    gpu.state.blend_set("ALPHA")
    gpu.state.depth_test_set("LESS_EQUAL")
    region = ctx.region
    for kind, P, col in geo:
        P = np.ascontiguousarray(P, np.float32)
        if kind in ("points", "handle", "missed"):
            sh = _shader("UNIFORM_COLOR")
            gpu.state.point_size_set({"handle": 9.0, "missed": 7.0}.get(kind, 4.0))
            batch = batch_for_shader(sh, "POINTS", {"pos": P})
        else:
            sh = _shader("POLYLINE_UNIFORM_COLOR")
            if kind == "strip":
                idx = np.repeat(np.arange(len(P)), 2)[1:-1].reshape(-1, 2)
                batch = batch_for_shader(sh, "LINES", {"pos": P}, indices=idx.tolist())
            else:
                batch = batch_for_shader(sh, "LINES", {"pos": P})
            sh.uniform_float("viewportSize", (region.width, region.height))
            sh.uniform_float("lineWidth", 2.5 if kind == "strip" else 1.0)
        sh.uniform_float("color", col)
        batch.draw(sh)
    gpu.state.point_size_set(1.0)
    gpu.state.depth_test_set("NONE")
    gpu.state.blend_set("NONE")


STATS = {"brush_draws": 0, "brush_radius_px": 0.0}       # read by the real-window test


def _draw_brush(*args):
    """Cursor callback of the 3D View: the brush circle while Paint Contact
    is the active tool (the mouse position is the callback's last argument)."""
    import gpu
    from gpu_extras.batch import batch_for_shader
    ctx = bpy.context
    if active_tool(ctx) != PAINT_TOOL or ctx.region is None or ctx.region_data is None:
        return
    x, y = args[-1]
    region = ctx.region
    try:
        ring = brush_circle(ctx, region, ctx.region_data, (x - region.x, y - region.y))
    except Exception:
        return
    if ring is None:
        return
    STATS["brush_draws"] += 1
    STATS["brush_radius_px"] = float(np.ptp(ring[:, 0]) / 2)
    sh = _shader("POLYLINE_UNIFORM_COLOR")
    idx = np.repeat(np.arange(len(ring)), 2)[1:-1].reshape(-1, 2)
    P = np.zeros((len(ring), 3), np.float32)
    P[:, :2] = ring + [region.x, region.y]              # a cursor callback draws in window pixels
    batch = batch_for_shader(sh, "LINES", {"pos": P}, indices=idx.tolist())
    sh.uniform_float("viewportSize", (ctx.window.width, ctx.window.height))
    sh.uniform_float("lineWidth", 1.5)
    sh.uniform_float("color", (1.0, 1.0, 1.0, 0.9))
    gpu.state.blend_set("ALPHA")
    batch.draw(sh)
    gpu.state.blend_set("NONE")


def register():
    if bpy.app.background:
        return
    _handles["view"] = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_VIEW")
    _handles["cursor"] = bpy.context.window_manager.draw_cursor_add(_draw_brush, (), "VIEW_3D", "WINDOW")


def unregister():
    h = _handles.pop("view", None)
    if h is not None:
        bpy.types.SpaceView3D.draw_handler_remove(h, "WINDOW")
    h = _handles.pop("cursor", None)
    if h is not None:
        bpy.context.window_manager.draw_cursor_remove(h)
    _shaders.clear()
    _axis_cache.clear()

