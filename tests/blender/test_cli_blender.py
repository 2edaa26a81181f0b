# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): every ``contact_edit`` sub-command in real Blenders, as a
pipeline runs them, with the zip installed (no --factory-startup: it would
not load the extension).  Per Blender (one module fixture):

1. cli_scene.py writes the .blend files *in that Blender* (4.3 cannot open
   files saved by the bpy 5.0 module): the default scene, the same with the
   default contact set paired with the mug, that after the first stage of
   the staged solve (the wrist: ``solve`` through ``operators.cli.main``),
   and a small retargeting scene;
2. the real ``blender -b --command contact_edit`` entry: the second stage of
   the ``solve`` (every DOF; ``--save-as``), ``report`` of the solved copy
   (JSON on stdout between the markers) and a bad argument;
3. cli_batch.py, one Blender process calling the installed extension's
   ``operators.cli.main`` (what ``--command`` calls): ``--help``,
   ``contacts-from-pose``, ``transfer``, ``export`` -> ``import-dataset`` on
   a copy with the patches cleared, ``import-contacts`` from a per-vertex
   ``.npy`` map, ``check --update --save`` then ``check --junit``,
   ``simulate`` (the bundled mujoco-core) and ``retarget`` on a few frames;
   each writing sub-command once more with a bad argument (exit code 2, one
   line on stderr, the .blend untouched, no dataset written).

Every sub-command the extension registers (``app.COMMANDS``) must have run,
so a new one cannot be left out of this tier."""
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pytest

from test_real_blender import ALL, ROOT, _install, _run, present  # noqa: F401

HERE = ROOT / "tests" / "blender"
ENVELOPE = {"schema", "command", "ok", "exit_code", "file", "saved", "result"}
FAILED = {"schema", "command", "ok", "exit_code", "error"}
BEGIN, END = "---- contact_edit json begin ----", "---- contact_edit json end ----"
SET = "CE_Hand/CE_Mug"
RANGE = (8, 15)                 # retarget: 8 frames of the 36-frame scene (sequence frames 7-14)
# the batch runs: key -> (sub-command, the message its bad-argument twin must give)
BAD = {"contacts_from_pose_bad": ("contacts-from-pose", "no object called 'CE_Nothing' in the file"),
       "transfer_bad": ("transfer", "--patches: CE_Hand has no patch called 'pinky'"),
       "export_bad": ("export", "no object to export called 'CE_Nope' in the file"),
       "import_dataset_bad": ("import-dataset", "missing.npz: no such file"),
       "import_contacts_bad": ("import-contacts", "--source file needs --map-file FILE"),
       "check_bad": ("check", "--update stores the references in the .blend: add --save"),
       "simulate_bad": ("simulate", "no armature called 'Nope' in the file"),
       "retarget_bad": ("retarget", "--frame-start 10 --frame-end 5: not a frame range")}


@dataclass
class CliRun:
    """What one Blender did: the files, the ``--command`` runs, the batch record."""
    version: str
    dir: object
    scene: dict                 # cli_scene.py's RESULT
    solves: tuple               # the two solve envelopes (--out)
    report: dict                # the report envelope (stdout markers)
    bad: object                 # CompletedProcess of the bad solve
    bad_same: bool              # the .blend's mtime unchanged by it
    batch: dict                 # cli_batch.py's result.json


def _cli(blender, env, *args):
    return _run(blender, ["blender", "--background", "--command", "contact_edit", *map(str, args)], env, timeout=300)


def _python(blender, env, script, *args):
    return _run(blender, ["blender", "--background", "--python-exit-code", "1", "--python", str(HERE / script),
                          "--", *map(str, args)], env, timeout=600)


def _tail(r):
    return r.stdout[-3000:] + r.stderr[-3000:]


@pytest.fixture(scope="module", params=ALL)
def cli_run(request, chroot_zip, tmp_path_factory):
    version = request.param
    d = tmp_path_factory.mktemp(f"cli_{version}")
    blender, env = _install(version, chroot_zip, d)
    r = _python(blender, env, "cli_scene.py", d / "files", "--retarget")
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    assert r.returncode == 0 and lines, _tail(r)
    scene = json.loads(lines[-1][7:])
    f = {k: d / "files" / f"{k}.blend" for k in ("scene", "paired", "stage1", "retarget")}
    assert scene["stage1_code"] == 0 and all(p.is_file() for p in f.values()), scene
    # the staged solve, as make demo: wrist first (cli_scene.py, a copy), then every DOF from that copy
    paired_mtime = f["paired"].stat().st_mtime_ns
    solved = d / "files" / "solved.blend"
    r = _cli(blender, env, "solve", f["stage1"], "--armature", "CE_HandRig", "--prior", "REST", "--save-as", solved,
             "--out", d / "s2.json")
    assert r.returncode == 0, _tail(r)
    solves = tuple(json.loads(p.read_text()) for p in (d / "files" / "stage1.json", d / "s2.json"))
    r = _cli(blender, env, "report", solved)          # no --out: JSON between the markers, Blender's lines around
    assert r.returncode == 0 and END in r.stdout, _tail(r)
    report = json.loads(r.stdout[r.stdout.rindex(BEGIN) + len(BEGIN):r.stdout.rindex(END)])
    bad = _cli(blender, env, "solve", f["paired"], "--armature", "Nope", "--save")
    bad_same = f["paired"].stat().st_mtime_ns == paired_mtime
    (d / "batch").mkdir()
    cfg = d / "batch.json"
    cfg.write_text(json.dumps({"dir": str(d / "batch"), "files": {
        "scene": str(f["scene"]), "paired": str(f["paired"]), "solved": str(solved), "retarget": str(f["retarget"])}}))
    r = _python(blender, env, "cli_batch.py", cfg)
    assert r.returncode == 0 and (d / "batch" / "result.json").is_file(), _tail(r)
    batch = json.loads((d / "batch" / "result.json").read_text())
    return CliRun(version, d, scene, solves, report, bad, bad_same, batch)


def ok(env, command):
    """The result of a successful run's envelope, its shape checked."""
    assert set(env) == ENVELOPE and env["schema"] == 1, env.keys()
    assert env["command"] == command and env["ok"] is True and env["exit_code"] == 0, env
    return env["result"]


