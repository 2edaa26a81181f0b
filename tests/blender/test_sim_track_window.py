# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): Track Motion (ContactMPC) in a real Blender 5.2 window under
Xvfb (gui_sim_track.py, driven by gui_tools.sh with xdotool), on the scene
scripts/retarget_demo.py writes with the bpy module (frames 10-21; 5.2
only: 4.x cannot open bpy 5.0 files).  Invoked from the 3D view the job
runs on its timer with advancing progress, Esc mid-run leaves the scene as
it was, a second short run bakes the rig and the mug and writes the report.
Skipped without a chroot, like test_real_blender.py.  Screenshots:
out/screenshots/5.2/track_*.png."""
import json
import subprocess
import sys

import pytest

from test_real_blender import CHROOTS, NEWEST, ROOT, present, window_run  # noqa: F401

RANGE = (10, 21)


@pytest.mark.parametrize("version", [NEWEST])
def test_track_motion_runs_cancels_and_bakes_in_a_real_window(version, chroot_zip, tmp_path):
    if version not in present:
        pytest.skip(f"no Blender {version} chroot at {CHROOTS[version][0]}")
    demo = subprocess.run([sys.executable, str(ROOT / "scripts" / "retarget_demo.py"), "--out",
                           str(tmp_path / "retarget_demo"), "--range", *map(str, RANGE)],
                          capture_output=True, text=True, timeout=120)
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    rec = window_run(version, chroot_zip, tmp_path, "gui_sim_track.py", shots="track_*.png",
                     state_name="sim_track_state.json", timeout=240)
    setup = rec["setup"]
    assert setup["blender"].startswith(version) and setup["retarget"] == ["FINISHED"]
    assert setup["before"]["rig_action"] == "CE_HandRig_retarget"
    # a. invoked: a modal job whose tracking progress advances
    assert rec["a_op"] == ["RUNNING_MODAL"]
    a = rec["a"]
    assert a["progress"]["running"] and a["modal"] in (True, None) and a["progress"]["ticks"] >= 3
    done = [s[2] for s in a["samples"] if s[1] == "tracking"]
    assert len(set(done)) >= 2 and done == sorted(done) and 0 < done[-1] < a["samples"][-1][3]
    # b. Esc: cancelled, everything as before, no report
    b = rec["b"]
    assert b["progress"]["result"] == "CANCELLED" and not b["progress"]["running"]
    assert b["modal"] in (False, None) and all(b["same"].values()), b["same"]
    assert not b["report_written"]
    # c. the short run to the end: the tracked actions and the report
    assert rec["c_op"] == ["RUNNING_MODAL"]
    c = rec["c"]
    assert c["progress"]["result"] == "FINISHED", c
    assert c["labels"][:2] == ["reading the object's motion", "tracking"] and "baking" in c["labels"]
    assert c["state"]["rig_action"] == "CE_HandRig_tracked" and c["state"]["mug_action"] == "CE_Mug_tracked"
    assert "CE_HandRig_retarget" in c["state"]["actions"]
    rep = c["report"]
    assert rep is not None and rep["operator"] == "contact_edit.sim_track_motion"
    assert rep["settings"]["samples"] == 8 and rep["settings"]["slowdown"] == 2.0
    assert rep["frames"] == list(RANGE) and rep["bake"]["first"] == RANGE[0]
    assert 0.0 <= rep["ttf"]["percent"] <= 100.0 and rep["pairs"] > 6
    assert c["last_report"].startswith("Tracked")
    json.dumps(rec)          # the records are plain JSON
