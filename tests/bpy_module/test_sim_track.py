# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): Track Motion (ContactMPC, thesis ch. 7) in Blender through
``contact_edit.sim_track_motion``: the generated retargeting scene
(assets/retarget_scene.py, 36 frames at 120 fps), the identity retarget of
frames 10-21 (the mug held) onto the generating hand, then few-sample,
short-horizon tracks: the report, the baked rig and mug actions,
determinism for a seed, refusals with the scene unchanged, the windowless
modal path (progress, Esc), and the task builder's contact sites against
the rig's skinned contact points."""
import json
import pathlib
import sys
from types import SimpleNamespace as NS

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

FRAMES = (10, 21)
FAST = dict(samples=8, horizon=0.05, replan_ms=20.0, slowdown=2.0)


@pytest.fixture(scope="module")
def scene(registered, tmp_path_factory):
    from assets import retarget_scene
    import retarget_demo                    # scripts/ (on the path: tests/conftest.py)
    d = tmp_path_factory.mktemp("sim_track")
    sc = retarget_scene.build(d, n_frames=36, n_control=18, targets=False, save=False)
    s = retarget_demo.annotate(sc)          # identity charts and markers, dense markers, the panel filled in
    s.frame_start, s.frame_end = FRAMES
    s.result_path = str(d / "result.npz")
    assert bpy.ops.contact_edit.retarget_run(n_control=6, rounds=2, measure_every=10,
                                             report_path=str(d / "retarget.json")) == {"FINISHED"}
    mug = s.object
    channels = {c: tuple(getattr(mug, c)) for c in ("location", "rotation_euler", "rotation_quaternion", "scale")}
    return NS(sc=sc, arm=s.target_rig, hand=s.target_hand, mug=mug, dir=d, result_path=s.result_path, mug_channels=channels)


def _track(tmp_path, name="track", **kw):
    path = tmp_path / f"{name}.json"
    assert bpy.ops.contact_edit.sim_track_motion(**{**FAST, **kw}, report_path=str(path)) == {"FINISHED"}
    return json.loads(path.read_text())


def _keys(ob):
    """{(data path, index): (frames, values)} of an object's action."""
    act = ob.animation_data.action
    fcs = list(act.fcurves) if len(getattr(act, "fcurves", ())) else [
        fc for layer in act.layers for strip in layer.strips for bag in strip.channelbags for fc in bag.fcurves]
    out = {}
    for fc in fcs:
        k = np.array([p.co for p in fc.keyframe_points])
        out[(fc.data_path, fc.array_index)] = k
    return out


def _state(sc_):
    """What a refused or cancelled track must leave as it was."""
    arm, mug = sc_.arm, sc_.mug
    return (bpy.context.scene.frame_current, sorted(a.name for a in bpy.data.actions),
            arm.animation_data.action.name if arm.animation_data and arm.animation_data.action else None,
            mug.animation_data.action.name if mug.animation_data and mug.animation_data.action else None,
            tuple(mug.location), tuple(arm.location),
            tuple(tuple(pb.rotation_quaternion) + tuple(pb.rotation_euler) + tuple(pb.location)
                  for pb in arm.pose.bones))


def _put_back(sc_):
    """Reassign the retargeted and the source actions (what a track replaced)
    and the mug's unkeyed channels (the bake wrote them all)."""
    for c, v in sc_.mug_channels.items():
        setattr(sc_.mug, c, v)
    acts = bpy.data.actions
    sc_.arm.animation_data.action = acts[f"{sc_.arm.name}_retarget"]
    sc_.mug.animation_data.action = acts[f"{sc_.mug.name}Action"]
    for n in (f"{sc_.arm.name}_tracked", f"{sc_.mug.name}_tracked"):
        if n in acts:
            acts.remove(acts[n])


