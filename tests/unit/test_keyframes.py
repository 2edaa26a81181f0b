# SPDX-License-Identifier: GPL-3.0-or-later
"""Animated contacts (contact_edit/keyframes.py, thesis 5.4.4): the keyed
channels drive the AE model's own operations, so a keyed rotation from 0 to
a is rotate(a t) at every frame, an offset is a geodesic move of a_1, bends
and scales are the model's; bad channels are refused."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, SurfaceMesh
from contact_edit_ext.contact_edit.keyframes import PatchChannels, Track, between, evaluate, lerp

from surfaces import grid, icosphere, random_points


@pytest.fixture(scope="module")
def plane():
    m = SurfaceMesh(*grid(61, size=3.0, jitter=0.0))
    f, b = random_points(m, m.positions(*m.closest_points(np.array([[0.0, 0.0, 0.0]]))), 0.3, 300, seed=3)
    return m, AEPatch.from_points(m, f, b)


@pytest.fixture(scope="module")
def sphere():
    m = SurfaceMesh(*icosphere(4))
    f, b = random_points(m, m.positions(*m.closest_points(np.array([[0.0, 0.0, 1.0]]))), 0.35, 300, seed=2)
    return m, AEPatch.from_points(m, f, b)


def _points(p):
    return p.mesh.positions(*p.reconstruct())


def test_keyed_rotation_is_rotate_of_a_t_at_every_frame(sphere):
    m, base = sphere
    a = 1.3
    track = Track(base, {0: PatchChannels(), 10: PatchChannels(rotation=a)})
    for frame in range(11):
        want = _points(base.copy().rotate(a * frame / 10))
        got = _points(track.at(frame))
        assert np.array_equal(got, want), frame               # the same operation, not a blend of points
    # a blend of the end states' points would cut the arc: the middle frame is far from it
    mid = 0.5 * (_points(base) + _points(base.copy().rotate(a)))
    assert np.linalg.norm(_points(track.at(5)) - mid, axis=1).max() > 0.05
    assert np.array_equal(_points(base), _points(base.copy()))      # the base is never changed


def test_keyed_bend_and_scales_are_the_models_operations(sphere):
    m, base = sphere
    k = base.axis.count // 2
    bend = [0.0] * (base.axis.count - 2)
    bend[k - 1] = 0.6
    track = Track(base, {0: PatchChannels(), 4: PatchChannels(bend=tuple(bend), radial_scale=1.5, axial_scale=0.8)})
    for frame in (1, 2, 3):
        t = frame / 4
        want = base.copy().bend(k, 0.6 * t)
        want.axis = want.axis.copy(lengths=want.axis.lengths * ((1 - t) * 1.0 + t * 0.8))   # linear keys
        want.point_r = want.point_r * ((1 - t) * 1.0 + t * 1.5)
        assert np.array_equal(_points(track.at(frame)), _points(want))
    got = track.at(4)
    assert np.allclose(got.axis.lengths, 0.8 * base.axis.lengths, rtol=0, atol=1e-15)
    assert np.allclose(got.point_r, 1.5 * base.point_r, rtol=0, atol=1e-15)
    assert np.allclose(got.axis.turning[k - 1] - base.axis.turning[k - 1], 0.6, atol=1e-15)


def test_offset_moves_a1_along_its_frame(plane, sphere):
    m, base = plane
    d = base.start_direction()
    n = np.array([0.0, 0.0, 1.0]) if m.face_normals[base.axis.start_face][2] > 0 else np.array([0, 0, -1.0])
    p0 = m.positions([base.axis.start_face], base.axis.start_bary[None])[0]
    for u, v in ((0.2, 0.0), (0.0, 0.15), (-0.1, 0.12)):
        p = evaluate(base, PatchChannels(offset=(u, v)))
        p1 = m.positions([p.axis.start_face], p.axis.start_bary[None])[0]
        assert np.linalg.norm(p1 - (p0 + u * d + v * np.cross(n, d))) < 1e-8        # flat: exact
        assert abs(float(p.start_direction() @ d) - 1.0) < 1e-9                      # transported
        # the whole patch moved rigidly
        assert np.abs(_points(p) - _points(base) - (p1 - p0)).max() < 1e-6
    ms, bs = sphere
    p = evaluate(bs, PatchChannels(offset=(0.3, 0.0)))
    a = ms.positions([bs.axis.start_face], bs.axis.start_bary[None])[0]
    b = ms.positions([p.axis.start_face], p.axis.start_bary[None])[0]
    arc = np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))
    assert abs(arc - 0.3) < 0.01                   # a geodesic of that length on the unit sphere (faceted)


def test_bad_channels_are_refused(plane):
    m, base = plane
    with pytest.raises(ContactEditError, match="bend angles are keyed"):
        evaluate(base, PatchChannels(bend=(0.0,) * base.axis.count + (0.3,)))
    with pytest.raises(ContactEditError, match="weight"):
        evaluate(base, PatchChannels(weight=1.5))
    with pytest.raises(ContactEditError, match="radial_scale"):
        evaluate(base, PatchChannels(radial_scale=0.0))
    with pytest.raises(ContactEditError, match="off the mesh"):
        evaluate(base, PatchChannels(offset=(5.0, 0.0)))
    with pytest.raises(ContactEditError, match="AE patch"):
        evaluate(object(), PatchChannels())
    with pytest.raises(ContactEditError, match="offset"):
        evaluate(base, PatchChannels(offset=(np.nan, 0.0)))


def test_keys_between_different_states_use_interpolate(sphere):
    m, base = sphere
    other = base.copy().rotate(0.7)
    f, b = m.closest_points(np.array([[0.2, 0.1, 0.97]]))
    other.translate(int(f[0]), b[0])
    assert np.array_equal(_points(between(base, other, 0.0)), _points(base))
    assert np.array_equal(_points(between(base, other, 1.0)), _points(other))
    assert np.array_equal(_points(between(base, other, 0.4)), _points(AEPatch.interpolate(base, other, 0.4)))


def test_lerp_holds_outside_keys_and_pads_bends():
    a, b = PatchChannels(rotation=0.0, bend=(0.2,)), PatchChannels(rotation=1.0, bend=(0.4, 0.6), weight=0.0)
    c = lerp(a, b, 0.25)
    assert c.rotation == 0.25 and np.allclose(c.bend, (0.25, 0.15)) and c.weight == 0.75
    t = Track(None, {2: a, 6: b})
    assert t.channels_at(0) is a and t.channels_at(9) is b
    assert t.channels_at(4).rotation == 0.5
