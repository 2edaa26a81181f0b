# SPDX-License-Identifier: GPL-3.0-or-later
"""What every fuzz class shares: the outcome exceptions, atomic edits, the
seeded setup (mesh + painted patch) and packing helpers."""
import json

import numpy as np

from contact_edit_ext.contact_edit import AEPatch, BoundaryPatch, ContactEditError, SPEPatch

from . import checks, inputs

MODELS = {"ae": AEPatch, "spe": SPEPatch, "boundary": BoundaryPatch}


class PartialWrite(Exception):
    """An in-place edit raised ContactEditError after changing the patch."""


class AcceptedBad(Exception):
    """An input that must be refused was accepted."""


def _state(p):
    return json.dumps(p.to_dict(), sort_keys=True)


def atomic(patch, op, *args):
    """Run an in-place edit; a refusal must leave the patch as it was."""
    before = _state(patch)
    try:
        return op(*args)
    except ContactEditError as e:
        if _state(patch) != before:
            raise PartialWrite(f"{op.__name__} raised {e!s:.80} and changed the patch") from None
        raise


def _setup(seed, model="ae", names=None):
    name = inputs.pick_mesh(seed, names)
    m = inputs.mesh(name)
    f, b = inputs.patch_points(m, seed)
    rng = np.random.default_rng(seed + 1000)
    return m, f, b, rng


def _pack(cls, m, f, b):
    return cls.from_points(m, f, b)


def _rec(m, p, what):
    rf, rb = p.reconstruct()
    return (rf, rb), checks.points(m, rf, rb, what)


def _model_round_trip(m, p, f, b, rf, rb):
    if isinstance(p, AEPatch):
        problems, err = checks.round_trip(m, p, f, b, rf, rb)
        return problems + checks.pack_error_honest(p, err)
    if isinstance(p, SPEPatch):
        return checks.spe_round_trip(m, p, f, b, rf, rb)
    return checks.region(m, f, b, m.nearest_vertices(rf, rb))


def _anchor(p):
    if isinstance(p, AEPatch):
        return p.axis.start_face, p.axis.start_bary
    if isinstance(p, SPEPatch):
        return p.origin
    return p.root
