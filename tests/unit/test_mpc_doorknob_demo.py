# SPDX-License-Identifier: GPL-3.0-or-later
"""The doorknob task's retargeted demonstration (issue 16): the committed
assets/mpc_demos/doorknob.npz (scripts/make_mpc_demos.py --task doorknob)
rebuilds the MPC task without Blender; its converted wrist puts the
doorknob model's Allegro where the retarget put it; the knob mesh and its
matrices are the MPC model's knob; the scripted demonstration stays
reachable.  Real MuJoCo."""
import mujoco
import numpy as np
import pytest

from contact_edit_ext.assets import mpc_doorknob as kd
from contact_edit_ext.assets import mpc_tasks as mt
from contact_edit_ext.contact_edit.errors import ContactEditError

CHECK_BENT = 2e-3          # m: ffj1 + 0.05 rad moves the index tip ~5 mm (its 9.6 cm lever)


@pytest.fixture(scope="module")
def stored():
    return kd.load_demo()


@pytest.fixture(scope="module")
def task():
    return mt.doorknob_task()


def test_the_committed_demonstration_rebuilds_the_doorknob_task(stored, task):
    arrays, meta = stored
    F = int(round(mt.PHASES["end"] * mt.FPS)) + 1
    assert meta["task"] == "doorknob" and meta["frames"] == [1, F] and task.fps == mt.FPS
    assert task.model.nu == 22 and task.spline.n_dofs == 22 and list(task.root) == list(range(6))
    assert task.n_frames == F == len(arrays["theta"]) and task.expected.shape == (F, len(arrays["pair_body"]))
    # the object trajectory is the scripted one exactly (the source knob was animated by it)
    assert np.abs(task.object_demo - mt.demonstration()[1]).max() < 1e-12
    # sensors: a framepos pair per expected contact, hand sites on Allegro bodies, object sites on the knob
    P = len(task.hand_sensor)
    assert 6 < P <= 32 and len(set(task.hand_sensor) | set(task.object_sensor)) == 2 * P
    assert all(b.startswith(mt.HAND_PREFIX) for b in arrays["pair_body"])
    assert np.linalg.norm(arrays["pair_object"], axis=1).max() < 0.12                  # on the knob body
    # expected contacts: none in the approach, more than six through the twist and the pull
    t = np.arange(F) / mt.FPS
    n = task.expected.sum(axis=1)
    assert n[t < mt.PHASES["approach"][1] - 0.1].max() == 0
    held = (t >= mt.PHASES["twist"][0]) & (t <= mt.PHASES["pull"][1])
    assert np.median(n[held]) > 6
    # the task's spline (fitted on the retarget's control count) reproduces the converted targets
    assert task.spline.info["rms"].max() < 0.005                                       # measured 5e-4
    f = arrays["check_frames"]
    hand = kd.body_positions(task.model, task.spline.evaluate(f.astype(float)), arrays["object"][f])
    assert np.linalg.norm(hand - arrays["check_points"], axis=2).max() < 0.003         # all frames: <= 2.0 mm
    # the demonstrated pairs meet on the held frames: hand and object sites within a few centimetres
    s = mt.demo_stats(task)
    assert s == pytest.approx(meta["demo_stats"], rel=1e-6, abs=1e-9)                # the stored numbers
    assert s["pair_distance_mean_m"] < 0.012 and s["penetration_median_m"] < 0.012      # measured 0.84 / 0.91 cm
    assert s["penetration_max_m"] < 0.035                                               # measured 2.9 cm (grasp)


def test_the_converted_wrist_matches_the_retargeted_hand(stored):
    arrays, meta = stored
    model = mt.build_spec().compile()
    f = arrays["check_frames"]
    assert len(f) >= 5 and f[0] == 0 and f[-1] == len(arrays["theta"]) - 1
    got = kd.body_positions(model, arrays["theta"][f], arrays["object"][f])
    err = np.linalg.norm(got - arrays["check_points"], axis=2)
    assert err.max() < kd.CHECK_TOL and meta["check_m"] < kd.CHECK_TOL
    # and the check can fail: a wrist off by 2 mm, a finger joint off by 0.05 rad
    moved = arrays["theta"][f].copy()
    moved[:, 0] += 0.002
    assert np.linalg.norm(kd.body_positions(model, moved, arrays["object"][f]) - arrays["check_points"],
                          axis=2).min() > 1.9e-3
    bent = arrays["theta"][f].copy()
    bent[:, 6 + 1] += 0.05                                                      # ffj1
    assert np.linalg.norm(kd.body_positions(model, bent, arrays["object"][f]) - arrays["check_points"],
                          axis=2).max() > CHECK_BENT


