# SPDX-License-Identifier: GPL-3.0-or-later
"""Full-body staged posing (thesis Fig. 5.11): the generated Rigify human
(assets/body.py) sits down in the chair through its FK controls, root ->
legs -> arms (scripts/sit_demo.py), measured through the depsgraph."""
import pathlib
import sys
from dataclasses import dataclass

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
for p in (ROOT, ROOT / "scripts"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from contact_edit_ext.contact_edit.errors import ContactEditError  # noqa: E402
from contact_edit_ext.operators import bridge  # noqa: E402

from assets import body  # noqa: E402
import sit_demo  # noqa: E402

# LM iterations per stage in the test (the demo runs 40): root, legs, arms
ITERS = (5, 12, 14)


@dataclass
class Sit:
    scene: object
    rig: object
    contacts: list
    stages: list
    skin: object


@pytest.fixture(scope="module")
def sit(registered):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = body.build(bpy)
    skin = bridge.surface_mesh(scene.body)
    meshes = {"chair": bridge.surface_mesh(scene.chair), "floor": bridge.surface_mesh(scene.floor)}
    rig = sit_demo.body_rig(scene)
    contacts = sit_demo.author_contacts(skin, meshes, body.rest_bones(scene.rig, body.body_bones()), rig)
    sit_demo.store_contacts(scene, contacts)
    stages = sit_demo.solve_stages(rig, contacts, sit_demo.default_stages(), rig.rest_theta, max_iter=ITERS,
                                   penetration_of=meshes)
    yield Sit(scene, rig, contacts, stages, skin)
    from rigify_scene import forget_rigify
    forget_rigify()


def _dofs(rig, bones):
    return np.array([k for k, d in enumerate(rig.dofs) if rig.names[d.bone] in bones])


def test_the_asset_builds(sit):
    """A Rigify rig in FK, a watertight skin weighted at every vertex to the
    body's deform bones only, a chair and a floor, the contacts paired."""
    sc = sit.scene
    assert "rig_id" in sc.rig.data.keys() and len(sc.rig.data.bones) > 200
    assert all(sc.rig.pose.bones[f"{p}.{s}"]["IK_FK"] == 1.0 for p in ("thigh_parent", "upper_arm_parent")
               for s in "LR")
    assert body.unweighted(sc.body) == 0
    groups = {g.name for g in sc.body.vertex_groups}
    assert groups <= set(body.body_bones()) and {"DEF-hand.L", "DEF-foot.R", "DEF-spine"} <= groups
    assert sit.skin.n_faces > 10000 and (sit.skin.opp >= 0).all()          # closed manifold
    assert sc.report["timings_s"]["skin_s"] + sc.report["timings_s"]["weights_s"] < 20
    # the body stands on the floor, in front of the chair
    assert abs(sit.skin.V[:, 2].min()) < 0.01
    assert sit.skin.V[:, 1].max() < bridge.surface_mesh(sc.chair).V[:, 1].max()
    # six paired patches: pelvis and hands on the chair, feet on the floor
    items = {it.name: it for it in sc.body.contact_edit.patches}
    assert set(items) == {f"{r}.{s}" for r in ("pelvis", "foot", "hand") for s in "LR"}
    for name, it in items.items():
        other = sc.floor if name.startswith("foot") else sc.chair
        assert it.paired_object == other
        pi = np.array([p.pair_index for p in it.points])
        assert (pi >= 0).mean() > 0.95
    assert len(sc.chair.contact_edit.patches) == 4 and len(sc.floor.contact_edit.patches) == 2


def test_the_stages_lock_what_they_should(sit):
    """Root only: the limbs and the torso's rotation stay at rest; legs: the
    arms stay; each stage starts from and is pulled toward the previous
    stage's solution (the prior, 5.3.4)."""
    rig, (root, legs, arms) = sit.rig, sit.stages
    rest = rig.rest_theta
    limbs = _dofs(rig, set(body.LEGS) | set(body.ARMS))
    loc = np.array([k for k, d in enumerate(rig.dofs) if rig.names[d.bone] == "torso" and d.kind == "loc"])
    rot = np.array([k for k, d in enumerate(rig.dofs) if rig.names[d.bone] == "torso" and d.kind == "rot"])
    assert np.array_equal(root.theta[limbs], rest[limbs]) and np.array_equal(root.theta[rot], rest[rot])
    assert np.linalg.norm(root.theta[loc] - rest[loc]) > 0.4                 # the pelvis went to the seat
    a = _dofs(rig, set(body.ARMS))
    leg = _dofs(rig, set(body.LEGS))
    assert np.array_equal(legs.theta[a], root.theta[a])
    assert np.abs(legs.theta[leg] - root.theta[leg]).max() > 1.0             # hips and knees bend
    assert np.abs(arms.theta[a] - legs.theta[a]).max() > 0.5
    assert np.array_equal(root.prior, rest)
    assert np.array_equal(legs.prior, root.theta) and np.array_equal(arms.prior, legs.theta)


def test_sitting_contact_error(sit):
    """Seated, every region meets its contacts (bounds: the measured errors
    with margin; standing they are 0.05 - 0.75 m off) and the body stays out
    of the floor."""
    rig, contacts = sit.rig, sit.contacts
    with rig.model.session():
        standing = sit_demo.region_errors(rig, rig.rest_theta, contacts)
    seated = sit.stages[-1].regions
    bounds = {"pelvis": 0.015, "feet": 0.005, "hands": 0.012}       # measured 9.5, 1.9, 5.8 mm
    for region, bound in bounds.items():
        assert seated[region]["mean"] < bound, (region, seated[region])
        assert standing[region]["mean"] > 5 * bound
    assert sit.stages[1].regions["feet"]["mean"] < bounds["feet"]               # the feet land in stage 2
    assert sit.stages[-1].penetration["floor"]["max_depth"] < 0.01


def test_a_stage_naming_no_bones_is_refused(sit):
    rig = sit.rig
    with pytest.raises(ContactEditError, match="names no bones"):
        sit_demo.stage_locked(rig, sit_demo.Stage("empty", ("", " "), ("pelvis",)))
    with pytest.raises(ContactEditError, match="no DOF of bone 'DEF-thigh.L'"):
        sit_demo.stage_locked(rig, sit_demo.Stage("deform", ("DEF-thigh.L",), ("pelvis",)))
    with pytest.raises(ContactEditError, match="no loc of bone 'thigh_fk.L'"):
        sit_demo.stage_locked(rig, sit_demo.Stage("loc", ("thigh_fk.L.loc",), ("pelvis",)))
    # a bad later stage is refused before anything is solved
    stages = (sit_demo.Stage("root", ("torso.loc",), ("pelvis",)), sit_demo.Stage("none", (), ("feet",)))
    before = rig.model.updates
    with pytest.raises(ContactEditError, match="Stage 'none' names no bones"):
        sit_demo.solve_stages(rig, sit.contacts, stages, rig.rest_theta)
    assert rig.model.updates == before


def test_planting_the_feet_in_between(sit):
    """The thesis' in-between solve: halfway (in joint space) from standing
    to the legs stage the feet are far off their floor contacts; solving
    the legs alone for the foot contacts plants them, the root and arms
    keep the interpolated pose."""
    rig = sit.rig
    half = 0.5 * (rig.rest_theta + sit.stages[1].theta)
    planted = sit_demo.plant_feet(rig, sit.contacts, half[None], max_iter=8)[0]
    points = sit_demo.region_points(sit.contacts)
    with rig.model.session():
        before = sit_demo.region_errors(rig, half, sit.contacts, points)["feet"]["mean"]
        after = sit_demo.region_errors(rig, planted, sit.contacts, points)["feet"]["mean"]
    assert before > 0.05 and after < 0.01 and after < before / 8, (before, after)
    others = np.setdiff1d(np.arange(rig.n_dofs), _dofs(rig, set(body.LEGS)))
    assert np.array_equal(planted[others], half[others])
