# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive a JobOperator's window path (operators/retarget/job.py: start,
timer ticks, Esc) in the bpy module, which has no window: a stand-in object
carrying the real operator's job methods, its properties at their defaults
(``props`` over them) and a context with a window manager but no window."""
from types import SimpleNamespace as NS

JOB_METHODS = ("steps", "restore", "_start", "_put_back", "_end", "modal")


class _WM:
    event_timer_remove = modal_handler_add = progress_end = progress_begin = staticmethod(lambda *a: None)
    progress_update = staticmethod(lambda *a: None)


def windowless_job(OT, op_name, props, extra=()):
    """(operator stand-in, context, job.PROGRESS) for operator class ``OT``
    registered as ``bpy.ops.contact_edit.<op_name>``; ``extra``: more of its
    methods the job needs."""
    import bpy
    from contact_edit_ext.operators.retarget.job import PROGRESS

    def report(self, kind, message):
        self.reports.append((next(iter(kind)), message))

    ns = {m: getattr(OT, m) for m in (*JOB_METHODS, *extra)}
    ns.update(bl_label=OT.bl_label, bl_idname=OT.__name__, _gen=None, _timer=None, stop=None, report=report)
    op = type("WindowlessJob", (), ns)()
    op.reports = []
    for p in getattr(bpy.ops.contact_edit, op_name).get_rna_type().properties:
        if p.identifier != "rna_type":
            setattr(op, p.identifier, p.default)
    op.__dict__.update(props)
    op.properties = NS(is_property_set=lambda name: name in props, bl_rna=NS(properties=[]))
    ctx = NS(scene=bpy.context.scene, view_layer=bpy.context.view_layer, window=None, window_manager=_WM(),
             workspace=NS(status_text_set=lambda text: None))
    # as JobOperator.invoke does: nothing left from an earlier job (its done/total would end a wait loop early)
    PROGRESS.update(running=True, operator=op.bl_idname, label="starting", done=0, total=1, fraction=0.0,
                    ticks=0, result="", labels=[])
    return op, ctx, PROGRESS
