# SPDX-License-Identifier: GPL-3.0-or-later
"""Simulation settings, objects and the ground plane of the MuJoCo scene.

World space, scene units = metres, kilograms, seconds, radians; MuJoCo's
world frame is the scene's world frame (Z up, gravity along -Z).

Objects are convex hulls for now (:func:`~.hulls.bounded_hull` of their
vertices); the convex decomposition of non-convex objects (mug handle,
scissors; CoACD, cached on the object) is a later slice.
"""
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ...contact_edit.errors import ContactEditError
from .decompose import MAX_PARTS, MODES as DECOMPOSE_MODES, THRESHOLD
from .hulls import bounded_hull, hull_volume

# collision filter bits: hand geoms never touch each other (the skin hulls of
# neighbouring bones overlap), everything else collides with everything
HAND_CONTYPE, HAND_CONAFFINITY = 2, 1
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3


@dataclass
class SimSettings:
    """Everything the model builder exposes (SI units: m, kg, s, rad, N).

    The defaults are tuned with the hold test (``hold.py``, docs/sim.md):
    one setting under which the default grasps of all six default objects
    (mug, box, sphere, cylinder, rock, scissors) hold through the lift and
    the six disturbances.  Measured: elliptic cones with condim 4 held
    grasps that pyramidal cones dropped; impratio 10 and three noslip
    iterations keep the light, few-contact grasps (scissors 8 g, rock)
    from creeping out of the soft friction cones (the first guesses, kp 2,
    impratio 1, no noslip, let the mug turn 10-19 deg in the hand during
    the lift and the disturbances).  The squeeze force of the hold test's
    3 mm squeeze: ~3 N on a slide pad (kp_slide 1000 N/m), ~7 N at the tip
    of a 5 cm finger (kp 6 N m/rad).

    * ``timestep`` s, ``gravity`` m/s^2 (world), ``integrator`` a
      ``mujoco.mjtIntegrator`` value (implicitfast: implicit in damping);
    * ``friction`` (sliding, torsional, rolling) per geom, ``condim`` 1/3/4/6,
      ``cone`` 'elliptic' or 'pyramidal', ``impratio`` (frictional to
      normal constraint impedance; > 1 makes elliptic-cone contacts slip
      less), ``noslip_iterations`` (the noslip post-solver, 0: off),
      ``solref`` (time constant s, damping ratio) of every contact;
    * ``solref_limit`` (time constant s, damping ratio) of every joint
      limit (the DOF bounds); None (default): ``(2 x timestep, 1)``, the
      stiffest limit MuJoCo integrates stably.  MuJoCo's own default
      (0.02 s) let the squeezed fingers of the default mug grasp overshoot
      their bounds by 0.05 rad, which Blender's Limit Rotation constraints
      then clamp in a bake; ``solimp_limit`` (dmin, dmax, width m or rad)
      the limits' impedance (MuJoCo's default 0.9, 0.95, 0.001 gives way
      more: with both defaults here the mug's largest overshoot is
      0.0015 rad, 0.005 rad with MuJoCo's solimp);
    * ``kp``/``kv`` position-actuator gains per rotation DOF (N m/rad,
      N m s/rad) and per location DOF (``kp_slide``/``kv_slide``: N/m, N s/m);
      ``damping`` (N m s/rad) and ``armature`` (kg m^2) per DOF joint;
    * the floating base: ``base_kp``/``base_kv`` (slides, N/m, N s/m),
      ``base_kp_rot``/``base_kv_rot`` (hinges), ``base_armature`` (kg for the
      slides, kg m^2 for the hinges);
    * ``hand_density`` kg/m^3 of the hand hulls, ``density`` default kg/m^3
      of objects, ``gravcomp`` (0..1) gravity compensation of the hand bodies;
    * ``max_hull_vertices`` per collider, ``split_ratio`` (see ``hulls``);
    * ``decompose`` 'OFF' | 'AUTO' | 'ON': free objects collide as one hull,
      as their convex parts when they are not convex (AUTO: the hull is
      more than 5 % larger than the mesh), or always as parts;
      ``decompose_threshold`` CoACD's concavity threshold and
      ``decompose_parts`` the most parts (``decompose``; the Blender side
      caches them on the object);
    * ``ground_height`` m of a horizontal plane (None: no plane).
    """
    timestep: float = 0.002
    gravity: tuple = (0.0, 0.0, -9.81)
    integrator: int = int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
    friction: tuple = (1.0, 0.005, 0.0001)
    condim: int = 4
    cone: str = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 3
    solref: tuple = (0.02, 1.0)
    solref_limit: tuple = None
    solimp_limit: tuple = (0.99, 0.999, 0.001)
    kp: float = 6.0
    kv: float = 0.03
    kp_slide: float = 1000.0
    kv_slide: float = 10.0
    damping: float = 0.0
    armature: float = 1e-4
    base_kp: float = 2000.0
    base_kv: float = 100.0
    base_kp_rot: float = 50.0
    base_kv_rot: float = 2.0
    base_armature: float = 0.01
    hand_density: float = 1000.0
    density: float = 500.0
    gravcomp: float = 1.0
    max_hull_vertices: int = 64
    split_ratio: float = 3.0
    decompose: str = "AUTO"
    decompose_threshold: float = THRESHOLD
    decompose_parts: int = MAX_PARTS
    ground_height: float = None

    def check(self):
        if not (self.timestep > 0 and np.isfinite(self.timestep)):
            raise ContactEditError(f"Simulation timestep must be > 0 s, got {self.timestep!r}")
        if self.condim not in (1, 3, 4, 6):
            raise ContactEditError(f"Contact condim must be 1, 3, 4 or 6, got {self.condim!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ContactEditError(f"Friction cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if len(self.friction) != 3 or min(self.friction) < 0:
            raise ContactEditError("Friction needs three values >= 0 (sliding, torsional, rolling)")
        if not (self.impratio >= 1 and self.noslip_iterations >= 0):
            raise ContactEditError("impratio must be >= 1 and noslip_iterations >= 0")
        if len(self.solref) != 2 or not self.solref[0] > 0:
            raise ContactEditError("Contact solref needs (time constant > 0 s, damping ratio)")
        lim = self.joint_limit_solref()
        if len(lim) != 2 or not (np.isfinite(lim).all() and lim[0] > 0 and lim[1] > 0):
            raise ContactEditError("Joint limit solref_limit needs (time constant > 0 s, damping ratio > 0)")
        imp = np.asarray(self.solimp_limit, float).reshape(-1)
        if len(imp) != 3 or not (0 < imp[0] <= imp[1] < 1 and imp[2] > 0):
            raise ContactEditError("Joint limit solimp_limit needs (dmin, dmax, width) with "
                                   "0 < dmin <= dmax < 1 and width > 0")
        if self.max_hull_vertices < 4:
            raise ContactEditError("A collision hull needs at least 4 vertices")
        if self.decompose not in DECOMPOSE_MODES:
            raise ContactEditError(f"decompose must be OFF, AUTO or ON, got {self.decompose!r}")
        if not (0.0 < self.decompose_threshold <= 1.0 and self.decompose_parts >= 1):
            raise ContactEditError("Convex decomposition needs 0 < threshold <= 1 and at least 1 part")
        return self

    def joint_limit_solref(self):
        """(time constant s, damping ratio) of the joint limits:
        ``solref_limit``, or (2 x timestep, 1) when it is None."""
        if self.solref_limit is None:
            return np.array([2.0 * self.timestep, 1.0])
        return np.asarray(self.solref_limit, float).reshape(-1)

    def apply(self, spec):
        """Global options on an MjSpec."""
        spec.option.timestep = self.timestep
        spec.option.gravity = np.asarray(self.gravity, float)
        spec.option.integrator = self.integrator
        spec.option.impratio = float(self.impratio)
        spec.option.noslip_iterations = int(self.noslip_iterations)
        spec.option.cone = (mujoco.mjtCone.mjCONE_ELLIPTIC if self.cone == "elliptic"
                            else mujoco.mjtCone.mjCONE_PYRAMIDAL)

    def contact(self, geom, hand):
        """Friction, condim and collision filter on one geom."""
        geom.friction = np.asarray(self.friction, float)
        geom.condim = self.condim
        geom.solref = np.asarray(self.solref, float)
        geom.contype, geom.conaffinity = ((HAND_CONTYPE, HAND_CONAFFINITY) if hand
                                          else (WORLD_CONTYPE, WORLD_CONAFFINITY))


@dataclass
class SimObject:
    """A rigid object from plain arrays: ``V`` (n, 3) world-space vertices at
    its current pose, ``F`` (m, 3) triangles, ``density`` kg/m^3 (None: the
    settings' default), ``static`` True for a fixed body (a table box)
    instead of a free one, ``parts`` its convex decomposition (a list of
    (k, 3) world-space point sets, ``solvers.sim.decompose``: one hull
    collider each) or None (one collider: the convex hull of V)."""
    name: str
    V: np.ndarray
    F: np.ndarray = None
    density: float = None
    static: bool = False
    extra: dict = field(default_factory=dict)
    parts: list = None


def add_mesh_geom(spec, body, name, V, F, settings, hand, density=None, pos=None):
    """A mesh asset ``name`` with vertices V (in ``body``'s frame, or
    relative to ``pos``) and a geom of it on ``body``."""
    mesh = spec.add_mesh(name=name)
    mesh.uservert = np.asarray(V, float).ravel().tolist()
    mesh.userface = np.asarray(F, np.int64).ravel().tolist()
    geom = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name)
    if pos is not None:
        geom.pos = np.asarray(pos, float)
    if density is not None:
        geom.density = float(density)
    settings.contact(geom, hand)
    return geom


