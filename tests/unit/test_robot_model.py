# SPDX-License-Identifier: GPL-3.0-or-later
"""Robot hands from MJCF / URDF (solvers.robot): the compiled model as
arrays, the armature layout, and the key check: FK of the numpy rig of
the imported armature = MuJoCo's own kinematics (mj_kinematics)."""
import pathlib

import mujoco
import numpy as np
import pytest

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.solvers import robot as rb

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "hands"
SHARED = pathlib.Path(__file__).resolve().parents[3] / "shared" / "data" / "hands"
ALLEGRO = DATA / "allegro_right_mjcf" / "right_hand.xml"
ALLEGRO_URDF = DATA / "dexurdf_allegro_right_urdf" / "allegro_hand_right.urdf"
ROBOTIQ = SHARED / "robotiq_2f85_mjcf" / "2f85.xml"


@pytest.fixture(scope="module")
def allegro():
    return rb.load_robot(ALLEGRO)


def _rig(model):
    bones, body_bone = rb.robot_bones(model)
    skel = rb.robot_skeleton(model, bones)
    rig = skel.rig(np.eye(4), np.zeros((1, 3)), np.array([[0.0, 0, 1]]), np.eye(1, len(bones)))
    return bones, body_bone, skel, rig


def fk_error(model, n=6, seed=0):
    """Max |numpy bone pose @ body rest frame - MuJoCo body pose| over random
    joint angles and random floating-base poses (the root's motion applied
    to MuJoCo's bodies)."""
    bones, body_bone, skel, rig = _rig(model)
    m = model.mjmodel
    d = mujoco.MjData(m)
    dofs = rb.joint_dofs(model, bones, skel)
    rng = np.random.default_rng(seed)
    err = 0.0
    for _ in range(n):
        th = rng.uniform(rig.lower, rig.upper)
        th[:3] = rng.uniform(-0.05, 0.05, 3)
        q = np.array(m.qpos0)
        for k, adr, q0 in dofs:
            q[adr] = q0 + th[k]
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        K, _ = rig.skin_matrices(th)
        for i, body in enumerate(model.bodies):
            got = K[body_bone[i]] @ body.frame
            want = K[0] @ rb._frame(d.xpos[i + 1], d.xmat[i + 1])
            err = max(err, float(np.abs(got - want).max()))
    return err


def test_allegro_mjcf_joints_ranges_and_meshes(allegro):
    assert [j.kind for j in allegro.joints] == ["hinge"] * 16
    rng = {j.name: j.range for j in allegro.joints}
    assert len(rng) == 16 and all(r is not None and r[0] < r[1] for r in rng.values())
    # the ranges of the file's default classes (right_hand.xml)
    assert rng["ffj0"] == pytest.approx((-0.47, 0.47)) and rng["ffj1"] == pytest.approx((-0.196, 1.61))
    assert rng["thj0"] == pytest.approx((0.263, 1.396)) and rng["thj3"] == pytest.approx((-0.162, 1.719))
    assert all(abs(np.linalg.norm(j.axis) - 1) < 1e-12 for j in allegro.joints)
    visual = [mh for mh in allegro.meshes if not mh.primitive]
    assert len(visual) == 21 and all(mh.visual for mh in visual)
    assert all(not mh.visual for mh in allegro.meshes if mh.primitive)      # boxes / spheres collide
    assert allegro.couplings == []
    # meshes are world at qpos0: the palm mesh surrounds the palm body's origin
    palm = allegro.body_index("palm")
    V = np.vstack([mh.V for mh in allegro.meshes if mh.body == palm])
    assert np.all(V.min(axis=0) < allegro.bodies[palm].frame[:3, 3] + 0.01)
    assert 0.15 < rb._hand_size(allegro) < 0.4


