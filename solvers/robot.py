# SPDX-License-Identifier: GPL-3.0-or-later
"""Robot hands from URDF or MJCF, compiled by MuJoCo, as plain arrays.

:func:`load_robot` parses the file with ``mujoco.MjSpec`` (MJCF as is; a
URDF gets the ``<mujoco><compiler balanceinertia="true"
discardvisual="false" strippath="false"/></mujoco>`` extension element
that real URDF hands need, DESIGN.md section 5), compiles it and reads the
compiled ``MjModel`` at ``qpos0``: bodies (parent, world frame), joints
(hinge/slide anchor and axis in world, range), the link meshes (world
(V, F) per body: every mesh geom, visual and collision, flagged, plus
primitives meshed here; the importer takes the visual meshes) and the
couplings (equality constraints; URDF mimic joints arrive as joint
equalities).  :func:`loop_relations` fits the joints of closed loops
(four-bar linkages) as polynomials of the loop's driver, from MuJoCo's
own solution of the loop.
:func:`robot_bones` lays out the armature the Blender importer builds (one
bone per joint, bone X = joint axis, head at the joint anchor) and
:func:`robot_skeleton` the same as a numpy :class:`~.rig.Skeleton`, so the
FK of the imported rig can be checked against MuJoCo's own kinematics.

World frame = MuJoCo's world at ``qpos0``, metres, radians.  A bone angle
(or slide length) is ``qpos - qpos0`` of its joint, sign +1.
"""
import os
from dataclasses import dataclass, field

import numpy as np

from ..contact_edit.errors import ContactEditError

HINGE, SLIDE = "hinge", "slide"
EQ_KINDS = {0: "connect", 1: "weld", 2: "joint", 3: "tendon", 4: "flex"}


@dataclass(frozen=True)
class RobotJoint:
    """One hinge or slide joint: ``anchor`` and unit ``axis`` in world at
    qpos0, ``range`` (lo, hi) in qpos units or None (unlimited), ``qpos0``."""
    name: str
    kind: str
    body: int
    anchor: np.ndarray
    axis: np.ndarray
    range: object
    qpos0: float
    qposadr: int


@dataclass(frozen=True)
class RobotBody:
    """One MuJoCo body of the hand: ``parent`` (index into the model's
    bodies, -1 = the world), ``frame`` (4, 4) world at qpos0, ``joints``
    (indices into the model's joints, in MuJoCo's order)."""
    name: str
    parent: int
    frame: np.ndarray
    joints: tuple


@dataclass(frozen=True)
class RobotMesh:
    """One link mesh: world (V, F) at qpos0 of a geom of ``body``;
    ``visual`` = the geom does not collide (contype = conaffinity = 0);
    ``primitive`` = meshed here from a box/sphere/capsule/cylinder/ellipsoid."""
    body: int
    geom: str
    V: np.ndarray
    F: np.ndarray
    visual: bool
    primitive: bool = False


@dataclass(frozen=True)
class Coupling:
    """An equality constraint of the model.  For ``kind`` 'joint':
    ``driven`` = ``driver`` by ``polycoef`` (q1 - q1_0 = sum c_i (q2 - q2_0)^i;
    ``driver`` None = a constant).  'connect'/'weld' close a loop between
    two bodies, 'tendon' couples two tendons; ``joints`` = the joints the
    coupling constrains (for a loop: those on the two bodies' chains below
    their common ancestor)."""
    kind: str
    name: str
    driven: str
    driver: object
    polycoef: tuple
    joints: tuple


@dataclass
class RobotModel:
    """A compiled robot hand read into plain arrays (see the module doc)."""
    path: str
    name: str
    bodies: list
    joints: list
    meshes: list
    couplings: list
    tendons: list = field(default_factory=list)
    mjmodel: object = None

    def body_index(self, name):
        names = [b.name for b in self.bodies]
        if name not in names:
            raise ContactEditError(f"{self.name} has no body named {name!r}")
        return names.index(name)


