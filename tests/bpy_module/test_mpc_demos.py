# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the ContactMPC demonstrations are regenerable
(scripts/make_mpc_demos.py): a short version of the hand-off demonstration
-- the same 96-frame source motion, only frames 30-45 (grasp, lift, the
start of the carry) retargeted onto the Allegro with one refinement round
and 60 pairs per frame -- checked against the committed
assets/mpc_demos/handoff.npz on its key properties (not bitwise): the
source object motion, the MuJoCo model, the DOFs, the expected contacts
and the retargeted pose on the shared frames."""
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
FIRST, LAST = 30, 45                    # scene frames (sequence frame i = scene frame 1 + i)


@pytest.fixture(scope="module")
def short(registered, tmp_path_factory):
    import make_mpc_demos                 # scripts/ (on the path: tests/conftest.py)
    d = tmp_path_factory.mktemp("mpc_demo")
    demo, summary = make_mpc_demos.make_handoff(d / "handoff_short.npz", n_control=8, rounds=1, max_pairs=60,
                                                frame_range=(FIRST, LAST), tmp=d)
    return demo, summary


def test_the_short_regeneration_matches_the_committed_demonstration(short):
    from assets import mpc_handoff
    demo, summary = short
    ref = mpc_handoff.load_demo()
    i = np.arange(FIRST - 1, LAST)                                  # the committed file's frame index of each
    assert demo.meta["frames"] == [FIRST, LAST] and len(demo.theta) == len(i)
    # the source motion is regenerated exactly: the mug's matrices on the shared frames
    assert np.abs(demo.object_matrices - ref.object_matrices[i]).max() < 1e-9
    assert np.abs(demo.object_demo - ref.object_demo[i]).max() < 1e-9
    assert demo.meta["dof_names"] == ref.meta["dof_names"] and demo.control.shape[1] == ref.control.shape[1] == 28
    assert demo.meta["place_m"] < 0.15 and abs(ref.meta["place_m"] - 0.15) < 1e-6   # the excerpt ends mid-carry
    a, b = (mpc_handoff.task_from_demo(x) for x in (demo, ref))
    assert (a.model.nq, a.model.nu, a.model.ngeom) == (b.model.nq, b.model.nu, b.model.ngeom)
    assert np.array_equal(a.hand_geoms, b.hand_geoms) and np.array_equal(a.object_geoms, b.object_geoms)
    assert summary["rebuild_check"]["site_m"] < 1e-6
    # contacts expected on the held frames of the excerpt, as in the committed file
    held = ref.expected[i].sum(axis=1) > 6
    assert 6 < len(demo.pair_body) <= 32 and (demo.expected.sum(axis=1)[held] > 0).all()
    # the retargeted grasp on the shared held frames: its expected pairs as close as the committed one's
    da, db = _pair_gaps(a, np.flatnonzero(held)), _pair_gaps(b, i[held])
    print(f"\nshort hand-off retarget vs committed: expected pairs {100 * np.median(da):.2f} vs "
          f"{100 * np.median(db):.2f} cm apart (median over the held frames); timings {summary['timings_s']}")
    assert np.median(da) < 0.04 and np.median(db) < 0.04 and abs(np.median(da) - np.median(db)) < 0.015


def _pair_gaps(task, frames):
    """Distances (m) between the hand and object sites of the pairs expected
    at ``frames`` (task frame indices), the rig posed at its retargeted
    spline (actuated joints = the spline's targets) and the object at its
    demonstrated pose."""
    import mujoco
    m = task.model
    d = mujoco.MjData(m)
    joint = m.actuator_trnid[:, 0]
    out = []
    for f in np.asarray(frames):
        d.qpos[:] = task.qpos0
        d.qpos[m.jnt_qposadr[joint]] = task.spline.evaluate([float(f)])[0]
        d.qpos[task.object_qpos] = task.object_demo[f]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_sensorPos(m, d)
        e = task.expected[f]
        h = np.array([d.sensordata[a:a + 3] for a in task.hand_sensor[e]])
        o = np.array([d.sensordata[a:a + 3] for a in task.object_sensor[e]])
        out.append(np.linalg.norm(h - o, axis=1))
    return np.concatenate(out)
