# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene -> MuJoCo model: the hand rig, objects and ground as one MjSpec.

``build_scene(rig, theta, objects, settings)`` returns a :class:`SimScene`
holding the MjSpec, the compiled MjModel, an MjData posed at theta (qpos and
actuator targets), and the maps between the rig and the model.  World space,
scene units = metres; theta in the rig's units (radians / scene units).

The maps are also stored *in the model*: a custom text element
``contact_edit.map`` (JSON: bone bodies, DOF joints and their qpos scales,
the base joints, objects, hull volumes, the settings), which MJCF export
writes and MuJoCo reloads.  :func:`scene_from_model` rebuilds a
:class:`SimScene` from any model carrying it, so an exported MJCF, reloaded
standalone (:func:`load_scene`), runs the hold test without Blender or the
rig.  ``build_scene`` itself makes its maps that way.
"""
import dataclasses
import json
import pathlib
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ...contact_edit.errors import ContactEditError
from .model import add_hand, bone_frames
from .objects import SimObject, SimSettings, add_ground, add_object


@dataclass
class SimScene:
    """A built scene.  Index maps (all numpy int64 unless noted):

    * ``dof_joint`` (D,) joint id, ``dof_qpos`` (D,) qpos address,
      ``dof_scale`` (D,) float qpos per unit theta, ``dof_actuator`` (D,)
      actuator id of rig DOF k;
    * ``base_joint``/``base_qpos``/``base_actuator`` (6,): the floating base
      (slides X, Y, Z then hinges X, Y, Z; qpos 0 = the rig's own root pose);
    * ``bone_body`` (B,) body id of each bone (the body whose frame is the
      bone's rigid posed frame), ``bone_names`` their body names;
    * ``object_body``/``object_qpos`` dict name -> body id / free-joint qpos
      address (7 values: position m, quaternion w x y z; absent for static
      objects), ``object_volume`` dict name -> hull volume m^3;
    * ``root_bone`` index of the root bone (its body is the hand frame of
      the hold test), ``root_dofs`` (k,) the rig DOFs of the root bone (the
      wrist; the hold test squeezes and opens with the others);
    * ``coupled_joint`` (C,) joint id and ``coupled_qpos`` (C,) qpos address
      of each coupled channel's joint,
      ``coupled_dof`` (C,) its driving DOF, ``coupled_poly`` (C, 5) float
      the coupling in qpos units (q = sum poly[i] q_driver^i; a MuJoCo
      joint equality holds it during the simulation).
    """
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    settings: SimSettings
    theta: np.ndarray
    dof_joint: np.ndarray
    dof_qpos: np.ndarray
    dof_scale: np.ndarray
    dof_actuator: np.ndarray
    base_joint: np.ndarray
    base_qpos: np.ndarray
    base_actuator: np.ndarray
    bone_body: np.ndarray
    bone_names: list
    object_body: dict = field(default_factory=dict)
    object_qpos: dict = field(default_factory=dict)
    object_volume: dict = field(default_factory=dict)
    root_bone: int = 0
    root_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    coupled_joint: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    coupled_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    coupled_dof: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    coupled_poly: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))

    def qpos(self, theta, base=None):
        """Full qpos: the hand at theta (the coupled joints at their
        drivers' polynomials; and base (6,) offsets, default 0), the objects
        at their initial poses (``model.qpos0``)."""
        q = self.model.qpos0.copy()
        q[self.dof_qpos] = np.asarray(theta, float).reshape(-1) * self.dof_scale
        if len(self.coupled_qpos):
            x = q[self.dof_qpos[self.coupled_dof]]
            q[self.coupled_qpos] = (self.coupled_poly * x[:, None] ** np.arange(self.coupled_poly.shape[1])).sum(1)
        q[self.base_qpos] = 0.0 if base is None else np.asarray(base, float)
        return q

    def ctrl(self, theta, base=None):
        """Actuator targets (nu,) that hold the hand at theta (and base)."""
        u = np.zeros(self.model.nu)
        u[self.dof_actuator] = np.asarray(theta, float).reshape(-1) * self.dof_scale
        u[self.base_actuator] = 0.0 if base is None else np.asarray(base, float)
        return u

    def theta_of(self, data=None):
        """The rig's theta (D,) read back from ``data.qpos``."""
        d = self.data if data is None else data
        return d.qpos[self.dof_qpos] / self.dof_scale

    def set_pose(self, theta, data=None, base=None):
        """Pose ``data`` (default ``self.data``) at theta: qpos, ctrl, zero
        velocities, then ``mj_kinematics``."""
        d = self.data if data is None else data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = self.qpos(theta, base)
        d.ctrl[:] = self.ctrl(theta, base)
        mujoco.mj_kinematics(self.model, d)
        return d

    def bone_frames(self, data=None):
        """(B, 4, 4) world frames of the bone bodies in ``data``."""
        return bone_frames(self.model, self.data if data is None else data, self.bone_names)


def build_scene(rig, theta, objects=(), settings=None):
    """Build the MuJoCo scene of ``rig`` (a :class:`~solvers.rig.Rig` or
    :class:`~solvers.wrapper.RigidPartsRig`) posed at ``theta`` (D,), the
    :class:`SimObject` s (convex hulls for now; the convex decomposition is a
    later slice) and, when ``settings.ground_height`` is set, a ground plane.
    The spec carries a keyframe ``pose`` (qpos + ctrl at theta), so an
    exported MJCF starts at the grasp."""
    settings = (SimSettings() if settings is None else settings).check()
    theta = rig.check_theta(theta)
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise ContactEditError("Simulated objects need distinct names")
    for o in objects:
        if not isinstance(o, SimObject):
            raise ContactEditError(f"Objects must be SimObject values, got {type(o).__name__}")
    spec = mujoco.MjSpec()
    spec.modelname = "contact_edit_scene"
    spec.compiler.degree = False
    spec.compiler.boundmass = 1e-5           # bodies without colliders (the base, sub-bodies)
    spec.compiler.boundinertia = 1e-10
    settings.apply(spec)
    dof_joints, base_joints, bone_names, _, coupled = add_hand(spec, rig, settings)
    volumes = {}
    for o in objects:
        _, volumes[o.name] = add_object(spec, o, settings)
    if settings.ground_height is not None:
        add_ground(spec, settings)
    spec.add_text(name=MAP_NAME, data=json.dumps(
        _scene_map(rig, dof_joints, base_joints, bone_names, objects, volumes, settings, coupled),
        default=_plain))
    try:
        model = spec.compile()
    except ValueError as e:
        raise ContactEditError(f"MuJoCo could not compile the scene: {e}") from None
    scene = scene_from_model(model, spec, theta, settings)
    spec.add_key(name="pose", qpos=scene.qpos(theta), ctrl=scene.ctrl(theta))
    scene.model = spec.compile()
    scene.data = mujoco.MjData(scene.model)
    scene.set_pose(theta)
    return scene


MAP_NAME = "contact_edit.map"
MAP_VERSION = 1


def _scene_map(rig, dof_joints, base_joints, bone_names, objects, volumes, settings, coupled=()):
    """The JSON map stored in the model (names, not ids: ids change when a
    user edits the exported XML; scales as exact float reprs)."""
    root = int(np.flatnonzero(np.asarray(rig.parent) < 0)[0])
    return {"version": MAP_VERSION, "bone_bodies": list(bone_names), "root_bone": root,
            "root_dofs": [k for k, d in enumerate(rig.dofs) if d.bone == root],
            "dof_joints": [j.name for j in dof_joints], "dof_scale": [float(j.scale) for j in dof_joints],
            "dof_actuators": [j.actuator for j in dof_joints],
            "base_joints": [j.name for j in base_joints], "base_actuators": [j.actuator for j in base_joints],
            "objects": [{"name": o.name, "static": bool(o.static), "volume_m3": float(volumes[o.name])}
                        for o in objects],
            "coupled": [{"joint": c.name, "dof": int(c.driver), "poly": list(c.poly)} for c in coupled],
            "settings": dataclasses.asdict(settings)}


def _plain(x):
    """JSON for numpy values in the settings (arrays, numpy scalars)."""
    if isinstance(x, (np.ndarray, np.generic)):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON serializable")


def read_scene_map(model):
    """The ``contact_edit.map`` dict stored in ``model``; ContactEditError
    when the model carries none (not built or exported by ContactEdit)."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, MAP_NAME)
    if i < 0:
        raise ContactEditError("This MuJoCo model was not built or exported by ContactEdit (it has no "
                               f"'{MAP_NAME}' text element): the hand and object cannot be found in it")
    a, n = int(model.text_adr[i]), int(model.text_size[i])
    try:
        out = json.loads(bytes(model.text_data[a:a + n]).rstrip(b"\0").decode())
    except (ValueError, UnicodeDecodeError):
        raise ContactEditError(f"The model's '{MAP_NAME}' text is not readable JSON") from None
    if not isinstance(out, dict) or out.get("version") != MAP_VERSION:
        raise ContactEditError(f"The model's '{MAP_NAME}' has an unknown version: export it again "
                               "with this ContactEdit")
    return out


def _settings_of(d):
    fields = {f.name for f in dataclasses.fields(SimSettings)}
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in fields}
    return SimSettings(**kw)


def scene_from_model(model, spec=None, theta=None, settings=None):
    """A :class:`SimScene` over a compiled MjModel that carries the
    ``contact_edit.map`` (built by :func:`build_scene`, or an exported MJCF
    reloaded with ``mujoco.MjModel.from_xml_path``).  ``theta`` (D,) the
    grasp in the rig's units (None: read from the keyframe ``pose``, or
    zeros without one); ``settings`` (None: the stored ones).  ``spec`` is
    kept for a further export (None: the scene cannot be exported again).
    The returned ``data`` is posed at theta."""
    mp = read_scene_map(model)

    def ids(kind, names, what):
        out = np.array([mujoco.mj_name2id(model, kind, n) for n in names], np.int64).reshape(-1)
        if (out < 0).any():
            missing = [n for n, i in zip(names, out) if i < 0]
            raise ContactEditError(f"The MuJoCo model lacks the {what} {missing[:3]} its map names "
                                   "(was the XML edited?)")
        return out
    J, A, B = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_BODY
    jid, bid = ids(J, mp["dof_joints"], "joints"), ids(J, mp["base_joints"], "joints")
    scale = np.asarray(mp["dof_scale"], float).reshape(-1)
    objects = mp["objects"]
    obody = ids(B, [o["name"] for o in objects], "object bodies")
    free = [o["name"] for o in objects if not o["static"]]
    fq = ids(J, [f"{n}.free" for n in free], "free joints")
    scene = SimScene(
        spec=spec, model=model, data=mujoco.MjData(model),
        settings=_settings_of(mp["settings"]) if settings is None else settings, theta=None,
        dof_joint=jid, dof_qpos=model.jnt_qposadr[jid].astype(np.int64), dof_scale=scale,
        dof_actuator=ids(A, mp["dof_actuators"], "actuators"),
        base_joint=bid, base_qpos=model.jnt_qposadr[bid].astype(np.int64),
        base_actuator=ids(A, mp["base_actuators"], "actuators"),
        bone_body=ids(B, mp["bone_bodies"], "bone bodies"), bone_names=list(mp["bone_bodies"]),
        object_body={o["name"]: int(b) for o, b in zip(objects, obody)},
        object_qpos={n: int(model.jnt_qposadr[j]) for n, j in zip(free, fq)},
        object_volume={o["name"]: float(o["volume_m3"]) for o in objects},
        root_bone=int(mp["root_bone"]), root_dofs=np.asarray(mp["root_dofs"], np.int64).reshape(-1))
    coupled = mp.get("coupled", [])
    if coupled:
        cj = ids(J, [c["joint"] for c in coupled], "coupled joints")
        scene.coupled_joint = cj
        scene.coupled_qpos = model.jnt_qposadr[cj].astype(np.int64)
        scene.coupled_dof = np.array([c["dof"] for c in coupled], np.int64)
        scene.coupled_poly = np.array([c["poly"] for c in coupled], float).reshape(len(coupled), -1)
    if theta is None:
        k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "pose")
        theta = model.key_qpos[k][scene.dof_qpos] / scale if k >= 0 else np.zeros(len(jid))
    theta = np.asarray(theta, float).reshape(-1)
    if theta.shape != (len(jid),) or not np.isfinite(theta).all():
        raise ContactEditError(f"The scene's pose needs {len(jid)} finite values")
    scene.theta = theta
    scene.set_pose(theta)
    return scene


def load_scene(path, theta=None, settings=None):
    """Reload an exported MJCF (``export_mjcf``) standalone as a
    :class:`SimScene` (spec included: it can be exported again)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ContactEditError(f"No MJCF file at {str(path)!r}")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        model = spec.compile()
    except ValueError as e:
        raise ContactEditError(f"MuJoCo could not load {path.name}: {e}") from None
    return scene_from_model(model, spec, theta, settings)
