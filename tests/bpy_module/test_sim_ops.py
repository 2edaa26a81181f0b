# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the MuJoCo Preview operators on the default scene after the
demo's mug solve, through EXEC: sim_build and sim_export reports (the
export reloads standalone and poses the bones as Blender does), sim_bake
keys vs the MuJoCo states (1e-6), sim_live in batch (advances simulated
time, leaves the final state: nothing to restore in batch), the live
session's exact restore, the base folded into the root bone, the hold test's
report schema, bad input leaving the scene unchanged, and the panel's labels
at the default sidebar width."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
mujoco = pytest.importorskip("mujoco")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators import bridge                     # noqa: E402
from contact_edit_ext.operators.sim import rollout, scene as sc    # noqa: E402
from contact_edit_ext.operators.sim.settings import settings, sim_settings   # noqa: E402
from contact_edit_ext.operators.store import patches               # noqa: E402
from contact_edit_ext.solvers.sim.model import rigid              # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
NAMES = dict(armature="CE_HandRig", hand="CE_Hand")

pytestmark = pytest.mark.usefixtures("registered")


@pytest.fixture(scope="module")
def solved(registered, tmp_path_factory):
    """The default scene with the demo's mug pairs stored and solved
    (Solve Grasp, EXEC), saved once; returns its path."""
    from assets.contacts import default_mug_pairs
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location)
    patches.store_pairs(hand, mug, pairs)
    assert bpy.ops.contact_edit.solve_grasp(**NAMES) == {"FINISHED"}
    path = tmp_path_factory.mktemp("sim") / "solved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def load(path):
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]


def transforms():
    """Every object's raw channels and every pose bone's: what 'unchanged' means."""
    out = {}
    for ob in bpy.data.objects:
        out[ob.name] = [tuple(getattr(ob, c)) for c in sc._CHANNELS]
        if ob.pose is not None:
            out[ob.name] += [tuple(getattr(pb, c)) for pb in ob.pose.bones for c in sc._CHANNELS]
    return out


def blender_bone_frames(arm, names):
    """Rigid world frames of the posed bones, from Blender's evaluated pose."""
    bpy.context.view_layer.update()
    M = np.array(arm.matrix_world)
    return np.array([rigid(M @ np.array(arm.pose.bones[n].matrix)) for n in names])


def read_now():
    return sc.read_scene(bpy.context, NAMES["armature"], NAMES["hand"], "",
                         sim_settings(settings(bpy.context)), None)


def test_build_report_and_export_reloads_standalone(solved, tmp_path):
    arm, hand, mug = load(solved)
    before = transforms()
    rep_path = tmp_path / "build.json"
    assert bpy.ops.contact_edit.sim_build(**NAMES, report_path=str(rep_path)) == {"FINISHED"}
    rep = json.loads(rep_path.read_text())
    rig = bridge.rig_from_blender(arm, hand)
    # world + base + a body per bone + the mug (the default hand has no locked nonzero channels)
    assert rep["bodies"] == len(rig.names) + 3
    assert rep["joints"] == rig.n_dofs + 6 + 1 and rep["actuators"] == rig.n_dofs + 6
    assert rep["object"] == "CE_Mug" and rep["dofs"] == 26
    assert rep["hand_hulls"] >= rep["bodies_with_hulls"] >= 14       # every skinned bone has a hull
    s = settings(bpy.context)
    assert rep["mass_kg"]["CE_Mug"] == pytest.approx(rep["volume_m3"]["CE_Mug"] * s.density, rel=1e-6)
    assert 0.05 < rep["mass_kg"]["CE_Mug"] < 1.0
    # the solved pose touches the mug: hull contacts, a few mm of (hull) penetration
    assert rep["contacts"] > 5 and 0.0 < rep["initial_penetration_m"] < 0.03
    assert rep["condim"] == 4 and rep["cone"] == "elliptic" and rep["timestep_s"] == pytest.approx(0.002)
    assert transforms() == before

    xml = tmp_path / "mj" / "scene.xml"
    assert bpy.ops.contact_edit.sim_export(**NAMES, filepath=str(xml), report_path=str(tmp_path / "x.json")) \
        == {"FINISHED"}
    ex = json.loads((tmp_path / "x.json").read_text())
    assert ex["reload"] == {k: ex[k] for k in ("bodies", "joints", "actuators", "geoms", "keyframes")}
    m = mujoco.MjModel.from_xml_path(str(xml))                      # standalone: no Blender, no arrays
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("pose").id)
    mujoco.mj_kinematics(m, d)
    names = [f"bone.{n}" for n in rig.names]
    ids = [m.body(n).id for n in names]
    R = d.xmat[ids].reshape(-1, 3, 3)
    P = d.xpos[ids]
    F = blender_bone_frames(arm, rig.names)
    assert np.abs(P - F[:, :3, 3]).max() < 2e-5                     # 6 significant digits in the XML
    assert np.abs(R - F[:, :3, :3]).max() < 2e-5
    assert transforms() == before