def test_allegro_layout_bone_x_is_the_joint_axis(allegro):
    bones, body_bone, skel, rig = _rig(allegro)
    assert bones[0].name == "palm" and bones[0].joint < 0
    assert len(bones) == 17 and rig.n_dofs == 16 + 6
    for b in bones[1:]:
        jt = allegro.joints[b.joint]
        R = b.matrix[:3, :3]
        assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12 and np.linalg.det(R) > 0
        assert np.abs(R[:, 0] - jt.axis).max() < 1e-12 and np.abs(b.matrix[:3, 3] - jt.anchor).max() < 1e-12
        assert b.length > 0.004 and b.name == allegro.bodies[jt.body].name
    # fingertips (jointless bodies) ride on the distal bones
    assert bones[body_bone[allegro.body_index("ff_tip")]].name == "ff_distal"
    lo = dict(zip(skel_names(skel), rig.lower))
    assert lo["th_base.rot.X"] == pytest.approx(0.263)
    jm = rb.joint_map(allegro, bones)
    assert jm["ffj0"] == {"bone": "ff_base", "channel": "rotation_euler", "index": 0, "sign": 1.0,
                          "offset": 0.0, "kind": "hinge"}


def skel_names(skel):
    return [d.name for d in skel.dofs]


def test_fk_matches_mujoco_allegro(allegro):
    assert fk_error(allegro) < 1e-6


def test_qpos_and_bone_channels_round_trip(allegro):
    bones, _ = rb.robot_bones(allegro)
    jm = rb.joint_map(allegro, bones)
    rng = np.random.default_rng(3)
    q = np.array(allegro.mjmodel.qpos0) + rng.uniform(-0.3, 0.3, allegro.mjmodel.nq)
    ch = rb.channels_of(allegro, jm, q)
    assert len(ch) == 16 and ch["th_base"] == pytest.approx(q[allegro.joints[12].qposadr])
    assert np.abs(rb.qpos_of(allegro, jm, ch) - q).max() < 1e-12


def test_urdf_allegro_gives_the_same_joint_set(allegro):
    urdf = rb.load_robot(ALLEGRO_URDF)       # unpatched upstream URDF: compiler options injected
    assert len(urdf.joints) == 16 and [j.kind for j in urdf.joints] == ["hinge"] * 16
    assert sum(mh.visual and not mh.primitive for mh in urdf.meshes) >= 16   # the visual meshes were kept
    assert np.abs(np.array([j.range for j in urdf.joints]) - [j.range for j in allegro.joints]).max() < 1e-9
    # the same kinematics: MJCF joints in its palm frame = URDF joints in its base (world) frame
    P = np.linalg.inv(allegro.bodies[allegro.body_index("palm")].frame)
    for a, u in zip(allegro.joints, urdf.joints):
        assert np.abs(P[:3, :3] @ a.anchor + P[:3, 3] - u.anchor).max() < 1e-5
        assert np.abs(P[:3, :3] @ a.axis - u.axis).max() < 1e-5
    bones, _ = rb.robot_bones(urdf)
    assert bones[0].name == "root"          # the base link is fused into the world by MuJoCo
    assert fk_error(urdf, n=3) < 1e-6


TOY = DATA / "toy_mimic_slide" / "gripper.urdf"


def test_urdf_mimic_is_a_joint_coupling_and_prismatic_a_slide():
    model = rb.load_robot(TOY)
    (c,) = model.couplings
    assert (c.kind, c.driven, c.driver) == ("joint", "jb", "ja") and c.polycoef[:2] == pytest.approx((0.1, -1.0))
    assert [(j.name, j.kind) for j in model.joints] == [("ja", "hinge"), ("jb", "hinge"), ("jc", "slide")]
    assert model.joints[2].range == pytest.approx((0.0, 0.02))
    assert all(mh.primitive and not mh.visual for mh in model.meshes) and len(model.meshes) == 4
    assert fk_error(model, n=3) < 1e-6


def _write(spec, tmp_path, name="hand.xml"):
    p = tmp_path / name
    p.write_text(spec.to_xml())
    return p


