# SPDX-License-Identifier: GPL-3.0-or-later
"""The doorknob task's retargeted demonstration (thesis §7.3, issue 16): the
source motion and the conversion onto the doorknob MjSpec model.

**Knob** (:func:`knob_mesh`): the MPC model's knob (``assets/mpc_tasks.py``
``KNOB_*``, ``STEM_*``) as one closed lathed mesh in the knob body's frame
(origin on the door's mid-plane on the knob axis, the axis along -y towards
the hand: the stem from the door face y = -DOOR_THICK/2 out to the rim, the
rim's outer face at y = -0.11 m), edges subdivided to <= 4 mm (contacts by
distance are between vertices).  :func:`knob_matrices` places it at the MPC
model's (door, knob) angles: world <- knob body, the door hinge about -z at
the origin, the knob hinge about the door normal.

**Grasp** (made by ``scripts/make_mpc_demos.py --task doorknob``, bpy): the
default contact set's five fingertip pads transferred (mirrored) onto the
knob's rim at ``KNOB_ANCHORS`` (the knob standing upright at ``SOLVE_AT``
under the rest hand's palm: the four fingertips round the rim's far side,
the thumb's on its near side; no palm pad: with the palm on the knob's
face the thumb's base passes through the rim), solved like ``make demo``
(SLSQP, wrist first, then every DOF: ``refine_anchors.solve``), opened out
of the knob (:func:`push_clear`), then moved rigidly with the knob onto
the door (``motion.moved_root``).

**Source motion** (:func:`knob_motion`, no bpy): ``mpc_tasks.PHASES`` at
``mpc_tasks.FPS``: approach (the pre-shape pushed 5 mm clear, from
``mpc_tasks.APPROACH`` back along the knob axis), grasp (pre-shape ->
grasp), twist (knob to ``TWIST``), pull (door to ``PULL``), hold; the knob
follows ``mpc_tasks.demonstration``'s (door, knob) angles exactly and the
hand rides rigidly with the knob from the end of the grasp.  The closed
door is the retargeting's table box (:func:`door_box`).

**Retarget** (the script): the hand-off's pipeline and annotations
(``make_mpc_demos.annotate``, ``retarget_run``, 28 control points, 3
refinement rounds), the imported Allegro's armature first placed at the
door in the grasp orientation (:func:`allegro_placement`).

**Conversion** (:func:`from_retarget`, :func:`demo_arrays`): the
retargeted Allegro palm pose (world, per frame) expressed in the doorknob
model's wrist parameterisation (:func:`wrist_targets`: three slides about
``knob_center_closed``, then hinges z, y, x, then ``mpc_tasks._palm_frame``),
the finger joints' qpos (offset + sign x bone channel) in the model's
actuator order (ff, mf, rf, th); checked: the model's palm, fingertip and
medial bodies at the converted targets within ``CHECK_TOL`` (1 mm) of the
retargeted rig's (:func:`retarget_bodies`, :func:`body_positions`).  The
expected pairs as ``task_from_retarget`` picks them.  Stored by
:func:`save_demo` (``KEYS``, assets/mpc_demos/README.md); read by
``mpc_tasks.doorknob_task``.

World frame, metres, radians.
"""
import numpy as np

from . import mpc_tasks as mt

DEMO = mt.ROOT / "mpc_demos" / "doorknob.npz"
SCHEMA = "contact_edit.mpc_doorknob_demo/1"
SOLVE_AT = np.array([0.0, 0.10, -0.16])         # the knob's body origin when the grasp is solved (the mug's place)
# patch -> (azimuth of a_1 (deg), height of a_1 (m), azimuth step (deg), height step (m)) about the upright
# knob's axis through SOLVE_AT (heights from the knob body origin: rim 0.08..0.11 m), or xyz (start, toward)
KNOB_ANCHORS = {
    "thumb tip": (200.0, 0.095, 0.0, -0.005),
    "index tip": (140.0, 0.095, 0.0, -0.005),
    "middle tip": (100.0, 0.095, 0.0, -0.005),
    "ring tip": (70.0, 0.095, 0.0, -0.005),
    "little tip": (30.0, 0.095, 0.0, -0.005),
}
CHECK_BODIES = ("palm", "ff_tip", "mf_tip", "rf_tip", "th_tip", "ff_medial", "th_medial")
PLACE = np.array([0.0, -0.10, 0.0])             # m: the imported Allegro's rest palm, from the knob centre
CHECK_TOL = 1e-3                                 # m: converted vs retargeted body positions


