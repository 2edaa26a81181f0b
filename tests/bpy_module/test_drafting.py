# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the three drafting cases of thesis 5.4.4 (Fig. 5.8-5.10,
scripts/drafting.py) on 12 frames each, solved through EXEC: the case
builders run, the solved contact distance per frame and the largest joint
jump stay under bounds measured on these ranges (with margin), the prior of
every frame is the previous frame's solution, the keys play back the solved
poses; the scaled case's object-side targets follow the ball's scale (the
object's world matrix at each frame applied to the rest-mesh points) while
the areas keep their size; in the shelf case the hand carries the box off
the shelf without entering it."""
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import drafting                                                  # noqa: E402
from contact_edit_ext.operators import bridge                   # noqa: E402
from contact_edit_ext.operators.animation import channels, solve_range  # noqa: E402
from contact_edit_ext.operators.store import patches            # noqa: E402

pytestmark = pytest.mark.usefixtures("registered")
N = 12
# measured on 12 frames (mm, rad): ball 5.9 / 13.2 / 0.17, scaled 5.3 / 16.5 / 0.63, shelf 5.9 / 20.5 / 0.86
# (worst per-frame mean distance / worst pair / largest joint jump); bounds with margin
BOUNDS = {"ball": (7.5, 18.0, 0.25), "scaled": (7.0, 21.0, 0.85), "shelf": (8.0, 27.0, 1.1)}


def solved(name, tmp_path):
    case = drafting.build(bpy, name, N)
    rep = drafting.solve(bpy, case, tmp_path / f"{name}.json")
    return case, rep


def check_range(case, rep):
    per = rep["per_frame"]
    assert [r["frame"] for r in per] == list(range(1, N + 1))
    mean_mm, max_mm, jump = BOUNDS[case.name]
    s = drafting.summary(case, rep)
    assert s["frame_mean_mm"]["max"] < mean_mm, s["contact_distance_mean_mm"]
    assert s["frame_max_mm"]["max"] < max_mm, s["contact_distance_max_mm"]
    assert 0.0 < rep["max_joint_jump"] < jump, s["joint_jump_rad"]
    # the prior chain: frame 1 from the rest pose, then always the previous frame's solution
    assert per[0]["prior"] == "rest" and per[0]["prior_frame"] is None
    assert all(r["prior_frame"] == p["frame"] and r["prior"] == f"frame {p['frame']}" for p, r in zip(per, per[1:]))
    # the rig's keys play the solved poses back
    arm, hand = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    rig = bridge.rig_from_blender(arm, hand)
    for r in per[::3]:
        bpy.context.scene.frame_set(r["frame"])
        assert np.abs(bridge.get_pose(arm, rig) - np.array(r["theta"])).max() < 1e-5
    return rig


def test_ball_grip_transition(tmp_path):
    case, rep = solved("ball", tmp_path)
    assert case.keys == [1, 6, 12]
    ball = bpy.data.objects["CE_Sphere"]
    index = drafting.item_named(ball, "index tip")
    # the keyed index tip at the second key is the AE translate of its base by the keyed offset, 18 mm up
    bpy.context.scene.frame_set(6)
    base = patches.read(ball, index)
    mesh = bridge.surface_mesh(ball)
    ev = channels.evaluated(ball, index)
    a0 = base.mesh.positions(*base.axis_points())[0]
    a1 = ev.patch.mesh.positions(*ev.patch.axis_points())[0]
    assert np.hypot(*index.anim_offset) == pytest.approx(drafting.BALL_UP[0], rel=1e-6)
    assert a1[2] - a0[2] > 0.5 * drafting.BALL_UP[0]                 # upward over the ball
    assert np.linalg.norm(a1 - a0) == pytest.approx(drafting.BALL_UP[0], rel=0.1)
    assert mesh.n_faces == base.mesh.n_faces
    rig = check_range(case, rep)
    # the hand followed the contacts: its index tip moved with the keyed target area
    hand = bpy.data.objects["CE_Hand"]
    hf, hb = patches.surface_points(hand, drafting.item_named(hand, "index tip"))
    moved = []
    for r in (rep["per_frame"][0], rep["per_frame"][-1]):
        bpy.context.scene.frame_set(r["frame"])
        V, _ = rig.pose(np.array(r["theta"]))
        tip = np.einsum("nk,nkd->nd", hb, V[rig.faces[hf]]).mean(axis=0)
        ev = channels.evaluated(ball, index)
        moved.append((tip, mesh.positions(ev.faces, ev.bary).mean(axis=0)))
    tip_move, target_move = moved[1][0] - moved[0][0], moved[1][1] - moved[0][1]
    assert np.linalg.norm(target_move) > 0.015
    assert np.linalg.norm(tip_move - target_move) < 0.5 * np.linalg.norm(target_move), (tip_move, target_move)


def test_scaled_targets_follow_the_object_scale(tmp_path):
    case = drafting.build(bpy, "scaled", N)
    hand, ball = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Sphere"]
    target, links = solve_range.links_of(hand)
    assert target is ball and len(links) == len(drafting.BALL_NAMES)
    plan = solve_range.RangePlan(None, hand, ball, None, links, [], {}, None, True, "EVERY_FRAME")
    rest = patches.surface(ball)                                  # the object's own mesh (object space)
    size = {}
    for f, s in zip(case.keys, drafting.SCALES):
        bpy.context.scene.frame_set(f)
        M = np.array(ball.matrix_world, float)
        assert np.allclose(np.diag(M)[:3], s, atol=1e-6)
        fc = solve_range.frame_contacts(plan)
        local, sizes, wmesh = [], [], bridge.surface_mesh(ball)
        for ln in links:
            oit = patches.find(ball, ln.obj_uid)[1]
            ev = channels.evaluated(ball, oit)
            local.append(rest.positions(ev.faces[ln.obj_idx], ev.bary[ln.obj_idx]))
            P = wmesh.positions(ev.faces, ev.bary)                  # the whole area, world
            sizes.append(np.linalg.norm(P - P.mean(axis=0), axis=1).mean())
            if f == 1:                                           # channels at identity: the stored rest points
                sf, sb = patches.surface_points(ball, oit)
                assert np.array_equal(ev.faces, sf) and np.allclose(ev.bary, sb, atol=1e-6)
        local = np.concatenate(local)
        world = local @ M[:3, :3].T + M[:3, 3]
        assert np.allclose(fc.target_xyz, world, atol=1e-9), f
        size[s] = np.array(sizes)
        # the whole contact set spreads with the ball (same start points on its mesh)
        P = drafting.target_points(bpy, "CE_Sphere")[0]
        size[("set", s)] = float(np.linalg.norm(P - P.mean(axis=0), axis=1).mean())
    # the radial / axial scale channels (1/s) keep each area's world size (the thesis' re-transfer)
    for s in drafting.SCALES:
        assert np.abs(size[s] / size[1.0] - 1).max() < 0.08, (s, size[s] / size[1.0])
        assert size[("set", s)] / size[("set", 1.0)] == pytest.approx(s, rel=0.02)
    rep = drafting.solve(bpy, case, tmp_path / "scaled.json")
    check_range(case, rep)


def test_shelf_pull_carries_the_box_off(tmp_path):
    case, rep = solved("shelf", tmp_path)
    rig = check_range(case, rep)
    k0, k1, k2, k3 = case.keys
    per = {r["frame"]: r for r in rep["per_frame"]}
    box = bpy.data.objects["CE_Box"]
    # the hook: the palm's area on the box's top face, then interpolated down into the wrap
    palm = drafting.item_named(box, "palm")
    heights = {}
    for f in (k0, k2):
        bpy.context.scene.frame_set(f)
        ev = channels.evaluated(box, palm)
        pts = bridge.surface_mesh(box).positions(ev.faces, ev.bary)
        heights[f] = float(pts[:, 2].mean() - box.location[2])
    assert heights[k0] > 0.095 and heights[k2] < 0.06, heights
    # the wrap holds while the box is carried off: the hand moves with it, its joints still
    d = []
    for f in (k2, k3):
        bpy.context.scene.frame_set(f)
        V, _ = rig.pose(np.array(per[f]["theta"]))
        d.append((V.mean(axis=0), np.array(box.location)))
    moved_hand, moved_box = d[1][0] - d[0][0], d[1][1] - d[0][1]
    assert np.linalg.norm(moved_box) > 0.1
    assert np.linalg.norm(moved_hand - moved_box) < 0.004, (moved_hand, moved_box)
    # after the wrap the warm LM iterations settle: the joint steps decay while the box is carried
    steps = [per[f]["joint_jump"] for f in range(k2 + 1, k3 + 1)]
    assert all(b < a for a, b in zip(steps, steps[1:])) and steps[-1] < 0.03, steps
    # no frame puts the hand into the shelf
    depth = [drafting.shelf_depth(bpy, rig, r["theta"]) for r in rep["per_frame"]]
    assert max(depth) < 0.002, depth
