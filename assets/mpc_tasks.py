# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactMPC tasks (thesis §7.3): the doorknob task, built with MjSpec.

**Door** (world frame, metres, z up): a 0.8 x 2.0 x 0.04 m door, 2 kg,
closed in the x-z plane, its hinge the world z axis at x = y = 0
(``door`` hinge joint, axis -z: a positive angle opens the door towards
-y, towards the hand; range 0..100 deg, damping 0.5 N m s/rad).  A round
**knob** (a mushroom: rim cylinder radius 3 cm, 3 cm thick, on a 1 cm stem
6 cm from the door face) at x = 0.72 m, 1.0 m high, on the door's -y face,
on the ``knob`` hinge (the door normal, +-90 deg, a return spring
0.1 N m/rad and damping 0.01 N m s/rad).

**Latch (contact-based, no equality switching, so it also holds inside
``mujoco.rollout``)**: the knob body carries a lever, a 10 cm bar from the
knob's axis towards the door's free edge, inside the door thickness; it
passes the edge by 2 cm.  A strike block fixed to the world (the door
frame) sits just in front of the protruding lever tip: pulled, the door
swings by < 1 deg and the lever tip hits the strike.  Turning the knob
(either way) swings the lever's tip up and in: past
``LATCH_ANGLE`` (about 31 deg, measured by the tests) the tip no longer
reaches the strike and the door swings free.  The door and the knob
share no collisions (parent and child); the lever collides only with the
strike.

**Hand**: the Allegro right hand (``assets/hands/allegro``, MuJoCo
Menagerie, BSD-2-Clause, its LICENSE alongside), attached with
``MjSpec.attach`` under a floating ``wrist`` body whose origin is on the
knob axis at the knob rim's centre: three slides (world x, y, z) then
three hinges (z, then y = the door normal after the yaw, then x), each
with a position actuator (slides kp 400 N/m, hinges kp 30 N m/rad, with
damping); the hand bodies are gravity-compensated (the arm's job).  The
16 finger joints get position actuators kp 2 N m/rad (the Menagerie's
own kp 1 actuators are replaced).

**Demonstration** (default, :func:`doorknob_task`): a default-hand
approach-grasp-twist-pull retargeted onto the Allegro with our pipeline
(``assets/mpc_doorknob.py``, made by ``scripts/make_mpc_demos.py --task
doorknob``, committed as ``assets/mpc_demos/doorknob.npz``): the actuator
targets per frame (the wrist from the retargeted palm pose), fitted with
the retargeting spline on the retarget's control count (28); expected
contacts from the retarget's per-frame transferred contacts (at most 32
pairs, hand point on its Allegro body, object point in the knob frame).
:func:`demo_stats` measures it (pair distances, penetration).

**Scripted demonstration** (``doorknob_task(demo='scripted')``, kept for
its tests and the earlier studies, see docs/contact_mpc.md):
a wrist + finger trajectory keyed at 30 fps for approach (hand open, 8 cm
back), grasp (fingers curl around the rim), twist (knob to 60 deg), pull
(door to 35 deg along the knob's arc) and hold, fitted with the
retargeting spline (``solvers.retarget.spline.fit``, 24 control points).
The wrist follows the knob's pose exactly (slides = knob centre, yaw =
door angle, twist = knob angle), so the demonstrated object trajectory
(door, knob angles) and the hand agree.  Expected contacts: pairs of
points (hand point on a hand collision geom, object point on the knob),
found at the grasp pose as the closest points between each finger geom
and the knob rim within 1.5 cm (``mj_geomDistance``), active on the
frames between the grasp and the release.  Both share the timing
``PHASES`` and the object trajectory (door, knob) of :func:`demonstration`.
"""
import pathlib

import mujoco
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent
ALLEGRO = ROOT / "hands" / "allegro" / "right_hand.xml"

DOOR_WIDTH, DOOR_HEIGHT, DOOR_THICK, DOOR_MASS = 0.8, 2.0, 0.04, 2.0
KNOB_X, KNOB_Z = 0.72, 1.0
KNOB_RADIUS, KNOB_HALF, STEM_RADIUS, STEM_LENGTH = 0.03, 0.015, 0.01, 0.06
LEVER_LENGTH, LEVER_HALF = 0.10, (0.004, 0.005)        # lever bar: length from the axis, half y/z
STRIKE_X0, STRIKE_X1 = 0.806, 0.84
KNOB_SPRING, KNOB_DAMPING, DOOR_DAMPING = 0.1, 0.01, 0.5
WRIST_KP_SLIDE, WRIST_KP_HINGE, FINGER_KP = 400.0, 30.0, 2.0
FPS = 30.0
COMPLETE_DOOR = np.radians(20.0)

HAND_PREFIX = "hand/"


def knob_center_closed():
    """World position (3,) of the knob rim's centre with the door closed."""
    return np.array([KNOB_X, -DOOR_THICK / 2 - STEM_LENGTH - KNOB_HALF, KNOB_Z])


