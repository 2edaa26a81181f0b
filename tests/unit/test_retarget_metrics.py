# SPDX-License-Identifier: GPL-3.0-or-later
"""Retargeting metrics (thesis 6.3, Fig. 6.11): intersection volumes against
known caps and lenses, zero for separated or resting shapes, contact and
marker errors, the sequence summary, bad input.

Why the volume bounds hold: the sphere mesh is inscribed in the sphere, so
the hull of its vertices inside the box lies inside the true cap of depth d
(upper bound cap(d)); every point of the cap deeper than one edge length
below the box face is enclosed by the hull of the inside vertices (lower
bound cap(d - h_max), h_max the longest edge of the sphere mesh)."""
import json

import numpy as np
import pytest
import trimesh

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.solvers.retarget import metrics as M

R = 0.01


def cap(R, d):
    d = np.clip(d, 0, 2 * R)
    return np.pi * d * d * (3 * R - d) / 3


class Box:
    """A stand-in for the retargeting table (anything with sdf(xyz))."""

    def __init__(self, center, half):
        self.center, self.half = np.asarray(center, float), np.asarray(half, float)

    def sdf(self, xyz):
        q = np.abs(np.asarray(xyz) - self.center) - self.half
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


@pytest.fixture(scope="module")
def sphere():
    s = trimesh.creation.icosphere(subdivisions=4, radius=R)
    V, F = np.asarray(s.vertices, float), np.asarray(s.faces, np.int64)
    hmax = np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).max()
    return V, F, hmax


def box_mesh(top, size=0.1):
    b = trimesh.creation.box(extents=(size, size, size))
    V = np.asarray(b.vertices, float) + np.array([0, 0, top - size / 2])
    return V, np.asarray(b.faces, np.int64)


@pytest.mark.parametrize("depth", [0.002, 0.005])
def test_sphere_pushed_into_a_box_gives_the_cap_volume(sphere, depth):
    V, F, hmax = sphere
    hand = V + np.array([0, 0, R - depth])          # the sphere's bottom is `depth` below z = 0
    vol = M.mesh_volume(V, F)
    fm = M.frame_metrics(hand, F, [box_mesh(0.0)], Box((0, 0, -0.05), (0.05, 0.05, 0.05)))
    for it in (fm.object, fm.table):
        assert cap(R, depth - hmax) <= it.volume <= cap(R, depth) * (1 + 1e-9)
        assert it.percent == pytest.approx(100 * it.volume / vol)
        assert it.clusters == 1 and it.vertices == (hand[:, 2] < 0).sum()
    assert fm.object.volume == pytest.approx(fm.table.volume)
    assert fm.self.volume == 0 and fm.self.vertices == 0           # one sphere: no self-intersection
    assert 0.9 * cap(R, depth) < fm.object.volume          # measured 0.957 (2 mm), 0.973 (5 mm)


def test_separated_shapes_give_zero(sphere):
    V, F, _ = sphere
    hand = V + np.array([0, 0, R + 0.001])
    fm = M.frame_metrics(hand, F, [box_mesh(0.0)], Box((0, 0, -0.05), (0.05, 0.05, 0.05)))
    assert fm.object == M.Intersection() and fm.table == M.Intersection() and fm.self == M.Intersection()


def test_self_intersection_of_two_overlapping_parts_is_their_lens(sphere):
    """Two spheres (one 'hand' of two parts) c apart: each part's vertices
    inside the other form a cap of height R - c/2; the two caps' hulls make
    the lens."""
    V, F, hmax = sphere
    c = 0.014
    hand = np.vstack([V, V + np.array([c, 0, 0])])
    faces = np.vstack([F, F + len(V)])
    fm = M.frame_metrics(hand, faces)
    d = R - c / 2
    assert 2 * cap(R, d - hmax) <= fm.self.volume <= 2 * cap(R, d) * (1 + 1e-9)
    assert fm.self.clusters == 2 and fm.self.volume > 0.9 * 2 * cap(R, d)     # measured 0.986
    assert fm.self.percent == pytest.approx(100 * fm.self.volume / (2 * M.mesh_volume(V, F)))
    # apart: nothing
    apart = M.frame_metrics(np.vstack([V, V + np.array([2 * R + 0.001, 0, 0])]), faces)
    assert apart.self.vertices == 0


