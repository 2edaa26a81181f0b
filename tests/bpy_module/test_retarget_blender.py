# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): retargeting in Blender end to end (thesis ch. 6) through the
operators, EXEC, on the generated test scene (assets/retarget_scene.py): a
vertex-animated source hand with no skeleton, the mug it lifts over a table,
and three targets — the generating hand itself (recovery), a four-finger
variant with other proportions, and a 16-DOF rigid robot hand."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators.retarget import annotations as ann  # noqa: E402
from contact_edit_ext.operators.retarget import state  # noqa: E402
from contact_edit_ext.operators.retarget.annotate_ops import pair_by_name  # noqa: E402
from contact_edit_ext.solvers.retarget import refine  # noqa: E402
from contact_edit_ext.solvers.retarget.problem import DEFAULT_WEIGHTS  # noqa: E402

N_FRAMES, N_CONTROL = 48, 18


@pytest.fixture(scope="module")
def scene(registered, tmp_path_factory):
    from assets import retarget_scene
    sc = retarget_scene.build(tmp_path_factory.mktemp("retarget"), n_frames=N_FRAMES, n_control=N_CONTROL,
                              save=False)
    ob = bpy.data.objects
    hand, arm, src = ob[sc.objects["same_hand"]], ob[sc.objects["same_rig"]], ob[sc.objects["source"]]
    fingers = ann.annotate_from_bones(hand, arm)     # '<finger> axis'; vertex groups 'tip/knuckle <finger>'
    ann.bone_markers(hand, arm, per_bone=8)          # vertex group 'markers'
    groups = ["markers"] + [f"{k} {f}" for f in fingers for k in ("tip", "knuckle")]
    ann.copy_by_topology(hand, src, groups=groups)   # the same points on the vertex-animated source
    return sc


def _settings(sc, target_rig, target_hand, dense, frames=(-1, -1)):
    s = bpy.context.scene.contact_edit_retarget
    s.frame_start, s.frame_end = frames
    ob = bpy.data.objects
    s.source, s.object, s.table = ob[sc.objects["source"]], ob[sc.objects["object"]], ob[sc.objects["table"]]
    s.target_rig, s.target_hand = ob[target_rig], ob[target_hand]
    pair_by_name(s)
    if dense:
        # the dense identity markers define the pose; weight 1000 keeps the source's own contact gaps
        # (median 1.1 mm: the generated grasp penetrates the mug by up to 2.75 mm) from pulling the
        # fingers off it: the contact term closes those gaps, which is its job (see the note in the docs)
        m = s.markers.add()
        m.source_patch = m.target_patch = "markers"
        m.weight = 1000.0
    return s


def _run(tmp_path, **kw):
    path = tmp_path / "report.json"
    r = bpy.ops.contact_edit.retarget_run(n_control=N_CONTROL, measure_every=8, report_path=str(path), **kw)
    assert r == {"FINISHED"}
    return json.loads(path.read_text()), state.session(bpy.context)


def test_same_hand_with_identity_annotations_recovers_the_motion(scene, tmp_path):
    _settings(scene, scene.objects["same_rig"], scene.objects["same_hand"], dense=True)
    # 48 frames at 120 fps: the generating motion itself reaches ~800 deg/s (fps x second difference), so
    # the authors' 500 would flag true samples; with them left out, the fit bridges those frames smoothly
    rep, sess = _run(tmp_path, acc_threshold=2000.0)
    truth = scene.motion.theta
    res = sess.result
    contact = np.array([len(c) for c in sess.transferred.hand_faces]) > 0
    assert contact.sum() >= 30
    rot = np.array([k == "rot" for k in res.kinds])
    e2 = np.abs(res.theta_pass2 - truth)[contact][:, rot]
    fitted = res.spline.evaluate(np.arange(N_FRAMES))
    ef = np.abs(fitted - truth)[contact][:, rot]
    print("recovery max error pass2 / fitted (rad):", e2.max(), ef.max())
    assert e2.max() < 0.02 and ef.max() < 0.02
    assert rep["refine"]["invalid_samples"] == 0
    loc = ~rot
    assert np.abs(fitted - truth)[contact][:, loc].max() < 2e-3          # the root, metres
    t = rep["transfer"]
    # identity: the only drops are contacts beyond the 2 cm chart radius (the palm's edges), a few saddle misses
    assert t["kept"] + t["radius"] + t["missed"] == t["source"] and t["missed"] <= 0.005 * t["source"]
    assert t["kept"] >= 0.7 * t["source"]
    # the fit adds no acceleration of its own (48 frames at 120 fps: the motion itself reaches ~800 deg/s)
    acc_truth = refine.acceleration(truth, res.fps, res.kinds).max()
    assert refine.acceleration(fitted, res.fps, res.kinds).max() <= 1.05 * acc_truth


