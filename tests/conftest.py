# SPDX-License-Identifier: GPL-3.0-or-later
"""Load the extension root as a package by path (the core and the solvers import no bpy)."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "scripts"))
from extpath import load_extension  # noqa: E402

load_extension()


def pytest_collection_modifyitems(config, items):
    """For ``pytest -n 2 --dist loadgroup`` (make test): every test module is
    one group (its module fixtures are built once, in one worker), and the
    real-Blender tier is two groups: every window test in one (the windows
    run one at a time, never two Xvfb sessions competing for the CPU), the
    background ones (CLI, F-curves, keymap, install) in the other, so the
    two long groups start first, one per worker."""
    import pytest
    root = pathlib.Path(__file__).resolve().parent
    for item in items:
        if item.get_closest_marker("xdist_group"):
            continue
        path = pathlib.Path(item.path).resolve()
        if root / "blender" in path.parents:
            group = "blender-window" if "window" in item.name else "blender-background"
        else:
            group = str(path.relative_to(root))
        item.add_marker(pytest.mark.xdist_group(group))
