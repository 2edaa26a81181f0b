# SPDX-License-Identifier: GPL-3.0-or-later
"""The logic of ``contact_edit check``: the contact sets of the open .blend,
solving one from the rest pose, and comparing it with its stored reference
(``operators/store/references.py``).

A *contact set* is the pairs between one hand (rig + skin) and one object
as stored on them (``<skin>/<object>``).  Measuring it zeroes every pose
bone's location and rotation channels (Blender's rest pose, which also fixes
the solver's bounds) and runs Solve Grasp with the rest-pose prior, so the
result only depends on the file and ContactEdit.  The comparison, per metric:

- ``pose``: the largest rotation between a bone's stored and new rotation (rad);
- ``location``: the largest change of a bone's location channels (armature units);
- ``distance_mean`` / ``distance_max``: contact distance (scene units), a
  regression when it grows by more than the tolerance;
- ``penetration``: the skin's deepest point inside the object (scene units), likewise;
- ``quality``: Ferrari-Canny of the object's contact points, a regression
  when it drops by more than the tolerance.
"""
import time
from dataclasses import asdict, dataclass, field, fields, replace

import bpy
import numpy as np

from ...contact_edit.errors import ContactEditError
from ...solvers.defaults import CheckTolerances as Tolerances  # the one table of defaults
from ..grasp import solve as gs
from ..grasp.settings import settings as grasp_settings
from ..reporting import roll_back, snapshot
from ..store import patches, references
from ..store.references import BonePose, Reference
from . import session

SOLVE_FIELDS = ("method", "max_iter", "weight_distance", "weight_normal", "weight_prior", "length_unit")
ZERO = {"location": (0.0, 0.0, 0.0), "rotation_euler": (0.0, 0.0, 0.0),
        "rotation_quaternion": (1.0, 0.0, 0.0, 0.0), "rotation_axis_angle": (0.0, 0.0, 1.0, 0.0)}


@dataclass
class ContactSet:
    name: str
    skin: object
    armature: object
    object: object


@dataclass
class Measured:
    """A contact set solved from the rest pose: ``pose`` bone -> BonePose,
    ``metrics`` name -> float (None when the solve could not measure it),
    ``time`` seconds."""
    pose: dict
    metrics: dict
    settings: dict
    time: float


@dataclass
class MetricCheck:
    reference: object
    now: object
    change: float
    tolerance: float
    passed: bool
    unit: str
    detail: str = ""


@dataclass
class SetResult:
    """One contact set's outcome: ``status`` 'pass', 'regression' (a metric
    out of tolerance, or the set is gone), 'error' (it could not be solved),
    'skipped' (no reference) or 'updated' (reference stored)."""
    name: str
    status: str
    message: str = ""
    time: float = 0.0
    metrics: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)

    def to_json(self):
        d = asdict(self)
        d["time_s"] = d.pop("time")
        return d


def armature_of(skin):
    arm = skin.find_armature()
    if arm is None and skin.parent is not None and skin.parent.type == "ARMATURE":
        arm = skin.parent
    return arm


def contact_sets():
    """The contact sets of the open file, by name (skins and objects sorted
    by name).  The skin is the side of the pairs that is skinned to an
    armature (the object side carries the partner patches)."""
    out = {}
    for skin in sorted(bpy.data.objects, key=lambda o: o.name):
        if not patches.has_pairs(skin) or armature_of(skin) is None:
            continue
        objs = {it.paired_object.name: it.paired_object for it in skin.contact_edit.patches
                if it.paired_object is not None}
        for name in sorted(objs):
            cs = ContactSet(f"{skin.name}/{name}", skin, armature_of(skin), objs[name])
            out[cs.name] = cs
    return out


def panel_settings():
    s = grasp_settings(bpy.context)
    return {k: getattr(s, k) for k in SOLVE_FIELDS}


class PoseState:
    """The pose channels of every pose bone of an armature and the solve's
    ID properties on it, to put back after a check."""

    def __init__(self, arm):
        self.arm = arm
        self.bones = {pb.name: {k: tuple(getattr(pb, k)) for k in ZERO} for pb in arm.pose.bones}
        self.props = {k: arm[k] for k in (gs.LAST, gs.REPORT) if k in arm}

    def restore(self):
        for pb in self.arm.pose.bones:
            for k, v in self.bones.get(pb.name, ZERO).items():
                setattr(pb, k, v)
        for k in (gs.LAST, gs.REPORT):
            if k in self.props:
                self.arm[k] = self.props[k]
            elif k in self.arm:
                del self.arm[k]


