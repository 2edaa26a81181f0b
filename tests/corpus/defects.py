# SPDX-License-Identifier: GPL-3.0-or-later
"""Meshes with each defect class a user's asset can have (issue: robustness).

Every generator is seeded and returns ``(V, F, description)``: float64 (n,3)
vertices, int64 (m,3) faces and one line saying what is wrong and where.  The
base is a small closed, consistently oriented bumpy blob (a few hundred faces,
radius ~1, :func:`base`); each generator damages it in one way.  ``DEFECTS``
maps a class name to its generator; ``INVALID`` lists the classes that
``SurfaceMesh(V, F)`` must refuse (the repair path must accept all of them
except the non-finite ones, which have no position to repair).

:func:`real_hand` / :func:`real_hand_wrapper` read the robot hands of
``../shared/data/hands`` (relative to the repository root); they return None
when that folder is absent (a user's clone has no ``../shared``).
"""
import pathlib

import numpy as np

from .geometry import _marching, coarse_bumpy

ROOT = pathlib.Path(__file__).resolve().parents[2]
HANDS = ROOT.parent / "shared" / "data" / "hands"


def base(seed=0, n_vertices=200):
    """A closed bumpy blob with ~2 n_vertices faces (the undamaged mesh)."""
    V, F = coarse_bumpy(n_vertices=n_vertices, amp=0.25, lobes=6, seed=seed)
    return V.copy(), F.copy()


def _pick_edge(F, rng):
    """A random interior edge (a, b) with its two faces (a, b, c) and (b, a, d)."""
    fi = int(rng.integers(len(F)))
    c0 = int(rng.integers(3))
    a, b, c = (int(F[fi, (c0 + k) % 3]) for k in range(3))
    other = np.flatnonzero(((F == b) | (F == a)).sum(axis=1) == 2)
    other = [int(g) for g in other if g != fi]
    g = other[0]
    d = int(F[g][~np.isin(F[g], (a, b))][0])
    return fi, g, a, b, c, d


def _split_with_sliver(V, F, rng, offset):
    """Split edge ab at its midpoint m moved ``offset`` x |ab| away from c:
    faces (a, m, b) (a sliver of that apex height), (a, b, c), (d, b, m),
    (d, m, a).  ``offset = 0`` gives an exactly collinear face, as an n-gon
    fan with a collinear vertex does."""
    fi, g, a, b, c, d = _pick_edge(F, rng)
    ab = V[b] - V[a]
    L = np.linalg.norm(ab)
    n = np.cross(ab, V[c] - V[a])
    away = np.cross(n, ab)                   # in the (a,b,c) plane, toward c
    away = -away / np.linalg.norm(away)
    m = len(V)
    V = np.vstack([V, 0.5 * (V[a] + V[b]) + offset * L * away])
    keep = np.ones(len(F), bool)
    keep[[fi, g]] = False
    F = np.vstack([F[keep], [[a, m, b], [a, b, c], [d, b, m], [d, m, a]]])
    return V, F, m


def repeated_vertex(seed=0):
    V, F = base(seed)
    i = int(np.random.default_rng(seed).integers(len(F)))
    F[i, 2] = F[i, 1]
    return V, F, f"face {i} repeats vertex {F[i, 1]}"


def degenerate_face(seed=0):
    """A collinear (zero-area) face inside an otherwise valid mesh."""
    V, F = base(seed)
    V, F, m = _split_with_sliver(V, F, np.random.default_rng(seed), 0.0)
    return V, F, f"face {len(F) - 4} is collinear (vertex {m} on the midpoint of its edge)"


def sliver(seed=0, height=1e-8):
    """A sliver whose apex is ``height`` x its base edge off the base."""
    V, F = base(seed)
    V, F, m = _split_with_sliver(V, F, np.random.default_rng(seed), height)
    return V, F, f"face {len(F) - 4} is a sliver with apex height {height:g} of its base"


def duplicate_face(seed=0):
    V, F = base(seed)
    i = int(np.random.default_rng(seed).integers(len(F)))
    F = np.vstack([F, np.roll(F[i], 1)[None]])
    return V, F, f"face {len(F) - 1} duplicates face {i}"


