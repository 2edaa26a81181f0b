# SPDX-License-Identifier: GPL-3.0-or-later
"""Intrinsic tangent spaces at surface points (face, edge or vertex points).

A tangent direction is carried as (face, unit 3D vector in that face's plane),
where the face is the one the direction points *into* (so it can be traced).
Angles are intrinsic, in radians, counter-clockwise about the face normals:

* face point: angle from the face frame X (= unit(V[F1]-V[F0])) toward Y = N x X;
* edge point: the two faces unfolded flat about the edge; angle measured in the
  chart of the lower-index face;
* vertex point: angles around the vertex rescaled to 2*pi (geometry-central's
  convention); at a boundary vertex raw angles, clamped to the surface.

Only differences of angles carry meaning (turning angles, contact angles), so
the reference of each chart just has to be deterministic.
"""
import math

import numpy as np

from .errors import ContactEditError

BARY_EPS = 1e-7        # barycentric coordinate below which a point sits on an edge
TWO_PI = 2.0 * math.pi


def _unit(x):
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


def edge_frames(mesh):
    """Per face and edge c (corner c -> c+1): unit edge vector U and the in-plane
    unit normal I pointing into the face.  Both (m,3,3)."""
    def build():
        V, F = mesh.V, mesh.F
        a, b, c = V[F], V[F[:, [1, 2, 0]]], V[F[:, [2, 0, 1]]]
        U = _unit(b - a)
        w = c - a
        I = _unit(w - np.einsum("mij,mij->mi", w, U)[..., None] * U)
        return U, I
    return mesh._lazy("edge_frames", build)


def classify(bary):
    """kind (0 face, 1 edge, 2 vertex) and element: edge index c (corner c->c+1)
    for edge points, corner index for vertex points, -1 for face points."""
    z = bary < BARY_EPS
    nz = z.sum(axis=1)
    kind = np.minimum(nz, 2)
    elem = np.full(len(bary), -1, np.int64)
    e = kind == 1
    elem[e] = (np.argmax(z[e], axis=1) + 1) % 3
    v = kind == 2
    elem[v] = np.argmax(bary[v], axis=1)
    return kind, elem


def hinge(mesh, faces, edges, dirs):
    """Unfold directions lying in ``faces`` across edge ``edges`` into the
    neighbouring faces (isometric about the edge).  Returns (faces', dirs')."""
    U, I = edge_frames(mesh)
    h = 3 * faces + edges
    g = mesh.opp[h]
    if (g < 0).any():
        raise ContactEditError("Internal: hinge across a boundary edge")
    gf, ge = g // 3, g % 3
    u = U[faces, edges]
    along = np.einsum("ij,ij->i", dirs, u)[:, None] * u
    across = np.einsum("ij,ij->i", dirs, I[faces, edges])[:, None]
    return gf, _unit(along - across * I[gf, ge])


def rebary_edge(mesh, f_from, e_from, bary, f_to):
    """Barycentric coordinates in ``f_to`` of edge points given in ``f_from``."""
    h = mesh.opp[3 * f_from + e_from]
    e_to = h % 3
    t = bary[np.arange(len(bary)), (e_from + 1) % 3]      # weight of the edge's end vertex
    out = np.zeros_like(bary)
    # in f_to the edge runs the other way: corner e_to is f_from's corner e_from+1
    out[np.arange(len(out)), e_to] = t
    out[np.arange(len(out)), (e_to + 1) % 3] = 1.0 - t
    return out


# ---------------------------------------------------------------- vertex fans
class _Fan:
    __slots__ = ("faces", "corners", "offsets", "total", "scale", "boundary")


def vertex_fan(mesh, v):
    """Faces around vertex v counter-clockwise, corner angles and offsets (cached)."""
    fans = mesh._lazy("fans", dict)
    fan = fans.get(v)
    if fan is not None:
        return fan
    offs, vf = mesh.vertex_faces
    inc = vf[offs[v]:offs[v + 1]]
    F, nb = mesh.F, mesh.face_neighbors
    corner = {int(f): int(np.flatnonzero(F[f] == v)[0]) for f in inc}
    start = int(inc.min())
    # boundary vertex: start at the face whose clockwise neighbour is missing
    for f, c in corner.items():
        if nb[f, c] < 0:           # edge v -> next leaves no face before f
            start = f
            break
    faces, corners = [], []
    f = start
    while True:
        faces.append(f)
        corners.append(corner[f])
        nxt = int(nb[f, (corner[f] + 2) % 3])
        if nxt < 0 or nxt == start:
            break
        f = nxt
    V = mesh.V
    ang = []
    for f, c in zip(faces, corners):
        a = V[F[f, (c + 1) % 3]] - V[F[f, c]]
        b = V[F[f, (c + 2) % 3]] - V[F[f, c]]
        ang.append(math.atan2(np.linalg.norm(np.cross(a, b)), float(a @ b)))
    fan = _Fan()
    fan.faces = np.array(faces, np.int64)
    fan.corners = np.array(corners, np.int64)
    fan.offsets = np.concatenate([[0.0], np.cumsum(ang)])
    fan.total = float(fan.offsets[-1])
    fan.boundary = nb[start, corner[start]] < 0
    fan.scale = 1.0 if fan.boundary else TWO_PI / fan.total
    fans[v] = fan
    return fan


