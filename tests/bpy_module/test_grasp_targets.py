# SPDX-License-Identifier: GPL-3.0-or-later
"""A skin paired with several objects (a design study's reference hand, a
body on a chair and a floor): Solve Grasp solves against one chosen object
(the operator's Object, else the Grasp panel's Object) and says clearly
when the choice is missing."""
import json
import pathlib
import sys

import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators import bridge            # noqa: E402
from contact_edit_ext.operators.store import patches     # noqa: E402

pytestmark = pytest.mark.usefixtures("registered")
NAMES = ("palm", "thumb tip", "index tip", "middle tip", "ring tip")


@pytest.fixture(scope="module")
def two_objects(registered, tmp_path_factory):
    """The default hand paired with the mug and with a copy of the mug 0.3 m away."""
    from assets.contacts import default_mug_pairs
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    other = mug.copy()
    other.data = mug.data.copy()
    other.name = "CE_Mug_far"
    other.location = (mug.location[0] + 0.3, mug.location[1], mug.location[2])
    bpy.context.scene.collection.objects.link(other)
    bpy.context.view_layer.update()
    hm = bridge.surface_mesh(hand)
    patches.store_pairs(hand, mug, default_mug_pairs(hm, bridge.surface_mesh(mug), mug.location, names=NAMES))
    patches.store_pairs(hand, other, default_mug_pairs(hm, bridge.surface_mesh(other), other.location,
                                                       names=NAMES[:2]))
    path = str(tmp_path_factory.mktemp("targets") / "two.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    return path


def _solve(tmp_path, **kw):
    rep = tmp_path / "r.json"
    res = bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", only_bones="wrist",
                                           max_iter=40, report_path=str(rep), **kw)
    return res, json.loads(rep.read_text())


def test_the_chosen_object_is_solved_with_its_pairs_only(two_objects, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=two_objects)
    hand = bpy.data.objects["CE_Hand"]
    assert patches.paired_objects(hand) == ["CE_Mug", "CE_Mug_far"]
    n_far = sum(len(patches.pair_indices(it)[patches.pair_indices(it) >= 0])
                for it in hand.contact_edit.patches if it.paired_object.name == "CE_Mug_far")
    res, rep = _solve(tmp_path, object="CE_Mug_far")
    assert res == {"FINISHED"} and rep["object"] == "CE_Mug_far" and rep["pairs"] == n_far
    # the panel's Object chooses when the operator does not
    bpy.context.scene.contact_edit_grasp.target = bpy.data.objects["CE_Mug"]
    res, rep = _solve(tmp_path)
    assert res == {"FINISHED"} and rep["object"] == "CE_Mug" and rep["pairs"] > n_far


def test_a_missing_choice_is_a_clear_error_and_changes_nothing(two_objects, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=two_objects)
    arm = bpy.data.objects["CE_HandRig"]
    before = [tuple(pb.rotation_euler) + tuple(pb.location) for pb in arm.pose.bones]
    with pytest.raises(RuntimeError, match="paired with 2 objects .*CE_Mug, CE_Mug_far.*choose"):
        bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand")
    with pytest.raises(RuntimeError, match="no patches paired with CE_Sphere"):
        bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", object="CE_Sphere")
    with pytest.raises(RuntimeError, match="No object named 'Nope'"):
        bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", object="Nope")
    assert [tuple(pb.rotation_euler) + tuple(pb.location) for pb in arm.pose.bones] == before