def test_track_reports_and_bakes_the_rig_and_the_mug(scene, tmp_path):
    from contact_edit_ext.operators.retarget import state
    res = state.session(bpy.context).result
    sc_ = bpy.context.scene
    mug0 = {}
    for f in (FRAMES[0], FRAMES[1]):
        sc_.frame_set(f)
        mug0[f] = np.array(scene.mug.matrix_world)
    rep = _track(tmp_path, seed=3)
    assert rep["result"] == "session" and rep["frames"] == list(FRAMES) and rep["variant"] == "OURS"
    assert 0.0 <= rep["ttf"]["percent"] <= 100.0 and isinstance(rep["ttf"]["failed"], bool)
    assert 6 < rep["pairs"] <= 32 and rep["contacts"] == int(res.contacts.per_frame.sum())
    s = rep["settings"]
    assert (s["samples"], s["replan_ms"], s["slowdown"], s["seed"], s["space"]) == (8, 20.0, 2.0, 3, "pca")
    assert s["weights"]["contact"] > 0
    demo_s = (FRAMES[1] - FRAMES[0]) / res.fps * 2.0
    assert rep["simulated_s"] == pytest.approx(demo_s, abs=2e-3)
    t = rep["timings"]
    assert t["plans"] == int(np.ceil(demo_s / 0.02 - 1e-9)) and t["rollout_steps"] == t["plans"] * 8 * 5
    for k in ("build_s", "track_s", "bake_s", "total_s", "plan_mean_s", "realtime_factor"):
        assert t[k] > 0
    # the tracked actions replace the retargeted ones, which stay in the file
    assert scene.arm.animation_data.action.name == f"{scene.arm.name}_tracked"
    assert scene.mug.animation_data.action.name == f"{scene.mug.name}_tracked"
    assert bpy.data.actions[f"{scene.arm.name}_retarget"].use_fake_user
    keys = _keys(scene.arm)
    frames = {tuple(k[:, 0]) for k in keys.values()}
    assert frames == {tuple(float(f) for f in range(FRAMES[0], FRAMES[1]))}      # demo time 11/120 s: 11 frames
    assert rep["bake"]["first"] == FRAMES[0] and rep["bake"]["last"] == FRAMES[1] - 1
    # the first frame shows the initial state: the retargeted pose and the mug where it was
    from contact_edit_ext.operators import bridge
    sc_.frame_set(FRAMES[0])
    from contact_edit_ext.operators.grasp.solve import rig_of
    rig = rig_of(scene.arm, scene.hand)
    col = [res.dof_names.index(d.name) for d in rig.dofs]
    theta0 = res.spline.evaluate([0.0])[0, col]
    assert np.abs(bridge.get_pose(scene.arm, rig) - theta0).max() < 1e-5
    assert np.abs(np.array(scene.mug.matrix_world) - mug0[FRAMES[0]]).max() < 1e-5
    # the simulated mug follows the demonstration within the reported end error (measured 5.1 cm with the
    # mug's convex parts, 115 g; 1.8 cm as one filled hull, 277 g)
    end = rep["completion"]["final_position_error_m"]
    assert end < 0.065
    sc_.frame_set(FRAMES[1] - 1)
    moved = np.linalg.norm(np.array(scene.mug.matrix_world)[:3, 3] - mug0[FRAMES[0]][:3, 3])
    assert moved > 0.0
    _put_back(scene)


def test_the_same_seed_gives_the_same_motion(scene, tmp_path):
    """16 samples over 0.2 s: sampled policies win some planning steps
    (at 8 x 0.05 s, and since the mug collides as its convex parts also at
    16 x 0.1 s, the nominal always wins, whatever the seed)."""
    runs = []
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        rep = _track(tmp_path, name, seed=seed, samples=16, horizon=0.2)
        runs.append((rep["completion"]["final_position_error_m"], _keys(scene.arm), _keys(scene.mug)))
        _put_back(scene)
    (ea, arm_a, mug_a), (eb, arm_b, mug_b), (ec, arm_c, _) = runs

    assert ea == eb
    assert arm_a.keys() == arm_b.keys() and all(np.array_equal(arm_a[k], arm_b[k]) for k in arm_a)
    assert all(np.array_equal(mug_a[k], mug_b[k]) for k in mug_a)
    assert any(not np.array_equal(arm_a[k], arm_c[k]) for k in arm_a)        # another seed, another motion


