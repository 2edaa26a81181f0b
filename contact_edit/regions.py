# SPDX-License-Identifier: GPL-3.0-or-later
"""The area a set of oriented boundary loops encloses on a mesh (the
reconstruction of the Boundary model, thesis 4.2.3, for any number of loops).

:func:`dense_loops` clamps each loop's stored surface points to their nearest
vertices and joins consecutive ones with shortest vertex paths (Dijkstra on
one local subgraph around the loops; the mesh's own boundary edges count
half their length, so a loop along a mesh hole stays on it), giving closed
vertex cycles.

:func:`winding` then fills by the loops' orientation, not by a flood from
a root: the cycles' directed edges cut the dual graph (faces across interior
edges) into pieces; every cut edge u -> v says "the face on its left has
winding number k more than the face on its right" (k = times traversed
u -> v minus v -> u, so spurs that go back and forth cancel).  Steps along
the mesh's own boundary say nothing (the mesh has no face beyond them), so
an area that contains a mesh hole or touches the mesh's border needs no
loop there.  The piece holding ``anchor_face`` (the patch's root) is 1 (if
that would put its whole component inside, the lowest piece is 0 instead,
e.g. for a root outside its loops); a component no loop cuts is inside
only if it holds the anchor.  The area is every face of winding >= 1: it is
never filled past a loop, whatever the number of loops; loops that do not
bound anything (one loop around a torus tube, crossing loops that
contradict each other) raise ContactEditError.  Units: the mesh's.
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components, dijkstra

from .errors import ContactEditError

_CHUNK = 32          # Dijkstra sources per call (memory: chunk x local vertices)


def split(offsets, values):
    """The loops of a concatenated array, as a list."""
    return [values[a:b] for a, b in zip(offsets[:-1], offsets[1:])]


def dense_loops(mesh, faces, bary, offsets):
    """Closed vertex cycles (list of int64 arrays, consecutive vertices mesh
    neighbours, last -> first closing) through each loop's stored points.
    A loop whose points all clamp to one vertex is dropped."""
    v_all = mesh.nearest_vertices(faces, bary)
    cyc = []
    for b in split(offsets, v_all):
        b = b[np.r_[True, b[1:] != b[:-1]]]
        if len(b) > 1 and b[0] == b[-1]:
            b = b[:-1]
        if len(b) >= 2:
            cyc.append(b)
    if not cyc:
        return []
    U = np.concatenate(cyc)
    W = np.concatenate([np.roll(b, -1) for b in cyc])
    g = mesh.edge_graph
    adjacent = np.asarray(g[U, W]).reshape(-1) > 0
    paths = {}
    need = np.flatnonzero(~adjacent)
    if len(need):
        paths = _paths(mesh, U[need], W[need])
    out, k = [], 0
    for b in cyc:
        seg = []
        for i in range(k, k + len(b)):
            seg.append(paths[(int(U[i]), int(W[i]))] if not adjacent[i] else U[i:i + 1])
        k += len(b)
        out.append(np.concatenate(seg))
    return out


def _paths(mesh, U, W):
    """{(u, w): vertex path u .. (w excluded)} by Dijkstra on one local subgraph."""
    h = mesh.mean_edge_length
    gaps = np.linalg.norm(mesh.V[U] - mesh.V[W], axis=1)
    lim = 3.0 * float(gaps.max()) + 10.0 * h
    ends = np.unique(np.concatenate([U, W]))
    near = np.isfinite(dijkstra(mesh.edge_graph, directed=False, indices=ends, min_only=True, limit=lim))
    sub = np.flatnonzero(near)
    pos = np.full(mesh.n_vertices, -1, np.int64)
    pos[sub] = np.arange(len(sub))
    g = _path_graph(mesh)[sub][:, sub]
    src = np.unique(U)
    out = {}
    plim = 6.0 * float(gaps.max()) + 10.0 * h
    for c in range(0, len(src), _CHUNK):
        s = src[c:c + _CHUNK]
        _, pred = dijkstra(g, directed=False, indices=pos[s], return_predecessors=True, limit=plim)
        row = {int(v): i for i, v in enumerate(s)}
        for u, w in zip(U.tolist(), W.tolist()):
            if u not in row or (u, w) in out:
                continue
            p = pred[row[u]]
            path = [int(pos[w])]
            while path[-1] != pos[u]:
                q = p[path[-1]]
                if q < 0:
                    raise ContactEditError("Two boundary points are not connected over the surface "
                                           "(the loop crosses a gap of the mesh)")
                path.append(int(q))
            out[(u, w)] = sub[np.array(path[::-1][:-1], np.int64)]
    return out


def _path_graph(mesh):
    """The edge graph with the mesh's own boundary edges at half their length,
    so a loop between two points of a mesh boundary follows that boundary."""
    def build():
        h = np.flatnonzero(mesh.opp < 0)
        g = mesh.edge_graph.copy().tocsr()
        if len(h):
            a = mesh.F.reshape(-1)[h]
            b = mesh.F[h // 3, (h % 3 + 1) % 3]
            w = 0.5 * np.linalg.norm(mesh.V[a] - mesh.V[b], axis=1)
            d = coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=g.shape).tocsr()
            mask = coo_matrix((np.ones(2 * len(h)), (np.r_[a, b], np.r_[b, a])), shape=g.shape).tocsr()
            g = (g - g.multiply(mask.astype(bool))) + d
            g.eliminate_zeros()
        return g
    return mesh._lazy("boundary_path_graph", build)


def _halfedge_keys(mesh):
    def build():
        n = mesh.n_vertices
        key = mesh.F.reshape(-1) * n + mesh.F[:, [1, 2, 0]].reshape(-1)
        order = np.argsort(key, kind="stable")
        return key[order], order
    return mesh._lazy("boundary_halfedge_keys", build)


def _halfedges(mesh, U, W):
    """Half-edge index of u -> w (-1 where the mesh has none)."""
    key, order = _halfedge_keys(mesh)
    q = U * mesh.n_vertices + W
    i = np.minimum(np.searchsorted(key, q), len(key) - 1)
    return np.where(key[i] == q, order[i], -1)


def winding(mesh, cycles, anchor_face=None):
    """Per-face winding number (int64 (m,)) of the closed vertex cycles
    (consecutive vertices mesh neighbours), by the loops' orientation (see
    the module docstring)."""
    m = mesh.n_faces
    opp = mesh.opp
    k = np.zeros(len(opp), np.int64)            # net traversals per interior half-edge pair
    if cycles:
        U = np.concatenate(cycles)
        W = np.concatenate([np.roll(c, -1) for c in cycles])
        fwd = _halfedges(mesh, U, W)
        bwd = _halfedges(mesh, W, U)
        if ((fwd < 0) & (bwd < 0)).any():
            raise ContactEditError("Internal: a boundary step is not a mesh edge")
        he = np.where(fwd >= 0, fwd, bwd)
        sign = np.where(fwd >= 0, 1, -1)
        o = opp[he]
        on = o >= 0                              # steps along the mesh's own boundary say nothing
        canon = np.where(o < he, o, he)[on]
        sign = np.where(canon == he[on], sign[on], -sign[on])
        np.add.at(k, canon, sign)
    hall = np.arange(len(opp))
    inner = (opp >= 0) & (hall < opp)
    free = inner & (k == 0)
    ncomp, lab = connected_components(
        coo_matrix((np.ones(int(free.sum())), (hall[free] // 3, opp[free] // 3)), shape=(m, m)), directed=False)
    cut = np.flatnonzero(inner & (k != 0))
    left, right, kk = lab[cut // 3], lab[opp[cut] // 3], k[cut]
    w = np.zeros(ncomp, np.int64)
    anchor = None if anchor_face is None else int(lab[int(anchor_face)])
    if len(cut):
        _solve(w, ncomp, left, right, kk, anchor)
        if (w[left] - w[right] != kk).any():
            raise ContactEditError("The boundary loops do not bound an area (a loop goes around a "
                                   "handle or tube on its own, or loops cross each other)")
    if anchor is not None and not (np.isin(anchor, left) or np.isin(anchor, right)):
        w[anchor] = 1                            # no loop cuts the root's component: all of it
    return w[lab]


def _solve(w, ncomp, left, right, kk, anchor):
    """w[left] - w[right] = kk over a spanning forest of the piece graph;
    each group anchored at the anchor piece (1) unless that puts the whole
    group inside, else at its lowest piece (0)."""
    g = coo_matrix((np.ones(len(left)), (left, right)), shape=(ncomp, ncomp)).tocsr()
    diff = {}
    for l, r, d in zip(left.tolist(), right.tolist(), kk.tolist()):
        diff.setdefault((l, r), d)
        diff.setdefault((r, l), -d)
    done = np.zeros(ncomp, bool)
    starts = ([anchor] if anchor is not None else []) + sorted(set(left.tolist()))
    for s in starts:
        if done[s]:
            continue
        order, pred = breadth_first_order(g, s, directed=False, return_predecessors=True)
        w[s] = 0
        for v in order[1:].tolist():
            p = int(pred[v])
            w[v] = w[p] + diff[(v, p)]
        done[order] = True
        lo = w[order].min()
        if s == anchor and lo <= -1:
            w[order] += 1                         # the root's piece is inside
        else:
            w[order] -= lo                        # the lowest piece is outside
    return w


def area_faces(mesh, cycles, anchor_face=None):
    """Boolean (m,) faces of winding >= 1 (the area the cycles enclose)."""
    return winding(mesh, cycles, anchor_face) >= 1


def region_area(mesh, faces):
    """Surface area (mesh units²) of the faces in the boolean mask ``faces``."""
    from .loops import face_areas
    return float(face_areas(mesh)[faces].sum())
