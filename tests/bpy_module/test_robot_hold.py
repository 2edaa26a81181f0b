# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): robot hands through the whole MuJoCo path (issue 13).

Each robot hand is imported into the default scene (URDF / MJCF compiled
by MuJoCo), gets its wrapper, takes fingertip pads transferred onto the
default box and cylinder (``assets/robot_anchors.py``: placed by the
object's grasp frame, anchors at the object points under the pads), is
solved with SLSQP (wrist, then all DOFs with the intersection term) and runs the hold test
(``solvers.sim.hold.hold_test``, default HoldSettings / SimSettings).  The
Allegro MJCF and URDF run from tests/data (a clean clone), LEAP only with
../shared.  Also: the rig the bridge reads from an imported armature has
location DOFs for prismatic joints and moves coupled joints with their
drivers exactly as Blender's drivers do (URDF mimic; the Robotiq's fitted
four-bars)."""
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators import bridge                     # noqa: E402
from contact_edit_ext.operators.grasp.solve import rig_of         # noqa: E402
from contact_edit_ext.solvers import robot as rb                  # noqa: E402
from contact_edit_ext.solvers.sim import SimObject, build_scene   # noqa: E402
from contact_edit_ext.solvers.sim.hold import hold_test           # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
DATA = ROOT / "tests" / "data" / "hands"
SHARED = ROOT.parent / "shared" / "data" / "hands"
VOXEL = 0.004
ROBOTIQ = SHARED / "robotiq_2f85_mjcf" / "2f85.xml"
HANDS = {"allegro": DATA / "allegro_right_mjcf" / "right_hand.xml",
         "allegro_urdf": DATA / "dexurdf_allegro_right_urdf" / "allegro_hand_right.urdf",
         "leap": SHARED / "leap_right_mjcf" / "right_hand.xml", "robotiq": ROBOTIQ}
TOY = DATA / "toy_mimic_slide" / "gripper.urdf"
class Imported:
    """A robot hand imported into the open scene, at the identity placement:
    armature, wrapper, model, the hand's pads and DOF map."""

    def __init__(self, hand_key, path):
        from assets import robot_anchors as ra
        from contact_edit_ext.operators.robots.importer import import_robot_hand
        self.key, self.hand = hand_key, ra.ROBOT_HANDS[hand_key]
        self.rep = import_robot_hand(bpy.context, str(path), wrapper_voxel=VOXEL)
        self.arm = bpy.data.objects[self.rep["armature"]]
        self.wrapper = bpy.data.objects[self.rep["wrapper"]]
        self.model = rb.load_robot(path)
        rig = rig_of(self.arm, self.wrapper)
        jmap = rb.joint_map(self.model, rb.robot_bones(self.model)[0])
        self.joint_dof = {j: ra.bone_dof(rig, jmap[j]["bone"]) for j in self.hand.grip}
        frames = {j.name: (j.anchor, j.axis) for j in self.model.joints}
        self.pads = ra.fingertip_pads(bridge.surface_mesh(self.wrapper), rig, self.hand, frames)
        self.rig0 = rig

    def grasp(self, obj_name):
        """Place the hand on the object's grasp, transfer the pads, solve:
        (rig at the placement, solver result, object, grip pose)."""
        from mathutils import Matrix

        from assets import robot_anchors as ra
        g = ra.OBJECT_GRASPS[obj_name]
        grip, centres = ra.grip_pose(self.rig0, self.hand, self.pads, g.width, self.joint_dof)
        ob = bpy.data.objects[obj_name]
        B = ra.hand_placement(self.rig0, self.hand, centres, g, np.array(ob.matrix_world))
        self.arm.matrix_world = Matrix(B.tolist())
        bpy.context.view_layer.update()
        rig = rig_of(self.arm, self.wrapper)
        om = bridge.surface_mesh(ob)
        r = ra.solve(rig, ra.pinch_pairs(rig, grip, self.pads, om), om)
        self.arm.matrix_world = Matrix.Identity(4)
        bpy.context.view_layer.update()
        return rig, r, ob, grip


@pytest.fixture(scope="module")
def imported(registered):
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    cache = {}

    def get(hand):
        if not HANDS[hand].exists():
            pytest.skip(f"{HANDS[hand]} is absent")
        if hand not in cache:
            cache[hand] = Imported(hand, HANDS[hand])
        return cache[hand]
    return get


@pytest.mark.parametrize("hand,obj_name", [(h, o) for h in HANDS for o in ("CE_Box", "CE_Cylinder")],
                         ids=[f"{h}-{o}" for h in HANDS for o in ("CE_Box", "CE_Cylinder")])
