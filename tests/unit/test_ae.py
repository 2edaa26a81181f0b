# SPDX-License-Identifier: GPL-3.0-or-later
"""AE patches: accuracy of pack/reconstruct and of every operation."""
import json

import numpy as np
import pytest

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, PatchGroup, SurfaceMesh, tangent, trace

from surfaces import bump, bumpy_plane, cylinder, grid, hull_sphere, icosphere, random_points, torus


def _err(mesh, f, b, P):
    return np.linalg.norm(mesh.positions(f, b) - P, axis=1) / mesh.mean_edge_length


@pytest.fixture(scope="module")
def plane():
    return SurfaceMesh(*grid(61, size=3.0))


@pytest.mark.parametrize("surface", ["icosphere", "torus", "noisy"])
def test_pack_reconstruct_roundtrip(surface):
    if surface == "icosphere":
        m, c, rad = SurfaceMesh(*icosphere(4)), np.array([0, 0, 1.0]), 0.35
    elif surface == "torus":
        m, c, rad = SurfaceMesh(*torus()), np.array([1.0, 0, 0.35]), 0.4
    else:
        m, c, rad = SurfaceMesh(*bumpy_plane(50)), np.array([0, 0, 0.0]), 0.45
    f, b = random_points(m, m.positions(*m.closest_points(c[None])), rad, 600, seed=2)
    p = AEPatch.from_points(m, f, b)
    assert p.axis.count >= 5
    rf, rb = p.reconstruct()
    e = _err(m, rf, rb, m.positions(f, b))
    assert np.median(e) <= 1e-3 and e.max() <= 0.05, (np.median(e), e.max())


def test_plane_rotate_translate_bend_are_rigid(plane):
    m = plane
    h = m.mean_edge_length
    f, b = random_points(m, np.zeros(3), 0.3, 400, seed=4)
    p = AEPatch.from_points(m, f, b)
    P = m.positions(*p.reconstruct())
    a = m.positions(*p.axis_points())
    # rotate about a_1 (CCW about +z)
    ang = 0.7
    q = p.copy().rotate(ang)
    R = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    expect = (P - a[0]) @ R.T + a[0]
    assert _err(m, *q.reconstruct(), expect).max() <= 1e-6
    # translate a_1 by a vector: everything moves by it
    v = np.array([0.41, -0.23, 0.0])
    tf, tb = m.closest_points((a[0] + v)[None])
    q = p.copy().translate(tf[0], tb[0])
    assert _err(m, *q.reconstruct(), P + v).max() <= 1e-6
    # bend at an intermediate axis point: points from k on rotate about a_k
    k = p.axis.count // 2
    q = p.copy().bend(k, -0.5)
    R = np.array([[np.cos(-0.5), -np.sin(-0.5), 0], [np.sin(-0.5), np.cos(-0.5), 0], [0, 0, 1]])
    moved = p.point_axis >= k
    expect = P.copy()
    expect[moved] = (P[moved] - a[k]) @ R.T + a[k]
    assert _err(m, *q.reconstruct(), expect).max() <= 1e-6
    assert not np.allclose(expect[moved], P[moved])
    with pytest.raises(ContactEditError, match="intermediate"):
        p.copy().bend(0, 0.1)


def test_plane_to_cylinder_preserves_geodesic_distances(plane):
    src = plane
    f, b = random_points(src, np.zeros(3), 0.35, 300, seed=7)
    p = AEPatch.from_points(src, f, b)
    cyl = SurfaceMesh(*cylinder(radius=0.5, height=3.0, n_around=120))
    s = cyl.closest_points([[0.5, 0.0, 0.0]])
    t = cyl.closest_points([[0.0, 0.5, 0.3]])
    q = p.transfer(cyl, (s[0][0], s[1][0]), (t[0][0], t[1][0]), mirror=True)
    assert len(q.pairing[0]) == p.count
    Q = cyl.positions(*q.reconstruct())
    unrolled = np.column_stack([0.5 * np.arctan2(Q[:, 1], Q[:, 0]), Q[:, 2]])
    P = src.positions(f, b)[:, :2]
    i, j = np.triu_indices(len(P), 1)
    d_src = np.linalg.norm(P[i] - P[j], axis=1)
    d_dst = np.linalg.norm(unrolled[i] - unrolled[j], axis=1)
    far = d_src > 0.05
    rel = np.abs(d_dst[far] - d_src[far]) / d_src[far]
    assert rel.max() <= 0.01, rel.max()
    # mirrored: orientation of point triples flips
    def area(X, a, b_, c):
        return np.cross(X[b_] - X[a], X[c] - X[a])
    a_, b_, c_ = 0, 1, 2
    assert np.sign(area(P, a_, b_, c_)) == -np.sign(area(unrolled, a_, b_, c_))