def _expected_run(mode, fps):
    """The run sim_bake makes (MuJoCo is deterministic), from the same
    scene: (read, times, theta, base, qpos, mug poses)."""
    r = read_now()
    if mode == "SIMULATE":
        rec, _ = rollout.simulate(r.sim, 0.25, fps)
        return r, rec.times, rec.theta, rec.base, rec.qpos, rec.object_poses["CE_Mug"]
    from contact_edit_ext.operators.sim.settings import hold_settings
    from contact_edit_ext.solvers.sim.hold import hold_test
    tr = hold_test(r.sim, r.theta, "CE_Mug", hold_settings(settings(bpy.context), fps)).trajectory
    return r, tr.times, tr.theta, tr.base, tr.qpos, tr.objects["CE_Mug"]


@pytest.mark.parametrize("mode, frames", [("SIMULATE", 7), ("HOLD_TEST", 68)])
def test_bake_keys_match_the_mujoco_states(solved, tmp_path, mode, frames):
    """Every baked frame, evaluated by Blender, shows the MuJoCo state: the
    keyed channels, the bone frames and the mug, to 1e-6 (the bones past
    their rotation limits are named in the report)."""
    arm, hand, mug = load(solved)
    scene = bpy.context.scene
    scene.frame_current = 3
    r, times, theta, base, qpos, mug_poses = _expected_run(mode, 24)
    assert len(times) == frames and np.abs(times - np.arange(frames) / 24).max() <= 0.001 + 1e-6
    assert np.abs(base).max() > 0                          # the base moved: folding is used
    assert np.ptp(mug_poses[:, :3], axis=0).max() > 1e-3    # the mug moved
    expect = np.array([r.hand_motion(theta[k], base[k])[0] for k in range(frames)])
    rep_path = tmp_path / "bake.json"
    assert bpy.ops.contact_edit.sim_bake(**NAMES, mode=mode, duration=0.25,
                                         report_path=str(rep_path)) == {"FINISHED"}
    rep = json.loads(rep_path.read_text())
    assert rep["fps"] == 24 and rep["first_frame"] == 3 and rep["frames"] == frames
    assert rep["last_frame"] == 2 + frames and scene.frame_end >= rep["last_frame"]
    assert rep["objects"] == ["CE_Mug"] and scene.frame_current == 3 and not rep["armature_keyed"]
    rig = r.rig
    excess = np.maximum(rig.lower - expect, expect - rig.upper).max(axis=0)
    assert rep["limit_excess_rad"] == pytest.approx(max(excess.max(), 0.0), abs=1e-9)
    assert rep["clamped_bones"] == sorted({rig.names[rig.dofs[k].bone] for k in np.flatnonzero(excess > 1e-9)})
    # MuJoCo's joint limits are soft: past a bound the rig's Limit Rotation constraints clamp
    # what Blender shows; muted, the evaluated pose is the keyed channels' FK
    for pb in arm.pose.bones:
        for c in pb.constraints:
            c.mute = True
    d = mujoco.MjData(r.sim.model)
    errs = {"theta": 0.0, "frames": 0.0, "object": 0.0}
    for k in range(frames):
        scene.frame_set(3 + k)                                 # the keys, evaluated by Blender
        errs["theta"] = max(errs["theta"], np.abs(bridge.get_pose(arm, rig) - expect[k]).max())
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(r.sim.model, d)
        MJ = r.sim.bone_frames(d)
        BL = blender_bone_frames(arm, rig.names)
        errs["frames"] = max(errs["frames"], np.abs(MJ - BL).max())
        X = sc.pose_matrix(mug_poses[k]) @ r.offset["CE_Mug"]
        errs["object"] = max(errs["object"], np.abs(np.array(mug.matrix_world) - X).max())
    assert errs["theta"] < 1e-6 and errs["frames"] < 1e-6 and errs["object"] < 1e-6, errs
    # the stiff joint limits (SimSettings.solref_limit / solimp_limit) keep MuJoCo within a few
    # mrad of the bounds (MuJoCo's default limits: 0.05 rad on this grasp), so the evaluated,
    # constrained pose is the MuJoCo state clamped to the bounds, and within 0.2 mm of MuJoCo's
    from contact_edit_ext.solvers.sim.model import rig_frames
    assert rep["limit_excess_rad"] < 0.004
    for pb in arm.pose.bones:
        for c in pb.constraints:
            c.mute = False
    clamp = {"frames": 0.0, "mujoco_m": 0.0}
    for k in range(frames):
        scene.frame_set(3 + k)
        BL = blender_bone_frames(arm, rig.names)
        want = rig_frames(rig, np.clip(expect[k], rig.lower, rig.upper))
        clamp["frames"] = max(clamp["frames"], np.abs(want - BL).max())
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(r.sim.model, d)
        clamp["mujoco_m"] = max(clamp["mujoco_m"], np.abs(r.sim.bone_frames(d)[:, :3, 3] - BL[:, :3, 3]).max())
    assert clamp["frames"] < 1e-6 and clamp["mujoco_m"] < 2e-4, clamp