def knob_mesh(max_edge=0.004, sections=48):
    """(V (n, 3), F (m, 3)) of the knob (rim + stem) in the knob body frame
    (module doc): a closed, consistently wound lathe."""
    import trimesh
    face = mt.DOOR_THICK / 2
    top = mt.STEM_LENGTH + 2 * mt.KNOB_HALF
    profile = np.array([[0.0, 0.0], [mt.STEM_RADIUS, 0.0], [mt.STEM_RADIUS, mt.STEM_LENGTH],
                        [mt.KNOB_RADIUS, mt.STEM_LENGTH], [mt.KNOB_RADIUS, top], [0.0, top]])
    m = trimesh.creation.revolve(profile, sections=sections)
    V, F = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=max_edge)
    m = trimesh.Trimesh(V, F, process=True)
    V = np.asarray(m.vertices, float)
    R = _upright().T                               # lathe (z out of the door) -> knob body (-y out)
    V = V @ R.T
    V[:, 1] -= face
    return V, np.asarray(m.faces, np.int64)


def _upright():
    """Rotation (3, 3): knob body frame -> the upright solve frame (the
    knob's outward axis -y -> +z; det +1)."""
    return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def solve_matrix():
    """(4, 4) world <- knob body when the grasp is solved: upright (axis +z)
    at ``SOLVE_AT``."""
    M = np.eye(4)
    M[:3, :3] = _upright()
    M[:3, 3] = SOLVE_AT
    return M


def knob_matrices(door, knob):
    """(F, 4, 4) world <- knob body at door angles ``door`` (F,) and knob
    angles ``knob`` (F,) (the MPC model's joints: door hinge -z at the
    origin, knob hinge +y of the door at (KNOB_X, 0, KNOB_Z))."""
    from scipy.spatial.transform import Rotation
    door, knob = np.atleast_1d(np.asarray(door, float)), np.atleast_1d(np.asarray(knob, float))
    D = Rotation.from_rotvec(np.outer(-door, [0.0, 0.0, 1.0])).as_matrix()
    K = Rotation.from_rotvec(np.outer(knob, [0.0, 1.0, 0.0])).as_matrix()
    M = np.tile(np.eye(4), (len(door), 1, 1))
    M[:, :3, :3] = D @ K
    M[:, :3, 3] = D @ np.array([mt.KNOB_X, 0.0, mt.KNOB_Z])
    return M


def door_box():
    """The closed door as the retargeting's table (``problem.Box``)."""
    from contact_edit_ext.solvers.retarget.problem import Box
    M = np.eye(4)
    M[:3, 3] = (mt.DOOR_WIDTH / 2, 0.0, mt.DOOR_HEIGHT / 2)
    return Box(M, np.array([mt.DOOR_WIDTH / 2, mt.DOOR_THICK / 2, mt.DOOR_HEIGHT / 2]))


def push_clear(rig, theta, solid, axis, clearance=0.0, margin=2e-4, step=0.002, iterations=300, damping=0.05):
    """``theta`` moved out of the knob ``solid`` (world): first the whole
    hand backs off rigidly along ``axis`` (3,, world, the knob's outward
    axis) until the root bone's own skin is clear, then only the finger
    DOFs open (``motion.push_out``'s bounded damped least squares with the
    root locked) until every skin vertex is ``clearance`` m out.  On a
    knob this small ``push_out``'s root translation trades the thumb's base
    against the fingertips and drifts centimetres away; here the palm stays
    put.  Returns a ``motion.PushOut``."""
    from .motion import moved_root, push_out, root_dofs
    roots = root_dofs(rig)
    fingers = np.setdiff1d(np.arange(rig.n_dofs), roots)
    th0 = rig.check_theta(np.asarray(theta, float)).copy()
    root_bone = rig.dofs[roots[0]].bone
    own = np.flatnonzero(np.argmax(rig.vertex_binding(np.arange(len(rig.X))).W, axis=1) == root_bone)
    d, _ = solid.depth(rig.skin(th0)[0][own], band=clearance + 0.02)
    W = np.eye(4)
    W[:3, 3] = np.asarray(axis, float) * max(float(d.max()) + clearance + margin, 0.0)
    free = np.zeros(rig.n_dofs, bool)
    free[fingers] = True
    return push_out(rig, th0, solid, clearance=clearance, margin=margin, step=step, iterations=iterations,
                    damping=damping, moving=free, start=moved_root(rig, th0, W))


