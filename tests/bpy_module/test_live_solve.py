# SPDX-License-Identifier: GPL-3.0-or-later
"""Live solve on the default hand: while the mug's index-tip patch is
dragged (the interactive drag's own state machine, event by event), the
hand follows; Esc puts the pose back; Live Solve off does nothing."""
import pathlib

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from contact_edit_ext.contact_edit.geodesics import trace  # noqa: E402
from contact_edit_ext.operators import bridge  # noqa: E402
from contact_edit_ext.operators.grasp import live  # noqa: E402
from contact_edit_ext.operators.grasp.settings import settings  # noqa: E402
from contact_edit_ext.operators.modal import DragState  # noqa: E402
from contact_edit_ext.operators.store import patches  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENE = ROOT / "assets" / "default_scene.blend"

pytestmark = pytest.mark.usefixtures("registered")


@pytest.fixture(scope="module")
def solved_file(tmp_path_factory, registered):
    import sys
    sys.path.insert(0, str(ROOT))
    from assets.contacts import default_mug_pairs
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location)
    patches.store_pairs(hand, mug, pairs)
    assert bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand") == {"FINISHED"}
    path = tmp_path_factory.mktemp("live") / "solved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture
def scene(solved_file):
    bpy.ops.wm.open_mainfile(filepath=str(solved_file))
    s = settings(bpy.context)
    s.rig, s.hand = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    return bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]


def _index_tip(mug):
    for i, it in enumerate(mug.contact_edit.patches):
        if it.name.startswith("index tip") or "index" in it.name:
            return i, it
    raise AssertionError([it.name for it in mug.contact_edit.patches])


def _pair_distance(hand, mug, item_uid, rig, theta):
    """(hand rows, mug rows, hand points) of the pairs with mug patch uid."""
    for it in hand.contact_edit.patches:
        if it.paired_object is mug and it.paired_uid == item_uid:
            pi = patches.pair_indices(it)
            h = np.flatnonzero(pi >= 0)
            hp = patches.surface_points(hand, it)
            return h, pi[h], hp
    raise AssertionError("no partner")


def drag_events(mug, item, steps=8, step=0.0015):
    """(faces, bary) of a_1 along its own direction, ``step`` per event."""
    core = patches.read(mug, item)
    ax = core.axis
    L = np.arange(1, steps + 1) * step
    res = trace(core.mesh, np.repeat(ax.start_face, steps), np.repeat(ax.start_bary[None], steps, axis=0),
                np.repeat(ax.start_dir[None], steps, axis=0), L)
    return core, list(zip(res.faces, res.bary))


def test_the_hand_follows_a_dragged_object_patch_and_esc_restores(scene):
    arm, hand, mug = scene
    settings(bpy.context).live_solve = True
    i, item = _index_tip(mug)
    mug.contact_edit.active_index = i
    members, core = patches.read_group(mug, item)
    sess = live.start(bpy.context, mug, [(m.uid, len(m.points)) for m in members])
    assert sess is not None
    before = bridge.get_pose(arm, sess.rig)
    state = DragState(core, None)
    _, events = drag_events(mug, item)
    world = bridge.surface_mesh(mug)
    h, o, hp = _pair_distance(hand, mug, item.uid, sess.rig, before)
    follow, still, times = [], [], []
    for f, b in events:
        pf, pb = state.move(f, b)
        theta = sess.update([(item.uid, len(item.points))], pf, pb)
        times.append(sess.stats()["time_s"])
        q = world.positions(pf[o], pb[o])
        P, _ = sess.rig.points(theta, hp.faces[h], hp.bary[h])
        P0, _ = sess.rig.points(before, hp.faces[h], hp.bary[h])
        follow.append(np.linalg.norm(P - q, axis=1).mean())
        still.append(np.linalg.norm(P0 - q, axis=1).mean())
    assert np.abs(bridge.get_pose(arm, sess.rig) - before).max() > 0.01         # the pose changed
    assert still[-1] > 0.008                                        # 12 mm drag: unsolved, contact lost
    assert follow[-1] < 0.5 * still[-1]                             # the hand followed
    assert sess.stats()["pairs"] <= 420                             # the representative subset
    sess.cancel()                                                    # Esc
    assert np.abs(bridge.get_pose(arm, sess.rig) - before).max() < 1e-6


def test_live_solve_off_or_unpaired_does_nothing(scene):
    arm, hand, mug = scene
    i, item = _index_tip(mug)
    settings(bpy.context).live_solve = False
    assert live.start(bpy.context, mug, [(item.uid, len(item.points))]) is None
    settings(bpy.context).live_solve = True
    # a patch that is not paired with the hand: no session (a status message, never an error)
    assert live.start(bpy.context, mug, [(99999, 10)]) is None


def test_the_hand_follows_when_its_own_patch_is_dragged(scene):
    """A paired patch on the hand dragged over the (posed) skin: the pairs'
    hand points change and the re-solve moves the pose."""
    from contact_edit_ext.operators.bridge.surfaces import PosedSurface
    arm, hand, mug = scene
    settings(bpy.context).live_solve = True
    i = next(k for k, it in enumerate(hand.contact_edit.patches) if it.paired_object is mug and "index" in it.name)
    item = hand.contact_edit.patches[i]
    members, core = patches.read_group(hand, item)
    sess = live.start(bpy.context, hand, [(m.uid, len(m.points)) for m in members])
    assert sess is not None
    before = bridge.get_pose(arm, sess.rig)
    ps = PosedSurface(hand)
    state = DragState(core, ps)
    ax = core.axis
    res = trace(core.mesh, [ax.start_face] * 4, np.repeat(ax.start_bary[None], 4, axis=0),
                np.repeat(-ax.start_dir[None], 4, axis=0), 0.001 * np.arange(1, 5))
    for f, b in zip(res.faces, res.bary):
        pf, pb = state.move(f, b)
        sess.update([(item.uid, len(item.points))], pf, pb)
    assert np.abs(bridge.get_pose(arm, sess.rig) - before).max() > 1e-3
    sess.cancel()
    assert np.abs(bridge.get_pose(arm, sess.rig) - before).max() < 1e-6