def _padded_fans(mesh, verts):
    """Fans of the given vertices as padded arrays (one row per vertex):
    faces, corners (u, W), offsets (u, W+1; +inf past the end), count,
    total, scale, boundary (u,).  A loop over distinct vertices only."""
    fans = [vertex_fan(mesh, int(v)) for v in verts]
    W = max(len(f.faces) for f in fans)
    u = len(fans)
    FA = np.zeros((u, W), np.int64)
    CO = np.zeros((u, W), np.int64)
    OFF = np.full((u, W + 1), np.inf)
    cnt = np.empty(u, np.int64)
    for i, f in enumerate(fans):
        n = len(f.faces)
        FA[i, :n], CO[i, :n], OFF[i, :n + 1], cnt[i] = f.faces, f.corners, f.offsets, n
    total = np.array([f.total for f in fans])
    scale = np.array([f.scale for f in fans])
    bnd = np.array([bool(f.boundary) for f in fans])
    return FA, CO, OFF, cnt, total, scale, bnd


def _wedge_edges(mesh, FA, CO):
    """Unit first edge (corner c -> c+1) of every fan wedge (..., 3)."""
    V, F = mesh.V, mesh.F
    return _unit(V[F[FA, (CO + 1) % 3]] - V[F[FA, CO]])


def _fan_angles(mesh, verts, faces, dirs):
    """Fan angles (k,) of directions ``dirs`` at vertices ``verts`` (k,): each
    direction is matched to the fan wedge it points into (preferring the
    wedge of ``faces``, then the plane it lies closest to)."""
    uv, inv = np.unique(verts, return_inverse=True)
    FA, CO, OFF, cnt, total, scale, bnd = _padded_fans(mesh, uv)
    ff, cc, off = FA[inv], CO[inv], OFF[inv]
    W = FA.shape[1]
    valid = np.arange(W)[None, :] < cnt[inv][:, None]
    n = mesh.face_normals[ff]                                   # (k,W,3)
    dp = dirs[:, None, :] - np.einsum("kj,kwj->kw", dirs, n)[..., None] * n
    e = _wedge_edges(mesh, ff, cc)
    beta = np.arctan2(np.einsum("kwj,kwj->kw", np.cross(e, dp), n), np.einsum("kwj,kwj->kw", e, dp))
    width = np.where(valid, np.nan_to_num(off[:, 1:], posinf=0.0) - np.nan_to_num(off[:, :-1], posinf=0.0), 0.0)
    inside = valid & (beta >= -1e-9) & (beta <= width + 1e-9)
    norm = np.linalg.norm(dp, axis=2)
    key = np.where(inside, 2.0 * (ff == faces[:, None]) + norm / np.maximum(norm.max(axis=1, keepdims=True),
                                                                           1e-300), -np.inf)
    i = np.argmax(key, axis=1)
    r = np.arange(len(verts))
    a = off[r, i] + np.clip(beta[r, i], 0.0, width[r, i])
    a = np.where(inside.any(axis=1), a, 0.0)    # outside every wedge (boundary vertex): its first side
    return a * scale[inv]


def _fan_directions(mesh, verts, alpha):
    """Directions at fan angles ``alpha`` (k,) at vertices ``verts``:
    (faces, corners, dirs)."""
    uv, inv = np.unique(verts, return_inverse=True)
    FA, CO, OFF, cnt, total, scale, bnd = _padded_fans(mesh, uv)
    b = np.where(bnd[inv], np.clip(alpha, 0.0, total[inv]), (alpha % TWO_PI) / scale[inv])
    off = OFF[inv]
    i = np.clip((off <= b[:, None]).sum(axis=1) - 1, 0, cnt[inv] - 1)
    f, c = FA[inv, i], CO[inv, i]
    e = _wedge_edges(mesh, f, c)
    n = mesh.face_normals[f]
    beta = b - off[np.arange(len(b)), i]
    return f, c, np.cos(beta)[:, None] * e + np.sin(beta)[:, None] * np.cross(n, e)