def test_slide_and_multi_joint_bodies_fk(tmp_path):
    """A gripper built with MjSpec: a slide (prismatic) finger, a two-hinge
    body, an off-centre anchor, qpos0 != 0 (ref), and a joint coupling."""
    model = rb.load_robot(_write(_toy_spec(), tmp_path))
    assert [(j.name, j.kind) for j in model.joints] == [("s", "slide"), ("a", "hinge"), ("b", "hinge"),
                                                       ("c", "hinge")]
    assert model.joints[0].qpos0 == pytest.approx(0.005) and model.joints[1].range is None
    bones, body_bone = rb.robot_bones(model)
    assert [b.name for b in bones] == ["base", "slider", "wrist.a", "wrist", "tip"]
    assert [b.parent for b in bones] == [-1, 0, 0, 2, 3]
    skel = rb.robot_skeleton(model, bones)
    assert [d.kind for d in skel.dofs[6:]] == ["loc", "rot", "rot", "rot"]
    assert skel.lower[6:8] == pytest.approx([-0.015, -np.pi]) and skel.upper[8] == pytest.approx(0.8)
    assert fk_error(model) < 1e-6
    (c,) = model.couplings
    assert (c.kind, c.driven, c.driver) == ("joint", "c", "a") and c.polycoef[:3] == pytest.approx((0.1, 0.5, 0.2))
    # a coupled joint can be left out of the DOFs
    assert len(rb.robot_skeleton(model, bones, locked={"c"}).dofs) == 6 + 3


def _toy_spec():
    spec = mujoco.MjSpec()
    spec.modelname = "toy"
    base = spec.worldbody.add_body(name="base", pos=[0.1, 0.0, 0.2], quat=[0.9, 0.1, 0.3, 0.2])
    base.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.01, 0.02])
    slider = base.add_body(name="slider", pos=[0.02, 0.0, 0.03])
    slider.add_joint(name="s", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0.2, 0], range=[-0.01, 0.03], ref=0.005)
    slider.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.005, 0.005, 0.02])
    wrist = base.add_body(name="wrist", pos=[-0.02, 0.01, 0.03], quat=[0.8, 0.0, 0.6, 0.0])
    wrist.add_joint(name="a", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], pos=[0.0, 0.004, 0.0])
    wrist.add_joint(name="b", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 1], pos=[0.002, 0.0, 0.01],
                    range=[-1, 1], ref=0.2)
    wrist.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.005, 0.02, 0])
    tip = wrist.add_body(name="tip", pos=[0.0, 0.0, 0.04])
    tip.add_joint(name="c", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0])
    tip.add_geom(size=[0.004, 0, 0])
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="c", name2="a", data=[0.1, 0.5, 0.2] + [0.0] * 9)
    spec.compiler.autolimits = True
    spec.compiler.degree = False
    return spec


def test_bad_files_are_clear_errors(tmp_path):
    with pytest.raises(ContactEditError, match="No robot file"):
        rb.load_robot(tmp_path / "missing.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='hinge' range='1'/></body></worldbody></mujoco>")
    with pytest.raises(ContactEditError, match="MuJoCo cannot load bad.xml"):
        rb.load_robot(bad)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(ContactEditError, match="URDF .* or MJCF"):
        rb.load_robot(tmp_path / "notes.txt")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ContactEditError, match="not valid XML"):
        rb.load_robot(broken)
    spec = mujoco.MjSpec()
    b = spec.worldbody.add_body(name="palm")
    b.add_geom(size=[0.01, 0, 0])
    f = b.add_body(name="knuckle")
    f.add_geom(size=[0.01, 0, 0])
    f.add_joint(name="kj", type=mujoco.mjtJoint.mjJNT_BALL)
    with pytest.raises(ContactEditError, match="'kj' of body 'knuckle' is a ball joint"):
        rb.load_robot(_write(spec, tmp_path, "ball.xml"))