def _urdf_spec(path):
    """MjSpec of a URDF with the compiler options real hands need added as
    the URDF's ``<mujoco>`` extension element (when it has none)."""
    import xml.etree.ElementTree as ET

    import mujoco
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ContactEditError(f"{os.path.basename(path)} is not valid XML: {e}") from None
    if root.tag != "robot":
        raise ContactEditError(f"{os.path.basename(path)} is not a URDF (its root element is <{root.tag}>)")
    mj = root.find("mujoco")
    if mj is None:
        mj = ET.Element("mujoco")
        root.insert(0, mj)
    comp = mj.find("compiler")
    if comp is None:
        comp = ET.SubElement(mj, "compiler")
    for k, v in (("balanceinertia", "true"), ("discardvisual", "false"), ("strippath", "false")):
        comp.set(k, comp.get(k, v))
    comp.set("meshdir", os.path.join(os.path.dirname(os.path.abspath(path)), comp.get("meshdir", "")))
    return mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))


def compile_robot(path):
    """(MjSpec, MjModel) of a URDF or MJCF file; ContactEditError with
    MuJoCo's message when the file is missing or does not compile."""
    import mujoco
    path = os.path.abspath(os.fspath(path))
    base = os.path.basename(path)
    if not os.path.isfile(path):
        raise ContactEditError(f"No robot file at {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".urdf", ".xml", ".mjcf"):
        raise ContactEditError(f"{base}: choose a URDF (.urdf) or MJCF (.xml) file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096).decode("utf-8", "replace")
        is_urdf = ext == ".urdf" or "<robot" in head
        spec = _urdf_spec(path) if is_urdf else mujoco.MjSpec.from_file(path)
        return spec, spec.compile()
    except ContactEditError:
        raise
    except Exception as e:                 # MuJoCo's parse / compile errors
        msg = " ".join(str(e).split())
        raise ContactEditError(f"MuJoCo cannot load {base}: {msg}") from None


def _frame(xpos, xmat):
    M = np.eye(4)
    M[:3, :3] = np.asarray(xmat, float).reshape(3, 3)
    M[:3, 3] = xpos
    return M


def load_robot(path):
    """Load a URDF or MJCF hand: a :class:`RobotModel` at qpos0.

    Bodies are every body below the world (index 0 of the list is MuJoCo's
    body 1); a free joint is allowed on a top-level body only (the floating
    base the root bone carries: it is not listed as a joint); ball joints
    are refused.  Meshes: every mesh geom (visual and collision, flagged);
    :func:`bone_meshes` chooses among them."""
    import mujoco
    spec, m = compile_robot(path)
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    mujoco.mj_kinematics(m, d)
    name = spec.modelname or os.path.splitext(os.path.basename(path))[0]
    jtype = {int(mujoco.mjtJoint.mjJNT_HINGE): HINGE, int(mujoco.mjtJoint.mjJNT_SLIDE): SLIDE}
    joints, jindex = [], {}
    for j in range(m.njnt):
        t, b = int(m.jnt_type[j]), int(m.jnt_bodyid[j])
        jn = m.joint(j).name or f"joint{j}"
        if t == int(mujoco.mjtJoint.mjJNT_BALL):
            raise ContactEditError(f"{name}: joint {jn!r} of body {m.body(b).name!r} is a ball joint; "
                                   "only hinge (revolute) and slide (prismatic) joints are supported")
        if t == int(mujoco.mjtJoint.mjJNT_FREE):
            if int(m.body_parentid[b]) != 0:
                raise ContactEditError(f"{name}: joint {jn!r} makes body {m.body(b).name!r} float freely "
                                       "inside the hand; only the base may be free")
            continue
        rng = (float(m.jnt_range[j, 0]), float(m.jnt_range[j, 1])) if m.jnt_limited[j] else None
        ax = np.array(d.xaxis[j], float)
        jindex[j] = len(joints)
        joints.append(RobotJoint(jn, jtype[t], b - 1, np.array(d.xanchor[j], float), ax / np.linalg.norm(ax),
                                 rng, float(m.qpos0[m.jnt_qposadr[j]]), int(m.jnt_qposadr[j])))
    bodies = []
    for b in range(1, m.nbody):
        js = tuple(jindex[j] for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
                   if j in jindex)
        bodies.append(RobotBody(m.body(b).name or f"body{b}", int(m.body_parentid[b]) - 1,
                                _frame(d.xpos[b], d.xmat[b]), js))
    meshes = []
    for g in range(m.ngeom):
        if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_MESH):
            k = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
            f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
            V = np.asarray(m.mesh_vert[v0:v0 + nv], float)
            F = np.asarray(m.mesh_face[f0:f0 + nf], np.int64)
        else:
            VF = primitive_mesh(int(m.geom_type[g]), np.asarray(m.geom_size[g], float))
            if VF is None:
                continue
            V, F = VF
        R = np.asarray(d.geom_xmat[g], float).reshape(3, 3)
        meshes.append(RobotMesh(int(m.geom_bodyid[g]) - 1, m.geom(g).name or f"geom{g}",
                                V @ R.T + d.geom_xpos[g], F,
                                bool(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0),
                                int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_MESH)))
    model = RobotModel(os.path.abspath(os.fspath(path)), name, bodies, joints, meshes, [], mjmodel=m)
    model.couplings = _couplings(m, model)
    model.tendons = [m.tendon(t).name or f"tendon{t}" for t in range(m.ntendon)]
    return model


