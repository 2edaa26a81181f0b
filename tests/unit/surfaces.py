# SPDX-License-Identifier: GPL-3.0-or-later
"""Analytic and irregular test surfaces (V, F) built with numpy/scipy only."""
import numpy as np
from scipy.spatial import ConvexHull, Delaunay


def grid(n=40, size=2.0, jitter=0.3, seed=0):
    """Irregularly triangulated square [-size/2, size/2]^2 in z = 0 (normal +z)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(t, t)
    P = np.column_stack([X.ravel(), Y.ravel()])
    step = size / (n - 1)
    inner = (np.abs(P) < size / 2 - 1e-9).all(axis=1)
    P[inner] += rng.uniform(-jitter, jitter, (inner.sum(), 2)) * step
    F = Delaunay(P).simplices
    V = np.column_stack([P, np.zeros(len(P))])
    return V, orient(V, F, np.array([0, 0, 1.0]))


def orient(V, F, up):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = n @ up < 0
    F = F.copy()
    F[flip] = F[flip][:, [0, 2, 1]]
    return F


def bumpy_plane(n=50, size=2.0, seed=1):
    V, F = grid(n, size, jitter=0.35, seed=seed)
    x, y = V[:, 0], V[:, 1]
    V[:, 2] = 0.08 * np.sin(3 * x) * np.cos(2 * y) + 0.03 * np.sin(7 * x + 5 * y)
    return V, F


def sphere_points(n, seed=None):
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5 ** 0.5) * i
    P = np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    if seed is not None:
        rng = np.random.default_rng(seed)
        P += rng.normal(0, 0.15 / np.sqrt(n), P.shape)
        P /= np.linalg.norm(P, axis=1, keepdims=True)
    return P


def hull_sphere(n, seed=None):
    """Sphere triangulated as the convex hull of (jittered) Fibonacci points."""
    P = sphere_points(n, seed)
    F = ConvexHull(P).simplices
    n_ = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    flip = np.einsum("ij,ij->i", n_, P[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return P, F


def icosphere(sub=4):
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=sub)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def bump(P, amp=0.08):
    """Smooth radial bumps of a unit-sphere point set (same function for any sampling)."""
    d = P / np.linalg.norm(P, axis=1, keepdims=True)
    r = 1 + amp * np.sin(3 * d[:, 0]) * np.cos(2 * d[:, 1]) + 0.5 * amp * d[:, 2] ** 2
    return d * r[:, None]


def cylinder(radius=0.5, height=3.0, n_around=96, n_up=None):
    """Open cylinder about the z axis, well-shaped triangles, normals outward."""
    step = 2 * np.pi * radius / n_around
    n_up = n_up or int(round(height / step)) + 1
    a = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(-height / 2, height / 2, n_up)
    A, Z = np.meshgrid(a, z)
    A = A + (np.arange(n_up)[:, None] % 2) * (np.pi / n_around)   # staggered rows
    V = np.column_stack([radius * np.cos(A.ravel()), radius * np.sin(A.ravel()), Z.ravel()])
    idx = np.arange(n_up * n_around).reshape(n_up, n_around)
    F = []
    for i in range(n_up - 1):
        for j in range(n_around):
            a0, a1 = idx[i, j], idx[i, (j + 1) % n_around]
            b0, b1 = idx[i + 1, j], idx[i + 1, (j + 1) % n_around]
            if i % 2 == 0:
                F += [[a0, a1, b0], [a1, b1, b0]]
            else:
                F += [[a0, b1, b0], [a0, a1, b1]]
    F = np.array(F)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    c = V[F].mean(axis=1)
    c[:, 2] = 0
    flip = np.einsum("ij,ij->i", n, c) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return V, F


def torus(R=1.0, r=0.35, nu=96, nv=40):
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    V = np.column_stack([((R + r * np.cos(W)) * np.cos(U)).ravel(),
                         ((R + r * np.cos(W)) * np.sin(U)).ravel(), (r * np.sin(W)).ravel()])
    idx = np.arange(nu * nv).reshape(nu, nv)
    F = []
    for i in range(nu):
        for j in range(nv):
            a, b = idx[i, j], idx[(i + 1) % nu, j]
            c, d = idx[(i + 1) % nu, (j + 1) % nv], idx[i, (j + 1) % nv]
            F += [[a, b, c], [a, c, d]]
    return V, np.array(F)


def random_points(mesh, center, radius, n, seed=0, metric=None):
    """n random surface points within Euclidean ``radius`` of ``center``."""
    rng = np.random.default_rng(seed)
    P = mesh.positions(np.arange(mesh.n_faces), np.full((mesh.n_faces, 3), 1 / 3))
    near = np.flatnonzero(np.linalg.norm(P - center, axis=1) < radius)
    f = rng.choice(near, n)
    b = rng.dirichlet([1, 1, 1], n)
    keep = np.linalg.norm(mesh.positions(f, b) - center, axis=1) < radius
    return f[keep], b[keep]


def tentacle_case(R1=0.5, R2=0.65, turns=1.2, pitch_angle=0.35, n=1500, seed=0):
    """Fig. 4.8/4.10: a helical strip on a radius-R1 cylinder and its
    isometric image on a radius-R2 one.  Returns a dict: src/tgt SurfaceMesh,
    (faces, bary) of the strip, 7 axis points along it, transfer start and
    toward points on tgt, and the expected target positions."""
    from contact_edit_ext.contact_edit import SurfaceMesh
    src = SurfaceMesh(*cylinder(R1, 3.0, 96))
    tgt = SurfaceMesh(*cylinder(R2, 3.0, 120))
    rng = np.random.default_rng(seed)
    L, ang = turns * 2 * np.pi * R1, pitch_angle
    s, w = rng.uniform(0, L, n), rng.uniform(-0.06, 0.06, n)
    u, z = s * np.cos(ang) - w * np.sin(ang), s * np.sin(ang) + w * np.cos(ang) - 0.5

    def on(R, u, z):
        return np.column_stack([R * np.cos(u / R), R * np.sin(u / R), z])

    def pt(mesh, xyz):
        f, b = mesh.closest_points([xyz])
        return int(f[0]), b[0]
    axis = [pt(src, on(R1, np.array([t * np.cos(ang)]), np.array([t * np.sin(ang) - 0.5]))[0])
            for t in np.linspace(0, L, 7)]
    return dict(src=src, tgt=tgt, points=src.closest_points(on(R1, u, z)), axis=axis,
                start=pt(tgt, on(R2, np.array([0.0]), np.array([-0.5]))[0]),
                toward=pt(tgt, on(R2, np.array([0.1 * np.cos(ang)]), np.array([0.1 * np.sin(ang) - 0.5]))[0]),
                want=on(R2, u, z))
