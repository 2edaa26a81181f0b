# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene -> MuJoCo model (solvers.sim): body frames = the rig's posed bone
frames, joints/actuators per DOF + floating base, skin hulls, objects, ground,
a short rollout, stiff joint limits, MJCF export round trip and the scene
rebuilt from a reloaded export (scene_from_model / load_scene)."""
import mujoco
import numpy as np
import pytest
import trimesh
from rigs import finger_rig

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.solvers.rig import Skeleton
from contact_edit_ext.solvers.sim import SimObject, SimSettings, build_scene, export_mjcf
from contact_edit_ext.solvers.sim.hulls import bounded_hull, hull_volume, region_hulls
from contact_edit_ext.solvers.sim.model import rig_frames
from contact_edit_ext.solvers.sim.scene import load_scene, read_scene_map, scene_from_model
from contact_edit_ext.solvers.wrapper import Part, RigidPartsRig


def _arm_world(scale=1.0):
    """A non-identity armature matrix: rotation, translation, uniform scale."""
    A = np.eye(4)
    A[:3, :3] = scale * trimesh.transformations.euler_matrix(0.4, -0.7, 1.1)[:3, :3]
    A[:3, 3] = (0.3, -0.2, 0.5)
    return A


def _random_thetas(rig, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(rig.lower, rig.upper, size=(n, rig.D))


@pytest.mark.parametrize("orders,arm_scale", [(("XYZ", "ZXY", "XYZ", "YZX"), 1.0),
                                              (("ZXY", "YZX", "ZYX", "XZY"), 0.8)])
def test_body_frames_match_rig(orders, arm_scale):
    rig = finger_rig(orders=orders, arm_world=_arm_world(arm_scale))
    rig.scale0[2] = 1.1                                   # uniform scale: exact
    scene = build_scene(rig, np.zeros(rig.D))
    for theta in _random_thetas(rig, 20, seed=3):
        scene.set_pose(theta)
        np.testing.assert_allclose(scene.bone_frames(), rig_frames(rig, theta), atol=1e-9, rtol=0)
        np.testing.assert_allclose(scene.theta_of(), theta, atol=1e-12)
    # rig_frames is the rigid part of arm_world @ pose_b: same origins
    pose, _ = rig._fk(theta)
    np.testing.assert_allclose(rig_frames(rig, theta)[:, :3, 3], (rig.arm_world @ pose)[:, :3, 3], atol=1e-15)


def test_locked_rotations_and_nonuniform_scale():
    """Nonzero locked Euler channels (before and after DOF hinges) and the
    finger's non-uniform scale channel on p1 (exact for it and its child)."""
    rig = finger_rig(arm_world=_arm_world())
    rig.rot0[1, 1], rig.rot0[2, 1], rig.rot0[3, 2] = 0.25, 0.3, -0.2
    scene = build_scene(rig, np.zeros(rig.D))
    assert "bone.p2.Z" in [scene.model.body(i).name for i in range(scene.model.nbody)]   # sub-body
    for theta in _random_thetas(rig, 10, seed=4):
        scene.set_pose(theta)
        np.testing.assert_allclose(scene.bone_frames(), rig_frames(rig, theta), atol=1e-9, rtol=0)