def zero_pose(arm):
    for pb in arm.pose.bones:
        for k, v in ZERO.items():
            setattr(pb, k, v)


def read_pose(arm):
    """bone -> BonePose (rotation as a unit quaternion w, x, y, z)."""
    import mathutils
    out = {}
    for pb in arm.pose.bones:
        if pb.rotation_mode == "QUATERNION":
            q = pb.rotation_quaternion.normalized()
        elif pb.rotation_mode == "AXIS_ANGLE":
            a, *axis = pb.rotation_axis_angle
            q = mathutils.Quaternion(axis, a) if any(axis) else mathutils.Quaternion()
        else:
            q = mathutils.Euler(pb.rotation_euler, pb.rotation_mode).to_quaternion()
        out[pb.name] = BonePose([float(v) for v in pb.location], [float(v) for v in q], pb.rotation_mode)
    return out


def measure(cs, solve_settings):
    """Solve ``cs`` from the rest pose with ``solve_settings`` (SOLVE_FIELDS);
    the solved pose stays on the rig (callers restore it)."""
    props = {k: solve_settings[k] for k in SOLVE_FIELDS if k in solve_settings}
    zero_pose(cs.armature)
    t0 = time.perf_counter()
    rep = session.run_operator("solve_grasp", armature=cs.armature.name, hand=cs.skin.name, prior="REST",
                               insert_keyframe=False, **props)
    dt = time.perf_counter() - t0
    if rep.get("object") != cs.object.name:
        raise ContactEditError(f"Solve Grasp paired {cs.skin.name} with {rep.get('object')!r}, "
                               f"not {cs.object.name!r}")
    pen, dist = rep.get("penetration"), rep.get("contact_distance", {})
    metrics = {"distance_mean": dist.get("mean"), "distance_max": dist.get("max"),
               "penetration": pen.get("max_depth") if isinstance(pen, dict) else None,
               "quality": rep.get("ferrari_canny")}
    metrics = {k: (None if v is None else float(v)) for k, v in metrics.items()}
    return Measured(read_pose(cs.armature), metrics, dict(props), dt)


def _rotation_angles(qa, qb):
    """Rotation angle (rad) between rows of unit quaternions (sign-safe,
    accurate for tiny angles)."""
    qb = qb * np.where(np.sum(qa * qb, axis=1) < 0, -1.0, 1.0)[:, None]
    return 4.0 * np.arctan2(np.linalg.norm(qa - qb, axis=1), np.linalg.norm(qa + qb, axis=1))


def _pose_checks(ref_pose, now_pose, tol):
    bones = sorted(ref_pose)
    gone = [b for b in bones if b not in now_pose]
    if gone:
        msg = f"bone {gone[0]!r} is gone"
        return {"pose": MetricCheck(None, None, float("inf"), tol.pose, False, "rad", msg),
                "location": MetricCheck(None, None, float("inf"), tol.location, False, "armature units", msg)}
    if not bones:
        return {}
    qa = np.array([ref_pose[b].rotation for b in bones])
    qb = np.array([now_pose[b].rotation for b in bones])
    la = np.array([ref_pose[b].location for b in bones])
    lb = np.array([now_pose[b].location for b in bones])
    ang, mov = _rotation_angles(qa, qb), np.linalg.norm(la - lb, axis=1)
    i, j = int(np.argmax(ang)), int(np.argmax(mov))
    return {"pose": MetricCheck(qa[i].tolist(), qb[i].tolist(), float(ang[i]), tol.pose,
                                bool(ang[i] <= tol.pose), "rad", f"bone {bones[i]}"),
            "location": MetricCheck(la[j].tolist(), lb[j].tolist(), float(mov[j]), tol.location,
                                    bool(mov[j] <= tol.location), "armature units", f"bone {bones[j]}")}


def compare(ref, now, tol):
    """name -> MetricCheck of a Reference against a Measured solve."""
    out = _pose_checks(ref.pose, now.pose, tol)
    for name, t, sign, unit in (("distance_mean", tol.distance, 1, "scene units"),
                                ("distance_max", tol.distance, 1, "scene units"),
                                ("penetration", tol.penetration, 1, "scene units"),
                                ("quality", tol.quality, -1, "Ferrari-Canny")):
        r, n = ref.metrics.get(name), now.metrics.get(name)
        if r is None or n is None:
            ok = r is None and n is None
            out[name] = MetricCheck(r, n, 0.0 if ok else float("inf"), t, ok, unit,
                                    "" if ok else "not measured " + ("now" if n is None else "in the reference"))
            continue
        change = n - r
        out[name] = MetricCheck(r, n, float(change), t, bool(sign * change <= t), unit,
                                "may grow" if sign > 0 else "may drop")
    return out


