# SPDX-License-Identifier: GPL-3.0-or-later
"""``contact_edit check``: references stored with --update --save, an
unchanged file passes, a rig with a shorter index finger is caught (JSON and
JUnit name the set and the metric), tolerances stored in the file are
honoured and overridden by the command line, a directory gives one JUnit
testsuite per file, and usage errors exit 2 without writing the .blend."""
import json
import pathlib
import shutil
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from contact_edit_ext.operators.cli import app             # noqa: E402
from contact_edit_ext.operators.store import references     # noqa: E402
from contact_edit_ext.solvers.defaults import GRASP         # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))                               # assets.contacts
SCENE = ROOT / "assets" / "default_scene.blend"
SET = "CE_Hand/CE_Mug"
pytestmark = pytest.mark.usefixtures("registered")


def cli(*argv):
    return app.main([str(a) for a in argv])


def envelope(path):
    return json.loads(path.read_text())


def pose_channels(arm_name="CE_HandRig"):
    arm = bpy.data.objects[arm_name]
    return np.array([[*pb.location, *pb.rotation_quaternion, *pb.rotation_euler] for pb in arm.pose.bones])


def shorten_finger(src, dst, bones=("index.01", "index.02", "index.03"), factor=0.8):
    """The rig edited: the index finger's bones scaled to ``factor`` of their
    length in edit mode (connected children follow), saved as ``dst``."""
    bpy.ops.wm.open_mainfile(filepath=str(src))
    arm = bpy.data.objects["CE_HandRig"]
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for name in bones:
        eb = arm.data.edit_bones[name]
        eb.tail = eb.head + (eb.tail - eb.head) * factor
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.wm.save_as_mainfile(filepath=str(dst))
    return dst


@pytest.fixture(scope="module")
def scenes(registered, tmp_path_factory):
    """clean.blend: the default scene with the default mug pairs and its
    reference stored by ``check --update --save --tol-quality 0.01``;
    short.blend: the same with the index finger 0.8 as long."""
    from assets.contacts import default_mug_pairs
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    d = tmp_path_factory.mktemp("check")
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    mug_obj, hand = bpy.data.objects["CE_Mug"], bpy.data.objects["CE_Hand"]
    mug = bridge.surface_mesh(mug_obj)
    patches.store_pairs(hand, mug_obj, default_mug_pairs(bridge.surface_mesh(hand), mug, mug_obj.location))
    clean = d / "clean.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(clean))
    before = pose_channels()
    out = d / "update.json"
    assert cli("check", clean, "--update", "--save", "--tol-quality", "0.01", "--out", out) == 0
    env = envelope(out)
    short = shorten_finger(clean, d / "short.blend")
    return {"dir": d, "clean": clean, "short": short, "update": env, "rest": before}


def test_update_stores_the_reference_in_the_file(scenes):
    env = scenes["update"]
    assert env["ok"] and env["exit_code"] == 0 and env["saved"] == [str(scenes["clean"])]
    res = env["result"]
    assert res["mode"] == "update" and res["summary"]["updated"] == 1
    (s,) = res["files"][0]["sets"]
    assert s["name"] == SET and s["status"] == "updated"
    # the default wrap: contacts within millimetres, little penetration, force closure
    m = {k: v["now"] for k, v in s["metrics"].items()}
    assert m["distance_mean"] < 0.004 and m["penetration"] < 0.005 and m["quality"] > 0.05
    bpy.ops.wm.open_mainfile(filepath=str(scenes["clean"]))
    refs = references.read(bpy.context.scene)
    assert refs.tolerances == {"quality": 0.01}                     # only the one given
    ref = refs.sets[SET]
    assert (ref.skin, ref.armature, ref.object) == ("CE_Hand", "CE_HandRig", "CE_Mug")
    assert ref.metrics == m
    assert set(ref.settings) == {"method", "max_iter", "weight_distance", "weight_normal", "weight_prior",
                                 "length_unit"}
    assert ref.settings.pop("method") == GRASP.method
    assert ref.settings == pytest.approx({k: getattr(GRASP, k) for k in ref.settings}, rel=1e-6)  # float32 props
    arm = bpy.data.objects["CE_HandRig"]
    assert set(ref.pose) == {pb.name for pb in arm.pose.bones}
    q = np.array([ref.pose[b].rotation for b in ref.pose])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # --update leaves the solved pose in the file: it differs from the rest pose it started from
    assert np.abs(pose_channels() - scenes["rest"]).max() > 0.3


