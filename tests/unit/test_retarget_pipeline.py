# SPDX-License-Identifier: GPL-3.0-or-later
"""The retargeting pipeline end to end on plain arrays (no bpy): a motion of
the toy hand with exact given contacts, retargeted onto the same hand with
identity annotations (axes along the fingers drawn from the skeleton, the
same marker points on both sides) recovers the generating angles; the result
saves and loads (the .npz schema)."""
import igl
import numpy as np
import pytest

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.contact_edit.mesh import SurfaceMesh
from contact_edit_ext.solvers.retarget import annotate, atlas, pipeline, spline
from contact_edit_ext.solvers.retarget.contacts import SourceSequence, extract_contacts, vertex_points

from toyhand import grasp_thetas, pad_points, skeleton, toy_hand

F, N_CONTROL = 24, 10


def _fingers(rig):
    bones = skeleton()
    out = []
    for name in ("thumb", "index", "middle", "ring"):
        bb = [b for b in bones if b["name"].split(".")[0] == name]
        out.append(annotate.FingerBones(name, np.array([b["head"] for b in bb]), np.array([b["tail"] for b in bb]),
                                        np.array([b["z"] for b in bb])))
    return out


@pytest.fixture(scope="module")
def motion():
    return make_motion()


def make_motion():
    """theta on the fit's own knots; the object = small disks at the finger
    pads of the middle frame, moving with the palm; given contacts = the disk
    centres within 0.2 mm of the skin at each frame."""
    rig = toy_hand()
    knots = spline.uniform_knots(F, N_CONTROL)
    ctrl = grasp_thetas(rig, N_CONTROL, seed=3)
    truth = spline.CubicSpline(knots, ctrl).evaluate(np.arange(F))
    allv = rig.vertex_binding()
    HV = np.array([rig.skin(t, allv)[0] for t in truth])
    # the object: a disk of 7 vertices at each pad point of frame F//2, in the palm's frame
    mid = F // 2
    pf, pb, _ = pad_points(rig, n_per_finger=12, seed=1)
    P, U = rig.skin(truth[mid], rig.binding(pf, pb))
    root = _root_matrix(rig, truth)
    Minv = np.linalg.inv(root[mid])
    V, T = [], []
    for p, n in zip(P, U):
        a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        ring = [p + 0.0015 * (np.cos(t) * a + np.sin(t) * b) for t in np.linspace(0, 2 * np.pi, 6, endpoint=False)]
        base = len(V)
        V += [p] + ring
        T += [[base, base + 1 + i, base + 1 + (i + 1) % 6] for i in range(6)]
    V = np.array(V)
    Vloc = (np.c_[np.array(V), np.ones(len(V))] @ Minv.T)[:, :3]
    T = np.array(T)
    # outward object normals must face the hand: flip faces so the disk normal = -skin normal
    for i, (p, n) in enumerate(zip(P, U)):
        tri = T[6 * i]
        nn = np.cross(V[tri[1]] - V[tri[0]], V[tri[2]] - V[tri[0]])
        if nn @ n > 0:
            T[6 * i:6 * i + 6] = T[6 * i:6 * i + 6][:, [0, 2, 1]]
    centres = np.arange(0, len(V), 7)
    given = []
    for f in range(F):
        W = (np.c_[Vloc[centres], np.ones(len(centres))] @ root[f].T)[:, :3]
        d = np.sqrt(igl.point_mesh_squared_distance(W, HV[f], rig.faces)[0])
        given.append(centres[d < 2e-4])
    seq = SourceSequence(HV, rig.faces, Vloc, T, root, fps=30.0, given_contacts=given)
    return rig, truth, seq


def _root_matrix(rig, thetas):
    """World matrix of the palm bone per frame (the object rides on it)."""
    out = []
    for t in thetas:
        K = rig.skin_matrices(t)
        K = K[0] if isinstance(K, tuple) else K
        out.append(np.asarray(K[0]) @ rig.rest[0])
    return np.array(out)


def _dense_markers(rig, n=150):
    """Identity area markers: n skin vertices spread by farthest-point
    sampling (every phalanx gets some), the same on both sides."""
    from contact_edit_ext.solvers.retarget.problem import sample_vertices
    return vertex_points(rig.faces, len(rig.X), sample_vertices(rig.X, n))


def _identity_atlas(rig):
    mesh = SurfaceMesh(rig.X, rig.faces)
    axes = {fb.name: annotate.finger_axis(mesh, fb) for fb in _fingers(rig)}
    charts = [atlas.Chart(ax, ax, name=n) for n, ax in axes.items()]
    return atlas.Atlas(mesh, mesh, charts)


def test_identity_retarget_recovers_the_motion(motion, tmp_path):
    rig, truth, seq = motion
    sc = extract_contacts(seq, "given", cutoff=0.005)
    assert sc.stats["contact_frames"] >= 3 and sc.stats["pairs"] >= 20
    assert max(np.max(d) if len(d) else 0 for d in sc.distance) < 5e-4
    mf, mb = _dense_markers(rig)
    markers = pipeline.Markers(mf, mb, mf, mb)
    res = pipeline.run(seq, rig, _identity_atlas(rig), markers,
                       pipeline.RetargetOptions(n_control=N_CONTROL), source_contacts=sc)
    contact = sc.counts > 0
    err = np.abs(res.theta_pass2 - truth)[contact][:, 6:]
    assert err.max() < 0.02, err.max()
    fitted = res.spline.evaluate(np.arange(F))
    assert np.abs(fitted - truth)[contact][:, 6:].max() < 0.02       # after the contact-space correction
    assert res.spline.info["correction"]["iterations"] >= 1 and "correct_s" in res.timings
    assert res.stats["transfer"]["kept"] == sc.stats["pairs"]        # identity: nothing dropped
    path = tmp_path / "r.npz"
    res.save(path)
    back = pipeline.RetargetResult.load(path)
    assert np.array_equal(back.theta, res.theta) and back.dof_names == res.dof_names
    assert np.allclose(back.spline.evaluate(np.arange(F)), fitted, atol=1e-12)
    assert [len(a) for a in back.contacts.hand_faces] == [len(a) for a in res.contacts.hand_faces]


def test_markers_and_options_refuse_bad_input():
    with pytest.raises(ContactEditError, match="Markers do not match"):
        pipeline.Markers([0, 1], np.eye(3)[:2], [0], np.eye(3)[:1])
    with pytest.raises(ContactEditError, match="No virtual markers"):
        pipeline.Markers.joined([])
    with pytest.raises(ContactEditError, match="contact_mode"):
        pipeline.RetargetOptions(contact_mode="psychic").check()
    with pytest.raises(ContactEditError, match="contact_loss must be one of"):
        pipeline.RetargetOptions(contact_loss="huber").check()
    with pytest.raises(ContactEditError, match="correct"):
        pipeline.RetargetOptions(correct=-1).check()


def test_vertex_points_place_vertices_exactly():
    rig = toy_hand()
    v = np.array([0, 5, 17, len(rig.X) - 1])
    f, b = vertex_points(rig.faces, len(rig.X), v)
    P = np.einsum("ki,kij->kj", b, rig.X[rig.faces[f]])
    assert np.abs(P - rig.X[v]).max() == 0.0
