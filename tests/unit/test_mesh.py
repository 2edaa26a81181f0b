# SPDX-License-Identifier: GPL-3.0-or-later
"""SurfaceMesh validation: every bad input is a clear ContactEditError."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import ContactEditError, SurfaceMesh

from surfaces import grid, icosphere, torus

TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
TET_F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])


def test_valid_meshes_and_queries():
    V, F = icosphere(3)
    m = SurfaceMesh(V, F)
    assert m.n_faces == len(F)
    rng = np.random.default_rng(0)
    f = rng.integers(0, m.n_faces, 50)
    b = rng.dirichlet([1, 1, 1], 50)
    P = m.positions(f, b)
    f2, b2 = m.closest_points(P)
    assert np.abs(m.positions(f2, b2) - P).max() < 1e-12
    N = m.normals(f, b)
    assert np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-12
    assert (np.einsum("ij,ij->i", N, P) > 0.99).all()   # outward on the unit sphere
    edges = np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2)
    assert m.mean_edge_length == pytest.approx(edges.mean())
    SurfaceMesh(*torus())
    SurfaceMesh(*grid(10))          # boundaries are fine


def _expect(V, F, *words):
    V0, F0 = np.array(V, float).copy(), np.array(F).copy()
    with pytest.raises(ContactEditError) as err:
        SurfaceMesh(V, F)
    msg = str(err.value)
    for w in words:
        assert w in msg, msg
    assert np.array_equal(np.asarray(V), V0, equal_nan=True) and np.array_equal(np.asarray(F), F0)


def test_out_of_range_index():
    F = TET_F.copy()
    F[2, 1] = 7
    _expect(TET_V, F, "Face 2", "outside")


def test_repeated_index():
    F = TET_F.copy()
    F[1] = [0, 1, 1]
    _expect(TET_V, F, "Face 1", "repeats")


def test_zero_length_edge():
    V = np.vstack([TET_V, TET_V[1]])       # vertex 4 duplicates vertex 1
    F = np.vstack([TET_F, [[1, 4, 3]]])
    _expect(V, F, "Zero-length edge", "1", "4")


def test_degenerate_face():
    V = np.vstack([TET_V, [[0.5, 0.5, 0]]])     # on the segment 1-2
    F = np.array([[1, 4, 2]])
    _expect(V, F, "degenerate", "Face 0")


def test_duplicate_face():
    F = np.vstack([TET_F, TET_F[2]])
    _expect(TET_V, F, "duplicates face 2")


def test_non_manifold_edge():
    V = np.vstack([TET_V, [[1, 1, 0.0]]])
    F = np.vstack([TET_F, [[1, 4, 2]]])          # third face on edge 1-2
    _expect(V, F, "Non-manifold edge")


def test_inconsistent_orientation():
    F = TET_F.copy()
    F[3] = F[3][[0, 2, 1]]
    _expect(TET_V, F, "orientation")


def test_non_manifold_vertex():
    # two tetrahedra sharing only vertex 0
    V = np.vstack([TET_V, -TET_V[1:]])
    F2 = TET_F.copy()
    F2[F2 > 0] += 3
    F2 = F2[:, [0, 2, 1]]
    _expect(V, np.vstack([TET_F, F2]), "Non-manifold vertex 0")


def test_nan_and_shape():
    V = TET_V.copy()
    V[2, 1] = np.nan
    _expect(V, TET_F, "Vertex 2", "non-finite")
    _expect(TET_V[:, :2], TET_F, "shape")
    _expect(TET_V, np.zeros((0, 3), int), "no faces")


def test_from_soup_welds_and_keeps_faces():
    V = np.vstack([TET_V, TET_V[1], [[9, 9, 9]]])   # duplicate of 1, and a loose vertex
    F = TET_F.copy()
    F[2] = [4, 2, 3]                                # uses the duplicate
    m, vmap = SurfaceMesh.from_soup(V, F)
    assert m.n_vertices == 4 and m.n_faces == 4
    assert vmap[4] == vmap[1] and vmap[5] == -1
    assert np.allclose(m.V[m.F], V[F])              # same faces, same corners


def test_fingerprint_and_bad_points():
    m = SurfaceMesh(TET_V, TET_F)
    m2 = SurfaceMesh(TET_V * 2, TET_F)
    assert m.fingerprint == m2.fingerprint           # topology, not positions
    assert m.fingerprint != SurfaceMesh(TET_V, TET_F[:, [0, 2, 1]]).fingerprint
    with pytest.raises(ContactEditError, match=r"faces must be indices of mesh faces \(the mesh has 4\) in 0..3, got 9"):
        m.check_points([9], [[1, 0, 0]])
    # no truncating (0.7 -> 0), no bools, no wrapping (-1 -> last face)
    for faces, msg in (([0.7], "integer indices"), ([True], "integer indices"), ([-1], "got -1"),
                       (np.array([[0.5]]), "integer indices"), (["0"], "integer indices")):
        with pytest.raises(ContactEditError, match=msg):
            m.check_points(faces, [[1, 0, 0]])
    f, b = m.check_points([2.0, np.int32(1)], [[1, 0, 0], [0, 1, 0]])     # integral floats are fine
    assert f.dtype == np.int64 and f.tolist() == [2, 1]
    assert m.check_points(3, [1, 0, 0])[0].tolist() == [3]                  # one point, scalar face
    with pytest.raises(ContactEditError, match="sum to 1"):
        m.check_points([0], [[0.5, 0.9, 0]])
    with pytest.raises(ContactEditError, match="NaN"):
        m.check_points([0], [[np.nan, 0, 1]])


def _sliver(kind, eps):
    """A triangle of longest edge 1 (rotated, off the origin) whose apex is
    ``eps`` off it: a cap (apex mid-edge) or a needle (apex over an end)."""
    T = np.array([[0, 0, 0], [1, 0, 0], [0.37 if kind == "cap" else 1.0, eps, 0]])
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    return T @ R.T + [0.3, -0.2, 0.5], np.array([[0, 1, 2]])


def test_slivers_refused_or_exact():
    """Apex heights 1e-2..1e-12 of the edge: accepted faces round-trip
    barycentrics to < 1e-9 (measured 7e-11 at 1e-6), the others are refused
    by name; nothing raises LinAlgError."""
    rng = np.random.default_rng(1)
    accepted, refused = [], []
    for k in range(2, 13):
        for kind in ("cap", "needle"):
            V, F = _sliver(kind, 10.0 ** -k)
            try:
                m = SurfaceMesh(V, F)
            except ContactEditError as e:
                assert "Face 0" in str(e) and ("sliver" in str(e) or "degenerate" in str(e)), str(e)
                refused.append(k)
                continue
            b = rng.dirichlet([1, 1, 1], 500)
            err = np.abs(m.barycentric(np.zeros(500, int), m.positions(np.zeros(500, int), b)) - b).max()
            assert err < 1e-9, (kind, k, err)
            accepted.append(k)
    assert set(range(2, 6)) <= set(accepted) and set(range(7, 13)) <= set(refused)   # 1e-6: the edge
    V, F = _sliver("cap", 1e-8)
    with pytest.raises(ContactEditError, match="Face 0 is a sliver"):
        SurfaceMesh(V, F)


def test_bary_matrices_never_raise():
    V, F = _sliver("needle", 1e-13)
    from contact_edit_ext.contact_edit.mesh import SurfaceMesh as SM
    m = SM.__new__(SM)                           # bypass validation: the property alone
    m.V, m.F, m._cache = V, F, {}
    M = m.bary_matrices
    assert M.shape == (1, 2, 3) and np.isfinite(M).all()
    m.V = np.vstack([V[:2], V[1]])               # fully degenerate: zeros, not an error
    m._cache = {}
    assert np.isfinite(m.bary_matrices).all()


def test_far_vertex_is_named():
    V = TET_V.copy()
    V[3] = [1e308, 0, 0]
    _expect(V, TET_F, "Vertex 3", "too far away")
    V[3] = [0, 1e200, 0]
    _expect(V, TET_F, "Vertex 3", "too far away")