def add_object(spec, obj, settings):
    """Add one :class:`SimObject`: a free body at the centroid of its hull
    vertices with world-aligned axes (a static body for ``static``), its hull
    as a mesh geom of density ``obj.density`` — or, with ``obj.parts``, one
    hull geom per convex part (``<name>.part<i>``).  MuJoCo computes mass
    (= hull volume x density) and inertia from the meshes.  Returns (body,
    volume m^3: the hull's, or the sum of the parts')."""
    V = np.asarray(obj.V, float)
    if V.ndim != 2 or V.shape[1] != 3 or not np.isfinite(V).all():
        raise ContactEditError(f"Object {obj.name!r} needs finite (n, 3) vertices")
    cap = max(settings.max_hull_vertices, 4)
    hulls = [bounded_hull(V, cap)] if obj.parts is None else \
        [bounded_hull(np.asarray(p, float), cap) for p in obj.parts if len(p) >= 4]
    hulls = [h for h in hulls if h is not None]
    if not hulls:
        raise ContactEditError(f"Object {obj.name!r} spans no volume: it cannot be simulated")
    c = np.vstack([h[0] for h in hulls]).mean(axis=0) if obj.parts is not None else hulls[0][0].mean(axis=0)
    density = settings.density if obj.density is None else obj.density
    if not density > 0:
        raise ContactEditError(f"Object {obj.name!r} needs a density > 0 kg/m^3, got {density!r}")
    body = spec.worldbody.add_body(name=obj.name, pos=c)
    if not obj.static:
        body.add_freejoint(name=f"{obj.name}.free")
    for i, (HV, HF) in enumerate(hulls):
        add_mesh_geom(spec, body, f"{obj.name}.hull" if obj.parts is None else f"{obj.name}.part{i}",
                      HV - c, HF, settings, hand=False, density=density)
    return body, float(sum(hull_volume(HV, HF) for HV, HF in hulls))


def add_ground(spec, settings):
    """An infinite horizontal plane at ``settings.ground_height`` (world Z)."""
    geom = spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                   size=[0.0, 0.0, 1.0], pos=[0.0, 0.0, float(settings.ground_height)])
    settings.contact(geom, hand=False)
    return geom