def test_transfer_to_remeshed_rotated_copy():
    Vs, Fs = icosphere(5)
    src = SurfaceMesh(bump(Vs), Fs)
    Vt, Ft = hull_sphere(9000, seed=3)
    ang = 0.8
    R = np.array([[np.cos(ang), 0, np.sin(ang)], [0, 1, 0], [-np.sin(ang), 0, np.cos(ang)]])
    dst = SurfaceMesh(bump(Vt) @ R.T, Ft)
    c = src.positions(*src.closest_points([[0.3, 0.2, 1.0]]))
    f, b = random_points(src, c[0], 0.35, 500, seed=9)
    p = AEPatch.from_points(src, f, b)
    a1 = src.positions([p.axis.start_face], p.axis.start_bary[None])
    # a point ~0.3 along a_1's direction gives the "toward" click
    ahead = trace(src, [p.axis.start_face], p.axis.start_bary[None], p.axis.start_dir[None], [0.3])
    tow = src.positions(ahead.faces, ahead.bary)
    s = dst.closest_points(a1 @ R.T)
    t = dst.closest_points(tow @ R.T)
    q = p.transfer(dst, (s[0][0], s[1][0]), (t[0][0], t[1][0]), mirror=False)
    got = dst.positions(*q.reconstruct())
    want = src.positions(f, b) @ R.T
    d = np.linalg.norm(got - want, axis=1) / src.mean_edge_length
    assert np.median(d) <= 0.1, np.median(d)


def test_group_translate_ungroup_equals_member_translation(plane):
    m = plane
    f1, b1 = random_points(m, np.array([-0.3, 0, 0]), 0.15, 150, seed=11)
    f2, b2 = random_points(m, np.array([0.3, 0.1, 0]), 0.15, 150, seed=12)
    p1, p2 = AEPatch.from_points(m, f1, b1, name="a"), AEPatch.from_points(m, f2, b2, name="b")
    g = PatchGroup([p1, p2])
    gf, gb = g.reconstruct()
    both = np.vstack([m.positions(*p1.reconstruct()), m.positions(*p2.reconstruct())])
    assert _err(m, gf, gb, both).max() <= 1e-6
    # untouched ungroup gives the members back exactly
    u1, u2 = g.ungroup()
    assert u1.to_dict() == p1.to_dict() and u2.to_dict() == p2.to_dict()
    v = np.array([0.2, 0.35, 0.0])
    a1 = m.positions([p1.axis.start_face], p1.axis.start_bary[None])[0]
    tf, tb = m.closest_points((a1 + v)[None])
    g.translate(tf[0], tb[0])
    u1, u2 = g.ungroup()
    for orig, moved in ((p1, u1), (p2, u2)):
        a = m.positions([orig.axis.start_face], orig.axis.start_bary[None])[0]
        tf, tb = m.closest_points((a + v)[None])
        solo = orig.copy().translate(tf[0], tb[0])
        assert _err(m, *moved.reconstruct(), m.positions(*solo.reconstruct())).max() <= 1e-6
        assert np.array_equal(moved.axis.lengths, orig.axis.lengths)
        assert np.array_equal(moved.axis.turning, orig.axis.turning)
        assert np.array_equal(moved.point_r, orig.point_r)
        assert np.array_equal(moved.point_theta, orig.point_theta)
    # rotating the group swings the second member around the first one's a_1
    g2 = PatchGroup([p1, p2]).rotate(np.pi / 2)
    P2 = m.positions(*g2.ungroup()[1].reconstruct())
    c2 = m.positions(*p2.reconstruct())
    rel = (c2 - a1)[:, :2]
    assert np.abs((P2 - a1)[:, :2] - np.column_stack([-rel[:, 1], rel[:, 0]])).max() <= 1e-6 * m.mean_edge_length


def test_interpolation_endpoints_and_midpoint(plane):
    m = plane
    f, b = random_points(m, np.zeros(3), 0.2, 200, seed=13)
    a = AEPatch.from_points(m, f, b)
    v = np.array([0.4, 0.2, 0.0])
    p0 = m.positions([a.axis.start_face], a.axis.start_bary[None])[0]
    tf, tb = m.closest_points((p0 + v)[None])
    bb = a.copy().translate(tf[0], tb[0]).rotate(0.6)
    assert AEPatch.interpolate(a, bb, 0.0).to_dict() == a.to_dict()
    assert AEPatch.interpolate(a, bb, 1.0).to_dict() == bb.to_dict()
    mid = AEPatch.interpolate(a, bb, 0.5)
    # on a plane: half the translation and half the rotation about the moving a_1
    P = m.positions(*a.reconstruct())
    R = np.array([[np.cos(0.3), -np.sin(0.3), 0], [np.sin(0.3), np.cos(0.3), 0], [0, 0, 1]])
    expect = (P - p0) @ R.T + p0 + 0.5 * v
    assert _err(m, *mid.reconstruct(), expect).max() <= 1e-6


