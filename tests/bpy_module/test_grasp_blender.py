# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b), in-process bpy module: the default assets, FK + LBS parity with
Blender's evaluated mesh, the rig bridge's error cases, recovery of a known
pose on the default hand, and the grasp operators through EXEC."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.contact_edit import ContactEditError   # noqa: E402
from contact_edit_ext.contact_edit.pairing import gather   # noqa: E402
from contact_edit_ext.operators import bridge                  # noqa: E402
from contact_edit_ext.operators.store import patches      # noqa: E402
from contact_edit_ext.solvers import grasp                  # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"


pytestmark = pytest.mark.usefixtures("registered")


def open_default():
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    return bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]


def evaluated_world(obj):
    bpy.context.view_layer.update()
    return bridge.world_arrays(obj, evaluated=True)[0]


def test_default_scene_holds_valid_assets():
    arm, hand = open_default()
    genus = {}
    for name in ("CE_Hand", "CE_Box", "CE_Sphere", "CE_Cylinder", "CE_Mug", "CE_Scissors", "CE_Rock"):
        m = bridge.surface_mesh(bpy.data.objects[name])        # validates manifold + orientation
        assert (m.opp >= 0).all(), name                       # watertight
        E = 3 * m.n_faces // 2
        genus[name] = (2 - (m.n_vertices - E + m.n_faces)) // 2
    assert genus == {"CE_Hand": 0, "CE_Box": 0, "CE_Sphere": 0, "CE_Cylinder": 0, "CE_Mug": 1,
                     "CE_Scissors": 2, "CE_Rock": 0}
    assert 10_000 <= len(hand.data.polygons) <= 30_000
    rig = bridge.rig_from_blender(arm, hand)
    assert rig.n_dofs == 26
    assert np.allclose(rig.W.sum(axis=1), 1.0)
    assert ((rig.W > 0).sum(axis=1) <= 4).all()
    limits = [c for pb in arm.pose.bones for c in pb.constraints if c.type == "LIMIT_ROTATION"]
    assert len(limits) == 15
    # bounds come from the constraints: index MCP flexion -20..90 degrees
    k = rig.dof_names().index("index.01.rot.X")
    assert np.degrees([rig.lower[k], rig.upper[k]]) == pytest.approx([-20, 90])


def test_committed_scene_matches_its_generator():
    """assets/build.py regenerates what assets/default_scene.blend holds."""
    from assets import build
    from contact_edit_ext import contact_edit as core
    bpy.ops.wm.read_factory_settings(use_empty=True)
    info = build.build_scene(bpy, core)
    arm, hand = open_default()
    for name, v in info.items():
        assert len(bpy.data.objects[name].data.polygons) == v["faces"], name


def test_fk_parity_default_hand():
    arm, hand = open_default()
    rig = bridge.rig_from_blender(arm, hand)
    rng = np.random.default_rng(0)
    for _ in range(4):
        th = rng.uniform(rig.lower, rig.upper)
        th[:3] = rng.uniform(-0.1, 0.1, 3)
        bridge.set_pose(arm, rig, th)
        err = np.abs(rig.pose(th)[0] - evaluated_world(hand)).max()
        assert err < 1e-5
        assert np.abs(bridge.get_pose(arm, rig) - th).max() < 1e-6