def primitive_mesh(kind, size):
    """(V, F) of a MuJoCo primitive geom in its own frame (``size`` as in
    ``geom_size``: half-extents / radius, half-length), or None for planes
    and height fields."""
    import mujoco
    import trimesh
    T = mujoco.mjtGeom
    if kind == int(T.mjGEOM_BOX):
        mesh = trimesh.creation.box(extents=2.0 * size)
    elif kind == int(T.mjGEOM_SPHERE):
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif kind == int(T.mjGEOM_CAPSULE):
        mesh = trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[16, 8])
    elif kind == int(T.mjGEOM_CYLINDER):
        mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=24)
    elif kind == int(T.mjGEOM_ELLIPSOID):
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.vertices *= size
    else:
        return None
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)


def _chain(model, body, stop):
    out = []
    while body >= 0 and body != stop:
        out.extend(model.bodies[body].joints)
        body = model.bodies[body].parent
    return out


def _ancestors(model, body):
    out = []
    while body >= 0:
        out.append(body)
        body = model.bodies[body].parent
    return out


def _couplings(m, model):
    """The model's equality constraints as :class:`Coupling` values."""
    jname = {jt.qposadr: jt.name for jt in model.joints}
    out = []
    for e in range(m.neq):
        kind = EQ_KINDS.get(int(m.eq_type[e]), f"type {int(m.eq_type[e])}")
        o1, o2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        en = m.eq(e).name or f"equality{e}"
        if kind == "joint":
            a = jname.get(int(m.jnt_qposadr[o1]), m.joint(o1).name)
            b = jname.get(int(m.jnt_qposadr[o2]), m.joint(o2).name) if o2 >= 0 else None
            coef = tuple(float(c) for c in m.eq_data[e, :5])
            out.append(Coupling(kind, en, a, b, coef, tuple(x for x in (a, b) if x)))
        elif kind in ("connect", "weld") and int(m.eq_objtype[e]) == 1:     # between bodies
            b1, b2 = o1 - 1, o2 - 1
            common = set(_ancestors(model, b1)) & set(_ancestors(model, b2))
            top = max(common, key=lambda b: len(_ancestors(model, b))) if common else -1
            js = _chain(model, b1, top) + _chain(model, b2, top)
            out.append(Coupling(kind, en, model.bodies[b1].name,
                                model.bodies[b2].name if b2 >= 0 else "world", (),
                                tuple(model.joints[j].name for j in js)))
        else:
            out.append(Coupling(kind, en, str(o1), str(o2), (), ()))
    return out


# ------------------------------------------------------------------ the armature layout
@dataclass(frozen=True)
class RobotBone:
    """One bone of the imported armature: ``matrix`` (4, 4) world rest frame
    (origin = joint anchor, X = joint axis, Y = toward the link), ``length``
    (m), ``parent`` (index into the bones, -1 = root), ``joint`` (index into
    the joints, -1 for the root), ``bodies`` the MuJoCo bodies riding on it."""
    name: str
    parent: int
    matrix: np.ndarray
    length: float
    joint: int
    bodies: tuple


def _perp(axis, want, fallback):
    """A unit vector perpendicular to ``axis``: ``want`` projected, or the
    column of ``fallback`` (3, 3) least aligned with the axis."""
    for v in ([want] if want is not None else []) + list(fallback[:, np.argsort(np.abs(fallback.T @ axis))].T):
        p = np.asarray(v, float) - axis * (axis @ v)
        n = np.linalg.norm(p)
        if n > 1e-6:
            return p / n
    raise ContactEditError("Internal: no perpendicular direction")   # pragma: no cover