def knob_grasp(rig, hand, knob):
    """The source grasp (module doc) of the default ``rig`` (its rest skin
    ``hand``, SurfaceMesh) on ``knob`` (SurfaceMesh, world, at
    :func:`solve_matrix`): (grasp, pre-shape 5 mm clear) moved onto the
    closed knob at the door (D,) each, and the measurements (dict: mean
    pad-to-anchor-patch distance per pad (mm), depth, finger change,
    solver objective)."""
    from .contacts import default_object_pairs
    from .motion import Solid, moved_root
    from .refine_anchors import solve
    pairs = default_object_pairs(hand, knob, "CE_Knob", SOLVE_AT, anchors=KNOB_ANCHORS)
    solved = solve(rig, pairs, knob)
    solid, axis = Solid(knob.V, knob.F), -solve_matrix()[:3, 1]
    grasp = push_clear(rig, solved.theta, solid, axis)
    pre = push_clear(rig, grasp.theta, solid, axis, clearance=0.005)
    dist = {}
    for p in pairs:
        hf, hb, of, ob = p.points()
        P = rig.skin(grasp.theta, rig.binding(hf, hb))[0]
        dist[p.name] = round(float(np.linalg.norm(P - knob.positions(of, ob), axis=1).mean()) * 1e3, 2)
    G = knob_matrices([0.0], [0.0])[0] @ np.linalg.inv(solve_matrix())
    info = {"grasp_patch_distance_mm": dist, "grasp_depth_mm": round(grasp.depth * 1e3, 3),
            "grasp_finger_change_rad": round(grasp.finger_change, 3),
            "solve_objective": {k: float(v) for k, v in solved.objective.items()}}
    return moved_root(rig, grasp.theta, G), moved_root(rig, pre.theta, G), info


def knob_motion(rig, theta_grasp, theta_pre, fps=mt.FPS):
    """The source ``motion.SourceMotion`` (module doc): ``theta_grasp`` /
    ``theta_pre`` (D,) the grasp and its pre-shape with the knob closed at
    the door (world); frames 0..F-1 at ``fps`` over ``mt.PHASES``.  The knob
    (object) follows ``mt.demonstration``'s (door, knob) angles; the hand
    rides rigidly with it (``motion.moved_root``)."""
    from .motion import SourceMotion, moved_root
    _, obj = mt.demonstration(fps=fps)
    F = len(obj)
    t = np.arange(F) / fps
    M = knob_matrices(obj[:, 0], obj[:, 1])
    inv0 = np.linalg.inv(M[0])
    g0, g1 = mt.PHASES["grasp"]
    pre = np.asarray(theta_pre, float)
    W = np.eye(4)
    W[:3, 3] = M[0, :3, :3] @ [0.0, -mt.APPROACH, 0.0]          # back along the knob's outward axis
    far = moved_root(rig, pre, W)
    reach = mt._smooth(t, *mt.PHASES["approach"])[:, None]
    close = mt._smooth(t, g0, g1)[:, None]
    blend = far + (pre - far) * reach
    blend = blend + (np.asarray(theta_grasp, float) - pre) * close
    theta = np.array([moved_root(rig, blend[f], M[f] @ inv0) for f in range(F)])
    V = np.stack([rig.skin(th)[0] for th in theta])
    phases = {n: (float(v[0] * fps), float(v[1] * fps)) for n, v in mt.PHASES.items() if n != "end"}
    return SourceMotion(theta=theta, spline=None, vertices=V, faces=rig.faces, object_matrices=M, fps=float(fps),
                        table=door_box(), attached=(g1 * fps, float(F - 1)), phases=phases,
                        dof_names=rig.dof_names())


# ------------------------------------------------------------------ onto the doorknob model
def wrist_targets(palm):
    """(F, 6) the doorknob model's wrist actuator targets (slides x y z
    about ``knob_center_closed``, hinges z, y, x) that put the model's palm
    body at the world poses ``palm`` (F, 4, 4); the hinge angles unwrapped
    over the frames.  The model: wrist = T(k0 + s) Rz Ry Rx, palm = wrist @
    ``mt._palm_frame``."""
    import mujoco
    from scipy.spatial.transform import Rotation
    pos, q = mt._palm_frame()
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R.reshape(3, 3), pos
    W = np.asarray(palm, float) @ np.linalg.inv(T)
    ang = np.unwrap(Rotation.from_matrix(W[:, :3, :3]).as_euler("ZYX"), axis=0)
    return np.column_stack([W[:, :3, 3] - mt.knob_center_closed(), ang])


