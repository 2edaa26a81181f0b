# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactMPC pick-up and hand-off task (thesis §7.3, issue 16), from a
demonstration retargeted onto the Allegro hand with our pipeline.

**Source motion** (:func:`handoff_motion`, no bpy): the default hand's
reach-grasp-lift-release of the mug over the table (``assets/motion.py``),
extended with a hand-off: after the lift the hand carries the mug
``shift`` metres along the table's edge (world, at the lift height),
lowers it onto the table at that **second location**, releases it there
and retreats.  Phases (fingers, root, weight in control points)
``PHASES``; the spline is one clamped uniform cubic B-spline per DOF on
the retargeting fit's own knots; the mug rides rigidly with the root bone
between the end of the grasp and the end of the place plateau.

**Demonstration** (made by ``scripts/make_mpc_demos.py`` with the bpy
module; committed as ``assets/mpc_demos/handoff.npz``): that motion
retargeted onto the Allegro (``import_robot_hand``, its wrapper), the
MuJoCo scene of the Allegro rig, the mug (free) and the table (fixed)
(``read_scene`` → ``build_scene``) and the task (``task_from_retarget``),
stored as arrays (:func:`save_demo`) so the study and the tests rebuild the
:class:`~solvers.sim.mpc.task.MPCTask` without Blender
(:func:`handoff_task`).

**Completed** (:func:`handoff_completion`): the mug's final position is
within ``PLACE_M`` (2 cm) of its demonstrated final position (the second
location) and it was **not dropped**: at no simulation step while the
demonstration holds the mug at least ``AIR_M`` (3 cm) above its resting
height is the simulated mug more than ``DROP_M`` (3 cm) below the
demonstrated height.