def robot_bones(model):
    """The armature of a :class:`RobotModel`: a root bone (the top body, or
    a virtual ``root`` when the hand has several top bodies, links fused
    into the world, or joints on its top body) carrying the floating base,
    then one bone per joint (a body's last joint's bone is named after the
    body, earlier ones ``body.joint``); jointless bodies ride on their
    parent's bone.  Returns (bones, bone of each body)."""
    B = model.bodies
    tops = [i for i, b in enumerate(B) if b.parent < 0]
    world_links = [mh for mh in model.meshes if mh.body < 0]
    if len(tops) == 1 and not B[tops[0]].joints and not world_links:
        root_name, root_frame, root_bodies = B[tops[0]].name, B[tops[0]].frame, (tops[0],)
    else:
        root_name, root_frame, root_bodies = "root", np.eye(4), ()
    size = _hand_size(model)
    bones = [RobotBone(root_name, -1, root_frame, 0.25 * size, -1, root_bodies)]
    carrier = {b: 0 for b in root_bodies}
    carrier[-1] = 0
    order = sorted(range(len(B)), key=lambda i: len(_ancestors(model, i)))
    pending = []
    for i in order:
        if i in carrier:
            continue
        parent = carrier[B[i].parent]
        if not B[i].joints:
            carrier[i] = parent
            continue
        for n, j in enumerate(B[i].joints):
            name = B[i].name if n == len(B[i].joints) - 1 else f"{B[i].name}.{model.joints[j].name}"
            pending.append((len(bones), i, j))
            bones.append(RobotBone(name, parent, None, 0.0, j, (i,) if n == len(B[i].joints) - 1 else ()))
            parent = len(bones) - 1
        carrier[i] = parent
    body_bone = np.array([carrier[i] for i in range(len(B))], np.int64)
    for k, body, j in pending:                          # frames: toward the link's children / mesh
        jt = model.joints[j]
        target = _link_target(model, body, body_bone, jt.anchor)
        y = _perp(jt.axis, None if target is None else target - jt.anchor, B[body].frame[:3, :3])
        M = np.eye(4)
        M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = jt.axis, y, np.cross(jt.axis, y), jt.anchor
        reach = 0.0 if target is None else float(y @ (target - jt.anchor))
        old = bones[k]
        bones[k] = RobotBone(old.name, old.parent, M, max(reach, 0.1 * size, 0.005), j, old.bodies)
    return bones, body_bone


def _hand_size(model):
    P = np.vstack([mh.V for mh in model.meshes] + [b.frame[None, :3, 3] for b in model.bodies]
                  + [np.zeros((1, 3))])
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0))) or 0.1


def _link_target(model, body, body_bone, anchor):
    """Where the link of ``body`` points: the mean of its child joints'
    anchors, else the far end of its meshes, else None."""
    kids = [model.joints[b.joints[0]].anchor for i, b in enumerate(model.bodies)
            if b.parent == body and b.joints]
    kids = [a for a in kids if np.linalg.norm(a - anchor) > 1e-6]
    if kids:
        return np.mean(kids, axis=0)
    riding = {i for i in range(len(model.bodies)) if body_bone[i] == body_bone[body]}
    V = [mh.V for mh in model.meshes if mh.body in riding]
    if not V:
        return None
    V = np.vstack(V)
    return V[np.argmax(np.linalg.norm(V - anchor, axis=1))]


def joint_map(model, bones):
    """{joint name: {bone, channel, index, sign, offset, kind}}: the joint's
    qpos = offset + sign * bone channel[index] (channel 'rotation_euler' for
    hinges, 'location' for slides, bone-local X)."""
    out = {}
    for bone in bones:
        if bone.joint < 0:
            continue
        jt = model.joints[bone.joint]
        out[jt.name] = {"bone": bone.name, "channel": "rotation_euler" if jt.kind == HINGE else "location",
                        "index": 0, "sign": 1.0, "offset": jt.qpos0, "kind": jt.kind}
    return out