def test_steps_one_by_one_report_save_and_refuse(scene, tmp_path):
    """The step operators in order on a part of the motion (frames 18-33),
    each with its report; the result file; steps out of order and bad
    names are refused with the scene unchanged."""
    s = _settings(scene, scene.objects["same_rig"], scene.objects["same_hand"], dense=False, frames=(18, 33))
    state.clear()
    ops = bpy.ops.contact_edit
    with pytest.raises(RuntimeError, match="Run 'Extract Contacts' first"):
        ops.retarget_transfer()
    with pytest.raises(RuntimeError, match="No object named 'nope'"):
        ops.retarget_extract_contacts(source="nope")
    s.result_path = str(tmp_path / "result.npz")
    arm = bpy.data.objects[scene.objects["same_rig"]]
    arm.animation_data_clear()
    reports = {}
    for step in ("extract_contacts", "transfer", "solve", "refine", "fit", "bake", "metrics"):
        path = tmp_path / f"{step}.json"
        assert getattr(ops, f"retarget_{step}")(n_control=8, rounds=3, measure_every=10, weight_prior=0.25,
                                                 report_path=str(path)) == {"FINISHED"}
        reports[step] = json.loads(path.read_text())
    assert reports["extract_contacts"]["frames"] == [18, 33]
    assert reports["solve"]["solve"]["frames"] == 16
    w = reports["solve"]["solve"]["weights"]                  # the options the solve ran with
    assert w["prior"] == 0.25 and w["table"] == DEFAULT_WEIGHTS["table"] and w["object"] == 0.0
    assert "weight_object" in ops.retarget_run.get_rna_type().properties       # the object term, off by default
    assert reports["bake"]["bake"]["keys"] > 0 and arm.animation_data.action is not None
    from contact_edit_ext.solvers.retarget.pipeline import RetargetResult
    back = RetargetResult.load(tmp_path / "result.npz")
    assert back.theta.shape == (16, 26) and back.spline.n_control == 8
    assert len(back.contacts.hand_faces) == 16


def test_object_substitution_traces_the_contacts_onto_a_larger_mug(scene, tmp_path):
    """Thesis 6.3.1: the motion on another object placed where the original is
    at the first frame; contacts traced along the mug's normals onto a copy 8 %
    larger land on it; the original stays the source of the extraction."""
    s = _settings(scene, scene.objects["same_rig"], scene.objects["same_hand"], dense=False, frames=(20, 27))
    mug = bpy.data.objects[scene.objects["object"]]
    big = mug.copy()
    big.data = mug.data.copy()
    bpy.context.scene.collection.objects.link(big)
    bpy.context.scene.frame_set(20)
    big.animation_data_clear()
    big.matrix_world = mug.matrix_world.copy()
    big.scale = [1.08 * x for x in big.scale]
    bpy.context.view_layer.update()
    s.substitute = big
    try:
        ops = bpy.ops.contact_edit
        assert ops.retarget_extract_contacts() == {"FINISHED"}
        path = tmp_path / "transfer.json"
        assert ops.retarget_transfer(report_path=str(path)) == {"FINISHED"}
        rep = json.loads(path.read_text())["substitution"]
        assert rep["object"] == big.name and rep["kept"] >= 0.9 * rep["source"]
        sess = state.session(bpy.context)
        assert sess.seq.object_name == big.name and sess.seq_source.object_name == mug.name
        # the substituted points lie on the big mug, in the original mug's frame
        from contact_edit_ext.contact_edit.mesh import SurfaceMesh
        big_local = SurfaceMesh(sess.seq.object_vertices, sess.seq.object_faces)
        import igl
        P = np.concatenate([p for p in sess.transferred.object_local if len(p)])
        d = np.sqrt(igl.point_mesh_squared_distance(P, big_local.V, big_local.F)[0])
        assert d.max() < 1e-6
    finally:
        s.substitute = None
        bpy.data.objects.remove(big)


