# SPDX-License-Identifier: GPL-3.0-or-later
"""The ``contact_edit`` command line: sub-command registry, argument parsing,
JSON output and exit codes.  Shared by ``blender -b --command contact_edit``
(registered by :mod:`operators.cli`) and :func:`main` for the bpy module.

A sub-command is a :class:`Command`: a name, a one-line help, a function
``arguments(parser)`` adding its own options, and ``run(args) -> Outcome``.
Every sub-command also gets the common options (:func:`add_common`): an
optional ``FILE.blend`` to open first, ``--out FILE`` for the JSON result,
``--save`` / ``--save-as`` to write the .blend (never written without them).

Exit codes (:data:`EXIT`): 0 success, 1 a failed check (``check`` found a
regression), 2 a usage error (bad arguments, a missing file or object: nothing
was run), 3 the work itself failed (a ContactEditError from a solve, ...).
On any error a single line ``contact_edit <sub>: error: <message>`` goes to
stderr, the JSON result (``{"ok": false, "error": ...}``) is still written
when ``--out`` was given, and the .blend is not saved."""
import argparse
import json
import sys
from dataclasses import dataclass, field
from typing import Callable

from ...contact_edit.errors import ContactEditError

PROG = "contact_edit"
EXIT = {"ok": 0, "regression": 1, "usage": 2, "failed": 3}
BEGIN, END = "---- contact_edit json begin ----", "---- contact_edit json end ----"
SCHEMA = 1                      # the version of the JSON envelope below


class UsageError(ContactEditError):
    """Bad command-line arguments (exit code 2): nothing was run."""


@dataclass
class Outcome:
    """What a sub-command returns: its JSON-able ``result`` and its exit code
    (``EXIT['ok']`` unless a check failed)."""
    result: dict
    code: int = 0
    saved: bool = True          # False: the sub-command refuses --save for this outcome


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    run: Callable
    arguments: Callable = lambda parser: None
    writes: bool = False        # True: the sub-command changes the scene (so --save means something)
    description: str = ""
    opens_file: bool = True     # False: run() opens (and, with --save, saves) FILE itself (check: a directory)


COMMANDS: dict = {}


def command(name, help, arguments=None, writes=False, description="", opens_file=True):
    """Decorator registering ``run(args) -> Outcome | dict`` as sub-command ``name``."""
    def deco(run):
        COMMANDS[name] = Command(name, help, run, arguments or (lambda p: None), writes,
                                 description or (run.__doc__ or help), opens_file)
        return run
    return deco


class _Parser(argparse.ArgumentParser):
    """argparse that raises :class:`UsageError` instead of exiting (Blender
    would close on SystemExit, and tests need the message)."""

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")

    def exit(self, status=0, message=None):
        if message:
            print(message, file=sys.stderr if status else sys.stdout, end="")
        raise _Exit(status)


class _Exit(Exception):
    def __init__(self, status):
        super().__init__(status)
        self.status = status


def add_common(p, writes):
    p.add_argument("file", nargs="?", default=None, metavar="FILE.blend",
                   help="open this .blend first (default: the file Blender has open)")
    p.add_argument("--out", metavar="FILE.json", default=None,
                   help="write the JSON result here (recommended: Blender prints its own lines on stdout); "
                        "without it the JSON goes to stdout between marker lines")
    if writes:
        p.add_argument("--save", action="store_true", help="save the .blend in place after success")
        p.add_argument("--save-as", metavar="FILE.blend", default=None, help="save a copy after success")


def parser():
    top = _Parser(prog=PROG, description="ContactEdit from the command line: JSON in and out. "
                                         "Exit codes: 0 ok, 1 check regression, 2 usage error, 3 failed.")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for c in sorted(COMMANDS.values(), key=lambda c: c.name):
        p = sub.add_parser(c.name, help=c.help, description=c.description,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        add_common(p, c.writes)
        c.arguments(p)
    return top


def emit(envelope, out):
    text = json.dumps(envelope, indent=2, default=_jsonable)
    if out:
        import pathlib
        path = pathlib.Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    else:
        print(BEGIN)
        print(text)
        print(END)


def _jsonable(o):
    from ...solvers.jsonable import default
    return default(o)


def parse_stdout(text):
    """The JSON envelope printed between the marker lines (for callers that
    capture stdout without --out)."""
    i, j = text.rfind(BEGIN), text.rfind(END)
    if i < 0 or j < i:
        raise ValueError("no contact_edit JSON in the output")
    return json.loads(text[i + len(BEGIN):j])


def main(argv=None):
    """Run one sub-command; returns the exit code.  ``argv`` excludes the
    program name (``['solve', 'scene.blend', '--out', 'r.json']``)."""
    from . import session
    argv = list(sys.argv[1:] if argv is None else argv)
    name = argv[0] if argv and not argv[0].startswith("-") else None
    out = _peek_out(argv)
    try:
        try:
            args = parser().parse_args(argv)
        except _Exit as e:
            return e.status
        if args.command is None:
            raise UsageError(f"a sub-command is needed: one of {', '.join(sorted(COMMANDS))} "
                             f"(see '{PROG} --help')")
        cmd = COMMANDS[args.command]
        if args.file is not None and cmd.opens_file:
            session.open_blend(args.file)
        if (cmd.opens_file and getattr(args, "save", False) and not getattr(args, "save_as", None)
                and not session.current_file()):      # refused before any work is done
            raise UsageError("--save: the scene was never saved; give --save-as FILE.blend")
        outcome = cmd.run(args)
        if isinstance(outcome, dict):
            outcome = Outcome(outcome)
        saved = None if cmd.opens_file else outcome.result.get("saved")
        if cmd.opens_file and (getattr(args, "save", False) or getattr(args, "save_as", None)):
            if outcome.code != EXIT["ok"] or not outcome.saved:
                raise UsageError("not saved: the run did not succeed")
            saved = session.save_blend(args.save_as if args.save_as else None)
        envelope = {"schema": SCHEMA, "command": args.command, "ok": outcome.code == EXIT["ok"],
                    "exit_code": outcome.code, "file": session.current_file(), "saved": saved,
                    "result": outcome.result}
        emit(envelope, args.out)
        return outcome.code
    except ContactEditError as e:
        code = EXIT["usage"] if isinstance(e, UsageError) else EXIT["failed"]
        return _fail(name, str(e), code, out)


def _fail(name, message, code, out):
    line = " ".join(str(message).split())
    print(f"{PROG}{' ' + name if name else ''}: error: {line}", file=sys.stderr)
    if out:
        try:
            emit({"schema": SCHEMA, "command": name, "ok": False, "exit_code": code, "error": line}, out)
        except OSError:
            pass
    return code


def _peek_out(argv):
    for i, a in enumerate(argv):
        if a == "--out" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--out="):
            return a.split("=", 1)[1]
    return None
