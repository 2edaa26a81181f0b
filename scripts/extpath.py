# SPDX-License-Identifier: GPL-3.0-or-later
"""Load the extension root as a package by path, without bpy: the core and the
solvers import no bpy, so other tools can use them outside Blender too.

Used by the tests, the demo and the benchmarks: ``load_extension()`` returns
the package, after which ``contact_edit_ext.contact_edit`` imports normally.
"""
import importlib.util
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load_extension(name="contact_edit_ext"):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "__init__.py",
                                                  submodule_search_locations=[str(ROOT)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
