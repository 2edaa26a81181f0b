# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): the artist's last-mile loop on a *posed* hand in a real Blender
4.3 window under Xvfb (the artist tools run in 5.2) (gui_posed.py, driven by gui_tools.sh with
xdotool): after a grasp solve curls the fingers, paint on the posed
fingertips with the Paint Contact tool (the brush radius from the tool
header), paint over the disks, drag and rotate a patch, check the overlay,
and press the solve key.  Skipped without a chroot, like
test_real_blender.py.  Screenshots: out/screenshots/<version>/posed_*.png."""

import pytest

from test_real_blender import OLDEST, window_run  # noqa: F401

TOL_MM = 0.5          # cursor hits vs stored points
ON_SURFACE_MM = 0.1   # stored / drawn points vs the evaluated mesh


# One Blender version per long window scenario (CI time): the posed loop runs
# in 4.3, the artist tools on a rest hand in 5.2 (test_real_blender.py).
@pytest.mark.parametrize("version", [OLDEST])
def test_posed_loop_in_a_real_window(version, chroot_zip, tmp_path):
    rec = window_run(version, chroot_zip, tmp_path, "gui_posed.py", shots="posed_*.png",
                     state_name="posed_state.json", timeout=400)
    assert rec["solve"]["op"] == ["FINISHED"] and rec["solve"]["patches_left"] == 0
    assert rec["setup"]["index_pad_rest_mm"] > 20               # the solve moved the fingertip

    # a. a 3 mm stroke on the posed index fingertip
    a = rec["a"]
    assert a["patches"] == a["patches_before"] + 1
    assert a["points"] >= 100
    assert a["max_to_stroke_mm"] <= 1e3 * a["radius"] + TOL_MM       # inside the brush around the cursor
    assert a["max_hit_to_point_mm"] <= TOL_MM + 1e3 * a["spacing"]   # ...and painted where the cursor went
    assert a["max_surface_mm"] < ON_SURFACE_MM                       # on the posed skin
    assert a["min_rest_mm"] >= 5                                     # not at the rest positions

    # b. brush radius x3: a wider, denser band; the brush circle grew ~3x
    b = rec["b"]
    assert b["patches"] == b["patches_before"] + 1
    assert abs(b["length_px"] - a["length_px"]) < 3                  # the same screen length
    assert b["points"] >= 2 * a["points"]
    # width across the stroke: how far the band reaches on both sides of the cursor polyline
    # (3D distance, along the stroke's interior); the flat extent projected on the screen's
    # lateral direction (flat_width_mm, recorded) saturates at the ~14 mm finger diameter
    assert b["width_mm"] >= 2.5 * a["width_mm"]
    assert b["max_to_stroke_mm"] <= 1e3 * b["radius"] + TOL_MM
    assert b["max_hit_to_point_mm"] <= TOL_MM + 1e3 * b["spacing"]
    assert b["max_surface_mm"] < ON_SURFACE_MM and b["min_rest_mm"] >= 5
    brush = rec["brush"]
    assert brush["tool"] == "contact_edit.paint_tool"
    assert brush["small"]["draws"] > 0 and brush["large"]["draws"] > brush["small"]["draws"]
    assert 0.75 * 3 <= brush["large"]["radius_px"] / brush["small"]["radius_px"] <= 1.25 * 3

    # c. with Paint Contact active, a stroke starting on the rotate disk's ring paints
    c = rec["c"]
    assert c["tool"] == "contact_edit.paint_tool"
    assert c["patches"] == c["patches_before"] + 1 and c["new_points"] >= 2
    assert c["axis_unchanged"]
    dab = rec["dab"]                                                 # a plain click paints a dab
    assert dab["patches"] == dab["patches_before"] + 1 and dab["points"] >= 10
    assert dab["max_to_click_mm"] <= 1e3 * dab["radius"] + TOL_MM

    # d. drag on the posed hand (Select Box, the drag key from KEYS)
    d = rec["d"]
    assert d["tool"] == "builtin.select_box" and d["keymap_item"] is not None
    assert d["moved_mm"] > 3
    assert d["a1_to_last_hit_mm"] < TOL_MM
    assert d["a1_surface_mm"] < ON_SURFACE_MM

    # e. rotate with the disk on the posed hand
    assert abs(rec["e"]["turn"]) > 0.3, rec["e"]

    # f. the overlay draws on the posed skin
    f = rec["f"]
    pts = [e for e in f["entries"] if e["kind"] == "points"]
    assert len(pts) >= f["hand_patches"] == 4
    assert max(e["max_surface_mm"] for e in pts) < ON_SURFACE_MM, f["entries"]

    # g. the solve key starts Solve Grasp
    g = rec["g"]
    assert g["keymap_item"] is not None and g["paired_patches"] > 0
    assert g["seen_running"] or g["report_changed"], g
    assert not g["still_running"] and g["status"] in ("converged", "max_iter")
