# SPDX-License-Identifier: GPL-3.0-or-later
"""Boundary loops of a contact area on a mesh (thesis 4.2.2, the packing of
the Boundary model), for areas of any topology.

A contact area is a boolean vertex mask.  :func:`fill_gaps` joins the
accidental gaps of a painting to it and keeps its real holes (the hole rule,
below); the area's faces are those with three vertices inside;
:func:`boundary_loops` follows the directed boundary half-edges of those
faces into closed, oriented loops — every loop has the area on its left seen
from outside the surface (an outer loop runs counter-clockwise about the
outward normal, the loop around a hole clockwise), one per boundary
component, the mesh's own boundary included; :func:`_default_root` is the
area vertex farthest (heat distance) from all the loops.

The hole rule (``noise``, default :data:`NOISE` = 0.05): the unpainted
vertices split into connected pieces (the complement components).  A piece
is a *gap* and is filled when (a) every vertex of it is a neighbour of a
painted vertex (a one-vertex-wide gap: sparse sampling, a missed vertex) or
(b) its area is at most ``noise`` times the painted area.  The largest piece
of each painted mesh component (the outside) and pieces on mesh components
with no painted vertex are never filled.  Every other piece is a real hole
of the area: its rim is an inner loop.  Likewise the area's own pieces
(faces joined across edges) of area at most ``noise`` times the painted
area are islands of noise and dropped (the largest piece is always kept).
``noise=inf`` gives a disk-like area (every hole filled, only the largest
piece kept: the behaviour before loops); ``noise=0`` keeps every hole that
is not a one-vertex gap and every island.  :func:`clean_area` applies both.

:func:`boundary_loop` (the single longest loop, with a branched search
through pinch vertices) is kept for callers that want one loop.  Units: the
mesh's.
"""
import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components

from .errors import ContactEditError
from .local import LocalSurface

NOISE = 0.05          # pieces up to this fraction of the painted area are painting noise
KINDS = ("outer", "inner", "mesh")


def _graph_without(mesh, removed):
    """Edge graph with every edge touching a removed vertex dropped."""
    g = mesh.edge_graph.tocoo()
    keep = ~(removed[g.row] | removed[g.col])
    return csr_matrix((g.data[keep], (g.row[keep], g.col[keep])), shape=g.shape)


def face_areas(mesh):
    """Triangle areas (m,), mesh units² (cached on the mesh)."""
    def build():
        e1 = mesh.V[mesh.F[:, 1]] - mesh.V[mesh.F[:, 0]]
        e2 = mesh.V[mesh.F[:, 2]] - mesh.V[mesh.F[:, 0]]
        return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    return mesh._lazy("boundary_face_areas", build)


def vertex_areas(mesh):
    """Barycentric vertex areas (a third of each incident face), mesh units²."""
    def build():
        return np.bincount(mesh.F.reshape(-1), weights=np.repeat(face_areas(mesh) / 3.0, 3),
                           minlength=mesh.n_vertices)
    return mesh._lazy("boundary_vertex_areas", build)


def fill_gaps(mesh, inside, noise=NOISE):
    """Vertex mask with the gaps of ``inside`` filled and its real holes
    kept (the hole rule of this module; ``noise`` a fraction >= 0 of the
    painted area, ``inf`` fills every hole)."""
    inside = np.asarray(inside, bool)
    out = ~inside
    if not out.any():
        raise ContactEditError("The contact area covers the whole mesh; it has no boundary")
    n, lab = connected_components(_graph_without(mesh, inside), directed=False)
    near_paint = (mesh.edge_graph @ inside.astype(float)) > 0
    touched = np.bincount(lab[out & near_paint], minlength=n) > 0      # borders the painting
    deep = np.bincount(lab[out & ~near_paint], minlength=n) > 0         # wider than one vertex
    area = vertex_areas(mesh)
    comp_area = np.bincount(lab[out], weights=area[out], minlength=n)
    # mesh component of each complement piece; the largest piece per component is the outside
    vcomp = np.zeros(mesh.n_vertices, np.int64)
    vcomp[mesh.F.reshape(-1)] = np.repeat(mesh.components, 3)
    piece_comp = np.zeros(n, np.int64)
    piece_comp[lab[out]] = vcomp[out]
    outside = np.zeros(n, bool)
    cand = np.flatnonzero(touched)
    for c in np.unique(piece_comp[cand]):
        pieces = cand[piece_comp[cand] == c]
        outside[pieces[np.argmax(comp_area[pieces])]] = True
    gap = touched & ~outside & (~deep | (comp_area <= float(noise) * area[inside].sum()))
    filled = inside.copy()
    filled[out & gap[lab]] = True
    return filled


