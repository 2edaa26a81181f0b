# SPDX-License-Identifier: GPL-3.0-or-later
"""The batch manifest: which ``contact_edit`` sub-command runs on which
.blend with which arguments.

A manifest is a JSON object (docs/batch.md)::

    {"schema": 1,
     "defaults": {"timeout_s": 600},
     "jobs":   [{"id": "mug-solve", "file": "mug.blend", "command": "solve",
                 "args": ["--method", "LM"], "timeout_s": 120}],
     "matrix": [{"files": ["mug.blend", "box.blend"],
                 "runs": [{"command": "solve"}, {"command": "report"}]}]}

``jobs`` lists jobs one by one; each ``matrix`` entry is the product
files x runs (a run: a sub-command and its arguments).  Relative file paths
are relative to the manifest's folder (or ``"base"``).  The driver adds
``--out`` itself; everything else in ``args`` goes to the sub-command as
given.  Every error names the job and what to change; nothing runs until
the whole manifest is valid."""
import json
import pathlib
import re
from dataclasses import dataclass, field

from . import BatchError

SCHEMA = 1
_TOP = {"schema", "base", "defaults", "jobs", "matrix"}
_JOB = {"id", "file", "command", "args", "timeout_s"}
_RUN = {"command", "args", "timeout_s", "id"}
_DEFAULTS = {"timeout_s", "args"}
DEFAULT_TIMEOUT_S = 600.0
_COMMAND = re.compile(r"^[a-z][a-z0-9_-]*$")


@dataclass(frozen=True)
class Job:
    """One sub-command run: ``contact_edit <command> <file> <args...>``.
    ``file`` is an absolute path (or None: the worker's empty scene);
    ``timeout_s`` in seconds of wall time per attempt."""
    id: str
    command: str
    file: str | None
    args: tuple = ()
    timeout_s: float = DEFAULT_TIMEOUT_S

    def argv(self, out):
        """The CLI argument list, ``out`` the JSON result path."""
        return [self.command] + ([self.file] if self.file else []) + list(self.args) + ["--out", str(out)]

    def to_dict(self):
        return {"id": self.id, "command": self.command, "file": self.file,
                "args": list(self.args), "timeout_s": self.timeout_s}


@dataclass(frozen=True)
class Manifest:
    jobs: tuple
    source: str | None = None
    base: str = field(default=".")

    def __len__(self):
        return len(self.jobs)

    def to_dict(self):
        return {"schema": SCHEMA, "jobs": [j.to_dict() for j in self.jobs]}


