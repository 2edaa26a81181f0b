# SPDX-License-Identifier: GPL-3.0-or-later
"""The batch driver (batch/): manifest validation, the local process pool
through ``python -m batch`` (a timed-out job retried, a usage error final),
Ray on a local 2-CPU instance over 20 jobs (solve + report on the default
objects, one deliberately failing), and the Flamenco job type compiled by
Node against a stand-in of the Manager's authoring API.

The test process never imports bpy: the paired .blend files are written by
``python -m batch.scenes`` in a subprocess, and the workers import bpy in
their own processes."""
import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from batch import BatchError, engines, manifest, results, scenes          # noqa: E402
from batch import worker as W                                            # noqa: E402

PY = sys.executable
FLAMENCO = ROOT / "batch" / "flamenco" / "contact_edit.js"
STAND_IN = pathlib.Path(__file__).with_name("flamenco_stand_in.js")
RIG = ["--armature", "CE_HandRig", "--hand", "CE_Hand"]


# ------------------------------------------------------------------ manifest
@pytest.fixture
def blends(tmp_path):
    for n in ("a", "b"):
        (tmp_path / f"{n}.blend").write_bytes(b"BLENDER")
    return tmp_path


def test_manifest_expands_jobs_and_matrix(blends):
    m = manifest.parse({"defaults": {"timeout_s": 30, "args": ["--x", 1]},
                        "jobs": [{"file": "a.blend", "command": "solve", "args": ["--method", "LM"]},
                                 {"id": "mine", "file": "a.blend", "command": "solve", "timeout_s": 5}],
                        "matrix": [{"files": ["a.blend", str(blends / "b.blend")],
                                    "runs": [{"command": "report"}, {"command": "solve", "id": "s"}]}]},
                       base=blends)
    ids = [j.id for j in m.jobs]
    assert ids == ["a:solve", "mine", "a:report", "b:report", "a:s", "b:s"]
    j = m.jobs[0]
    assert j.file == str((blends / "a.blend").resolve()) and j.args == ("--x", "1", "--method", "LM")
    assert j.timeout_s == 30 and m.jobs[1].timeout_s == 5
    assert j.argv("o.json") == ["solve", j.file, "--x", "1", "--method", "LM", "--out", "o.json"]
    # generated ids stay unique
    m2 = manifest.parse({"jobs": [{"file": "a.blend", "command": "report"}] * 3}, base=blends)
    assert [j.id for j in m2.jobs] == ["a:report", "a:report:1", "a:report:2"]
    assert manifest.parse({"jobs": [{"command": "report", "file": None}]}).jobs[0].argv("o") == \
        ["report", "--out", "o"]


@pytest.mark.parametrize("data, message", [
    ([], "must be a JSON object"),
    ({}, "has no jobs"),
    ({"schema": 2, "jobs": []}, "schema 2 is not supported"),
    ({"jobz": []}, "unknown key 'jobz'"),
    ({"jobs": [{"file": "a.blend"}]}, "job 1: \"command\" must be a contact_edit sub-command"),
    ({"jobs": [{"file": "a.blend", "command": "--solve"}]}, "sub-command name"),
    ({"jobs": [{"file": "a.txt", "command": "solve"}]}, "must be the path of a .blend file"),
    ({"jobs": [{"file": "missing.blend", "command": "solve"}]}, "missing.blend: no such file"),
    ({"jobs": [{"file": "a.blend", "command": "solve", "args": "--method LM"}]}, "must be a list"),
    ({"jobs": [{"file": "a.blend", "command": "solve", "args": ["--out", "x.json"]}]}, "leave out \"--out\""),
    ({"jobs": [{"file": "a.blend", "command": "solve", "args": [True]}]}, "string or a number"),
    ({"jobs": [{"file": "a.blend", "command": "solve", "timeout_s": 0}]}, "positive number of seconds"),
    ({"jobs": [{"id": "x", "file": "a.blend", "command": "solve"},
               {"id": "x", "file": "b.blend", "command": "report"}]}, "id 'x' is used twice"),
    ({"jobs": [{"file": "a.blend", "command": "solve", "args": ["--save"]},
               {"file": "a.blend", "command": "report"}]}, "--save rewrites"),
    ({"matrix": [{"files": [], "runs": [{"command": "report"}]}]}, "must not be empty"),
    ({"matrix": [{"files": ["a.blend"]}]}, "matrix entry 1: must be"),
])
def test_manifest_errors_say_what_to_fix(blends, data, message):
    with pytest.raises(BatchError) as e:
        manifest.parse(data, base=blends)
    assert message in str(e.value)
    from contact_edit_ext.contact_edit.errors import ContactEditError
    assert isinstance(e.value, ContactEditError)


