# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): the Retarget panel in a real Blender 5.2 window under Xvfb
(gui_retarget.py, driven by gui_tools.sh with xdotool), on the small scene
scripts/retarget_demo.py writes with the bpy module (Blender 4.x cannot open
bpy 5.0 files, so 5.2 only; one version for CI time): Retarget invoked runs
as a modal job whose progress advances, Esc mid-run leaves the scene as it
was, a second run finishes with the baked action and its report.  Skipped
without a chroot, like test_real_blender.py.  Screenshots:
out/screenshots/5.2/retarget_*.png (docs/images has copies)."""
import json
import subprocess
import sys

import pytest

from test_real_blender import CHROOTS, NEWEST, ROOT, present, window_run  # noqa: F401

RANGE = (5, 28)          # 24 of the demo's 36 frames (CI time), reach to release


def rep_refine_threshold(rec):
    rep = rec["d"]["report"] or {}
    return (rep.get("refine") or {}).get("threshold")


@pytest.mark.parametrize("version", [NEWEST])
def test_retarget_panel_runs_cancels_and_bakes_in_a_real_window(version, chroot_zip, tmp_path):
    if version not in present:
        pytest.skip(f"no Blender {version} chroot at {CHROOTS[version][0]}")
    demo = subprocess.run([sys.executable, str(ROOT / "scripts" / "retarget_demo.py"), "--out",
                           str(tmp_path / "retarget_demo"), "--range", *map(str, RANGE)],
                          capture_output=True, text=True, timeout=120)
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    built = json.loads(demo.stdout[demo.stdout.index("{"):])
    rec = window_run(version, chroot_zip, tmp_path, "gui_retarget.py", shots="retarget_*.png",
                     state_name="retarget_state.json", timeout=240)
    setup = rec["setup"]
    assert setup["blender"].startswith(version)
    assert setup["source"] == "CE_SourceHand" and setup["target_rig"] == "CE_HandRig"
    assert setup["charts"] == built["charts"] and len(setup["charts"]) == 6          # palm + five fingers
    assert len(setup["markers"]) == len(built["markers"]) >= 10
    assert setup["rig_action"] is None
    assert rec["a"]["tab"] == "ContactEdit"

    # b. invoked: a modal job whose progress advances (several distinct steps sampled on its timer)
    assert rec["b_op"] == ["RUNNING_MODAL"]
    b = rec["b"]
    assert b["progress"]["running"] and b["progress"]["ticks"] >= 3 and b["modal"] in (True, None)
    assert len(b["samples"]) >= 3
    assert len({(s[1], s[2]) for s in b["samples"]}) >= 3

    # c. Esc mid-run: cancelled, the scene as it was, no report
    c = rec["c"]
    assert c["progress"]["result"] == "CANCELLED" and not c["progress"]["running"]
    assert c["modal"] in (False, None)
    assert c["rig_action"] is None and c["actions_same"] and c["pose_same"]
    assert c["frame"] == c["frame_before"]
    assert not c["report_written"]

    # d. the second run to the end: the baked action, Bezier keys on every channel, the report
    assert rec["d_op"] == ["RUNNING_MODAL"]
    assert rec["d_settings"]["rounds"] < 1000 and rec["d_settings"]["acc_threshold"] > 1.0   # the panel's own
    assert rep_refine_threshold(rec) == rec["d_settings"]["acc_threshold"]
    d = rec["d"]
    assert d["progress"]["result"] == "FINISHED", d
    assert {"pass 1 (root)", "pass 2 (all DOFs)"} <= set(d["labels"]), d["labels"]
    rep = d["report"]
    assert rep is not None and rep["operator"].lower().endswith("retarget_run")   # 5.2: CONTACT_EDIT_OT_...
    bake = rep["bake"]
    assert d["action"] == bake["action"] == "CE_HandRig_retarget"
    assert d["fcurves"] == bake["channels"] == rep["solve"]["dofs"] == 26
    assert d["keys"] == bake["keys"] and bake["keys_per_channel"] <= built["n_control"]
    assert d["bezier"]
    assert d["frame"] == d["frame_before"]                  # the run put the frame back
    assert rep["solve"]["frames"] == RANGE[1] - RANGE[0] + 1 and built["panel_frames"] == list(RANGE)
    assert rep["fit"]["max_abs_residual"] < 0.02
    assert d["last_report"].startswith("Retargeted")
    # the same hand with identity annotations: Blender's deform of the baked action puts the target
    # skin on the source hand (measured 0.19 mm max at the middle frame; the fit's 0.006 rad)
    assert d["skin_to_source_mm"]["max"] < 2.0, d["skin_to_source_mm"]
    assert rep["refine"]["clean"] and rep["refine"]["invalid_samples"] == 0
    assert rec["e"]["ui_type"] == "FCURVES" and rec["e"]["view_all"] == ["FINISHED"]