def test_wrist_targets_invert_the_model_wrist():
    model = mt.build_spec().compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(5)
    palm = model.body(mt.HAND_PREFIX + "palm").id
    for _ in range(5):
        theta = np.zeros(model.nu)
        theta[:3] = rng.uniform(-0.2, 0.2, 3)
        theta[3:6] = rng.uniform(-1.2, 1.2, 3)
        mt._set_pose(model, data, theta, (0.0, 0.0))
        P = np.eye(4)
        P[:3, :3], P[:3, 3] = data.xmat[palm].reshape(3, 3), data.xpos[palm]
        assert np.abs(kd.wrist_targets(P[None])[0] - theta[:6]).max() < 1e-9


def test_the_knob_mesh_and_matrices_are_the_model_knob():
    V, F = kd.knob_mesh()
    model = mt.build_spec(hand=False).compile()
    data = mujoco.MjData(model)
    body = model.body("knob").id
    for door, knob in ((0.0, 0.0), (0.6, 1.0), (0.3, -0.8)):
        data.qpos[model.joint("door").qposadr[0]], data.qpos[model.joint("knob").qposadr[0]] = door, knob
        mujoco.mj_kinematics(model, data)
        M = kd.knob_matrices([door], [knob])[0]
        assert np.abs(M[:3, 3] - data.xpos[body]).max() < 1e-12
        assert np.abs(M[:3, :3] - data.xmat[body].reshape(3, 3)).max() < 1e-12
    rim = model.geom("knob_rim")
    r = np.linalg.norm(V[:, [0, 2]], axis=1)
    assert r.max() == pytest.approx(rim.size[0], abs=1e-9)
    assert V[:, 1].min() == pytest.approx(rim.pos[1] - rim.size[1], abs=1e-9)         # the rim's outer face
    assert V[:, 1].max() == pytest.approx(-mt.DOOR_THICK / 2, abs=1e-9)               # on the door face
    stem = V[V[:, 1] > rim.pos[1] + rim.size[1] + 1e-6]
    assert np.linalg.norm(stem[:, [0, 2]], axis=1).max() == pytest.approx(mt.STEM_RADIUS, abs=1e-9)


def test_the_scripted_demonstration_stays_reachable():
    task = mt.doorknob_task(demo="scripted")
    assert task.model.nu == 22 and len(task.hand_sensor) == 9
    assert np.abs(task.object_demo - mt.demonstration()[1]).max() < 1e-12
    with pytest.raises(ContactEditError, match="scripted"):
        mt.doorknob_task(squeeze=0.03)
    with pytest.raises(ContactEditError, match="Unknown doorknob"):
        mt.doorknob_task(demo="keyed")
    with pytest.raises(ContactEditError, match="make_mpc_demos"):
        mt.doorknob_task(path="/nonexistent/doorknob.npz")


def test_the_retargeted_demonstration_replayed_open_loop(task):
    """Measured, not a target: replayed open loop (the study's reference), the retargeted grasp turns the knob
    to 62.5 deg, past the latch (33.7 deg), and pulls the door open to 34.5 deg: completed, contact kept to the
    end (TTF 100 %).  The demonstrations before the knuckle markers were used (the fingertips alone leave the
    palm's turn about their line free) turned the knob to 11.6-34.6 deg and left the door shut (TTF 51 %)."""
    from contact_edit_ext.solvers.sim import mpc
    b = mpc.BUDGET
    r = mpc.track(task, b.replace(samples=2, sigma2=0.0, horizon=b.plan_timestep))
    assert (r.best == 0).all()                                             # identical samples: the nominal
    assert r.completion["knob_max_deg"] > 50.0 and r.completion["latch_released"]
    assert r.completion["completed"] and 25.0 < r.completion["door_max_deg"] < 45.0
    assert not r.ttf.failed and r.ttf.percent == 100.0