def test_a_free_base_is_the_root(tmp_path):
    spec = mujoco.MjSpec()
    b = spec.worldbody.add_body(name="palm", pos=[0, 0, 0.1])
    b.add_freejoint(name="float")
    b.add_geom(size=[0.01, 0, 0])
    f = b.add_body(name="finger", pos=[0, 0.02, 0])
    f.add_joint(name="fj", axis=[1, 0, 0])
    f.add_geom(size=[0.005, 0, 0])
    model = rb.load_robot(_write(spec, tmp_path, "free_base.xml"))
    assert [j.name for j in model.joints] == ["fj"]
    bones, _ = rb.robot_bones(model)
    assert [b.name for b in bones] == ["palm", "finger"]
    assert fk_error(model, n=3) < 1e-6


@pytest.mark.skipif(not ROBOTIQ.exists(), reason="../shared/data/hands is absent")
def test_robotiq_couplings_are_listed():
    model = rb.load_robot(ROBOTIQ)
    kinds = sorted(c.kind for c in model.couplings)
    assert kinds == ["connect", "connect", "joint"] and model.tendons == ["split"]
    joint = [c for c in model.couplings if c.kind == "joint"][0]
    assert (joint.driven, joint.driver) == ("right_driver_joint", "left_driver_joint")
    loop = [c for c in model.couplings if c.driven == "right_follower"][0]
    assert set(loop.joints) == {"right_follower_joint", "right_spring_link_joint", "right_coupler_joint",
                                "right_driver_joint"}
    assert fk_error(model, n=3) < 1e-6


def test_cluster_decimate_bounds_faces_and_keeps_the_shape():
    import trimesh
    s = trimesh.creation.icosphere(subdivisions=5, radius=0.02)          # 20480 faces
    V, F = rb.cluster_decimate(s.vertices, s.faces, 2000)
    assert 500 < len(F) <= 2000 and F.max() < len(V) and F.min() >= 0
    r = np.linalg.norm(V, axis=1)
    assert np.abs(r - 0.02).max() < 0.0015                               # within about one cell
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    assert area == pytest.approx(4 * np.pi * 0.02 ** 2, rel=0.1)
    same = rb.cluster_decimate(s.vertices, s.faces, 0)
    assert same[1] is not None and len(same[1]) == len(s.faces)


@pytest.mark.skipif(not ROBOTIQ.exists(), reason="../shared/data/hands is absent")
def test_robotiq_loop_fits_keep_the_four_bars_closed():
    """The fitted loop relations, applied in MuJoCo's own kinematics, keep
    the connect anchors together over the driver's range."""
    model = rb.load_robot(ROBOTIQ)
    fits = rb.loop_relations(model)
    assert sorted(f.joint for f in fits) == sorted(
        f"{s}_{j}_joint" for s in ("left", "right") for j in ("coupler", "spring_link", "follower"))
    assert {f.driver for f in fits} == {"left_driver_joint"} and max(f.max_error for f in fits) < 1e-3
    m, d = model.mjmodel, mujoco.MjData(model.mjmodel)
    J = {j.name: j for j in model.joints}
    worst = 0.0
    for x in np.linspace(0.0, 0.8, 5):
        q = np.array(m.qpos0)
        q[J["left_driver_joint"].qposadr] = q[J["right_driver_joint"].qposadr] = x
        for f in fits:
            q[J[f.joint].qposadr] = J[f.joint].qpos0 + np.polynomial.polynomial.polyval(x, f.polycoef)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for e in range(m.neq):
            if m.eq_type[e] == mujoco.mjtEq.mjEQ_CONNECT:
                b1, b2 = m.eq_obj1id[e], m.eq_obj2id[e]
                p1 = d.xpos[b1] + d.xmat[b1].reshape(3, 3) @ m.eq_data[e, 0:3]
                p2 = d.xpos[b2] + d.xmat[b2].reshape(3, 3) @ m.eq_data[e, 3:6]
                worst = max(worst, float(np.linalg.norm(p1 - p2)))
    assert worst < 2e-4, worst
    # held fixed instead, the loop would open by millimetres
    q = np.array(m.qpos0)
    q[J["left_driver_joint"].qposadr] = q[J["right_driver_joint"].qposadr] = 0.8
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    b1, b2 = m.eq_obj1id[0], m.eq_obj2id[0]
    gap = np.linalg.norm(d.xpos[b1] + d.xmat[b1].reshape(3, 3) @ m.eq_data[0, 0:3]
                         - d.xpos[b2] - d.xmat[b2].reshape(3, 3) @ m.eq_data[0, 3:6])
    assert gap > 0.005


