# SPDX-License-Identifier: GPL-3.0-or-later
"""A numpy-only articulated finger for solver tests (no bpy)."""
import numpy as np

from contact_edit_ext.solvers.rig import Dof, Rig


def _frame(head, y, z):
    y = np.asarray(y, float) / np.linalg.norm(y)
    z = np.asarray(z, float)
    z = z - y * (z @ y)
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = x, y, z, head
    return M


def finger_rig(lengths=(0.04, 0.03, 0.025), radius=0.008, orders=("XYZ", "ZXY", "XYZ", "YZX"),
               arm_world=None, seed=0):
    """Root + three phalanges along +Y; skin = a closed capsule-ish tube.

    DOFs: root location xyz + rotation xyz, each phalanx X (flexion) and the
    first one also Z (abduction)."""
    import trimesh
    rng = np.random.default_rng(seed)
    heads = [np.zeros(3)]
    for L in lengths:
        heads.append(heads[-1] + np.array([0.0, L, 0.0]))
    rest = [_frame([0, -0.01, 0], [0, 1, 0], [0, 0, -1])]
    for i in range(len(lengths)):
        roll = rng.uniform(-0.3, 0.3)
        rest.append(_frame(heads[i], [0, 1, 0], [np.sin(roll), 0, -np.cos(roll)]))
    names = ["root"] + [f"p{i}" for i in range(len(lengths))]
    parent = [-1, 0, 1, 2][: len(names)]
    B = len(names)
    dofs = [Dof(0, "loc", a, f"root.loc.{a}") for a in range(3)]
    dofs += [Dof(0, "rot", a, f"root.rot.{a}") for a in range(3)]
    lo, hi = [-0.5] * 3 + [-np.pi] * 3, [0.5] * 3 + [np.pi] * 3
    for b in range(1, B):
        dofs.append(Dof(b, "rot", 0, f"p{b}.rot.X"))
        lo.append(-0.3)
        hi.append(1.6)
        if b == 1:
            dofs.append(Dof(b, "rot", 2, f"p{b}.rot.Z"))
            lo.append(-0.4)
            hi.append(0.4)
    total = sum(lengths)
    cap = trimesh.creation.capsule(height=total, radius=radius, count=[32, 32])
    V = np.asarray(cap.vertices, float)[:, [0, 2, 1]]       # along +Y
    V[:, 1] -= V[:, 1].min() + radius - 0.002
    F = np.asarray(cap.faces)[:, [0, 2, 1]]                  # keep outward orientation after the swap
    m = trimesh.Trimesh(V, F, process=False)
    Nrm = np.asarray(m.vertex_normals, float)
    W = np.zeros((len(V), B))
    for b in range(1, B):
        a, c = heads[b - 1], heads[b]
        t = np.clip((V[:, 1] - a[1]) / (c[1] - a[1]), 0, 1)
        d = np.linalg.norm(V - (a + t[:, None] * (c - a)), axis=1)
        W[:, b] = np.exp(-d / 0.004)
    W[:, 0] = np.exp(-np.maximum(-V[:, 1], 0) / 0.004) * (V[:, 1] < 0.0) + 1e-6
    W /= W.sum(axis=1, keepdims=True)
    order = list(orders[:B])
    zeros = np.zeros((B, 3))
    scale = np.ones((B, 3))
    scale[2] = (1.0, 1.1, 0.95)                               # a non-uniform locked scale channel
    return Rig(names, parent, np.array(rest), order, zeros, zeros, scale, dofs, lo, hi,
               np.zeros(len(dofs)), np.eye(4) if arm_world is None else arm_world, V, Nrm, W, faces=F)


def random_points(rig, n, seed=1):
    rng = np.random.default_rng(seed)
    f = rng.integers(0, len(rig.faces), n)
    b = rng.dirichlet([1, 1, 1], n)
    return f, b
