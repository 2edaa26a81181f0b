# SPDX-License-Identifier: GPL-3.0-or-later
"""Stroke sampling on raw (possibly posed) arrays: point counts, band width,
dabs, the eraser's mask, and every error an artist can provoke."""
import time

import numpy as np
import pytest

from contact_edit_ext.contact_edit import ContactEditError, SurfacePoints, near_stroke, sample_band
from contact_edit_ext.contact_edit.polyline import densify

from surfaces import grid

R, S_, L = 1.5, 0.25, 12.0          # radius, spacing, stroke length


@pytest.fixture(scope="module")
def plane():
    """Unit-spaced irregular grid, 40 x 40 units, in z = 0."""
    return grid(41, size=40.0, jitter=0.3)


def seg_distance(P, S):
    """Brute-force distance of points P to the polyline S."""
    S = np.asarray(S, float).reshape(-1, 3)
    if len(S) == 1:
        return np.linalg.norm(P - S[0], axis=1)
    A, AB = S[:-1], np.diff(S, axis=0)
    t = np.einsum("kij,ij->ki", P[:, None] - A, AB) / np.maximum((AB * AB).sum(1), 1e-300)
    Q = A + np.clip(t, 0, 1)[..., None] * AB
    return np.linalg.norm(P[:, None] - Q, axis=2).min(axis=1)


def line(n=7, length=L, y=0.0):
    """A straight stroke along x through n unevenly spaced points."""
    t = np.sort(np.concatenate([[0, 1], np.random.default_rng(3).uniform(0, 1, n - 2)]))
    return np.column_stack([(t - 0.5) * length, np.full(n, y), np.zeros(n)])


@pytest.mark.parametrize("seed", [0, 1])
def test_straight_stroke_count_distance_and_width(plane, seed):
    V, F = plane
    stroke = line()
    sp = sample_band(V, F, stroke, R, S_, seed=seed)
    assert isinstance(sp, SurfacePoints)
    assert sp.faces.dtype == np.int64 and sp.bary.dtype == np.float64
    expect = (2 * R * L + np.pi * R ** 2) / S_ ** 2          # capsule area / spacing^2 = 908
    assert abs(len(sp) - expect) <= 0.15 * expect, (len(sp), expect)
    P = sp.positions(V, F)
    assert seg_distance(P, stroke).max() <= R + 1e-9
    width = np.ptp(P[:, 1])                                   # perpendicular to the stroke
    assert width >= 1.8 * R
    assert np.ptp(P[:, 0]) >= L + 1.8 * R                     # the round caps
    # three times the radius: at least 2.5 times the width
    wide = sample_band(V, F, stroke, 3 * R, S_, seed=seed).positions(V, F)
    assert seg_distance(wide, stroke).max() <= 3 * R + 1e-9
    assert np.ptp(wide[:, 1]) >= 2.5 * width


def test_density_is_uniform_across_the_band(plane):
    V, F = plane
    P = sample_band(V, F, line(), R, S_).positions(V, F)
    mid = np.abs(P[:, 0]) < L / 2 - 1
    inner, outer = np.abs(P[mid, 1]) < R / 2, np.abs(P[mid, 1]) >= R / 2
    assert 0.8 <= inner.sum() / outer.sum() <= 1.25


def test_dab_is_a_disk(plane):
    V, F = plane
    c = np.array([1.3, -2.2, 0.0])
    r = 3.0
    sp = sample_band(V, F, c[None], r, S_)
    expect = np.pi * r ** 2 / S_ ** 2                          # 452
    assert abs(len(sp) - expect) <= 0.2 * expect, (len(sp), expect)
    P = sp.positions(V, F)
    d = np.linalg.norm(P - c, axis=1)
    assert d.max() <= r + 1e-9 and d.max() >= 0.95 * r
    # a held mouse (the same point repeated) is the same dab
    again = sample_band(V, F, np.repeat(c[None], 5, axis=0), r, S_)
    assert np.array_equal(again.faces, sp.faces) and np.array_equal(again.bary, sp.bary)
    # a flat (n, 3) or a bare (3,) point both work
    assert len(sample_band(V, F, c, r, S_)) == len(sp)


def test_seed_is_deterministic(plane):
    V, F = plane
    a = sample_band(V, F, line(), R, S_, seed=5)
    b = sample_band(V, F, line(), R, S_, seed=5)
    c = sample_band(V, F, line(), R, S_, seed=6)
    assert np.array_equal(a.faces, b.faces) and np.array_equal(a.bary, b.bary)
    assert len(a) != len(c) or not np.array_equal(a.bary, c.bary)