def build_random_rig(seed):
    """Armature with rolls, unconnected parent offsets, mixed rotation modes,
    non-uniform pose scales, a rotated non-uniformly scaled armature object
    and a mesh child with its own offset, skinned with random weights."""
    import mathutils
    rng = np.random.default_rng(seed)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm_data = bpy.data.armatures.new("R")
    arm = bpy.data.objects.new("R", arm_data)
    bpy.context.scene.collection.objects.link(arm)
    arm.location = (0.3, -0.2, 0.1)
    arm.rotation_euler = (0.3, -0.5, 0.8)
    arm.scale = (1.3, 0.8, 1.1)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    names, heads = [], []
    for i in range(6):
        e = arm_data.edit_bones.new(f"b{i}")
        parent = None if i == 0 else arm_data.edit_bones[f"b{rng.integers(0, i)}"]
        h = np.zeros(3) if parent is None else np.array(parent.tail) + rng.normal(0, 0.05, 3)
        e.head = h.tolist()
        e.tail = (h + rng.normal(0, 0.3, 3)).tolist()
        e.roll = float(rng.uniform(-np.pi, np.pi))
        e.parent = parent
        names.append(e.name)
        heads.append(h)
    bpy.ops.object.mode_set(mode="OBJECT")
    modes = ["XYZ", "ZXY", "QUATERNION", "YZX", "AXIS_ANGLE", "ZYX"]
    for i, pb in enumerate(arm.pose.bones):
        pb.rotation_mode = modes[i]
        pb.scale = tuple(rng.uniform(0.8, 1.25, 3))
        pb.lock_scale = (True, True, True)
        if i % 2:
            pb.lock_rotation = (False, True, False)
        pb.lock_location = (i != 0,) * 3
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=0.6)
    me_obj = bpy.context.active_object
    me_obj.location = (0.1, 0.2, -0.1)
    me_obj.parent = arm
    me_obj.matrix_parent_inverse = mathutils.Matrix.Identity(4)
    for n in names:
        g = me_obj.vertex_groups.new(name=n)
        idx = rng.choice(len(me_obj.data.vertices), 80, replace=False).tolist()
        for v in idx:
            g.add([v], float(rng.uniform(0.1, 1.0)), "REPLACE")
    g0 = me_obj.vertex_groups[names[0]]
    g0.add(list(range(len(me_obj.data.vertices))), 0.05, "ADD")
    mod = me_obj.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    bpy.context.view_layer.update()
    return arm, me_obj


@pytest.mark.parametrize("seed", [1, 2])
def test_fk_parity_randomized_rig(seed):
    arm, me_obj = build_random_rig(seed)
    rig = bridge.rig_from_blender(arm, me_obj)
    assert {d.kind for d in rig.dofs} == {"loc", "rot"}
    rng = np.random.default_rng(seed + 10)
    for _ in range(3):
        th = rig.rest_theta + rng.uniform(-0.8, 0.8, rig.n_dofs) * np.array(
            [0.2 if d.kind == "loc" else 1.0 for d in rig.dofs])
        bridge.set_pose(arm, rig, th)
        assert np.abs(rig.pose(th)[0] - evaluated_world(me_obj)).max() < 1e-5


def test_armature_object_as_root():
    """root='object': the armature object's own transform is the root; a
    pose bone's stored bounds (contact_edit_limits) are honoured."""
    arm, me_obj = build_random_rig(4)
    arm.pose.bones["b1"]["contact_edit_limits"] = [-0.5, 0.25, 0, 0, -0.75, 0.5]
    arm.pose.bones[0].lock_location = (True, True, True)
    rig = bridge.rig_from_blender(arm, me_obj, root="object")
    names = rig.dof_names()
    assert names[:6] == [f"__object__.loc.{a}" for a in "XYZ"] + [f"__object__.rot.{a}" for a in "XYZ"]
    assert not any(n.startswith("b0.loc") for n in names)
    k = names.index("b1.rot.X")
    assert (rig.lower[k], rig.upper[k]) == (-0.5, 0.25)
    rng = np.random.default_rng(7)
    for _ in range(3):
        th = rig.rest_theta + rng.uniform(-0.4, 0.4, rig.n_dofs)
        th[:3] = np.array(arm.location) + rng.uniform(-0.2, 0.2, 3)
        th[3:6] = np.array(arm.rotation_euler) + rng.uniform(-0.5, 0.5, 3)
        th = np.clip(th, rig.lower, rig.upper)
        bridge.set_pose(arm, rig, th)
        assert np.abs(np.array(arm.location) - th[:3]).max() < 1e-6
        assert np.abs(rig.pose(th)[0] - evaluated_world(me_obj)).max() < 1e-5
    me_obj.parent = None
    with pytest.raises(ContactEditError, match="parent"):
        bridge.rig_from_blender(arm, me_obj, root="object")


