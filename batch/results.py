# SPDX-License-Identifier: GPL-3.0-or-later
"""The gathered answers of a batch: one JSON document and, for numeric
arrays (poses, metrics), one ``.npz``.

JSON (``schema`` 1)::

    {"schema": 1, "engine": "ray", "workers": 2, "wall_s": 12.3, "jobs_per_s": 1.6,
     "counts": {"ok": 19, "failed": 1, "timeout": 0, "crashed": 0},
     "jobs": [{"id", "command", "file", "args", "status", "exit_code", "attempts",
               "seconds", "worker", "error", "result", "tries": [...]}],
     "failures": [{"id", "status", "exit_code", "attempts", "error"}]}

``result`` is the sub-command's own JSON result (the envelope's
``result``).  The ``.npz`` holds per job ``<id>/<path.to.list>`` for every
list of numbers in its result (e.g. ``mug-solve/theta``) plus the
per-job columns ``job_id``, ``status``, ``exit_code``, ``attempts``,
``seconds``."""
import json
import pathlib
from dataclasses import dataclass, field

import numpy as np

SCHEMA = 1
STATUSES = ("ok", "failed", "timeout", "crashed")


@dataclass
class JobOutcome:
    """A job's final state: its last try's status and answer, the number of
    tries, and every try's (status, exit code, seconds, worker, error)."""
    id: str
    command: str
    file: str | None
    args: tuple
    status: str
    exit_code: int | None
    attempts: int
    seconds: float
    worker: str
    error: str | None
    envelope: dict | None
    tries: list = field(default_factory=list)

    @classmethod
    def from_attempts(cls, job, attempts):
        last = attempts[-1]
        tries = [{k: a[k] for k in ("status", "exit_code", "seconds", "worker", "error")} for a in attempts]
        return cls(job.id, job.command, job.file, tuple(job.args), last["status"], last["exit_code"],
                   len(attempts), float(last["seconds"]), last["worker"], last["error"], last["envelope"], tries)

    @property
    def ok(self):
        return self.status == "ok"

    @property
    def result(self):
        return (self.envelope or {}).get("result")

    def to_dict(self):
        return {"id": self.id, "command": self.command, "file": self.file, "args": list(self.args),
                "status": self.status, "exit_code": self.exit_code, "attempts": self.attempts,
                "seconds": round(self.seconds, 4), "worker": self.worker, "error": self.error,
                "saved": (self.envelope or {}).get("saved"), "result": self.result, "tries": self.tries}


@dataclass
class Results:
    engine: str
    workers: int
    wall_s: float
    outcomes: list
    manifest: str | None = None
    retries: int = 0
    blender: str | None = None

    @property
    def ok(self):
        return all(o.ok for o in self.outcomes)

    def counts(self):
        c = {s: 0 for s in STATUSES}
        for o in self.outcomes:
            c[o.status] = c.get(o.status, 0) + 1
        return c

    def by_id(self, jid):
        return next(o for o in self.outcomes if o.id == jid)

    def to_dict(self):
        n = len(self.outcomes)
        return {"schema": SCHEMA, "engine": self.engine, "workers": self.workers, "retries": self.retries,
                "worker_entry": self.blender or "bpy-module", "manifest": self.manifest,
                "wall_s": round(self.wall_s, 4), "jobs": [o.to_dict() for o in self.outcomes],
                "jobs_per_s": round(n / self.wall_s, 4) if self.wall_s > 0 else None,
                "counts": self.counts(), "tries": sum(o.attempts for o in self.outcomes),
                "failures": [{"id": o.id, "status": o.status, "exit_code": o.exit_code,
                              "attempts": o.attempts, "error": o.error} for o in self.outcomes if not o.ok]}

    def write_json(self, path):
        p = pathlib.Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.to_dict(), indent=2))
        return p

    def arrays(self):
        """The ``.npz`` content: per-job columns and every numeric list of every result."""
        out = {"job_id": np.array([o.id for o in self.outcomes]),
               "status": np.array([o.status for o in self.outcomes]),
               "exit_code": np.array([-1 if o.exit_code is None else o.exit_code for o in self.outcomes], np.int64),
               "attempts": np.array([o.attempts for o in self.outcomes], np.int64),
               "seconds": np.array([o.seconds for o in self.outcomes], np.float64)}
        for o in self.outcomes:
            if o.result is not None:
                for key, arr in numeric_arrays(o.result):
                    out[f"{o.id}/{key}"] = arr
        return out

    def write_npz(self, path):
        p = pathlib.Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savez(p, **self.arrays())
        return p


def numeric_arrays(tree, prefix=""):
    """(dotted path, array) for every non-empty, rectangular list of numbers
    in a JSON tree (lists of lists become 2-D arrays; bools are left out)."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from numeric_arrays(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(tree, list) and tree:
        arr = _numeric(tree)
        if arr is not None:
            yield prefix or "value", arr
        else:
            for i, v in enumerate(tree):
                if isinstance(v, (dict, list)):
                    yield from numeric_arrays(v, f"{prefix}.{i}" if prefix else str(i))


def _numeric(lst):
    def ok(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool)
    if all(ok(x) for x in lst):
        return np.asarray(lst, np.float64)
    if all(isinstance(x, list) and x and all(ok(y) for y in x) for x in lst) and len({len(x) for x in lst}) == 1:
        return np.asarray(lst, np.float64)
    return None
