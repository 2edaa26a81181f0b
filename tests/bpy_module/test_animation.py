# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): animated contacts (issue 14, thesis 5.4.4) on the default scene
with the default pairs on the mug: keyed channels evaluated by the AE
model's own operations, save/reload, F-curve remapping on delete/reorder,
the frame-range solve through EXEC (every frame keyed, the prior of frame f
is the solution of f-1, released patches, keyed-frames mode) and its bad
input."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from contact_edit_ext.contact_edit import keyframes            # noqa: E402
from contact_edit_ext.operators import bridge                   # noqa: E402
from contact_edit_ext.operators.animation import channels, remap, solve_range  # noqa: E402
from contact_edit_ext.operators.store import patches            # noqa: E402

pytestmark = pytest.mark.usefixtures("registered")
NAMES = ("palm", "thumb tip", "index tip", "middle tip", "ring tip")


@pytest.fixture(scope="module")
def scene_file(registered, tmp_path_factory):
    """The default scene with the five default pairs stored, saved once."""
    from assets.contacts import default_mug_pairs
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location, names=NAMES)
    patches.store_pairs(hand, mug, pairs)
    path = str(tmp_path_factory.mktemp("anim") / "pairs.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    return path


def fresh(path):
    bpy.ops.wm.open_mainfile(filepath=path)
    return bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]


def item_named(obj, name):
    return next(it for it in obj.contact_edit.patches if it.name == name)


def key(item, prop, frames_values, interpolation="LINEAR"):
    for f, v in frames_values:
        setattr(item, prop, v)
        item.keyframe_insert(prop, frame=f)
    path = item.path_from_id(prop)
    for fc in remap.object_fcurves(item.id_data):
        if fc.data_path == path:
            for k in fc.keyframe_points:
                k.interpolation = interpolation


def test_a_keyed_rotation_is_the_models_rotate_at_every_frame(scene_file):
    _, hand, _ = fresh(scene_file)
    item = item_named(hand, "index tip")
    a = 0.5
    key(item, "anim_rotation", [(1, 0.0), (17, a)])
    base = patches.read(hand, item)
    for f in range(1, 18):
        bpy.context.scene.frame_set(f)
        t = (f - 1) / 16                         # a t is exact in float32: the channel holds it exactly
        assert item.anim_rotation == a * t
        ev = channels.evaluated(hand, item)
        want = base.copy().rotate(a * t).reconstruct() if f > 1 else base.reconstruct()
        assert np.array_equal(ev.faces, want[0]) and np.array_equal(ev.bary, want[1]), f
    assert patches.read(hand, item).axis.to_dict() == base.axis.to_dict()      # the stored base never changes
    # what the overlay draws at this frame: the evaluated state (the frame-change handler's table)
    channels.refresh_drawn(bpy.context.scene)
    f, b, af, ab = channels.drawn(hand, item)
    assert np.array_equal(f, ev.faces) and np.array_equal(b, ev.bary) and len(af) == base.axis.count
    assert channels.drawn(hand, item_named(hand, "palm")) is None                # not animated: stored points
    # and the overlay's geometry (no GPU needed) is that state in world space, not the stored base
    from contact_edit_ext.operators.bridge.surfaces import PosedSurface
    from contact_edit_ext.operators.ui import overlay
    S = PosedSurface(hand)
    geo = [g for g in overlay.overlay_geometry(bpy.context) if g[0] == "points"]
    world, stored = S.world(ev.faces, ev.bary), S.world(*patches.surface_points(hand, item))
    hits = [g for g in geo if g[1].shape == world.shape and np.allclose(g[1], world, atol=1e-9)]
    assert len(hits) == 1 and not np.allclose(world, stored, atol=1e-4)