def test_manifest_known_commands_and_files(blends, tmp_path):
    with pytest.raises(BatchError, match="unknown sub-command 'solv' \\(there are: report, solve\\)"):
        manifest.parse({"jobs": [{"file": "a.blend", "command": "solv"}]}, base=blends, known={"solve", "report"})
    m = manifest.parse({"jobs": [{"file": "/farm/x.blend", "command": "solve"}]}, check_files=False)
    assert m.jobs[0].file == "/farm/x.blend"
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(BatchError, match="not valid JSON"):
        manifest.load(tmp_path / "bad.json")
    with pytest.raises(BatchError, match="no such file"):
        manifest.load(tmp_path / "none.json")


def test_retry_rule_and_numeric_arrays():
    job = manifest.Job("j", "solve", None)
    book = engines._Book([job], retries=2)
    att = W.Attempt("j", "failed", 3, 0.1, "w").to_dict()
    assert book.record(att) and book.record(att)            # exit 3: two more tries
    assert not book.record(att)                             # then final
    assert [o.attempts for o in book.outcomes()] == [3]
    book = engines._Book([job], retries=2)
    assert not book.record(W.Attempt("j", "failed", 2, 0.1, "w").to_dict())    # usage errors are final
    book = engines._Book([job], retries=2)
    assert not book.record(W.Attempt("j", "failed", 1, 0.1, "w").to_dict())    # so are regressions
    book = engines._Book([job], retries=1)
    assert book.record(W.Attempt("j", "crashed", None, 0.1, "w").to_dict())
    assert not book.record(W.Attempt("j", "ok", 0, 0.1, "w").to_dict())
    assert book.outcomes()[0].status == "ok" and book.outcomes()[0].attempts == 2
    tree = {"report": {"theta": [0.1, 0.2], "status": "ok", "flags": [True, False]},
            "rows": [{"p": [[1, 2], [3, 4]]}], "ragged": [[1], [2, 3]]}
    got = dict(results.numeric_arrays(tree))
    assert set(got) == {"report.theta", "rows.0.p", "ragged.0", "ragged.1"}     # ragged: row by row
    assert got["rows.0.p"].shape == (2, 2)
    with pytest.raises(BatchError, match="unknown engine"):
        engines.run(manifest.Manifest(jobs=(job,)), engine="slurm")