def _face_components(mesh, fin):
    """Labels (m,) of the area's faces joined across shared edges (-1 elsewhere)."""
    ff = np.flatnonzero(fin)
    pos = np.full(mesh.n_faces, -1, np.int64)
    pos[ff] = np.arange(len(ff))
    hh = (3 * ff[:, None] + np.arange(3)).reshape(-1)
    oo = mesh.opp[hh]
    ok = (oo >= 0) & fin[np.maximum(oo, 0) // 3]
    k = len(ff)
    _, lab = connected_components(coo_matrix((np.ones(ok.sum()), (pos[hh[ok] // 3], pos[oo[ok] // 3])),
                                             shape=(k, k)), directed=False)
    out = np.full(mesh.n_faces, -1, np.int64)
    out[ff] = lab
    return out


def drop_islands(mesh, region, painted_area, noise=NOISE):
    """Vertex mask of the faces (three vertices in ``region``) of every area
    piece (faces sharing edges) except the islands: pieces of area at most
    ``noise`` × ``painted_area`` (the largest piece is always kept)."""
    fin = region[mesh.F].all(axis=1)
    if not fin.any():
        raise ContactEditError("The contact area is too thin: paint at least one whole triangle")
    lab = _face_components(mesh, fin)
    ff = np.flatnonzero(fin)
    size = np.bincount(lab[ff], weights=face_areas(mesh)[ff])
    keep = size > float(noise) * painted_area
    keep[int(np.argmax(size))] = True
    out = np.zeros(mesh.n_vertices, bool)
    out[mesh.F[ff[keep[lab[ff]]]].reshape(-1)] = True
    return out


def clean_area(mesh, inside, noise=NOISE):
    """The area a painting means (the hole rule of this module): gaps filled,
    islands dropped; a vertex mask whose every vertex is on an area face."""
    inside = np.asarray(inside, bool)
    filled = fill_gaps(mesh, inside, noise)
    return drop_islands(mesh, filled, float(vertex_areas(mesh)[inside].sum()), noise)


def fill_holes(mesh, inside):
    """Every hole filled (complement pieces other than the outside join the
    area): :func:`fill_gaps` with ``noise=inf``."""
    return fill_gaps(mesh, inside, np.inf)


def _next_in_face(he):
    return 3 * (he // 3) + (he % 3 + 1) % 3


def boundary_loops(mesh, inside):
    """Every boundary loop of the faces whose three vertices are inside.

    Returns ``(vertices, offsets, kinds)``: the loops' vertices concatenated
    (int64), CSR offsets (n_loops + 1,) and one kind per loop — "outer" (the
    longest loop of its area component), "mesh" (a loop that runs along the
    mesh's own boundary only: a mesh hole inside the area) or "inner" (the
    rim of a hole of the area).  Each loop has the area on its left
    (counter-clockwise about the outward normal for an outer loop).  Where
    the area touches itself at a vertex, each loop turns into the next
    boundary edge around that vertex through the area's faces, so the loops
    are the boundary components.  Order: area components by size, the outer
    loop first, then by length."""
    fin = inside[mesh.F].all(axis=1)
    if not fin.any():
        raise ContactEditError("The contact area is too thin: paint at least one whole triangle")
    opp = mesh.opp
    h = np.flatnonzero(np.repeat(fin, 3))
    o = opp[h]
    border = (o < 0) | ~fin[np.maximum(o, 0) // 3]
    hb = h[border]
    is_b = np.zeros(len(opp), bool)
    is_b[hb] = True
    cur = _next_in_face(hb)
    for _ in range(len(opp)):                 # rotate about the head vertex through area faces
        todo = np.flatnonzero(~is_b[cur])
        if not len(todo):
            break
        cur[todo] = _next_in_face(opp[cur[todo]])
    pos = np.full(len(opp), -1, np.int64)
    pos[hb] = np.arange(len(hb))
    succ = pos[cur]
    # cycles of the successor permutation
    seen = np.zeros(len(hb), bool)
    cycles = []
    for s in range(len(hb)):
        if seen[s]:
            continue
        cyc = []
        i = s
        while not seen[i]:
            seen[i] = True
            cyc.append(i)
            i = succ[i]
        cycles.append(np.array(cyc, np.int64))
    flab = _face_components(mesh, fin)
    fsize = np.bincount(flab[fin])
    Fr = mesh.F.reshape(-1)
    info = []
    for cyc in cycles:
        he = hb[cyc]
        vs = Fr[he]
        length = float(np.linalg.norm(mesh.V[Fr[_next_in_face(he)]] - mesh.V[vs], axis=1).sum())
        comp = int(flab[he[0] // 3])
        info.append((comp, length, bool((opp[he] < 0).all()), vs))
    outer = {}
    for i, (comp, length, _, _) in enumerate(info):
        if comp not in outer or length > info[outer[comp]][1]:
            outer[comp] = i
    kinds = ["outer" if outer[c] == i else ("mesh" if on_mesh else "inner")
             for i, (c, _, on_mesh, _) in enumerate(info)]
    order = sorted(range(len(info)), key=lambda i: (-fsize[info[i][0]], info[i][0],
                                                    kinds[i] != "outer", -info[i][1]))
    verts = [info[i][3] for i in order]
    offsets = np.zeros(len(verts) + 1, np.int64)
    np.cumsum([len(v) for v in verts], out=offsets[1:])
    return np.concatenate(verts), offsets, [kinds[i] for i in order]


def boundary_loop(mesh, inside):
    """Ordered boundary vertex loop of the faces whose three vertices are
    inside (counter-clockwise seen from outside).  Where the loop touches
    itself several continuations exist: a branched search keeps the longest
    closed loop; separate pieces -> the longest loop."""
    fin = inside[mesh.F].all(axis=1)
    if not fin.any():
        raise ContactEditError("The contact area is too thin: paint at least one whole triangle")
    F = mesh.F
    h = np.flatnonzero(np.repeat(fin, 3))
    o = mesh.opp[h]
    border = (o < 0) | ~fin[np.maximum(o, 0) // 3]
    hb = h[border]
    a = F.reshape(-1)[hb]
    b = F[hb // 3, (hb % 3 + 1) % 3]
    nxt = {}
    for s, t in zip(a.tolist(), b.tolist()):
        nxt.setdefault(s, []).append(t)
    used = set()
    best = []
    for start, first in zip(a.tolist(), b.tolist()):
        if (start, first) in used:
            continue
        loop = _walk(nxt, start, first, len(a))
        for u, v in zip(loop, loop[1:] + loop[:1]):
            used.add((u, v))
        if len(loop) > len(best):
            best = loop
    return np.array(best, np.int64)


def _walk(nxt, start, first, limit):
    """Longest closed walk start -> first -> ... -> start over directed
    boundary edges, branching where a vertex has several continuations
    (a walk that dead-ends is discarded)."""
    best = []
    stack = [([start, first], {(start, first)})]
    budget = 50 * limit
    while stack and budget > 0:
        path, seen = stack.pop()
        while budget > 0:
            budget -= 1
            v = path[-1]
            if v == start:
                if len(path) - 1 > len(best):
                    best = path[:-1]
                break
            options = [w for w in nxt.get(v, ()) if (v, w) not in seen]
            if not options:
                break
            for w in options[1:]:
                stack.append((path + [w], seen | {(v, w)}))
            seen.add((v, options[0]))
            path.append(options[0])
    return best or [start]


def _default_root(mesh, region, loop):
    """The area vertex farthest (heat distance) from every boundary loop
    (``loop``: the loops' vertices); an area without interior vertices (one
    face wide) gets the centroid of its face farthest from the loops.

    (The thesis suggests the largest *mean* distance to the boundary points;
    that mean peaks at the boundary itself — 4R/pi on a disk's rim against
    R at its centre — so we take the distance to the boundary set, whose
    maximum is the most interior point.)"""
    full = region[mesh.F].all(axis=1)
    interior = np.zeros(mesh.n_vertices, bool)
    interior[np.unique(mesh.F[full])] = True
    interior[loop] = False
    cand = np.flatnonzero(interior)
    local = LocalSurface(mesh, np.flatnonzero(region), 2 * mesh.mean_edge_length)
    lv = local.local_vertex[np.asarray(loop, np.int64)]
    dist = local.heat.compute_distance_multisource(np.unique(lv[lv >= 0]).tolist())
    cand = cand[local.local_vertex[cand] >= 0]
    if len(cand):
        f, b = mesh.vertex_points([cand[int(np.argmax(dist[local.local_vertex[cand]]))]])
        return int(f[0]), b[0]
    ff = np.flatnonzero(full & (local.local_face >= 0))
    if not len(ff):
        raise ContactEditError("The contact area has no interior point for the root")
    score = dist[local.local_vertex[mesh.F[ff]]].sum(axis=1)
    return int(ff[int(np.argmax(score))]), np.full(3, 1.0 / 3.0)