def batch_ok(run, key, command):
    rec = run.batch["runs"][key]
    assert rec["code"] == 0 and rec["stderr"] == [], (key, rec["code"], rec["stderr"][-5:])
    assert all(rec["same"].values()), rec["same"]        # the input .blend: only copies were saved
    return ok(rec["envelope"], command), rec["envelope"]


def test_every_registered_sub_command_runs(cli_run):
    """--help lists every registered sub-command; each ran once with success,
    and each that writes (a .blend or a dataset) once with a bad argument."""
    commands = cli_run.batch["commands"]                 # the installed extension's app.COMMANDS: name -> writes
    hlp = cli_run.batch["help"]
    assert hlp["code"] == 0 and hlp["text"].startswith("usage: contact_edit"), hlp
    listed = {ln.split()[0] for ln in hlp["text"].splitlines() if ln.startswith("    ") and ln.split()}
    assert set(commands) <= listed, (sorted(set(commands) - listed), hlp["text"][-2000:])
    runs = cli_run.batch["runs"]
    succeeded = {"solve", "report"} | {r["envelope"]["command"] for k, r in runs.items()
                                      if not k.endswith("_bad") and r["code"] == 0}
    failed = {"solve"} | {BAD[k][0] for k in runs if k.endswith("_bad")}
    assert succeeded == set(commands), sorted(set(commands) ^ succeeded)
    writing = {n for n, writes in commands.items() if writes} | {"export"}
    assert failed == writing, sorted(writing ^ failed)


def test_solve_and_report_through_the_command_entry(cli_run):
    s1, s2 = (ok(e, "solve") for e in cli_run.solves)
    assert s1["changed_bones"] == ["wrist"] and cli_run.solves[1]["saved"].endswith("solved.blend")
    rep = s2["report"]
    assert rep["status"] == "converged" and rep["prior"] == "rest"
    assert rep["contact_distance"]["mean"] < 0.003 and rep["contact_distance"]["mean"] < \
        0.5 * s1["report"]["contact_distance"]["mean"]
    assert rep["penetration"]["max_depth"] < 0.005 and rep["ferrari_canny"] > 0.05
    assert len(s2["changed_bones"]) >= 10 and "index.03" in s2["changed_bones"]
    r = ok(cli_run.report, "report")
    assert cli_run.report["saved"] is None
    (m,) = r["metrics"]
    assert m["status"] == "current pose" and m["object"] == "CE_Mug"
    assert abs(m["contact_distance"]["mean"] - rep["contact_distance"]["mean"]) < 1e-6      # float32 pose storage
    assert abs(m["ferrari_canny"] - rep["ferrari_canny"]) < 1e-9
    assert r["pair_sets"] == [{"hand": "CE_Hand", "armature": "CE_HandRig", "object": "CE_Mug", "patches": 10,
                               "pairs": cli_run.scene["pairs"]}]
    assert sum(p["paired_points"] for p in r["objects"]["CE_Hand"]) == cli_run.scene["pairs"]


