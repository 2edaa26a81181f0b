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


def _fan_angle(mesh, fan, f, d):
    """Fan angle of direction d (3D) at the fan's vertex; d is matched to the
    wedge of the fan face it points into (d need not lie exactly in face f)."""
    V, F = mesh.V, mesh.F
    best = None
    for i, (ff, c) in enumerate(zip(fan.faces, fan.corners)):
        n = mesh.face_normals[ff]
        dp = d - float(d @ n) * n
        e = V[F[ff, (c + 1) % 3]] - V[F[ff, c]]
        e = e / np.linalg.norm(e)
        beta = math.atan2(float(np.cross(e, dp) @ n), float(e @ dp))
        width = fan.offsets[i + 1] - fan.offsets[i]
        inside = -1e-9 <= beta <= width + 1e-9
        score = (ff == f, inside, float(np.linalg.norm(dp)))
        if inside and (best is None or score > best[0]):
            best = (score, fan.offsets[i] + min(max(beta, 0.0), width))
    if best is None:     # outside every wedge (only at a boundary vertex): its first side
        return 0.0
    return best[1] * fan.scale


def _fan_direction(mesh, fan, alpha):
    if fan.boundary:
        b = min(max(alpha, 0.0), fan.total)
    else:
        b = (alpha % TWO_PI) / fan.scale
    i = int(np.clip(np.searchsorted(fan.offsets, b, side="right") - 1, 0, len(fan.faces) - 1))
    f, c = int(fan.faces[i]), int(fan.corners[i])
    V, F = mesh.V, mesh.F
    e = V[F[f, (c + 1) % 3]] - V[F[f, c]]
    e /= np.linalg.norm(e)
    n = mesh.face_normals[f]
    beta = b - fan.offsets[i]
    return f, c, math.cos(beta) * e + math.sin(beta) * np.cross(n, e)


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
    for i in np.flatnonzero(kind == 2):
        v = int(mesh.F[faces[i], elem[i]])
        alpha[i] = _fan_angle(mesh, vertex_fan(mesh, v), int(faces[i]), dirs[i])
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
    for i in np.flatnonzero(kind == 2):
        v = int(mesh.F[faces[i], elem[i]])
        f, c, d = _fan_direction(mesh, vertex_fan(mesh, v), float(alpha[i]))
        faces[i], dirs[i] = f, d
        bary[i] = 0.0
        bary[i, c] = 1.0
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
    for i in np.flatnonzero(kind == 2):
        v = int(mesh.F[faces[i], elem[i]])
        f, c = _wedge_face(mesh, v, t[i])
        faces[i] = f
        bary[i] = 0.0
        bary[i, c] = 1.0
    return faces, bary


def _wedge_face(mesh, v, vec):
    """(face, corner) of the face around vertex v whose corner wedge holds
    the direction ``vec`` (after projection into that face's plane); the
    best-aligned wedge when none holds it exactly."""
    offs, vf = mesh.vertex_faces
    best, best_score = None, -np.inf
    for f in vf[offs[v]:offs[v + 1]]:
        c = int(np.flatnonzero(mesh.F[f] == v)[0])
        n = mesh.face_normals[f]
        t = vec - (vec @ n) * n
        e1 = mesh.V[mesh.F[f, (c + 1) % 3]] - mesh.V[v]
        e2 = mesh.V[mesh.F[f, (c + 2) % 3]] - mesh.V[v]
        s1, s2 = np.cross(e1, t) @ n, np.cross(t, e2) @ n
        if s1 >= 0 and s2 >= 0:
            return int(f), c
        score = min(s1 / np.linalg.norm(e1), s2 / np.linalg.norm(e2)) / max(np.linalg.norm(t), 1e-300)
        if score > best_score:
            best, best_score = (int(f), c), score
    return best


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
