# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): retargeting onto hands that differ from the source (thesis 6.3):
the four-finger proportion variant (CE_Variant) and the 16-DOF rigid robot
hand through its manifold wrapper (CE_Robot_wrapper), each through
``retarget_run`` EXEC with a JSON report, and the two baselines (fingertip
IK, DexPilot key vectors) on the same data with our root and our smoothing.

The scene is the generated test motion (assets/retarget_scene.py) at 48
frames and 30 fps (1.6 s: at 120 fps, 48 frames would make the generating
motion itself exceed the 500 deg/s acceleration threshold).  Annotations
are drawn from the bones on both hands (an axis per finger and the palm,
tip and knuckle markers) and paired by name; the source's little finger has
no partner on either target (its contacts are dropped).

The variant runs with the automatic chart scales (the panel's Chart Scales
= Automatic: ``annotate.auto_scales``), the robot with lambda = 1 (Explicit,
the default).  The numbers asserted are the measured ones with a
margin (see docs/retargeting.md for the table); the issue's targets that are
not met are stated there, with the reason.
"""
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
from contact_edit_ext.solvers.retarget import baselines, metrics, pipeline, refine  # noqa: E402

N_FRAMES, N_CONTROL, FPS = 48, 18, 30.0
MEASURE_EVERY, ROUNDS = 4, 1
MAX_PAIRS = 150                  # source contact pairs kept per frame (the default is 300)
TIPS = ["tip thumb", "tip index", "tip middle", "tip ring"]     # thumb first (DexPilot)
PALM = "knuckle middle"


@pytest.fixture(scope="module")
def scene(registered, tmp_path_factory):
    from assets import retarget_scene
    sc = retarget_scene.build(tmp_path_factory.mktemp("retarget_targets"), n_frames=N_FRAMES,
                              n_control=N_CONTROL, fps=FPS, save=False)
    ob = bpy.data.objects
    hand, arm, src = ob[sc.objects["same_hand"]], ob[sc.objects["same_rig"]], ob[sc.objects["source"]]
    fingers = ann.annotate_from_bones(hand, arm)
    ann.copy_by_topology(hand, src, groups=[f"{k} {f}" for f in fingers for k in ("tip", "knuckle")])
    for role in ("variant", "robot"):
        ann.annotate_from_bones(ob[sc.objects[f"{role}_hand"]], ob[sc.objects[f"{role}_rig"]])
    return sc


def _retarget(sc, role, tmp_path, chart_scales="EXPLICIT", chart_radius=0.02, anchor="BASE"):
    """``retarget_run`` EXEC onto the ``role`` target with these Chart Scales
    and Chart Radius (operator properties) and the finger charts' Anchor."""
    ob = bpy.data.objects
    s = bpy.context.scene.contact_edit_retarget
    s.source, s.object, s.table = ob[sc.objects["source"]], ob[sc.objects["object"]], ob[sc.objects["table"]]
    s.target_rig, s.target_hand = ob[sc.objects[f"{role}_rig"]], ob[sc.objects[f"{role}_hand"]]
    pair_by_name(s)
    assert [c.target_patch for c in s.charts if c.source_patch == "little axis"] == [""]
    for c in s.charts:
        c.anchor = "BASE" if c.source_patch == "palm axis" else anchor
    path = tmp_path / f"{role}.json"
    r = bpy.ops.contact_edit.retarget_run(n_control=N_CONTROL, measure_every=MEASURE_EVERY, rounds=ROUNDS,
                                          max_pairs=MAX_PAIRS, chart_scales=chart_scales, chart_radius=chart_radius,
                                          report_path=str(path))
    assert r == {"FINISHED"}
    return json.loads(path.read_text()), state.session(bpy.context)


def _rows(sess, names):
    got = list(sess.markers.names)
    return [got.index(n) for n in names]


def _measure(sess, theta):
    prob, seq = sess.problem, sess.seq
    viol = (refine.acceleration(theta, prob.fps, sess.result.kinds) > 500.0).sum(axis=1)
    return metrics.retarget_metrics(sess.rig, theta, prob, seq, violations=viol, every=MEASURE_EVERY,
                                    self_intersection=False).summary


