# SPDX-License-Identifier: GPL-3.0-or-later
"""The hold test (solvers.sim.hold) on a two-pad gripper: a box pinched by
two position-controlled pads is held through the lift and the
disturbances, dropped without friction; the opening, the phases and the
JSON report, the recorded trajectory, the stop flag, bad input."""
import json

import mujoco
import numpy as np
import pytest
import trimesh

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.solvers.rig import Dof, Skeleton
from contact_edit_ext.solvers.sim import SimObject, SimSettings, build_scene
from contact_edit_ext.solvers.sim.hold import HoldSettings, hold_test, object_contacts, open_pose
from contact_edit_ext.solvers.wrapper import Part, RigidPartsRig

BOX = 0.04          # the object: a 4 cm cube at the origin (64 cm^3, 32 g at 500 kg/m^3)
PAD_X = 0.03        # pad centres at +-3 cm: inner faces 5 mm from the box at theta = 0


def gripper():
    """A palm above the box (root, no DOFs) and two 1 x 3 x 3 cm pads on
    slides along world X: theta = (left pad +X, right pad -X) in metres."""
    names, parent = ["palm", "left", "right"], [-1, 0, 0]
    heads = [(0.0, 0.0, 0.04), (-PAD_X, 0.0, 0.0), (PAD_X, 0.0, 0.0)]
    rest = np.tile(np.eye(4), (3, 1, 1))
    rest[:, :3, 3] = heads
    dofs = [Dof(1, "loc", 0, "left.loc.X"), Dof(2, "loc", 0, "right.loc.X")]
    zeros = np.zeros((3, 3))
    sk = Skeleton(names, parent, rest, ["XYZ"] * 3, zeros, zeros, np.ones((3, 3)), dofs,
                  [-0.005, -0.02], [0.02, 0.005], np.zeros(2))
    parts, meshes = [], []
    for b, ext in enumerate([(0.08, 0.04, 0.01), (0.01, 0.03, 0.03), (0.01, 0.03, 0.03)]):
        m = trimesh.creation.box(extents=ext)
        m.apply_translation(heads[b])
        parts.append(Part(m.vertices, m.faces, b))
        meshes.append(m)
    wrapper = trimesh.util.concatenate(meshes)
    return RigidPartsRig(*sk.values(), np.eye(4), wrapper.vertices, wrapper.faces, parts)


# the solved grasp: each pad 1 mm inside the box (a solved pose penetrates slightly)
SOLVED = np.array([PAD_X - 0.005 - BOX / 2 + 0.001, -(PAD_X - 0.005 - BOX / 2 + 0.001)])


def scene(friction=(1.0, 0.005, 0.0001), **kw):
    box = trimesh.creation.box(extents=(BOX, BOX, BOX))
    rig = gripper()
    return build_scene(rig, SOLVED, objects=[SimObject("box", np.asarray(box.vertices))],
                       settings=SimSettings(friction=friction, **kw))


def test_pinched_box_is_held_through_lift_and_disturbances():
    sc = scene()
    r = hold_test(sc, SOLVED, "box")
    names = [p.name for p in r.phases]
    assert names == ["close", "settle", "lift"] + [f"disturb {a}" for a in ("+x", "-x", "+y", "-y", "+z", "-z")]
    assert r.held and all(p.verdict == "held" for p in r.phases)
    for p in r.phases[1:]:
        assert p.displacement_m < 0.005 and p.rotation_deg < 5.0      # well inside 1 cm / 10 deg
        assert p.contacts >= 2                                        # both pads still touch
        assert p.max_penetration_m < 0.003                            # squeeze 3 mm, soft contacts
    # the opening cleared the solved 1 mm penetration: pads backed off along the box normals
    assert r.open_rad > 0.001 and r.retreat_m == 0.0
    # the box went up with the gripper: world z at the end of the lift ~ +10 cm
    tr = r.trajectory
    lift_end = r.phases[2].end_s
    k = int(np.argmin(np.abs(tr.times - lift_end)))
    assert tr.objects["box"][k, 2] == pytest.approx(0.1, abs=0.01)
    assert tr.base[k, 2] == pytest.approx(0.1, abs=0.01)
    # timings: 2.8 s simulated; this small scene runs much faster than real time
    assert r.timings["simulated_s"] == pytest.approx(2.8, abs=1e-9)
    assert r.timings["realtime_factor"] > 3.0


def test_without_friction_the_box_drops():
    sc = scene(friction=(0.0, 0.0, 0.0))
    r = hold_test(sc, SOLVED, "box", record=False)
    assert not r.held and r.trajectory is None
    assert r.phases[0].verdict == "held"                             # welded while closing
    assert r.verdict("settle") in ("slipped", "dropped")
    assert r.verdict("lift") == "dropped"
    assert r.phases[-1].displacement_m > 1.0                         # fell far out of the hand
    assert r.phases[-1].contacts == 0