def test_annotation_preset_round_trip(scene, tmp_path, monkeypatch):
    """Charts, markers, their patches and vertex groups saved per hand pair
    and applied again after they were lost: the same atlas transfer."""
    from contact_edit_ext.operators.retarget import presets
    from contact_edit_ext.operators.store import presets as library
    monkeypatch.setattr(library, "preset_dir", lambda: str(tmp_path))
    s = _settings(scene, scene.objects["same_rig"], scene.objects["same_hand"], dense=False)
    s.charts[0].radial_scale = 1.3
    s.charts[1].anchor, s.charts[1].radius = "TIP", 0.012
    s.chart_scales = "AUTO"
    before = ([(c.source_patch, c.target_patch, c.radial_scale, c.anchor, c.radius) for c in s.charts],
              [(m.source_patch, m.target_patch, m.mode) for m in s.markers])
    atlas = ann.atlas_from_settings(bpy.context, s)
    assert (atlas.charts[1].anchor, atlas.charts[1].radius) == ("tip", pytest.approx(0.012))
    assert (atlas.charts[0].anchor, atlas.charts[0].radius) == ("base", None)       # 0: the Chart Radius
    f = np.arange(0, 20000, 97)
    b = np.full((len(f), 3), 1 / 3)
    t0 = atlas.transfer(f, b)
    assert bpy.ops.contact_edit.retarget_preset_save(name="same hand") == {"FINISHED"}
    hand = s.target_hand
    lost = s.charts[0].target_patch
    idx = [i for i, it in enumerate(hand.contact_edit.patches) if it.name == lost][0]
    hand.contact_edit.patches.remove(idx)
    hand.vertex_groups.remove(hand.vertex_groups["tip index"])
    s.charts.clear()
    s.markers.clear()
    s.chart_scales = "EXPLICIT"
    assert bpy.ops.contact_edit.retarget_preset_apply(name="same hand") == {"FINISHED"}
    assert s.chart_scales == "AUTO" and atlas.scales == "auto"
    after = ([(c.source_patch, c.target_patch, c.radial_scale, c.anchor, c.radius) for c in s.charts],
             [(m.source_patch, m.target_patch, m.mode) for m in s.markers])
    assert after[0] == [(a, b_, pytest.approx(r), an, pytest.approx(rd)) for a, b_, r, an, rd in before[0]]
    assert after[1] == before[1]
    assert "tip index" in hand.vertex_groups
    again = ann.atlas_from_settings(bpy.context, s)
    assert again.scales == "auto" and np.array_equal(again.lambdas, atlas.lambdas)
    t1 = again.transfer(f, b)
    assert np.array_equal(t0.kept, t1.kept)
    assert np.abs(t0.bary[t0.kept] - t1.bary[t1.kept]).max() < 1e-9
    with pytest.raises(RuntimeError, match="No retargeting preset"):
        bpy.ops.contact_edit.retarget_preset_apply(name="nope")
    import json
    (path,) = tmp_path.glob("*.json")
    good = path.read_text()
    for key, bad in (("anchor", "MIDDLE"), ("radius", "far")):
        data = json.loads(good)
        data["charts"][1][key] = bad
        path.write_text(json.dumps(data))
        with pytest.raises(RuntimeError, match=f"chart's {key}"):
            bpy.ops.contact_edit.retarget_preset_apply(name="same hand")
        assert [(c.anchor, c.radius) for c in s.charts] == [(a[3], pytest.approx(a[4])) for a in before[0]]


def test_annotate_operator_pairs_a_four_finger_target(scene):
    """Annotate from Bones on the variant (no little finger): every source
    chart is listed, the little finger's with an empty target (dropped)."""
    s = _settings(scene, scene.objects["variant_rig"], scene.objects["variant_hand"], dense=False)
    assert bpy.ops.contact_edit.retarget_annotate(armature=scene.objects["variant_rig"],
                                                  skin=scene.objects["variant_hand"]) == {"FINISHED"}
    charts = {c.source_patch: c.target_patch for c in s.charts}
    assert charts["little axis"] == "" and charts["index axis"] == "index axis" and charts["palm axis"]
    assert {m.source_patch for m in s.markers} >= {"tip thumb", "tip index", "knuckle ring"}
    assert not any(m.source_patch.endswith("little") for m in s.markers)
    with pytest.raises(RuntimeError, match="No object named"):
        bpy.ops.contact_edit.retarget_annotate(armature="nope")


def test_annotations_and_baked_action_survive_save_and_reload(scene, tmp_path):
    """Last in this file: it reopens the scene from disk."""
    s = _settings(scene, scene.objects["same_rig"], scene.objects["same_hand"], dense=False)
    charts = [(c.source_patch, c.target_patch) for c in s.charts]
    markers = [(m.source_patch, m.target_patch) for m in s.markers]
    arm_name = s.target_rig.name
    keys = sum(len(fc.keyframe_points) for fc in _fcurves(s.target_rig))
    assert keys > 0                                   # baked by the step test above
    path = tmp_path / "retarget.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    s = bpy.context.scene.contact_edit_retarget
    assert [(c.source_patch, c.target_patch) for c in s.charts] == charts
    assert [(m.source_patch, m.target_patch) for m in s.markers] == markers
    assert s.target_rig is not None and s.target_rig.name == arm_name
    assert sum(len(fc.keyframe_points) for fc in _fcurves(s.target_rig)) == keys
    assert state.session(bpy.context).done == set()    # the in-memory steps are dropped on load
    ann.atlas_from_settings(bpy.context, s)           # the annotations still read


def _fcurves(arm):
    from contact_edit_ext.operators.retarget.fcurves import fcurve_of  # noqa: F401  (either API)
    act = arm.animation_data.action if arm.animation_data else None
    if act is None:
        return []
    if hasattr(act, "fcurves") and len(getattr(act, "fcurves", [])):
        return list(act.fcurves)
    out = []
    for layer in act.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                out += list(bag.fcurves)
    return out
