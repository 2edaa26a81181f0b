# SPDX-License-Identifier: GPL-3.0-or-later
"""Viewport overlays: patch points per colour, axis polylines with the a_1
handle, pair lines, and the live stroke / drag preview.  GPU objects are
created lazily and never in background mode (DESIGN.md 6)."""
import json

import bpy
import numpy as np

from . import patches

_handle = None
_shaders = {}
_axis_cache = {}
_stroke = None
_preview = None


def set_stroke(points):
    global _stroke
    _stroke = None if points is None else np.asarray(points, float).reshape(-1, 3)


def set_preview(obj, local_points=None):
    global _preview
    _preview = None if obj is None else (obj.name, np.asarray(local_points, float))


def _shader(name):
    if name not in _shaders:
        import gpu
        _shaders[name] = gpu.shader.from_builtin(name)
    return _shaders[name]


def axis_points(obj, item):
    """Object-space positions of the walked axis (cached per axis state)."""
    key = (obj.name, item.uid, item.axis_json, item.fingerprint)
    hit = _axis_cache.get(key)
    if hit is None:
        try:
            p = patches.read(obj, item)
            f, b = p.axis_points()
            hit = p.mesh.positions(f, b)
        except Exception:                      # a stale patch draws no axis (the panel says why)
            hit = np.zeros((0, 3))
        if len(_axis_cache) > 256:
            _axis_cache.clear()
        _axis_cache[key] = hit
    return hit


def _world(obj, P):
    from .bridge import transform
    return transform(obj.matrix_world, P)


def overlay_geometry(context):
    """What the overlay draws, as plain arrays (testable without a GPU):
    [(kind, world points (n,3), rgba)] with kind in points/lines/strip/handle."""
    out = []
    for obj in context.visible_objects:
        if obj.type != "MESH" or not len(obj.contact_edit.patches):
            continue
        data = obj.contact_edit
        for i, item in enumerate(data.patches):
            if not item.visible:
                continue
            col = (*item.color, 1.0)
            P = _world(obj, patches.positions(item))
            out.append(("points", P, col))
            A = _world(obj, axis_points(obj, item))
            if len(A):
                active = i == data.active_index and obj == context.active_object
                out.append(("strip", A, (1, 1, 1, 1) if active else (*item.color, 0.8)))
                out.append(("handle", A[:1], (1.0, 0.9, 0.1, 1.0)))
            other = item.paired_object
            if other is not None and obj.name < other.name:       # each pair drawn once
                _, oit = patches.find(other, item.paired_uid)
                if oit is not None:
                    pi = patches.pair_indices(item)
                    ok = np.flatnonzero(pi >= 0)[::max(1, len(pi) // 60)]
                    Q = _world(other, patches.positions(oit))
                    if len(ok) and pi[ok].max() < len(Q):
                        seg = np.empty((2 * len(ok), 3))
                        seg[0::2], seg[1::2] = P[ok], Q[pi[ok]]
                        out.append(("lines", seg, (*item.color, 0.5)))
    if _stroke is not None and len(_stroke):
        out.append(("points", _stroke, (1, 1, 1, 1)))
    if _preview is not None and _preview[0] in bpy.data.objects:
        out.append(("points", _world(bpy.data.objects[_preview[0]], _preview[1]), (1, 1, 1, 0.9)))
    return out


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
        if kind in ("points", "handle"):
            sh = _shader("UNIFORM_COLOR")
            gpu.state.point_size_set(9.0 if kind == "handle" else 4.0)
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


def register():
    global _handle
    if bpy.app.background:
        return
    _handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_VIEW")


def unregister():
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, "WINDOW")
        _handle = None
    _shaders.clear()
    _axis_cache.clear()
