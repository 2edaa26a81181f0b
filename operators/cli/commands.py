# SPDX-License-Identifier: GPL-3.0-or-later
"""Imports every sub-command module of this package (``cmd_<feature>.py``),
which registers its sub-commands with :func:`app.command`.  A new pipeline
adds its own ``cmd_<feature>.py``; nothing else needs to change."""
import importlib
import os
import pkgutil

NAMES = sorted(m.name for m in pkgutil.iter_modules([os.path.dirname(__file__)]) if m.name.startswith("cmd_"))
MODULES = [importlib.import_module(f"{__package__}.{n}") for n in NAMES]
