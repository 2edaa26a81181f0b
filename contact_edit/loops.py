# SPDX-License-Identifier: GPL-3.0-or-later
"""Boundary-loop extraction from a contact area on a mesh (thesis 4.2.2,
the packing of the Boundary model).

A contact area is a boolean vertex mask.  :func:`fill_holes` joins the holes
to it (a flood fill from outside: complement components other than the
largest); :func:`boundary_loop` follows the directed boundary half-edges of
the area's faces into the ordered loop (counter-clockwise about the outward
normal), with a branched search where the loop touches itself;
:func:`_default_root` is the interior vertex farthest (heat distance) from
the loop.  :func:`_graph_without` (the edge graph minus some vertices) also
bounds the reconstruction's flood fill.  Units: the mesh's.
"""
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .errors import ContactEditError
from .local import LocalSurface


def _graph_without(mesh, removed):
    """Edge graph with every edge touching a removed vertex dropped."""
    g = mesh.edge_graph.tocoo()
    keep = ~(removed[g.row] | removed[g.col])
    return csr_matrix((g.data[keep], (g.row[keep], g.col[keep])), shape=g.shape)


def fill_holes(mesh, inside):
    """Vertex mask with holes filled: complement components other than the
    largest one (the outside) join the region."""
    comp_graph = _graph_without(mesh, inside)
    n, lab = connected_components(comp_graph, directed=False)
    out = ~inside
    if not out.any():
        raise ContactEditError("The contact area covers the whole mesh; it has no boundary")
    sizes = np.bincount(lab[out], minlength=n)
    outside = int(np.argmax(sizes))
    filled = inside.copy()
    filled[out & (lab != outside)] = True
    return filled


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
    """The interior vertex farthest (heat distance) from the boundary loop.

    (The thesis suggests the largest *mean* distance to the boundary points;
    that mean peaks at the boundary itself — 4R/pi on a disk's rim against
    R at its centre — so we take the distance to the boundary set, whose
    maximum is the most interior point.)"""
    full = region[mesh.F].all(axis=1)
    interior = np.zeros(mesh.n_vertices, bool)
    interior[np.unique(mesh.F[full])] = True
    interior[loop] = False
    cand = np.flatnonzero(interior)
    if not len(cand):
        raise ContactEditError("The contact area has no interior vertex for the root")
    local = LocalSurface(mesh, np.flatnonzero(region), 2 * mesh.mean_edge_length)
    dist = local.heat.compute_distance_multisource(local.local_vertex[loop].tolist())
    f, b = mesh.vertex_points([cand[int(np.argmax(dist[local.local_vertex[cand]]))]])
    return int(f[0]), b[0]
