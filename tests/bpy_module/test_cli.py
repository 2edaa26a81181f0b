# SPDX-License-Identifier: GPL-3.0-or-later
"""The grasp sub-commands of the command line through the bpy-module entry
(``operators.cli.main``): ``solve`` (staged, as ``make demo``: wrist, then
every DOF), ``report``, ``contacts-from-pose`` and ``transfer`` on the
default scene with its default contact pads; the JSON envelope; bad
arguments (exit 2, one line on stderr, the file untouched); a failing solve
(exit 3); ``--save-as`` and re-open."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators import bridge  # noqa: E402
from contact_edit_ext.operators.store import patches  # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
PADS = ("palm", "thumb tip", "index tip", "middle tip", "ring tip")
ENVELOPE = {"schema", "command", "ok", "exit_code", "file", "saved", "result"}

pytestmark = pytest.mark.usefixtures("registered")


def cli(*argv):
    from contact_edit_ext.operators.cli import main
    return main([str(a) for a in argv])


def envelope(path):
    env = json.loads(pathlib.Path(path).read_text())
    assert set(env) == ENVELOPE, env.keys()
    return env


@pytest.fixture(scope="module")
def scene(registered, tmp_path_factory):
    """The default scene with five default pads paired with the mug (thinned), saved."""
    from assets.contacts import default_mug_pairs
    d = tmp_path_factory.mktemp("cli")
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location, names=PADS,
                              density=0.3)
    patches.store_pairs(hand, mug, pairs)
    path = d / "paired.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, sum(len(p.pairing[0]) for p in pairs)


@pytest.fixture(scope="module")
def solved(scene, tmp_path_factory):
    """The staged solve through the command line: wrist (saved as a copy),
    then every DOF from that copy with settings from a JSON file and a flag."""
    path, _ = scene
    d = tmp_path_factory.mktemp("solved")
    before = path.stat().st_mtime_ns
    stage1, final = d / "stage1.blend", d / "solved.blend"
    assert cli("solve", path, "--armature", "CE_HandRig", "--only-bones", "wrist", "--save-as", stage1,
               "--out", d / "stage1.json") == 0
    (d / "settings.json").write_text(json.dumps({"max-iter": 300, "prior": "REST", "weight_prior": 10.0}))
    assert cli("solve", stage1, "--armature", "CE_HandRig", "--hand", "CE_Hand", "--settings", d / "settings.json",
               "--max-iter", 400, "--key", "--save-as", final, "--out", d / "solved.json") == 0
    assert path.stat().st_mtime_ns == before                 # only copies were written
    return envelope(d / "stage1.json"), envelope(d / "solved.json"), final


def test_solve_envelope_settings_and_changes(solved):
    s1, s2, final = solved
    assert s1["command"] == "solve" and s1["ok"] and s1["exit_code"] == 0
    r1 = s1["result"]
    assert r1["changed_bones"] == ["wrist"]                  # --only-bones wrist: nothing else moved
    assert r1["report"]["status"] == "converged" and r1["report"]["prior"] == "rest"
    assert r1["settings"] == {"method": "LD_SLSQP", "max_iter": 500, "weight_distance": 1.0, "weight_normal": 1.0,
                              "weight_prior": 10.0, "length_unit": 0.01, "prior": "AUTO",
                              "insert_keyframe": False}         # solvers/defaults.py GRASP
    r2 = s2["result"]
    assert s2["saved"] == str(final)
    assert r2["settings"]["max_iter"] == 400 and r2["settings"]["prior"] == "REST" and r2["keyed"]
    rep = r2["report"]
    assert rep["status"] == "converged" and rep["evaluations"] <= 400 and rep["prior"] == "rest"
    assert rep["contact_distance"]["mean"] < 0.004 and rep["contact_distance"]["mean"] < \
        0.25 * r1["report"]["contact_distance"]["mean"]
    assert rep["penetration"]["max_depth"] < 0.005
    assert rep["ferrari_canny"] > 0.05
    assert len(r2["changed_bones"]) >= 10 and "index.03" in r2["changed_bones"]
    assert set(r2["pose"]["wrist"]) == {"rotation_mode", "rotation", "location"}


def test_saved_copy_reopens_with_pose_key_and_pairs(solved, scene):
    _, s2, final = solved
    bpy.ops.wm.open_mainfile(filepath=str(final))
    arm, hand = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    rig = bridge.rig_from_blender(arm, hand)
    theta = np.array(s2["result"]["report"]["theta"])
    assert np.abs(bridge.get_pose(arm, rig) - theta).max() < 1e-6
    assert arm.animation_data is not None and arm.animation_data.action is not None      # --key
    obj, pairs = patches.contact_pairs(hand)
    assert obj.name == "CE_Mug" and sorted(p.name for p in pairs) == sorted(PADS)
    assert sum(len(p.pairing[0]) for p in pairs) == scene[1]


def test_report_matches_the_solve(solved, scene, tmp_path, capsys):
    """report on the solved file: the metrics of the current pose are the
    solve's own (float32 pose storage), the pair set and patches as stored;
    without --out the JSON is between the stdout markers."""
    from contact_edit_ext.operators.cli import app
    _, s2, final = solved
    capsys.readouterr()
    assert cli("report", final) == 0
    env = app.parse_stdout(capsys.readouterr().out)
    assert set(env) == ENVELOPE and env["saved"] is None and env["file"] == str(final)
    r = env["result"]
    assert r["pair_sets"] == [{"hand": "CE_Hand", "armature": "CE_HandRig", "object": "CE_Mug",
                               "patches": len(PADS), "pairs": scene[1]}]
    hand_rows = {p["name"]: p for p in r["objects"]["CE_Hand"]}
    assert set(hand_rows) == set(PADS) and set(r["objects"]) == {"CE_Hand", "CE_Mug"}
    assert all(p["paired_with"] == "CE_Mug" and p["model"] == "AE" for p in hand_rows.values())
    assert sum(p["paired_points"] for p in hand_rows.values()) == scene[1]
    # areas (rest-mesh faces holding the points): the palm pad is the largest; fingertip pads of radius
    # 7-8.5 mm cover at most their disk plus a ring of faces
    tips = [hand_rows[n]["area"] for n in PADS[1:]]
    assert hand_rows["palm"]["area"] > max(tips) and 2e-5 < min(tips) and max(tips) < np.pi * 0.0105 ** 2
    (m,) = r["metrics"]
    solve = s2["result"]["report"]
    assert m["status"] == "current pose" and m["iterations"] == 0 and m["object"] == "CE_Mug"
    for k in ("mean", "max"):
        assert m["contact_distance"][k] == pytest.approx(solve["contact_distance"][k], abs=1e-6)
    assert m["normal_alignment"] == pytest.approx(solve["normal_alignment"], abs=1e-5)
    assert m["penetration"]["max_depth"] == pytest.approx(solve["penetration"]["max_depth"], abs=1e-6)
    assert m["penetration"]["vertices_inside"] == pytest.approx(solve["penetration"]["vertices_inside"], abs=3)
    assert m["ferrari_canny"] == pytest.approx(solve["ferrari_canny"], abs=1e-9)
    assert m["objective"]["distance"] == pytest.approx(solve["objective"]["distance"], rel=1e-3)
    assert cli("report", final, "--no-metrics", "--out", tmp_path / "r.json") == 0
    assert envelope(tmp_path / "r.json")["result"]["metrics"] == []


def test_bad_arguments_exit_2_and_write_nothing(scene, tmp_path, capsys):
    path, _ = scene
    before = path.stat().st_mtime_ns
    (tmp_path / "bad.json").write_text(json.dumps({"max_iter": 100, "speed": 3}))
    (tmp_path / "typed.json").write_text(json.dumps({"max_iter": "many"}))
    cases = [
        (["solve", path, "--armature", "Nope", "--save"], "no armature called 'Nope' in the file"),
        (["solve", path, "--armature", "CE_Hand", "--save"], "'CE_Hand' is a mesh, not an armature"),
        (["solve", path, "--max-iter", "many", "--save"], "argument --max-iter: invalid int value"),
        (["solve", path, "--weight-prior", "-1", "--save"], "--weight-prior -1.0: must be between 0 and 1e+06"),
        (["solve", path, "--length-unit", "nan", "--save"], "--length-unit nan: must be between"),
        (["solve", path, "--method", "NEWTON", "--save"], "--method NEWTON: must be one of LD_SLSQP, LM"),
        (["solve", path, "--settings", tmp_path / "bad.json", "--save"], "unknown setting 'speed'"),
        (["solve", path, "--settings", tmp_path / "typed.json", "--save"], "max_iter must be int"),
        (["solve", path, "--settings", tmp_path / "none.json", "--save"], "none.json: no such file"),
        (["solve", tmp_path / "missing.blend", "--save"], "missing.blend: no such file"),
        (["contacts-from-pose", path, "--target", "CE_Nothing", "--save"], "no object called 'CE_Nothing'"),
        (["transfer", path, "--source", "CE_Hand", "--target", "CE_Mug", "--patches", "pinky",
          "--start", 0, 0, 0, "--toward", 0, 0, 1, "--save"], "CE_Hand has no patch called 'pinky'"),
        (["transfer", path, "--source", "CE_Hand", "--target", "CE_Mug", "--start", 0, 0, "--save"],
         "argument --start: expected 3 arguments"),
        (["transfer", path, "--source", "CE_Mug", "--target", "CE_Mug", "--start", 0, 0, 0, "--toward", 1, 0, 0,
          "--save"], "--target must be another object"),
    ]
    capsys.readouterr()
    for argv, message in cases:
        assert cli(*argv, "--out", tmp_path / "e.json") == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"contact_edit {argv[0]}: error: ") and message in err[0], err
        env = json.loads((tmp_path / "e.json").read_text())
        assert env["ok"] is False and env["exit_code"] == 2 and message in env["error"]
    assert path.stat().st_mtime_ns == before
    # --save on a scene that was never saved: refused before any work, nothing written
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert cli("solve", "--armature", "CE_HandRig", "--save") == 2
    assert "never saved; give --save-as" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.blend"))


def test_a_failing_solve_exits_3_and_saves_nothing(tmp_path, capsys):
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    path = tmp_path / "unpaired.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    before = path.stat().st_mtime_ns
    capsys.readouterr()
    assert cli("solve", path, "--armature", "CE_HandRig", "--save", "--out", tmp_path / "f.json") == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "CE_Hand has no paired patches" in err[0]
    env = json.loads((tmp_path / "f.json").read_text())
    assert env["exit_code"] == 3 and env["command"] == "solve" and "no paired patches" in env["error"]
    assert path.stat().st_mtime_ns == before


def test_contacts_from_pose_on_the_solved_grasp(solved, tmp_path):
    _, _, final = solved
    out = tmp_path / "cfp.blend"
    assert cli("contacts-from-pose", final, "--armature", "CE_HandRig", "--target", "CE_Mug", "--distance", 0.004,
               "--cutoff", 0.01, "--save-as", out, "--out", tmp_path / "c.json") == 0
    r = envelope(tmp_path / "c.json")["result"]
    found = {p["name"]: p["pairs"] for p in r["report"]["patches"]}
    assert {"wrist", "thumb.03", "index.03", "middle.03"} <= set(found)
    assert r["report"]["pairs"] == sum(found.values()) and r["report"]["distance"] == pytest.approx(0.004)
    stored = {p["name"]: p for p in r["stored"]["CE_Hand"]}
    assert set(stored) == set(found)                         # the pads paired with the mug were replaced
    assert all(stored[n]["paired_with"] == "CE_Mug" and stored[n]["points"] >= found[n] for n in found)
    assert out.is_file()
    _, pairs = patches.contact_pairs(bpy.data.objects["CE_Hand"])        # the session the command left
    assert {p.name: len(p.pairing[0]) for p in pairs} == found


def test_transfer_at_anchors_matches_the_core_transfer(tmp_path):
    """A hand pad transferred by the command line lands where the core's
    AEPatch.transfer puts it with the same two anchor points."""
    from assets.contacts import MUG_ANCHORS, default_patches, mug_anchor_points
    from assets.objects import MUG
    from contact_edit_ext.contact_edit import AEPatch
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    hmesh, mmesh = patches.surface(hand), patches.surface(mug)
    f, b, axis = default_patches(hmesh, density=0.5)["index tip"]
    patches.add_patch(hand, AEPatch.from_points(hmesh, f, b, axis=axis, name="index tip"), "index tip")
    path = tmp_path / "pad.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    start, toward = mug_anchor_points("index tip", MUG["radius"], mug.location)
    inv = np.array(mug.matrix_world.inverted())
    assert "index tip" in MUG_ANCHORS
    out = tmp_path / "moved.blend"
    assert cli("transfer", path, "--source", "CE_Hand", "--target", "CE_Mug", "--patches", "index tip",
               "--start", *start, "--toward", *toward, "--save-as", out, "--out", tmp_path / "t.json") == 0
    r = envelope(tmp_path / "t.json")["result"]
    (p,) = r["patches"]
    assert p["name"] == "index tip" and p["paired_with"] == "CE_Hand" and p["points"] == len(f)
    assert r["pairs"] == p["pairs"] and r["unpaired_points"] == p["points"] - p["pairs"] and p["pairs"] >= 0.95 * len(f)
    # the core transfer with the same anchors (world -> mug object space)
    local = [(inv @ np.append(x, 1.0))[:3] for x in (start, toward)]
    (sf, tf), (sb, tb) = mmesh.closest_points(np.array(local))
    core = AEPatch.from_points(hmesh, f, b, axis=axis).transfer(mmesh, (sf, sb), (tf, tb), mirror=True)
    expect = mmesh.positions(*core.reconstruct())
    bpy.ops.wm.open_mainfile(filepath=str(out))
    item = bpy.data.objects["CE_Mug"].contact_edit.patches[0]
    got = patches.positions(item)
    assert got.shape == expect.shape and np.abs(got - expect).max() < 1e-5     # float32 storage
    assert bpy.data.objects["CE_Hand"].contact_edit.patches[0].paired_object.name == "CE_Mug"


def test_solver_settings_precedence(tmp_path):
    """defaults (solvers/defaults.py) or the Grasp panel (--use-panel) <
    --settings file < flags."""
    from contact_edit_ext.operators.cli import app, cmd_grasp
    from contact_edit_ext.solvers.defaults import GRASP
    bpy.ops.wm.read_factory_settings(use_empty=True)
    panel = bpy.context.scene.contact_edit_grasp
    panel.method, panel.max_iter, panel.weight_normal = "LM", 77, 3.0
    (tmp_path / "s.json").write_text(json.dumps({"max_iter": 120, "weight-prior": 2.5, "key": True}))

    def resolved(*argv):
        return cmd_grasp.resolve_solver(app.parser().parse_args(["solve", *map(str, argv)]))

    assert {k: v for k, v in resolved().items() if k in cmd_grasp.SOLVER_KEYS} == {
        "method": GRASP.method, "max_iter": GRASP.max_iter, "weight_distance": GRASP.weight_distance,
        "weight_normal": GRASP.weight_normal, "weight_prior": GRASP.weight_prior,
        "length_unit": GRASP.length_unit, "prior": GRASP.prior, "insert_keyframe": False}
    p = resolved("--use-panel")
    assert (p["method"], p["max_iter"], p["weight_normal"]) == ("LM", 77, 3.0)
    p = resolved("--use-panel", "--settings", tmp_path / "s.json", "--weight-prior", 4)
    assert (p["method"], p["max_iter"], p["weight_prior"], p["insert_keyframe"]) == ("LM", 120, 4.0, True)
    assert resolved("--settings", tmp_path / "s.json", "--only-bones", "wrist")["only_bones"] == "wrist"


def test_a_group_of_many_patches_transfers_with_its_members_and_pairs(tmp_path):
    """Ten pads grouped and transferred at once (the target's collection grows
    while items are added, which moves earlier items in memory): the group on
    the target lists exactly the new patches, each paired with its source."""
    from assets.contacts import default_patches
    from contact_edit_ext.contact_edit import AEPatch
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    hmesh = patches.surface(hand)
    pads = default_patches(hmesh, density=0.3)
    for name, (f, b, axis) in pads.items():
        patches.add_patch(hand, AEPatch.from_points(hmesh, f, b, axis=axis, name=name), name)
    assert len(hand.contact_edit.patches) >= 10
    path = tmp_path / "pads.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    loc = np.array(mug.location)
    out = tmp_path / "moved.blend"
    assert cli("transfer", path, "--source", "CE_Hand", "--target", "CE_Mug", "--patches", "all",
               "--start", *(loc + [-0.042, 0, 0.05]), "--toward", *(loc + [-0.042, 0.01, 0.05]),
               "--save-as", out) == 0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    new = list(mug.contact_edit.patches)
    assert len(new) == len(hand.contact_edit.patches) == len(pads)
    (group,) = mug.contact_edit.groups
    assert sorted(int(u) for u in group.members.split(",")) == sorted(it.uid for it in new)
    for it in new:
        _, src = patches.find(hand, it.paired_uid)
        assert src is not None and src.name == it.name and src.paired_uid == it.uid
        assert it.paired_object == hand and src.paired_object == mug
