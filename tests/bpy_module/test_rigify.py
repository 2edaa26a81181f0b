# SPDX-License-Identifier: GPL-3.0-or-later
"""Production rigs: a Rigify rig generated from Blender's human metarig with
an automatically weighted hand mesh, solved through its control bones
(the depsgraph measures the constraints, drivers and B-Bones)."""
import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from contact_edit_ext.operators.bridge import controls  # noqa: E402
from contact_edit_ext.solvers import grasp  # noqa: E402

import rigify_scene  # noqa: E402


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    bpy.ops.wm.read_homefile(use_empty=True)
    rig, hand = rigify_scene.build()
    path = tmp_path_factory.mktemp("rigify") / "rigify_hand.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    yield path
    from rigify_scene import forget_rigify
    forget_rigify()


@pytest.fixture
def loaded(scene):
    bpy.ops.wm.open_mainfile(filepath=str(scene))
    return bpy.data.objects["rig"], bpy.data.objects["RigifyHand"]


def evaluated_world(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    me = obj.evaluated_get(dg).data
    X = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", X)
    M = np.array(obj.matrix_world)
    return X.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]


def test_controls_are_the_fk_fingers_and_the_ik_hand(loaded):
    rig_obj, hand = loaded
    rig = controls.control_rig_from_blender(rig_obj, hand)
    assert rig.names[0] == "hand_ik.L"                       # IK mode: the IK hand control is the root
    assert [d.kind for d in rig.dofs[:6]] == ["loc"] * 3 + ["rot"] * 3
    fingers = set(rig.names[1:])
    assert {"f_index.01.L", "f_index.03.L", "thumb.01.L", "f_pinky.02.L"} <= fingers
    assert not any(n.startswith(("DEF-", "ORG-", "MCH-")) for n in rig.names)
    # B-Bones are split into their joints: 10 segments -> 11 units
    assert sum(u[0] == "DEF-f_index.01.L" for u in rig.model.units) == 11
    # FK mode: the FK hand control, rotation only
    rig_obj.pose.bones["upper_arm_parent.L"]["IK_FK"] = 1.0
    fk = controls.control_rig_from_blender(rig_obj, hand)
    assert fk.names[0] == "hand_fk.L" and fk.dofs[0].kind == "rot"


def test_parity_with_the_evaluated_mesh(loaded):
    """The numpy skin over deform units (B-Bone joints) matches Blender's
    evaluated mesh at a random pose of the controls (and of a finger master
    whose scale drives the curl through drivers)."""
    rig_obj, hand = loaded
    rig_obj.pose.bones["f_middle.01_master.L"].scale[1] = 0.7     # drivers curl the middle finger
    rig = controls.control_rig_from_blender(rig_obj, hand)
    rng = np.random.default_rng(3)
    th = rig.rest_theta + rng.normal(scale=0.3, size=rig.n_dofs) * \
        np.array([0.02 if d.kind == "loc" else 1.0 for d in rig.dofs])
    P, _ = rig.skin(th)
    rig.model.write(th)
    bpy.context.view_layer.update()
    X = evaluated_world(hand)
    assert np.abs(X - np.array([list(v.co) for v in hand.data.vertices])).max() > 0.02   # it did move
    assert np.abs(P - X).max() < 1e-5


def test_measured_jacobian(loaded):
    rig_obj, hand = loaded
    rig = controls.control_rig_from_blender(rig_obj, hand)
    rng = np.random.default_rng(1)
    f = rng.integers(len(rig.faces), size=40)
    b = rng.dirichlet([1, 1, 1], size=40)
    bnd = rig.binding(f, b)
    th = rig.rest_theta + 0.2
    with rig.model.session():
        P, U, JP, JU = rig.jacobians(th, bnd)
        n_updates = rig.model.updates
        worst = 0.0
        for k in (0, 4, 8, 20, 40):
            h = 1e-2 if rig.dofs[k].kind == "rot" else 1e-3
            tp, tm = th.copy(), th.copy()
            tp[k] += h
            tm[k] -= h
            fd = (rig.skin(tp, bnd)[0] - rig.skin(tm, bnd)[0]) / (2 * h)
            worst = max(worst, np.abs(fd - JP[:, k]).max() / max(np.abs(fd).max(), 1e-9))
    assert worst < 0.02
    # one update per DOF of the pattern, then per colour: far fewer than one per DOF
    assert len(rig.model._colors) <= rig.n_dofs // 3
    assert n_updates <= 1 + rig.n_dofs + len(rig.model._colors)


