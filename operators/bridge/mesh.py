# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender meshes <-> numpy: arrays of mesh datablocks (local or world
space, rest or evaluated), new meshes from arrays, and the core's
SurfaceMesh of an object.  Mesh arrays are in the object's local space
unless a function says world."""
import numpy as np

from ...contact_edit.errors import ContactEditError

def mean_scale(M):
    """The mean scale of a 4x4 (or 3x3) matrix: object-space lengths x this
    = world lengths (exact for uniform scale)."""
    return float(np.cbrt(abs(np.linalg.det(np.asarray(M, float)[:3, :3])))) or 1.0


def transform(M, P):
    """Points (3,) or (n, 3) mapped by the 4x4 affine matrix M."""
    M = np.asarray(M, float)
    return np.asarray(P, float) @ M[:3, :3].T + M[:3, 3]


def mesh_from_arrays(bpy, name, V, F, smooth=True):
    """New mesh datablock from (V, 3) float and (F, 3) int arrays (bulk
    foreach_set, no Python loops)."""
    V = np.ascontiguousarray(V, np.float32)
    F = np.ascontiguousarray(F, np.int32)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(V))
    me.vertices.foreach_set("co", V.ravel())
    me.loops.add(3 * len(F))
    me.loops.foreach_set("vertex_index", F.ravel())
    me.polygons.add(len(F))
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(F), 3, dtype=np.int32))
    me.update()
    me.validate()
    if smooth:
        me.polygons.foreach_set("use_smooth", np.ones(len(F), bool))
    return me


def polygon_corners(me):
    """(corners, sizes): every polygon's vertex indices concatenated in
    polygon order, and the polygons' corner counts (bulk foreach_get)."""
    n_loops, n_polys = len(me.loops), len(me.polygons)
    vi = np.empty(n_loops, np.int32)
    me.loops.foreach_get("vertex_index", vi)
    start = np.empty(n_polys, np.int32)
    sizes = np.empty(n_polys, np.int32)
    me.polygons.foreach_get("loop_start", start)
    me.polygons.foreach_get("loop_total", sizes)
    sizes = sizes.astype(np.int64)
    offs = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    loop = np.repeat(start.astype(np.int64) - offs, sizes) + np.arange(int(sizes.sum()))
    return vi[loop].astype(np.int64), sizes


def mesh_triangles(me):
    """(V, F, tri_poly) of a mesh datablock (local space): float64 (n,3),
    int64 (T,3) triangles and each triangle's polygon index.  Triangles are
    kept as they are; quads and n-gons are split by the core's
    ``contact_edit.triangulate`` (never a degenerate triangle on collinear
    corners, unlike Blender's loop triangles), k-2 triangles per k-gon in
    polygon order (the numbering of ``loop_triangles[i].polygon_index``)."""
    from ...contact_edit.triangulate import triangulate
    n = len(me.vertices)
    V = np.empty(3 * n, np.float32)
    me.vertices.foreach_get("co", V)
    V = V.reshape(-1, 3).astype(float)
    sizes = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_total", sizes)
    if len(sizes) and (sizes == 3).all():
        F = np.empty(3 * len(sizes), np.int32)
        me.polygons.foreach_get("vertices", F)
        return V, F.reshape(-1, 3).astype(np.int64), np.arange(len(sizes), dtype=np.int64)
    corners, sizes = polygon_corners(me)
    F, tri_poly = triangulate(V, corners, sizes)
    return V, F, tri_poly


def mesh_arrays(me):
    """(V, F) float64 / int64 of a mesh datablock (local space), polygons
    triangulated as in :func:`mesh_triangles`."""
    V, F, _ = mesh_triangles(me)
    return V, F


def triangle_polygons(me):
    """Polygon index of each triangle of :func:`mesh_arrays` (T,) int64."""
    sizes = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_total", sizes)
    return np.repeat(np.arange(len(sizes), dtype=np.int64), sizes - 2)


def evaluated_arrays(obj, depsgraph):
    """(V, F, M): the evaluated mesh's object-space vertices and triangles
    and its world matrix."""
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        V, F = mesh_arrays(me)
    finally:
        ev.to_mesh_clear()
    return V, F, np.array(ev.matrix_world)


def world_arrays(obj, evaluated=False, depsgraph=None):
    """(V, F) of a mesh object in world space; ``evaluated`` uses the
    evaluated (posed, deformed) mesh."""
    import bpy
    if obj is None or obj.type != "MESH":
        raise ContactEditError(f"{getattr(obj, 'name', 'Nothing')} is not a mesh object")
    if evaluated:
        V, F, M = evaluated_arrays(obj, depsgraph or bpy.context.evaluated_depsgraph_get())
    else:
        V, F = mesh_arrays(obj.data)
        M = np.array(obj.matrix_world)
    return transform(M, V), F


def surface_mesh(obj, rest=True):
    """The core's SurfaceMesh of a mesh object in world space: its own data
    (``rest``, undeformed; what patches on a skinned hand live on) or the
    evaluated mesh."""
    from ...contact_edit.mesh import SurfaceMesh
    V, F = world_arrays(obj, evaluated=not rest)
    try:
        return SurfaceMesh(V, F)
    except ContactEditError as e:
        raise ContactEditError(f"{obj.name}: {e}") from None
