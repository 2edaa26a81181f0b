# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (a): the ContactMPC pick-up and hand-off task (assets/mpc_handoff.py)
from the committed demonstration assets/mpc_demos/handoff.npz (the default
hand's motion retargeted onto the Allegro, scripts/make_mpc_demos.py):
the task rebuilt without Blender, the demonstrated object path, the
completion rule, the open-loop replay in MuJoCo, bad files, and the study
table of bench/contact_mpc.py (the doorknob's unchanged)."""
import importlib.util
import json
import pathlib
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def demo():
    from assets import mpc_handoff
    return mpc_handoff.load_demo()


@pytest.fixture(scope="module")
def task(demo):
    from assets import mpc_handoff
    return mpc_handoff.task_from_demo(demo)


def test_the_task_is_the_allegro_the_mug_and_the_table(demo, task):
    m = task.model
    assert m.nu == 28 and len(demo.meta["dof_names"]) == 22          # 22 rig DOFs + the 6 of the floating base
    assert demo.meta["allegro_dofs"] == 22 and demo.meta["markers"] == ["tip", "knuckle"]
    names = {m.body(i).name for i in range(m.nbody)}
    assert {"CE_Mug", "CE_Table", "bone.palm", "bone.th_distal"} <= names
    assert task.spline.n_dofs == m.nu and task.n_frames == 96
    assert len(task.hand_sensor) == 32 and len(task.hand_geoms) >= 16 and len(task.object_geoms) == 1
    # the rebuilt model carries the sites where task_from_retarget put them (checked at generation to 1e-6 m)
    assert demo.meta["rebuild_check"]["site_m"] < 1e-6
    d = mujoco.MjData(m)
    d.qpos[:] = task.qpos0
    mujoco.mj_forward(m, d)
    obj = d.sensordata[task.object_sensor.repeat(3) + np.tile(np.arange(3), len(task.object_sensor))].reshape(-1, 3)
    centre = d.xpos[m.body("CE_Mug").id]
    assert np.linalg.norm(obj - centre, axis=1).max() < 0.09                   # object points on the mug


def test_the_demonstrated_mug_is_lifted_carried_and_placed(demo, task):
    z = task.object_demo[:, 2]
    first, last = demo.meta["attached"]
    assert abs(z.max() - z[0] - 0.10) < 1e-6                                   # lifted 10 cm
    shift = task.object_demo[-1, :3] - task.object_demo[0, :3]
    assert abs(np.linalg.norm(shift) - 0.15) < 1e-6 and abs(shift[2]) < 1e-9   # 15 cm along the table, on it
    assert np.allclose(task.object_demo[-1, 3:], task.object_demo[0, 3:], atol=1e-6)   # placed upright
    f = np.arange(task.n_frames)
    assert np.allclose(task.object_demo[f < first], task.object_demo[0]) and np.allclose(
        task.object_demo[f > last], task.object_demo[-1])
    busy = np.flatnonzero(task.expected.sum(axis=1) > 6)                      # the TTF's "more than six" contacts
    assert first - 8 <= busy[0] <= first + 2 and last - 2 <= busy[-1] <= last + 8


def test_completion_rule(task):
    from assets import mpc_handoff
    F, nq = task.n_frames, task.model.nq
    rows = 400
    frames = np.arange(1, rows + 1) / rows * (F - 1)
    q = np.tile(task.qpos0, (rows, 1))
    q[:, task.object_qpos] = task.object_target(frames)                     # exactly the demonstration
    done = task.completion(q)
    assert done["completed"] and not done["dropped"] and done["final_position_error_m"] < 1e-9
    assert abs(done["lift_m"] - 0.10) < 2e-3
    off = q.copy()
    off[-1, task.object_qpos[0]] += mpc_handoff.PLACE_M * 1.5                # 3 cm off the second location
    assert not task.completion(off)["completed"] and not task.completion(off)["dropped"]
    fell = q.copy()
    air = np.flatnonzero(task.object_target(frames)[:, 2] > task.object_demo[0, 2] + 0.05)
    fell[air[len(air) // 2]:, task.object_qpos[2]] = task.object_demo[0, 2]  # back on the table mid-carry
    fell[-1, task.object_qpos] = task.object_demo[-1]                         # ... though it ends in place
    r = task.completion(fell)
    assert r["dropped"] and not r["completed"] and r["max_drop_m"] > 0.05
    assert q.shape == (rows, nq)


def test_open_loop_replay_carries_the_mug(task):
    """The retargeted motion replayed open loop (PD on its spline, 2x
    slower): measured TTF 100 %, the mug lifted 10.0 cm, never 6 mm below
    the demonstrated height, placed 2.5 cm from the second location (8 deg
    turned): just outside the 2 cm of "completed".  The demonstrations
    before the knuckle markers were used (the fingertips alone leave the
    palm's turn about their line free) ranged from dropping it (TTF 26 %)
    to placing it 4.4-12.6 cm off, with the same retarget contact error."""
    from contact_edit_ext.solvers.sim import mpc
    base = mpc.BUDGET
    r = mpc.track(task, base.replace(samples=2, sigma2=0.0, horizon=base.plan_timestep))
    c = r.completion
    assert r.ttf.percent == 100.0 and not c["dropped"] and c["max_drop_m"] < 0.012
    assert 0.09 < c["lift_m"] < 0.11
    assert 0.02 < c["final_position_error_m"] < 0.035 and c["final_rotation_error_deg"] < 15.0
    assert not c["completed"]


def test_bad_demonstration_files(tmp_path):
    from assets import mpc_handoff
    from contact_edit_ext.contact_edit.errors import ContactEditError
    with pytest.raises(ContactEditError, match="make_mpc_demos"):
        mpc_handoff.load_demo(tmp_path / "none.npz")
    p = tmp_path / "old.npz"
    np.savez(p, meta=np.array(json.dumps({"schema": "something/0"})))
    with pytest.raises(ContactEditError, match="regenerate"):
        mpc_handoff.load_demo(p)


def _bench():
    spec = importlib.util.spec_from_file_location("contact_mpc_bench", ROOT / "bench" / "contact_mpc.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_study_tables_per_task():
    from contact_edit_ext.solvers.sim import mpc
    b = _bench()
    door = [{"variant": v, "ttf": 50.0, "completed": True, "door_max_deg": 30.0, "knob_max_deg": 40.0, "wall": 10.0}
            for v in ("open loop (reference)",) + b.VARIANTS]
    t = b._table(door, mpc.BUDGET, 1, 8.0).splitlines()
    assert t[2] == ("| variant | runs | TTF median (%) | TTF min-max (%) | completed | door max (deg, median) | "
                    "knob max (deg, median) | wall per run (s) |") and t[3] == "|---|---|---|---|---|---|---|---|"
    assert t[4] == "| open loop (reference) | 1 | 50.0 | 50.0-50.0 | 1/1 | 30.0 | 40.0 | 10 |"
    free = [{"variant": v, "ttf": 20.0, "completed": False, "dropped": True, "final_position_error_m": 0.25,
             "lift_m": 0.05, "wall": 26.0} for v in ("open loop (reference)",) + b.VARIANTS]
    h = b._table(free, mpc.BUDGET, 1, 7.9, "handoff").splitlines()
    assert h[2].count("|") == h[3].count("|") == 10 and "dropped" in h[2]
    assert h[5] == "| ours | 1 | 20.0 | 20.0-20.0 | 0/1 | 1/1 | 25.0 | 5.0 | 26 |"
    only = b._table(free[:2], mpc.BUDGET, 1, 7.9, "handoff", variants=("ours",)).splitlines()     # --variants ours
    assert len(only) == 6 and only[5] == h[5]


# ------------------------------------------------------------------ the bottle lift-and-pour (assets/mpc_pour.py)
@pytest.fixture(scope="module")
def pour():
    from assets import mpc_pour
    return mpc_pour.pour_task()


def test_the_bottle_is_a_closed_cylinder_with_a_neck():
    import trimesh
    from assets import mpc_pour as mp
    V, F = mp.bottle_mesh()
    m = trimesh.Trimesh(V, F, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    exact = np.pi * (mp.BODY_R ** 2 * mp.BODY_H + mp.SHOULDER / 3 * (mp.BODY_R ** 2 + mp.BODY_R * mp.NECK_R
                     + mp.NECK_R ** 2) + mp.NECK_R ** 2 * mp.NECK_L)
    assert abs(m.volume - exact) / exact < 0.01                                 # 64 sections
    assert np.allclose(V.min(axis=0), [-mp.BODY_R, -mp.BODY_R, 0.0], atol=1e-3)
    assert abs(V[:, 2].max() - (mp.BODY_H + mp.SHOULDER + mp.NECK_L)) < 1e-9
    assert np.linalg.norm(m.edges_unique_length.max()) <= 0.006 + 1e-9


def test_the_demonstrated_bottle_is_lifted_and_tilted(pour):
    from assets import mpc_pour as mp
    up = [0.0, 0.0, 1.0]                                                       # upright at rest: body +Z is world +Z
    tilt = np.degrees(mp.tilt_of(pour.object_demo[:, 3:], up))
    assert tilt[0] < 1e-6 and abs(tilt[-1] - 110.0) < 1e-4 and tilt.max() <= 110.0 + 1e-4
    assert pour.object_demo[:, 2].max() - pour.object_demo[0, 2] > 0.10
    assert pour.model.nu == 28 and len(pour.hand_sensor) == 32 and "CE_Bottle" in {
        pour.model.body(i).name for i in range(pour.model.nbody)}
    rows = 300
    frames = np.arange(1, rows + 1) / rows * (pour.n_frames - 1)
    q = np.tile(pour.qpos0, (rows, 1))
    q[:, pour.object_qpos] = pour.object_target(frames)
    q[:, pour.object_qpos[3:]] /= np.linalg.norm(q[:, pour.object_qpos[3:]], axis=1, keepdims=True)
    done = pour.completion(q)
    assert done["completed"] and abs(done["tilt_deg"] - 110.0) < 1e-3 and not done["dropped"]
    lower = q.copy()                                                           # the same path, tilted only 80 deg
    from scipy.spatial.transform import Rotation
    axis = Rotation.from_quat(pour.object_demo[-1, [4, 5, 6, 3]]).as_rotvec()
    q80 = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(80.0)).as_quat()
    lower[-1, pour.object_qpos[3:]] = q80[[3, 0, 1, 2]]
    r = pour.completion(lower)
    assert abs(r["tilt_deg"] - 80.0) < 1e-6 and not r["completed"]


def test_pour_open_loop_replay_drops_the_bottle(pour):
    """Measured: replayed open loop the bottle is pushed over on the table
    (lifted 5 mm, lying at 90 deg: tilted enough, but dropped), TTF 27.7 %
    (the retarget: 6.35 mm, 1.3 % hand-object; before the Allegro was placed
    over the source, its finger charts anchored at the tip, the table made a
    deep block and the knuckle markers used: 85.8 mm, 15 %, TTF 28.9 %)."""
    from contact_edit_ext.solvers.sim import mpc
    base = mpc.BUDGET
    r = mpc.track(pour, base.replace(samples=2, sigma2=0.0, horizon=base.plan_timestep))
    c = r.completion
    assert c["dropped"] and not c["completed"] and c["lift_m"] < 0.03
    assert 20.0 < r.ttf.percent < 35.0