def test_base_folds_into_the_root_bone_exactly(solved):
    """A displaced floating base (slides + hinges) shown through the root
    bone's channels gives MuJoCo's bone frames."""
    arm, hand, mug = load(solved)
    r = read_now()
    rng = np.random.default_rng(3)
    base = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.6, 0.6, 3)])
    d = mujoco.MjData(r.sim.model)
    d.qpos[:] = r.sim.qpos(r.theta, base)
    mujoco.mj_kinematics(r.sim.model, d)
    theta2, M_arm = r.hand_motion(r.theta, base)
    assert M_arm is None
    from contact_edit_ext.solvers.sim.model import rig_frames
    assert np.abs(rig_frames(r.rig, theta2) - r.sim.bone_frames(d)).max() < 1e-7     # float32 model data
    B = sc.base_transform(r.sim, base)                         # the analytic base motion = MuJoCo's
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = d.xmat[r.sim.model.body("hand.base").id].reshape(3, 3), d.xpos[
        r.sim.model.body("hand.base").id]
    X0 = np.eye(4)
    X0[:3, 3] = r.sim.model.body("hand.base").pos
    assert np.abs(B - X @ np.linalg.inv(X0)).max() < 1e-12


def test_live_batch_advances_and_the_session_restores_exactly(solved, tmp_path):
    from types import SimpleNamespace as NS
    from contact_edit_ext.operators.sim.live import STATUS, LiveSession
    arm, hand, mug = load(solved)
    before = transforms()
    m0 = np.array(mug.matrix_world)
    rep_path = tmp_path / "live.json"
    assert bpy.ops.contact_edit.sim_live(**NAMES, duration=0.4, report_path=str(rep_path)) == {"FINISHED"}
    rep = json.loads(rep_path.read_text())
    assert rep["steps"] == 200 and rep["sim_time_s"] == pytest.approx(0.4, abs=1e-6) and rep["ticks"] == 12
    assert STATUS["sim_time"] == pytest.approx(0.4, abs=1e-6) and not STATUS["running"]
    assert rep["frame_ms"] > 0 and rep["realtime_factor"] > 0      # speed: bench/, not a test
    # batch: the final simulated state stays in the scene (nothing to restore)
    assert transforms() != before
    # a window session: it closes the opened hand on the held mug (pinned for the Close time),
    # releases it under gravity, holds it; Esc restores the raw channels bit-exactly
    load(solved)
    before = transforms()
    mug = bpy.data.objects["CE_Mug"]
    m0 = np.array(mug.matrix_world)
    sess = LiveSession(bpy.context, NS(**NAMES, target=""))
    close = settings(bpy.context).close_time
    sess.tick(bpy.context, until=close / 2)
    assert np.abs(np.array(mug.matrix_world) - m0).max() < 1e-6          # pinned while the hand closes
    opened = bridge.get_pose(sess.read.arm, sess.read.rig)
    sess.tick(bpy.context, until=close)

    def in_hand():                                 # the mug's pose in the wrist's frame (as the hold test)
        from contact_edit_ext.solvers.sim.phases import relative_pose
        sim, d = sess.read.sim, sess.read.sim.data
        h, o = sim.bone_body[sim.root_bone], sim.object_body["CE_Mug"]
        return relative_pose(d.xpos[h], d.xmat[h], d.xpos[o], d.xmat[o])
    from contact_edit_ext.solvers.sim.phases import drift
    released = in_hand()
    for k in range(1, 31):
        sess.tick(bpy.context, until=close + k / 30)
    assert sess.stepper.sim_time == pytest.approx(close + 1.0, abs=0.002)
    moved, turned = drift(released, in_hand())
    assert 1e-5 < moved < 0.01 and turned < 10                           # released, and held by the hand
    assert np.abs(bridge.get_pose(sess.read.arm, sess.read.rig) - opened).max() > 0.01   # the fingers closed
    theta, base, poses = sess.read.data_state()                          # Blender shows the MuJoCo state
    X = sc.pose_matrix(poses["CE_Mug"]) @ sess.read.offset["CE_Mug"]
    assert np.abs(np.array(mug.matrix_world) - X).max() < 1e-6
    assert transforms() != before
    sess.restore(bpy.context)
    assert transforms() == before