def _fan_angle(mesh, fan, f, d):
    """Fan angle of one direction (see :func:`_fan_angles`)."""
    v = int(mesh.F[fan.faces[0], fan.corners[0]])
    return float(_fan_angles(mesh, np.array([v]), np.array([f]), np.asarray(d, float)[None])[0])


# ---------------------------------------------------------------- charts
def chart_angle(mesh, faces, bary, dirs):
    """Intrinsic angle (k,) of directions ``dirs`` (in the planes of ``faces``)."""
    faces = np.asarray(faces, np.int64)
    dirs = np.asarray(dirs, float)
    kind, elem = classify(bary)
    X, Y, _ = mesh.face_frames
    cf = faces.copy()
    d = dirs.copy()
    e = np.flatnonzero(kind == 1)
    if len(e):
        g = mesh.face_neighbors[faces[e], elem[e]]
        move = np.flatnonzero((g >= 0) & (g < faces[e]))
        if len(move):
            idx = e[move]
            cf[idx], d[idx] = hinge(mesh, faces[idx], elem[idx], d[idx])
    alpha = np.arctan2(np.einsum("ij,ij->i", d, Y[cf]), np.einsum("ij,ij->i", d, X[cf]))
    iv = np.flatnonzero(kind == 2)
    if len(iv):
        alpha[iv] = _fan_angles(mesh, mesh.F[faces[iv], elem[iv]], faces[iv], dirs[iv])
    return alpha


def chart_direction(mesh, faces, bary, alpha):
    """Inverse of :func:`chart_angle`: the direction at intrinsic angle ``alpha``.

    Returns (faces', bary', dirs'): the face the direction points into, the
    point's barycentric coordinates in that face, and the unit 3D direction.
    """
    faces = np.asarray(faces, np.int64).copy()
    bary = np.asarray(bary, float).copy()
    alpha = np.broadcast_to(np.asarray(alpha, float), faces.shape)
    kind, elem = classify(bary)
    X, Y, _ = mesh.face_frames
    nb = mesh.face_neighbors
    e = np.flatnonzero(kind == 1)
    if len(e):           # express edge points in their chart face
        g = nb[faces[e], elem[e]]
        move = e[(g >= 0) & (g < faces[e])]
        if len(move):
            gm = nb[faces[move], elem[move]]
            bary[move] = rebary_edge(mesh, faces[move], elem[move], bary[move], gm)
            elem[move] = mesh.opp[3 * faces[move] + elem[move]] % 3
            faces[move] = gm
    ca, sa = np.cos(alpha), np.sin(alpha)
    dirs = ca[:, None] * X[faces] + sa[:, None] * Y[faces]
    if len(e):           # edge points: unfold onto the other side if pointing there
        _, I = edge_frames(mesh)
        out = (np.einsum("ij,ij->i", dirs[e], I[faces[e], elem[e]]) < 0) & (nb[faces[e], elem[e]] >= 0)
        idx = e[out]
        if len(idx):
            nf, nd = hinge(mesh, faces[idx], elem[idx], dirs[idx])
            bary[idx] = rebary_edge(mesh, faces[idx], elem[idx], bary[idx], nf)
            faces[idx], dirs[idx] = nf, nd
    iv = np.flatnonzero(kind == 2)
    if len(iv):
        f, c, d = _fan_directions(mesh, mesh.F[faces[iv], elem[iv]], alpha[iv])
        faces[iv], dirs[iv] = f, d
        bary[iv] = 0.0
        bary[iv, c] = 1.0
    return faces, bary, dirs


def rotate(mesh, faces, bary, dirs, angles):
    """Rotate tangent directions by ``angles`` (radians, CCW) at their points."""
    return chart_direction(mesh, faces, bary, chart_angle(mesh, faces, bary, dirs) + angles)