def test_solve_through_the_controls_reaches_a_pose(loaded):
    """Contacts taken from a curled pose of the controls are reached again
    from the rest pose by the LM solver; the skin then matches Blender."""
    rig_obj, hand = loaded
    rig = controls.control_rig_from_blender(rig_obj, hand)
    goal = rig.rest_theta.copy()
    for k, d in enumerate(rig.dofs):
        if d.kind == "rot" and d.axis == 0 and rig.names[d.bone].startswith("f_"):
            goal[k] = 0.5
    rng = np.random.default_rng(0)
    f = rng.integers(len(rig.faces), size=300)
    b = rng.dirichlet([1, 1, 1], size=300)
    with rig.model.session():
        q, m = rig.points(goal, f, b)
        res = grasp.solve(rig, f, b, q, -m, method="LM", max_iter=40, weights={"prior": 1e-4})
        P, _ = rig.points(res.theta, f, b)
    assert np.linalg.norm(P - q, axis=1).mean() < 5e-4
    rig.model.write(res.theta)
    bpy.context.view_layer.update()
    X = evaluated_world(hand)
    me = hand.data
    # the solved pose evaluated by Blender gives the same contact points
    V = X[np.array([list(p.vertices) for p in me.polygons])] if False else None
    Pb, _ = rig.skin(res.theta)
    assert np.abs(Pb - X).max() < 1e-5


# ---------------------------------------------------------------- through the operators
def _fingertips(rig_obj):
    names = ("DEF-f_index.03.L", "DEF-f_middle.03.L", "DEF-f_ring.03.L", "DEF-thumb.03.L")
    M = rig_obj.matrix_world
    return np.array([list(M @ rig_obj.pose.bones[n].tail) for n in names])


def _ball_under_curled_fingers(rig_obj):
    """An ico-sphere that the curled fingertips touch (the rig is left curled)."""
    rigify_scene.curl(rig_obj, 0.7)
    bpy.context.view_layer.update()
    tips = _fingertips(rig_obj)
    c = tips.mean(axis=0)
    r = float(np.linalg.norm(tips - c, axis=1).mean())
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=5, radius=r, location=tuple(c))
    ball = bpy.context.active_object
    ball.name = "Ball"
    return ball


def _contact_error(rig_obj, hand, rig, theta):
    """Max distance between the control rig's skin and Blender's evaluated
    mesh at every vertex, after writing theta (FK parity)."""
    from contact_edit_ext.operators import bridge
    bridge.set_pose(rig_obj, rig, theta)
    bpy.context.view_layer.update()
    return float(np.abs(rig.skin(theta)[0] - evaluated_world(hand)).max())


def _mean_contact(rig_obj, hand, rig, theta):
    from contact_edit_ext.contact_edit.pairing import gather
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    obj, pairs = patches.contact_pairs(hand)
    hf, hb, q, _, _ = gather(pairs, bridge.surface_mesh(obj))
    with rig.model.session():
        P, _ = rig.points(theta, hf, hb)
    return float(np.linalg.norm(P - q, axis=1).mean())


def test_contacts_from_pose_then_solve_keys_the_fk_controls(registered, loaded):
    """The artist's loop on a Rigify rig: a rough pose, Contacts from Pose,
    the fingers opened part way, Solve Grasp (LM through the depsgraph):
    the contacts are met as well as in the rough pose, the keys land on the
    FK and IK hand controls, and Blender's mesh matches the solver's."""
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.grasp import solve as gs
    rig_obj, hand = loaded
    ball = _ball_under_curled_fingers(rig_obj)
    assert bpy.ops.contact_edit.contacts_from_pose(armature="rig", hand=hand.name, target=ball.name,
                                                   distance=0.006, cutoff=0.02) == {"FINISHED"}
    names = [it.name for it in hand.contact_edit.patches]
    assert len(names) >= 3 and all(n.startswith("DEF-f_") for n in names)
    rig = gs.rig_of(rig_obj, hand)
    rough = _mean_contact(rig_obj, hand, rig, bridge.get_pose(rig_obj, rig))
    rigify_scene.curl(rig_obj, 0.4)                               # the fingers opened part way
    bpy.context.view_layer.update()
    opened = _mean_contact(rig_obj, hand, rig, bridge.get_pose(rig_obj, rig))
    tips0 = _fingertips(rig_obj)
    r = bpy.ops.contact_edit.solve_grasp(armature="rig", hand=hand.name, method="LM", max_iter=25,
                                         prior="CURRENT", insert_keyframe=True)
    assert r == {"FINISHED"}
    rep = json.loads(rig_obj["contact_edit_report"])
    assert rep["forward_model"]["kind"] == "measured through the depsgraph"
    assert rep["forward_model"]["updates_per_gradient"] <= rig.n_dofs // 2
    assert opened > 1.5 * rough
    assert rep["contact_distance"]["mean"] < 1.05 * rough
    assert np.linalg.norm(_fingertips(rig_obj) - tips0, axis=1).max() > 0.005     # the fingers moved
    keyed = _keyed_bones(rig_obj)
    assert {"f_index.01.L", "f_index.02.L", "hand_ik.L"} <= keyed
    assert not any(b.startswith(("DEF-", "ORG-", "MCH-")) for b in keyed)
    assert _contact_error(rig_obj, hand, rig, bridge.get_pose(rig_obj, rig)) < 1e-5