def test_unsupported_setups_are_named():
    arm, me_obj = build_random_rig(3)
    me_obj.modifiers["Armature"].use_deform_preserve_volume = True
    with pytest.raises(ContactEditError, match="dual quaternion"):
        bridge.rig_from_blender(arm, me_obj)
    me_obj.modifiers["Armature"].use_deform_preserve_volume = False
    me_obj.shape_key_add(name="Basis")
    me_obj.shape_key_add(name="Smile")
    with pytest.raises(ContactEditError, match="shape keys"):
        bridge.rig_from_blender(arm, me_obj)
    me_obj.shape_key_clear()
    c = arm.pose.bones["b2"].constraints.new("COPY_ROTATION")
    with pytest.raises(ContactEditError, match="COPY_ROTATION"):
        bridge.rig_from_blender(arm, me_obj)
    arm.pose.bones["b2"].constraints.remove(c)
    me_obj.modifiers.new("Sub", "SUBSURF")
    with pytest.raises(ContactEditError, match="Sub"):
        bridge.rig_from_blender(arm, me_obj)
    with pytest.raises(ContactEditError, match="armature"):
        bridge.rig_from_blender(me_obj, me_obj)


def test_recovery_of_a_known_pose_on_the_default_hand():
    arm, hand = open_default()
    rig = bridge.rig_from_blender(arm, hand)
    rng = np.random.default_rng(1)
    f = rng.integers(0, len(rig.faces), 2000)
    b = rng.dirichlet([1, 1, 1], 2000)
    th = rig.lower + (rig.upper - rig.lower) * rng.uniform(0.2, 0.5, rig.n_dofs)
    th[:3] = (0.01, -0.02, 0.015)
    th[3:6] = (0.2, -0.1, 0.15)
    q, n = rig.points(th, f, b)
    r = grasp.solve(rig, f, b, q, -n, weights={"prior": 0.0})
    assert r.status == "converged"
    assert np.abs(r.theta - th).max() <= 0.01
    assert r.contact_distance["max"] <= 1e-4 * rig.bounding_size()


def _default_pairs():
    from assets.contacts import default_mug_pairs
    mug_obj = bpy.data.objects["CE_Mug"]
    mug = bridge.surface_mesh(mug_obj)
    pairs = default_mug_pairs(bridge.surface_mesh(bpy.data.objects["CE_Hand"]), mug, mug_obj.location,
                              names=("palm", "thumb tip", "index tip", "middle tip", "ring tip"))
    return pairs, mug


def test_solve_grasp_operator_batch_prior_keyframe_and_reload(tmp_path):
    arm, hand = open_default()
    mug_obj = bpy.data.objects["CE_Mug"]
    before = [tuple(pb.rotation_euler) for pb in arm.pose.bones]
    # no pairs yet: a clear error, the pose untouched
    # (an ERROR report reaches a script as RuntimeError with the message)
    with pytest.raises(RuntimeError, match="no paired patches"):
        bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand")
    assert [tuple(pb.rotation_euler) for pb in arm.pose.bones] == before
    pairs, mug = _default_pairs()
    patches.store_pairs(hand, mug_obj, pairs)
    r = bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", insert_keyframe=True)
    assert r == {"FINISHED"}
    rep = json.loads(arm["contact_edit_report"])
    assert rep["status"] == "converged"
    assert rep["contact_distance"]["mean"] < 0.004
    assert rep["penetration"]["max_depth"] < 0.005
    assert rep["ferrari_canny"] > 0.05              # the wrap is in force closure
    rig = bridge.rig_from_blender(arm, hand)
    theta = bridge.get_pose(arm, rig)
    assert np.abs(theta - np.array(arm["contact_edit_last_solution"])).max() < 1e-6
    assert arm.animation_data.action is not None
    # the second solve uses the first solution as its prior (5.3.4): released
    # from the rest pose, the contacts get closer and the pose stays near
    r = bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand")
    assert r == {"FINISHED"}
    rep2 = json.loads(arm["contact_edit_report"])
    assert rep2["contact_distance"]["mean"] < rep["contact_distance"]["mean"]
    assert np.abs(bridge.get_pose(arm, rig) - theta).max() < 0.1
    assert bpy.ops.contact_edit.reset_prior(armature="CE_HandRig") == {"FINISHED"}
    assert "contact_edit_last_solution" not in arm
    path = str(tmp_path / "grasp.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj, again = patches.contact_pairs(bpy.data.objects["CE_Hand"])
    assert obj.name == "CE_Mug"
    q1 = gather(pairs, mug)[2]
    q2 = gather(again, bridge.surface_mesh(obj))[2]
    assert np.abs(q1 - q2).max() < 1e-6                 # float32 storage of r, theta


def test_contacts_from_pose_then_resolve():
    arm, hand = open_default()
    mug_obj = bpy.data.objects["CE_Mug"]
    pairs, mug = _default_pairs()
    rig = bridge.rig_from_blender(arm, hand)
    hf, hb, q, m, w = gather(pairs, mug)
    sol = grasp.solve(rig, hf, hb, q, m, weights={"prior": grasp.default_prior_weights(rig)})
    bridge.set_pose(arm, rig, sol.theta)
    r = bpy.ops.contact_edit.contacts_from_pose(armature="CE_HandRig", hand="CE_Hand", target="CE_Mug",
                                                distance=0.004, cutoff=0.01)
    assert r == {"FINISHED"}
    _, found = patches.contact_pairs(hand)
    names = {p.name for p in found}
    assert {"wrist", "thumb.03", "index.03", "middle.03"} <= names
    # every pair is within the cutoff at the pose it came from
    hf2, hb2, q2, m2, _ = gather(found, mug)
    P, _ = rig.points(sol.theta, hf2, hb2)
    assert np.linalg.norm(P - q2, axis=1).max() <= 0.01 + 1e-9
    # a re-solve from a disturbed pose comes back
    th = sol.theta.copy()
    th[rig.dof_names().index("index.02.rot.X")] += 0.3
    bridge.set_pose(arm, rig, th)
    assert bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", prior="REST",
                                            weight_prior=0.0) == {"FINISHED"}
    back = bridge.get_pose(arm, rig)
    assert abs(back[rig.dof_names().index("index.02.rot.X")] - sol.theta[rig.dof_names().index(
        "index.02.rot.X")]) < 0.05
    # an object that is not a closed manifold: a clear error, nothing changes
    fan = bpy.data.objects.new("Fan", bridge.mesh_from_arrays(
        bpy, "Fan", np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1.0]]),
        np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])))
    bpy.context.scene.collection.objects.link(fan)
    with pytest.raises(ContactEditError, match="Fan"):
        bridge.surface_mesh(fan)
    n = len(hand.contact_edit.patches)
    with pytest.raises(ContactEditError, match="Fan"):
        patches.store_pairs(hand, fan, found)           # pairing with it is refused up front
    assert len(hand.contact_edit.patches) == n