def test_robot_hands_hold_the_default_objects(imported, hand, obj_name):
    """Imported, wrapped, fingertip pads transferred and solved: the grasp
    holds the object (relative to the hand < 1 cm, < 10 deg) through the
    close, the settle and the 10 cm lift (the object went up with the
    wrist) and at least five of the six disturbances."""
    imp = imported(hand)
    rig, r, ob, grip = imp.grasp(obj_name)
    assert imp.rep["unsolved_joints"] == [] and rig.n_dofs == imp.rep["dofs"]
    d = r.contact_distance
    print(f"\n{hand} {obj_name}: solve {r.status}, contact distance mean {1000 * d['mean']:.2f} mm, "
          f"max {1000 * d['max']:.2f} mm, deepest {1000 * r.max_depth:.2f} mm, {r.evaluations} evaluations, "
          f"{r.time:.2f} s")
    # the intersection term keeps the rigid skin out (LEAP without it: 13-16 mm in); the pads then stop
    # at the surface short of their mirrored targets (LEAP 6.6-6.9 mm, Allegro 4.6-5.5 mm, Robotiq 0.3 mm)
    assert r.status == "converged" and d["mean"] < 0.0075 and r.max_depth < 0.0025
    assert np.all(r.theta >= rig.lower - 1e-9) and np.all(r.theta <= rig.upper + 1e-9)
    h = hold_test(sim_scene(imp, rig, r.theta, ob), r.theta, ob.name)
    for p in h.phases:
        print(f"  {p.name:11s} {p.verdict:8s} {1000 * p.displacement_m:6.2f} mm {p.rotation_deg:6.2f} deg "
              f"{p.contacts:3d} contacts, max penetration {1000 * p.max_penetration_m:.2f} mm")
    print(f"  timings {({k: round(v, 3) for k, v in h.timings.items()})}")
    verdicts = [p.verdict for p in h.phases]
    assert verdicts[:3] == ["held"] * 3, verdicts
    lift = h.phases[2]
    assert lift.displacement_m < 0.008 and lift.rotation_deg < 6.0 and lift.contacts >= 4
    tr = h.trajectory
    k = int(np.argmin(np.abs(tr.times - lift.end_s)))
    rise = tr.base[k, 2] - tr.base[0, 2]                          # the wrist's lift (PD: lags 10 cm a little)
    assert 0.08 < rise <= 0.1 + 1e-3
    assert tr.objects[ob.name][k, 2] - tr.objects[ob.name][0, 2] == pytest.approx(rise, abs=0.008)
    assert verdicts.count("held") >= 8, verdicts                # at least five of six disturbances


def sim_scene(imp, rig, theta, ob):
    """The MuJoCo scene of an imported hand: the generic builder (a body
    per bone, hulls of the rigid parts) for open chains; from the robot's
    own file (``solvers.robot.sim.robot_scene``: its joints, equality
    constraints and geoms exactly) when the rig has coupled joints."""
    from contact_edit_ext.operators.robots.sim import robot_scene_for
    V, _ = bridge.world_arrays(ob)
    objects = [SimObject(ob.name, V)]
    return robot_scene_for(imp.arm, rig, theta, objects) or build_scene(rig, theta, objects=objects)


def _blender_pose(arm, rig):
    """Armature-space pose matrices (B, 4, 4) Blender evaluated (drivers run)."""
    bpy.context.view_layer.update()
    return np.array([np.array(arm.pose.bones[n].matrix) for n in rig.names])


def test_slide_dofs_and_mimic_couplings_match_blender(registered, tmp_path):
    """The toy gripper (URDF mimic jb = 0.1 - ja, prismatic jc): the bridge's
    rig has the slide as a location DOF with the joint's range, moves b with
    a by the mimic relation, and its FK = Blender's evaluated pose (drivers
    included); the MuJoCo scene makes the location DOF a slide joint."""
    import mujoco
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from contact_edit_ext.operators.robots.importer import import_robot_hand
    rep = import_robot_hand(bpy.context, str(TOY), wrapper_voxel=VOXEL)
    arm, wrapper = bpy.data.objects[rep["armature"]], bpy.data.objects[rep["wrapper"]]
    rig = rig_of(arm, wrapper)
    names = rig.dof_names()
    assert names[6:] == ["a.rot.X", "c.loc.X"] and rep["unsolved_joints"] == []
    k = names.index("c.loc.X")
    assert (rig.lower[k], rig.upper[k]) == pytest.approx((0.0, 0.02))
    assert [c.name for c in rig.driven] == ["b.rot.X"]
    rng = np.random.default_rng(0)
    err = 0.0
    for _ in range(4):
        th = rng.uniform(rig.lower, rig.upper)
        th[:6] = rng.uniform(-0.1, 0.1, 6)
        bridge.set_pose(arm, rig, th)
        err = max(err, float(np.abs(_blender_pose(arm, rig) - rig._fk(th)[0]).max()))
        assert arm.pose.bones["b"].rotation_euler[0] == pytest.approx(0.1 - th[names.index("a.rot.X")], abs=1e-6)
    assert err < 1e-5, err
    scene = build_scene(rig, rig.rest_theta)
    j = scene.dof_joint[k]
    assert scene.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
    assert scene.model.jnt_range[j] == pytest.approx([0.0, 0.02])


