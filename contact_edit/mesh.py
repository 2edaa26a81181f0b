# SPDX-License-Identifier: GPL-3.0-or-later
"""SurfaceMesh: a validated triangle mesh with lazily built caches.

Units are the mesh's own (Blender: scene units, metres by default); every
position and length in the core is in those units.  Surface points are
``faces (k,) int64`` + ``bary (k,3) float64``; tangent directions at a surface
point are unit 3D vectors in the plane of that face.
"""
import hashlib

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import args
from .errors import ContactEditError
from .validation import as_arrays, check_mesh


def _normalize(x, axis=-1):
    n = np.linalg.norm(x, axis=axis, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


class SurfaceMesh:
    """A manifold, consistently oriented triangle mesh (several components allowed).

    ``SurfaceMesh(V, F)`` raises :class:`ContactEditError` naming the first problem
    (out-of-range or repeated index, a vertex too far away, zero-length edge,
    degenerate or sliver face (quality below ``validation.MIN_FACE_QUALITY``),
    duplicate face, non-manifold edge or vertex, inconsistent orientation).
    :meth:`repaired` fixes all of these.  The arrays are
    copied and frozen; nothing invalid ever reaches potpourri3d.
    """

    def __init__(self, V, F):
        V, F = as_arrays(V, F)
        self.opp = check_mesh(V, F)
        self.V = V.copy()
        self.F = F.copy()
        self.V.flags.writeable = False
        self.F.flags.writeable = False
        self.opp.flags.writeable = False
        self._cache = {}

    # ------------------------------------------------------------ construction
    @classmethod
    def from_soup(cls, V, F, tol=0.0):
        """Weld vertices closer than ``tol`` (0 = identical positions; mesh
        units) and drop unreferenced ones, then validate.  Faces the weld
        collapses (a repeated vertex) and faces it makes duplicates of
        earlier ones are dropped; the other faces keep their order, so face
        indices and barycentric coordinates stay valid up to the dropped
        faces (``mesh.face_map``: output face -> input face).  Returns
        ``(mesh, vertex_map)`` with ``vertex_map[i]`` the new index of input
        vertex i (-1 if dropped).  For everything else (slivers,
        non-manifold parts, orientation, components) use :meth:`repaired`."""
        from .repair import weld
        V, F = as_arrays(V, F)
        if not np.isfinite(float(tol)) or tol < 0:
            raise ContactEditError(f"tol must be a finite number >= 0, got {tol!r}")
        inv = weld(V, tol)
        F2 = inv[F]
        ok = (F2[:, 0] != F2[:, 1]) & (F2[:, 1] != F2[:, 2]) & (F2[:, 2] != F2[:, 0])
        srt = np.sort(F2, axis=1)
        _, first_face = np.unique(srt, axis=0, return_index=True)
        uniq = np.zeros(len(F2), bool)
        uniq[first_face] = True
        keep = np.flatnonzero(ok & uniq)
        if not len(keep):
            raise ContactEditError(f"Welding at tol={tol:g} collapses every face of the mesh")
        F2 = F2[keep]
        used = np.zeros(int(inv.max()) + 1, bool)
        used[F2.reshape(-1)] = True
        remap = np.cumsum(used) - 1
        vmap = np.where(used[inv], remap[inv], -1)
        first = np.zeros(len(used), np.int64)
        first[inv[::-1]] = np.arange(len(inv))[::-1]      # first input vertex of each weld class
        mesh = cls(V[first][used], remap[F2])
        mesh.face_map = keep
        return mesh, vmap

    @classmethod
    def repaired(cls, V, F, tol=None, keep="largest"):
        """A valid SurfaceMesh made from a broken one (the input arrays are
        never modified).  See :func:`contact_edit.repair.repair` for the
        steps, ``tol`` (weld distance in mesh units; None: 1e-6 of the
        bounding-box diagonal) and ``keep`` ("largest" component or "all").

        The mesh carries ``repair_report`` (list of dicts: kind, count,
        first, message), ``vertex_map`` (input vertex -> output vertex or
        -1), ``vertex_source`` (output vertex -> input vertex) and
        ``face_map`` (output face -> input face)."""
        from .repair import repair
        r = repair(V, F, tol=tol, keep=keep)
        mesh = cls(r.V, r.F)
        mesh.repair_report = r.report
        mesh.vertex_map = r.vertex_map
        mesh.vertex_source = r.vertex_source
        mesh.face_map = r.face_map
        return mesh

    # ------------------------------------------------------------ basic data
    @property
    def n_vertices(self):
        return len(self.V)

    @property
    def n_faces(self):
        return len(self.F)

    @property
    def fingerprint(self):
        """Topology identity: vertex/face counts + hash of F (positions may change)."""
        fp = self._cache.get("fingerprint")
        if fp is None:
            h = hashlib.sha1(np.ascontiguousarray(self.F, dtype="<i8").tobytes()).hexdigest()[:16]
            fp = f"v{self.n_vertices}-f{self.n_faces}-{h}"
            self._cache["fingerprint"] = fp
        return fp

    def _lazy(self, name, build):
        val = self._cache.get(name)
        if val is None:
            val = build()
            self._cache[name] = val
        return val

    @property
    def face_normals(self):
        def build():
            e1 = self.V[self.F[:, 1]] - self.V[self.F[:, 0]]
            e2 = self.V[self.F[:, 2]] - self.V[self.F[:, 0]]
            return _normalize(np.cross(e1, e2))
        return self._lazy("face_normals", build)

    @property
    def face_frames(self):
        """(X, Y, N) per face: X = unit(V[F1]-V[F0]), Y = N x X.  Angles of
        persisted tangent directions are measured from X toward Y."""
        def build():
            X = _normalize(self.V[self.F[:, 1]] - self.V[self.F[:, 0]])
            N = self.face_normals
            return X, np.cross(N, X), N
        return self._lazy("face_frames", build)

    @property
    def bary_matrices(self):
        """(m,2,3) rows that map x - V[F0] to barycentric (b1, b2) in-plane
        (x projected orthogonally into the face's plane).

        Cross-product form, b1 = (e2 x n).d / |n|^2, b2 = (n x e1).d / |n|^2
        with n = e1 x e2: its error grows as 1/quality, not 1/quality^2 as
        the inverse Gram matrix did, and it never raises (the validator
        refuses faces below ``validation.MIN_FACE_QUALITY``)."""
        def build():
            e1 = self.V[self.F[:, 1]] - self.V[self.F[:, 0]]
            e2 = self.V[self.F[:, 2]] - self.V[self.F[:, 0]]
            n = np.cross(e1, e2)
            nn = np.einsum("ij,ij->i", n, n)[:, None]
            nn = np.where(nn > 0, nn, np.inf)
            return np.stack([np.cross(e2, n) / nn, np.cross(n, e1) / nn], axis=1)
        return self._lazy("bary_matrices", build)

    @property
    def face_neighbors(self):
        """(m,3): face across edge c (F[f,c] -> F[f,c+1]) or -1 at a boundary."""
        def build():
            nb = np.where(self.opp >= 0, self.opp // 3, -1)
            return nb.reshape(-1, 3)
        return self._lazy("face_neighbors", build)

    @property
    def vertex_normals(self):
        def build():
            V, F = self.V, self.F
            N = np.zeros_like(V)
            for c in range(3):
                a = V[F[:, (c + 1) % 3]] - V[F[:, c]]
                b = V[F[:, (c + 2) % 3]] - V[F[:, c]]
                ang = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
                np.add.at(N, F[:, c], self.face_normals * ang[:, None])
            return _normalize(N)
        return self._lazy("vertex_normals", build)

    @property
    def mean_edge_length(self):
        """Mean length of the mesh's (undirected) edges, h, in mesh units."""
        def build():
            e = self.V[self.F[:, [1, 2, 0]]] - self.V[self.F]
            return float(np.linalg.norm(e, axis=2).mean())
        return self._lazy("mean_edge_length", build)

    @property
    def total_edge_length(self):
        """Sum of the lengths of the mesh's undirected edges (mesh units)."""
        def build():
            e = np.linalg.norm(self.V[self.F[:, [1, 2, 0]]] - self.V[self.F], axis=2).reshape(-1)
            h = np.arange(len(e))
            return float(e[(self.opp < 0) | (h < self.opp)].sum())
        return self._lazy("total_edge_length", build)

    @property
    def components(self):
        """Per-face connected component label (faces sharing an edge)."""
        def build():
            h = np.flatnonzero(self.opp >= 0)
            m = self.n_faces
            g = coo_matrix((np.ones(len(h)), (h // 3, self.opp[h] // 3)), shape=(m, m))
            return connected_components(g, directed=False)[1]
        return self._lazy("components", build)

    @property
    def edge_graph(self):
        """Sparse symmetric vertex graph weighted by edge length (for Dijkstra)."""
        def build():
            src, dst = self.F.reshape(-1), self.F[:, [1, 2, 0]].reshape(-1)
            w = np.linalg.norm(self.V[src] - self.V[dst], axis=1)
            n = self.n_vertices
            g = coo_matrix((w, (src, dst)), shape=(n, n)).tocsr()
            return g.maximum(g.T).tocsr()
        return self._lazy("edge_graph", build)

    @property
    def vertex_faces(self):
        """CSR-style (offsets, faces) of the faces incident to each vertex."""
        def build():
            flat = self.F.reshape(-1)
            order = np.argsort(flat, kind="stable")
            offs = np.zeros(self.n_vertices + 1, np.int64)
            np.cumsum(np.bincount(flat, minlength=self.n_vertices), out=offs[1:])
            return offs, order // 3
        return self._lazy("vertex_faces", build)

    # ------------------------------------------------------------ libraries
    @property
    def aabb(self):
        def build():
            import igl
            tree = igl.AABB()
            tree.init(self.V, self.F)
            return tree
        return self._lazy("aabb", build)

    @property
    def tracer(self):
        """potpourri3d GeodesicTracer on a compacted copy (unreferenced vertices
        dropped; face order unchanged)."""
        def build():
            import potpourri3d as pp3d
            used = np.zeros(self.n_vertices, bool)
            used[self.F.reshape(-1)] = True
            remap = np.cumsum(used) - 1
            return pp3d.GeodesicTracer(np.ascontiguousarray(self.V[used]),
                                       np.ascontiguousarray(remap[self.F]))
        return self._lazy("tracer", build)

    # ------------------------------------------------------------ surface points
    def check_points(self, faces, bary):
        """Validate surface points; return (faces int64 (k,), bary float64 (k,3)).

        Face indices must be integral (0.7 is refused, not truncated), not
        bools, in 0..n_faces-1 (-1 is refused, not wrapped): args.indices."""
        faces = args.indices("Surface point faces", np.atleast_1d(faces), self.n_faces,
                             f"mesh faces (the mesh has {self.n_faces})").reshape(-1)
        bary = np.atleast_2d(np.asarray(bary, dtype=np.float64))
        if bary.shape != (len(faces), 3):
            raise ContactEditError(
                f"Barycentric coordinates must have shape ({len(faces)}, 3), got {bary.shape}")
        if not np.isfinite(bary).all():
            raise ContactEditError("Barycentric coordinates contain NaN or inf")
        if len(bary) and (bary.min() < -1e-6 or np.abs(bary.sum(axis=1) - 1).max() > 1e-6):
            raise ContactEditError("Barycentric coordinates must be >= 0 and sum to 1")
        bary = np.clip(bary, 0.0, None)
        return faces, bary / bary.sum(axis=1, keepdims=True)

    def positions(self, faces, bary):
        """World positions (k,3) of surface points."""
        faces = np.asarray(faces, np.int64)
        return np.einsum("ki,kij->kj", np.asarray(bary, float), self.V[self.F[faces]])

    def normals(self, faces, bary):
        """Unit normals (k,3): barycentric blend of angle-weighted vertex normals."""
        faces = np.asarray(faces, np.int64)
        n = np.einsum("ki,kij->kj", np.asarray(bary, float), self.vertex_normals[self.F[faces]])
        return _normalize(n)

    def barycentric(self, faces, xyz):
        """Barycentric coordinates of points (projected into the plane of each face)."""
        faces = np.asarray(faces, np.int64)
        d = np.asarray(xyz, float) - self.V[self.F[faces, 0]]
        b12 = np.einsum("kij,kj->ki", self.bary_matrices[faces], d)
        return np.column_stack([1.0 - b12.sum(axis=1), b12])

    def closest_points(self, xyz):
        """Closest surface points to world positions: (faces, bary)."""
        xyz = np.atleast_2d(np.asarray(xyz, dtype=np.float64))
        if xyz.shape[1] != 3 or not np.isfinite(xyz).all():
            raise ContactEditError("Points must be finite and of shape (k, 3)")
        _, faces, C = self.aabb.squared_distance(self.V, self.F, xyz)
        faces = faces.astype(np.int64)
        bary = np.clip(self.barycentric(faces, C), 0.0, None)
        return faces, bary / bary.sum(axis=1, keepdims=True)

    def vertex_points(self, vertices):
        """Surface points (faces, one-hot bary) exactly at the given vertices."""
        vertices = np.asarray(vertices, np.int64).reshape(-1)
        if len(vertices) and (vertices.min() < 0 or vertices.max() >= self.n_vertices):
            raise ContactEditError("Vertex index out of range")
        offs, vf = self.vertex_faces
        f = vf[offs[vertices]]
        corner = np.argmax(self.F[f] == vertices[:, None], axis=1)
        bary = np.zeros((len(vertices), 3))
        bary[np.arange(len(vertices)), corner] = 1.0
        return f, bary

    def nearest_vertices(self, faces, bary):
        """Index of the face corner with the largest barycentric weight."""
        faces = np.asarray(faces, np.int64)
        return self.F[faces, np.argmax(bary, axis=1)]

    def __repr__(self):
        return f"SurfaceMesh({self.n_vertices} vertices, {self.n_faces} faces)"
