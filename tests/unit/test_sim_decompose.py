# SPDX-License-Identifier: GPL-3.0-or-later
"""Convex decomposition of non-convex objects (CoACD) for the MuJoCo
colliders: a ring becomes parts whose hulls follow it (its hole stays
empty), deterministically; convex meshes are told apart; the parts become
one collider each, with the mass of the parts, not of the filled hull."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import ContactEditError
from contact_edit_ext.solvers.sim import SimObject, SimSettings, build_scene, decompose as dc
from rigs import finger_rig

pytest.importorskip("coacd")


@pytest.fixture(scope="module")
def ring():
    import trimesh
    t = trimesh.creation.torus(major_radius=0.03, minor_radius=0.008, major_sections=24, minor_sections=10)
    V, F = np.asarray(t.vertices, float), np.asarray(t.faces, np.int64)
    return V, F, dc.convex_parts(V, F, threshold=0.1, max_parts=8)


def test_a_ring_is_split_into_parts_that_leave_its_hole_empty(ring):
    V, F, parts = ring
    assert dc.needs_decomposition(V, F)
    assert 4 <= len(parts) <= 8
    P = np.vstack(parts)
    r = np.linalg.norm(P[:, :2], axis=1)
    assert r.min() > 0.015                              # no part reaches into the hole (r < 0.022 is hole)
    from scipy.spatial import ConvexHull
    hull = sum(ConvexHull(p).volume for p in parts)
    assert hull == pytest.approx(dc.mesh_volume(V, F), rel=0.35)        # the filled hull: 1.77x
    assert ConvexHull(V).volume > 1.7 * dc.mesh_volume(V, F)
    again = dc.convex_parts(V, F, threshold=0.1, max_parts=8)
    assert len(again) == len(parts) and all(np.array_equal(a, b) for a, b in zip(again, parts))   # seed 0


def test_convex_meshes_need_no_decomposition_and_keys_follow_the_settings(ring):
    import trimesh
    b = trimesh.creation.box(extents=(0.06, 0.045, 0.1))
    assert not dc.needs_decomposition(b.vertices, b.faces)
    V, F, parts = ring
    assert dc.fingerprint(V, F) == dc.fingerprint(V.copy(), F)
    assert dc.fingerprint(V, F) != dc.fingerprint(V, F, threshold=0.1)
    assert dc.fingerprint(V, F) != dc.fingerprint(V + (1e-6, 0, 0), F)
    counts, points = dc.pack(parts)
    assert all(np.array_equal(a, b) for a, b in zip(dc.unpack(counts, points), parts))
    with pytest.raises(ContactEditError, match="damaged"):
        dc.unpack(counts[:-1], points)
    with pytest.raises(ContactEditError, match="at least 4 vertices"):
        dc.convex_parts(V[:3], F[:1])
    with pytest.raises(ContactEditError, match="threshold"):
        dc.convex_parts(V, F, threshold=0.0)
    with pytest.raises(ContactEditError, match="decompose must be"):
        SimSettings(decompose="SOMETIMES").check()


def test_the_parts_are_one_collider_each_with_the_ring_s_own_mass(ring):
    V, F, parts = ring
    rig = finger_rig()
    far = np.array([0.5, 0.0, 0.0])                     # away from the finger
    whole = build_scene(rig, rig.rest_theta, [SimObject("ring", V + far, F)])
    split = build_scene(rig, rig.rest_theta, [SimObject("ring", V + far, F, parts=[p + far for p in parts])])
    names = [split.model.geom(i).name for i in range(split.model.ngeom)]
    assert sum(n.startswith("ring.part") for n in names) == len(parts) and "ring.hull" not in names
    m_whole = whole.model.body_subtreemass[whole.object_body["ring"]]
    m_split = split.model.body_subtreemass[split.object_body["ring"]]
    density = SimSettings().density
    assert m_whole == pytest.approx(whole.object_volume["ring"] * density, rel=1e-6)
    assert m_split == pytest.approx(split.object_volume["ring"] * density, rel=1e-6)
    assert m_split == pytest.approx(dc.mesh_volume(V, F) * density, rel=0.35) and m_split < 0.7 * m_whole
    # the centre of the ring's hole: inside the filled hull, outside every part
    from scipy.spatial import Delaunay
    assert not any(Delaunay(p + far).find_simplex(far) >= 0 for p in parts)
    assert Delaunay(V + far).find_simplex(far) >= 0
