# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactEdit's batch driver: runs a manifest of ``contact_edit`` CLI jobs
(file x sub-command x arguments) on a local process pool or a Ray cluster
and gathers their JSON into one result (``python -m batch --help``).

Runs outside Blender and is not part of the extension zip.  A worker runs
each job either through a Blender binary (``blender -b --command
contact_edit ...``) or through the bpy module (the same ``main(argv)``
entry, bpy imported once per worker process).  See docs/batch.md."""
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]     # the repository (= extension) root


def extension():
    """The extension package loaded by path (``contact_edit_ext``; no bpy)."""
    scripts = str(ROOT / "scripts")
    if scripts not in sys.path:
        sys.path.insert(0, scripts)
    from extpath import load_extension
    return load_extension()


def error_type():
    """The project's one error type, :class:`ContactEditError`."""
    extension()
    from contact_edit_ext.contact_edit.errors import ContactEditError
    return ContactEditError


class BatchError(error_type()):
    """A manifest or a driver option the batch driver cannot run: the message
    says what to fix.  Nothing was run."""