def _check_ours(rep, sess, limits):
    m = rep["metrics"]
    print(json.dumps({k: m[k] for k in ("contact", "object", "table", "self", "violations", "marker")}))
    assert m["contact_frames"] >= 0.65 * N_FRAMES                  # the hand touches only from the reach on
    assert m["contact"]["mean"] < limits["contact"]                 # metres, paired point distance
    assert m["contact"]["normal_alignment"] > limits["alignment"]
    assert m["object"]["mean_percent"] < limits["object"]
    assert m["table"]["max_percent"] < 0.05
    assert m["violations"]["sum"] == 0                              # none left on the baked curves
    t = rep["transfer"]
    assert t["kept"] + t["radius"] + t["empty chart"] + t["missed"] + t["boundary"] == t["source"]
    assert t["empty chart"] > 0 and t["per_chart"]["little axis"]["kept"] == 0
    # the baked action reproduces the spline (keys at the knots)
    assert rep["bake"]["keys"] > 0
    # the fitted curve was corrected onto the contacts (refine.correct), its objective decreasing
    c = rep["fit"]["correction"]
    assert c["loss"] == "l1" and 1 <= c["iterations"] <= 5 and c["objective"][-1] < c["objective"][0]


def _baselines(sess, rep):
    """Fingertip IK and DexPilot from our fitted root, with our refinement
    and spline fit; their contact error on OUR transferred contacts."""
    prob, res = sess.problem, sess.result
    ours = res.spline.evaluate(np.arange(len(res.frames)))
    lo, hi = pipeline.fit_bounds(sess.rig)
    tips = _rows(sess, TIPS)
    out = {}
    for name, B in (("fingertip", baselines.fingertip_from_markers(prob, tips)),
                    ("dexpilot", baselines.dexpilot_from_markers(prob, tips, _rows(sess, [PALM])[0]))):
        fit, _, _ = baselines.smoothed(B, ours, N_CONTROL, lo, hi, rounds=ROUNDS)
        assert np.abs(fit[:, prob.root_dofs] - ours[:, prob.root_dofs]).max() < 1e-6   # the same root
        out[name] = _measure(sess, fit)
    out["ours"] = _measure(sess, ours)
    print({k: round(v["contact"]["mean"] * 1e3, 2) for k, v in out.items()})
    return out


def test_variant_through_retarget_run_and_the_baselines(scene, tmp_path):
    """The variant with the automatic chart scales (the panel's Chart
    Scales = Automatic: ``annotate.auto_scales``; the default stays
    Explicit, lambda = 1, see docs/retargeting.md)."""
    rep, sess = _retarget(scene, "variant", tmp_path, chart_scales="AUTO")
    assert rep["transfer"]["scales"] == "auto"
    per = rep["transfer"]["per_chart"]
    for f in ("thumb", "index", "middle", "ring"):        # fingers 1.2x longer, thicker: isometric
        assert per[f"{f} axis"]["axis_scale"] == pytest.approx(1 / 1.2, abs=0.01)
        assert per[f"{f} axis"]["radial_scale"] == 1.0
    # the baked (corrected) curve of retarget_run, L1 contacts: measured 2.41 mm (2.84 uncorrected, 3.15 with
    # the L2 loss), alignment 0.86, hand-object 0.36 % mean
    _check_ours(rep, sess, {"contact": 0.0027, "alignment": 0.84, "object": 0.55})
    b = _baselines(sess, rep)
    ours = b["ours"]["contact"]["mean"]
    print("ratios", {k: b[k]["contact"]["mean"] / ours for k in ("fingertip", "dexpilot")})
    for name in ("fingertip", "dexpilot"):
        assert b[name]["contact"]["mean"] > 5.0 * ours, name     # measured 7.1x, 5.8x (the issue asks 3x)
    _tangent_check(sess)
    # the Chart Radius at 14 mm (a quarter of the source fingers' girth, as for the robot below): measured
    # 1.82 mm, 0.22 % (most of the gain is the smaller pair set: 1.95 mm on the same pairs at 2 cm)
    rep, sess = _retarget(scene, "variant", tmp_path, chart_scales="AUTO", chart_radius=0.014)
    _check_ours(rep, sess, {"contact": 0.0020, "alignment": 0.84, "object": 0.35})