def test_a_resting_hand_has_no_self_intersection():
    from corpus.geometry import wrapper_hand
    V, F = wrapper_hand()
    V = V * 0.01                                     # ~10 cm long, in metres
    fm = M.frame_metrics(V, F)
    # a few isolated vertices in the pinched creases where the wrapper's fingers
    # almost touch (the exact winding number agrees): no volume
    assert fm.self.percent == 0 and fm.self.vertices <= 1e-3 * len(V)
    # a fingertip pushed 5 mm sideways into its neighbour is seen
    moved = V.copy()
    tip = (V[:, 1] > 0.062) & (np.abs(V[:, 0] + 0.006) < 0.0058)     # the middle fingers' tip
    moved[tip, 0] += 0.005
    assert M.frame_metrics(moved, F, self_intersection=True).self.percent > 0.05


def test_contact_and_marker_errors():
    hp = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.]])
    op = hp + np.array([[0, 0, 0.001], [0, 0, 0.002], [0, 0, 0.003]])
    nh = np.array([[0, 0, 1], [0, 0, 1], [1, 0, 0.]])
    no = np.array([[0, 0, -1], [0, 0, -1], [1, 0, 0.]])
    s = trimesh.creation.icosphere(2, radius=R)
    fm = M.frame_metrics(np.asarray(s.vertices) + 5, np.asarray(s.faces), hand_points=hp, object_points=op,
                         hand_normals=nh, object_normals=no, marker_points=hp[:2], marker_targets=hp[:2] + 0.004)
    assert fm.contacts == 3 and fm.contact_mean == pytest.approx(0.002) and fm.contact_max == pytest.approx(0.003)
    assert fm.normal_alignment == pytest.approx(1 / 3)
    assert fm.markers == 2 and fm.marker_mean == pytest.approx(0.004 * np.sqrt(3))
    d = fm.to_dict()
    json.dumps(d)
    assert d["contact_mean"] == pytest.approx(0.002) and d["object"]["volume"] == 0


def test_sequence_metrics_per_frame_and_summary(sphere):
    V, F, _ = sphere
    depths = np.array([-0.002, 0.001, 0.003, 0.004])
    HV = np.stack([V + np.array([0, 0, R - d]) for d in depths])
    box = box_mesh(0.0)
    OV = np.repeat(box[0][None], len(depths), axis=0)
    contacts = [None] + [{"hand_points": np.zeros((2, 3)), "object_points": np.full((2, 3), 0.001 * k)}
                         for k in range(1, 4)]
    sm = M.sequence_metrics(HV, F, [(OV, box[1])], None, contacts=contacts, violations=[0, 1, 0, 2],
                            solve_times=[0.01, 0.02, 0.01, 0.03])
    p = sm.per_frame["object_percent"]
    assert p[0] == 0 and (np.diff(p) > 0).all()
    assert sm.summary["object"]["max_percent"] == pytest.approx(p[-1])
    assert sm.summary["object"]["sum_percent"] == pytest.approx(p.sum())
    assert sm.summary["object"]["frames_with"] == 3 and sm.summary["contact_frames"] == 3
    assert sm.summary["contact"]["mean"] == pytest.approx(np.sqrt(3) * 0.002)
    assert sm.summary["violations"]["sum"] == 3 and sm.summary["solve_time"]["max"] == pytest.approx(0.03)
    assert sm.summary["table"]["max_percent"] == 0
    json.dumps(sm.to_dict())
    # every 2nd frame: the others are not measured
    sm2 = M.sequence_metrics(HV, F, [box], every=2)                      # a static object
    assert np.isnan(sm2.per_frame["object_percent"][1]) and sm2.per_frame["object_percent"][2] == p[2]
    assert sm2.to_dict()["per_frame"]["object_percent"][1] is None