def build_gripper():
    """A rigid two-finger gripper: a palm box on the root bone and a box on
    each finger bone (bone-parented objects, no skin)."""
    import mathutils
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = bpy.data.objects.new("Gripper", bpy.data.armatures.new("Gripper"))
    bpy.context.scene.collection.objects.link(arm)
    arm.location = (0.05, 0.0, 0.02)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    eb = arm.data.edit_bones
    base = eb.new("base")
    base.head, base.tail = (0, 0, 0), (0, 0.04, 0)
    for name, x in (("left", -0.025), ("right", 0.025)):
        e = eb.new(name)
        e.head, e.tail = (x, 0.04, 0), (x, 0.09, 0)
        e.parent = base
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb in arm.pose.bones:
        pb.rotation_mode = "XYZ"
        if pb.name != "base":
            pb.lock_rotation = (True, True, False)       # fingers close about Z
            pb.lock_location = (True, True, True)
    for name, size, loc in (("base", (0.07, 0.04, 0.02), (0, 0.02, 0)),
                            ("left", (0.012, 0.05, 0.016), (-0.025, 0.065, 0)),
                            ("right", (0.012, 0.05, 0.016), (0.025, 0.065, 0))):
        bpy.ops.mesh.primitive_cube_add(size=1.0)
        ob = bpy.context.active_object
        ob.name = f"part_{name}"
        ob.scale = size
        ob.location = np.array(loc) + np.array(arm.location)
        bpy.context.view_layer.update()
        M = ob.matrix_world.copy()
        ob.parent = arm
        ob.parent_type = "BONE"
        ob.parent_bone = name
        bpy.context.view_layer.update()
        ob.matrix_world = M
    bpy.context.view_layer.update()
    return arm