def signed_angle(mesh, faces_a, bary, dirs_a, faces_b, dirs_b):
    """Angle (k,) from direction a to direction b at the same surface points,
    wrapped to (-pi, pi].  ``bary`` is the point in ``faces_a``; b may be given
    in another face containing the point."""
    aa = chart_angle(mesh, faces_a, bary, dirs_a)
    pos = mesh.positions(faces_a, bary)
    bb = np.asarray(faces_b, np.int64)
    bary_b = np.clip(mesh.barycentric(bb, pos), 0.0, None)
    bary_b /= bary_b.sum(axis=1, keepdims=True)
    ab = chart_angle(mesh, bb, bary_b, dirs_b)
    d = (ab - aa + math.pi) % TWO_PI - math.pi
    return np.where(d <= -math.pi, d + TWO_PI, d)


def project_direction(mesh, faces, bary, vec):
    """Project 3D vectors onto the tangent planes at points; return a traceable
    (faces', bary', dirs') triple (the chart picks the face it points into)."""
    faces, bary = projection_faces(mesh, faces, bary, vec)
    t = np.asarray(vec, float)
    N = mesh.face_normals[faces]
    t = _unit(t - np.einsum("ij,ij->i", t, N)[:, None] * N)
    return chart_direction(mesh, faces, bary, chart_angle(mesh, faces, bary, t))


def projection_faces(mesh, faces, bary, vec):
    """(faces', bary') of the faces whose planes :func:`project_direction`
    projects ``vec`` into: the point's own face, or at a vertex the fan face
    whose corner wedge holds the vector."""
    faces = np.asarray(faces, np.int64).copy()
    bary = np.asarray(bary, float).copy()
    t = np.asarray(vec, float)
    kind, elem = classify(bary)
    iv = np.flatnonzero(kind == 2)
    if len(iv):
        f, c = _wedge_faces(mesh, mesh.F[faces[iv], elem[iv]], t[iv])
        faces[iv] = f
        bary[iv] = 0.0
        bary[iv, c] = 1.0
    return faces, bary


def _wedge_faces(mesh, verts, vecs):
    """(faces, corners) (k,) of the faces around vertices ``verts`` whose
    corner wedge holds ``vecs`` (after projection into that face's plane):
    the first such face in vertex-face order, else the best-aligned wedge."""
    offs, vf = mesh.vertex_faces
    uv, inv = np.unique(verts, return_inverse=True)
    cnt = offs[uv + 1] - offs[uv]
    W = int(cnt.max())
    j = np.arange(W)[None, :]
    valid = j < cnt[:, None]
    FA = vf[np.where(valid, offs[uv][:, None] + j, offs[uv][:, None])]
    CO = np.argmax(mesh.F[FA] == uv[:, None, None], axis=2)
    ff, cc, ok = FA[inv], CO[inv], valid[inv]
    V, F = mesh.V, mesh.F
    n = mesh.face_normals[ff]
    t = vecs[:, None, :] - np.einsum("kj,kwj->kw", vecs, n)[..., None] * n
    e1 = V[F[ff, (cc + 1) % 3]] - V[F[ff, cc]]
    e2 = V[F[ff, (cc + 2) % 3]] - V[F[ff, cc]]
    s1 = np.einsum("kwj,kwj->kw", np.cross(e1, t), n)
    s2 = np.einsum("kwj,kwj->kw", np.cross(t, e2), n)
    hold = ok & (s1 >= 0) & (s2 >= 0)
    score = np.minimum(s1 / np.linalg.norm(e1, axis=2), s2 / np.linalg.norm(e2, axis=2)) / \
        np.maximum(np.linalg.norm(t, axis=2), 1e-300)
    score = np.where(ok, score, -np.inf)
    i = np.where(hold.any(axis=1), np.argmax(hold, axis=1), np.argmax(score, axis=1))
    r = np.arange(len(verts))
    return ff[r, i], cc[r, i]


def _wedge_face(mesh, v, vec):
    """(face, corner) for one vertex (see :func:`_wedge_faces`)."""
    f, c = _wedge_faces(mesh, np.array([v]), np.asarray(vec, float)[None])
    return int(f[0]), int(c[0])


def face_angle(mesh, faces, dirs):
    """Angle of directions in the frame of their face (for persistence)."""
    X, Y, _ = mesh.face_frames
    faces = np.asarray(faces, np.int64)
    return np.arctan2(np.einsum("ij,ij->i", dirs, Y[faces]), np.einsum("ij,ij->i", dirs, X[faces]))


def face_direction(mesh, faces, angles):
    """Inverse of :func:`face_angle`."""
    X, Y, _ = mesh.face_frames
    faces = np.asarray(faces, np.int64)
    a = np.asarray(angles, float)
    return np.cos(a)[:, None] * X[faces] + np.sin(a)[:, None] * Y[faces]