def _coupled_rig(model, n_points=40, seed=0):
    """The numpy rig of the imported armature with its joint couplings as
    coupled channels (as the Blender bridge reads them), and a skin of
    random points one-hot bound to random bones."""
    bones, _ = rb.robot_bones(model)
    jmap = rb.joint_map(model, bones)
    entries = [{"kind": c.kind, "driven": c.driven, "driver": c.driver, "polycoef": list(c.polycoef),
                "in_blender": "driver"} for c in model.couplings if c.kind == "joint"]
    skel = rb.robot_skeleton(model, bones, locked={e["driven"] for e in entries},
                             couplings=rb.channel_couplings(jmap, entries))
    rng = np.random.default_rng(seed)
    X = rng.normal(0.0, 0.03, (n_points, 3))
    N = rng.normal(size=(n_points, 3))
    W = np.eye(len(bones))[rng.integers(0, len(bones), n_points)]
    return bones, jmap, skel.rig(np.eye(4), X, N / np.linalg.norm(N, axis=1, keepdims=True), W)


def test_a_coupled_joint_follows_its_driver_as_mujoco_couples_it(tmp_path):
    """c = 0.1 + 0.5 a + 0.2 a^2 (a joint equality): the numpy rig moves c
    with a (not held fixed); its pose satisfies MuJoCo's equality exactly
    and its bodies match mj_kinematics."""
    model = rb.load_robot(_write(_toy_spec(), tmp_path))
    bones, jmap, rig = _coupled_rig(model)
    assert rig.dof_names()[6:] == ["slider.loc.X", "wrist.a.rot.X", "wrist.rot.X"]
    assert [c.name for c in rig.driven] == ["tip.rot.X"] and rig.moves[rig.names.index("tip"), 7]
    _, body_bone = rb.robot_bones(model)
    m, d = model.mjmodel, mujoco.MjData(model.mjmodel)
    rng = np.random.default_rng(4)
    err, resid, moved = 0.0, 0.0, []
    for _ in range(4):
        th = rng.uniform(np.maximum(rig.lower, -1.0), np.minimum(rig.upper, 1.0))
        th[:6] = 0.0
        loc, rot, _ = rig.channels(th)
        ch = {b.name: (loc if model.joints[b.joint].kind == "slide" else rot)[i, 0]
              for i, b in enumerate(bones) if b.joint >= 0}
        moved.append(ch["tip"])
        d.qpos[:] = rb.qpos_of(model, jmap, ch)
        mujoco.mj_forward(m, d)
        resid = max(resid, float(np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max()))
        K, _ = rig.skin_matrices(th)
        for i, body in enumerate(model.bodies):
            err = max(err, float(np.abs(K[body_bone[i]] @ body.frame
                                        - rb._frame(d.xpos[i + 1], d.xmat[i + 1])).max()))
    assert resid < 1e-12 and err < 1e-6, (resid, err)
    assert np.ptp(moved) > 0.1                                  # the driven joint moved with its driver


def test_coupled_and_slide_channels_gradients_match_central_differences(tmp_path):
    """Jacobians and the VJP gradient of a rig with a nonlinear coupled
    channel and a slide DOF on a non-root bone = central differences."""
    model = rb.load_robot(_write(_toy_spec(), tmp_path))
    _, _, rig = _coupled_rig(model)
    th = np.array([0.01, -0.02, 0.03, 0.2, -0.1, 0.3, 0.01, 0.7, -0.4])
    bnd = rig.vertex_binding()
    P, U, JP, JU = rig.jacobians(th, bnd)
    h = 1e-6
    num_P, num_U = np.empty_like(JP), np.empty_like(JU)
    for k in range(rig.n_dofs):
        e = np.zeros(rig.n_dofs)
        e[k] = h
        (Pp, Up), (Pm, Um) = rig.skin(th + e, bnd), rig.skin(th - e, bnd)
        num_P[:, k], num_U[:, k] = (Pp - Pm) / (2 * h), (Up - Um) / (2 * h)
    assert np.abs(JP - num_P).max() < 1e-7 and np.abs(JU - num_U).max() < 1e-6
    assert np.abs(JP[:, 7]).max() > 0.01                        # the driver moves the tip points too
    a, b = np.random.default_rng(2).normal(size=(2,) + P.shape)
    _, g = rig.skin_vjp(th, bnd, lambda P_, U_: (float((P_ * a).sum() + (U_ * b).sum()), a, b))
    assert np.abs(g - (np.einsum("nde,ne->d", JP, a) + np.einsum("nde,ne->d", JU, b))).max() < 1e-9