def test_keyed_offset_and_bend_are_the_models_translate_and_bend(scene_file):
    _, hand, mug = fresh(scene_file)
    item = item_named(mug, "palm")
    base = patches.read(mug, item)
    assert base.axis.count >= 3
    key(item, "anim_offset", [(1, (0.0, 0.0)), (9, (0.008, -0.004))])
    key(item, "anim_bend", [(1, (0.0,) * 32), (9, (0.25,) + (0.0,) * 31)])
    bpy.context.scene.frame_set(5)                # t = 1/2
    off, bend = tuple(item.anim_offset), item.anim_bend[0]
    assert off == pytest.approx((0.004, -0.002), abs=1e-9) and bend == pytest.approx(0.125, abs=1e-9)
    ev = channels.evaluated(mug, item)
    f, b = keyframes.offset_point(base, off)
    want = base.copy().translate(f, b).bend(1, bend).reconstruct()
    assert np.array_equal(ev.faces, want[0]) and np.array_equal(ev.bary, want[1])
    # the start point moved by the offset's length over the surface (the mug is smooth there)
    s0 = base.mesh.positions(*base.axis_points())[0]
    s1 = ev.patch.mesh.positions(*ev.patch.axis_points())[0]
    assert np.linalg.norm(s1 - s0) == pytest.approx(np.hypot(*off), rel=0.05)
    # a bend at an axis point the patch does not have is refused with the patch's name
    bad = keyframes.PatchChannels(bend=(0.0,) * (base.axis.count - 2) + (0.1,))
    with pytest.raises(Exception, match="bend"):
        channels.evaluated(mug, item, bad)