def _summary(checks):
    bad = [f"{k} {c.change:.4g} {c.unit} > {c.tolerance:g} ({c.detail})" if k in ("pose", "location")
           else f"{k} {c.reference if c.reference is None else f'{c.reference:.5g}'} -> "
                f"{c.now if c.now is None else f'{c.now:.5g}'} (tolerance {c.tolerance:g}, {c.detail})"
           for k, c in checks.items() if not c.passed]
    return "; ".join(bad)


def _version():
    """ContactEdit's version from the extension's manifest (None if unreadable)."""
    import pathlib
    import tomllib
    try:
        text = (pathlib.Path(__file__).resolve().parents[2] / "blender_manifest.toml").read_text()
        return tomllib.loads(text).get("version")
    except (OSError, ValueError):
        return None


def _made():
    return {"contact_edit": _version(), "blender": bpy.app.version_string,
            "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


@dataclass
class FileRun:
    """What :func:`run_file` did to the open file: per-set results, the
    tolerances in force, whether the references were written."""
    sets: list
    tolerances: Tolerances
    written: bool = False


def run_file(select=None, cli_tolerances=None, update=False):
    """Check (or with ``update`` store) the contact sets of the open file:
    ``select`` set names (None: all), ``cli_tolerances`` name -> value or
    None (over the file's, over the defaults).  Without ``update`` the scene
    is put back as it was (poses, the solve's properties, re-projected patches)."""
    cli_tolerances = cli_tolerances or {}
    refs = references.read(bpy.context.scene)
    tol = Tolerances().merged(refs.tolerances).merged(cli_tolerances)
    sets = contact_sets()
    names = sorted(set(sets) | (set() if update else set(refs.sets)))
    if select is not None:
        names = [n for n in names if n in select]
    if update:
        return _store(refs, sets, names, tol, cli_tolerances)
    return FileRun(_check(refs, sets, names, tol), tol)


def _store(refs, sets, names, tol, cli_tolerances):
    """Solve ``names`` with the Grasp panel's settings and store their
    references (and the tolerances given) -- all of them, or none when a
    set fails.  The solved poses stay on the rigs."""
    results, new = [], {}
    for n in names:
        cs = sets[n]
        try:
            m = measure(cs, panel_settings())
        except ContactEditError as e:
            results.append(SetResult(n, "error", str(e)))
            continue
        new[n] = Reference(n, cs.skin.name, cs.armature.name, cs.object.name, m.settings, m.metrics,
                           m.pose, _made())
        results.append(SetResult(n, "updated", "reference stored", m.time,
                                 {k: {"now": v} for k, v in m.metrics.items()}, m.settings))
    written = bool(new) and len(new) == len(results)
    if written:
        refs.sets.update(new)
        refs.tolerances.update({k: float(v) for k, v in cli_tolerances.items() if v is not None})
        references.write(bpy.context.scene, refs)
    return FileRun(results, tol, written)


def _check(refs, sets, names, tol):
    """[SetResult] of ``names`` against their references; the scene put back."""
    results, states, snap = [], {}, snapshot()
    try:
        for n in names:
            ref, cs = refs.sets.get(n), sets.get(n)
            if ref is None:
                results.append(SetResult(n, "skipped", "no reference stored: run 'check --update --save'"))
                continue
            if cs is None:
                results.append(SetResult(n, "regression", f"the contact set is gone: no pairs between "
                                                          f"{ref.skin} and {ref.object} in the file, or "
                                                          f"{ref.skin} is no longer skinned to an armature",
                                         settings=ref.settings))
                continue
            if cs.armature.name not in states:
                states[cs.armature.name] = PoseState(cs.armature)
            state = states[cs.armature.name]
            try:
                m = measure(cs, ref.settings)
            except ContactEditError as e:
                results.append(SetResult(n, "error", str(e), settings=ref.settings))
                continue
            finally:
                state.restore()
            checks = compare(ref, m, tol)
            ok = all(c.passed for c in checks.values())
            results.append(SetResult(n, "pass" if ok else "regression", "" if ok else _summary(checks),
                                     m.time, {k: asdict(c) for k, c in checks.items()}, ref.settings))
    finally:
        for st in states.values():
            st.restore()
        roll_back(snap)
        bpy.context.view_layer.update()
    return results


TOLERANCE_FIELDS = tuple(f.name for f in fields(Tolerances))