def _palm_frame():
    """Palm pose in the wrist frame: the palm's +x (its normal, the side the
    fingers curl to) along +y (into the door), its +z (the fingers) up; the
    knob rim centre (the wrist origin) sits in front of the palm."""
    R = np.column_stack([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]).astype(float)
    knob_in_palm = np.array([0.011 + 0.012 + KNOB_HALF, 0.0, -0.03])
    pos = -R @ knob_in_palm
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.reshape(-1))
    return pos, q


def build_spec(hand=True):
    """The doorknob MjSpec (timestep 1 ms, implicitfast, elliptic cones)."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = 0.001
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    w = spec.worldbody
    door = w.add_body(name="door", pos=[0, 0, 0])
    door.add_joint(name="door", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, -1], range=[0, np.radians(100)],
                   damping=DOOR_DAMPING)
    door.add_geom(name="door", type=mujoco.mjtGeom.mjGEOM_BOX, size=[DOOR_WIDTH / 2, DOOR_THICK / 2, DOOR_HEIGHT / 2],
                  pos=[DOOR_WIDTH / 2, 0, DOOR_HEIGHT / 2], mass=DOOR_MASS, contype=1, conaffinity=2,
                  rgba=[0.6, 0.45, 0.3, 1])
    knob = door.add_body(name="knob", pos=[KNOB_X, 0, KNOB_Z])
    knob.add_joint(name="knob", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], range=[-np.pi / 2, np.pi / 2],
                   stiffness=KNOB_SPRING, damping=KNOB_DAMPING, armature=1e-4)
    y_rim = -DOOR_THICK / 2 - STEM_LENGTH - KNOB_HALF
    knob.add_geom(name="knob_rim", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[KNOB_RADIUS, KNOB_HALF, 0],
                  pos=[0, y_rim, 0], quat=[np.sqrt(0.5), np.sqrt(0.5), 0, 0], mass=0.1, friction=[1.5, 0.02, 1e-4],
                  condim=4, contype=1, conaffinity=2, rgba=[0.8, 0.7, 0.2, 1])
    knob.add_geom(name="knob_stem", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[STEM_RADIUS, STEM_LENGTH / 2, 0],
                  pos=[0, -DOOR_THICK / 2 - STEM_LENGTH / 2, 0], quat=[np.sqrt(0.5), np.sqrt(0.5), 0, 0], mass=0.02,
                  friction=[1.5, 0.02, 1e-4], contype=1, conaffinity=2, rgba=[0.8, 0.7, 0.2, 1])
    knob.add_geom(name="lever", type=mujoco.mjtGeom.mjGEOM_BOX, size=[LEVER_LENGTH / 2, *LEVER_HALF],
                  pos=[LEVER_LENGTH / 2, 0, 0], mass=0.01, contype=4, conaffinity=4, rgba=[0.5, 0.5, 0.5, 1])
    w.add_geom(name="strike", type=mujoco.mjtGeom.mjGEOM_BOX,
               size=[(STRIKE_X1 - STRIKE_X0) / 2, 0.012, 0.06],
               pos=[(STRIKE_X0 + STRIKE_X1) / 2, -LEVER_HALF[0] - 0.0125, KNOB_Z], contype=4, conaffinity=4,
               rgba=[0.3, 0.3, 0.3, 1])
    w.add_site(name="knob_home", pos=knob_center_closed().tolist())
    if hand:
        _add_hand(spec)
    return spec


def _add_hand(spec):
    wrist = spec.worldbody.add_body(name="wrist", pos=knob_center_closed().tolist(), gravcomp=1)
    joints = []
    for i, ax in enumerate(np.eye(3)):
        joints.append(wrist.add_joint(name=f"wrist_t{'xyz'[i]}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=ax.tolist(),
                                      range=[-0.5, 0.5], damping=40.0, armature=0.1))
    for i in (2, 1, 0):
        joints.append(wrist.add_joint(name=f"wrist_r{'xyz'[i]}", type=mujoco.mjtJoint.mjJNT_HINGE,
                                      axis=np.eye(3)[i].tolist(), range=[-np.pi, np.pi], damping=2.0, armature=0.01))
    wrist.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.005, 0, 0], contype=0, conaffinity=0, mass=0.05,
                   group=4)
    pos, q = _palm_frame()
    frame = wrist.add_frame(pos=pos.tolist(), quat=q.tolist())
    child = mujoco.MjSpec.from_file(str(ALLEGRO))
    for a in list(child.actuators):
        child.delete(a)
    palm = child.body("palm")
    palm.quat = [1, 0, 0, 0]
    frame.attach_body(palm, HAND_PREFIX, "")
    for b in spec.bodies:
        if b.name.startswith(HAND_PREFIX):
            b.gravcomp = 1
    for g in spec.geoms:
        if g.name.startswith(HAND_PREFIX) or (g.parent.name.startswith(HAND_PREFIX)):
            if g.contype or g.conaffinity:
                g.contype, g.conaffinity = 2, 1
                g.friction = [1.5, 0.02, 1e-4]
    for j in joints:
        kp = WRIST_KP_SLIDE if j.type == mujoco.mjtJoint.mjJNT_SLIDE else WRIST_KP_HINGE
        a = spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=kp, kv=0.0)
        a.ctrlrange = j.range
        a.ctrllimited = True
    for j in spec.joints:
        if j.name.startswith(HAND_PREFIX):
            a = spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=FINGER_KP, kv=0.0)
            a.ctrlrange = j.range
            a.ctrllimited = True
    return wrist


# --- the demonstration ---------------------------------------------------------------------------------

FINGERS_CLOSED = (0.0, 1.4, 1.4, 1.0)            # ff / mf / rf: base, proximal, medial, distal (rad)
THUMB_OPEN, THUMB_CLOSED = (0.263, 0.0, 0.0, 0.0), (1.3, 0.6, 0.8, 0.8)
APPROACH = 0.08                                   # m the hand starts back from the grasp
PHASES = {"approach": (0.0, 0.5), "grasp": (0.5, 1.1), "twist": (1.1, 2.1), "pull": (2.1, 3.6), "end": 4.0}
TWIST, PULL = np.radians(60.0), np.radians(35.0)
CONTACT_REACH = 0.015                            # m: finger geoms this close to the rim at the grasp pair up
N_CONTROL = 24


def _smooth(t, a, b):
    s = np.clip((t - a) / (b - a), 0.0, 1.0)
    return s * s * (3 - 2 * s)


def latch_angle():
    """Knob angle (rad) past which the lever's tip clears the strike:
    L cos a + h sin a = strike x - knob x (the lever's far corner)."""
    L, h, x = LEVER_LENGTH, LEVER_HALF[1], STRIKE_X0 - KNOB_X
    a = np.linspace(0, np.pi / 2, 200001)
    return float(a[np.argmax(L * np.cos(a) + h * np.sin(a) < x)])


def demonstration(fps=FPS, closing=(1.0, 1.0, 1.0, 1.0)):
    """Scripted twist-then-pull: per frame (F,) the wrist (6: slides x y z,
    hinges z y x) + 16 finger targets in actuator order (F, 22), and the
    object configuration (door, knob) (F, 2) rad.  The wrist follows the
    knob's pose: slides = knob rim centre - its closed position, yaw =
    -door (the door hinge is -z), twist = knob angle.  ``closing`` (4,):
    how far each chain (ff, mf, rf, thumb) goes from open to the wrap pose
    ``FINGERS_CLOSED`` / ``THUMB_CLOSED`` (1 = all the way)."""
    t = np.arange(int(round(PHASES["end"] * fps)) + 1) / fps
    g0, g1 = PHASES["grasp"]
    close = _smooth(t, g0, g1)[:, None]
    knob = TWIST * _smooth(t, *PHASES["twist"])
    door = PULL * _smooth(t, *PHASES["pull"])
    k0 = knob_center_closed()
    c, s = np.cos(-door), np.sin(-door)
    centre = np.stack([c * k0[0] - s * k0[1], s * k0[0] + c * k0[1], np.full_like(t, k0[2])], axis=1)
    slides = centre - k0
    slides[:, 1] -= APPROACH * (1 - _smooth(t, *PHASES["approach"]))
    wrist = np.column_stack([slides, -door, knob, np.zeros_like(t)])
    a = np.asarray(closing, float)
    f = [np.asarray(FINGERS_CLOSED) * (close * a[i]) for i in range(3)]
    o, c_ = np.asarray(THUMB_OPEN), np.asarray(THUMB_CLOSED)
    thumb = o + (c_ - o) * (close * a[3])
    theta = np.column_stack([wrist, *f, thumb])
    return theta, np.column_stack([door, knob])


CHAINS = ("ff", "mf", "rf", "th")


def touch_closing(model, tol=1e-4):
    """Per chain (ff, mf, rf, thumb) the closing fraction at which it first
    touches the knob (rim or stem) at the grasp pose of
    :func:`demonstration`: bisection on the chain's smallest signed geom
    distance (``mj_geomDistance``), to ``tol``.  What a kinematic retarget
    gives: the contact points meet, nothing squeezes."""
    data = mujoco.MjData(model)
    f = int(round(PHASES["grasp"][1] * FPS))
    knob = [model.geom("knob_rim").id, model.geom("knob_stem").id]
    fromto = np.zeros(6)
    full, none = demonstration(closing=np.ones(4))[0][f], demonstration(closing=np.zeros(4))[0][f]
    out = []
    for i, chain in enumerate(CHAINS):
        geoms = [g for g in range(model.ngeom) if model.geom_contype[g]
                 and model.body(model.geom_bodyid[g]).name.startswith(HAND_PREFIX + chain)]
        cols = slice(6 + 4 * i, 10 + 4 * i)

        def gap(a):
            q = full.copy()
            q[cols] = none[cols] + (full[cols] - none[cols]) * a     # the pose is linear in the closing
            _set_pose(model, data, q, (0.0, 0.0))
            return min(mujoco.mj_geomDistance(model, data, g, k, 0.1, fromto) for g in geoms for k in knob)
        lo, hi = 0.0, 1.0
        if gap(hi) > 0:
            raise ValueError(f"the {chain} chain does not reach the knob")
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
        out.append(lo)
    return np.array(out)


def _closest_pairs(model, theta_grasp):
    """(hand geom, hand point in its body frame, object point in the knob
    frame) of each hand collision geom within CONTACT_REACH of the rim at
    the grasp pose."""
    data = mujoco.MjData(model)
    _set_pose(model, data, theta_grasp, (0.0, 0.0))
    rim = model.geom("knob_rim").id
    knob_body = model.body("knob").id
    out = []
    fromto = np.zeros(6)
    for g in range(model.ngeom):
        if not model.body(model.geom_bodyid[g]).name.startswith(HAND_PREFIX) or not model.geom_contype[g]:
            continue
        dist = mujoco.mj_geomDistance(model, data, g, rim, 0.05, fromto)
        if dist > CONTACT_REACH:
            continue
        b = model.geom_bodyid[g]
        ph = data.xmat[b].reshape(3, 3).T @ (fromto[:3] - data.xpos[b])
        po = data.xmat[knob_body].reshape(3, 3).T @ (fromto[3:] - data.xpos[knob_body])
        out.append((g, ph, po))
    return out


def _set_pose(model, data, theta, obj):
    """qpos from actuator targets ``theta`` (nu,) and (door, knob)."""
    data.qpos[:] = 0
    data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]] = theta
    data.qpos[model.joint("door").qposadr[0]] = obj[0]
    data.qpos[model.joint("knob").qposadr[0]] = obj[1]
    mujoco.mj_forward(model, data)