def test_real_time_stepper_caps_the_lag(solved):
    load(solved)
    r = read_now()
    clock = [0.0]
    st = rollout.Stepper(r.sim, max_lag=0.1, clock=lambda: clock[0]).start()
    clock[0] = 0.05
    assert st.advance() == 25 and st.sim_time == pytest.approx(0.05, abs=1e-6)
    clock[0] = 2.0                                  # a slow frame: never more than max_lag per tick
    assert st.advance() == 50 and st.sim_time == pytest.approx(0.15, abs=1e-6)
    assert r.sim.data.time == pytest.approx(st.sim_time, abs=1e-6)


def test_hold_test_operator_writes_the_report_schema(solved, tmp_path):
    pytest.importorskip("contact_edit_ext.solvers.sim.hold")
    load(solved)
    rep_path = tmp_path / "hold.json"
    assert bpy.ops.contact_edit.sim_hold_test(**NAMES, report_path=str(rep_path)) == {"FINISHED"}
    rep = json.loads(rep_path.read_text())
    assert isinstance(rep["held"], bool) and "timings" in rep and rep["object"] == "CE_Mug"
    names = [p["name"] for p in rep["phases"]]
    assert len(names) >= 4 and len(set(names)) == len(names)
    for p in rep["phases"]:
        assert set(p) >= {"name", "verdict", "displacement_m", "rotation_deg", "contacts", "max_penetration_m"}
        assert p["verdict"] in ("held", "slipped", "dropped")
    assert json.loads(settings(bpy.context).last_report)["phases"] == rep["phases"]


