# SPDX-License-Identifier: GPL-3.0-or-later
"""Ray pairing, contact pairs, penetration and grasp quality (no bpy)."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, SurfaceMesh
from contact_edit_ext.contact_edit.pairing import ContactPair, gather, inside, pair_by_rays
from contact_edit_ext.solvers import quality
from surfaces import icosphere


@pytest.fixture(scope="module")
def ball():
    V, F = icosphere(4)
    return SurfaceMesh(V, F)          # unit sphere


def test_rays_pair_outside_and_inside_points(ball):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    outside = 1.05 * d                        # hand points 0.05 off the sphere, normals toward it
    idx, f, b, dist = pair_by_rays(outside, -d, ball, cutoff=0.1)
    assert len(idx) == 200
    assert np.abs(dist - 0.05).max() < 2e-3   # faceted sphere
    assert np.abs(np.linalg.norm(ball.positions(f, b), axis=1) - 1).max() < 2e-3
    # penetrating points (inside) look the other way and still pair
    inner = 0.97 * d
    assert inside(ball, inner).all() and not inside(ball, outside).any()
    idx, f, b, dist = pair_by_rays(inner, -d, ball, cutoff=0.1)
    assert len(idx) == 200 and np.abs(dist - 0.03).max() < 2e-3
    # beyond the cutoff: dropped
    idx, *_ = pair_by_rays(1.5 * d, -d, ball, cutoff=0.1)
    assert len(idx) == 0
    with pytest.raises(ContactEditError, match="NaN"):
        pair_by_rays(np.full((1, 3), np.nan), -d[:1], ball, 0.1)


def test_contact_pairs_need_a_pairing(ball):
    f, b = ball.closest_points(np.array([[0, 0, 1.0], [0.05, 0, 1], [0, 0.05, 1], [0.05, 0.05, 1]]))
    p = AEPatch.from_points(ball, f, b)
    with pytest.raises(ContactEditError, match="no pairing"):
        ContactPair.from_transfer(p, p.copy())
    with pytest.raises(ContactEditError, match="No contact pairs"):
        gather([], ball)
    with pytest.raises(ContactEditError, match="different lengths"):
        ContactPair("x", p, p, ([0, 1], [0]))
    pair = ContactPair("x", p, p.copy(), (np.arange(4), np.arange(4)), weight=2.0)
    hf, hb, q, m, w = gather([pair], ball)
    assert len(hf) == 4 and (w == 2.0).all()
    assert np.allclose(np.linalg.norm(m, axis=1), 1) and np.allclose((q * m).sum(axis=1), 1, atol=2e-3)
    again = ContactPair.from_dict(pair.to_dict(), ball, ball)
    assert np.abs(gather([again], ball)[2] - q).max() < 1e-12


def test_penetration_of_a_sphere_pushed_into_another(ball):
    V2 = ball.V * 0.5 + np.array([0.0, 0.0, 1.3])   # radius 0.5, centre 1.3: cap depth 0.2
    pen = quality.penetration(V2, ball.F, ball, samples=40000)
    assert pen["vertices_inside"] > 0
    assert abs(pen["max_depth"] - 0.2) < 0.01
    h = 0.2                                          # lens volume of two spheres (r1=1, r2=0.5, d=1.3)
    r1, r2, dd = 1.0, 0.5, 1.3
    lens = np.pi * (r1 + r2 - dd) ** 2 * (dd ** 2 + 2 * dd * (r1 + r2) - 3 * (r1 - r2) ** 2) / (12 * dd)
    assert abs(pen["volume"] - lens) < 0.15 * lens, (pen["volume"], lens, h)
    apart = quality.penetration(V2 + np.array([0, 0, 1.0]), ball.F, ball)
    assert apart == {"vertices_inside": 0, "max_depth": 0.0, "volume": 0.0}


def test_ferrari_canny_sees_force_closure():
    # six contacts pressing on a unit cube's faces: force closure
    P = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    inward = -P
    assert quality.ferrari_canny(P, inward, np.zeros(3)) > 0.05
    # all pushing from one side: no closure
    assert quality.ferrari_canny(P[:1].repeat(3, 0) + [[0, 0, 0], [0, .1, 0], [0, 0, .1]],
                                 inward[:1].repeat(3, 0), np.zeros(3)) == 0.0