def test_refusals_leave_the_scene_unchanged(scene, tmp_path):
    from contact_edit_ext.operators.retarget import state
    s = bpy.context.scene.contact_edit_retarget
    bpy.context.scene.frame_set(4)
    before = _state(scene)
    sess = state.session(bpy.context)
    kept, done, path = sess.result, set(sess.done), s.result_path
    try:
        sess.result, sess.done = None, set()
        s.result_path = ""
        with pytest.raises(RuntimeError, match="No retargeting result"):
            bpy.ops.contact_edit.sim_track_motion(**FAST)
        assert _state(scene) == before
        s.result_path = path                          # the saved result is used when the session has none
        s.object = None
        with pytest.raises(RuntimeError, match="Choose the object"):
            bpy.ops.contact_edit.sim_track_motion(**FAST)
        assert _state(scene) == before
    finally:
        s.object, s.result_path = scene.mug, path
        sess.result, sess.done = kept, done
    with pytest.raises(RuntimeError, match="Horizon"):
        bpy.ops.contact_edit.sim_track_motion(**dict(FAST, horizon=float("nan")))
    assert _state(scene) == before


def test_the_saved_result_tracks_like_the_session(scene, tmp_path):
    from contact_edit_ext.operators.retarget import state
    sess = state.session(bpy.context)
    a = _track(tmp_path, "session", seed=2, duration=0.06)
    _put_back(scene)
    kept, done = sess.result, set(sess.done)
    try:
        sess.result, sess.done = None, set()
        b = _track(tmp_path, "file", seed=2, duration=0.06)
        _put_back(scene)
    finally:
        sess.result, sess.done = kept, done
    assert b["result"] == str(scene.result_path) and a["result"] == "session"
    assert b["completion"] == pytest.approx(a["completion"]) and b["pairs"] == a["pairs"]


def test_the_window_job_shows_progress_and_esc_restores(scene):
    from job_driver import windowless_job
    from contact_edit_ext.operators.sim.track import CONTACTEDIT_OT_sim_track_motion as OT
    bpy.context.scene.frame_set(3)
    before = _state(scene)
    op, ctx, progress = windowless_job(OT, "sim_track_motion", dict(FAST, slowdown=10.0, samples=16))
    op._start(ctx)
    seen = []
    for _ in range(400):
        assert op.modal(ctx, NS(type="TIMER", value="NOTHING")) == {"RUNNING_MODAL"}
        seen.append((progress["label"], progress["done"], progress["total"]))
        if progress["label"] == "tracking" and 0 < progress["done"] < progress["total"]:
            break
    assert "reading the object's motion" in progress["labels"] and progress["labels"][-1] == "tracking"
    assert 0 < progress["fraction"] < 1 and progress["total"] == pytest.approx(11 / 120 * 10 * 1000, abs=2)
    assert op.modal(ctx, NS(type="ESC", value="PRESS")) == {"CANCELLED"}
    assert progress["result"] == "CANCELLED" and not progress["running"]
    assert _state(scene) == before and "cancelled" in op.reports[-1][1]