def _tangent_check(sess):
    """The ``tangent`` weight lets a transferred contact slide on the object:
    on the hold frame, 0.1 brings the hand nearer along the object normals
    (measured 3.3 -> 1.9 mm surface gap) at the price of the paired distance."""
    from contact_edit_ext.solvers.retarget import pose
    prob, res = sess.problem, sess.result
    f = int(np.argmax(res.contacts.per_frame))
    fc = prob.contacts[f]
    out = {}
    for t in (1.0, 0.1):
        q = prob.variant(weights={**prob.weights, "tangent": t})
        r = pose.solve_frame(q, f, res.theta_root[f], res.theta_root[f])
        P = sess.rig.skin(r.theta, sess.rig.binding(fc.hand_faces, fc.hand_bary))[0]
        d = P - fc.object_xyz
        out[t] = (np.abs((d * fc.object_normals).sum(axis=1)).mean(), np.linalg.norm(d, axis=1).mean())
    print("tangent 1 / 0.1: normal gap, paired distance (mm)", {k: np.round(np.array(v) * 1e3, 2) for k, v in out.items()})
    assert out[0.1][0] < 0.8 * out[1.0][0]
    assert out[0.1][1] > out[1.0][1]


def test_robot_through_retarget_run(scene, tmp_path):
    rep, sess = _retarget(scene, "robot", tmp_path)
    assert sess.rig.n_dofs == 22 and rep["solve"]["dofs"] == 22             # 16 joints + the 6-DOF palm
    # lambda = 1 (automatic scales: 7.3 mm but 7.4 % hand-object, docs/retargeting.md); the baked (corrected)
    # curve: measured 8.18 mm (8.89 uncorrected, 9.25 with the L2 loss), alignment 0.72, hand-object 0.71 % mean
    # (1.01 uncorrected, 1.32 L2; the issue asks <= 1 %)
    _check_ours(rep, sess, {"contact": 0.0090, "alignment": 0.65, "object": 1.0})


def test_robot_annotated_for_fingertips(scene, tmp_path):
    """The robot as an artist annotates a long-fingered hand: the finger
    charts anchored at the Tip (its fingers are 1.5-1.6x the source's: the
    contacts keep their distance from the fingertip, not their fraction of
    the finger) and a Chart Radius of 14 mm (a quarter of the source
    fingers' girth: the contacts farther from every axis are the thenar and
    the palm between the fingers, which a four-finger robot does not
    have).  Measured 2.49 mm (5.07 with the 2 cm radius, 8.18 anchored at
    the base), alignment 0.83, hand-object 0.34 %; the baselines on the same
    contacts 3.2x and 6.6x ours (the issue asks 3x).  The radius keeps 2894
    contacts (3453 at 2 cm); measured on the same 2894 the tip-anchored
    2 cm run is 3.06 mm: most of the radius's gain is the smaller pair set
    (docs/retargeting.md)."""
    rep, sess = _retarget(scene, "robot", tmp_path, chart_radius=0.014, anchor="TIP")
    per = rep["transfer"]["per_chart"]
    assert all(per[f"{f} axis"]["anchor"] == "tip" for f in ("thumb", "index", "middle", "ring"))
    assert per["palm axis"]["anchor"] == "base"
    assert 2700 < rep["transfer"]["kept"] < 3100                      # measured 2894 (3453 at 2 cm)
    _check_ours(rep, sess, {"contact": 0.0028, "alignment": 0.80, "object": 0.6})
    b = _baselines(sess, rep)
    ours = b["ours"]["contact"]["mean"]
    for name in ("fingertip", "dexpilot"):
        assert b[name]["contact"]["mean"] > 3.0 * ours, name     # measured 3.22x, 6.59x


def test_auto_scales_are_one_on_the_generating_hand(scene):
    """The automatic scales between the vertex-animated source (its mesh
    data, in another pose) and the hand that generated it: lambda = 1 on
    every chart (lengths are intrinsic; the girth is taken on the free part
    of each axis, where the pose does not change it: measured 1.000)."""
    from contact_edit_ext.solvers.retarget.atlas import Atlas, Chart
    ob = bpy.data.objects
    s = bpy.context.scene.contact_edit_retarget
    s.source, s.object, s.table = ob[scene.objects["source"]], ob[scene.objects["object"]], ob[scene.objects["table"]]
    s.target_rig, s.target_hand = ob[scene.objects["same_rig"]], ob[scene.objects["same_hand"]]
    pair_by_name(s)
    a = ann.atlas_from_settings(bpy.context, s)
    assert a.scales == "explicit"                                   # the panel's default
    auto = Atlas(a.source_mesh, a.target_mesh, [Chart(c.source_axis, c.target_axis, name=c.name) for c in a.charts],
                 scales="auto")
    np.testing.assert_allclose(auto.lambdas, 1.0, atol=0.003)
    assert len([x for x in auto.auto if x is not None]) == len(a.charts)
