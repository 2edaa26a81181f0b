# SPDX-License-Identifier: GPL-3.0-or-later
"""The Boundary and SPE models, point clouds, and the operation matrix
(thesis 4.2-4.5), on surfaces where the answer is known."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import (AEPatch, BoundaryPatch, BoundaryTrack, ContactEditError,
                                           OPERATIONS, PatchGroup, PointCloud, SPEGroup, SPEPatch,
                                           SurfaceMesh, convert, group)
from contact_edit_ext.contact_edit.loops import boundary_loop
from surfaces import cylinder, grid, icosphere, tentacle_case


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def plane():
    return SurfaceMesh(*grid(61, size=2.0, jitter=0.3))


@pytest.fixture(scope="module")
def sphere():
    return SurfaceMesh(*icosphere(5))


def disk(mesh, center, radius):
    return np.linalg.norm(mesh.V - np.asarray(center, float), axis=1) < radius


def centroid(mesh, pts):
    return mesh.positions(*pts).mean(axis=0)


def point(mesh, xyz):
    f, b = mesh.closest_points([xyz])
    return int(f[0]), b[0]


# ---------------------------------------------------------------- the matrix
def test_operation_matrix_and_clear_errors(plane):
    assert set(OPERATIONS) == {"translate", "rotate", "bend", "deform", "interpolate", "group", "transfer"}
    assert OPERATIONS["deform"][1] == ("Boundary",) and OPERATIONS["bend"][1] == ("AE",)
    bp = BoundaryPatch.fit(plane, disk(plane, (0, 0, 0), 0.3))
    sp = SPEPatch.from_points(plane, *plane.vertex_points(np.flatnonzero(disk(plane, (0, 0, 0), 0.3))))
    ae = AEPatch.from_points(plane, *plane.vertex_points(np.flatnonzero(disk(plane, (0, 0, 0), 0.3))))
    for call, model, others in [(lambda: bp.rotate(0.3), "Boundary", "SPE"),
                                (lambda: bp.transfer(plane, (0, np.ones(3) / 3), (1, np.ones(3) / 3)),
                                 "Boundary", "SPE"),
                                (lambda: bp.bend(1, 0.2), "Boundary", "AE"),
                                (lambda: sp.bend(1, 0.2), "SPE", "AE"),
                                (lambda: sp.deform(None, None), "SPE", "Boundary"),
                                (lambda: ae.deform(None, None), "AE", "Boundary"),
                                (lambda: group([bp]), "Boundary", "SPE")]:
        with pytest.raises(ContactEditError, match=f"{model} patches do not support.*{others}"):
            call()
    assert isinstance(group([ae, ae.copy()]), PatchGroup)
    assert isinstance(group([sp, sp.copy()]), SPEGroup)
    assert BoundaryPatch.supports("deform") and not SPEPatch.supports("deform")


def test_conversions_through_surface_points(plane):
    pts = plane.vertex_points(np.flatnonzero(disk(plane, (0.1, 0, 0), 0.35)))
    ae = AEPatch.from_points(plane, *pts)
    b = convert(ae, "Boundary")
    s = convert(b, "SPE")
    a2 = convert(s, "AE")
    n0 = len(pts[0])
    assert abs(len(b.reconstruct()[0]) - n0) <= 0.05 * n0          # same area (vertex clamped)
    assert np.linalg.norm(centroid(plane, a2.reconstruct()) - centroid(plane, pts)) < plane.mean_edge_length
    with pytest.raises(ContactEditError, match="Unknown contact model"):
        convert(ae, "Curve")


# ---------------------------------------------------------------- Boundary
def test_boundary_pack_fills_holes_orders_loop_and_reconstructs(plane):
    mask = disk(plane, (0, 0, 0), 0.4)
    holes = mask & disk(plane, (0.15, 0.0, 0), 0.06)
    painted = mask & ~holes                       # sloppy annotation with a hole
    bp = BoundaryPatch.fit(plane, painted)
    region = np.zeros(plane.n_vertices, bool)
    region[bp.region_vertices()] = True
    assert region[holes].all()                    # never an interior hole
    assert abs(int(region.sum()) - int(mask.sum())) <= 0.05 * mask.sum()
    # ordered loop: consecutive points are mesh neighbours, counter-clockwise about +z
    loop = plane.nearest_vertices(bp.faces, bp.bary)
    g = plane.edge_graph
    assert all(g[u, v] > 0 for u, v in zip(loop, np.roll(loop, -1)))
    P = plane.V[loop]
    area = 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
    assert area > 0.8 * np.pi * 0.4 ** 2 * 0.8
    rv = plane.nearest_vertices([bp.root[0]], bp.root[1][None])[0]
    assert np.linalg.norm(plane.V[rv]) < 2 * plane.mean_edge_length   # most interior point
    # every 4th point: the densified boundary closes the same area
    sparse = BoundaryPatch.fit(plane, painted, step=4)
    assert sparse.count <= bp.count // 4 + 1
    assert abs(len(sparse.region_vertices()) - region.sum()) <= 0.08 * region.sum()
    again = BoundaryPatch.from_dict(bp.to_dict(), plane)
    assert np.array_equal(again.region_vertices(), bp.region_vertices())


def test_boundary_branched_search_through_a_pinch(plane):
    """Two triangles touching at one vertex: the boundary passes the pinch
    twice and the branched search keeps the walk through both lobes."""
    v = int(np.argmin(np.linalg.norm(plane.V, axis=1)))
    offs, vf = plane.vertex_faces
    fan = vf[offs[v]:offs[v + 1]]
    for i in range(len(fan)):
        for j in range(i + 1, len(fan)):
            a, b = set(plane.F[fan[i]]), set(plane.F[fan[j]])
            if a & b != {v}:
                continue
            mask = np.zeros(plane.n_vertices, bool)
            mask[list(a | b)] = True
            if mask[plane.F].all(axis=1).sum() == 2:
                loop = boundary_loop(plane, mask)
                assert len(loop) == 6 and (loop == v).sum() == 2
                return
    pytest.fail("no pinch configuration found")


def test_boundary_translate_on_plane_and_sphere(plane, sphere):
    bp = BoundaryPatch.fit(plane, disk(plane, (0, 0, 0), 0.3))
    n0 = len(bp.region_vertices())
    bp.translate(*point(plane, (0.35, 0.2, 0)))
    c = centroid(plane, bp.reconstruct())
    assert np.linalg.norm(c - [0.35, 0.2, 0]) < 0.5 * plane.mean_edge_length
    assert abs(len(bp.region_vertices()) - n0) <= 0.08 * n0
    # on the sphere: a cap around the north pole moved 0.6 rad toward +y keeps its size
    cap = BoundaryPatch.fit(sphere, sphere.V[:, 2] > np.cos(0.3))
    m0 = len(cap.region_vertices())
    target = np.array([0, np.sin(0.6), np.cos(0.6)])
    cap.translate(*point(sphere, target))
    V = sphere.V[cap.region_vertices()]
    assert abs(len(V) - m0) <= 0.12 * m0           # vertex clamping of the traced boundary
    ang = np.arccos(np.clip(V @ target, -1, 1))
    assert ang.max() < 0.3 + 2 * sphere.mean_edge_length


def test_boundary_non_isometric_deformation(plane):
    bp = BoundaryPatch.fit(plane, disk(plane, (0, 0, 0), 0.25))
    n0 = len(bp.region_vertices())
    big = bp.copy().scale(1.5)
    assert 2.25 * 0.85 < len(big.region_vertices()) / n0 < 2.25 * 1.15
    small = bp.copy().scale(0.6)
    assert 0.36 * 0.75 < len(small.region_vertices()) / n0 < 0.36 * 1.25
    # any edit of the boundary: an ellipse
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    f, b = plane.closest_points(np.column_stack([0.5 * np.cos(t), 0.2 * np.sin(t), 0 * t]))
    bp.deform(f, b)
    V = plane.V[bp.region_vertices()]
    assert np.ptp(V[:, 0]) > 0.9 and np.ptp(V[:, 1]) < 0.5
    bp.move_point(0, *point(plane, (0.7, 0, 0)))
    assert plane.V[bp.region_vertices()][:, 0].max() > 0.65
    with pytest.raises(ContactEditError, match="does not exist"):
        bp.move_point(99, *point(plane, (0, 0, 0)))


def test_boundary_interpolation_and_contact_making(plane):
    S = BoundaryPatch.fit(plane, disk(plane, (-0.3, 0, 0), 0.2))
    T = BoundaryPatch.fit(plane, disk(plane, (0.3, 0.1, 0), 0.32))
    assert S.count != T.count                    # resampled to equal counts
    h = plane.mean_edge_length
    q0, q1 = BoundaryPatch.interpolate(S, T, 0.0), BoundaryPatch.interpolate(S, T, 1.0)
    assert np.linalg.norm(centroid(plane, q0.reconstruct()) - centroid(plane, S.reconstruct())) < h
    assert np.linalg.norm(centroid(plane, q1.reconstruct()) - centroid(plane, T.reconstruct())) < h
    mid = BoundaryPatch.interpolate(S, T, 0.5)
    assert np.linalg.norm(centroid(plane, mid.reconstruct()) - [0.0, 0.05, 0]) < h
    area = len(mid.region_vertices()) / len(plane.V) * 4.0          # plane is 2 x 2
    assert abs(area - np.pi * 0.26 ** 2) < 0.15 * np.pi * 0.26 ** 2
    track = BoundaryTrack([(1.0, S), (2.0, T)], make=0.5, break_=2.5)
    assert track.at(0.4) is None and track.at(2.6) is None and not track.active(2.7)
    sizes = [len(track.at(t).region_vertices()) for t in (0.7, 0.85, 1.0)]
    assert sizes[0] < sizes[1] < sizes[2]
    assert sizes[2] == len(S.region_vertices())
    assert len(track.at(2.0).region_vertices()) == len(T.region_vertices())
    assert len(track.at(2.4).region_vertices()) < len(T.region_vertices())
    with pytest.raises(ContactEditError, match="make <= first key"):
        BoundaryTrack([(1.0, S)], make=1.5)


# ---------------------------------------------------------------- SPE on meshes
def test_spe_pack_reconstruct_rotate_translate_on_plane(plane):
    rng = np.random.default_rng(0)
    P = np.column_stack([rng.uniform(-0.25, 0.25, 300), rng.uniform(-0.1, 0.1, 300), np.zeros(300)])
    f, b = plane.closest_points(P)
    h = plane.mean_edge_length
    sp = SPEPatch.from_points(plane, f, b)
    assert sp.toward is not None and sp.origin is not None          # chosen, readable
    Q = plane.positions(*sp.reconstruct())
    assert np.linalg.norm(Q - P, axis=1).max() < 0.8 * h             # nearest vertex
    assert not sp.foldover.any()
    o = plane.positions([sp.origin[0]], sp.origin[1][None])[0]
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    Qr = plane.positions(*sp.copy().rotate(np.pi / 2).reconstruct())
    assert np.linalg.norm((P - o) @ R.T + o - Qr, axis=1).max() < 1.2 * h
    dst = point(plane, o + [0.3, -0.2, 0])
    Qt = plane.positions(*sp.copy().translate(dst).reconstruct())
    shift = plane.positions([dst[0]], dst[1][None])[0] - o
    assert np.linalg.norm(P + shift - Qt, axis=1).max() < 1.2 * h
    # interpolation: half way and half the rotation
    a = sp.copy()
    bb = sp.copy().translate(dst).rotate(0.8)
    mid = SPEPatch.interpolate(a, bb, 0.5)
    c, s = np.cos(0.4), np.sin(0.4)
    Rm = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    Qm = plane.positions(*mid.reconstruct())
    assert np.linalg.norm((P - o) @ Rm.T + o + 0.5 * shift - Qm, axis=1).max() < 1.5 * h
    again = SPEPatch.from_dict(sp.to_dict(), plane)
    assert np.array_equal(again.reconstruct()[0], sp.reconstruct()[0])


def test_spe_origin_and_toward_map_on_transfer(plane):
    """transfer(start, toward): origin -> start, origin->toward -> start->toward."""
    V, F = cylinder(0.5, 3.0, 96)
    cyl = SurfaceMesh(V, F)
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-0.3, 0.3, 400), rng.uniform(-0.15, 0.15, 400), np.zeros(400)])
    f, b = plane.closest_points(P)
    sp = SPEPatch.from_points(plane, f, b, origin=point(plane, (0, 0, 0)), toward=point(plane, (0.2, 0, 0)))
    # start on the cylinder at (0.5, 0, 0); direction around it (+y): x on the plane -> arc
    moved = sp.transfer(cyl, point(cyl, (0.5, 0, 0)), point(cyl, (0.5 * np.cos(0.3), 0.5 * np.sin(0.3), 0)),
                        mirror=False)
    Q = cyl.positions(*moved.reconstruct())
    want = np.column_stack([0.5 * np.cos(P[:, 0] / 0.5), 0.5 * np.sin(P[:, 0] / 0.5), P[:, 1]])
    h = cyl.mean_edge_length
    err = np.linalg.norm(Q - want, axis=1)
    assert np.median(err) < 0.6 * h and err.max() < 1.5 * h
    assert np.array_equal(moved.pairing[0], np.arange(sp.count))
    mirrored = sp.transfer(cyl, point(cyl, (0.5, 0, 0)), point(cyl, (0.5 * np.cos(0.3), 0.5 * np.sin(0.3), 0)))
    Qm = cyl.positions(*mirrored.reconstruct())
    assert np.median(np.abs(Qm[:, 2] + P[:, 1])) < 0.6 * h             # reflected across the axis


def test_spe_translate_on_sphere_keeps_shape(sphere):
    cap = np.flatnonzero(sphere.V[:, 2] > np.cos(0.35))
    f, b = sphere.vertex_points(cap)
    sp = SPEPatch.from_points(sphere, f, b)
    P0 = sphere.positions(f, b)
    sp.translate(point(sphere, (0, np.sin(0.9), np.cos(0.9))))
    Q = sphere.positions(*sp.reconstruct())
    i, j = np.random.default_rng(0).integers(0, len(cap), (2, 300))
    d0 = np.linalg.norm(P0[i] - P0[j], axis=1)
    d1 = np.linalg.norm(Q[i] - Q[j], axis=1)
    assert np.median(np.abs(d1 - d0)) < sphere.mean_edge_length


def test_spe_group_moves_children_with_the_parent(plane):
    h = plane.mean_edge_length
    pa = np.flatnonzero(disk(plane, (0, 0, 0), 0.15))
    ch = np.flatnonzero(disk(plane, (0.4, 0, 0), 0.1))
    parent = SPEPatch.from_points(plane, *plane.vertex_points(pa))
    child = SPEPatch.from_points(plane, *plane.vertex_points(ch))
    g = group([parent, child])
    o = plane.positions([parent.origin[0]], parent.origin[1][None])[0]
    g.rotate(np.pi / 2)
    _, child_pts = g.reconstruct()
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    want = (plane.V[ch] - o) @ R.T + o
    got = plane.positions(*child_pts)
    assert np.linalg.norm(want.mean(axis=0) - got.mean(axis=0)) < 1.5 * h
    g.translate(point(plane, o + [-0.3, 0, 0]))
    members = g.ungroup()
    assert len(members) == 2
    assert np.linalg.norm(plane.positions(*members[1].reconstruct()).mean(axis=0)
                          - (want.mean(axis=0) + [-0.3, 0, 0])) < 2 * h


# ---------------------------------------------------------------- point clouds
@pytest.fixture(scope="module")
def sphere_cloud():
    n = 8000
    i = np.arange(n) + 0.5
    phi, th = np.arccos(1 - 2 * i / n), np.pi * (1 + 5 ** 0.5) * i
    P = np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    P += np.random.default_rng(0).normal(scale=0.002, size=P.shape)      # scan noise
    return PointCloud(P)


def test_spe_on_a_point_cloud_and_between_cloud_and_mesh(sphere_cloud, sphere):
    cl = sphere_cloud
    idx = np.flatnonzero(np.linalg.norm(cl.P - [0, 0, 1], axis=1) < 0.4)
    sp = SPEPatch.from_points(cl, idx)
    assert np.array_equal(sp.reconstruct(), idx) and not sp.foldover.any()
    # cloud -> mesh, same place and direction
    st, tw = point(sphere, cl.P[sp.origin]), point(sphere, cl.P[sp.toward])
    Q = sphere.positions(*sp.transfer(sphere, st, tw, mirror=False).reconstruct())
    err = np.linalg.norm(Q - cl.P[idx], axis=1)
    assert np.median(err) < 0.8 * cl.spacing and err.max() < 3 * cl.spacing
    # mesh -> cloud
    f, b = sphere.closest_points(cl.P[idx])
    sm = SPEPatch.from_points(sphere, f, b)
    s2 = int(cl.tree.query(sphere.positions([sm.origin[0]], sm.origin[1][None]))[1][0])
    t2 = int(cl.tree.query(sphere.positions([sm.toward[0]], sm.toward[1][None]))[1][0])
    got = cl.P[sm.transfer(cl, s2, t2, mirror=False).reconstruct()]
    err = np.linalg.norm(got - sphere.positions(f, b), axis=1)
    assert np.median(err) < 0.8 * cl.spacing and err.max() < 3 * cl.spacing
    # rotation and translation on the cloud
    r = cl.P[sp.copy().rotate(np.pi / 2).reconstruct()]
    turn = np.median(wrap(np.arctan2(r[:, 1], r[:, 0]) - np.arctan2(cl.P[idx, 1], cl.P[idx, 0])))
    assert abs(turn - np.pi / 2) < 0.15
    dst = int(cl.tree.query([0, np.sin(0.5), np.cos(0.5)])[1])
    moved = cl.P[sp.copy().translate(dst).reconstruct()]
    c = moved.mean(axis=0)
    assert np.arccos(np.clip(c @ cl.P[dst] / np.linalg.norm(c) / np.linalg.norm(cl.P[dst]), -1, 1)) < 0.05
    with pytest.raises(ContactEditError, match="connectivity"):
        SPEPatch.interpolate(sp, sp.copy().translate(dst), 0.5)
    half = SPEPatch.interpolate(sp, sp.copy().rotate(1.0), 0.5)      # rotation only: fine
    assert half.count == sp.count


def test_non_manifold_scan_spe_works_ae_refuses():
    V, F = icosphere(4)
    # a fin glued onto one edge: three faces share that edge
    e0, e1 = F[0, 0], F[0, 1]
    V2 = np.vstack([V, (V[e0] + V[e1]) / 2 * 1.3])
    F2 = np.vstack([F, [[e0, e1, len(V)]]])
    with pytest.raises(ContactEditError):
        SurfaceMesh(V2, F2)                   # so no AE patch can be made on it
    cl = PointCloud.from_mesh(V2, F2)
    idx = np.flatnonzero(np.linalg.norm(cl.P - [0, 0, 1], axis=1) < 0.45)
    sp = SPEPatch.from_points(cl, idx)
    assert np.array_equal(sp.reconstruct(), idx)


def test_tentacle_around_a_pole_ae_holds_spe_folds_over(monkeypatch):
    """Fig. 4.8 / 4.10: a helical strip winding 1.2 times around a cylinder,
    transferred onto a thicker one; the isometric answer is known.  The SPE
    pack is refused (the strip wraps past one chart); with the refusal off,
    the transferred SPE patch folds over and says so."""
    from contact_edit_ext.contact_edit import spe
    c = tentacle_case()
    src, tgt, (f, b), axis = c["src"], c["tgt"], c["points"], c["axis"]
    start, toward, want = c["start"], c["toward"], c["want"]
    h = src.mean_edge_length
    ae = AEPatch.from_points(src, f, b, axis=axis).transfer(tgt, start, toward, mirror=False)
    e_ae = np.linalg.norm(tgt.positions(*ae.reconstruct()) - want, axis=1)
    with pytest.raises(ContactEditError, match=r"of 1500 points .* wraps around .* Use an AE patch"):
        SPEPatch.from_points(src, f, b, origin=axis[0], toward=axis[1])
    monkeypatch.setattr(spe, "MAX_MISSED", 1.0)
    sp = SPEPatch.from_points(src, f, b, origin=axis[0], toward=axis[1]).transfer(tgt, start, toward,
                                                                                  mirror=False)
    e_sp = np.linalg.norm(tgt.positions(*sp.reconstruct()) - want, axis=1)
    assert e_ae.max() < 0.05 * h                              # measured 0.009 h
    assert np.median(e_sp) > 5 * h                            # measured 24 h: folded over
    bad = e_sp > 3 * h
    assert sp.foldover[bad].mean() > 0.9                      # reported, not silent
    assert np.percentile(e_sp[~sp.foldover], 95) < 3 * h