def doorknob_task(squeeze=0.0, demo="retargeted", path=None):
    """The doorknob :class:`~solvers.sim.mpc.MPCTask` (see the module doc).
    ``demo='retargeted'`` (default): from the committed retargeted
    demonstration (``assets/mpc_demos/doorknob.npz``, or ``path``;
    ``assets/mpc_doorknob.py``).  ``demo='scripted'``: the scripted one,
    the fingers closed to :func:`touch_closing` times ``1 + squeeze`` (0:
    they touch the knob and do not squeeze, as a kinematic retarget)."""
    from ..contact_edit.errors import ContactEditError
    if demo == "retargeted":
        if squeeze:
            raise ContactEditError("squeeze applies to the scripted doorknob demonstration only")
        from .mpc_doorknob import DEMO, load_demo
        arrays, meta = load_demo(path or DEMO)
        spec = build_spec()
        pairs = list(zip(arrays["pair_body"], arrays["pair_hand"], arrays["pair_object"]))
        return _task(spec, pairs, arrays["theta"], arrays["object"], arrays["expected"],
                     int(meta["n_control"]), float(meta["fps"]))
    if demo != "scripted":
        raise ContactEditError(f"Unknown doorknob demonstration {demo!r}: 'retargeted' or 'scripted'")
    spec = build_spec()
    model = spec.compile()
    closing = np.minimum(touch_closing(model) * (1.0 + squeeze), 1.0)
    theta, obj = demonstration(closing=closing)
    grasp_frame = int(round(PHASES["grasp"][1] * FPS))
    pairs = [(model.body(model.geom_bodyid[g]).name, ph, po) for g, ph, po in _closest_pairs(model, theta[grasp_frame])]
    t = np.arange(len(theta)) / FPS
    active = (t >= PHASES["grasp"][1]) & (t <= PHASES["end"])
    return _task(spec, pairs, theta, obj, np.repeat(active[:, None], len(pairs), axis=1), N_CONTROL, FPS)