def joint_bounds(model, joint, size):
    """(lo, hi) of a bone channel (qpos - qpos0): the joint range, or
    (-pi, pi) / +-2 hand sizes when unlimited."""
    jt = model.joints[joint]
    if jt.range is None:
        return (-np.pi, np.pi) if jt.kind == HINGE else (-2.0 * size, 2.0 * size)
    return jt.range[0] - jt.qpos0, jt.range[1] - jt.qpos0


def robot_skeleton(model, bones=None, locked=()):
    """The numpy :class:`~.rig.Skeleton` of the imported armature (armature
    at the world origin, XYZ Euler): root location + rotation, then one
    DOF per joint (rotation X for hinges, location X for slides), bounds
    from the joint ranges.  ``locked``: joint names left out of the DOFs
    (driven by a coupling)."""
    from .rig import AXES, Dof, Skeleton
    bones = bones if bones is not None else robot_bones(model)[0]
    size = _hand_size(model)
    dofs, lo, hi, th = [], [], [], []
    for a in range(3):
        dofs.append(Dof(0, "loc", a, f"{bones[0].name}.loc.{AXES[a]}"))
        lo.append(-2.0 * size)
        hi.append(2.0 * size)
    for a in range(3):
        dofs.append(Dof(0, "rot", a, f"{bones[0].name}.rot.{AXES[a]}"))
        lo.append(-np.pi)
        hi.append(np.pi)
    th.extend([0.0] * 6)
    for b, bone in enumerate(bones):
        if bone.joint < 0 or model.joints[bone.joint].name in locked:
            continue
        jt = model.joints[bone.joint]
        kind = "rot" if jt.kind == HINGE else "loc"
        dofs.append(Dof(b, kind, 0, f"{bone.name}.{kind}.X"))
        l, h = joint_bounds(model, bone.joint, size)
        lo.append(l)
        hi.append(h)
        th.append(float(np.clip(0.0, l, h)))
    n = len(bones)
    z = [np.zeros(3) for _ in range(n)]
    return Skeleton([b.name for b in bones], [b.parent for b in bones], np.array([b.matrix for b in bones]),
                    ["XYZ"] * n, z, [v.copy() for v in z], [np.ones(3) for _ in range(n)], dofs, lo, hi, th)


def joint_dofs(model, bones, skel):
    """[(DOF index, qpos address, qpos0)] of the joints that are DOFs of
    ``skel`` (a :func:`robot_skeleton` of ``bones``): qpos = qpos0 + theta."""
    names = [d.name for d in skel.dofs]
    out = []
    for bone in bones:
        if bone.joint < 0:
            continue
        jt = model.joints[bone.joint]
        nm = f"{bone.name}.{'rot' if jt.kind == HINGE else 'loc'}.X"
        if nm in names:
            out.append((names.index(nm), jt.qposadr, jt.qpos0))
    return out


def cluster_decimate(V, F, max_faces):
    """(V, F) with about ``max_faces`` triangles or fewer by vertex
    clustering: vertices snapped to a grid whose cell (m) follows from the
    surface area (2 triangles per cell face), merged to their cluster mean,
    collapsed and repeated faces dropped.  Deviation <= one cell; the input
    is returned when it is small enough (or ``max_faces`` is 0)."""
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    if not max_faces or len(F) <= max_faces:
        return V, F
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    cell = np.sqrt(2.0 * area / max_faces)
    for _ in range(8):
        key = np.floor((V - V.min(axis=0)) / cell).astype(np.int64)
        _, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        n = int(inv.max()) + 1
        W = np.bincount(inv, minlength=n).astype(float)
        C = np.column_stack([np.bincount(inv, V[:, a], minlength=n) for a in range(3)]) / W[:, None]
        G = inv[F]
        keep = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
        G = G[keep]
        _, first = np.unique(np.sort(G, axis=1), axis=0, return_index=True)
        G = G[np.sort(first)]
        if len(G) <= max_faces:
            used = np.unique(G)
            remap = np.full(n, -1, np.int64)
            remap[used] = np.arange(len(used))
            return C[used], remap[G]
        cell *= 1.25
    raise ContactEditError("Internal: the link mesh could not be decimated")   # pragma: no cover


