# SPDX-License-Identifier: GPL-3.0-or-later
"""Shortest paths on hard meshes (saddle shadows), bounded work and argument
checks of the geodesic / AE / SPE entry points."""
import pathlib
import sys
import time

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from corpus import geometry  # noqa: E402

from contact_edit_ext.contact_edit import (AEPatch, ContactEditError, SPEPatch, SurfaceMesh,  # noqa: E402
                                           shortest_path, tangent, trace, transport)
from contact_edit_ext.contact_edit import args  # noqa: E402

from surfaces import icosphere  # noqa: E402


@pytest.fixture(scope="module")
def genus4():
    return SurfaceMesh(*geometry.genus(4))


@pytest.fixture(scope="module")
def bumpy():
    return SurfaceMesh(*geometry.coarse_bumpy(n_vertices=1200, amp=0.5))


def _pairs(m, n, seed):
    rng = np.random.default_rng(seed)
    h = m.mean_edge_length
    C = m.positions(np.arange(m.n_faces), np.full((m.n_faces, 3), 1 / 3))
    for _ in range(n):
        a = int(rng.integers(m.n_faces))
        d = np.linalg.norm(C - C[a], axis=1)
        b = int(rng.choice(np.flatnonzero((d > 2 * h) & (d < 15 * h) & (m.components == m.components[a]))))
        yield (a, rng.dirichlet([1, 1, 1])), (b, rng.dirichlet([1, 1, 1]))


@pytest.mark.parametrize("name", ["genus4", "bumpy"])
def test_shortest_path_never_misses_on_hard_meshes(name, request):
    """Random pairs 2-15 h apart: all traced to 1e-6 h (before the bent-leg
    fallback: 47/200 failed on genus4, 11/200 on the hard bumpy blob)."""
    m = request.getfixturevalue(name)
    h = m.mean_edge_length
    bent = 0
    for a, b in _pairs(m, 25, seed=4):
        p = shortest_path(m, a, b)
        assert p.error <= 1e-6 * h
        end = m.positions([b[0]], [b[1]])[0]
        assert np.linalg.norm(p.points[-1] - end) <= 1e-6 * h
        assert np.linalg.norm(p.points[0] - m.positions([a[0]], [a[1]])[0]) <= 1e-12 * h
        assert len(p.seg_faces) == len(p.points) - 1
        # the polyline's own length is the path length (legs joined exactly)
        assert abs(np.linalg.norm(np.diff(p.points, axis=0), axis=1).sum() - p.length) <= 1e-6 * h
        f, bb, d, turned = p.at(m, p.length)
        assert np.linalg.norm(m.positions([f], bb[None])[0] - end) <= 1e-6 * h
        assert turned == pytest.approx(p.total_turning)
        bent += bool(p.legs)
    if name == "genus4":
        assert bent >= 1          # the case the fallback exists for is exercised


def test_shortest_path_length_matches_exact_distance(genus4):
    import igl
    m = genus4
    rng = np.random.default_rng(7)
    h = m.mean_edge_length
    for _ in range(6):
        va = int(rng.integers(m.n_vertices))
        d = np.linalg.norm(m.V - m.V[va], axis=1)
        vb = int(rng.choice(np.flatnonzero((d > 4 * h) & (d < 12 * h))))
        exact = igl.exact_geodesic(m.V, m.F, np.array([va]), np.array([], np.int64),
                                   np.array([vb]), np.array([], np.int64))[0]
        fa, ba = m.vertex_points([va])
        fb, bb = m.vertex_points([vb])
        p = shortest_path(m, (fa[0], ba[0]), (fb[0], bb[0]))
        assert p.length == pytest.approx(exact, rel=1e-3)


def test_transport_through_bent_path_is_reversible(genus4):
    m = genus4
    for a, b in _pairs(m, 12, seed=11):
        p = shortest_path(m, a, b)
        if not p.legs:
            continue
        f0, b0, d0 = tangent.project_direction(m, [a[0]], a[1][None], [[1.0, 0.3, 0.2]])
        f1, b1, d1 = transport(m, a, d0[0], b)
        f2, b2, d2 = transport(m, b, d1, a)
        ang = tangent.signed_angle(m, f0, b0, d0, [f2], d2[None])[0]
        assert abs(ang) < 0.05
        return
    pytest.skip("no bent path among the pairs")


# ---------------------------------------------------------------- bounded work
@pytest.fixture(scope="module")
def sphere_patch():
    m = SurfaceMesh(*icosphere(3))
    f, b = m.closest_points(m.V[m.V[:, 2] > 0.8] * 1.01)
    return m, AEPatch.from_points(m, f, b)


def test_trace_longer_than_the_mesh_is_refused_before_running(sphere_patch):
    m, _ = sphere_patch
    f, b, d = tangent.chart_direction(m, [0], [[1 / 3] * 3], [0.0])
    t0 = time.perf_counter()
    with pytest.raises(ContactEditError, match="total edge length"):
        trace(m, f, b, d, [2 * args.max_trace_length(m)])
    assert time.perf_counter() - t0 < 0.5


def test_transfer_huge_scale_or_tiny_target_errors_fast(sphere_patch):
    m, p = sphere_patch
    s = m.closest_points([[0, 0, 1.0]])
    t = m.closest_points([[0.2, 0, 1.0]])
    start, toward = (s[0][0], s[1][0]), (t[0][0], t[1][0])
    t0 = time.perf_counter()
    with pytest.raises(ContactEditError, match="axis_scale"):
        p.transfer(m, start, toward, axis_scale=1e6)
    V, F = icosphere(1)
    tiny = SurfaceMesh(V * 1e-4, F)
    ts = tiny.closest_points([[0, 0, 1e-4]])
    tt = tiny.closest_points([[0.3e-4, 0, 1e-4]])
    with pytest.raises(ContactEditError, match="far too large"):
        p.transfer(tiny, (ts[0][0], ts[1][0]), (tt[0][0], tt[1][0]))
    assert time.perf_counter() - t0 < 1.0