def _task(spec, pairs, theta, obj, expected, n_control, fps):
    """The MPCTask on the doorknob ``spec``: ``pairs`` [(hand body name,
    hand point in its frame, object point in the knob frame)], actuator
    targets ``theta`` (F, nu) fitted with ``n_control`` control points,
    (door, knob) ``obj`` (F, 2), ``expected`` (F, P), at ``fps``."""
    from ..solvers.retarget.spline import fit
    from ..solvers.sim.mpc.task import MPCTask
    for p, (body, ph, po) in enumerate(pairs):
        spec.body(str(body)).add_site(name=f"c{p}_hand", pos=np.asarray(ph, float).tolist(), size=[0.003, 0, 0],
                                      group=4)
        spec.body("knob").add_site(name=f"c{p}_object", pos=np.asarray(po, float).tolist(), size=[0.003, 0, 0],
                                   group=4)
    for p in range(len(pairs)):
        for side in ("hand", "object"):
            spec.add_sensor(name=f"c{p}_{side}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"c{p}_{side}")
    model = spec.compile()
    lo, hi = model.actuator_ctrlrange.T
    spline = fit(theta, n_control=n_control, lower=lo, upper=hi,
                 dof_names=[model.actuator(i).name for i in range(model.nu)])
    adr = model.sensor_adr
    hand_geoms = np.array([g for g in range(model.ngeom)
                           if model.body(model.geom_bodyid[g]).name.startswith(HAND_PREFIX)
                           and model.geom_contype[g]], np.int64)
    object_geoms = np.array([model.geom("knob_rim").id, model.geom("knob_stem").id], np.int64)
    hand_dofs = np.concatenate([model.joint(model.actuator_trnid[i, 0]).dofadr for i in range(model.nu)])
    data = mujoco.MjData(model)
    _set_pose(model, data, spline.evaluate([0.0])[0], (0.0, 0.0))
    door_adr, knob_adr = model.joint("door").qposadr[0], model.joint("knob").qposadr[0]
    latch = latch_angle()

    def completion(qpos):
        door, knob = qpos[:, door_adr], qpos[:, knob_adr]
        return {"latch_released": bool(np.abs(knob).max() >= latch), "door_max_deg": float(np.degrees(door.max())),
                "knob_max_deg": float(np.degrees(np.abs(knob).max())),
                "completed": bool(np.abs(knob).max() >= latch and door.max() >= COMPLETE_DOOR)}

    return MPCTask(name="doorknob", model=model, qpos0=data.qpos.copy(), spline=spline,
                   root=np.arange(6), fps=fps, object_qpos=np.array([door_adr, knob_adr]),
                   object_demo=np.asarray(obj, float),
                   hand_sensor=adr[0::2].astype(np.int64), object_sensor=adr[1::2].astype(np.int64),
                   expected=np.asarray(expected, bool), hand_geoms=hand_geoms, object_geoms=object_geoms,
                   hand_dofs=hand_dofs, completion=completion)


def demo_stats(task):
    """Measured on a doorknob task at its demonstrated frames: the expected
    pairs' site distances (m, mean / max over the expected (frame, pair)),
    the deepest hand-knob penetration (m, > 0 = in; ``mj_geomDistance``
    between the hand's collision geoms and the rim and stem) over the
    frames with expected contacts, the frame of it, and its median over
    those frames."""
    import copy
    m = copy.copy(task.model)
    d = mujoco.MjData(m)
    theta = task.spline.evaluate(np.arange(task.n_frames, dtype=float))
    knob = [m.geom("knob_rim").id, m.geom("knob_stem").id]
    fromto, xyz = np.zeros(6), np.arange(3)
    dist, deep = [], np.zeros(task.n_frames)
    for f in np.flatnonzero(task.expected.any(axis=1)):
        _set_pose(m, d, theta[f], task.object_demo[f])
        gap = d.sensordata[task.hand_sensor[:, None] + xyz] - d.sensordata[task.object_sensor[:, None] + xyz]
        dist.append(np.linalg.norm(gap, axis=1)[task.expected[f]])
        deep[f] = -min(mujoco.mj_geomDistance(m, d, int(g), k, 0.05, fromto) for g in task.hand_geoms for k in knob)
    dist = np.concatenate(dist)
    held = deep[task.expected.any(axis=1)]
    return {"pair_distance_mean_m": float(dist.mean()), "pair_distance_max_m": float(dist.max()),
            "penetration_max_m": float(max(deep.max(), 0.0)), "penetration_frame": int(np.argmax(deep)),
            "penetration_median_m": float(max(np.median(held), 0.0))}