def test_exported_mjcf_holds_the_mug_the_same(solved, tmp_path):
    """sim_export's XML, reloaded standalone (solvers.sim.scene.load_scene:
    the maps, settings and grasp from the file alone), gives sim_hold_test's
    verdicts per phase, displacements to 4 mm and rotations to 3 deg."""
    from contact_edit_ext.operators.sim.settings import hold_settings
    from contact_edit_ext.solvers.sim.hold import hold_test
    from contact_edit_ext.solvers.sim.scene import load_scene
    load(solved)
    xml, rep_path = tmp_path / "mug.xml", tmp_path / "hold.json"
    assert bpy.ops.contact_edit.sim_export(**NAMES, filepath=str(xml)) == {"FINISHED"}
    assert bpy.ops.contact_edit.sim_hold_test(**NAMES, report_path=str(rep_path)) == {"FINISHED"}
    rep = json.loads(rep_path.read_text())
    again = load_scene(xml)
    assert list(again.object_qpos) == ["CE_Mug"] and again.settings == read_now().sim.settings
    r = hold_test(again, again.theta, "CE_Mug", hold_settings(settings(bpy.context)), record=False)
    assert rep["held"] and r.held
    assert [p.verdict for p in r.phases] == [p["verdict"] for p in rep["phases"]]
    # the 16-part mug (its convex decomposition) switches contacts among its parts: the writer's 6-digit
    # rounding moves the settle by a few mm (measured 1.3 vs 3.6 mm, 0.6 vs 2.3 deg; one hull: < 1 mm)
    np.testing.assert_allclose([p.displacement_m for p in r.phases],
                               [p["displacement_m"] for p in rep["phases"]], atol=4e-3)
    np.testing.assert_allclose([p.rotation_deg for p in r.phases], [p["rotation_deg"] for p in rep["phases"]],
                               atol=3.0)


def _modal_hold_op(**props):
    """A stand-in Hold Test operator instance running the real operator's
    modal methods, and a context with a window manager but no window."""
    from types import SimpleNamespace as NS
    from contact_edit_ext.operators.sim.ops import CONTACTEDIT_OT_sim_hold_test as OT

    class WM:
        progress = []
        event_timer_add = staticmethod(lambda step, window=None: "timer")
        event_timer_remove = modal_handler_add = progress_end = staticmethod(lambda *a: None)
        progress_begin = staticmethod(lambda lo, hi: None)

        def progress_update(self, v):
            self.progress.append(v)

    class Op:
        start_modal, modal, _cleanup, _progress, _finish = (OT.start_modal, OT.modal, OT._cleanup,
                                                            OT._progress, OT._finish)
        _timer = None

        def __init__(self):
            self.reports = []
            self.properties = None

        def report(self, kind, message):
            self.reports.append((next(iter(kind)), message))

    op = Op()
    op.__dict__.update(dict(armature="", hand="", target="", report_path=""), **props)
    ctx = NS(scene=bpy.context.scene, view_layer=bpy.context.view_layer, active_object=None, window="win",
             window_manager=WM(), workspace=NS(status_text_set=lambda text: None), area=None)
    return op, ctx


