# SPDX-License-Identifier: GPL-3.0-or-later
"""AEPatch.place / PatchGroup.place: a_1 set to a surface point with a given
3D direction, no parallel transport."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, PatchGroup, SurfaceMesh

from surfaces import bumpy_plane, grid, icosphere, random_points


def _err(mesh, f, b, P):
    return np.linalg.norm(mesh.positions(f, b) - P, axis=1) / mesh.mean_edge_length


def _angle(u, v):
    return float(np.arctan2(np.linalg.norm(np.cross(u, v)), u @ v))


@pytest.fixture(scope="module")
def plane():
    return SurfaceMesh(*grid(61, size=3.0))


@pytest.fixture(scope="module")
def sphere():
    return SurfaceMesh(*icosphere(4))


def _patch(mesh, center, radius=0.3, n=300, seed=4):
    c = mesh.positions(*mesh.closest_points(np.asarray(center, float)[None]))[0]
    return AEPatch.from_points(mesh, *random_points(mesh, c, radius, n, seed=seed))


@pytest.mark.parametrize("surface", ["sphere", "bumpy"])
def test_place_at_current_start_is_a_no_op(surface, sphere):
    m = sphere if surface == "sphere" else SurfaceMesh(*bumpy_plane(50))
    p = _patch(m, [0, 0, 1.0] if surface == "sphere" else [0.1, 0.0, 0.0])
    d = p.start_direction()
    assert abs(np.linalg.norm(d) - 1) < 1e-12
    assert abs(d @ m.face_normals[p.axis.start_face]) < 1e-9
    P = m.positions(*p.reconstruct())
    q = p.copy().place(p.axis.start_face, p.axis.start_bary, d)
    assert _err(m, *q.reconstruct(), P).max() <= 1e-9
    assert _angle(q.start_direction(), d) < 1e-9
    # a direction with a normal component projects to the same one
    n = m.face_normals[p.axis.start_face]
    q = p.copy().place(p.axis.start_face, p.axis.start_bary, 2.5 * d + 0.7 * n)
    assert _err(m, *q.reconstruct(), P).max() <= 1e-9


def test_place_far_with_a_world_direction(sphere):
    m = sphere
    p = _patch(m, [0, 0, 1.0])
    f, b = m.closest_points(np.array([[0.6, -0.5, -0.62]]))
    w = np.array([0.3, 1.0, -0.2])
    q = p.copy().place(f[0], b[0], w)
    a1 = m.positions([q.axis.start_face], q.axis.start_bary[None])[0]
    assert np.linalg.norm(a1 - m.positions(f, b)[0]) <= 1e-12
    n = m.face_normals[q.axis.start_face]
    proj = w - (w @ n) * n
    assert _angle(q.start_direction(), proj) < 1e-6
    # only a_1 changed: the axis shape and the contact coordinates are the same
    assert np.array_equal(q.axis.lengths, p.axis.lengths)
    assert np.array_equal(q.axis.turning, p.axis.turning)
    assert np.array_equal(q.point_r, p.point_r) and np.array_equal(q.point_theta, p.point_theta)
    qf, qb = q.reconstruct()
    assert len(qf) == p.count == q.count
    # the patch landed around the new a_1 (within its old extent)
    ext = np.linalg.norm(m.positions(*p.reconstruct()) - m.positions([p.axis.start_face],
                                                                      p.axis.start_bary[None]), axis=1).max()
    assert np.linalg.norm(m.positions(qf, qb) - a1, axis=1).max() <= ext * 1.05
    # translate transports the direction instead: on the sphere it differs
    t = p.copy().translate(f[0], b[0])
    assert _angle(t.start_direction(), proj) > 1e-3


def test_place_on_a_plane_is_a_rigid_motion(plane):
    m = plane
    p = _patch(m, [-0.4, 0.2, 0])
    P = m.positions(*p.reconstruct())
    a = m.positions([p.axis.start_face], p.axis.start_bary[None])[0]
    d0 = p.start_direction()
    f, b = m.closest_points(np.array([[0.7, -0.6, 0.0]]))
    target = m.positions(f, b)[0]
    w = np.array([np.cos(2.0), np.sin(2.0), 0.4])          # the z part is dropped
    q = p.copy().place(f[0], b[0], w)
    phi = 2.0 - np.arctan2(d0[1], d0[0])
    R = np.array([[np.cos(phi), -np.sin(phi), 0], [np.sin(phi), np.cos(phi), 0], [0, 0, 1]])
    assert _err(m, *q.reconstruct(), (P - a) @ R.T + target).max() <= 1e-6


def test_place_at_a_vertex_and_on_an_edge(sphere):
    m = sphere
    p = _patch(m, [0, 1.0, 0])
    v = 17
    f = int(np.flatnonzero((m.F == v).any(axis=1))[0])
    c = int(np.flatnonzero(m.F[f] == v)[0])
    bary = np.zeros(3)
    bary[c] = 1.0
    n = m.V[v] / np.linalg.norm(m.V[v])
    w = np.cross(n, [0.2, 0.3, 0.9])
    q = p.copy().place(f, bary, w)
    assert np.linalg.norm(m.positions([q.axis.start_face], q.axis.start_bary[None])[0] - m.V[v]) < 1e-12
    nq = m.face_normals[q.axis.start_face]
    assert _angle(q.start_direction(), w - (w @ nq) * nq) < 1e-6
    P = m.positions(*q.reconstruct())
    r = q.copy().place(q.axis.start_face, q.axis.start_bary, q.start_direction())
    assert _err(m, *r.reconstruct(), P).max() <= 1e-9
    # an edge midpoint
    e = np.array([0.5, 0.5, 0.0])
    q = p.copy().place(f, e, w)
    P = m.positions(*q.reconstruct())
    r = q.copy().place(q.axis.start_face, q.axis.start_bary, q.start_direction())
    assert _err(m, *r.reconstruct(), P).max() <= 1e-9


def test_place_rejects_bad_directions_and_changes_nothing(sphere):
    m = sphere
    p = _patch(m, [0, 0, 1.0])
    before = p.to_dict()
    f, b = p.axis.start_face, p.axis.start_bary
    n = m.face_normals[f]
    for w, match in [(n, "normal"), (-3 * n + 1e-9 * np.cross(n, [1, 0, 0]), "normal"),
                     ([0, 0, 0], "non-zero"), ([np.nan, 0, 1], "finite"), ([1, 0], "3D"),
                     ([np.inf, 0, 0], "finite")]:
        with pytest.raises(ContactEditError, match=match):
            p.place(f, b, w)
    with pytest.raises(ContactEditError):
        p.place(m.n_faces + 3, b, [1, 0, 0])
    assert p.to_dict() == before


def test_group_place_moves_all_members(plane):
    m = plane
    p1, p2 = _patch(m, [-0.3, 0, 0], 0.15, 150, 11), _patch(m, [0.3, 0.1, 0], 0.15, 150, 12)
    g = PatchGroup([p1, p2])
    a = m.positions([g.axis.start_face], g.axis.start_bary[None])[0]
    d0 = g.start_direction()
    P = [m.positions(*p.reconstruct()) for p in (p1, p2)]
    f, b = m.closest_points(np.array([[0.2, -0.8, 0.0]]))
    target = m.positions(f, b)[0]
    g.place(f[0], b[0], [0.0, 1.0, 0.0])
    assert _angle(g.start_direction(), np.array([0, 1.0, 0])) < 1e-6
    phi = np.pi / 2 - np.arctan2(d0[1], d0[0])
    R = np.array([[np.cos(phi), -np.sin(phi), 0], [np.sin(phi), np.cos(phi), 0], [0, 0, 1]])
    gf, gb = g.reconstruct()
    assert _err(m, gf, gb, (np.vstack(P) - a) @ R.T + target).max() <= 1e-6
    for orig, moved, Pi in zip((p1, p2), g.ungroup(), P):
        assert moved.count == orig.count and np.array_equal(moved.point_r, orig.point_r)
        assert _err(m, *moved.reconstruct(), (Pi - a) @ R.T + target).max() <= 1e-6