def test_unchanged_file_passes_and_is_left_as_it_was(scenes, tmp_path):
    clean = scenes["clean"]
    mtime = clean.stat().st_mtime_ns
    bpy.ops.wm.open_mainfile(filepath=str(clean))
    arm = bpy.data.objects["CE_HandRig"]
    arm.pose.bones["index.02"].rotation_euler = (0.7, 0.0, 0.0)    # an artist's edit since the reference
    del arm["contact_edit_report"]
    pose, last = pose_channels(), list(arm["contact_edit_last_solution"])
    out, xml = tmp_path / "c.json", tmp_path / "ci" / "report.xml"
    assert cli("check", "--out", out, "--junit", xml) == 0       # the file Blender has open
    env = envelope(out)
    assert env["ok"] and env["saved"] is None and env["result"]["summary"]["pass"] == 1
    (s,) = env["result"]["files"][0]["sets"]
    assert s["status"] == "pass" and s["message"] == ""
    assert set(s["metrics"]) == {"pose", "location", "distance_mean", "distance_max", "penetration", "quality"}
    for name, c in s["metrics"].items():
        assert c["passed"] and set(c) >= {"reference", "now", "change", "tolerance"}
        assert abs(c["change"]) <= 0.01 * c["tolerance"], name    # a deterministic re-solve
    assert s["metrics"]["quality"]["tolerance"] == 0.01             # the file's tolerance
    root = ET.parse(xml).getroot()
    assert root.tag == "testsuites" and root.get("tests") == "1" and root.get("failures") == "0"
    (case,) = root.iter("testcase")
    assert case.get("name") == SET and case.find("failure") is None and case.find("error") is None
    # the check starts from the rest pose, whatever the pose was; nothing saved, and the
    # scene as it was: the edited pose, the solve's last solution, no report
    assert clean.stat().st_mtime_ns == mtime
    assert np.array_equal(pose_channels(), pose)
    assert list(arm["contact_edit_last_solution"]) == last and "contact_edit_report" not in arm


def test_a_shorter_finger_is_caught(scenes, tmp_path):
    short = scenes["short"]
    out, xml = tmp_path / "r.json", tmp_path / "r.xml"
    assert cli("check", short, "--out", out, "--junit", xml) == 1
    env = envelope(out)
    assert env["ok"] is False and env["exit_code"] == 1
    (s,) = env["result"]["files"][0]["sets"]
    assert s["name"] == SET and s["status"] == "regression"
    pose = s["metrics"]["pose"]
    assert not pose["passed"] and pose["change"] > 5 * pose["tolerance"]
    assert pose["detail"].startswith("bone index.")                  # the finger that changed
    assert "pose" in s["message"]
    root = ET.parse(xml).getroot()
    assert root.get("failures") == "1" and root.get("errors") == "0"
    case = root.find("testsuite/testcase")
    assert case.get("name") == SET
    fail = case.find("failure")
    assert fail.get("type") == "regression" and "pose" in fail.get("message")
    assert "pose: FAIL" in fail.text


def test_tolerances_stored_in_the_file_and_on_the_command_line(scenes, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=str(scenes["short"]))
    refs = references.read(bpy.context.scene)
    refs.tolerances["pose"] = 0.3                                  # an artist's looser file tolerance
    references.write(bpy.context.scene, refs)
    loose = tmp_path / "loose.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(loose))
    out = tmp_path / "t.json"
    assert cli("check", loose, "--set", SET, "--out", out) == 0
    tol = envelope(out)["result"]["files"][0]["tolerances"]
    assert tol["pose"] == 0.3 and tol["quality"] == 0.01
    assert cli("check", loose, "--tol-pose", "0.05", "--out", out) == 1  # the command line wins
    (s,) = envelope(out)["result"]["files"][0]["sets"]
    assert s["metrics"]["pose"]["tolerance"] == 0.05 and not s["metrics"]["pose"]["passed"]


