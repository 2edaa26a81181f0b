# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender data -> the design study's values (``solvers/design.py``).

* :func:`task_of` — a task object's contact map: the patches of the
  reference hand paired with the object (the artist tools' paired patches),
  as a :class:`~solvers.design.Task` (object points in world space);
* :func:`candidate_of` — an armature and its skin as a
  :class:`~solvers.design.Candidate`: the rig (``bridge.rig_from_blender``)
  and one finger chain per child of the root bone (named by the chain's
  first bone up to the first '.' or '_': ``thumb.01`` -> thumb), the palm
  axis along the root bone's palm side (bone Z);
* :func:`skin_of` / :func:`collection_candidates` — the skins of the
  armatures in a collection.
"""
import bpy
import numpy as np

from ...contact_edit.errors import ContactEditError
from ..bridge import rig_from_blender, surface_mesh
from ..bridge.surfaces import surface
from ..store.lookup import find
from ..store.reading import pair_indices, read


def task_of(hand_obj, obj):
    """The :class:`Task` of ``obj``: every patch of ``hand_obj`` (the
    reference hand) paired with a patch on ``obj``."""
    from ...contact_edit.pairing import ContactPair
    from ...solvers.design import Task
    mesh = surface_mesh(obj)
    hf, hb, xyz, nrm, w, names = [], [], [], [], [], []
    for it in hand_obj.contact_edit.patches:
        if it.paired_object != obj:
            continue
        _, oit = find(obj, it.paired_uid)
        if oit is None:
            continue
        pi = pair_indices(it)
        ok = np.flatnonzero(pi >= 0)
        if not len(ok):
            continue
        p = ContactPair(it.name, read(hand_obj, it), read(obj, oit), (ok, pi[ok]))
        f, b, of, ob = p.points()
        hf.append(f)
        hb.append(b)
        xyz.append(mesh.positions(of, ob))
        nrm.append(mesh.normals(of, ob))
        w.append(np.full(len(f), float(p.weight)))
        names += [it.name] * len(f)
    if not hf:
        raise ContactEditError(f"{obj.name} has no contact map on the reference hand {hand_obj.name}: transfer "
                               "patches of the reference hand onto it first")
    return Task(obj.name, mesh, np.concatenate(hf), np.vstack(hb), np.vstack(xyz), np.vstack(nrm),
                np.concatenate(w), np.array(names, dtype=object))


def paired_objects(hand_obj):
    """Objects the reference hand's patches are paired with, in patch order."""
    out = []
    for it in hand_obj.contact_edit.patches:
        ob = it.paired_object
        if ob is not None and ob not in out:
            out.append(ob)
    return out


def skin_of(arm, among=None):
    """The mesh deformed by ``arm`` (an Armature modifier using it); looked
    for in ``among`` first, then in the whole file."""
    for pool in ([] if among is None else list(among), list(bpy.data.objects)):
        for ob in pool:
            if ob.type == "MESH" and any(m.type == "ARMATURE" and m.object == arm for m in ob.modifiers):
                return ob
    raise ContactEditError(f"The armature {arm.name} has no skin: give it a mesh with an Armature modifier "
                           "that uses it")


def collection_candidates(name):
    """[(armature, skin)] of the armatures in the collection ``name`` (and its children)."""
    coll = bpy.data.collections.get(name)
    if coll is None:
        raise ContactEditError(f"No collection named {name!r} (the hand candidates)")
    obs = list(coll.all_objects)
    arms = [o for o in obs if o.type == "ARMATURE"]
    if not arms:
        raise ContactEditError(f"The collection {name} holds no armature: add the candidate hands' rigs "
                               "(with their skins) to it")
    return [(a, skin_of(a, obs)) for a in sorted(arms, key=lambda o: o.name)]


def candidate_of(arm, skin, name=None):
    """The :class:`Candidate` of an armature and its skin."""
    from ...solvers.design import Candidate
    from ..retarget.annotations import _finger, finger_chains
    if arm is None or arm.type != "ARMATURE":
        raise ContactEditError(f"{getattr(arm, 'name', arm)} is not an armature")
    if skin is None or skin.type != "MESH":
        raise ContactEditError(f"The skin of {arm.name} must be a mesh")
    rig = rig_from_blender(arm, skin)
    to_local = np.linalg.inv(np.array(skin.matrix_world))
    root, chains = finger_chains(arm)
    fingers = {}
    for nm, chain in chains:
        if nm in fingers:
            raise ContactEditError(f"{arm.name} has two finger chains named {nm!r}: rename one")
        fingers[nm] = _finger(arm, nm, chain, "Z", to_local)
    fingers["palm"] = _finger(arm, "palm", [root], "Z", to_local)
    return Candidate(name or arm.name, rig, surface(skin), fingers, root.name)