# ------------------------------------------------------------------ the paired default scenes
@pytest.fixture(scope="module")
def paired(tmp_path_factory):
    import importlib.util
    if importlib.util.find_spec("bpy") is None:      # looked up, not imported: the subprocesses import it
        pytest.skip("the bpy module is not installed")
    out = tmp_path_factory.mktemp("batch_scenes")
    p = subprocess.run([PY, "-m", "batch.scenes", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_local_pool_cli_retries_timeouts_and_reports_failures(paired, tmp_path):
    mug = paired["CE_Mug"]
    m = {"jobs": [{"id": "mug-solve", "file": mug, "command": "solve", "args": RIG + ["--method", "LM"]},
                  {"id": "too-slow", "file": mug, "command": "solve", "args": RIG, "timeout_s": 0.3},
                  {"id": "bad-flag", "file": mug, "command": "solve", "args": ["--method", "NOPE"]},
                  {"id": "mug-report", "file": mug, "command": "report", "args": ["--no-metrics"]}]}
    (tmp_path / "m.json").write_text(json.dumps(m))
    out, npz = tmp_path / "r.json", tmp_path / "r.npz"
    p = subprocess.run([PY, "-m", "batch", str(tmp_path / "m.json"), "--out", str(out), "--npz", str(npz),
                        "--workers", "2", "--retries", "2"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr[-2000:]                 # some jobs failed: reported, not fatal
    r = json.loads(out.read_text())
    jobs = {j["id"]: j for j in r["jobs"]}
    assert r["engine"] == "local" and r["counts"] == {"ok": 2, "failed": 1, "timeout": 1, "crashed": 0}
    slow = jobs["too-slow"]
    assert slow["status"] == "timeout" and slow["attempts"] == 3          # 1 + 2 retries
    assert [t["status"] for t in slow["tries"]] == ["timeout"] * 3 and "0.3 s" in slow["error"]
    bad = jobs["bad-flag"]
    assert bad["exit_code"] == 2 and bad["attempts"] == 1 and "NOPE" in bad["error"]
    assert r["tries"] == 1 + 3 + 1 + 1
    rep = jobs["mug-solve"]["result"]["report"]
    assert rep["status"] == "converged" and rep["contact_distance"]["mean"] < 0.004
    z = np.load(npz)
    assert np.array_equal(z["mug-solve/report.theta"], rep["theta"]) and z["mug-solve/report.theta"].shape == (26,)
    assert list(z["job_id"]) == ["mug-solve", "too-slow", "bad-flag", "mug-report"]
    assert list(z["attempts"]) == [1, 3, 1, 1]
    hand = jobs["mug-report"]["result"]["objects"]["CE_Hand"]
    assert len(hand) == 10 and all(row["paired_with"] == "CE_Mug" for row in hand)
    assert "batch: too-slow: timeout" in p.stderr
    test_local_pool_cli_retries_timeouts_and_reports_failures.theta = rep["theta"]


def test_cli_usage_errors_write_nothing(tmp_path):
    (tmp_path / "m.json").write_text(json.dumps({"jobs": [{"file": "gone.blend", "command": "solve"}]}))
    out = tmp_path / "r.json"
    p = subprocess.run([PY, "-m", "batch", str(tmp_path / "m.json"), "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and not out.exists()
    assert p.stderr.strip().splitlines()[-1].startswith("batch: error: job 1: gone.blend: no such file")
    p = subprocess.run([PY, "-m", "batch", str(tmp_path / "m.json"), "--out", str(out), "--workers", "0",
                        "--no-check-files"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--workers must be at least 1" in p.stderr and not out.exists()


SHIM = """#!/bin/sh
# stand-in for a Blender binary: `blender -b [-y] --command contact_edit ARGS` through the bpy module's entry
[ "$1" = "-b" ] || {{ echo "unexpected arguments: $*" >&2; exit 99; }}
shift
[ "$1" = "-y" ] && shift
[ "$1 $2" = "--command contact_edit" ] || {{ echo "unexpected arguments: $*" >&2; exit 99; }}
shift 2
exec {py} -c 'import sys; sys.path.insert(0, "{root}"); from batch import extension; ext = extension(); \
import bpy; ext.register(); from contact_edit_ext.operators.cli import main; sys.exit(main(sys.argv[1:]))' "$@"
"""


def test_blender_binary_workers(paired, tmp_path):
    """--blender: one subprocess per job (here a shim running the same entry
    as `blender -b --command contact_edit`), its exit code and JSON read back;
    a binary that cannot start is a crashed try, retried."""
    shim = tmp_path / "blender"
    shim.write_text(SHIM.format(py=PY, root=ROOT))
    shim.chmod(0o755)
    mug = paired["CE_Mug"]
    m = manifest.parse({"jobs": [{"id": "rep", "file": mug, "command": "report", "args": ["--no-metrics"]},
                                 {"id": "bad", "file": mug, "command": "solve", "args": ["--hand", "CE_Nope"]},
                                 {"id": "slow", "file": mug, "command": "solve", "args": RIG, "timeout_s": 1.0}]})
    res = engines.run(m, engine="local", workers=2, retries=0, blender=str(shim))
    assert res.by_id("rep").ok and len(res.by_id("rep").result["objects"]["CE_Hand"]) == 10
    bad = res.by_id("bad")
    assert (bad.status, bad.exit_code, bad.attempts) == ("failed", 2, 1) and "CE_Nope" in bad.error
    slow = res.by_id("slow")
    assert slow.status == "timeout" and "Blender was stopped" in slow.error and slow.seconds < 10
    res = engines.run(manifest.Manifest(jobs=m.jobs[:1]), engine="local", workers=1, retries=1,
                      blender=str(tmp_path / "no-blender"))
    o = res.outcomes[0]
    assert (o.status, o.attempts) == ("crashed", 2) and "cannot start Blender" in o.error


# ------------------------------------------------------------------ Ray
@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(ROOT)}})
    yield ray
    ray.shutdown()


def test_ray_runs_20_jobs_with_one_failing(paired, ray_local, tmp_path):
    data = scenes.manifest(paired, methods=("LM",), reports=((), ("--no-metrics",)))
    m = manifest.parse(data)
    assert len(m) == 20
    res = engines.run(m, engine="ray", workers=2, retries=1)
    assert res.engine == "ray" and res.workers == 2
    c = res.counts()
    assert c == {"ok": 19, "failed": 1, "timeout": 0, "crashed": 0}, res.to_dict()["failures"]
    bad = res.by_id("missing-hand")
    assert bad.exit_code == 2 and bad.attempts == 1 and "CE_NoSuchHand" in bad.error
    assert sum(o.attempts for o in res.outcomes) == 20                  # nothing needed a retry
    assert len({o.worker for o in res.outcomes}) == 2                   # both actors served jobs
    for name in paired:
        s = scenes.stem(name)
        solve = res.by_id(f"{s}:solve:LM").result["report"]
        rest = res.by_id(f"{s}:report").result["metrics"][0]            # the file's rest pose
        assert solve["status"] == "converged", s
        assert solve["contact_distance"]["mean"] < 0.006, s
        assert solve["contact_distance"]["mean"] < 0.05 * rest["contact_distance"]["mean"], s
        rows = res.by_id(f"{s}:report:no-metrics").result["objects"]["CE_Hand"]
        assert len(rows) == (3 if name == "CE_Scissors" else 10) and {r["paired_with"] for r in rows} == {name}
    assert res.by_id("default:report").result["pair_sets"] == []
    # the same job on the local pool gave the same pose (to BLAS rounding: 1e-12 rad seen)
    theta = getattr(test_local_pool_cli_retries_timeouts_and_reports_failures, "theta", None)
    if theta is not None:
        assert np.abs(np.subtract(res.by_id("mug:solve:LM").result["report"]["theta"], theta)).max() < 1e-8
    d = res.to_dict()
    assert d["failures"] == [{"id": "missing-hand", "status": "failed", "exit_code": 2, "attempts": 1,
                              "error": bad.error}]
    z = res.arrays()
    assert all(z[f"{scenes.stem(n)}:solve:LM/report.theta"].shape == (26,) for n in paired)
    res.write_npz(tmp_path / "r.npz")
    assert set(np.load(tmp_path / "r.npz").files) == set(z)


# ------------------------------------------------------------------ Flamenco
NODE = shutil.which("node")


def _compile(tmp_path, settings):
    (tmp_path / "settings.json").write_text(json.dumps(settings))
    return subprocess.run([NODE, str(STAND_IN), str(FLAMENCO), str(tmp_path / "settings.json")],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.skipif(NODE is None, reason="node is not installed")
def test_flamenco_job_type_compiles_the_same_jobs(tmp_path):
    data = {"defaults": {"args": ["--quiet-flag"]},
            "jobs": [{"file": "mug.blend", "command": "solve", "args": RIG + ["--method", "LM", "--max-iter", 50]},
                     {"id": "r", "file": "/abs/box.blend", "command": "report"}],
            "matrix": [{"files": ["mug.blend", "rock.blend"], "runs": [{"command": "report"},
                                                                      {"command": "check", "id": "c"}]}]}
    expect = manifest.parse(data, base="/farm/scenes", check_files=False).jobs
    p = _compile(tmp_path, {"manifest": json.dumps(data), "base_dir": "/farm/scenes",
                            "results_dir": "/farm/out", "chunk_size": 2})
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["label"] == "ContactEdit Batch"
    tasks = out["tasks"]
    assert [len(t["commands"]) for t in tasks] == [2, 2, 2] and {t["type"] for t in tasks} == {"blender"}
    assert len({t["name"] for t in tasks}) == 3
    cmds = [c for t in tasks for c in t["commands"]]
    assert len(cmds) == len(expect) == 6
    for c, job in zip(cmds, expect):
        prm = c["parameters"]
        assert c["name"] == "blender-render" and prm["exe"] == "{blender}" and prm["exeArgs"] == "{blenderArgs}"
        # Flamenco runs {exe} {exeArgs} {argsBefore} {blendfile} {args}: the same argv as the batch driver
        out_json = f"/farm/out/{job.id.replace(':', '_')}.json"
        argv = ["blender", "-b"] + prm["argsBefore"] + [prm["blendfile"]] + prm["args"]   # -b from {blenderArgs}
        assert argv == W.blender_argv("blender", job, out_json)
    # one job per task by default, named after the job
    p = _compile(tmp_path, {"manifest": json.dumps(data), "results_dir": "/farm/out"})
    assert [t["name"] for t in json.loads(p.stdout)["tasks"]][:2] == ["contact_edit-mug:solve", "contact_edit-r"]


@pytest.mark.skipif(NODE is None, reason="node is not installed")
def test_flamenco_tasks_run_and_gather(paired, tmp_path):
    """The compiled commands, run as a Flamenco Worker would ({exe} {exeArgs}
    {argsBefore} {blendfile} {args}, with a Blender stand-in), leave envelopes
    that batch.gather turns into the driver's results."""
    from batch import gather
    shim = tmp_path / "blender"
    shim.write_text(SHIM.format(py=PY, root=ROOT))
    shim.chmod(0o755)
    data = {"jobs": [{"id": "mug/report", "file": "mug.blend", "command": "report", "args": ["--no-metrics"]},
                     {"id": "bad", "file": "mug.blend", "command": "solve", "args": ["--hand", "CE_Nope"]},
                     {"id": "never-ran", "file": "box.blend", "command": "report"}]}
    base, out_dir = str(pathlib.Path(paired["CE_Mug"]).parent), tmp_path / "results"
    out_dir.mkdir()
    p = _compile(tmp_path, {"manifest": json.dumps(data), "base_dir": base, "results_dir": str(out_dir)})
    assert p.returncode == 0, p.stderr
    cmds = [c["parameters"] for t in json.loads(p.stdout)["tasks"] for c in t["commands"]][:2]
    procs = [subprocess.Popen([str(shim), "-b", "-y"] + c["argsBefore"] + [c["blendfile"]] + c["args"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for c in cmds]
    codes = [pr.wait(timeout=120) for pr in procs]
    assert codes == [0, 2], [pr.stderr.read()[-1000:] for pr in procs]
    (tmp_path / "m.json").write_text(json.dumps({**data, "base": base}))
    res = gather.gather(manifest.load(tmp_path / "m.json"), out_dir)
    assert [o.status for o in res.outcomes] == ["ok", "failed", "crashed"]
    assert res.by_id("mug/report").result["objects"]["CE_Hand"][0]["paired_with"] == "CE_Mug"
    assert res.by_id("bad").exit_code == 2 and "CE_Nope" in res.by_id("bad").error
    assert "missing" in res.by_id("never-ran").error
    assert gather.result_name("mug/report") == "mug_report.json"


@pytest.mark.skipif(NODE is None, reason="node is not installed")
@pytest.mark.parametrize("settings, message", [
    ({"results_dir": "/o"}, "setting manifest is required"),
    ({"manifest": "{nope", "results_dir": "/o"}, "manifest: not valid JSON"),
    ({"manifest": json.dumps({"jobs": [{"command": "solve"}]}), "results_dir": "/o"}, "must be the path of a .blend"),
    ({"manifest": json.dumps({"jobs": [{"file": "a.blend", "command": "solve", "args": ["--out", "x"]}]}),
      "results_dir": "/o"}, "leave out \"--out\""),
    ({"manifest": json.dumps({"schema": 3, "jobs": []}), "results_dir": "/o"}, "schema 3 is not supported"),
])
def test_flamenco_job_type_rejects_bad_manifests(tmp_path, settings, message):
    p = _compile(tmp_path, settings)
    assert p.returncode == 1 and message in p.stderr and not p.stdout