World frame, metres, radians; demonstration frames at ``fps``.
"""
import json
import pathlib
from dataclasses import dataclass

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent
DEMO = ROOT / "mpc_demos" / "handoff.npz"
SCHEMA = "contact_edit.mpc_demo/1"

# phase -> (fingers 'open'/'half'/'shape'/'grasp', root key pose, weight in control points)
PHASES = (("approach", "open", "far", 3), ("shape", "half", "far", 2), ("reach", "shape", "pre", 2),
          ("grasp", "grasp", "near", 4), ("lift", "grasp", "up", 3), ("carry", "grasp", "up2", 3),
          ("place", "grasp", "near2", 4), ("release", "shape", "pre2", 2), ("unshape", "half", "far2", 2),
          ("retreat", "open", "far2", 3))
N_CONTROL = sum(p[3] for p in PHASES)          # 28: one control point per weight unit
PLACE_M, DROP_M, AIR_M = 0.02, 0.03, 0.03


def _translation(d):
    T = np.eye(4)
    T[:3, 3] = d
    return T


def keyed_motion(rig, theta_grasp, object_matrix, key, phases, fps, n_frames, attach, after=None, table=None):
    """A ``motion.SourceMotion`` on the retargeting fit's knots from key
    poses: ``key`` {name: theta (D,)} (the root where each phase holds),
    ``phases`` ((name, fingers 'open'/'half'/'shape'/'grasp', key name,
    control points), ...); the fingers of 'open' / 'shape' / 'half' are the
    rest pose, ``key['pre']`` and halfway.  The object (world matrix
    ``object_matrix`` at the grasp) rides rigidly with the root bone from
    the start of phase ``attach[0]``'s plateau to the end of phase
    ``attach[1]``, stands still before and at ``after`` (4, 4) after
    (default where it was let go)."""
    from contact_edit_ext.contact_edit.errors import ContactEditError
    from contact_edit_ext.solvers.retarget import spline as bspline
    from .motion import SourceMotion, root_dofs
    n_control = sum(p[3] for p in phases)
    n_frames = int(n_frames)
    if n_frames < 2 * n_control:
        raise ContactEditError(f"The motion needs at least {2 * n_control} frames, got {n_frames}")
    M0 = np.asarray(object_matrix, float)
    roots = root_dofs(rig)
    fingers = np.setdiff1d(np.arange(rig.n_dofs), roots)
    opened = np.clip(rig.rest_theta, rig.lower, rig.upper)
    control, spans = [], {}
    for name, hand_pose, where, c in phases:
        th = key[where].copy()
        if hand_pose != "grasp":
            th[fingers] = {"open": opened, "half": 0.5 * (opened + key["pre"]), "shape": key["pre"]}[hand_pose][fingers]
        spans[name] = (len(control), len(control) + c)
        control += [th] * c
    control = np.clip(np.array(control), rig.lower, rig.upper)
    knots = bspline.uniform_knots(n_frames, n_control)
    spl = bspline.CubicSpline(knots, control, frames=n_frames, dof_names=rig.dof_names())
    theta = spl.evaluate(np.arange(n_frames, dtype=float))
    held = {n: (float(knots[s + 3]), float(knots[e])) for n, (s, e) in spans.items() if e - s >= 4}
    first, last = float(knots[spans[attach[0]][0] + 3]), float(knots[spans[attach[1]][1]])
    b = rig.dofs[roots[0]].bone
    inv0 = np.linalg.inv(rig.skin_matrices(np.asarray(theta_grasp, float))[0][b]) @ M0
    V = np.empty((n_frames, len(rig.X), 3))
    Mo = np.repeat(M0[None], n_frames, axis=0)
    end = None
    for f in range(n_frames):
        V[f] = rig.skin(theta[f])[0]
        if first <= f <= last:
            Mo[f] = end = rig.skin_matrices(theta[f])[0][b] @ inv0
        elif f > last:
            Mo[f] = end if after is None else after
    return SourceMotion(theta=theta, spline=spl, vertices=V, faces=rig.faces, object_matrices=Mo, fps=float(fps),
                        table=table, attached=(first, last), phases=held, dof_names=rig.dof_names())


def reach_keys(rig, theta_grasp, table, solid, approach=0.10, clearance=0.005):
    """The key poses of a reach: ``near`` the grasp, ``pre`` it pushed
    ``clearance`` m clear of the solid and the table (``motion.push_out``),
    ``far`` the pre-shape ``approach`` m back (horizontally, away from the
    object's centre)."""
    from .motion import box_corners, moved_root, push_out
    theta_grasp = rig.check_theta(np.asarray(theta_grasp, float)).copy()
    away = rig.skin(theta_grasp)[0].mean(axis=0) - solid.V.mean(axis=0)
    away[2] = 0.0
    away /= max(np.linalg.norm(away), 1e-12)
    pre = push_out(rig, theta_grasp, solid.with_fill(box_corners(table)), clearance).theta
    return {"near": theta_grasp, "pre": pre, "far": moved_root(rig, pre, _translation(approach * away))}, away


def handoff_motion(rig, theta_grasp, object_matrix, table, solid, fps=24.0, n_frames=96, approach=0.10,
                   lift=0.10, shift=0.15, clearance=0.005):
    """A ``motion.SourceMotion``: reach, grasp, lift by ``lift`` m, carry by
    ``shift`` m along the table's y axis (its edge), place, release and
    retreat there.  ``theta_grasp`` (D,) the grasp (root included),
    ``object_matrix`` (4, 4) the mug's world matrix at the grasp, ``table``
    a ``problem.Box``, ``solid`` the mug as a ``motion.Solid`` (world, for
    the pre-shape pushed ``clearance`` m clear).  ``n_frames`` >= 2 x 28."""
    from .motion import moved_root
    key, _ = reach_keys(rig, theta_grasp, table, solid, approach, clearance)
    along = table.matrix[:3, 1] * float(shift)                  # the table's edge direction
    there = _translation(along)
    g = key["near"]
    key.update(up=moved_root(rig, g, _translation([0, 0, lift])),
               up2=moved_root(rig, g, _translation(along + [0, 0, lift])),
               near2=moved_root(rig, g, there), pre2=moved_root(rig, key["pre"], there),
               far2=moved_root(rig, key["far"], there))
    return keyed_motion(rig, g, object_matrix, key, PHASES, fps, n_frames, ("grasp", "place"),
                        after=there @ np.asarray(object_matrix, float), table=table)


# ------------------------------------------------------------------ the stored demonstration
@dataclass(frozen=True)
class MPCDemo:
    """A retargeted demonstration as the tracking task needs it (arrays of
    ``task_from_retarget``'s task): ``scene_xml`` the MuJoCo scene (MJCF,
    ``SimScene.spec.to_xml()``, with its ``contact_edit.map``), ``qpos0``
    (nq,), ``knots`` / ``control`` (M, nu) the motion per actuator (qpos
    units), ``root`` the root columns, ``object_name``, ``object_demo``
    (F, 7) q̂_o, ``expected`` (F, P), ``pair_body`` (P,) body names of the
    hand sites, ``pair_hand`` / ``pair_object`` (P, 3) the sites in their
    bodies' frames (the object sites on the object body), ``theta`` (F, D)
    the retargeted rig DOFs, ``object_matrices`` (F, 4, 4), ``meta`` dict."""
    scene_xml: str
    qpos0: np.ndarray
    knots: np.ndarray
    control: np.ndarray
    root: np.ndarray
    object_name: str
    object_demo: np.ndarray
    expected: np.ndarray
    pair_body: np.ndarray
    pair_hand: np.ndarray
    pair_object: np.ndarray
    theta: np.ndarray
    object_matrices: np.ndarray
    meta: dict

    @property
    def fps(self):
        return float(self.meta["fps"])


def demo_from_task(task, sim, object_name, theta, matrices, meta):
    """An :class:`MPCDemo` of a task built by ``task_from_retarget`` on the
    scene ``sim``: the sites read back from the task's model."""
    import mujoco
    m = task.model
    P = len(task.hand_sensor)
    hs = [m.site(f"mpc.c{p}.hand") for p in range(P)]
    os_ = [m.site(f"mpc.c{p}.object") for p in range(P)]
    return MPCDemo(scene_xml=sim.spec.to_xml(), qpos0=np.asarray(task.qpos0, float).copy(),
                   knots=task.spline.knots.copy(), control=task.spline.control.copy(),
                   root=np.asarray(task.root, np.int64).copy(), object_name=object_name,
                   object_demo=task.object_demo.copy(), expected=task.expected.copy(),
                   pair_body=np.array([m.body(int(s.bodyid[0])).name for s in hs]),
                   pair_hand=np.array([s.pos for s in hs], float).reshape(P, 3),
                   pair_object=np.array([s.pos for s in os_], float).reshape(P, 3),
                   theta=np.asarray(theta, float), object_matrices=np.asarray(matrices, float),
                   meta=dict(meta, schema=SCHEMA, mujoco=mujoco.__version__))


def save_demo(path, demo):
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = {k: getattr(demo, k) for k in demo.__dataclass_fields__ if k not in ("meta", "scene_xml", "object_name")}
    np.savez_compressed(path, meta=np.array(json.dumps(demo.meta)), scene_xml=np.array(demo.scene_xml),
                        object_name=np.array(demo.object_name), **d)
    return path


def load_demo(path=DEMO):
    """The :class:`MPCDemo` stored at ``path``; ContactEditError when it is
    missing or of another schema (regenerate: scripts/make_mpc_demos.py)."""
    from contact_edit_ext.contact_edit.errors import ContactEditError
    path = pathlib.Path(path)
    if not path.is_file():
        raise ContactEditError(f"No demonstration at {path}: make it with scripts/make_mpc_demos.py")
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("schema") != SCHEMA:
            raise ContactEditError(f"{path.name} is not a ContactMPC demonstration of this version "
                                   f"(schema {meta.get('schema')!r}): regenerate it with scripts/make_mpc_demos.py")
        kw = {k: z[k] for k in MPCDemo.__dataclass_fields__ if k not in ("meta", "scene_xml", "object_name")}
        return MPCDemo(scene_xml=str(z["scene_xml"]), object_name=str(z["object_name"]), meta=meta, **kw)


def drop_and_lift(q, demo_z, rest_z):
    """(max_drop_m, lift_m) of the simulated object positions ``q`` (N, >= 3;
    row i at frame (i + 1) / N * (F - 1) of the demonstration): the largest
    shortfall below the demonstrated height ``demo_z`` (F,) while the
    demonstration holds the object ``AIR_M`` above ``rest_z``, and the
    highest simulated lift above ``rest_z``."""
    F = len(demo_z)
    frames = (np.arange(1, len(q) + 1) / len(q)) * (F - 1)
    zd = np.interp(frames, np.arange(F), demo_z)
    air = zd >= rest_z + AIR_M
    drop = float((zd - q[:, 2])[air].max()) if air.any() else 0.0
    return drop, float(q[:, 2].max() - rest_z)


def handoff_completion(object_demo, object_qpos, rest_z):
    """callable(qpos (N, nq)) -> the completion dict (see the module doc):
    ``final_position_error_m``, ``final_rotation_error_deg``,
    ``max_drop_m`` (largest shortfall below the demonstrated height while
    the demonstration holds the mug in the air), ``lift_m`` (highest
    simulated lift above ``rest_z``), ``dropped``, ``completed``.  The
    qpos rows are the simulation steps spread evenly over the
    demonstration (row i at frame (i + 1) / N * (F - 1))."""
    demo = np.asarray(object_demo, float)
    qadr = np.asarray(object_qpos, np.int64)

    def completion(qpos):
        q = np.asarray(qpos)[:, qadr]
        drop, lift = drop_and_lift(q, demo[:, 2], rest_z)
        end = q[-1]
        err = float(np.linalg.norm(end[:3] - demo[-1, :3]))
        dot = abs(float(end[3:] @ demo[-1, 3:]) / max(np.linalg.norm(end[3:]), 1e-12))
        dropped = bool(drop > DROP_M)
        return {"final_position_error_m": err,
                "final_rotation_error_deg": float(np.degrees(2 * np.arccos(min(1.0, dot)))),
                "max_drop_m": drop, "lift_m": lift, "dropped": dropped,
                "completed": bool(err <= PLACE_M and not dropped)}
    return completion


def task_from_demo(demo, name="handoff", completion=None):
    """The :class:`~solvers.sim.mpc.task.MPCTask` of a stored demonstration,
    without Blender: the scene MJCF reloaded (``scene_from_model``), the
    contact sites and their framepos sensors added as ``task_from_retarget``
    adds them, the hand and object geoms chosen by its rule."""
    import mujoco
    from contact_edit_ext.contact_edit.errors import ContactEditError
    from contact_edit_ext.solvers.retarget.spline import CubicSpline
    from contact_edit_ext.solvers.sim.mpc import MPCTask
    from contact_edit_ext.solvers.sim.scene import scene_from_model
    try:
        spec = mujoco.MjSpec.from_string(demo.scene_xml)
        sim = scene_from_model(spec.compile(), spec)
    except ValueError as e:
        raise ContactEditError(f"MuJoCo could not load the demonstration's scene: {e}") from None
    obj = demo.object_name
    obj_body = sim.model.body(sim.object_body[obj]).name
    P = len(demo.pair_body)
    for p in range(P):
        spec.body(str(demo.pair_body[p])).add_site(name=f"mpc.c{p}.hand", pos=demo.pair_hand[p].tolist(),
                                                   size=[0.003, 0, 0], group=4)
        spec.body(obj_body).add_site(name=f"mpc.c{p}.object", pos=demo.pair_object[p].tolist(),
                                     size=[0.003, 0, 0], group=4)
    for p in range(P):
        for side in ("hand", "object"):
            spec.add_sensor(name=f"mpc.c{p}.{side}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"mpc.c{p}.{side}")
    model = spec.compile()
    sens = np.array([model.sensor_adr[model.sensor(f"mpc.c{p}.{s}").id] for p in range(P)
                     for s in ("hand", "object")], np.int64).reshape(-1, 2)
    bone_bodies = set(int(b) for b in sim.bone_body) | {model.body("hand.base").id}
    hand_geoms = np.array([g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bone_bodies
                           and (model.geom_contype[g] or model.geom_conaffinity[g])], np.int64)
    object_geoms = np.flatnonzero(model.geom_bodyid == sim.object_body[obj]).astype(np.int64)
    joints = np.concatenate([sim.dof_joint, sim.base_joint])
    adr = sim.object_qpos[obj]
    qadr = np.arange(adr, adr + 7)
    if completion is None:
        completion = handoff_completion(demo.object_demo, qadr, float(demo.object_demo[0, 2]))
    return MPCTask(name=name, model=model, qpos0=demo.qpos0.copy(), spline=CubicSpline(demo.knots, demo.control),
                   root=demo.root.copy(), fps=demo.fps, object_qpos=qadr, object_demo=demo.object_demo.copy(),
                   hand_sensor=sens[:, 0], object_sensor=sens[:, 1], expected=demo.expected.copy(),
                   hand_geoms=hand_geoms, object_geoms=object_geoms,
                   hand_dofs=model.jnt_dofadr[joints].astype(np.int64), completion=completion)


def handoff_task(path=DEMO):
    """The pick-up and hand-off task from the committed demonstration."""
    return task_from_demo(load_demo(path), name="handoff")