def test_rigid_parts_wrapper_follows_the_parts_and_solves():
    arm = build_gripper()
    assert bpy.ops.contact_edit.make_wrapper(armature="Gripper", voxel_size=0.002) == {"FINISHED"}
    wrapper = bpy.data.objects["Gripper_wrapper"]
    wm = bridge.surface_mesh(wrapper)                  # manifold, oriented
    assert len(np.unique(wm.components)) == 1 and (wm.opp >= 0).all()
    rig = bridge.rig_from_rigid_parts(arm, wrapper)
    assert rig.n_dofs == 3 + 3 + 2
    assert rig.bind_distance.max() < 0.004             # wrapper hugs the parts
    rng = np.random.default_rng(0)
    f = rng.integers(0, wm.n_faces, 400)
    b = rng.dirichlet([1, 1, 1], 400)
    bnd = rig.binding(f, b)
    parts = {p.name: p for p in arm.children if p.parent_type == "BONE"}
    M0 = {n: np.array(p.matrix_world) for n, p in parts.items()}
    th = rig.rest_theta.copy()
    names = rig.dof_names()
    th[names.index("left.rot.Z")], th[names.index("right.rot.Z")] = -0.4, 0.5
    th[names.index("base.rot.X")], th[:3] = 0.3, (0.01, 0.02, -0.01)
    bridge.set_pose(arm, rig, th)
    bpy.context.view_layer.update()
    P, _ = rig.skin(th, bnd)
    bone = np.argmax(bnd.W, axis=1)
    for name, p in parts.items():
        sel = bone == rig.names.index(p.parent_bone)
        T = np.array(p.matrix_world) @ np.linalg.inv(M0[name])
        want = bnd.X[sel] @ T[:3, :3].T + T[:3, 3]
        assert np.abs(P[sel] - want).max() < 1e-6, name
    # the solver poses the rigid hand from wrapper contacts
    q, n = rig.skin(th, bnd)
    r = grasp.solve(rig, f, b, q, -n, theta0=rig.rest_theta, weights={"prior": 0.0})
    assert np.abs(r.theta - th).max() < 1e-3
    # and through the operator, with the pairs stored on the wrapper
    from contact_edit_ext.contact_edit import AEPatch
    from contact_edit_ext.contact_edit.pairing import ContactPair
    # a pad on the inner side of the left finger, paired with a ball where it is at th
    C = wm.positions(np.arange(wm.n_faces), np.full((wm.n_faces, 3), 1 / 3))
    tip = np.array(arm.location) + np.array([-0.018, 0.075, 0.0])
    near = np.flatnonzero(np.linalg.norm(C - tip, axis=1) < 0.006)
    pf, pb = near, np.full((len(near), 3), 1 / 3)
    pq, pn = rig.points(th, pf, pb)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=0.01,
                                          location=tuple(pq.mean(axis=0) + 0.01 * pn.mean(axis=0)))
    ball = bpy.context.active_object
    cm = bridge.surface_mesh(ball)
    cf, cb = cm.closest_points(pq)
    sel = np.arange(len(near))
    pair = ContactPair("pad", AEPatch.from_points(wm, pf, pb), AEPatch.from_points(cm, cf, cb), (sel, sel))
    cube = ball
    patches.store_pairs(wrapper, cube, [pair])
    bridge.set_pose(arm, rig, rig.rest_theta)
    assert bpy.ops.contact_edit.solve_grasp(armature="Gripper", hand=wrapper.name) == {"FINISHED"}


def test_an_inverted_limit_rotation_names_the_bone_and_the_axis():
    """Blender would silently freeze a DOF whose Limit Rotation has min > max."""
    arm, hand = open_default()
    pb, c = next((pb, c) for pb in arm.pose.bones for c in pb.constraints if c.type == "LIMIT_ROTATION"
                 and c.use_limit_x)
    c.min_x, c.max_x = 0.5, -0.5
    if c.min_x <= c.max_x:                  # (a Blender that re-orders the limits itself)
        pytest.skip("this Blender swaps inverted limits")
    with pytest.raises(ContactEditError, match=rf"Bone {pb.name}, X axis: the Limit Rotation constraint "
                                               r"'.*' is inverted \(min 28.65° > max -28.65°\)"):
        bridge.rig_from_blender(arm, hand)
    c.min_x, c.max_x = -0.5, 0.5
    pb["contact_edit_limits"] = [0, 0, 0.3, -0.3, 0, 0]
    with pytest.raises(ContactEditError, match=rf"Bone {pb.name}, Y axis: the contact_edit_limits is inverted"):
        bridge.rig_from_blender(arm, hand)
    pb["contact_edit_limits"] = [0, 1]
    with pytest.raises(ContactEditError, match="must be 6 numbers"):
        bridge.rig_from_blender(arm, hand)
    del pb["contact_edit_limits"]
    assert bridge.rig_from_blender(arm, hand).n_dofs == 26
    c.min_x, c.max_x = 0.5, -0.5
    with pytest.raises(RuntimeError, match=rf"Bone {pb.name}, X axis: the Limit Rotation"):
        bpy.ops.contact_edit.solve_grasp(armature=arm.name, hand=hand.name)