def qpos_of(model, jmap, channels):
    """MuJoCo qpos (nq,) of bone channel values: ``channels`` {bone name:
    value} (radians / metres, the bone's mapped channel), ``jmap`` from
    :func:`joint_map` (or the armature's stored map); joints whose bone is
    not given stay at qpos0."""
    q = np.array(model.mjmodel.qpos0, float)
    for jt in model.joints:
        e = jmap[jt.name]
        if e["bone"] in channels:
            q[jt.qposadr] = e["offset"] + e["sign"] * float(channels[e["bone"]])
    return q


def channels_of(model, jmap, qpos):
    """{bone name: channel value} of a MuJoCo qpos (the inverse of
    :func:`qpos_of`), e.g. to key a simulated state on the armature."""
    q = np.asarray(qpos, float)
    return {jmap[jt.name]["bone"]: (q[jt.qposadr] - jmap[jt.name]["offset"]) / jmap[jt.name]["sign"]
            for jt in model.joints}


# ------------------------------------------------------------------ closed loops
@dataclass(frozen=True)
class LoopFit:
    """A joint of a closed loop (connect/weld coupling) expressed through
    the loop's driver: theta_joint = sum polycoef[i] theta_driver^i (bone
    channels, qpos - qpos0), fitted to MuJoCo's own solution of the loop in
    free motion (no gravity, no contacts, springs acting) over the driver's
    range; ``max_error`` (rad or m) is the largest fit residual."""
    loop: str
    joint: str
    driver: str
    polycoef: tuple
    max_error: float


def _actuated(m):
    """Indices of joints an actuator moves (directly or through a fixed tendon)."""
    import mujoco
    out = set()
    for a in range(m.nu):
        t, i = int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0])
        if t == int(mujoco.mjtTrn.mjTRN_JOINT):
            out.add(i)
        elif t == int(mujoco.mjtTrn.mjTRN_TENDON):
            w0, nw = int(m.tendon_adr[i]), int(m.tendon_num[i])
            out.update(int(m.wrap_objid[w]) for w in range(w0, w0 + nw)
                       if int(m.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT))
    return out


def loop_relations(model, samples=11, degree=4, max_steps=3000):
    """:class:`LoopFit` for every free joint of every closed loop: the
    loop's driver is its actuated joint (else its first joint), followed
    through joint couplings to the free joint that drives it; the other
    loop joints not already joint-coupled are fitted."""
    import mujoco
    loops = [c for c in model.couplings if c.kind in ("connect", "weld") and c.joints]
    if not loops:
        return []
    names = {j.name: j for j in model.joints}
    coupled = {c.driven: c.driver for c in model.couplings if c.kind == "joint" and c.driver in names}

    def root(j):
        seen = set()
        while j in coupled and j not in seen:
            seen.add(j)
            j = coupled[j]
        return j

    m0 = model.mjmodel
    act = {m0.joint(i).name for i in _actuated(m0)}
    plan = []                                        # (loop, driver root, passive joints)
    for c in loops:
        drv = next((j for j in c.joints if j in act), c.joints[-1])
        r = root(drv)
        passive = [j for j in c.joints if j not in coupled and j != r]
        plan.append((c.name, r, passive))
    spec, _ = compile_robot(model.path)
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | \
        int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    roots = sorted({r for _, r, _ in plan})
    for r in roots:
        e = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=r, data=[0.0] * 12)
        e.name = f"_ce_pin_{r}"
    m = spec.compile()
    d = mujoco.MjData(m)
    pins = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"_ce_pin_{r}") for r in roots]
    size = _hand_size(model)
    ranges = [np.linspace(*joint_bounds(model, [j.name for j in model.joints].index(r), size), samples)
              for r in roots]
    rows = []
    for k in range(samples):                          # continuation: each sample starts from the last
        for e, rng in zip(pins, ranges):
            m.eq_data[e, 0] = rng[k]
        for step in range(max_steps):
            mujoco.mj_step(m, d)
            if step > 20 and np.abs(d.qvel).max() < 1e-7:
                break
        rows.append(np.array(d.qpos))
    Q = np.array(rows)
    out = []
    for loop, r, passive in plan:
        x = Q[:, names[r].qposadr] - names[r].qpos0
        for j in passive:
            y = Q[:, names[j].qposadr] - names[j].qpos0
            coef = np.polynomial.polynomial.polyfit(x, y, degree)
            err = float(np.abs(np.polynomial.polynomial.polyval(x, coef) - y).max())
            out.append(LoopFit(loop, j, r, tuple(float(c) for c in coef), err))
    return out
