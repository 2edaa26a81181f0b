# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): real Blender binaries (4.2+): the ones ``BLENDER`` names
(``make test-blender BLENDER=/path/to/blender[:/other/blender]``), or a
machine's Blender chroots (tests/blender/blenders.py).  Every test skips when
there is no Blender; the window tests also skip without xvfb-run, xdotool and
ImageMagick's import."""
import json
import os

import numpy as np
import pytest

from blenders import ALL, NEWEST, OLDEST, ROOT, present  # noqa: F401

CHROOTS = {v: (present[v].label if v in present else f"Blender {v}",) for v in ALL}   # skip messages


def _run(blender, args, env, timeout=600):
    """Run ``args`` with ``blender`` (a blenders.Blender) as the PATH's blender."""
    return blender.run(args, env, timeout=timeout)


_INSTALLED = {}      # (version, zip) -> a directory with the installed extension and its user config


def _install(version, zip_path, tmp_path):
    """Install + enable the zip in a fresh user config of that Blender: (blender, env).
    The install itself (~15 s) runs once per Blender and zip in a session directory;
    each test gets its own copy of the installed extension and user config."""
    import shutil
    if version not in present:
        pytest.skip(f"no Blender {version} (set BLENDER=/path/to/blender)")
    blender = present[version]
    key = (version, str(zip_path))
    if key not in _INSTALLED:
        base = tmp_path.parent / f"installed-{version}"
        shutil.rmtree(base, ignore_errors=True)
        env0 = dict(os.environ, BLENDER_USER_EXTENSIONS=str(base / "ext"), BLENDER_USER_CONFIG=str(base / "config"))
        r = _run(blender, ["blender", "--command", "extension", "install-file", "--enable", "-r", "user_default",
                           str(zip_path)], env0)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        _INSTALLED[key] = base
    base = _INSTALLED[key]
    for sub in ("ext", "config"):
        if (base / sub).exists():
            shutil.copytree(base / sub, tmp_path / sub, symlinks=True, dirs_exist_ok=True)
    env = dict(os.environ, BLENDER_USER_EXTENSIONS=str(tmp_path / "ext"),
               BLENDER_USER_CONFIG=str(tmp_path / "config"))
    return blender, env


def _window(version, zip_path, tmp_path):
    """_install for a window test: skips without Xvfb and xdotool."""
    blender, env = _install(version, zip_path, tmp_path)
    if not blender.has_window_tools():
        pytest.skip("window tests need xvfb-run, xdotool and ImageMagick's import on the PATH")
    return blender, env


def window_run(version, zip_path, tmp_path, script, shots="*.png", state_name=None, timeout=600):
    """Install the zip in that Blender, run tests/blender/``script`` in a
    window under Xvfb driven by gui_tools.sh, copy the screenshots matching
    ``shots`` and the state JSON (as ``state_name``) to out/screenshots/<version>/;
    assert the script reached its last step; return its records."""
    import shutil
    root, env = _window(version, zip_path, tmp_path)
    state, shot_dir = tmp_path / "state.json", tmp_path / "shots"
    shot_dir.mkdir()
    driver = ROOT / "tests" / "blender" / "gui_tools.sh"
    r = _run(root, [f'xvfb-run -a -s "-screen 0 1400x900x24" bash {driver} {state} {shot_dir} {script}'],
             env, timeout=timeout)
    assert state.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads(state.read_text())
    dst = ROOT / "out" / "screenshots" / version
    dst.mkdir(parents=True, exist_ok=True)
    for f in shot_dir.glob(shots):
        shutil.copy(f, dst / f.name)
    (dst / (state_name or script.replace(".py", "_state.json"))).write_text(json.dumps(s, indent=1))
    assert s["step"] == "done", (s.get("error"), s.get("failed_step"), s["step"])
    return s["records"]


def _background(root, env, script):
    """Run a tests/blender script in --background and parse its RESULT line."""
    r = _run(root, ["blender", "--background", "--factory-startup", "--python",
                    str(ROOT / "tests" / "blender" / script)], env)
    lines = [l for l in r.stdout.splitlines() if l.startswith("RESULT ")]
    assert lines, r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads(lines[-1][7:])


@pytest.mark.parametrize("version", ALL)
def test_installed_extension_transfers_in_real_blender(version, chroot_zip, tmp_path):
    root, env = _install(version, chroot_zip, tmp_path)
    out = _background(root, env, "core_in_blender.py")
    assert out["blender"].startswith(version)
    assert out["panel_registered"] and out["panel_unregistered"]
    assert out["transferred"] == 300
    assert out["on_target_radius_err"] < 0.01        # faceted radius-2 icosphere
    assert out["roundtrip_max_err_h"] < 0.05


