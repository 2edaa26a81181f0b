# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): the MuJoCo live preview in a real Blender 4.3 / 5.2 window
under Xvfb (gui_sim_live.py, driven by gui_tools.sh with xdotool): invoked in
the 3D view it steps the simulation on its timer (simulated time advances,
the hand and the mug move), Esc stops it and restores the pose bones and the
mug exactly.  The software renderer is slow, so real-time speed is not
asserted.  Skipped without a chroot, like test_real_blender.py.
Screenshots: out/screenshots/<version>/sim_panel.png (docs/images has
copies as sim_panel_<version>.png)."""
import pytest

from test_real_blender import ALL, window_run  # noqa: F401


@pytest.mark.parametrize("version", ALL)        # issue 13: the live preview in both Blenders
def test_live_preview_runs_and_esc_restores_in_a_real_window(version, chroot_zip, tmp_path):
    rec = window_run(version, chroot_zip, tmp_path, "gui_sim_live.py", shots="sim_*.png",
                     state_name="sim_live_state.json", timeout=240)
    assert rec["setup"]["blender"].startswith(version)
    a, b, c = rec["a"], rec["b"], rec["c"]
    assert a["op"] == ["RUNNING_MODAL"] and a["status"]["running"]
    assert b["status"]["running"] and b["modal"] in (True, None)
    assert b["status"]["sim_time"] >= 0.5 and b["status"]["ticks"] >= 2 and b["status"]["steps"] >= 250
    assert b["moved"] > 1e-4 and b["mug_moved"] > 1e-4          # the preview wrote the simulated state
    assert not c["status"]["running"] and c["modal"] in (False, None)
    assert c["restored_err"] == 0.0                              # Esc: the raw channels exactly as before
    assert rec["setup"]["hold"] == ["FINISHED"] and rec["d"]["op"] == ["FINISHED"]
    assert rec["d"]["frame_end"] >= 68                           # 2.8 s of hold test at 24 fps
