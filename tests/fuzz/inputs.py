# SPDX-License-Identifier: GPL-3.0-or-later
"""Seeded inputs for the fuzz cases: meshes (the corpus, cached per process),
painted patches and random surface points.

Everything is a pure function of its arguments and seed, so a case is
reproduced by ``(class, seed)`` alone.
"""
import functools

import numpy as np

from contact_edit_ext.contact_edit import SurfaceMesh
from corpus import defects, geometry

# valid meshes the operations run on (name -> builder); the real-hand
# wrapper joins when ../shared is present
MESHES = {
    "small_bumpy": lambda: geometry.coarse_bumpy(n_vertices=500, amp=0.35, lobes=10, seed=3),
    "coarse_bumpy": lambda: geometry.ALL["coarse_bumpy"](),
    "genus4": lambda: geometry.ALL["genus4"](),
    "wrapper_hand": lambda: geometry.ALL["wrapper_hand"](),
    "sliver_3e-6": lambda: defects.sliver(0, 3e-6)[:2],
    "repaired_ngon": lambda: "repaired",
    "repaired_nonmanifold": lambda: "repaired",
    "components": lambda: defects.DEFECTS["components"](0)[:2],
}
HARD = ("coarse_bumpy", "genus4", "wrapper_hand")


@functools.lru_cache(maxsize=None)
def mesh(name):
    """A SurfaceMesh of the corpus (cached: one per process)."""
    if name == "allegro_wrapper":
        got = defects.real_hand_wrapper("allegro", cells=45)
        if got is None:
            name = "wrapper_hand"
        else:
            return SurfaceMesh(*got[:2])
    if name.startswith("repaired_"):    # the repair path's output must run everything
        defect = {"repaired_ngon": "ngon_fan", "repaired_nonmanifold": "nonmanifold_vertex"}[name]
        return SurfaceMesh.repaired(*defects.DEFECTS[defect](0)[:2])
    V, F = MESHES[name]()
    return SurfaceMesh(V, F)


def mesh_names():
    names = list(MESHES)
    if defects.HANDS.exists():
        names.append("allegro_wrapper")
    return names


def pick_mesh(seed, names=None):
    names = names or mesh_names()
    return names[seed % len(names)]


def patch_points(m, seed, n=None, connected=False):
    """A painted dab: about ``n`` (default 40-160) surface points jittered
    around the vertices nearest a random surface point of the largest
    component - nearest in space (as a brush paints: it may reach across a
    gap, e.g. onto the next finger) or, with ``connected``, along the edge
    graph (one island).  Returns (faces, bary)."""
    rng = np.random.default_rng(seed)
    n = int(n or rng.integers(40, 160))
    h = m.mean_edge_length
    comp = m.components
    big = np.argmax(np.bincount(comp))
    cand = np.flatnonzero(comp == big)
    f0 = int(rng.choice(cand))
    c = m.positions([f0], [[1 / 3] * 3])[0]
    if connected:
        from scipy.sparse.csgraph import dijkstra
        d = dijkstra(m.edge_graph, indices=int(m.F[f0, 0]), limit=4 * np.sqrt(n) * h)
        on = np.flatnonzero(np.isfinite(d))
        d = d[on]
    else:
        on = np.unique(m.F[cand])
        d = np.linalg.norm(m.V[on] - c, axis=1)
    near = on[np.argsort(d)[:n]]
    P = m.V[near] + rng.normal(scale=0.2 * h, size=(len(near), 3))
    f, b = m.closest_points(P)
    keep = comp[f] == big
    return f[keep], b[keep]


def random_point(m, rng, component=None):
    """One surface point (face, bary) with a random face and barycentric."""
    comp = m.components
    cand = np.arange(m.n_faces) if component is None else np.flatnonzero(comp == component)
    f = int(rng.choice(cand))
    return f, rng.dirichlet([1.0, 1.0, 1.0])


def point_near(m, rng, p, lo_h, hi_h):
    """A random surface point between lo_h and hi_h edge lengths (Euclidean)
    from surface point p, on its component (falls back to any point of it)."""
    comp = m.components
    P = m.positions([p[0]], [p[1]])[0]
    h = m.mean_edge_length
    cand = np.flatnonzero(comp == comp[p[0]])
    C = m.positions(cand, np.full((len(cand), 3), 1 / 3))
    d = np.linalg.norm(C - P, axis=1) / h
    ok = cand[(d >= lo_h) & (d <= hi_h)]
    f = int(rng.choice(ok if len(ok) else cand))
    return f, rng.dirichlet([1.0, 1.0, 1.0])


def tiny_sphere(radius=1e-3):
    """A small closed sphere (a transfer target far smaller than a patch)."""
    import trimesh
    s = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    return SurfaceMesh(np.asarray(s.vertices, float), np.asarray(s.faces, np.int64))


@functools.lru_cache(maxsize=None)
def finger():
    """The numpy-only finger rig of tests/unit/rigs.py (cached)."""
    import importlib.util
    import pathlib
    path = pathlib.Path(__file__).resolve().parents[1] / "unit" / "rigs.py"
    spec = importlib.util.spec_from_file_location("fuzz_rigs", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.finger_rig(), mod.random_points