def nonmanifold_vertex(seed=0):
    """Two blobs (cones of faces) touching at one shared vertex."""
    V1, F1 = base(seed, 120)
    V2, F2 = base(seed + 1, 120)
    top = int(np.argmax(V1[:, 2]))
    bot = int(np.argmin(V2[:, 2]))
    V2 = V2 + (V1[top] - V2[bot])
    keep = np.arange(len(V2)) != bot
    remap = np.cumsum(keep) - 1 + len(V1)
    remap[bot] = top
    V = np.vstack([V1, V2[keep]])
    F = np.vstack([F1, remap[F2]])
    return V, F, f"vertex {top} joins two closed pieces (non-manifold vertex)"


def nonmanifold_edge(seed=0):
    """A fin: a third face on an interior edge."""
    V, F = base(seed)
    rng = np.random.default_rng(seed)
    fi, _, a, b, c, d = _pick_edge(F, rng)
    mid = 0.5 * (V[a] + V[b])
    x = len(V)
    V = np.vstack([V, mid + 0.3 * mid / np.linalg.norm(mid)])
    F = np.vstack([F, [[a, b, x]]])
    return V, F, f"edge ({a}, {b}) has three faces (fin face {len(F) - 1})"


def zero_length_edge(seed=0):
    """Two vertices of an edge at the same position (duplicate vertices)."""
    V, F = base(seed)
    _, _, a, b, _, _ = _pick_edge(F, np.random.default_rng(seed))
    V[b] = V[a]
    return V, F, f"edge ({a}, {b}) has zero length (vertex {b} duplicates vertex {a})"


def flipped_faces(seed=0, count=3):
    """``count`` neighbouring faces with reversed winding."""
    V, F = base(seed)
    i = int(np.random.default_rng(seed).integers(len(F)))
    near = np.argsort(np.linalg.norm(V[F].mean(axis=1) - V[F[i]].mean(axis=0), axis=1))[:count]
    F[near] = F[near][:, [0, 2, 1]]
    return V, F, f"faces {sorted(near.tolist())} are flipped"


def components(seed=0):
    """The blob and a small floater (a separate closed piece)."""
    V, F = base(seed)
    V2, F2 = base(seed + 7, 24)
    V2 = 0.1 * V2 + np.array([2.0, 0.0, 0.0])
    return np.vstack([V, V2]), np.vstack([F, F2 + len(V)]), f"a floater of {len(F2)} faces"


def huge_vertex(seed=0):
    V, F = base(seed)
    i = int(np.random.default_rng(seed).integers(len(V)))
    V[i] = 1e308
    return V, F, f"vertex {i} is at 1e308"


def nan_vertex(seed=0):
    V, F = base(seed)
    i = int(np.random.default_rng(seed).integers(len(V)))
    V[i, 0] = np.nan
    return V, F, f"vertex {i} has a NaN coordinate"


def ngon_fan(seed=0, edges=4, cuts=2):
    """Blender's partial subdivide: ``edges`` edges cut ``cuts`` times, the
    n-gons on one side fan-triangulated from a corner so each cut vertex
    makes a collinear triangle."""
    V, F = base(seed)
    rng = np.random.default_rng(seed)
    done = set()
    for _ in range(edges):
        fi, g, a, b, c, d = _pick_edge(F, rng)
        if {a, b} & done:
            continue
        done |= {a, b, c, d}
        t = np.arange(1, cuts + 1) / (cuts + 1)
        mids = len(V) + np.arange(cuts)
        V = np.vstack([V, V[a] + t[:, None] * (V[b] - V[a])])
        chain = [a, *mids.tolist(), b]
        new = [[a, chain[k], chain[k + 1]] for k in range(1, len(chain) - 1)]  # fan from a: collinear
        new.append([a, b, c])
        rev = chain[::-1]
        new += [[d, rev[k], rev[k + 1]] for k in range(len(rev) - 1)]            # fan from d: fine
        keep = np.ones(len(F), bool)
        keep[[fi, g]] = False
        F = np.vstack([F[keep], np.array(new, np.int64)])
    return V, F, f"{len(done) // 4} edges cut {cuts}x, fans with collinear triangles"


def soup(seed=0):
    """Every face with its own three vertices (an unwelded triangle soup)."""
    V, F = base(seed)
    perm = np.random.default_rng(seed).permutation(len(F))
    F = F[perm]
    return V[F.reshape(-1)], np.arange(3 * len(F), dtype=np.int64).reshape(-1, 3), "unwelded soup"