def test_deformed_positions_give_rest_valid_points(plane):
    V, F = plane
    # bend the plane around a cylinder (radius 8, axis y) and rotate it
    rc = 8.0
    def pose(X):
        x, y = X[:, 0], X[:, 1]
        B = np.column_stack([rc * np.sin(x / rc), y, rc * (1 - np.cos(x / rc))])
        a = 0.7
        Rm = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]) @ \
            np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        return B @ Rm.T + np.array([0.3, -1.0, 2.0])
    Vd = pose(V)
    rest_stroke = np.column_stack([np.linspace(-6, 6, 25), np.full(25, 0.5), np.zeros(25)])
    stroke = pose(rest_stroke)
    sp = sample_band(Vd, F, stroke, R, S_)
    P = sp.positions(Vd, F)
    assert seg_distance(P, stroke).max() <= R + 1e-9
    expect = (2 * R * L + np.pi * R ** 2) / S_ ** 2
    assert abs(len(sp) - expect) <= 0.15 * expect
    # the same (face, bary) on the rest mesh: the band around the rest stroke
    # (bending is isometric; chord vs arc differs by ~1e-2 here)
    rest = sp.positions(V, F)
    assert seg_distance(rest, rest_stroke).max() <= R + 0.02
    assert np.ptp(rest[:, 1]) >= 1.8 * R
    # normals of the posed triangles are unit and follow the bent surface
    N = sp.normals(Vd, F)
    assert np.allclose(np.linalg.norm(N, axis=1), 1)


@pytest.mark.parametrize("kwargs, match", [
    (dict(stroke=np.zeros((0, 3))), "empty"),
    (dict(stroke=[]), "empty"),
    (dict(stroke=[[0, 0, np.nan]]), "non-finite"),
    (dict(stroke=[[0, 0, 50.0]]), "does not touch"),
    (dict(stroke=[[100.0, 100.0, 0]]), "does not touch"),
    (dict(radius=0.0), "radius"),
    (dict(radius=-1.0), "radius"),
    (dict(radius=np.nan), "radius"),
    (dict(radius=np.inf), "radius"),
    (dict(spacing=0.0), "spacing"),
    (dict(spacing=np.inf), "spacing"),
    (dict(spacing="wide"), "spacing"),
    (dict(radius=0.01, spacing=1.0), "fewer than two points"),
    (dict(max_points=500), "increase the spacing"),
])
def test_errors(plane, kwargs, match):
    V, F = plane
    args = dict(stroke=line(), radius=R, spacing=S_)
    args.update(kwargs)
    with pytest.raises(ContactEditError, match=match):
        sample_band(V, F, **args)


def test_too_many_points_fails_fast(plane):
    V, F = plane
    t = time.perf_counter()
    with pytest.raises(ContactEditError, match="increase the spacing") as e:
        sample_band(V, F, line(), R, 1e-4)                    # ~1e8 points
    assert "spacing" in str(e.value) and time.perf_counter() - t < 2.0


def test_bad_mesh_arrays(plane):
    V, F = plane
    with pytest.raises(ContactEditError, match="does not exist"):
        sample_band(V, np.vstack([F, [[0, 1, len(V)]]]), line(), R, S_)
    with pytest.raises(ContactEditError, match=r"shape \(n, 3\)"):
        sample_band(V[:, :2], F, line(), R, S_)


def test_near_stroke_exact_mask():
    S = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0.0]])
    P = np.array([[1, 0.99, 0], [0.5, 1.01, 0], [2.5, -0.5, 0], [3.01, 1, 0], [2.99, 1, 0],
                  [-0.7, -0.7, 0], [-0.71, -0.71, 0], [1, 0, 0.999]])
    assert near_stroke(P, S, 1.0).tolist() == [True, False, True, False, True, True, False, True]
    # one point: a sphere
    c = np.array([0.5, 0.5, 0.5])
    d = np.array([[0.99, 0, 0], [0, 1.01, 0], [0, 0, -0.5]])
    assert near_stroke(c + d, c[None], 1.0).tolist() == [True, False, True]
    assert near_stroke(np.zeros((0, 3)), S, 1.0).shape == (0,)
    with pytest.raises(ContactEditError, match="empty"):
        near_stroke(P, np.zeros((0, 3)), 1.0)
    with pytest.raises(ContactEditError, match="radius"):
        near_stroke(P, S, -1.0)


def test_near_stroke_matches_brute_force_on_wiggly_strokes():
    rng = np.random.default_rng(1)
    for _ in range(5):
        S = np.cumsum(rng.normal(size=(40, 3)), axis=0)
        # a clump of mouse events 1e-4 apart and a held end
        S = np.vstack([S[:10], S[10] + 1e-4 * rng.normal(size=(30, 3)), S[10:], S[-1:].repeat(5, 0)])
        P = S.mean(0) + rng.normal(size=(8000, 3)) * S.std(0)
        r = rng.uniform(0.3, 3)
        d = seg_distance(P, S)
        sure = np.abs(d - r) > 1e-9
        assert np.array_equal(near_stroke(P, S, r)[sure], (d <= r)[sure])


def test_densify_keeps_the_polyline():
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 2.5, 0.0]])
    Q, seg = densify(P, 0.4)
    assert np.all(np.linalg.norm(np.diff(Q, axis=0), axis=1) <= 0.4 + 1e-12)
    assert all((Q == p).all(axis=1).any() for p in P)
    assert np.allclose(Q[-1], P[-1]) and seg[-1] == 2 and seg[0] == 0
    assert len(Q) == 3 + 1 + 7 + 1
    one, s1 = densify(P[:1], 0.4)
    assert one.shape == (1, 3) and s1.tolist() == [0]
