# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the hand-design study (thesis 8.1, issue 14) on a 2 x 2 subset.

The reference (default) hand and the four-finger candidate against the box
(a power wrap: the little finger's pads are part of its contact map) and
the lemon (a four-fingertip precision grip: no little finger in it),
through ``contact_edit.design_study`` in EXEC: the table's shape, the
numbers (bounds measured with margin), the missing finger scoring worse
exactly where the task needs it, and bad input refused with the scene
unchanged."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

pytestmark = pytest.mark.usefixtures("registered")
TASKS = ("CE_Box", "CE_Lemon")


@pytest.fixture(scope="module")
def study(registered, tmp_path_factory):
    from assets import design_objects
    bpy.ops.wm.read_homefile(use_empty=True)
    pairs = design_objects.build_study(bpy, ["four_finger"], TASKS)
    path = tmp_path_factory.mktemp("design") / "study.json"
    r = bpy.ops.contact_edit.design_study(candidates=design_objects.CANDIDATE_COLLECTION, report_path=str(path))
    assert r == {"FINISHED"}
    return pairs, json.loads(path.read_text())


def _cells(rep):
    return {(c["candidate"], c["task"]): c for c in rep["cells"]}


def _state():
    """What the study must not change: every armature's pose channels, the
    stored patches per object and the scene's keys."""
    poses = {ob.name: [tuple(pb.rotation_euler) + tuple(pb.location) for pb in ob.pose.bones]
             for ob in bpy.data.objects if ob.type == "ARMATURE"}
    patches = {ob.name: len(ob.contact_edit.patches) for ob in bpy.data.objects}
    return poses, patches, sorted(bpy.context.scene.keys()), len(bpy.data.objects)


def test_table_shape(study):
    pairs, rep = study
    assert rep["kind"] == "design_study" and rep["candidates"] == ["CE_HandRig", "four_finger"]
    assert rep["tasks"] == list(TASKS) and len(rep["cells"]) == 4
    cells = _cells(rep)
    for (c, t), cell in cells.items():
        assert cell["points"] == pairs[t]
        assert cell["status"] == "converged"
        assert len(cell["theta"]) > 20 and np.isfinite(cell["theta"]).all()
        assert cell["phases"] == 9 and len(cell["hold_verdicts"]) == 9
    stored = json.loads(bpy.context.scene["contact_edit_design_study"])
    assert stored["cells"] == rep["cells"]
    # the poses are left as they were (rest)
    for ob in bpy.data.objects:
        if ob.type == "ARMATURE":
            assert all(np.allclose(tuple(pb.rotation_euler), 0.0) for pb in ob.pose.bones)


def test_reference_grasps(study):
    """The default hand on its own tasks (measured: box 3.17 mm mean pair
    distance, 89 % covered, FC 0.27, held 9/9; lemon 2.56 mm, 99 %, FC 0.16, held)."""
    _, rep = study
    cells = _cells(rep)
    box, lemon = cells[("CE_HandRig", "CE_Box")], cells[("CE_HandRig", "CE_Lemon")]
    assert box["kept"] == box["points"] and lemon["kept"] == lemon["points"]   # nothing to transfer
    assert box["pair_mean_m"] < 0.004 and box["coverage"] > 0.85 and box["coverage_mean_m"] < 0.003
    assert lemon["pair_mean_m"] < 0.0032 and lemon["coverage"] > 0.95
    assert box["ferrari_canny"] > 0.2 and lemon["ferrari_canny"] > 0.1
    assert box["held"] and lemon["held"]
    assert box["depth_m"] < 0.015 and lemon["depth_m"] < 0.01


def test_missing_finger_scores_worse_where_the_task_needs_it(study):
    """The four-finger candidate loses the little finger's pads (tip + middle:
    210 points, an empty chart) on the box and covers its contact map worse
    (measured 0.77 vs 0.89); the lemon's grip has no little finger, so it
    covers it as well as the reference (measured equal)."""
    _, rep = study
    cells = _cells(rep)
    ref, four = cells[("CE_HandRig", "CE_Box")], cells[("four_finger", "CE_Box")]
    assert four["dropped"].get("empty chart", 0) == 210
    assert four["kept"] <= four["points"] - 210
    assert four["coverage"] < ref["coverage"] - 0.07
    assert four["coverage_mean_m"] > ref["coverage_mean_m"] + 0.001
    lref, lfour = cells[("CE_HandRig", "CE_Lemon")], cells[("four_finger", "CE_Lemon")]
    assert lfour["kept"] == lfour["points"] and not lfour["dropped"]
    assert abs(lfour["coverage"] - lref["coverage"]) < 0.02
    assert abs(lfour["pair_mean_m"] - lref["pair_mean_m"]) < 0.0005


@pytest.fixture(scope="module")
def values(study):
    """(reference, four_finger, box task) read from the scene."""
    from contact_edit_ext.operators.design.reading import candidate_of, task_of
    ref = candidate_of(bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"])
    four = candidate_of(bpy.data.objects["four_finger"], bpy.data.objects["four_finger skin"])
    return ref, four, task_of(bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Box"])


def test_transfer_keeps_points_on_their_finger(values):
    """The atlas carries each reference point onto the candidate's same
    finger: the transferred index-tip points are skinned mostly by the
    candidate's index bones."""
    from contact_edit_ext.solvers.design import transfer_tasks
    ref, four, task = values
    moved = transfer_tasks(ref, four, [task], 0.03)["CE_Box"]
    sel = (task.patch == "index tip") & moved.kept
    assert sel.sum() > 100
    dom = four.rig.dominant_bone()
    verts = four.rig.faces[moved.faces[sel], np.argmax(moved.bary[sel], axis=1)]
    bones = np.array(four.rig.names)[dom[verts]]
    assert np.mean([b.startswith("index") for b in bones]) > 0.9


def test_progress_and_stop(values):
    """iter_study announces each transfer and cell, and a stop request ends
    it before the next cell."""
    from contact_edit_ext.contact_edit.errors import ContactEditError
    from contact_edit_ext.solvers.design import StudySettings, iter_study
    ref, four, task = values
    calls = []

    def stop():
        calls.append(1)
        return len(calls) > 1
    from dataclasses import replace
    with pytest.raises(ContactEditError, match="distinct names"):
        next(iter_study(ref, [four], [task, task]))
    gen = iter_study(ref, [four], [task, replace(task, name="box 2")], StudySettings(hold=False), stop=stop)
    assert next(gen) == ("four_finger: transfer", 0, 3)
    assert next(gen) == ("four_finger x CE_Box", 1, 3)
    with pytest.raises(ContactEditError, match="cancelled"):
        next(gen)


def _modal_op(**props):
    """The design study operator's window path (JobOperator.modal) driven
    with fake timer / Esc events (no window in the bpy module)."""
    from job_driver import windowless_job
    from contact_edit_ext.operators.design.ops import CONTACT_EDIT_OT_design_study as OT
    return windowless_job(OT, "design_study", props, extra=("_inputs",))


def test_window_job_shows_progress_and_esc_cancels(study):
    from types import SimpleNamespace as NS
    from contact_edit_ext.operators.design.ops import RESULT_KEY
    before, result = _state(), bpy.context.scene[RESULT_KEY]
    op, ctx, progress = _modal_op(candidates="Design Candidates", hold_test=False)
    op._start(ctx)
    while progress["done"] < 2:
        assert op.modal(ctx, NS(type="TIMER", value="NOTHING")) == {"RUNNING_MODAL"}
    assert progress["total"] == 6 and 0 < progress["fraction"] < 1
    labels = [x for x in progress["labels"] if x != "starting"]       # shown only while the first step runs
    assert labels[:3] == ["reading", "CE_HandRig: transfer", "CE_HandRig x CE_Box"]
    assert op.modal(ctx, NS(type="ESC", value="PRESS")) == {"CANCELLED"}
    assert progress["result"] == "CANCELLED" and not progress["running"]
    assert "cancelled" in op.reports[-1][1]
    assert _state() == before and bpy.context.scene[RESULT_KEY] == result


def test_bad_input_leaves_the_scene_unchanged(study):
    before = _state()
    empty = bpy.data.collections.new("Empty Candidates")
    bpy.context.scene.collection.children.link(empty)
    with pytest.raises(RuntimeError, match="holds no armature"):
        bpy.ops.contact_edit.design_study(candidates=empty.name)
    arm = bpy.data.objects.new("no_skin", bpy.data.armatures.new("no_skin"))
    empty.objects.link(arm)
    with pytest.raises(RuntimeError, match="no_skin has no skin"):
        bpy.ops.contact_edit.design_study(candidates=empty.name)
    with pytest.raises(RuntimeError, match="No collection named"):
        bpy.ops.contact_edit.design_study(candidates="nothing here")
    with pytest.raises(RuntimeError, match="no contact map"):
        bpy.ops.contact_edit.design_study(objects="CE_Box, four_finger skin", hold_test=False)
    with pytest.raises(RuntimeError, match="reference rig"):
        bpy.ops.contact_edit.design_study(reference_rig="missing")
    bpy.data.objects.remove(arm)
    bpy.data.collections.remove(empty)
    assert _state() == before


def test_study_values_refuse_bad_input():
    from contact_edit_ext.contact_edit.errors import ContactEditError
    from contact_edit_ext.solvers.design import Task, run_study
    z = np.zeros((0, 3))
    with pytest.raises(ContactEditError, match="no contact pairs"):
        Task("bowl", None, np.zeros(0, np.int64), z, z, z, np.zeros(0), np.zeros(0, object))
    with pytest.raises(ContactEditError, match="at least one hand candidate"):
        run_study(None, [], [])


def test_task_objects_are_closed():
    from assets import design_objects
    for name, make in design_objects.TASKS.items():
        for part in make():
            assert part.is_watertight and part.volume > 0, name


def test_contact_maps_survive_save_and_reload(study, tmp_path):
    """The maps live in the .blend as paired patches: a reloaded file gives
    the same task (object points to float32 storage precision)."""
    from contact_edit_ext.operators.design.reading import task_of
    before = task_of(bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Box"])
    path = tmp_path / "design.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    after = task_of(bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Box"])
    assert np.array_equal(before.hand_faces, after.hand_faces)
    assert np.abs(before.xyz - after.xyz).max() < 1e-6
    assert list(before.patch) == list(after.patch)