def test_the_task_sites_sit_on_the_skinned_contacts(scene):
    """Each pair's hand site (on its dominant bone's body) is the rig's
    skinned contact point at that contact's frame, its object site the
    contact's object point carried by the demonstrated object pose."""
    import mujoco
    from contact_edit_ext.operators.retarget import state
    from contact_edit_ext.operators.retarget.sequence import _rigid
    from contact_edit_ext.operators.sim import scene as sc
    from contact_edit_ext.operators.sim.track import object_matrices
    from contact_edit_ext.solvers.sim.mpc.from_retarget import task_from_retarget
    res = state.session(bpy.context).result
    M = object_matrices(bpy.context, scene.mug, res.frames)
    assert np.allclose(M[0], _rigid(np.array(scene.mug.matrix_world))[0])
    read = sc.read_scene(bpy.context, scene.arm.name, scene.hand.name, scene.mug.name)
    task, tmap = task_from_retarget(res, read.sim, read.rig, scene.mug.name, M, max_pairs=12)
    assert tmap.pairs == 12 and task.expected.shape == (len(res.frames), 12)
    assert task.expected.any(axis=0).all() and task.model.nu == len(task.spline.control[0])
    c = res.contacts
    frame = np.repeat(np.arange(len(res.frames)), c.per_frame)
    faces, bary, obj = (np.concatenate(x) for x in (c.hand_faces, c.hand_bary, c.object_local))
    col = [res.dof_names.index(d.name) for d in read.rig.dofs]
    data = mujoco.MjData(task.model)
    err_h, err_o = [], []
    for p, i in enumerate(tmap.picks):
        f = frame[i]
        assert task.expected[f, p]
        theta = res.spline.evaluate([float(f)])[0, col]
        data.qpos[:] = read.sim.qpos(theta)
        data.qpos[task.object_qpos] = task.object_demo[f]
        mujoco.mj_forward(task.model, data)
        P, _ = read.rig.points(theta, faces[i:i + 1], bary[i:i + 1])
        err_h.append(np.linalg.norm(data.sensordata[task.hand_sensor[p]:][:3] - P[0]))
        err_o.append(np.linalg.norm(data.sensordata[task.object_sensor[p]:][:3] - (M[f] @ np.append(obj[i], 1))[:3]))
    assert max(err_h) < 1e-6 and max(err_o) < 1e-9


def test_the_task_model_holds_a_root_that_left_the_rigs_box(scene):
    """The retargeting lets the floating root follow the source past the
    rig's box about the armature (``pose.root_window``): the tracking
    model's root slides and their actuators' control ranges are widened to
    the retargeted curve (1 cm spare), the scene's own stay the box."""
    import copy
    from contact_edit_ext.operators.retarget import state
    from contact_edit_ext.operators.sim import scene as sc
    from contact_edit_ext.operators.sim.track import object_matrices
    from contact_edit_ext.solvers.retarget.problem import default_root_dofs
    from contact_edit_ext.solvers.sim.mpc.from_retarget import task_from_retarget
    res = copy.deepcopy(state.session(bpy.context).result)
    read = sc.read_scene(bpy.context, scene.arm.name, scene.hand.name, scene.mug.name)
    rig, sim = read.rig, read.sim
    loc = [k for k in default_root_dofs(rig) if rig.dofs[k].kind == "loc"]
    assert len(loc) == 3
    k = loc[0]
    box = sim.model.jnt_range[sim.dof_joint[k]].copy()
    col = res.dof_names.index(rig.dofs[k].name)
    res.spline.control[:, col] += (box[1] - box[0]) / sim.dof_scale[k]        # a box width past it
    q = res.spline.evaluate(np.arange(len(res.frames)))[:, col] * sim.dof_scale[k]
    assert q.max() > box[1] + 0.05
    task, _ = task_from_retarget(res, sim, rig, scene.mug.name, object_matrices(bpy.context, scene.mug, res.frames),
                                 max_pairs=8)
    j = task.model.joint(sim.model.joint(int(sim.dof_joint[k])).name)
    a = task.model.actuator(sim.model.actuator(int(sim.dof_actuator[k])).name)
    np.testing.assert_allclose(j.range, [min(box[0], q.min() - 0.01), q.max() + 0.01], atol=1e-9)
    np.testing.assert_allclose(a.ctrlrange, j.range, atol=1e-9)
    np.testing.assert_allclose(sim.model.jnt_range[sim.dof_joint[k]], box)          # the scene's own: unchanged
    for other in loc[1:]:                                       # inside the box already: unchanged
        name = sim.model.joint(int(sim.dof_joint[other])).name
        np.testing.assert_allclose(task.model.joint(name).range, sim.model.jnt_range[sim.dof_joint[other]])
    assert task.model.jnt_limited[j.id]                         # still limited: the widened range