def test_serialization_roundtrip_and_fingerprint(plane):
    m = plane
    f, b = random_points(m, np.zeros(3), 0.2, 100, seed=14)
    p = AEPatch.from_points(m, f, b, name="index tip")
    d = json.loads(json.dumps(p.to_dict()))
    q = AEPatch.from_dict(d, m)
    assert q.name == "index tip"
    assert _err(m, *q.reconstruct(), m.positions(*p.reconstruct())).max() <= 1e-9
    other = SurfaceMesh(*grid(30, size=3.0))
    with pytest.raises(ContactEditError, match="different mesh topology"):
        AEPatch.from_dict(d, other)
    bad = dict(d)
    del bad["axis"]
    with pytest.raises(ContactEditError, match="malformed"):
        AEPatch.from_dict(bad, m)


def test_custom_axis_and_set_axis(plane):
    m = plane
    f, b = random_points(m, np.zeros(3), 0.3, 200, seed=15)
    pts = m.closest_points([[-0.25, -0.1, 0], [0.0, 0.15, 0], [0.25, -0.1, 0]])
    p = AEPatch.from_points(m, f, b, axis=[(pts[0][i], pts[1][i]) for i in range(3)])
    ax = m.positions(*p.axis_points())
    assert np.linalg.norm(ax[0] - [-0.25, -0.1, 0]) < 1e-9 and np.linalg.norm(ax[-1] - [0.25, -0.1, 0]) < 1e-9
    assert np.count_nonzero(p.axis.turning) == 1          # the drawn corner
    e = _err(m, *p.reconstruct(), m.positions(f, b))
    assert e.max() <= 0.05
    q = p.copy().set_axis((pts[0][0], pts[1][0]), (pts[0][2], pts[1][2]))
    assert np.count_nonzero(q.axis.turning) == 0
    assert _err(m, *q.reconstruct(), m.positions(f, b)).max() <= 0.05


def test_bad_input_raises_and_changes_nothing(plane):
    m = plane
    f, b = random_points(m, np.zeros(3), 0.2, 50, seed=16)
    p = AEPatch.from_points(m, f, b)
    before = json.dumps(p.to_dict())
    with pytest.raises(ContactEditError):
        AEPatch.from_points(m, f[:1], b[:1])
    with pytest.raises(ContactEditError):
        AEPatch.from_points(m, np.full(3, m.n_faces + 5), b[:3])
    with pytest.raises(ContactEditError):
        p.translate(m.n_faces + 1, [1, 0, 0])
    with pytest.raises(ContactEditError):
        p.transfer(m, (f[0], b[0]), (f[0], b[0]))
    with pytest.raises(ContactEditError):
        p.transfer(m, (f[0], b[0]), (f[1], b[1]), radial_scale=-1)
    with pytest.raises(ContactEditError):
        p.transfer("not a mesh", (f[0], b[0]), (f[1], b[1]))
    assert json.dumps(p.to_dict()) == before
    # two separate pieces: a patch may not span both
    V, F = grid(10)
    V2 = V + [5, 0, 0]
    two = SurfaceMesh(np.vstack([V, V2]), np.vstack([F, F + len(V)]))
    with pytest.raises(ContactEditError, match="separate pieces"):
        AEPatch.from_points(two, [0, len(F)], [[1 / 3] * 3] * 2)


def test_self_transfer_along_own_direction_is_identity():
    """Regression (fuzz transfer.self 36): transfer onto the patch's own mesh
    at its own a_1, toward the point 1.5 h along its own start direction,
    must give the same points.  The 1.5 h trace passes exactly through the
    axis's vertex joint, where the Newton shot stalls at 3.5e-6 h; the old
    acceptance (1e-3 h) took its 2.4e-6 rad error and the walk past the
    vertex turned it into 0.36 h.  Now: exact shot or the robust path's start."""
    import pathlib
    import sys
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    from fuzz import inputs
    m = inputs.mesh("small_bumpy")
    f, b = inputs.patch_points(m, 18)
    p = AEPatch.from_points(m, f, b)
    h = m.mean_edge_length
    assert (p.axis.turning != 0).any()          # the axis bends at a vertex joint
    f0, b0, d0 = tangent.project_direction(m, [p.axis.start_face], p.axis.start_bary[None],
                                           p.start_direction()[None])
    res = trace(m, f0, b0, d0, [1.5 * h])
    q = p.transfer(m, (p.axis.start_face, p.axis.start_bary), (int(res.faces[0]), res.bary[0]),
                   mirror=False)
    A, B = p.reconstruct(), q.reconstruct()
    assert np.linalg.norm(m.positions(*A) - m.positions(*B), axis=1).max() < 1e-9 * h
    ang = tangent.signed_angle(m, [p.axis.start_face], p.axis.start_bary[None], p.axis.start_dir[None],
                               [q.axis.start_face], q.axis.start_dir[None])
    assert abs(ang[0]) < 1e-9