def test_couplings_compose_and_bad_couplings_are_refused():
    from contact_edit_ext.solvers.rig import ChannelCoupling, Coupled, Dof, Rig, with_couplings
    dofs = [Dof(0, "rot", 0, "a.rot.X"), Dof(1, "loc", 0, "b.loc.X")]
    names = ["a", "b", "c", "d"]
    chain = [ChannelCoupling(("c", "rot", 0), ("a", "rot", 0), (0.0, 2.0)),
             ChannelCoupling(("d", "rot", 0), ("c", "rot", 0), (1.0, 0.0, 1.0)),     # d = 1 + c^2
             ChannelCoupling(("b", "loc", 0), ("a", "rot", 0), (0.0, 1.0))]          # b is a DOF: skipped
    out, skipped = with_couplings(dofs, names, chain)
    assert skipped == [chain[2]] and [c.name for c in out[0].drives] == ["c.rot.X", "d.rot.X"]
    assert out[0].drives[1].polycoef == pytest.approx((1.0, 0.0, 4.0))              # 1 + (2a)^2
    with pytest.raises(ContactEditError, match="does not have"):
        with_couplings(dofs, names, [ChannelCoupling(("e", "rot", 0), ("a", "rot", 0), (0.0,))])
    twice = [Dof(0, "rot", 0, "a", (Coupled(1, "rot", 0, "b", (0.0, 1.0)),)),
             Dof(2, "rot", 0, "c", (Coupled(1, "rot", 0, "b", (0.0, 1.0)),))]
    args = (names, [-1, 0, 1, 2], np.tile(np.eye(4), (4, 1, 1)), ["XYZ"] * 4, np.zeros((4, 3)), np.zeros((4, 3)),
            np.ones((4, 3)))
    with pytest.raises(ContactEditError, match="driven twice"):
        Rig(*args, twice, [-1, -1], [1, 1], [0, 0], np.eye(4), np.zeros((1, 3)), [[0, 0, 1.0]], [[1, 0, 0, 0]])


