# SPDX-License-Identifier: GPL-3.0-or-later
"""A numpy-only multi-finger test hand (no bpy): a palm and four fingers
(thumb, index, middle, ring) of three phalanges each, skinned by LBS.

The skin is ONE closed, connected, outward-oriented triangle mesh: marching
cubes (libigl) of a smooth union of a rounded-box palm and one capsule per
phalanx, so the geometry core (geodesics, atlas) can use it too.  Units are
metres, in the hand's frame: the wrist at the origin, fingers along +Y, the
palm facing -Z (as the default hand).  Bone frames follow Blender: Y along
the bone, Z toward the palm side, so +X rotations flex a finger.

DOFs (22): palm location xyz + rotation xyz (the root), per finger its base
joint X (flexion) and Z (abduction), the middle and end joints X.
``toy_hand(finger_scale=1.2)`` gives a target with longer fingers.
"""
import functools

import numpy as np

from contact_edit_ext.solvers.rig import Dof, Rig

FINGERS = {   # name: (base, direction, palm side, phalanx lengths, radius, bounds per joint)
    "thumb": ((-0.030, 0.022, -0.008), (-0.60, 0.75, -0.30), (0.70, 0.10, -0.70), (0.034, 0.027, 0.023), 0.0095,
              [((-0.4, 1.0), (-0.6, 0.6)), (-0.2, 1.0), (-0.2, 1.3)]),
    "index": ((-0.021, 0.080, 0.0), (-0.08, 1.0, 0.0), (0.0, 0.0, -1.0), (0.040, 0.025, 0.020), 0.0080,
              [((-0.3, 1.6), (-0.35, 0.35)), (-0.1, 1.8), (-0.1, 1.4)]),
    "middle": ((0.0, 0.083, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (0.044, 0.028, 0.021), 0.0082,
               [((-0.3, 1.6), (-0.35, 0.35)), (-0.1, 1.8), (-0.1, 1.4)]),
    "ring": ((0.021, 0.079, 0.0), (0.08, 1.0, 0.0), (0.0, 0.0, -1.0), (0.040, 0.026, 0.020), 0.0078,
             [((-0.3, 1.6), (-0.35, 0.35)), (-0.1, 1.8), (-0.1, 1.4)]),
}
PALM_CENTER = np.array([0.0, 0.042, 0.0])
PALM_HALF = np.array([0.024, 0.040, 0.005])     # inner box; rounded by PALM_ROUND
PALM_ROUND = 0.007
TAPER = 0.9


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _frame(head, y, z):
    y = _unit(y)
    z = np.asarray(z, float) - y * (np.asarray(z, float) @ y)
    z = z / np.linalg.norm(z)
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = np.cross(y, z), y, z, head
    return M


def _segment_distance(P, a, b):
    ab = b - a
    t = np.clip(((P - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * ab), axis=1)


def _palm_sdf(P):
    q = np.abs(P - PALM_CENTER) - PALM_HALF
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0) - PALM_ROUND


def skeleton(finger_scale=1.0, fingers=tuple(FINGERS)):
    """Bones as dicts (name, parent index, head, tail, z, radius, bounds)."""
    bones = [dict(name="palm", parent=-1, head=np.zeros(3), tail=np.array([0.0, 0.08, 0.0]),
                  z=np.array([0.0, 0.0, -1.0]), radius=None, bounds=None)]
    for name in fingers:
        base, direction, side, lengths, radius, bounds = FINGERS[name]
        d = _unit(direction)
        p = np.asarray(base, float)
        parent = 0
        for s, (L, bnd) in enumerate(zip(lengths, bounds)):
            tail = p + d * L * finger_scale
            bones.append(dict(name=f"{name}.{s + 1}", parent=parent, head=p.copy(), tail=tail,
                              z=np.asarray(side, float), radius=radius * TAPER ** s, bounds=bnd))
            parent, p = len(bones) - 1, tail
    return bones


def _skin(bones, h):
    import igl
    import trimesh
    segs = [(b["head"], b["tail"], b["radius"]) for b in bones[1:]]
    lo = np.minimum.reduce([np.minimum(a, b) - r for a, b, r in segs] + [PALM_CENTER - PALM_HALF - PALM_ROUND])
    hi = np.maximum.reduce([np.maximum(a, b) + r for a, b, r in segs] + [PALM_CENTER + PALM_HALF + PALM_ROUND])
    lo, hi = lo - 2 * h, hi + 2 * h
    n = np.ceil((hi - lo) / h).astype(int) + 1
    gx, gy, gz = (lo[i] + h * np.arange(n[i]) for i in range(3))
    Z, Y, X = np.meshgrid(gz, gy, gx, indexing="ij")            # x fastest, as igl wants
    G = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    S = _palm_sdf(G)
    k = 0.004                                                   # smooth-union radius (polynomial smin)
    for a, b, r in segs:
        d = _segment_distance(G, a, b) - r
        t = np.clip(0.5 + 0.5 * (d - S) / k, 0.0, 1.0)
        S = d * (1 - t) + S * t - k * t * (1 - t)
    S += 1e-7 * np.cos(1e3 * G[:, 0] + 2e3 * G[:, 1])           # no grid value exactly on the surface
    V, F, _ = igl.marching_cubes(S, G, int(n[0]), int(n[1]), int(n[2]), 0.0)
    m = trimesh.Trimesh(V, F, process=True)
    m.remove_unreferenced_vertices()
    if m.volume < 0:
        m.invert()
    parts = m.split(only_watertight=False)
    if len(parts) > 1:
        m = max(parts, key=lambda p: len(p.faces))
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64), np.asarray(m.vertex_normals, float)


