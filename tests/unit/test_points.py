# SPDX-License-Identifier: GPL-3.0-or-later
"""SurfacePoints: validation, tuple behaviour, posed positions and normals."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import ContactEditError, SurfaceMesh, SurfacePoints

from surfaces import icosphere

# two triangles of the unit square in z = 0
V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
F = np.array([[0, 1, 2], [0, 2, 3]])


def test_validation_and_dtypes():
    sp = SurfacePoints([0, 1, 1], [[1, 0, 0], [0.2, 0.3, 0.5], [1 / 3, 1 / 3, 1 / 3]])
    assert sp.faces.dtype == np.int64 and sp.faces.shape == (3,)
    assert sp.bary.dtype == np.float64 and sp.bary.shape == (3, 3)
    assert not sp.faces.flags.writeable and not sp.bary.flags.writeable
    with pytest.raises(AttributeError):
        sp.faces = np.zeros(3, np.int64)                       # frozen
    src = np.array([0, 1])
    SurfacePoints(src, np.eye(3)[:2])
    src[0] = 7                                                 # the value holds a copy
    assert len(SurfacePoints.empty()) == 0 and SurfacePoints([], []).bary.shape == (0, 3)
    bad = [
        (([[0, 1]], [[1, 0, 0]] * 2), "shape \\(k,\\)"),
        (([0.5], [[1, 0, 0]]), "integers"),
        (([-1], [[1, 0, 0]]), ">= 0"),
        (([0, 1], [[1, 0, 0]]), "shape \\(2, 3\\)"),
        (([0], [[1, 0]]), "shape \\(1, 3\\)"),
        (([0], [[np.nan, 0, 1]]), "NaN"),
        (([0], [[0.5, 0.6, 0]]), "sum to 1"),
        (([0], [["a", "b", "c"]]), "not numeric"),
    ]
    for (f, b), match in bad:
        with pytest.raises(ContactEditError, match=match):
            SurfacePoints(f, b)


def test_unpacks_like_the_tuple_it_replaces():
    sp = SurfacePoints([1, 0], [[0, 1, 0], [0, 0, 1]])
    faces, bary = sp
    assert faces is sp.faces and bary is sp.bary
    assert len(sp) == 2
    f, b = sp[1]
    assert f == 0 and isinstance(f, int) and np.array_equal(b, [0, 0, 1])
    assert sp[-1][0] == 0
    with pytest.raises(IndexError):
        sp[2]
    sub = sp[np.array([False, True])]
    assert isinstance(sub, SurfacePoints) and sub.faces.tolist() == [0]
    assert sp[:1].faces.tolist() == [1]
    # works where a SurfaceMesh expects (faces, bary)
    m = SurfaceMesh(V, F)
    assert np.allclose(m.positions(*sp), sp.positions(V, F))


def test_positions_and_normals_on_posed_vertices():
    sp = SurfacePoints([0, 1, 1], [[1, 0, 0], [0, 0.5, 0.5], [0.2, 0.3, 0.5]])
    assert np.allclose(sp.positions(V, F), [[0, 0, 0], [0.5, 1, 0], [0.3, 0.8, 0]])
    assert np.allclose(sp.normals(V, F), [[0, 0, 1]] * 3)
    # posed: rotate 90 deg about x and move; the same (face, bary) follow
    Rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    Vp = V @ Rx.T + [1, 2, 3]
    assert np.allclose(sp.positions(Vp, F), sp.positions(V, F) @ Rx.T + [1, 2, 3])
    assert np.allclose(sp.normals(Vp, F), [[0, -1, 0]] * 3)
    # a SurfaceMesh works too; its face normals agree on a curved mesh
    m = SurfaceMesh(*icosphere(2))
    rng = np.random.default_rng(0)
    q = SurfacePoints(rng.integers(0, m.n_faces, 50), rng.dirichlet([1, 1, 1], 50))
    assert np.allclose(q.positions(m), m.positions(*q))
    assert np.allclose(q.normals(m.V, m.F), m.face_normals[q.faces])
    # a collapsed triangle has a zero normal, never NaN
    Vc = V.copy()
    Vc[2] = Vc[0]
    n = sp.normals(Vc, F)
    assert np.isfinite(n).all() and np.allclose(n, 0)
    with pytest.raises(ContactEditError, match="the mesh has 2 faces"):
        SurfacePoints([2], [[1, 0, 0]]).positions(V, F)
