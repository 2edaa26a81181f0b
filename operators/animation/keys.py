# SPDX-License-Identifier: GPL-3.0-or-later
"""The keys of an object's action, taken before a job writes keys into it
and put back bit-exactly if the job is cancelled or fails (the job
Snapshot of operators/retarget/job.py restores which action is assigned
and removes new actions; this restores the contents of an action that
already existed)."""
from dataclasses import dataclass, field

import numpy as np

from .remap import _bags

_KEY_FIELDS = (("co", np.float32, 2), ("handle_left", np.float32, 2), ("handle_right", np.float32, 2),
               ("interpolation", np.int32, 1), ("handle_left_type", np.int32, 1),
               ("handle_right_type", np.int32, 1), ("easing", np.int32, 1))


def _read(fc):
    n = len(fc.keyframe_points)
    out = {"n": n}
    for name, dt, w in _KEY_FIELDS:
        a = np.empty(n * w, dt)
        fc.keyframe_points.foreach_get(name, a)
        out[name] = a
    return out


def _write(fc, keys):
    kp = fc.keyframe_points
    kp.clear()
    kp.add(keys["n"])
    for name in ("interpolation", "handle_left_type", "handle_right_type", "easing", "co", "handle_left",
                 "handle_right"):
        kp.foreach_set(name, keys[name])
    fc.update()


@dataclass
class ActionKeys:
    """Every F-curve (data path, index) -> its keys, of one object's action."""
    obj_name: str
    action_ptr: int = 0
    curves: dict = field(default_factory=dict)

    @classmethod
    def take(cls, obj):
        ad = obj.animation_data
        action = ad.action if ad is not None else None
        snap = cls(obj.name_full, action.as_pointer() if action is not None else 0)
        for curves in _bags(obj):
            for fc in curves:
                snap.curves[(fc.data_path, fc.array_index)] = _read(fc)
        return snap

    def restore(self, obj):
        """Remove the curves added since :meth:`take`, put back the keys of
        the others (only when the same action is still assigned)."""
        ad = obj.animation_data
        action = ad.action if ad is not None else None
        if action is None or action.as_pointer() != self.action_ptr:
            return
        for curves in _bags(obj):
            for fc in list(curves):
                keys = self.curves.get((fc.data_path, fc.array_index))
                if keys is None:
                    curves.remove(fc)
                else:
                    _write(fc, keys)