def actuator_joints(model):
    """The Allegro joint name (e.g. 'ffj0') of each finger actuator of the
    doorknob model (actuators 6..)."""
    return [model.actuator(i).name[len(mt.HAND_PREFIX):] for i in range(6, model.nu)]


def body_positions(model, theta, obj, bodies=CHECK_BODIES):
    """(F, n, 3) world positions of the hand bodies ``bodies`` (Allegro
    names) of the doorknob ``model`` at actuator targets ``theta`` (F, nu)
    and (door, knob) ``obj`` (F, 2)."""
    import mujoco
    data = mujoco.MjData(model)
    ids = [model.body(mt.HAND_PREFIX + b).id for b in bodies]
    out = np.empty((len(theta), len(ids), 3))
    for f in range(len(theta)):
        mt._set_pose(model, data, theta[f], obj[f])
        out[f] = data.xpos[ids]
    return out


def allegro_rest(path=mt.ALLEGRO):
    """{body name: (4, 4) world frame at qpos0} of the Allegro file alone
    and {body name: parent name}: the importer's rest ('World = MuJoCo's
    world at qpos0')."""
    import mujoco
    m = mujoco.MjSpec.from_file(str(path)).compile()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    frames, parent = {}, {}
    for b in range(1, m.nbody):
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = d.xmat[b].reshape(3, 3), d.xpos[b]
        frames[m.body(b).name] = M
        parent[m.body(b).name] = m.body(int(m.body_parentid[b])).name
    return frames, parent


def allegro_placement():
    """(4, 4) world <- armature of the imported Allegro before the retarget:
    its rest palm ``PLACE`` back from the closed knob's centre in the
    doorknob model's grasp orientation (``mt._palm_frame``), so the
    retargeted root angles stay small (the retarget follows the source from
    anywhere: the root's location window slides with it, pose.root_window)."""
    import mujoco
    pos, q = mt._palm_frame()
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    target = np.eye(4)
    target[:3, :3], target[:3, 3] = R.reshape(3, 3), mt.knob_center_closed() + PLACE
    rest, _ = allegro_rest()
    return target @ np.linalg.inv(rest["palm"])


def retarget_bodies(rig, theta, bodies):
    """(F, n, 4, 4) world frames of the Allegro bodies ``bodies`` posed by
    the retargeted rig DOFs ``theta`` (F, D): each body rides rigidly on
    its bone (itself, or its nearest ancestor with a bone), from its
    rest frame (:func:`allegro_rest`, the armature's space: the armature
    object may stand anywhere)."""
    from contact_edit_ext.solvers.sim.model import rig_frames, rigid
    rest, parent = allegro_rest()
    bone = []
    for b in bodies:
        while b not in rig.names:
            b = parent[b]
        bone.append(rig.names.index(b))
    rel = np.array([np.linalg.inv(rigid(rig.rest[k])) @ rest[b] for k, b in zip(bone, bodies)])   # armature space
    return np.array([rig_frames(rig, th)[bone] @ rel for th in theta])


def from_retarget(result, rig, joints, model, max_pairs=32):
    """The retargeted Allegro motion on the doorknob ``model``: a dict of
    arrays — ``theta`` (F, nu) actuator targets (the wrist from the
    retargeted palm pose, :func:`wrist_targets`; the fingers' qpos =
    offset + sign * bone channel, ``joints`` the importer's joint map),
    ``retarget_theta`` (F, D) the rig DOFs, ``expected`` (F, P), and the
    pairs ``pair_body`` (P,) (model body names), ``pair_hand`` (P, 3) (in
    that body's frame), ``pair_object`` (P, 3) (knob body frame: the
    object's frame in the retarget), picked as ``task_from_retarget`` picks
    them (farthest points on (hand point at frame 0, object point), at
    most ``max_pairs``)."""
    from contact_edit_ext.solvers.sim.mpc.from_retarget import _contact_arrays, farthest_points
    F = len(result.frames)
    col = np.array([result.dof_names.index(d.name) for d in rig.dofs], np.int64)
    theta_r = result.spline.evaluate(np.arange(F))[:, col]
    palm = retarget_bodies(rig, theta_r, ["palm"])[:, 0]
    theta = np.zeros((F, model.nu))
    theta[:, :6] = wrist_targets(palm)
    names = rig.dof_names()
    for i, j in enumerate(actuator_joints(model)):
        jm = joints[j]
        theta[:, 6 + i] = jm["offset"] + jm["sign"] * theta_r[:, names.index(f"{jm['bone']}.rot.X")]
    frame, faces, bary, obj, hand0, bone = _contact_arrays(result, rig, theta_r[0])
    picks, nearest = farthest_points(np.hstack([hand0, obj]), int(max_pairs))
    expected = np.zeros((F, len(picks)), bool)
    expected[frame, nearest] = True
    rest, _ = allegro_rest()
    body_of = {}
    for b in rest:                                     # a bone's own body: the bone named after it
        if b in rig.names:
            body_of[rig.names.index(b)] = b
    pair_body, pair_hand = [], []
    for i in picks:
        b = body_of[int(bone[i])]
        P, _ = rig.skin(theta_r[frame[i]], rig.binding(faces[i:i + 1], bary[i:i + 1]))
        B = retarget_bodies(rig, theta_r[frame[i]][None], [b])[0, 0]
        pair_body.append(mt.HAND_PREFIX + b)
        pair_hand.append(np.linalg.solve(B, np.append(P[0], 1.0))[:3])
    return {"theta": theta, "retarget_theta": theta_r, "expected": expected, "pair_body": np.array(pair_body),
            "pair_hand": np.array(pair_hand).reshape(-1, 3), "pair_object": obj[picks].reshape(-1, 3),
            "contacts": int(len(frame))}


