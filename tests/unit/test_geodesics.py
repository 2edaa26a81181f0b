# SPDX-License-Identifier: GPL-3.0-or-later
"""Tracing, shooting, logmap, shortest paths and transport against analytic answers."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import SurfaceMesh, log_map, shortest_path, tangent, trace, transport

from surfaces import grid, icosphere


@pytest.fixture(scope="module")
def sphere():
    return SurfaceMesh(*icosphere(5))


def test_trace_stays_on_great_circle(sphere):
    m = sphere
    h = m.mean_edge_length
    rng = np.random.default_rng(3)
    f = rng.integers(0, m.n_faces, 30)
    b = rng.dirichlet([1, 1, 1], 30)
    ff, bb, d = tangent.chart_direction(m, f, b, rng.uniform(-np.pi, np.pi, 30))
    res = trace(m, ff, bb, d, np.full(30, 1.0), paths=True)
    assert not res.hit_boundary.any()
    assert np.abs(res.length - 1.0).max() < 1e-9
    for (pts, segf), p0, d0 in zip(res.paths, m.positions(ff, bb), d):
        n = np.cross(p0, d0)
        n /= np.linalg.norm(n)
        # polyhedral geodesic vs great circle: off-plane distance within a small fraction of h
        assert np.abs(pts @ n).max() < 0.1 * h
        # recovered end face really contains the end point
    end = m.positions(res.faces, res.bary)
    assert np.abs(end - np.array([p[0][-1] for p in res.paths])).max() < 1e-9 * h
    # end direction is tangent to the end face
    assert np.abs(np.einsum("ij,ij->i", res.dirs, m.face_normals[res.faces])).max() < 1e-9


def test_chained_traces_equal_one_long_trace(sphere):
    m = sphere
    h = m.mean_edge_length
    f, b = np.array([10]), np.array([[0.2, 0.3, 0.5]])
    f, b, d = tangent.chart_direction(m, f, b, np.array([0.3]))
    long = trace(m, f, b, d, [60 * h])
    cf, cb, cd = f, b, d
    for _ in range(20):
        r = trace(m, cf, cb, cd, [3 * h])
        cf, cb, cd = tangent.rotate(m, r.faces, r.bary, r.dirs, np.zeros(1))
    assert np.linalg.norm(m.positions(cf, cb) - m.positions(long.faces, long.bary)) < 5e-10 * h


def test_boundary_hit_is_reported():
    m = SurfaceMesh(*grid(20))
    f, b = m.closest_points([[0.0, 0.0, 0.0]])
    f, b, d = tangent.project_direction(m, f, b, [[1.0, 0.0, 0.0]])
    res = trace(m, f, b, d, [5.0])
    assert res.hit_boundary[0]
    assert res.length[0] == pytest.approx(1.0, abs=1e-6)


def test_shortest_path_and_holonomy(sphere):
    m = sphere
    corners = np.eye(3)
    f, b = m.closest_points(corners)
    pts = [(f[i], b[i]) for i in range(3)]
    path = shortest_path(m, pts[0], pts[1])
    assert path.length == pytest.approx(np.pi / 2, rel=2e-3)
    assert path.error < 1e-8 * m.mean_edge_length
    # interior polyline points lie on mesh edges: one barycentric coordinate ~ 0
    inner = path.points[1:-1]
    bb = m.barycentric(path.seg_faces[1:], inner)
    assert np.abs(bb).min(axis=1).max() < 1e-9
    f0, b0, d0 = path.start_dir
    cur, cd = pts[0], d0
    for nxt in (pts[1], pts[2], pts[0]):
        cf, cb, cd = transport(m, cur, cd, nxt)
        cur = (cf, cb)
    rot = tangent.signed_angle(m, np.array([f0]), b0[None], d0[None], np.array([cur[0]]), cd[None])[0]
    # enclosed area of an octant / R^2 = pi/2
    assert rot == pytest.approx(np.pi / 2, rel=0.02)


def test_log_map_inverts_exp(sphere):
    m = sphere
    h = m.mean_edge_length
    f, b = m.closest_points([[0.0, 0.0, 1.0]])
    sf, sb, sd = tangent.project_direction(m, f, b, [[1.0, 0.0, 0.0]])
    rng = np.random.default_rng(5)
    tf = rng.integers(0, m.n_faces, 3000)
    tb = rng.dirichlet([1, 1, 1], 3000)
    Q = m.positions(tf, tb)
    keep = Q[:, 2] > np.cos(0.35)
    tf, tb, Q = tf[keep], tb[keep], Q[keep]
    r_vhm, th_vhm = log_map(m, sf[0], sb[0], sd[0], tf, tb, refine=False)
    P0 = m.positions(sf, sb)[0]
    Qn = Q / np.linalg.norm(Q, axis=1, keepdims=True)
    r_true = np.arccos(np.clip(Qn @ P0, -1, 1))
    assert np.abs(r_vhm - r_true).max() < 0.05 * h
    r, th = log_map(m, sf[0], sb[0], sd[0], tf, tb, refine=True)
    k = len(tf)
    ff, bb, dd = tangent.rotate(m, np.repeat(sf, k), np.repeat(sb, k, 0), np.repeat(sd, k, 0), th)
    res = trace(m, ff, bb, dd, r)
    assert np.linalg.norm(m.positions(res.faces, res.bary) - Q, axis=1).max() < 1e-8 * h
    # theta agrees with the azimuth about the pole measured from +x (CCW about +z)
    az = np.arctan2(Q[:, 1], Q[:, 0])
    dth = (th - az + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(dth[r_true > 5 * h]).max() < 0.02