def test_stored_patches_with_huge_lengths_are_refused(sphere_patch):
    m, p = sphere_patch
    d = p.to_dict()
    d["points"]["r"][0] = 1e9
    with pytest.raises(ContactEditError, match="far too large"):
        AEPatch.from_dict(d, m)
    d = p.to_dict()
    d["axis"]["lengths"][0] = 1e12
    with pytest.raises(ContactEditError, match="far too large"):
        AEPatch.from_dict(d, m)
    f, b = p.reconstruct()
    s = SPEPatch.from_points(m, f, b).to_dict()
    s["r"][0] = 1e9
    with pytest.raises(ContactEditError, match="far too large"):
        SPEPatch.from_dict(s, m)
    for key in ("r", "origin", "theta"):
        bad = SPEPatch.from_points(m, f, b).to_dict()
        del bad[key]
        with pytest.raises(ContactEditError, match="malformed"):
            SPEPatch.from_dict(bad, m)


# ---------------------------------------------------------------- argument checks
def test_bad_arguments_are_refused(sphere_patch):
    m, p = sphere_patch
    ok = (3, np.array([0.2, 0.3, 0.5]))
    q = p.copy()
    for call, match in [
        (lambda: q.bend(0.7 + 1, 0.1), "integer"), (lambda: q.bend(-1, 0.1), "intermediate"),
        (lambda: q.bend(1, np.nan), "angle"), (lambda: q.rotate("a"), "angle"),
        (lambda: q.translate(-1, [1, 0, 0]), "0.."), (lambda: q.translate(0.7, [1, 0, 0]), "integer"),
        (lambda: q.place(3, [1, 0, 0], [0, 0, 0]), "non-zero"),
        (lambda: q.transfer(m, ok, (5, [1, 0, 0]), radial_scale=-1), "radial_scale"),
        (lambda: q.transfer(m, ok, (5, [1, 0, 0]), mirror=1), "mirror"),
        (lambda: AEPatch.interpolate(q, q, 1.5), "t must"),
        (lambda: shortest_path(m, (-1, [1, 0, 0]), ok), "0.."),
        (lambda: shortest_path(m, (0.7, [1, 0, 0]), ok), "integer"),
        (lambda: shortest_path(m, (1, [np.nan, 0, 1]), ok), "NaN"),
        (lambda: shortest_path(m, ok, 5), "surface point"),
        (lambda: trace(m, [0], [[1, 0, 0]], [[1.0, 0, 0]], [-1.0]), ">= 0"),
        (lambda: trace(m, [0], [[1, 0, 0]], [[np.inf, 0, 0]], [1.0]), "NaN"),
        (lambda: transport(m, ok, [1, 0], ok), "3D"),
        (lambda: AEPatch(m, p.axis, [-1] * p.count, p.point_r, p.point_theta), "0.."),
        (lambda: AEPatch(m, p.axis, p.point_axis, p.point_r[:-1], p.point_theta), "shape|entries"),
        (lambda: AEPatch(m, "axis", p.point_axis, p.point_r, p.point_theta), "Axis"),
        (lambda: AEPatch.from_points(m, [0.5, 1], [[1, 0, 0], [0, 1, 0]]), "integer"),
    ]:
        with pytest.raises(ContactEditError, match=match):
            call()
    # nothing was changed by the refused calls
    assert np.array_equal(q.axis.turning, p.axis.turning)
    assert q.axis.start_face == p.axis.start_face


def test_log_map_reports_its_misses(genus4):
    """log_map(refine=True) used to drop shoot's miss: on the genus-4 plate
    some targets (a saddle's shadow) end ~1 h away without a word.  With
    ``return_error=True`` every miss is reported, in h, and equals the miss
    measured by tracing (r, theta) independently; the rest hit to 1e-6 h."""
    from contact_edit_ext.contact_edit import log_map
    m = genus4
    h = m.mean_edge_length
    rng = np.random.default_rng(0)
    reported = 0
    for _ in range(3):
        sf = int(rng.integers(m.n_faces))
        sb = rng.dirichlet([1, 1, 1])
        P = m.positions([sf], sb[None])[0]
        near = np.flatnonzero(np.linalg.norm(m.V - P, axis=1) < 5 * h)
        tf, tb = m.vertex_points(near)
        ref = tangent.project_direction(m, [sf], sb[None], m.face_frames[0][[sf]])[2][0]
        r, th, err = log_map(m, sf, sb, ref, tf, tb, return_error=True)
        r2, th2 = log_map(m, sf, sb, ref, tf, tb)           # the old signature still works
        assert np.array_equal(r, r2) and np.array_equal(th, th2)
        k = len(tf)
        f, b, d = tangent.rotate(m, np.repeat([sf], k), np.repeat(sb[None], k, 0), np.repeat(ref[None], k, 0), th)
        res = trace(m, f, b, d, r)
        true = np.linalg.norm(m.positions(res.faces, res.bary) - m.positions(tf, tb), axis=1) / h
        assert np.abs(true - err).max() < 1e-9          # no silent miss: err is the real miss
        assert (err < 1e-6).mean() > 0.8
        reported += int((err > 0.05).sum())
    assert reported > 0                                  # the corpus does have shadow targets