@pytest.mark.skipif(not ROBOTIQ.exists(), reason="../shared/data/hands is absent")
def test_robotiq_rig_follows_the_fitted_four_bars(registered):
    """The 2F-85: one free DOF (left_driver); the rig moves the right driver
    (exact) and the six fitted loop joints with it, as Blender's drivers do;
    the solver's Jacobian sees the whole finger move with the driver."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from contact_edit_ext.operators.robots.importer import import_robot_hand
    rep = import_robot_hand(bpy.context, str(ROBOTIQ), wrapper_voxel=VOXEL)
    arm, wrapper = bpy.data.objects[rep["armature"]], bpy.data.objects[rep["wrapper"]]
    rig = rig_of(arm, wrapper)
    assert rig.dof_names()[6:] == ["left_driver.rot.X"] and len(rig.driven) == 7
    err = 0.0
    for angle in (0.0, 0.3, 0.6):
        th = rig.rest_theta.copy()
        th[6] = angle
        bridge.set_pose(arm, rig, th)
        err = max(err, float(np.abs(_blender_pose(arm, rig) - rig._fk(th)[0]).max()))
    assert err < 1e-5, err
    pad = [i for i, p in enumerate(rig.parts) if rig.names[p.bone] == "right_follower"][0]
    bnd = rig.binding(*wrapper_points_near(rig, rig.parts[pad].V.mean(axis=0)))
    _, _, JP, _ = rig.jacobians(rig.rest_theta, bnd)
    assert np.linalg.norm(JP[:, 6], axis=1).min() > 0.01          # m/rad: the pad moves with the driver


def wrapper_points_near(rig, p, n=5):
    """(faces, bary) of the n wrapper face centres closest to p."""
    C = rig.wrapper_V[rig.faces].mean(axis=1)
    f = np.argsort(np.linalg.norm(C - p, axis=1))[:n]
    return f, np.full((n, 3), 1 / 3)


def test_the_preview_simulates_a_coupled_hand_from_its_file(registered, tmp_path):
    """MuJoCo Preview on an imported hand with a coupling (the toy's URDF
    mimic): sim_build reads the scene from the robot file (its own joints,
    links and the mimic's joint equality exactly; the generic builder would
    tie a driven channel by the rig's fitted polynomial and hull the links),
    as the hold tests above do; the posed driven joint sits where the mimic
    puts it and the equality holds."""
    import json
    import mujoco
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from contact_edit_ext.operators.robots.importer import import_robot_hand
    from contact_edit_ext.operators.sim import scene as sim_scene_mod
    rep = import_robot_hand(bpy.context, str(TOY), wrapper_voxel=VOXEL)
    arm, wrapper = bpy.data.objects[rep["armature"]], bpy.data.objects[rep["wrapper"]]
    rig = rig_of(arm, wrapper)
    th = rig.rest_theta.copy()
    th[rig.dof_names().index("a.rot.X")] = 0.5
    bridge.set_pose(arm, rig, th)
    bpy.ops.mesh.primitive_cube_add(size=0.012, location=(0.0, 0.0, 0.07))
    cube = bpy.context.active_object
    path = tmp_path / "build.json"
    assert bpy.ops.contact_edit.sim_build(armature=arm.name, hand=wrapper.name, target=cube.name,
                                          report_path=str(path)) == {"FINISHED"}
    out = json.loads(path.read_text())
    assert out["model"] == "robot file" and out["equality_constraints"] >= 1
    assert out["object"] == cube.name and out["dofs"] == rig.n_dofs
    read = sim_scene_mod.read_scene(bpy.context, arm.name, wrapper.name, cube.name)
    m, d = read.sim.model, read.sim.data
    jb = m.joint([m.joint(i).name for i in range(m.njnt) if m.joint(i).name.endswith("jb")][0])
    ja = m.joint([m.joint(i).name for i in range(m.njnt) if m.joint(i).name.endswith("ja")][0])
    assert d.qpos[ja.qposadr[0]] == pytest.approx(0.5, abs=1e-6)
    assert d.qpos[jb.qposadr[0]] == pytest.approx(0.1 - 0.5, abs=1e-6)      # the mimic, not welded at 0
    mujoco.mj_forward(m, d)
    assert float(np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max(initial=0.0)) < 1e-6