def test_keys_survive_save_and_reload_and_play_back_identically(scene_file, tmp_path):
    _, hand, mug = fresh(scene_file)
    it = item_named(mug, "index tip")
    key(it, "anim_offset", [(1, (0.0, 0.0)), (9, (0.006, 0.002))], "BEZIER")
    key(it, "anim_rotation", [(1, 0.0), (9, -0.3)], "BEZIER")
    key(item_named(hand, "thumb tip"), "anim_radial_scale", [(1, 1.0), (9, 0.7)], "BEZIER")
    frames = (1, 3, 6, 9)

    def play():
        out = []
        for f in frames:
            bpy.context.scene.frame_set(f)
            for ob in (hand, mug):
                for item in ob.contact_edit.patches:
                    ev = channels.evaluated(ob, item)
                    out.append((ev.faces.copy(), ev.bary.copy()))
        return out

    before = play()
    path = str(tmp_path / "keyed.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    assert channels.animated_indices(mug) == {patches.find(mug, item_named(mug, "index tip").uid)[0]}
    after = play()
    assert len(before) == len(after) == len(frames) * 10
    for (f0, b0), (f1, b1) in zip(before, after):
        assert np.array_equal(f0, f1) and np.array_equal(b0, b1)
    assert not np.array_equal(before[2 * 10 + 7][1], before[7][1])       # it did move (mug index tip, frame 6)


def _paths(obj):
    return sorted(fc.data_path for fc in remap.object_fcurves(obj))


def test_deleting_and_reordering_patches_remaps_their_keys(scene_file):
    _, hand, _ = fresh(scene_file)
    data = hand.contact_edit
    p0, p1, p2 = data.patches[0], data.patches[1], data.patches[2]
    uid1, uid2 = p1.uid, p2.uid
    key(p0, "anim_rotation", [(1, 0.0), (5, 0.2)])
    key(p1, "anim_rotation", [(1, 0.0), (5, 0.4)])
    key(p2, "anim_weight", [(1, 1.0), (5, 0.5)])
    patches.remove(hand, 0)                       # patch 0's keys go, 1 -> 0, 2 -> 1
    assert _paths(hand) == ["contact_edit.patches[0].anim_rotation", "contact_edit.patches[1].anim_weight"]
    bpy.context.scene.frame_set(5)
    assert data.patches[0].uid == uid1 and data.patches[0].anim_rotation == pytest.approx(0.4)
    assert data.patches[1].uid == uid2 and data.patches[1].anim_weight == pytest.approx(0.5)
    # reordering: slot j gets old patch order[j]
    n = len(data.patches)
    order = [1, 0] + list(range(2, n))
    data.patches.move(1, 0)
    remap.reorder(hand, order)
    bpy.context.scene.frame_set(3)
    bpy.context.scene.frame_set(5)
    assert data.patches[0].uid == uid2 and data.patches[0].anim_weight == pytest.approx(0.5)
    assert data.patches[1].uid == uid1 and data.patches[1].anim_rotation == pytest.approx(0.4)
    assert _paths(hand) == ["contact_edit.patches[0].anim_weight", "contact_edit.patches[1].anim_rotation"]


def _keyed_mug(mug, end=60):
    it = item_named(mug, "index tip")
    key(it, "anim_offset", [(1, (0.0, 0.0)), (end, (0.01, 0.0))])
    key(it, "anim_rotation", [(1, 0.0), (end, 0.3)])
    return it


def _rig_key_frames(arm):
    fcs = remap.object_fcurves(arm)
    out = []
    for fc in fcs:
        co = np.empty(2 * len(fc.keyframe_points), np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out.append(tuple(co[0::2].astype(int)))
    return fcs, out


def test_a_60_frame_solve_keys_every_frame_from_the_previous_solution(scene_file, tmp_path):
    arm, hand, mug = fresh(scene_file)
    _keyed_mug(mug)
    path = str(tmp_path / "range.json")
    r = bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand", frame_start=1, frame_end=60,
                                               prior="REST", report_path=path)
    assert r == {"FINISHED"}
    rep = json.load(open(path))
    rows = rep["per_frame"]
    assert [row["frame"] for row in rows] == list(range(1, 61)) and rep["solved_frames"] == 60
    assert rows[0]["prior"] == "rest" and rows[0]["prior_frame"] is None and rows[0]["iterations"] > 20
    for prev, row in zip(rows, rows[1:]):
        assert row["prior_frame"] == prev["frame"] and row["prior"] == f"frame {prev['frame']}"
        assert row["method"] == "LM" and row["iterations"] <= 3 and row["warm"]
        assert row["contact_distance"]["mean"] < 0.004 and row["contact_distance"]["max"] < 0.02
        assert 0.0 <= row["joint_jump"] < 0.1
        jump = np.abs(np.array(row["theta"]) - np.array(prev["theta"]))[6:].max()   # rotations after the root
        assert jump <= row["joint_jump"] + 1e-12
    assert rep["max_joint_jump"] == max(row["joint_jump"] for row in rows)
    fcs, frames = _rig_key_frames(arm)
    assert len(fcs) >= 26 and all(f == tuple(range(1, 61)) for f in frames)
    assert bpy.context.scene.frame_current == 1                               # put back
    # the keyed pose at frame 30 is the solve of frame 30 from frame 29's solution
    rig = bridge.rig_from_blender(arm, hand)
    bpy.context.scene.frame_set(30)
    assert np.abs(bridge.get_pose(arm, rig) - rows[29]["theta"]).max() < 1e-5     # float32 keys
    target, links = solve_range.links_of(hand)
    from contact_edit_ext.operators.grasp.solve import SOLVER_FIELDS
    s = bpy.context.scene.contact_edit_grasp
    opt = {k: getattr(s, k) for k in SOLVER_FIELDS}
    plan = solve_range.RangePlan(arm, hand, target, rig, links, [30], opt, None, True, "EVERY_FRAME")
    contacts = solve_range.frame_contacts(plan)
    again = solve_range.solve_frame(plan, contacts, np.array(rows[28]["theta"]), iterations=rep["warm_iterations"])
    assert np.abs(again.theta - rows[29]["theta"]).max() < 1e-9
    other = solve_range.solve_frame(plan, contacts, rig.rest_theta, iterations=rep["warm_iterations"])
    assert np.abs(other.theta - rows[29]["theta"]).max() > 1e-2             # the prior matters
    # the contacts moved with the keys: the mug index tip targets travel ~10 mm over the range
    assert rows[-1]["contact_distance"]["mean"] != rows[0]["contact_distance"]["mean"]


def test_a_released_patch_drops_its_pairs_and_keyed_frames_mode(scene_file, tmp_path):
    arm, hand, mug = fresh(scene_file)
    it = _keyed_mug(mug, end=8)
    thumb = item_named(hand, "thumb tip")
    key(thumb, "anim_weight", [(1, 1.0), (4, 0.0), (6, 1.0)], "CONSTANT")
    path = str(tmp_path / "released.json")
    assert bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand", frame_start=1, frame_end=7,
                                                  prior="REST", report_path=path) == {"FINISHED"}
    rows = json.load(open(path))["per_frame"]
    n_thumb = int((patches.pair_indices(thumb) >= 0).sum())
    full = rows[0]["pairs"]
    for row in rows:
        off = row["frame"] in (4, 5)
        assert ("thumb tip" in row["released"]) == off and ("thumb tip" in row["active"]) != off
        assert row["pairs"] == (full - n_thumb if off else full)
    # keyed frames only: the frames with a contact key (1, 4, 6, 8) and the range ends
    path = str(tmp_path / "keyed.json")
    assert bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand", frame_start=1, frame_end=8,
                                                  mode="KEYED_FRAMES", report_path=path) == {"FINISHED"}
    rep = json.load(open(path))
    assert rep["frames"] == [1, 4, 6, 8]
    _, frames = _rig_key_frames(arm)
    assert all(set((1, 4, 6, 8)) <= set(f) for f in frames)
    assert it.name == "index tip"


