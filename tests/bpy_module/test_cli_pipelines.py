# SPDX-License-Identifier: GPL-3.0-or-later
"""The pipeline sub-commands through the bpy-module entry: ``retarget`` on a
short range of the generated retargeting scene (assets/retarget_scene.py,
the recovery target: the generating hand itself) and ``simulate`` — the
MuJoCo hold test — on the default mug grasp solved by ``solve`` (staged, as
``make demo``)."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

SCENE = ROOT / "assets" / "default_scene.blend"

pytestmark = pytest.mark.usefixtures("registered")


def cli(*argv):
    from contact_edit_ext.operators.cli import main
    return main([str(a) for a in argv])


def result(path):
    env = json.loads(pathlib.Path(path).read_text())
    assert env["ok"] and env["exit_code"] == 0, env
    return env["result"]


@pytest.fixture(scope="module")
def retarget_file(registered, tmp_path_factory):
    """The retargeting scene (36 frames) with the identity annotations of
    the generating hand, its Retarget panel set up, saved."""
    from assets import retarget_scene
    import retarget_demo                    # scripts/ (on the path: tests/conftest.py)
    d = tmp_path_factory.mktemp("cli_retarget")
    sc = retarget_scene.build(d, n_frames=36, n_control=18, targets=False, save=False)
    retarget_demo.annotate(sc)              # identity charts and markers, dense markers, the panel filled in
    path = d / "retarget.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, sc


def test_retarget_a_frame_range_and_save_the_result(retarget_file, tmp_path):
    from contact_edit_ext.solvers.retarget.pipeline import RetargetResult
    path, sc = retarget_file
    before = path.stat().st_mtime_ns
    out, npz = tmp_path / "retargeted.blend", tmp_path / "result.npz"
    assert cli("retarget", path, "--frame-start", 8, "--frame-end", 15, "--rounds", 2, "--n-control", 6,
               "--acc-threshold", 2000, "--measure-every", 8, "--max-pairs", 80, "--result", npz, "--save-as", out,
               "--out", tmp_path / "r.json") == 0
    r = result(tmp_path / "r.json")
    rep = r["report"]
    assert r["frames"] == [8, 15] and rep["frames"] == [8, 15] and rep["solve"]["frames"] == 8
    assert r["options"]["rounds"] == 2 and r["options"]["n_control"] == 6 and r["options"]["contact_mode"] == "GIVEN"
    assert rep["fit"]["n_control"] == 6 and rep["bake"]["keys"] > 0
    assert rep["transfer"]["kept"] >= 0.7 * rep["transfer"]["source"] > 0
    assert r["action"] == rep["bake"].get("action", r["action"]) and r["target_rig"] == sc.objects["same_rig"]
    back = RetargetResult.load(npz)
    assert back.theta.shape == (8, 26) and back.spline.n_control == 6
    # the identity retarget recovers the generating motion on these frames (sequence frame = scene frame - 1)
    truth = sc.motion.theta[7:15]
    rot = np.array([k == "rot" for k in back.kinds])
    assert np.abs(back.theta - truth)[:, rot].max() < 0.05
    assert path.stat().st_mtime_ns == before
    # the panel's own range and result path were put back; the saved copy has the baked action
    s = bpy.context.scene.contact_edit_retarget
    assert (s.frame_start, s.frame_end, s.result_path) == (-1, -1, "")
    bpy.ops.wm.open_mainfile(filepath=str(out))
    arm = bpy.data.objects[sc.objects["same_rig"]]
    assert arm.animation_data.action.name == r["action"]


def test_retarget_bad_arguments(retarget_file, tmp_path, capsys):
    path, _ = retarget_file
    capsys.readouterr()
    for argv, message in ((["--frame-start", 10, "--frame-end", 5], "not a frame range"),
                          (["--contact-mode", "rays"], "--contact-mode RAYS: must be one of GIVEN, DISTANCE"),
                          (["--rounds", -1], "--rounds -1: must be between 0 and 1000"),
                          (["--target-rig", "CE_Hand"], "is a mesh, not an armature"),
                          (["--result", tmp_path / "r.json"], "must end in .npz")):
        assert cli("retarget", path, *argv, "--save") == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("contact_edit retarget: error: ") and message in err, err
    assert not (tmp_path / "r.json").exists()


def test_simulate_the_solved_default_grasp(tmp_path, capsys):
    """The default contact set on the mug, solved in two stages by the
    command line, then the hold test: held through close, settle and lift."""
    from assets.contacts import default_mug_pairs
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    patches.store_pairs(hand, mug, default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug),
                                                     mug.location))
    path = tmp_path / "mug.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    assert cli("solve", path, "--armature", "CE_HandRig", "--only-bones", "wrist", "--save") == 0
    assert cli("solve", path, "--armature", "CE_HandRig", "--prior", "REST", "--save",
               "--out", tmp_path / "s.json") == 0
    solve = result(tmp_path / "s.json")["report"]
    assert solve["status"] == "converged" and solve["contact_distance"]["mean"] < 0.003
    assert cli("simulate", path, "--no-disturb", "--require-hold", "--out", tmp_path / "h.json") == 0
    r = result(tmp_path / "h.json")
    assert r["held"] is True and r["verdicts"] == {"close": "held", "settle": "held", "lift": "held"}
    lift = r["report"]["phases"][2]
    assert lift["displacement_m"] < 0.01 and lift["contacts"] >= 6
    assert r["report"]["object"] == "CE_Mug"
    assert bpy.context.scene.contact_edit_sim.disturb is True          # put back after --no-disturb
    # a grasp that does not hold: the hand back at rest, open beside the mug, fails the gate
    for pb in bpy.data.objects["CE_HandRig"].pose.bones:
        pb.location, pb.rotation_euler = (0, 0, 0), (0, 0, 0)
    capsys.readouterr()
    code = cli("simulate", "--no-disturb", "--require-hold", "--out", tmp_path / "n.json")
    env = json.loads((tmp_path / "n.json").read_text())
    assert code == 1 and env["exit_code"] == 1 and env["result"]["held"] is False, env
    assert env["result"]["verdicts"]["lift"] != "held"
