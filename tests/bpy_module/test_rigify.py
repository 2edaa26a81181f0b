# SPDX-License-Identifier: GPL-3.0-or-later
"""Production rigs: a Rigify rig generated from Blender's human metarig with
an automatically weighted hand mesh, solved through its control bones
(the depsgraph measures the constraints, drivers and B-Bones)."""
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
    return path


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