def _state(arm):
    ad = arm.animation_data
    action = ad.action if ad is not None else None
    keys = sorted((fc.data_path, fc.array_index, tuple(tuple(k.co) for k in fc.keyframe_points))
                  for fc in remap.object_fcurves(arm)) if action is not None else []
    return (action.name if action else None, keys, [tuple(pb.rotation_euler) for pb in arm.pose.bones],
            bpy.context.scene.frame_current, len(bpy.data.actions))


def test_bad_input_is_refused_and_the_scene_is_unchanged(scene_file, tmp_path):
    arm, hand, mug = fresh(scene_file)
    # nothing animated yet
    before = _state(arm)
    with pytest.raises(RuntimeError, match="is animated"):
        bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand", frame_start=1, frame_end=3)
    assert _state(arm) == before
    _keyed_mug(mug, end=3)
    before = _state(arm)
    with pytest.raises(RuntimeError, match="ends"):
        bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand", frame_start=5, frame_end=2)
    with pytest.raises(RuntimeError, match="No object named"):
        bpy.ops.contact_edit.solve_frame_range(armature="NoSuchRig", hand="CE_Hand", frame_start=1, frame_end=3)
    assert _state(arm) == before
    # a rig with keys already: a report that cannot be written after the solve puts every key back
    arm.pose.bones["index.01"].rotation_euler = (0.3, 0.0, 0.0)
    arm.pose.bones["index.01"].keyframe_insert("rotation_euler", frame=2)
    before = _state(arm)
    bad = tmp_path / "a_dir"
    bad.mkdir()
    with pytest.raises(RuntimeError, match="Cannot write the report"):
        bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand", frame_start=1, frame_end=3,
                                               report_path=str(bad))
    assert _state(arm) == before


def _modal_range_op(**props):
    """A stand-in for the Solve Frame Range operator running the real
    operator's job methods (operators/retarget/job.py) on timer events, and
    a context with a window manager but no window."""
    from job_driver import windowless_job
    from contact_edit_ext.operators.animation.ops import CONTACTEDIT_OT_solve_frame_range as OT
    return windowless_job(OT, "solve_frame_range", props, extra=())


def test_the_window_job_shows_progress_and_esc_puts_the_rig_back(scene_file):
    from types import SimpleNamespace as NS
    arm, hand, mug = fresh(scene_file)
    _keyed_mug(mug, end=20)
    bpy.context.scene.frame_set(7)
    before = _state(arm)
    op, ctx, progress = _modal_range_op(armature="CE_HandRig", hand="CE_Hand", frame_start=1, frame_end=20,
                                        prior="REST")
    op._start(ctx)
    while progress["done"] < 3:
        assert op.modal(ctx, NS(type="TIMER", value="NOTHING")) == {"RUNNING_MODAL"}
    assert progress["label"].startswith("frame ") and progress["total"] == 20 and 0 < progress["fraction"] < 1
    assert arm.animation_data is not None and arm.animation_data.action is not None     # keys were written
    assert op.modal(ctx, NS(type="ESC", value="PRESS")) == {"CANCELLED"}
    assert progress["result"] == "CANCELLED" and not progress["running"]
    assert _state(arm) == before                  # no action, the pose and the frame as they were
    assert "cancelled" in op.reports[-1][1]


def test_undo_puts_the_keys_back_and_playback_follows(scene_file):
    _, hand, _ = fresh(scene_file)
    bpy.ops.ed.undo_push(message="opened")
    key(item_named(hand, "index tip"), "anim_rotation", [(1, 0.0), (9, 0.4)])
    bpy.ops.ed.undo_push(message="two keys")

    def play():
        h = bpy.data.objects["CE_Hand"]
        it = item_named(h, "index tip")
        out = []
        for f in (3, 5, 7):
            bpy.context.scene.frame_set(f)
            out.append((it.anim_rotation, channels.evaluated(h, it).bary.copy()))
        return out

    two = play()
    key(item_named(bpy.data.objects["CE_Hand"], "index tip"), "anim_rotation", [(5, -0.3)])
    bpy.ops.ed.undo_push(message="three keys")
    assert play()[1][0] == pytest.approx(-0.3)
    assert bpy.ops.ed.undo() == {"FINISHED"}
    again = play()
    for (r0, b0), (r1, b1) in zip(two, again):
        assert r0 == r1 and np.array_equal(b0, b1)
