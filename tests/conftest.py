# SPDX-License-Identifier: GPL-3.0-or-later
"""Load the extension root as a package by path (the core and the solvers import no bpy)."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "scripts"))
from extpath import load_extension  # noqa: E402

load_extension()