# ------------------------------------------------------------ the modal solve, without a window
class _WindowManager:
    """What the modal Solve Grasp asks of ``context.window_manager``."""
    def event_timer_add(self, step, window=None):
        return "timer"

    def event_timer_remove(self, timer):
        pass

    def modal_handler_add(self, op):
        pass

    def progress_begin(self, lo, hi):
        pass

    def progress_update(self, value):
        pass

    def progress_end(self):
        pass


def _modal_op(**props):
    """A stand-in for the Solve Grasp operator instance (its properties at
    their registered defaults, then ``props``) running the real operator's
    modal methods, and a context without a window."""
    from types import SimpleNamespace as NS
    from contact_edit_ext.operators.grasp.ops import CONTACTEDIT_OT_solve_grasp as OT

    class Op:
        start_modal, modal, _abandon, _cleanup = OT.start_modal, OT.modal, OT._abandon, OT._cleanup
        _session = _timer = None

        def __init__(self):
            self.reports = []

        def report(self, kind, message):
            self.reports.append((next(iter(kind)), message))

    op = Op()
    for p in bpy.ops.contact_edit.solve_grasp.get_rna_type().properties:
        if p.identifier != "rna_type":
            setattr(op, p.identifier, p.default)
    op.__dict__.update(props)
    ctx = NS(scene=bpy.context.scene, view_layer=bpy.context.view_layer, active_object=None, window=None,
             window_manager=_WindowManager(), workspace=NS(status_text_set=lambda text: None), area=None)
    return op, ctx


def _tick(op, ctx, until=lambda op: False, timeout=20.0):
    """Timer events until the operator ends or ``until(op)``; returns its last answer."""
    import time
    from types import SimpleNamespace as NS
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        r = op.modal(ctx, NS(type="TIMER", value="NOTHING"))
        if r != {"RUNNING_MODAL"} or until(op):
            return r
        time.sleep(0.02)
    raise AssertionError("the modal solve did not end")


@pytest.fixture
def stale_pairs():
    """The default mug pairs with one hand and one mug patch made stale (as
    after a mesh edit): a solve re-projects them first."""
    from contact_edit_ext.operators.store import snapshot
    arm, hand = open_default()
    mug_obj = bpy.data.objects["CE_Mug"]
    patches.store_pairs(hand, mug_obj, _default_pairs()[0])
    hand.contact_edit.patches[1].fingerprint = "an older topology"
    mug_obj.contact_edit.patches[2].fingerprint = "an older topology"
    rig = bridge.rig_from_blender(arm, hand)
    return arm, hand, mug_obj, rig, snapshot


def _slow_solves(monkeypatch, fail=False):
    """SolveRequest.solve pausing at every evaluation (so Esc finds it
    running), or failing after a few evaluations."""
    import time
    real = grasp.SolveRequest.solve

    def solve(self, callback=None, **extra):
        def slow(theta, f, n):
            time.sleep(0.005)
            if fail and n >= 3:
                raise ContactEditError("simulated solver failure")
            return callback(theta, f, n)
        return real(self, callback=slow, **extra)
    monkeypatch.setattr(grasp.SolveRequest, "solve", solve)