def _keyed_bones(obj):
    """Bone names with keys (Blender 4.4+ layered actions: channelbags)."""
    out = set()
    act = obj.animation_data.action
    if hasattr(act, "fcurves") and not hasattr(act, "layers"):
        return {fc.data_path.split('"')[1] for fc in act.fcurves if fc.data_path.startswith("pose.bones")}
    for layer in act.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                out |= {fc.data_path.split('"')[1] for fc in bag.fcurves if fc.data_path.startswith("pose.bones")}
    return out


def test_a_transferred_patch_is_met_through_the_controls(registered, loaded):
    """Paint a patch on the posed index fingertip, transfer it onto the ball
    with two points, open the hand, Solve Grasp: the fingertip comes back to
    the ball through the FK controls."""
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.bridge.surfaces import PosedSurface
    from contact_edit_ext.operators.grasp import solve as gs
    rig_obj, hand = loaded
    ball = _ball_under_curled_fingers(rig_obj)
    c = np.array(ball.location)
    V = evaluated_world(hand)
    tip = np.array(rig_obj.matrix_world @ rig_obj.pose.bones["DEF-f_index.03.L"].tail)
    head = np.array(rig_obj.matrix_world @ rig_obj.pose.bones["DEF-f_index.03.L"].head)
    near = np.flatnonzero(np.linalg.norm(V - (0.6 * tip + 0.4 * head), axis=1) < 0.012)
    pad = V[near[np.argmin(np.linalg.norm(V[near] - c, axis=1))]]           # facing the ball
    along = (tip - head) / np.linalg.norm(tip - head)
    ps = PosedSurface(hand)
    stroke = ps.world(*ps.closest([pad - 0.002 * along, pad + 0.002 * along]))
    assert bpy.ops.contact_edit.paint(object=hand.name, stroke=[{"name": "", "co": tuple(p)} for p in stroke],
                                      radius=0.003, spacing=0.0006) == {"FINISHED"}
    r = ball.dimensions[0] / 2
    on_ball = [c + r * (p - c) / np.linalg.norm(p - c) for p in stroke]
    assert bpy.ops.contact_edit.transfer(object=hand.name, target=ball.name, start=tuple(on_ball[0]),
                                         toward=tuple(on_ball[1])) == {"FINISHED"}
    assert hand.contact_edit.patches[0].paired_object == ball
    rigify_scene.curl(rig_obj, 0.3)
    bpy.context.view_layer.update()
    rig = gs.rig_of(rig_obj, hand)
    opened = _mean_contact(rig_obj, hand, rig, bridge.get_pose(rig_obj, rig))
    assert bpy.ops.contact_edit.solve_grasp(armature="rig", hand=hand.name, method="LM", max_iter=25,
                                            prior="CURRENT") == {"FINISHED"}
    solved = json.loads(rig_obj["contact_edit_report"])["contact_distance"]["mean"]
    assert opened > 0.008 and solved < 0.1 * opened and solved < 0.003      # the prior (the opened pose) pulls back
    assert _contact_error(rig_obj, hand, rig, bridge.get_pose(rig_obj, rig)) < 1e-5


def test_an_overridden_control_is_named(loaded):
    """A control whose rotation a constraint overrides cannot be solved:
    the message names the bone (the scene is left as it was)."""
    rig_obj, hand = loaded
    pb = rig_obj.pose.bones["f_index.02.L"]
    c = pb.constraints.new("COPY_ROTATION")
    c.target, c.subtarget = rig_obj, "f_middle.02.L"
    rig = controls.control_rig_from_blender(rig_obj, hand)
    before = [tuple(b.rotation_euler) for b in rig_obj.pose.bones]
    with pytest.raises(Exception, match=r"Bone f_index\.02\.L: its rotation [XYZ] does not move the skin"):
        with rig.model.session():
            rig.model.pattern(rig.rest_theta)
    assert [tuple(b.rotation_euler) for b in rig_obj.pose.bones] == before