def test_a_directory_one_testsuite_per_file(scenes, tmp_path):
    d = tmp_path / "scenes"
    d.mkdir()
    shutil.copy(scenes["clean"], d / "b_clean.blend")
    shutil.copy(scenes["short"], d / "a_short.blend")
    (d / "notes.txt").write_text("not a scene")
    out, xml = tmp_path / "d.json", tmp_path / "d.xml"
    assert cli("check", d, "--out", out, "--junit", xml) == 1
    res = envelope(out)["result"]
    assert [f["file"] for f in res["files"]] == [str(d / "a_short.blend"), str(d / "b_clean.blend")]
    assert [f["sets"][0]["status"] for f in res["files"]] == ["regression", "pass"]
    root = ET.parse(xml).getroot()
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == ["a_short.blend", "b_clean.blend"]
    assert [s.get("failures") for s in suites] == ["1", "0"] and root.get("tests") == "2"


def test_a_set_that_is_gone_is_a_regression(scenes, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=str(scenes["clean"]))
    bpy.data.objects.remove(bpy.data.objects["CE_Mug"])             # its pairs go with it
    gone = tmp_path / "gone.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(gone))
    out = tmp_path / "g.json"
    assert cli("check", gone, "--out", out) == 1
    (s,) = envelope(out)["result"]["files"][0]["sets"]
    assert s["status"] == "regression" and "gone" in s["message"] and "CE_Mug" in s["message"]


def test_usage_errors_exit_2_and_write_nothing(scenes, tmp_path, capsys):
    clean = scenes["clean"]
    mtimes = {p: p.stat().st_mtime_ns for p in scenes["dir"].glob("*.blend")}
    out = tmp_path / "u.json"
    cases = [(["check", clean, "--update"], "--save"),                   # --update needs --save
             (["check", clean, "--save"], "only with --update"),
             (["check", scenes["dir"], "--update", "--save-as", tmp_path / "x.blend"], "one file"),
             (["check", tmp_path / "missing.blend"], "no such file"),
             (["check", tmp_path / "nowhere"], "no such file"),
             (["check", tmp_path], "no .blend files"),
             (["check", clean, "--tol-pose", "-1"], ">= 0"),
             (["check", clean, "--tol-distance", "x"], "--tol-distance"),
             (["check", clean, "--set", "CE_Hand/CE_Box"], SET),          # names the sets there are
             (["check", scenes["dir"], "--update", "--save", "--set", SET, "CE_Hand/CE_Box"], "CE_Box"),
             (["check", SCENE], "no stored references")]
    for argv, words in cases:
        capsys.readouterr()
        assert cli(*argv, "--out", out) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("contact_edit check: error:") and words in err[0], (argv, err)
        env = envelope(out)
        assert env["ok"] is False and env["exit_code"] == 2
    assert {p: p.stat().st_mtime_ns for p in scenes["dir"].glob("*.blend")} == mtimes and clean in mtimes
    assert not (tmp_path / "x.blend").exists()
    assert cli("check", "--help") == 0
    text = capsys.readouterr().out
    assert "FILE.blend|DIR" in text and "--tol-penetration" in text and "--junit" in text


def test_damaged_or_newer_references_are_named(scenes, tmp_path, capsys):
    bpy.ops.wm.open_mainfile(filepath=str(scenes["clean"]))
    for raw, words in (("{not json", "not valid JSON"), (json.dumps({"schema": 99, "sets": {}}), "newer")):
        bpy.context.scene[references.KEY] = raw
        capsys.readouterr()
        assert cli("check") == 3                                     # nothing solved
        (err,) = capsys.readouterr().err.strip().splitlines()
        assert err.startswith("contact_edit check: error:") and words in err
