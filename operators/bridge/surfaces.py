# SPDX-License-Identifier: GPL-3.0-or-later
"""The surfaces the tools work on: an object's *rest* SurfaceMesh (where its
patches live, object space) and its *posed* surface (the evaluated mesh the
artist sees: a skinned hand after a solve, same vertices and triangles).

A point the artist picks on the posed surface maps back to the rest mesh
exactly through (face, barycentric) — never through the closest rest point
to the world position, which lands centimetres off on a curled finger.
Caches are keyed by mesh name + topology and dropped on geometry updates of
the mesh data, undo/redo and file loads (operators/__init__.py).
"""
import numpy as np

from ...contact_edit.errors import ContactEditError
from ...contact_edit.points import SurfacePoints
from .mesh import mean_scale, mesh_triangles, transform

_REST = {}          # (mesh name, n vertices, n polygons) -> (SurfaceMesh, triangle -> polygon)
# modifiers that move vertices (the posed surface follows them) ...
DEFORMING = {"ARMATURE", "CAST", "CLOTH", "CORRECTIVE_SMOOTH", "CURVE", "DISPLACE", "HOOK", "LAPLACIANDEFORM",
             "LAPLACIANSMOOTH", "LATTICE", "MESH_CACHE", "MESH_DEFORM", "MESH_SEQUENCE_CACHE", "SHRINKWRAP",
             "SIMPLE_DEFORM", "SMOOTH", "SOFT_BODY", "SURFACE_DEFORM", "WARP", "WAVE"}
# ... and those that keep the vertex set as it is
KEEP_VERTICES = DEFORMING | {"DATA_TRANSFER", "NORMAL_EDIT", "TRIANGULATE", "UV_PROJECT", "UV_WARP",
                             "VERTEX_WEIGHT_EDIT", "VERTEX_WEIGHT_MIX", "VERTEX_WEIGHT_PROXIMITY",
                             "WEIGHTED_NORMAL"}


def clear_cache(*_args):
    _REST.clear()


def _rest(obj):
    from ...contact_edit.mesh import SurfaceMesh
    if obj is None or obj.type != "MESH":
        raise ContactEditError(f"{getattr(obj, 'name', 'Nothing')} is not a mesh object")
    me = obj.data
    key = (me.name, len(me.vertices), len(me.polygons))
    hit = _REST.get(key)
    if hit is not None:
        return hit
    V, F, tri_poly = mesh_triangles(me)
    try:
        mesh = SurfaceMesh(V, F)
    except ContactEditError as e:
        raise ContactEditError(f"{obj.name}: {e}") from None
    mesh_data_updated(me.name)                    # an older topology of the same mesh
    _REST[key] = (mesh, tri_poly)
    return mesh, tri_poly


def surface(obj):
    """Object-space rest SurfaceMesh of a mesh object's data (cached)."""
    return _rest(obj)[0]


def mesh_data_updated(mesh_name):
    """Forget the rest surface of a mesh datablock (its geometry changed)."""
    for k in [k for k in _REST if k[0] == mesh_name]:
        del _REST[k]


def geometry_updated(depsgraph):
    """depsgraph_update_post: forget rest surfaces whose mesh *data* changed.
    A pose change re-evaluates the skinned object, not its mesh data, so the
    rest surface (and its potpourri3d solvers) survive posing."""
    import bpy
    for u in depsgraph.updates:
        idb = u.id.original
        if isinstance(idb, bpy.types.Mesh) and u.is_updated_geometry:
            mesh_data_updated(idb.name)
        elif isinstance(idb, bpy.types.Object) and idb.type == "MESH" and u.is_updated_geometry \
                and idb.mode == "EDIT":
            mesh_data_updated(idb.data.name)


# ---------------------------------------------------------------- the posed surface
def _barycentric(V, F, faces, P):
    """Barycentric coordinates of points P (k,3) projected into triangles
    F[faces] of vertex positions V, clipped into the simplex."""
    A, B, C = (V[F[faces, i]] for i in range(3))
    e0, e1, d = B - A, C - A, P - A
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    d20, d21 = (d * e0).sum(1), (d * e1).sum(1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) > 1e-300, den, 1e-300)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    b = np.stack([1 - v - w, v, w], axis=1)
    b = np.clip(b, 0.0, None)
    return b / b.sum(1, keepdims=True)


def blocking_modifiers(obj):
    """(deforming, vertex-changing) viewport modifier names of ``obj``: when
    both are present the posed surface cannot be followed (a Subdivision
    Surface on a skinned hand)."""
    mods = [m for m in obj.modifiers if m.show_viewport]
    changes = [m.name for m in mods if m.type not in KEEP_VERTICES]
    deform = [m.name for m in mods if m.type in DEFORMING] if changes else []
    return deform, changes