def test_the_opening_clears_every_penetration():
    sc = scene()
    m = sc.model
    d = mujoco.MjData(m)
    d.qpos[:] = sc.qpos(SOLVED)
    mujoco.mj_fwdPosition(m, d)
    mask = m.geom_contype == 2
    _, _, dist, _ = object_contacts(m, d, sc.object_body["box"], mask)
    assert len(dist) >= 2 and dist.min() < -0.0009                  # both pads 1 mm inside
    th, base, retreat, _ = open_pose(sc, d, SOLVED, sc.object_body["box"], HoldSettings())
    d.qpos[:] = sc.qpos(th, base)
    mujoco.mj_fwdPosition(m, d)
    assert len(object_contacts(m, d, sc.object_body["box"], mask)[2]) == 0
    assert th[0] < SOLVED[0] and th[1] > SOLVED[1]                   # both pads moved outward
    assert th[0] > SOLVED[0] - 0.004                                 # ... not much further than needed
    assert not retreat.any()


def test_report_schema_and_trajectory_sampling():
    sc = scene()
    s = HoldSettings(settle_s=0.2, lift_s=0.2, disturb=("+x", "-z"), disturb_s=0.1, record_fps=30.0)
    r = hold_test(sc, SOLVED, "box", s)
    rep = json.loads(json.dumps(r.to_dict()))
    assert set(rep) >= {"phases", "held", "timings"}
    assert [p["name"] for p in rep["phases"]] == ["close", "settle", "lift", "disturb +x", "disturb -z"]
    for p in rep["phases"]:
        assert set(p) == {"name", "verdict", "displacement_m", "rotation_deg", "contacts", "max_penetration_m"}
        assert p["verdict"] in ("held", "slipped", "dropped")
    assert set(rep["timings"]) >= {"open_s", "simulate_s", "total_s", "simulated_s", "realtime_factor"}
    tr = r.trajectory
    total = 0.3 + 0.2 + 0.2 + 0.2
    assert len(tr) == int(np.floor(total * 30 + 1e-9)) + 1
    np.testing.assert_allclose(tr.times, np.arange(len(tr)) / 30.0, atol=sc.model.opt.timestep / 2)
    assert tr.theta.shape == (len(tr), 2) and tr.base.shape == (len(tr), 6)
    assert tr.objects["box"].shape == (len(tr), 7)
    np.testing.assert_allclose(tr.theta, tr.qpos[:, sc.dof_qpos] / sc.dof_scale, atol=0)
    np.testing.assert_allclose(np.linalg.norm(tr.objects["box"][:, 3:], axis=1), 1.0, atol=1e-9)
    # the model's gravity is restored after the disturbances
    np.testing.assert_allclose(sc.model.opt.gravity, [0, 0, -9.81])


def test_stop_flag_and_progress():
    sc = scene()
    calls = []
    r = hold_test(sc, SOLVED, "box", progress=calls.append, stop=lambda: len(calls) >= 40)
    assert r.stopped and not r.held
    assert 0 < len(r.phases) < 9                                    # 40 samples of 10 ms: into the settle
    assert calls == sorted(calls) and 0.0 <= calls[0] and calls[-1] < 1.0
    assert r.to_dict()["stopped"] is True
    np.testing.assert_allclose(sc.model.opt.gravity, [0, 0, -9.81])


def test_bad_input():
    sc = scene()
    with pytest.raises(ContactEditError, match="not a free object"):
        hold_test(sc, SOLVED, "mug")
    with pytest.raises(ContactEditError, match="2 finite values"):
        hold_test(sc, np.zeros(3), "box")
    with pytest.raises(ContactEditError, match="disturbance axes"):
        hold_test(sc, SOLVED, "box", HoldSettings(disturb=("+w",)))
    with pytest.raises(ContactEditError, match="duration"):
        hold_test(sc, SOLVED, "box", HoldSettings(settle_s=-1.0))
    with pytest.raises(ContactEditError, match="impratio"):
        scene(impratio=0.5)


def test_exported_mjcf_gives_the_same_verdicts(tmp_path):
    """The scene written by export_mjcf, reloaded standalone (load_scene:
    the XML alone, no rig), holds the box the same way: same verdicts,
    displacements to a fraction of a mm (6-digit XML); without friction
    both drop it."""
    from contact_edit_ext.solvers.sim import export_mjcf
    from contact_edit_ext.solvers.sim.scene import load_scene
    s = HoldSettings(disturb=("+x", "-z"), record_fps=None)
    for friction, verdicts in (((1.0, 0.005, 0.0001), ["held"] * 5),
                               ((0.0, 0.0, 0.0), None)):
        sc = scene(friction=friction)
        again = load_scene(export_mjcf(sc, tmp_path / "gripper.xml"))       # theta from the keyframe
        assert (again.model.opt.impratio, again.model.opt.noslip_iterations) == (10.0, 3)
        a, b = hold_test(sc, SOLVED, "box", s), hold_test(again, again.theta, "box", s)
        assert [p.verdict for p in a.phases] == [p.verdict for p in b.phases]
        if verdicts is not None:
            assert [p.verdict for p in a.phases] == verdicts
            np.testing.assert_allclose([p.displacement_m for p in b.phases],
                                       [p.displacement_m for p in a.phases], atol=2e-4)
            np.testing.assert_allclose([p.rotation_deg for p in b.phases],
                                       [p.rotation_deg for p in a.phases], atol=0.2)
        else:
            assert a.verdict("lift") == b.verdict("lift") == "dropped"
