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


def transport_field(mesh, root_vertex, vertices, disp, reach):
    """3D tangent vectors (k,3) at ``vertices``: ``disp`` (a 3D tangent
    vector at ``root_vertex``) parallel-transported by the Vector Heat Method
    on the faces within ``reach`` (mesh units) of them, mesh holes capped."""
    import potpourri3d as pp3d
    local = LocalSurface(mesh, np.concatenate([[root_vertex], vertices]), reach)
    lr = int(local.local_vertex[root_vertex])
    lb = local.local_vertex[np.asarray(vertices, np.int64)]
    for V, F in (_capped(mesh, local), (local.V, local.F)):
        try:
            vhm = pp3d.MeshVectorHeatSolver(V, F)
            X, Y, _ = vhm.get_tangent_frames()
            field = vhm.transport_tangent_vector(lr, [disp @ X[lr], disp @ Y[lr]])
        except RuntimeError:                         # a factorization failure: try uncapped
            continue
        vec = field[lb, :1] * X[lb] + field[lb, 1:2] * Y[lb]
        if np.isfinite(vec).all():
            return vec
    raise ContactEditError("The Vector Heat Method failed on this part of the mesh (degenerate "
                           "faces?): repair the mesh (SurfaceMesh.repaired)")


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
