# SPDX-License-Identifier: GPL-3.0-or-later
"""Local submeshes: run potpourri3d's factorizing solvers on a region only.

AffineLocal VHM factors a 3n x 3n system (55 s at 200k faces), so logmaps,
heat distances and flip geodesics are computed on the faces within an
edge-graph distance of some seed vertices.  The region is cleaned so it is a
valid manifold on its own (pinched vertices get their whole one-ring) and
restricted to the seeds' connected component.
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from .errors import ContactEditError


class LocalSurface:
    """Faces of ``mesh`` within edge-graph distance ``radius`` of ``seeds``.

    ``faces``/``vertices`` are global indices; ``V``, ``F`` the compact submesh;
    ``local_vertex[v_global]`` the local index (-1 outside).
    """

    def __init__(self, mesh, seeds, radius):
        self.mesh = mesh
        seeds = np.unique(np.asarray(seeds, np.int64))
        dist = dijkstra(mesh.edge_graph, directed=False, indices=seeds, min_only=True,
                        limit=float(radius))
        inside = np.isfinite(dist)
        sel = inside[mesh.F].any(axis=1)
        opp = mesh.opp
        for _ in range(20):       # grow until no vertex is pinched
            h = np.flatnonzero(np.repeat(sel, 3))
            o = opp[h]
            border = (o < 0) | ~sel[np.maximum(o, 0) // 3]
            cnt = np.bincount(mesh.F.reshape(-1)[h[border]], minlength=mesh.n_vertices)
            pinched = np.flatnonzero(cnt > 1)
            if not len(pinched):
                break
            offs, vf = mesh.vertex_faces
            add = np.concatenate([vf[offs[v]:offs[v + 1]] for v in pinched])
            if sel[add].all():
                break
            sel[add] = True
        faces = np.flatnonzero(sel)
        # keep the components that contain a seed
        pos = np.full(mesh.n_faces, -1, np.int64)
        pos[faces] = np.arange(len(faces))
        hh = (3 * faces[:, None] + np.arange(3)).reshape(-1)
        oo = opp[hh]
        keep = (oo >= 0) & sel[np.maximum(oo, 0) // 3]
        a, b = pos[hh[keep] // 3], pos[oo[keep] // 3]
        g = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(faces), len(faces)))
        _, lab = connected_components(g, directed=False)
        seed_faces = np.isin(mesh.F[faces], seeds).any(axis=1)
        good = np.isin(lab, np.unique(lab[seed_faces]))
        self.faces = faces[good]
        self.vertices = np.unique(mesh.F[self.faces])
        self.local_vertex = np.full(mesh.n_vertices, -1, np.int64)
        self.local_vertex[self.vertices] = np.arange(len(self.vertices))
        self.local_face = np.full(mesh.n_faces, -1, np.int64)
        self.local_face[self.faces] = np.arange(len(self.faces))
        self.V = np.ascontiguousarray(mesh.V[self.vertices])
        self.F = np.ascontiguousarray(self.local_vertex[mesh.F[self.faces]])
        self._vhm = self._heat = self._flip = self._frames = None

    def vertex_points(self):
        """Surface points (global faces inside the region, one-hot bary) of
        every local vertex, in local-vertex order."""
        n = len(self.vertices)
        lf = np.empty(n, np.int64)
        corner = np.empty(n, np.int64)
        lf[self.F.reshape(-1)] = np.repeat(np.arange(len(self.F)), 3)
        corner[self.F.reshape(-1)] = np.tile(np.arange(3), len(self.F))
        bary = np.zeros((n, 3))
        bary[np.arange(n), corner] = 1.0
        return self.faces[lf], bary

    def contains_faces(self, faces):
        return self.local_face[np.asarray(faces, np.int64)] >= 0

    @property
    def vhm(self):
        if self._vhm is None:
            import potpourri3d as pp3d
            self._vhm = pp3d.MeshVectorHeatSolver(self.V, self.F)
        return self._vhm

    @property
    def heat(self):
        if self._heat is None:
            import potpourri3d as pp3d
            self._heat = pp3d.MeshHeatMethodDistanceSolver(self.V, self.F)
        return self._heat

    @property
    def flip(self):
        if self._flip is None:
            import potpourri3d as pp3d
            self._flip = pp3d.EdgeFlipGeodesicSolver(self.V, self.F)
        return self._flip

    @property
    def frames(self):
        """Per local vertex (X, Y, N) of the VHM tangent spaces."""
        if self._frames is None:
            self._frames = self.vhm.get_tangent_frames()
        return self._frames

    def _local(self, v):
        lv = self.local_vertex[np.asarray(v, np.int64)]
        if np.any(lv < 0):
            raise ContactEditError("Internal: vertex outside the local region")
        return lv

    def distance(self, v):
        """Heat-method geodesic distance from global vertex v, per local vertex."""
        return self.heat.compute_distance(int(self._local(v)))

    def log_map(self, v):
        """AffineLocal VHM logmap from global vertex v as 3D tangent vectors at v
        (x X_v + y Y_v), per local vertex: (n_local, 3)."""
        lv = int(self._local(v))
        L = self.vhm.compute_log_map(lv, strategy="AffineLocal")
        X, Y, _ = self.frames
        return L[:, :1] * X[lv] + L[:, 1:2] * Y[lv]

    def flip_path(self, va, vb):
        """Vertex-to-vertex geodesic polyline (3D points) by edge flips."""
        return self.flip.find_geodesic_path(int(self._local(va)), int(self._local(vb)))

    def interpolate(self, values, faces, bary):
        """Barycentric interpolation of per-local-vertex values at global surface points."""
        lf = self.local_face[np.asarray(faces, np.int64)]
        if np.any(lf < 0):
            raise ContactEditError("Internal: surface point outside the local region")
        vals = values[self.F[lf]]                     # (k,3,...) 
        return np.einsum("ki,ki...->k...", bary, vals)

    # ------------------------------------------------------------ exact shortest paths
    def point_path(self, a, b):
        """Locally shortest geodesic between two surface points a, b = (global
        face, bary) of the region: both are inserted as vertices of a copy of
        the submesh (vertex: itself; edge point: edge split; face point: 1-to-3
        split) and joined by an edge-flip geodesic (potpourri3d, exact on the
        polyhedral surface).  Returns (points (p,3), at, vertices): the
        polyline, and the polyline indices and global mesh vertices of the
        interior points that are mesh vertices (where a shortest geodesic may
        bend: saddle or boundary vertices), in path order."""
        V, F = [self.V.copy()], self.F.copy()
        orig = self.faces.copy()                  # global face of every (split) local face
        n0 = len(self.V)
        nv = [n0]
        ends = []
        for f, bary in (a, b):
            F, orig, vid = _insert(self.mesh, V, nv, F, orig, int(f), np.asarray(bary, float))
            ends.append(vid)
        if ends[0] == ends[1]:
            raise ContactEditError("The two points coincide: pick two different points")
        import potpourri3d as pp3d
        VV = np.vstack(V)
        poly = np.asarray(pp3d.EdgeFlipGeodesicSolver(VV, F).find_geodesic_path(ends[0], ends[1]))
        if len(poly) < 2 or not np.isfinite(poly).all():
            raise ContactEditError("Internal: the edge-flip geodesic failed")
        from scipy.spatial import cKDTree
        h = self.mesh.mean_edge_length
        dist, idx = cKDTree(self.V).query(poly[1:-1])
        on = np.flatnonzero(dist <= 1e-7 * h)
        return poly, on + 1, self.vertices[idx[on]]


def _insert(mesh, V, nv, F, orig, face, bary, eps=1e-7):
    """Insert surface point (global face, bary) as a vertex of the local mesh
    (V: list of vertex blocks, nv: [vertex count], F local faces, orig their
    global faces).  Returns (F, orig, vertex id)."""
    P = mesh.positions([face], bary[None])[0]
    cand = np.flatnonzero(orig == face)
    if not len(cand):
        raise ContactEditError("Internal: surface point outside the local region")
    VV = np.vstack(V)
    best, best_b = -1, None
    for c in cand:                        # the sub-face holding P (a few at most)
        T = VV[F[c]]
        M = np.column_stack([T[1] - T[0], T[2] - T[0]])
        x, *_ = np.linalg.lstsq(M, P - T[0], rcond=None)
        bb = np.array([1 - x.sum(), x[0], x[1]])
        if best < 0 or bb.min() > best_b.min():
            best, best_b = c, bb
    z = best_b < eps
    tri = F[best].copy()
    if z.sum() >= 2:
        return F, orig, int(tri[np.argmax(best_b)])
    vid = nv[0]
    V.append(P[None])
    nv[0] += 1
    if z.sum() == 1:                      # split edge (c -> c+1) and the face across it
        c = (int(np.argmax(z)) + 1) % 3
        i, j, k = tri[c], tri[(c + 1) % 3], tri[(c + 2) % 3]
        new = [[i, vid, k], [vid, j, k]]
        rows = [best]
        other = np.flatnonzero((F[:, 0] == j) & (F[:, 1] == i) | (F[:, 1] == j) & (F[:, 2] == i)
                               | (F[:, 2] == j) & (F[:, 0] == i))
        src = [orig[best]] * 2
        if len(other):
            o = int(other[0])
            t = F[o]
            s = int(np.flatnonzero(t == j)[0])           # corner j -> i
            l = t[(s + 2) % 3]
            new += [[j, vid, l], [vid, i, l]]
            rows.append(o)
            src += [orig[o]] * 2
    else:                                 # 1-to-3 split
        i, j, k = tri
        new = [[i, j, vid], [j, k, vid], [k, i, vid]]
        rows = [best]
        src = [orig[best]] * 3
    keep = np.ones(len(F), bool)
    keep[rows] = False
    F = np.vstack([F[keep], np.array(new, F.dtype)])
    orig = np.concatenate([orig[keep], np.array(src, orig.dtype)])
    return F, orig, vid