@pytest.mark.parametrize("version", ALL)
def test_grasp_solves_in_real_blender(version, chroot_zip, tmp_path):
    """The default scene built by assets/build.py inside Blender, the default
    contacts paired with the mug, and contact_edit.solve_grasp run as a batch
    job; FK parity against Blender's own armature deform.  Then the wrist
    stage once more with method LM (mujoco.minimize, the bundled mujoco-core:
    the chroots have no pip packages) from the rest pose: it must reach
    SLSQP's wrist objective."""
    root, env = _install(version, chroot_zip, tmp_path)
    out = _background(root, env, "grasp_in_blender.py")
    assert out["blender"].startswith(version)
    assert "/ext/.local/" in out["nlopt"]                      # the bundled wheel
    mj = out["mujoco"]
    assert mj["version"] == "4.0.1"
    for f in (mj["file"], mj["minimize"], mj["rollout"]):
        assert "/ext/.local/" in f, f                          # the bundled mujoco-core wheel
    assert "/ext/.local/" in out["coacd"]["file"] and 4 <= out["coacd"]["parts"] <= 8   # bundled CoACD runs
    assert out["scene"]["CE_Hand"]["genus"] == 0 and out["scene"]["CE_Mug"]["genus"] == 1
    assert out["ops"] == [["FINISHED"], ["FINISHED"]]
    rep = out["report"]
    assert rep["status"] == "converged" and rep["prior"] == "last solution"
    assert rep["contact_distance"]["mean"] < 0.003
    assert rep["penetration"]["max_depth"] < 0.005
    assert out["fk_parity"] < 1e-5
    lm, wrist = out["report_lm"], out["report_wrist"]
    assert out["lm_op"] == ["FINISHED"] and lm["method"] == "LM" and lm["prior"] == "rest"
    assert lm["status"] in ("converged", "max_iter") and 1 <= lm["iterations"] <= 8 + 1   # trace: x0 + 8
    assert lm["objective"]["total"] <= 1.001 * wrist["objective"]["total"]      # measured: 1.00001
    assert abs(lm["contact_distance"]["mean"] - wrist["contact_distance"]["mean"]) < 1e-4


@pytest.mark.parametrize("version", [OLDEST])   # the newest: the live solve, retarget, animation windows (CI time)
def test_modal_solve_in_a_real_window(version, chroot_zip, tmp_path):
    """Under Xvfb: Solve Grasp invoked in a window updates the pose live,
    finishes with a report, and Esc (xdotool) cancels and restores the pose.
    Saves out/screenshots/solve_modal_<version>.png (docs/images has copies)."""
    root, env = _window(version, chroot_zip, tmp_path)
    state, shot = tmp_path / "state.json", tmp_path / "shot.png"
    script = ROOT / "tests" / "blender" / "gui_solve.sh"
    r = _run(root, [f'xvfb-run -a -s "-screen 0 1400x900x24" bash {script} {state} {shot}'], env, timeout=400)
    assert state.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads(state.read_text())
    assert s["phase"] == "done", (s.get("error"), s["phase"], r.stdout[-2000:])
    assert s["invoke_live"] == ["RUNNING_MODAL"] and s["invoke_cancel"] == ["RUNNING_MODAL"]
    live = [p for t, running, p in s["samples"] if running]
    assert len({tuple(p) for p in live}) >= 3           # several distinct poses while solving
    assert s["live_report"] in ("converged", "max_iter")
    assert s["after_live"] != s["before_live"]
    assert s["after_cancel"] == s["before_cancel"]      # Esc restored the pose
    if shot.exists():
        import shutil
        (ROOT / "out" / "screenshots").mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, ROOT / "out" / "screenshots" / f"solve_modal_{version}.png")


@pytest.mark.parametrize("version", [NEWEST])   # the posed loop covers the oldest (CI time)
def test_artist_tools_in_a_real_window(version, chroot_zip, tmp_path):
    """Fig. 5.1 (a)-(d) driven with xdotool under Xvfb: paint a stroke with
    the Paint Contact tool, drag (Shift+Alt+D), rotate with the disk, bend
    with a bend disk, transfer with two clicks (Shift+Alt+T) after a click on
    empty space (which must not end the tool), undo, redo;
    the stored data is checked after each step.  Screenshots go to
    out/screenshots/<version>/ (docs/images has copies)."""
    root, env = _window(version, chroot_zip, tmp_path)
    state, shots = tmp_path / "state.json", tmp_path / "shots"
    shots.mkdir()
    script = ROOT / "tests" / "blender" / "gui_tools.sh"
    r = _run(root, [f'xvfb-run -a -s "-screen 0 1400x900x24" bash {script} {state} {shots}'], env, timeout=500)
    assert state.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads(state.read_text())
    assert s["step"] == "done", (s.get("error"), s["step"])
    rec = s["records"]
    assert rec["paint"]["hand_patches"] == 1 and rec["paint"]["points"] > 100
    a0, a1 = np.array(rec["paint"]["a1"]), np.array(rec["drag"]["a1"])
    assert np.linalg.norm(a1 - a0) > 0.015                           # index -> middle fingertip
    assert abs(a1[0] - (-0.0095)) < 0.004                            # the middle finger's axis line
    turn = abs(rec["rotate"]["start_angle"] - rec["drag"]["start_angle"])
    assert 0.5 < min(turn, 2 * np.pi - turn) < 2.0                   # the disk turned the patch
    assert rec["rotate"]["hand_patches"] == 1                        # ...without painting
    assert rec["bend"]["turning_sum"] > rec["rotate"]["turning_sum"] + 0.3
    assert rec["transfer"]["mug_patches"] == 1 and rec["transfer"]["paired"] == "CE_Mug"
    assert rec["undo"]["mug_patches"] == 0 and rec["undo"]["paired"] is None
    assert rec["redo"]["mug_patches"] == 1 and rec["redo"]["paired"] == "CE_Mug"
    import shutil
    dst = ROOT / "out" / "screenshots" / version
    dst.mkdir(parents=True, exist_ok=True)
    for f in shots.glob("*.png"):
        shutil.copy(f, dst / f.name)