def load(path, known=None, check_files=True):
    """Read and validate the manifest at ``path`` (see :func:`parse`)."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise BatchError(f"manifest {path}: no such file")
    try:
        data = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BatchError(f"manifest {path}: not valid JSON ({e})") from None
    return parse(data, base=p.resolve().parent, known=known, check_files=check_files, source=str(p))


def parse(data, base=".", known=None, check_files=True, source=None):
    """A validated :class:`Manifest` from the decoded JSON ``data``.
    ``known``: the sub-command names a worker offers (None: not checked
    here, the worker answers an unknown one with exit code 2);
    ``check_files``: the .blend files must exist on this machine (off when
    the manifest is for a cluster whose paths differ)."""
    if not isinstance(data, dict):
        raise BatchError("the manifest must be a JSON object with a \"jobs\" or \"matrix\" list")
    _keys(data, _TOP, "the manifest")
    if data.get("schema", SCHEMA) != SCHEMA:
        raise BatchError(f"manifest schema {data.get('schema')!r} is not supported (this driver reads {SCHEMA})")
    root = pathlib.Path(base)
    if "base" in data:
        if not isinstance(data["base"], str):
            raise BatchError("\"base\" must be a folder path (a string)")
        root = (root / data["base"]).resolve()
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise BatchError("\"defaults\" must be an object like {\"timeout_s\": 600}")
    _keys(defaults, _DEFAULTS, "\"defaults\"")
    d_timeout = _timeout(defaults.get("timeout_s", DEFAULT_TIMEOUT_S), "\"defaults\"")
    d_args = _args(defaults.get("args", []), "\"defaults\"")

    raw = []                                        # (where, id or None, file, command, args, timeout)
    jobs = data.get("jobs", [])
    if not isinstance(jobs, list):
        raise BatchError("\"jobs\" must be a list of job objects")
    for i, j in enumerate(jobs):
        where = f"job {i + 1}" + (f" ({j['id']!r})" if isinstance(j, dict) and "id" in j else "")
        if not isinstance(j, dict):
            raise BatchError(f"{where}: must be an object with \"command\" and \"file\"")
        _keys(j, _JOB, where)
        raw.append((where, j.get("id"), j.get("file"), j.get("command"), j.get("args", []),
                    j.get("timeout_s", d_timeout)))
    matrix = data.get("matrix", [])
    if not isinstance(matrix, list):
        raise BatchError("\"matrix\" must be a list of {\"files\": [...], \"runs\": [...]} objects")
    for i, m in enumerate(matrix):
        where = f"matrix entry {i + 1}"
        if not isinstance(m, dict) or not isinstance(m.get("files"), list) or not isinstance(m.get("runs"), list):
            raise BatchError(f"{where}: must be {{\"files\": [...], \"runs\": [{{\"command\": ...}}, ...]}}")
        _keys(m, {"files", "runs"}, where)
        if not m["files"] or not m["runs"]:
            raise BatchError(f"{where}: \"files\" and \"runs\" must not be empty")
        for k, run in enumerate(m["runs"]):
            if not isinstance(run, dict):
                raise BatchError(f"{where}, run {k + 1}: must be an object with \"command\"")
            _keys(run, _RUN, f"{where}, run {k + 1}")
            for f in m["files"]:
                rid = f"{_stem(f)}:{run['id']}" if "id" in run else None
                raw.append((f"{where}, run {k + 1}, file {f!r}", rid, f, run.get("command"),
                            run.get("args", []), run.get("timeout_s", d_timeout)))
    if not raw:
        raise BatchError("the manifest has no jobs: give a \"jobs\" list or a \"matrix\"")

    out, seen = [], {}
    for where, jid, f, cmd, args, timeout in raw:
        cmd = _command(cmd, where, known)
        path = _file(f, where, root, check_files)
        job = Job(id=_id(jid, where, cmd, f, seen), command=cmd, file=path,
                  args=d_args + _args(args, where), timeout_s=_timeout(timeout, where))
        out.append(job)
    _check_saves(out)
    return Manifest(jobs=tuple(out), source=source, base=str(root))


def _keys(d, allowed, where):
    extra = sorted(set(d) - allowed)
    if extra:
        raise BatchError(f"{where}: unknown key{'s' if len(extra) > 1 else ''} {', '.join(map(repr, extra))} "
                         f"(allowed: {', '.join(sorted(allowed))})")


def _command(cmd, where, known):
    if not isinstance(cmd, str) or not _COMMAND.match(cmd):
        raise BatchError(f"{where}: \"command\" must be a contact_edit sub-command name such as \"solve\" "
                         f"(got {cmd!r})")
    if known is not None and cmd not in known:
        raise BatchError(f"{where}: unknown sub-command {cmd!r} (there are: {', '.join(sorted(known))})")
    return cmd


def _file(f, where, root, check):
    if f is None:
        return None
    if not isinstance(f, str) or not f.lower().endswith(".blend"):
        raise BatchError(f"{where}: \"file\" must be the path of a .blend file (got {f!r})")
    p = pathlib.Path(f)
    p = p if p.is_absolute() else (root / p)
    if check and not p.is_file():
        raise BatchError(f"{where}: {f}: no such file (relative paths start at {root})")
    return str(p.resolve() if check else p)


def _args(args, where):
    if not isinstance(args, list):
        raise BatchError(f"{where}: \"args\" must be a list like [\"--method\", \"LM\"]")
    out = []
    for a in args:
        if isinstance(a, bool) or not isinstance(a, (str, int, float)):
            raise BatchError(f"{where}: every argument must be a string or a number (got {a!r})")
        a = str(a)
        if a == "--out" or a.startswith("--out="):
            raise BatchError(f"{where}: leave out \"--out\": the driver chooses where each job's JSON goes")
        out.append(a)
    return tuple(out)


def _timeout(t, where):
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not t > 0:
        raise BatchError(f"{where}: \"timeout_s\" must be a positive number of seconds (got {t!r})")
    return float(t)


def _stem(f):
    return pathlib.PurePath(f).stem if isinstance(f, str) else "scene"


def _id(jid, where, cmd, f, seen):
    if jid is not None and (not isinstance(jid, str) or not jid.strip()):
        raise BatchError(f"{where}: \"id\" must be a non-empty string")
    if jid is None:
        base = f"{_stem(f) if f else 'empty'}:{cmd}"
        jid, n = base, seen.get(base, 0)
        while jid in seen:
            n += 1
            jid = f"{base}:{n}"
    elif jid in seen:
        raise BatchError(f"{where}: the id {jid!r} is used twice (ids name the results: make them unique)")
    seen[jid] = 0
    return jid


def _check_saves(jobs):
    """``--save`` writes the job's file in place: no other job may use that
    file at the same time (the results would depend on the order)."""
    by_file = {}
    for j in jobs:
        by_file.setdefault(j.file, []).append(j)
    for j in jobs:
        if "--save" in j.args and len(by_file[j.file]) > 1:
            others = ", ".join(o.id for o in by_file[j.file] if o is not j)
            raise BatchError(f"job {j.id!r}: --save rewrites {j.file} while job(s) {others} use it; "
                             f"use --save-as NEW.blend or a separate manifest")
