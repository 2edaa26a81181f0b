# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): Solve Frame Range (issue 14) in a real Blender window under Xvfb:
progress frame by frame, Esc mid-run puts the rig back, a second run keys
all 60 frames from the keyed default contacts (tests/blender/gui_animation.py).
The scene is written by tests/blender/anim_scene.py with the bpy module
(Blender 4.x cannot open it: the newest Blender present runs it).  Skipped
without a Blender, like test_real_blender.py.  Screenshot:
out/screenshots/<version>/anim_result.png."""
import subprocess
import sys

import pytest

from test_real_blender import NEWEST, ROOT, present, window_run  # noqa: F401


@pytest.mark.parametrize("version", [NEWEST])
def test_solve_frame_range_progresses_cancels_and_keys_in_a_real_window(version, chroot_zip, tmp_path):
    if version not in present or tuple(map(int, version.split("."))) < (5, 0):
        pytest.skip("needs a Blender 5.x (the scene is written by the bpy 5.0 module)")
    made = subprocess.run([sys.executable, str(ROOT / "tests" / "blender" / "anim_scene.py"),
                           str(tmp_path / "anim_scene.blend")], capture_output=True, text=True, timeout=180)
    assert made.returncode == 0, made.stdout[-2000:] + made.stderr[-2000:]
    rec = window_run(version, chroot_zip, tmp_path, "gui_animation.py", shots="anim_*.png",
                     state_name="animation_state.json", timeout=420)
    setup = rec["setup"]
    assert setup["blender"].startswith(version) and setup["rig_action"] is None and setup["range"] == [1, 60]

    # b. the modal job advances frame by frame
    assert rec["b_op"] == ["RUNNING_MODAL"]
    b = rec["b"]
    assert b["progress"]["running"] and b["progress"]["done"] >= 3 and b["modal"] in (True, None)
    assert len({s[2] for s in b["samples"]}) >= 3                      # several distinct frame counts sampled

    # c. Esc: cancelled, the rig and the frame as before, no report
    c = rec["c"]
    assert c["progress"]["result"] == "CANCELLED" and not c["progress"]["running"]
    assert c["modal"] in (False, None)
    assert c["rig_action"] is None and c["actions_same"] and c["pose_same"]
    assert c["frame"] == c["frame_before"] and not c["report_written"]

    # d. the whole range with the panel's own (warm-start) settings
    assert rec["d_settings"]["warm_iterations"] > 0
    assert rec["d_op"] == ["RUNNING_MODAL"]
    d = rec["d"]
    assert d["progress"]["result"] == "FINISHED", d["progress"]
    assert d["keyed_frames"] == [float(f) for f in range(1, 61)]
    assert d["frame"] == d["frame_before"]
    rep = d["report"]
    assert rep["frames"] == list(range(1, 61)) and rep["solved_frames"] == 60
    assert d["prior_frames"] == [None] + list(range(1, 60))                # frame f starts from f - 1
    assert rep["contact_distance_mean"] < 0.004 and rep["max_joint_jump"] < 0.1
