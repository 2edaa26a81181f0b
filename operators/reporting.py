# SPDX-License-Identifier: GPL-3.0-or-later
"""How every ContactEdit operator reports failures (never a traceback)."""
from ..contact_edit.errors import ContactEditError


def reports_errors(execute):
    """Operator execute() wrapper: a ContactEditError becomes a report and
    CANCELLED (the operator raised before changing anything).  Batch runs
    get an ERROR (a RuntimeError in scripts); at the end of an interactive
    tool (``self._interactive``) it is a WARNING in the status bar, since an
    ERROR pops up under the mouse and swallows the next shortcut."""
    import functools

    @functools.wraps(execute)
    def run(self, context):
        try:
            return execute(self, context)
        except ContactEditError as e:
            self.report({"WARNING"} if getattr(self, "_interactive", False) else {"ERROR"}, str(e))
            return {"CANCELLED"}
        except Exception as e:            # a bug: still a report, with what to send us
            import traceback
            traceback.print_exc()
            self.report({"ERROR"}, f"Internal error ({type(e).__name__}: {e}); details in the console")
            return {"CANCELLED"}
    return run
