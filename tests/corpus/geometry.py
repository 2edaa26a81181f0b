# SPDX-License-Identifier: GPL-3.0-or-later
"""Valid but hard meshes: what users' scans and wrappers look like, made
procedurally (seeded) so no public scan is needed.

* :func:`coarse_bumpy` - a few thousand irregular faces, strong curvature;
* :func:`genus` - a plate with ``g`` holes (a genus-g sculpture), marching cubes;
* :func:`wrapper_hand` - the voxel wrapper of a multi-part hand (capsule
  palm, four three-phalanx fingers and a thumb whose parts almost touch;
  adjacent fingers 0.06 apart), marching cubes, ~12k faces.

Each returns float64 (n,3) vertices and int64 (m,3) faces of a closed,
consistently oriented manifold that ``SurfaceMesh`` accepts.  Units: about
1 (the blobs have radius ~1; the hand is ~10 long).
"""
import numpy as np
from scipy.spatial import ConvexHull


def _hull_sphere(n, rng):
    P = rng.normal(size=(n, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    F = ConvexHull(P).simplices.astype(np.int64)
    c = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    flip = np.einsum("ij,ij->i", c, P[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return P, F


def coarse_bumpy(n_vertices=2500, amp=0.35, lobes=14, seed=0):
    """A coarse, irregular blob with strong bumps (~2 n_vertices faces).

    Irregular: vertices are random points on the sphere (convex hull), so
    triangles vary in size and shape; bumpy: ``lobes`` Gaussian bumps and
    dents of relative height up to ``amp``.
    """
    rng = np.random.default_rng(seed)
    P, F = _hull_sphere(n_vertices, rng)
    C = rng.normal(size=(lobes, 3))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    h = rng.uniform(-amp, amp, lobes)
    w = rng.uniform(0.25, 0.6, lobes)
    d2 = ((P[:, None, :] - C[None]) ** 2).sum(axis=2)
    r = 1.0 + (h * np.exp(-d2 / (2 * w ** 2))).sum(axis=1)
    return P * r[:, None], F


def _grid(lo, hi, res):
    xs = [np.linspace(lo[i], hi[i], res[i]) for i in range(3)]
    Z, Y, X = np.meshgrid(xs[2], xs[1], xs[0], indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


def _marching(sdf, lo, hi, cell):
    import igl
    lo = np.asarray(lo, float) - 2 * cell
    hi = np.asarray(hi, float) + 2 * cell
    res = np.ceil((hi - lo) / cell).astype(int) + 1
    GV = _grid(lo, hi, res)
    S = sdf(GV)
    V, F, _ = igl.marching_cubes(S, GV, int(res[0]), int(res[1]), int(res[2]), 0.0)
    return _clean(V, np.asarray(F, np.int64))


def _clean(V, F):
    """Weld marching-cubes duplicates, drop faces that collapsed and
    unreferenced vertices, orient outward (largest component kept)."""
    import igl

    h = np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).mean()
    key = np.round(V / (1e-3 * h)).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    F = inv.reshape(-1)[F]
    V = V[first]
    ok = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    F = F[ok]
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    area = np.linalg.norm(np.cross(e1, e2), axis=1)
    F = F[area > 1e-6 * h * h]
    srt = np.sort(F, axis=1)
    _, keep = np.unique(srt, axis=0, return_index=True)
    F = F[np.sort(keep)]
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    V, F = V[used], remap[F]
    C = np.asarray(igl.orientable_patches(F)).reshape(-1)
    F = F[C == np.argmax(np.bincount(C))]              # largest piece
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    V, F = V[used], remap[F]
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum()
    if vol < 0:
        F = F[:, [0, 2, 1]]
    return V, np.ascontiguousarray(F, np.int64)


def genus(g=4, cell=0.09, seed=0):
    """A rounded plate with ``g`` through-holes (genus g), marching cubes at
    ``cell`` (coarse: a few thousand faces at the default)."""
    rng = np.random.default_rng(seed)
    L = 1.2 * g
    cx = np.linspace(-L / 2 + 0.6, L / 2 - 0.6, g)
    cy = rng.uniform(-0.15, 0.15, g)

    def sdf(P):
        x, y, z = P[:, 0], P[:, 1], P[:, 2]
        # rounded box |x| < L/2, |y| < 0.8, |z| < 0.25
        q = np.abs(np.column_stack([x, y, z])) - np.array([L / 2, 0.8, 0.25])
        box = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0) - 0.15
        holes = np.min(np.stack([np.hypot(x - a, y - b) - 0.32 for a, b in zip(cx, cy)]), axis=0)
        return np.maximum(box, -holes)
    return _marching(sdf, (-L / 2 - 0.5, -1.2, -0.6), (L / 2 + 0.5, 1.2, 0.6), cell)


def _capsule(P, a, b, r):
    ab = b - a
    t = np.clip(((P - a) @ ab) / max(ab @ ab, 1e-12), 0, 1)
    return np.linalg.norm(P - (a + t[:, None] * ab), axis=1) - r


def hand_parts(gap=0.15):
    """Capsules (a, b, radius) of a simple multi-part hand: a palm box-ish
    capsule pair and four three-phalanx fingers plus a thumb, the phalanges
    separated by ``gap`` (rigid parts that do not touch)."""
    parts = [(np.array([-1.5, 0, 0.]), np.array([1.5, 0, 0.]), 1.2),
             (np.array([-1.5, 2.0, 0.]), np.array([1.5, 2.0, 0.]), 1.2)]
    for i, x in enumerate((-1.8, -0.6, 0.6, 1.8)):
        y = 3.1 + gap                  # the palm's top is at y ~3.2: the fingers almost touch it
        for L in (1.6, 1.1, 0.9):
            parts.append((np.array([x, y + 0.45, 0.]), np.array([x, y + L - 0.45, 0.]), 0.45))
            y += L + gap
    a = np.array([-2.6, -0.2, 0.])
    for L in (1.3, 1.0):
        b = a + L * np.array([-0.7, 0.7, 0.])
        parts.append((a, b, 0.5))
        a = b + gap * np.array([-0.7, 0.7, 0.])
    return parts


def wrapper_hand(cell=0.18, offset=0.12, gap=0.15):
    """The voxel wrapper of :func:`hand_parts`: the union of the parts
    grown by ``offset`` (so the gaps between the parts close and the hand
    is one piece), remeshed at ``cell``."""
    parts = hand_parts(gap)

    def sdf(P):
        return np.min(np.stack([_capsule(P, a, b, r) for a, b, r in parts]), axis=0) - offset
    return _marching(sdf, (-5.0, -1.6, -1.6), (3.0, 10.5, 1.6), cell)


ALL = {
    "coarse_bumpy": lambda seed=0: coarse_bumpy(seed=seed),
    "genus4": lambda seed=0: genus(4, seed=seed),
    "wrapper_hand": lambda seed=0: wrapper_hand(),
}
