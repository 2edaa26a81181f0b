# SPDX-License-Identifier: GPL-3.0-or-later
"""How every ContactEdit operator reports failures (never a traceback)."""
from ..contact_edit.errors import ContactEditError


def reports_errors(execute):
    """Operator execute() wrapper: a ContactEditError becomes an ERROR report
    and CANCELLED (the operator raised before changing anything)."""
    import functools

    @functools.wraps(execute)
    def run(self, context):
        try:
            return execute(self, context)
        except ContactEditError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Exception as e:            # a bug: still a report, with what to send us
            import traceback
            traceback.print_exc()
            self.report({"ERROR"}, f"Internal error ({type(e).__name__}: {e}); details in the console")
            return {"CANCELLED"}
    return run
