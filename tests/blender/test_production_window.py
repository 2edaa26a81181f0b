# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c), Blender 5.2 under Xvfb: a Rigify rig solved through its control
bones in a real window (gui_production.py), and Live Solve while a paired
patch is dragged (gui_live.py), both driven by gui_tools.sh with xdotool.
Skipped without the chroot, like test_real_blender.py.  Screenshots and
state: out/screenshots/5.2/."""
import numpy as np
import pytest

from test_real_blender import NEWEST, present, window_run  # noqa: F401

VERSION = NEWEST


def _window(script, chroot_zip, tmp_path):
    if VERSION not in present:
        pytest.skip(f"no Blender {VERSION} chroot")
    return window_run(VERSION, chroot_zip, tmp_path, script)


def test_rigify_rig_solves_through_its_controls_in_a_window(chroot_zip, tmp_path):
    rec = _window("gui_production.py", chroot_zip, tmp_path)
    assert rec["setup"]["contacts"] == ["FINISHED"] and rec["setup"]["patches"] >= 3
    a = rec["a"]
    assert a["op"] == ["RUNNING_MODAL"]
    assert a["status"] in ("converged", "max_iter") and a["iterations"] >= 2
    assert a["forward_model"]["kind"] == "measured through the depsgraph"
    assert a["after"] != a["before"]
    assert {"f_index.01.L", "hand_ik.L"} <= set(a["keyed"])
    assert not any(b.startswith(("DEF-", "ORG-", "MCH-")) for b in a["keyed"])
    assert a["parity"] < 1e-5
    assert a["contact_mean"] < 1.05 * rec["setup"]["rough_mean"]     # as good as the rough pose
    b = rec["b"]
    assert b["op"] == ["RUNNING_MODAL"] and b["moved_while_running"]
    assert np.allclose(b["after"], b["before"], atol=1e-6)            # Esc restored the controls


def test_live_solve_follows_a_drag_and_esc_restores_in_a_window(chroot_zip, tmp_path):
    rec = _window("gui_live.py", chroot_zip, tmp_path)
    a = rec["a"]
    assert a["running_after_path"] is True
    assert a["moved_while_dragging"]                                  # the hand followed the drag
    assert np.abs(np.array(a["during"]) - a["before"]).max() > 1e-3
    assert np.allclose(a["after"], a["before"], atol=1e-6)            # Esc: the pose is back
    assert np.linalg.norm(np.array(a["a1_after"]) - a["a1_before"]) < 1e-6     # ...and the patch