def _weights(V, bones, softness=0.0025):
    B = len(bones)
    d = np.empty((len(V), B))
    d[:, 0] = _palm_sdf(V)
    for i, b in enumerate(bones[1:], start=1):
        d[:, i] = _segment_distance(V, b["head"], b["tail"]) - b["radius"]
    W = np.exp(-(d - d.min(axis=1, keepdims=True)) / softness)
    W[W < 1e-3] = 0.0
    return W / W.sum(axis=1, keepdims=True)


@functools.lru_cache(maxsize=8)
def toy_hand(finger_scale=1.0, fingers=tuple(FINGERS), h=0.003):
    """The toy hand as a :class:`Rig` (22 DOFs with four fingers); its rest
    pose is theta = 0.  Cached: do not modify the returned rig."""
    bones = skeleton(finger_scale, fingers)
    names = [b["name"] for b in bones]
    parent = [b["parent"] for b in bones]
    rest = np.array([_frame(b["head"], b["tail"] - b["head"], b["z"]) for b in bones])
    dofs = [Dof(0, "loc", a, f"palm.loc.{'XYZ'[a]}") for a in range(3)]
    dofs += [Dof(0, "rot", a, f"palm.rot.{'XYZ'[a]}") for a in range(3)]
    lo, hi = [-2.0] * 3 + [-np.pi] * 3, [2.0] * 3 + [np.pi] * 3
    for i, b in enumerate(bones[1:], start=1):
        bnd = b["bounds"]
        if isinstance(bnd[0], tuple):
            for axis, (l, u) in zip((0, 2), bnd):
                dofs.append(Dof(i, "rot", axis, f"{b['name']}.rot.{'XYZ'[axis]}"))
                lo.append(l)
                hi.append(u)
        else:
            dofs.append(Dof(i, "rot", 0, f"{b['name']}.rot.X"))
            lo.append(bnd[0])
            hi.append(bnd[1])
    V, F, N = _skin(bones, h)
    W = _weights(V, bones)
    B = len(bones)
    zeros, ones = np.zeros((B, 3)), np.ones((B, 3))
    return Rig(names, parent, rest, ["XYZ"] * B, zeros, zeros, ones, dofs, lo, hi, np.zeros(len(dofs)),
               np.eye(4), V, N, W, faces=F)


def finger_names(rig):
    return sorted({n.split(".")[0] for n in rig.names[1:]}, key=list(FINGERS).index)


def _vertex_points(rig, vertices):
    """(faces, bary) one-hot surface points at the given skin vertices."""
    vertices = np.asarray(vertices, np.int64)
    faces = np.empty(len(vertices), np.int64)
    bary = np.zeros((len(vertices), 3))
    for i, v in enumerate(vertices):
        f, c = np.argwhere(rig.faces == v)[0]
        faces[i] = f
        bary[i, c] = 1.0
    return faces, bary


def tip_points(rig):
    """One surface point per finger at its tip (the skin vertex farthest
    along the distal bone), in finger order: (faces, bary)."""
    out = []
    dom = rig.dominant_bone()
    for name in finger_names(rig):
        b = rig.names.index(f"{name}.3")
        M = rig.rest[b]
        own = np.flatnonzero(dom == b)
        out.append(int(own[np.argmax((rig.X[own] - M[:3, 3]) @ M[:3, 1])]))
    return _vertex_points(rig, out)


def palm_point(rig):
    """A surface point at the palm centre on the palm side: (faces, bary)."""
    c = PALM_CENTER + np.array([0.0, 0.0, -0.02])
    return _vertex_points(rig, [int(np.argmin(np.linalg.norm(rig.X - c, axis=1)))])


def marker_points(rig):
    """Virtual markers: the tips, the back of each base joint, the palm's
    back corners and the wrist (vertices nearest to those places)."""
    want = []
    for name in finger_names(rig):
        for s in (1, 3):
            M = rig.rest[rig.names.index(f"{name}.{s}")]
            want.append(M[:3, 3] - 0.01 * M[:3, 2] + (0.02 if s == 3 else 0.0) * M[:3, 1])
    for x, y in ((-0.025, 0.01), (0.025, 0.01), (-0.02, 0.07), (0.02, 0.07), (0.0, 0.04)):
        want.append(np.array([x, y, 0.015]))
    idx = [int(np.argmin(np.linalg.norm(rig.X - w, axis=1))) for w in want]
    return _vertex_points(rig, list(dict.fromkeys(idx)))