def test_joints_actuators_and_base():
    rig = finger_rig(arm_world=_arm_world(0.5))
    s = SimSettings(kp=3.0, kv=0.07, kp_slide=150.0, kv_slide=4.0)
    scene = build_scene(rig, np.zeros(rig.D), settings=s)
    m = scene.model
    assert m.nu == rig.D + 6 and m.nq == rig.D + 6
    for k, d in enumerate(rig.dofs):
        j = scene.dof_joint[k]
        want_type = mujoco.mjtJoint.mjJNT_HINGE if d.kind == "rot" else mujoco.mjtJoint.mjJNT_SLIDE
        assert m.jnt_type[j] == want_type
        sc = scene.dof_scale[k]
        assert sc == (1.0 if d.kind == "rot" else pytest.approx(0.5, abs=1e-12))   # slide: world metres
        np.testing.assert_allclose(m.jnt_range[j], [rig.lower[k] * sc, rig.upper[k] * sc], atol=1e-12)
        a = scene.dof_actuator[k]
        assert m.actuator_trnid[a, 0] == j
        kp, kv = (3.0, 0.07) if d.kind == "rot" else (150.0, 4.0)
        assert m.actuator_gainprm[a, 0] == kp and m.actuator_biasprm[a, 1] == -kp
        assert m.actuator_biasprm[a, 2] == -kv
        np.testing.assert_allclose(m.actuator_ctrlrange[a], m.jnt_range[j])
    types = m.jnt_type[scene.base_joint]
    assert list(types) == [mujoco.mjtJoint.mjJNT_SLIDE] * 3 + [mujoco.mjtJoint.mjJNT_HINGE] * 3
    assert (m.actuator_trnid[scene.base_actuator, 0] == scene.base_joint).all()
    assert not m.jnt_limited[scene.base_joint].any()
    # the base moves the whole hand rigidly: a slide of 0.1 m along world X
    theta = _random_thetas(rig, 1, seed=5)[0]
    scene.set_pose(theta)
    F0 = scene.bone_frames()
    scene.set_pose(theta, base=[0.1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(scene.bone_frames()[:, :3, 3] - F0[:, :3, 3], [[0.1, 0, 0]] * 4, atol=1e-12)


def test_skin_hulls_on_bone_bodies():
    rig = finger_rig(arm_world=_arm_world())
    for nmax in (64, 12):
        scene = build_scene(rig, np.zeros(rig.D), settings=SimSettings(max_hull_vertices=nmax))
        m, d = scene.model, scene.data
        assert m.nmesh == 3                                   # p1 has no dominant vertices in this rig
        assert (m.mesh_vertnum <= nmax).all() and (m.mesh_vertnum >= 4).all()
        scene.set_pose(np.zeros(rig.D))
        V0, _ = rig.skin(np.zeros(rig.D))
        dom = rig.dominant_bone()
        for g in range(m.ngeom):
            mid = m.geom_dataid[g]
            v = m.mesh_vert[m.mesh_vertadr[mid]: m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
            world = v @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
            bone = list(scene.bone_body).index(m.geom_bodyid[g])
            region = V0[dom == bone]
            dist = np.linalg.norm(world[:, None] - region[None], axis=2).min(axis=1)
            assert dist.max() < 1e-7          # hull vertices are the bone's skin vertices (MuJoCo: float32)


def test_region_hulls_split_nonconvex():
    arm1 = trimesh.creation.box(extents=(0.1, 0.005, 0.005))
    arm1.apply_translation((0.05, 0, 0))
    arm2 = trimesh.creation.box(extents=(0.005, 0.1, 0.005))
    arm2.apply_translation((0, 0.05, 0))
    L = trimesh.util.concatenate([arm1, arm2])            # two closed boxes, an L
    V, F = trimesh.remesh.subdivide_to_size(L.vertices, L.faces, 0.004)   # dense, like a skin region
    pieces = region_hulls(V, F, split_ratio=3.0)
    assert 2 <= len(pieces) <= 4
    own = 2 * 0.1 * 0.005 * 0.005
    assert sum(hull_volume(*p) for p in pieces) < 1.3 * own
    assert hull_volume(*bounded_hull(V)) > 4 * own           # the single hull would not do
    box = trimesh.creation.box(extents=(0.02, 0.03, 0.04))
    (one,) = region_hulls(np.asarray(box.vertices), np.asarray(box.faces))
    assert hull_volume(*one) == pytest.approx(0.02 * 0.03 * 0.04, rel=1e-12)
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    HV, HF = bounded_hull(np.asarray(sphere.vertices), 32)
    assert len(HV) <= 32 and 0.5 * 4.18879 < hull_volume(HV, HF) < 4.18879


def test_object_mass_and_ground_rollout():
    cube = trimesh.creation.box(extents=(1, 1, 1))
    rig = finger_rig()
    scene = build_scene(rig, np.zeros(rig.D), objects=[SimObject("cube", np.asarray(cube.vertices) + 5.0,
                                                                 density=1000.0)])
    assert scene.model.body_mass[scene.object_body["cube"]] == pytest.approx(1000.0, abs=1e-6)
    assert scene.object_volume["cube"] == pytest.approx(1.0, abs=1e-12)

    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    r_hull = np.linalg.norm(ball.vertices, axis=1).min()
    ground = -0.05
    scene = build_scene(rig, np.zeros(rig.D), objects=[SimObject("ball", np.asarray(ball.vertices) + [0.2, 0, 0],
                                                                 density=1000.0)],
                        settings=SimSettings(ground_height=ground))
    m, d = scene.model, scene.data
    a = scene.object_qpos["ball"]
    z = np.empty(100)
    for i in range(100):
        mujoco.mj_step(m, d)
        z[i] = d.qpos[a + 2]
    assert np.isfinite(d.qpos).all()
    assert z[-1] < -0.015                                  # fell ~2 cm onto the plane
    assert z.min() > ground + r_hull - 0.006               # soft contact: a few mm at 0.6 m/s
    assert abs(z[-1] - (ground + 0.03)) < 0.003            # resting on it
    assert np.abs(scene.theta_of()).max() < 1e-9           # the hand holds its pose (PD + gravcomp)


def test_export_round_trip(tmp_path):
    rig = finger_rig(arm_world=_arm_world())
    ball = trimesh.creation.icosphere(subdivisions=1, radius=0.02)
    theta = _random_thetas(rig, 1, seed=7)[0]
    scene = build_scene(rig, theta, objects=[SimObject("ball", np.asarray(ball.vertices) + [0.1, 0.0, 0.3])],
                        settings=SimSettings(ground_height=0.0))
    path = export_mjcf(scene, tmp_path / "scene.xml")
    m2 = mujoco.MjModel.from_xml_path(str(path))
    m = scene.model
    assert (m2.nq, m2.nu, m2.ngeom, m2.nbody, m2.nmesh) == (m.nq, m.nu, m.ngeom, m.nbody, m.nmesh)
    np.testing.assert_allclose(m2.body_mass, m.body_mass, rtol=1e-4)
    d2 = mujoco.MjData(m2)
    mujoco.mj_resetDataKeyframe(m2, d2, m2.key("pose").id)
    mujoco.mj_kinematics(m2, d2)
    np.testing.assert_allclose(d2.xpos, scene.data.xpos, atol=2e-6)       # 6 digits in the XML
    np.testing.assert_allclose(d2.xmat, scene.data.xmat, atol=2e-5)
    np.testing.assert_allclose(d2.ctrl, scene.ctrl(theta), atol=1e-5)
    with pytest.raises(ContactEditError, match=".xml"):
        export_mjcf(scene, tmp_path / "scene.mjb")


def test_rigid_parts_hand():
    base = finger_rig()
    sk = Skeleton(base.names, base.parent, base.rest, base.order, base.loc0, base.rot0, np.ones((4, 3)),
                  base.dofs, base.lower, base.upper, base.rest_theta)        # unscaled: part volumes kept
    parts, meshes = [], []
    for b, (y0, y1) in enumerate([(-0.012, -0.002), (0.0, 0.038), (0.04, 0.068), (0.07, 0.093)]):
        box = trimesh.creation.box(extents=(0.012, y1 - y0, 0.012))
        box.apply_translation((0, (y0 + y1) / 2, 0))
        parts.append(Part(box.vertices, box.faces, b))
        meshes.append(box)
    wrapper = trimesh.util.concatenate(meshes)
    rig = RigidPartsRig(*sk.values(), np.eye(4), wrapper.vertices, wrapper.faces, parts)
    scene = build_scene(rig, np.zeros(rig.D))
    m = scene.model
    assert m.nmesh == 4 and (m.mesh_vertnum == 8).all()
    bodies = sorted(list(scene.bone_body).index(m.geom_bodyid[g]) for g in range(m.ngeom))
    assert bodies == [0, 1, 2, 3]
    for g in range(m.ngeom):                               # the part's volume, on its bone
        bone = list(scene.bone_body).index(m.geom_bodyid[g])
        assert m.body_mass[m.geom_bodyid[g]] == pytest.approx(meshes[bone].volume * 1000.0, rel=1e-6)


def test_input_errors():
    rig = finger_rig()
    cube = np.asarray(trimesh.creation.box().vertices)
    with pytest.raises(ContactEditError, match="distinct"):
        build_scene(rig, np.zeros(rig.D), objects=[SimObject("a", cube), SimObject("a", cube + 3)])
    with pytest.raises(ContactEditError, match="no volume"):
        build_scene(rig, np.zeros(rig.D), objects=[SimObject("flat", cube * [1, 1, 0])])
    with pytest.raises(ContactEditError, match="condim"):
        build_scene(rig, np.zeros(rig.D), settings=SimSettings(condim=2))
    with pytest.raises(ContactEditError, match="Pose vector"):
        build_scene(rig, np.zeros(rig.D + 1))


def _pushed_past_bound(settings, torque=0.05, steps=250):
    """(max, final) overshoot (rad) of the finger's p2 flexion held at its
    upper bound while ``torque`` N m pushes it further for ``steps`` steps
    (the actuator's ctrlrange stops at the bound: only the limit resists)."""
    rig = finger_rig()
    sc = build_scene(rig, np.zeros(rig.D), settings=settings)
    m, d = sc.model, sc.data
    k = [i for i, dof in enumerate(rig.dofs) if dof.name == "p2.rot.X"][0]
    theta = np.zeros(rig.D)
    theta[k] = rig.upper[k]
    sc.set_pose(theta)
    d.qfrc_applied[m.jnt_dofadr[sc.dof_joint[k]]] = torque
    over = np.empty(steps)
    for i in range(steps):
        mujoco.mj_step(m, d)
        over[i] = d.qpos[sc.dof_qpos[k]] - rig.upper[k]
    return over.max(), over[-1]


def test_joint_limits_are_stiff():
    """The DOF limits use solref_limit (default 2 x timestep, 1) and
    solimp_limit; the base is unlimited.  A finger joint pushed past its
    bound stays within ~1e-4 rad of it (MuJoCo's own limit defaults:
    4.5e-3 rad, what Blender's Limit Rotation constraints then clamp)."""
    rig = finger_rig()
    s = SimSettings(timestep=0.001)
    m = build_scene(rig, np.zeros(rig.D), settings=s).model
    lim = m.jnt_limited.astype(bool)
    np.testing.assert_allclose(m.jnt_solref[lim], [[0.002, 1.0]] * lim.sum())
    np.testing.assert_allclose(m.jnt_solimp[lim, :3], [[0.99, 0.999, 0.001]] * lim.sum())
    m = build_scene(rig, np.zeros(rig.D), settings=SimSettings(solref_limit=(0.01, 0.8))).model
    np.testing.assert_allclose(m.jnt_solref[m.jnt_limited.astype(bool)], [[0.01, 0.8]] * lim.sum())
    peak, final = _pushed_past_bound(SimSettings())
    assert peak < 2.5e-3 and final < 3e-4
    soft_peak, soft_final = _pushed_past_bound(SimSettings(solref_limit=(0.02, 1.0),
                                                           solimp_limit=(0.9, 0.95, 0.001)))
    assert soft_final > 10 * final and soft_peak > 3 * peak
    with pytest.raises(ContactEditError, match="solref_limit"):
        SimSettings(solref_limit=(0.0, 1.0)).check()
    with pytest.raises(ContactEditError, match="solimp_limit"):
        SimSettings(solimp_limit=(0.99, 0.9, 0.001)).check()


def test_scene_from_a_reloaded_export(tmp_path):
    """load_scene rebuilds every map of the built scene from the exported
    XML alone (the contact_edit.map text), poses it at the keyframe's grasp,
    and reads back the stored settings; models without the map, or edited
    so a named body is gone, are refused with a readable message."""
    rig = finger_rig(arm_world=_arm_world(0.7))                 # slides with scale 0.7
    ball = trimesh.creation.icosphere(subdivisions=1, radius=0.02)
    table = trimesh.creation.box(extents=(0.3, 0.3, 0.02))
    theta = _random_thetas(rig, 1, seed=11)[0]
    s = SimSettings(friction=(0.8, 0.004, 0.0001), ground_height=-0.2, solref_limit=(0.006, 0.9))
    scene = build_scene(rig, theta, objects=[SimObject("ball", np.asarray(ball.vertices) + [0.1, 0.0, 0.3]),
                                             SimObject("table", np.asarray(table.vertices) - [0, 0, 0.1],
                                                       static=True)], settings=s)
    path = export_mjcf(scene, tmp_path / "scene.xml")
    again = load_scene(path)
    for name in ("dof_qpos", "dof_joint", "dof_actuator", "base_qpos", "base_joint", "base_actuator",
                 "bone_body", "root_dofs"):
        np.testing.assert_array_equal(getattr(again, name), getattr(scene, name), err_msg=name)
    np.testing.assert_array_equal(again.dof_scale, scene.dof_scale)           # exact: stored as JSON
    assert not np.all(scene.dof_scale == 1.0)
    assert again.bone_names == scene.bone_names and again.root_bone == scene.root_bone
    assert again.object_qpos == scene.object_qpos == {"ball": again.object_qpos["ball"]}
    assert again.object_body == scene.object_body and again.object_volume == scene.object_volume
    assert again.settings == s
    np.testing.assert_allclose(again.theta, theta, atol=1e-5)                 # the keyframe, 6 digits
    np.testing.assert_allclose(again.bone_frames(), scene.bone_frames(), atol=2e-5)
    np.testing.assert_allclose(again.model.jnt_solref, scene.model.jnt_solref, atol=1e-9)
    assert export_mjcf(again, tmp_path / "again.xml").read_text().count("<joint") \
        == path.read_text().count("<joint")                                  # exportable again
    # a model without the map
    plain = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
    with pytest.raises(ContactEditError, match="not built or exported by ContactEdit"):
        scene_from_model(plain)
    assert scene.bone_names[-1] == "bone.p2"
    edited = path.read_text().replace('name="bone.p2"', 'name="renamed"')
    (tmp_path / "edited.xml").write_text(edited)
    with pytest.raises(ContactEditError, match=r"lacks the bone bodies \['bone.p2'\]"):
        load_scene(tmp_path / "edited.xml")
    with pytest.raises(ContactEditError, match="No MJCF file"):
        load_scene(tmp_path / "missing.xml")
    assert read_scene_map(scene.model)["version"] == 1


def _coupled_finger(arm_world):
    """The finger with p2's flexion following p1's (p2 = 0.1 + 0.8 a - 0.3
    a^2, a nonlinear coupling, as a fitted closed loop) and p0 sliding along
    its Y by 1 cm per radian of its abduction (a mimic slide)."""
    from contact_edit_ext.solvers.rig import Coupled, Dof, Rig
    f = finger_rig(arm_world=arm_world)
    names = [d.name for d in f.dofs]
    drop = names.index("p3.rot.X")
    extra = {names.index("p2.rot.X"): (Coupled(3, "rot", 0, "p2.flex", (0.1, 0.8, -0.3)),),
             names.index("p1.rot.Z"): (Coupled(1, "loc", 1, "p0.slide", (0.0, 0.01)),)}
    keep = [k for k in range(f.D) if k != drop]
    dofs = [Dof(f.dofs[k].bone, f.dofs[k].kind, f.dofs[k].axis, f.dofs[k].name, extra.get(k, ())) for k in keep]
    return Rig(f.names, f.parent, f.rest, f.order, f.loc0, f.rot0, f.scale0, dofs, f.lower[keep], f.upper[keep],
               f.rest_theta[keep], f.arm_world, f.X, f.N, f.W, faces=f.faces)


def test_coupled_channels_are_joint_equalities(tmp_path):
    """A coupled channel is its own joint tied to its driver by a MuJoCo
    joint equality (the polynomial in qpos units): posed at theta the model
    gives the rig's bone frames (coupled bones included, 1e-9), the
    equality's residual is 0 there, and under the actuators the coupled
    joints follow their drivers (to 1e-4 of the polynomial at rest); the
    export keeps the couplings."""
    rig = _coupled_finger(_arm_world(0.7))
    assert [c.name for c in rig.driven] == ["p0.slide", "p2.flex"]
    scene = build_scene(rig, np.zeros(rig.D))
    m = scene.model
    assert m.neq == 2 and (m.eq_type == mujoco.mjtEq.mjEQ_JOINT).all()
    assert len(scene.coupled_qpos) == 2 and m.nu == rig.D + 6              # no actuator on a coupled joint
    slide = list(scene.coupled_dof).index([d.name for d in rig.dofs].index("p1.rot.Z"))
    np.testing.assert_allclose(scene.coupled_poly[slide], [0, 0.01 * 0.7, 0, 0, 0], atol=1e-15)
    for theta in _random_thetas(rig, 10, seed=8):
        scene.set_pose(theta)
        np.testing.assert_allclose(scene.bone_frames(), rig_frames(rig, theta), atol=1e-9, rtol=0)
        mujoco.mj_forward(m, scene.data)
        eq = scene.data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert eq.sum() == 2 and np.abs(scene.data.efc_pos[eq]).max() < 1e-12
    # simulate: the actuators move the finger DOFs (the wrist held), the equalities carry the
    # coupled joints: within 0.1 rad while the drivers swing, to 1e-4 at the end, stable
    a, b = _random_thetas(rig, 2, seed=9)
    b[:6] = a[:6]
    scene.set_pose(a)
    d = scene.data
    d.ctrl[:] = scene.ctrl(b)
    lag = np.empty(300)
    for i in range(300):
        mujoco.mj_step(m, d)
        q = d.qpos
        want = (scene.coupled_poly * q[scene.dof_qpos[scene.coupled_dof]][:, None] ** np.arange(5)).sum(1)
        lag[i] = np.abs(q[scene.coupled_qpos] - want).max()
    assert d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0                      # no reset
    assert np.abs(d.qpos[scene.dof_qpos] - a * scene.dof_scale).max() > 0.3              # it moved
    assert lag.max() < 0.1 and lag[-1] < 1e-4, (lag.max(), lag[-1])
    again = load_scene(export_mjcf(scene, tmp_path / "coupled.xml"))
    np.testing.assert_array_equal(again.coupled_qpos, scene.coupled_qpos)
    np.testing.assert_array_equal(again.coupled_joint, scene.coupled_joint)
    assert [again.model.joint(int(j)).name for j in again.coupled_joint] == ["coupled.0.p0.slide",
                                                                             "coupled.1.p2.flex"]
    np.testing.assert_allclose(again.coupled_poly, scene.coupled_poly, rtol=1e-5)
    assert again.model.neq == 2
    # MuJoCo's joint equality is a polynomial of degree <= 4
    from contact_edit_ext.solvers.rig import Coupled, Dof, Rig
    f = finger_rig()
    high = [Dof(d.bone, d.kind, d.axis, d.name, (Coupled(3, "rot", 0, "p2.flex", (0, 1, 0, 0, 0, 0.1)),)
                if d.name == "p2.rot.X" else ()) for d in f.dofs if d.name != "p3.rot.X"]
    keep = [k for k, d in enumerate(f.dofs) if d.name != "p3.rot.X"]
    rig5 = Rig(f.names, f.parent, f.rest, f.order, f.loc0, f.rot0, f.scale0, high, f.lower[keep], f.upper[keep],
               f.rest_theta[keep], f.arm_world, f.X, f.N, f.W, faces=f.faces)
    with pytest.raises(ContactEditError, match="degree-5"):
        build_scene(rig5, np.zeros(rig5.D))