def test_robot_scene_from_the_file_keeps_the_couplings(tmp_path):
    """``solvers.robot.sim.robot_scene``: the toy's own joints, equality and
    geoms under the floating base; qpos(theta) poses the coupled joint by
    the rig (MuJoCo's equality satisfied), the bodies follow the rig's FK,
    and dof_jacobian (chain rule through the coupling) = finite differences."""
    from contact_edit_ext.solvers.robot.sim import PREFIX, robot_scene
    from contact_edit_ext.solvers.sim import SimObject
    path = _write(_toy_spec(), tmp_path)
    model = rb.load_robot(path)
    bones, jmap, rig = _coupled_rig(model)
    _, body_bone = rb.robot_bones(model)
    th = np.array([0.01, -0.02, 0.03, 0.2, -0.1, 0.3, 0.01, 0.7, -0.4])
    box = SimObject("box", np.array([[x, y, z] for x in (0.3, 0.34) for y in (0, 0.04) for z in (0, 0.04)]))
    scene = robot_scene(path, rig, th, jmap, objects=[box])
    m = scene.model
    assert m.neq == 1 and m.nu == rig.n_dofs + 6 and "box" in scene.object_qpos
    assert m.jnt_type[scene.dof_joint[6]] == mujoco.mjtJoint.mjJNT_SLIDE
    assert scene.dof_offset[6] == pytest.approx(0.005)                      # the slide's qpos0 (ref)
    d = mujoco.MjData(m)
    d.qpos[:] = scene.qpos(th)
    mujoco.mj_forward(m, d)
    assert np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max() < 1e-12
    assert np.abs(scene.theta_of(d) - th).max() < 1e-12
    K, _ = rig.skin_matrices(th)
    err = 0.0
    for i, body in enumerate(model.bodies):
        b = m.body(PREFIX + body.name).id
        got = rb._frame(d.xpos[b], d.xmat[b])
        err = max(err, float(np.abs(got - K[body_bone[i]] @ body.frame).max()))
    assert err < 1e-9, err
    tip = m.body(PREFIX + "tip").id
    p_local = np.array([0.0, 0.01, 0.005])
    point = d.xpos[tip] + d.xmat[tip].reshape(3, 3) @ p_local
    Jd = scene.dof_jacobian(d, point, tip)
    h, num = 1e-6, np.empty((3, rig.n_dofs))
    for k in range(rig.n_dofs):
        e = np.zeros(rig.n_dofs)
        e[k] = h
        ps = []
        for sgn in (1, -1):
            d.qpos[:] = scene.qpos(th + sgn * e)
            mujoco.mj_kinematics(m, d)
            ps.append(d.xpos[tip] + d.xmat[tip].reshape(3, 3) @ p_local)
        num[:, k] = (ps[0] - ps[1]) / (2 * h)
    assert np.abs(Jd - num).max() < 1e-7 and np.abs(Jd[:, 7]).max() > 0.01
    from contact_edit_ext.solvers.sim import export_mjcf
    m2 = mujoco.MjModel.from_xml_path(str(export_mjcf(scene, tmp_path / "out" / "scene.xml")))
    assert (m2.nq, m2.neq, m2.nu) == (m.nq, m.neq, m.nu)
    assert np.abs(m2.key_qpos[0] - scene.qpos(th)).max() < 1e-5          # the keyframe: the grasp pose


def test_one_tree_over_all_parts_binds_as_the_nearest_part():
    """bind_to_parts (one AABB over every part) = the nearest part found
    part by part: same bone, point, normal and distance."""
    import trimesh

    from contact_edit_ext.solvers.wrapper import Part, PartsTree, bind_to_parts
    rng = np.random.default_rng(5)
    parts = []
    for b in range(6):
        s = trimesh.creation.icosphere(subdivisions=2, radius=0.01 + 0.005 * b)
        parts.append(Part(s.vertices + rng.uniform(-0.05, 0.05, 3), s.faces, b))
    P = rng.uniform(-0.07, 0.07, (300, 3))
    bone, X, N, dist = bind_to_parts(P, parts)
    per = [p.closest(P) for p in parts]
    d2 = np.array([d for d, _, _ in per])
    best = np.argmin(d2, axis=0)
    assert np.array_equal(bone, best) and np.allclose(dist, np.sqrt(d2.min(axis=0)), atol=1e-12)
    C = np.array([per[b][2][i] for i, b in enumerate(best)])
    Nn = np.array([parts[b].face_normals[per[b][1][i]] for i, b in enumerate(best)])
    assert np.abs(X - C).max() < 1e-12
    tree = PartsTree(parts)
    assert np.array_equal(bind_to_parts(P, tree)[0], bone)
    # the normal is that of a face holding the closest point (at an edge / vertex either face is right)
    _, f, _ = tree.tree.squared_distance(tree.V, tree.F, P)
    f = f.astype(np.int64)
    assert np.abs(N - tree.face_normals[f]).max() < 1e-12
    assert np.abs(((X - tree.V[tree.F[f, 0]]) * N).sum(axis=1)).max() < 1e-12
    assert (np.abs(N - Nn).max(axis=1) < 1e-12).mean() > 0.5
    with pytest.raises(ContactEditError, match="at least one part"):
        PartsTree([])
