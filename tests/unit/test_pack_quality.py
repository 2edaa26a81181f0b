# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-point pack quality (pack_error, missed) on hard meshes, and the flags
kept through copies, operations and save/reload; vectorised vertex charts."""
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from corpus import geometry  # noqa: E402

from contact_edit_ext.contact_edit import AEPatch, PatchGroup, SPEPatch, SurfaceMesh, tangent  # noqa: E402
from contact_edit_ext.contact_edit.ae import MISS_H  # noqa: E402


@pytest.fixture(scope="module")
def genus4():
    return SurfaceMesh(*geometry.genus(4))


def _disc(m, n, rng):
    h = m.mean_edge_length
    a = int(rng.integers(m.n_faces))
    c = m.positions([a], [[1 / 3] * 3])[0]
    near = np.argsort(np.linalg.norm(m.V - c, axis=1))[:n]
    return m.closest_points(m.V[near] + rng.normal(scale=0.2 * h, size=(n, 3)))


@pytest.fixture(scope="module")
def packs(genus4):
    rng = np.random.default_rng(1)
    out = []
    for _ in range(5):
        f, b = _disc(genus4, int(rng.integers(100, 250)), rng)
        out.append((f, b, AEPatch.from_points(genus4, f, b)))
    return out


def test_pack_error_is_the_measured_reconstruction_error(genus4, packs):
    m = genus4
    h = m.mean_edge_length
    errs, flags = [], []
    for f, b, p in packs:
        rf, rb = p.reconstruct()
        e = np.linalg.norm(m.positions(rf, rb) - m.positions(f, b), axis=1) / h
        assert p.pack_error.shape == (p.count,) and p.missed.dtype == bool
        assert np.abs(p.pack_error - e).max() <= 1e-9
        assert np.array_equal(p.missed, p.pack_error > MISS_H)
        errs.append(e)
        flags.append(p.missed)
    e, fl = np.concatenate(errs), np.concatenate(flags)
    assert fl.mean() <= 0.005                 # before the retries: ~7 % of points > 0.05 h here
    assert e[~fl].max(initial=0.0) <= MISS_H
    assert np.median(e) <= 1e-8


def test_flags_survive_copy_operations_and_save(genus4, packs):
    m = genus4
    _, _, p = packs[0]
    p = p.copy()
    p.missed[[0, 3]] = True
    p.pack_error[[0, 3]] = [0.5, 2.0]
    for q in (p.copy(), p.copy().rotate(0.3), AEPatch.from_dict(p.to_dict(), m),
              p.transfer(m, (p.axis.start_face, p.axis.start_bary),
                         (int(p.axis_points()[0][-1]), p.axis_points()[1][-1]))):
        assert np.array_equal(q.missed, p.missed)
        assert np.array_equal(q.pack_error, p.pack_error)
    d = p.to_dict()
    assert d["points"]["missed"][3] is True and d["points"]["pack_error"][3] == 2.0
    del d["points"]["missed"], d["points"]["pack_error"]        # an old dict
    old = AEPatch.from_dict(d, m)
    assert not old.missed.any() and not old.pack_error.any()
    g = PatchGroup([p, packs[1][2]])
    assert g.missed.sum() == 2 + packs[1][2].missed.sum()
    assert len(g.pack_error) == g.count


def test_spe_pack_reports_points_beyond_their_face(genus4, packs):
    m = genus4
    f, b, _ = packs[1]
    s = SPEPatch.from_points(m, f, b)
    assert s.pack_error.shape == (s.count,)
    assert np.array_equal(s.missed, s.pack_error > MISS_H)
    assert s.missed.mean() <= 0.2
    t = SPEPatch.from_dict(s.to_dict(), m)
    assert np.array_equal(t.missed, s.missed) and np.allclose(t.pack_error, s.pack_error)


def test_vertex_charts_round_trip_vectorised(genus4):
    """chart_direction / chart_angle / projection at many vertex points at
    once (no per-point loop) are inverse to each other."""
    m = genus4
    rng = np.random.default_rng(2)
    f, b = m.vertex_points(rng.integers(0, m.n_vertices, 2000))
    alpha = rng.uniform(-np.pi, np.pi, 2000)
    cf, cb, cd = tangent.chart_direction(m, f, b, alpha)
    back = tangent.chart_angle(m, cf, cb, cd)
    assert np.abs((back - alpha + np.pi) % (2 * np.pi) - np.pi).max() <= 1e-9
    pf, pb, pd = tangent.project_direction(m, cf, cb, cd)
    assert np.abs(np.einsum("ij,ij->i", pd, cd) - 1).max() <= 1e-9


def test_spe_search_skips_the_folded_chart(genus4, packs):
    """SPE reconstruction searches the origin's unfolded chart only: on
    genus4, vertices past a fold (the logmap wrapping round the plate's rim)
    map onto coordinates near the origin and used to capture points up to
    20 h away (4.3 % of these packs' points flagged before, 0.6 % now)."""
    m = genus4
    flags = []
    for f, b, _ in packs:
        s = SPEPatch.from_points(m, f, b)
        rf, rb = s.reconstruct()
        assert np.array_equal(s.missed, s.pack_error > MISS_H)
        d = s._d
        _, ids, C, dist, sound = d.coords(s.origin, s.ref_dir, d.reach(s.r.max()))
        chosen = np.searchsorted(ids, m.F[rf, np.argmax(rb, axis=1)])
        assert sound[chosen].all()                 # every reconstructed vertex is in the chart
        assert 0.2 < sound.mean() < 1.0            # the chart does exclude the fold here
        flags.append(s.missed)
    assert np.concatenate(flags).mean() <= 0.01


def test_unfolded_chart_drops_vertices_past_a_fold():
    """A strip whose chart folds back at x = 1 (x -> 2 - x): the faces past
    the fold turn clockwise in the chart; their vertices are no candidates,
    the vertices before it (the fold line included) are."""
    from contact_edit_ext.contact_edit.domains import _unfolded
    nx, ny = 21, 5
    x, y = np.meshgrid(np.linspace(0, 2, nx), np.linspace(0, 0.4, ny), indexing="ij")
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    X = x.ravel()
    C = np.column_stack([np.where(X <= 1, X, 2 - X), y.ravel()])
    dist = np.hypot(X, y.ravel())
    sound = _unfolded(F, C, dist, v0=0, h=0.1)
    assert sound[X <= 1 + 1e-9].all() and not sound[X > 1 + 1e-9].any()
    C2 = np.column_stack([X, y.ravel()])                         # no fold: everything is sound
    assert _unfolded(F, C2, dist, v0=0, h=0.1).all()


def test_spe_pack_refuses_a_patch_wrapping_round_the_rim(genus4, monkeypatch):
    """A pack with more than 0.5 % of its points missed (here a 3D disc
    reaching round the plate's rim onto its underside) is refused with the
    cause; the others keep at most that many flags, none unflagged off."""
    from contact_edit_ext.contact_edit import ContactEditError, spe
    m = genus4
    rng = np.random.default_rng(1)
    discs = [_disc(m, int(rng.integers(100, 401)), rng) for _ in range(5)]
    for f, b in discs[:4]:
        s = SPEPatch.from_points(m, f, b)
        assert s.missed.sum() <= int(0.005 * s.count)
        rf, rb = s.reconstruct()
        e = np.linalg.norm(m.positions(rf, rb) - m.positions(f, b), axis=1) / m.mean_edge_length
        assert e[~s.missed].max() <= 1.5                       # vertex resolution: measured 1.0 h
    f, b = discs[4]
    with pytest.raises(ContactEditError, match=r"of 304 points .* wraps around .* Use an AE patch"):
        SPEPatch.from_points(m, f, b)
    monkeypatch.setattr(spe, "MAX_MISSED", 1.0)
    s = SPEPatch.from_points(m, f, b)
    assert s.missed.mean() > 0.02                              # measured 13 of 304
    # the missed points are on the plate's underside (normals opposite the origin's)
    assert (m.face_normals[f[s.missed]] @ m.face_normals[s.origin[0]] < -0.5).mean() > 0.8


def test_spe_pack_names_separate_islands(genus4):
    from contact_edit_ext.contact_edit import ContactEditError
    m = genus4
    lo, hi = np.argmin(m.V[:, 0]), np.argmax(m.V[:, 0])
    pts = []
    for v in (lo, hi):
        near = np.argsort(np.linalg.norm(m.V - m.V[v], axis=1))[:40]
        pts.append(m.vertex_points(near))
    f = np.concatenate([pts[0][0], pts[1][0]])
    b = np.vstack([pts[0][1], pts[1][1]])
    with pytest.raises(ContactEditError, match="separate islands"):
        SPEPatch.from_points(m, f, b)


def test_cloud_spe_packs_on_the_chart_it_searches():
    """On a cloud, packing iterates to the sub-cloud reconstruct() uses, so
    every point comes back as itself (before: 1 point in ~60 off by a
    neighbour on a quarter of coarse dabs)."""
    from contact_edit_ext.contact_edit import PointCloud
    V, _ = geometry.coarse_bumpy(n_vertices=1200, amp=0.5)
    c = PointCloud(V)
    rng = np.random.default_rng(3)
    for _ in range(6):
        i0 = int(rng.integers(c.n_points))
        idx = np.argsort(np.linalg.norm(c.P - c.P[i0], axis=1))[:int(rng.integers(30, 120))]
        s = SPEPatch.from_points(c, idx)
        assert np.array_equal(s.reconstruct(), idx) and not s.missed.any()
