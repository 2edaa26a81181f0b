# SPDX-License-Identifier: GPL-3.0-or-later
"""What the retargeting steps hand to each other between operator calls.

One :class:`Session` per scene holds the numpy results of the last extract,
transfer, solve, refine and fit (the step operators can be run one by one
from the panel, or all at once by Run).  It lives in memory: a file load
drops it (operators/__init__.py); what must survive is written to the .blend
(the baked action, the settings) or to the result file (``result_path``).
"""
from dataclasses import dataclass, field

from ...contact_edit.errors import ContactEditError

STAGES = ("contacts", "transfer", "solve", "refine", "fit")
HINT = {"contacts": "Extract Contacts", "transfer": "Transfer", "solve": "Solve", "refine": "Refine",
        "fit": "Fit"}


@dataclass
class Session:
    seq: object = None                # contacts.SourceSequence (with the substitute object, if any)
    seq_source: object = None         # ... as extracted
    source_contacts: object = None    # contacts.SourceContacts
    atlas: object = None
    transferred: object = None        # pipeline.TransferredContacts
    markers: object = None
    problem: object = None            # problem.RetargetProblem
    rig: object = None
    result: object = None             # pipeline.RetargetResult
    metrics: dict = None
    done: set = field(default_factory=set)
    target: str = ""                  # the target rig's name when solved

    def require(self, stage):
        if stage not in self.done:
            raise ContactEditError(f"Run '{HINT[stage]}' first (Retarget panel)")

    def finish(self, stage):
        """Mark ``stage`` done and forget every later one."""
        i = STAGES.index(stage)
        self.done = {s for s in self.done if STAGES.index(s) < i} | {stage}


_SESSIONS = {}


def session(context):
    return _SESSIONS.setdefault(context.scene.name_full, Session())


def clear(*_args):
    _SESSIONS.clear()