def demo_arrays(result, rig, robot, check_frames=7):
    """(arrays, check error m, rest error m) of a retargeting ``result`` on
    the imported Allegro ``rig`` (``robot``: its ``robot_info`` record):
    :func:`from_retarget` on the doorknob model, the object angles of the
    result's frames, and the check: the model's ``CHECK_BODIES`` at the
    converted targets within ``CHECK_TOL`` of the retargeted ones at
    ``check_frames`` frames (stored as ``check_frames`` / ``check_points``);
    the rig's rest palm must be the MJCF's (the importer's world)."""
    from contact_edit_ext.solvers.sim.model import rigid
    from .retarget_scene import FRAME_START
    rest, _ = allegro_rest()
    rest_err = float(np.abs(rigid(rig.rest[rig.names.index(robot["root"])]) - rest["palm"]).max())
    assert rest_err < 1e-5, rest_err
    model = mt.build_spec().compile()
    arrays = from_retarget(result, rig, robot["joints"], model)
    frames = np.asarray(result.frames, np.int64)
    arrays["object"] = mt.demonstration(fps=result.fps)[1][frames - FRAME_START]
    idx = np.unique(np.linspace(0, len(frames) - 1, int(check_frames)).round().astype(np.int64))
    want = retarget_bodies(rig, arrays["retarget_theta"][idx], CHECK_BODIES)[:, :, :3, 3]
    err = float(np.linalg.norm(body_positions(model, arrays["theta"][idx], arrays["object"][idx]) - want,
                               axis=2).max())
    assert err < CHECK_TOL, f"the converted hand is {err * 1e3:.2f} mm off the retargeted one"
    arrays["check_frames"], arrays["check_points"] = idx, want
    return arrays, err, rest_err


# ------------------------------------------------------------------ the stored demonstration
KEYS = ("theta", "object", "expected", "pair_body", "pair_hand", "pair_object", "retarget_theta", "check_frames",
        "check_points")


def save_demo(path, arrays, meta):
    """Write the demonstration npz (``KEYS`` + ``meta`` JSON; README)."""
    import json
    import pathlib
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, meta=np.array(json.dumps(dict(meta, schema=SCHEMA))),
                        **{k: np.asarray(arrays[k]) for k in KEYS})
    return path


def load_demo(path=DEMO):
    """(arrays dict, meta dict) of the stored demonstration; ContactEditError
    when missing or of another schema (regenerate:
    ``scripts/make_mpc_demos.py --task doorknob``)."""
    import json
    import pathlib
    from contact_edit_ext.contact_edit.errors import ContactEditError
    path = pathlib.Path(path)
    if not path.is_file():
        raise ContactEditError(f"No doorknob demonstration at {path}: make it with "
                               "scripts/make_mpc_demos.py --task doorknob")
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("schema") != SCHEMA:
            raise ContactEditError(f"{path.name} is not a doorknob demonstration of this version (schema "
                                   f"{meta.get('schema')!r}): regenerate it with scripts/make_mpc_demos.py "
                                   "--task doorknob")
        return {k: z[k] for k in KEYS}, meta