def pad_points(rig, n_per_finger=40, seed=0, segments=(2, 3)):
    """Contact candidates: surface points (faces, bary) on the palm side of
    each finger's phalanges ``segments`` (2 middle, 3 distal; faces whose
    dominant bone is that phalanx and whose normal faces the bone's Z), and
    their groups (the finger index)."""
    rng = np.random.default_rng(seed)
    dom = rig.dominant_bone()
    faces, groups = [], []
    fn = np.cross(rig.X[rig.faces[:, 1]] - rig.X[rig.faces[:, 0]], rig.X[rig.faces[:, 2]] - rig.X[rig.faces[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    fdom = dom[rig.faces[:, 0]]
    for g, name in enumerate(finger_names(rig)):
        for s in segments:
            b = rig.names.index(f"{name}.{s}")
            cand = np.flatnonzero((fdom == b) & (fn @ rig.rest[b][:3, 2] > 0.5))
            pick = rng.choice(cand, size=min(len(cand), n_per_finger // len(segments)), replace=False)
            faces.append(pick)
            groups.append(np.full(len(pick), g))
    faces = np.concatenate(faces)
    return faces, rng.dirichlet([2, 2, 2], len(faces)), np.concatenate(groups)


def grasp_thetas(rig, F, seed=0, amplitude=1.0):
    """F smoothly varying poses (F, D): the root translates and turns, the
    fingers close and open (within the bounds)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, F)
    th = np.zeros((F, rig.n_dofs))
    th[:, 0:3] = np.outer(np.sin(np.pi * t), [0.03, -0.02, 0.05]) + np.array([0.1, 0.05, 0.2])
    th[:, 3:6] = np.outer(t, [0.3, -0.2, 0.4]) + np.array([0.1, 0.0, -0.1])
    close = amplitude * (0.3 + 0.5 * np.sin(np.pi * t))
    for k, d in enumerate(rig.dofs[6:], start=6):
        lo, hi = rig.lower[k], rig.upper[k]
        if d.axis == 0:                                        # flexion
            th[:, k] = lo + (hi - lo) * (0.15 + rng.uniform(0.2, 0.4) * close)
        else:                                                  # abduction
            th[:, k] = rng.uniform(-0.25, 0.25) * (hi - lo) * close
    return th


def _barycentric(P, A, B, C):
    v0, v1, v2 = B - A, C - A, P - A
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    b = np.clip(np.column_stack([1 - v - w, v, w]), 0.0, 1.0)
    return b / b.sum(axis=1, keepdims=True)


def transfer_points(source, target, faces, bary, stretch=False):
    """A stand-in for the atlas between two toy hands of different finger
    proportions: each point keeps its coordinates in its dominant bone's
    frame relative to the bone's midpoint (``stretch``: scaled along the
    bone by the bones' length ratio instead), and lands on the closest point
    of the target's rest skin.  (faces, bary) on the target."""
    import igl
    idx = source.faces[faces]
    X = np.einsum("nc,ncd->nd", bary, source.X[idx])
    Wb = np.einsum("nc,ncb->nb", bary, source.W[idx])
    bone = np.argmax(Wb, axis=1)
    out = np.empty_like(X)
    for b in np.unique(bone):
        sel = bone == b
        Ms, Mt = source.rest[b], target.rest[b]
        local = (X[sel] - Ms[:3, 3]) @ Ms[:3, :3]
        ls, lt = _bone_length(source, b), _bone_length(target, b)
        if stretch:
            local[:, 1] *= lt / ls
        else:
            local[:, 1] += 0.5 * (lt - ls)
        out[sel] = local @ Mt[:3, :3].T + Mt[:3, 3]
    tree = igl.AABB()
    tree.init(target.X, target.faces)
    _, f, C = tree.squared_distance(target.X, target.faces, out)
    f = f.astype(np.int64)
    T = target.X[target.faces[f]]
    return f, _barycentric(C, T[:, 0], T[:, 1], T[:, 2])


def _bone_length(rig, b):
    """Rest length of bone b (its head to its first child's head; the
    distal phalanges and the palm use their skeleton tail)."""
    kids = [c for c in range(len(rig.names)) if rig.parent[c] == b]
    if kids:
        return float(np.linalg.norm(rig.rest[kids[0]][:3, 3] - rig.rest[b][:3, 3]))
    name, s = rig.names[b].split(".")
    scale = np.linalg.norm(rig.rest[b][:3, 3] - rig.rest[rig.parent[b]][:3, 3]) / \
        (FINGERS[name][3][int(s) - 2])
    return float(FINGERS[name][3][int(s) - 1] * scale)