@pytest.fixture(scope="module")
def robot(registered, tmp_path_factory):
    """The same scene with the 16-DOF rigid robot hand (a 6-DOF palm root)
    retargeted on frames 10-21 (last in this module: it reloads the file)."""
    from assets import retarget_scene
    from contact_edit_ext.operators.retarget import annotations as ann
    from contact_edit_ext.operators.retarget.annotate_ops import pair_by_name
    sc = retarget_scene.build(tmp_path_factory.mktemp("sim_track_robot"), n_frames=36, n_control=18, save=False)
    ob = bpy.data.objects
    hand, arm, src = ob[sc.objects["same_hand"]], ob[sc.objects["same_rig"]], ob[sc.objects["source"]]
    fingers = ann.annotate_from_bones(hand, arm)
    ann.copy_by_topology(hand, src, groups=[f"{k} {f}" for f in fingers for k in ("tip", "knuckle")])
    ann.annotate_from_bones(ob[sc.objects["robot_hand"]], ob[sc.objects["robot_rig"]])
    s = bpy.context.scene.contact_edit_retarget
    s.source, s.object, s.table = src, ob[sc.objects["object"]], ob[sc.objects["table"]]
    s.target_rig, s.target_hand = ob[sc.objects["robot_rig"]], ob[sc.objects["robot_hand"]]
    pair_by_name(s)
    s.frame_start, s.frame_end = FRAMES
    s.result_path = ""
    assert bpy.ops.contact_edit.retarget_run(n_control=6, rounds=1, measure_every=10, max_pairs=150) == {"FINISHED"}
    return NS(arm=s.target_rig, hand=s.target_hand, mug=s.object)


def test_the_robot_hand_tracks_and_a_new_track_replaces_the_last(robot, tmp_path):
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.grasp.solve import rig_of
    from contact_edit_ext.operators.retarget import state
    res = state.session(bpy.context).result
    rig = rig_of(robot.arm, robot.hand)
    assert rig.n_dofs == 22
    a = _track(tmp_path, "robot_a", seed=1)
    actions = sorted(x.name for x in bpy.data.actions)
    b = _track(tmp_path, "robot_b", seed=1, samples=16, horizon=0.1)
    assert sorted(x.name for x in bpy.data.actions) == actions             # replaced, not ".001"
    assert robot.arm.animation_data.action.name == "CE_RobotRig_tracked"
    assert robot.mug.animation_data.action.name == "CE_Mug_tracked"
    assert bpy.data.actions["CE_RobotRig_retarget"].use_fake_user
    assert a["pairs"] == b["pairs"] == 32 and not a["bake"]["armature_keyed"]      # the base folds into the palm
    # measured: the mug ends 5.7 cm / 25 deg off at 8 x 0.05 s (the nominal always wins), 1.5 cm / 5 deg at
    # 16 x 0.1 s; no loss of contact in either (TTF 100 %)
    assert a["ttf"]["percent"] == b["ttf"]["percent"] == 100.0
    assert b["completion"]["final_position_error_m"] < 0.04 and b["completion"]["followed"]
    bpy.context.scene.frame_set(FRAMES[0])
    col = [res.dof_names.index(d.name) for d in rig.dofs]
    assert np.abs(bridge.get_pose(robot.arm, rig) - res.spline.evaluate([0.0])[0, col]).max() < 1e-5