class PosedSurface:
    """The evaluated (posed, deformed) surface of a mesh object with the rest
    mesh's triangles: object-space positions ``V`` (n,3) and faces ``F``;
    ``exact`` is False when modifiers change the polygons (picking then maps
    by the closest posed point).  When they change the vertices, the rest
    positions stand in for an undeformed object (a Subdivision Surface on a
    mug); on a deformed one (a skinned hand) that is a ContactEditError
    naming the modifier, rather than tools that silently work at rest."""

    def __init__(self, obj, depsgraph=None):
        import bpy
        self.obj = obj
        self.rest, self.tri_poly = _rest(obj)
        self.F = self.rest.F
        dg = depsgraph or bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(dg)
        me = ev.data
        n = len(me.vertices)
        same_vertices = n == self.rest.n_vertices
        # polygon indices of ray hits map through the rest triangulation only
        # when no modifier (Triangulate...) changed the polygons
        self.exact = same_vertices and len(me.polygons) == len(obj.data.polygons)
        if same_vertices:
            co = np.empty(3 * n, np.float32)
            me.vertices.foreach_get("co", co)
            self.V = co.reshape(-1, 3).astype(float)
        else:
            deform, changes = blocking_modifiers(obj)
            if deform:
                raise ContactEditError(
                    f"{obj.name}: {', '.join(changes) or 'a modifier'} changes the mesh's vertices, so the "
                    f"tools cannot follow its {', '.join(deform)} deformation; disable it in the viewport "
                    "while editing contacts")
            self.V = self.rest.V                  # e.g. a Subdivision Surface on a static object
        self.matrix = np.array(obj.matrix_world)
        self.scale = mean_scale(self.matrix)

    # -- positions ---------------------------------------------------
    def positions(self, faces, bary):
        """Object-space posed positions of rest surface points."""
        return SurfacePoints(faces, bary).positions(self.V, self.F)

    def world(self, faces, bary):
        return transform(self.matrix, self.positions(faces, bary))

    def world_vertices(self):
        return transform(self.matrix, self.V)

    def face_normals(self, faces):
        faces = np.asarray(faces, np.int64)
        return SurfacePoints(faces, np.full((len(faces), 3), 1 / 3)).normals(self.V, self.F)

    def to_local(self, world_points):
        return transform(np.linalg.inv(self.matrix), np.asarray(world_points, float).reshape(-1, 3))

    # -- picking ---------------------------------------------------------
    def closest(self, world_points):
        """SurfacePoints (faces, bary) on the rest mesh under world points on
        the posed surface (closest posed point; exact for points on it)."""
        import igl
        P = self.to_local(world_points)
        _d, I, C = igl.point_mesh_squared_distance(P, self.V, self.F)
        faces = np.asarray(I, np.int64).ravel()
        return SurfacePoints(faces, _barycentric(self.V, self.F, faces, np.asarray(C, float).reshape(-1, 3)))

    def from_hit(self, polygon, local_point):
        """(face, bary) of a ray hit on the evaluated mesh: its polygon index
        and object-space location, mapped through that polygon's triangles."""
        if not self.exact:                           # map by the closest posed point instead
            f, b = self.closest(transform(self.matrix, np.asarray(local_point, float)[None]))
            return int(f[0]), b[0]
        cand = np.flatnonzero(self.tri_poly == int(polygon))     # the polygon's triangles
        if not len(cand):
            raise ContactEditError(f"{self.obj.name}: the picked face is not on the mesh")
        P = np.repeat(np.asarray(local_point, float)[None], len(cand), axis=0)
        B = _barycentric(self.V, self.F, cand, P)
        err = np.linalg.norm(self.positions(cand, B) - P, axis=1)
        j = int(np.argmin(err))
        return int(cand[j]), B[j]

    # -- directions -----------------------------------------------------------
    def _frames(self, V, faces):
        T = V[self.F[np.asarray(faces, np.int64)]]
        e0, e1 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
        n = np.cross(e0, e1)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        return np.stack([e0, e1, n], axis=2)            # (k, 3, 3): columns

    def deformation(self, faces):
        """(k,3,3) maps of rest tangent vectors to posed ones, per face (the
        triangle's deformation gradient, normal to normal)."""
        R, P = self._frames(self.rest.V, faces), self._frames(self.V, faces)
        return P @ np.linalg.inv(R)

    def pose_direction(self, face, vec):
        """A rest-space tangent vector at ``face`` as the artist sees it."""
        return self.deformation([face])[0] @ np.asarray(vec, float)

    def rest_direction(self, face, vec):
        """A posed-space vector expressed in the rest frame of ``face``."""
        return np.linalg.solve(self.deformation([face])[0], np.asarray(vec, float))
