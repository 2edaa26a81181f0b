# SPDX-License-Identifier: GPL-3.0-or-later
"""Helpers of the Boundary model's operations on several loops: the
translation field (Vector Heat Method with the mesh's holes capped), loop
matching for interpolation, and the parsing of saved patch dicts.

Why capped holes: geometry-central's VHM rescales the angles at a boundary
vertex to pi, which puts a fake cone point on every vertex of a mesh hole's
rim — the transported field then turns once around the hole (tens of
degrees of drift near it on a flat plane).  Closing each mesh hole of the
local surface with a fan of triangles around its centroid before the solve
removes that; the cut of the local surface itself (its longest boundary
loop) is left open.  Units: the mesh's.
"""
import numpy as np
from scipy.optimize import linear_sum_assignment

from . import args
from .errors import ContactEditError
from .local import LocalSurface
from .regions import split


class Transport:
    """Vector Heat Method parallel transport on one local surface (the faces
    within ``reach`` mesh units of ``seeds``, mesh holes capped), factored
    once and reused for transports from several source vertices."""

    def __init__(self, mesh, seeds, reach):
        self.mesh = mesh
        self.local = LocalSurface(mesh, np.asarray(seeds, np.int64), reach)
        self._solvers = None

    def _solve(self, lr, disp):
        import potpourri3d as pp3d
        if self._solvers is None:
            self._solvers = [["mesh", _capped(self.mesh, self.local)], ["mesh", (self.local.V, self.local.F)]]
        for slot in self._solvers:
            try:
                if slot[0] == "mesh":
                    vhm = pp3d.MeshVectorHeatSolver(*slot[1])
                    slot[:] = ["solver", (vhm, vhm.get_tangent_frames())]
                vhm, (X, Y, _) = slot[1]
                field = vhm.transport_tangent_vector(lr, [disp @ X[lr], disp @ Y[lr]])
            except RuntimeError:                     # a factorization failure: try uncapped
                continue
            if np.isfinite(field).all():
                return field, X, Y
        raise ContactEditError("The Vector Heat Method failed on this part of the mesh (degenerate "
                               "faces?): repair the mesh (SurfaceMesh.repaired)")

    def covers(self, vertices):
        return bool((self.local.local_vertex[np.asarray(vertices, np.int64)] >= 0).all())

    def field(self, root_vertex, disp, vertices):
        """3D tangent vectors (k,3) at ``vertices`` (global, inside the local
        surface): ``disp`` (a 3D tangent vector at ``root_vertex``) transported."""
        lr = int(self.local.local_vertex[int(root_vertex)])
        lb = self.local.local_vertex[np.asarray(vertices, np.int64)]
        if lr < 0 or (lb < 0).any():
            raise ContactEditError("Internal: transport outside its local surface")
        field, X, Y = self._solve(lr, np.asarray(disp, float))
        return field[lb, :1] * X[lb] + field[lb, 1:2] * Y[lb]


def transport_field(mesh, root_vertex, vertices, disp, reach):
    """3D tangent vectors (k,3) at ``vertices``: ``disp`` (a 3D tangent
    vector at ``root_vertex``) parallel-transported by the Vector Heat Method
    on the faces within ``reach`` (mesh units) of them, mesh holes capped."""
    vertices = np.asarray(vertices, np.int64)
    return Transport(mesh, np.r_[root_vertex, vertices], reach).field(root_vertex, disp, vertices)