DEFECTS = {
    "repeated_vertex": repeated_vertex,
    "degenerate_face": degenerate_face,
    "sliver_1e-6": lambda seed=0: sliver(seed, 1e-6),
    "sliver_1e-8": lambda seed=0: sliver(seed, 1e-8),
    "sliver_1e-9": lambda seed=0: sliver(seed, 1e-9),
    "sliver_1e-10": lambda seed=0: sliver(seed, 1e-10),
    "duplicate_face": duplicate_face,
    "nonmanifold_vertex": nonmanifold_vertex,
    "nonmanifold_edge": nonmanifold_edge,
    "zero_length_edge": zero_length_edge,
    "flipped_faces": flipped_faces,
    "components": components,
    "huge_vertex": huge_vertex,
    "nan_vertex": nan_vertex,
    "ngon_fan": ngon_fan,
    "soup": soup,
}
# classes SurfaceMesh must refuse (slivers may be refused or accepted - if
# accepted, every operation must give correct barycentrics; several
# components and an unwelded soup of separate triangles are valid meshes)
INVALID = ("repeated_vertex", "degenerate_face", "duplicate_face", "nonmanifold_vertex",
           "nonmanifold_edge", "zero_length_edge", "flipped_faces", "huge_vertex", "nan_vertex",
           "ngon_fan")
NON_FINITE = ("nan_vertex",)


# ---------------------------------------------------------------- real hands
def _mjcf_parts(path):
    """World-space triangle soups (V, F) of every mesh geom of an MJCF/URDF
    model at its rest pose (mujoco), or None if it does not load."""
    import mujoco
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    parts = []
    for g in range(model.ngeom):
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        m = int(model.geom_dataid[g])
        va, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        fa, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        V = model.mesh_vert[va:va + nv].astype(float)
        F = model.mesh_face[fa:fa + nf].astype(np.int64)
        R = data.geom_xmat[g].reshape(3, 3)
        parts.append((V @ R.T + data.geom_xpos[g], F))
    return parts


HAND_FILES = {
    "allegro": "allegro_right_mjcf/right_hand.xml",
    "leap": "leap_right_mjcf/right_hand.xml",
    "robotiq": "robotiq_2f85_mjcf/2f85.xml",
    "allegro_urdf": "dexurdf_allegro_right_urdf/allegro_hand_right_mujoco.urdf",
}


def real_hand(name="allegro"):
    """The rest-pose triangle soup of a real robot hand's mesh parts
    (V, F, description), or None when ``../shared`` is absent."""
    path = HANDS / HAND_FILES[name]
    if not path.exists():
        return None
    parts = _mjcf_parts(path)
    off = np.cumsum([0] + [len(V) for V, _ in parts])
    V = np.vstack([V for V, _ in parts])
    F = np.vstack([F + o for (_, F), o in zip(parts, off[:-1])])
    return V, F, f"{name}: {len(parts)} mesh parts as one soup (overlapping, non-manifold)"


def real_hand_wrapper(name="allegro", cells=60, offset=0.02):
    """The voxel wrapper of a real robot hand: the union of its parts
    (unsigned distance to the soup, signed by its winding number) grown by
    ``offset`` x the hand's size, remeshed by marching cubes on a grid of
    about ``cells`` cells along the longest side.  (V, F, description), or
    None when ``../shared`` is absent."""
    import igl
    got = real_hand(name)
    if got is None:
        return None
    V, F, _ = got
    lo, hi = V.min(axis=0), V.max(axis=0)
    size = float((hi - lo).max())
    cell = size / cells
    grow = offset * size

    def sdf(P):
        d2, _, _ = igl.point_mesh_squared_distance(P, V, F)
        w = igl.fast_winding_number(V, F, P)
        d = np.sqrt(d2)
        return np.where(np.abs(w) > 0.5, -d, d) - grow
    Vw, Fw = _marching(sdf, lo - grow, hi + grow, cell)
    return Vw, Fw, f"{name} voxel wrapper ({cells} cells, offset {offset:g} of its size)"


__all__ = ["base", "DEFECTS", "INVALID", "NON_FINITE", "real_hand", "real_hand_wrapper"]