def test_cancelling_the_modal_solve_undoes_its_reprojection_and_pose(stale_pairs, monkeypatch):
    from types import SimpleNamespace as NS
    arm, hand, mug_obj, rig, snapshot = stale_pairs
    th0 = bridge.get_pose(arm, rig)
    before = snapshot.state()
    _slow_solves(monkeypatch)
    op, ctx = _modal_op(armature=arm.name, hand=hand.name, max_iter=100_000)
    assert op.start_modal(ctx) == {"RUNNING_MODAL"}
    assert sum("re-projected 1 patch(es)" in m for _, m in op.reports) == 2       # hand and mug
    assert not snapshot.same(snapshot.state(), before)                            # it wrote
    assert _tick(op, ctx, until=lambda op: op._session.latest is not None
                 and op._session.latest[2] >= 5) == {"RUNNING_MODAL"}
    _tick(op, ctx, until=lambda op: True)                                         # the pose follows
    assert np.abs(bridge.get_pose(arm, rig) - th0).max() > 1e-4
    assert op.modal(ctx, NS(type="ESC", value="PRESS")) == {"CANCELLED"}
    assert op.reports[-1] == ("WARNING", "Solve cancelled; pose restored")
    assert snapshot.same(snapshot.state(), before)                                # exactly as before
    assert hand.contact_edit.patches[1].fingerprint == "an older topology"
    assert np.abs(bridge.get_pose(arm, rig) - th0).max() < 1e-6
    assert "contact_edit_last_solution" not in arm
    # an object the artist edited while the solve ran keeps the edit
    op, ctx = _modal_op(armature=arm.name, hand=hand.name, max_iter=100_000)
    assert op.start_modal(ctx) == {"RUNNING_MODAL"}
    mug_obj.contact_edit.patches[0].name = "edited meanwhile"
    assert op.modal(ctx, NS(type="ESC", value="PRESS")) == {"CANCELLED"}
    after = snapshot.state()
    assert snapshot.same(after[hand.name], before[hand.name])
    assert mug_obj.contact_edit.patches[0].name == "edited meanwhile"
    assert mug_obj.contact_edit.patches[2].fingerprint == bridge.surface_mesh(mug_obj).fingerprint


def test_a_failing_modal_solve_undoes_its_reprojection_and_pose(stale_pairs, monkeypatch, tmp_path):
    arm, hand, mug_obj, rig, snapshot = stale_pairs
    th0 = bridge.get_pose(arm, rig)
    before = snapshot.state()
    _slow_solves(monkeypatch, fail=True)
    op, ctx = _modal_op(armature=arm.name, hand=hand.name, max_iter=100_000)
    assert op.start_modal(ctx) == {"RUNNING_MODAL"}
    assert not snapshot.same(snapshot.state(), before)
    assert _tick(op, ctx) == {"CANCELLED"}
    assert op.reports[-1] == ("WARNING", "simulated solver failure")
    assert snapshot.same(snapshot.state(), before)
    assert np.abs(bridge.get_pose(arm, rig) - th0).max() < 1e-6
    # the solve succeeds but its report cannot be written: nothing is kept either
    monkeypatch.undo()
    blocker = tmp_path / "a file"
    blocker.write_text("")
    op, ctx = _modal_op(armature=arm.name, hand=hand.name, max_iter=20, report_path=str(blocker / "r.json"))
    assert op.start_modal(ctx) == {"RUNNING_MODAL"}
    assert _tick(op, ctx) == {"CANCELLED"}
    assert op.reports[-1][0] == "WARNING" and "Cannot write the report" in op.reports[-1][1]
    assert snapshot.same(snapshot.state(), before)
    assert np.abs(bridge.get_pose(arm, rig) - th0).max() < 1e-6
    assert "contact_edit_last_solution" not in arm and "contact_edit_report" not in arm
    # a solve that cannot even be prepared leaves nothing behind
    good = mug_obj.contact_edit.patches[0].axis_json
    mug_obj.contact_edit.patches[0].axis_json = "{oops"
    damaged = snapshot.state()
    op, ctx = _modal_op(armature=arm.name, hand=hand.name)
    assert op.start_modal(ctx) == {"CANCELLED"}
    assert "damaged stored data" in op.reports[-1][1]
    assert snapshot.same(snapshot.state(), damaged)
    # without the faults the same modal solve finishes and keeps the re-projection
    mug_obj.contact_edit.patches[0].axis_json = good
    op, ctx = _modal_op(armature=arm.name, hand=hand.name, max_iter=20)
    assert op.start_modal(ctx) == {"RUNNING_MODAL"}
    assert _tick(op, ctx) == {"FINISHED"}
    assert hand.contact_edit.patches[1].fingerprint == bridge.surface_mesh(hand).fingerprint
    assert np.abs(bridge.get_pose(arm, rig) - th0).max() > 1e-4
    assert "contact_edit_last_solution" in arm