def test_modal_hold_test_reports_progress_and_esc_cancels(solved, tmp_path):
    import time
    from types import SimpleNamespace as NS
    pytest.importorskip("contact_edit_ext.solvers.sim.hold")
    load(solved)
    settings(bpy.context).last_report = ""
    op, ctx = _modal_hold_op(**NAMES, report_path=str(tmp_path / "hold.json"))
    assert op.start_modal(ctx) == {"RUNNING_MODAL"}
    t0 = time.perf_counter()
    while (r := op.modal(ctx, NS(type="TIMER", value="NOTHING"))) == {"RUNNING_MODAL"}:
        assert time.perf_counter() - t0 < 20
        time.sleep(0.05)
    assert r == {"FINISHED"}, op.reports
    rep = json.loads((tmp_path / "hold.json").read_text())
    assert not rep["stopped"] and len(rep["phases"]) == 9
    assert json.loads(settings(bpy.context).last_report)["phases"] == rep["phases"]
    assert ctx.window_manager.progress and max(ctx.window_manager.progress) > 0
    # Esc at once: the worker stops, nothing is written
    op, ctx = _modal_hold_op(**NAMES, report_path=str(tmp_path / "esc.json"))
    assert op.start_modal(ctx) == {"RUNNING_MODAL"}
    assert op.modal(ctx, NS(type="ESC", value="PRESS")) == {"CANCELLED"}
    assert not op._thread.is_alive() and op._out.get("result") is None or op._out["result"].stopped
    assert not (tmp_path / "esc.json").exists() and op.reports[-1][0] == "WARNING"


def test_bad_input_is_reported_and_changes_nothing(solved, tmp_path):
    ops = bpy.ops.contact_edit
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))              # no pairs stored
    before = transforms()
    rep = tmp_path / "r.json"
    with pytest.raises(RuntimeError, match="no paired patches"):
        ops.sim_build(**NAMES, report_path=str(rep))
    with pytest.raises(RuntimeError, match="No object named 'Nope'"):
        ops.sim_bake(armature="Nope", hand="CE_Hand", mode="SIMULATE", report_path=str(rep))
    with pytest.raises(RuntimeError, match="not a mesh"):
        ops.sim_live(**NAMES, target="CE_HandRig", duration=0.1, report_path=str(rep))
    with pytest.raises(RuntimeError, match="needs a .xml path"):
        ops.sim_export(**NAMES, target="CE_Box", filepath=str(tmp_path / "scene.txt"))
    with pytest.raises(RuntimeError, match=r"Timestep \(timestep\)|timestep"):
        settings(bpy.context).timestep = float("nan")
        ops.sim_build(**NAMES, target="CE_Box")
    settings(bpy.context).timestep = 0.002
    assert not rep.exists() and not list(tmp_path.glob("*.txt"))
    assert transforms() == before
    assert all(ob.animation_data is None or ob.animation_data.action is None
               for ob in bpy.data.objects if ob.name != "CE_HandRig")
    # a named target needs no pairs
    assert ops.sim_build(**NAMES, target="CE_Box", report_path=str(rep)) == {"FINISHED"}
    assert json.loads(rep.read_text())["object"] == "CE_Box"


def test_panel_labels_fit_the_default_sidebar(solved):
    import types
    from test_ui import CONTENT, MIN_SLACK, FakePanel, Layout, fits, value_fits
    from contact_edit_ext.operators.sim.panel import CONTACTEDIT_PT_sim
    load(solved)
    s = settings(bpy.context)
    s.table = bpy.data.objects["CE_Box"]
    s.last_report = json.dumps({"held": False, "phases": [{"name": n, "verdict": v} for n, v in (
        ("close", "held"), ("settle", "held"), ("lift", "held"), ("disturb -z", "slipped"),
        ("disturb +x", "dropped"))]})
    root = Layout()
    ctx = types.SimpleNamespace(scene=bpy.context.scene)
    CONTACTEDIT_PT_sim.draw(FakePanel(CONTACTEDIT_PT_sim, root), ctx)
    rows = [(room - need, where, text) for where, text, room, need in fits(root, CONTENT)]
    texts = {t for _, _, t in rows}
    assert {"Hold Test", "Bake", "Live", "Export MJCF", "disturb +x: dropped", "Not held"} <= texts
    assert not [r for r in rows if r[0] < MIN_SLACK], sorted(rows)[:5]
    vals = [(room - need, name, v) for name, v, room, need in value_fits(root, CONTENT)]
    assert not [v for v in vals if v[0] < MIN_SLACK], sorted(vals)[:5]
