# SPDX-License-Identifier: GPL-3.0-or-later
"""The compiled robot model as plain arrays (:func:`load_robot`).

:func:`load_robot` parses a URDF or MJCF with ``mujoco.MjSpec`` (MJCF as is;
a URDF gets the ``<mujoco><compiler balanceinertia="true"
discardvisual="false" strippath="false"/></mujoco>`` extension element
that real URDF hands need), compiles it and reads the
compiled ``MjModel`` at ``qpos0``: bodies, joints (hinge/slide anchor and
axis in world, range), the link meshes (world (V, F) per geom, visual and
collision flagged) and the couplings (equality constraints; URDF mimic
joints arrive as joint equalities).  World = MuJoCo's world at qpos0,
metres, radians.
"""
import os
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit.errors import ContactEditError
from .meshes import primitive_mesh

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
