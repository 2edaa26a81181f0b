# SPDX-License-Identifier: GPL-3.0-or-later
"""SurfaceMesh.repaired on one small case per defect class: the result is
valid, every operation runs on it, it stays within 0.5 h of the input,
patches mapped onto it land within 0.1 h, the report names the change and
the input arrays are untouched."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, SurfaceMesh
from contact_edit_ext.contact_edit.repair import map_to_repaired, repair, summary, weld

from surfaces import bump, hull_sphere


def base():
    V, F = hull_sphere(400, seed=3)
    return bump(V), F


def _h(V, F):
    return float(np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).mean())


def _neighbour(F, f, c):
    """(face, corner) of the halfedge opposite F[f,c] -> F[f,c+1]."""
    a, b = F[f, c], F[f, (c + 1) % 3]
    for c2 in range(3):
        g = np.flatnonzero((F[:, c2] == b) & (F[:, (c2 + 1) % 3] == a))
        if len(g):
            return int(g[0]), c2


# ---------------------------------------------------------------- defect cases
def repeated_vertex():
    V, F = base()
    return V, np.vstack([F, [[5, 5, 9]], [[7, 8, 7]]]), "repeated_vertex"


def degenerate_face():
    """A cap sliver: a vertex 1e-9 h off the midpoint of an edge, fanned."""
    V, F = base()
    a, b, c = F[10]
    m = 0.5 * (V[a] + V[b]) + 1e-9 * _h(V, F) * np.array([0.3, 0.2, 0.9])
    k = len(V)
    F2 = np.vstack([np.delete(F, 10, axis=0), [[a, b, k], [b, c, k], [c, a, k]]])
    return np.vstack([V, m]), F2, "flip"


def needle_face():
    """A vertex 1e-7 h from another (not welded at tol=0): needles."""
    V, F = base()
    a, b, c = F[20]
    k = len(V)
    m = V[a] + 1e-7 * _h(V, F) * (V[b] - V[a]) / np.linalg.norm(V[b] - V[a])
    F2 = np.vstack([np.delete(F, 20, axis=0), [[a, b, k], [b, c, k], [c, a, k]]])
    return np.vstack([V, m]), F2, "needle"


def duplicate_vertices():
    """A triangle soup (every face its own corners, STL-like), jittered 1e-9."""
    V, F = base()
    rng = np.random.default_rng(0)
    Vs = V[F.reshape(-1)] + rng.normal(0, 1e-9, (3 * len(F), 3))
    return Vs, np.arange(3 * len(F)).reshape(-1, 3), "weld"


def zero_length_edge():
    """Edge b-c split at b itself: vertex k on b, faces (a,b,k), (k,b,d) of
    zero area around the zero-length edge b-k (a closed manifold)."""
    V, F = base()
    a, b, c = F[30]
    g, cg = _neighbour(F, 30, 1)                        # (c, b, d) across b -> c
    d = F[g, (cg + 2) % 3]
    k = len(V)
    F2 = np.vstack([np.delete(F, [30, g], axis=0), [[a, b, k], [a, k, c], [c, k, d], [k, b, d]]])
    return np.vstack([V, V[b]]), F2, "weld"


def non_manifold_vertex():
    """A small separate fan pinned to one vertex of the sphere."""
    V, F = base()
    v = 0
    n = V[v] / np.linalg.norm(V[v])
    t = np.cross(n, [0.3, 0.5, 0.8])
    t /= np.linalg.norm(t)
    u = np.cross(n, t)
    a = np.linspace(0, 2 * np.pi, 7)[:-1, None]
    ring = V[v] + 0.05 * (n + np.cos(a) * t + np.sin(a) * u)
    k = len(V)
    fan = np.array([[v, k + i, k + (i + 1) % 6] for i in range(6)])
    return np.vstack([V, ring]), np.vstack([F, fan[:3]]), "non_manifold_vertex"


def non_manifold_edge():
    V, F = base()
    a, b = F[40, 0], F[40, 1]
    tip = 0.5 * (V[a] + V[b]) * 1.1
    return np.vstack([V, tip]), np.vstack([F, [[a, b, len(V)]]]), "non_manifold_edge"


def flipped_face():
    V, F = base()
    F2 = F.copy()
    F2[[3, 50]] = F2[[3, 50]][:, [0, 2, 1]]
    return V, F2, "flipped_face"


def second_component():
    V, F = base()
    Vs, Fs = hull_sphere(40)
    return np.vstack([V, 0.1 * Vs + [3, 0, 0]]), np.vstack([F, Fs + len(V)]), "dropped_component"


CASES = [repeated_vertex, degenerate_face, needle_face, duplicate_vertices, zero_length_edge,
         non_manifold_vertex, non_manifold_edge, flipped_face, second_component]


def _kept_input(V, F, mesh):
    """(V, F) of the input faces whose vertices all survive (the part the
    repair keeps), unreferenced vertices dropped (igl.hausdorff samples them)."""
    ok = (mesh.vertex_map[F] >= 0).all(1) & (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    u, inv = np.unique(F[ok], return_inverse=True)
    return V[u], inv.reshape(-1, 3)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.__name__)
def test_repair_each_defect(case):
    import igl
    V, F, kind = case()
    V0, F0 = V.copy(), F.copy()
    if case not in (duplicate_vertices, second_component):    # valid, but not one usable surface
        with pytest.raises(ContactEditError):
            SurfaceMesh(V, F)
    tol = 0.0 if case is needle_face else None
    mesh = SurfaceMesh.repaired(V, F, tol=tol)
    assert np.array_equal(V, V0) and np.array_equal(F, F0)          # input untouched
    kinds = [e["kind"] for e in mesh.repair_report]
    assert kind in kinds, mesh.repair_report
    for e in mesh.repair_report:
        assert e["count"] > 0 and e["first"] and e["message"]
    h = mesh.mean_edge_length
    SurfaceMesh(mesh.V, mesh.F)                                       # valid
    assert len(mesh.vertex_map) == len(V) and len(mesh.face_map) == mesh.n_faces
    assert np.allclose(mesh.V, V[mesh.vertex_source])
    ok = mesh.vertex_map >= 0
    assert np.abs(mesh.V[mesh.vertex_map[ok]] - V[ok]).max() <= 1e-6 * np.ptp(V[ok], axis=0).max() * 2
    d = igl.hausdorff(mesh.V, mesh.F, *_kept_input(V, F, mesh))
    assert d <= 0.5 * h, (d, h)
    # a patch on the input (around a vertex of the good part) mapped onto the copy
    rng = np.random.default_rng(1)
    c = V[F[100, 0]]
    near = np.flatnonzero(np.linalg.norm(V[F].mean(1) - c, axis=1) < 4 * h)
    fi = rng.choice(near, 120)
    bi = rng.dirichlet([2, 2, 2], len(fi))
    P = np.einsum("ki,kij->kj", bi, V[F[fi]])
    fo, bo = map_to_repaired(mesh, V, F, fi, bi)
    assert np.linalg.norm(mesh.positions(fo, bo) - P, axis=1).max() <= 0.1 * h
    p = AEPatch.from_points(mesh, fo, bo)
    rf, rb = p.reconstruct()
    assert np.linalg.norm(mesh.positions(rf, rb) - mesh.positions(fo, bo), axis=1).max() <= 0.05 * h
    af, ab = p.axis_points()
    T = mesh.positions(af[:1], ab[:1])[0] + 0.7 * h * mesh.face_frames[0][af[0]]
    f2, b2 = mesh.closest_points(T)                            # translate a_1 by ~0.7 h
    p.translate(int(f2[0]), b2[0])
    tf, tb = p.reconstruct()
    moved = np.linalg.norm(mesh.positions(tf, tb) - mesh.positions(rf, rb), axis=1)
    assert np.isfinite(moved).all() and 0.3 * h < np.median(moved) < 1.2 * h


def test_repair_clean_mesh_is_identity():
    V, F = base()
    m = SurfaceMesh.repaired(V, F)
    assert m.repair_report == [] and np.array_equal(m.F, F) and np.array_equal(m.V, V)
    assert m.fingerprint == SurfaceMesh(V, F).fingerprint
    assert summary(m.repair_report) == "The mesh needed no repair"


def test_keep_all_and_pinched_spheres():
    """Two spheres sharing one vertex: keep='all' splits the vertex, keeps both."""
    V, F = base()
    Vb = 2 * V[0] - V                                  # a point reflection through vertex 0
    Fb = F[:, [0, 2, 1]] + len(V)
    Fb[Fb == len(V)] = 0                                # ... sharing vertex 0
    Vall, Fall = np.vstack([V, Vb]), np.vstack([F, Fb])
    m = SurfaceMesh.repaired(Vall, Fall, keep="all")
    assert [e["kind"] for e in m.repair_report] == ["non_manifold_vertex", "unreferenced_vertex"]
    assert m.n_faces == 2 * len(F) and m.components.max() == 1
    assert (m.vertex_source == 0).sum() == 2
    vol = np.einsum("ij,ij->i", m.V[m.F[:, 0]], np.cross(m.V[m.F[:, 1]], m.V[m.F[:, 2]]))
    assert np.bincount(m.components, vol).min() > 0                     # both outward
    m1 = SurfaceMesh.repaired(Vall, Fall)
    assert m1.n_faces == len(F) and "dropped_component" in [e["kind"] for e in m1.repair_report]


def test_inward_closed_mesh_is_turned_outward():
    V, F = base()
    m = SurfaceMesh.repaired(V, F[:, [0, 2, 1]])
    assert m.repair_report[0]["kind"] == "flipped_face" and m.repair_report[0]["count"] == len(F)
    assert np.array_equal(np.sort(m.F, 1), np.sort(F, 1))
    assert (np.einsum("ij,ij->i", m.face_normals, m.V[m.F].mean(1)) > 0).all()


def test_repair_bad_vertices_and_arguments():
    V, F = base()
    V2 = np.vstack([V, [[np.nan, 0, 0]], [[1e308, 0, 0]]])
    F2 = np.vstack([F, [[0, 1, len(V)]], [[2, 3, len(V) + 1]], [[4, 5, 10 ** 6]]])
    m = SurfaceMesh.repaired(V2, F2)
    kinds = [e["kind"] for e in m.repair_report]
    assert kinds[:2] == ["out_of_range_index", "bad_vertex"] and m.n_faces == len(F)
    assert m.vertex_map[len(V)] == -1 and m.vertex_map[len(V) + 1] == -1
    with pytest.raises(ContactEditError, match="keep"):
        SurfaceMesh.repaired(V, F, keep="biggest")
    with pytest.raises(ContactEditError, match="tol"):
        SurfaceMesh.repaired(V, F, tol=-1)
    with pytest.raises(ContactEditError, match="shape"):
        SurfaceMesh.repaired(V, F[:, :2])
    with pytest.raises(ContactEditError, match="collapsed|Nothing"):
        repair(np.zeros((3, 3)), [[0, 1, 2]])


def test_from_soup_drops_faces_it_collapses():
    """The old from_soup failed on faces its own weld collapsed."""
    V, F = base()
    a, b, c = F[7]
    k = len(V)
    V2 = np.vstack([V, V[a] + 1e-9])                    # near-duplicate of a
    F2 = np.vstack([np.delete(F, 7, 0), [[a, b, k], [k, b, c], [k, c, a]]])
    with pytest.raises(ContactEditError):
        SurfaceMesh.from_soup(V2, F2)                   # exact weld: the needles stay
    m, vmap = SurfaceMesh.from_soup(V2, F2, tol=1e-6)
    assert vmap[k] == vmap[a] and m.n_faces == len(F)
    assert np.allclose(m.V[m.F], V2[F2[m.face_map]], atol=1e-8)


def test_weld_classes():
    P = np.array([[0, 0, 0], [1, 0, 0], [1e-7, 0, 0], [1, 1e-7, 0], [5, 5, 5.0]])
    assert weld(P, 1e-6).tolist() == [0, 1, 0, 1, 2]
    assert weld(P, 0).tolist() == [0, 1, 2, 3, 4]


# ---------------------------------------------------------------- n-gon triangulation
def _poly_area_normal(P):
    Q = np.roll(P, -1, axis=0)
    n = 0.5 * np.cross(P, Q).sum(0)
    return np.linalg.norm(n), n / np.linalg.norm(n)


def _check_triangulation(P, T):
    from contact_edit_ext.contact_edit.validation import face_quality
    assert T.shape == (len(P) - 2, 3)
    c = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])
    area, n = _poly_area_normal(P)
    assert (c @ n > 0).all()                                              # polygon's winding
    assert abs(0.5 * np.linalg.norm(c, axis=1).sum() - area) <= 1e-12 * area  # no overlap, no gap
    return face_quality(P, T).min()


POLYGONS = {
    "convex hexagon": np.column_stack([np.cos(np.arange(6) / 6 * 2 * np.pi), np.sin(np.arange(6) / 6 * 2 * np.pi)]),
    "concave L": np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2.0]]),
    "star": np.array([[np.cos(a) * r, np.sin(a) * r] for a, r in
                      zip(np.arange(10) / 10 * 2 * np.pi, [1, 0.4] * 5)]),
    "triangle, edges split": np.array([[0, 0], [0.5, 0], [1, 0], [0.75, 0.5], [0.5, 1], [0.25, 0.5]]),
    "triangle, one edge split 4x": np.array([[0, 0], [0.2, 0], [0.4, 0], [0.6, 0], [0.8, 0], [1, 0], [0.5, 0.7]]),
    "square, midpoints": np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1.0]]),
    "comb": np.array([[0, 0], [5, 0], [5, 2], [4, 2], [4, 1], [3, 1], [3, 2], [2, 2], [2, 1], [1, 1],
                      [1, 2], [0, 2.0]]),
}


@pytest.mark.parametrize("name", list(POLYGONS))
def test_ear_clip_polygons(name):
    from contact_edit_ext.contact_edit.triangulate import ear_clip
    R = np.linalg.qr(np.random.default_rng(2).normal(size=(3, 3)))[0]
    X = POLYGONS[name]
    P = np.column_stack([X, np.zeros(len(X))]) @ R.T + [1.0, 2.0, -3.0]     # tilted, off the origin
    for shift in range(len(P)):                                            # any starting corner
        order = np.roll(np.arange(len(P)), shift)
        T = order[ear_clip(P[order], np.arange(len(P)))]
        assert _check_triangulation(P, T) > 0.05, (name, shift)            # never collinear


def test_triangulate_mesh_quads_and_triangles():
    from contact_edit_ext.contact_edit.triangulate import triangulate
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0],
                  [0.5, 0, 0], [3, 0, 0], [3, 1, 0.0]])
    # triangle, plain quad, quad with a 180-degree corner at index 1, pentagon
    polys = [[0, 1, 2], [1, 4, 5, 2], [0, 6, 1, 2], [4, 7, 8, 5, 2]]
    F, tp = triangulate(V, np.concatenate(polys), [len(p) for p in polys])
    assert tp.tolist() == [0, 1, 1, 2, 2, 3, 3, 3]
    assert F[0].tolist() == [0, 1, 2]                                     # triangles untouched
    assert F[1:3].tolist() == [[1, 4, 5], [1, 5, 2]]                      # Blender's diagonal 0-2
    from contact_edit_ext.contact_edit.validation import face_quality
    assert face_quality(V, F).min() > 0.1                                # the 0-6-1 corner is no ear
    assert F[3:5].tolist() == [[0, 6, 2], [6, 1, 2]]                      # diagonal 1-3 there
    with pytest.raises(ContactEditError, match="corners"):
        triangulate(V, [0, 1], [2])
