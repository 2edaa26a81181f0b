# SPDX-License-Identifier: GPL-3.0-or-later
"""The real Blenders the tier (c) tests run in.

``BLENDER=/path/to/blender[:/other/blender...]`` (``make test-blender
BLENDER=...``) names them: any Blender 4.2+ binary (or a wrapper script that
runs one).  Each is run directly; the window tests also need ``xvfb-run``,
``xdotool`` and ImageMagick's ``import`` on the PATH and skip without them.

Without ``BLENDER``, the Blenders of a machine's Blender chroots are used when
present (``/opt/blender-root``: 4.3, ``/opt/blender-sid``: 5.2, entered by a
``blender_run.sh`` wrapper given by ``BLENDER_CHROOT_RUN``, or found next to
the repository where our development machines keep it).  Neither is part of
the project: a user's machine has no chroots and sets ``BLENDER``; with
neither, every test of the tier skips.

A :class:`Blender` runs commands "inside" its Blender: ``run(['blender',
...])`` or one shell string (``'xvfb-run ... bash gui_tools.sh ...'``), with
``blender`` on the PATH meaning that Blender."""
import functools
import os
import pathlib
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass

ROOT = pathlib.Path(__file__).resolve().parents[2]
CHROOTS = {"4.3": "/opt/blender-root", "5.2": "/opt/blender-sid"}
WINDOW_TOOLS = ("xvfb-run", "xdotool", "import")


@dataclass(frozen=True)
class Blender:
    version: str                 # "4.3", "5.2" (major.minor)
    where: str                   # the binary, or the chroot root
    chroot_run: str = ""         # the chroot wrapper ('' for a binary)

    @property
    def label(self):
        return f"Blender {self.version} ({'chroot ' if self.chroot_run else ''}{self.where})"

    def run(self, args, env, timeout=600):
        if self.chroot_run:
            cmd = ["bash", self.chroot_run, "--root", self.where, "--project", str(ROOT), "--", *args]
            return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
        env = dict(env, PATH=f"{_shim(self.where)}{os.pathsep}{env.get('PATH', os.environ.get('PATH', ''))}")
        if len(args) == 1 and " " in args[0]:
            cmd = ["bash", "-c", args[0]]
        else:
            cmd = list(args)
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)

    @functools.cached_property
    def python(self):
        """Its Python as in wheel tags: '311', '313'."""
        r = self.run(["blender", "--background", "--factory-startup", "--python-expr",
                      "import sys; print('CE_PY %d%d' % sys.version_info[:2])"], dict(os.environ), timeout=120)
        m = re.search(r"CE_PY (\d+)", r.stdout)
        if not m:
            raise RuntimeError(f"{self.label}: could not read its Python version:\n{r.stdout[-1000:]}{r.stderr[-1000:]}")
        return m.group(1)

    def has_window_tools(self):
        return bool(self.chroot_run) or all(shutil.which(t) for t in WINDOW_TOOLS)


@functools.lru_cache(maxsize=None)
def _shim(binary):
    """A directory whose ``blender`` is ``binary`` (scripts call plain ``blender``)."""
    d = pathlib.Path(tempfile.mkdtemp(prefix="ce_blender_"))
    (d / "blender").symlink_to(pathlib.Path(binary).resolve())
    return str(d)


def _version_of(binary):
    try:
        r = subprocess.run([binary, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    m = re.search(r"Blender (\d+)\.(\d+)", r.stdout)
    return f"{m.group(1)}.{m.group(2)}" if m else None


def _chroot_runner():
    given = os.environ.get("BLENDER_CHROOT_RUN")
    for p in ([given] if given else []) + [str(ROOT.parent / "shared" / "tools" / "blender_run.sh")]:
        if p and os.path.isfile(p):
            return p
    return ""


def discover():
    """version -> Blender, from ``BLENDER`` or else the chroots."""
    found = {}
    listed = [p for p in os.environ.get("BLENDER", "").split(os.pathsep) if p.strip()]
    if listed:
        for p in listed:
            v = _version_of(p)
            if v is None:
                raise RuntimeError(f"BLENDER={p}: not a Blender binary ('{p} --version' failed)")
            found.setdefault(v, Blender(v, p))
        return found
    run = _chroot_runner()
    if run and os.geteuid() == 0:
        for v, root in CHROOTS.items():
            if os.path.isfile(os.path.join(root, "usr/bin/blender")):
                found[v] = Blender(v, root, run)
    return found


def _key(v):
    return tuple(int(x) for x in v.split("."))


present = discover()
ALL = sorted(present, key=_key) or sorted(CHROOTS, key=_key)      # placeholders that skip
OLDEST, NEWEST = ALL[0], ALL[-1]
