# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene -> MuJoCo model (solvers.sim): body frames = the rig's posed bone
frames, joints/actuators per DOF + floating base, skin hulls, objects, ground,
a short rollout, MJCF export round trip."""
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
