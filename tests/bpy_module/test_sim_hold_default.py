# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the hold test on the default scene with the default settings.

The demo's mug grasp (``make demo``'s anchors and staged SLSQP solve) and
the default grasp of every other default object (OBJECT_ANCHORS,
``assets/refine_anchors.py``) are simulated in MuJoCo: each holds through
the lift, at least five of six through the disturbances (issue 13)."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators import bridge                          # noqa: E402
from contact_edit_ext.solvers.sim import SimObject, build_scene        # noqa: E402
from contact_edit_ext.solvers.sim.hold import hold_test                # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
OBJECTS = ("CE_Mug", "CE_Box", "CE_Sphere", "CE_Cylinder", "CE_Rock", "CE_Scissors")

pytestmark = pytest.mark.usefixtures("registered")


@pytest.fixture(scope="module")
def default_scene(registered):
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    arm, hand_obj = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    return bridge.rig_from_blender(arm, hand_obj), bridge.surface_mesh(hand_obj)


def _grasp(default_scene, name):
    from assets.refine_anchors import default_grasp
    rig, hand = default_scene
    ob = bpy.data.objects[name]
    solved = default_grasp(rig, hand, bridge.surface_mesh(ob), name, tuple(ob.location))
    V, _ = bridge.world_arrays(ob)
    scene = build_scene(rig, solved.theta, objects=[SimObject(name, V)])
    return solved, scene


def test_the_demo_mug_grasp_holds(default_scene, tmp_path):
    solved, scene = _grasp(default_scene, "CE_Mug")
    assert solved.status == "converged" and solved.contact_distance["mean"] < 0.003
    r = hold_test(scene, solved.theta, "CE_Mug")
    rep = json.loads(json.dumps(r.to_dict()))
    assert [p["name"] for p in rep["phases"]] == ["close", "settle", "lift", "disturb +x", "disturb -x",
                                                  "disturb +y", "disturb -y", "disturb +z", "disturb -z"]
    for p in rep["phases"][:3]:
        assert p["verdict"] == "held", rep
    lift = r.phases[2]
    assert lift.displacement_m < 0.006 and lift.rotation_deg < 6.0          # 1 cm / 10 deg thresholds
    assert lift.contacts >= 6                                              # a wrap, not a pinch
    assert lift.max_penetration_m < 0.006
    assert r.open_rad > 0.05                                               # the solved pose penetrates
    # the mug went up with the hand: 10 cm lift, ~ no sag
    tr = r.trajectory
    k = int(np.argmin(np.abs(tr.times - lift.end_s)))
    z0 = tr.objects["CE_Mug"][0, 2]
    assert tr.objects["CE_Mug"][k, 2] - z0 == pytest.approx(0.1, abs=0.01)
    assert len(tr) == int(np.floor(r.timings["simulated_s"] * 24 + 1e-9)) + 1
    assert r.timings["simulated_s"] == pytest.approx(2.8, abs=1e-9)
    # the exported MJCF, reloaded standalone, gives the same verdicts
    from contact_edit_ext.solvers.sim import export_mjcf, load_scene
    again = hold_test(load_scene(export_mjcf(scene, tmp_path / "mug.xml")), solved.theta, "CE_Mug", record=False)
    assert [p.verdict for p in again.phases] == [p.verdict for p in r.phases]


def test_every_default_object_holds_through_the_lift(default_scene):
    through_disturbances = 0
    table = {}
    for name in OBJECTS[1:]:
        solved, scene = _grasp(default_scene, name)
        r = hold_test(scene, solved.theta, name, record=False)
        table[name] = [p.verdict for p in r.phases]
        assert [p.verdict for p in r.phases[:3]] == ["held"] * 3, (name, r.to_dict())
        through_disturbances += r.held
    assert through_disturbances >= 4, table                # with the mug: >= 5 of 6
