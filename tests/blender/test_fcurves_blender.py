# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): the retargeting bake (operators/retarget/fcurves.py) in real
Blender 4.3, the legacy ``Action.fcurves`` path (4.4+ and the bpy module use
layered actions: tests/bpy_module/test_retarget_fcurves.py runs the same
scenario, tests/blender/fcurves_in_blender.py, with these assertions).
Skipped when the chroot is absent, like test_real_blender.py."""
import pytest
from test_real_blender import ALL, _background, _install, present  # noqa: F401

LEGACY = next((v for v in ALL if tuple(map(int, v.split('.'))) < (4, 4)), None)   # Action.fcurves


def check_result(out, api):
    """What a bake must give, in any Blender: exact keys, 1e-6 rad at
    fractional frames in the F-curves and the evaluated pose (at Blender's
    float32 scene time), FK parity, untouched FREE handles, a reload."""
    assert "error" not in out, out.get("traceback")
    rep = out["report"]
    assert rep["api"] == api
    assert rep["action"] == "Retarget" and rep["previous_action"] is None
    assert rep["channels"] == out["dofs"] == 14          # b0: 3 loc + 3 rot, b1 3, b2 2 (Y locked), b3 3
    assert rep["keys_per_channel"] == 78 and rep["keys"] == 78 * 14          # 80 control points: 78 knots
    assert rep["key_frame_rounding"] == 0.0
    assert {s["bone"]: (s["from"], s["to"]) for s in rep["mode_switches"]} == {
        "b1": ("QUATERNION", "XYZ"), "b3": ("AXIS_ANGLE", "XYZ")}
    assert out["modes"] == ["XYZ", "XYZ", "ZXY", "XYZ"]
    assert out["speed_max"] > 0.02                      # a fast curve: key rounding would show
    assert out["fcurve_err"] < 1e-6
    assert out["pose_err"] < 1e-6
    assert out["fk_err"] < 1e-5
    assert out["handle_drift"] == 0.0                    # update() left the FREE handles alone
    assert out["reloaded_action"] == "Retarget"
    assert out["reloaded_err"] < 1e-6 and out["reloaded_pose_err"] < 1e-6
    # fractional knots near frame 700 are rounded in float32: the measured reason for the quantum
    assert out["fractional"]["key_frame_rounding"] > 1e-5
    assert out["fractional"]["fcurve_err"] > out["fcurve_err"]


def test_bake_in_blender_43(chroot_zip, tmp_path):
    if LEGACY is None:
        pytest.skip("needs a Blender before 4.4 (legacy Action.fcurves)")
    root, env = _install(LEGACY, chroot_zip, tmp_path)
    out = _background(root, env, "fcurves_in_blender.py")
    assert out["blender"].startswith(LEGACY)
    check_result(out, "legacy")
