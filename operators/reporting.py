# SPDX-License-Identifier: GPL-3.0-or-later
"""How every ContactEdit operator reports failures (never a traceback), and
leaves the scene as it was when it fails."""
from ..contact_edit.errors import ContactEditError


def _snapshot():
    try:
        from .store import snapshot
        return snapshot.take()
    except Exception:                     # no bpy data to guard (never blocks the operator)
        return None


def _rollback(snap):
    if snap is None:
        return []
    from .store import snapshot
    try:
        return snapshot.restore(snap)
    except Exception:                     # a failed restore must not hide the original error
        import traceback
        traceback.print_exc()
        return []


def snapshot():
    """The stored patch data of every object, for an operator that changes
    it outside :func:`reports_errors` (the modal grasp solve re-projects
    stale patches before its worker starts): give it to :func:`roll_back`
    if the operator is cancelled or fails.  None when there is no bpy data."""
    return _snapshot()


def roll_back(snap, unchanged_since=None):
    """Put the stored patch data back as it was in ``snap`` (from
    :func:`snapshot`); returns the names of the objects restored.  With
    ``unchanged_since`` (a later snapshot) only objects whose data is still
    as in that snapshot are put back, so edits made by the artist while a
    modal operator ran are kept."""
    if snap is not None and unchanged_since is not None:
        from .store import snapshot as store
        try:
            now = store.take()
        except Exception:                 # no bpy data: nothing to restore
            return []
        snap = {k: v for k, v in snap.items()
                if k in now and k in unchanged_since and store.same(now[k][1], unchanged_since[k][1])}
    return _rollback(snap)


_FLT_MAX = 3.0e38          # Blender clamps inf to FLT_MAX (3.4e38): treat both as not finite


def check_properties(op):
    """Every number property of the operator is finite and inside its hard
    range (Blender clamps assignments to [min, max] but lets NaN through and
    turns inf into FLT_MAX): a ContactEditError naming the property and the
    allowed range otherwise."""
    import math
    props = getattr(op, "properties", None)
    if props is None:
        return
    for p in props.bl_rna.properties:
        if p.type not in ("FLOAT", "INT") or p.identifier == "rna_type":
            continue
        v = getattr(props, p.identifier)
        values = list(v) if getattr(p, "is_array", False) or p.array_length else [v]
        lo, hi = p.hard_min, p.hard_max
        kind = "an integer" if p.type == "INT" else "a number"
        rng = ("" if lo <= -_FLT_MAX and hi >= _FLT_MAX else
               f" in [{'-inf' if lo <= -_FLT_MAX else f'{lo:g}'}, {'inf' if hi >= _FLT_MAX else f'{hi:g}'}]")
        for x in values:
            if not (math.isfinite(x) and abs(x) < _FLT_MAX and lo <= x <= hi):
                got = f"values {tuple(values)}" if len(values) > 1 else f"{x}"
                raise ContactEditError(f"{p.name} ({p.identifier}) must be {kind}{rng} (finite), got {got}")


def reports_errors(execute):
    """Operator execute() wrapper: a ContactEditError becomes a report and
    CANCELLED.  The operator's number properties are checked first
    (:func:`check_properties`).  Every object's stored patch data is snapshot first and put
    back if execute() fails, so a failing operator leaves the patches, pairs
    and groups exactly as they were (all-or-nothing), whatever it had
    written.  Batch runs get an ERROR (a RuntimeError in scripts); at the end
    of an interactive tool (``self._interactive``) it is a WARNING in the
    status bar, since an ERROR pops up under the mouse and swallows the next
    shortcut."""
    import functools

    @functools.wraps(execute)
    def run(self, context):
        snap = _snapshot()
        try:
            check_properties(self)
            return execute(self, context)
        except ContactEditError as e:
            _rollback(snap)
            self.report({"WARNING"} if getattr(self, "_interactive", False) else {"ERROR"}, str(e))
            return {"CANCELLED"}
        except Exception as e:            # a bug: still a report, with what to send us
            import traceback
            traceback.print_exc()
            _rollback(snap)
            self.report({"ERROR"}, f"Internal error ({type(e).__name__}: {e}); details in the console")
            return {"CANCELLED"}
    return run