def test_bad_argument_through_the_command_entry(cli_run):
    r = cli_run.bad
    assert r.returncode == 2, (r.returncode, _tail(r))
    assert r.stderr.strip().splitlines() == [
        "contact_edit solve: error: no armature called 'Nope' in the file (there are: CE_HandRig)"], r.stderr
    assert cli_run.bad_same


def test_bad_arguments_exit_2_and_write_nothing(cli_run):
    runs = cli_run.batch["runs"]
    for key, (command, message) in BAD.items():
        rec = runs[key]
        assert rec["code"] == 2, (key, rec["code"], rec["stderr"][-5:])
        (line,) = rec["stderr"]
        assert line.startswith(f"contact_edit {command}: error: ") and message in line, (key, line)
        env = rec["envelope"]                            # --out still gets the error envelope
        assert set(env) == FAILED and env["ok"] is False and env["exit_code"] == 2 and message in env["error"]
        assert rec["same"] and all(rec["same"].values()), (key, rec["same"])
    assert cli_run.batch["export_bad_written"] == []


def test_contacts_from_pose_on_the_solved_grasp(cli_run):
    r, env = batch_ok(cli_run, "contacts_from_pose", "contacts-from-pose")
    rep = r["report"]
    found = {p["name"]: p["pairs"] for p in rep["patches"]}
    assert {"wrist", "thumb.03", "index.03", "middle.03"} <= set(found)
    assert rep["pairs"] == sum(found.values()) and abs(rep["distance"] - 0.004) < 1e-6
    stored = {p["name"]: p for p in r["stored"]["CE_Hand"]}
    assert set(stored) == set(found)                     # the pads paired with the mug were replaced
    assert all(stored[n]["paired_with"] == "CE_Mug" and stored[n]["points"] >= found[n] for n in found)
    assert env["saved"].endswith("cfp.blend") and (cli_run.dir / "batch" / "cfp.blend").is_file()


def test_transfer_at_the_default_anchors(cli_run):
    """The index pad transferred by the command line at the mug anchors of
    assets/contacts.py lands on the patch the default contact set put there
    (the same core transfer, float32 storage)."""
    r, env = batch_ok(cli_run, "transfer", "transfer")
    (p,) = r["patches"]
    n = cli_run.batch["index_tip_points"]
    assert p["name"].startswith("index tip") and p["paired_with"] == "CE_Hand" and p["points"] == n
    assert r["pairs"] == p["pairs"] >= 0.95 * n and r["unpaired_points"] == n - p["pairs"]
    same = cli_run.batch["transfer_vs_default"]
    assert same["points"] == [n, n] and same["max_diff"] < 1e-6, same
    assert env["saved"].endswith("moved.blend")


def test_export_then_import_dataset_restores_the_patches(cli_run):
    r, _ = batch_ok(cli_run, "export", "export")
    d = cli_run.dir / "batch"
    assert r["written"] == [str(d / "dataset.json"), str(d / "dataset.npz")] and r["schema"] == 1
    assert r["metrics"]["patches"] == 20 and r["metrics"]["poses"] == 1
    (ps,) = r["pair_sets"]
    assert (ps["hand"], ps["object"], ps["n_pairs"]) == ("CE_Hand", "CE_Mug", cli_run.scene["pairs"])
    assert r["metrics"]["solves"]["CE_HandRig"]["status"] == "converged"
    b = cli_run.batch
    assert all(rows == [] for rows in b["state_cleared"].values())
    r, env = batch_ok(cli_run, "import_dataset", "import-dataset")
    assert (r["patches"], r["pairs"], r["objects"]) == (20, 10, ["CE_Hand", "CE_Mug"])
    assert env["saved"].endswith("reimported.blend")
    for name, rows in b["state_solved"].items():
        again = b["state_reimported"][name]
        assert [x["name"] for x in again] == [x["name"] for x in rows]
        for x, y in zip(rows, again):
            assert (x["arrays"], x["points"], x["paired_with"], x["color"]) == \
                (y["arrays"], y["points"], y["paired_with"], y["color"]), (name, x["name"])   # bit-identical
            ax, ay = dict(x["axis"]), dict(y["axis"])
            assert abs(ax.pop("start_angle") - ay.pop("start_angle")) < 1e-12 and ax == ay   # the angle: ~1 ulp