def _capped(mesh, local):
    """(V, F) of the local surface with each mesh hole closed by a fan."""
    V, F = local.V, local.F
    gf = local.faces
    h = (3 * gf[:, None] + np.arange(3)).reshape(-1)
    o = mesh.opp[h]
    open_ = (o < 0) | (local.local_face[np.maximum(o, 0) // 3] < 0)
    if not open_.any():
        return V, F
    lh = np.flatnonzero(open_)
    tail = F.reshape(-1)[lh]
    head = F[lh // 3, (lh % 3 + 1) % 3]
    on_mesh = o[lh] < 0
    nxt = {int(t): i for i, t in enumerate(tail.tolist())}
    seen = np.zeros(len(lh), bool)
    loops = []
    for s in range(len(lh)):
        if seen[s]:
            continue
        cyc, i = [], s
        while not seen[i]:
            seen[i] = True
            cyc.append(i)
            i = nxt.get(int(head[i]), s)
        loops.append(np.array(cyc, np.int64))
    if len(loops) < 2:
        return V, F
    lengths = [float(np.linalg.norm(V[head[c]] - V[tail[c]], axis=1).sum()) for c in loops]
    keep = int(np.argmax(lengths))
    h2 = mesh.mean_edge_length ** 2
    newV, newF = [V], [F]
    n = len(V)
    for j, c in enumerate(loops):
        if j == keep or not on_mesh[c].all() or len(c) < 3:
            continue
        if len(c) == 3:                              # one triangle closes it
            Vc, Fc = np.zeros((0, 3)), np.array([[tail[c[0]], tail[c[2]], tail[c[1]]]])
        else:
            Vc, Fc = V[tail[c]].mean(axis=0)[None], np.column_stack([head[c], tail[c], np.full(len(c), n)])
        P = np.vstack([V, *newV[1:], Vc])
        area = 0.5 * np.linalg.norm(np.cross(P[Fc[:, 1]] - P[Fc[:, 0]], P[Fc[:, 2]] - P[Fc[:, 0]]), axis=1)
        if area.min() < 1e-3 * h2:                  # a cap would be a sliver: leave this hole open
            continue
        newV.append(Vc)
        newF.append(Fc)
        n += len(Vc)
    return np.ascontiguousarray(np.vstack(newV)), np.ascontiguousarray(np.vstack(newF), dtype=np.int64)


def loop_polylines(p):
    """3D positions of each loop's stored points (list)."""
    return split(p.offsets, p.mesh.positions(p.faces, p.bary))


def loop_length(P):
    return float(np.linalg.norm(P - np.roll(P, -1, axis=0), axis=1).sum())


def match_loops(pa, pb, ka, kb):
    """Permutation of b's loops matching a's: least squares on each loop's
    centroid relative to the patch's centroid, plus the loops' lengths;
    a "mesh" loop only matches a "mesh" loop."""
    ca, cb = np.vstack(pa).mean(axis=0), np.vstack(pb).mean(axis=0)
    A = np.array([np.r_[p.mean(axis=0) - ca, loop_length(p)] for p in pa])
    B = np.array([np.r_[q.mean(axis=0) - cb, loop_length(q)] for q in pb])
    cost = ((A[:, None, :] - B[None, :, :]) ** 2).sum(axis=2)
    mesh_a = np.array([k == "mesh" for k in ka])
    mesh_b = np.array([k == "mesh" for k in kb])
    cost = cost + 1e6 * (1.0 + cost.max()) * (mesh_a[:, None] != mesh_b[None, :])
    return linear_sum_assignment(cost)[1]


def parse_dict(d, mesh, model, schema, kinds_allowed):
    """Validated constructor arguments (faces, bary, root, name, step,
    offsets, kinds) of a saved Boundary patch dict; ContactEditError naming
    the field for anything malformed (never a raw KeyError/ValueError)."""
    from .models import check_dict
    if not isinstance(d, dict):
        raise ContactEditError(f"Boundary patch data must be a dict, got {type(d).__name__}")
    try:
        for key in ("model", "mesh", "faces", "bary", "root"):
            if key not in d:
                raise ContactEditError(f"Boundary patch data has no {key!r}")
        args.number("schema", d.get("schema", 1), lo=0, integer=True)
        check_dict(d, model, schema, mesh)
        faces = args.indices("faces", d["faces"], mesh.n_faces, "faces").reshape(-1)
        bary = args.array("bary", d["bary"], (len(faces), 3))
        root = d["root"]
        if not isinstance(root, (list, tuple)) or len(root) != 2:
            raise ContactEditError(f"root must be [face, [b0, b1, b2]], got {root!r}")
        rf = int(args.indices("root face", root[0], mesh.n_faces, "faces"))
        rb = args.array("root bary", root[1], (3,))
        name = d.get("name", "Patch")
        if not isinstance(name, str):
            raise ContactEditError(f"name must be a string, got {name!r}")
        kinds = d.get("kinds")
        if kinds is not None and not (isinstance(kinds, list) and all(k in kinds_allowed for k in kinds)):
            raise ContactEditError(f"kinds must be a list of {', '.join(kinds_allowed)}, got {kinds!r}")
        return faces, bary, (rf, rb), name, d.get("step", 1), d.get("offsets"), kinds
    except ContactEditError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise ContactEditError(f"Boundary patch data is malformed: {exc!r}") from None


TRANSLATE_STEP = 1.0      # sub-step of a translation, in mean edge lengths h
MAX_STEPS = 64            # sub-steps of one translation at most (bounded work)


def slide(mesh, path, faces, bary, reach, fine=1):
    """Translated surface points (faces, bary): the root slides along
    ``path`` (a :class:`.paths.GeodesicPath` from the root to its target,
    length L) and the points follow (thesis 4.2.4: the root's displacement
    parallel-transported to every point by the Vector Heat Method, then
    traced) in ``n = ceil(fine L / (TRANSLATE_STEP h))`` equal sub-steps,
    each transported from where the root is on the path at that moment.

    Why sub-steps: geodesics that leave a curved surface's points parallel
    converge (on a sphere of radius R the width across the motion shrinks
    by cos(L / R), and past L = pi R / 2 the loop is mirrored: its
    orientation flips and the area becomes its complement).  Sub-steps of
    ~1 h keep the width within cos(h / R)^n -> 1 and slide the area along
    the root's path instead (on a sphere: the rigid rotation).  Why a path
    (shortest geodesic, exact to its end) and not one traced direction: on
    coarse voxel-like meshes the logmap's straightest geodesic can end
    several h from the target, outside the moved loops.  ``reach``: radius
    (mesh units) of the local surface around the points and the root."""
    from . import tangent
    from .geodesics import trace
    h = mesh.mean_edge_length
    L = float(path.length)
    n = int(min(MAX_STEPS, max(1, np.ceil(fine * L / (TRANSLATE_STEP * h)))))
    delta = L / n
    T = None
    for j in range(n):
        rf, rb, rd, _ = path.at(mesh, j * delta)
        if j == 0:
            rf, rb, rd = path.start_dir
        rf, rb, rd = tangent.project_direction(mesh, [rf], np.asarray(rb)[None], np.asarray(rd)[None])
        rv = int(mesh.nearest_vertices(rf, rb)[0])
        bv = mesh.nearest_vertices(faces, bary)
        seeds = np.r_[rv, bv]
        if T is None or not T.covers(seeds):
            T = Transport(mesh, seeds, reach + 1.5 * (L - j * delta) + 2.0 * h)
        vec = T.field(rv, rd[0], bv)
        f, b, d = tangent.project_direction(mesh, faces, bary, vec)
        res = trace(mesh, f, b, d, np.full(len(f), delta))
        faces, bary = res.faces, res.bary
    return faces, bary


def _loop_pairs(a, b, count, align):
    """Matched point sets of a's and b's loops: (SA, SB) lists of (faces,
    bary) per loop, same count in each pair (see BoundaryPatch.interpolate)."""
    from .polyline import resample
    mesh = a.mesh
    pa, pb = loop_polylines(a), loop_polylines(b)
    perm = match_loops(pa, pb, a.loop_kinds, b.loop_kinds) if align else np.arange(a.n_loops)
    la, lb = a.loops, [b.loops[j] for j in perm]
    pb = [pb[j] for j in perm]
    if count is None and all(len(p) == len(q) for p, q in zip(pa, pb)):
        counts = None                                # same counts: keep the correspondence
    elif count is None:
        counts = [max(len(p), len(q)) for p, q in zip(pa, pb)]
    else:
        lengths = np.array([loop_length(p) for p in pa])
        counts = np.maximum(3, np.round(count * lengths / lengths.sum()).astype(int)).tolist()
    SA, SB = [], []
    for i, (p, q) in enumerate(zip(pa, pb)):
        if counts is None:
            A, B, sa, sb = p, q, la[i], lb[i]
        else:
            A, B = resample(p, counts[i], closed=True), resample(q, counts[i], closed=True)
            sa, sb = mesh.closest_points(A), mesh.closest_points(B)
        if align:
            A0, B0 = A - A.mean(axis=0), B - B.mean(axis=0)
            k = int(np.argmin([np.sum((A0 - np.roll(B0, -s, axis=0)) ** 2) for s in range(len(B))]))
            sb = (np.roll(sb[0], -k), np.roll(sb[1], -k, axis=0))
        SA.append(sa)
        SB.append(sb)
    return SA, SB


def interpolate_points(a, b, t, count=None, align=True):
    """(faces, bary, root, offsets) of the state a fraction 0 < t < 1 from
    Boundary patch a to b (thesis 4.2.4): every matched point moves along
    its geodesic S_i -> T_i (Newton shooting from the chord; a point the
    shot misses by more than 0.05 h moves along the chord, projected to the
    surface), the root along its shortest geodesic (exact at both ends)."""
    from . import tangent
    from .geodesics import shoot, trace
    from .paths import shortest_path
    mesh = a.mesh
    h = mesh.mean_edge_length
    SA, SB = _loop_pairs(a, b, count, align)
    offsets = np.r_[0, np.cumsum([len(s[0]) for s in SA])].astype(np.int64)
    F, B = np.concatenate([s[0] for s in SA]), np.vstack([s[1] for s in SA])
    TF, TB = np.concatenate([s[0] for s in SB]), np.vstack([s[1] for s in SB])
    P, Q = mesh.positions(F, B), mesh.positions(TF, TB)
    still = np.linalg.norm(Q - P, axis=1) <= 1e-12 * h
    chord = np.where(still[:, None], mesh.face_frames[0][F], Q - P)
    f0, b0, d0 = tangent.project_direction(mesh, F, B, chord)
    r, th, err = shoot(mesh, f0, b0, d0, TF, TB)
    r[still] = 0.0
    f1, b1, d1 = tangent.rotate(mesh, f0, b0, d0, th)
    res = trace(mesh, f1, b1, d1, t * r)
    res.faces[still], res.bary[still] = F[still], B[still]
    miss = (err > 0.05 * h) & ~still
    if miss.any():
        cf, cb = mesh.closest_points((1 - t) * P[miss] + t * Q[miss])
        res.faces[miss], res.bary[miss] = cf, cb
    ra = mesh.positions([a.root[0]], a.root[1][None])[0]
    rb = mesh.positions([b.root[0]], b.root[1][None])[0]
    if np.linalg.norm(rb - ra) <= 1e-12 * h:
        root = a.root
    else:
        path = shortest_path(mesh, a.root, b.root)
        rf, rbary, _, _ = path.at(mesh, t * path.length)
        root = (rf, rbary)
    return res.faces, res.bary, root, offsets


def area_root(p):
    """A root for Boundary patch ``p`` picked in the area its loops bound by
    their orientation alone (no anchor): the area vertex farthest from the
    loops, as in packing; ContactEditError if they bound nothing."""
    from .loops import _default_root
    from .regions import area_faces
    mesh = p.mesh
    cycles = p.dense_loops()
    faces = area_faces(mesh, cycles, None)
    if not faces.any() or faces.all():
        raise ContactEditError("The boundary loops bound no area (they fold over on this part of the mesh)")
    region = np.zeros(mesh.n_vertices, bool)
    region[mesh.F[faces].reshape(-1)] = True
    return _default_root(mesh, region, np.concatenate(cycles))


def grown_area(p, u):
    """Boundary patch ``p`` made at fraction u (0 <= u < 1) for areas of
    several loops (a ring, a band around a tube: radial scaling would fold
    them): the part of the area within edge-graph distance u·R of the root
    inside the area (R: its farthest vertex) plus the root's one-ring,
    packed again with p's step and root (see BoundaryPatch.grown)."""
    from scipy.sparse.csgraph import dijkstra
    mesh = p.mesh
    area = np.zeros(mesh.n_vertices, bool)
    area[p.region_vertices()] = True
    sub = np.flatnonzero(area)
    rv = int(mesh.nearest_vertices([p.root[0]], p.root[1][None])[0])
    if not area[rv]:
        raise ContactEditError("The root lies outside the area: it cannot grow from there")
    pos = np.full(mesh.n_vertices, -1, np.int64)
    pos[sub] = np.arange(len(sub))
    d = dijkstra(mesh.edge_graph[sub][:, sub], directed=False, indices=int(pos[rv]))
    reach = float(d[np.isfinite(d)].max())
    mask = np.zeros(mesh.n_vertices, bool)
    mask[sub[d <= u * reach]] = True
    offs, vf = mesh.vertex_faces
    star = vf[offs[rv]:offs[rv + 1]]
    star = star[area[mesh.F[star]].all(axis=1)]
    mask[mesh.F[star].reshape(-1)] = True
    return type(p)._from_mask(mesh, mask, p.step, p.root, p.name, 0.0)