def test_bad_input(sphere):
    V, F, _ = sphere
    with pytest.raises(ContactEditError, match="object 0 must be a pair"):
        M.frame_metrics(V, F, [V])
    with pytest.raises(ContactEditError, match="table must be a box"):
        M.frame_metrics(V, F, table="floor")
    with pytest.raises(ContactEditError, match="contact target points must have shape"):
        M.frame_metrics(V, F, hand_points=np.zeros((3, 3)), object_points=np.zeros((2, 3)))
    with pytest.raises(ContactEditError, match="hand faces"):
        M.frame_metrics(V, F + len(V))
    with pytest.raises(ContactEditError, match="for each of the 1 frames"):
        M.sequence_metrics(V[None], F, [(np.stack([V, V]), F)])
    with pytest.raises(ContactEditError, match="one entry per frame"):
        M.sequence_metrics(V[None], F, contacts=[None, None])


def test_retarget_metrics_poses_the_rig_frame_by_frame():
    """The rig adapter: the target rig posed per frame, the object moved by
    its matrices, contacts and markers read off the posed skin - equal to
    sequence_metrics on the same arrays, with known contact / marker gaps."""
    from types import SimpleNamespace as NS
    from rigs import finger_rig
    rig = finger_rig()
    D = len(rig.dofs)
    thetas = np.zeros((3, D))
    thetas[:, 6] = [0.0, 0.3, 0.6]                         # p1 flexion
    tip_y = rig.skin(np.zeros(D))[0][:, 1].max()
    box = box_mesh(0.0, size=0.04)
    to_y = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.]])      # the box's top face (z) turned to face -y
    mats = np.stack([np.eye(4)] * 3)
    mats[:, :3, :3] = to_y
    mats[:, :3, 3] = [0, tip_y - 0.003, 0]                 # the tip 3 mm inside at rest
    faces = np.array([5, 17, 40])
    bary = np.full((3, 3), 1 / 3)
    contacts, HV = [], []
    for f in range(3):
        P, N = rig.skin(thetas[f])
        hp = np.einsum("ci,cij->cj", bary, P[rig.faces[faces]])
        n = np.einsum("ci,cij->cj", bary, N[rig.faces[faces]])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        contacts.append(NS(hand_faces=faces, hand_bary=bary, object_xyz=hp + 0.001 * n, object_normals=-n))
        HV.append(P)
    markers = np.stack([np.einsum("ci,cij->cj", bary[:2], V[rig.faces[faces[:2]]]) for V in HV])
    prob = NS(contacts=contacts, marker_faces=faces[:2], marker_bary=bary[:2], marker_xyz=markers + [0, 0, 0.002],
              table=None)
    seq = NS(object_vertices=box[0], object_faces=box[1], object_matrices=mats, table=None)
    m = M.retarget_metrics(rig, thetas, prob, seq)
    s = m.summary
    assert s["contact"]["mean"] == pytest.approx(0.001, abs=1e-9) and s["contact"]["normal_alignment"] == \
        pytest.approx(1.0)
    assert s["marker"]["mean"] == pytest.approx(0.002)
    p = m.per_frame["object_percent"]
    tip_cap = p[0] / 100 * M.mesh_volume(HV[0], rig.faces)
    cap_faces = rig.faces[(HV[0][rig.faces, 1] > tip_y - 0.008).all(axis=1)]      # the tip's hemisphere
    hmax = np.linalg.norm(HV[0][cap_faces[:, [1, 2, 0]]] - HV[0][cap_faces], axis=2).max()
    assert hmax < 0.002
    assert cap(0.008, 0.003 - hmax) <= tip_cap <= cap(0.008, 0.003)           # the bounds of the module doc
    assert p[2] < 0.5 * p[0]                              # flexing pulls the tip out of the box
    objs = [(np.einsum("fij,vj->fvi", mats[:, :3, :3], box[0]) + mats[:, None, :3, 3], box[1])]
    ref = M.sequence_metrics(np.stack(HV), rig.faces, objs)
    np.testing.assert_allclose(p, ref.per_frame["object_percent"])
    np.testing.assert_allclose(m.per_frame["self_percent"], ref.per_frame["self_percent"])