def test_import_contacts_from_a_vertex_map_file(cli_run):
    r, env = batch_ok(cli_run, "import_contacts", "import-contacts")
    want = cli_run.batch["contact_map"]
    assert want["inside"] > 30
    (region,) = r["regions"]
    assert r["patches"] == ["Capture"] and region["loops"] == 1 and region["missed"] == 0
    assert abs(region["area"] - want["area"]) < 1e-9 * max(1.0, want["area"]), (region["area"], want["area"])
    assert region["vertices"] == want["inside"] and region["points"] > 0
    assert cli_run.batch["imported_mug_patches"] == ["Capture"] and env["saved"].endswith("imported.blend")


def test_check_stores_references_then_passes_with_junit(cli_run):
    r, env = batch_ok(cli_run, "check_update", "check")
    chk = str(cli_run.dir / "batch" / "check.blend")
    assert r["mode"] == "update" and r["summary"]["updated"] == 1 and r["saved"] == [chk]
    (s,) = r["files"][0]["sets"]
    m = {k: v["now"] for k, v in s["metrics"].items()}
    assert s["name"] == SET and s["status"] == "updated"
    assert m["distance_mean"] < 0.003 and m["penetration"] < 0.005 and m["quality"] > 0.05
    r, env = batch_ok(cli_run, "check", "check")
    assert r["mode"] == "check" and env["saved"] is None
    assert r["summary"] == {"pass": 1, "regression": 0, "error": 0, "skipped": 0, "updated": 0}
    (s,) = r["files"][0]["sets"]
    assert s["status"] == "pass" and all(v["passed"] for v in s["metrics"].values() if "passed" in v)
    assert abs(s["metrics"]["distance_mean"]["now"] - m["distance_mean"]) < 1e-4
    xml = cli_run.dir / "batch" / "junit.xml"
    assert r["junit"] == str(xml)
    root = ET.parse(xml).getroot()
    suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
    (suite,) = suites
    (case,) = suite.findall("testcase")
    assert case.get("name") == SET and int(suite.get("tests")) == 1
    assert int(suite.get("failures", 0)) == 0 and int(suite.get("errors", 0)) == 0
    assert case.find("failure") is None and case.find("error") is None


def test_simulate_holds_the_solved_grasp(cli_run):
    r, env = batch_ok(cli_run, "simulate", "simulate")    # --require-hold: exit 0 only when held
    assert r["held"] is True and r["verdicts"] == {"close": "held", "settle": "held", "lift": "held"}
    rep = r["report"]
    lift = rep["phases"][2]
    assert lift["displacement_m"] < 0.01 and lift["contacts"] >= 6
    assert rep["object"] == "CE_Mug" and rep["armature"] == "CE_HandRig" and env["saved"] is None


def test_retarget_a_few_frames(cli_run):
    from contact_edit_ext.solvers.retarget.pipeline import RetargetResult
    r, env = batch_ok(cli_run, "retarget", "retarget")
    rep = r["report"]
    assert r["frames"] == list(RANGE) and rep["frames"] == list(RANGE) and rep["solve"]["frames"] == 8
    assert r["options"]["rounds"] == 2 and r["options"]["n_control"] == 6 and r["options"]["contact_mode"] == "GIVEN"
    assert rep["fit"]["n_control"] == 6 and rep["bake"]["keys"] > 0 and rep["bake"]["channels"] == 26
    assert rep["transfer"]["kept"] >= 0.7 * rep["transfer"]["source"] > 0
    assert r["action"] == rep["bake"]["action"] and r["target_rig"] == "CE_HandRig"
    assert env["saved"].endswith("retargeted.blend")
    back = RetargetResult.load(r["result"])
    assert back.theta.shape == (8, 26) and back.spline.n_control == 6
    # the identity retarget (the generating hand as target) recovers the generating motion on these frames
    truth = np.load(cli_run.dir / "files" / "retarget" / "motion.npz")["theta"][RANGE[0] - 1:RANGE[1]]
    rot = np.array([k == "rot" for k in back.kinds])
    assert np.abs(back.theta - truth)[:, rot].max() < 0.05
